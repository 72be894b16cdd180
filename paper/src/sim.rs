//! The expert simulator of the paper's numerical study: random heterogeneous teams, and a
//! hidden expert who allocates each of them optimally under preferences (`Y*`, `W*`) that
//! the learner must infer.
//!
//! Conventions (all deterministic for a seed):
//!
//! * **Teams.** Each entry `Q[s][u]` of a team's species-trait matrix is drawn independently
//!   as `μ[s][u] + σ[s][u]·z` with `z` standard normal, then **truncated at 0**: a negative
//!   draw is clamped to 0 (not redrawn), so teams are always valid (`Q ≥ 0`). Entries are
//!   drawn row-major (species by species, traits within a species). With the paper's
//!   setup the chance of a clamp is below 10⁻⁶ per entry, so the team mean is μ.
//! * **Expert.** The expert allocates a team by solving the allocation problem
//!   ([`muster::allocate`]) *exactly* (branch and bound, [`Options::default`]) with the
//!   hidden target `Y*` and weights `W*`, `assign_all = false` (agents may stay idle) and
//!   no task sizes. The default solve has a one-second time limit; a 3-task, 3-species
//!   problem closes its gap in about a millisecond, but should the limit ever be hit the
//!   best allocation found is used (and a warning logged), which would make that one
//!   demonstration depend on timing.
//! * **Target.** `Y*` must be a target the teams can actually approach, so it is taken as
//!   the mean trait aggregation of random feasible allocations of random teams
//!   ([`reachable_target`], muster's own construction; the authors' differs, see
//!   [`AuthorsStudy`]): [`TARGET_DRAWS`] = 200 draws from one
//!   `StdRng` seeded with the target seed (default [`TARGET_SEED`]); each draw is a team
//!   (as above) followed by a random allocation in which every available agent
//!   independently goes to one of the M tasks or stays unassigned, uniformly over the
//!   M + 1 outcomes. `Y*` is the mean of the 200 `Y = X Q`. With the paper's setup every
//!   cell of `Y*` is about `15/4 · 35 = 131.25`.
//! * **Weights.** `W*` comes from a [`Scenario`]: one row of trait weights applied to every
//!   task, or a full M×U matrix (`equal_perm` is the authors' per-task setting).
//! * **Objective.** The expert minimises [`Expert::objective`]: the squared weighted
//!   mismatch (the paper's text, the default) or the sum of per-task weighted norms (the
//!   authors' code, used by [`AuthorsStudy`]).
//! * **Seeding.** [`Expert::demonstrations`] uses one `StdRng` seeded with the given seed
//!   for the whole stream: demonstration `i` consumes the team draws after those of
//!   demonstrations `0..i` (the allocation itself is deterministic and uses no
//!   randomness). The same seed gives the same stream on every run (the teams are
//!   portable; the allocations could in principle differ across platforms only through
//!   floating-point ties in the solver); `StdRng`'s algorithm may change between major
//!   versions of `rand`.

use muster::allocate::{self, Objective, Options, Problem};
use muster::demo::Demonstration;
use muster::error::{Error, Result};
use muster::matrix;
use nalgebra::DMatrix;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use std::fmt;
use std::str::FromStr;

/// Number of random team-and-allocation draws averaged into `Y*` by [`reachable_target`].
pub const TARGET_DRAWS: usize = 200;

/// The default seed of [`reachable_target`], used by [`Expert::paper`].
pub const TARGET_SEED: u64 = 0;

/// The population of teams: entrywise normal species-trait matrices and the agents
/// available per species.
#[derive(Debug, Clone, PartialEq)]
pub struct Setup {
    /// Mean of `Q`, S×U (rows species, columns traits).
    pub mu: DMatrix<f64>,
    /// Standard deviation of `Q`, S×U, each ≥ 0.
    pub sigma: DMatrix<f64>,
    /// Agents available per species (S entries).
    pub available: Vec<u32>,
    /// Number of tasks M.
    pub tasks: usize,
}

