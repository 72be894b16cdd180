//! Reduced versions of the paper's experiments, asserting the qualitative claims.

use muster::infer::WeightParams;
use muster_paper::experiment::paper::Construction;
use muster_paper::experiment::{fifa, mean, paper};
use muster_paper::sim::Noise;
use std::path::Path;

/// Inverse-learner settings for the tests that are not about it: few passes, no
/// inverse ordering accuracy.
fn quick_inverse() -> paper::InverseSettings {
    paper::InverseSettings {
        max_passes: 20,
        repetitions: 0,
        ..paper::InverseSettings::default()
    }
}

/// The authors' construction at reduced size: inverse optimisation closes most of the
/// gap between no preference and the oracle, more than the scaled formula, and its loss
/// falls and is certified.
#[test]
fn inverse_closes_most_of_the_gap() {
    let cfg = paper::Config {
        construction: Construction::Authors,
        scenarios: vec!["equal_perm".into()],
        repetitions: 1,
        n_max: 200,
        step: 100,
        test_teams: 40,
        seed: 7,
        inverse: paper::InverseSettings {
            max_passes: 60,
            repetitions: 1,
            ..paper::InverseSettings::default()
        },
        ..paper::Config::default()
    };
    let r = paper::run(&cfg, &|| {}).unwrap();
    let s = &r.scenarios[0];
    assert_eq!(r.methods.len(), 6);
    let closed = |m: &str| s.gap.closed[m].expect("a gap");
    assert!(s.gap.relative > 0.3, "{:?}", s.gap);
    assert!(closed("inverse") > 0.85, "{:?}", s.gap);
    assert!(closed("inverse") > closed("preference"), "{:?}", s.gap);
    assert!((closed("oracle") - 1.0).abs() < 1e-12);
    let f = &s.inverse_fit;
    assert!(
        f.loss <= f.loss_bound + 1e-12 && f.loss < 0.5 * f.start_loss,
        "{f:?}"
    );
    assert!(s.cost["inverse"].oracle_calls >= 200);
    // The authors' expert minimises task norms: the fit is refined in that family, its
    // loss there falls and is certified, and inverse allocates with task norms.
    let refined = s
        .inverse_refined
        .as_ref()
        .expect("refined in the task-norm family");
    assert!(
        refined.loss <= refined.loss_bound + 1e-12 && refined.loss <= refined.start_loss,
        "{refined:?}"
    );
    assert_eq!(
        s.objectives["inverse"],
        muster::allocate::Objective::TaskNorms
    );
    // The inverse weights put the dominant trait of each task first.
    for (m, row) in s.inverse_weights.iter().enumerate() {
        let top = (0..3).max_by(|&a, &b| row[a].total_cmp(&row[b])).unwrap();
        let truth = (0..3)
            .max_by(|&a, &b| s.true_weights[m][a].total_cmp(&s.true_weights[m][b]))
            .unwrap();
        assert_eq!(top, truth, "task {m}: inverse {row:?}");
    }
    assert_eq!(s.accuracy_inverse.len(), 2);
    let dir = tempfile::tempdir().unwrap();
    paper::write(&r, dir.path()).unwrap();
    let report = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    assert!(report.contains("## Gap closed") && report.contains("inverse_online"));
}

/// A noisy expert: the loss no longer reaches 0, and the inverse learner still beats
/// no preference.
#[test]
fn noisy_expert_leaves_a_loss_and_inverse_still_helps() {
    let cfg = paper::Config {
        construction: Construction::Paper,
        scenarios: vec!["single".into()],
        repetitions: 1,
        n_max: 150,
        step: 150,
        test_teams: 30,
        seed: 11,
        inverse: paper::InverseSettings {
            max_passes: 40,
            repetitions: 0,
            ..paper::InverseSettings::default()
        },
        noise: "mistakes:0.3".parse().unwrap(),
        ..paper::Config::default()
    };
    let r = paper::run(&cfg, &|| {}).unwrap();
    let s = &r.scenarios[0];
    assert!(s.inverse_fit.loss > 1e-6, "{:?}", s.inverse_fit);
    let closed = s.gap.closed["inverse"].expect("a gap");
    assert!(closed > 0.5, "{:?}", s.gap);
}

