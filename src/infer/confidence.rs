//! How sure a formula model is: the Poisson bootstrap over its demonstrations.
//!
//! Conventions:
//!
//! * B replicate accumulators see the same stream as the point model's. Each takes each
//!   demonstration k times, k ~ Poisson(1), drawn independently per replicate and
//!   demonstration. A replicate is then a resample with replacement of the stream: the
//!   multinomial counts of the classical bootstrap are, for large N, independent
//!   Poisson(1). The copies of the stream's i-th demonstration are drawn from a generator
//!   seeded by the bootstrap's seed and i ([`Replicates::add`]), so a service restored
//!   from its saved state draws what it would have drawn.
//!   It is built in one pass, in O(B·M·U) memory: each demonstration's Y = XQ
//!   and species-row moments are computed once, and each replicate folds in its k copies
//!   with one Chan merge (O(M·U) per replicate, not O(M·S·U)). The replicates of two
//!   streams merge replicate by replicate (their draws are independent).
//! * The interval of a cell at level `1 − a` is the percentile interval of its replicate
//!   values: the `a/2` and `1 − a/2` quantiles, each interpolated linearly between order
//!   statistics (numpy's default, "type 7": position `(B − 1)·p`, 0-based).
//! * The order probability of a task is the share of replicates that rank its traits by
//!   weight (descending, ties by index) exactly as the point model does.
//! * A replicate that drew no demonstration at all (probability e^−N) has no model and is
//!   left out; [`Intervals::replicates`] says how many were used. A point model of one
//!   demonstration has no intervals (`NoModel`): there is nothing to resample.
//!
//! What it assumes: demonstrations independent and identically distributed (its
//! accumulators do not forget: a stream with a half-life is not i.i.d.), and a percentile
//! bootstrap, which is first-order accurate. Its calibration is to be measured on the
//! simulated experts (issue 33), not assumed here.

use super::{Accumulator, Method, Statistics, WeightParams};
use crate::demo::Demonstration;
use crate::error::{Error, Result};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

/// The point model's stream and its B Poisson-bootstrap replicates.
#[derive(Debug, Clone)]
pub struct Bootstrap {
    point: Accumulator,
    replicates: Replicates,
}

/// How a model's [`Intervals`] were made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum IntervalMethod {
    /// Percentile intervals of a Poisson bootstrap over the demonstrations ([`Bootstrap`]).
    PoissonBootstrap,
}

/// Per-cell intervals and per-task order probabilities of a formula model
/// ([`Bootstrap::intervals`]); the `confidence` of a `muster.model/4` document.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Intervals {
    /// How they were made.
    pub method: IntervalMethod,
    /// The nominal level, in (0, 1).
    pub level: f64,
    /// The replicates used (those that drew at least one demonstration).
    pub replicates: usize,
    /// Lower ends of the weights' intervals, M×U.
    pub weights_lo: Vec<Vec<f64>>,
    /// Upper ends of the weights' intervals, M×U.
    pub weights_hi: Vec<Vec<f64>>,
    /// Lower ends of Ŷ*'s intervals, M×U.
    pub y_star_lo: Vec<Vec<f64>>,
    /// Upper ends of Ŷ*'s intervals, M×U.
    pub y_star_hi: Vec<Vec<f64>>,
    /// Per task, the share of replicates ranking its traits as the point model does.
    pub order_probability: Vec<f64>,
}

