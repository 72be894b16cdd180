//! Preference inference: the paper's Algorithm 1 as a streaming computation.
//!
//! For demonstrations {X_i (M×S_i), Q_i (S_i×U)} with aggregations Y_i = X_i Q_i:
//!
//! * **Observed variation** `CV_obs[m][u] = σ/mean` of `Y_i[m][u]` over the demonstrations.
//! * **Inherent diversity** `CV_div[u] = σ/mean` of trait `u` over *all species rows of all
//!   Q_i stacked* (each species row of each demonstration counts once).
//! * **Weights** `W = n/τ · cos(α·o + β) + c` under one of two [`Formula`]s: the
//!   authors' code (`scaled`, the default: `n = CV_div / max over traits`,
//!   `o = CV_obs / max over the task's traits`, β = 0, each task's row normalised to sum
//!   to 1) or the paper's text (`paper`: `n = clip(CV_div)`, `o = clip(CV_obs)`, `clip` to
//!   `[0, 1]`, β = 0.5); α=2, τ=2, c=0.5 in both.
//! * **Target** `Ŷ* = mean of Y_i`.
//!
//! Conventions (tested against hand-computed values):
//!
//! * σ is the **population** standard deviation (divide by N, not N−1).
//! * Where a mean is zero (with non-negative data: every value is zero) the CV is undefined:
//!   it is reported as `None` (`null` in JSON) and the weight there is `c` ("inconclusive").
//!   The same holds where `CV_div` of the trait is undefined.
//! * Reported CVs are the raw, unclipped and unscaled values; only the weight function
//!   clips or scales, so any formula can be applied to the same statistics (the maximum
//!   over traits is taken when the weights are computed, i.e. when a model is published).
//!
//! The statistics are accumulated with Welford's update (one demonstration at a time) or
//! block-wise (a batch's two-pass statistics merged in), and shards are combined with
//! Chan's parallel merge, so memory is O(M·U) whatever the number
//! of demonstrations, and the result equals the two-pass formula to rounding.
//!
//! **Exponential forgetting** (off by default): with a half-life of `h` demonstrations, each
//! new demonstration multiplies the weight of everything seen before by `λ = 0.5^(1/h)`, so
//! a demonstration `h` demonstrations old counts half as much as the newest one. Means and
//! variances are then the weighted ones (population form, `Σw(x−x̄)²/Σw`); the species rows
//! of one demonstration share its weight.

// Index loops mirror the formulas (cells k = m·U + u).
#![allow(clippy::needless_range_loop)]

use crate::demo::{Batch, Demonstration};
use crate::error::{Error, Result};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// Which weight formula turns the coefficients of variation into weights.
///
/// The paper's text and the authors' published code (GT-STAR-Lab/trait_weight_optimization)
/// differ; muster offers both under names that say what they are:
///
/// * [`Formula::Paper`] — the formula as the paper writes it, on the **raw** CVs:
///   `w = clip(CV_div_u)/τ · cos(α·clip(CV_obs_mu) + β) + c`, `clip` to `[0, 1]`.
/// * [`Formula::Scaled`] — the authors' code: both CVs are first **scaled by their maximum
///   over traits**, `n_u = CV_div_u / max_v CV_div_v` and, per task,
///   `o_mu = CV_obs_mu / max_v CV_obs_mv`, then `w = n_u/τ · cos(α·o_mu + β) + c`
///   (the authors' numerical study uses β = 0; their FIFA code β = −0.5), usually followed
///   by normalising each task's row to sum to 1 ([`WeightParams::normalize`]).
///
/// Only the scaled formula spreads the weights far enough apart to change allocations in
/// the paper's settings (the paper formula's weights stay within about 0.70–0.75 there);
/// see the README's "Which formula" section for the figures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Formula {
    /// The paper's text: raw CVs, clipped to [0, 1].
    Paper,
    /// The authors' code: CVs scaled by their maximum over traits (the default).
    #[default]
    Scaled,
}

impl Formula {
    /// The formula a document that names none was written with (`muster.model/1`, old
    /// configs): the paper's.
    pub fn legacy() -> Formula {
        Formula::Paper
    }

