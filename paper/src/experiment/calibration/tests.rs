use super::*;
use muster::infer::Formula;

#[test]
fn bins_and_normalised_rows_by_hand() {
    let mut t = bins();
    assert_eq!(t.len(), BIN_EDGES.len() - 1);
    tally(&mut t, 0.0, true, false);
    tally(&mut t, 0.95, false, true);
    tally(&mut t, 0.97, true, true);
    tally(&mut t, 1.0, true, true);
    assert_eq!((t[0].count, t[0].truth, t[0].limit), (1, 1, 0));
    // [0.95, 0.99): two tasks, mean p 0.96.
    assert_eq!((t[5].count, t[5].truth, t[5].limit), (2, 1, 2));
    assert!((t[5].p_sum / 2.0 - 0.96).abs() < 1e-12);
    // 1 falls in the last bin, [0.99, 1].
    assert_eq!(t[6].count, 1);
    assert_eq!(
        crate::experiment::rows_summing_to_one(&[vec![1.0, 3.0], vec![0.0, 0.0]]),
        [vec![0.25, 0.75], vec![0.0, 0.0]]
    );
    assert_eq!(ranking(&[0.2, 0.5, 0.2]), [1, 0, 2]);
}

#[test]
fn settings_are_checked() {
    let ok = Config {
        scenarios: vec!["unique".into()],
        ..Config::default()
    };
    assert!(validate(&ok).is_ok());
    for bad in [
        Config {
            sizes: vec![200, 50],
            ..ok.clone()
        },
        Config {
            level: 1.0,
            ..ok.clone()
        },
        Config {
            replicates: 1,
            ..ok.clone()
        },
        Config {
            repetitions: 0,
            ..ok.clone()
        },
        Config {
            scenarios: vec!["nope".into()],
            ..ok.clone()
        },
    ] {
        assert!(validate(&bad).is_err(), "{:?}", bad.sizes);
    }
}

/// A small study: the target's intervals (a mean: the bootstrap's easy case) cover their
/// limit near the nominal 90 %, the weights' intervals shrink with N, and the paper
/// formula has no scaled W* to cover.
#[test]
fn a_small_study_covers_the_mean_and_narrows_with_n() {
    let cfg = Config {
        construction: Construction::Paper,
        scenarios: vec!["unique".into()],
        repetitions: 30,
        sizes: vec![100, 400],
        replicates: 100,
        reference: 3000,
        ..Config::default()
    };
    let r = run(&cfg, &|| {}).unwrap();
    let s = &r.scenarios[0];
    assert_eq!(s.coverage.len(), 2);
    for cv in &s.coverage {
        assert_eq!(cv.cells, 30 * 9);
        assert!((0.75..=0.99).contains(&cv.target_limit), "{cv:?}");
        assert!(cv.weights_truth.is_some());
    }
    let ratio = s.coverage[0].weights_width / s.coverage[1].weights_width;
    assert!(
        (1.4..3.0).contains(&ratio),
        "N×4 should halve the width: {ratio}"
    );
    let tasks: usize = s.order[0].iter().map(|b| b.count).sum();
    assert_eq!(tasks, 30 * 3);
    let paper = Config {
        params: WeightParams::for_formula(Formula::Paper),
        repetitions: 2,
        sizes: vec![20],
        replicates: 10,
        reference: 50,
        ..cfg
    };
    let r = run(&paper, &|| {}).unwrap();
    assert_eq!(r.scenarios[0].coverage[0].weights_truth, None);
    assert!(report::markdown(&r).contains("| unique | 20 |"));
}
