//! The study runner: per scenario, learn from the expert's demonstrations, measure the
//! ordering accuracy, allocate the test teams with each method and test the errors.

use super::{Config, Construction, PairTest, Results, ScenarioResults, TaskTests, PAIRS};
use crate::experiment::{method_name, METHODS};
use crate::sim::{self, AuthorsStudy, Expert, Scenario};
use crate::stats::{self, Alternative};
use muster::allocate::{AllocationOptions, Objective, Team};
use muster::demo::Demonstration;
use muster::error::{Error, Result};
use muster::infer::{Accumulator, Method};
use muster::matrix;
use muster::model::Model;
use nalgebra::DMatrix;
use rand::rngs::StdRng;
use rand::SeedableRng;
use std::collections::BTreeMap;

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
    match (cfg.objective, cfg.construction, method) {
        (Some(o), _, _) => o,
        (None, Construction::Paper, _) => Objective::Squared,
        (None, Construction::Authors, Method::NoPreference) => Objective::Squared,
        (None, Construction::Authors, _) => Objective::TaskNorms,
    }
}

/// The tests of one task from the per-method errors (in [`METHODS`] order). Where a test
/// is undefined (every value identical) its p-value is reported as 1.
pub fn task_tests(errors: &BTreeMap<String, Vec<Vec<f64>>>, task: usize) -> TaskTests {
    let sample = |m: Method| errors[method_name(m)][task].as_slice();
    let groups: Vec<&[f64]> = METHODS.iter().map(|&m| sample(m)).collect();
    let (kruskal_h, kruskal_p) = match stats::kruskal(&groups) {
        Ok(r) => (r.statistic, r.pvalue),
        Err(_) => (0.0, 1.0),
    };
    let pairs = PAIRS
        .iter()
        .map(|&(a, b)| {
            let (x, y) = (sample(a), sample(b));
            let two = stats::mann_whitney_u_alt(x, y, Alternative::TwoSided);
            let one = stats::mann_whitney_u_alt(x, y, Alternative::Greater);
            PairTest {
                a: method_name(a).into(),
                b: method_name(b).into(),
                u: two.as_ref().map(|r| r.statistic).unwrap_or(f64::NAN),
                two_sided: two.map(|r| r.pvalue).unwrap_or(1.0),
                one_sided: one.map(|r| r.pvalue).unwrap_or(1.0),
            }
        })
        .collect();
    TaskTests {
        kruskal_h,
        kruskal_p,
        pairs,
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

fn learn(demos: impl Iterator<Item = Result<Demonstration>>) -> Result<Accumulator> {
    let mut acc = Accumulator::new();
    for d in demos {
        acc.add(&d?)?;
    }
    Ok(acc)
}

fn run_scenario(
    cfg: &Config,
    name: &str,
    index: usize,
    tick: &(dyn Fn() + Sync),
) -> Result<ScenarioResults> {
    let scenario: Scenario = name.parse()?;
    let steps: Vec<usize> = (1..=cfg.n_max / cfg.step).map(|k| k * cfg.step).collect();
    let mut ordered = vec![0usize; steps.len()];
    let mut agree = vec![0.0f64; steps.len()];
    let params = cfg.params;
    // The expert and test teams of repetition 0 at n_max, and its model.
    let (expert, model, test_teams): (Expert, Model, Vec<DMatrix<f64>>) = match cfg.construction {
        Construction::Paper => {
            let expert = Expert::paper(&scenario)?;
            let mut model0 = None;
            for rep in 0..cfg.repetitions {
                let mut acc = Accumulator::new();
                let mut next = 0;
                for (i, d) in expert
                    .demonstrations(cfg.n_max, rep_seed(cfg, index, rep))
                    .enumerate()
                {
                    acc.add(&d?)?;
                    if next < steps.len() && i + 1 == steps[next] {
                        let st = acc.statistics().expect("demonstrations seen");
                        let (o, a) =
                            ordering(&st.weights(Method::Preference, &params), &expert.weights);
                        ordered[next] += o;
                        agree[next] += a;
                        next += 1;
                    }
                    tick();
                }
                if rep == 0 {
                    let st = acc.statistics().expect("demonstrations seen");
                    model0 = Some(Model::from_statistics(&st, params, 1));
                }
            }
            let model = model0.ok_or_else(|| Error::Invalid("no repetitions".into()))?;
            let mut rng = StdRng::seed_from_u64(cfg.seed ^ 0x7e57_0000 ^ index as u64);
            let teams = (0..cfg.test_teams)
                .map(|_| expert.setup.draw_team(&mut rng))
                .collect();
            (expert, model, teams)
        }
        Construction::Authors => {
            let mut last = None;
            for rep in 0..cfg.repetitions {
                for (k, &n) in steps.iter().enumerate() {
                    let study = AuthorsStudy::new(&scenario, n, rep_seed(cfg, index, rep))?;
                    let acc = learn(study.demonstrations().inspect(|_| tick()))?;
                    let st = acc.statistics().expect("demonstrations seen");
                    let (o, a) = ordering(
                        &st.weights(Method::Preference, &params),
                        &study.expert.weights,
                    );
                    ordered[k] += o;
                    agree[k] += a;
                    if rep == 0 && n == *steps.last().expect("steps") {
                        last = Some((study, Model::from_statistics(&st, params, 1)));
                    }
                }
            }
            let (study, model) = last.ok_or_else(|| Error::Invalid("no repetitions".into()))?;
            let teams = study.test_teams(cfg.test_teams);
            (study.expert, model, teams)
        }
    };
    let (m_n, u_n) = (expert.setup.tasks, expert.setup.traits());
    let per_n = (m_n * cfg.repetitions) as f64;
    let accuracy = steps
        .iter()
        .zip(&ordered)
        .map(|(&n, &c)| (n, c as f64 / per_n))
        .collect();
    let accuracy_argsort = steps
        .iter()
        .zip(&agree)
        .map(|(&n, &a)| (n, a / per_n))
        .collect();

    // Allocation quality on the test teams.
    let w_true = matrix::to_rows(&expert.weights);
    let y_true = matrix::to_rows(&expert.y_star);
    let mut errors: BTreeMap<String, Vec<Vec<f64>>> = METHODS
        .iter()
        .map(|&m| (method_name(m).to_string(), vec![Vec::new(); m_n]))
        .collect();
    for q in &test_teams {
        for &method in &METHODS {
            let opts = AllocationOptions::new()
                .method(method)
                .objective(objective_of(cfg, method))
                .time_limit(std::time::Duration::from_secs(5));
            let a = model.allocate(
                &Team::new(q.clone(), expert.setup.available.clone())?,
                &opts,
            )?;
            let y = a.x.map(|v| v as f64) * q;
            let e = errors.get_mut(method_name(method)).expect("method");
            for m in 0..m_n {
                let yrow: Vec<f64> = (0..u_n).map(|u| y[(m, u)]).collect();
                e[m].push(weighted_mismatch(&w_true[m], &y_true[m], &yrow));
            }
        }
        tick();
    }
    let p_values = (0..m_n).map(|m| task_tests(&errors, m)).collect();
    Ok(ScenarioResults {
        scenario: name.to_string(),
        true_weights: w_true,
        true_target: y_true,
        accuracy,
        accuracy_argsort,
        learned_weights: model.weights.clone(),
        no_inherent_weights: model.weights_for(Method::NoInherentDiversity),
        objectives: METHODS
            .iter()
            .map(|&m| (method_name(m).to_string(), objective_of(cfg, m)))
            .collect(),
        errors,
        p_values,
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
    let results: Vec<Result<ScenarioResults>> = std::thread::scope(|scope| {
        let handles: Vec<_> = cfg
            .scenarios
            .iter()
            .enumerate()
            .map(|(i, name)| scope.spawn(move || run_scenario(cfg, name, i, tick)))
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("scenario thread panicked"))
            .collect()
    });
    Ok(Results {
        config: cfg.clone(),
        methods: METHODS
            .iter()
            .map(|&m| method_name(m).to_string())
            .collect(),
        scenarios: results.into_iter().collect::<Result<_>>()?,
    })
}