    /// The wire name (`paper`, `scaled`).
    pub fn name(self) -> &'static str {
        match self {
            Formula::Paper => "paper",
            Formula::Scaled => "scaled",
        }
    }
}

impl std::fmt::Display for Formula {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Formula {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "paper" => Ok(Formula::Paper),
            "scaled" => Ok(Formula::Scaled),
            other => Err(Error::Invalid(format!(
                "unknown formula {other:?} (expected paper or scaled)"
            ))),
        }
    }
}

fn default_no_inherent() -> f64 {
    0.5
}

/// Parameters of the weight function `W = n/τ · cos(α·o + β) + c` (see [`Formula`] for what
/// `n` and `o` are under each formula).
///
/// `Default` is the authors' numerical study, the setting under which learned preferences
/// change allocations: [`Formula::Scaled`], α=2, β=0, τ=2, c=0.5, rows normalised,
/// no-inherent-diversity value 0.5. [`WeightParams::paper`] is the paper's text (α=2,
/// β=0.5, τ=2, c=0.5, raw CVs, no normalisation). In JSON, a parameter object without
/// `formula` (models and configs written before there was a choice) is read as the paper
/// formula without normalisation, so old documents keep their meaning.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WeightParams {
    /// The formula (absent in old documents: [`Formula::Paper`]).
    #[serde(default = "Formula::legacy")]
    pub formula: Formula,
    /// Frequency α of the cosine (default 2).
    pub alpha: f64,
    /// Phase β (default 0 for the scaled formula, 0.5 for the paper's).
    pub beta: f64,
    /// Scale τ dividing the diversity term (default 2).
    pub tau: f64,
    /// Offset c, also the weight where a CV is undefined (default 0.5).
    pub c: f64,
    /// Divide each task's weights by their sum, so every row sums to 1 (default true for
    /// the scaled formula; absent in old documents: false). A row whose weights are all 0
    /// is left as it is.
    #[serde(default)]
    pub normalize: bool,
    /// The diversity term `n` of every trait under the `no_inherent_diversity` baseline,
    /// in [0, 1] (default 0.5, as in the authors' numerical study; their FIFA code uses 1).
    #[serde(default = "default_no_inherent")]
    pub no_inherent: f64,
}

impl Default for WeightParams {
    fn default() -> Self {
        WeightParams::scaled()
    }
}

impl WeightParams {
    /// The authors' numerical study: scaled CVs, α=2, β=0, τ=2, c=0.5, rows normalised,
    /// no-inherent value 0.5.
    pub fn scaled() -> WeightParams {
        WeightParams {
            formula: Formula::Scaled,
            alpha: 2.0,
            beta: 0.0,
            tau: 2.0,
            c: 0.5,
            normalize: true,
            no_inherent: 0.5,
        }
    }

    /// The paper's text: raw CVs clipped to [0, 1], α=2, β=0.5, τ=2, c=0.5, no row
    /// normalisation, no-inherent value 0.5.
    pub fn paper() -> WeightParams {
        WeightParams {
            formula: Formula::Paper,
            alpha: 2.0,
            beta: 0.5,
            tau: 2.0,
            c: 0.5,
            normalize: false,
            no_inherent: 0.5,
        }
    }

    /// The authors' FIFA code: scaled CVs, `cos(2o − 0.5)` (β = −0.5), no row
    /// normalisation, and `n = 1` for the no-inherent-diversity baseline.
    pub fn authors_fifa() -> WeightParams {
        WeightParams {
            beta: -0.5,
            normalize: false,
            no_inherent: 1.0,
            ..WeightParams::scaled()
        }
    }

    /// The defaults of a formula: [`WeightParams::paper`] or [`WeightParams::scaled`].
    pub fn for_formula(formula: Formula) -> WeightParams {
        match formula {
            Formula::Paper => WeightParams::paper(),
            Formula::Scaled => WeightParams::scaled(),
        }
    }