impl Setup {
    /// The paper's setup: 3 tasks, 3 species, 3 traits, 15 agents per species,
    /// `μ = [[10,5,20],[5,20,10],[20,10,5]]`, `σ = [[2,1,3],[1,3,2],[3,2,1]]`.
    pub fn paper() -> Setup {
        let mu =
            DMatrix::from_row_slice(3, 3, &[10.0, 5.0, 20.0, 5.0, 20.0, 10.0, 20.0, 10.0, 5.0]);
        let sigma = DMatrix::from_row_slice(3, 3, &[2.0, 1.0, 3.0, 1.0, 3.0, 2.0, 3.0, 2.0, 1.0]);
        Setup {
            mu,
            sigma,
            available: vec![15; 3],
            tasks: 3,
        }
    }

    /// The setup of the authors' published code: as [`Setup::paper`] but
    /// `σ = [[2,1,3],[1,3,2],[3,2,2]]` (one entry differs from the paper's text).
    pub fn authors() -> Setup {
        let mut s = Setup::paper();
        s.sigma[(2, 2)] = 2.0;
        s
    }

    /// Build and validate a setup.
    pub fn new(
        mu: DMatrix<f64>,
        sigma: DMatrix<f64>,
        available: Vec<u32>,
        tasks: usize,
    ) -> Result<Setup> {
        let s = Setup {
            mu,
            sigma,
            available,
            tasks,
        };
        s.validate()?;
        Ok(s)
    }

    /// Check shapes and values: at least one task, species and trait; μ finite, σ finite
    /// and ≥ 0 and of μ's shape; one availability per species.
    pub fn validate(&self) -> Result<()> {
        let (s_n, u_n) = self.mu.shape();
        if self.tasks == 0 || s_n == 0 || u_n == 0 {
            return Err(Error::Invalid(
                "the setup needs at least one task, one species and one trait".into(),
            ));
        }
        if let Some(v) = self.mu.iter().find(|v| !v.is_finite()) {
            return Err(Error::Invalid(format!("mu has a non-finite entry ({v})")));
        }
        matrix::check_shape("sigma", &self.sigma, s_n, u_n)?;
        matrix::check_nonneg_finite("sigma", &self.sigma)?;
        if self.available.len() != s_n {
            return Err(Error::Dimension(format!(
                "available has {} entries but mu has {s_n} species",
                self.available.len()
            )));
        }
        Ok(())
    }

    /// Number of species S.
    pub fn species(&self) -> usize {
        self.mu.nrows()
    }

    /// Number of traits U.
    pub fn traits(&self) -> usize {
        self.mu.ncols()
    }

    /// Draw one team `Q` (S×U): `μ + σ·z` entrywise, `z` standard normal, drawn row-major,
    /// negative values clamped to 0.
    pub fn draw_team<R: Rng + ?Sized>(&self, rng: &mut R) -> DMatrix<f64> {
        let (s_n, u_n) = self.mu.shape();
        let mut q = DMatrix::zeros(s_n, u_n);
        for s in 0..s_n {
            for u in 0..u_n {
                let z: f64 = rng.sample(StandardNormal);
                q[(s, u)] = (self.mu[(s, u)] + self.sigma[(s, u)] * z).max(0.0);
            }
        }
        q
    }

    /// Draw a random feasible allocation `X` (M×S): each available agent of each species
    /// (species by species) goes to one of the M tasks or stays unassigned, uniformly over
    /// the M + 1 outcomes.
    pub fn random_allocation<R: Rng + ?Sized>(&self, rng: &mut R) -> DMatrix<u32> {
        let m_n = self.tasks;
        let mut x = DMatrix::zeros(m_n, self.species());
        for (s, &a) in self.available.iter().enumerate() {
            for _ in 0..a {
                let k = rng.random_range(0..=m_n);
                if k < m_n {
                    x[(k, s)] += 1;
                }
            }
        }
        x
    }
}

impl Setup {
    /// A random allocation that uses the whole supply, as in the authors' code: every
    /// available agent of each species (species by species) goes to one of the M tasks,
    /// uniformly; the whole allocation is redrawn while some task gets no agent (when there
    /// are fewer agents than tasks, an empty task is accepted).
    pub fn full_allocation<R: Rng + ?Sized>(&self, rng: &mut R) -> DMatrix<u32> {
        let m_n = self.tasks;
        let total: u64 = self.available.iter().map(|&a| a as u64).sum();
        loop {
            let mut x = DMatrix::zeros(m_n, self.species());
            for (s, &a) in self.available.iter().enumerate() {
                for _ in 0..a {
                    x[(rng.random_range(0..m_n), s)] += 1;
                }
            }
            let empty = (0..m_n).any(|m| x.row(m).iter().all(|&v| v == 0));
            if !empty || total < m_n as u64 {
                return x;
            }
        }
    }
}

