//! The paper's numerical study, per W* scenario, under one of two constructions:
//!
//! * [`Construction::Paper`] — the study as the paper's text describes it, muster's own
//!   construction ([`crate::sim::Expert::paper`]): teams from the paper's σ, a target the
//!   teams can approach, an expert minimising the squared weighted mismatch, one stream of
//!   demonstrations per repetition, independent test teams; every method allocates with
//!   the squared objective.
//! * [`Construction::Authors`] — the authors' published code ([`AuthorsStudy`]): their σ,
//!   a pool of `N + ⌊N/2⌋` teams with a full-supply target, the `N` teams nearest it as
//!   demonstrations, an expert minimising the sum of per-task weighted norms, the first
//!   pool teams as test teams; `preference` and `no_inherent_diversity` allocate with the
//!   task-norm objective and `no_preference` with the plain Frobenius norm (the squared
//!   objective with W ≡ 1, which has the same minimisers), as the authors' code does.
//!
//! Measured:
//!
//! * **Ordering accuracy** at N = step, 2·step, …, n_max over the repetitions, under two
//!   rules: muster's tie-insensitive one ([`sim::order_recovered`]: a task counts when
//!   every strict order of W* holds in the learned weights) and the authors' elementwise
//!   argsort rule ([`sim::argsort_agreement`], the share of positions at which the argsorts
//!   agree). Paper construction: one stream per repetition, read at every N. Authors'
//!   construction: a pool per (repetition, N), as their construction depends on N.
//! * **Allocation quality**: the model of repetition 0 at `n_max` (weights under
//!   [`Config::params`], target its Ŷ*) allocates the test teams with each method; per task
//!   the ground-truth-weighted mismatch `‖W*⊙(Y* − XQ)‖₂ / ‖W*⊙Y*‖₂` (Y*, W* the expert's
//!   hidden ones).
//! * **Statistics** per task: Kruskal-Wallis across the methods, and Mann-Whitney U for the
//!   pairs of the paper's Table I, two-sided and one-sided (alternative: the second method
//!   of the pair has smaller errors).
//! * **Inverse optimisation** ([`muster::infer::inverse`]) as a fourth method, `inverse`
//!   (the batch learner on the demonstrations of repetition 0 at `n_max`), beside
//!   `inverse_online` (one pass of the online learner over the same stream, its scaling
//!   fixed after [`InverseSettings::warmup`] demonstrations) and `oracle` (the expert's own
//!   W*, Y* and objective: the best any learner can do). Both inverse models allocate with
//!   the squared objective, their model family. Reported besides: the share of the
//!   no-preference-to-oracle gap each method closes, Mann-Whitney tests pooled over tasks,
//!   the ordering accuracy of the inverse weights (over [`InverseSettings::repetitions`]
//!   repetitions, each N its own fit) and the cost of each learner (time, oracle calls).
//! * **Noise** ([`crate::sim::Noise`]): the expert may err, for every construction.
//!
//! The study runner lives in `study`, the report with its tables and plots in `report`.
//!
//! [`AuthorsStudy`]: crate::sim::AuthorsStudy
//! [`sim::order_recovered`]: crate::sim::order_recovered
//! [`sim::argsort_agreement`]: crate::sim::argsort_agreement

mod report;
mod study;

pub use report::write;
pub(crate) use study::fit_inverse;
pub use study::{construction_objective, objective_of, run, task_tests, weighted_mismatch, work};

use crate::sim::Noise;
use muster::allocate::Objective;
use muster::error::{Error, Result};
use muster::infer::inverse::BatchConfig;
use muster::infer::{Method, WeightParams};
use serde::Serialize;
use std::collections::BTreeMap;

/// Which construction of the study to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Construction {
    /// The paper's text (muster's construction).
    Paper,
    /// The authors' published code.
    Authors,
}

impl std::str::FromStr for Construction {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "paper" => Ok(Construction::Paper),
            "authors" => Ok(Construction::Authors),
            other => Err(Error::Invalid(format!(
                "unknown construction {other:?} (expected paper or authors)"
            ))),
        }
    }
}

impl std::fmt::Display for Construction {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Construction::Paper => "paper",
            Construction::Authors => "authors",
        })
    }
}

/// The pairs of the paper's Table I, in its order: (first, second); the one-sided test's
/// alternative is that the second method's errors are smaller.
pub const PAIRS: [(Method, Method); 3] = [
    (Method::NoPreference, Method::NoInherentDiversity),
    (Method::NoPreference, Method::Preference),
    (Method::NoInherentDiversity, Method::Preference),
];

