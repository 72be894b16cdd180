//! The expert simulator of the paper's numerical study: random heterogeneous teams, and a
//! hidden expert who allocates each of them optimally under preferences (`Y*`, `W*`) that
//! the learner must infer.
//!
//! Conventions (all deterministic for a seed):
//!
//! * **Teams.** Each entry `Q[s][u]` of a team's species-trait matrix is drawn independently
//!   as `μ[s][u] + σ[s][u]·z` with `z` standard normal, then **truncated at 0**: a negative
//!   draw is clamped to 0 (not redrawn), so teams are always valid (`Q ≥ 0`). Entries are
//!   drawn row-major (species by species, traits within a species). With the paper's
//!   setup the chance of a clamp is below 10⁻⁶ per entry, so the team mean is μ.
//! * **Expert.** The expert allocates a team by solving the allocation problem
//!   ([`muster::allocate`]) *exactly* (branch and bound, [`Options::default`]) with the
//!   hidden target `Y*` and weights `W*`, `assign_all = false` (agents may stay idle) and
//!   no task sizes. The default solve has a one-second time limit; a 3-task, 3-species
//!   problem closes its gap in about a millisecond, but should the limit ever be hit the
//!   best allocation found is used (and a warning logged), which would make that one
//!   demonstration depend on timing.
//! * **Target.** `Y*` must be a target the teams can actually approach, so it is taken as
//!   the mean trait aggregation of random feasible allocations of random teams
//!   ([`reachable_target`], muster's own construction; the authors' differs, see
//!   [`AuthorsStudy`]): [`TARGET_DRAWS`] = 200 draws from one
//!   `StdRng` seeded with the target seed (default [`TARGET_SEED`]); each draw is a team
//!   (as above) followed by a random allocation in which every available agent
//!   independently goes to one of the M tasks or stays unassigned, uniformly over the
//!   M + 1 outcomes. `Y*` is the mean of the 200 `Y = X Q`. With the paper's setup every
//!   cell of `Y*` is about `15/4 · 35 = 131.25`.
//! * **Weights.** `W*` comes from a [`Scenario`]: one row of trait weights applied to every
//!   task, or a full M×U matrix (`equal_perm` is the authors' per-task setting).
//! * **Objective.** The expert minimises [`Expert::objective`]: the squared weighted
//!   mismatch (the paper's text, the default) or the sum of per-task weighted norms (the
//!   authors' code, used by [`AuthorsStudy`]).
//! * **Seeding.** [`Expert::demonstrations`] uses one `StdRng` seeded with the given seed
//!   for the whole stream: demonstration `i` consumes the team draws after those of
//!   demonstrations `0..i` (the allocation itself is deterministic and uses no
//!   randomness). The same seed gives the same stream on every run (the teams are
//!   portable; the allocations could in principle differ across platforms only through
//!   floating-point ties in the solver); `StdRng`'s algorithm may change between major
//!   versions of `rand`.
//!
//! [`Options::default`]: muster::allocate::Options::default

mod authors;
mod expert;
mod noise;
mod order;
mod scenario;
mod setup;

pub use authors::AuthorsStudy;
pub use expert::Expert;
pub use noise::Noise;
pub use order::{argsort_agreement, order_recovered, tasks_ordered};
pub use scenario::Scenario;
pub use setup::{reachable_target, Setup, TARGET_DRAWS, TARGET_SEED};

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::SeedableRng;

    #[test]
    fn argsort_agreement_by_hand() {
        // truth [0.1, 0.8, 0.1] sorts to [0, 2, 1]; learned [0.21, 0.61, 0.18] to [2, 0, 1]:
        // only the last position agrees.
        assert!(
            (argsort_agreement(&[0.21, 0.61, 0.18], &[0.1, 0.8, 0.1]) - 1.0 / 3.0).abs() < 1e-12
        );
        assert_eq!(argsort_agreement(&[0.1, 0.9, 0.2], &[0.1, 0.8, 0.1]), 1.0);
        assert_eq!(
            argsort_agreement(&[3.0, 2.0, 1.0], &[1.0, 2.0, 3.0]),
            1.0 / 3.0
        );
    }

    #[test]
    fn full_allocations_use_every_agent_and_every_task() {
        let s = Setup::authors();
        let mut rng = StdRng::seed_from_u64(3);
        for _ in 0..100 {
            let x = s.full_allocation(&mut rng);
            for c in 0..3 {
                assert_eq!(x.column(c).sum(), 15);
            }
            for m in 0..3 {
                assert!(x.row(m).sum() > 0);
            }
        }
        assert_eq!(s.sigma[(2, 2)], 2.0);
        assert_eq!(Setup::paper().sigma[(2, 2)], 1.0);
    }

    #[test]
    fn scenario_names_round_trip() {
        for name in Scenario::NAMED {
            let s: Scenario = name.parse().unwrap();
            assert_eq!(s.to_string(), name);
            assert_eq!(s.weights(3).len(), 3);
        }
        let c: Scenario = "[0.2, 0.5, 0.3]".parse().unwrap();
        assert_eq!(c.weights(2), vec![vec![0.2, 0.5, 0.3]; 2]);
        let c2: Scenario = c.to_string().parse().unwrap();
        assert_eq!(c, c2);
        assert!("bogus".parse::<Scenario>().is_err());
        assert!("[[1, -1]]".parse::<Scenario>().is_err());
        assert!(Scenario::Custom(vec![vec![1.0; 3]; 2])
            .weight_matrix(3, 3)
            .is_err());
    }

    #[test]
    fn order_with_ties() {
        assert!(order_recovered(&[0.9, 0.2, 0.5], &[0.8, 0.1, 0.1]));
        assert!(!order_recovered(&[0.4, 0.5, 0.1], &[0.8, 0.1, 0.1]));
        assert!(order_recovered(&[0.6, 0.5, 0.4], &[0.6, 0.3, 0.1]));
        assert!(!order_recovered(&[0.6, 0.4, 0.5], &[0.6, 0.3, 0.1]));
    }

    #[test]
    fn random_allocations_are_feasible() {
        let s = Setup::paper();
        let mut rng = StdRng::seed_from_u64(1);
        for _ in 0..100 {
            let x = s.random_allocation(&mut rng);
            for c in 0..3 {
                assert!(x.column(c).sum() <= 15);
            }
        }
    }
}
