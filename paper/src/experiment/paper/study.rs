//! The study runner: per scenario, learn from the expert's demonstrations, measure the
//! ordering accuracy, allocate the test teams with each method and test the errors.

use super::{
    Config, Construction, Cost, FitSummary, Gap, PairTest, Results, ScenarioResults, TaskTests,
    ALL_METHODS, PAIRS,
};
use crate::experiment::{method_name, METHODS};
use crate::sim::{self, AuthorsStudy, Expert, Scenario};
use crate::stats::{self, Alternative};
use muster::allocate::{AllocationOptions, Objective, Team};
use muster::demo::Demonstration;
use muster::error::{Error, Result};
use muster::infer::inverse::{self, BatchConfig, Fit, NormConfig, NormFit, Online, OnlineConfig};
use muster::infer::{Accumulator, Method, Statistics};
use muster::matrix;
use muster::model::Model;
use nalgebra::DMatrix;
use rand::rngs::StdRng;
use rand::SeedableRng;
use std::collections::BTreeMap;
use std::time::Instant;

/// `‖W*⊙(Y* − XQ)‖₂ / ‖W*⊙Y*‖₂` for one task.
pub fn weighted_mismatch(w: &[f64], y_star: &[f64], y: &[f64]) -> f64 {
    let num: f64 = (0..w.len())
        .map(|u| (w[u] * (y_star[u] - y[u])).powi(2))
        .sum::<f64>()
        .sqrt();
    let den: f64 = (0..w.len())
        .map(|u| (w[u] * y_star[u]).powi(2))
        .sum::<f64>()
        .sqrt();
    if den > 0.0 {
        num / den
    } else {
        0.0
    }
}

/// The objective `method` allocates with under `cfg`.
pub fn objective_of(cfg: &Config, method: Method) -> Objective {
    construction_objective(cfg.objective, cfg.construction, method)
}

/// The objective `method` allocates with: `objective` where given, else the
/// construction's own for it.
pub fn construction_objective(
    objective: Option<Objective>,
    construction: Construction,
    method: Method,
) -> Objective {
    match (objective, construction, method) {
        (Some(o), _, _) => o,
        (None, Construction::Paper, _) => Objective::Squared,
        (None, Construction::Authors, Method::NoPreference) => Objective::Squared,
        (None, Construction::Authors, _) => Objective::TaskNorms,
    }
}

/// Mann-Whitney U of `x` (method `a`) against `y` (method `b`), two-sided and one-sided
/// (alternative: `b`'s errors are smaller); an undefined test reports p = 1.
pub fn pair_test(a: &str, b: &str, x: &[f64], y: &[f64]) -> PairTest {
    let two = stats::mann_whitney_u_alt(x, y, Alternative::TwoSided);
    let one = stats::mann_whitney_u_alt(x, y, Alternative::Greater);
    PairTest {
        a: a.into(),
        b: b.into(),
        u: two.as_ref().map(|r| r.statistic).unwrap_or(f64::NAN),
        two_sided: two.map(|r| r.pvalue).unwrap_or(1.0),
        one_sided: one.map(|r| r.pvalue).unwrap_or(1.0),
    }
}

/// The statistical tests of one task: Kruskal-Wallis across methods and the pairwise
/// Mann-Whitney U tests of the paper's Table I, over the per-test-team errors (in
/// [`METHODS`] order). Where a test is undefined (every value identical) its p-value is
/// reported as 1.
pub fn task_tests(errors: &BTreeMap<String, Vec<Vec<f64>>>, task: usize) -> TaskTests {
    let sample = |m: Method| errors[method_name(m)][task].as_slice();
    let groups: Vec<&[f64]> = METHODS.iter().map(|&m| sample(m)).collect();
    let (kruskal_h, kruskal_p) = match stats::kruskal(&groups) {
        Ok(r) => (r.statistic, r.pvalue),
        Err(_) => (0.0, 1.0),
    };
    let pairs = PAIRS
        .iter()
        .map(|&(a, b)| pair_test(method_name(a), method_name(b), sample(a), sample(b)))
        .collect();
    let inverse = match errors.get("inverse") {
        Some(e) => pair_test(
            "preference",
            "inverse",
            sample(Method::Preference),
            &e[task],
        ),
        None => pair_test("preference", "inverse", &[], &[]),
    };
    TaskTests {
        kruskal_h,
        kruskal_p,
        pairs,
        inverse,
    }
}

