//! The task-norm allocator against exhaustive enumeration (proptest), by hand, and on the
//! paper's and a FIFA-like setting; the general (relaxation + branch and bound) path
//! against the tabulated one.

use crate::common;

use common::instance;
use muster::allocate::norms::{self, NormProblem};
use muster::allocate::{Objective, Options};
use nalgebra::DMatrix;
use proptest::prelude::*;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::time::Duration;

/// g(X) straight from the definition.
fn g(q: &DMatrix<f64>, y: &DMatrix<f64>, w: &DMatrix<f64>, x: &DMatrix<u32>) -> f64 {
    let agg = x.map(|v| v as f64) * q;
    (0..y.nrows())
        .map(|m| {
            (0..q.ncols())
                .map(|u| (w[(m, u)] * (y[(m, u)] - agg[(m, u)])).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .sum()
}

/// Independent brute force: every X with 0 ≤ x_ms ≤ a_s, the feasible minimum of g.
fn enumerate(p: &NormProblem, q: &DMatrix<f64>, y: &DMatrix<f64>, w: &DMatrix<f64>) -> Option<f64> {
    common::brute_force(
        p.tasks(),
        p.available(),
        |x| p.is_feasible(x),
        |x| g(q, y, w, x),
    )
}

fn check_against_truth(p: &NormProblem, sol: &muster::allocate::Solution, f: f64, exact: bool) {
    let tol = 1e-9 * (1.0 + f.abs());
    assert!(p.is_feasible(&sol.x), "infeasible team {}", sol.x);
    assert!(
        (p.objective(&sol.x) - sol.objective).abs() <= tol,
        "reported objective {} vs recomputed {}",
        sol.objective,
        p.objective(&sol.x)
    );
    assert!(
        sol.lower_bound <= f + tol,
        "bound {} above optimum {f}",
        sol.lower_bound
    );
    assert!(sol.lower_bound <= sol.objective);
    assert!(sol.lower_bound >= 0.0);
    if exact {
        assert!(
            sol.optimal,
            "not optimal: {} .. {}",
            sol.lower_bound, sol.objective
        );
        assert!(
            (sol.objective - f).abs() <= tol,
            "solver {} vs enumeration {f}",
            sol.objective
        );
    } else {
        assert!(sol.objective >= f - tol);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]
    #[test]
    fn task_norms_equal_enumeration_and_fast_is_feasible((q, a, y, w, all, ts) in instance()) {
        let p = match common::norm_problem(&q, a.clone(), all, ts.clone(), &y, &w) {
            Ok(p) => p,
            Err(e) => {
                prop_assert_eq!(e.kind(), "infeasible");
                return Ok(());
            }
        };
        let truth = enumerate(&p, &q, &y, &w);
        let opts = Options { time_limit: Duration::from_secs(20), ..Options::default() };
        match truth {
            None => prop_assert!(norms::solve(&p, &opts).is_err()),
            Some(f) => {
                let sol = norms::solve(&p, &opts).unwrap();
                check_against_truth(&p, &sol, f, true);
                let fast = norms::solve(&p, &Options { exact: false, ..opts.clone() }).unwrap();
                check_against_truth(&p, &fast, f, false);
                // Started from a known team (the fast answer), the exact search still
                // proves the optimum.
                let warm = norms::solve(&p, &Options { incumbent: Some(fast.x.clone()), ..opts.clone() }).unwrap();
                check_against_truth(&p, &warm, f, true);
            }
        }
    }
}

/// The relaxation + branch-and-bound path (used when tasks are too large to tabulate)
/// against enumeration, forced by solving through [`norms::bnb::search`] directly.
#[test]
fn general_path_equals_enumeration() {
    let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig {
        cases: 120,
        ..ProptestConfig::default()
    });
    runner
        .run(&instance(), |(q, a, y, w, all, ts)| {
            let Ok(p) = common::norm_problem(&q, a, all, ts, &y, &w) else {
                return Ok(());
            };
            let Some(f) = enumerate(&p, &q, &y, &w) else {
                return Ok(());
            };
            let opts = Options {
                time_limit: Duration::from_secs(20),
                ..Options::default()
            };
            let deadline = opts.deadline();
            let sol = norms::bnb::search(&p, &opts, &deadline).unwrap();
            check_against_truth(&p, &sol, f, true);
            let fast = Options {
                exact: false,
                ..opts.clone()
            };
            let sol = norms::bnb::search(&p, &fast, &deadline).unwrap();
            check_against_truth(&p, &sol, f, false);
            Ok(())
        })
        .unwrap();
}

/// One task, one species, q = [3, 4], y* = [6, 8], W = [1, 1], a = 3: g(k) = 5·|2 − k|,
/// so X = 2 gives 0. With W = [2, 0] only the first trait counts twice: g(k) = 2·|6 − 3k|,
/// again 0 at k = 2; with y* = [7, 8] and W = [1, 1], g(1) = √(16+16) = 5.657,
/// g(2) = √(1+0) = 1, g(3) = √(4+16) = 4.472: X = 2 with 1.
#[test]
fn hand_computed_case() {
    let q = DMatrix::from_row_slice(1, 2, &[3.0, 4.0]);
    let cases: [([f64; 2], [f64; 2], f64); 3] = [
        ([6.0, 8.0], [1.0, 1.0], 0.0),
        ([6.0, 8.0], [2.0, 0.0], 0.0),
        ([7.0, 8.0], [1.0, 1.0], 1.0),
    ];
    for (yv, wv, want) in cases {
        let y = DMatrix::from_row_slice(1, 2, &yv);
        let w = DMatrix::from_row_slice(1, 2, &wv);
        let p = common::norm_problem(&q, vec![3], false, None, &y, &w).unwrap();
        for (k, gk) in [(0u32, 10.0f64), (1, 5.0), (3, 5.0)] {
            if wv == [1.0, 1.0] && yv == [6.0, 8.0] {
                assert!((p.objective(&DMatrix::from_element(1, 1, k)) - gk).abs() < 1e-12);
            }
        }
        for exact in [true, false] {
            let sol = norms::solve(
                &p,
                &Options {
                    exact,
                    ..Options::default()
                },
            )
            .unwrap();
            assert_eq!(sol.x, DMatrix::from_element(1, 1, 2u32));
            assert_eq!(sol.objective, want);
            assert!(sol.lower_bound <= want);
            if exact {
                assert!(sol.optimal);
            }
        }
    }
    // Through the dispatcher; the squared objective of the third case is also 1 here.
    let y = DMatrix::from_row_slice(1, 2, &[7.0, 8.0]);
    let w = DMatrix::from_row_slice(1, 2, &[1.0, 1.0]);
    for obj in [Objective::Squared, Objective::TaskNorms] {
        let sol = common::solve_objective(obj, &q, vec![3], None, &y, &w).unwrap();
        assert_eq!(sol.x[(0, 0)], 2);
        assert!((sol.objective - 1.0).abs() < 1e-12);
    }
}

/// A task with all weights zero costs nothing; an unreachable target leaves a residual.
#[test]
fn zero_weights_and_unreachable_targets() {
    let q = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 1.0]);
    let y = DMatrix::from_row_slice(2, 2, &[100.0, 100.0, 1.0, 1.0]);
    let w = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 0.0, 0.0]);
    let p = common::norm_problem(&q, vec![2, 2], false, None, &y, &w).unwrap();
    let sol = norms::solve(&p, &Options::default()).unwrap();
    // Everything goes to task 0 (task 1 is free): residual (98, 98).
    assert_eq!(sol.x, DMatrix::from_row_slice(2, 2, &[2, 2, 0, 0]));
    assert!((sol.objective - 98.0 * 2f64.sqrt()).abs() < 1e-9);
    assert!(sol.optimal);
    let w0 = DMatrix::zeros(2, 2);
    let p = common::norm_problem(&q, vec![2, 2], true, None, &y, &w0).unwrap();
    let sol = norms::solve(&p, &Options::default()).unwrap();
    assert_eq!(sol.objective, 0.0);
    assert!(sol.optimal && p.is_feasible(&sol.x));
}

