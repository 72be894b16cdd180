//! Active selection of demonstrations against random selection
//! (`muster experiment paper --active`): how many demonstrations the inverse learner needs
//! to close 90 % and 95 % of the no-preference-to-oracle gap when the team the expert is
//! shown next is chosen by a committee, against teams drawn at random.
//!
//! Per scenario and repetition, with the simulated expert of the construction
//! ([`crate::sim::Expert::paper`], or [`crate::sim::Expert::authors`] shown any team of the
//! authors' σ):
//!
//! * **Reference.** `reference_demos` random demonstrations of a stream of their own give
//!   the no-preference model (Ŷ* their mean, W ≡ 1), allocated on `test_teams` teams
//!   drawn from the construction's σ; the oracle allocates them with the expert's own
//!   W*, Y* and objective. Per model, the **share of the gap closed** is
//!   `(e_np − e) / (e_np − e_oracle)`, `e` the mean over tasks and test teams of the
//!   weighted mismatch `‖W*⊙(Y* − XQ)‖₂ / ‖W*⊙Y*‖₂` (as in the paper study). The
//!   reference is common to both arms and every N, so the arms are compared on the same
//!   scale.
//! * **Arms.** Both start from the same `seed_demos` random demonstrations. Each next
//!   demonstration is the expert's allocation of one team of a pool of `pool` candidates
//!   drawn from σ (the same pools in both arms: each arm draws them from a generator of
//!   the same seed). `random` takes the pool's first team; `active` the team of highest
//!   disagreement ([`muster::infer::suggest::rank`]) among `committee` models of a
//!   Poisson bootstrap ([`muster::infer::confidence::Bootstrap`], as many replicates) of
//!   the CV formulas over the demonstrations so far, each allocating with the squared
//!   objective. The committee is the formulas' because it is cheap (a committee of
//!   inverse fits costs a fit per model per step); whether its choices help the inverse
//!   learner is what the study measures.
//! * **Checkpoints.** At each N of `checkpoints` the inverse batch learner is fitted on
//!   the arm's demonstrations (refined in the task-norm family where the expert minimises
//!   task norms, as in the paper study) and its share of the gap measured; the formula
//!   model (`preference`) of the same demonstrations is measured beside it.
//! * **Demonstrations needed** for a threshold: per repetition, the first checkpoint whose
//!   share reaches it (none: not reached by the last); the median over repetitions counts
//!   "not reached" as more than any checkpoint, and is itself "not reached" when more
//!   than half of the repetitions (the middle ones) do not reach it.
//!
//! What it assumes: active selection shifts the distribution of the demonstrated teams
//! away from σ, so the CV formulas' statistics (and the committee) describe a biased
//! sample; the inverse learner's loss does not depend on which teams are shown, only on
//! how informative they are.

mod report;

pub use report::write;

use super::paper::{construction_objective, weighted_mismatch, Construction, InverseSettings};
use crate::sim::{Expert, Noise, Scenario};
use muster::allocate::{AllocationOptions, Objective, Team};
use muster::demo::Demonstration;
use muster::error::{Error, Result};
use muster::infer::confidence::Bootstrap;
use muster::infer::inverse::BatchConfig;
use muster::infer::{suggest, Accumulator, Method, WeightParams};
use muster::matrix;
use muster::model::Model;
use nalgebra::DMatrix;
use rand::rngs::StdRng;
use rand::SeedableRng;
use serde::Serialize;
use std::time::{Duration, Instant};

/// The shares of the gap whose demonstrations needed are reported.
pub const THRESHOLDS: [f64; 2] = [0.90, 0.95];

/// Settings of the active-selection study.
#[derive(Debug, Clone, Serialize)]
pub struct Config {
    /// Which construction's expert and σ.
    pub construction: Construction,
    /// The weight formula of the committee and of the formula model.
    pub params: WeightParams,
    /// Scenarios (by name or custom JSON), in report order.
    pub scenarios: Vec<String>,
    /// Repetitions per scenario (default 10).
    pub repetitions: usize,
    /// The N at which the learners are measured, increasing (default 5, 10, 20, 40, 80,
    /// 160, 320, 640).
    pub checkpoints: Vec<usize>,
    /// Random demonstrations both arms start from (default 2).
    pub seed_demos: usize,
    /// Candidate teams per choice (default 20).
    pub pool: usize,
    /// Models of the committee, and replicates of its bootstrap (default 30).
    pub committee: usize,
    /// Test teams of the gap (default 50).
    pub test_teams: usize,
    /// Random demonstrations of the no-preference reference (default 1000).
    pub reference_demos: usize,
    /// Base seed.
    pub seed: u64,
    /// The inverse learner's settings (as in the paper study).
    pub inverse: InverseSettings,
    /// How the simulated expert errs.
    pub noise: Noise,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            construction: Construction::Paper,
            params: WeightParams::default(),
            scenarios: ["single", "unique", "equal", "close"]
                .map(String::from)
                .to_vec(),
            repetitions: 10,
            checkpoints: vec![5, 10, 20, 40, 80, 160, 320, 640],
            seed_demos: 2,
            pool: 20,
            committee: 30,
            test_teams: 50,
            reference_demos: 1000,
            seed: 1,
            inverse: InverseSettings::default(),
            noise: Noise::None,
        }
    }
}