#[test]
fn preference_beats_no_preference_in_the_simulator() {
    let cfg = paper::Config {
        construction: Construction::Paper,
        scenarios: vec!["single".into()],
        repetitions: 1,
        n_max: 300,
        step: 100,
        test_teams: 60,
        seed: 3,
        inverse: quick_inverse(),
        ..paper::Config::default()
    };
    let r = paper::run(&cfg, &|| {}).unwrap();
    let s = &r.scenarios[0];
    let all = |k: &str| -> Vec<f64> { s.errors[k].iter().flatten().copied().collect() };
    let (pref, nopref) = (mean(&all("preference")), mean(&all("no_preference")));
    assert!(pref < nopref, "preference {pref} vs no_preference {nopref}");
    let dir = tempfile::tempdir().unwrap();
    paper::write(&r, dir.path()).unwrap();
    for f in [
        "report.md",
        "results.json",
        "accuracy.svg",
        "weight_function.svg",
        "errors_single.svg",
    ] {
        assert!(dir.path().join(f).metadata().unwrap().len() > 100, "{f}");
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("results.json")).unwrap())
            .unwrap();
    assert_eq!(
        json["scenarios"][0]["errors"]["preference"][0]
            .as_array()
            .unwrap()
            .len(),
        60
    );
    let pairs = &json["scenarios"][0]["p_values"][0]["pairs"];
    assert_eq!(pairs.as_array().unwrap().len(), 3);
    assert!(pairs[1]["one_sided"].as_f64().unwrap() <= pairs[1]["two_sided"].as_f64().unwrap());
}

/// The authors' construction at reduced size: the learned per-task preferences make the
/// allocations measurably better than the no-preference baseline (the pattern of Table I).
#[test]
fn authors_construction_shows_the_preference_effect() {
    let cfg = paper::Config {
        construction: Construction::Authors,
        params: WeightParams::scaled(),
        scenarios: vec!["equal_perm".into()],
        repetitions: 1,
        n_max: 200,
        step: 200,
        test_teams: 40,
        seed: 7,
        objective: None,
        inverse: quick_inverse(),
        noise: Noise::None,
    };
    let r = paper::run(&cfg, &|| {}).unwrap();
    let s = &r.scenarios[0];
    let all = |k: &str| -> Vec<f64> { s.errors[k].iter().flatten().copied().collect() };
    let (pref, nopref) = (mean(&all("preference")), mean(&all("no_preference")));
    assert!(
        pref < 0.8 * nopref,
        "preference {pref} vs no_preference {nopref}"
    );
    for (m, t) in s.p_values.iter().enumerate() {
        // Pair 2 of Table I: no_preference vs preference.
        assert_eq!(
            (t.pairs[1].a.as_str(), t.pairs[1].b.as_str()),
            ("no_preference", "preference")
        );
        assert!(t.pairs[1].two_sided < 1e-2, "task {m}: {:?}", t.pairs[1]);
    }
    // The dominant trait of each task gets the largest learned weight.
    for (m, row) in s.learned_weights.iter().enumerate() {
        let top = (0..3).max_by(|&a, &b| row[a].total_cmp(&row[b])).unwrap();
        let truth = (0..3)
            .max_by(|&a, &b| s.true_weights[m][a].total_cmp(&s.true_weights[m][b]))
            .unwrap();
        assert_eq!(top, truth, "task {m}: learned {row:?}");
    }
}

#[test]
fn ordering_accuracy_grows_with_n() {
    let cfg = paper::Config {
        construction: Construction::Paper,
        scenarios: vec!["unique".into()],
        repetitions: 4,
        n_max: 500,
        step: 100,
        test_teams: 2,
        seed: 5,
        inverse: quick_inverse(),
        ..paper::Config::default()
    };
    let r = paper::run(&cfg, &|| {}).unwrap();
    let acc = &r.scenarios[0].accuracy;
    let (first, last) = (acc[0].1, acc[acc.len() - 1].1);
    assert!(last >= first, "{acc:?}");
    assert!(last >= 0.75, "{acc:?}");
}

