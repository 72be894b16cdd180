use super::*;
use crate::allocate::{self, Options, Problem};
use crate::demo::Demonstration;
use crate::infer::Accumulator;
use crate::model::ModelKind;
use nalgebra::DMatrix;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// A small expert of the learner's own family: 2 tasks, 3 species (6 agents each),
/// 3 traits, the squared objective with hidden W* and Y*.
struct Expert {
    w: DMatrix<f64>,
    y: DMatrix<f64>,
}

const MU: [f64; 9] = [10.0, 5.0, 20.0, 5.0, 20.0, 10.0, 20.0, 10.0, 5.0];

impl Expert {
    fn new() -> Expert {
        Expert {
            w: DMatrix::from_row_slice(2, 3, &[0.1, 0.8, 0.1, 0.6, 0.3, 0.1]),
            y: DMatrix::from_row_slice(2, 3, &[60.0, 80.0, 70.0, 80.0, 55.0, 65.0]),
        }
    }

    fn team(rng: &mut StdRng) -> DMatrix<f64> {
        DMatrix::from_fn(3, 3, |s, u| {
            MU[s * 3 + u] * (1.0 + 0.3 * (2.0 * rng.random::<f64>() - 1.0))
        })
    }

    fn solve(&self, q: &DMatrix<f64>, w: &DMatrix<f64>, y: &DMatrix<f64>) -> DMatrix<u32> {
        let p = Problem::new(q, vec![6; 3], false, None, y, w).unwrap();
        let s = allocate::solve(&p, &Options::default()).unwrap();
        assert!(s.optimal);
        s.x
    }

    /// f* of an allocation (the expert's own objective).
    fn cost(&self, q: &DMatrix<f64>, x: &DMatrix<u32>) -> f64 {
        let y = x.map(|v| v as f64) * q;
        self.w.zip_map(&(&self.y - y), |w, d| w * d * d).sum()
    }

    fn demos(&self, n: usize, seed: u64) -> Vec<Demonstration> {
        let mut rng = StdRng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                let q = Expert::team(&mut rng);
                let x = self.solve(&q, &self.w, &self.y);
                Demonstration::new(q, x, Some(vec![6; 3])).unwrap()
            })
            .collect()
    }
}

fn statistics(demos: &[Demonstration]) -> crate::infer::Statistics {
    let mut acc = Accumulator::new();
    acc.add_batch(demos).unwrap();
    acc.statistics().unwrap()
}

/// Mean regret `f*(X) − f*(X_expert)` on fresh teams of allocations made with `w`, `y`.
fn regret(e: &Expert, w: &DMatrix<f64>, y: &DMatrix<f64>, teams: usize) -> (f64, usize) {
    let mut rng = StdRng::seed_from_u64(99);
    let mut total = 0.0;
    let mut same = 0;
    for _ in 0..teams {
        let q = Expert::team(&mut rng);
        let best = e.cost(&q, &e.solve(&q, &e.w, &e.y));
        let got = e.cost(&q, &e.solve(&q, w, y));
        assert!(got >= best - 1e-9 * best.max(1.0));
        total += got - best;
        same += (got <= best + 1e-9 * best.max(1.0)) as usize;
    }
    (total / teams as f64, same)
}

#[test]
fn two_demonstrations_loss_by_hand() {
    // One task, one species, one trait, 5 agents. Demonstrations: Q = 2, X = 3 (Y = 6) and
    // Q = 1, X = 2 (Y = 2). ŝ = 4, CV = 2/4 → c = 0.5; z₁ = (6/4 − 1)/0.5 = 1,
    // z₂ = (2/4 − 1)/0.5 = −1. With one trait W = 1, so f = z² + 2Uz. At U = 0 the best
    // teams reach z = 0 for both (X = 2 and X = 4): L = (1 + 1)/2 = 1, and the subgradient
    // in U is (2·1 + 2·(−1))/2 = 0, so U = 0 is optimal and L = 1 is the minimum (no
    // U makes both demonstrations optimal: demonstration 2 cannot reach z = −U = 1's
    // mirror).
    let d1 = Demonstration::new(
        DMatrix::from_element(1, 1, 2.0),
        DMatrix::from_element(1, 1, 3),
        Some(vec![5]),
    )
    .unwrap();
    let d2 = Demonstration::new(
        DMatrix::from_element(1, 1, 1.0),
        DMatrix::from_element(1, 1, 2),
        Some(vec![5]),
    )
    .unwrap();
    let demos = [d1, d2];
    let sc = Scaling::from_statistics(&statistics(&demos)).unwrap();
    assert!((sc.mean[0][0] - 4.0).abs() < 1e-12 && (sc.spread - 0.5).abs() < 1e-12);
    let fit = fit(&demos, &BatchConfig::default()).unwrap();
    assert!((fit.loss - 1.0).abs() < 1e-9, "loss {}", fit.loss);
    assert!(
        (fit.loss_bound - fit.loss).abs() < 1e-6,
        "exact solves certify it"
    );
    assert!(fit.theta.shift[0][0].abs() < 1e-9);
    assert_eq!(fit.theta.weights[0][0], 1.0);
    assert_eq!(fit.history[0], 1.0);
}

