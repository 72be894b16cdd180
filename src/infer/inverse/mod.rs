//! Inverse optimisation: learn the expert's weights and target as the point under which
//! the demonstrated allocations are optimal, with the allocator as the oracle.
//!
//! The expert is modelled as choosing `X_i = argmin_X f(X; Q_i)` for hidden `Ŷ*` and `W`,
//! with the squared objective. In the centred coordinates `z = (Y/ŝ − 1)/c` of a
//! [`Scaling`], `f_θ(X) = Σ_mu W_mu z_mu² + 2 U_mu z_mu` is linear in `θ = (W, U)`
//! ([`Theta`]), so the mean suboptimality
//!
//! `L(θ) = (1/N) Σ_i [f_θ(X_i; Q_i) − min_X f_θ(X; Q_i)]`
//!
//! is convex in θ (a linear function minus a minimum of linear functions), ≥ 0, and 0
//! exactly when every demonstration is optimal under θ. One allocation per demonstration
//! gives its value and a subgradient `mean(φ(X_i) − φ(X̂_i))`, `φ = (z², 2z)`.
//!
//! * Normalisation: each task's `W_m` on the simplex (floored at
//!   [`project::WEIGHT_FLOOR`]), which excludes the trivial `θ = 0`; the learned target
//!   `Ŷ* = ŝ(1 − cU/W)` kept within `(1 ± κ)ŝ` ([`project::TARGET_BOX`]).
//! * [`fit`] (batch): projected subgradient passes over stored demonstrations with Polyak
//!   steps and the best iterate kept. [`Online`]: one passive-aggressive step per incoming
//!   demonstration and the averaged iterate.
//! * Certificate: every loss reported is ≥ 0 (the demonstration is itself a candidate
//!   of the minimum) and comes with `loss_bound`, from the allocator's proven lower bounds,
//!   so that `loss ≤ true loss ≤ loss_bound`; the two agree when every solve was proven
//!   optimal (the exact oracle), and `loss_bound = 0` certifies a θ consistent with every
//!   demonstration.
//! * The model ([`Fit::model`]) allocates with the squared objective, weights
//!   `W' = W/(cŝ)²` scaled to sum to M and target `Ŷ*`; an expert who minimised task norms
//!   (weights inside a norm, acting squared) is learned as its squared surrogate, whose
//!   weights order the traits as the expert's do.
//!
//! See `../shared/design/inverse-optimisation.md` (the design notes of a prototype) for
//! the method's origin and the figures it is measured against.

mod batch;
mod online;
mod oracle;
pub mod project;
mod select;
mod task_norms;
mod theta;

pub use batch::{fit, fit_from, BatchConfig};
pub use online::{Online, OnlineConfig, OnlineStep};
pub use oracle::{Constraints, OracleOptions, TaskSizes};
pub use select::{
    agreement, select_margin, select_margin_on, Candidate, MarginChoice, MarginSearch, Split,
};
pub use task_norms::{refine_task_norms, NormConfig, NormFit};
pub use theta::{AllocationTerms, Scaling, Theta};

use crate::infer::{Statistics, WeightParams};
use crate::model::Model;
use serde::{Deserialize, Serialize};

/// Which inverse learner made a fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum Mode {
    /// Full passes over stored demonstrations ([`fit`]).
    Batch,
    /// One step per incoming demonstration ([`Online`]).
    Online,
    /// A batch fit refined in the task-norm family ([`refine_task_norms`]): the model's
    /// weights and target are those of `Σ_m ‖W_m∘(Ŷ*_m − y_m)‖` (allocate with the
    /// `task_norms` objective); `theta` and `scaling` are the squared fit it started from.
    TaskNorms,
}

/// The result of an inverse fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fit {
    /// Batch or online.
    pub mode: Mode,
    /// The learned point.
    pub theta: Theta,
    /// The centring it is expressed in.
    pub scaling: Scaling,
    /// Mean suboptimality of the demonstrations under θ with the best teams found (≥ 0).
    /// Batch: a full pass at θ. Online: the mean over the recent window, each at the
    /// iterate it met.
    pub loss: f64,
    /// Its certified upper bound (from the solvers' lower bounds).
    pub loss_bound: f64,
    /// Share of the oracle solves of that measurement proven optimal.
    pub optimal_share: f64,
    /// Demonstrations learned from.
    pub demonstrations: u64,
    /// Passes made (online: 1).
    pub passes: usize,
    /// Oracle calls in all.
    pub oracle_calls: u64,
    /// Wall-clock time of the learning, s.
    pub seconds: f64,
    /// Loss per pass (batch; empty in a model document).
    #[serde(default)]
    pub history: Vec<f64>,
}

impl Fit {
    /// The objective the weights and target of this fit's model are for: the task-norm
    /// objective after [`refine_task_norms`], else the squared objective.
    pub fn objective(&self) -> crate::allocate::Objective {
        match self.mode {
            Mode::TaskNorms => crate::allocate::Objective::TaskNorms,
            Mode::Batch | Mode::Online => crate::allocate::Objective::Squared,
        }
    }

    /// The model this fit stands for: the squared objective's weights and target of θ
    /// ([`Theta::allocation`]), with the CV statistics kept (so the baselines and the
    /// formulas can still be computed from it) and the fit recorded in
    /// [`Model::inverse`].
    pub fn model(&self, stats: &Statistics, params: WeightParams, version: u64) -> Model {
        let terms = self.theta.allocation(&self.scaling);
        let mut model = Model::from_statistics(stats, params, version);
        model.weights = crate::matrix::to_rows(&terms.weights);
        model.y_star = crate::matrix::to_rows(&terms.target);
        let mut summary = self.clone();
        summary.history.clear();
        model.inverse = Some(summary);
        model
    }
}

#[cfg(test)]
mod tests;
