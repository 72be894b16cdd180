//! A lower bound at fleet scale: the dual of the relaxation in trait space.
//!
//! Write task m's objective as `h_m(Qᵀx_m)` with `h_m(y) = Σ_u W_mu (Ŷ*_mu − y_u)²` and
//! give the coupling `y_m = Qᵀx_m` multipliers `ν_m ∈ ℝ^U`. For any ν (M×U) weak duality
//! gives, for every team X the constraints allow (and every fractional one),
//!
//! `f(X) ≥ D(ν) = Σ_m [−ν_mᵀŶ*_m − Σ_u ν_mu² / (4 W_mu)] + min_{X ∈ 𝒳} Σ_m Σ_s x_ms (Qν_m)_s`
//!
//! (ν_mu = 0 where W_mu = 0), where `𝒳` keeps only availability: each species puts its
//! a_s agents on the task of most negative cost `(Qν_m)_s`, or (without `assign_all`)
//! none when every cost is ≥ 0. Dropping the task sizes only lowers the minimum, so the
//! bound stays valid with them. One evaluation costs O(M·S·U), against the O(M·S²) and
//! more of the per-task Lagrangian bounds, and needs no solver: it is exact arithmetic
//! apart from rounding, for which a relative margin is taken off.
//!
//! At an optimum of the relaxation the multipliers are `ν_m = ∇h_m = −2 W_m ∘ (Ŷ*_m −
//! Qᵀx_m)` and the bound equals the relaxation's value, so [`improve`] starts from that
//! ν at the points it is given (the relaxed point, the incumbent) and climbs by
//! projected supergradient steps (Polyak's step towards the incumbent's value).

use super::{Deadline, Problem};

/// The multipliers `ν_m = −2 W_m ∘ (Ŷ*_m − Qᵀx_m)` of a (fractional) team `x[m·S + s]`.
pub fn multipliers_at(p: &Problem, x: &[f64]) -> Vec<f64> {
    let (m_n, s_n, u_n) = (p.tasks(), p.species(), p.traits());
    let q = p.species_traits();
    let mut nu = vec![0.0; m_n * u_n];
    for m in 0..m_n {
        let y = &mut nu[m * u_n..(m + 1) * u_n];
        for s in 0..s_n {
            let v = x[m * s_n + s];
            if v != 0.0 {
                for (yu, &qu) in y.iter_mut().zip(&q[s * u_n..(s + 1) * u_n]) {
                    *yu += v * qu;
                }
            }
        }
        for ((yu, &t), &w) in y.iter_mut().zip(p.target(m)).zip(p.task_weights(m)) {
            *yu = -2.0 * w * (t - *yu);
        }
    }
    nu
}

/// `D(ν)` and a supergradient of D at ν (zero where W = 0).
pub fn evaluate(p: &Problem, nu: &[f64]) -> (f64, Vec<f64>) {
    let (m_n, s_n, u_n) = (p.tasks(), p.species(), p.traits());
    let q = p.species_traits();
    let mut value = 0.0;
    let mut grad = vec![0.0; m_n * u_n];
    for m in 0..m_n {
        for u in 0..u_n {
            let (w, t, v) = (p.task_weights(m)[u], p.target(m)[u], nu[m * u_n + u]);
            if w > 0.0 {
                value += -v * t - v * v / (4.0 * w);
                grad[m * u_n + u] = -t - v / (2.0 * w);
            }
        }
    }
    // The availability-only LP: species by species, the cheapest task.
    for s in 0..s_n {
        let qs = &q[s * u_n..(s + 1) * u_n];
        let (mut best, mut arg) = (if p.assign_all { f64::INFINITY } else { 0.0 }, None);
        for m in 0..m_n {
            let c: f64 = qs
                .iter()
                .zip(&nu[m * u_n..(m + 1) * u_n])
                .map(|(a, b)| a * b)
                .sum();
            if c < best {
                best = c;
                arg = Some(m);
            }
        }
        let a = p.available[s] as f64;
        if let Some(m) = arg {
            value += a * best;
            for (g, &qu) in grad[m * u_n..(m + 1) * u_n].iter_mut().zip(qs) {
                *g += a * qu;
            }
        }
    }
    for m in 0..m_n {
        for u in 0..u_n {
            if p.task_weights(m)[u] <= 0.0 {
                grad[m * u_n + u] = 0.0;
            }
        }
    }
    // Rounding: the sums above carry relative errors of about 1e-16 per term.
    let scale = 1.0 + value.abs() + (0..m_n).map(|m| p.constant(m)).sum::<f64>();
    (value - 1e-11 * scale, grad)
}