#[test]
fn infeasible_and_invalid_requests_are_refused() {
    let q = DMatrix::from_row_slice(1, 1, &[1.0]);
    let y = DMatrix::from_row_slice(2, 1, &[1.0, 1.0]);
    let w = DMatrix::from_row_slice(2, 1, &[1.0, 1.0]);
    let e =
        common::norm_problem(&q, vec![3], false, Some(vec![(2, 2), (2, 2)]), &y, &w).unwrap_err();
    assert_eq!(e.kind(), "infeasible");
    let e =
        common::norm_problem(&q, vec![5], true, Some(vec![(0, 2), (0, 2)]), &y, &w).unwrap_err();
    assert_eq!(e.kind(), "infeasible");
    let e = common::solve_objective(
        Objective::TaskNorms,
        &q,
        vec![3],
        Some(vec![(2, 2), (2, 2)]),
        &y,
        &w,
    )
    .unwrap_err();
    assert_eq!(e.kind(), "infeasible");
    let e = common::norm_problem(&q, vec![5, 1], false, None, &y, &w).unwrap_err();
    assert_eq!(e.kind(), "dimension_mismatch");
    let bad_w = DMatrix::from_row_slice(2, 1, &[1.0, -1.0]);
    assert_eq!(
        common::norm_problem(&q, vec![5], false, None, &y, &bad_w)
            .unwrap_err()
            .kind(),
        "invalid_input"
    );
    let nan_q = DMatrix::from_row_slice(1, 1, &[f64::NAN]);
    assert!(common::norm_problem(&nan_q, vec![5], false, None, &y, &w).is_err());
    let e = "cubic".parse::<Objective>().unwrap_err();
    assert_eq!(e.kind(), "invalid_input");
    assert_eq!(
        "task_norms".parse::<Objective>().unwrap(),
        Objective::TaskNorms
    );
    assert_eq!("squared".parse::<Objective>().unwrap(), Objective::Squared);
}

