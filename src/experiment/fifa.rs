//! The FIFA 20 study: learn a coach's implicit preferences from line-ups and place players.
//!
//! * Data: the kept players of [`crate::fifa::Dataset`] (4,104 on the real file).
//! * Folds: `folds`-fold cross-validation grouped by nationality (all players of one
//!   nationality in the same fold).
//! * Demonstrations: `train_lineups` line-ups of 11 (1 GK, 4 defence, 4 midfield, 2 attack)
//!   drawn from the training players; each player is one species (a_s = 1) placed at his
//!   true position, so Q is 11×37 and X is 4×11.
//! * Evaluation: `test_lineups` line-ups from the held-out fold; the allocator (task sizes
//!   1/4/4/2, every player assigned, exact) places each player; the score of a line-up is
//!   the share of players placed at their true position.
//! * Compared: `preference`, `no_preference`, `no_inherent_diversity`, and top-k trait
//!   pruning of the preference weights for each k in `top_k`; scores and solve times are
//!   also given normalised by the `no_preference` baseline.

use super::{compare, mean, method_name, Comparison, METHODS};
use crate::demo::Demonstration;
use crate::error::{Error, Result};
use crate::fifa::{self, Dataset, LINEUP, LINEUP_SIZE, NUM_POSITIONS, NUM_TRAITS};
use crate::infer::{Accumulator, Method, WeightParams};
use crate::model::Model;
use crate::wire::{self, AllocateRequest};
use nalgebra::DMatrix;
use rand::rngs::StdRng;
use rand::SeedableRng;
use serde::Serialize;
use std::path::Path;

/// Settings of the study.
#[derive(Debug, Clone, Serialize)]
pub struct Config {
    /// Cross-validation folds (grouped by nationality).
    pub folds: usize,
    /// Training line-ups per fold.
    pub train_lineups: usize,
    /// Test line-ups per fold.
    pub test_lineups: usize,
    /// Values of k for top-k pruning.
    pub top_k: Vec<usize>,
    /// Seed of folds and line-up draws.
    pub seed: u64,
    /// Time limit per allocation, ms.
    pub time_limit_ms: u64,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            folds: 4,
            train_lineups: 1000,
            test_lineups: 100,
            top_k: (1..=NUM_TRAITS).collect(),
            seed: 20,
            time_limit_ms: 5000,
        }
    }
}

/// Scores and times of one variant (a method or a top-k setting) over all test line-ups.
#[derive(Debug, Clone, Serialize)]
pub struct Variant {
    /// `preference`, `no_preference`, `no_inherent_diversity` or `top_k=K`.
    pub name: String,
    /// Share of players at their true position, per test line-up.
    pub scores: Vec<f64>,
    /// Solve time per line-up, ms.
    pub solve_ms: Vec<f64>,
    /// Line-ups whose allocation was proven optimal.
    pub optimal: usize,
    /// Mean score.
    pub mean_score: f64,
    /// Mean players placed correctly, of 11.
    pub mean_correct: f64,
    /// Mean solve time, ms.
    pub mean_solve_ms: f64,
    /// Mean score divided by the no-preference baseline's.
    pub normalized_score: f64,
    /// Mean solve time divided by the no-preference baseline's.
    pub normalized_time: f64,
}

/// Everything the study measured.
#[derive(Debug, Clone, Serialize)]
pub struct Results {
    /// The settings.
    pub config: Config,
    /// Players used.
    pub players: usize,
    /// The three methods.
    pub methods: Vec<Variant>,
    /// Top-k pruning of the preference weights.
    pub top_k: Vec<Variant>,
    /// Kruskal-Wallis and Mann-Whitney U across the three methods' line-up scores.
    pub comparison: Comparison,
    /// The mean learned weight per position and trait, over folds (4×37).
    pub mean_weights: Vec<Vec<f64>>,
}

fn lineup_demo(ds: &Dataset, lineup: &[usize; LINEUP_SIZE]) -> Result<Demonstration> {
    let q = DMatrix::from_fn(LINEUP_SIZE, NUM_TRAITS, |i, u| {
        ds.players[lineup[i]].traits[u]
    });
    let x = DMatrix::from_fn(NUM_POSITIONS, LINEUP_SIZE, |m, i| {
        (ds.players[lineup[i]].position.index() == m) as u32
    });
    Demonstration::new(q, x, Some(vec![1; LINEUP_SIZE]))
}

