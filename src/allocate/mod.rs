//! Integer team allocation: the argmin over integer `X ≥ 0` (M×S) of
//!
//! `f(X) = Σ_m Σ_u W[m][u] · (Ŷ*[m][u] − (XQ)[m][u])²`
//!
//! subject to availability (`Σ_m X[m][s] ≤ a_s`, or `= a_s` with `assign_all`) and task
//! sizes (`lo_m ≤ Σ_s X[m][s] ≤ hi_m`).
//!
//! Per task the objective is a convex quadratic `f_m(x) = xᵀH_m x − 2g_mᵀx + c_m` with
//! `H_m = Q diag(W_m) Qᵀ` (S×S), `g_m = Q diag(W_m) Ŷ*_m` and `c_m = Σ_u W_mu Ŷ*_mu²`;
//! only the availability constraints couple the tasks. The solver:
//!
//! 1. solves the continuous relaxation with clarabel ([`relax`]) for a fractional team and
//!    the prices `μ_s` of the availability constraints (skipped in exact mode when every
//!    task's box is small enough to enumerate: the prices then come from subgradient
//!    steps on the exactly solved integer subproblems);
//! 2. rounds the fractional team to an integer team that satisfies every constraint
//!    (flow-style repair) and improves it by local search (move and swap single agents)
//!    ([`round`]) — the fast mode stops here;
//! 3. runs branch and bound ([`bnb`]) whose node bounds are Lagrangian: with the prices μ
//!    fixed, the problem separates into one small QP per task, each solved by an
//!    accelerated projected gradient method and *certified* by a Frank-Wolfe duality
//!    bound ([`task_qp`]), so every bound is valid whatever the solver's accuracy, and a
//!    branch re-solves only the one task it touches.
//!
//! A second objective, the sum of per-task weighted Euclidean norms
//! `g(X) = Σ_m ‖diag(W_m)(Ŷ*_m − (XQ)_m)‖₂` (the paper's authors' formulation), is solved by
//! [`norms`] under the same constraints and the same [`Solution`] contract; [`Objective`]
//! names the two.
//!
//! The public surface: [`Team`], [`AllocationOptions`] and [`allocate_team`] (or
//! [`crate::Model::allocate`]) for an allocation as a request describes it;
//! [`Problem::builder`], [`solve`] and [`norms::solve`] for a problem given by its
//! matrices; [`Options`] and [`Cancel`] for how long and how hard; [`Relaxation`] to
//! replay a relaxation dumped by a failed solve.

// Index loops mirror the formulas (H[i·S + j], x[m·S + s]) throughout the solver.
#![allow(clippy::needless_range_loop)]

// The solver's parts are internal; the `internals` feature shows them (hidden from the
// documentation) to the workspace's benches, which time them one by one.
macro_rules! internal {
    ($($m:ident),* $(,)?) => {$(
        #[cfg(feature = "internals")]
        #[doc(hidden)]
        pub mod $m;
        #[cfg(not(feature = "internals"))]
        pub(crate) mod $m;
    )*};
}
internal!(
    bnb,
    cores,
    deadline,
    hessian,
    incumbent,
    neighbourhood,
    problem,
    relax,
    round,
    species_descent,
    task_qp,
    team,
    trait_dual
);
pub mod norms;

pub use cores::{CoreGuard, SpareCores};
#[cfg(feature = "internals")]
#[doc(hidden)]
pub use deadline::Deadline;
#[cfg(not(feature = "internals"))]
pub(crate) use deadline::Deadline;
pub use deadline::{Cancel, Options, DEFAULT_TIME_LIMIT_MS};
pub(crate) use hessian::TaskHessian;
use incumbent::SharedIncumbent;
pub use problem::{Problem, ProblemBuilder};
pub use relax::Relaxation;
pub use team::{allocate_team, top_k_traits, Allocation, AllocationOptions, Team};

use crate::error::{Error, Result};
use nalgebra::DMatrix;

