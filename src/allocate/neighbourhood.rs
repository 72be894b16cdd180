//! Large-neighbourhood search: improve a feasible team by freeing a few tasks, with the
//! agents they hold and a few free agents that could help them, and solving that part
//! again exactly; the result is kept when it is better.
//!
//! A neighbourhood is a set of tasks `T` and species `R`. Every cell outside `T × R` stays
//! as it is, and the cells inside form an allocation problem of the same kind:
//!
//! - the species `R`, with their rows of `Q` and the availability the fixed tasks leave,
//!   `a_s − Σ_{m∉T} x_ms`;
//! - the tasks `T`, with the targets the fixed agents leave to reach,
//!   `Ŷ*_m − Σ_{s∉R} x_ms Q_s`, the same weights `W_m`, and task sizes shifted by the
//!   fixed agents `n_m = Σ_{s∉R} x_ms`: `max(0, lo_m − n_m) ..= hi_m − n_m`;
//! - `assign_all` as in the whole problem (every agent of `R` the fixed tasks leave then
//!   goes to `T`).
//!
//! Its objective is the cost of the tasks `T` in the whole problem (the other tasks' costs
//! do not change), so a better part is a better team. The part is solved by the allocator
//! itself ([`super::solve`] without this phase), started from the current cells, so what
//! comes back is never worse; it is small enough (a few tasks, at most [`MAX_SPECIES`]
//! species) that the branch and bound or the tables usually prove it within milliseconds.
//!
//! Neighbourhoods: the first task drawn with probability proportional to its cost, one or
//! two more uniformly; the species those tasks hold (a random subset when they hold more
//! than the width allows) and the free species whose gradient `2 Σ_u W_mu (y_mu − Ŷ*_mu)
//! Q_su` is most negative for one of the tasks (those an added agent helps most). The
//! width grows while parts are proven quickly and shrinks when they are not. The search
//! stops at the deadline, when the stop flag is set, or when a long run of neighbourhoods
//! (proven optimal each) finds nothing better: the team is then optimal for every part
//! tried.

use super::incumbent::SharedIncumbent;
use super::{round, Cancel, Deadline, Options, Problem};
use nalgebra::DMatrix;
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use std::time::{Duration, Instant};

/// Species a neighbourhood frees at first.
const START_SPECIES: usize = 12;
/// Fewest species a neighbourhood frees.
const MIN_SPECIES: usize = 6;
/// Most species a neighbourhood frees.
pub const MAX_SPECIES: usize = 40;
/// Longest time one part may take.
const PART_LIMIT: Duration = Duration::from_millis(50);
/// A part proven within this time widens the next neighbourhood; one that takes four
/// times as long (or is not proven) narrows it.
const PART_QUICK: Duration = Duration::from_millis(2);
/// [`PART_LIMIT`] and [`PART_QUICK`] of a metered solve, in work units.
const PART_WORK: u64 = 50_000;
const PART_QUICK_WORK: u64 = 2_000;

/// What a search did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Outcome {
    /// Parts solved.
    pub tried: u64,
    /// Parts that improved the team.
    pub improved: u64,
    /// Whether it stopped because a long run of proven parts found nothing (rather than
    /// at the deadline or the stop flag).
    pub exhausted: bool,
}

/// The team in the search, with what the neighbourhoods need kept up to date.
struct State<'a> {
    p: &'a Problem,
    /// The team, flat `x[m·S + s]`.
    x: &'a mut [u32],
    /// `Y = XQ`, row-major M×U.
    y: Vec<f64>,
    /// Agents used per species.
    used: Vec<u64>,
    /// Cost per task.
    cost: Vec<f64>,
}