#[test]
fn batch_fit_learns_an_expert_of_its_family() {
    let e = Expert::new();
    let demos = e.demos(60, 1);
    let cfg = BatchConfig {
        max_passes: 80,
        ..BatchConfig::default()
    };
    let fit = fit(&demos, &cfg).unwrap();
    let start = fit.history[0];
    assert!(start > 0.0);
    // Certificate: 0 ≤ loss ≤ loss_bound, and the loss fell by at least 95 %.
    assert!(fit.loss >= 0.0 && fit.loss <= fit.loss_bound + 1e-12);
    assert!(
        fit.loss_bound < 0.05 * start,
        "loss {} (bound {}) from {start}",
        fit.loss,
        fit.loss_bound
    );
    assert!(fit.oracle_calls >= 60 * fit.passes as u64);
    // The learned model allocates fresh teams nearly as the expert does, and better than
    // uniform weights on the mean demonstrated aggregation (no preference).
    let st = statistics(&demos);
    let model = fit.model(&st, crate::infer::WeightParams::default(), 1);
    model.validate().unwrap();
    assert_eq!(model.kind(), ModelKind::Inverse);
    let w = crate::matrix::from_rows("w", &model.weights).unwrap();
    assert!((w.sum() - 2.0).abs() < 1e-9, "weights sum to M");
    let y = crate::matrix::from_rows("y", &model.y_star).unwrap();
    let (learned, same) = regret(&e, &w, &y, 40);
    let (uniform, _) = regret(
        &e,
        &DMatrix::from_element(2, 3, 1.0),
        &st.y_star_matrix(),
        40,
    );
    assert!(
        learned < 0.25 * uniform,
        "regret {learned} vs {uniform} without preferences"
    );
    assert!(same >= 24, "the expert's own team on {same} of 40");
    // The learned weights order the traits as W* does (task 0: trait 1 first; task 1:
    // trait 0 first) once the scale of each trait is taken out.
    assert!(w[(0, 1)] > w[(0, 0)] && w[(0, 1)] > w[(0, 2)], "{w}");
    assert!(w[(1, 0)] > w[(1, 2)], "{w}");
}

#[test]
fn online_learner_improves_on_its_start() {
    let e = Expert::new();
    let demos = e.demos(150, 2);
    let sc = Scaling::from_statistics(&statistics(&demos[..30])).unwrap();
    let mut online = Online::new(sc, Theta::uniform(2, 3), OnlineConfig::default()).unwrap();
    let mut losses = Vec::new();
    for d in &demos {
        let s = online.learn(d).unwrap();
        assert!(s.loss >= 0.0 && s.loss <= s.loss_bound + 1e-12);
        losses.push(s.loss);
    }
    let early: f64 = losses[..30].iter().sum::<f64>() / 30.0;
    let late: f64 = losses[120..].iter().sum::<f64>() / 30.0;
    assert!(late < 0.5 * early, "late {late} vs early {early}");
    let f = online.fit();
    assert_eq!(f.mode, Mode::Online);
    assert_eq!((f.demonstrations, f.oracle_calls), (150, 150));
    let st = statistics(&demos);
    let model = f.model(&st, crate::infer::WeightParams::default(), 1);
    let w = crate::matrix::from_rows("w", &model.weights).unwrap();
    let y = crate::matrix::from_rows("y", &model.y_star).unwrap();
    let (learned, _) = regret(&e, &w, &y, 30);
    let (uniform, _) = regret(
        &e,
        &DMatrix::from_element(2, 3, 1.0),
        &st.y_star_matrix(),
        30,
    );
    assert!(learned < uniform, "regret {learned} vs {uniform}");
}

