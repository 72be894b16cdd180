//! One task's Hessian `H_m = Q diag(W_m) Qᵀ` (S×S), held in the cheaper of two forms.
//!
//! * **Dense**: the S×S matrix, row-major. Products cost S², entries O(1). Used when S is
//!   small next to U (`S ≤ 2U`) and the M dense matrices fit in [`DENSE_MAX_ENTRIES`].
//! * **Low rank**: `Q` (S×U, shared by every task) and the task's weights `W_m`. Products
//!   `Hx = Q (W_m ∘ Qᵀx)` cost 2·S·U, an entry `H_ij = Σ_u W_mu Q_iu Q_ju` costs U, and the
//!   diagonal is kept. At fleet scale (S = 1000, U = 60, M = 20) the dense form would take
//!   160 MB and 1.2·10⁹ multiply-adds to build; this one takes the 480 kB of Q.
//!
//! Both forms give the same values up to rounding, which the tests check.

use std::sync::Arc;

/// Most entries (M·S²) that the dense form may hold in total: 4 Mi (32 MiB).
pub const DENSE_MAX_ENTRIES: usize = 1 << 22;

/// Whether a problem of `m_n` tasks, `s_n` species and `u_n` traits keeps dense Hessians.
pub fn use_dense(m_n: usize, s_n: usize, u_n: usize) -> bool {
    s_n <= 2 * u_n.max(1) && m_n.saturating_mul(s_n).saturating_mul(s_n) <= DENSE_MAX_ENTRIES
}

/// `H_m = Q diag(W_m) Qᵀ` of every task, in the form asked for: `q` row-major S×U,
/// `weights` row-major M×U.
pub fn of_tasks(
    q: &Arc<[f64]>,
    s_n: usize,
    u_n: usize,
    weights: &[f64],
    dense: bool,
) -> Vec<TaskHessian> {
    let gram = (!dense).then(|| gram(q, s_n, u_n));
    weights
        .chunks(u_n.max(1))
        .map(|w| match &gram {
            None => TaskHessian::dense(q, s_n, u_n, w),
            Some(g) => TaskHessian::low_rank(q, g, s_n, u_n, w),
        })
        .collect()
}

/// `H_m` of one task (see the module doc).
#[derive(Debug, Clone)]
pub enum TaskHessian {
    /// Row-major S×S.
    Dense {
        /// Species S.
        s_n: usize,
        /// Entries, `h[i·S + j]`.
        h: Vec<f64>,
    },
    /// `Q diag(w) Qᵀ`.
    LowRank {
        /// Species S.
        s_n: usize,
        /// Traits U.
        u_n: usize,
        /// Q row-major S×U (shared by the tasks of a problem).
        q: Arc<[f64]>,
        /// The task's weights, U.
        w: Vec<f64>,
        /// `H_ss`, S.
        diag: Vec<f64>,
        /// `QᵀQ` row-major U×U (shared), for the largest eigenvalue.
        gram: Arc<[f64]>,
    },
}

/// `QᵀQ` (U×U, row-major) of `q` (row-major S×U).
pub fn gram(q: &[f64], s_n: usize, u_n: usize) -> Arc<[f64]> {
    let mut g = vec![0.0; u_n * u_n];
    for i in 0..s_n {
        let qi = &q[i * u_n..(i + 1) * u_n];
        for (a, &qa) in qi.iter().enumerate() {
            if qa == 0.0 {
                continue;
            }
            for (b, &qb) in qi.iter().enumerate() {
                g[a * u_n + b] += qa * qb;
            }
        }
    }
    Arc::from(g)
}

/// λmax of a symmetric positive semidefinite `n×n` operator by 60 steps of power
/// iteration from the uniform vector (an estimate from below; callers add a margin).
fn power_iteration(n: usize, apply: impl Fn(&[f64]) -> Vec<f64>) -> f64 {
    let mut v = vec![1.0 / (n as f64).sqrt(); n];
    let mut lam = 0.0;
    for _ in 0..60 {
        let w = apply(&v);
        let norm = w.iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm == 0.0 {
            break;
        }
        lam = norm;
        v = w.into_iter().map(|x| x / norm).collect();
    }
    lam
}