/// The paper's setting: 3 tasks, 3 species of 15 agents (boxes of 16³ points), checked on
/// one instance against a full enumeration of (x₁, x₂) with the best x₃ for the remainder.
#[test]
fn paper_setting_is_solved_to_optimality() {
    let mu = [[10.0, 5.0, 20.0], [5.0, 20.0, 10.0], [20.0, 10.0, 5.0]];
    let mut rng = StdRng::seed_from_u64(4);
    for i in 0..20 {
        let q = DMatrix::from_fn(3, 3, |s, u| mu[s][u] * rng.random_range(0.8..1.2));
        let y = DMatrix::from_fn(3, 3, |_, _| rng.random_range(60.0..160.0));
        let w = DMatrix::from_fn(3, 3, |_, _| rng.random_range(0.1..1.0));
        let p = common::norm_problem(&q, vec![15; 3], false, None, &y, &w).unwrap();
        let sol = norms::solve(&p, &Options::default()).unwrap();
        assert!(sol.optimal, "gap {} .. {}", sol.lower_bound, sol.objective);
        assert!(p.is_feasible(&sol.x));
        let fast = norms::solve(
            &p,
            &Options {
                exact: false,
                ..Options::default()
            },
        )
        .unwrap();
        assert!(p.is_feasible(&fast.x));
        assert!(fast.objective >= sol.objective - 1e-9);
        assert!(fast.lower_bound <= sol.objective + 1e-9);
        if i == 0 {
            // Per-task costs over 0..=15³, then every (x1, x2) with x3 ranging over the rest.
            let cost = |m: usize, x: [u32; 3]| {
                (0..3)
                    .map(|u| {
                        let agg: f64 = (0..3).map(|s| x[s] as f64 * q[(s, u)]).sum();
                        (w[(m, u)] * (y[(m, u)] - agg)).powi(2)
                    })
                    .sum::<f64>()
                    .sqrt()
            };
            let pts: Vec<[u32; 3]> = (0..16u32)
                .flat_map(|a| (0..16u32).flat_map(move |b| (0..16u32).map(move |c| [a, b, c])))
                .collect();
            let c: Vec<Vec<f64>> = (0..3)
                .map(|m| pts.iter().map(|&x| cost(m, x)).collect())
                .collect();
            // best3[r] = min over x3 ≤ r of cost3, by brute force over the 16³ remainders.
            let idx = |x: [u32; 3]| (x[0] * 256 + x[1] * 16 + x[2]) as usize;
            let mut best3 = vec![f64::INFINITY; 4096];
            for (j, &x3) in pts.iter().enumerate() {
                for (r, &rr) in pts.iter().enumerate() {
                    if (0..3).all(|s| x3[s] <= rr[s]) && c[2][j] < best3[r] {
                        best3[r] = c[2][j];
                    }
                }
            }
            let mut best = f64::INFINITY;
            for (i1, &x1) in pts.iter().enumerate() {
                for (i2, &x2) in pts.iter().enumerate() {
                    if (0..3).all(|s| x1[s] + x2[s] <= 15) {
                        let r = [15 - x1[0] - x2[0], 15 - x1[1] - x2[1], 15 - x1[2] - x2[2]];
                        best = best.min(c[0][i1] + c[1][i2] + best3[idx(r)]);
                    }
                }
            }
            assert!(
                (sol.objective - best).abs() <= 1e-9 * (1.0 + best),
                "{} vs {best}",
                sol.objective
            );
        }
    }
}