/// How an arm chooses the next team.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Selection {
    /// The pool's first team: a team drawn at random.
    Random,
    /// The pool's team of highest committee disagreement.
    Active,
}

/// The demonstrations needed to reach one threshold.
#[derive(Debug, Clone, Serialize)]
pub struct Needed {
    /// The share of the gap.
    pub threshold: f64,
    /// Per repetition: the first checkpoint that reaches it (`None`: none does).
    pub per_repetition: Vec<Option<usize>>,
    /// The median over repetitions (`None`: not reached by the middle repetitions).
    pub median: Option<f64>,
}

/// One arm of one scenario.
#[derive(Debug, Clone, Serialize)]
pub struct Arm {
    /// How it chose.
    pub selection: Selection,
    /// `closed[rep][k]`: the inverse learner's share of the gap at checkpoint `k`.
    pub closed: Vec<Vec<f64>>,
    /// `formula_closed[rep][k]`: the formula model's (`preference`).
    pub formula_closed: Vec<Vec<f64>>,
    /// Per threshold of [`THRESHOLDS`].
    pub needed: Vec<Needed>,
    /// Mean disagreement of the teams chosen (active) or of none (random: not ranked).
    pub mean_disagreement: Option<f64>,
    /// Wall-clock seconds: choosing teams (the committee's ranking).
    pub choose_seconds: f64,
    /// Wall-clock seconds: the inverse fits at the checkpoints.
    pub fit_seconds: f64,
}

/// One scenario: both arms.
#[derive(Debug, Clone, Serialize)]
pub struct ScenarioResults {
    /// Scenario name.
    pub scenario: String,
    /// Random selection.
    pub random: Arm,
    /// Active selection.
    pub active: Arm,
    /// Per repetition: the reference's mean errors (no preference, oracle).
    pub reference: Vec<(f64, f64)>,
}

impl ScenarioResults {
    /// Active's median demonstrations needed over random's, per threshold (`None` where
    /// either is not reached).
    pub fn ratios(&self) -> Vec<Option<f64>> {
        self.active
            .needed
            .iter()
            .zip(&self.random.needed)
            .map(|(a, r)| Some(a.median? / r.median?))
            .collect()
    }
}

/// The study's results.
#[derive(Debug, Clone, Serialize)]
pub struct Results {
    /// The settings.
    pub config: Config,
    /// Per scenario.
    pub scenarios: Vec<ScenarioResults>,
    /// Wall-clock seconds of the whole study.
    pub seconds: f64,
}

/// Refuse settings the study cannot run.
pub fn validate(cfg: &Config) -> Result<()> {
    let increasing = cfg.checkpoints.windows(2).all(|w| w[0] < w[1]);
    if cfg.checkpoints.is_empty() || !increasing {
        return Err(Error::Invalid(format!(
            "checkpoints must be increasing and at least one: {:?}",
            cfg.checkpoints
        )));
    }
    if cfg.seed_demos == 0 || cfg.seed_demos > cfg.checkpoints[0] {
        return Err(Error::Invalid(format!(
            "seed_demos must be in 1..={} (the first checkpoint), not {}",
            cfg.checkpoints[0], cfg.seed_demos
        )));
    }
    if cfg.repetitions == 0 || cfg.pool == 0 || cfg.committee < 2 || cfg.test_teams == 0 {
        return Err(Error::Invalid(
            "need repetitions ≥ 1, pool ≥ 1, committee ≥ 2 and test_teams ≥ 1".into(),
        ));
    }
    if cfg.reference_demos == 0 {
        return Err(Error::Invalid("need reference_demos ≥ 1".into()));
    }
    cfg.params.validate()?;
    for s in &cfg.scenarios {
        s.parse::<Scenario>()?.weight_matrix(3, 3)?;
    }
    Ok(())
}