fn rep_seed(cfg: &Config, index: usize, rep: usize) -> u64 {
    cfg.seed.wrapping_mul(1_000_003) ^ ((index as u64) << 32) ^ rep as u64
}

/// Counts of ordered tasks (tie-insensitive) and the summed argsort agreement.
fn ordering(w: &[Vec<f64>], truth: &DMatrix<f64>) -> (usize, f64) {
    let ordered = sim::tasks_ordered(w, truth).iter().filter(|&&b| b).count();
    let agree = w
        .iter()
        .enumerate()
        .map(|(m, row)| {
            let t: Vec<f64> = truth.row(m).iter().copied().collect();
            sim::argsort_agreement(row, &t)
        })
        .sum();
    (ordered, agree)
}

fn learn(demos: &[Demonstration]) -> Result<Accumulator> {
    let mut acc = Accumulator::new();
    for d in demos {
        acc.add(d)?;
    }
    Ok(acc)
}

/// The batch learner's settings in the study.
fn batch_config(cfg: &Config) -> BatchConfig {
    cfg.inverse.batch_config()
}

/// The batch fit of `demos` under `inv` and, where the expert minimises task norms and
/// [`super::InverseSettings::refine_norms`] holds, its refinement in that family.
pub(crate) fn fit_inverse(
    inv: &super::InverseSettings,
    expert: Objective,
    demos: &[Demonstration],
    batch: &BatchConfig,
) -> Result<(Fit, Option<NormFit>)> {
    let fit = inverse::fit(demos, batch)?;
    let refined = if inv.refine_norms && expert == Objective::TaskNorms {
        let nc = NormConfig {
            max_passes: inv.norm_passes,
            ..NormConfig::default()
        };
        Some(inverse::refine_task_norms(demos, &fit, &nc)?)
    } else {
        None
    };
    Ok((fit, refined))
}

/// Ordering counts of the inverse weights learned from `demos`.
fn inverse_ordering(
    cfg: &Config,
    demos: &[Demonstration],
    truth: &DMatrix<f64>,
) -> Result<(usize, f64)> {
    let bc = BatchConfig {
        max_passes: cfg.inverse.accuracy_passes.min(cfg.inverse.max_passes),
        ..batch_config(cfg)
    };
    let fit = inverse::fit(demos, &bc)?;
    let st = learn(demos)?.statistics().expect("demonstrations seen");
    let model = fit.model(&st, cfg.params, 1);
    Ok(ordering(&model.weights, truth))
}

/// (N, accuracy) points.
type Curve = Vec<(usize, f64)>;

/// Tallies of ordering accuracy at each N.
struct Orderings {
    ordered: Vec<usize>,
    agree: Vec<f64>,
}

impl Orderings {
    fn new(steps: usize) -> Orderings {
        Orderings {
            ordered: vec![0; steps],
            agree: vec![0.0; steps],
        }
    }
    fn add(&mut self, k: usize, (o, a): (usize, f64)) {
        self.ordered[k] += o;
        self.agree[k] += a;
    }
    fn rates(&self, steps: &[usize], per_n: f64) -> (Curve, Curve) {
        (
            steps
                .iter()
                .zip(&self.ordered)
                .map(|(&n, &c)| (n, c as f64 / per_n))
                .collect(),
            steps
                .iter()
                .zip(&self.agree)
                .map(|(&n, &a)| (n, a / per_n))
                .collect(),
        )
    }
}

/// What repetition 0 at `n_max` leaves for the allocation comparison.
struct Learned {
    expert: Expert,
    demos: Vec<Demonstration>,
    teams: Vec<DMatrix<f64>>,
}

/// The ordering-accuracy curves of one scenario.
struct Curves {
    /// Of the formulas' weights, tie-insensitive rule.
    accuracy: Curve,
    /// Of the formulas' weights, argsort rule.
    argsort: Curve,
    /// Of the inverse weights, tie-insensitive rule (empty when not measured).
    inverse: Curve,
    /// Of the inverse weights, argsort rule (empty when not measured).
    inverse_argsort: Curve,
}

