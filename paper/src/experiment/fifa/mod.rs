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
//! * Compared: `preference`, `no_preference`, `no_inherent_diversity` under
//!   [`Config::params`] (the scaled formula by default), and top-k trait pruning of the
//!   preference weights for each k in `top_k`; scores and solve times are also given
//!   normalised by the `no_preference` baseline.
//! * Inverse optimisation ([`muster::infer::inverse`], when [`Config::inverse`] is set):
//!   per fold the batch learner on the training line-ups (oracle: the same exact
//!   allocator with every player assigned and the line-up's 1/4/4/2 shape; structured
//!   hinge whose margin γ and target box κ each fold chooses by cross-validation over its
//!   own training players, split by nationality, [`InverseSettings::margins`] and
//!   [`InverseSettings::margin_folds`]) and one pass of
//!   the online learner (scaling fixed after its warm-up line-ups); both allocate with the
//!   squared objective; scored like the others, tested against `preference` and
//!   `no_preference` (Mann-Whitney U, two-sided), with their cost (time, oracle calls)
//!   next to the CV formulas'.
//! * Per-player classifiers ([`CLASSIFIERS`], [`super::classifier`]): linear
//!   discriminant analysis and multinomial logistic regression (ridge
//!   [`CLASSIFIER_RIDGE`]) fitted per fold on the players of the training line-ups (each
//!   once, labelled with his demonstrated position), each test line-up placed under its
//!   1/4/4/2 sizes by the allocator so that the total score is highest; the strongest
//!   simple baselines, tested against every other variant like the inverse learners.
//! * Formulas side by side ([`FORMULA_VARIANTS`]): `preference` and
//!   `no_inherent_diversity` under the paper's formula, the scaled formula, and the
//!   authors' FIFA variant (scaled, `cos(2o − 0.5)`, no normalisation, `n = 1` for the
//!   baseline, the task-norm objective as in their code); `no_preference` is the same
//!   for all (the authors' Frobenius-norm baseline has the minimisers of the squared
//!   objective with W ≡ 1).

use super::classifier::{place, Lda, Scorer, Softmax};
use super::{compare, mean, method_name, Comparison, METHODS};
use crate::fifa::{self, Dataset, LINEUP, LINEUP_SIZE, NUM_POSITIONS, NUM_TRAITS};
use muster::allocate::{AllocationOptions, Objective, Team};
use muster::demo::Demonstration;
use muster::error::{Error, Result};
use muster::infer::inverse::{Constraints, MarginChoice, TaskSizes};
use muster::infer::{Accumulator, Method, WeightParams};
use muster::model::Model;
use nalgebra::DMatrix;
use rand::rngs::StdRng;
use rand::SeedableRng;
use serde::Serialize;
use std::time::Instant;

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
    /// The weight formula and parameters of the main comparison and of top-k.
    pub params: WeightParams,
    /// Also run the formula variants of [`FORMULA_VARIANTS`].
    pub formula_variants: bool,
    /// Run the inverse learners with these settings (`None`: skip them).
    pub inverse: Option<InverseSettings>,
}