/// A target the teams can approach: the mean aggregation `Y = X Q` (M×U) over
/// [`TARGET_DRAWS`] draws, each a team from [`Setup::draw_team`] followed by an allocation
/// from [`Setup::random_allocation`], all from one `StdRng` seeded with `seed`.
pub fn reachable_target(setup: &Setup, seed: u64) -> DMatrix<f64> {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut sum = DMatrix::zeros(setup.tasks, setup.traits());
    for _ in 0..TARGET_DRAWS {
        let q = setup.draw_team(&mut rng);
        let x = setup.random_allocation(&mut rng);
        sum += x.map(|v| v as f64) * q;
    }
    sum / TARGET_DRAWS as f64
}

/// The expert's hidden trait weights `W*`.
#[derive(Debug, Clone, PartialEq)]
pub enum Scenario {
    /// Only the second trait matters: `[0, 1, 0]` for every task.
    Single,
    /// Distinct weights: `[0.6, 0.3, 0.1]` for every task.
    Unique,
    /// One dominant trait, the others tied: `[0.8, 0.1, 0.1]` for every task.
    Equal,
    /// Close weights: `[0.5, 0.3, 0.2]` for every task.
    Close,
    /// The authors' shipped per-task setting: a dominant trait that differs per task,
    /// `[[0.1, 0.8, 0.1], [0.8, 0.1, 0.1], [0.1, 0.1, 0.8]]`.
    EqualPerm,
    /// User-given weights: one row (applied to every task) or one row per task.
    Custom(Vec<Vec<f64>>),
}

impl Scenario {
    /// The named scenarios, in the paper's order.
    pub const NAMED: [&'static str; 5] = ["single", "unique", "equal", "close", "equal_perm"];

    /// The weight rows for `tasks` tasks: a named scenario's row repeated (`equal_perm`'s
    /// three rows cycled); a custom
    /// scenario's single row repeated, or its rows as given (unchecked; see
    /// [`Scenario::weight_matrix`]).
    pub fn weights(&self, tasks: usize) -> Vec<Vec<f64>> {
        let row: Vec<f64> = match self {
            Scenario::Single => vec![0.0, 1.0, 0.0],
            Scenario::Unique => vec![0.6, 0.3, 0.1],
            Scenario::Equal => vec![0.8, 0.1, 0.1],
            Scenario::Close => vec![0.5, 0.3, 0.2],
            Scenario::EqualPerm => {
                let rows = [[0.1, 0.8, 0.1], [0.8, 0.1, 0.1], [0.1, 0.1, 0.8]];
                return (0..tasks).map(|m| rows[m % 3].to_vec()).collect();
            }
            Scenario::Custom(rows) if rows.len() == 1 => rows[0].clone(),
            Scenario::Custom(rows) => return rows.clone(),
        };
        vec![row; tasks]
    }

    /// The weights as a validated M×U matrix (finite, ≥ 0).
    pub fn weight_matrix(&self, tasks: usize, traits: usize) -> Result<DMatrix<f64>> {
        let w = matrix::from_rows("weights", &self.weights(tasks))?;
        matrix::check_shape("weights", &w, tasks, traits)?;
        matrix::check_nonneg_finite("weights", &w)?;
        Ok(w)
    }
}

impl fmt::Display for Scenario {
    /// The scenario's name, or a custom scenario's rows as JSON (parseable by `FromStr`).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Scenario::Single => f.write_str("single"),
            Scenario::Unique => f.write_str("unique"),
            Scenario::Equal => f.write_str("equal"),
            Scenario::Close => f.write_str("close"),
            Scenario::EqualPerm => f.write_str("equal_perm"),
            Scenario::Custom(rows) => {
                f.write_str(&serde_json::to_string(rows).map_err(|_| fmt::Error)?)
            }
        }
    }
}

impl FromStr for Scenario {
    type Err = Error;

