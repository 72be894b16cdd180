//! The authors' construction of the numerical study ([`AuthorsStudy`]): the pool of teams,
//! its full-supply target, the demonstration teams nearest it and the test teams.

use super::{Expert, Noise, Scenario, Setup};
use muster::allocate::Objective;
use muster::demo::Demonstration;
use muster::error::{Error, Result};
use nalgebra::DMatrix;
use rand::rngs::StdRng;
use rand::SeedableRng;

/// The authors' construction of the numerical study (their published code), for `n`
/// demonstrations:
///
/// * a pool of `P = n + ⌊n/2⌋` teams from [`Setup::authors`]; team `i` is drawn from its own
///   `StdRng` seeded with `team_seed(seed, i)`, so team `i` is the same whatever `n`;
/// * each pool team gets a random allocation using the whole supply
///   ([`Setup::full_allocation`], one `StdRng` for the pool seeded from `seed`);
///   `Y*` = mean of those `X⁰Q` (about 175 per cell: the team's whole supply);
/// * the `n` pool teams whose `X⁰Q` is nearest `Y*` (Frobenius; ties by index) are the
///   demonstration teams, allocated by an expert who minimises the sum of per-task
///   weighted norms ([`Objective::TaskNorms`]) with `W*` and `Y*`, at most 15 agents per
///   species, agents may stay idle;
/// * the test teams are the first pool teams (team 0, 1, ...), as in the authors' code
///   (some of them are also demonstration teams).
#[derive(Debug, Clone)]
pub struct AuthorsStudy {
    /// The expert (target `Y*` of the pool, task-norm objective).
    pub expert: Expert,
    /// Indices of the demonstration teams, nearest first.
    pub demo_teams: Vec<usize>,
    seed: u64,
}

impl AuthorsStudy {
    /// Build the pool for `n` demonstrations under `scenario`'s `W*`.
    pub fn new(scenario: &Scenario, n: usize, seed: u64) -> Result<AuthorsStudy> {
        let setup = Setup::authors();
        let weights = scenario.weight_matrix(setup.tasks, setup.traits())?;
        let pool = n + n / 2;
        if pool == 0 {
            return Err(Error::Invalid(
                "the authors' construction needs at least one demonstration".into(),
            ));
        }
        let mut rng = StdRng::seed_from_u64(seed ^ 0xa110_ca7e);
        let ys: Vec<DMatrix<f64>> = (0..pool)
            .map(|i| {
                let q = AuthorsStudy::draw(&setup, seed, i);
                setup.full_allocation(&mut rng).map(|v| v as f64) * q
            })
            .collect();
        let y_star = ys
            .iter()
            .fold(DMatrix::zeros(setup.tasks, setup.traits()), |acc, y| {
                acc + y
            })
            / pool as f64;
        let dist: Vec<f64> = ys.iter().map(|y| (y - &y_star).norm()).collect();
        let mut order: Vec<usize> = (0..pool).collect();
        order.sort_by(|&a, &b| dist[a].total_cmp(&dist[b]).then(a.cmp(&b)));
        order.truncate(n);
        Ok(AuthorsStudy {
            expert: Expert {
                y_star,
                weights,
                setup,
                objective: Objective::TaskNorms,
                noise: Noise::None,
            },
            demo_teams: order,
            seed,
        })
    }

    fn draw(setup: &Setup, seed: u64, i: usize) -> DMatrix<f64> {
        let s = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ (i as u64);
        setup.draw_team(&mut StdRng::seed_from_u64(s))
    }

    /// Pool team `i` (also defined past the pool's end, by the same rule).
    pub fn team(&self, i: usize) -> DMatrix<f64> {
        AuthorsStudy::draw(&self.expert.setup, self.seed, i)
    }

    /// The demonstrations, nearest team first. With a noisy expert
    /// ([`AuthorsStudy::with_noise`]), the noise of team `i` is drawn from its own `StdRng`,
    /// so a team's demonstration is the same whatever `n`.
    pub fn demonstrations(&self) -> impl Iterator<Item = Result<Demonstration>> + '_ {
        self.demo_teams.iter().map(move |&i| {
            let q = self.team(i);
            let s = self.seed.wrapping_mul(0x2545_f491_4f6c_dd1d) ^ (i as u64) ^ 0x0a15_e000;
            let x = self
                .expert
                .allocate_noisy(&q, &mut StdRng::seed_from_u64(s))?;
            Demonstration::new(q, x, Some(self.expert.setup.available.clone()))
        })
    }

    /// The same study with a noisy expert.
    pub fn with_noise(mut self, noise: Noise) -> AuthorsStudy {
        self.expert.noise = noise;
        self
    }

    /// The first `k` pool teams, the authors' test teams.
    pub fn test_teams(&self, k: usize) -> Vec<DMatrix<f64>> {
        (0..k).map(|i| self.team(i)).collect()
    }
}