/// The ordering-accuracy sweep of one scenario over the repetitions and the N at which
/// accuracy is measured, with its tallies.
struct Sweep<'a> {
    cfg: &'a Config,
    /// The scenario's position in the study (part of the seeds).
    index: usize,
    /// The N at which accuracy is measured.
    steps: Vec<usize>,
    /// Repetitions whose ordering accuracy is also measured with the inverse weights.
    inverse_reps: usize,
    /// Tallies of the formulas' weights.
    cv: Orderings,
    /// Tallies of the inverse weights.
    inv: Orderings,
    /// Called once per demonstration.
    tick: &'a (dyn Fn() + Sync),
}

impl<'a> Sweep<'a> {
    /// A sweep with empty tallies at N = step, 2·step, …, n_max.
    fn new(cfg: &'a Config, index: usize, tick: &'a (dyn Fn() + Sync)) -> Sweep<'a> {
        let steps: Vec<usize> = (1..=cfg.n_max / cfg.step).map(|k| k * cfg.step).collect();
        Sweep {
            cfg,
            index,
            cv: Orderings::new(steps.len()),
            inv: Orderings::new(steps.len()),
            steps,
            inverse_reps: cfg.inverse.repetitions.min(cfg.repetitions),
            tick,
        }
    }

    /// Tally the orderings at step `k` of repetition `rep`: the formulas' weights from
    /// `st`, and (in the inverse repetitions) the inverse weights learned from `demos`.
    fn tally(
        &mut self,
        k: usize,
        rep: usize,
        st: &Statistics,
        demos: &[Demonstration],
        truth: &DMatrix<f64>,
    ) -> Result<()> {
        let weights = st.weights(Method::Preference, &self.cfg.params);
        self.cv.add(k, ordering(&weights, truth));
        if rep < self.inverse_reps {
            self.inv.add(k, inverse_ordering(self.cfg, demos, truth)?);
        }
        Ok(())
    }

    /// The paper's construction: one stream of demonstrations per repetition, read at
    /// every N; independent test teams.
    fn paper(&mut self, scenario: &Scenario) -> Result<Learned> {
        let cfg = self.cfg;
        let mut expert = Expert::paper(scenario)?;
        expert.noise = cfg.noise;
        let mut demos0 = None;
        for rep in 0..cfg.repetitions {
            let kept = self.paper_repetition(&expert, rep)?;
            if rep == 0 {
                demos0 = Some(kept);
            }
        }
        let demos = demos0.ok_or_else(|| Error::Invalid("no repetitions".into()))?;
        let mut rng = StdRng::seed_from_u64(cfg.seed ^ 0x7e57_0000 ^ self.index as u64);
        let teams = (0..cfg.test_teams)
            .map(|_| expert.setup.draw_team(&mut rng))
            .collect();
        Ok(Learned {
            expert,
            demos,
            teams,
        })
    }

    /// One repetition of the paper's construction; the demonstrations kept (those of
    /// repetition 0 and of the inverse repetitions).
    fn paper_repetition(&mut self, expert: &Expert, rep: usize) -> Result<Vec<Demonstration>> {
        let mut acc = Accumulator::new();
        let mut kept = Vec::new();
        let mut next = 0;
        let seed = rep_seed(self.cfg, self.index, rep);
        for (i, d) in expert.demonstrations(self.cfg.n_max, seed).enumerate() {
            let d = d?;
            acc.add(&d)?;
            if rep == 0 || rep < self.inverse_reps {
                kept.push(d);
            }
            if next < self.steps.len() && i + 1 == self.steps[next] {
                let st = acc.statistics().expect("demonstrations seen");
                self.tally(next, rep, &st, &kept, &expert.weights)?;
                next += 1;
            }
            (self.tick)();
        }
        Ok(kept)
    }

    /// The authors' construction: a pool per (repetition, N); the test teams from the
    /// pool of repetition 0 at `n_max`.
    fn authors(&mut self, scenario: &Scenario) -> Result<Learned> {
        let cfg = self.cfg;
        let tick = self.tick;
        let steps = self.steps.clone();
        let mut last = None;
        for rep in 0..cfg.repetitions {
            for (k, &n) in steps.iter().enumerate() {
                let study = AuthorsStudy::new(scenario, n, rep_seed(cfg, self.index, rep))?
                    .with_noise(cfg.noise);
                let demos = study
                    .demonstrations()
                    .inspect(|_| tick())
                    .collect::<Result<Vec<_>>>()?;
                let st = learn(&demos)?.statistics().expect("demonstrations seen");
                self.tally(k, rep, &st, &demos, &study.expert.weights)?;
                if rep == 0 && n == *steps.last().expect("steps") {
                    last = Some((study, demos));
                }
            }
        }
        let (study, demos) = last.ok_or_else(|| Error::Invalid("no repetitions".into()))?;
        let teams = study.test_teams(cfg.test_teams);
        Ok(Learned {
            expert: study.expert,
            demos,
            teams,
        })
    }

    /// The accuracy curves of a scenario of `tasks` tasks.
    fn curves(&self, tasks: usize) -> Curves {
        let per_n = (tasks * self.cfg.repetitions) as f64;
        let (accuracy, argsort) = self.cv.rates(&self.steps, per_n);
        let (inverse, inverse_argsort) = if self.inverse_reps > 0 {
            self.inv
                .rates(&self.steps, (tasks * self.inverse_reps) as f64)
        } else {
            (Vec::new(), Vec::new())
        };
        Curves {
            accuracy,
            argsort,
            inverse,
            inverse_argsort,
        }
    }
}