/// Settings of the inverse learners in the FIFA study.
#[derive(Debug, Clone, Serialize)]
pub struct InverseSettings {
    /// Cap on the batch learner's passes (default 40).
    pub max_passes: usize,
    /// Line-ups per step of the batch learner (default 100; 0: one full step per pass).
    pub batch: usize,
    /// Line-ups whose statistics fix the online learner's scaling (default 100).
    pub warmup: usize,
    /// Steps on the pools' model of the loss after each oracle step of the batch learner
    /// ([`muster::infer::inverse::BatchConfig::pool_steps`], default 0).
    pub pool_steps: usize,
    /// Absolute optimality tolerance of the inverse learners' oracle solves
    /// ([`muster::infer::inverse::BatchConfig::oracle_tolerance`], default 0: the
    /// allocator's own gap).
    pub oracle_tolerance: f64,
    /// Candidates of the margin γ of the batch learner's structured hinge
    /// ([`muster::infer::inverse::BatchConfig::margin`]): one value is used as it is;
    /// with several, each fold chooses by cross-validation over its own training line-ups
    /// ([`muster::infer::inverse::select_margin_on`], [`InverseSettings::margin_folds`]
    /// parts, fits capped at [`InverseSettings::margin_passes`] passes). Default 0.3, 1
    /// and 3 (the larger margins ask for a larger scale of `f_θ`, where the linear term of a
    /// start from a classifier outweighs the quadratic one); `[0.0]` is the plain
    /// suboptimality loss.
    pub margins: Vec<f64>,
    /// Candidates of the batch learner's target box κ
    /// ([`muster::infer::inverse::BatchConfig::target_box`]), searched with the margins
    /// (the grid γ × κ) when there are several margins or several boxes; one value is used
    /// as it is. Default `[1, 100]`: the learner's own box, and one wide enough for the
    /// linear term to outweigh the quadratic one (the per-player linear scores of a
    /// classifier are the limit of a wide box).
    pub target_boxes: Vec<f64>,
    /// Splits of the margin's cross-validation (default 2): split `g` fits on line-ups of
    /// the players of every training fold but the `g`-th and scores on line-ups of the
    /// `g`-th fold's players, so that, as on the test fold, the players scored on are of
    /// nationalities the fit never saw. At most the training folds (`folds − 1`). Each
    /// split fits on half as many line-ups as the final fit ([`Config::train_lineups`])
    /// and scores on a fifth as many, drawn with a generator of their own so that the
    /// study's other draws stay as they are.
    pub margin_folds: usize,
    /// Cap on the passes of each fit of the margin's cross-validation (default 0: the
    /// final fit's own, [`InverseSettings::max_passes`]; shorter fits rank the target
    /// boxes differently from the final fit).
    pub margin_passes: usize,
    /// Where the batch learner starts (default [`Start::Logistic`]).
    pub start: Start,
    /// Candidates of the batch learner's pass cap, searched with the margins and boxes
    /// ([`muster::infer::inverse::MarginSearch::passes`]; default `[0, 40]`: the start
    /// itself, or refined for [`InverseSettings::max_passes`] passes). Empty: not
    /// searched, every fit capped at `max_passes` (the search's fits at
    /// [`InverseSettings::margin_passes`]).
    pub pass_candidates: Vec<usize>,
    /// Also offer the cross-validation, per box, the widest start itself with no passes
    /// ([`muster::infer::inverse::MarginSearch::widest`]; default true): the players
    /// placed as the start's classifier places them, as far as the box allows, so that
    /// the refinements must beat the classifier's own rule on held-out nationalities to
    /// be chosen.
    pub widest: bool,
}

/// The starting point of the FIFA study's batch inverse learner
/// ([`muster::infer::inverse::BatchConfig::start_scores`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Start {
    /// Uniform weights, no shift: no preference.
    Uniform,
    /// The per-player scores of the multinomial logistic regression
    /// ([`super::classifier::Softmax`], ridge [`CLASSIFIER_RIDGE`]) fitted on the players of
    /// the same training line-ups (and, in the margin's cross-validation, on each split's
    /// own training side).
    Logistic,
}

impl std::fmt::Display for Start {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Start::Uniform => "uniform",
            Start::Logistic => "logistic",
        })
    }
}

impl std::str::FromStr for Start {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Start, String> {
        match s {
            "uniform" => Ok(Start::Uniform),
            "logistic" => Ok(Start::Logistic),
            _ => Err(format!("unknown start {s:?} (uniform or logistic)")),
        }
    }
}

impl Default for InverseSettings {
    fn default() -> Self {
        InverseSettings {
            max_passes: 40,
            batch: 100,
            warmup: 100,
            pool_steps: 0,
            oracle_tolerance: 0.0,
            margins: vec![0.3, 1.0, 3.0],
            target_boxes: vec![1.0, 100.0],
            margin_folds: 2,
            margin_passes: 0,
            start: Start::Logistic,
            pass_candidates: vec![0, 40],
            widest: true,
        }
    }
}

/// What a learner cost over all folds.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Cost {
    /// Wall-clock seconds.
    pub seconds: f64,
    /// Allocations asked of the oracle.
    pub oracle_calls: u64,
    /// Passes (batch: summed over folds).
    pub passes: usize,
    /// Mean loss at the start and of the learned points over folds (batch) or over the
    /// last window (online), and its certified bound.
    pub start_loss: f64,
    /// See `start_loss`.
    pub loss: f64,
    /// See `start_loss`.
    pub loss_bound: f64,
}