/// Work units (demonstrations of both arms and of the references) for progress.
pub fn work(cfg: &Config) -> usize {
    let last = cfg.checkpoints.last().copied().unwrap_or(0);
    cfg.scenarios.len() * cfg.repetitions * (2 * last + cfg.reference_demos)
}

/// Run the study; scenarios run on parallel threads, `tick` once per demonstration.
pub fn run(cfg: &Config, tick: &(dyn Fn() + Sync)) -> Result<Results> {
    validate(cfg)?;
    let t = Instant::now();
    let scenarios = crate::experiment::per_scenario(&cfg.scenarios, |name, index| {
        run_scenario(cfg, name, index, tick)
    })?;
    Ok(Results {
        config: cfg.clone(),
        scenarios,
        seconds: t.elapsed().as_secs_f64(),
    })
}

/// A seed of repetition `rep` of scenario `index` for the stream `what`.
fn seed_of(cfg: &Config, index: usize, rep: usize, what: u64) -> u64 {
    cfg.seed.wrapping_mul(0x9e37_79b9_7f4a_7c15)
        ^ ((index as u64) << 40)
        ^ ((rep as u64) << 16)
        ^ what
}

/// The expert of `scenario` under the construction, with the study's noise.
fn expert_for(cfg: &Config, scenario: &Scenario, index: usize) -> Result<Expert> {
    let mut expert = match cfg.construction {
        Construction::Paper => Expert::paper(scenario)?,
        Construction::Authors => Expert::authors(scenario, seed_of(cfg, index, 0, 0xa7))?,
    };
    expert.noise = cfg.noise;
    Ok(expert)
}

/// One scenario: per repetition its gauge (test teams and reference), then both arms.
fn run_scenario(
    cfg: &Config,
    name: &str,
    index: usize,
    tick: &(dyn Fn() + Sync),
) -> Result<ScenarioResults> {
    let scenario: Scenario = name.parse()?;
    let expert = expert_for(cfg, &scenario, index)?;
    let mut arms = [Selection::Random, Selection::Active].map(|s| ArmRuns::new(s, cfg));
    let mut reference = Vec::new();
    for rep in 0..cfg.repetitions {
        let gauge = Gauge::new(cfg, &expert, index, rep, tick)?;
        reference.push((gauge.no_preference, gauge.oracle));
        for arm in &mut arms {
            arm.repetition(cfg, &expert, &gauge, index, rep, tick)?;
        }
    }
    let [random, active] = arms.map(|a| a.finish(&cfg.checkpoints));
    Ok(ScenarioResults {
        scenario: name.to_string(),
        random,
        active,
        reference,
    })
}

/// The test teams of one repetition and the reference errors of its gap.
struct Gauge {
    /// The expert's W* and Y* as rows, for the mismatch.
    weights: Vec<Vec<f64>>,
    y_star: Vec<Vec<f64>>,
    teams: Vec<Team>,
    no_preference: f64,
    oracle: f64,
}

impl Gauge {
    fn new(
        cfg: &Config,
        expert: &Expert,
        index: usize,
        rep: usize,
        tick: &(dyn Fn() + Sync),
    ) -> Result<Gauge> {
        let mut rng = StdRng::seed_from_u64(seed_of(cfg, index, rep, 0x7e57));
        let teams = (0..cfg.test_teams)
            .map(|_| {
                Team::new(
                    expert.setup.draw_team(&mut rng),
                    expert.setup.available.clone(),
                )
            })
            .collect::<Result<Vec<_>>>()?;
        let mut acc = Accumulator::new();
        for d in expert.demonstrations(cfg.reference_demos, seed_of(cfg, index, rep, 0x4ef)) {
            acc.add(&d?)?;
            tick();
        }
        let st = acc.statistics().expect("reference demonstrations seen");
        let model = Model::from_statistics(&st, cfg.params, 1);
        let mut gauge = Gauge {
            weights: matrix::to_rows(&expert.weights),
            y_star: matrix::to_rows(&expert.y_star),
            teams,
            no_preference: 0.0,
            oracle: 0.0,
        };
        let opts = options(objective_of_construction(cfg, Method::NoPreference))
            .method(Method::NoPreference);
        gauge.no_preference = gauge.error(|t| Ok(model.allocate(t, &opts)?.x))?;
        gauge.oracle = gauge.error(|t| expert.allocate(t.q()))?;
        Ok(gauge)
    }

    /// The mean weighted mismatch over tasks and test teams of `allocate`'s teams.
    fn error(&self, allocate: impl Fn(&Team) -> Result<DMatrix<u32>>) -> Result<f64> {
        let (w, y_star) = (&self.weights, &self.y_star);
        let mut sum = 0.0;
        for team in &self.teams {
            let y = allocate(team)?.map(f64::from) * team.q();
            for m in 0..w.len() {
                let row: Vec<f64> = y.row(m).iter().copied().collect();
                sum += weighted_mismatch(&w[m], &y_star[m], &row);
            }
        }
        Ok(sum / (self.teams.len() * w.len()) as f64)
    }

