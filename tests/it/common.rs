//! Helpers shared by the allocator tests: random small instances and an independent brute
//! force over every integer team.
#![allow(dead_code)]

use nalgebra::DMatrix;
use proptest::prelude::*;

/// The minimum of `cost` over every X (M×S) with 0 ≤ x_ms ≤ a_s that `feasible` accepts;
/// `None` when none does. An odometer over the box, independent of the solvers.
pub fn brute_force(
    m_n: usize,
    available: &[u32],
    feasible: impl Fn(&DMatrix<u32>) -> bool,
    cost: impl Fn(&DMatrix<u32>) -> f64,
) -> Option<f64> {
    let s_n = available.len();
    let n = m_n * s_n;
    let mut x = vec![0u32; n];
    let mut best: Option<f64> = None;
    loop {
        let xm = DMatrix::from_fn(m_n, s_n, |m, s| x[m * s_n + s]);
        if feasible(&xm) {
            let f = cost(&xm);
            best = Some(best.map_or(f, |b: f64| b.min(f)));
        }
        let mut k = 0;
        loop {
            if k == n {
                return best;
            }
            if x[k] < available[k % s_n] {
                x[k] += 1;
                break;
            }
            x[k] = 0;
            k += 1;
        }
    }
}

/// (q, available, y_star, weights, assign_all, task_size)
pub type Instance = (
    DMatrix<f64>,
    Vec<u32>,
    DMatrix<f64>,
    DMatrix<f64>,
    bool,
    Option<Vec<(u32, u32)>>,
);

/// Small random instances: M, S, U ≤ 3, a_s ≤ 3, some zero weights, with and without
/// `assign_all` and task sizes.
pub fn instance() -> impl Strategy<Value = Instance> {
    (1usize..=3, 1usize..=3, 1usize..=3).prop_flat_map(|(m, s, u)| {
        (
            prop::collection::vec(0.0f64..10.0, s * u),
            prop::collection::vec(0u32..=3, s),
            prop::collection::vec(0.0f64..20.0, m * u),
            prop::collection::vec(prop_oneof![Just(0.0), 0.0f64..2.0], m * u),
            any::<bool>(),
            prop::option::of(prop::collection::vec((0u32..=2, 0u32..=3), m)),
        )
            .prop_map(move |(qv, a, yv, wv, all, ts)| {
                let ts = ts.map(|v| v.into_iter().map(|(lo, d)| (lo, lo + d)).collect());
                (
                    DMatrix::from_row_slice(s, u, &qv),
                    a,
                    DMatrix::from_row_slice(m, u, &yv),
                    DMatrix::from_row_slice(m, u, &wv),
                    all,
                    ts,
                )
            })
    })
}

/// A squared-objective problem from positional parts, through the public builder.
pub fn problem(
    q: &DMatrix<f64>,
    available: Vec<u32>,
    assign_all: bool,
    task_size: Option<Vec<(u32, u32)>>,
    y_star: &DMatrix<f64>,
    weights: &DMatrix<f64>,
) -> muster::Result<muster::allocate::Problem> {
    builder(q, available, assign_all, task_size, y_star, weights).build()
}

/// A task-norm problem from positional parts, through the public builder.
pub fn norm_problem(
    q: &DMatrix<f64>,
    available: Vec<u32>,
    assign_all: bool,
    task_size: Option<Vec<(u32, u32)>>,
    y_star: &DMatrix<f64>,
    weights: &DMatrix<f64>,
) -> muster::Result<muster::allocate::norms::NormProblem> {
    builder(q, available, assign_all, task_size, y_star, weights).build_task_norms()
}

fn builder<'a>(
    q: &'a DMatrix<f64>,
    available: Vec<u32>,
    assign_all: bool,
    task_size: Option<Vec<(u32, u32)>>,
    y_star: &'a DMatrix<f64>,
    weights: &'a DMatrix<f64>,
) -> muster::allocate::ProblemBuilder<'a> {
    let b = muster::allocate::Problem::builder(q, y_star, weights)
        .available(available)
        .assign_all(assign_all);
    match task_size {
        Some(ts) => b.task_size(ts),
        None => b,
    }
}

/// Build and solve under `objective` with the default options (agents may stay idle).
pub fn solve_objective(
    objective: muster::allocate::Objective,
    q: &DMatrix<f64>,
    available: Vec<u32>,
    task_size: Option<Vec<(u32, u32)>>,
    y_star: &DMatrix<f64>,
    weights: &DMatrix<f64>,
) -> muster::Result<muster::allocate::Solution> {
    let b = builder(q, available, false, task_size, y_star, weights);
    let opts = muster::allocate::Options::default();
    match objective {
        muster::allocate::Objective::Squared => muster::allocate::solve(&b.build()?, &opts),
        _ => muster::allocate::norms::solve(&b.build_task_norms()?, &opts),
    }
}

/// The least `objective` over every line-up of 11 players (each on exactly one of 4
/// positions) with `sizes[m]` players on position m, by enumeration (34,650 line-ups for
/// sizes 1/4/4/2). A line-up is the 4×11 matrix with a 1 where a player plays.
pub fn best_lineup(sizes: [u32; 4], objective: impl Fn(&DMatrix<u32>) -> f64) -> f64 {
    fn rec(
        i: usize,
        pos: &mut [usize; 11],
        left: &mut [u32; 4],
        visit: &mut dyn FnMut(&[usize; 11]),
    ) {
        if i == 11 {
            visit(pos);
            return;
        }
        for m in 0..4 {
            if left[m] > 0 {
                left[m] -= 1;
                pos[i] = m;
                rec(i + 1, pos, left, visit);
                left[m] += 1;
            }
        }
    }
    let mut best = f64::INFINITY;
    let mut left = sizes;
    rec(0, &mut [0; 11], &mut left, &mut |pos| {
        let x = DMatrix::from_fn(4, 11, |m, s| (pos[s] == m) as u32);
        best = best.min(objective(&x));
    });
    best
}
