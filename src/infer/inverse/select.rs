//! Choosing the margin γ of the structured hinge ([`BatchConfig::margin`]), and with it
//! the target box κ ([`BatchConfig::target_box`]), by k-fold cross-validation over the
//! demonstrations given, so that nothing outside them (a test split) takes part.
//!
//! The demonstrations are shuffled (seeded) and cut into `folds` parts. For each candidate
//! pair (γ, κ) of the grid and each part, the batch learner is fitted on the other parts and scored on the held-out
//! part by its **agreement**: the allocator's team for each held-out demonstration's team
//! under the fitted point (argmin `f_θ` over the same feasible set, no margin), and the
//! share of its agents placed as the demonstration placed them, `1 − Δ(X̂, X_i)/n_i`
//! (Δ the agents placed elsewhere, `n_i` those the demonstration placed). The pair of
//! highest mean agreement wins (the first in the grid's order, γ outer, then κ, then the
//! passes, on a tie). The pass cap can be searched too ([`MarginSearch::passes`]): from
//! a good start ([`BatchConfig::start_scores`]) fewer passes are early stopping, and 0
//! keeps the start itself. The widest start itself ([`MarginSearch::widest`]) can be a
//! candidate too: the scores' own placements, against what the hinge makes of them.

use super::oracle::{moved, Prepared};
use super::{fit, BatchConfig, Fit};
use crate::allocate::{self, Options};
use crate::demo::Demonstration;
use crate::error::{Error, Result};
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// How [`select_margin`] searches.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MarginSearch {
    /// The candidates γ ≥ 0, in order of preference on a tie.
    pub candidates: Vec<f64>,
    /// The candidates κ > 0 of the target box (default: the batch learner's own).
    #[serde(default)]
    pub target_boxes: Vec<f64>,
    /// Parts of the cross-validation (≥ 2).
    pub folds: usize,
    /// Seed of the shuffle.
    pub seed: u64,
    /// Cap on the passes of each fit of the search (0: the learner's own `max_passes`, as
    /// the final fit; the final fit always keeps its own). Not used with
    /// [`MarginSearch::passes`].
    pub max_passes: usize,
    /// Candidates of the pass cap itself (default none: not searched), each fit of the
    /// search capped at its candidate's; the choice is [`MarginChoice::passes`], which the
    /// caller gives its final fit.
    #[serde(default)]
    pub passes: Vec<usize>,
    /// Also score, per κ, the widest start itself with no passes
    /// ([`BatchConfig::start_widest`], [`BatchConfig::max_passes`] 0): where the splits
    /// have start scores, the agents placed as the scores place them, as far as the box
    /// allows (default false). Its candidates follow the grid's, with γ of the first
    /// candidate (no pass, so no γ, takes part in it); the choice is
    /// [`MarginChoice::widest`].
    #[serde(default)]
    pub widest: bool,
}

impl Default for MarginSearch {
    fn default() -> Self {
        MarginSearch {
            candidates: vec![0.1, 0.3, 1.0],
            target_boxes: Vec::new(),
            folds: 2,
            seed: 0,
            max_passes: 10,
            passes: Vec::new(),
            widest: false,
        }
    }
}

/// What [`select_margin`] found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MarginChoice {
    /// The chosen γ.
    pub margin: f64,
    /// The chosen κ.
    pub target_box: f64,
    /// The chosen pass cap (the learner's own where [`MarginSearch::passes`] is empty; 0
    /// with [`MarginChoice::widest`]).
    pub passes: usize,
    /// Whether the widest start itself won ([`MarginSearch::widest`]): the final fit then
    /// takes [`BatchConfig::start_widest`] and no passes.
    #[serde(default)]
    pub widest: bool,
    /// Per candidate of the grid, in its order.
    pub agreement: Vec<Candidate>,
    /// Wall-clock time of the search, s.
    pub seconds: f64,
}

/// One point of the search's grid and its score.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Candidate {
    /// γ.
    pub margin: f64,
    /// κ.
    pub target_box: f64,
    /// The pass cap of its fits.
    pub passes: usize,
    /// The widest start itself ([`MarginSearch::widest`]).
    #[serde(default)]
    pub widest: bool,
    /// The mean held-out agreement over the splits.
    pub agreement: f64,
}

/// The held-out agreement of `fit` on `demos` (see the module documentation).
pub fn agreement(fit: &Fit, demos: &[Demonstration], cfg: &BatchConfig) -> Result<f64> {
    let terms = fit.theta.allocation(&fit.scaling);
    let mut total = 0.0;
    let oracle = cfg.oracle();
    let opts = Options {
        exact: oracle.exact,
        time_limit: oracle.time_limit,
        ..Options::default()
    };
    for d in demos {
        let p = Prepared::new(d, &fit.scaling, &cfg.constraints).problem(&terms)?;
        let x = allocate::solve(&p, &opts)?.x;
        let placed: f64 = d.x().iter().map(|&v| v as f64).sum();
        total += if placed > 0.0 {
            1.0 - moved(&x, d.x()) / placed
        } else {
            1.0
        };
    }
    Ok(total / demos.len().max(1) as f64)
}

