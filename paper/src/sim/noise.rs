//! An expert who errs ([`Noise`]): real demonstrations are not exactly optimal.

use muster::error::{Error, Result};
use nalgebra::DMatrix;
use rand::Rng;
use rand_distr::StandardNormal;
use serde::Serialize;
use std::fmt;
use std::str::FromStr;

/// How the simulated expert departs from the optimum of its hidden objective.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum Noise {
    /// Always optimal (the default).
    #[default]
    None,
    /// Optimal for weights perturbed per demonstration: `W_i = W* ∘ exp(σ·ε)`, `ε`
    /// standard normal per entry, each row rescaled to W*'s row sum (`perturbed:σ`).
    Perturbed {
        /// σ of the log-normal factor.
        sigma: f64,
    },
    /// With probability `p` the optimal team with one agent moved: a random assigned
    /// agent goes to another task or stays idle, uniformly (`mistakes:p`).
    Mistakes {
        /// Probability of a mistake per demonstration.
        p: f64,
    },
}

impl Noise {
    /// The weights the expert uses for one demonstration.
    pub fn weights<R: Rng + ?Sized>(&self, w: &DMatrix<f64>, rng: &mut R) -> DMatrix<f64> {
        match *self {
            Noise::Perturbed { sigma } => {
                let mut v = w.map(|x| {
                    let e: f64 = rng.sample(StandardNormal);
                    x * (sigma * e).exp()
                });
                for m in 0..v.nrows() {
                    let (want, got) = (w.row(m).sum(), v.row(m).sum());
                    if got > 0.0 {
                        v.row_mut(m).scale_mut(want / got);
                    }
                }
                v
            }
            _ => w.clone(),
        }
    }

    /// The team the expert records, from its optimal team `x`.
    pub fn team<R: Rng + ?Sized>(&self, x: DMatrix<u32>, rng: &mut R) -> DMatrix<u32> {
        let Noise::Mistakes { p } = *self else {
            return x;
        };
        if rng.random::<f64>() >= p {
            return x;
        }
        let assigned: u32 = x.iter().sum();
        if assigned == 0 {
            return x;
        }
        // The k-th assigned agent, in column-major order.
        let mut k = rng.random_range(0..assigned);
        let mut x = x;
        let (m_n, s_n) = x.shape();
        for s in 0..s_n {
            for m in 0..m_n {
                if k < x[(m, s)] {
                    x[(m, s)] -= 1;
                    // A task drawn uniformly: another one, or its own, which leaves
                    // the agent idle.
                    let to = rng.random_range(0..m_n);
                    if to != m {
                        x[(to, s)] += 1;
                    }
                    return x;
                }
                k -= x[(m, s)];
            }
        }
        x
    }
}

impl fmt::Display for Noise {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Noise::None => f.write_str("none"),
            Noise::Perturbed { sigma } => write!(f, "perturbed:{sigma}"),
            Noise::Mistakes { p } => write!(f, "mistakes:{p}"),
        }
    }
}

impl FromStr for Noise {
    type Err = Error;
    /// `none`, `perturbed:σ` (σ ≥ 0) or `mistakes:p` (0 ≤ p ≤ 1).
    fn from_str(s: &str) -> Result<Noise> {
        let t = s.trim().to_ascii_lowercase();
        if t == "none" {
            return Ok(Noise::None);
        }
        let bad = || {
            Error::Invalid(format!(
                "unknown noise {s:?} (expected none, perturbed:σ with σ ≥ 0, or mistakes:p with 0 ≤ p ≤ 1)"
            ))
        };
        let (kind, v) = t.split_once(':').ok_or_else(bad)?;
        let v: f64 = v.trim().parse().map_err(|_| bad())?;
        match kind.trim() {
            "perturbed" if v.is_finite() && v >= 0.0 => Ok(Noise::Perturbed { sigma: v }),
            "mistakes" if (0.0..=1.0).contains(&v) => Ok(Noise::Mistakes { p: v }),
            _ => Err(bad()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::SeedableRng;

    #[test]
    fn parses_and_prints() {
        for s in ["none", "perturbed:0.5", "mistakes:0.2"] {
            assert_eq!(s.parse::<Noise>().unwrap().to_string(), s);
        }
        for s in ["perturbed", "mistakes:2", "perturbed:-1", "wobble:0.1"] {
            assert!(s.parse::<Noise>().is_err(), "{s}");
        }
    }

    #[test]
    fn perturbed_weights_keep_row_sums() {
        let w = DMatrix::from_row_slice(2, 3, &[0.1, 0.8, 0.1, 0.0, 1.0, 0.0]);
        let mut rng = StdRng::seed_from_u64(1);
        let v = Noise::Perturbed { sigma: 0.5 }.weights(&w, &mut rng);
        for m in 0..2 {
            assert!((v.row(m).sum() - 1.0).abs() < 1e-12);
        }
        assert_eq!(v[(1, 0)], 0.0, "a zero weight stays zero");
        assert_ne!(v, w);
        assert_eq!(Noise::None.weights(&w, &mut rng), w);
    }

    #[test]
    fn a_mistake_moves_at_most_one_agent() {
        let x = DMatrix::from_row_slice(2, 2, &[3, 1, 0, 2]);
        let mut rng = StdRng::seed_from_u64(2);
        let mut changed = 0;
        for _ in 0..200 {
            let y = Noise::Mistakes { p: 1.0 }.team(x.clone(), &mut rng);
            let diff: i64 = x
                .iter()
                .zip(y.iter())
                .map(|(&a, &b)| (a as i64 - b as i64).abs())
                .sum();
            assert!(diff <= 2, "{y}");
            for s in 0..2 {
                assert!(y.column(s).sum() <= x.column(s).sum(), "no agent created");
            }
            changed += (diff > 0) as usize;
        }
        assert!(changed > 50, "mistakes happen ({changed} of 200)");
        let same = Noise::Mistakes { p: 0.0 }.team(x.clone(), &mut rng);
        assert_eq!(same, x);
    }
}