fn request(
    ds: &Dataset,
    lineup: &[usize; LINEUP_SIZE],
    method: Method,
    top_k: Option<usize>,
    time_limit_ms: u64,
) -> AllocateRequest {
    AllocateRequest {
        protocol: None,
        q: lineup
            .iter()
            .map(|&p| ds.players[p].traits.to_vec())
            .collect(),
        available: vec![1; LINEUP_SIZE],
        assign_all: true,
        task_size: Some(LINEUP.iter().map(|&n| [n as u32, n as u32]).collect()),
        top_k,
        method: Some(method),
        exact: Some(true),
        time_limit_ms: Some(time_limit_ms),
        y_star: None,
        weights: None,
    }
}

#[derive(Default)]
struct Tally {
    scores: Vec<f64>,
    solve_ms: Vec<f64>,
    optimal: usize,
}

fn evaluate(
    ds: &Dataset,
    model: &Model,
    lineup: &[usize; LINEUP_SIZE],
    method: Method,
    top_k: Option<usize>,
    cfg: &Config,
    tally: &mut Tally,
) -> Result<()> {
    let req = request(ds, lineup, method, top_k, cfg.time_limit_ms);
    let reply = wire::allocate(&req, Some(model))?;
    let correct = (0..LINEUP_SIZE)
        .filter(|&i| {
            let truth = ds.players[lineup[i]].position.index();
            reply.x[truth][i] == 1
        })
        .count();
    tally.scores.push(correct as f64 / LINEUP_SIZE as f64);
    tally.solve_ms.push(reply.solve_micros as f64 / 1e3);
    tally.optimal += reply.optimal as usize;
    Ok(())
}

/// Run the study. `progress(done, total)` is called after each test line-up.
pub fn run(ds: &Dataset, cfg: &Config, mut progress: impl FnMut(usize, usize)) -> Result<Results> {
    if cfg.folds < 2 {
        return Err(Error::Invalid(
            "the FIFA study needs at least 2 folds".into(),
        ));
    }
    if let Some(&k) = cfg.top_k.iter().find(|&&k| k == 0 || k > NUM_TRAITS) {
        return Err(Error::Invalid(format!(
            "top_k value {k} is out of 1..={NUM_TRAITS}"
        )));
    }
    let folds = ds.nationality_folds(cfg.folds, cfg.seed);
    let mut rng = StdRng::seed_from_u64(cfg.seed ^ 0x5eed);
    let mut method_tally: Vec<Tally> = METHODS.iter().map(|_| Tally::default()).collect();
    let mut k_tally: Vec<Tally> = cfg.top_k.iter().map(|_| Tally::default()).collect();
    let mut weight_sum = vec![vec![0.0; NUM_TRAITS]; NUM_POSITIONS];
    let total = cfg.folds * cfg.test_lineups;
    let mut done = 0;
    for (f, test) in folds.iter().enumerate() {
        let train: Vec<usize> = folds
            .iter()
            .enumerate()
            .filter(|&(g, _)| g != f)
            .flat_map(|(_, v)| v.iter().copied())
            .collect();
        let train_parts = ds.partition_by_position(&train);
        let test_parts = ds.partition_by_position(test);
        let mut acc = Accumulator::new();
        for _ in 0..cfg.train_lineups {
            let lineup = fifa::sample_lineup_from_partition(&train_parts, &mut rng)
                .ok_or_else(|| Error::Invalid(format!("fold {f}: too few training players")))?;
            acc.add(&lineup_demo(ds, &lineup)?)?;
        }
        let st = acc
            .statistics()
            .ok_or_else(|| Error::Invalid("no training line-ups".into()))?;
        let names = Some(vec![
            "goalkeeper".to_string(),
            "defence".into(),
            "midfield".into(),
            "attack".into(),
        ]);
        let traits = Some(fifa::TRAIT_NAMES.iter().map(|s| s.to_string()).collect());
        let model = Model::from_statistics(&st, WeightParams::default(), 1 + f as u64)
            .with_names(names, traits)?;
        for (m, row) in model.weights.iter().enumerate() {
            for (u, w) in row.iter().enumerate() {
                weight_sum[m][u] += w / cfg.folds as f64;
            }
        }
        for _ in 0..cfg.test_lineups {
            let lineup = fifa::sample_lineup_from_partition(&test_parts, &mut rng)
                .ok_or_else(|| Error::Invalid(format!("fold {f}: too few test players")))?;
            for (i, &method) in METHODS.iter().enumerate() {
                evaluate(ds, &model, &lineup, method, None, cfg, &mut method_tally[i])?;
            }
            for (i, &k) in cfg.top_k.iter().enumerate() {
                evaluate(
                    ds,
                    &model,
                    &lineup,
                    Method::Preference,
                    Some(k),
                    cfg,
                    &mut k_tally[i],
                )?;
            }
            done += 1;
            progress(done, total);
        }
    }
    let base = &method_tally[1];
    let (base_score, base_time) = (mean(&base.scores), mean(&base.solve_ms));
    let variant = |name: String, t: &Tally| Variant {
        mean_score: mean(&t.scores),
        mean_correct: mean(&t.scores) * LINEUP_SIZE as f64,
        mean_solve_ms: mean(&t.solve_ms),
        normalized_score: mean(&t.scores) / base_score.max(1e-300),
        normalized_time: mean(&t.solve_ms) / base_time.max(1e-300),
        name,
        scores: t.scores.clone(),
        solve_ms: t.solve_ms.clone(),
        optimal: t.optimal,
    };
    let methods: Vec<Variant> = METHODS
        .iter()
        .zip(&method_tally)
        .map(|(&m, t)| variant(method_name(m).to_string(), t))
        .collect();
    let top_k = cfg
        .top_k
        .iter()
        .zip(&k_tally)
        .map(|(k, t)| variant(format!("top_k={k}"), t))
        .collect();
    let names: Vec<&str> = METHODS.iter().map(|&m| method_name(m)).collect();
    let samples: Vec<Vec<f64>> = methods.iter().map(|v| v.scores.clone()).collect();
    Ok(Results {
        config: cfg.clone(),
        players: ds.len(),
        comparison: compare(&names, &samples),
        methods,
        top_k,
        mean_weights: weight_sum,
    })
}

