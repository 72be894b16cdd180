//! The parameters of the inverse problem: the centring of the aggregations ([`Scaling`])
//! and the point `θ = (W, U)` ([`Theta`]), with the allocation problem each point stands for.

use super::project;
use crate::error::{Error, Result};
use crate::infer::Statistics;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// The centring of the aggregations: `z_mu = (Y_mu / ŝ_mu − 1) / c`.
///
/// * `ŝ_mu` ([`Scaling::mean`]) is the mean demonstrated aggregation of the cell (the
///   CV formulas' `Ŷ*`);
/// * `c` ([`Scaling::spread`]) is one scalar, the root mean square of `Y/ŝ − 1` over every
///   demonstration and every cell with `ŝ > 0`, which is `sqrt(mean over cells of CV_obs²)`
///   with the population σ of the CV statistics.
///
/// Conventions: a cell with `ŝ = 0` (its trait never aggregated, so every `Y` there is 0)
/// has `z = 0` always and takes no part in the learning; where every demonstration has
/// the same aggregations (`c = 0`) the spread is taken as 1, so `z` is the relative
/// deviation itself. Centring matters: on the raw features `(W, W∘Ŷ*)`, which are nearly
/// collinear, the subgradient steps barely move (design note, `inverse-optimisation.md`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scaling {
    /// ŝ, M×U row-major as rows.
    pub mean: Vec<Vec<f64>>,
    /// c.
    pub spread: f64,
}

impl Scaling {
    /// The scaling of the accumulated statistics.
    pub fn from_statistics(st: &Statistics) -> Result<Scaling> {
        let mut sq = 0.0;
        let mut cells = 0usize;
        for (m, row) in st.cv_obs.iter().enumerate() {
            for (u, cv) in row.iter().enumerate() {
                if st.y_star[m][u] > 0.0 {
                    sq += cv.unwrap_or(0.0).powi(2);
                    cells += 1;
                }
            }
        }
        if cells == 0 {
            return Err(Error::Invalid(
                "every demonstrated aggregation is zero: there is nothing to learn weights from"
                    .into(),
            ));
        }
        let c = (sq / cells as f64).sqrt();
        Ok(Scaling {
            mean: st.y_star.clone(),
            spread: if c > 0.0 && c.is_finite() { c } else { 1.0 },
        })
    }

    /// (M, U).
    pub fn shape(&self) -> (usize, usize) {
        (self.mean.len(), self.mean.first().map_or(0, Vec::len))
    }

    /// Whether cell `k` (row-major) takes part (`ŝ > 0`).
    pub(crate) fn active(&self) -> Vec<bool> {
        self.mean.iter().flatten().map(|&s| s > 0.0).collect()
    }

    /// `z` of an aggregation `Y` (M×U matrix) into `out` (row-major).
    pub fn features(&self, y: &DMatrix<f64>, out: &mut Vec<f64>) {
        let (m_n, u_n) = self.shape();
        out.clear();
        for m in 0..m_n {
            for u in 0..u_n {
                let s = self.mean[m][u];
                out.push(if s > 0.0 {
                    (y[(m, u)] / s - 1.0) / self.spread
                } else {
                    0.0
                });
            }
        }
    }

    /// Check the document's shape and values.
    pub fn validate(&self, tasks: usize, traits: usize) -> Result<()> {
        if self.shape() != (tasks, traits) || self.mean.iter().any(|r| r.len() != traits) {
            return Err(Error::Dimension(format!(
                "inverse scaling is not {tasks}×{traits}"
            )));
        }
        if self
            .mean
            .iter()
            .flatten()
            .any(|v| !(v.is_finite() && *v >= 0.0))
            || !(self.spread.is_finite() && self.spread > 0.0)
        {
            return Err(Error::Invalid(
                "inverse scaling has a negative or non-finite value".into(),
            ));
        }
        Ok(())
    }
}

/// A point `θ = (W, U)` of the inverse problem in the centred coordinates of a
/// [`Scaling`]: the objective it stands for is
///
/// `f_θ(X) = Σ_mu W_mu z_mu² + 2 U_mu z_mu = Σ_mu W_mu (z_mu − z*_mu)² + const`,
/// `z*_mu = −U_mu / W_mu`,
///
/// linear in θ. In the aggregations `Y` it is the squared objective
/// `Σ_mu W'_mu (Ŷ*_mu − Y_mu)²` with `W'_mu = W_mu / (c ŝ_mu)²` and
/// `Ŷ*_mu = ŝ_mu (1 − c U_mu / W_mu)` ([`Theta::allocation`]). `U = 0` targets the mean
/// demonstrated aggregation, as the CV formulas do.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Theta {
    /// W, M rows of U weights, each row on the simplex (≥ [`project::WEIGHT_FLOOR`]).
    pub weights: Vec<Vec<f64>>,
    /// U, M×U.
    pub shift: Vec<Vec<f64>>,
}