/// The formula variants compared side by side: (name, parameters, objective).
pub const FORMULA_VARIANTS: [&str; 3] = ["paper", "scaled", "authors_fifa"];

/// Parameters and objective of a formula variant of [`FORMULA_VARIANTS`].
pub fn formula_variant(name: &str) -> Option<(WeightParams, Objective)> {
    match name {
        "paper" => Some((WeightParams::paper(), Objective::Squared)),
        "scaled" => Some((WeightParams::scaled(), Objective::Squared)),
        "authors_fifa" => Some((WeightParams::authors_fifa(), Objective::TaskNorms)),
        _ => None,
    }
}

/// The authors' published per-trait-count results (their repository's
/// `paper_code_files/one_iter_time_data/no_natural_score_<k>traits.json`, which by its name
/// was run without the inherent-diversity term: mean players at their true position over
/// their 40 test line-ups), k = 1..=37; their baseline (`base.json`) scores 7.20.
pub const AUTHORS_TOPK: [f64; 37] = [
    5.53, 5.78, 6.53, 6.53, 6.70, 6.80, 6.97, 6.92, 7.05, 7.20, 7.28, 7.17, 7.30, 7.35, 7.28, 7.15,
    7.15, 7.17, 7.33, 7.58, 7.45, 7.42, 7.47, 7.30, 7.35, 7.22, 7.20, 7.05, 7.08, 6.95, 6.92, 6.90,
    6.88, 7.12, 7.33, 7.47, 7.53,
];