/// The learners on the demonstrations of repetition 0 at `n_max`, and what they cost.
struct Learners {
    /// The CV formulas' model.
    model: Model,
    /// The batch inverse fit.
    fit: Fit,
    /// Its refinement in the task-norm family, when one was made.
    refined: Option<NormFit>,
    /// The model of `inverse` (the refined fit's where there is one).
    inverse_model: Model,
    /// The objective `inverse` allocates with.
    inverse_objective: Objective,
    /// The model of one online pass.
    online_model: Model,
    /// Per learner: `formulas`, `inverse`, `inverse_online`.
    cost: BTreeMap<String, Cost>,
}

impl Learners {
    /// Fit every learner on `demos` (the expert's, for its objective) and time each.
    fn fit(cfg: &Config, expert: &Expert, demos: &[Demonstration]) -> Result<Learners> {
        let params = cfg.params;
        let t = Instant::now();
        let st = learn(demos)?.statistics().expect("demonstrations seen");
        let model = Model::from_statistics(&st, params, 1);
        let formulas = Cost {
            seconds: t.elapsed().as_secs_f64(),
            oracle_calls: 0,
        };
        let (fit, refined) =
            fit_inverse(&cfg.inverse, expert.objective, demos, &batch_config(cfg))?;
        let inverse_model = match &refined {
            Some(r) => r.model(&fit, &st, params, 1),
            None => fit.model(&st, params, 1),
        };
        let inverse_objective = inverse_model.objective();
        let t = Instant::now();
        let online = Online::one_pass(
            demos,
            cfg.inverse.warmup,
            OnlineConfig {
                oracle_tolerance: cfg.inverse.oracle_tolerance,
                ..OnlineConfig::default()
            },
        )?;
        let online_fit = online.fit();
        let online_model = online_fit.model(&st, params, 1);
        let mut cost = BTreeMap::new();
        cost.insert("formulas".to_string(), formulas);
        cost.insert(
            "inverse".to_string(),
            Cost {
                seconds: fit.seconds + refined.as_ref().map_or(0.0, |r| r.seconds),
                oracle_calls: fit.oracle_calls + refined.as_ref().map_or(0, |r| r.oracle_calls),
            },
        );
        cost.insert(
            "inverse_online".to_string(),
            Cost {
                seconds: t.elapsed().as_secs_f64(),
                oracle_calls: online_fit.oracle_calls,
            },
        );
        Ok(Learners {
            model,
            fit,
            refined,
            inverse_model,
            inverse_objective,
            online_model,
            cost,
        })
    }
}

