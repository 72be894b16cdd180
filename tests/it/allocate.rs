//! The allocator against exhaustive enumeration (proptest) and on the paper's and a
//! FIFA-like setting.

use crate::common;

use common::instance;
use muster::allocate::{solve, Options, Problem, SpareCores};
use nalgebra::DMatrix;
use proptest::prelude::*;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::time::{Duration, Instant};

/// Independent brute force: every X with 0 ≤ x_ms ≤ a_s, keep the feasible minimum of f
/// computed straight from the definition.
fn enumerate(p: &Problem, q: &DMatrix<f64>, y: &DMatrix<f64>, w: &DMatrix<f64>) -> Option<f64> {
    common::brute_force(
        p.tasks(),
        &p.available,
        |x| p.is_feasible(x),
        |x| {
            let agg = x.map(|v| v as f64) * q;
            (0..y.nrows())
                .flat_map(|m| (0..q.ncols()).map(move |u| (m, u)))
                .map(|(m, u)| w[(m, u)] * (y[(m, u)] - agg[(m, u)]).powi(2))
                .sum()
        },
    )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]
    #[test]
    fn exact_equals_enumeration_and_fast_is_feasible((q, a, y, w, all, ts) in instance()) {
        let p = match common::problem(&q, a.clone(), all, ts.clone(), &y, &w) {
            Ok(p) => p,
            Err(e) => {
                // Only the aggregate infeasibility checks may refuse; enumeration agrees.
                prop_assert_eq!(e.kind(), "infeasible");
                return Ok(());
            }
        };
        let truth = enumerate(&p, &q, &y, &w);
        let opts = Options { time_limit: Duration::from_secs(20), ..Options::default() };
        match truth {
            None => prop_assert!(solve(&p, &opts).is_err()),
            Some(f) => {
                let sol = solve(&p, &opts).unwrap();
                prop_assert!(p.is_feasible(&sol.x));
                prop_assert!(sol.optimal);
                let tol = 1e-7 * (1.0 + f.abs());
                prop_assert!((sol.objective - f).abs() <= tol, "exact {} vs enumeration {}", sol.objective, f);
                prop_assert!(sol.lower_bound <= f + tol);
                let fast = solve(&p, &Options { exact: false, ..opts.clone() }).unwrap();
                prop_assert!(p.is_feasible(&fast.x));
                prop_assert!(fast.objective >= f - tol);
                prop_assert!(fast.lower_bound <= f + tol, "fast lb {} above optimum {}", fast.lower_bound, f);
                // A known team as the incumbent: the exact solve still proves the optimum,
                // the fast mode started from the optimum keeps it, and a team of the wrong
                // shape is ignored.
                // The branch and bound, which small problems skip (tabulated costs).
                let bnb_opts = Options { tabulate: false, ..opts.clone() };
                let bnb = solve(&p, &bnb_opts).unwrap();
                prop_assert!(bnb.optimal && p.is_feasible(&bnb.x));
                prop_assert!((bnb.objective - f).abs() <= tol, "bnb {} vs {}", bnb.objective, f);
                let warm = solve(&p, &Options { incumbent: Some(fast.x.clone()), ..bnb_opts.clone() }).unwrap();
                prop_assert!(warm.optimal);
                prop_assert!((warm.objective - f).abs() <= tol, "warm {} vs {}", warm.objective, f);
                let kept = solve(&p, &Options { exact: false, incumbent: Some(sol.x.clone()), ..opts.clone() }).unwrap();
                prop_assert!((kept.objective - f).abs() <= tol, "fast from the optimum {} vs {}", kept.objective, f);
                let wrong = DMatrix::<u32>::zeros(p.tasks() + 1, p.species());
                let ignored = solve(&p, &Options { incumbent: Some(wrong), ..bnb_opts.clone() }).unwrap();
                prop_assert!(ignored.optimal && (ignored.objective - f).abs() <= tol);
                // The other form of the Hessians (dense or low rank; the fast mode then
                // also goes through the other relaxation, direct or lifted) agrees.
                let other = p.clone().with_dense_hessians(!p.hessian(0).is_dense());
                let sol2 = solve(&other, &bnb_opts).unwrap();
                prop_assert!(sol2.optimal);
                prop_assert!((sol2.objective - f).abs() <= tol, "other form {} vs {}", sol2.objective, f);
                let fast2 = solve(&other, &Options { exact: false, ..opts.clone() }).unwrap();
                prop_assert!(other.is_feasible(&fast2.x));
                prop_assert!(fast2.lower_bound <= f + tol);
            }
        }
    }
}