impl Default for Config {
    fn default() -> Self {
        Config {
            folds: 4,
            train_lineups: 1000,
            test_lineups: 100,
            top_k: (1..=NUM_TRAITS).collect(),
            seed: 20,
            time_limit_ms: 5000,
            params: WeightParams::default(),
            formula_variants: true,
            inverse: Some(InverseSettings::default()),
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
    /// The traits used, in order (all 37 unless a column of the data was empty).
    pub traits: Vec<String>,
    /// Trait columns left out because the data has them empty for every kept player.
    pub left_out: Vec<String>,
    /// The three methods.
    pub methods: Vec<Variant>,
    /// Top-k pruning of the preference weights.
    pub top_k: Vec<Variant>,
    /// Kruskal-Wallis and Mann-Whitney U across the three methods' line-up scores.
    pub comparison: Comparison,
    /// The mean learned weight per position and trait, over folds (4×37).
    pub mean_weights: Vec<Vec<f64>>,
    /// `preference` and `no_inherent_diversity` under each formula variant, named
    /// `<variant>:<method>`.
    pub formulas: Vec<Variant>,
    /// `inverse` and `inverse_online` (empty when not run).
    pub inverse: Vec<Variant>,
    /// Mann-Whitney U (two-sided) of `preference` and `no_preference` against each inverse
    /// variant: (a, b, U, p).
    pub inverse_tests: Vec<(String, String, f64, f64)>,
    /// The margin of the batch learner chosen in each fold by cross-validation over its
    /// training line-ups (empty when the margin is given).
    pub margins: Vec<MarginChoice>,
    /// The per-player classifiers of [`CLASSIFIERS`], placed under the line-up sizes.
    pub classifiers: Vec<Variant>,
    /// Mann-Whitney U (two-sided) of each classifier against `preference`, the scaled
    /// formula's `preference` and each inverse variant: (classifier, other, U, p).
    pub classifier_tests: Vec<(String, String, f64, f64)>,
    /// Cost of each learner over all folds: `formulas`, `inverse`, `inverse_online`.
    pub cost: std::collections::BTreeMap<String, Cost>,
}

/// The demonstration of one line-up: each player a species of one agent, placed at his
/// true position.
pub fn lineup_demo(ds: &Dataset, lineup: &[usize; LINEUP_SIZE]) -> Result<Demonstration> {
    let q = ds.trait_matrix(lineup);
    let x = DMatrix::from_fn(NUM_POSITIONS, LINEUP_SIZE, |m, i| {
        (ds.players[lineup[i]].position.index() == m) as u32
    });
    Demonstration::new(q, x, Some(vec![1; LINEUP_SIZE]))
}

/// The line-up as a team: each player a species with one agent.
fn team(ds: &Dataset, lineup: &[usize; LINEUP_SIZE]) -> Result<Team> {
    Team::new(ds.trait_matrix(lineup), vec![1; LINEUP_SIZE])
}

/// Every player placed, 1/4/4/2 per position, exact.
fn options(method: Method, top_k: Option<usize>, time_limit_ms: u64) -> AllocationOptions {
    let mut o = AllocationOptions::new()
        .method(method)
        .assign_all(true)
        .task_size(LINEUP.iter().map(|&n| (n as u32, n as u32)).collect())
        .time_limit(std::time::Duration::from_millis(time_limit_ms));
    o.top_k = top_k;
    o
}

/// One variant's scores, solve times and proven-optimal count over the test line-ups.
#[derive(Default)]
struct Tally {
    scores: Vec<f64>,
    solve_ms: Vec<f64>,
    optimal: usize,
}

impl Tally {
    /// The variant `name`, its mean score and time also divided by `baseline`'s
    /// (the no-preference mean score and mean solve time).
    fn variant(&self, name: String, baseline: (f64, f64)) -> Variant {
        let (base_score, base_time) = baseline;
        Variant {
            mean_score: mean(&self.scores),
            mean_correct: mean(&self.scores) * LINEUP_SIZE as f64,
            mean_solve_ms: mean(&self.solve_ms),
            normalized_score: mean(&self.scores) / base_score.max(1e-300),
            normalized_time: mean(&self.solve_ms) / base_time.max(1e-300),
            name,
            scores: self.scores.clone(),
            solve_ms: self.solve_ms.clone(),
            optimal: self.optimal,
        }
    }
}

/// Place `lineup` with `model` under `opts` and tally the share of players placed at
/// their true position, the solve time and whether it was proven optimal.
fn evaluate(
    model: &Model,
    lineup: &[usize; LINEUP_SIZE],
    opts: AllocationOptions,
    ds: &Dataset,
    tally: &mut Tally,
) -> Result<()> {
    let a = model.allocate(&team(ds, lineup)?, &opts)?;
    let correct = (0..LINEUP_SIZE)
        .filter(|&i| {
            let truth = ds.players[lineup[i]].position.index();
            a.x[(truth, i)] == 1
        })
        .count();
    tally.scores.push(correct as f64 / LINEUP_SIZE as f64);
    tally.solve_ms.push(a.solve_time.as_secs_f64() * 1e3);
    tally.optimal += a.optimal as usize;
    Ok(())
}

/// Run the study. `progress(done, total)` is called after each test line-up.
pub fn run(ds: &Dataset, cfg: &Config, mut progress: impl FnMut(usize, usize)) -> Result<Results> {
    if cfg.folds < 2 {
        return Err(Error::Invalid(
            "the FIFA study needs at least 2 folds".into(),
        ));
    }
    let traits = ds.num_traits();
    if let Some(&k) = cfg.top_k.iter().find(|&&k| k == 0 || k > traits) {
        return Err(Error::Invalid(format!(
            "top_k value {k} is out of 1..={traits} (the traits of this data set)"
        )));
    }
    let folds = ds.nationality_folds(cfg.folds, cfg.seed);
    let mut rng = StdRng::seed_from_u64(cfg.seed ^ 0x5eed);
    let mut study = Study::new(ds, cfg);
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
        let others: Vec<&[usize]> = folds
            .iter()
            .enumerate()
            .filter(|&(g, _)| g != f)
            .map(|(_, v)| v.as_slice())
            .collect();
        let learned = study.learn_fold(f, &train_parts, &others, &mut rng)?;
        for _ in 0..cfg.test_lineups {
            let lineup = fifa::sample_lineup_from_partition(&test_parts, &mut rng)
                .ok_or_else(|| Error::Invalid(format!("fold {f}: too few test players")))?;
            study.evaluate_lineup(&learned, &lineup)?;
            done += 1;
            progress(done, total);
        }
    }
    Ok(study.results())
}

/// The formula variants run when [`Config::formula_variants`] is set, in report order:
/// (`<variant>:<method>`, parameters, objective, method).
fn formula_runs(cfg: &Config) -> Vec<(String, WeightParams, Objective, Method)> {
    let mut runs = Vec::new();
    if cfg.formula_variants {
        for name in FORMULA_VARIANTS {
            let (params, objective) = formula_variant(name).expect("listed variant");
            for method in [Method::Preference, Method::NoInherentDiversity] {
                runs.push((
                    format!("{name}:{}", method_name(method)),
                    params,
                    objective,
                    method,
                ));
            }
        }
    }
    runs
}

/// The study under way: the tallies of every variant over the test line-ups so far, the
/// learned weights and the learners' cost summed over the folds.
struct Study<'a> {
    ds: &'a Dataset,
    cfg: &'a Config,
    /// The formula variants run, see [`formula_runs`].
    variants: Vec<(String, WeightParams, Objective, Method)>,
    /// Per method of [`METHODS`].
    methods: Vec<Tally>,
    /// Per k of [`Config::top_k`].
    top_k: Vec<Tally>,
    /// Per formula variant run.
    formulas: Vec<Tally>,
    /// Per learner of [`INVERSE_VARIANTS`].
    inverse: Vec<Tally>,
    /// Per classifier of [`CLASSIFIERS`].
    classifiers: Vec<Tally>,
    /// The margin each fold chose (when it chose by cross-validation).
    margins: Vec<MarginChoice>,
    /// The learned weights divided by the folds, summed (their mean, 4×37).
    weight_sum: Vec<Vec<f64>>,
    /// Per learner, over the folds.
    cost: std::collections::BTreeMap<String, Cost>,
}