impl<'a> State<'a> {
    fn new(p: &'a Problem, x: &'a mut [u32]) -> State<'a> {
        let (m_n, s_n, u_n) = (p.tasks(), p.species(), p.traits());
        let q = p.species_traits();
        let mut y = vec![0.0; m_n * u_n];
        let mut used = vec![0u64; s_n];
        for m in 0..m_n {
            for s in 0..s_n {
                let v = x[m * s_n + s];
                if v == 0 {
                    continue;
                }
                used[s] += v as u64;
                for u in 0..u_n {
                    y[m * u_n + u] += v as f64 * q[s * u_n + u];
                }
            }
        }
        let mut st = State {
            p,
            x,
            y,
            used,
            cost: vec![0.0; m_n],
        };
        for m in 0..m_n {
            st.cost[m] = st.task_cost(m);
        }
        st
    }

    fn task_cost(&self, m: usize) -> f64 {
        let u_n = self.p.traits();
        let (t, w) = (self.p.target(m), self.p.task_weights(m));
        let y = &self.y[m * u_n..(m + 1) * u_n];
        (0..u_n).map(|u| w[u] * (t[u] - y[u]).powi(2)).sum()
    }

    /// The first task by cost, then `k − 1` more: each the one of three drawn whose
    /// residual `y_m − Ŷ*_m` (weighted) points most against the first's, so that agents
    /// one has too much of are what the other lacks (every second neighbourhood; the
    /// others uniformly).
    fn pick_tasks(&self, k: usize, rng: &mut StdRng) -> Vec<usize> {
        let (m_n, u_n) = (self.p.tasks(), self.p.traits());
        let total: f64 = self.cost.iter().sum();
        let mut first = rng.random_range(0..m_n);
        if total > 0.0 {
            let mut r = rng.random::<f64>() * total;
            for (m, &c) in self.cost.iter().enumerate() {
                if r < c {
                    first = m;
                    break;
                }
                r -= c;
            }
        }
        let residual = |m: usize, u: usize| {
            (self.y[m * u_n + u] - self.p.target(m)[u]) * self.p.task_weights(m)[u].sqrt()
        };
        let against = |m: usize| -> f64 { (0..u_n).map(|u| residual(first, u) * residual(m, u)).sum() };
        let mut tasks = vec![first];
        let paired = rng.random_bool(0.5);
        while tasks.len() < k.min(m_n) {
            let draw = |rng: &mut StdRng| loop {
                let m = rng.random_range(0..m_n);
                if !tasks.contains(&m) {
                    break m;
                }
            };
            let mut pick = draw(rng);
            if paired {
                for _ in 0..2 {
                    let other = draw(rng);
                    if against(other) < against(pick) {
                        pick = other;
                    }
                }
            }
            tasks.push(pick);
        }
        tasks
    }

    /// Up to `width` species: those `tasks` hold and the free ones that help them most.
    fn pick_species(&self, tasks: &[usize], width: usize, rng: &mut StdRng) -> Vec<usize> {
        let (s_n, u_n) = (self.p.species(), self.p.traits());
        let q = self.p.species_traits();
        let mut held: Vec<usize> = (0..s_n)
            .filter(|&s| tasks.iter().any(|&m| self.x[m * s_n + s] > 0))
            .collect();
        // Free species scored by the most negative gradient over the tasks.
        let mut spare: Vec<(f64, usize)> = (0..s_n)
            .filter(|&s| self.used[s] < self.p.available[s] as u64)
            .filter(|s| held.binary_search(s).is_err())
            .map(|s| {
                let score = tasks
                    .iter()
                    .map(|&m| {
                        let (t, w) = (self.p.target(m), self.p.task_weights(m));
                        (0..u_n)
                            .map(|u| {
                                2.0 * w[u] * (self.y[m * u_n + u] - t[u]) * q[s * u_n + u]
                            })
                            .sum::<f64>()
                    })
                    .fold(f64::INFINITY, f64::min);
                (score, s)
            })
            .filter(|&(score, _)| score < 0.0)
            .collect();
        spare.sort_by(|a, b| a.0.total_cmp(&b.0));
        let spare_quota = (width / 4).max(2).min(spare.len());
        if held.len() + spare_quota > width {
            held.shuffle(rng);
            held.truncate(width.saturating_sub(spare_quota));
        }
        let room = width - held.len();
        held.extend(spare.iter().take(room).map(|&(_, s)| s));
        held.sort_unstable();
        held
    }

    /// The part of the problem on `tasks × species` and its current cells.
    fn part(
        &self,
        tasks: &[usize],
        species: &[usize],
    ) -> crate::error::Result<(Problem, DMatrix<u32>)> {
        let p = self.p;
        let (s_n, u_n) = (p.species(), p.traits());
        let q = p.species_traits();
        let cur = DMatrix::from_fn(tasks.len(), species.len(), |i, j| {
            self.x[tasks[i] * s_n + species[j]]
        });
        let q_part = DMatrix::from_fn(species.len(), u_n, |j, u| q[species[j] * u_n + u]);
        let available: Vec<u32> = species
            .iter()
            .enumerate()
            .map(|(j, &s)| {
                let in_part: u64 = (0..tasks.len()).map(|i| cur[(i, j)] as u64).sum();
                (p.available[s] as u64 - (self.used[s] - in_part)) as u32
            })
            .collect();
        let mut target = DMatrix::zeros(tasks.len(), u_n);
        let mut sizes = Vec::with_capacity(tasks.len());
        for (i, &m) in tasks.iter().enumerate() {
            let t = p.target(m);
            for u in 0..u_n {
                let inside: f64 = species
                    .iter()
                    .enumerate()
                    .map(|(j, &s)| cur[(i, j)] as f64 * q[s * u_n + u])
                    .sum();
                target[(i, u)] = t[u] - (self.y[m * u_n + u] - inside);
            }
            let row: u64 = (0..s_n).map(|s| self.x[m * s_n + s] as u64).sum();
            let inside: u64 = (0..species.len()).map(|j| cur[(i, j)] as u64).sum();
            let fixed = (row - inside) as u32;
            let (lo, hi) = p.task_size[m];
            sizes.push((lo.saturating_sub(fixed), hi - fixed));
        }
        let weights = DMatrix::from_fn(tasks.len(), u_n, |i, u| p.task_weights(tasks[i])[u]);
        let part = Problem::new(
            &q_part,
            available,
            p.assign_all,
            Some(sizes),
            &target,
            &weights,
        )?;
        Ok((part, cur))
    }

    /// Write the part's new cells into the team.
    fn apply(&mut self, tasks: &[usize], species: &[usize], new: &DMatrix<u32>) {
        let (s_n, u_n) = (self.p.species(), self.p.traits());
        let q = self.p.species_traits();
        for (i, &m) in tasks.iter().enumerate() {
            for (j, &s) in species.iter().enumerate() {
                let (old, v) = (self.x[m * s_n + s], new[(i, j)]);
                if old == v {
                    continue;
                }
                let d = v as f64 - old as f64;
                self.used[s] = self.used[s] + v as u64 - old as u64;
                for u in 0..u_n {
                    self.y[m * u_n + u] += d * q[s * u_n + u];
                }
                self.x[m * s_n + s] = v;
            }
            self.cost[m] = self.task_cost(m);
        }
    }
}

