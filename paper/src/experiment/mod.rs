//! Reproductions of the paper's experiments: the numerical study ([`paper`]) and the
//! FIFA 20 study ([`fifa`]), each writing `report.md`, `results.json` and SVG plots, and the
//! calibration study of the models' confidence ([`calibration`]).

pub mod active;
pub mod calibration;
pub mod classifier;
pub mod fifa;
pub mod paper;

use crate::stats;
use muster::infer::Method;
use serde::Serialize;

/// The three methods compared throughout, in report order.
pub const METHODS: [Method; 3] = [
    Method::Preference,
    Method::NoPreference,
    Method::NoInherentDiversity,
];

/// Create `dir` and write `results` into `dir/results.json` (pretty JSON): the first file
/// of every study's report.
pub fn write_results<T: Serialize>(
    results: &T,
    dir: &std::path::Path,
) -> muster::error::Result<()> {
    use muster::error::Error;
    std::fs::create_dir_all(dir)
        .map_err(|e| Error::io(format!("creating {}", dir.display()), e))?;
    let path = dir.join("results.json");
    let json = serde_json::to_string_pretty(results).expect("results serialize");
    std::fs::write(&path, json).map_err(|e| Error::io(format!("writing {}", path.display()), e))
}

/// Rows divided by their sums (a row summing to 0 stays as it is): weights on the simplex,
/// for display, ordering and comparison with W*.
pub fn rows_summing_to_one(rows: &[Vec<f64>]) -> Vec<Vec<f64>> {
    rows.iter()
        .map(|r| {
            let s: f64 = r.iter().sum();
            r.iter().map(|v| if s > 0.0 { v / s } else { *v }).collect()
        })
        .collect()
}

/// A plot's error as the studies report it.
pub(crate) fn plot_error(e: crate::plot::PlotError) -> muster::error::Error {
    muster::error::Error::Invalid(format!("plot: {e}"))
}

/// A scenario's name as a file name's part: every character but ASCII letters and digits
/// becomes `_` (custom scenarios are JSON).
pub(crate) fn sanitize(s: &str) -> String {
    s.chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect()
}

/// `study(name, index)` for each scenario, each on a thread of its own; the results in
/// the scenarios' order, or the first error.
pub fn per_scenario<T: Send>(
    scenarios: &[String],
    study: impl Fn(&str, usize) -> muster::error::Result<T> + Sync,
) -> muster::error::Result<Vec<T>> {
    let study = &study;
    std::thread::scope(|scope| {
        let handles: Vec<_> = scenarios
            .iter()
            .enumerate()
            .map(|(i, name)| scope.spawn(move || study(name, i)))
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("scenario thread panicked"))
            .collect()
    })
}

/// Display name of a method (its wire name).
pub fn method_name(m: Method) -> &'static str {
    m.name()
}

/// Kruskal-Wallis across methods and pairwise two-sided Mann-Whitney U, as in the paper's
/// Table I. Where a test is undefined (every value identical) its p-value is reported as
/// 1 (no evidence of a difference).
#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    /// Kruskal-Wallis H and p-value across all methods.
    pub kruskal_h: f64,
    /// Kruskal-Wallis p-value.
    pub kruskal_p: f64,
    /// (method a, method b, U, p-value) for each pair a < b.
    pub pairs: Vec<(String, String, f64, f64)>,
}

/// Compare samples of each method (same order as `names`).
pub fn compare(names: &[&str], samples: &[Vec<f64>]) -> Comparison {
    let groups: Vec<&[f64]> = samples.iter().map(Vec::as_slice).collect();
    let (kruskal_h, kruskal_p) = match stats::kruskal(&groups) {
        Ok(r) => (r.statistic, r.pvalue),
        Err(_) => (0.0, 1.0),
    };
    let mut pairs = Vec::new();
    for a in 0..samples.len() {
        for b in (a + 1)..samples.len() {
            let (u, p) = match stats::mann_whitney_u(&samples[a], &samples[b]) {
                Ok(r) => (r.statistic, r.pvalue),
                Err(_) => (f64::NAN, 1.0),
            };
            pairs.push((names[a].to_string(), names[b].to_string(), u, p));
        }
    }
    Comparison {
        kruskal_h,
        kruskal_p,
        pairs,
    }
}

/// Mean of a sample (0 for an empty one).
pub fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        0.0
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// Median of a sample (0 for an empty one).
pub fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    let n = s.len();
    if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

/// Format a p-value for a report.
pub fn fmt_p(p: f64) -> String {
    if p < 1e-4 {
        format!("{p:.2e}")
    } else {
        format!("{p:.4}")
    }
}
