//! The feasible set of the inverse problem and the map onto it.
//!
//! Per task `m`, the weights `W_m` lie on the simplex with a floor,
//! `{w : w_u ≥ ε, Σ_u w_u = 1}` ([`WEIGHT_FLOOR`] = ε), and each shift `U_mu` in the cone
//! `|c·U_mu| ≤ κ·W_mu` ([`TARGET_BOX`] = κ), which keeps the target `Ŷ*_mu = ŝ_mu (1 − c·U_mu / W_mu)`
//! within `[(1 − κ)·ŝ_mu, (1 + κ)·ŝ_mu]`. Both are convex, so the loss stays a convex
//! function on a convex set. [`project`] maps a point onto it: the Euclidean projection of
//! each task's weights onto its simplex, then the shifts clipped into their box at the new
//! weights (exact for the weights; for the pair a feasible point near the projection,
//! which is what the subgradient steps need).

/// The least weight of a trait in the z-space parameterisation (after projection). Keeps
/// every target `Ŷ* = ŝ(1 − cU/W)` finite.
pub const WEIGHT_FLOOR: f64 = 1e-6;

/// κ by default: the learned target of a cell stays within `(1 ± κ)` times its
/// demonstrated mean (`BatchConfig::target_box` sets another for the batch learner).
pub const TARGET_BOX: f64 = 1.0;

/// Euclidean projection of `v` onto `{w : w ≥ floor, Σ w = 1}` in place (sort-based,
/// O(U log U)). When `floor · len ≥ 1` every entry becomes `1/len`.
pub fn project_simplex(v: &mut [f64], floor: f64) {
    let n = v.len();
    if n == 0 {
        return;
    }
    let mass = 1.0 - floor * n as f64;
    if mass <= 0.0 {
        v.iter_mut().for_each(|x| *x = 1.0 / n as f64);
        return;
    }
    // Project v − floor onto the simplex of the given mass, then add the floor back.
    let mut s: Vec<f64> = v.iter().map(|x| x - floor).collect();
    s.sort_by(|a, b| b.total_cmp(a));
    let mut cum = 0.0;
    let mut theta = 0.0;
    for (i, &x) in s.iter().enumerate() {
        cum += x;
        let t = (cum - mass) / (i + 1) as f64;
        if x - t > 0.0 {
            theta = t;
        }
    }
    for x in v.iter_mut() {
        *x = (*x - floor - theta).max(0.0) + floor;
    }
}

/// Map `(weights, shift)` (row-major M×U) onto the feasible set: each task's weights onto
/// its floored simplex, then each shift into `|c·U| ≤ κ·W` (κ = `target_box`); where
/// `active[k]` is false (a cell whose demonstrated mean is zero, so its feature is always
/// 0) the shift is 0.
pub fn project(
    weights: &mut [f64],
    shift: &mut [f64],
    traits: usize,
    (c, target_box): (f64, f64),
    active: &[bool],
) {
    for (wm, um) in weights
        .chunks_exact_mut(traits)
        .zip(shift.chunks_exact_mut(traits))
    {
        project_simplex(wm, WEIGHT_FLOOR);
        for (w, s) in wm.iter().zip(um.iter_mut()) {
            let bound = target_box * w / c;
            *s = s.clamp(-bound, bound);
        }
    }
    for (k, s) in shift.iter_mut().enumerate() {
        if !active[k] {
            *s = 0.0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn simplex_projection_by_hand() {
        // [0.5, 0.5, 0.5] − 1/6 each = [1/3; 3].
        let mut v = [0.5, 0.5, 0.5];
        project_simplex(&mut v, 0.0);
        for x in v {
            assert!((x - 1.0 / 3.0).abs() < 1e-15);
        }
        // [2, 0, 0]: θ = 1 → [1, 0, 0].
        let mut v = [2.0, 0.0, 0.0];
        project_simplex(&mut v, 0.0);
        assert_eq!(v, [1.0, 0.0, 0.0]);
        // [0.8, 0.6, −1]: θ = 0.2 → [0.6, 0.4, 0].
        let mut v = [0.8, 0.6, -1.0];
        project_simplex(&mut v, 0.0);
        assert!((v[0] - 0.6).abs() < 1e-15 && (v[1] - 0.4).abs() < 1e-15 && v[2] == 0.0);
        // A point already on the simplex stays.
        let mut v = [0.2, 0.3, 0.5];
        project_simplex(&mut v, 0.0);
        assert!((v[0] - 0.2).abs() < 1e-15 && (v[2] - 0.5).abs() < 1e-15);
    }

    #[test]
    fn floor_is_kept_and_mass_is_one() {
        // [2, 0, 0] with floor 0.1: v − 0.1 = [1.9, −0.1, −0.1] onto mass 0.7 → [0.7, 0, 0]
        // → [0.8, 0.1, 0.1].
        let mut v = [2.0, 0.0, 0.0];
        project_simplex(&mut v, 0.1);
        assert!((v[0] - 0.8).abs() < 1e-15 && (v[1] - 0.1).abs() < 1e-15);
        assert!((v.iter().sum::<f64>() - 1.0).abs() < 1e-15);
        // Floor too large for the length: uniform.
        let mut v = [5.0, 0.0];
        project_simplex(&mut v, 0.6);
        assert_eq!(v, [0.5, 0.5]);
    }

    #[test]
    fn shifts_are_boxed_by_their_weights() {
        // c = 0.5, κ = 1: |U| ≤ 2W. Weights already feasible.
        let mut w = [0.25, 0.75];
        let mut s = [1.0, -0.5];
        project(&mut w, &mut s, 2, (0.5, TARGET_BOX), &[true, true]);
        assert!((s[0] - 0.5).abs() < 1e-12, "clipped to 2·0.25");
        assert_eq!(s[1], -0.5, "inside its box");
        let mut s = [1.0, -0.5];
        project(&mut w, &mut s, 2, (0.5, TARGET_BOX), &[true, false]);
        assert_eq!(s[1], 0.0, "inactive cell");
        // κ = 10: |U| ≤ 20W, so 1.0 (≤ 5) stays and 8.0 is clipped to 5.
        let mut s = [1.0, 8.0];
        let mut w = [0.75, 0.25];
        project(&mut w, &mut s, 2, (0.5, 10.0), &[true, true]);
        assert_eq!(s[0], 1.0);
        assert!((s[1] - 5.0).abs() < 1e-12, "{}", s[1]);
    }
}
