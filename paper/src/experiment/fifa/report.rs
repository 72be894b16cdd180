//! The FIFA study's report: `report.md`, `results.json` and the plots.

use super::{Results, Variant, AUTHORS_TOPK};
use crate::fifa::NUM_TRAITS;
use muster::error::{Error, Result};
use std::path::Path;

/// One row of a report table: name, correct of 11, score, vs no_preference, solve ms,
/// proven optimal.
fn variant_row(v: &Variant) -> String {
    format!(
        "| {} | {:.2} | {:.1}% | {:.3} | {:.2} | {}/{} |\n",
        v.name,
        v.mean_correct,
        100.0 * v.mean_score,
        v.normalized_score,
        v.mean_solve_ms,
        v.optimal,
        v.scores.len()
    )
}

/// The report's sections on the inverse learners and the per-player classifiers.
fn learners_section(md: &mut String, results: &Results) {
    if !results.inverse.is_empty() {
        let start = match results.config.inverse.as_ref().map(|i| i.start) {
            Some(super::Start::Logistic) => ", starting from the per-player scores of the logistic regression fitted on the same training players (`classifier:logistic` below) and refined by the structured hinge",
            _ => ", starting from uniform weights (no preference)",
        };
        md.push_str(&format!("\n## Inverse optimisation\n\n`inverse`: the batch learner per fold on the training line-ups{}; `inverse_online`: one pass of the online learner. Both allocate with the squared objective.\n\n| variant | correct of 11 | score | vs no_preference | solve ms | proven optimal |\n|---|---|---|---|---|---|\n", start));
        for v in &results.inverse {
            md.push_str(&variant_row(v));
        }
        if !results.margins.is_empty() {
            md.push_str("\nThe batch learner's margin γ, target box κ and pass cap, chosen in each fold by cross-validation over that fold's training line-ups (mean held-out share of players placed as demonstrated per candidate γ/κ/passes; 0 passes keeps the start; \"widest\" is the start classifier's own placements, as far as box κ allows):\n\n| fold | γ | κ | passes | agreement per candidate | search s |\n|---|---|---|---|---|---|\n");
            for (f, m) in results.margins.iter().enumerate() {
                let per: Vec<String> = m
                    .agreement
                    .iter()
                    .map(|c| match c.widest {
                        true => format!("widest/{}: {:.4}", c.target_box, c.agreement),
                        false => format!(
                            "{}/{}/{}: {:.4}",
                            c.margin, c.target_box, c.passes, c.agreement
                        ),
                    })
                    .collect();
                let passes = match m.widest {
                    true => "widest".to_string(),
                    false => m.passes.to_string(),
                };
                md.push_str(&format!(
                    "| {f} | {} | {} | {} | {} | {:.1} |\n",
                    m.margin,
                    m.target_box,
                    passes,
                    per.join(", "),
                    m.seconds
                ));
            }
        }
        push_tests(md, &results.inverse_tests);
        md.push_str("\nCost over all folds (the loss is the mean over folds: batch from its start point to the learned point, ≤ its certified bound; online over its last window):\n\n| learner | seconds | oracle calls | passes | loss |\n|---|---|---|---|---|\n");
        for (name, c) in &results.cost {
            md.push_str(&format!(
                "| {name} | {:.3} | {} | {} | {:.3e} → {:.3e} ≤ {:.3e} |\n",
                c.seconds, c.oracle_calls, c.passes, c.start_loss, c.loss, c.loss_bound
            ));
        }
    }
    if !results.classifiers.is_empty() {
        md.push_str(&format!("\n## Per-player classifiers\n\nThe strongest simple baselines: a linear rule per player and position, learned from the players of the training line-ups (each once, labelled with his demonstrated position), each test line-up then placed under its 1/4/4/2 sizes so that the total score is highest (solved exactly by the allocator). `classifier:lda`: linear discriminant analysis (pooled covariance); `classifier:logistic`: multinomial logistic regression (ridge λ = {}, Newton's method). Fitted on training folds only; nothing tuned on test line-ups.\n\n| variant | correct of 11 | score | vs no_preference | placement ms | proven optimal |\n|---|---|---|---|---|---|\n", super::CLASSIFIER_RIDGE));
        for v in &results.classifiers {
            md.push_str(&variant_row(v));
        }
        push_tests(md, &results.classifier_tests);
        if let Some(c) = results.cost.get("classifiers") {
            md.push_str(&format!(
                "\nFitting both over all folds: {:.3} s.\n",
                c.seconds
            ));
        }
    }
}

/// A table of two-sided Mann-Whitney tests `(a, b, U, p)`.
fn push_tests(md: &mut String, tests: &[(String, String, f64, f64)]) {
    md.push_str("\n| pair | U | p (two-sided) |\n|---|---|---|\n");
    for (a, b, u, p) in tests {
        md.push_str(&format!(
            "| {a} vs {b} | {u:.1} | {} |\n",
            crate::experiment::fmt_p(*p)
        ));
    }
}