/// What an allocation minimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum Objective {
    /// The paper's text: `Σ_m Σ_u W_mu (Ŷ*_mu − (XQ)_mu)²` (the default).
    #[default]
    Squared,
    /// The authors' code: `Σ_m ‖diag(W_m)(Ŷ*_m − (XQ)_m)‖₂`, a sum of per-task weighted
    /// Euclidean norms (weights inside the norm, so they act squared).
    TaskNorms,
}

impl std::str::FromStr for Objective {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "squared" => Ok(Objective::Squared),
            "task_norms" => Ok(Objective::TaskNorms),
            other => Err(Error::Invalid(format!(
                "unknown objective {other:?} (expected squared or task_norms)"
            ))),
        }
    }
}

impl std::fmt::Display for Objective {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Objective::Squared => "squared",
            Objective::TaskNorms => "task_norms",
        })
    }
}

/// Build and solve a problem under `objective`: [`Problem`] and [`solve`] for the squared
/// objective, the task-norm problem and its solver otherwise.
#[allow(clippy::too_many_arguments)]
pub(crate) fn solve_with(
    objective: Objective,
    q: &DMatrix<f64>,
    available: Vec<u32>,
    assign_all: bool,
    task_size: Option<Vec<(u32, u32)>>,
    y_star: &DMatrix<f64>,
    weights: &DMatrix<f64>,
    opts: &Options,
) -> Result<Solution> {
    match objective {
        Objective::Squared => {
            let p = Problem::new(q, available, assign_all, task_size, y_star, weights)?;
            solve(&p, opts)
        }
        Objective::TaskNorms => {
            let p = norms::NormProblem::new(q, available, assign_all, task_size, y_star, weights)?;
            norms::solve(&p, opts)
        }
    }
}

/// A branch-and-bound node with a lower bound on what its subtree can reach.
pub(crate) trait Bounded {
    fn bound(&self) -> f64;
}

/// A node in a `std::collections::BinaryHeap` (a max-heap) ordered so that the node of
/// lowest bound comes out first: the best-first search of both objectives.
pub(crate) struct LowestBoundFirst<T>(pub T);

impl<T: Bounded> PartialEq for LowestBoundFirst<T> {
    fn eq(&self, o: &Self) -> bool {
        self.0.bound() == o.0.bound()
    }
}
impl<T: Bounded> Eq for LowestBoundFirst<T> {}
impl<T: Bounded> PartialOrd for LowestBoundFirst<T> {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl<T: Bounded> Ord for LowestBoundFirst<T> {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        o.0.bound().total_cmp(&self.0.bound())
    }
}

/// An integer allocation and how good it is.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// Agents per task (rows) and species (columns), M×S.
    pub x: DMatrix<u32>,
    /// f(X) under the weights used.
    pub objective: f64,
    /// A proven lower bound on the optimum.
    pub lower_bound: f64,
    /// True when the gap closed (the allocation is optimal to the relative gap).
    pub optimal: bool,
    /// Branch-and-bound nodes explored (0 in the fast mode).
    pub nodes: u64,
    /// Work units spent, when the solve was metered ([`Options::work_limit`]).
    pub work: Option<u64>,
    /// Whether the time limit or a cancellation stopped a phase of the solve. A metered
    /// solve that did not time out gives the same answer on every run.
    pub timed_out: bool,
}

impl Solution {
    /// This solution with the spending and stop of the solve that `end` timed.
    fn timed_by(mut self, end: &Deadline) -> Solution {
        self.work = end.work_spent();
        self.timed_out = end.timed_out();
        self
    }
}

/// Shares of the time limit by the end of which each phase of [`solve`] stops.
const GREEDY_SHARE: f64 = 0.25;
const RELAXATION_SHARE: f64 = 0.35;
const LOCAL_SEARCH_SHARE: f64 = 0.7;

/// Largest relaxation (in cells M·S) solved by clarabel; larger ones are solved by
/// [`species_descent`]. Measured on the 2-core dev machine: M = 10, S = 50 (500 cells) takes
/// clarabel 0.1 s, M = 20, S = 50 takes 2 s and M = 20, S = 100 12 s, the time of a single
/// factorisation of its KKT system growing too fast for its own time limit (checked
/// between iterations) to hold.
pub const CLARABEL_MAX_CELLS: usize = 600;

