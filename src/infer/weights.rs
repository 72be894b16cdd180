//! The weight function: the two formulas (the paper's text and the authors' code), their
//! parameters, the baselines, and the coefficient of variation they read.

use crate::error::{Error, Result};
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
#[non_exhaustive]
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
#[non_exhaustive]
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

impl Method {
    /// The wire name (`preference`, `no_preference`, `no_inherent_diversity`).
    pub fn name(self) -> &'static str {
        match self {
            Method::Preference => "preference",
            Method::NoPreference => "no_preference",
            Method::NoInherentDiversity => "no_inherent_diversity",
        }
    }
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