/// The paper's setting: 3 tasks, 3 species of 15 agents, traits around μ.
#[test]
fn paper_setting_is_solved_to_optimality() {
    let mu = [[10.0, 5.0, 20.0], [5.0, 20.0, 10.0], [20.0, 10.0, 5.0]];
    let mut rng = StdRng::seed_from_u64(4);
    for _ in 0..20 {
        let q = DMatrix::from_fn(3, 3, |s, u| mu[s][u] * rng.random_range(0.8..1.2));
        let y = DMatrix::from_fn(3, 3, |_, _| rng.random_range(60.0..160.0));
        let w = DMatrix::from_fn(3, 3, |_, _| rng.random_range(0.1..1.0));
        let p = common::problem(&q, vec![15; 3], false, None, &y, &w).unwrap();
        let sol = solve(&p, &Options::default()).unwrap();
        assert!(sol.optimal, "gap {} .. {}", sol.lower_bound, sol.objective);
        assert!(p.is_feasible(&sol.x));
        let fast = solve(
            &p,
            &Options {
                exact: false,
                ..Options::default()
            },
        )
        .unwrap();
        assert!(fast.objective >= sol.objective - 1e-9);
    }
}

/// A FIFA-like setting: 11 players (species with a_s = 1), 4 positions sized 1/4/4/2,
/// 37 traits, every player assigned; checked against enumeration of all 34,650 line-ups.
#[test]
fn fifa_like_setting_matches_enumeration() {
    let sizes = [1u32, 4, 4, 2];
    let mut rng = StdRng::seed_from_u64(9);
    for _ in 0..3 {
        let q = DMatrix::from_fn(11, 37, |_, _| rng.random_range(0.0..1.0));
        let y = DMatrix::from_fn(4, 37, |m, _| sizes[m] as f64 * rng.random_range(0.3..0.7));
        let w = DMatrix::from_fn(4, 37, |_, _| rng.random_range(0.1..1.0));
        let ts: Vec<(u32, u32)> = sizes.iter().map(|&s| (s, s)).collect();
        let p = common::problem(&q, vec![1; 11], true, Some(ts), &y, &w).unwrap();
        let opts = Options {
            time_limit: Duration::from_secs(60),
            ..Options::default()
        };
        let sol = solve(&p, &opts).unwrap();
        assert!(sol.optimal);
        assert!(p.is_feasible(&sol.x));
        // Enumerate: position of each player, respecting sizes.
        let best = common::best_lineup(sizes, |x| p.objective(x));
        assert!(
            (sol.objective - best).abs() <= 1e-9 * (1.0 + best),
            "{} vs {best}",
            sol.objective
        );
    }
}

#[test]
fn infeasible_and_invalid_requests_are_refused() {
    let q = DMatrix::from_row_slice(1, 1, &[1.0]);
    let y = DMatrix::from_row_slice(2, 1, &[1.0, 1.0]);
    let w = DMatrix::from_row_slice(2, 1, &[1.0, 1.0]);
    let e = common::problem(&q, vec![3], false, Some(vec![(2, 2), (2, 2)]), &y, &w).unwrap_err();
    assert_eq!(e.kind(), "infeasible");
    let e = common::problem(&q, vec![5], true, Some(vec![(0, 2), (0, 2)]), &y, &w).unwrap_err();
    assert_eq!(e.kind(), "infeasible");
    let e = common::problem(&q, vec![5, 1], false, None, &y, &w).unwrap_err();
    assert_eq!(e.kind(), "dimension_mismatch");
    let bad_w = DMatrix::from_row_slice(2, 1, &[1.0, -1.0]);
    assert!(common::problem(&q, vec![5], false, None, &y, &bad_w).is_err());
    let nan_q = DMatrix::from_row_slice(1, 1, &[f64::NAN]);
    assert!(common::problem(&nan_q, vec![5], false, None, &y, &w).is_err());
}

#[test]
fn relaxation_dump_replays_to_the_same_solution() {
    use muster::allocate::relax::{self, Relaxation};
    let q = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 3.0, 0.5]);
    let y = DMatrix::from_row_slice(2, 2, &[4.0, 3.0, 5.0, 2.0]);
    let w = DMatrix::from_row_slice(2, 2, &[1.0, 0.5, 0.2, 1.0]);
    let p = common::problem(&q, vec![3, 2], true, Some(vec![(1, 4), (0, 4)]), &y, &w).unwrap();
    let direct = relax::solve(&p, None).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = Relaxation::of(&p).dump_to(dir.path()).unwrap();
    let (x, _) = Relaxation::load(&path).unwrap().solve().unwrap();
    for (a, b) in x.iter().zip(&direct.x) {
        assert!((a.max(0.0) - b).abs() < 1e-9);
    }
    // The relaxation is a lower bound of the integer optimum.
    let sol = solve(&p, &Options::default()).unwrap();
    assert!(direct.objective <= sol.objective + 1e-7);
}