/// Write `report.md`, `results.json` and the plots into `dir` (created if needed).
pub fn write(results: &Results, dir: &Path) -> Result<()> {
    crate::experiment::write_results(results, dir)?;
    let plot_err = |e: crate::plot::PlotError| Error::Invalid(format!("plot: {e}"));
    let ks: Vec<(f64, &Variant)> = results
        .config
        .top_k
        .iter()
        .map(|&k| k as f64)
        .zip(&results.top_k)
        .collect();
    if !ks.is_empty() {
        crate::plot::line_plot(
            &dir.join("topk_score.svg"),
            "FIFA 20: score of top-k pruning, normalised by no_preference",
            "k (traits kept)",
            "score / no_preference score",
            &[
                (
                    "top-k preference".to_string(),
                    ks.iter().map(|(k, v)| (*k, v.normalized_score)).collect(),
                ),
                (
                    "no_preference".to_string(),
                    ks.iter().map(|(k, _)| (*k, 1.0)).collect(),
                ),
            ],
            None,
        )
        .map_err(plot_err)?;
        crate::plot::line_plot(
            &dir.join("topk_time.svg"),
            "FIFA 20: solve time of top-k pruning, normalised by no_preference",
            "k (traits kept)",
            "time / no_preference time",
            &[(
                "top-k preference".to_string(),
                ks.iter().map(|(k, v)| (*k, v.normalized_time)).collect(),
            )],
            None,
        )
        .map_err(plot_err)?;
    }
    crate::plot::box_plots(
        &dir.join("scores.svg"),
        "FIFA 20: share of players at their true position",
        "share correct per line-up",
        &[crate::plot::BoxGroup {
            label: "all folds".to_string(),
            series: results
                .methods
                .iter()
                .map(|v| (v.name.clone(), v.scores.clone()))
                .collect(),
        }],
        &results
            .comparison
            .pairs
            .iter()
            .enumerate()
            .map(|(i, p)| crate::plot::Significance {
                group: 0,
                a: [0, 0, 1][i],
                b: [1, 2, 2][i],
                pvalue: p.3,
            })
            .collect::<Vec<_>>(),
    )
    .map_err(plot_err)?;

    let mut md = String::new();
    let c = &results.config;
    md.push_str("# FIFA 20 study\n\n");
    md.push_str(&format!(
        "{} players, {}-fold cross-validation grouped by nationality, {} training and {} test line-ups per fold (seed {}).\n\n",
        results.players, c.folds, c.train_lineups, c.test_lineups, c.seed
    ));
    md.push_str(&format!(
        "Traits used: {} of {}{}.\n\n",
        results.traits.len(),
        NUM_TRAITS,
        if results.left_out.is_empty() {
            String::new()
        } else {
            format!(
                " ({} left out: empty for every kept player in this file)",
                results.left_out.join(", ")
            )
        }
    ));
    md.push_str(&format!(
        "Main comparison and top-k under the **{}** formula (α={}, β={}, τ={}, c={}, rows normalised: {}).\n\n",
        c.params.formula, c.params.alpha, c.params.beta, c.params.tau, c.params.c, c.params.normalize
    ));
    md.push_str("| method | correct of 11 | score | vs no_preference | solve ms | proven optimal |\n|---|---|---|---|---|---|\n");
    for v in &results.methods {
        md.push_str(&variant_row(v));
    }
    md.push_str(&format!(
        "\nKruskal-Wallis across methods: H = {:.3}, p = {}.\n\n| pair | U | p |\n|---|---|---|\n",
        results.comparison.kruskal_h,
        crate::experiment::fmt_p(results.comparison.kruskal_p)
    ));
    for (a, b, u, p) in &results.comparison.pairs {
        md.push_str(&format!(
            "| {a} vs {b} | {u:.1} | {} |\n",
            crate::experiment::fmt_p(*p)
        ));
    }
    if !results.formulas.is_empty() {
        md.push_str("\n## Formulas side by side\n\n`paper`: the paper's text (raw CVs, β = 0.5), squared objective. `scaled`: the authors' numerical-study formula (CVs scaled by their maximum, β = 0, rows normalised), squared objective. `authors_fifa`: the authors' FIFA code (scaled, β = −0.5, no normalisation, n = 1 for no_inherent_diversity), task-norm objective. The paper reports 7.49 of 11 with preferences and 7.20 without.\n\n| variant | correct of 11 | score | vs no_preference | solve ms | proven optimal |\n|---|---|---|---|---|---|\n");
        for v in &results.formulas {
            md.push_str(&variant_row(v));
        }
        if let Some(b) = results.methods.iter().find(|v| v.name == "no_preference") {
            md.push_str(&format!(
                "| no_preference (all variants) | {:.2} | {:.1}% | 1.000 | {:.2} | {}/{} |\n",
                b.mean_correct,
                100.0 * b.mean_score,
                b.mean_solve_ms,
                b.optimal,
                b.scores.len()
            ));
        }
    }
    learners_section(&mut md, results);
    if !results.top_k.is_empty() {
        md.push_str("\n## Top-k trait pruning (preference weights)\n\nThe authors' column is their published per-trait-count result (`no_natural_score_<k>traits.json` in their repository: mean of 11 over their 40 line-ups; their baseline 7.20).\n\n| k | correct of 11 | score / baseline | time / baseline | solve ms | authors' correct of 11 |\n|---|---|---|---|---|---|\n");
        for v in &results.top_k {
            let k: usize = v.name.trim_start_matches("top_k=").parse().unwrap_or(0);
            let authors = AUTHORS_TOPK
                .get(k.wrapping_sub(1))
                .map(|a| format!("{a:.2}"))
                .unwrap_or_default();
            md.push_str(&format!(
                "| {k} | {:.2} | {:.3} | {:.3} | {:.2} | {authors} |\n",
                v.mean_correct, v.normalized_score, v.normalized_time, v.mean_solve_ms
            ));
        }
        md.push_str("\n![score](topk_score.svg)\n![time](topk_time.svg)\n");
    }
    md.push_str("\n![scores](scores.svg)\n\nFor reference, the authors' shipped results: 7.20 of 11 (65.5%) for the baseline, 7.49 of 11 (68.1%) at best, about 1.5 s per allocation (CPLEX).\n");
    let path = dir.join("report.md");
    std::fs::write(&path, md).map_err(|e| Error::io(format!("writing {}", path.display()), e))?;
    Ok(())
}