/// Choose γ among `search.candidates` (and κ among `search.target_boxes`) by k-fold
/// cross-validation over `demos` with the batch learner's settings `cfg` (its `margin` and
/// `target_box` are replaced by each candidate pair and its `max_passes` capped by the
/// search's).
pub fn select_margin(
    demos: &[Demonstration],
    cfg: &BatchConfig,
    search: &MarginSearch,
) -> Result<MarginChoice> {
    if search.folds < 2 || demos.len() < search.folds {
        return Err(Error::Invalid(format!(
            "a margin search needs at least 2 folds and a demonstration per fold ({} folds, {} demonstrations)",
            search.folds,
            demos.len()
        )));
    }
    let mut order: Vec<usize> = (0..demos.len()).collect();
    order.shuffle(&mut StdRng::seed_from_u64(search.seed));
    let splits: Vec<Split> = (0..search.folds)
        .map(|f| {
            let (mut train, mut held) = (Vec::new(), Vec::new());
            for (k, &i) in order.iter().enumerate() {
                if k % search.folds == f {
                    held.push(demos[i].clone());
                } else {
                    train.push(demos[i].clone());
                }
            }
            Split {
                train,
                held,
                start_scores: None,
            }
        })
        .collect();
    select_margin_on(&splits, cfg, search)
}

/// One part of a cross-validation: fit on `train`, score on `held`.
#[derive(Debug, Clone, PartialEq)]
pub struct Split {
    /// The demonstrations the candidate is fitted on.
    pub train: Vec<Demonstration>,
    /// The demonstrations its agreement is measured on.
    pub held: Vec<Demonstration>,
    /// The start of its fits ([`BatchConfig::start_scores`]), fitted on `train` alone: a
    /// start learned from more than `train` would let the held-out side leak into the
    /// score. `None` starts at the uniform point whatever `cfg` says.
    pub start_scores: Option<Vec<Vec<f64>>>,
}

/// [`select_margin`] over splits the caller made (`search.folds` and `search.seed` are not
/// used). For demonstrations that share agents, a random split of the demonstrations puts
/// the same agents on both sides and rewards fitting those agents; splits by a grouping of
/// the agents (the FIFA study draws each side's line-ups from players of disjoint
/// nationalities) measure what the score is meant to: the agreement on agents not seen.
/// The score of a pair is the mean over the splits of the held-out agreement.
pub fn select_margin_on(
    splits: &[Split],
    cfg: &BatchConfig,
    search: &MarginSearch,
) -> Result<MarginChoice> {
    let start = Instant::now();
    if splits.is_empty()
        || splits
            .iter()
            .any(|s| s.train.is_empty() || s.held.is_empty())
    {
        return Err(Error::Invalid(format!(
            "a margin search needs at least one split, each with demonstrations on both sides ({} splits)",
            splits.len()
        )));
    }
    if search.candidates.is_empty()
        || search
            .candidates
            .iter()
            .any(|g| !(*g >= 0.0 && g.is_finite()))
    {
        return Err(Error::Invalid(format!(
            "margin candidates must be finite and ≥ 0, at least one: {:?}",
            search.candidates
        )));
    }
    if search
        .target_boxes
        .iter()
        .any(|k| !(*k > 0.0 && k.is_finite()))
    {
        return Err(Error::Invalid(format!(
            "target box candidates must be finite and > 0: {:?}",
            search.target_boxes
        )));
    }
    let boxes = if search.target_boxes.is_empty() {
        vec![cfg.target_box]
    } else {
        search.target_boxes.clone()
    };
    let pass_caps = if search.passes.is_empty() {
        vec![match search.max_passes {
            0 => cfg.max_passes,
            cap => cfg.max_passes.min(cap),
        }]
    } else {
        search.passes.clone()
    };
    let mut scores = Vec::new();
    let grid = search.candidates.iter().flat_map(|&g| {
        let caps = &pass_caps;
        boxes
            .iter()
            .flat_map(move |&k| caps.iter().map(move |&p| (g, k, p, false)))
    });
    let widest = boxes
        .iter()
        .filter(|_| search.widest)
        .map(|&k| (search.candidates[0], k, 0, true));
    for (gamma, kappa, passes, widest) in grid.chain(widest) {
        let inner = BatchConfig {
            margin: gamma,
            target_box: kappa,
            max_passes: passes,
            start_widest: widest,
            ..cfg.clone()
        };
        let mut sum = 0.0;
        for split in splits {
            let inner = BatchConfig {
                start_scores: split.start_scores.clone(),
                ..inner.clone()
            };
            let fitted = fit(&split.train, &inner)?;
            sum += agreement(&fitted, &split.held, cfg)?;
        }
        scores.push(Candidate {
            margin: gamma,
            target_box: kappa,
            passes,
            widest,
            agreement: sum / splits.len() as f64,
        });
    }
    let best = scores
        .iter()
        .copied()
        .fold(None::<Candidate>, |best, c| match best {
            Some(b) if b.agreement >= c.agreement => best,
            _ => Some(c),
        })
        .expect("at least one candidate");
    Ok(MarginChoice {
        margin: best.margin,
        target_box: best.target_box,
        passes: if best.widest {
            0
        } else if search.passes.is_empty() {
            cfg.max_passes
        } else {
            best.passes
        },
        widest: best.widest,
        agreement: scores,
        seconds: start.elapsed().as_secs_f64(),
    })
}