    /// The smallest weight these parameters can give before row normalisation, over every
    /// `o` and `n` in [0, 1] (the clipped or scaled range):
    /// `c + min(0, min over θ ∈ [β, α+β] of cos θ / τ)` (the extreme of a product linear
    /// in n/τ lies at n = 0 or 1).
    pub fn min_weight(&self) -> f64 {
        let (lo, hi) = {
            let (a, b) = (self.beta, self.alpha + self.beta);
            (a.min(b), a.max(b))
        };
        let tau2 = std::f64::consts::TAU;
        // Does [lo, hi] hold a point `offset + 2kπ`?
        let holds = |offset: f64| ((lo - offset) / tau2).ceil() <= ((hi - offset) / tau2).floor();
        let cos_min = if holds(std::f64::consts::PI) {
            -1.0
        } else {
            lo.cos().min(hi.cos())
        };
        let cos_max = if holds(0.0) {
            1.0
        } else {
            lo.cos().max(hi.cos())
        };
        let extreme = if self.tau > 0.0 {
            cos_min / self.tau
        } else {
            cos_max / self.tau
        };
        self.c + extreme.min(0.0)
    }

    /// Reject non-finite parameters, τ = 0, a no-inherent value outside [0, 1], and
    /// parameters that can give a negative weight ([`WeightParams::min_weight`] < 0): the
    /// allocation objective would not be convex, and models with negative weights fail
    /// validation.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("alpha", self.alpha),
            ("beta", self.beta),
            ("tau", self.tau),
            ("c", self.c),
            ("no_inherent", self.no_inherent),
        ] {
            if !v.is_finite() {
                return Err(Error::Invalid(format!(
                    "weight parameter {name} is not finite"
                )));
            }
        }
        if self.tau == 0.0 {
            return Err(Error::Invalid("weight parameter tau must not be 0".into()));
        }
        if !(0.0..=1.0).contains(&self.no_inherent) {
            return Err(Error::Invalid(format!(
                "weight parameter no_inherent = {} must lie in [0, 1]",
                self.no_inherent
            )));
        }
        let min = self.min_weight();
        if min < 0.0 {
            return Err(Error::Invalid(format!(
                "weight parameters alpha={}, beta={}, tau={}, c={} can give negative weights (as low as {min:.4}); raise c",
                self.alpha, self.beta, self.tau, self.c
            )));
        }
        Ok(())
    }
}

/// Which weights an allocation uses: the learned ones or one of the paper's baselines.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// The learned preference weights.
    #[default]
    Preference,
    /// Baseline: every weight is 1.
    NoPreference,
    /// Baseline: the weight function with the diversity term fixed at
    /// [`WeightParams::no_inherent`] (0.5 by default) for every trait.
    NoInherentDiversity,
}

impl std::str::FromStr for Method {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "preference" => Ok(Method::Preference),
            "no_preference" => Ok(Method::NoPreference),
            "no_inherent_diversity" => Ok(Method::NoInherentDiversity),
            other => Err(Error::Invalid(format!(
                "unknown method {other:?} (expected preference, no_preference or no_inherent_diversity)"
            ))),
        }
    }
}

/// `σ/mean` from a mean and a population variance; `None` where the mean is zero.
/// A tiny negative variance from rounding is treated as 0.
pub fn coefficient_of_variation(mean: f64, variance: f64) -> Option<f64> {
    if mean > 0.0 && mean.is_finite() {
        Some(variance.max(0.0).sqrt() / mean)
    } else {
        None
    }
}

/// The weight function of the paper's text on raw CVs: both are clipped to `[0, 1]`; if
/// either is undefined the weight is `c`. (Under [`Formula::Scaled`] the same function is
/// applied to the scaled values, which already lie in [0, 1].)
pub fn weight(cv_obs: Option<f64>, cv_div: Option<f64>, p: &WeightParams) -> f64 {
    match (cv_obs, cv_div) {
        (Some(o), Some(d)) => {
            d.clamp(0.0, 1.0) / p.tau * (p.alpha * o.clamp(0.0, 1.0) + p.beta).cos() + p.c
        }
        _ => p.c,
    }
}