impl Intervals {
    /// Check a document's intervals against a model of `tasks` × `traits`: level in
    /// (0, 1), at least 2 replicates, every matrix M×U of finite numbers with `lo ≤ hi`,
    /// M order probabilities in [0, 1].
    pub fn validate(&self, tasks: usize, traits: usize) -> Result<()> {
        if !(self.level > 0.0 && self.level < 1.0) || self.replicates < 2 {
            return Err(Error::Invalid(format!(
                "confidence: level {} must be in (0, 1) and replicates {} at least 2",
                self.level, self.replicates
            )));
        }
        let pairs = [
            ("weights", &self.weights_lo, &self.weights_hi),
            ("y_star", &self.y_star_lo, &self.y_star_hi),
        ];
        for (name, lo, hi) in pairs {
            let shaped = |r: &[Vec<f64>]| r.len() == tasks && r.iter().all(|x| x.len() == traits);
            if !shaped(lo) || !shaped(hi) {
                return Err(Error::Dimension(format!(
                    "confidence: the {name} intervals are not {tasks}×{traits}"
                )));
            }
            for (m, (l, h)) in lo.iter().zip(hi).enumerate() {
                for (u, (&l, &h)) in l.iter().zip(h).enumerate() {
                    if !(l.is_finite() && h.is_finite() && l <= h) {
                        return Err(Error::Invalid(format!(
                            "confidence: {name}[{m}][{u}] = [{l}, {h}] is not an interval of finite numbers"
                        )));
                    }
                }
            }
        }
        let p = &self.order_probability;
        if p.len() != tasks || p.iter().any(|v| !(0.0..=1.0).contains(v)) {
            return Err(Error::Invalid(format!(
                "confidence: order_probability must be {tasks} numbers in [0, 1]"
            )));
        }
        Ok(())
    }
}

/// One demonstration's contribution to an accumulator, computed once for every replicate:
/// its aggregation Y (row-major M×U) and the per-trait mean and sum of squared deviations
/// of its S species rows.
struct Summary {
    tasks: usize,
    species: usize,
    y: Vec<f64>,
    q_mean: Vec<f64>,
    q_m2: Vec<f64>,
}

impl Summary {
    fn of(d: &Demonstration) -> Summary {
        let (m_n, s_n, u_n) = (d.tasks(), d.species(), d.traits());
        let y = d.aggregation();
        let mut q_mean = vec![0.0; u_n];
        let mut q_m2 = vec![0.0; u_n];
        for u in 0..u_n {
            let col = d.q().column(u);
            let mean = col.iter().sum::<f64>() / s_n as f64;
            q_mean[u] = mean;
            q_m2[u] = col.iter().map(|v| (v - mean) * (v - mean)).sum();
        }
        Summary {
            tasks: m_n,
            species: s_n,
            y: (0..m_n * u_n).map(|k| y[(k / u_n, k % u_n)]).collect(),
            q_mean,
            q_m2,
        }
    }
}

impl Accumulator {
    /// Add `k` copies of a summarised demonstration in one step (Chan's merge of a block
    /// of weight `k`: Y with no spread, the species rows `k·S` strong). Only for
    /// accumulators without forgetting, whose shape the caller has checked.
    fn add_copies(&mut self, s: &Summary, k: u32) {
        if k == 0 {
            return;
        }
        let u_n = s.q_mean.len();
        if self.shape.is_none() {
            self.init(s.tasks, u_n);
        }
        let kf = k as f64;
        self.demonstrations += k as u64;
        for (c, &y) in s.y.iter().enumerate() {
            super::merge_moments(
                self.y_weight,
                &mut self.y_mean[c],
                &mut self.y_m2[c],
                kf,
                y,
                0.0,
            );
        }
        self.y_weight += kf;
        let wb = kf * s.species as f64;
        for u in 0..u_n {
            super::merge_moments(
                self.q_weight,
                &mut self.q_mean[u],
                &mut self.q_m2[u],
                wb,
                s.q_mean[u],
                kf * s.q_m2[u],
            );
        }
        self.q_weight += wb;
    }
}

/// One draw of Poisson(1), by inversion of its distribution function (one uniform).
fn poisson_one<R: Rng>(rng: &mut R) -> u32 {
    let u: f64 = rng.random();
    let mut p = (-1.0f64).exp();
    let (mut k, mut cdf) = (0, p);
    // P(k > 18) < 1e-17: the cap only guards against a sum that rounds below u.
    while u > cdf && k < 18 {
        k += 1;
        p /= k as f64;
        cdf += p;
    }
    k
}