#[test]
fn bad_input_is_refused_with_clear_errors() {
    assert!(matches!(
        fit(&[], &BatchConfig::default()),
        Err(crate::error::Error::Invalid(_))
    ));
    let e = Expert::new();
    let mut demos = e.demos(3, 3);
    demos.push(
        Demonstration::new(
            DMatrix::from_element(1, 2, 1.0),
            DMatrix::from_element(2, 1, 1),
            None,
        )
        .unwrap(),
    );
    let err = fit(&demos, &BatchConfig::default()).unwrap_err();
    assert!(err.to_string().contains("3"), "{err}");
    let bad = BatchConfig {
        step_cap: 0.0,
        ..BatchConfig::default()
    };
    assert!(fit(&demos[..3], &bad).is_err());
    // No pass: the start itself, its loss measured.
    let none = fit(
        &demos[..3],
        &BatchConfig {
            max_passes: 0,
            ..BatchConfig::default()
        },
    )
    .unwrap();
    assert_eq!((none.passes, none.theta.clone()), (0, Theta::uniform(2, 3)));
    assert!(none.history.is_empty() && none.loss > 0.0);
    let sc = Scaling::from_statistics(&statistics(&demos[..3])).unwrap();
    let mut online =
        Online::new(sc.clone(), Theta::uniform(2, 3), OnlineConfig::default()).unwrap();
    assert!(online.learn(&demos[3]).is_err());
    assert_eq!(online.steps(), 0, "a refused demonstration changes nothing");
    assert!(Online::new(sc, Theta::uniform(3, 3), OnlineConfig::default()).is_err());
}

#[test]
fn model_document_round_trips_and_is_checked() {
    let e = Expert::new();
    let demos = e.demos(20, 4);
    let cfg = BatchConfig {
        max_passes: 5,
        ..BatchConfig::default()
    };
    let fit = fit(&demos, &cfg).unwrap();
    let model = fit.model(
        &statistics(&demos),
        crate::infer::WeightParams::default(),
        3,
    );
    let text = model.to_json_pretty();
    let back = crate::model::Model::from_json(&text).unwrap();
    assert_eq!(back, model);
    assert!(back.inverse.as_ref().unwrap().history.is_empty());
    // A fit whose weights leave the simplex is refused.
    let mut broken = model.clone();
    broken.inverse.as_mut().unwrap().theta.weights[0][0] += 0.5;
    assert!(broken.validate().is_err());
    // A model/2 document cannot carry a fit.
    let mut v2 = model;
    v2.format = crate::model::MODEL_FORMAT_V2.into();
    assert!(v2.validate().is_err());
}

#[test]
fn pool_steps_keep_the_certified_loss_and_need_fewer_passes() {
    // The same expert as above: steps on the pools' model of the loss between oracle
    // passes reach the same 95 % fall of the loss, and the loss reported is still that of
    // an oracle pass (certified, not the model's).
    let e = Expert::new();
    let demos = e.demos(60, 1);
    let plain = fit(
        &demos,
        &BatchConfig {
            max_passes: 80,
            ..BatchConfig::default()
        },
    )
    .unwrap();
    let pooled = fit(
        &demos,
        &BatchConfig {
            max_passes: 80,
            pool_steps: 4,
            ..BatchConfig::default()
        },
    )
    .unwrap();
    let start = pooled.history[0];
    assert_eq!(start, plain.history[0], "same start");
    assert!(pooled.loss >= 0.0 && pooled.loss <= pooled.loss_bound + 1e-12);
    assert!(
        pooled.loss_bound < 0.05 * start,
        "loss {} (bound {}) from {start}",
        pooled.loss,
        pooled.loss_bound
    );
    // Passes needed to reach 10 % of the start: never more than without pool steps.
    let reach = |h: &[f64]| h.iter().position(|&l| l <= 0.1 * start).unwrap_or(h.len());
    assert!(
        reach(&pooled.history) <= reach(&plain.history),
        "pool steps reach 10 % at pass {} vs {}",
        reach(&pooled.history),
        reach(&plain.history)
    );
}

