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
}

impl OracleOptions {
    /// The exact oracle, or the fast mode when `fast`, with a time limit of `time_limit_ms`
    /// per solve (how the learners' settings name it).
    pub fn new(fast: bool, time_limit_ms: u64) -> OracleOptions {
        OracleOptions {
            exact: !fast,
            time_limit: Duration::from_millis(time_limit_ms),
        }
    }
}

impl Default for OracleOptions {
    fn default() -> Self {
        OracleOptions {
            exact: true,
            time_limit: Duration::from_secs(1),
        }
    }
}

/// A demonstration made ready for the oracle: its team, feasible set and features.
#[derive(Debug, Clone)]
pub(crate) struct Prepared {
    q: DMatrix<f64>,
    available: Vec<u32>,
    assign_all: bool,
    task_size: Option<Vec<(u32, u32)>>,
    /// z of the demonstration.
    pub z: Vec<f64>,
    /// z of the last minimiser found (warm start: a candidate at the next θ).
    last: Option<Vec<f64>>,
}

/// One oracle answer at θ.
#[derive(Debug, Clone)]
pub(crate) struct Answer {
    /// `f_θ(X_i)`.
    pub demo: f64,
    /// `f_θ` of the best team found (≤ `demo`: the demonstration itself is a candidate).
    pub best: f64,
    /// A proven lower bound on `min_X f_θ(X)` (≤ `best`).
    pub lower: f64,
    /// z of the best team found.
    pub z_best: Vec<f64>,
    /// Whether the solve proved its team optimal.
    pub optimal: bool,
}

impl Prepared {
    pub fn new(d: &Demonstration, scaling: &Scaling, c: &Constraints) -> Prepared {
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
        let mut z = Vec::new();
        scaling.features(&d.aggregation(), &mut z);
        Prepared {
            q: d.q().clone(),
            available,
            assign_all: c.assign_all,
            task_size,
            z,
            last: None,
        }
    }

    /// Ask the oracle at θ (whose allocation terms are `terms`).
    pub fn ask(
        &mut self,
        theta: &Theta,
        terms: &AllocationTerms,
        scaling: &Scaling,
        opts: &OracleOptions,
    ) -> Result<Answer> {
        let p = Problem::new(
            &self.q,
            self.available.clone(),
            self.assign_all,
            self.task_size.clone(),
            &terms.target,
            &terms.weights,
        )?;
        let sol = allocate::solve(
            &p,
            &Options {
                exact: opts.exact,
                time_limit: opts.time_limit,
                ..Options::default()
            },
        )?;
        let y = sol.x.map(|v| v as f64) * &self.q;
        let mut z = Vec::with_capacity(self.z.len());
        scaling.features(&y, &mut z);
        let demo = theta.value(&self.z);
        let mut best = (theta.value(&z), z);
        if let Some(last) = &self.last {
            let v = theta.value(last);
            if v < best.0 {
                best = (v, last.clone());
            }
        }
        if demo <= best.0 {
            best = (demo, self.z.clone());
        }
        let lower = (sol.lower_bound / terms.scale - terms.offset).min(best.0);
        self.last = Some(best.1.clone());
        Ok(Answer {
            demo,
            best: best.0,
            lower,
            z_best: best.1,
            optimal: sol.optimal,
        })
    }
}
