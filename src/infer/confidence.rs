//! How sure a formula model is: the Poisson bootstrap over its demonstrations.
//!
//! Conventions:
//!
//! * B replicate accumulators see the same stream as the point model's. Each takes each
//!   demonstration k times, k ~ Poisson(1), drawn independently per replicate and
//!   demonstration. A replicate is then a resample with replacement of the stream: the
//!   multinomial counts of the classical bootstrap are, for large N, independent
//!   Poisson(1). It is built in one pass, in O(B·M·U) memory, and the replicates of two
//!   streams merge replicate by replicate (their draws are independent).
//! * The interval of a cell at level `1 − a` is the percentile interval of its replicate
//!   values: the `a/2` and `1 − a/2` quantiles, each interpolated linearly between order
//!   statistics (numpy's default, "type 7": position `(B − 1)·p`, 0-based).
//! * The order probability of a task is the share of replicates that rank its traits by
//!   weight (descending, ties by index) exactly as the point model does.
//! * A replicate that drew no demonstration at all (probability e^−N) has no model and is
//!   left out; [`Intervals::replicates`] says how many were used.
//!
//! What it assumes: demonstrations independent and identically distributed (its
//! accumulators do not forget: a stream with a half-life is not i.i.d.), and a percentile
//! bootstrap, which is first-order accurate. Its calibration is to be measured on the
//! simulated experts (issue 33), not assumed here.

use super::{Accumulator, Method, WeightParams};
use crate::demo::Demonstration;
use crate::error::{Error, Result};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// The point model's stream and its B Poisson-bootstrap replicates.
#[derive(Debug, Clone)]
pub struct Bootstrap {
    point: Accumulator,
    replicates: Vec<Accumulator>,
    rng: StdRng,
}

/// Per-cell intervals and per-task order probabilities of a formula model
/// ([`Bootstrap::intervals`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Intervals {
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

/// One draw of Poisson(1), by Knuth's product of uniforms.
fn poisson_one(rng: &mut StdRng) -> u32 {
    let limit = (-1.0f64).exp();
    let mut k = 0;
    let mut p: f64 = rng.random();
    while p > limit {
        k += 1;
        p *= rng.random::<f64>();
    }
    k
}

/// The `p`-quantile of sorted values, interpolated linearly ("type 7").
fn quantile(sorted: &[f64], p: f64) -> f64 {
    let h = (sorted.len() - 1) as f64 * p;
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// The traits of `row` by weight, highest first, ties by index.
fn ranking(row: &[f64]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..row.len()).collect();
    order.sort_by(|&a, &b| row[b].total_cmp(&row[a]).then(a.cmp(&b)));
    order
}

impl Bootstrap {
    /// `replicates` (at least 2) replicate accumulators, their draws seeded by `seed`.
    pub fn new(replicates: usize, seed: u64) -> Result<Bootstrap> {
        if replicates < 2 {
            return Err(Error::Invalid(format!(
                "the bootstrap needs at least 2 replicates, got {replicates}"
            )));
        }
        Ok(Bootstrap {
            point: Accumulator::new(),
            replicates: vec![Accumulator::new(); replicates],
            rng: StdRng::seed_from_u64(seed),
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

    /// Add one demonstration: once to the point model, Poisson(1) times to each
    /// replicate. A demonstration the point model refuses changes nothing.
    pub fn add(&mut self, d: &Demonstration) -> Result<()> {
        self.point.check(d)?;
        self.point.add(d)?;
        for r in &mut self.replicates {
            for _ in 0..poisson_one(&mut self.rng) {
                r.add(d)?;
            }
        }
        Ok(())
    }

    /// Merge another stream's bootstrap (the same number of replicates) into this one.
    pub fn merge(&mut self, other: &Bootstrap) -> Result<()> {
        if other.replicates.len() != self.replicates.len() {
            return Err(Error::Invalid(format!(
                "cannot merge a bootstrap of {} replicates into one of {}",
                other.replicates.len(),
                self.replicates.len()
            )));
        }
        let mut point = self.point.clone();
        point.merge(&other.point)?;
        let mut replicates = self.replicates.clone();
        for (r, o) in replicates.iter_mut().zip(&other.replicates) {
            r.merge(o)?;
        }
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
        if !(level > 0.0 && level < 1.0) {
            return Err(Error::Invalid(format!(
                "the interval level must be in (0, 1), got {level}"
            )));
        }
        let st = self
            .point
            .statistics()
            .ok_or_else(|| Error::NoModel("no demonstrations yet".into()))?;
        let point_w = st.weights(method, params);
        let (m_n, u_n) = (point_w.len(), point_w.first().map_or(0, Vec::len));
        let mut w_cells = vec![Vec::new(); m_n * u_n];
        let mut y_cells = vec![Vec::new(); m_n * u_n];
        let mut same_order = vec![0usize; m_n];
        let mut used = 0;
        for r in &self.replicates {
            let Some(rs) = r.statistics() else { continue };
            used += 1;
            let w = rs.weights(method, params);
            let y = rs.y_star_matrix();
            for m in 0..m_n {
                if ranking(&w[m]) == ranking(&point_w[m]) {
                    same_order[m] += 1;
                }
                for u in 0..u_n {
                    w_cells[m * u_n + u].push(w[m][u]);
                    y_cells[m * u_n + u].push(y[(m, u)]);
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
                c.sort_by(f64::total_cmp);
                lo[i / u_n][i % u_n] = quantile(c, a / 2.0);
                hi[i / u_n][i % u_n] = quantile(c, 1.0 - a / 2.0);
            }
            (lo, hi)
        };
        let (weights_lo, weights_hi) = ends(&mut w_cells);
        let (y_star_lo, y_star_hi) = ends(&mut y_cells);
        Ok(Intervals {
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

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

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
