//! Reduced versions of the paper's experiments, asserting the qualitative claims.

use muster::experiment::{fifa, mean, paper};
use std::path::Path;

#[test]
fn preference_beats_no_preference_in_the_simulator() {
    let cfg = paper::Config {
        scenarios: vec!["single".into()],
        repetitions: 1,
        n_max: 300,
        step: 100,
        test_teams: 60,
        seed: 3,
    };
    let r = paper::run(&cfg, &|| {}).unwrap();
    let s = &r.scenarios[0];
    let all = |k: usize| -> Vec<f64> { s.errors[k].iter().flatten().copied().collect() };
    let (pref, nopref) = (mean(&all(0)), mean(&all(1)));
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
        json["scenarios"][0]["errors"][0][0]
            .as_array()
            .unwrap()
            .len(),
        60
    );
}

#[test]
fn ordering_accuracy_grows_with_n() {
    let cfg = paper::Config {
        scenarios: vec!["unique".into()],
        repetitions: 4,
        n_max: 500,
        step: 100,
        test_teams: 1,
        seed: 5,
    };
    let r = paper::run(&cfg, &|| {}).unwrap();
    let acc = &r.scenarios[0].accuracy;
    let (first, last) = (acc[0].1, acc[acc.len() - 1].1);
    assert!(last >= first, "{acc:?}");
    assert!(last >= 0.75, "{acc:?}");
}

#[test]
fn fifa_study_places_most_players() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/fifa20/players_20.csv");
    if !path.exists() {
        eprintln!("skipping: {} not found", path.display());
        return;
    }
    let ds = muster::fifa::Dataset::load(&path).unwrap();
    let cfg = fifa::Config {
        folds: 4,
        train_lineups: 200,
        test_lineups: 5,
        top_k: vec![1, 37],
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
    assert!(std::fs::read_to_string(dir.path().join("report.md"))
        .unwrap()
        .contains("Top-k trait pruning"));
}
