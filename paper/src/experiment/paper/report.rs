//! The study's report: `report.md` with its accuracy and allocation-quality tables,
//! `results.json`, and the SVG plots.

use super::{objective_of, Results, ScenarioResults, PAIRS, PAPER_ACCURACY, PAPER_TABLE_I};
use crate::experiment::{fmt_p, mean, median, method_name, plot_error, sanitize, METHODS};
use muster::error::{Error, Result};
use muster::infer::{Formula, Method};
use std::path::Path;

fn fmt_rows(rows: &[Vec<f64>]) -> String {
    let r: Vec<String> = rows
        .iter()
        .map(|r| {
            let v: Vec<String> = r.iter().map(|v| format!("{v:.3}")).collect();
            format!("[{}]", v.join(", "))
        })
        .collect();
    format!("[{}]", r.join(", "))
}

/// Write `report.md`, `results.json` and the plots (`weight_function.svg`,
/// `errors_<scenario>.svg`, `accuracy.svg`) into `dir`.
pub fn write(results: &Results, dir: &Path) -> Result<()> {
    crate::experiment::write_results(results, dir)?;
    plot_weight_function(results, dir)?;
    plot_accuracy(results, dir)?;
    let mut md = setup_section(results);
    md.push_str(&accuracy_section(results));
    md.push_str(&gap_section(results));
    md.push_str(&quality_section(results, dir)?);
    let path = dir.join("report.md");
    std::fs::write(&path, md).map_err(|e| Error::io(format!("writing {}", path.display()), e))?;
    Ok(())
}

/// `weight_function.svg`: the weight formula of the study's parameters.
fn plot_weight_function(results: &Results, dir: &Path) -> Result<()> {
    let params = results.config.params;
    let (xlabel, ylabel) = match params.formula {
        Formula::Paper => ("CV_obs", "CV_div"),
        _ => ("o = CV_obs / max", "n = CV_div / max"),
    };
    crate::plot::weight_heatmap(
        &dir.join("weight_function.svg"),
        |o, d| muster::infer::weight(Some(o), Some(d), &params),
        &format!(
            "Weight function ({} formula, {xlabel}, {ylabel}), α={}, β={}, τ={}, c={}, before normalisation",
            params.formula, params.alpha, params.beta, params.tau, params.c
        ),
    )
    .map_err(plot_error)
}

/// `accuracy.svg`: the ordering accuracy against N, per scenario and rule.
fn plot_accuracy(results: &Results, dir: &Path) -> Result<()> {
    let mut series: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    for s in &results.scenarios {
        let pct = |v: &[(usize, f64)]| v.iter().map(|&(n, a)| (n as f64, 100.0 * a)).collect();
        series.push((s.scenario.clone(), pct(&s.accuracy)));
        series.push((
            format!("{} (argsort)", s.scenario),
            pct(&s.accuracy_argsort),
        ));
        if !s.accuracy_inverse.is_empty() {
            series.push((
                format!("{} (inverse)", s.scenario),
                pct(&s.accuracy_inverse),
            ));
        }
    }
    crate::plot::line_plot(
        &dir.join("accuracy.svg"),
        "Ordering accuracy of the inferred weights",
        "demonstrations N",
        "ordering accuracy (%)",
        &series,
        Some((0.0, 100.0)),
    )
    .map_err(plot_error)
}