    /// The share of the gap a model's mean error `e` closes.
    fn closed(&self, e: f64) -> f64 {
        let gap = self.no_preference - self.oracle;
        if gap > 0.0 {
            (self.no_preference - e) / gap
        } else {
            1.0
        }
    }
}

/// Allocation options of the study: `objective`, a 5 s limit.
fn options(objective: Objective) -> AllocationOptions {
    AllocationOptions::new()
        .objective(objective)
        .time_limit(Duration::from_secs(5))
}

/// The objective `method` allocates with under the construction (as in the paper study).
fn objective_of_construction(cfg: &Config, method: Method) -> Objective {
    construction_objective(None, cfg.construction, method)
}

/// One arm's runs over the repetitions.
struct ArmRuns {
    selection: Selection,
    batch: BatchConfig,
    closed: Vec<Vec<f64>>,
    formula_closed: Vec<Vec<f64>>,
    disagreement: (f64, usize),
    choose_seconds: f64,
    fit_seconds: f64,
}

impl ArmRuns {
    fn new(selection: Selection, cfg: &Config) -> ArmRuns {
        ArmRuns {
            selection,
            batch: BatchConfig {
                threads: 1,
                ..cfg.inverse.batch_config()
            },
            closed: Vec::new(),
            formula_closed: Vec::new(),
            disagreement: (0.0, 0),
            choose_seconds: 0.0,
            fit_seconds: 0.0,
        }
    }

    /// One repetition: demonstrations up to the last checkpoint, measured at each.
    fn repetition(
        &mut self,
        cfg: &Config,
        expert: &Expert,
        gauge: &Gauge,
        index: usize,
        rep: usize,
        tick: &(dyn Fn() + Sync),
    ) -> Result<()> {
        let mut seeds = StdRng::seed_from_u64(seed_of(cfg, index, rep, 0x5eed));
        let mut pools = StdRng::seed_from_u64(seed_of(cfg, index, rep, 0x9001));
        let mut noise = StdRng::seed_from_u64(seed_of(cfg, index, rep, 0x401e));
        let mut boot = Bootstrap::new(cfg.committee, seed_of(cfg, index, rep, 0xb007))?;
        let mut demos: Vec<Demonstration> = Vec::new();
        let (mut closed, mut formula) = (Vec::new(), Vec::new());
        let formula_opts = options(objective_of_construction(cfg, Method::Preference));
        for &n in &cfg.checkpoints {
            while demos.len() < n {
                let q = if demos.len() < cfg.seed_demos {
                    expert.setup.draw_team(&mut seeds)
                } else {
                    self.choose(cfg, expert, &boot, &mut pools)?
                };
                let x = expert.allocate_noisy(&q, &mut noise)?;
                let d = Demonstration::new(q, x, Some(expert.setup.available.clone()))?;
                boot.add(&d)?;
                demos.push(d);
                tick();
            }
            let t = Instant::now();
            let (fit, refined) =
                super::paper::fit_inverse(&cfg.inverse, expert.objective, &demos, &self.batch)?;
            self.fit_seconds += t.elapsed().as_secs_f64();
            let st = boot.point().statistics().expect("demonstrations seen");
            let model = match &refined {
                Some(r) => r.model(&fit, &st, cfg.params, 1),
                None => fit.model(&st, cfg.params, 1),
            };
            let opts = options(model.objective());
            closed.push(gauge.closed(gauge.error(|t| Ok(model.allocate(t, &opts)?.x))?));
            let formulas = Model::from_statistics(&st, cfg.params, 1);
            formula
                .push(gauge.closed(gauge.error(|t| Ok(formulas.allocate(t, &formula_opts)?.x))?));
        }
        self.closed.push(closed);
        self.formula_closed.push(formula);
        Ok(())
    }