/// Largest problem (in cells M·S) that goes on to branch and bound after the local
/// search; larger ones spend the rest of their time on the trait-space dual bound
/// ([`trait_dual`]), which costs O(M·S·U) a step where a node costs O(M·S·U) and more.
pub const BRANCH_MAX_CELLS: usize = 2000;

/// Nodes the branch and bound may take on a problem small enough to tabulate before the
/// table search takes over ([`norms::solve_squared`]).
pub const NODES_BEFORE_TABLES: u64 = 500;

/// Problems whose tables hold at most this many entries (teams over all tasks' boxes) go
/// to the table search at once. Measured on the 2-core dev machine (`bench allocate`,
/// medians): FIFA-like line-ups (726 entries) 0.27 ms on the tables against 0.92 ms by
/// branch and bound first; the paper's setting (3 × 4096 entries) 0.55 ms on the tables
/// against 0.047 ms by branch and bound, which proves most of its problems at the root.
pub const TABLES_FIRST_ENTRIES: u64 = 4096;

/// Solve a problem within `opts.time_limit` (counted from `opts.started`):
///
/// 1. a feasible team: [`Options::incumbent`] when given and feasible, else by
///    [`round::construct`] (greedy, first, so that there is always one to return; its
///    first pass runs whatever the time, later passes until 25 % of it);
/// 2. when the task boxes are too large to enumerate, the relaxation, within 35 % of the
///    limit: by clarabel up to [`CLARABEL_MAX_CELLS`] cells, else by block coordinate
///    descent over the species ([`species_descent`]) from the greedy team;
/// 3. rounding of the relaxed point, the better of it and the greedy team improved by
///    local search until 70 % of the limit;
/// 4. branch and bound (or, in the fast mode, the root bound only) until the gap closes
///    or the limit passes;
/// 5. when the task boxes are small enough to tabulate (at most 2^16 teams per task,
///    2^18 in all: the paper's setting, FIFA line-ups) and the branch and bound has not
///    proven its team within [`NODES_BEFORE_TABLES`] nodes, the depth-first search over
///    tabulated task costs with Lagrangian bounds ([`norms::solve_squared`]) from that
///    team (unless `opts.tabulate` is off). Tables of at most [`TABLES_FIRST_ENTRIES`]
///    entries are searched at once, before step 1.
///
/// Errors: [`Error::Infeasible`] when no team satisfies the constraints.
pub fn solve(p: &Problem, opts: &Options) -> Result<Solution> {
    let end = opts.deadline();
    Ok(solve_in(p, opts, &end, true)?.timed_by(&end))
}

/// [`solve`] without the neighbourhood search, until `end`: how that search solves its
/// parts.
pub(crate) fn solve_part(p: &Problem, opts: &Options, end: &Deadline) -> Result<Solution> {
    solve_in(p, opts, end, false)
}