/// Values divided by their maximum over the defined ones: `v / max v`. Undefined values
/// stay undefined; where the maximum is 0 (no variation in any trait) every defined value
/// scales to 0.
pub fn scale_by_max(values: &[Option<f64>]) -> Vec<Option<f64>> {
    let max = values.iter().flatten().copied().fold(0.0f64, f64::max);
    values
        .iter()
        .map(|v| v.map(|x| if max > 0.0 { x / max } else { 0.0 }))
        .collect()
}

/// Weights for every (task, trait) under `method`, from CV_obs (M×U) and CV_div (U).
///
/// * `no_preference`: every weight is 1 (no normalisation, whatever the parameters).
/// * `preference`: `n_u` is CV_div (paper) or CV_div scaled by its maximum over traits
///   (scaled); `o_mu` is CV_obs (paper) or CV_obs scaled by its maximum over the task's
///   traits (scaled); `w = weight(o, n)` ([`weight`], so `c` where a CV is undefined).
/// * `no_inherent_diversity`: the same with `n_u = no_inherent` for every trait.
///
/// With `normalize`, each task's row is then divided by its sum (a row summing to 0 is
/// left as it is).
pub fn weights(
    cv_obs: &[Vec<Option<f64>>],
    cv_div: &[Option<f64>],
    method: Method,
    p: &WeightParams,
) -> Vec<Vec<f64>> {
    if method == Method::NoPreference {
        return cv_obs.iter().map(|row| vec![1.0; row.len()]).collect();
    }
    let div: Vec<Option<f64>> = match (method, p.formula) {
        (Method::NoInherentDiversity, _) => vec![Some(p.no_inherent); cv_div.len()],
        (_, Formula::Paper) => cv_div.to_vec(),
        (_, Formula::Scaled) => scale_by_max(cv_div),
    };
    cv_obs
        .iter()
        .map(|row| {
            let obs = match p.formula {
                Formula::Paper => row.clone(),
                Formula::Scaled => scale_by_max(row),
            };
            let mut w: Vec<f64> = obs
                .iter()
                .zip(&div)
                .map(|(&o, &d)| weight(o, d, p))
                .collect();
            if p.normalize {
                let sum: f64 = w.iter().sum();
                if sum > 0.0 {
                    w.iter_mut().for_each(|v| *v /= sum);
                }
            }
            w
        })
        .collect()
}

/// Chan's update: fold a block of weight `wb`, mean `mb`, squared deviations `m2b` into
/// running statistics of weight `w`.
#[inline]
fn merge_moments(w: f64, mean: &mut f64, m2: &mut f64, wb: f64, mb: f64, m2b: f64) {
    let total = w + wb;
    let delta = mb - *mean;
    *mean += delta * (wb / total);
    *m2 += m2b + delta * delta * (w * wb / total);
}

/// Y = X Q of one flat demonstration with `s_n` species into `y` (row-major M×U).
fn aggregate_one(s_n: usize, q: &[f64], x: &[u32], m_n: usize, u_n: usize, y: &mut [f64]) {
    for m in 0..m_n {
        for u in 0..u_n {
            y[m * u_n + u] = (0..s_n)
                .map(|s| x[m * s_n + s] as f64 * q[s * u_n + u])
                .sum();
        }
    }
}

/// For a block of flat demonstrations, accumulate per cell `Σ(y − K)` and `Σ(y − K)²` of
/// the aggregations `Y_i = X_i Q_i`, for a trait count known at compile time (the
/// aggregation of one task row stays in registers).
fn shifted_sums<const U: usize>(
    species: &[u32],
    q: &[f64],
    x: &[u32],
    m_n: usize,
    shift: &[f64],
    sums: &mut [f64],
    squares: &mut [f64],
) {
    let (mut qi, mut xi) = (0, 0);
    for &s_n in species {
        let s_n = s_n as usize;
        let qd = &q[qi..qi + s_n * U];
        for m in 0..m_n {
            let mut y = [0.0; U];
            let xm = &x[xi + m * s_n..xi + (m + 1) * s_n];
            for (qrow, &c) in qd.chunks_exact(U).zip(xm) {
                let c = c as f64;
                for u in 0..U {
                    y[u] += c * qrow[u];
                }
            }
            for u in 0..U {
                let k = m * U + u;
                let d = y[u] - shift[k];
                sums[k] += d;
                squares[k] += d * d;
            }
        }
        qi += s_n * U;
        xi += m_n * s_n;
    }
}