/// Each method's allocation of test team `q`, in [`ALL_METHODS`] order.
fn allocations(
    cfg: &Config,
    expert: &Expert,
    learners: &Learners,
    q: &DMatrix<f64>,
) -> Result<Vec<(&'static str, DMatrix<u32>)>> {
    let limit = std::time::Duration::from_secs(5);
    let team = Team::new(q.clone(), expert.setup.available.clone())?;
    let mut teams: Vec<(&str, DMatrix<u32>)> = Vec::new();
    for &method in &METHODS {
        let opts = AllocationOptions::new()
            .method(method)
            .objective(objective_of(cfg, method))
            .time_limit(limit);
        teams.push((
            method_name(method),
            learners.model.allocate(&team, &opts)?.x,
        ));
    }
    let squared = AllocationOptions::new()
        .objective(Objective::Squared)
        .time_limit(limit);
    let inverse_opts = AllocationOptions::new()
        .objective(learners.inverse_objective)
        .time_limit(limit);
    teams.push((
        "inverse",
        learners.inverse_model.allocate(&team, &inverse_opts)?.x,
    ));
    teams.push((
        "inverse_online",
        learners.online_model.allocate(&team, &squared)?.x,
    ));
    teams.push(("oracle", expert.allocate(q)?));
    Ok(teams)
}

/// errors.<method>[task][team]: the weighted mismatch of each method's allocation of
/// each test team; `tick` is called once per test team.
fn allocation_errors(
    cfg: &Config,
    expert: &Expert,
    test_teams: &[DMatrix<f64>],
    learners: &Learners,
    tick: &(dyn Fn() + Sync),
) -> Result<BTreeMap<String, Vec<Vec<f64>>>> {
    let (m_n, u_n) = (expert.setup.tasks, expert.setup.traits());
    let w_true = matrix::to_rows(&expert.weights);
    let y_true = matrix::to_rows(&expert.y_star);
    let mut errors: BTreeMap<String, Vec<Vec<f64>>> = ALL_METHODS
        .iter()
        .map(|&m| (m.to_string(), vec![Vec::new(); m_n]))
        .collect();
    for q in test_teams {
        for (name, x) in allocations(cfg, expert, learners, q)? {
            let y = x.map(|v| v as f64) * q;
            let e = errors.get_mut(name).expect("method");
            for m in 0..m_n {
                let yrow: Vec<f64> = (0..u_n).map(|u| y[(m, u)]).collect();
                e[m].push(weighted_mismatch(&w_true[m], &y_true[m], &yrow));
            }
        }
        tick();
    }
    Ok(errors)
}

/// The errors of method `name` pooled over tasks and test teams.
fn pooled_errors(errors: &BTreeMap<String, Vec<Vec<f64>>>, name: &str) -> Vec<f64> {
    errors[name].iter().flatten().copied().collect()
}

/// The no-preference-to-oracle gap and the share of it each method closes.
fn gap(errors: &BTreeMap<String, Vec<Vec<f64>>>) -> Gap {
    let mean_of = |name: &str| crate::experiment::mean(&pooled_errors(errors, name));
    let (np, or) = (mean_of("no_preference"), mean_of("oracle"));
    let closed = ALL_METHODS
        .iter()
        .map(|&m| {
            let share = (np - or > 0.0).then(|| (np - mean_of(m)) / (np - or));
            (m.to_string(), share)
        })
        .collect();
    Gap {
        no_preference: np,
        oracle: or,
        relative: if np > 0.0 { (np - or) / np } else { 0.0 },
        closed,
    }
}

/// preference vs inverse and no_preference vs inverse on the errors pooled over tasks.
fn pooled_tests(errors: &BTreeMap<String, Vec<Vec<f64>>>) -> Vec<PairTest> {
    let inverse = pooled_errors(errors, "inverse");
    ["preference", "no_preference"]
        .iter()
        .map(|&a| pair_test(a, "inverse", &pooled_errors(errors, a), &inverse))
        .collect()
}

/// The objective each method allocated with: the three of the paper, the two inverse
/// learners, and the oracle's (`oracle`, the expert's own).
fn objectives(
    cfg: &Config,
    inverse_objective: Objective,
    oracle: Objective,
) -> BTreeMap<String, Objective> {
    METHODS
        .iter()
        .map(|&m| (method_name(m).to_string(), objective_of(cfg, m)))
        .chain([
            ("inverse".to_string(), inverse_objective),
            ("inverse_online".to_string(), Objective::Squared),
        ])
        .chain(std::iter::once(("oracle".to_string(), oracle)))
        .collect()
}

