//! Tests of the plots: files written, errors reported, statistics by hand.

use super::heatmap::HEAT_CELLS;
use super::line::clipped_runs;
use super::*;

fn out_dir() -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix("muster-plot-")
        .tempdir()
        .expect("temp dir")
}

/// Read `path` and check it looks like a finished SVG document.
fn read_svg(path: &Path) -> String {
    let s = std::fs::read_to_string(path).expect("svg written");
    assert!(s.len() > 500, "suspiciously small SVG: {} bytes", s.len());
    assert!(s.contains("<svg"), "no <svg> element");
    assert!(s.trim_end().ends_with("</svg>"), "SVG not closed");
    s
}

fn paper_weight(o: f64, d: f64) -> f64 {
    d / 2.0 * (2.0 * o + 0.5).cos() + 0.5
}

/// Save renders for visual inspection when MUSTER_PLOT_SAMPLES names a directory.
fn keep(path: &Path) {
    if let Ok(dir) = std::env::var("MUSTER_PLOT_SAMPLES") {
        let dest = Path::new(&dir).join(path.file_name().unwrap());
        std::fs::copy(path, dest).unwrap();
    }
}

#[test]
fn quantiles_match_numpy_linear() {
    // numpy.percentile([1, 2, 3, 4], [25, 50, 75]) == [1.75, 2.5, 3.25]
    let s = box_stats(&[4.0, 1.0, 3.0, 2.0]).unwrap();
    assert_eq!((s.q1, s.median, s.q3), (1.75, 2.5, 3.25));
    // numpy.percentile([1, 2, 3, 4, 5], [25, 50, 75]) == [2, 3, 4]
    let s = box_stats(&[5.0, 3.0, 1.0, 4.0, 2.0]).unwrap();
    assert_eq!((s.q1, s.median, s.q3), (2.0, 3.0, 4.0));
    // numpy.percentile([7, 15, 36, 39, 40, 41], [25, 50, 75]) == [20.25, 37.5, 39.75]
    let s = box_stats(&[7.0, 15.0, 36.0, 39.0, 40.0, 41.0]).unwrap();
    assert!((s.q1 - 20.25).abs() < 1e-12);
    assert!((s.median - 37.5).abs() < 1e-12);
    assert!((s.q3 - 39.75).abs() < 1e-12);
    // IQR 19.5, fences -9 and 69: no outliers, whiskers at the extremes.
    assert_eq!((s.whisker_lo, s.whisker_hi), (7.0, 41.0));
    assert!(s.outliers.is_empty());
    // A single value is its own quartiles.
    let s = box_stats(&[0.3]).unwrap();
    assert_eq!((s.q1, s.median, s.q3), (0.3, 0.3, 0.3));
    assert_eq!((s.whisker_lo, s.whisker_hi), (0.3, 0.3));
}

#[test]
fn whiskers_and_outliers() {
    // Sorted: -5 1 2 2 3 3 4 4 5 6 20 (n = 11). numpy: q1 = x[2.5] = 2, median = x[5] = 3,
    // q3 = x[7.5] = 4.5; IQR 2.5, fences -1.75 and 8.25.
    let s = box_stats(&[1.0, 2.0, 3.0, 4.0, 5.0, -5.0, 20.0, 6.0, 2.0, 3.0, 4.0]).unwrap();
    assert_eq!((s.q1, s.median, s.q3), (2.0, 3.0, 4.5));
    assert_eq!(s.outliers, vec![-5.0, 20.0]);
    assert_eq!((s.whisker_lo, s.whisker_hi), (1.0, 6.0));
}

#[test]
fn box_stats_errors() {
    assert!(matches!(box_stats(&[]), Err(PlotError::Empty(_))));
    assert!(matches!(
        box_stats(&[1.0, f64::NAN]),
        Err(PlotError::NonFinite(_))
    ));
}