/// The squared allocation problem a point stands for, scaled so that its weights sum to
/// M: `weights = k·W'`, `target = Ŷ*`, and `f_θ(X) = objective(X)/k − offset` where
/// `objective` is the allocator's [`crate::allocate::Problem::objective`].
#[derive(Debug, Clone, PartialEq)]
pub struct AllocationTerms {
    /// Ŷ*, M×U.
    pub target: DMatrix<f64>,
    /// k·W', M×U (sums to M).
    pub weights: DMatrix<f64>,
    /// k.
    pub scale: f64,
    /// `Σ U²/W` over the active cells.
    pub offset: f64,
}

impl Theta {
    /// Uniform weights `1/U` and no shift: the no-preference point of the centred
    /// coordinates, where the learning starts.
    pub fn uniform(tasks: usize, traits: usize) -> Theta {
        Theta {
            weights: vec![vec![1.0 / traits as f64; traits]; tasks],
            shift: vec![vec![0.0; traits]; tasks],
        }
    }

    /// The point whose linear term ranks agents as linear per-agent scores do: a warm
    /// start from a per-agent classifier (score `Σ_u β_mu q_u` of an agent with traits `q`
    /// at task `m`, higher better; `scores` is β, M×U, in the traits' own units).
    ///
    /// The linear term of `f_θ` adds `2 U_mu q_u / (c ŝ_mu)` per agent at task `m`, so
    /// `U_mu = −λ β_mu c ŝ_mu / 2` makes minimising it maximise the total score, with one
    /// λ > 0 for every task so that tasks stay comparable. The box `|c U_mu| ≤ κ W_mu`
    /// needs `W_mu ≥ λ c² ŝ_mu |β_mu| / (2κ)`: λ is the largest for which those weights
    /// fit in every task's simplex (leaving each trait at least twice the floor), and the
    /// rest of a task's mass is spread evenly over its traits. The quadratic term left is
    /// then of relative size `c|z|/(2κ)` against the linear one: a wide box (κ ≫ 1) gives
    /// the classifier's placements. Cells with `ŝ = 0` get no shift.
    ///
    /// * Per-task constants (a classifier's biases) change nothing when the task sizes are
    ///   fixed, and are not taken.
    /// * With `every_agent_placed` (each agent at exactly one task), adding the same `v_u`
    ///   to every task's score changes nothing either; β is first centred by the
    ///   `ŝ`-weighted median over tasks of each trait, which minimises the weights the
    ///   linear term needs and so maximises λ.
    /// * Scores all zero (after centring) give [`Theta::uniform`].
    pub fn from_scores(
        scaling: &Scaling,
        scores: &[Vec<f64>],
        target_box: f64,
        every_agent_placed: bool,
    ) -> Result<Theta> {
        let (m_n, u_n) = scaling.shape();
        if scores.len() != m_n || scores.iter().any(|r| r.len() != u_n) {
            return Err(Error::Dimension(format!(
                "start scores are not {m_n}×{u_n} (tasks × traits)"
            )));
        }
        if scores.iter().flatten().any(|v| !v.is_finite()) {
            return Err(Error::Invalid("a start score is not finite".into()));
        }
        if !(target_box > 0.0 && target_box.is_finite()) {
            return Err(Error::Invalid(format!(
                "target box {target_box} is not finite and > 0"
            )));
        }
        let mut beta = scores.to_vec();
        if every_agent_placed {
            for u in 0..u_n {
                let column: Vec<(f64, f64)> =
                    (0..m_n).map(|m| (beta[m][u], scaling.mean[m][u])).collect();
                let v = weighted_median(column);
                beta.iter_mut().for_each(|row| row[u] -= v);
            }
        }
        let c = scaling.spread;
        // need[m][u]: the weight the linear term needs per unit λ.
        let need: Vec<Vec<f64>> = (0..m_n)
            .map(|m| {
                (0..u_n)
                    .map(|u| c * c * scaling.mean[m][u] * beta[m][u].abs() / (2.0 * target_box))
                    .collect()
            })
            .collect();
        let room = 1.0 - 2.0 * project::WEIGHT_FLOOR * u_n as f64;
        let lambda = need
            .iter()
            .map(|row| row.iter().sum::<f64>())
            .filter(|&t| t > 0.0)
            .map(|t| room / t)
            .fold(f64::INFINITY, f64::min);
        if !lambda.is_finite() {
            return Ok(Theta::uniform(m_n, u_n));
        }
        let mut theta = Theta::uniform(m_n, u_n);
        for m in 0..m_n {
            let used: f64 = need[m].iter().sum::<f64>() * lambda;
            let rest = (1.0 - used) / u_n as f64;
            for u in 0..u_n {
                theta.weights[m][u] = lambda * need[m][u] + rest;
                theta.shift[m][u] = -lambda * beta[m][u] * c * scaling.mean[m][u] / 2.0;
            }
        }
        theta.project(scaling, target_box);
        Ok(theta)
    }