#[test]
fn task_norm_refinement_fits_a_task_norm_expert_better() {
    // An expert who minimises task norms with one dominant trait per task: the squared
    // fit is a surrogate; its refinement in the task-norm family lowers the task-norm
    // loss, certifies it, and the model says to allocate with task norms.
    use crate::allocate::Objective;
    let w_star = DMatrix::from_row_slice(2, 3, &[0.05, 0.9, 0.05, 0.8, 0.1, 0.1]);
    let e = Expert::new();
    let mut rng = StdRng::seed_from_u64(3);
    let demos: Vec<Demonstration> = (0..60)
        .map(|_| {
            let q = Expert::team(&mut rng);
            let sol = crate::allocate::solve_with(
                Objective::TaskNorms,
                &q,
                vec![6; 3],
                false,
                None,
                &e.y,
                &w_star,
                &crate::allocate::Options::default(),
            )
            .unwrap();
            Demonstration::new(q, sol.x, Some(vec![6; 3])).unwrap()
        })
        .collect();
    let squared = fit(
        &demos,
        &BatchConfig {
            max_passes: 40,
            ..BatchConfig::default()
        },
    )
    .unwrap();
    let r = refine_task_norms(&demos, &squared, &NormConfig::default()).unwrap();
    assert!(r.loss >= 0.0 && r.loss <= r.loss_bound + 1e-12, "{r:?}");
    assert!(r.start_loss > 0.0);
    assert!(
        r.loss < 0.5 * r.start_loss,
        "{} from {}",
        r.loss,
        r.start_loss
    );
    let st = statistics(&demos);
    let model = r.model(&squared, &st, crate::infer::WeightParams::default(), 1);
    model.validate().unwrap();
    assert_eq!(model.objective(), Objective::TaskNorms);
    assert_eq!(model.kind(), ModelKind::Inverse);
    let fit_doc = model.inverse.as_ref().unwrap();
    assert_eq!(fit_doc.mode, super::Mode::TaskNorms);
    assert_eq!(fit_doc.oracle_calls, squared.oracle_calls + r.oracle_calls);
    // Its weights order each task's traits as W* does.
    for m in 0..2 {
        let top = (0..3)
            .max_by(|&a, &b| model.weights[m][a].total_cmp(&model.weights[m][b]))
            .unwrap();
        assert_eq!(top, [1, 0][m], "task {m}: {:?}", model.weights[m]);
    }
}

/// Every assignment of `n` individual agents to 2 tasks of 2 each (assign_all), by
/// enumeration.
fn two_by_two(n: usize) -> Vec<DMatrix<u32>> {
    (0u32..1 << n)
        .filter(|mask| mask.count_ones() as usize == n / 2)
        .map(|mask| DMatrix::from_fn(2, n, |m, s| ((mask >> s & 1) == m as u32) as u32))
        .collect()
}

/// The loss-augmented oracle: with margin γ its best value is
/// `min_X f_θ(X) − γ·Δ(X, X_i)` over every feasible team (found here by enumeration,
/// f_θ by `Theta::value` of each team's features), its lower bound is below that, and
/// the loss term `f_θ(X_i) − best` is the structured hinge (≥ 0, and ≥ γ·Δ of the
/// enumerated argmin minus its f_θ advantage).
#[test]
fn the_loss_augmented_oracle_minimises_f_minus_the_margin_times_the_agents_moved() {
    let mut rng = StdRng::seed_from_u64(4);
    let n = 4;
    let demos: Vec<Demonstration> = (0..6)
        .map(|_| {
            let q = DMatrix::from_fn(n, 3, |_, _| rng.random_range(0.5..5.0));
            let x = two_by_two(n)[rng.random_range(0..6)].clone();
            Demonstration::new(q, x, Some(vec![1; n])).unwrap()
        })
        .collect();
    let st = statistics(&demos);
    let scaling = Scaling::from_statistics(&st).unwrap();
    let theta = Theta {
        weights: vec![vec![0.5, 0.3, 0.2], vec![0.2, 0.2, 0.6]],
        shift: vec![vec![0.05, -0.02, 0.0], vec![0.0, 0.03, -0.04]],
    };
    let terms = theta.allocation(&scaling);
    let c = Constraints {
        assign_all: true,
        task_sizes: TaskSizes::AsDemonstrated,
    };
    for gamma in [0.0, 0.05, 0.5, 5.0] {
        let opts = OracleOptions::default().with_margin(gamma);
        for d in &demos {
            let mut p = oracle::Prepared::new(d, &scaling, &c);
            let a = p.ask(&theta, &terms, &scaling, &opts).unwrap();
            let mut z = Vec::new();
            let best = two_by_two(n)
                .iter()
                .map(|x| {
                    scaling.features(&(x.map(|v| v as f64) * d.q()), &mut z);
                    theta.value(&z) - gamma * oracle::moved(x, d.x())
                })
                .fold(f64::INFINITY, f64::min);
            let tol = 1e-9 * (1.0 + best.abs());
            assert!(
                (a.best - best).abs() <= tol,
                "γ {gamma}: {} vs {best}",
                a.best
            );
            assert!(a.lower <= a.best + tol && a.lower >= best - 1e-6 * (1.0 + best.abs()));
            assert!(a.demo - a.best >= -tol);
        }
    }
    // Species available more than once: refused with a clear error.
    let q = DMatrix::from_element(2, 3, 1.0);
    let d = Demonstration::new(
        q,
        DMatrix::from_row_slice(2, 2, &[2, 0, 0, 1]),
        Some(vec![2, 1]),
    )
    .unwrap();
    let mut p = oracle::Prepared::new(&d, &scaling, &Constraints::default());
    let e = p.ask(
        &theta,
        &terms,
        &scaling,
        &OracleOptions::default().with_margin(0.1),
    );
    assert!(e.unwrap_err().to_string().contains("individual agents"));
}