/// The `p`-quantile of sorted values, interpolated linearly ("type 7"): the reference
/// [`quantile_of`] is tested against.
#[cfg(test)]
fn quantile(sorted: &[f64], p: f64) -> f64 {
    let h = (sorted.len() - 1) as f64 * p;
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// The `p`-quantile of unsorted values ("type 7", as numpy's default of them sorted), by
/// selection: the
/// order statistic at `⌊(n − 1)·p⌋` and the least of those above it (O(n), reorders
/// `values`).
fn quantile_of(values: &mut [f64], p: f64) -> f64 {
    let h = (values.len() - 1) as f64 * p;
    let lo = h.floor() as usize;
    let (_, &mut at, above) = values.select_nth_unstable_by(lo, f64::total_cmp);
    let next = above.iter().copied().min_by(f64::total_cmp).unwrap_or(at);
    at + (h - lo as f64) * (next - at)
}

/// Whether `row` ranks its traits as `order` does (by weight, highest first, ties by
/// index), without sorting: each consecutive pair of `order` in that order.
fn ranks_as(row: &[f64], order: &[usize]) -> bool {
    order.windows(2).all(|w| {
        let (a, b) = (w[0], w[1]);
        row[a] > row[b] || (row[a] == row[b] && a < b)
    })
}

/// The traits of `row` by weight, highest first, ties by index: the ranking the order
/// probability compares.
pub fn ranking(row: &[f64]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..row.len()).collect();
    order.sort_by(|&a, &b| row[b].total_cmp(&row[a]).then(a.cmp(&b)));
    order
}

/// The B replicate accumulators of a Poisson bootstrap, without the point model: what a
/// service that keeps its own point accumulator stores beside it (and saves with it).
///
/// The copies of demonstration `i` (its 0-based position in the stream) are drawn from a
/// generator seeded with `seed` and `i` alone, so the draws are a function of the stream:
/// a learner restored from its saved state draws what it would have drawn. Two streams
/// whose bootstraps are merged must use different seeds (else their draws coincide).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Replicates {
    replicates: Vec<Accumulator>,
    seed: u64,
}

impl Replicates {
    /// `replicates` (at least 2) empty replicate accumulators, their draws seeded by `seed`.
    pub fn new(replicates: usize, seed: u64) -> Result<Replicates> {
        if replicates < 2 {
            return Err(Error::Invalid(format!(
                "the bootstrap needs at least 2 replicates, got {replicates}"
            )));
        }
        Ok(Replicates {
            replicates: vec![Accumulator::new(); replicates],
            seed,
        })
    }

    /// B, the number of replicates.
    pub fn len(&self) -> usize {
        self.replicates.len()
    }

    /// Never: there are at least 2 replicates.
    pub fn is_empty(&self) -> bool {
        self.replicates.is_empty()
    }

    /// Add demonstration number `index` of the stream, k ~ Poisson(1) times to each
    /// replicate. The caller has checked its shape (the point model's accumulator does).
    pub fn add(&mut self, d: &Demonstration, index: u64) {
        let summary = Summary::of(d);
        let mut rng =
            SmallRng::seed_from_u64(self.seed ^ index.wrapping_mul(0x9e37_79b9_7f4a_7c15));
        for r in &mut self.replicates {
            r.add_copies(&summary, poisson_one(&mut rng));
        }
    }

    /// The first `k` replicates' models that have demonstrations, as (Ŷ*, W) matrices
    /// (M×U each, W under `method` and `params`): a committee of plausible models
    /// ([`crate::infer::suggest`]). A `NoModel` error when fewer than 2 have any.
    pub fn models(
        &self,
        method: Method,
        params: &WeightParams,
        k: usize,
    ) -> Result<Vec<(nalgebra::DMatrix<f64>, nalgebra::DMatrix<f64>)>> {
        let out: Vec<_> = self
            .replicates
            .iter()
            .filter_map(Accumulator::statistics)
            .take(k)
            .map(|st| {
                let w = crate::matrix::from_rows("weights", &st.weights(method, params))
                    .expect("replicate weights are a matrix");
                (st.y_star_matrix(), w)
            })
            .collect();
        if out.len() < 2 {
            return Err(Error::NoModel(format!(
                "only {} bootstrap replicates have demonstrations: too few to compare",
                out.len()
            )));
        }
        Ok(out)
    }

    /// Merge another stream's replicates (the same number, another seed) into these.
    pub fn merge(&mut self, other: &Replicates) -> Result<()> {
        if other.replicates.len() != self.replicates.len() {
            return Err(Error::Invalid(format!(
                "cannot merge a bootstrap of {} replicates into one of {}",
                other.replicates.len(),
                self.replicates.len()
            )));
        }
        let mut replicates = self.replicates.clone();
        for (r, o) in replicates.iter_mut().zip(&other.replicates) {
            r.merge(o)?;
        }
        self.replicates = replicates;
        Ok(())
    }