/// Write `report.md`, `results.json` and the plots into `dir` (created if needed).
pub fn write(results: &Results, dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir)
        .map_err(|e| Error::io(format!("creating {}", dir.display()), e))?;
    let json = serde_json::to_string_pretty(results).expect("results serialize");
    let path = dir.join("results.json");
    std::fs::write(&path, json).map_err(|e| Error::io(format!("writing {}", path.display()), e))?;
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
    md.push_str("| method | correct of 11 | score | vs no_preference | solve ms | proven optimal |\n|---|---|---|---|---|---|\n");
    for v in &results.methods {
        md.push_str(&format!(
            "| {} | {:.2} | {:.1}% | {:.3} | {:.2} | {}/{} |\n",
            v.name,
            v.mean_correct,
            100.0 * v.mean_score,
            v.normalized_score,
            v.mean_solve_ms,
            v.optimal,
            v.scores.len()
        ));
    }
    md.push_str(&format!(
        "\nKruskal-Wallis across methods: H = {:.3}, p = {}.\n\n| pair | U | p |\n|---|---|---|\n",
        results.comparison.kruskal_h,
        super::fmt_p(results.comparison.kruskal_p)
    ));
    for (a, b, u, p) in &results.comparison.pairs {
        md.push_str(&format!("| {a} vs {b} | {u:.1} | {} |\n", super::fmt_p(*p)));
    }
    if !results.top_k.is_empty() {
        md.push_str("\n## Top-k trait pruning (preference weights)\n\n| k | correct of 11 | score / baseline | time / baseline | solve ms |\n|---|---|---|---|---|\n");
        for v in &results.top_k {
            md.push_str(&format!(
                "| {} | {:.2} | {:.3} | {:.3} | {:.2} |\n",
                v.name.trim_start_matches("top_k="),
                v.mean_correct,
                v.normalized_score,
                v.normalized_time,
                v.mean_solve_ms
            ));
        }
        md.push_str("\n![score](topk_score.svg)\n![time](topk_time.svg)\n");
    }
    md.push_str("\n![scores](scores.svg)\n\nFor reference, the authors' shipped results: 7.20 of 11 (65.5%) for the baseline, 7.49 of 11 (68.1%) at best, about 1.5 s per allocation (CPLEX).\n");
    let path = dir.join("report.md");
    std::fs::write(&path, md).map_err(|e| Error::io(format!("writing {}", path.display()), e))?;
    Ok(())
}
