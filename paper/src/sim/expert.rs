//! The simulated expert ([`Expert`]): allocates every team exactly for its hidden `Y*` and
//! `W*`, and records the demonstrations.

use super::{reachable_target, AuthorsStudy, Noise, Scenario, Setup, TARGET_SEED};
use muster::allocate::{self, Objective, Options, Problem};
use muster::demo::Demonstration;
use muster::error::Result;
use nalgebra::DMatrix;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// A simulated expert: allocates every team optimally for its hidden `Y*` and `W*`.
#[derive(Debug, Clone, PartialEq)]
pub struct Expert {
    /// Hidden target `Y*`, M×U.
    pub y_star: DMatrix<f64>,
    /// Hidden weights `W*`, M×U.
    pub weights: DMatrix<f64>,
    /// The teams the expert is shown.
    pub setup: Setup,
    /// What the expert minimises (default: the squared weighted mismatch).
    pub objective: Objective,
    /// How the expert errs (default: never).
    pub noise: Noise,
}

impl Expert {
    /// An expert for `setup` with the scenario's weights and the target
    /// [`reachable_target`]`(setup, target_seed)`.
    pub fn new(setup: Setup, scenario: &Scenario, target_seed: u64) -> Result<Expert> {
        setup.validate()?;
        let weights = scenario.weight_matrix(setup.tasks, setup.traits())?;
        let y_star = reachable_target(&setup, target_seed);
        Ok(Expert {
            y_star,
            weights,
            setup,
            objective: Objective::Squared,
            noise: Noise::None,
        })
    }

    /// The paper's expert: [`Setup::paper`], the scenario's weights, `Y*` from
    /// [`TARGET_SEED`].
    pub fn paper(scenario: &Scenario) -> Result<Expert> {
        Expert::new(Setup::paper(), scenario, TARGET_SEED)
    }

    /// An expert of the authors' setting, shown any team: [`Setup::authors`], the
    /// scenario's `W*`, the full-supply target `Y*` of [`AuthorsStudy::new`]'s pool for
    /// 1000 demonstrations (1500 teams) from `seed`, and the task-norm objective. Its
    /// preferences matter: the target asks for more than a team can give to every task.
    pub fn authors(scenario: &Scenario, seed: u64) -> Result<Expert> {
        Ok(AuthorsStudy::new(scenario, 1000, seed)?.expert)
    }

    /// The allocation problem the expert solves for team `q` (squared objective).
    pub fn problem(&self, q: &DMatrix<f64>) -> Result<Problem> {
        Problem::builder(q, &self.y_star, &self.weights)
            .available(self.setup.available.clone())
            .build()
    }

    /// The expert's allocation of team `q` (exact solve of [`Expert::objective`]).
    pub fn allocate(&self, q: &DMatrix<f64>) -> Result<DMatrix<u32>> {
        self.allocate_with(q, &self.weights)
    }

    /// The team the expert records for `q` under its [`Expert::noise`] (drawing from
    /// `rng` only when there is noise): [`Expert::allocate`] when noiseless.
    pub fn allocate_noisy<R: Rng + ?Sized>(
        &self,
        q: &DMatrix<f64>,
        rng: &mut R,
    ) -> Result<DMatrix<u32>> {
        if self.noise == Noise::None {
            return self.allocate(q);
        }
        let w = self.noise.weights(&self.weights, rng);
        let x = self.allocate_with(q, &w)?;
        Ok(self.noise.team(x, rng))
    }

    fn allocate_with(&self, q: &DMatrix<f64>, weights: &DMatrix<f64>) -> Result<DMatrix<u32>> {
        let b = Problem::builder(q, &self.y_star, weights).available(self.setup.available.clone());
        let sol = match self.objective {
            Objective::Squared => allocate::solve(&b.build()?, &Options::default())?,
            _ => allocate::norms::solve(&b.build_task_norms()?, &Options::default())?,
        };
        if !sol.optimal {
            tracing::warn!(
                objective = sol.objective,
                lower_bound = sol.lower_bound,
                "expert allocation not proven optimal within the time limit"
            );
        }
        Ok(sol.x)
    }

    /// One demonstration: draw a team, allocate it (with the expert's noise), and record
    /// it with its availability.
    pub fn demonstrate<R: Rng + ?Sized>(&self, rng: &mut R) -> Result<Demonstration> {
        let q = self.setup.draw_team(rng);
        let x = self.allocate_noisy(&q, rng)?;
        Demonstration::new(q, x, Some(self.setup.available.clone()))
    }

    /// `n` demonstrations from one `StdRng` seeded with `seed` (the same seed gives the
    /// same demonstrations).
    pub fn demonstrations(
        &self,
        n: usize,
        seed: u64,
    ) -> impl Iterator<Item = Result<Demonstration>> + '_ {
        let mut rng = StdRng::seed_from_u64(seed);
        (0..n).map(move |_| self.demonstrate(&mut rng))
    }
}