/// A fleet too large to finish in the limit: M tasks, S species (a_s in 1..=20), U traits.
fn fleet(seed: u64, m: usize, s: usize, u: usize) -> Problem {
    let mut rng = StdRng::seed_from_u64(seed);
    let a: Vec<u32> = (0..s).map(|_| rng.random_range(1..=20)).collect();
    let q = DMatrix::from_fn(s, u, |_, _| rng.random_range(0.0..10.0));
    let y = DMatrix::from_fn(m, u, |_, j| {
        let col: f64 = (0..s).map(|i| a[i] as f64 * q[(i, j)]).sum();
        col / m as f64 * rng.random_range(0.5..1.0)
    });
    let w = DMatrix::from_fn(m, u, |_, _| rng.random_range(0.1..1.0));
    common::problem(&q, a, false, None, &y, &w).unwrap()
}

/// Individual robots (a_s = 1, every robot its own species) and targets a random
/// assignment reaches, ±10 % per cell.
fn robots(seed: u64, m: usize, s: usize, u: usize) -> Problem {
    let mut rng = StdRng::seed_from_u64(seed);
    let q = DMatrix::from_fn(s, u, |_, _| rng.random_range(0.0..10.0));
    let mut y = DMatrix::zeros(m, u);
    for i in 0..s {
        let task = rng.random_range(0..m);
        for j in 0..u {
            y[(task, j)] += q[(i, j)] * rng.random_range(0.9..1.1);
        }
    }
    let w = DMatrix::from_fn(m, u, |_, _| rng.random_range(0.1..1.0));
    common::problem(&q, vec![1; s], false, None, &y, &w).unwrap()
}

/// Big enough for the neighbourhood search (M·S ≥ 64), which the branch and bound does
/// not prove: on one thread, on two, and with two asked for but no idle core, the team is
/// feasible, its objective is its own, it is no worse than the fast mode's (rounding and
/// local search, where the search starts), and no bound is above a team found.
#[test]
fn individual_robots_get_the_neighbourhood_search_on_one_thread_and_two() {
    for seed in 0..2 {
        let p = robots(seed, 5, 30, 8);
        let base = Options {
            time_limit: Duration::from_secs(1),
            ..Options::default()
        };
        let fast = solve(
            &p,
            &Options {
                exact: false,
                ..base.clone()
            },
        )
        .unwrap();
        let one = solve(&p, &base).unwrap();
        let two = solve(
            &p,
            &Options {
                threads: 2,
                ..base.clone()
            },
        )
        .unwrap();
        let busy = Options {
            threads: 2,
            cores: Some(SpareCores::new(0)),
            ..base.clone()
        };
        let no_core = solve(&p, &busy).unwrap();
        let best = [&fast, &one, &two, &no_core]
            .iter()
            .map(|s| s.objective)
            .fold(f64::INFINITY, f64::min);
        for (what, s) in [("one", &one), ("two", &two), ("no core", &no_core)] {
            assert!(p.is_feasible(&s.x), "{what}");
            assert!((s.objective - p.objective(&s.x)).abs() <= 1e-9 * (1.0 + s.objective));
            assert!(
                s.objective <= fast.objective * (1.0 + 1e-12),
                "{what}: {} after the search, {} before",
                s.objective,
                fast.objective
            );
            assert!(s.lower_bound <= best * (1.0 + 1e-9), "{what}");
        }
    }
}

/// The deterministic mode: a solve metered by a work budget that the time limit does not
/// reach gives the same answer with one thread or two asked for, and while another
/// thread keeps a core busy (the machine's load shifts every phase's timing). The
/// problem is large enough for the neighbourhood search and not proven within the budget,
/// so every phase runs and stops on its share of the work.
#[test]
fn a_metered_solve_gives_the_same_answer_whatever_the_threads_and_the_load() {
    let p = robots(7, 10, 60, 12);
    let opts = Options {
        time_limit: Duration::from_secs(120),
        work_limit: Some(200_000),
        ..Options::default()
    };
    let quiet = solve(&p, &opts).unwrap();
    assert!(!quiet.timed_out, "the time limit, not the work, ended it");
    assert!(
        !quiet.optimal,
        "proven: the test would not reach the later phases"
    );
    let spent = quiet.work.expect("metered");
    assert!(spent <= 210_000, "{spent} units spent");
    let two = solve(
        &p,
        &Options {
            threads: 2,
            ..opts.clone()
        },
    )
    .unwrap();
    let stop = std::sync::atomic::AtomicBool::new(false);
    let loaded = std::thread::scope(|scope| {
        scope.spawn(|| {
            let mut x = 0u64;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
            }
        });
        let sol = solve(&p, &opts).unwrap();
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        sol
    });
    assert_eq!(two, quiet, "two threads asked for");
    assert_eq!(loaded, quiet, "under load");
    // A smaller budget stops sooner (each phase checks a few more times once its share
    // is spent, hence the margin).
    let short = solve(
        &p,
        &Options {
            work_limit: Some(20_000),
            ..opts.clone()
        },
    )
    .unwrap();
    assert!(p.is_feasible(&short.x));
    assert!(short.work.unwrap() <= 21_000, "{:?} units", short.work);
}

