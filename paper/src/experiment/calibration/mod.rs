//! The calibration study of the formula models' confidence
//! ([`muster::infer::confidence::Bootstrap`]): do nominal intervals cover what they claim,
//! and is the order probability a probability?
//!
//! For each scenario and each N of [`Config::sizes`], over [`Config::repetitions`]
//! repetitions, a Poisson bootstrap of [`Config::replicates`] replicates is fed the
//! repetition's demonstrations (the paper's construction: one stream per repetition, read
//! at every N; the authors': a construction per repetition and N, as theirs depends on N)
//! and asked for its intervals at [`Config::level`]. Each of the M·U cells of a repetition
//! then counts as covered or not, against three values:
//!
//! * **The formula's limit** `W∞`, `Ŷ∞`: the model of [`Config::reference`]
//!   demonstrations of the same construction (its own seed). This is what the bootstrap
//!   estimates the uncertainty of: the formula applied to the population of
//!   demonstrations.
//! * **The expert's `W*`, scaled as the model defines it**: each row divided by its sum,
//!   when the weights are row-normalised ([`WeightParams::normalize`], the scaled
//!   formula); not defined otherwise (the paper formula's weights live on another scale).
//!   The CV formulas are a heuristic, not an estimator of `W*`: where `W∞ ≠ W*`, no
//!   interval around the formula's weights covers `W*` as N grows, and the study says so.
//!
//! The order probability of a task (the share of replicates ranking its traits as the
//! point model does) is checked against two events, in a reliability table: the point
//! model's order is the expert's (tie-insensitive: [`crate::sim::order_recovered`]
//! against `W*`), and it is the limit's (strict ranking against `W∞`).
//!
//! Conventions: coverage is the share of cells whose closed interval holds the value;
//! widths are `hi − lo`, averaged over cells. Repetition `r` of scenario `i` draws its
//! demonstrations from seed `seed·1 000 003 ⊕ (i ≪ 32) ⊕ r` (⊕ `N ≪ 20` in the authors'
//! construction) and its replicates from that seed ⊕ `0xb007`; the limit's seed is
//! `seed ⊕ 0x113171 ⊕ (i ≪ 32)`. In the paper's construction one bootstrap follows the
//! repetition's stream and is asked at every N, as a live learner would be.

mod report;

pub use report::write;

use super::paper::Construction;
use crate::sim::{order_recovered, AuthorsStudy, Expert, Scenario};
use muster::demo::Demonstration;
use muster::error::{Error, Result};
use muster::infer::confidence::{ranking, Bootstrap, Intervals};
use muster::infer::{Accumulator, Method, WeightParams};
use serde::Serialize;
use std::time::Instant;

/// Settings of the calibration study.
#[derive(Debug, Clone, Serialize)]
pub struct Config {
    /// Which construction.
    pub construction: Construction,
    /// The weight formula and its parameters.
    pub params: WeightParams,
    /// Scenarios (by name or custom JSON), in report order.
    pub scenarios: Vec<String>,
    /// Repetitions per scenario and N (default 200).
    pub repetitions: usize,
    /// The N at which intervals are checked, ascending (default 50, 200, 1000).
    pub sizes: Vec<usize>,
    /// Bootstrap replicates per model (default 200).
    pub replicates: usize,
    /// Nominal level of the intervals (default 0.9).
    pub level: f64,
    /// Demonstrations of the model that stands for the formula's limit (default 20 000).
    pub reference: usize,
    /// Base seed.
    pub seed: u64,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            construction: Construction::Paper,
            params: WeightParams::default(),
            scenarios: ["single", "unique", "equal", "close"]
                .map(String::from)
                .to_vec(),
            repetitions: 200,
            sizes: vec![50, 200, 1000],
            replicates: 200,
            level: 0.9,
            reference: 20_000,
            seed: 1,
        }
    }
}

