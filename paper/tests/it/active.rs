//! The active-selection study at reduced size: its pairing of the arms, its gauge and
//! its report.

use muster_paper::experiment::active;
use muster_paper::experiment::paper::{Construction, InverseSettings};

fn small(construction: Construction, scenario: &str) -> active::Config {
    active::Config {
        construction,
        scenarios: vec![scenario.into()],
        repetitions: 2,
        checkpoints: vec![3, 6, 12],
        seed_demos: 3,
        pool: 6,
        committee: 6,
        test_teams: 8,
        reference_demos: 60,
        seed: 5,
        inverse: InverseSettings {
            max_passes: 15,
            norm_passes: 10,
            repetitions: 0,
            ..InverseSettings::default()
        },
        ..active::Config::default()
    }
}

/// The arms are paired: with the first checkpoint at the random start, both have the
/// same demonstrations there, so the same share of the gap; afterwards the active arm
/// chose by disagreement (its mean is reported, in [0, 1)), the random arm did not rank.
/// The gauge's reference: no preference errs more than the oracle in every repetition,
/// and the inverse learner closes part of the gap by the last checkpoint.
#[test]
fn the_arms_start_alike_and_the_gap_is_measured_against_a_common_reference() {
    let r = active::run(&small(Construction::Paper, "unique"), &|| {}).unwrap();
    let s = &r.scenarios[0];
    assert_eq!(s.random.closed.len(), 2);
    for rep in 0..2 {
        assert_eq!(s.random.closed[rep].len(), 3);
        assert_eq!(
            s.random.closed[rep][0], s.active.closed[rep][0],
            "rep {rep}"
        );
        assert_eq!(
            s.random.formula_closed[rep][0],
            s.active.formula_closed[rep][0]
        );
        let (np, oracle) = s.reference[rep];
        assert!(np > oracle && oracle >= 0.0, "{:?}", s.reference);
        // The oracle minimises the expert's objective, not the mismatch measured, so a
        // model may close a little more than the whole gap.
        for v in s.random.closed[rep].iter().chain(&s.active.closed[rep]) {
            assert!(v.is_finite() && *v <= 1.5, "{v}");
        }
    }
    assert!(s.random.mean_disagreement.is_none());
    let d = s
        .active
        .mean_disagreement
        .expect("the active arm ranked its pools");
    assert!((0.0..1.0).contains(&d), "{d}");
    assert!(s.active.choose_seconds > 0.0 && s.random.choose_seconds == 0.0);
    let last: Vec<f64> = s.random.closed.iter().map(|c| c[2]).collect();
    assert!(last.iter().any(|&v| v > 0.0), "{last:?}");
    assert_eq!(s.random.needed.len(), active::THRESHOLDS.len());
}

/// The authors' expert (task norms) runs the same way, and the report names each arm's
/// demonstrations needed, with a learning-curve plot per scenario.
#[test]
fn the_report_has_the_needed_table_and_a_plot_per_scenario() {
    let r = active::run(&small(Construction::Authors, "equal_perm"), &|| {}).unwrap();
    let dir = tempfile::tempdir().unwrap();
    active::write(&r, dir.path()).unwrap();
    let md = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    assert!(md.contains("## Demonstrations needed"), "{md}");
    assert!(md.contains("| equal_perm |"), "{md}");
    let svg = std::fs::read_to_string(dir.path().join("curves_equal_perm.svg")).unwrap();
    assert!(svg.contains("inverse, active"));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("results.json")).unwrap())
            .unwrap();
    assert_eq!(json["scenarios"][0]["active"]["selection"], "active");
}
