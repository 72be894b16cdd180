//! Per-player classifiers, the strongest simple baselines of the FIFA study: score each
//! player for each position by a linear rule learned from the training line-ups' players,
//! then place the line-up's players under its position sizes so that the total score is
//! highest.
//!
//! * [`Lda`]: linear discriminant analysis. Class means `μ_k`, the pooled within-class
//!   covariance `Σ = Σ_i (x_i − μ_{y_i})(x_i − μ_{y_i})ᵀ / (N − K)` with a ridge of
//!   `1e-6 · tr(Σ)/D` on its diagonal (a trait constant over the players makes `Σ`
//!   singular), and the score `δ_k(x) = xᵀΣ⁻¹μ_k − ½ μ_kᵀΣ⁻¹μ_k`. The class priors are
//!   left out: under fixed position sizes they add the same constant to every placement.
//! * [`Softmax`]: multinomial logistic regression. Scores `B x̃` with `x̃ = (x, 1)` and
//!   `B` (K×(D+1)) minimising `Σ_i −log softmax(B x̃_i)_{y_i} + (λ/2)‖B_w‖² + (ε/2)‖B_b‖²`
//!   (`B_w` the trait weights, `B_b` the biases, `ε = 1e-6` so that the softmax's
//!   invariance to a common shift leaves the optimum unique), by Newton's method with
//!   backtracking on that objective; the score of a position is its log-probability.
//! * [`place`]: the placement of maximum total score under the sizes, solved exactly by
//!   muster's own allocator: with each player a species of one agent whose traits are
//!   the unit vector of his index (`Q = I`), weights 1 and target `Ŷ*_kp = (1 − l_kp)/2`,
//!   the squared objective of task k is `Σ_p (Ŷ*_kp − x_kp)² = const + Σ_p l_kp x_kp` for
//!   binary x (`x² = x`), so the allocator minimises the linear cost `l_kp = min_k' s_k'p −
//!   s_kp` (the per-player shift changes nothing when every player is placed once, and
//!   keeps the targets ≥ ½).
//!
//! Conventions: features are rows of an N×D matrix (the study's normalised traits),
//! labels are class indices `0..K`; scores are K-vectors, higher better.

use muster::allocate::{allocate_team, AllocationOptions, Team};
use muster::error::{Error, Result};
use nalgebra::{DMatrix, DVector};

/// A per-player linear classifier: a score per class for a feature row.
pub trait Scorer {
    /// The K class scores of feature row `x` (length D), higher better.
    fn scores(&self, x: &[f64]) -> Vec<f64>;
}

fn check(x: &DMatrix<f64>, labels: &[usize], k: usize) -> Result<()> {
    if x.nrows() != labels.len() || x.nrows() == 0 {
        return Err(Error::Invalid(format!(
            "{} feature rows and {} labels (need as many, at least one)",
            x.nrows(),
            labels.len()
        )));
    }
    if let Some(&y) = labels.iter().find(|&&y| y >= k) {
        return Err(Error::Invalid(format!("label {y} is out of 0..{k}")));
    }
    if x.iter().any(|v| !v.is_finite()) {
        return Err(Error::Invalid("a feature is not finite".into()));
    }
    Ok(())
}

/// Linear discriminant analysis (see the module documentation).
#[derive(Debug, Clone)]
pub struct Lda {
    /// `Σ⁻¹μ_k` per class (K×D).
    pub directions: DMatrix<f64>,
    /// `−½ μ_kᵀΣ⁻¹μ_k` per class.
    pub offsets: Vec<f64>,
}

impl Lda {
    /// Fit on rows `x` (N×D) of classes `labels` (each in `0..k`, every class present).
    pub fn fit(x: &DMatrix<f64>, labels: &[usize], k: usize) -> Result<Lda> {
        check(x, labels, k)?;
        let (n, d) = x.shape();
        let mut means = DMatrix::zeros(k, d);
        let mut counts = vec![0usize; k];
        for (i, &y) in labels.iter().enumerate() {
            counts[y] += 1;
            for j in 0..d {
                means[(y, j)] += x[(i, j)];
            }
        }
        if let Some(c) = counts.iter().position(|&c| c == 0) {
            return Err(Error::Invalid(format!("class {c} has no training rows")));
        }
        for (c, &count) in counts.iter().enumerate() {
            for j in 0..d {
                means[(c, j)] /= count as f64;
            }
        }
        let mut cov = DMatrix::zeros(d, d);
        for (i, &y) in labels.iter().enumerate() {
            let r = DVector::from_fn(d, |j, _| x[(i, j)] - means[(y, j)]);
            cov.ger(1.0, &r, &r, 1.0);
        }
        cov /= (n.saturating_sub(k)).max(1) as f64;
        let ridge = 1e-6 * (cov.trace() / d as f64).max(1e-12);
        for j in 0..d {
            cov[(j, j)] += ridge;
        }
        let chol = cov.cholesky().ok_or_else(|| {
            Error::Invalid("the pooled covariance is not positive definite".into())
        })?;
        let directions = chol.solve(&means.transpose()).transpose();
        let offsets = (0..k)
            .map(|c| -0.5 * directions.row(c).dot(&means.row(c)))
            .collect();
        Ok(Lda {
            directions,
            offsets,
        })
    }
}