/// A FIFA-like setting: 11 players, 4 positions sized 1/4/4/2, 37 traits, every player
/// assigned; checked against the 34,650 line-ups.
#[test]
fn fifa_like_setting_matches_enumeration() {
    let sizes = [1u32, 4, 4, 2];
    let mut rng = StdRng::seed_from_u64(9);
    for _ in 0..3 {
        let q = DMatrix::from_fn(11, 37, |_, _| rng.random_range(0.0..1.0));
        let y = DMatrix::from_fn(4, 37, |m, _| sizes[m] as f64 * rng.random_range(0.3..0.7));
        let w = DMatrix::from_fn(4, 37, |_, _| rng.random_range(0.1..1.0));
        let ts: Vec<(u32, u32)> = sizes.iter().map(|&s| (s, s)).collect();
        let p = common::norm_problem(&q, vec![1; 11], true, Some(ts), &y, &w).unwrap();
        let sol = norms::solve(&p, &Options::default()).unwrap();
        assert!(sol.optimal);
        assert!(p.is_feasible(&sol.x));
        let best = common::best_lineup(sizes, |x| p.objective(x));
        assert!(
            (sol.objective - best).abs() <= 1e-9 * (1.0 + best),
            "{} vs {best}",
            sol.objective
        );
        let fast = norms::solve(
            &p,
            &Options {
                exact: false,
                ..Options::default()
            },
        )
        .unwrap();
        assert!(p.is_feasible(&fast.x) && fast.objective >= best - 1e-9);
        assert!(fast.lower_bound <= best + 1e-9);
    }
}

/// Too large to tabulate (a fleet of 50 species): the general path returns a feasible team
/// with a valid bound within the time limit, and the exact mode is no worse than the fast.
#[test]
fn large_fleet_uses_the_relaxation_within_the_time_limit() {
    let mut rng = StdRng::seed_from_u64(3);
    let (m, s, u) = (5, 30, 10);
    let available: Vec<u32> = (0..s).map(|_| rng.random_range(1..=10)).collect();
    let q = DMatrix::from_fn(s, u, |_, _| rng.random_range(0.0..10.0));
    let y = DMatrix::from_fn(m, u, |_, _| rng.random_range(50.0..200.0));
    let w = DMatrix::from_fn(m, u, |_, _| rng.random_range(0.1..1.0));
    let p = common::norm_problem(&q, available, false, None, &y, &w).unwrap();
    assert!(norms::table::Tables::build(&p).is_none());
    let limit = Duration::from_millis(500);
    let t = std::time::Instant::now();
    let exact = norms::solve(
        &p,
        &Options {
            time_limit: limit,
            ..Options::default()
        },
    )
    .unwrap();
    assert!(
        t.elapsed() < limit + Duration::from_secs(2),
        "{:?}",
        t.elapsed()
    );
    let fast = norms::solve(
        &p,
        &Options {
            exact: false,
            time_limit: limit,
            ..Options::default()
        },
    )
    .unwrap();
    for sol in [&exact, &fast] {
        assert!(p.is_feasible(&sol.x));
        assert!(sol.lower_bound <= sol.objective && sol.lower_bound >= 0.0);
    }
    assert!(exact.objective <= fast.objective + 1e-9);
    assert!(exact.lower_bound >= fast.lower_bound - 1e-9);
}

/// Availability grids too large for a dense lookup of the last task (2^17 states): the
/// sorted scan (without assign_all) and the exact-remainder map (with it) agree with the
/// relaxation-based branch and bound.
#[test]
fn large_grid_lookups_agree_with_the_general_path() {
    let mut rng = StdRng::seed_from_u64(11);
    let s_n = 17;
    for (all, sizes) in [
        (false, [(0u32, 2u32), (0, 2), (0, 3)]),
        (true, [(1, 1), (2, 2), (14, 14)]),
    ] {
        for _ in 0..3 {
            let q = DMatrix::from_fn(s_n, 4, |_, _| rng.random_range(0.0..1.0));
            let y = DMatrix::from_fn(3, 4, |m, _| sizes[m].1 as f64 * rng.random_range(0.2..0.6));
            let w = DMatrix::from_fn(3, 4, |_, _| rng.random_range(0.1..1.0));
            let p =
                common::norm_problem(&q, vec![1; s_n], all, Some(sizes.to_vec()), &y, &w).unwrap();
            assert!(norms::table::Tables::build(&p).is_some());
            let opts = Options {
                time_limit: Duration::from_secs(30),
                ..Options::default()
            };
            let tab = norms::solve(&p, &opts).unwrap();
            let deadline = opts.deadline();
            let gen = norms::bnb::search(&p, &opts, &deadline).unwrap();
            assert!(tab.optimal && gen.optimal, "{tab:?} {gen:?}");
            assert!(p.is_feasible(&tab.x) && p.is_feasible(&gen.x));
            assert!(
                (tab.objective - gen.objective).abs() <= 1e-8 * (1.0 + gen.objective),
                "{} vs {}",
                tab.objective,
                gen.objective
            );
        }
    }
}