/// The best bound found from the multipliers at each of `points`, improved by at most
/// `max_steps` supergradient steps until `deadline` or until a hundred steps in a row
/// bring nothing; `target` is an upper bound on the optimum (the incumbent's value) for
/// the step sizes. Never below 0 (f ≥ 0).
pub fn improve(
    p: &Problem,
    points: &[&[f64]],
    target: f64,
    max_steps: usize,
    deadline: &Deadline,
) -> f64 {
    let mut best = 0.0f64;
    let mut best_nu: Option<Vec<f64>> = None;
    for x in points {
        let nu = multipliers_at(p, x);
        let (v, _) = evaluate(p, &nu);
        if best_nu.is_none() || v > best {
            best = best.max(v);
            best_nu = Some(nu);
        }
    }
    let Some(mut nu) = best_nu else {
        return best;
    };
    let mut lambda = 1.0;
    let mut since_best = 0;
    let (mut cur, mut grad) = evaluate(p, &nu);
    let start = best;
    let mut steps = 0;
    for _ in 0..max_steps {
        steps += 1;
        if deadline.passed() || target - best <= 1e-12 * (1.0 + target.abs()) {
            break;
        }
        let norm2: f64 = grad.iter().map(|g| g * g).sum();
        if norm2 == 0.0 {
            break;
        }
        let step = lambda * (target - cur).max(1e-12 * (1.0 + target.abs())) / norm2;
        for (v, g) in nu.iter_mut().zip(&grad) {
            *v += step * g;
        }
        (cur, grad) = evaluate(p, &nu);
        if cur > best {
            best = cur;
            since_best = 0;
        } else {
            since_best += 1;
            if since_best >= 10 {
                lambda *= 0.5;
                since_best = 0;
                if lambda < 1e-3 {
                    break; // a hundred steps without progress: the ascent has stalled
                }
            }
        }
    }
    tracing::debug!(start, best, steps, target, "trait dual");
    best.max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    #[test]
    fn the_bound_at_hand_computed_multipliers() {
        // One task, one species with traits [1, 2], a = 3, target [2, 2], weights [1, 1].
        // ν = [0, 0]: D = 0 + a·min(0, 0) = 0.
        // ν = [−2, −2]: −νᵀŶ* = 8, −Σν²/(4w) = −2, cost (Qν) = −6 → 3·(−6) = −18:
        // D = 8 − 2 − 18 = −12.
        let q = DMatrix::from_row_slice(1, 2, &[1.0, 2.0]);
        let y = DMatrix::from_row_slice(1, 2, &[2.0, 2.0]);
        let w = DMatrix::from_element(1, 2, 1.0);
        let p = Problem::new(&q, vec![3], false, None, &y, &w).unwrap();
        let (d0, _) = evaluate(&p, &[0.0, 0.0]);
        assert!(d0.abs() < 1e-9);
        let (d1, _) = evaluate(&p, &[-2.0, -2.0]);
        assert!((d1 + 12.0).abs() < 1e-9, "{d1}");
        // The optimum: x = 1 gives Y = [1, 2], f = 1; the relaxation x = 6/5 gives
        // Y = [1.2, 2.4], f = 0.64 + 0.16 = 0.8. Multipliers at it: ν = −2(Ŷ* − Y) =
        // [−1.6, 0.8]; D = 3.2 − 1.6 − 0.8·0.8/4·... computed: −νᵀŶ* = 3.2 − 1.6 = 1.6,
        // −Σν²/4 = −(2.56 + 0.64)/4 = −0.8, cost 1·(−1.6) + 2·0.8 = 0 → D = 0.8.
        let nu = multipliers_at(&p, &[1.2]);
        assert!((nu[0] + 1.6).abs() < 1e-12 && (nu[1] - 0.8).abs() < 1e-12);
        let (d2, _) = evaluate(&p, &nu);
        assert!((d2 - 0.8).abs() < 1e-9, "{d2}");
        let far = Deadline::after(std::time::Duration::from_secs(5));
        let b = improve(&p, &[&[0.0]], 1.0, 10_000, &far);
        assert!(b <= 0.8 + 1e-9 && b > 0.7, "{b}");
    }
}