fn solve_in(p: &Problem, opts: &Options, end: &Deadline, neighbourhoods: bool) -> Result<Solution> {
    // Small task boxes: straight to the table search when the tables are tiny (FIFA's
    // line-ups: 726 entries); otherwise the branch and bound first, within a node budget
    // (it proves most such problems in microseconds), then the table search from its team
    // when that did not suffice (flat objectives, with most weights near 0, grow its
    // trees to seconds).
    let entries =
        norms::table::entries(&p.available, &p.task_size).filter(|_| opts.exact && opts.tabulate);
    if entries.is_some_and(|n| n <= TABLES_FIRST_ENTRIES) {
        if let Some(sol) = norms::solve_squared_until(p, opts, end)? {
            return Ok(sol);
        }
    }
    let tabulable = entries.is_some();
    let (l, u) = round::root_bounds(p);
    // A feasible team given by the caller replaces the greedy one.
    let known = opts
        .incumbent
        .as_ref()
        .filter(|x| p.is_feasible(x))
        .map(|x| x.transpose().as_slice().to_vec()); // row-major, as the solver's teams
    if opts.incumbent.is_some() && known.is_none() {
        tracing::debug!("the given incumbent is infeasible for this problem; ignored");
    }
    let greedy = match known {
        Some(x) => x,
        None => round::construct(p, &end.share(GREEDY_SHARE))?,
    };
    let phase = |name: &str| log_phase(end, name);
    phase("greedy");
    // When every task's subproblem is solved exactly by enumeration, the exact search
    // gets its prices from subgradient steps on those integer subproblems, which is
    // cheaper than the relaxation and at least as tight; otherwise clarabel's relaxation
    // gives the prices and the point to round.
    let enumerable = opts.exact && task_qp::root_enumerable(p);
    let relaxed = if enumerable || end.passed() {
        None
    } else if p.tasks() * p.species() > CLARABEL_MAX_CELLS {
        let start: Vec<f64> = greedy.iter().map(|&v| v as f64).collect();
        Some(species_descent::solve(
            p,
            &start,
            &end.share(RELAXATION_SHARE),
        ))
    } else {
        match relax::solve(p, Some(end.share(RELAXATION_SHARE).left())) {
            Ok(r) => Some(r),
            Err(e) => {
                // The search below stays correct without the relaxation (prices μ = 0).
                // Running out of its share of the time is expected under a short limit.
                if matches!(
                    e,
                    Error::Solver {
                        stop: Some(crate::error::SolverStop::MaxTime),
                        ..
                    }
                ) {
                    end.note_timed_out();
                    tracing::debug!(error = %e, "relaxation out of time; continuing without prices");
                } else {
                    tracing::warn!(error = %e, "relaxation failed; continuing without prices");
                }
                None
            }
        }
    };
    phase("relaxation");
    if let Some(r) = &relaxed {
        tracing::debug!(objective = r.objective, "relaxed");
    }
    let prices = relaxed
        .as_ref()
        .map(|r| r.availability_duals.clone())
        .unwrap_or_else(|| vec![0.0; p.species()]);
    let mut x = greedy;
    if let Some(rx) = relaxed
        .as_ref()
        .and_then(|r| round::repair(p, &r.x, &l, &u))
    {
        let f = |x: &[u32]| p.objective(&round::to_matrix(p, x));
        if f(&rx) < f(&x) {
            x = rx;
        }
    }
    round::local_search(p, &mut x, &l, &u, &end.share(LOCAL_SEARCH_SHARE));
    phase("local search");
    let after = AfterLocalSearch {
        relaxed,
        prices,
        enumerable,
        tabulable,
    };
    let searched = neighbourhoods
        && opts.neighbourhoods
        && opts.exact
        && !tabulable
        && p.tasks() * p.species() >= NEIGHBOURHOOD_MIN_CELLS
        && !end.passed();
    if !searched {
        return after.bound(p, opts, (end, end), x, (u64::MAX, None));
    }
    // Metered solves stay on one thread: a portfolio's exchanges follow the clock.
    let helper = (opts.threads >= 2 && !end.metered())
        .then(|| {
            opts.cores
                .as_ref()
                .map_or(Some(None), |c| c.take().map(Some))
        })
        .flatten();
    match helper {
        Some(core) => after.search_beside(p, opts, end, x, core),
        None => after.search_between(p, opts, end, x),
    }
}

/// Problems of at least this many cells M·S that the tables do not solve get the
/// neighbourhood search ([`neighbourhood`]); smaller ones are proven by the branch and
/// bound within microseconds (the paper's setting: 12 cells).
pub const NEIGHBOURHOOD_MIN_CELLS: usize = 64;

/// Nodes the branch and bound takes, on one thread, before the neighbourhood search gets
/// its share of the time (most problems it can prove, it proves within them).
pub const NODES_BEFORE_NEIGHBOURHOODS: u64 = 1000;

/// The share of the time limit by which the neighbourhood search stops on one thread, so
/// that the branch and bound gets the rest with the better team.
const NEIGHBOURHOOD_SHARE: f64 = 0.85;