/// [`shifted_sums`] for any trait count.
#[allow(clippy::too_many_arguments)]
fn shifted_sums_dyn(
    species: &[u32],
    q: &[f64],
    x: &[u32],
    m_n: usize,
    u_n: usize,
    shift: &[f64],
    sums: &mut [f64],
    squares: &mut [f64],
) {
    let (mut qi, mut xi) = (0, 0);
    let mut y = vec![0.0; m_n * u_n];
    for &s_n in species {
        let s_n = s_n as usize;
        aggregate_one(
            s_n,
            &q[qi..qi + s_n * u_n],
            &x[xi..xi + m_n * s_n],
            m_n,
            u_n,
            &mut y,
        );
        for k in 0..m_n * u_n {
            let d = y[k] - shift[k];
            sums[k] += d;
            squares[k] += d * d;
        }
        qi += s_n * u_n;
        xi += m_n * s_n;
    }
}

/// Demonstrations folded in at once by [`Accumulator::add_batch`] (bounds its scratch memory).
const BLOCK: usize = 1024;

/// Streaming accumulator of the statistics of Algorithm 1 (Welford / Chan).
///
/// The shape (M, U) is fixed by the first demonstration; later ones must agree. Team sizes
/// S_i may differ between demonstrations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Accumulator {
    shape: Option<(usize, usize)>,
    /// Multiplier applied to the past at each new demonstration (1 = no forgetting).
    decay: f64,
    /// Number of demonstrations accepted (not decayed).
    demonstrations: u64,
    /// Total weight of the demonstrations (= count without forgetting).
    y_weight: f64,
    /// Running mean of Y, row-major M×U.
    y_mean: Vec<f64>,
    /// Running sum of squared deviations of Y (weighted), row-major M×U.
    y_m2: Vec<f64>,
    /// Total weight of the stacked species rows.
    q_weight: f64,
    /// Running mean of the stacked species rows, per trait.
    q_mean: Vec<f64>,
    /// Running sum of squared deviations of the stacked rows, per trait.
    q_m2: Vec<f64>,
}

impl Default for Accumulator {
    fn default() -> Self {
        Self::new()
    }
}

/// The statistics read off an accumulator.
#[derive(Debug, Clone, PartialEq)]
pub struct Statistics {
    /// Number of demonstrations N.
    pub demonstrations: u64,
    /// Ŷ*, the (weighted) mean aggregation, M×U.
    pub y_star: Vec<Vec<f64>>,
    /// Raw CV_obs, M×U, `None` where the mean is zero.
    pub cv_obs: Vec<Vec<Option<f64>>>,
    /// Raw CV_div, U, `None` where the mean is zero.
    pub cv_div: Vec<Option<f64>>,
}

impl Accumulator {
    /// An empty accumulator without forgetting.
    pub fn new() -> Self {
        Accumulator {
            shape: None,
            decay: 1.0,
            demonstrations: 0,
            y_weight: 0.0,
            y_mean: Vec::new(),
            y_m2: Vec::new(),
            q_weight: 0.0,
            q_mean: Vec::new(),
            q_m2: Vec::new(),
        }
    }

    /// An empty accumulator with exponential forgetting of the given half-life, in
    /// demonstrations (must be finite and > 0).
    pub fn with_half_life(half_life: f64) -> Result<Self> {
        if !(half_life.is_finite() && half_life > 0.0) {
            return Err(Error::Invalid(format!(
                "half-life must be a positive number of demonstrations, got {half_life}"
            )));
        }
        let mut a = Self::new();
        a.decay = 0.5f64.powf(1.0 / half_life);
        Ok(a)
    }