    pub(crate) fn from_flat(w: &[f64], s: &[f64], traits: usize) -> Theta {
        Theta {
            weights: w.chunks_exact(traits).map(<[f64]>::to_vec).collect(),
            shift: s.chunks_exact(traits).map(<[f64]>::to_vec).collect(),
        }
    }

    pub(crate) fn flat(&self) -> (Vec<f64>, Vec<f64>) {
        (
            self.weights.iter().flatten().copied().collect(),
            self.shift.iter().flatten().copied().collect(),
        )
    }

    /// `f_θ` of features `z` (row-major).
    pub fn value(&self, z: &[f64]) -> f64 {
        let (w, s) = (self.weights.iter().flatten(), self.shift.iter().flatten());
        w.zip(s)
            .zip(z)
            .map(|((w, s), z)| w * z * z + 2.0 * s * z)
            .sum()
    }

    /// The allocation problem of this point under `scaling` (see [`AllocationTerms`]).
    pub fn allocation(&self, scaling: &Scaling) -> AllocationTerms {
        let (m_n, u_n) = scaling.shape();
        let c = scaling.spread;
        let mut target = DMatrix::zeros(m_n, u_n);
        let mut weights = DMatrix::zeros(m_n, u_n);
        let mut offset = 0.0;
        for m in 0..m_n {
            for u in 0..u_n {
                let s = scaling.mean[m][u];
                let (w, sh) = (self.weights[m][u], self.shift[m][u]);
                if s > 0.0 && w > 0.0 {
                    weights[(m, u)] = w / (c * s).powi(2);
                    target[(m, u)] = s * (1.0 - c * sh / w);
                    offset += sh * sh / w;
                } else {
                    target[(m, u)] = s;
                }
            }
        }
        let total = weights.sum();
        let scale = if total > 0.0 { m_n as f64 / total } else { 1.0 };
        weights *= scale;
        AllocationTerms {
            target,
            weights,
            scale,
            offset,
        }
    }

    /// Check shape, the simplex rows and the target box.
    pub fn validate(&self, scaling: &Scaling) -> Result<()> {
        let (m_n, u_n) = scaling.shape();
        let shaped =
            |rows: &Vec<Vec<f64>>| rows.len() == m_n && rows.iter().all(|r| r.len() == u_n);
        if !shaped(&self.weights) || !shaped(&self.shift) {
            return Err(Error::Dimension(format!("inverse θ is not {m_n}×{u_n}")));
        }
        for (m, row) in self.weights.iter().enumerate() {
            let sum: f64 = row.iter().sum();
            if row.iter().any(|w| !(w.is_finite() && *w >= 0.0)) || (sum - 1.0).abs() > 1e-6 {
                return Err(Error::Invalid(format!(
                    "inverse weights of task {m} are not on the simplex"
                )));
            }
        }
        if self.shift.iter().flatten().any(|v| !v.is_finite()) {
            return Err(Error::Invalid("inverse shift is not finite".into()));
        }
        Ok(())
    }

    /// Map onto the feasible set with target box κ = `target_box` ([`project::project`]).
    pub(crate) fn project(&mut self, scaling: &Scaling, target_box: f64) {
        let u_n = scaling.shape().1;
        let (mut w, mut s) = self.flat();
        let box_ = (scaling.spread, target_box);
        project::project(&mut w, &mut s, u_n, box_, &scaling.active());
        *self = Theta::from_flat(&w, &s, u_n);
    }
}