/// The share of the time limit by which the trait-space dual of a large problem stops on
/// one thread, so that the neighbourhood search gets the rest.
const DUAL_SHARE: f64 = 0.85;

/// Seed of the neighbourhood search's draws (fixed: the same problem, the same draws).
const NEIGHBOURHOOD_SEED: u64 = 0x6d75_7374_6572;

/// Log the end of a solve phase with the time since the solve's clock started.
fn log_phase(end: &Deadline, name: &str) {
    tracing::debug!(
        phase = name,
        elapsed_ms = end.elapsed().as_secs_f64() * 1e3,
        "solve phase done"
    );
}

/// What the phases after the local search need from the ones before.
struct AfterLocalSearch {
    relaxed: Option<relax::RelaxedSolution>,
    prices: Vec<f64>,
    enumerable: bool,
    tabulable: bool,
}

impl AfterLocalSearch {
    /// The bounds from team `x` (flat): the trait-space dual (until `dual_end` at the
    /// latest), then the branch and bound (at most `max_nodes` nodes, until `end`, trading
    /// incumbents with `shared` when given) and the tables, or the dual alone for large
    /// problems.
    fn bound(
        &self,
        p: &Problem,
        opts: &Options,
        (end, dual_end): (&Deadline, &Deadline),
        x: Vec<u32>,
        (max_nodes, shared): (u64, Option<&SharedIncumbent>),
    ) -> Result<Solution> {
        let phase = |name: &str| log_phase(end, name);
        let team = round::to_matrix(p, &x);
        // The trait-space dual: from the relaxed point and the incumbent, a bound in
        // O(M·S·U) per step (all the time left for large problems, a tenth otherwise).
        let incumbent = p.objective(&team);
        let cells = p.tasks() * p.species();
        let large = cells > BRANCH_MAX_CELLS;
        // Where clarabel solved the relaxation, its prices already give the branch and
        // bound's root the relaxation's value, which no multipliers can beat.
        let floor = if self.enumerable || cells <= CLARABEL_MAX_CELLS {
            0.0
        } else {
            let xf: Vec<f64> = x.iter().map(|&v| v as f64).collect();
            let mut points: Vec<&[f64]> = vec![&xf];
            if let Some(r) = &self.relaxed {
                points.push(&r.x);
            }
            // Exact and large: the rest of the time; otherwise a few hundred steps.
            let steps = if large && opts.exact { usize::MAX } else { 300 };
            trait_dual::improve(p, &points, incumbent, steps, dual_end)
        };
        phase("trait dual");
        if large {
            return Ok(bnb::finish_at(p, &x, incumbent, floor, 0, opts.gap));
        }
        let start = self.relaxed.as_ref().map(|r| r.x.as_slice());
        let max_nodes = if self.tabulable {
            NODES_BEFORE_TABLES
        } else {
            max_nodes
        };
        let sol = bnb::search(
            p,
            &self.prices,
            team,
            start,
            floor,
            opts,
            end,
            max_nodes,
            shared,
        )?;
        phase("branch and bound");
        if self.tabulable && !sol.optimal && !end.passed() {
            let warm = Options {
                incumbent: Some(sol.x.clone()),
                ..opts.clone()
            };
            if let Some(t) = norms::solve_squared_until(p, &warm, end)? {
                phase("tables");
                let nodes = sol.nodes + t.nodes;
                let mut best = if t.objective <= sol.objective {
                    t
                } else {
                    sol.clone()
                };
                best.lower_bound = best.lower_bound.max(sol.lower_bound.min(best.objective));
                best.nodes = nodes;
                return Ok(best);
            }
        }
        Ok(sol)
    }