    /// A name (`single`, `unique`, `equal`, `close`, `equal_perm`, case-insensitive) or
    /// custom weights as
    /// JSON: one row (`[0.5, 0.3, 0.2]`) or one row per task (`[[...], [...], [...]]`).
    fn from_str(s: &str) -> Result<Scenario> {
        let t = s.trim();
        match t.to_ascii_lowercase().as_str() {
            "single" => return Ok(Scenario::Single),
            "unique" => return Ok(Scenario::Unique),
            "equal" => return Ok(Scenario::Equal),
            "close" => return Ok(Scenario::Close),
            "equal_perm" => return Ok(Scenario::EqualPerm),
            _ => {}
        }
        if t.starts_with('[') {
            let rows = serde_json::from_str::<Vec<Vec<f64>>>(t)
                .or_else(|_| serde_json::from_str::<Vec<f64>>(t).map(|r| vec![r]))
                .map_err(|e| Error::Invalid(format!("custom weights {t:?}: {e}")))?;
            let w = matrix::from_rows("weights", &rows)?;
            matrix::check_nonneg_finite("weights", &w)?;
            return Ok(Scenario::Custom(rows));
        }
        Err(Error::Invalid(format!(
            "unknown scenario {t:?} (expected single, unique, equal, close, equal_perm or a JSON weight matrix)"
        )))
    }
}

/// A simulated expert: allocates every team optimally for its hidden `Y*` and `W*`.
#[derive(Debug, Clone, PartialEq)]
pub struct Expert {
    /// Hidden target `Y*`, M×U.
    pub y_star: DMatrix<f64>,
    /// Hidden weights `W*`, M×U.
    pub weights: DMatrix<f64>,
    /// The teams the expert is shown.
    pub setup: Setup,
    /// What the expert minimises (default: the squared weighted mismatch).
    pub objective: Objective,
}

impl Expert {
    /// An expert for `setup` with the scenario's weights and the target
    /// [`reachable_target`]`(setup, target_seed)`.
    pub fn new(setup: Setup, scenario: &Scenario, target_seed: u64) -> Result<Expert> {
        setup.validate()?;
        let weights = scenario.weight_matrix(setup.tasks, setup.traits())?;
        let y_star = reachable_target(&setup, target_seed);
        Ok(Expert {
            y_star,
            weights,
            setup,
            objective: Objective::Squared,
        })
    }

    /// The paper's expert: [`Setup::paper`], the scenario's weights, `Y*` from
    /// [`TARGET_SEED`].
    pub fn paper(scenario: &Scenario) -> Result<Expert> {
        Expert::new(Setup::paper(), scenario, TARGET_SEED)
    }

    /// An expert of the authors' setting, shown any team: [`Setup::authors`], the
    /// scenario's `W*`, the full-supply target `Y*` of [`AuthorsStudy::new`]'s pool for
    /// 1000 demonstrations (1500 teams) from `seed`, and the task-norm objective. Its
    /// preferences matter: the target asks for more than a team can give to every task.
    pub fn authors(scenario: &Scenario, seed: u64) -> Result<Expert> {
        Ok(AuthorsStudy::new(scenario, 1000, seed)?.expert)
    }

    /// The allocation problem the expert solves for team `q` (squared objective).
    pub fn problem(&self, q: &DMatrix<f64>) -> Result<Problem> {
        Problem::new(
            q,
            self.setup.available.clone(),
            false,
            None,
            &self.y_star,
            &self.weights,
        )
    }

    /// The expert's allocation of team `q` (exact solve of [`Expert::objective`]).
    pub fn allocate(&self, q: &DMatrix<f64>) -> Result<DMatrix<u32>> {
        let sol = allocate::solve_with(
            self.objective,
            q,
            self.setup.available.clone(),
            false,
            None,
            &self.y_star,
            &self.weights,
            &Options::default(),
        )?;
        if !sol.optimal {
            tracing::warn!(
                objective = sol.objective,
                lower_bound = sol.lower_bound,
                "expert allocation not proven optimal within the time limit"
            );
        }
        Ok(sol.x)
    }

    /// One demonstration: draw a team, allocate it, and record it with its availability.
    pub fn demonstrate<R: Rng + ?Sized>(&self, rng: &mut R) -> Result<Demonstration> {
        let q = self.setup.draw_team(rng);
        let x = self.allocate(&q)?;
        Demonstration::new(q, x, Some(self.setup.available.clone()))
    }

    /// `n` demonstrations from one `StdRng` seeded with `seed` (the same seed gives the
    /// same demonstrations).
    pub fn demonstrations(
        &self,
        n: usize,
        seed: u64,
    ) -> impl Iterator<Item = Result<Demonstration>> + '_ {
        let mut rng = StdRng::seed_from_u64(seed);
        (0..n).map(move |_| self.demonstrate(&mut rng))
    }
}

