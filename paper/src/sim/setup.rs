//! The population of teams ([`Setup`]): entrywise normal species-trait matrices, random
//! allocations, and the reachable target `Y*` built from them.

use muster::error::{Error, Result};
use muster::matrix;
use nalgebra::DMatrix;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

/// Number of random team-and-allocation draws averaged into `Y*` by [`reachable_target`].
pub const TARGET_DRAWS: usize = 200;

/// The default seed of [`reachable_target`], used by [`Expert::paper`].
///
/// [`Expert::paper`]: super::Expert::paper
pub const TARGET_SEED: u64 = 0;

/// The population of teams: entrywise normal species-trait matrices and the agents
/// available per species.
#[derive(Debug, Clone, PartialEq)]
pub struct Setup {
    /// Mean of `Q`, S×U (rows species, columns traits).
    pub mu: DMatrix<f64>,
    /// Standard deviation of `Q`, S×U, each ≥ 0.
    pub sigma: DMatrix<f64>,
    /// Agents available per species (S entries).
    pub available: Vec<u32>,
    /// Number of tasks M.
    pub tasks: usize,
}

impl Setup {
    /// The paper's setup: 3 tasks, 3 species, 3 traits, 15 agents per species,
    /// `μ = [[10,5,20],[5,20,10],[20,10,5]]`, `σ = [[2,1,3],[1,3,2],[3,2,1]]`.
    pub fn paper() -> Setup {
        let mu =
            DMatrix::from_row_slice(3, 3, &[10.0, 5.0, 20.0, 5.0, 20.0, 10.0, 20.0, 10.0, 5.0]);
        let sigma = DMatrix::from_row_slice(3, 3, &[2.0, 1.0, 3.0, 1.0, 3.0, 2.0, 3.0, 2.0, 1.0]);
        Setup {
            mu,
            sigma,
            available: vec![15; 3],
            tasks: 3,
        }
    }

    /// The setup of the authors' published code: as [`Setup::paper`] but
    /// `σ = [[2,1,3],[1,3,2],[3,2,2]]` (one entry differs from the paper's text).
    pub fn authors() -> Setup {
        let mut s = Setup::paper();
        s.sigma[(2, 2)] = 2.0;
        s
    }

    /// Build and validate a setup.
    pub fn new(
        mu: DMatrix<f64>,
        sigma: DMatrix<f64>,
        available: Vec<u32>,
        tasks: usize,
    ) -> Result<Setup> {
        let s = Setup {
            mu,
            sigma,
            available,
            tasks,
        };
        s.validate()?;
        Ok(s)
    }

    /// Check shapes and values: at least one task, species and trait; μ finite, σ finite
    /// and ≥ 0 and of μ's shape; one availability per species.
    pub fn validate(&self) -> Result<()> {
        let (s_n, u_n) = self.mu.shape();
        if self.tasks == 0 || s_n == 0 || u_n == 0 {
            return Err(Error::Invalid(
                "the setup needs at least one task, one species and one trait".into(),
            ));
        }
        if let Some(v) = self.mu.iter().find(|v| !v.is_finite()) {
            return Err(Error::Invalid(format!("mu has a non-finite entry ({v})")));
        }
        matrix::check_shape("sigma", &self.sigma, s_n, u_n)?;
        matrix::check_nonneg_finite("sigma", &self.sigma)?;
        if self.available.len() != s_n {
            return Err(Error::Dimension(format!(
                "available has {} entries but mu has {s_n} species",
                self.available.len()
            )));
        }
        Ok(())
    }

    /// Number of species S.
    pub fn species(&self) -> usize {
        self.mu.nrows()
    }

    /// Number of traits U.
    pub fn traits(&self) -> usize {
        self.mu.ncols()
    }

    /// Draw one team `Q` (S×U): `μ + σ·z` entrywise, `z` standard normal, drawn row-major,
    /// negative values clamped to 0.
    pub fn draw_team<R: Rng + ?Sized>(&self, rng: &mut R) -> DMatrix<f64> {
        let (s_n, u_n) = self.mu.shape();
        let mut q = DMatrix::zeros(s_n, u_n);
        for s in 0..s_n {
            for u in 0..u_n {
                let z: f64 = rng.sample(StandardNormal);
                q[(s, u)] = (self.mu[(s, u)] + self.sigma[(s, u)] * z).max(0.0);
            }
        }
        q
    }

    /// Draw a random feasible allocation `X` (M×S): each available agent of each species
    /// (species by species) goes to one of the M tasks or stays unassigned, uniformly over
    /// the M + 1 outcomes.
    pub fn random_allocation<R: Rng + ?Sized>(&self, rng: &mut R) -> DMatrix<u32> {
        let m_n = self.tasks;
        let mut x = DMatrix::zeros(m_n, self.species());
        for (s, &a) in self.available.iter().enumerate() {
            for _ in 0..a {
                let k = rng.random_range(0..=m_n);
                if k < m_n {
                    x[(k, s)] += 1;
                }
            }
        }
        x
    }
}

impl Setup {
    /// A random allocation that uses the whole supply, as in the authors' code: every
    /// available agent of each species (species by species) goes to one of the M tasks,
    /// uniformly; the whole allocation is redrawn while some task gets no agent (when there
    /// are fewer agents than tasks, an empty task is accepted).
    pub fn full_allocation<R: Rng + ?Sized>(&self, rng: &mut R) -> DMatrix<u32> {
        let m_n = self.tasks;
        let total: u64 = self.available.iter().map(|&a| a as u64).sum();
        loop {
            let mut x = DMatrix::zeros(m_n, self.species());
            for (s, &a) in self.available.iter().enumerate() {
                for _ in 0..a {
                    x[(rng.random_range(0..m_n), s)] += 1;
                }
            }
            let empty = (0..m_n).any(|m| x.row(m).iter().all(|&v| v == 0));
            if !empty || total < m_n as u64 {
                return x;
            }
        }
    }
}

/// A target the teams can approach: the mean aggregation `Y = X Q` (M×U) over
/// [`TARGET_DRAWS`] draws, each a team from [`Setup::draw_team`] followed by an allocation
/// from [`Setup::random_allocation`], all from one `StdRng` seeded with `seed`.
pub fn reachable_target(setup: &Setup, seed: u64) -> DMatrix<f64> {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut sum = DMatrix::zeros(setup.tasks, setup.traits());
    for _ in 0..TARGET_DRAWS {
        let q = setup.draw_team(&mut rng);
        let x = setup.random_allocation(&mut rng);
        sum += x.map(|v| v as f64) * q;
    }
    sum / TARGET_DRAWS as f64
}