/// The title and the study's settings, up to the heading of the ordering accuracy.
fn setup_section(results: &Results) -> String {
    let c = &results.config;
    let params = c.params;
    let mut md = String::from("# Numerical study\n\n");
    md.push_str(&format!(
        "Construction: **{}**. Formula: **{}** (α={}, β={}, τ={}, c={}, rows normalised: {}, no-inherent value {}). \
         3 tasks, 3 species of 15 agents, 3 traits; {} repetitions per scenario, N up to {} in steps of {}, {} test teams, seed {}.\n\n\
         Objectives: {}.\n\n\
         ![weight function](weight_function.svg)\n\n## Ordering accuracy\n\n![accuracy](accuracy.svg)\n\n",
        c.construction,
        params.formula,
        params.alpha,
        params.beta,
        params.tau,
        params.c,
        params.normalize,
        params.no_inherent,
        c.repetitions,
        c.n_max,
        c.step,
        c.test_teams,
        c.seed,
        METHODS
            .iter()
            .map(|&m| format!("{} `{:?}`", method_name(m), objective_of(c, m)))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    md.push_str(&format!(
        "Expert noise: **{}**. Inverse learner: at most {} passes, {} per step; the online learner's scaling from the first {} demonstrations.\n\n",
        c.noise,
        c.inverse.max_passes,
        if c.inverse.batch == 0 {
            "all demonstrations".to_string()
        } else {
            format!("{} demonstrations", c.inverse.batch)
        },
        c.inverse.warmup
    ));
    md
}

/// The ordering-accuracy tables: the formulas' weights against the paper's, then (when
/// measured) the inverse weights.
fn accuracy_section(results: &Results) -> String {
    let c = &results.config;
    let mut md = String::from("Tie-insensitive rule (a task counts when every strict order of W* holds) / the authors' elementwise argsort rule (share of positions where the argsorts agree).\n\n| N |");
    for s in &results.scenarios {
        md.push_str(&format!(" {} |", s.scenario));
    }
    md.push_str(" paper (`unique`) |\n|---|");
    md.push_str(&"---|".repeat(results.scenarios.len() + 1));
    md.push('\n');
    if let Some(first) = results.scenarios.first() {
        for (i, &(n, _)) in first.accuracy.iter().enumerate() {
            md.push_str(&format!("| {n} |"));
            for s in &results.scenarios {
                md.push_str(&format!(
                    " {:.1}% / {:.1}% |",
                    100.0 * s.accuracy[i].1,
                    100.0 * s.accuracy_argsort[i].1
                ));
            }
            match PAPER_ACCURACY.iter().find(|p| p.0 == n) {
                Some(p) => md.push_str(&format!(" {:.1}% |\n", p.1)),
                None => md.push_str(" |\n"),
            }
        }
    }
    if results
        .scenarios
        .iter()
        .any(|s| !s.accuracy_inverse.is_empty())
    {
        md.push_str(&format!(
            "\nThe inverse weights (each N its own batch fit of at most {} passes, {} repetitions), same two rules:\n\n| N |",
            c.inverse.accuracy_passes.min(c.inverse.max_passes),
            c.inverse.repetitions.min(c.repetitions)
        ));
        for s in &results.scenarios {
            md.push_str(&format!(" {} |", s.scenario));
        }
        md.push_str("\n|---|");
        md.push_str(&"---|".repeat(results.scenarios.len()));
        md.push('\n');
        if let Some(first) = results.scenarios.first() {
            for (i, &(n, _)) in first.accuracy_inverse.iter().enumerate() {
                md.push_str(&format!("| {n} |"));
                for s in &results.scenarios {
                    md.push_str(&format!(
                        " {:.1}% / {:.1}% |",
                        100.0 * s.accuracy_inverse[i].1,
                        100.0 * s.accuracy_inverse_argsort[i].1
                    ));
                }
                md.push('\n');
            }
        }
    }
    md
}

/// The allocation-quality section: per scenario its weights, its table of errors and
/// tests, and its box plots (`errors_<scenario>.svg`, written into `dir`).
fn quality_section(results: &Results, dir: &Path) -> Result<String> {
    let mut md = String::from("\n## Allocation quality\n\nGround-truth-weighted mismatch ‖W*⊙(Y* − XQ)‖₂ / ‖W*⊙Y*‖₂ per task: median (mean) over test teams; Kruskal-Wallis p across methods; Mann-Whitney U p-values for the pairs of the paper's Table I, two-sided / one-sided (alternative: the second method has smaller errors), next to Table I's.\n\n");
    for s in &results.scenarios {
        md.push_str(&scenario_quality(results, s));
        let file = plot_errors(results, s, dir)?;
        md.push_str(&format!("\n![errors]({file})\n\n"));
    }
    Ok(md)
}

/// One scenario's weights and its table of errors and tests per task.
fn scenario_quality(results: &Results, s: &ScenarioResults) -> String {
    let mut md = format!(
        "### {}\n\nW* = {}; learned (rep 0, N = {}) = {}; no_inherent_diversity = {}; inverse (rows normalised) = {}, its target {}; Y* = {}\n\n| task |",
        s.scenario,
        fmt_rows(&s.true_weights),
        results.config.n_max,
        fmt_rows(&s.learned_weights),
        fmt_rows(&s.no_inherent_weights),
        fmt_rows(&s.inverse_weights),
        fmt_rows(&s.inverse_target),
        fmt_rows(&s.true_target),
    );
    for m in &results.methods {
        md.push_str(&format!(" {m} |"));
    }
    md.push_str(" KW p |");
    for (a, b) in PAIRS {
        md.push_str(&format!(
            " {} vs {} | Table I |",
            method_name(a),
            method_name(b)
        ));
    }
    md.push_str(" preference vs inverse |");
    md.push_str("\n|---|");
    md.push_str(&"---|".repeat(results.methods.len() + 2 + 2 * PAIRS.len()));
    md.push('\n');
    for (m, t) in s.p_values.iter().enumerate() {
        md.push_str(&format!("| {m} |"));
        for name in &results.methods {
            let e = &s.errors[name][m];
            md.push_str(&format!(" {:.4} ({:.4}) |", median(e), mean(e)));
        }
        md.push_str(&format!(" {} |", fmt_p(t.kruskal_p)));
        for (i, p) in t.pairs.iter().enumerate() {
            let paper = PAPER_TABLE_I[i]
                .get(m)
                .map(|&v| fmt_p(v))
                .unwrap_or_default();
            md.push_str(&format!(
                " {} / {} | {paper} |",
                fmt_p(p.two_sided),
                fmt_p(p.one_sided)
            ));
        }
        md.push_str(&format!(
            " {} / {} |",
            fmt_p(t.inverse.two_sided),
            fmt_p(t.inverse.one_sided)
        ));
        md.push('\n');
    }
    md
}

/// `errors_<scenario>.svg`: the box plots of one scenario's errors per task and method,
/// the Table I pairs marked; returns the file's name.
fn plot_errors(results: &Results, s: &ScenarioResults, dir: &Path) -> Result<String> {
    let file = format!("errors_{}.svg", sanitize(&s.scenario));
    let groups: Vec<crate::plot::BoxGroup> = (0..s.p_values.len())
        .map(|m| crate::plot::BoxGroup {
            label: format!("task {m}"),
            series: results
                .methods
                .iter()
                .map(|name| (name.clone(), s.errors[name][m].clone()))
                .collect(),
        })
        .collect();
    let index = |m: Method| METHODS.iter().position(|&x| x == m).expect("method listed");
    let marks: Vec<crate::plot::Significance> = s
        .p_values
        .iter()
        .enumerate()
        .flat_map(|(m, t)| {
            t.pairs
                .iter()
                .zip(PAIRS)
                .map(move |(p, (a, b))| crate::plot::Significance {
                    group: m,
                    a: index(a).min(index(b)),
                    b: index(a).max(index(b)),
                    pvalue: p.two_sided,
                })
        })
        .collect();
    crate::plot::box_plots(
        &dir.join(&file),
        &format!("Weighted allocation error, scenario {}", s.scenario),
        "‖W*⊙(Y*−XQ)‖ / ‖W*⊙Y*‖",
        &groups,
        &marks,
    )
    .map_err(plot_error)?;
    Ok(file)
}

/// The gap each method closes, the pooled tests and the learners' cost, one row per
/// scenario.
fn gap_section(results: &Results) -> String {
    let pct = |v: Option<f64>| v.map_or("–".to_string(), |v| format!("{:.1}%", 100.0 * v));
    let mut md = String::from(
        "\n## Gap closed\n\nMean error over tasks and test teams of no_preference and of the oracle (the expert's own W*, Y* and objective); the gap as a share of no_preference's error; the share of the gap each method closes, `(E_no_preference − E_method)/(E_no_preference − E_oracle)`; Mann-Whitney U on the errors pooled over tasks, one-sided (alternative: inverse's errors are smaller).\n\n| scenario | no_preference | oracle | gap | preference | no_inherent_diversity | inverse | inverse_online | preference vs inverse p | no_preference vs inverse p |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for s in &results.scenarios {
        let g = &s.gap;
        let closed = |m: &str| pct(g.closed.get(m).copied().flatten());
        let p = |i: usize| s.pooled.get(i).map_or("–".into(), |t| fmt_p(t.one_sided));
        md.push_str(&format!(
            "| {} | {:.4} | {:.4} | {:.1}% | {} | {} | {} | {} | {} | {} |\n",
            s.scenario,
            g.no_preference,
            g.oracle,
            100.0 * g.relative,
            closed("preference"),
            closed("no_inherent_diversity"),
            closed("inverse"),
            closed("inverse_online"),
            p(0),
            p(1),
        ));
    }
    md.push_str("\n### Cost of the learners\n\nOn the demonstrations of repetition 0 at the largest N: the CV formulas (statistics and weights), the batch inverse learner (its loss from the start point to the learned one, with the certified upper bound) and one online pass.\n\n| scenario | formulas | inverse | inverse oracle calls | inverse passes | inverse loss (start → learned ≤ bound) | proven optimal | online | online oracle calls |\n|---|---|---|---|---|---|---|---|---|\n");
    for s in &results.scenarios {
        let cost = |m: &str| s.cost.get(m);
        let secs = |m: &str| cost(m).map_or("–".into(), |c| format!("{:.3} s", c.seconds));
        let calls = |m: &str| cost(m).map_or("–".into(), |c| c.oracle_calls.to_string());
        let f = &s.inverse_fit;
        md.push_str(&format!(
            "| {} | {} | {} | {} | {} | {:.3e} → {:.3e} ≤ {:.3e} | {:.1}% | {} | {} |\n",
            s.scenario,
            secs("formulas"),
            secs("inverse"),
            calls("inverse"),
            f.passes,
            f.start_loss,
            f.loss,
            f.loss_bound,
            100.0 * f.optimal_share,
            secs("inverse_online"),
            calls("inverse_online"),
        ));
    }
    for s in &results.scenarios {
        if let Some(r) = &s.inverse_refined {
            md.push_str(&format!(
                "\n{}: the batch fit (squared family) refined in the task-norm family, the expert's own: loss under task norms {:.3e} → {:.3e} ≤ {:.3e} in {} passes ({:.1}% proven optimal); `inverse` allocates with `task_norms` (its cost above includes the refinement).\n",
                s.scenario,
                r.start_loss,
                r.loss,
                r.loss_bound,
                r.passes,
                100.0 * r.optimal_share
            ));
        }
    }
    md
}