/// The authors' construction of the numerical study (their published code), for `n`
/// demonstrations:
///
/// * a pool of `P = n + ⌊n/2⌋` teams from [`Setup::authors`]; team `i` is drawn from its own
///   `StdRng` seeded with `team_seed(seed, i)`, so team `i` is the same whatever `n`;
/// * each pool team gets a random allocation using the whole supply
///   ([`Setup::full_allocation`], one `StdRng` for the pool seeded from `seed`);
///   `Y*` = mean of those `X⁰Q` (about 175 per cell: the team's whole supply);
/// * the `n` pool teams whose `X⁰Q` is nearest `Y*` (Frobenius; ties by index) are the
///   demonstration teams, allocated by an expert who minimises the sum of per-task
///   weighted norms ([`Objective::TaskNorms`]) with `W*` and `Y*`, at most 15 agents per
///   species, agents may stay idle;
/// * the test teams are the first pool teams (team 0, 1, ...), as in the authors' code
///   (some of them are also demonstration teams).
#[derive(Debug, Clone)]
pub struct AuthorsStudy {
    /// The expert (target `Y*` of the pool, task-norm objective).
    pub expert: Expert,
    /// Indices of the demonstration teams, nearest first.
    pub demo_teams: Vec<usize>,
    seed: u64,
}

impl AuthorsStudy {
    /// Build the pool for `n` demonstrations under `scenario`'s `W*`.
    pub fn new(scenario: &Scenario, n: usize, seed: u64) -> Result<AuthorsStudy> {
        let setup = Setup::authors();
        let weights = scenario.weight_matrix(setup.tasks, setup.traits())?;
        let pool = n + n / 2;
        if pool == 0 {
            return Err(Error::Invalid(
                "the authors' construction needs at least one demonstration".into(),
            ));
        }
        let mut rng = StdRng::seed_from_u64(seed ^ 0xa110_ca7e);
        let ys: Vec<DMatrix<f64>> = (0..pool)
            .map(|i| {
                let q = AuthorsStudy::draw(&setup, seed, i);
                setup.full_allocation(&mut rng).map(|v| v as f64) * q
            })
            .collect();
        let y_star = ys
            .iter()
            .fold(DMatrix::zeros(setup.tasks, setup.traits()), |acc, y| {
                acc + y
            })
            / pool as f64;
        let dist: Vec<f64> = ys.iter().map(|y| (y - &y_star).norm()).collect();
        let mut order: Vec<usize> = (0..pool).collect();
        order.sort_by(|&a, &b| dist[a].total_cmp(&dist[b]).then(a.cmp(&b)));
        order.truncate(n);
        Ok(AuthorsStudy {
            expert: Expert {
                y_star,
                weights,
                setup,
                objective: Objective::TaskNorms,
            },
            demo_teams: order,
            seed,
        })
    }

    fn draw(setup: &Setup, seed: u64, i: usize) -> DMatrix<f64> {
        let s = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ (i as u64);
        setup.draw_team(&mut StdRng::seed_from_u64(s))
    }

    /// Pool team `i` (also defined past the pool's end, by the same rule).
    pub fn team(&self, i: usize) -> DMatrix<f64> {
        AuthorsStudy::draw(&self.expert.setup, self.seed, i)
    }

    /// The demonstrations, nearest team first.
    pub fn demonstrations(&self) -> impl Iterator<Item = Result<Demonstration>> + '_ {
        self.demo_teams.iter().map(move |&i| {
            let q = self.team(i);
            let x = self.expert.allocate(&q)?;
            Demonstration::new(q, x, Some(self.expert.setup.available.clone()))
        })
    }

    /// The first `k` pool teams, the authors' test teams.
    pub fn test_teams(&self, k: usize) -> Vec<DMatrix<f64>> {
        (0..k).map(|i| self.team(i)).collect()
    }
}

/// Whether `learned` weights (one task's row) respect the order of the `truth` row: for
/// every pair of traits with `truth[a] > truth[b]`, `learned[a] > learned[b]`. Ties in the
/// truth put no constraint on the learned weights.
pub fn order_recovered(learned: &[f64], truth: &[f64]) -> bool {
    let n = learned.len().min(truth.len());
    (0..n).all(|a| (0..n).all(|b| truth[a] <= truth[b] || learned[a] > learned[b]))
}