impl TaskHessian {
    /// The dense `Q diag(w) Qᵀ` of `q` (row-major S×U).
    pub fn dense(q: &[f64], s_n: usize, u_n: usize, w: &[f64]) -> TaskHessian {
        let mut h = vec![0.0; s_n * s_n];
        for u in 0..u_n {
            let wu = w[u];
            if wu == 0.0 {
                continue;
            }
            for i in 0..s_n {
                let wqi = wu * q[i * u_n + u];
                if wqi == 0.0 {
                    continue;
                }
                let row = &mut h[i * s_n..(i + 1) * s_n];
                for (j, hij) in row.iter_mut().enumerate() {
                    *hij += wqi * q[j * u_n + u];
                }
            }
        }
        TaskHessian::Dense { s_n, h }
    }

    /// The low-rank `Q diag(w) Qᵀ` of `q` (row-major S×U, shared) with `gram = QᵀQ`.
    pub fn low_rank(
        q: &Arc<[f64]>,
        gram: &Arc<[f64]>,
        s_n: usize,
        u_n: usize,
        w: &[f64],
    ) -> TaskHessian {
        let diag = (0..s_n)
            .map(|i| {
                let qi = &q[i * u_n..(i + 1) * u_n];
                qi.iter().zip(w).map(|(a, b)| a * a * b).sum()
            })
            .collect();
        TaskHessian::LowRank {
            s_n,
            u_n,
            q: Arc::clone(q),
            w: w.to_vec(),
            diag,
            gram: Arc::clone(gram),
        }
    }

    /// An estimate of `λmax(H)` from below (power iteration): on H itself when dense, on
    /// the U×U matrix `W½ QᵀQ W½`, which has the same non-zero eigenvalues, when low rank.
    pub fn lambda_max(&self) -> f64 {
        match self {
            TaskHessian::Dense { s_n, .. } => power_iteration(*s_n, |v| self.matvec(v)),
            TaskHessian::LowRank { u_n, w, gram, .. } => {
                let sw: Vec<f64> = w.iter().map(|v| v.max(0.0).sqrt()).collect();
                power_iteration(*u_n, |v| {
                    (0..*u_n)
                        .map(|a| {
                            let row = &gram[a * u_n..(a + 1) * u_n];
                            sw[a]
                                * row
                                    .iter()
                                    .zip(v)
                                    .zip(&sw)
                                    .map(|((g, x), s)| g * x * s)
                                    .sum::<f64>()
                        })
                        .collect()
                })
            }
        }
    }

    /// Species S.
    pub fn size(&self) -> usize {
        match self {
            TaskHessian::Dense { s_n, .. } | TaskHessian::LowRank { s_n, .. } => *s_n,
        }
    }

    /// Whether the dense form is held.
    pub fn is_dense(&self) -> bool {
        matches!(self, TaskHessian::Dense { .. })
    }

    /// `H_ss`.
    #[inline]
    pub fn diag(&self, s: usize) -> f64 {
        match self {
            TaskHessian::Dense { s_n, h } => h[s * s_n + s],
            TaskHessian::LowRank { diag, .. } => diag[s],
        }
    }

    /// `H_ij`.
    #[inline]
    pub fn entry(&self, i: usize, j: usize) -> f64 {
        match self {
            TaskHessian::Dense { s_n, h } => h[i * s_n + j],
            TaskHessian::LowRank { u_n, q, w, .. } => {
                let (qi, qj) = (&q[i * u_n..(i + 1) * u_n], &q[j * u_n..(j + 1) * u_n]);
                qi.iter().zip(qj).zip(w).map(|((a, b), c)| a * b * c).sum()
            }
        }
    }

    /// `out += δ · H[:, s]` (H is symmetric, so this is row s).
    pub fn add_col(&self, s: usize, delta: f64, out: &mut [f64]) {
        match self {
            TaskHessian::Dense { s_n, h } => {
                for (o, &c) in out.iter_mut().zip(&h[s * s_n..(s + 1) * s_n]) {
                    *o += delta * c;
                }
            }
            TaskHessian::LowRank { s_n, u_n, q, w, .. } => {
                let qs = &q[s * u_n..(s + 1) * u_n];
                let wq: Vec<f64> = qs.iter().zip(w).map(|(a, b)| delta * a * b).collect();
                for (i, o) in out.iter_mut().enumerate().take(*s_n) {
                    let qi = &q[i * u_n..(i + 1) * u_n];
                    *o += qi.iter().zip(&wq).map(|(a, b)| a * b).sum::<f64>();
                }
            }
        }
    }