    /// One thread: the bounds first (the branch and bound within
    /// [`NODES_BEFORE_NEIGHBOURHOODS`] nodes and a tenth of the time left), then, unless they proved the team, the
    /// neighbourhood search (until [`NEIGHBOURHOOD_SHARE`] of the limit where the branch
    /// and bound runs again after it, from the better team; until the limit for large
    /// problems).
    fn search_between(
        &self,
        p: &Problem,
        opts: &Options,
        end: &Deadline,
        x: Vec<u32>,
    ) -> Result<Solution> {
        let large = p.tasks() * p.species() > BRANCH_MAX_CELLS;
        // Large problems: the dual until [`DUAL_SHARE`] of the limit, the search after it.
        let dual_end = if large {
            end.share(DUAL_SHARE)
        } else {
            end.clone()
        };
        // The branch and bound first for a tenth of the time left (at most
        // [`NODES_BEFORE_NEIGHBOURHOODS`] nodes): what it proves quickly ends there.
        let first_end = if large { end.clone() } else { end.of_rest(0.1) };
        let first = self.bound(
            p,
            opts,
            (&first_end, &dual_end),
            x,
            (NODES_BEFORE_NEIGHBOURHOODS, None),
        )?;
        if first.optimal || end.passed() {
            return Ok(first);
        }
        let mut y = first.x.transpose().as_slice().to_vec();
        let until = if large {
            end.clone()
        } else {
            end.share(NEIGHBOURHOOD_SHARE)
        };
        neighbourhood::improve(p, &mut y, &until, None, NEIGHBOURHOOD_SEED);
        tracing::debug!(
            elapsed_ms = end.elapsed().as_secs_f64() * 1e3,
            "neighbourhoods"
        );
        let mut sols = vec![first];
        if !large && !end.passed() {
            sols.push(self.bound(p, opts, (end, end), y.clone(), (u64::MAX, None))?);
        }
        Ok(better(p, sols, &[&y], opts.gap))
    }

    /// Two threads: the neighbourhood search on a second thread (holding `core`) from the
    /// local search's team while this one bounds; the search stops when the bounds prove
    /// their team, else at the limit. Bounds that stop early unproven (the dual of a large
    /// problem stalls) leave this thread to a second search, from their team with other
    /// draws.
    fn search_beside(
        &self,
        p: &Problem,
        opts: &Options,
        end: &Deadline,
        x: Vec<u32>,
        core: Option<CoreGuard>,
    ) -> Result<Solution> {
        let stop = Cancel::new();
        let mut y = x.clone();
        let shared = SharedIncumbent::new(p.objective(&round::to_matrix(p, &x)), x.clone());
        let (first, own, joined) = std::thread::scope(|scope| {
            let helper = scope.spawn(|| {
                let _core = core;
                let (seed, shared) = (NEIGHBOURHOOD_SEED, Some(&shared));
                neighbourhood::improve_shared(p, &mut y, end, Some(&stop), seed, shared)
            });
            let first = self.bound(p, opts, (end, end), x, (u64::MAX, Some(&shared)));
            let mut own = None;
            match &first {
                Ok(s) if !s.optimal && !end.passed() => {
                    let mut z = s.x.transpose().as_slice().to_vec();
                    neighbourhood::improve(p, &mut z, end, Some(&stop), NEIGHBOURHOOD_SEED + 1);
                    own = Some(z);
                }
                _ => stop.cancel(),
            }
            (first, own, helper.join())
        });
        if let Err(panic) = joined {
            std::panic::resume_unwind(panic);
        }
        let mut teams: Vec<&[u32]> = vec![&y];
        teams.extend(own.as_deref());
        Ok(better(p, vec![first?], &teams, opts.gap))
    }
}

/// The best of the bounds' solutions and the searched teams (flat), with the best lower
/// bound of them all.
fn better(p: &Problem, sols: Vec<Solution>, teams: &[&[u32]], gap: f64) -> Solution {
    let nodes = sols.iter().map(|s| s.nodes).sum();
    let lb = sols.iter().map(|s| s.lower_bound).fold(0.0, f64::max);
    let best = sols
        .into_iter()
        .min_by(|a, b| a.objective.total_cmp(&b.objective))
        .expect("at least one solution");
    let (mut x, mut f) = (best.x.transpose().as_slice().to_vec(), best.objective);
    for t in teams {
        let ft = p.objective(&round::to_matrix(p, t));
        if ft < f {
            (x, f) = (t.to_vec(), ft);
        }
    }
    bnb::finish_at(p, &x, f, lb, nodes, gap)
}