#[test]
fn fifa_study_places_most_players() {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/fifa20/players_20.csv");
    if !path.exists() {
        eprintln!("skipping: {} not found", path.display());
        return;
    }
    let ds = muster_paper::fifa::Dataset::load(&path).unwrap();
    let cfg = fifa::Config {
        folds: 4,
        train_lineups: 200,
        test_lineups: 5,
        top_k: vec![1, 37],
        inverse: Some(fifa::InverseSettings {
            max_passes: 3,
            batch: 50,
            warmup: 50,
            pass_candidates: vec![0, 3],
            ..fifa::InverseSettings::default()
        }),
        ..fifa::Config::default()
    };
    let r = fifa::run(&ds, &cfg, |_, _| {}).unwrap();
    // Random placement gets about 37/121 ≈ 31% right; the learned expert far more.
    assert!(r.methods[0].mean_score > 0.5, "{}", r.methods[0].mean_score);
    assert_eq!(r.methods[0].scores.len(), 20);
    assert!((r.methods[1].normalized_score - 1.0).abs() < 1e-12);
    // k = 37 keeps every trait: the same allocations as the full preference weights.
    assert_eq!(r.top_k[1].scores, r.methods[0].scores);
    let dir = tempfile::tempdir().unwrap();
    fifa::write(&r, dir.path()).unwrap();
    let report = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    assert!(report.contains("Top-k trait pruning"));
    assert!(report.contains("Formulas side by side"));
    let names: Vec<&str> = r.formulas.iter().map(|v| v.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "paper:preference",
            "paper:no_inherent_diversity",
            "scaled:preference",
            "scaled:no_inherent_diversity",
            "authors_fifa:preference",
            "authors_fifa:no_inherent_diversity"
        ]
    );
    // The main comparison runs the scaled formula: its preference scores are the variant's.
    assert_eq!(r.formulas[2].scores, r.methods[0].scores);
    // The inverse learners are scored on the same line-ups, and their cost is reported.
    let inv: Vec<&str> = r.inverse.iter().map(|v| v.name.as_str()).collect();
    assert_eq!(inv, ["inverse", "inverse_online"]);
    assert!(r.inverse.iter().all(|v| v.scores.len() == 20));
    assert!(r.inverse[0].mean_score > 0.4, "{}", r.inverse[0].mean_score);
    assert_eq!(r.inverse_tests.len(), 4);
    let c = &r.cost["inverse"];
    assert!(c.oracle_calls >= 4 * 200 && c.loss <= c.loss_bound + 1e-12);
    assert_eq!(r.cost["inverse_online"].oracle_calls, 4 * 200);
    assert!(report.contains("## Inverse optimisation"));
    // The per-player classifiers: scored on the same line-ups, far above random placement
    // (LDA and logistic regression reach about 9.6 of 11 on the full study), tested
    // against preference, the scaled formula and both inverse learners.
    let cls: Vec<&str> = r.classifiers.iter().map(|v| v.name.as_str()).collect();
    assert_eq!(cls, ["classifier:lda", "classifier:logistic"]);
    for v in &r.classifiers {
        assert_eq!(v.scores.len(), 20);
        assert_eq!(v.optimal, 20);
        assert!(v.mean_score > 0.6, "{}: {}", v.name, v.mean_score);
    }
    assert_eq!(r.classifier_tests.len(), 2 * 4);
    assert!(r.cost["classifiers"].seconds > 0.0);
    assert!(report.contains("## Per-player classifiers"));
    // The batch learner's margin, target box and pass cap, chosen in each fold on the
    // grid of the default candidates (γ outer) by splits of that fold's training players,
    // then the widest start itself per box.
    assert_eq!(r.margins.len(), 4);
    let grid: Vec<(f64, f64, usize, bool)> = [0.3, 1.0, 3.0]
        .iter()
        .flat_map(|&g| [1.0, 100.0].map(|k| (g, k)))
        .flat_map(|(g, k)| [0, 3].map(|p| (g, k, p, false)))
        .chain([1.0, 100.0].map(|k| (0.3, k, 0, true)))
        .collect();
    for m in &r.margins {
        let tried: Vec<(f64, f64, usize, bool)> = m
            .agreement
            .iter()
            .map(|c| (c.margin, c.target_box, c.passes, c.widest))
            .collect();
        assert_eq!(tried, grid, "{m:?}");
        let chosen = (m.margin, m.target_box, m.passes, m.widest);
        assert!(grid.contains(&chosen), "{m:?}");
        assert!(
            m.agreement
                .iter()
                .all(|c| (0.0..=1.0).contains(&c.agreement)),
            "{m:?}"
        );
    }
    assert!(report.contains("chosen in each fold by cross-validation"));
    // It starts from the logistic regression's scores by default: at least as good as
    // that classifier's placements less a few players on 20 line-ups.
    assert!(report.contains("starting from the per-player scores of the logistic"));
    assert!(
        r.inverse[0].mean_score > r.classifiers[1].mean_score - 0.1,
        "{} vs {}",
        r.inverse[0].mean_score,
        r.classifiers[1].mean_score
    );
    assert!(report.contains("Traits used: 37 of 37."));
    assert_eq!(r.traits.len(), 37);
    assert!(r.left_out.is_empty());
}

