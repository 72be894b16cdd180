//! Which team to demonstrate next: rank candidate teams by how much the bootstrap's
//! models disagree on how to allocate them (query by committee).
//!
//! Conventions: the committee is the first `models` replicates of a
//! [`Replicates`] that have demonstrations, each a model of the CV formulas (its own
//! statistics, weights under the given method and parameters, target its Ŷ*). Each
//! allocates every candidate team with the same [`AllocationOptions`]. A team's
//! **disagreement** is `1 − c/K`, with `c` the number of models that agree with the most
//! common allocation and `K` the committee's size: 0 when every model allocates it alike
//! (the expert's allocation of it would tell the learner little), close to 1 when they all
//! differ. Teams are ranked by disagreement, then by the number of distinct allocations,
//! then by their index (highest first, then lowest index).

use super::confidence::Replicates;
use super::{Method, WeightParams};
use crate::allocate::{allocate_team, AllocationOptions, Team};
use crate::error::{Error, Result};
use std::collections::HashMap;

/// One candidate's rank ([`rank`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Suggestion {
    /// The candidate's index in the pool.
    pub team: usize,
    /// `1 − c/K` (see the module's conventions), in [0, 1).
    pub disagreement: f64,
    /// How many different allocations the committee made.
    pub distinct: usize,
}

/// Rank `teams` by the disagreement of a committee of at most `models` (≥ 2) bootstrap
/// models of `replicates`. Errors: fewer than 2 replicates with demonstrations, a team
/// of another shape than the demonstrations', or an allocation that fails.
pub fn rank(
    replicates: &Replicates,
    method: Method,
    params: &WeightParams,
    teams: &[Team],
    models: usize,
    opts: &AllocationOptions,
) -> Result<Vec<Suggestion>> {
    if models < 2 {
        return Err(Error::Invalid(format!(
            "a committee needs at least 2 models, got {models}"
        )));
    }
    let committee = replicates.models(method, params, models)?;
    let (tasks, traits) = (committee[0].0.nrows(), committee[0].0.ncols());
    let mut out = Vec::with_capacity(teams.len());
    for (i, team) in teams.iter().enumerate() {
        if team.q().ncols() != traits {
            return Err(Error::Dimension(format!(
                "team {i} has {} traits, the demonstrations {traits}",
                team.q().ncols()
            )));
        }
        let mut votes: HashMap<Vec<u32>, usize> = HashMap::new();
        for (y_star, weights) in &committee {
            let a = allocate_team(team, y_star, weights, opts)
                .map_err(|e| e.at(crate::error::Location::Index(i)))?;
            debug_assert_eq!(a.x.nrows(), tasks);
            *votes.entry(a.x.as_slice().to_vec()).or_default() += 1;
        }
        let modal = votes.values().copied().max().unwrap_or(0);
        out.push(Suggestion {
            team: i,
            disagreement: 1.0 - modal as f64 / committee.len() as f64,
            distinct: votes.len(),
        });
    }
    out.sort_by(|a, b| {
        b.disagreement
            .total_cmp(&a.disagreement)
            .then(b.distinct.cmp(&a.distinct))
            .then(a.team.cmp(&b.team))
    });
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::demo::Demonstration;
    use nalgebra::DMatrix;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    fn demos(n: usize, seed: u64) -> Vec<Demonstration> {
        let mut rng = StdRng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                let q = DMatrix::from_fn(3, 3, |_, _| rng.random_range(1.0..10.0));
                let x = DMatrix::from_fn(2, 3, |_, _| rng.random_range(0..4u32));
                Demonstration::new(q, x, Some(vec![6; 3])).unwrap()
            })
            .collect()
    }

    fn teams(n: usize, seed: u64) -> Vec<Team> {
        let mut rng = StdRng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                Team::new(
                    DMatrix::from_fn(3, 3, |_, _| rng.random_range(1.0..10.0)),
                    vec![4; 3],
                )
                .unwrap()
            })
            .collect()
    }

    /// Identical demonstrations leave every replicate the same model: no team is worth
    /// asking about. A few random ones leave doubt about some teams, less with many.
    #[test]
    fn disagreement_is_zero_without_doubt_and_falls_with_demonstrations() {
        let p = WeightParams::default();
        let opts = AllocationOptions::new();
        let pool = teams(12, 4);
        let one = demos(1, 1).remove(0);
        let mut sure = Replicates::new(20, 3).unwrap();
        for i in 0..30 {
            sure.add(&one, i);
        }
        let r = rank(&sure, Method::Preference, &p, &pool, 10, &opts).unwrap();
        assert_eq!(r.len(), 12);
        assert!(
            r.iter().all(|s| s.disagreement == 0.0 && s.distinct == 1),
            "{r:?}"
        );
        // Ranked by index when all tie.
        assert_eq!(
            r.iter().map(|s| s.team).collect::<Vec<_>>(),
            (0..12).collect::<Vec<_>>()
        );
        let mean = |n: usize| {
            let mut b = Replicates::new(30, 5).unwrap();
            for (i, d) in demos(n, 7).iter().enumerate() {
                b.add(d, i as u64);
            }
            let r = rank(&b, Method::Preference, &p, &pool, 30, &opts).unwrap();
            assert!(r.windows(2).all(|w| w[0].disagreement >= w[1].disagreement));
            r.iter().map(|s| s.disagreement).sum::<f64>() / r.len() as f64
        };
        let (few, many) = (mean(10), mean(2000));
        assert!(few > 0.1, "{few}");
        assert!(many < few, "{many} vs {few}");
        // Refused: a one-model committee, a team of other traits, an empty bootstrap.
        assert!(rank(&sure, Method::Preference, &p, &pool, 1, &opts).is_err());
        let wide = Team::new(DMatrix::from_element(3, 4, 1.0), vec![1; 3]).unwrap();
        let e = rank(&sure, Method::Preference, &p, &[wide], 5, &opts).unwrap_err();
        assert_eq!(e.kind(), "dimension_mismatch", "{e}");
        let empty = Replicates::new(5, 0).unwrap();
        assert!(rank(&empty, Method::Preference, &p, &pool, 5, &opts).is_err());
    }
}