impl<'a> Study<'a> {
    /// A study with empty tallies for every variant of `cfg`.
    fn new(ds: &'a Dataset, cfg: &'a Config) -> Study<'a> {
        let variants = formula_runs(cfg);
        Study {
            ds,
            cfg,
            methods: METHODS.iter().map(|_| Tally::default()).collect(),
            top_k: cfg.top_k.iter().map(|_| Tally::default()).collect(),
            formulas: variants.iter().map(|_| Tally::default()).collect(),
            inverse: INVERSE_VARIANTS.iter().map(|_| Tally::default()).collect(),
            classifiers: CLASSIFIERS.iter().map(|_| Tally::default()).collect(),
            margins: Vec::new(),
            variants,
            weight_sum: vec![vec![0.0; ds.num_traits()]; NUM_POSITIONS],
            cost: std::collections::BTreeMap::new(),
        }
    }

    /// Fold `f`: draw its training line-ups from `train_parts` and learn from them the CV
    /// model and (when [`Config::inverse`] is set) the inverse models, in
    /// [`INVERSE_VARIANTS`] order; their weights and cost are added to the study's.
    fn learn_fold(
        &mut self,
        f: usize,
        train_parts: &[Vec<usize>; NUM_POSITIONS],
        train_folds: &[&[usize]],
        rng: &mut StdRng,
    ) -> Result<Learned> {
        let (ds, cfg) = (self.ds, self.cfg);
        let mut demos = Vec::with_capacity(cfg.train_lineups);
        let mut seen = std::collections::BTreeSet::new();
        for _ in 0..cfg.train_lineups {
            let lineup = fifa::sample_lineup_from_partition(train_parts, rng)
                .ok_or_else(|| Error::Invalid(format!("fold {f}: too few training players")))?;
            demos.push(lineup_demo(ds, &lineup)?);
            seen.extend(lineup);
        }
        let classifiers = learn_classifiers(ds, &seen, &mut self.cost)?;
        let t = Instant::now();
        let mut acc = Accumulator::new();
        for d in &demos {
            acc.add(d)?;
        }
        let st = acc
            .statistics()
            .ok_or_else(|| Error::Invalid("no training line-ups".into()))?;
        let _ = st.weights(Method::Preference, &cfg.params);
        let c = self.cost.entry("formulas".into()).or_default();
        c.seconds += t.elapsed().as_secs_f64();
        let names = Some(vec![
            "goalkeeper".to_string(),
            "defence".into(),
            "midfield".into(),
            "attack".into(),
        ]);
        let traits = Some(ds.traits.iter().map(|s| s.to_string()).collect());
        let model =
            Model::from_statistics(&st, cfg.params, 1 + f as u64).with_names(names, traits)?;
        for (m, row) in model.weights.iter().enumerate() {
            for (u, w) in row.iter().enumerate() {
                self.weight_sum[m][u] += w / cfg.folds as f64;
            }
        }
        let inverse = match &cfg.inverse {
            Some(inv) => {
                let fold = Fold {
                    index: f,
                    demos: &demos,
                    players: &seen,
                    train_folds,
                };
                learn_inverse(ds, &fold, &st, cfg, inv, &mut self.cost, &mut self.margins)?
            }
            None => Vec::new(),
        };
        Ok(Learned {
            model,
            inverse,
            classifiers,
        })
    }

    /// Place one test line-up with every variant: the methods, top-k, the formula
    /// variants and the inverse models.
    fn evaluate_lineup(&mut self, learned: &Learned, lineup: &[usize; LINEUP_SIZE]) -> Result<()> {
        let (ds, cfg) = (self.ds, self.cfg);
        let (model, inverse_models) = (&learned.model, &learned.inverse);
        let req = |method, k| options(method, k, cfg.time_limit_ms);
        for (i, &method) in METHODS.iter().enumerate() {
            evaluate(model, lineup, req(method, None), ds, &mut self.methods[i])?;
        }
        for (i, &k) in cfg.top_k.iter().enumerate() {
            let r = req(Method::Preference, Some(k));
            evaluate(model, lineup, r, ds, &mut self.top_k[i])?;
        }
        for (i, (_, params, objective, method)) in self.variants.iter().enumerate() {
            let r = req(*method, None).params(*params).objective(*objective);
            evaluate(model, lineup, r, ds, &mut self.formulas[i])?;
        }
        for (i, m) in inverse_models.iter().enumerate() {
            let r = req(Method::Preference, None);
            evaluate(m, lineup, r, ds, &mut self.inverse[i])?;
        }
        for (i, c) in learned.classifiers.iter().enumerate() {
            classify(c.as_ref(), lineup, ds, &mut self.classifiers[i])?;
        }
        Ok(())
    }

    /// Everything measured, each variant normalised by the no-preference baseline.
    fn results(mut self) -> Results {
        let cfg = self.cfg;
        let base = &self.methods[1];
        let baseline = (mean(&base.scores), mean(&base.solve_ms));
        let methods: Vec<Variant> = METHODS
            .iter()
            .zip(&self.methods)
            .map(|(&m, t)| t.variant(method_name(m).to_string(), baseline))
            .collect();
        let top_k = cfg
            .top_k
            .iter()
            .zip(&self.top_k)
            .map(|(k, t)| t.variant(format!("top_k={k}"), baseline))
            .collect();
        let formulas: Vec<Variant> = self
            .variants
            .into_iter()
            .map(|(n, ..)| n)
            .zip(&self.formulas)
            .map(|(n, t)| t.variant(n, baseline))
            .collect();
        let inverse: Vec<Variant> = if cfg.inverse.is_some() {
            INVERSE_VARIANTS
                .iter()
                .zip(&self.inverse)
                .map(|(n, t)| t.variant(n.to_string(), baseline))
                .collect()
        } else {
            Vec::new()
        };
        // Each inverse variant against preference and no_preference.
        let inverse_tests = mann_whitney(
            inverse
                .iter()
                .flat_map(|v| methods[..2].iter().map(move |b| (b, v)))
                .collect(),
        );
        let classifiers: Vec<Variant> = CLASSIFIERS
            .iter()
            .zip(&self.classifiers)
            .map(|(n, t)| t.variant(n.to_string(), baseline))
            .collect();
        let mut others: Vec<&Variant> = vec![&methods[0]];
        others.extend(formulas_named(&formulas, "scaled:preference"));
        others.extend(&inverse);
        let classifier_tests = mann_whitney(
            classifiers
                .iter()
                .flat_map(|c| others.iter().map(move |&o| (c, o)))
                .collect(),
        );
        for c in self.cost.values_mut() {
            c.start_loss /= cfg.folds as f64;
            c.loss /= cfg.folds as f64;
            c.loss_bound /= cfg.folds as f64;
        }
        let names: Vec<&str> = METHODS.iter().map(|&m| method_name(m)).collect();
        let samples: Vec<Vec<f64>> = methods.iter().map(|v| v.scores.clone()).collect();
        Results {
            inverse,
            inverse_tests,
            classifiers,
            classifier_tests,
            margins: self.margins,
            cost: self.cost,
            formulas,
            config: cfg.clone(),
            players: self.ds.len(),
            traits: self.ds.traits.iter().map(|t| t.to_string()).collect(),
            left_out: self.ds.left_out.iter().map(|t| t.to_string()).collect(),
            comparison: compare(&names, &samples),
            methods,
            top_k,
            mean_weights: self.weight_sum,
        }
    }
}