#[test]
fn a_solve_past_its_deadline_or_cancelled_still_returns_a_feasible_team_and_a_valid_bound() {
    let p = fleet(3, 10, 50, 40);
    let reference = solve(
        &p,
        &Options {
            time_limit: Duration::from_secs(2),
            ..Options::default()
        },
    )
    .unwrap();
    // The clock started long ago: nothing but the greedy team and the root bound.
    let late = Options {
        started: Some(Instant::now() - Duration::from_secs(10)),
        ..Options::default()
    };
    let cancel = muster::allocate::Cancel::new();
    cancel.cancel();
    let cancelled = Options {
        cancel: Some(cancel),
        ..Options::default()
    };
    for opts in [late, cancelled] {
        let sol = solve(&p, &opts).unwrap();
        assert!(p.is_feasible(&sol.x));
        assert!(
            sol.nodes <= 1,
            "{} nodes explored past the deadline",
            sol.nodes
        );
        assert!(sol.lower_bound >= 0.0);
        assert!(sol.lower_bound <= reference.objective * (1.0 + 1e-9));
        assert!((sol.objective - p.objective(&sol.x)).abs() <= 1e-9 * sol.objective);
        // Better than doing nothing: the greedy team beats the empty one.
        let empty = DMatrix::<u32>::zeros(p.tasks(), p.species());
        assert!(sol.objective < p.objective(&empty));
    }
}

#[test]
fn the_greedy_team_respects_task_sizes_and_assign_all() {
    use muster::allocate::{round, Deadline};
    let mut rng = StdRng::seed_from_u64(9);
    for case in 0..40 {
        let (m, s, u) = (
            rng.random_range(1..5),
            rng.random_range(1..30),
            rng.random_range(1..6),
        );
        let a: Vec<u32> = (0..s).map(|_| rng.random_range(0..5)).collect();
        let total: u32 = a.iter().sum();
        let q = DMatrix::from_fn(s, u, |_, _| rng.random_range(0.0..3.0));
        let y = DMatrix::from_fn(m, u, |_, _| rng.random_range(0.0..20.0));
        let w = DMatrix::from_fn(m, u, |_, _| rng.random_range(0.0..1.0));
        let all = case % 2 == 0;
        let ts: Vec<(u32, u32)> = (0..m)
            .map(|_| {
                let lo = rng
                    .random_range(0..=total / m as u32 / 2 + 1)
                    .min(total / m as u32);
                (lo, lo + rng.random_range(0..=total))
            })
            .collect();
        let Ok(p) = common::problem(&q, a, all, Some(ts), &y, &w) else {
            continue;
        };
        if let Ok(x) = round::construct(&p, &Deadline::after(Duration::from_secs(5))) {
            assert!(p.is_feasible(&round::to_matrix(&p, &x)), "case {case}");
        } else {
            // Refused only when no team fits: then the exact solver finds none either.
            assert!(solve(&p, &Options::default()).is_err(), "case {case}");
        }
    }
}

#[test]
fn lifted_and_direct_relaxations_agree() {
    use muster::allocate::relax;
    for seed in 0..3 {
        let p = fleet(seed, 4, 12, 8).with_dense_hessians(true);
        let direct = relax::solve(&p, None).unwrap();
        let lifted = relax::solve(&p.clone().with_dense_hessians(false), None).unwrap();
        let scale = 1.0 + direct.objective.abs();
        assert!(
            (direct.objective - lifted.objective).abs() <= 1e-5 * scale,
            "direct {} lifted {}",
            direct.objective,
            lifted.objective
        );
        for (a, b) in direct
            .availability_duals
            .iter()
            .zip(&lifted.availability_duals)
        {
            assert!((a - b).abs() <= 1e-3 * (1.0 + a.abs()), "duals {a} vs {b}");
        }
    }
}
