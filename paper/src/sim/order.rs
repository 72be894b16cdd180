//! Whether learned weights recover the order of the hidden ones: muster's tie-insensitive
//! rule and the authors' elementwise argsort rule.

use nalgebra::DMatrix;

/// Whether `learned` weights (one task's row) respect the order of the `truth` row: for
/// every pair of traits with `truth[a] > truth[b]`, `learned[a] > learned[b]`. Ties in the
/// truth put no constraint on the learned weights.
pub fn order_recovered(learned: &[f64], truth: &[f64]) -> bool {
    let n = learned.len().min(truth.len());
    (0..n).all(|a| (0..n).all(|b| truth[a] <= truth[b] || learned[a] > learned[b]))
}

/// [`order_recovered`] for every task: learned rows against the rows of `truth` (M×U).
pub fn tasks_ordered(learned: &[Vec<f64>], truth: &DMatrix<f64>) -> Vec<bool> {
    learned
        .iter()
        .enumerate()
        .map(|(m, row)| {
            let t: Vec<f64> = truth.row(m).iter().copied().collect();
            order_recovered(row, &t)
        })
        .collect()
}

/// The authors' ordering check for one task: the share of positions at which the
/// ascending argsort of `learned` equals that of `truth` (numpy's
/// `np.argsort(cur) == np.argsort(opt)`, elementwise; ties are broken by index, as numpy's
/// default sort does for short rows).
pub fn argsort_agreement(learned: &[f64], truth: &[f64]) -> f64 {
    let n = learned.len().min(truth.len());
    if n == 0 {
        return 1.0;
    }
    let argsort = |v: &[f64]| {
        let mut idx: Vec<usize> = (0..n).collect();
        idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]).then(a.cmp(&b)));
        idx
    };
    let (a, b) = (argsort(learned), argsort(truth));
    a.iter().zip(&b).filter(|(x, y)| x == y).count() as f64 / n as f64
}