impl Scorer for Lda {
    fn scores(&self, x: &[f64]) -> Vec<f64> {
        (0..self.offsets.len())
            .map(|c| {
                let row = self.directions.row(c);
                row.iter().zip(x).map(|(a, b)| a * b).sum::<f64>() + self.offsets[c]
            })
            .collect()
    }
}

/// Multinomial logistic regression (see the module documentation).
#[derive(Debug, Clone)]
pub struct Softmax {
    /// `B`, K×(D+1): the trait weights, then the bias.
    pub coefficients: DMatrix<f64>,
    /// Newton iterations taken.
    pub iterations: usize,
}

/// The ridge on the biases of [`Softmax`].
const BIAS_RIDGE: f64 = 1e-6;

impl Softmax {
    /// Fit on rows `x` (N×D) of classes `labels` (each in `0..k`) with ridge `lambda` on
    /// the trait weights.
    pub fn fit(x: &DMatrix<f64>, labels: &[usize], k: usize, lambda: f64) -> Result<Softmax> {
        check(x, labels, k)?;
        if !(lambda >= 0.0 && lambda.is_finite()) {
            return Err(Error::Invalid(format!("ridge {lambda} is not ≥ 0")));
        }
        let d = x.ncols();
        let dd = d + 1;
        let ridge = |j: usize| if j < d { lambda } else { BIAS_RIDGE };
        let n = x.nrows();
        // X̃ = (X, 1), N×(D+1); Y one-hot, N×K.
        let xt = DMatrix::from_fn(n, dd, |i, j| if j < d { x[(i, j)] } else { 1.0 });
        let y = DMatrix::from_fn(n, k, |i, c| (labels[i] == c) as u8 as f64);
        // The objective at B (K×(D+1)).
        let objective = |b: &DMatrix<f64>| -> f64 {
            let z = &xt * b.transpose();
            let fit: f64 = (0..n)
                .map(|i| {
                    let r: Vec<f64> = z.row(i).iter().copied().collect();
                    log_sum_exp(&r) - r[labels[i]]
                })
                .sum();
            let penalty: f64 = (0..dd)
                .map(|j| 0.5 * ridge(j) * b.column(j).norm_squared())
                .sum();
            fit + penalty
        };
        let probabilities = |b: &DMatrix<f64>| -> DMatrix<f64> {
            let mut z = &xt * b.transpose(); // N×K
            for mut r in z.row_iter_mut() {
                let v: Vec<f64> = r.iter().copied().collect();
                let p = softmax(&v);
                r.iter_mut().zip(p).for_each(|(a, b)| *a = b);
            }
            z
        };
        let mut b = DMatrix::zeros(k, dd);
        let mut f = objective(&b);
        let mut iterations = 0;
        for _ in 0..100 {
            iterations += 1;
            let p = probabilities(&b);
            // Gradient (P − Y)ᵀX̃ + ridge, flattened class-major.
            let gm = (&p - &y).transpose() * &xt;
            let g = DVector::from_fn(k * dd, |t, _| {
                gm[(t / dd, t % dd)] + ridge(t % dd) * b[(t / dd, t % dd)]
            });
            // Hessian blocks X̃ᵀ diag(p_c(δ_ce − p_e)) X̃.
            let mut h = DMatrix::zeros(k * dd, k * dd);
            for c in 0..k {
                for e in c..k {
                    let w = DVector::from_fn(n, |i, _| {
                        if c == e {
                            p[(i, c)] * (1.0 - p[(i, c)])
                        } else {
                            -p[(i, c)] * p[(i, e)]
                        }
                    });
                    let mut scaled = xt.clone();
                    for (i, mut r) in scaled.row_iter_mut().enumerate() {
                        r *= w[i];
                    }
                    let block = xt.transpose() * scaled;
                    h.view_mut((c * dd, e * dd), (dd, dd)).copy_from(&block);
                    if e != c {
                        h.view_mut((e * dd, c * dd), (dd, dd))
                            .copy_from(&block.transpose());
                    }
                }
            }
            for t in 0..k * dd {
                h[(t, t)] += ridge(t % dd);
            }
            let step = h
                .cholesky()
                .ok_or_else(|| {
                    Error::Invalid("the logistic Hessian is not positive definite".into())
                })?
                .solve(&g);
            let decrement = g.dot(&step);
            if decrement < 1e-12 * (1.0 + f.abs()) {
                break;
            }
            let step = DMatrix::from_row_slice(k, dd, step.as_slice());
            // Backtracking (Armijo) on the objective.
            let mut t = 1.0;
            loop {
                let trial = &b - t * &step;
                let ft = objective(&trial);
                if ft <= f - 0.25 * t * decrement || t < 1e-10 {
                    b = trial;
                    f = ft;
                    break;
                }
                t *= 0.5;
            }
        }
        Ok(Softmax {
            coefficients: b,
            iterations,
        })
    }
}