/// The summary of a batch fit.
fn fit_summary(fit: &Fit) -> FitSummary {
    FitSummary {
        start_loss: fit.history.first().copied().unwrap_or(fit.loss),
        loss: fit.loss,
        loss_bound: fit.loss_bound,
        passes: fit.passes,
        optimal_share: fit.optimal_share,
    }
}

/// The summary of a task-norm refinement.
fn refinement_summary(r: &NormFit) -> FitSummary {
    FitSummary {
        start_loss: r.start_loss,
        loss: r.loss,
        loss_bound: r.loss_bound,
        passes: r.passes,
        optimal_share: r.optimal_share,
    }
}

/// One scenario of the study: the ordering-accuracy sweep, the learners on repetition 0
/// at `n_max`, and the allocation quality on the test teams.
fn run_scenario(
    cfg: &Config,
    name: &str,
    index: usize,
    tick: &(dyn Fn() + Sync),
) -> Result<ScenarioResults> {
    let scenario: Scenario = name.parse()?;
    let mut sweep = Sweep::new(cfg, index, tick);
    let Learned {
        expert,
        demos,
        teams: test_teams,
    } = match cfg.construction {
        Construction::Paper => sweep.paper(&scenario)?,
        Construction::Authors => sweep.authors(&scenario)?,
    };
    let m_n = expert.setup.tasks;
    let curves = sweep.curves(m_n);
    let learners = Learners::fit(cfg, &expert, &demos)?;
    let errors = allocation_errors(cfg, &expert, &test_teams, &learners, tick)?;
    let p_values = (0..m_n).map(|m| task_tests(&errors, m)).collect();
    let gap = gap(&errors);
    let pooled = pooled_tests(&errors);
    let Learners {
        model,
        fit,
        refined,
        inverse_model,
        inverse_objective,
        cost,
        ..
    } = learners;
    Ok(ScenarioResults {
        scenario: name.to_string(),
        true_weights: matrix::to_rows(&expert.weights),
        true_target: matrix::to_rows(&expert.y_star),
        accuracy: curves.accuracy,
        accuracy_argsort: curves.argsort,
        learned_weights: model.weights.clone(),
        no_inherent_weights: model.weights_for(Method::NoInherentDiversity),
        objectives: objectives(cfg, inverse_objective, expert.objective),
        errors,
        p_values,
        accuracy_inverse: curves.inverse,
        accuracy_inverse_argsort: curves.inverse_argsort,
        inverse_weights: crate::experiment::rows_summing_to_one(&inverse_model.weights),
        inverse_target: inverse_model.y_star.clone(),
        inverse_fit: fit_summary(&fit),
        inverse_refined: refined.as_ref().map(refinement_summary),
        gap,
        pooled,
        cost,
    })
}

/// Total work units (demonstrations and test teams) for progress reporting.
pub fn work(cfg: &Config) -> usize {
    let demos = match cfg.construction {
        Construction::Paper => cfg.repetitions * cfg.n_max,
        Construction::Authors => {
            let steps = cfg.n_max / cfg.step.max(1);
            cfg.repetitions * cfg.step * steps * (steps + 1) / 2
        }
    };
    cfg.scenarios.len() * (demos + cfg.test_teams)
}

/// Run the study; scenarios run on parallel threads. `tick` is called once per
/// demonstration and per test team.
pub fn run(cfg: &Config, tick: &(dyn Fn() + Sync)) -> Result<Results> {
    if cfg.step == 0 || cfg.n_max < cfg.step || cfg.repetitions == 0 {
        return Err(Error::Invalid(
            "need repetitions ≥ 1 and 1 ≤ step ≤ n_max".into(),
        ));
    }
    if cfg.test_teams < 2 {
        return Err(Error::Invalid(
            "need at least 2 test teams for the tests".into(),
        ));
    }
    cfg.params.validate()?;
    for s in &cfg.scenarios {
        let sc = s.parse::<Scenario>()?;
        sc.weight_matrix(3, 3)?;
    }
    Ok(Results {
        config: cfg.clone(),
        methods: ALL_METHODS.iter().map(|m| m.to_string()).collect(),
        scenarios: crate::experiment::per_scenario(&cfg.scenarios, |name, i| {
            run_scenario(cfg, name, i, tick)
        })?,
    })
}
