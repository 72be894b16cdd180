//! Checks `muster_paper::stats` against SciPy reference vectors in
//! `paper/tests/data/stats_vectors.json` (regenerate with
//! `python3 scripts/gen_stats_vectors.py`).
//!
//! Tolerances: p-values within 1e-6 absolute; statistics within 1e-6
//! relative (plus 1e-12 absolute, for statistics SciPy reports as exactly 0).
//! Because 1e-6 absolute says nothing about tiny p-values (the vectors go
//! down to ~1e-147), p-values are also required to match to 1e-9 relative.

use muster_paper::stats::{kruskal, mann_whitney_u, mann_whitney_u_alt, Alternative};
use serde_json::Value;

const P_ABS_TOL: f64 = 1e-6;
const STAT_REL_TOL: f64 = 1e-6;
const STAT_ABS_FLOOR: f64 = 1e-12;
const P_REL_TOL: f64 = 1e-9;

fn load() -> Value {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/stats_vectors.json");
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("reading {path}: {e}"));
    serde_json::from_str(&text).expect("stats_vectors.json is valid JSON")
}

fn num(v: &Value, what: &str) -> f64 {
    v.as_f64()
        .unwrap_or_else(|| panic!("{what}: expected a number, got {v}"))
}

fn groups(case: &Value) -> Vec<Vec<f64>> {
    case["groups"]
        .as_array()
        .expect("groups array")
        .iter()
        .map(|g| {
            g.as_array()
                .expect("group array")
                .iter()
                .map(|v| num(v, "group value"))
                .collect()
        })
        .collect()
}

fn check(label: &str, statistic: f64, pvalue: f64, expected: &Value) {
    let want_stat = num(&expected["statistic"], "statistic");
    let want_p = num(&expected["pvalue"], "pvalue");
    let stat_err = (statistic - want_stat).abs();
    assert!(
        stat_err <= STAT_REL_TOL * want_stat.abs() + STAT_ABS_FLOOR,
        "{label}: statistic {statistic} vs scipy {want_stat}"
    );
    assert!(
        (pvalue - want_p).abs() <= P_ABS_TOL,
        "{label}: pvalue {pvalue:e} vs scipy {want_p:e}"
    );
    assert!(
        (pvalue - want_p).abs() <= P_REL_TOL * want_p,
        "{label}: pvalue {pvalue:e} vs scipy {want_p:e} (relative)"
    );
    assert!(
        (0.0..=1.0).contains(&pvalue),
        "{label}: pvalue {pvalue} outside [0, 1]"
    );
}

#[test]
fn matches_scipy_vectors() {
    let doc = load();
    let cases = doc["cases"].as_array().expect("cases array");
    assert!(!cases.is_empty());
    let (mut n_kw, mut n_mwu, mut n_one_sided) = (0, 0, 0);
    for case in cases {
        let name = case["name"].as_str().expect("case name");
        let groups = groups(case);
        let refs: Vec<&[f64]> = groups.iter().map(Vec::as_slice).collect();

        let r = kruskal(&refs).unwrap_or_else(|e| panic!("{name}: kruskal failed: {e}"));
        check(
            &format!("{name} kruskal"),
            r.statistic,
            r.pvalue,
            &case["kruskal"],
        );
        n_kw += 1;

        for pair in case["mannwhitneyu"].as_array().expect("mannwhitneyu array") {
            let i = pair["i"].as_u64().expect("i") as usize;
            let j = pair["j"].as_u64().expect("j") as usize;
            let r = mann_whitney_u(&groups[i], &groups[j])
                .unwrap_or_else(|e| panic!("{name} ({i},{j}): mann_whitney_u failed: {e}"));
            check(
                &format!("{name} mannwhitneyu ({i},{j})"),
                r.statistic,
                r.pvalue,
                pair,
            );
            for (key, alt) in [
                ("less", Alternative::Less),
                ("greater", Alternative::Greater),
            ] {
                let r = mann_whitney_u_alt(&groups[i], &groups[j], alt)
                    .unwrap_or_else(|e| panic!("{name} ({i},{j}) {key}: failed: {e}"));
                check(
                    &format!("{name} mannwhitneyu ({i},{j}) {key}"),
                    r.statistic,
                    r.pvalue,
                    &pair[key],
                );
                n_one_sided += 1;
            }
            n_mwu += 1;
        }
    }
    assert!(
        n_kw >= 30 && n_mwu >= 100 && n_one_sided == 2 * n_mwu,
        "too few vectors: {n_kw} kruskal, {n_mwu} mwu"
    );
}