    /// The next team: a pool drawn from σ, then its first team or its most disputed one.
    fn choose(
        &mut self,
        cfg: &Config,
        expert: &Expert,
        boot: &Bootstrap,
        pools: &mut StdRng,
    ) -> Result<DMatrix<f64>> {
        let pool: Vec<DMatrix<f64>> = (0..cfg.pool)
            .map(|_| expert.setup.draw_team(pools))
            .collect();
        if self.selection == Selection::Random {
            return Ok(pool.into_iter().next().expect("a pool of at least one"));
        }
        let t = Instant::now();
        let teams = pool
            .iter()
            .map(|q| Team::new(q.clone(), expert.setup.available.clone()))
            .collect::<Result<Vec<_>>>()?;
        let ranked = match suggest::rank(
            boot.replicates(),
            Method::Preference,
            &cfg.params,
            &teams,
            cfg.committee,
            &options(Objective::Squared),
        ) {
            Ok(r) => r,
            // Too few replicates with demonstrations to compare: no preference among the
            // pool, so its first team.
            Err(Error::NoModel(_)) => Vec::new(),
            Err(e) => return Err(e),
        };
        self.choose_seconds += t.elapsed().as_secs_f64();
        let pick = ranked.first().map_or(0, |s| {
            self.disagreement.0 += s.disagreement;
            self.disagreement.1 += 1;
            s.team
        });
        Ok(pool.into_iter().nth(pick).expect("a team of the pool"))
    }

    fn finish(self, checkpoints: &[usize]) -> Arm {
        let needed = THRESHOLDS
            .iter()
            .map(|&threshold| needed(&self.closed, checkpoints, threshold))
            .collect();
        Arm {
            selection: self.selection,
            closed: self.closed,
            formula_closed: self.formula_closed,
            needed,
            mean_disagreement: (self.disagreement.1 > 0)
                .then(|| self.disagreement.0 / self.disagreement.1 as f64),
            choose_seconds: self.choose_seconds,
            fit_seconds: self.fit_seconds,
        }
    }
}

/// The demonstrations needed to reach `threshold` (see the module's conventions).
pub fn needed(closed: &[Vec<f64>], checkpoints: &[usize], threshold: f64) -> Needed {
    let per_repetition: Vec<Option<usize>> = closed
        .iter()
        .map(|curve| {
            curve
                .iter()
                .zip(checkpoints)
                .find(|(c, _)| **c >= threshold)
                .map(|(_, &n)| n)
        })
        .collect();
    Needed {
        threshold,
        median: median_reached(&per_repetition),
        per_repetition,
    }
}

/// The median of counts where `None` is larger than any count; `None` when a middle
/// value is.
pub fn median_reached(values: &[Option<usize>]) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let mut v: Vec<Option<usize>> = values.to_vec();
    // `None` sorts after every `Some`.
    v.sort_by_key(|x| (x.is_none(), *x));
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2].map(|x| x as f64)
    } else {
        Some((v[n / 2 - 1]? as f64 + v[n / 2]? as f64) / 2.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The median with "not reached": by hand.
    #[test]
    fn the_median_counts_not_reached_as_larger_than_any_checkpoint() {
        assert_eq!(median_reached(&[Some(10), None, Some(20)]), Some(20.0));
        assert_eq!(median_reached(&[Some(10), None, None]), None);
        assert_eq!(
            median_reached(&[Some(40), Some(10), Some(20), Some(80)]),
            Some(30.0)
        );
        assert_eq!(median_reached(&[Some(10), Some(20), None, None]), None);
        assert_eq!(median_reached(&[]), None);
    }

    /// The first checkpoint that reaches the threshold, per repetition.
    #[test]
    fn the_demonstrations_needed_are_the_first_checkpoint_at_the_threshold() {
        let closed = vec![
            vec![0.5, 0.92, 0.96],
            vec![0.91, 0.89, 0.94],
            vec![0.1, 0.2, 0.3],
        ];
        let n = needed(&closed, &[5, 10, 20], 0.9);
        assert_eq!(n.per_repetition, [Some(10), Some(5), None]);
        assert_eq!(n.median, Some(10.0));
        let n = needed(&closed, &[5, 10, 20], 0.95);
        assert_eq!(n.per_repetition, [Some(20), None, None]);
        assert_eq!(n.median, None);
    }

    /// Settings the study cannot run are refused with the reason.
    #[test]
    fn bad_settings_are_refused() {
        let ok = Config::default();
        assert!(validate(&ok).is_ok());
        for bad in [
            Config {
                checkpoints: vec![],
                ..ok.clone()
            },
            Config {
                checkpoints: vec![10, 5],
                ..ok.clone()
            },
            Config {
                seed_demos: 0,
                ..ok.clone()
            },
            Config {
                seed_demos: 6,
                ..ok.clone()
            },
            Config {
                committee: 1,
                ..ok.clone()
            },
            Config {
                pool: 0,
                ..ok.clone()
            },
            Config {
                scenarios: vec!["nonesuch".into()],
                ..ok.clone()
            },
        ] {
            assert!(matches!(validate(&bad), Err(Error::Invalid(_))), "{bad:?}");
        }
    }
}