/// Individual agents of 3 traits; the "expert" puts the 2 agents of highest trait 0 on
/// task 0 and the other 2 on task 1 (the placement of the per-agent scores
/// `β = [[1, 0, 0], [0, 0, 0]]`).
fn ranked_by_trait_0(n: usize, seed: u64) -> Vec<Demonstration> {
    let mut rng = StdRng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let q: DMatrix<f64> = DMatrix::from_fn(4, 3, |_, _| rng.random_range(0.5..5.0));
            let mut order: Vec<usize> = (0..4).collect();
            order.sort_by(|&a, &b| q[(b, 0)].total_cmp(&q[(a, 0)]));
            let x = DMatrix::from_fn(2, 4, |m, s| {
                let rank = order.iter().position(|&o| o == s).unwrap();
                ((rank < 2) == (m == 0)) as u32
            });
            Demonstration::new(q, x, Some(vec![1; 4])).unwrap()
        })
        .collect()
}

/// A start from per-agent scores: the scaled point is at least as good as the uniform
/// one on the training loss, scores that express the expert place fresh teams as it
/// does, and scores of the wrong shape are refused.
#[test]
fn a_start_from_scores_is_scaled_to_the_least_loss_on_its_segment() {
    let demos = ranked_by_trait_0(24, 9);
    let cfg = BatchConfig {
        constraints: Constraints {
            assign_all: true,
            task_sizes: TaskSizes::AsDemonstrated,
        },
        max_passes: 1,
        threads: 1,
        margin: 0.3,
        target_box: 10.0,
        ..BatchConfig::default()
    };
    let plain = fit(&demos, &cfg).unwrap();
    let started = fit(
        &demos,
        &BatchConfig {
            start_scores: Some(vec![vec![1.0, 0.0, 0.0], vec![0.0; 3]]),
            ..cfg.clone()
        },
    )
    .unwrap();
    assert!(started.history[0] <= plain.history[0] + 1e-12);
    assert!(
        started.oracle_calls > plain.oracle_calls,
        "the search asks the oracle"
    );
    let fresh = ranked_by_trait_0(40, 10);
    assert_eq!(agreement(&started, &fresh, &cfg).unwrap(), 1.0);
    // Scores pointing the other way start no better than uniform: the search keeps the
    // uniform point or one near it.
    let wrong = fit(
        &demos,
        &BatchConfig {
            start_scores: Some(vec![vec![-1.0, 0.0, 0.0], vec![0.0; 3]]),
            ..cfg.clone()
        },
    )
    .unwrap();
    assert!(wrong.history[0] <= plain.history[0] + 1e-12);
    let e = fit(
        &demos,
        &BatchConfig {
            start_scores: Some(vec![vec![1.0, 0.0, 0.0]]),
            ..cfg.clone()
        },
    );
    assert!(matches!(e, Err(crate::error::Error::Dimension(_))), "{e:?}");
}