#[test]
fn star_thresholds() {
    assert_eq!(stars(0.0005), "***");
    assert_eq!(stars(0.001), "**");
    assert_eq!(stars(0.009), "**");
    assert_eq!(stars(0.01), "*");
    assert_eq!(stars(0.049), "*");
    assert_eq!(stars(0.05), "n.s.");
    assert_eq!(stars(1.0), "n.s.");
}

#[test]
fn tick_formatting() {
    assert_eq!(fmt_tick(0.25, 1.0), "0.25");
    assert_eq!(fmt_tick(-0.0001, 1.0), "0.00");
    assert_eq!(fmt_tick(12.345, 50.0), "12.3");
    assert_eq!(fmt_fixed(-0.0, 1), "0.0");
    assert_eq!(fmt_fixed(-0.25, 2), "-0.25");
    assert_eq!(axis_decimals(0.0, 100.0, 10), 0);
    assert_eq!(axis_decimals(0.0, 1.0, 8), 1);
    assert_eq!(axis_decimals(0.0, 0.55, 8), 1);
    assert_eq!(axis_decimals(0.0, 0.2, 10), 2);
}

#[test]
fn colormap_ends() {
    assert_eq!(viridis(0.0), RGBColor(0x44, 0x01, 0x54));
    assert_eq!(viridis(1.0), RGBColor(0xfd, 0xe7, 0x25));
    assert_eq!(viridis(2.0), viridis(1.0));
    assert_eq!(viridis(f64::NAN), viridis(0.0));
}

#[test]
fn heatmap_renders() {
    let dir = out_dir();
    let path = dir.path().join("weight_heatmap.svg");
    weight_heatmap(&path, paper_weight, "Weight function W(CV_obs, CV_div)").unwrap();
    let s = read_svg(&path);
    assert!(s.contains("Weight function W(CV_obs, CV_div)"));
    assert!(s.contains("CV_obs (observed variation)"));
    assert!(s.contains("CV_div (inherent diversity)"));
    assert!(s.contains("(min)") && s.contains("(max)"));
    assert!(s.matches("<rect").count() >= HEAT_CELLS * HEAT_CELLS);
    keep(&path);
}

#[test]
fn heatmap_constant_weight_renders() {
    let dir = out_dir();
    let path = dir.path().join("flat.svg");
    weight_heatmap(&path, |_, _| 1.0, "flat").unwrap();
    read_svg(&path);
}

#[test]
fn heatmap_rejects_non_finite() {
    let dir = out_dir();
    let path = dir.path().join("nan.svg");
    let err = weight_heatmap(&path, |o, _| if o > 0.5 { f64::NAN } else { 0.0 }, "t");
    assert!(matches!(err, Err(PlotError::NonFinite(_))), "{err:?}");
    assert!(!path.exists(), "nothing written on error");
}

fn sample(seed: u64, n: usize, mean: f64, sd: f64) -> Vec<f64> {
    // Small deterministic LCG + Box–Muller; no rand dependency needed in tests.
    let mut state = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    let mut uniform = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    };
    (0..n)
        .map(|_| {
            let (u1, u2) = (uniform(), uniform());
            mean + sd * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
        })
        .collect()
}

fn fig3_groups() -> Vec<BoxGroup> {
    let methods = ["preference", "no_preference", "no_inherent_diversity"];
    (0..4)
        .map(|t| BoxGroup {
            label: format!("task {}", t + 1),
            series: methods
                .iter()
                .enumerate()
                .map(|(m, name)| {
                    let mean = [0.12, 0.25, 0.2][m] + 0.03 * t as f64;
                    let seed = (t * 3 + m) as u64;
                    (name.to_string(), sample(seed, 40, mean, 0.05))
                })
                .collect(),
        })
        .collect()
}

fn fig3_marks() -> Vec<Significance> {
    let mut marks = Vec::new();
    for g in 0..4 {
        marks.push(Significance {
            group: g,
            a: 0,
            b: 1,
            pvalue: [0.0001, 0.004, 0.03, 0.2][g],
        });
        marks.push(Significance {
            group: g,
            a: 0,
            b: 2,
            pvalue: [0.0002, 0.02, 0.3, 0.0009][g],
        });
        marks.push(Significance {
            group: g,
            a: 1,
            b: 2,
            pvalue: 0.5,
        });
    }
    marks
}