    /// `Hx`.
    pub fn matvec(&self, x: &[f64]) -> Vec<f64> {
        match self {
            TaskHessian::Dense { s_n, h } => (0..*s_n)
                .map(|i| {
                    let row = &h[i * s_n..(i + 1) * s_n];
                    row.iter().zip(x).map(|(a, b)| a * b).sum()
                })
                .collect(),
            TaskHessian::LowRank { s_n, u_n, q, w, .. } => {
                // t = W ∘ (Qᵀx), then Qt.
                let mut t = vec![0.0; *u_n];
                for (i, &xi) in x.iter().enumerate().take(*s_n) {
                    if xi != 0.0 {
                        let qi = &q[i * u_n..(i + 1) * u_n];
                        for (tu, &qiu) in t.iter_mut().zip(qi) {
                            *tu += qiu * xi;
                        }
                    }
                }
                for (tu, wu) in t.iter_mut().zip(w) {
                    *tu *= wu;
                }
                (0..*s_n)
                    .map(|i| {
                        let qi = &q[i * u_n..(i + 1) * u_n];
                        qi.iter().zip(&t).map(|(a, b)| a * b).sum()
                    })
                    .collect()
            }
        }
    }

    /// Whether every entry is ≥ 0 (always so for `Q ≥ 0`, `W ≥ 0`; checked for the dense
    /// form).
    pub fn nonneg(&self) -> bool {
        match self {
            TaskHessian::Dense { h, .. } => h.iter().all(|&v| v >= 0.0),
            TaskHessian::LowRank { q, w, .. } => {
                q.iter().all(|&v| v >= 0.0) && w.iter().all(|&v| v >= 0.0)
            }
        }
    }

    /// An upper bound on `λmax(H)` that is cheap to compute: the largest absolute row sum
    /// (Gershgorin) for the dense form, the trace for the low-rank one (H is positive
    /// semidefinite, so its eigenvalues sum to the trace).
    pub fn eigen_cap(&self) -> f64 {
        match self {
            TaskHessian::Dense { s_n, h } => (0..*s_n)
                .map(|i| {
                    h[i * s_n..(i + 1) * s_n]
                        .iter()
                        .map(|v| v.abs())
                        .sum::<f64>()
                })
                .fold(0.0, f64::max),
            TaskHessian::LowRank { diag, .. } => diag.iter().sum(),
        }
    }

    /// Whether any entry is not finite (an overflowing objective).
    pub fn overflows(&self) -> bool {
        match self {
            TaskHessian::Dense { h, .. } => h.iter().any(|v| !v.is_finite()),
            TaskHessian::LowRank { diag, .. } => diag.iter().any(|v| !v.is_finite()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_forms_agree_with_a_hand_computed_hessian() {
        // Q = [[1, 2], [3, 0], [0, 1]], w = [2, 1]:
        // H = Q diag(w) Qᵀ = [[2+4, 6+0, 0+2], [6, 18, 0], [2, 0, 1]].
        let q: Arc<[f64]> = Arc::from(vec![1.0, 2.0, 3.0, 0.0, 0.0, 1.0]);
        let w = [2.0, 1.0];
        let want = [[6.0, 6.0, 2.0], [6.0, 18.0, 0.0], [2.0, 0.0, 1.0]];
        let x = [1.0, -2.0, 3.0];
        let g = gram(&q, 3, 2);
        for dense in [true, false] {
            let h = if dense {
                TaskHessian::dense(&q, 3, 2, &w)
            } else {
                TaskHessian::low_rank(&q, &g, 3, 2, &w)
            };
            assert_eq!(h.is_dense(), dense);
            for i in 0..3 {
                assert_eq!(h.diag(i), want[i][i]);
                for j in 0..3 {
                    assert_eq!(h.entry(i, j), want[i][j]);
                }
            }
            let hx = h.matvec(&x);
            for i in 0..3 {
                let e: f64 = (0..3).map(|j| want[i][j] * x[j]).sum();
                assert!((hx[i] - e).abs() < 1e-12, "{dense} {i}");
            }
            let mut out = vec![1.0; 3];
            h.add_col(1, 0.5, &mut out);
            assert_eq!(out, vec![4.0, 10.0, 1.0]);
            assert!(h.nonneg());
            // λmax ≥ the largest diagonal entry (18); both caps (row sum 24, trace 25) are
            // above it, and both estimates agree.
            let lam = h.lambda_max();
            assert!((18.0..=24.0).contains(&lam), "{lam}");
            assert!(h.eigen_cap() >= lam);
        }
    }

    #[test]
    fn the_dense_form_is_kept_only_while_small() {
        assert!(use_dense(3, 3, 3));
        assert!(use_dense(10, 50, 40));
        assert!(use_dense(4, 11, 37));
        assert!(!use_dense(20, 200, 60));
        assert!(!use_dense(256, 2000, 1024));
    }
}
