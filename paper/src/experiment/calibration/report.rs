//! The calibration study's report: `report.md` (coverage per scenario and N, the order
//! probability's reliability table) and `results.json`.

use super::{Bin, Results};
use muster::error::{Error, Result};
use std::fmt::Write as _;
use std::path::Path;

fn fmt_rows(rows: &[Vec<f64>]) -> String {
    let r: Vec<String> = rows
        .iter()
        .map(|r| {
            let v: Vec<String> = r.iter().map(|v| format!("{v:.3}")).collect();
            format!("[{}]", v.join(", "))
        })
        .collect();
    r.join(" ")
}

fn pct(v: f64) -> String {
    format!("{:.1} %", 100.0 * v)
}

/// Write `report.md` and `results.json` into `dir`.
pub fn write(results: &Results, dir: &Path) -> Result<()> {
    crate::experiment::write_results(results, dir)?;
    let path = dir.join("report.md");
    std::fs::write(&path, markdown(results))
        .map_err(|e| Error::io(format!("writing {}", path.display()), e))
}

/// The report's text.
pub fn markdown(results: &Results) -> String {
    let c = &results.config;
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Calibration of the formula models' confidence\n\n\
         Construction `{}`, formula `{}`{}, {} repetitions per scenario and N, \
         {} bootstrap replicates (Poisson), nominal level {} %, the formula's limit from \
         {} demonstrations, seed {}.\n",
        c.construction,
        c.params.formula,
        if c.params.normalize {
            " (rows normalised)"
        } else {
            ""
        },
        c.repetitions,
        c.replicates,
        100.0 * c.level,
        c.reference,
        c.seed
    );
    md.push_str(
        "Each cell of each repetition's model counts as covered when its interval holds the \
         value. `W∞`, `Ŷ∞`: the formula's limit (the model of the reference demonstrations), \
         what the bootstrap's intervals are for. `W*`: the expert's weights, each row divided \
         by its sum as the model's rows are. Widths: weights in their own units, Ŷ* relative \
         to `Ŷ∞`.\n\n",
    );
    md.push_str(&coverage_section(results));
    md.push_str(&limits_section(results));
    md.push_str(&order_section(results));
    md
}

fn coverage_section(results: &Results) -> String {
    let mut md = String::from(
        "## Coverage\n\n\
         | scenario | N | W∞ covered | W* covered | Ŷ∞ covered | width of W | width of Ŷ* | µs per model |\n\
         |---|---|---|---|---|---|---|---|\n",
    );
    for s in &results.scenarios {
        for cv in &s.coverage {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {:.4} | {} | {:.0} |",
                s.scenario,
                cv.n,
                pct(cv.weights_limit),
                cv.weights_truth.map_or("—".into(), pct),
                pct(cv.target_limit),
                cv.weights_width,
                pct(cv.target_width),
                cv.interval_micros
            );
        }
    }
    md.push('\n');
    md
}

fn limits_section(results: &Results) -> String {
    let mut md = String::from(
        "## The formula's limit against the expert\n\n\
         | scenario | W* (scaled) | W∞ |\n|---|---|---|\n",
    );
    for s in &results.scenarios {
        let _ = writeln!(
            md,
            "| {} | {} | {} |",
            s.scenario,
            fmt_rows(&s.true_weights),
            fmt_rows(&s.limit_weights)
        );
    }
    md.push('\n');
    md
}

/// The bins of every scenario at N index `k`, summed.
fn pooled(results: &Results, k: usize) -> Vec<Bin> {
    let mut out = super::bins();
    for s in &results.scenarios {
        for (o, b) in out.iter_mut().zip(&s.order[k]) {
            o.count += b.count;
            o.p_sum += b.p_sum;
            o.truth += b.truth;
            o.limit += b.limit;
        }
    }
    out
}

fn order_section(results: &Results) -> String {
    let mut md = String::from(
        "## Order probability: reliability\n\n\
         The order probability of a task is the share of replicates ranking its traits as \
         the point model does. Per bin of it, pooled over the scenarios: how often the point \
         model's order is the expert's (tie-insensitive: traits tied in W* may come in any \
         order) and how often it is the limit's (strict). A calibrated probability has the \
         mean p of its bin close to the share of the second column.\n\n\
         | N | p in | tasks | mean p | order = W*'s | order = W∞'s |\n|---|---|---|---|---|---|\n",
    );
    for (k, n) in results.config.sizes.iter().enumerate() {
        for b in pooled(results, k).iter().filter(|b| b.count > 0) {
            let share = |v: usize| pct(v as f64 / b.count as f64);
            let _ = writeln!(
                md,
                "| {n} | [{:.2}, {:.2}{} | {} | {:.3} | {} | {} |",
                b.lo,
                b.hi,
                if b.hi >= 1.0 { "]" } else { ")" },
                b.count,
                b.p_sum / b.count as f64,
                share(b.truth),
                share(b.limit)
            );
        }
    }
    md.push('\n');
    md
}