/// Coverage at one N, pooled over the repetitions' cells.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Coverage {
    /// Demonstrations N.
    pub n: usize,
    /// Cells checked (repetitions × M × U).
    pub cells: usize,
    /// Share of weight intervals holding the formula's limit `W∞`.
    pub weights_limit: f64,
    /// Share of weight intervals holding the scaled `W*` (`None` when not defined).
    pub weights_truth: Option<f64>,
    /// Share of Ŷ* intervals holding the limit `Ŷ∞`.
    pub target_limit: f64,
    /// Mean width of the weight intervals.
    pub weights_width: f64,
    /// Mean width of the Ŷ* intervals, relative to `Ŷ∞` (cells where it is > 0).
    pub target_width: f64,
    /// Median microseconds of one [`Bootstrap::intervals`] call (B replicates).
    pub interval_micros: f64,
}

/// One bin of the order probability's reliability table.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Bin {
    /// Lower end of the bin (inclusive).
    pub lo: f64,
    /// Upper end (exclusive, but 1 is in the last bin).
    pub hi: f64,
    /// Tasks whose order probability fell in the bin.
    pub count: usize,
    /// Sum of their order probabilities (mean = sum / count).
    pub p_sum: f64,
    /// Of them, those whose point order is the expert's (tie-insensitive).
    pub truth: usize,
    /// Of them, those whose point order is the limit's (strict).
    pub limit: usize,
}

/// The bins' ends: finer near 1, where the probabilities of a settled order fall.
pub const BIN_EDGES: [f64; 8] = [0.0, 0.5, 0.7, 0.8, 0.9, 0.95, 0.99, 1.0];

/// A fresh reliability table ([`BIN_EDGES`]).
pub fn bins() -> Vec<Bin> {
    BIN_EDGES
        .windows(2)
        .map(|w| Bin {
            lo: w[0],
            hi: w[1],
            ..Bin::default()
        })
        .collect()
}

/// Count one task's order probability `p` and its two events into `table`.
pub fn tally(table: &mut [Bin], p: f64, truth: bool, limit: bool) {
    let last = table.len() - 1;
    let i = table.iter().position(|b| p < b.hi).unwrap_or(last);
    let b = &mut table[i];
    b.count += 1;
    b.p_sum += p;
    b.truth += usize::from(truth);
    b.limit += usize::from(limit);
}

/// Results of one scenario.
#[derive(Debug, Clone, Serialize)]
pub struct ScenarioCalibration {
    /// Scenario name.
    pub scenario: String,
    /// `W*`, scaled as the model defines it (rows summing to 1 when normalised, else as
    /// the expert has it).
    pub true_weights: Vec<Vec<f64>>,
    /// The formula's limit `W∞` (the reference model's weights).
    pub limit_weights: Vec<Vec<f64>>,
    /// The limit `Ŷ∞` (the reference model's Ŷ*).
    pub limit_target: Vec<Vec<f64>>,
    /// Per N, ascending.
    pub coverage: Vec<Coverage>,
    /// Per N (same order), the order probability's reliability table.
    pub order: Vec<Vec<Bin>>,
}

/// All results.
#[derive(Debug, Clone, Serialize)]
pub struct Results {
    /// The settings.
    pub config: Config,
    /// Per scenario.
    pub scenarios: Vec<ScenarioCalibration>,
}

/// The demonstrations of one construction: the paper's stream of `n` from `seed`, or
/// the authors' construction for `n` from `seed`.
fn demonstrations(
    construction: Construction,
    scenario: &Scenario,
    n: usize,
    seed: u64,
) -> Result<Vec<Demonstration>> {
    match construction {
        Construction::Paper => Expert::paper(scenario)?.demonstrations(n, seed).collect(),
        Construction::Authors => AuthorsStudy::new(scenario, n, seed)?
            .demonstrations()
            .collect(),
    }
}

/// Running sums of one N's coverage.
#[derive(Default)]
struct Tally {
    cells: usize,
    w_limit: usize,
    w_truth: usize,
    y_limit: usize,
    w_width: f64,
    y_width: f64,
    y_cells: usize,
    micros: Vec<f64>,
}