    /// The forgetting half-life, if forgetting is on.
    pub fn half_life(&self) -> Option<f64> {
        (self.decay < 1.0).then(|| std::f64::consts::LN_2 / -self.decay.ln())
    }

    /// (M, U) once a demonstration has been seen.
    pub fn shape(&self) -> Option<(usize, usize)> {
        self.shape
    }

    /// Number of demonstrations accepted.
    pub fn demonstrations(&self) -> u64 {
        self.demonstrations
    }

    /// Check that a demonstration fits this accumulator's shape, without changing anything.
    pub fn check(&self, d: &Demonstration) -> Result<()> {
        if let Some((m, u)) = self.shape {
            if d.tasks() != m || d.traits() != u {
                return Err(Error::Dimension(format!(
                    "demonstration has {} tasks and {} traits, expected {m} tasks and {u} traits",
                    d.tasks(),
                    d.traits()
                )));
            }
        }
        Ok(())
    }

    fn init(&mut self, m: usize, u: usize) {
        self.shape = Some((m, u));
        self.y_mean = vec![0.0; m * u];
        self.y_m2 = vec![0.0; m * u];
        self.q_mean = vec![0.0; u];
        self.q_m2 = vec![0.0; u];
    }

    /// Add one demonstration. On a shape mismatch nothing changes and the error says why.
    pub fn add(&mut self, d: &Demonstration) -> Result<()> {
        self.check(d)?;
        let (m_n, u_n) = match self.shape {
            Some(s) => s,
            None => {
                self.init(d.tasks(), d.traits());
                (d.tasks(), d.traits())
            }
        };
        let s_n = d.species();
        let xs = d.x().as_slice(); // column-major M×S: x[m,s] = xs[m + s*M]
        let qs = d.q().as_slice(); // column-major S×U: q[s,u] = qs[s + u*S]

        if self.decay != 1.0 {
            let l = self.decay;
            self.y_weight *= l;
            self.q_weight *= l;
            self.y_m2.iter_mut().for_each(|v| *v *= l);
            self.q_m2.iter_mut().for_each(|v| *v *= l);
        }

        self.demonstrations += 1;
        self.y_weight += 1.0;
        let r = 1.0 / self.y_weight;
        let y_mean = &mut self.y_mean[..m_n * u_n];
        let y_m2 = &mut self.y_m2[..m_n * u_n];
        for u in 0..u_n {
            let qu = &qs[u * s_n..(u + 1) * s_n];
            for m in 0..m_n {
                let mut y = 0.0;
                for (s, &q) in qu.iter().enumerate() {
                    y += xs[m + s * m_n] as f64 * q;
                }
                let k = m * u_n + u;
                let mean = y_mean[k];
                let delta = y - mean;
                let mean = mean + delta * r;
                y_mean[k] = mean;
                y_m2[k] += delta * (y - mean);
            }
        }

        let q_mean = &mut self.q_mean[..u_n];
        let q_m2 = &mut self.q_m2[..u_n];
        // Rows are added in one step with Chan's merge of the row block (mean and M2 of
        // the S rows, two-pass over S values) into the running statistics: one division
        // per demonstration instead of one per row.
        let w0 = self.q_weight;
        let wb = s_n as f64;
        let w = w0 + wb;
        let inv_s = 1.0 / wb;
        let share = wb / w;
        let cross = w0 * share;
        for u in 0..u_n {
            let qu = &qs[u * s_n..(u + 1) * s_n];
            let mb = qu.iter().sum::<f64>() * inv_s;
            let m2b: f64 = qu.iter().map(|&v| (v - mb) * (v - mb)).sum();
            let delta = mb - q_mean[u];
            q_mean[u] += delta * share;
            q_m2[u] += m2b + delta * delta * cross;
        }
        self.q_weight = w;
        Ok(())
    }