#[test]
fn box_plots_render() {
    let dir = out_dir();
    let path = dir.path().join("box_plots.svg");
    box_plots(
        &path,
        "Trait mismatch per task",
        "normalised error",
        &fig3_groups(),
        &fig3_marks(),
    )
    .unwrap();
    let s = read_svg(&path);
    for needle in [
        "Trait mismatch per task",
        "normalised error",
        "preference",
        "no_preference",
        "no_inherent_diversity",
        "task 1",
        "task 4",
        "***",
        "n.s.",
    ] {
        assert!(s.contains(needle), "SVG lacks {needle:?}");
    }
    keep(&path);
}

#[test]
fn box_plots_without_marks_and_with_outliers() {
    let dir = out_dir();
    let path = dir.path().join("box_plain.svg");
    let groups = vec![BoxGroup {
        label: "only".into(),
        series: vec![
            ("a".into(), vec![1.0, 2.0, 3.0, 4.0, 30.0]),
            ("b".into(), vec![2.0; 5]),
        ],
    }];
    box_plots(&path, "plain", "y", &groups, &[]).unwrap();
    let s = read_svg(&path);
    assert!(s.contains("plain") && s.contains("<circle"));
    // All samples equal: a degenerate but drawable y range.
    let flat = vec![BoxGroup {
        label: "flat".into(),
        series: vec![("a".into(), vec![0.0; 3]), ("b".into(), vec![0.0; 3])],
    }];
    let mark = Significance {
        group: 0,
        a: 1,
        b: 0,
        pvalue: 1.0,
    };
    box_plots(&path, "flat", "y", &flat, &[mark]).unwrap();
    read_svg(&path);
}

#[test]
fn box_plots_errors() {
    let dir = out_dir();
    let path = dir.path().join("bad.svg");
    let groups = fig3_groups();
    let run = |groups: &[BoxGroup], marks: &[Significance]| {
        box_plots(&path, "t", "y", groups, marks).unwrap_err()
    };
    assert!(matches!(run(&[], &[]), PlotError::Empty(_)));
    let no_series = [BoxGroup {
        label: "x".into(),
        series: vec![],
    }];
    assert!(matches!(run(&no_series, &[]), PlotError::Empty(_)));
    let empty_series = [BoxGroup {
        label: "x".into(),
        series: vec![("a".into(), vec![])],
    }];
    assert!(matches!(run(&empty_series, &[]), PlotError::Empty(_)));
    let nan = [BoxGroup {
        label: "x".into(),
        series: vec![("a".into(), vec![1.0, f64::INFINITY])],
    }];
    assert!(matches!(run(&nan, &[]), PlotError::NonFinite(_)));
    let mark = |group, a, b, pvalue| Significance {
        group,
        a,
        b,
        pvalue,
    };
    assert!(matches!(
        run(&groups, &[mark(9, 0, 1, 0.1)]),
        PlotError::Invalid(_)
    ));
    assert!(matches!(
        run(&groups, &[mark(0, 0, 3, 0.1)]),
        PlotError::Invalid(_)
    ));
    assert!(matches!(
        run(&groups, &[mark(0, 1, 1, 0.1)]),
        PlotError::Invalid(_)
    ));
    assert!(matches!(
        run(&groups, &[mark(0, 0, 1, 1.5)]),
        PlotError::Invalid(_)
    ));
    assert!(matches!(
        run(&groups, &[mark(0, 0, 1, f64::NAN)]),
        PlotError::NonFinite(_)
    ));
    assert!(!path.exists());
}

fn accuracy_series() -> Vec<(String, Vec<(f64, f64)>)> {
    ["scenario A", "scenario B", "scenario C", "scenario D"]
        .iter()
        .enumerate()
        .map(|(s, name)| {
            let pts = [1, 2, 5, 10, 20, 50, 100]
                .iter()
                .map(|&n| {
                    let n = n as f64;
                    (n, 1.0 - (0.5 + 0.1 * s as f64) * (-n / 15.0).exp())
                })
                .collect();
            (name.to_string(), pts)
        })
        .collect()
}

