//! The inverse learners of one fold of the FIFA study: the margin's cross-validation on
//! the fold's training players, split by nationality, then the batch and online fits.

use super::{lineup_constraints, lineup_demo, Config, Cost, InverseSettings, Start};
use super::{CLASSIFIER_RIDGE, NUM_POSITIONS};
use crate::experiment::classifier::Softmax;
use crate::fifa::{self, Dataset};
use muster::demo::Demonstration;
use muster::error::{Error, Result};
use muster::infer::inverse::{self, BatchConfig, MarginChoice, MarginSearch, Online, OnlineConfig};
use muster::model::Model;
use rand::rngs::StdRng;
use rand::SeedableRng;
use std::collections::BTreeSet;
use std::time::Instant;

/// One outer fold's training data, as the inverse learners see it.
pub(super) struct Fold<'a> {
    /// The fold's number (seeds its margin search).
    pub(super) index: usize,
    /// The training line-ups.
    pub(super) demos: &'a [Demonstration],
    /// Their players.
    pub(super) players: &'a BTreeSet<usize>,
    /// The players of each training fold (nationality groups).
    pub(super) train_folds: &'a [&'a [usize]],
}

/// The splits of the margin's cross-validation on one fold's training players (see
/// [`InverseSettings::margin_folds`]).
fn margin_splits(
    ds: &Dataset,
    fold: &Fold,
    cfg: &Config,
    inv: &InverseSettings,
) -> Result<Vec<inverse::Split>> {
    let n = fold.train_folds.len();
    if inv.margin_folds == 0 || inv.margin_folds > n {
        return Err(Error::Invalid(format!(
            "margin_folds must be in 1..={n} (the training folds), not {}",
            inv.margin_folds
        )));
    }
    let mut rng = StdRng::seed_from_u64(cfg.seed ^ 0x6d61_7267_696e ^ (fold.index as u64) << 32);
    let draw = |players: &[usize],
                count: usize,
                rng: &mut StdRng|
     -> Result<(Vec<Demonstration>, BTreeSet<usize>)> {
        let parts = ds.partition_by_position(players);
        let mut seen = BTreeSet::new();
        let demos = (0..count)
            .map(|_| {
                let lineup = fifa::sample_lineup_from_partition(&parts, rng).ok_or_else(|| {
                    Error::Invalid(format!(
                        "fold {}: too few players for the margin search",
                        fold.index
                    ))
                })?;
                seen.extend(lineup);
                lineup_demo(ds, &lineup)
            })
            .collect::<Result<_>>()?;
        Ok((demos, seen))
    };
    (0..inv.margin_folds)
        .map(|g| {
            let train: Vec<usize> = fold
                .train_folds
                .iter()
                .enumerate()
                .filter(|&(h, _)| h != g)
                .flat_map(|(_, v)| v.iter().copied())
                .collect();
            let (train, seen) = draw(&train, (cfg.train_lineups / 2).max(1), &mut rng)?;
            let (held, _) = draw(
                fold.train_folds[g],
                (cfg.train_lineups / 5).max(1),
                &mut rng,
            )?;
            Ok(inverse::Split {
                train,
                held,
                start_scores: start_scores(ds, &seen, inv.start)?,
            })
        })
        .collect()
}

/// The batch learner's start ([`InverseSettings::start`]) from the line-ups of
/// `players`: for [`Start::Logistic`] the trait weights of the logistic regression
/// fitted on them (the per-player scores of `classifier:logistic`, biases left out).
fn start_scores(
    ds: &Dataset,
    players: &BTreeSet<usize>,
    start: Start,
) -> Result<Option<Vec<Vec<f64>>>> {
    match start {
        Start::Uniform => Ok(None),
        Start::Logistic => {
            let (x, labels) = super::labelled(ds, players);
            let fit = Softmax::fit(&x, &labels, NUM_POSITIONS, CLASSIFIER_RIDGE)?;
            let b = &fit.coefficients;
            Ok(Some(
                (0..NUM_POSITIONS)
                    .map(|m| (0..x.ncols()).map(|u| b[(m, u)]).collect())
                    .collect(),
            ))
        }
    }
}

/// The batch and online inverse models of one fold (in [`INVERSE_VARIANTS`] order), their
/// cost added to `cost`.
pub(super) fn learn_inverse(
    ds: &Dataset,
    fold: &Fold,
    st: &muster::infer::Statistics,
    cfg: &Config,
    inv: &InverseSettings,
    cost: &mut std::collections::BTreeMap<String, Cost>,
    margins: &mut Vec<MarginChoice>,
) -> Result<Vec<Model>> {
    let batch = BatchConfig {
        constraints: lineup_constraints(),
        max_passes: inv.max_passes,
        batch: inv.batch,
        pool_steps: inv.pool_steps,
        oracle_tolerance: inv.oracle_tolerance,
        oracle_time_limit_ms: cfg.time_limit_ms,
        ..BatchConfig::default()
    };
    // The margin and target box: the ones given, or chosen on this fold's training
    // line-ups alone.
    let fixed = |g: f64, k: f64| (g, k, inv.max_passes, false, 0.0);
    let (margin, target_box, max_passes, start_widest, search_seconds) = match (
        inv.margins.as_slice(),
        inv.target_boxes.as_slice(),
        inv.pass_candidates.as_slice(),
    ) {
        ([], _, _) => fixed(0.0, batch.target_box),
        ([g], [], [] | [_]) => fixed(*g, batch.target_box),
        ([g], [k], [] | [_]) => fixed(*g, *k),
        (several, boxes, passes) => {
            let search = MarginSearch {
                candidates: several.to_vec(),
                target_boxes: boxes.to_vec(),
                max_passes: inv.margin_passes,
                passes: passes.to_vec(),
                widest: inv.widest && inv.start != Start::Uniform,
                ..MarginSearch::default()
            };
            let splits = margin_splits(ds, fold, cfg, inv)?;
            let choice = inverse::select_margin_on(&splits, &batch, &search)?;
            let found = (
                choice.margin,
                choice.target_box,
                choice.passes,
                choice.widest,
                choice.seconds,
            );
            margins.push(choice);
            found
        }
    };
    let batch = BatchConfig {
        margin,
        target_box,
        max_passes,
        start_scores: start_scores(ds, fold.players, inv.start)?,
        start_widest,
        ..batch
    };
    let demos = fold.demos;
    let fit = inverse::fit(demos, &batch)?;
    let c = cost.entry("inverse".into()).or_default();
    c.seconds += fit.seconds + search_seconds;
    c.oracle_calls += fit.oracle_calls;
    c.passes += fit.passes;
    c.start_loss += fit.history.first().copied().unwrap_or(fit.loss);
    c.loss += fit.loss;
    c.loss_bound += fit.loss_bound;
    let batch_model = fit.model(st, cfg.params, 1);
    let t = Instant::now();
    let online_cfg = OnlineConfig {
        constraints: lineup_constraints(),
        oracle_time_limit_ms: cfg.time_limit_ms,
        oracle_tolerance: inv.oracle_tolerance,
        ..OnlineConfig::default()
    };
    let online = Online::one_pass(demos, inv.warmup, online_cfg)?;
    let of = online.fit();
    let c = cost.entry("inverse_online".into()).or_default();
    c.seconds += t.elapsed().as_secs_f64();
    c.oracle_calls += of.oracle_calls;
    c.passes += 1;
    c.loss += of.loss;
    c.loss_bound += of.loss_bound;
    Ok(vec![batch_model, of.model(st, cfg.params, 1)])
}