    /// Add a batch; all demonstrations are checked first, so a bad one leaves the
    /// accumulator unchanged. The error names the index of the first bad demonstration.
    ///
    /// Without forgetting, the batch is copied into a flat [`Batch`] and folded in by
    /// [`Accumulator::add_flat`]; with forgetting it adds one at a time.
    pub fn add_batch(&mut self, batch: &[Demonstration]) -> Result<()> {
        let Some(first) = batch.first() else {
            return Ok(());
        };
        let (m_n, u_n) = self.shape.unwrap_or((first.tasks(), first.traits()));
        let mut flat = Batch::new(m_n, u_n);
        for (i, d) in batch.iter().enumerate() {
            let at = crate::error::Location::Index(i);
            self.check(d).map_err(|e| e.at(at))?;
            flat.push(d).map_err(|e| e.at(at))?;
        }
        if self.decay != 1.0 {
            for d in batch {
                self.add(d)?;
            }
            return Ok(());
        }
        self.add_flat(&flat)
    }

    /// Add a flat [`Batch`] (the fastest path), folding it in blocks like
    /// [`Accumulator::add_batch`]. Not available with forgetting (use [`Accumulator::add`]).
    pub fn add_flat(&mut self, batch: &Batch) -> Result<()> {
        if self.decay != 1.0 {
            return Err(Error::Invalid(
                "add_flat does not support forgetting; add demonstrations one at a time".into(),
            ));
        }
        let (m_n, u_n) = (batch.tasks(), batch.traits());
        if let Some((m, u)) = self.shape {
            if (m, u) != (m_n, u_n) {
                return Err(Error::Dimension(format!(
                    "batch has {m_n} tasks and {u_n} traits, expected {m} tasks and {u} traits"
                )));
            }
        }
        if batch.is_empty() {
            return Ok(());
        }
        if self.shape.is_none() {
            self.init(m_n, u_n);
        }
        let (species, q, x) = batch.parts();
        let cells = m_n * u_n;
        let (mut qo, mut xo) = (0, 0);
        let mut shift = vec![0.0; cells];
        let mut sums = vec![0.0; cells];
        let mut squares = vec![0.0; cells];
        let mut q_shift = vec![0.0; u_n];
        for block in species.chunks(BLOCK) {
            let b = block.len();
            let rows: usize = block.iter().map(|&s| s as usize).sum();
            let qb = &q[qo..qo + rows * u_n];
            let xb = &x[xo..xo + rows * m_n];
            // Shifted sums: with K close to the mean, Σ(y−K) and Σ(y−K)² give the block's
            // mean and squared deviations without cancellation. K is the running mean, or
            // the block's first values when nothing has been seen yet.
            if self.y_weight > 0.0 {
                shift.copy_from_slice(&self.y_mean);
                q_shift.copy_from_slice(&self.q_mean);
            } else {
                aggregate_one(block[0] as usize, qb, xb, m_n, u_n, &mut shift);
                q_shift.copy_from_slice(&qb[..u_n]);
            }
            sums.iter_mut().for_each(|v| *v = 0.0);
            squares.iter_mut().for_each(|v| *v = 0.0);
            match u_n {
                1 => shifted_sums::<1>(block, qb, xb, m_n, &shift, &mut sums, &mut squares),
                2 => shifted_sums::<2>(block, qb, xb, m_n, &shift, &mut sums, &mut squares),
                3 => shifted_sums::<3>(block, qb, xb, m_n, &shift, &mut sums, &mut squares),
                4 => shifted_sums::<4>(block, qb, xb, m_n, &shift, &mut sums, &mut squares),
                _ => shifted_sums_dyn(block, qb, xb, m_n, u_n, &shift, &mut sums, &mut squares),
            }
            let wb = b as f64;
            for k in 0..cells {
                let mb = shift[k] + sums[k] / wb;
                let m2b = (squares[k] - sums[k] * sums[k] / wb).max(0.0);
                merge_moments(
                    self.y_weight,
                    &mut self.y_mean[k],
                    &mut self.y_m2[k],
                    wb,
                    mb,
                    m2b,
                );
            }
            // Species rows: shifted sums per trait (stack buffers for up to 64 traits).
            let mut qs = [0.0f64; 64];
            let mut qq = [0.0f64; 64];
            if u_n <= 64 {
                for row in qb.chunks_exact(u_n) {
                    for u in 0..u_n {
                        let d = row[u] - q_shift[u];
                        qs[u] += d;
                        qq[u] += d * d;
                    }
                }
            }
            let rb = rows as f64;
            for u in 0..u_n {
                let (sum, sq) = if u_n <= 64 {
                    (qs[u], qq[u])
                } else {
                    let mut acc = (0.0, 0.0);
                    for row in qb.chunks_exact(u_n) {
                        let d = row[u] - q_shift[u];
                        acc.0 += d;
                        acc.1 += d * d;
                    }
                    acc
                };
                let mb = q_shift[u] + sum / rb;
                let m2b = (sq - sum * sum / rb).max(0.0);
                merge_moments(
                    self.q_weight,
                    &mut self.q_mean[u],
                    &mut self.q_m2[u],
                    rb,
                    mb,
                    m2b,
                );
            }
            self.y_weight += wb;
            self.q_weight += rb;
            self.demonstrations += b as u64;
            qo += rows * u_n;
            xo += rows * m_n;
        }
        Ok(())
    }

