//! The expert simulator: determinism, team distribution, feasibility, optimality of the
//! expert's allocations, and recovery of the hidden trait ordering by the inference.

use muster::{Accumulator, Demonstration, Method, WeightParams};
use muster_paper::sim::{reachable_target, tasks_ordered, Expert, Scenario, Setup};
use nalgebra::DMatrix;
use rand::rngs::StdRng;
use rand::SeedableRng;

fn collect(e: &Expert, n: usize, seed: u64) -> Vec<Demonstration> {
    e.demonstrations(n, seed).map(|d| d.unwrap()).collect()
}

#[test]
fn same_seed_same_demonstrations() {
    let e = Expert::paper(&Scenario::Unique).unwrap();
    let a = collect(&e, 20, 7);
    let b = collect(&e, 20, 7);
    assert_eq!(a, b);
    let c = collect(&e, 20, 8);
    assert_ne!(a, c);
    // The allocations themselves vary from team to team.
    assert!(a.iter().any(|d| d.x() != a[0].x()));

    let s = Setup::paper();
    assert_eq!(reachable_target(&s, 3), reachable_target(&s, 3));
    assert_ne!(reachable_target(&s, 3), reachable_target(&s, 4));
}

#[test]
fn teams_are_nonnegative_and_centred_on_mu() {
    let s = Setup::paper();
    let mut rng = StdRng::seed_from_u64(11);
    let n = 2000;
    let mut sum = DMatrix::zeros(3, 3);
    for _ in 0..n {
        let q = s.draw_team(&mut rng);
        assert_eq!(q.shape(), (3, 3));
        assert!(q.iter().all(|&v| v >= 0.0 && v.is_finite()));
        sum += q;
    }
    let mean = sum / n as f64;
    for i in 0..3 {
        for j in 0..3 {
            let d = (mean[(i, j)] - s.mu[(i, j)]).abs();
            assert!(
                d < 0.2,
                "mean[{i}][{j}] = {} vs mu {}",
                mean[(i, j)],
                s.mu[(i, j)]
            );
        }
    }
}

#[test]
fn truncation_clamps_at_zero() {
    let mu = DMatrix::from_element(1, 2, -1.0);
    let sigma = DMatrix::from_element(1, 2, 0.5);
    let s = Setup::new(mu, sigma, vec![2], 1).unwrap();
    let mut rng = StdRng::seed_from_u64(0);
    for _ in 0..200 {
        let q = s.draw_team(&mut rng);
        assert!(q.iter().all(|&v| v >= 0.0));
    }
}

#[test]
fn target_is_the_random_allocation_mean() {
    // E[X] = 15/4 agents per task and species, column sums of μ are 35: Y* ≈ 131.25.
    let y = reachable_target(&Setup::paper(), muster_paper::sim::TARGET_SEED);
    assert_eq!(y.shape(), (3, 3));
    for v in y.iter() {
        assert!((v - 131.25).abs() < 10.0, "{y}");
    }
}

#[test]
fn demonstrations_are_feasible_and_optimal() {
    let e = Expert::paper(&Scenario::Close).unwrap();
    let mut rng = StdRng::seed_from_u64(5);
    for _ in 0..25 {
        let d = e.demonstrate(&mut rng).unwrap();
        assert_eq!(d.available(), Some(&[15u32, 15, 15][..]));
        assert_eq!((d.tasks(), d.species(), d.traits()), (3, 3, 3));
        for s in 0..3 {
            assert!(d.x().column(s).iter().sum::<u32>() <= 15);
        }
        // No random feasible allocation beats the expert on its own objective.
        let p = e.problem(d.q()).unwrap();
        assert!(p.is_feasible(d.x()));
        let best = p.objective(d.x());
        for _ in 0..50 {
            let x = e.setup.random_allocation(&mut rng);
            assert!(p.objective(&x) >= best - 1e-9 * best.max(1.0));
        }
    }
}

#[test]
fn scenarios_parse() {
    assert_eq!("unique".parse::<Scenario>().unwrap(), Scenario::Unique);
    assert_eq!(Scenario::Single.weights(3), vec![vec![0.0, 1.0, 0.0]; 3]);
    let c: Scenario = "[[1,0,0],[0,1,0],[0,0,1]]".parse().unwrap();
    let e = Expert::paper(&c).unwrap();
    assert_eq!(e.weights, DMatrix::identity(3, 3));
    assert!("nope".parse::<Scenario>().is_err());
    assert!(Expert::paper(&Scenario::Custom(vec![vec![1.0, 2.0]])).is_err());
}

/// The paper reports the true ordering recovered for nearly every task at N = 1000. With
/// the `unique` weights `[0.6, 0.3, 0.1]` the expert tracks trait 0 most closely, so its
/// observed variation is lowest and its learned weight highest.
#[test]
fn inference_recovers_the_ordering() {
    let e = Expert::paper(&Scenario::Unique).unwrap();
    let mut acc = Accumulator::new();
    for d in e.demonstrations(1000, 2024) {
        acc.add(&d.unwrap()).unwrap();
    }
    let st = acc.statistics().unwrap();
    let w = st.weights(Method::Preference, &WeightParams::default());
    let ordered = tasks_ordered(&w, &e.weights);
    let n_ok = ordered.iter().filter(|&&b| b).count();
    assert!(
        n_ok >= 2,
        "only {n_ok}/3 tasks ordered: weights {w:?}, cv_obs {:?}, cv_div {:?}",
        st.cv_obs,
        st.cv_div
    );
    // The observed variation itself is ordered in every task.
    for (m, row) in st.cv_obs.iter().enumerate() {
        let cv: Vec<f64> = row.iter().map(|v| v.unwrap()).collect();
        assert!(cv[0] < cv[1] && cv[1] < cv[2], "task {m}: cv_obs {cv:?}");
    }
}