/// What the intervals are checked against.
struct Truth<'a> {
    w_star: Option<&'a [Vec<f64>]>,
    w_star_raw: &'a [Vec<f64>],
    w_limit: &'a [Vec<f64>],
    y_limit: &'a [Vec<f64>],
}

impl Tally {
    fn add(&mut self, iv: &Intervals, point_w: &[Vec<f64>], t: &Truth, order: &mut [Bin]) {
        let inside = |lo: f64, hi: f64, v: f64| usize::from(lo <= v && v <= hi);
        for (m, row) in point_w.iter().enumerate() {
            for u in 0..row.len() {
                let (wl, wh) = (iv.weights_lo[m][u], iv.weights_hi[m][u]);
                let (yl, yh) = (iv.y_star_lo[m][u], iv.y_star_hi[m][u]);
                self.cells += 1;
                self.w_limit += inside(wl, wh, t.w_limit[m][u]);
                self.w_truth += t.w_star.map_or(0, |w| inside(wl, wh, w[m][u]));
                self.y_limit += inside(yl, yh, t.y_limit[m][u]);
                self.w_width += wh - wl;
                if t.y_limit[m][u] > 0.0 {
                    self.y_width += (yh - yl) / t.y_limit[m][u];
                    self.y_cells += 1;
                }
            }
            let truth = order_recovered(row, &t.w_star_raw[m]);
            let limit = ranking(row) == ranking(&t.w_limit[m]);
            tally(order, iv.order_probability[m], truth, limit);
        }
    }

    fn coverage(&self, n: usize, has_truth: bool) -> Coverage {
        let share = |k: usize| k as f64 / self.cells.max(1) as f64;
        Coverage {
            n,
            cells: self.cells,
            weights_limit: share(self.w_limit),
            weights_truth: has_truth.then(|| share(self.w_truth)),
            target_limit: share(self.y_limit),
            weights_width: self.w_width / self.cells.max(1) as f64,
            target_width: self.y_width / self.y_cells.max(1) as f64,
            interval_micros: super::median(&self.micros),
        }
    }
}

fn rep_seed(cfg: &Config, index: usize, rep: usize) -> u64 {
    cfg.seed.wrapping_mul(1_000_003) ^ ((index as u64) << 32) ^ rep as u64
}

/// The intervals of `b` (timed) and its point model's weights.
fn ask(cfg: &Config, b: &Bootstrap) -> Result<(Intervals, Vec<Vec<f64>>, f64)> {
    let t = Instant::now();
    let iv = b.intervals(Method::Preference, &cfg.params, cfg.level)?;
    let micros = t.elapsed().as_secs_f64() * 1e6;
    let st = b.point().statistics().expect("demonstrations were added");
    Ok((iv, st.weights(Method::Preference, &cfg.params), micros))
}

/// Feed `demos` into `b`, one tick each.
fn feed(b: &mut Bootstrap, demos: &[Demonstration], tick: &(dyn Fn() + Sync)) -> Result<()> {
    for d in demos {
        b.add(d)?;
        tick();
    }
    Ok(())
}