    /// The intervals at `level` (in (0, 1), e.g. 0.9) of the weights under `method` and
    /// `params`, and of Ŷ*, with the order probabilities against the point model's
    /// statistics `point`.
    pub fn intervals(
        &self,
        point: &Statistics,
        method: Method,
        params: &WeightParams,
        level: f64,
    ) -> Result<Intervals> {
        if !(level > 0.0 && level < 1.0) {
            return Err(Error::Invalid(format!(
                "the interval level must be in (0, 1), got {level}"
            )));
        }
        if point.demonstrations < 2 {
            return Err(Error::NoModel(
                "one demonstration: there is nothing to resample, so no confidence".into(),
            ));
        }
        let point_w = point.weights(method, params);
        let (m_n, u_n) = (point_w.len(), point_w.first().map_or(0, Vec::len));
        let point_order: Vec<Vec<usize>> = point_w.iter().map(|r| ranking(r)).collect();
        let mut w_cells = vec![Vec::new(); m_n * u_n];
        let mut y_cells = vec![Vec::new(); m_n * u_n];
        let mut same_order = vec![0usize; m_n];
        let mut used = 0;
        for r in &self.replicates {
            let Some(rs) = r.statistics() else { continue };
            if rs.y_star.len() != m_n || rs.cv_div.len() != u_n {
                return Err(Error::Dimension(format!(
                    "the bootstrap's demonstrations are not {m_n}×{u_n} like the point model's"
                )));
            }
            used += 1;
            let w = rs.weights(method, params);
            for m in 0..m_n {
                if ranks_as(&w[m], &point_order[m]) {
                    same_order[m] += 1;
                }
                for u in 0..u_n {
                    w_cells[m * u_n + u].push(w[m][u]);
                    y_cells[m * u_n + u].push(rs.y_star[m][u]);
                }
            }
        }
        if used < 2 {
            return Err(Error::NoModel(format!(
                "only {used} bootstrap replicates have demonstrations: too few to tell"
            )));
        }
        let a = 1.0 - level;
        let ends = |cells: &mut [Vec<f64>]| {
            let mut lo = vec![vec![0.0; u_n]; m_n];
            let mut hi = vec![vec![0.0; u_n]; m_n];
            for (i, c) in cells.iter_mut().enumerate() {
                lo[i / u_n][i % u_n] = quantile_of(c, a / 2.0);
                hi[i / u_n][i % u_n] = quantile_of(c, 1.0 - a / 2.0);
            }
            (lo, hi)
        };
        let (weights_lo, weights_hi) = ends(&mut w_cells);
        let (y_star_lo, y_star_hi) = ends(&mut y_cells);
        Ok(Intervals {
            method: IntervalMethod::PoissonBootstrap,
            level,
            replicates: used,
            weights_lo,
            weights_hi,
            y_star_lo,
            y_star_hi,
            order_probability: same_order.iter().map(|&s| s as f64 / used as f64).collect(),
        })
    }
}

impl Bootstrap {
    /// `replicates` (at least 2) replicate accumulators, their draws seeded by `seed`.
    pub fn new(replicates: usize, seed: u64) -> Result<Bootstrap> {
        Ok(Bootstrap {
            point: Accumulator::new(),
            replicates: Replicates::new(replicates, seed)?,
        })
    }

    /// Demonstrations seen (by the point model).
    pub fn demonstrations(&self) -> u64 {
        self.point.demonstrations()
    }

    /// The point model's accumulator.
    pub fn point(&self) -> &Accumulator {
        &self.point
    }

    /// The replicates.
    pub fn replicates(&self) -> &Replicates {
        &self.replicates
    }

    /// Add one demonstration: once to the point model, Poisson(1) times to each
    /// replicate. A demonstration the point model refuses changes nothing.
    pub fn add(&mut self, d: &Demonstration) -> Result<()> {
        let index = self.point.demonstrations();
        self.point.add(d)?;
        self.replicates.add(d, index);
        Ok(())
    }