    /// Combine with another shard (Chan et al.'s parallel update). The two are treated as
    /// disjoint sets of demonstrations with their current weights. Both must have the same
    /// forgetting setting and shape.
    pub fn merge(&mut self, other: &Accumulator) -> Result<()> {
        if self.decay != other.decay {
            return Err(Error::Invalid(
                "cannot merge accumulators with different forgetting".into(),
            ));
        }
        let Some((m, u)) = other.shape else {
            return Ok(());
        };
        match self.shape {
            None => {
                *self = other.clone();
                return Ok(());
            }
            Some(s) if s != (m, u) => {
                return Err(Error::Dimension(format!(
                    "cannot merge a {}×{} accumulator into a {}×{} one",
                    m, u, s.0, s.1
                )))
            }
            _ => {}
        }
        fn chan(wa: f64, wb: f64, ma: &mut [f64], m2a: &mut [f64], mb: &[f64], m2b: &[f64]) {
            let w = wa + wb;
            if w == 0.0 {
                return;
            }
            for k in 0..ma.len() {
                let delta = mb[k] - ma[k];
                ma[k] += delta * (wb / w);
                m2a[k] += m2b[k] + delta * delta * (wa * wb / w);
            }
        }
        chan(
            self.y_weight,
            other.y_weight,
            &mut self.y_mean,
            &mut self.y_m2,
            &other.y_mean,
            &other.y_m2,
        );
        chan(
            self.q_weight,
            other.q_weight,
            &mut self.q_mean,
            &mut self.q_m2,
            &other.q_mean,
            &other.q_m2,
        );
        self.y_weight += other.y_weight;
        self.q_weight += other.q_weight;
        self.demonstrations += other.demonstrations;
        Ok(())
    }

    /// Read the statistics. `None` before the first demonstration.
    pub fn statistics(&self) -> Option<Statistics> {
        let (m_n, u_n) = self.shape?;
        let y_star = (0..m_n)
            .map(|m| self.y_mean[m * u_n..(m + 1) * u_n].to_vec())
            .collect();
        let cv_obs = (0..m_n)
            .map(|m| {
                (0..u_n)
                    .map(|u| {
                        let k = m * u_n + u;
                        coefficient_of_variation(self.y_mean[k], self.y_m2[k] / self.y_weight)
                    })
                    .collect()
            })
            .collect();
        let cv_div = (0..u_n)
            .map(|u| coefficient_of_variation(self.q_mean[u], self.q_m2[u] / self.q_weight))
            .collect();
        Some(Statistics {
            demonstrations: self.demonstrations,
            y_star,
            cv_obs,
            cv_div,
        })
    }
}

impl Statistics {
    /// Weights under `method` and `params`.
    pub fn weights(&self, method: Method, params: &WeightParams) -> Vec<Vec<f64>> {
        weights(&self.cv_obs, &self.cv_div, method, params)
    }

    /// Ŷ* as a matrix.
    pub fn y_star_matrix(&self) -> DMatrix<f64> {
        crate::matrix::from_rows("y_star", &self.y_star).expect("non-empty statistics")
    }
}
