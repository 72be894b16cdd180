//! The oracle: for one demonstration and one point θ, the team the allocator finds best
//! under `f_θ`, the demonstration's suboptimality under θ and a certified bound on it.

use super::theta::{AllocationTerms, Scaling, Theta};
use crate::allocate::{self, Options, Problem};
use crate::demo::Demonstration;
use crate::error::Result;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use std::time::Duration;

/// The task sizes the expert allocated under.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskSizes {
    /// Any number of agents per task (the default).
    #[default]
    Free,
    /// Each task gets exactly as many agents as in the demonstration (line-ups of fixed
    /// shape, such as the FIFA study's 1/4/4/2).
    AsDemonstrated,
    /// The same `(lo, hi)` per task for every demonstration.
    Fixed(Vec<(u32, u32)>),
}

/// The feasible set the expert chose from, which the oracle searches too. The agents
/// available are the demonstration's `available` where it has them, else the agents it
/// used (column sums of `X`).
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Constraints {
    /// Every available agent is assigned (default false).
    #[serde(default)]
    pub assign_all: bool,
    /// Task sizes (default free).
    #[serde(default)]
    pub task_sizes: TaskSizes,
}

/// How the oracle solves.
#[derive(Debug, Clone, PartialEq)]
pub struct OracleOptions {
    /// Exact (branch and bound, default) or the fast mode (rounding and local search).
    pub exact: bool,
    /// Time limit of one solve (default 1 s).
    pub time_limit: Duration,
    /// Absolute optimality tolerance of each solve, in the units of `f_θ` (default
    /// 0: the allocator's own relative gap of 1e-9). With τ > 0 a solve stops once its
    /// team is proven within τ of the minimum, so each loss term is known to within τ
    /// (the certificate `loss_bound` still bounds the true loss); flat objectives (weights
    /// near the floor on most traits) otherwise grow large search trees for differences
    /// far below what the loss resolves.
    pub tolerance: f64,
    /// The margin γ ≥ 0 of a structured hinge, in the units of `f_θ` (default 0: the
    /// plain suboptimality). With γ > 0 the oracle minimises the loss-augmented
    /// `f_θ(X) − γ·Δ(X, X_i)`, where `Δ = ½ Σ_ms |X_ms − X_i,ms|` counts the agents placed
    /// elsewhere than in the demonstration, so a demonstration's loss term becomes
    /// `f_θ(X_i) − min_X [f_θ(X) − γΔ(X, X_i)] ≥ 0`: zero only when the demonstration
    /// beats every other team by γ per agent moved. Needs individual agents (`a_s ≤ 1`,
    /// where Δ is linear in X): each species gets one more trait, its unit vector, with
    /// weight `k·γ` and target `(3/2 − X_i,ms)/2` per task, whose squared term is
    /// `const + k·γ·(X_i,ms − ½)·x_ms` for binary x (`k` the allocation terms' scale), so
    /// the allocator solves the augmented problem exactly.
    pub margin: f64,
}

impl OracleOptions {
    /// The exact oracle, or the fast mode when `fast`, with a time limit of `time_limit_ms`
    /// per solve (how the learners' settings name it).
    pub fn new(fast: bool, time_limit_ms: u64) -> OracleOptions {
        OracleOptions {
            exact: !fast,
            time_limit: Duration::from_millis(time_limit_ms),
            tolerance: 0.0,
            margin: 0.0,
        }
    }

    /// The same with an absolute tolerance τ (see [`OracleOptions::tolerance`]).
    pub fn with_tolerance(mut self, tolerance: f64) -> OracleOptions {
        self.tolerance = tolerance;
        self
    }

    /// The same with the margin γ of a structured hinge (see [`OracleOptions::margin`]).
    pub fn with_margin(mut self, margin: f64) -> OracleOptions {
        self.margin = margin;
        self
    }
}

impl Default for OracleOptions {
    fn default() -> Self {
        OracleOptions {
            exact: true,
            time_limit: Duration::from_secs(1),
            tolerance: 0.0,
            margin: 0.0,
        }
    }
}

/// Most teams a demonstration keeps from earlier oracle answers ([`Prepared`]'s pool).
pub(crate) const POOL_SIZE: usize = 8;

/// A team found by the oracle for one demonstration, with its features.
#[derive(Debug, Clone)]
struct Candidate {
    x: DMatrix<u32>,
    z: Vec<f64>,
    /// Δ(x, X_i): agents placed elsewhere than in the demonstration.
    moved: f64,
}

impl Candidate {
    /// `f_θ − γΔ` of this team.
    fn value(&self, theta: &Theta, margin: f64) -> f64 {
        theta.value(&self.z) - margin * self.moved
    }
}