/// Improve the feasible team `x` (flat, `x[m·S + s]`) in place until `deadline`, until
/// `stop` is set, or until a run of proven neighbourhoods finds nothing better. The same
/// `seed` and the same sequence of part results give the same search.
pub fn improve(
    p: &Problem,
    x: &mut [u32],
    deadline: &Deadline,
    stop: Option<&Cancel>,
    seed: u64,
) -> Outcome {
    improve_shared(p, x, deadline, stop, seed, None)
}

/// [`improve`], trading teams with `shared` (the branch and bound's incumbent on another
/// thread) before each part: a better shared team replaces the search's, and the
/// search's improvements are offered to it.
pub fn improve_shared(
    p: &Problem,
    x: &mut [u32],
    deadline: &Deadline,
    stop: Option<&Cancel>,
    seed: u64,
    shared: Option<&SharedIncumbent>,
) -> Outcome {
    let m_n = p.tasks();
    let mut rng = StdRng::seed_from_u64(seed);
    let mut st = State::new(p, x);
    let mut out = Outcome::default();
    let mut width = START_SPECIES;
    // Proven parts in a row that found nothing: after this many the team is taken as
    // optimal for the neighbourhoods (each task pair several times over).
    let patience = (4 * m_n * m_n).max(64) as u64;
    let mut barren = 0u64;
    let stopped = || deadline.passed() || stop.is_some_and(Cancel::is_cancelled);
    // The team's objective as the problem computes it (as the branch and bound does, so
    // that equal teams compare equal).
    let objective = |x: &[u32]| p.objective(&round::to_matrix(p, x));
    let mut value = objective(st.x);
    while !stopped() {
        if let Some(shared) = shared.filter(|s| s.value() != value) {
            let mut team = st.x.to_vec();
            if shared.exchange(&mut value, &mut team) {
                let State { x, .. } = st;
                x.copy_from_slice(&team);
                st = State::new(p, x);
                barren = 0;
            }
        }
        if st.cost.iter().all(|&c| c <= 0.0) {
            out.exhausted = true; // f = 0: nothing is better
            break;
        }
        let k = if m_n <= 2 || rng.random_bool(0.5) {
            m_n.min(2)
        } else {
            3
        };
        let tasks = st.pick_tasks(k, &mut rng);
        let species = st.pick_species(&tasks, width, &mut rng);
        // A neighbourhood with no species, or a part that cannot be built or solved
        // (neither happens for a feasible team), counts as proven and barren.
        let mut proven_barren = true;
        let solved = (!species.is_empty())
            .then(|| st.part(&tasks, &species))
            .and_then(|part| part.ok());
        if let Some((part, cur)) = solved {
            let opts = Options {
                incumbent: Some(cur.clone()),
                ..Options::default()
            };
            let until = deadline.part(PART_LIMIT, PART_WORK).halted_by(stop);
            let (t0, w0) = (Instant::now(), deadline.work_spent());
            if let Ok(sol) = super::solve_part(&part, &opts, &until) {
                out.tried += 1;
                let before = part.objective(&cur);
                let better = sol.objective < before - 1e-12 * (1.0 + before.abs())
                    && part.is_feasible(&sol.x);
                if better {
                    st.apply(&tasks, &species, &sol.x);
                    value = objective(st.x);
                    out.improved += 1;
                    barren = 0;
                }
                proven_barren = sol.optimal && !better;
                // Parts of a few milliseconds (metered: a few thousand units): many
                // neighbourhoods in a short limit, each proven.
                let cost = match (w0, deadline.work_spent()) {
                    (Some(a), Some(b)) => (b - a) as f64 / PART_QUICK_WORK as f64,
                    _ => t0.elapsed().as_secs_f64() / PART_QUICK.as_secs_f64(),
                };
                if sol.optimal && cost < 1.0 {
                    width = (width + 1).min(MAX_SPECIES);
                } else if !sol.optimal || cost > 4.0 {
                    width = (width * 3 / 4).max(MIN_SPECIES);
                }
            }
        }
        if proven_barren {
            barren += 1;
            if barren >= patience {
                out.exhausted = true;
                break;
            }
        }
    }
    tracing::debug!(
        tried = out.tried,
        improved = out.improved,
        exhausted = out.exhausted,
        width,
        "neighbourhood search"
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two tasks, individual robots: task 0 wants traits [2, 0], task 1 [0, 2]; robots 0
    /// and 1 are [1, 0], robots 2 and 3 [0, 1]. The team that swaps them (robots 2, 3 on
    /// task 0, robots 0, 1 on task 1) costs 16; the search must reach the optimum 0.
    #[test]
    fn a_swapped_team_is_put_right() {
        let q = DMatrix::from_row_slice(4, 2, &[1.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 1.0]);
        let y = DMatrix::from_row_slice(2, 2, &[2.0, 0.0, 0.0, 2.0]);
        let w = DMatrix::from_element(2, 2, 1.0);
        let p = Problem::new(&q, vec![1; 4], true, None, &y, &w).unwrap();
        let mut x = vec![0, 0, 1, 1, 1, 1, 0, 0];
        assert_eq!(p.objective(&round::to_matrix(&p, &x)), 16.0);
        let far = Deadline::after(Duration::from_secs(10));
        let out = improve(&p, &mut x, &far, None, 1);
        assert_eq!(x, vec![1, 1, 0, 0, 0, 0, 1, 1]);
        assert_eq!(p.objective(&round::to_matrix(&p, &x)), 0.0);
        assert!(out.improved >= 1 && out.exhausted, "{out:?}");
    }

    /// The part's objective is the cost of its tasks in the whole problem, by hand: one
    /// task of target [3, 1] (weights [1, 2]), robots [1, 0] (a = 2) and [0, 1] (a = 1),
    /// x = [2, 0]. Freeing only species 1: the target left is [3 − 2, 1 − 0] = [1, 1]
    /// with robot [0, 1] (a = 1), sizes shifted by the 2 fixed agents; cost at x_1 = 0:
    /// 1·1² + 2·1² = 3 = the whole task's cost (1·(3−2)² + 2·1²).
    #[test]
    fn a_part_costs_what_its_tasks_cost() {
        let q = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 1.0]);
        let y = DMatrix::from_row_slice(1, 2, &[3.0, 1.0]);
        let w = DMatrix::from_row_slice(1, 2, &[1.0, 2.0]);
        let p = Problem::new(&q, vec![2, 1], false, Some(vec![(1, 3)]), &y, &w).unwrap();
        let mut x = vec![2, 0];
        let st = State::new(&p, &mut x);
        let (part, cur) = st.part(&[0], &[1]).unwrap();
        assert_eq!(cur, DMatrix::from_element(1, 1, 0));
        assert_eq!(part.available, vec![1]);
        assert_eq!(part.task_size, vec![(0, 1)]);
        assert_eq!(part.target(0), &[1.0, 1.0]);
        assert!((part.objective(&cur) - 3.0).abs() < 1e-12);
        assert!((st.cost[0] - 3.0).abs() < 1e-12);
        // Adding the robot: target [1, 1] against [0, 1] costs 1, as the whole task does.
        let one = DMatrix::from_element(1, 1, 1);
        assert!((part.objective(&one) - 1.0).abs() < 1e-12);
    }

    /// On random individual-robot fleets the search never makes a team worse or
    /// infeasible, and it stops once the stop flag is set.
    #[test]
    fn random_fleets_stay_feasible_and_never_worsen() {
        let mut rng = StdRng::seed_from_u64(3);
        for _ in 0..5 {
            let (m_n, s_n, u_n) = (4, 20, 3);
            let q = DMatrix::from_fn(s_n, u_n, |_, _| rng.random_range(0.0..5.0));
            let y = DMatrix::from_fn(m_n, u_n, |_, _| rng.random_range(2.0..12.0));
            let w = DMatrix::from_fn(m_n, u_n, |_, _| rng.random_range(0.1..1.0));
            let p = Problem::new(&q, vec![1; s_n], false, Some(vec![(1, 6); m_n]), &y, &w)
                .unwrap();
            let mut x = round::construct(&p, &Deadline::after(Duration::ZERO)).unwrap();
            let before = p.objective(&round::to_matrix(&p, &x));
            improve(&p, &mut x, &Deadline::after(Duration::from_millis(200)), None, 9);
            let team = round::to_matrix(&p, &x);
            assert!(p.is_feasible(&team));
            assert!(p.objective(&team) <= before + 1e-9);
        }
        let stop = Cancel::new();
        stop.cancel();
        let q = DMatrix::from_element(3, 1, 1.0);
        let y = DMatrix::from_element(2, 1, 1.0);
        let w = DMatrix::from_element(2, 1, 1.0);
        let p = Problem::new(&q, vec![1; 3], false, None, &y, &w).unwrap();
        let mut x = vec![0; 6];
        let far = Deadline::after(Duration::from_secs(10));
        assert_eq!(improve(&p, &mut x, &far, Some(&stop), 1).tried, 0);
    }
}