/// Mann-Whitney U (two-sided) of each pair of variants: (a, b, U, p); an undefined test
/// reports p = 1.
fn mann_whitney(pairs: Vec<(&Variant, &Variant)>) -> Vec<(String, String, f64, f64)> {
    pairs
        .into_iter()
        .map(|(a, b)| {
            let (u, p) = match crate::stats::mann_whitney_u(&a.scores, &b.scores) {
                Ok(r) => (r.statistic, r.pvalue),
                Err(_) => (f64::NAN, 1.0),
            };
            (a.name.clone(), b.name.clone(), u, p)
        })
        .collect()
}

/// The inverse learners compared.
pub const INVERSE_VARIANTS: [&str; 2] = ["inverse", "inverse_online"];

/// The per-player classifiers compared ([`super::classifier`]).
pub const CLASSIFIERS: [&str; 2] = ["classifier:lda", "classifier:logistic"];

/// The ridge λ of the logistic regression on the trait weights (traits in [0, 1], a few
/// thousand training players), fixed: not tuned on any test line-up.
pub const CLASSIFIER_RIDGE: f64 = 1.0;

/// What one fold learned: the CV model, the inverse models (in [`INVERSE_VARIANTS`]
/// order) and the classifiers (in [`CLASSIFIERS`] order).
struct Learned {
    model: Model,
    inverse: Vec<Model>,
    classifiers: Vec<Box<dyn Scorer>>,
}