    /// Merge another stream's bootstrap (the same number of replicates, another seed)
    /// into this one.
    pub fn merge(&mut self, other: &Bootstrap) -> Result<()> {
        let mut replicates = self.replicates.clone();
        replicates.merge(&other.replicates)?;
        let mut point = self.point.clone();
        point.merge(&other.point)?;
        (self.point, self.replicates) = (point, replicates);
        Ok(())
    }

    /// The intervals at `level` (in (0, 1), e.g. 0.9) of the weights under `method` and
    /// `params`, and of Ŷ*, with the order probabilities; a `NoModel` error before any
    /// demonstration.
    pub fn intervals(
        &self,
        method: Method,
        params: &WeightParams,
        level: f64,
    ) -> Result<Intervals> {
        let st = self
            .point
            .statistics()
            .ok_or_else(|| Error::NoModel("no demonstrations yet".into()))?;
        self.replicates.intervals(&st, method, params, level)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;
    use rand::rngs::StdRng;

    fn demos(n: usize, seed: u64) -> Vec<Demonstration> {
        let mut rng = StdRng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                let q = DMatrix::from_fn(3, 3, |_, _| rng.random_range(1.0..10.0));
                let x = DMatrix::from_fn(2, 3, |_, _| rng.random_range(0..5u32));
                Demonstration::new(q, x, None).unwrap()
            })
            .collect()
    }

    #[test]
    fn quantiles_and_rankings_by_hand() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        // Positions 4·0.05 = 0.2 and 4·0.95 = 3.8.
        assert!((quantile(&v, 0.05) - 1.2).abs() < 1e-12);
        assert!((quantile(&v, 0.95) - 4.8).abs() < 1e-12);
        assert_eq!((quantile(&v, 0.0), quantile(&v, 1.0)), (1.0, 5.0));
        assert_eq!(ranking(&[0.2, 0.5, 0.2]), [1, 0, 2]);
        // By selection, on shuffled values, the same as sorted.
        let mut rng = StdRng::seed_from_u64(2);
        for n in [2usize, 3, 7, 200] {
            let mut vals: Vec<f64> = (0..n).map(|_| rng.random_range(0.0..1.0)).collect();
            let mut sorted = vals.clone();
            sorted.sort_by(f64::total_cmp);
            for p in [0.0, 0.05, 0.5, 0.95, 1.0] {
                assert!((quantile_of(&mut vals, p) - quantile(&sorted, p)).abs() < 1e-15);
            }
        }
        // Ranking as an order, ties by index.
        let row = [0.2, 0.5, 0.2];
        assert!(ranks_as(&row, &ranking(&row)));
        assert!(!ranks_as(&row, &[1, 2, 0]));
        assert!(!ranks_as(&[0.3, 0.1], &[1, 0]));
    }

    #[test]
    fn poisson_draws_have_mean_and_variance_one() {
        let mut rng = StdRng::seed_from_u64(3);
        let k: Vec<f64> = (0..200_000).map(|_| poisson_one(&mut rng) as f64).collect();
        let mean = k.iter().sum::<f64>() / k.len() as f64;
        let var = k.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / k.len() as f64;
        // Standard errors over 200,000 draws: about 0.0022 for the mean and 0.0039 for
        // the variance (a Poisson(1) has fourth central moment 4).
        assert!((mean - 1.0).abs() < 0.01, "{mean}");
        assert!((var - 1.0).abs() < 0.02, "{var}");
        let zeros = k.iter().filter(|&&v| v == 0.0).count() as f64 / k.len() as f64;
        assert!((zeros - (-1.0f64).exp()).abs() < 0.005, "{zeros}");
    }

    #[test]
    fn copies_in_one_step_equal_repeated_adds() {
        let ds = demos(6, 9);
        let (mut one, mut many) = (Accumulator::new(), Accumulator::new());
        for (i, d) in ds.iter().enumerate() {
            let k = (i % 4) as u32; // 0, 1, 2, 3, 0, 1 copies
            one.add_copies(&Summary::of(d), k);
            for _ in 0..k {
                many.add(d).unwrap();
            }
        }
        assert_eq!(one.demonstrations(), many.demonstrations());
        let (a, b) = (one.statistics().unwrap(), many.statistics().unwrap());
        let close = |x: f64, y: f64| (x - y).abs() <= 1e-12 * (1.0 + y.abs());
        for m in 0..2 {
            for u in 0..3 {
                assert!(close(a.y_star[m][u], b.y_star[m][u]));
                assert!(close(a.cv_obs[m][u].unwrap(), b.cv_obs[m][u].unwrap()));
            }
        }
        for u in 0..3 {
            assert!(close(a.cv_div[u].unwrap(), b.cv_div[u].unwrap()));
        }
    }

    #[test]
    fn identical_demonstrations_leave_no_doubt() {
        let one = demos(1, 1).remove(0);
        let mut b = Bootstrap::new(50, 7).unwrap();
        for _ in 0..40 {
            b.add(&one).unwrap();
        }
        let p = WeightParams::default();
        let iv = b.intervals(Method::Preference, &p, 0.9).unwrap();
        let st = b.point().statistics().unwrap();
        let (w, y) = (st.weights(Method::Preference, &p), st.y_star_matrix());
        assert_eq!(iv.replicates, 50);
        for m in 0..2 {
            for u in 0..3 {
                assert!((iv.y_star_lo[m][u] - y[(m, u)]).abs() < 1e-9);
                assert!((iv.y_star_hi[m][u] - y[(m, u)]).abs() < 1e-9);
                assert!((iv.weights_hi[m][u] - w[m][u]).abs() < 1e-9);
            }
        }
        assert_eq!(iv.order_probability, [1.0, 1.0]);
    }

    #[test]
    fn intervals_hold_the_point_and_shrink_as_demonstrations_grow() {
        let p = WeightParams::default();
        let width = |n: usize| {
            let mut b = Bootstrap::new(200, 11).unwrap();
            for d in demos(n, 5) {
                b.add(&d).unwrap();
            }
            let iv = b.intervals(Method::Preference, &p, 0.9).unwrap();
            let y = b.point().statistics().unwrap().y_star_matrix();
            let mut inside = 0;
            let mut total = 0.0;
            for m in 0..2 {
                for u in 0..3 {
                    assert!(iv.y_star_lo[m][u] <= iv.y_star_hi[m][u]);
                    assert!(iv.weights_lo[m][u] <= iv.weights_hi[m][u]);
                    inside +=
                        usize::from((iv.y_star_lo[m][u]..=iv.y_star_hi[m][u]).contains(&y[(m, u)]));
                    total += iv.y_star_hi[m][u] - iv.y_star_lo[m][u];
                }
            }
            assert_eq!(inside, 6, "the point inside its interval");
            total
        };
        // 16 times the demonstrations: intervals about 4 times narrower (1/√N).
        let ratio = width(50) / width(800);
        assert!((2.5..6.5).contains(&ratio), "{ratio}");
    }

    #[test]
    fn merging_adds_the_streams_and_bad_settings_are_refused() {
        let (mut a, mut b) = (
            Bootstrap::new(20, 1).unwrap(),
            Bootstrap::new(20, 2).unwrap(),
        );
        for d in demos(30, 1) {
            a.add(&d).unwrap();
        }
        for d in demos(10, 2) {
            b.add(&d).unwrap();
        }
        a.merge(&b).unwrap();
        assert_eq!(a.demonstrations(), 40);
        assert!(a.merge(&Bootstrap::new(3, 0).unwrap()).is_err());
        assert!(Bootstrap::new(1, 0).is_err());
        let p = WeightParams::default();
        assert!(a.intervals(Method::Preference, &p, 1.0).is_err());
        let e = Bootstrap::new(5, 0)
            .unwrap()
            .intervals(Method::Preference, &p, 0.9)
            .unwrap_err();
        assert!(matches!(e, Error::NoModel(_)), "{e}");
        // A demonstration of another shape is refused and changes nothing.
        let other = Demonstration::new(
            DMatrix::from_element(2, 2, 1.0),
            DMatrix::from_element(1, 2, 1u32),
            None,
        )
        .unwrap();
        assert!(a.add(&other).is_err());
        assert_eq!(a.demonstrations(), 40);
    }
}