/// Table I of the paper: Mann-Whitney p-values per pair (rows, [`PAIRS`] order) and task.
pub const PAPER_TABLE_I: [[f64; 3]; 3] = [
    [7.6e-7, 4.4e-8, 1.8e-5],
    [8.3e-11, 5.1e-12, 1.1e-7],
    [0.027, 0.057, 0.231],
];

/// The paper's ordering accuracy (scenario `unique`), (N, %).
pub const PAPER_ACCURACY: [(usize, f64); 5] = [
    (100, 81.3),
    (200, 86.3),
    (800, 95.4),
    (900, 98.5),
    (1000, 100.0),
];

/// Settings of the study.
#[derive(Debug, Clone, Serialize)]
pub struct Config {
    /// Which construction.
    pub construction: Construction,
    /// The weight formula and its parameters used for learning.
    pub params: WeightParams,
    /// Allocate every method with this objective instead of the construction's own.
    pub objective: Option<Objective>,
    /// Scenarios (by name or custom JSON), in report order.
    pub scenarios: Vec<String>,
    /// Repetitions per scenario.
    pub repetitions: usize,
    /// Largest N.
    pub n_max: usize,
    /// Step between the N at which accuracy is measured.
    pub step: usize,
    /// Test teams for allocation quality.
    pub test_teams: usize,
    /// Base seed.
    pub seed: u64,
    /// The inverse-optimisation method's settings.
    pub inverse: InverseSettings,
    /// How the simulated expert errs.
    pub noise: Noise,
}

/// Settings of the inverse-optimisation method in the study.
#[derive(Debug, Clone, Serialize)]
pub struct InverseSettings {
    /// Cap on the batch learner's passes (default 150).
    pub max_passes: usize,
    /// Demonstrations per step of the batch learner (default 0: one full step per pass).
    pub batch: usize,
    /// Repetitions whose ordering accuracy is measured with the inverse weights (each N
    /// its own batch fit; default 1; 0 skips it).
    pub repetitions: usize,
    /// Cap on the passes of those accuracy fits (default 30: the order of the weights
    /// settles long before the loss does).
    pub accuracy_passes: usize,
    /// Demonstrations whose statistics fix the online learner's scaling (default 100).
    pub warmup: usize,
    /// Steps on the pools' model of the loss after each oracle step of the batch learner
    /// ([`muster::infer::inverse::BatchConfig::pool_steps`], default 0).
    pub pool_steps: usize,
    /// Absolute optimality tolerance of the inverse learners' oracle solves
    /// ([`muster::infer::inverse::BatchConfig::oracle_tolerance`], default 0: the
    /// allocator's own gap).
    pub oracle_tolerance: f64,
    /// Where the expert minimises task norms (the authors' construction), refine the batch
    /// fit in that family ([`muster::infer::inverse::refine_task_norms`]) and allocate
    /// `inverse` with the task-norm objective (default true; false keeps the squared
    /// surrogate).
    pub refine_norms: bool,
    /// Cap on the passes of that refinement (default 60).
    pub norm_passes: usize,
}

impl Default for InverseSettings {
    fn default() -> Self {
        InverseSettings {
            max_passes: 150,
            batch: 0,
            repetitions: 1,
            accuracy_passes: 30,
            warmup: 100,
            pool_steps: 0,
            oracle_tolerance: 0.0,
            refine_norms: true,
            norm_passes: 60,
        }
    }
}

impl InverseSettings {
    /// The batch learner's settings under these (the rest [`BatchConfig::default`]).
    pub fn batch_config(&self) -> BatchConfig {
        BatchConfig {
            max_passes: self.max_passes,
            batch: self.batch,
            pool_steps: self.pool_steps,
            oracle_tolerance: self.oracle_tolerance,
            ..BatchConfig::default()
        }
    }
}

/// The methods of the allocation-quality comparison, in report order: the three of the
/// paper, the two inverse learners and the oracle.
pub const ALL_METHODS: [&str; 6] = [
    "preference",
    "no_preference",
    "no_inherent_diversity",
    "inverse",
    "inverse_online",
    "oracle",
];

/// What a learner cost on the demonstrations of repetition 0 at `n_max`.
#[derive(Debug, Clone, Serialize)]
pub struct Cost {
    /// Wall-clock seconds.
    pub seconds: f64,
    /// Allocations asked of the oracle (0 for the CV formulas).
    pub oracle_calls: u64,
}

/// The gap between no preference and the oracle, and the share of it each method closes.
#[derive(Debug, Clone, Serialize)]
pub struct Gap {
    /// Mean error (over tasks and test teams) of no_preference.
    pub no_preference: f64,
    /// Mean error of the oracle.
    pub oracle: f64,
    /// The gap as a share of no_preference's error.
    pub relative: f64,
    /// Per method: `(E_no_preference − E_method) / (E_no_preference − E_oracle)`, `None`
    /// where the gap is zero.
    pub closed: BTreeMap<String, Option<f64>>,
}