#[test]
fn line_plot_renders() {
    let dir = out_dir();
    let path = dir.path().join("line_accuracy.svg");
    line_plot(
        &path,
        "Ordering accuracy vs. number of demonstrations",
        "N (demonstrations)",
        "ordering accuracy",
        &accuracy_series(),
        Some((0.0, 1.05)),
    )
    .unwrap();
    let s = read_svg(&path);
    for needle in [
        "Ordering accuracy vs. number of demonstrations",
        "N (demonstrations)",
        "ordering accuracy",
        "scenario A",
        "scenario D",
    ] {
        assert!(s.contains(needle), "SVG lacks {needle:?}");
    }
    keep(&path);
}

#[test]
fn line_plot_auto_range_and_single_point() {
    let dir = out_dir();
    let path = dir.path().join("line_topk.svg");
    let series = vec![
        (
            "solve time (s)".to_string(),
            vec![(1.0, 0.02), (3.0, 0.3), (5.0, 1.9), (10.0, 12.5)],
        ),
        ("one point".to_string(), vec![(4.0, 6.0)]),
    ];
    line_plot(&path, "Solve time vs. top-k", "k", "seconds", &series, None).unwrap();
    let s = read_svg(&path);
    assert!(s.contains("solve time (s)") && s.contains("one point"));
    keep(&path);
    let path = dir.path().join("line_single.svg");
    line_plot(
        &path,
        "single",
        "x",
        "y",
        &[("s".into(), vec![(1.0, 1.0)])],
        None,
    )
    .unwrap();
    read_svg(&path);
}

#[test]
fn clipping_cuts_segments_at_the_band() {
    let runs = clipped_runs(&[(0.0, 0.0), (1.0, 2.0), (2.0, 0.0), (3.0, 0.5)], 0.0, 1.0);
    assert_eq!(
        runs,
        vec![
            vec![(0.0, 0.0), (0.5, 1.0)],
            vec![(1.5, 1.0), (2.0, 0.0), (3.0, 0.5)]
        ]
    );
    assert!(clipped_runs(&[(0.0, 5.0), (1.0, 6.0)], 0.0, 1.0).is_empty());
    assert_eq!(
        clipped_runs(&[(0.0, 0.5)], 0.0, 1.0),
        vec![vec![(0.0, 0.5)]]
    );
    assert!(clipped_runs(&[(0.0, 2.0)], 0.0, 1.0).is_empty());
}

#[test]
fn line_plot_errors() {
    let dir = out_dir();
    let path = dir.path().join("bad_line.svg");
    let run = |series: &[(String, Vec<(f64, f64)>)], yr| {
        line_plot(&path, "t", "x", "y", series, yr).unwrap_err()
    };
    assert!(matches!(run(&[], None), PlotError::Empty(_)));
    assert!(matches!(
        run(&[("a".into(), vec![])], None),
        PlotError::Empty(_)
    ));
    assert!(matches!(
        run(&[("a".into(), vec![(0.0, f64::NAN)])], None),
        PlotError::NonFinite(_)
    ));
    let ok = [("a".to_string(), vec![(0.0, 1.0), (1.0, 2.0)])];
    assert!(matches!(run(&ok, Some((1.0, 1.0))), PlotError::Invalid(_)));
    assert!(matches!(
        run(&ok, Some((0.0, f64::INFINITY))),
        PlotError::NonFinite(_)
    ));
    assert!(!path.exists());
}

#[test]
fn io_error_is_reported() {
    let dir = out_dir();
    let path = dir.path().join("missing-dir").join("x.svg");
    let err = line_plot(
        &path,
        "t",
        "x",
        "y",
        &[("a".into(), vec![(0.0, 1.0)])],
        None,
    );
    assert!(matches!(err, Err(PlotError::Io(_))), "{err:?}");
}