/// `Δ(x, d) = ½ Σ |x − d|`: the agents team `x` places elsewhere than team `d`.
pub(crate) fn moved(x: &DMatrix<u32>, d: &DMatrix<u32>) -> f64 {
    0.5 * x
        .iter()
        .zip(d.iter())
        .map(|(&a, &b)| a.abs_diff(b) as f64)
        .sum::<f64>()
}

/// A demonstration made ready for the oracle: its team, feasible set and features, and a
/// pool of the teams earlier oracle answers found for it.
///
/// The pool (at most [`POOL_SIZE`] teams; when full, the one worst under the θ of the
/// latest answer leaves) serves twice: the best of it and the demonstration under the new
/// θ is handed to the allocator as its incumbent (a warm start: the branch and bound
/// prunes against it from the first node) and is itself a candidate of the minimum; and
/// [`Prepared::ask_pool`] answers from it alone, without solving.
#[derive(Debug, Clone)]
pub(crate) struct Prepared {
    q: DMatrix<f64>,
    available: Vec<u32>,
    assign_all: bool,
    task_size: Option<Vec<(u32, u32)>>,
    /// The demonstrated team.
    x: DMatrix<u32>,
    /// z of the demonstration.
    pub z: Vec<f64>,
    pool: Vec<Candidate>,
}

/// One oracle answer at θ.
#[derive(Debug, Clone)]
pub(crate) struct Answer {
    /// `f_θ(X_i)`.
    pub demo: f64,
    /// `f_θ` of the best team found (≤ `demo`: the demonstration itself is a candidate).
    pub best: f64,
    /// A proven lower bound on `min_X f_θ(X)` (≤ `best`); `best` itself for an answer
    /// from the pool, which proves nothing.
    pub lower: f64,
    /// z of the best team found.
    pub z_best: Vec<f64>,
    /// Whether the solve proved its team optimal (false for an answer from the pool).
    pub optimal: bool,
}

/// The feasible set of a demonstration under `c`: the agents available (the
/// demonstration's `available`, else the agents it used) and the task sizes.
pub(crate) fn feasible_set(
    d: &Demonstration,
    c: &Constraints,
) -> (Vec<u32>, Option<Vec<(u32, u32)>>) {
    let available = match d.available() {
        Some(a) => a.to_vec(),
        None => (0..d.species())
            .map(|s| d.x().column(s).iter().sum())
            .collect(),
    };
    let task_size = match &c.task_sizes {
        TaskSizes::Free => None,
        TaskSizes::AsDemonstrated => Some(
            (0..d.tasks())
                .map(|m| {
                    let n: u32 = d.x().row(m).iter().sum();
                    (n, n)
                })
                .collect(),
        ),
        TaskSizes::Fixed(v) => Some(v.clone()),
    };
    (available, task_size)
}

impl Prepared {
    /// The allocation problem of this demonstration's team and feasible set under the
    /// allocation terms of a point θ (no margin).
    pub(crate) fn problem(&self, terms: &AllocationTerms) -> Result<Problem> {
        Problem::new(
            &self.q,
            self.available.clone(),
            self.assign_all,
            self.task_size.clone(),
            &terms.target,
            &terms.weights,
        )
    }

    /// The loss-augmented problem under margin γ (see [`OracleOptions::margin`]) and the
    /// constant its objective adds to `scale·(f_θ − γΔ + offset)`.
    fn augmented(&self, terms: &AllocationTerms, margin: f64) -> Result<(Problem, f64)> {
        if self.available.iter().any(|&a| a > 1) {
            return Err(crate::error::Error::Invalid(
                "a margin needs individual agents (every species available at most once)".into(),
            ));
        }
        let (s_n, u_n) = self.q.shape();
        let m_n = terms.target.nrows();
        let q = DMatrix::from_fn(s_n, u_n + s_n, |s, u| {
            if u < u_n {
                self.q[(s, u)]
            } else {
                (u - u_n == s) as u8 as f64
            }
        });
        let omega = terms.scale * margin;
        let mark = |m: usize, s: usize| (1.5 - self.x[(m, s)].min(1) as f64) / 2.0;
        let target = DMatrix::from_fn(m_n, u_n + s_n, |m, u| {
            if u < u_n {
                terms.target[(m, u)]
            } else {
                mark(m, u - u_n)
            }
        });
        let weights = DMatrix::from_fn(m_n, u_n + s_n, |m, u| {
            if u < u_n {
                terms.weights[(m, u)]
            } else {
                omega
            }
        });
        // Σ_ms ω(t_ms − x_ms)² = Σ ω t² + ω Σ (X_i − ½) x = Σ ω t² + ω(n_i/2 − Δ) for binary
        // x, with n_i the agents the demonstration placed.
        let placed: f64 = self.x.iter().map(|&v| v as f64).sum();
        let mut constant = omega * placed / 2.0;
        for m in 0..m_n {
            for s in 0..s_n {
                constant += omega * mark(m, s).powi(2);
            }
        }
        let p = Problem::new(
            &q,
            self.available.clone(),
            self.assign_all,
            self.task_size.clone(),
            &target,
            &weights,
        )?;
        Ok((p, constant))
    }