/// The inverse batch fit of repetition 0 at `n_max`.
#[derive(Debug, Clone, Serialize)]
pub struct FitSummary {
    /// The loss at the start (uniform weights, no shift).
    pub start_loss: f64,
    /// The loss of the learned point (≥ 0).
    pub loss: f64,
    /// Its certified upper bound.
    pub loss_bound: f64,
    /// Passes made.
    pub passes: usize,
    /// Share of the last pass's solves proven optimal.
    pub optimal_share: f64,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            construction: Construction::Authors,
            params: WeightParams::default(),
            objective: None,
            scenarios: vec!["equal_perm".into()],
            repetitions: 20,
            n_max: 1000,
            step: 100,
            test_teams: 100,
            seed: 1,
            inverse: InverseSettings::default(),
            noise: Noise::None,
        }
    }
}

/// A Mann-Whitney comparison of two methods' errors on one task.
#[derive(Debug, Clone, Serialize)]
pub struct PairTest {
    /// First method.
    pub a: String,
    /// Second method.
    pub b: String,
    /// U1 of `a`.
    pub u: f64,
    /// Two-sided p-value.
    pub two_sided: f64,
    /// One-sided p-value, alternative: `b`'s errors are smaller than `a`'s.
    pub one_sided: f64,
}

/// The tests of one task.
#[derive(Debug, Clone, Serialize)]
pub struct TaskTests {
    /// Kruskal-Wallis H across the three methods.
    pub kruskal_h: f64,
    /// Kruskal-Wallis p-value.
    pub kruskal_p: f64,
    /// The pairs of Table I, in [`PAIRS`] order.
    pub pairs: Vec<PairTest>,
    /// preference vs inverse (alternative: inverse's errors are smaller).
    pub inverse: PairTest,
}

/// Results of one scenario.
#[derive(Debug, Clone, Serialize)]
pub struct ScenarioResults {
    /// Scenario name.
    pub scenario: String,
    /// The hidden weights W* (M×U).
    pub true_weights: Vec<Vec<f64>>,
    /// The expert's hidden target Y* (M×U).
    pub true_target: Vec<Vec<f64>>,
    /// (N, ordering accuracy) under the tie-insensitive rule.
    pub accuracy: Vec<(usize, f64)>,
    /// (N, ordering accuracy) under the authors' elementwise argsort rule.
    pub accuracy_argsort: Vec<(usize, f64)>,
    /// The learned weights of repetition 0 at `n_max`.
    pub learned_weights: Vec<Vec<f64>>,
    /// The no_inherent_diversity weights of the same model.
    pub no_inherent_weights: Vec<Vec<f64>>,
    /// The objective each method allocated with.
    pub objectives: BTreeMap<String, Objective>,
    /// `errors.<method>[task][team]`: the raw per-test-team errors.
    pub errors: BTreeMap<String, Vec<Vec<f64>>>,
    /// Per task: the tests as reported.
    pub p_values: Vec<TaskTests>,
    /// (N, ordering accuracy) of the inverse weights, tie-insensitive rule.
    pub accuracy_inverse: Vec<(usize, f64)>,
    /// (N, ordering accuracy) of the inverse weights, argsort rule.
    pub accuracy_inverse_argsort: Vec<(usize, f64)>,
    /// The inverse model's weights (rep 0, N = n_max), each row normalised to sum to 1.
    pub inverse_weights: Vec<Vec<f64>>,
    /// The inverse model's target.
    pub inverse_target: Vec<Vec<f64>>,
    /// The inverse batch fit.
    pub inverse_fit: FitSummary,
    /// The refinement of that fit in the task-norm family (its loss under the task-norm
    /// objective), when one was made ([`InverseSettings::refine_norms`]).
    pub inverse_refined: Option<FitSummary>,
    /// The no-preference-to-oracle gap and the share each method closes.
    pub gap: Gap,
    /// Mann-Whitney tests on the errors pooled over tasks: preference vs inverse and
    /// no_preference vs inverse (alternative: inverse's errors are smaller).
    pub pooled: Vec<PairTest>,
    /// Cost of each learner: `formulas` (the CV statistics and weights), `inverse`,
    /// `inverse_online`.
    pub cost: BTreeMap<String, Cost>,
}

/// All results.
#[derive(Debug, Clone, Serialize)]
pub struct Results {
    /// The settings.
    pub config: Config,
    /// Methods, in report order.
    pub methods: Vec<String>,
    /// Per scenario.
    pub scenarios: Vec<ScenarioResults>,
}