/// [`ranked_by_trait_0`]'s 24 demonstrations of seed 9, and a learner for them: every
/// agent placed at the sizes demonstrated, 5 passes, one thread.
fn ranked_setup() -> (Vec<Demonstration>, BatchConfig) {
    let cfg = BatchConfig {
        constraints: Constraints {
            assign_all: true,
            task_sizes: TaskSizes::AsDemonstrated,
        },
        max_passes: 5,
        threads: 1,
        ..BatchConfig::default()
    };
    (ranked_by_trait_0(24, 9), cfg)
}

/// The pass cap searched with γ and κ: the innermost dimension of the grid, each fit of a
/// candidate capped at its own, and the choice one of the candidates.
#[test]
fn the_pass_cap_is_searched_as_the_innermost_dimension() {
    let (demos, cfg) = ranked_setup();
    let search = MarginSearch {
        candidates: vec![0.3, 1.0],
        target_boxes: vec![10.0],
        folds: 3,
        seed: 1,
        max_passes: 5,
        passes: vec![0, 3],
        widest: false,
    };
    let with_passes = select_margin(&demos, &cfg, &search).unwrap();
    let tried: Vec<(f64, usize)> = with_passes
        .agreement
        .iter()
        .map(|c| (c.margin, c.passes))
        .collect();
    assert_eq!(tried, [(0.3, 0), (0.3, 3), (1.0, 0), (1.0, 3)]);
    assert!(search.passes.contains(&with_passes.passes));
    for c in &with_passes.agreement {
        assert!((0.0..=1.0).contains(&c.agreement), "{c:?}");
    }
}

/// The widest start: the fit returns [`Theta::from_scores`]'s point itself, with no
/// search of the segment and no pass, and the search scores it once per box, after the
/// grid, with no pass; a split without scores scores the uniform point there.
#[test]
fn the_widest_start_is_the_scores_own_point_and_a_candidate_per_box() {
    let (demos, cfg) = ranked_setup();
    let scores = vec![vec![1.0, 0.0, 0.0], vec![0.0; 3]];
    let widest = BatchConfig {
        start_scores: Some(scores.clone()),
        start_widest: true,
        max_passes: 0,
        target_box: 10.0,
        ..cfg.clone()
    };
    let fitted = fit(&demos, &widest).unwrap();
    let sc = Scaling::from_statistics(&statistics(&demos)).unwrap();
    let by_hand = Theta::from_scores(&sc, &scores, 10.0, true).unwrap();
    assert_eq!(fitted.theta, by_hand);
    assert_eq!(fitted.passes, 0);
    assert_eq!(
        fitted.oracle_calls as usize,
        demos.len(),
        "one pass to measure its loss"
    );
    assert_eq!(
        agreement(&fitted, &ranked_by_trait_0(40, 10), &cfg).unwrap(),
        1.0
    );
    let split = |start_scores| Split {
        train: demos[..16].to_vec(),
        held: demos[16..].to_vec(),
        start_scores,
    };
    let search = MarginSearch {
        candidates: vec![0.3, 1.0],
        target_boxes: vec![1.0, 10.0],
        passes: vec![2],
        widest: true,
        ..MarginSearch::default()
    };
    let choice = select_margin_on(&[split(Some(scores.clone()))], &cfg, &search).unwrap();
    let tried: Vec<(f64, f64, usize, bool)> = choice
        .agreement
        .iter()
        .map(|c| (c.margin, c.target_box, c.passes, c.widest))
        .collect();
    assert_eq!(
        tried,
        [
            (0.3, 1.0, 2, false),
            (0.3, 10.0, 2, false),
            (1.0, 1.0, 2, false),
            (1.0, 10.0, 2, false),
            (0.3, 1.0, 0, true),
            (0.3, 10.0, 0, true),
        ]
    );
    let last = choice.agreement[5];
    let held = agreement(
        &fit(
            &demos[..16],
            &BatchConfig {
                margin: 0.3,
                ..widest.clone()
            },
        )
        .unwrap(),
        &demos[16..],
        &cfg,
    )
    .unwrap();
    assert_eq!(last.agreement, held);
    if choice.widest {
        assert_eq!(choice.passes, 0);
    }
    let uniform = select_margin_on(&[split(None)], &cfg, &search).unwrap();
    let plain = agreement(
        &fit(
            &demos[..16],
            &BatchConfig {
                max_passes: 0,
                ..cfg.clone()
            },
        )
        .unwrap(),
        &demos[16..],
        &cfg,
    )
    .unwrap();
    assert_eq!(uniform.agreement[5].agreement, plain);
}

