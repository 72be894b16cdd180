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

pub mod confidence;
pub mod inverse;
pub mod suggest;
mod weights;

pub use weights::{
    coefficient_of_variation, scale_by_max, weight, weights, Formula, Method, WeightParams,
};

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
        let (species, q, x) = batch.parts();
        self.add_parts(batch.tasks(), batch.traits(), species, q, x)
    }

    /// Add a demonstration batch read in place from its fixed-layout frame
    /// ([`crate::message::layout::BatchView`], already checked whole), as [`Accumulator::add_flat`].
    pub fn add_view(&mut self, view: &crate::message::layout::BatchView<'_>) -> Result<()> {
        let (species, q, x) = view.parts();
        self.add_parts(view.tasks(), view.traits(), species, q, x)
    }

    /// The flat path: `species` S_i per demonstration, `q` the Q_i rows and `x` the X_i
    /// rows concatenated (validated by the caller).
    fn add_parts(
        &mut self,
        m_n: usize,
        u_n: usize,
        species: &[u32],
        q: &[f64],
        x: &[u32],
    ) -> Result<()> {
        if self.decay != 1.0 {
            return Err(Error::Invalid(
                "add_flat does not support forgetting; add demonstrations one at a time".into(),
            ));
        }
        if let Some((m, u)) = self.shape {
            if (m, u) != (m_n, u_n) {
                return Err(Error::Dimension(format!(
                    "batch has {m_n} tasks and {u_n} traits, expected {m} tasks and {u} traits"
                )));
            }
        }
        if species.is_empty() {
            return Ok(());
        }
        if self.shape.is_none() {
            self.init(m_n, u_n);
        }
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