/// The median of values weighted by non-negative weights (the lower one on a tie; 0 when
/// every weight is 0).
fn weighted_median(mut column: Vec<(f64, f64)>) -> f64 {
    let total: f64 = column.iter().map(|&(_, w)| w).sum();
    if total <= 0.0 {
        return 0.0;
    }
    column.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut cum = 0.0;
    for &(v, w) in &column {
        cum += w;
        if cum >= total / 2.0 {
            return v;
        }
    }
    column.last().map_or(0.0, |&(v, _)| v)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scaling() -> Scaling {
        Scaling {
            mean: vec![vec![10.0, 0.0], vec![4.0, 2.0]],
            spread: 0.5,
        }
    }

    #[test]
    fn features_by_hand() {
        let sc = scaling();
        let y = DMatrix::from_row_slice(2, 2, &[12.0, 0.0, 3.0, 2.0]);
        let mut z = Vec::new();
        sc.features(&y, &mut z);
        // (12/10 − 1)/0.5 = 0.4; ŝ = 0 → 0; (3/4 − 1)/0.5 = −0.5; 0.
        assert_eq!(z.len(), 4);
        assert!((z[0] - 0.4).abs() < 1e-12 && z[1] == 0.0);
        assert!((z[2] + 0.5).abs() < 1e-12 && z[3].abs() < 1e-12);
    }

    #[test]
    fn allocation_terms_give_the_same_objective_up_to_a_constant() {
        let sc = scaling();
        let th = Theta {
            weights: vec![vec![0.7, 0.3], vec![0.4, 0.6]],
            shift: vec![vec![0.1, 0.0], vec![-0.2, 0.05]],
        };
        let t = th.allocation(&sc);
        // Ŷ*[0][0] = 10·(1 − 0.5·0.1/0.7); W'[0][0] = 0.7/(0.5·10)² = 0.028.
        assert!((t.target[(0, 0)] - 10.0 * (1.0 - 0.05 / 0.7)).abs() < 1e-12);
        let w00 = 0.7 / 25.0;
        assert!((t.weights[(0, 0)] / t.scale - w00).abs() < 1e-15);
        assert_eq!(t.weights[(0, 1)], 0.0, "ŝ = 0: no weight");
        assert!((t.weights.sum() - 2.0).abs() < 1e-12, "weights sum to M");
        // f_θ(z) = objective(Y)/k − offset for any Y.
        for y in [
            [12.0, 0.0, 3.0, 2.0],
            [0.0, 0.0, 9.0, 1.0],
            [10.0, 0.0, 4.0, 2.0],
        ] {
            let y = DMatrix::from_row_slice(2, 2, &y);
            let mut z = Vec::new();
            sc.features(&y, &mut z);
            let f = th.value(&z);
            let obj: f64 = (0..2)
                .flat_map(|m| (0..2).map(move |u| (m, u)))
                .map(|(m, u)| t.weights[(m, u)] * (t.target[(m, u)] - y[(m, u)]).powi(2))
                .sum();
            assert!((obj / t.scale - t.offset - f).abs() < 1e-12, "{f} vs {obj}");
        }
    }

    #[test]
    fn scores_map_to_a_linear_term_in_the_box() {
        let sc = scaling();
        // Traits: cell (0, 1) is inactive (ŝ = 0).
        let beta = vec![vec![2.0, 5.0], vec![-1.0, 3.0]];
        let th = Theta::from_scores(&sc, &beta, 10.0, false).unwrap();
        th.validate(&sc).unwrap();
        let c = sc.spread;
        // Per-agent linear coefficient 2U/(cŝ) = −λβ with one λ > 0 on the active cells.
        let lambda = -2.0 * th.shift[0][0] / (c * 10.0) / 2.0;
        assert!(lambda > 0.0);
        for (m, u) in [(1, 0), (1, 1)] {
            let per_agent = 2.0 * th.shift[m][u] / (c * sc.mean[m][u]);
            assert!((per_agent + lambda * beta[m][u]).abs() < 1e-12, "{m},{u}");
        }
        assert_eq!(th.shift[0][1], 0.0, "an inactive cell gets no shift");
        for m in 0..2 {
            for u in 0..2 {
                assert!(c * th.shift[m][u].abs() <= 10.0 * th.weights[m][u] + 1e-12);
            }
        }
        // λ is the largest that fits: the tighter task's linear weights take its room.
        // need per λ: task 0: c²·10·2/(2·10) = 0.25; task 1: c²(4·1 + 2·3)/20 = 0.125.
        assert!((lambda - (1.0 - 4e-6) / 0.25).abs() < 1e-9, "{lambda}");
    }

    #[test]
    fn centring_by_the_weighted_median_when_every_agent_is_placed() {
        assert_eq!(
            weighted_median(vec![(3.0, 1.0), (1.0, 1.0), (2.0, 5.0)]),
            2.0
        );
        assert_eq!(weighted_median(vec![(3.0, 1.0), (1.0, 1.0)]), 1.0);
        assert_eq!(weighted_median(vec![(3.0, 0.0)]), 0.0);
        let sc = Scaling {
            mean: vec![vec![1.0], vec![3.0]],
            spread: 1.0,
        };
        // Median of (4 weight 1, 6 weight 3) is 6: the centred scores are (−2, 0).
        let th = Theta::from_scores(&sc, &[vec![4.0], vec![6.0]], 1.0, true).unwrap();
        assert!(th.shift[0][0] > 0.0 && th.shift[1][0] == 0.0);
        // Equal scores everywhere are no preference at all.
        let flat = Theta::from_scores(&sc, &[vec![4.0], vec![4.0]], 1.0, true).unwrap();
        assert_eq!(flat, Theta::uniform(2, 1));
        assert!(Theta::from_scores(&sc, &[vec![4.0]], 1.0, true).is_err());
        assert!(Theta::from_scores(&sc, &[vec![f64::NAN], vec![1.0]], 1.0, true).is_err());
        assert!(Theta::from_scores(&sc, &[vec![1.0], vec![1.0]], 0.0, true).is_err());
    }

    /// Four agents into two tasks of two each, every agent placed: with a wide box the
    /// minimiser of `f_θ` is the placement of highest total score, found by enumeration.
    #[test]
    fn a_wide_box_places_agents_as_the_scores_do() {
        let q = DMatrix::from_row_slice(4, 2, &[0.9, 0.1, 0.2, 0.8, 0.6, 0.5, 0.3, 0.4]);
        let sc = Scaling {
            mean: vec![vec![0.8, 0.9], vec![1.2, 0.7]],
            spread: 0.4,
        };
        let beta = vec![vec![1.0, -2.0], vec![-0.5, 1.5]];
        let th = Theta::from_scores(&sc, &beta, 1e4, true).unwrap();
        let score = |a: usize, m: usize| beta[m][0] * q[(a, 0)] + beta[m][1] * q[(a, 1)];
        let placements: Vec<[usize; 4]> = (0..16u32)
            .map(|b| std::array::from_fn(|a| ((b >> a) & 1) as usize))
            .filter(|p: &[usize; 4]| p.iter().sum::<usize>() == 2)
            .collect();
        assert_eq!(placements.len(), 6);
        let total = |p: &[usize; 4]| (0..4).map(|a| score(a, p[a])).sum::<f64>();
        let f = |p: &[usize; 4]| {
            let x = DMatrix::from_fn(2, 4, |m, a| (p[a] == m) as u8 as f64);
            let mut z = Vec::new();
            sc.features(&(x * &q), &mut z);
            th.value(&z)
        };
        let by_score = placements
            .iter()
            .max_by(|a, b| total(a).total_cmp(&total(b)))
            .unwrap();
        let by_f = placements
            .iter()
            .min_by(|a, b| f(a).total_cmp(&f(b)))
            .unwrap();
        assert_eq!(by_score, by_f);
        // And f orders every placement as the total score does.
        for a in &placements {
            for b in &placements {
                if total(a) > total(b) + 1e-9 {
                    assert!(f(a) < f(b), "{a:?} {b:?}");
                }
            }
        }
    }

    #[test]
    fn spread_is_the_rms_of_the_cvs() {
        let st = Statistics {
            demonstrations: 2,
            y_star: vec![vec![2.0, 0.0, 5.0]],
            cv_obs: vec![vec![Some(0.3), None, Some(0.4)]],
            cv_div: vec![Some(1.0); 3],
        };
        let sc = Scaling::from_statistics(&st).unwrap();
        // Cells with ŝ > 0: 0.3² and 0.4² → sqrt(0.125).
        assert!((sc.spread - 0.125f64.sqrt()).abs() < 1e-15);
        let flat = Statistics {
            cv_obs: vec![vec![Some(0.0), None, Some(0.0)]],
            ..st.clone()
        };
        assert_eq!(Scaling::from_statistics(&flat).unwrap().spread, 1.0);
        let zero = Statistics {
            y_star: vec![vec![0.0; 3]],
            ..st
        };
        assert!(Scaling::from_statistics(&zero).is_err());
    }
}