/// The margin search: fits only on the demonstrations it is given, returns one of its
/// candidates with the agreement of each (a share in [0, 1]), and refuses bad settings.
#[test]
fn the_margin_is_chosen_by_cross_validation_among_the_candidates() {
    let (demos, cfg) = ranked_setup();
    let search = MarginSearch {
        candidates: vec![0.0, 0.3],
        target_boxes: vec![1.0, 10.0],
        folds: 3,
        seed: 1,
        max_passes: 5,
        passes: Vec::new(),
        widest: false,
    };
    let choice = select_margin(&demos, &cfg, &search).unwrap();
    assert_eq!(
        choice.passes, cfg.max_passes,
        "not searched: the learner's own"
    );
    assert!(search.candidates.contains(&choice.margin));
    assert!(search.target_boxes.contains(&choice.target_box));
    // The grid, γ outer: (0, 1), (0, 10), (0.3, 1), (0.3, 10).
    let pairs: Vec<(f64, f64)> = choice
        .agreement
        .iter()
        .map(|p| (p.margin, p.target_box))
        .collect();
    assert_eq!(pairs, [(0.0, 1.0), (0.0, 10.0), (0.3, 1.0), (0.3, 10.0)]);
    for c in &choice.agreement {
        assert!((0.0..=1.0).contains(&c.agreement), "{c:?}");
        assert_eq!(c.passes, 5, "capped by the search's max_passes");
    }
    let best = choice
        .agreement
        .iter()
        .map(|p| p.agreement)
        .fold(0.0, f64::max);
    let first = choice
        .agreement
        .iter()
        .find(|p| p.agreement == best)
        .unwrap();
    assert_eq!(
        (first.margin, first.target_box),
        (choice.margin, choice.target_box)
    );
    // A fitted model agrees with its own demonstrations better than chance (a random
    // split of 4 agents into 2 and 2 places each agent right with probability ½).
    let fitted = fit(
        &demos,
        &BatchConfig {
            margin: 0.3,
            ..cfg.clone()
        },
    )
    .unwrap();
    assert!(agreement(&fitted, &demos, &cfg).unwrap() > 0.6);
    let bad = |s: MarginSearch| select_margin(&demos, &cfg, &s).is_err();
    assert!(bad(MarginSearch {
        folds: 1,
        ..search.clone()
    }));
    assert!(bad(MarginSearch {
        candidates: vec![],
        ..search.clone()
    }));
    assert!(bad(MarginSearch {
        candidates: vec![-1.0],
        ..search.clone()
    }));
    assert!(bad(MarginSearch {
        target_boxes: vec![0.0],
        ..search.clone()
    }));
    // Splits given by the caller: the same grid, scored on each split's held side only.
    let splits = vec![
        Split {
            train: demos[..16].to_vec(),
            held: demos[16..].to_vec(),
            start_scores: None,
        },
        Split {
            train: demos[8..].to_vec(),
            held: demos[..8].to_vec(),
            start_scores: None,
        },
    ];
    let on = select_margin_on(&splits, &cfg, &search).unwrap();
    assert_eq!(on.agreement.len(), 4);
    for &Candidate {
        margin: g,
        target_box: k,
        agreement: a,
        ..
    } in &on.agreement
    {
        let inner = BatchConfig {
            margin: g,
            target_box: k,
            ..cfg.clone()
        };
        let by_hand = (agreement(
            &fit(&splits[0].train, &inner).unwrap(),
            &splits[0].held,
            &cfg,
        )
        .unwrap()
            + agreement(
                &fit(&splits[1].train, &inner).unwrap(),
                &splits[1].held,
                &cfg,
            )
            .unwrap())
            / 2.0;
        assert!(
            (a - by_hand).abs() < 1e-12,
            "γ {g}, κ {k}: {a} vs {by_hand}"
        );
    }
    let empty = vec![Split {
        train: demos.clone(),
        held: Vec::new(),
        start_scores: None,
    }];
    assert!(select_margin_on(&empty, &cfg, &search).is_err());
    assert!(select_margin_on(&[], &cfg, &search).is_err());
    // A target box out of range is refused by the learner too.
    let zero_box = BatchConfig {
        target_box: 0.0,
        ..cfg.clone()
    };
    assert!(fit(&demos, &zero_box).is_err());
}