fn run_scenario(
    cfg: &Config,
    name: &str,
    index: usize,
    tick: &(dyn Fn() + Sync),
) -> Result<ScenarioCalibration> {
    let scenario: Scenario = name.parse()?;
    let limit_seed = cfg.seed ^ 0x0011_3171 ^ ((index as u64) << 32);
    let mut reference = Accumulator::new();
    for d in demonstrations(cfg.construction, &scenario, cfg.reference, limit_seed)? {
        reference.add(&d)?;
    }
    for _ in 0..cfg.reference {
        tick();
    }
    let st = reference
        .statistics()
        .ok_or_else(|| Error::Invalid("the reference model has no demonstrations".into()))?;
    let limit_weights = st.weights(Method::Preference, &cfg.params);
    let limit_target = st.y_star.clone();
    let w_star = scenario.weights(limit_target.len());
    let scaled = super::rows_summing_to_one(&w_star);
    let truth = Truth {
        w_star: cfg.params.normalize.then_some(scaled.as_slice()),
        w_star_raw: &w_star,
        w_limit: &limit_weights,
        y_limit: &limit_target,
    };
    let mut tallies: Vec<Tally> = cfg.sizes.iter().map(|_| Tally::default()).collect();
    let mut order: Vec<Vec<Bin>> = cfg.sizes.iter().map(|_| bins()).collect();
    let n_max = *cfg.sizes.last().expect("sizes checked");
    for rep in 0..cfg.repetitions {
        let seed = rep_seed(cfg, index, rep);
        let boot_seed = seed ^ 0xb007;
        let stream = match cfg.construction {
            Construction::Paper => demonstrations(cfg.construction, &scenario, n_max, seed)?,
            Construction::Authors => Vec::new(),
        };
        let mut b = Bootstrap::new(cfg.replicates, boot_seed)?;
        let mut fed = 0;
        for (k, &n) in cfg.sizes.iter().enumerate() {
            match cfg.construction {
                Construction::Paper => {
                    feed(&mut b, &stream[fed..n], tick)?;
                    fed = n;
                }
                Construction::Authors => {
                    let s = seed ^ ((n as u64) << 20);
                    b = Bootstrap::new(cfg.replicates, s ^ 0xb007)?;
                    feed(
                        &mut b,
                        &demonstrations(cfg.construction, &scenario, n, s)?,
                        tick,
                    )?;
                }
            }
            let (iv, point_w, micros) = ask(cfg, &b)?;
            tallies[k].micros.push(micros);
            tallies[k].add(&iv, &point_w, &truth, &mut order[k]);
        }
    }
    Ok(ScenarioCalibration {
        scenario: scenario.to_string(),
        true_weights: if cfg.params.normalize { scaled } else { w_star },
        limit_weights,
        limit_target,
        coverage: tallies
            .iter()
            .zip(&cfg.sizes)
            .map(|(t, &n)| t.coverage(n, cfg.params.normalize))
            .collect(),
        order,
    })
}

/// Work units (demonstrations drawn) for progress reporting.
pub fn work(cfg: &Config) -> usize {
    let per_rep = match cfg.construction {
        Construction::Paper => cfg.sizes.last().copied().unwrap_or(0),
        Construction::Authors => cfg.sizes.iter().sum(),
    };
    cfg.scenarios.len() * (cfg.reference + cfg.repetitions * per_rep)
}

/// Check the settings.
pub fn validate(cfg: &Config) -> Result<()> {
    if cfg.repetitions == 0 || cfg.sizes.is_empty() || cfg.reference == 0 {
        return Err(Error::Invalid(
            "the calibration study needs repetitions ≥ 1, at least one N and a reference".into(),
        ));
    }
    if cfg.sizes.contains(&0) || cfg.sizes.windows(2).any(|w| w[0] >= w[1]) {
        return Err(Error::Invalid(format!(
            "the sizes must be positive and ascending, got {:?}",
            cfg.sizes
        )));
    }
    if !(cfg.level > 0.0 && cfg.level < 1.0) {
        return Err(Error::Invalid(format!(
            "the level must be in (0, 1), got {}",
            cfg.level
        )));
    }
    cfg.params.validate()?;
    for s in &cfg.scenarios {
        s.parse::<Scenario>()?.weight_matrix(3, 3)?;
    }
    Bootstrap::new(cfg.replicates, 0).map(|_| ())
}

/// Run the study; scenarios run on parallel threads. `tick` is called once per
/// demonstration drawn.
pub fn run(cfg: &Config, tick: &(dyn Fn() + Sync)) -> Result<Results> {
    validate(cfg)?;
    Ok(Results {
        config: cfg.clone(),
        scenarios: super::per_scenario(&cfg.scenarios, |name, i| run_scenario(cfg, name, i, tick))?,
    })
}

#[cfg(test)]
mod tests;
