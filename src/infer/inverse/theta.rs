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