impl Scorer for Softmax {
    fn scores(&self, x: &[f64]) -> Vec<f64> {
        let (k, dd) = self.coefficients.shape();
        let z: Vec<f64> = (0..k)
            .map(|c| {
                let r = self.coefficients.row(c);
                r.iter()
                    .take(dd - 1)
                    .zip(x)
                    .map(|(a, b)| a * b)
                    .sum::<f64>()
                    + r[dd - 1]
            })
            .collect();
        let lse = log_sum_exp(&z);
        z.iter().map(|v| v - lse).collect()
    }
}

fn log_sum_exp(z: &[f64]) -> f64 {
    let top = z.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    top + z.iter().map(|v| (v - top).exp()).sum::<f64>().ln()
}

fn softmax(z: &[f64]) -> Vec<f64> {
    let lse = log_sum_exp(z);
    z.iter().map(|v| (v - lse).exp()).collect()
}

/// The placement of highest total score: `scores[p][k]` is player p's score for position
/// k, `sizes[k]` the players position k takes (summing to the players). Returns each
/// player's position, solved exactly by the allocator (see the module documentation).
pub fn place(scores: &[Vec<f64>], sizes: &[usize]) -> Result<Vec<usize>> {
    let (p_n, k_n) = (scores.len(), sizes.len());
    if sizes.iter().sum::<usize>() != p_n || scores.iter().any(|s| s.len() != k_n) {
        return Err(Error::Invalid(format!(
            "{p_n} players with scores for {:?} positions, sizes {sizes:?}",
            scores.iter().map(Vec::len).collect::<Vec<_>>()
        )));
    }
    if scores.iter().flatten().any(|v| !v.is_finite()) {
        return Err(Error::Invalid("a score is not finite".into()));
    }
    let team = Team::new(DMatrix::identity(p_n, p_n), vec![1; p_n])?;
    let y_star = DMatrix::from_fn(k_n, p_n, |k, p| {
        let low = scores[p].iter().cloned().fold(f64::INFINITY, f64::min);
        (1.0 - (low - scores[p][k])) / 2.0
    });
    let weights = DMatrix::from_element(k_n, p_n, 1.0);
    let opts = AllocationOptions::new()
        .assign_all(true)
        .task_size(sizes.iter().map(|&n| (n as u32, n as u32)).collect())
        .time_limit(std::time::Duration::from_secs(10));
    let a = allocate_team(&team, &y_star, &weights, &opts)?;
    if !a.optimal {
        return Err(Error::Invalid(
            "the placement was not proven optimal within 10 s".into(),
        ));
    }
    (0..p_n)
        .map(|p| {
            (0..k_n)
                .find(|&k| a.x[(k, p)] == 1)
                .ok_or_else(|| Error::Invalid(format!("player {p} was not placed")))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    /// Every placement of `sizes` by enumeration: the best total score.
    fn best_by_enumeration(scores: &[Vec<f64>], sizes: &[usize]) -> f64 {
        fn go(p: usize, left: &mut Vec<usize>, scores: &[Vec<f64>], acc: f64, best: &mut f64) {
            if p == scores.len() {
                *best = best.max(acc);
                return;
            }
            for k in 0..left.len() {
                if left[k] > 0 {
                    left[k] -= 1;
                    go(p + 1, left, scores, acc + scores[p][k], best);
                    left[k] += 1;
                }
            }
        }
        let mut best = f64::NEG_INFINITY;
        go(0, &mut sizes.to_vec(), scores, 0.0, &mut best);
        best
    }

    #[test]
    fn the_allocator_places_players_as_enumeration_does() {
        let mut rng = StdRng::seed_from_u64(3);
        for _ in 0..20 {
            let sizes = [1, 4, 4, 2];
            let scores: Vec<Vec<f64>> = (0..11)
                .map(|_| (0..4).map(|_| rng.random_range(-5.0..5.0)).collect())
                .collect();
            let placed = place(&scores, &sizes).unwrap();
            let mut count = [0; 4];
            for &k in &placed {
                count[k] += 1;
            }
            assert_eq!(count, sizes);
            let total: f64 = placed.iter().enumerate().map(|(p, &k)| scores[p][k]).sum();
            let best = best_by_enumeration(&scores, &sizes);
            assert!(
                (total - best).abs() <= 1e-9 * (1.0 + best.abs()),
                "{total} vs {best}"
            );
        }
        assert!(place(&[vec![1.0, 2.0]], &[1, 1]).is_err());
    }

    /// Two classes, two rows x = +1 (class 0) and x = −1 (class 1), ridge λ: by symmetry
    /// the optimum has weights (w, −w) and biases 0, and minimising
    /// `2 log(1 + e^{−2w}) + λ w²` gives `w = 2σ(−2w)/λ`, solved here by bisection.
    #[test]
    fn logistic_regression_matches_the_symmetric_optimum_by_hand() {
        let x = DMatrix::from_row_slice(2, 1, &[1.0, -1.0]);
        let lambda = 0.5;
        let fit = Softmax::fit(&x, &[0, 1], 2, lambda).unwrap();
        let sigma = |v: f64| 1.0 / (1.0 + (-v).exp());
        let (mut lo, mut hi) = (0.0, 10.0);
        for _ in 0..200 {
            let w = 0.5 * (lo + hi);
            if w - 2.0 * sigma(-2.0 * w) / lambda < 0.0 {
                lo = w;
            } else {
                hi = w;
            }
        }
        let w = 0.5 * (lo + hi);
        let b = &fit.coefficients;
        assert!((b[(0, 0)] - w).abs() < 1e-6, "{} vs {w}", b[(0, 0)]);
        assert!((b[(1, 0)] + w).abs() < 1e-6);
        assert!(b[(0, 1)].abs() < 1e-6 && b[(1, 1)].abs() < 1e-6);
        // Log-probabilities: class 0 more likely at x = 1.
        let s = fit.scores(&[1.0]);
        assert!(s[0] > s[1]);
        assert!(((s[0].exp() + s[1].exp()) - 1.0).abs() < 1e-12);
    }

    /// Hand-made LDA: two classes in 2-D, means (0, 0) and (2, 0), within-class deviations
    /// (±1, 0) and (0, ±1) in each: the pooled covariance is diag(4, 4)/(N − K) = (2/3)·I
    /// (plus the ridge), so `Σ⁻¹μ_1 = (3, 0)` and the boundary is x = 1.
    #[test]
    fn lda_matches_means_and_pooled_covariance_by_hand() {
        let rows = [
            [1.0, 0.0],
            [-1.0, 0.0],
            [0.0, 1.0],
            [0.0, -1.0],
            [3.0, 0.0],
            [1.0, 0.0],
            [2.0, 1.0],
            [2.0, -1.0],
        ];
        let x = DMatrix::from_fn(8, 2, |i, j| rows[i][j]);
        let labels = [0, 0, 0, 0, 1, 1, 1, 1];
        let fit = Lda::fit(&x, &labels, 2).unwrap();
        // Within-class scatter: per class diag(2, 2); pooled over N − K = 6: diag(2/3, 2/3).
        let s = 2.0 * 2.0 / 6.0;
        let ridge = 1e-6 * s;
        let inv = 1.0 / (s + ridge);
        // Σ⁻¹μ_0 = 0; Σ⁻¹μ_1 = (2·inv, 0); offsets 0 and −½·2·2·inv.
        assert!(fit.directions[(0, 0)].abs() < 1e-12 && fit.directions[(0, 1)].abs() < 1e-12);
        assert!((fit.directions[(1, 0)] - 2.0 * inv).abs() < 1e-9);
        assert!(fit.directions[(1, 1)].abs() < 1e-12);
        assert!(fit.offsets[0].abs() < 1e-12);
        assert!((fit.offsets[1] + 2.0 * inv).abs() < 1e-9);
        // The midpoint x = 1 is the boundary.
        let mid = fit.scores(&[1.0, 0.3]);
        assert!((mid[0] - mid[1]).abs() < 1e-9);
        assert!(
            Lda::fit(&x, &[0, 0, 0, 0, 0, 0, 0, 0], 2).is_err(),
            "an empty class"
        );
    }
}