/// [`order_recovered`] for every task: learned rows against the rows of `truth` (M×U).
pub fn tasks_ordered(learned: &[Vec<f64>], truth: &DMatrix<f64>) -> Vec<bool> {
    learned
        .iter()
        .enumerate()
        .map(|(m, row)| {
            let t: Vec<f64> = truth.row(m).iter().copied().collect();
            order_recovered(row, &t)
        })
        .collect()
}

/// The authors' ordering check for one task: the share of positions at which the
/// ascending argsort of `learned` equals that of `truth` (numpy's
/// `np.argsort(cur) == np.argsort(opt)`, elementwise; ties are broken by index, as numpy's
/// default sort does for short rows).
pub fn argsort_agreement(learned: &[f64], truth: &[f64]) -> f64 {
    let n = learned.len().min(truth.len());
    if n == 0 {
        return 1.0;
    }
    let argsort = |v: &[f64]| {
        let mut idx: Vec<usize> = (0..n).collect();
        idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]).then(a.cmp(&b)));
        idx
    };
    let (a, b) = (argsort(learned), argsort(truth));
    a.iter().zip(&b).filter(|(x, y)| x == y).count() as f64 / n as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn argsort_agreement_by_hand() {
        // truth [0.1, 0.8, 0.1] sorts to [0, 2, 1]; learned [0.21, 0.61, 0.18] to [2, 0, 1]:
        // only the last position agrees.
        assert!(
            (argsort_agreement(&[0.21, 0.61, 0.18], &[0.1, 0.8, 0.1]) - 1.0 / 3.0).abs() < 1e-12
        );
        assert_eq!(argsort_agreement(&[0.1, 0.9, 0.2], &[0.1, 0.8, 0.1]), 1.0);
        assert_eq!(
            argsort_agreement(&[3.0, 2.0, 1.0], &[1.0, 2.0, 3.0]),
            1.0 / 3.0
        );
    }

    #[test]
    fn full_allocations_use_every_agent_and_every_task() {
        let s = Setup::authors();
        let mut rng = StdRng::seed_from_u64(3);
        for _ in 0..100 {
            let x = s.full_allocation(&mut rng);
            for c in 0..3 {
                assert_eq!(x.column(c).sum(), 15);
            }
            for m in 0..3 {
                assert!(x.row(m).sum() > 0);
            }
        }
        assert_eq!(s.sigma[(2, 2)], 2.0);
        assert_eq!(Setup::paper().sigma[(2, 2)], 1.0);
    }

    #[test]
    fn scenario_names_round_trip() {
        for name in Scenario::NAMED {
            let s: Scenario = name.parse().unwrap();
            assert_eq!(s.to_string(), name);
            assert_eq!(s.weights(3).len(), 3);
        }
        let c: Scenario = "[0.2, 0.5, 0.3]".parse().unwrap();
        assert_eq!(c.weights(2), vec![vec![0.2, 0.5, 0.3]; 2]);
        let c2: Scenario = c.to_string().parse().unwrap();
        assert_eq!(c, c2);
        assert!("bogus".parse::<Scenario>().is_err());
        assert!("[[1, -1]]".parse::<Scenario>().is_err());
        assert!(Scenario::Custom(vec![vec![1.0; 3]; 2])
            .weight_matrix(3, 3)
            .is_err());
    }

    #[test]
    fn order_with_ties() {
        assert!(order_recovered(&[0.9, 0.2, 0.5], &[0.8, 0.1, 0.1]));
        assert!(!order_recovered(&[0.4, 0.5, 0.1], &[0.8, 0.1, 0.1]));
        assert!(order_recovered(&[0.6, 0.5, 0.4], &[0.6, 0.3, 0.1]));
        assert!(!order_recovered(&[0.6, 0.4, 0.5], &[0.6, 0.3, 0.1]));
    }

    #[test]
    fn random_allocations_are_feasible() {
        let s = Setup::paper();
        let mut rng = StdRng::seed_from_u64(1);
        for _ in 0..100 {
            let x = s.random_allocation(&mut rng);
            for c in 0..3 {
                assert!(x.column(c).sum() <= 15);
            }
        }
    }
}