    pub fn new(d: &Demonstration, scaling: &Scaling, c: &Constraints) -> Prepared {
        let (available, task_size) = feasible_set(d, c);
        let mut z = Vec::new();
        scaling.features(&d.aggregation(), &mut z);
        Prepared {
            q: d.q().clone(),
            available,
            assign_all: c.assign_all,
            task_size,
            x: d.x().clone(),
            z,
            pool: Vec::new(),
        }
    }

    /// The best of the demonstration and the pool under θ with margin γ (`f_θ − γΔ`): its
    /// value, features and team.
    fn best_known(&self, theta: &Theta, margin: f64) -> (f64, &[f64], &DMatrix<u32>) {
        let mut best = (theta.value(&self.z), self.z.as_slice(), &self.x);
        for c in &self.pool {
            let v = c.value(theta, margin);
            if v < best.0 {
                best = (v, &c.z, &c.x);
            }
        }
        best
    }

    /// Answer from the pool alone at θ (no solve): the best of the demonstration and the
    /// teams found before. Its `best` is at least the true minimum, so the loss it gives
    /// is at most the true loss (a cutting-plane model of it).
    pub fn ask_pool(&self, theta: &Theta, margin: f64) -> Answer {
        let (best, z, _) = self.best_known(theta, margin);
        Answer {
            demo: theta.value(&self.z),
            best,
            lower: best,
            z_best: z.to_vec(),
            optimal: false,
        }
    }

    /// Ask the oracle at θ (whose allocation terms are `terms`), warm-started from the
    /// best known team; the allocator's team joins the pool.
    pub fn ask(
        &mut self,
        theta: &Theta,
        terms: &AllocationTerms,
        scaling: &Scaling,
        opts: &OracleOptions,
    ) -> Result<Answer> {
        let margin = opts.margin;
        let (p, augmented) = if margin > 0.0 {
            self.augmented(terms, margin)?
        } else {
            (self.problem(terms)?, 0.0)
        };
        let (known, known_z, known_x) = self.best_known(theta, margin);
        let (known_z, known_x) = (known_z.to_vec(), known_x.clone());
        // The allocator's objective is `scale·(f_θ − γΔ + offset) + augmented` and its gap
        // relative to the incumbent: a relative gap of τ/(that at the incumbent, over the
        // scale) is at most τ in f_θ.
        let default_gap = Options::default().gap;
        let gap = match known + terms.offset + augmented / terms.scale {
            d if opts.tolerance > 0.0 && d > 0.0 => (opts.tolerance / d).max(default_gap),
            _ => default_gap,
        };
        let sol = allocate::solve(
            &p,
            &Options {
                exact: opts.exact,
                time_limit: opts.time_limit,
                gap,
                incumbent: Some(known_x),
                ..Options::default()
            },
        )?;
        let y = sol.x.map(|v| v as f64) * &self.q;
        let mut z = Vec::with_capacity(self.z.len());
        scaling.features(&y, &mut z);
        let moved_now = moved(&sol.x, &self.x);
        let found = theta.value(&z) - margin * moved_now;
        let demo = theta.value(&self.z);
        if !self.pool.iter().any(|c| c.x == sol.x) && sol.x != self.x {
            if self.pool.len() >= POOL_SIZE {
                let worst = (0..self.pool.len())
                    .max_by(|&a, &b| {
                        let v = |c: &Candidate| c.value(theta, margin);
                        v(&self.pool[a]).total_cmp(&v(&self.pool[b]))
                    })
                    .expect("the pool is full");
                self.pool.swap_remove(worst);
            }
            self.pool.push(Candidate {
                x: sol.x.clone(),
                z: z.clone(),
                moved: moved_now,
            });
        }
        let (best, z_best) = if found < known {
            (found, z)
        } else {
            (known, known_z)
        };
        let lower = ((sol.lower_bound - augmented) / terms.scale - terms.offset).min(best);
        Ok(Answer {
            demo,
            best,
            lower,
            z_best,
            optimal: sol.optimal,
        })
    }
}
