//! The active-selection study's report: `report.md` (demonstrations needed per scenario,
//! the share of the gap at each checkpoint), `results.json`, and one learning-curve plot
//! per scenario (`curves_<scenario>.svg`).

use super::{Arm, Results, ScenarioResults, THRESHOLDS};
use crate::experiment::{mean, median, plot_error, sanitize};
use muster::error::{Error, Result};
use std::fmt::Write as _;
use std::path::Path;

/// Write `report.md`, `results.json` and the plots into `dir`.
pub fn write(results: &Results, dir: &Path) -> Result<()> {
    crate::experiment::write_results(results, dir)?;
    let mut md = markdown(results);
    md.push_str("\n## Learning curves\n\nMean share of the gap over the repetitions, per arm, of the inverse learner and of the formula model.\n\n");
    for s in &results.scenarios {
        let file = plot_curves(results, s, dir)?;
        let _ = writeln!(md, "![{}]({file})\n", s.scenario);
    }
    let path = dir.join("report.md");
    std::fs::write(&path, md).map_err(|e| Error::io(format!("writing {}", path.display()), e))
}

fn fmt_needed(v: Option<f64>, last: usize) -> String {
    match v {
        Some(n) => format!("{n}"),
        None => format!("> {last}"),
    }
}

/// The report's text (without the plots' section).
pub fn markdown(results: &Results) -> String {
    let c = &results.config;
    let last = c.checkpoints.last().copied().unwrap_or(0);
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Active selection of demonstrations against random selection\n\n\
         Construction `{}`, formula `{}`, {} repetitions per scenario; checkpoints N = {:?}; \
         both arms start from the same {} random demonstrations, then choose each next team \
         from a pool of {} drawn from σ (the same pools in both arms): `random` its first \
         team, `active` the team of highest disagreement among {} bootstrap models of the \
         CV formulas. The gap is measured on {} test teams against a no-preference model of \
         {} random demonstrations and the oracle; seed {}. {:.0} s in all.\n",
        c.construction,
        c.params.formula,
        c.repetitions,
        c.checkpoints,
        c.seed_demos,
        c.pool,
        c.committee,
        c.test_teams,
        c.reference_demos,
        c.seed,
        results.seconds
    );
    md.push_str(
        "## Demonstrations needed\n\n\
         Median over repetitions of the first checkpoint at which the inverse learner closes \
         the share of the no-preference-to-oracle gap (`> N`: not reached by the middle \
         repetitions at the last checkpoint). Ratio: active over random (the target is at \
         most 0.5 for 95 %).\n\n\
         | scenario | random, 90 % | active, 90 % | ratio | random, 95 % | active, 95 % | ratio | mean disagreement chosen |\n\
         |---|---|---|---|---|---|---|---|\n",
    );
    for s in &results.scenarios {
        let ratios = s.ratios();
        let cells: Vec<String> = THRESHOLDS
            .iter()
            .enumerate()
            .map(|(k, _)| {
                format!(
                    "{} | {} | {}",
                    fmt_needed(s.random.needed[k].median, last),
                    fmt_needed(s.active.needed[k].median, last),
                    ratios[k].map_or("—".into(), |r| format!("{r:.2}"))
                )
            })
            .collect();
        let _ = writeln!(
            md,
            "| {} | {} | {} |",
            s.scenario,
            cells.join(" | "),
            s.active
                .mean_disagreement
                .map_or("—".into(), |d| format!("{d:.2}"))
        );
    }
    md.push_str(&curves_section(results));
    md.push_str(&cost_section(results));
    md
}

/// Mean (median) share of the gap per checkpoint, inverse and formula, per arm.
fn curves_section(results: &Results) -> String {
    let c = &results.config;
    let mut md = String::from(
        "\n## Share of the gap closed\n\nPer checkpoint: mean (median) over repetitions.\n\n",
    );
    let header: Vec<String> = c.checkpoints.iter().map(|n| format!("N = {n}")).collect();
    let _ = writeln!(
        md,
        "| scenario | learner | arm | {} |\n|---|---|---|{}",
        header.join(" | "),
        "---|".repeat(header.len())
    );
    for s in &results.scenarios {
        for (learner, pick) in [
            (
                "inverse",
                (|a: &Arm| &a.closed) as fn(&Arm) -> &Vec<Vec<f64>>,
            ),
            ("formula", |a: &Arm| &a.formula_closed),
        ] {
            for arm in [&s.random, &s.active] {
                let cells: Vec<String> = (0..c.checkpoints.len())
                    .map(|k| {
                        let v = column(pick(arm), k);
                        format!("{:.3} ({:.3})", mean(&v), median(&v))
                    })
                    .collect();
                let _ = writeln!(
                    md,
                    "| {} | {learner} | {} | {} |",
                    s.scenario,
                    arm_name(arm),
                    cells.join(" | ")
                );
            }
        }
    }
    md
}

fn cost_section(results: &Results) -> String {
    let mut md = String::from(
        "\n## Cost\n\nWall-clock seconds summed over repetitions (scenarios ran in parallel).\n\n\
         | scenario | arm | choosing teams | inverse fits |\n|---|---|---|---|\n",
    );
    for s in &results.scenarios {
        for arm in [&s.random, &s.active] {
            let _ = writeln!(
                md,
                "| {} | {} | {:.1} | {:.1} |",
                s.scenario,
                arm_name(arm),
                arm.choose_seconds,
                arm.fit_seconds
            );
        }
    }
    md
}

fn arm_name(a: &Arm) -> &'static str {
    match a.selection {
        super::Selection::Random => "random",
        super::Selection::Active => "active",
    }
}

/// Checkpoint `k` of every repetition.
fn column(rows: &[Vec<f64>], k: usize) -> Vec<f64> {
    rows.iter().filter_map(|r| r.get(k).copied()).collect()
}

/// `curves_<scenario>.svg`: the mean share of the gap against N, per learner and arm.
fn plot_curves(results: &Results, s: &ScenarioResults, dir: &Path) -> Result<String> {
    let file = format!("curves_{}.svg", sanitize(&s.scenario));
    let ns = &results.config.checkpoints;
    let curve = |rows: &[Vec<f64>]| -> Vec<(f64, f64)> {
        ns.iter()
            .enumerate()
            .map(|(k, &n)| (n as f64, mean(&column(rows, k))))
            .collect()
    };
    let series = vec![
        ("inverse, random".to_string(), curve(&s.random.closed)),
        ("inverse, active".to_string(), curve(&s.active.closed)),
        (
            "formula, random".to_string(),
            curve(&s.random.formula_closed),
        ),
        (
            "formula, active".to_string(),
            curve(&s.active.formula_closed),
        ),
    ];
    crate::plot::line_plot(
        &dir.join(&file),
        &format!(
            "{} ({}): share of the gap closed",
            s.scenario, results.config.construction
        ),
        "demonstrations N",
        "share of the no-preference-to-oracle gap",
        &series,
        Some((-0.2, 1.05)),
    )
    .map_err(plot_error)?;
    Ok(file)
}