/// The full study's inverse learners and classifiers (about 3 min in the test profile):
/// `cargo test --workspace --all-features --test it -- --ignored fifa_full --nocapture`,
/// with `FIFA_SEED`, `FIFA_MARGINS` and `FIFA_BOXES` (comma-separated candidates) and
/// `FIFA_PASSES` and `FIFA_PASS_CANDIDATES` to vary the seed, the margin search and the
/// batch learner's pass cap.
#[test]
#[ignore]
fn fifa_full_study_figures() {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/fifa20/players_20.csv");
    let ds = muster_paper::fifa::Dataset::load(&path).unwrap();
    let seed: u64 = std::env::var("FIFA_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let margins: Vec<f64> = std::env::var("FIFA_MARGINS")
        .ok()
        .map(|s| s.split(',').filter_map(|v| v.parse().ok()).collect())
        .unwrap_or_else(|| fifa::InverseSettings::default().margins);
    let cfg = fifa::Config {
        seed,
        top_k: vec![37],
        formula_variants: false,
        inverse: Some(fifa::InverseSettings {
            margins,
            target_boxes: std::env::var("FIFA_BOXES")
                .ok()
                .map(|s| s.split(',').filter_map(|v| v.parse().ok()).collect())
                .unwrap_or_else(|| fifa::InverseSettings::default().target_boxes),
            max_passes: std::env::var("FIFA_PASSES")
                .ok()
                .and_then(|s| s.parse().ok())
                .unwrap_or(40),
            pass_candidates: std::env::var("FIFA_PASS_CANDIDATES")
                .ok()
                .map(|s| s.split(',').filter_map(|v| v.parse().ok()).collect())
                .unwrap_or_else(|| fifa::InverseSettings::default().pass_candidates),
            ..fifa::InverseSettings::default()
        }),
        ..fifa::Config::default()
    };
    let r = fifa::run(&ds, &cfg, |_, _| {}).unwrap();
    for v in r.methods.iter().chain(&r.inverse).chain(&r.classifiers) {
        println!("{:<24} {:.2}", v.name, v.mean_correct);
    }
    for m in &r.margins {
        println!(
            "margin {} box {} from {:?} in {:.1} s",
            m.margin, m.target_box, m.agreement, m.seconds
        );
    }
    for (name, c) in &r.cost {
        println!(
            "cost {name}: {:.2} s, {} passes, {} oracle calls, loss {:.3e} -> {:.3e}",
            c.seconds, c.passes, c.oracle_calls, c.start_loss, c.loss
        );
    }
}