/// The trait matrix of `players` (one row each, in index order) and their positions'
/// indices: what a per-player classifier is fitted on.
pub(super) fn labelled(
    ds: &Dataset,
    players: &std::collections::BTreeSet<usize>,
) -> (DMatrix<f64>, Vec<usize>) {
    let rows: Vec<usize> = players.iter().copied().collect();
    let labels = rows
        .iter()
        .map(|&i| ds.players[i].position.index())
        .collect();
    (ds.trait_matrix(&rows), labels)
}

/// The classifiers of one fold, fitted on the `players` of its training line-ups
/// (each labelled with his position); their time added to `cost` as `classifiers`.
fn learn_classifiers(
    ds: &Dataset,
    players: &std::collections::BTreeSet<usize>,
    cost: &mut std::collections::BTreeMap<String, Cost>,
) -> Result<Vec<Box<dyn Scorer>>> {
    let t = Instant::now();
    let (x, labels) = labelled(ds, players);
    let lda = Lda::fit(&x, &labels, NUM_POSITIONS)?;
    let logistic = Softmax::fit(&x, &labels, NUM_POSITIONS, CLASSIFIER_RIDGE)?;
    cost.entry("classifiers".into()).or_default().seconds += t.elapsed().as_secs_f64();
    Ok(vec![Box::new(lda), Box::new(logistic)])
}

/// Place `lineup` by `scorer`'s scores under the 1/4/4/2 sizes and tally it like
/// [`evaluate`] (the placement is always proven optimal; its time is the solve's).
fn classify(
    scorer: &dyn Scorer,
    lineup: &[usize; LINEUP_SIZE],
    ds: &Dataset,
    tally: &mut Tally,
) -> Result<()> {
    let scores: Vec<Vec<f64>> = lineup
        .iter()
        .map(|&p| scorer.scores(&ds.players[p].traits))
        .collect();
    let t = Instant::now();
    let placed = place(&scores, &LINEUP)?;
    let correct = lineup
        .iter()
        .zip(&placed)
        .filter(|&(&p, &k)| ds.players[p].position.index() == k)
        .count();
    tally.scores.push(correct as f64 / LINEUP_SIZE as f64);
    tally.solve_ms.push(t.elapsed().as_secs_f64() * 1e3);
    tally.optimal += 1;
    Ok(())
}

/// The variants of `formulas` named `name`.
fn formulas_named<'a>(formulas: &'a [Variant], name: &str) -> Vec<&'a Variant> {
    formulas.iter().filter(|v| v.name == name).collect()
}

/// The FIFA oracle's feasible set: every player placed, each position filled to the size
/// it has in the line-up.
pub fn lineup_constraints() -> Constraints {
    Constraints {
        assign_all: true,
        task_sizes: TaskSizes::AsDemonstrated,
    }
}

mod inverse_fit;
mod report;
use inverse_fit::{learn_inverse, Fold};
pub use report::write;
