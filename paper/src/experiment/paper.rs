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

use super::{fmt_p, mean, median, method_name, METHODS};
use crate::sim::{self, AuthorsStudy, Expert, Scenario};
use crate::stats::{self, Alternative};
use muster::allocate::{AllocationOptions, Objective, Team};
use muster::demo::Demonstration;
use muster::error::{Error, Result};
use muster::infer::{Accumulator, Formula, Method, WeightParams};
use muster::matrix;
use muster::model::Model;
use nalgebra::DMatrix;
use rand::rngs::StdRng;
use rand::SeedableRng;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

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
    /// errors.<method>[task][team]: the raw per-test-team errors.
    pub errors: BTreeMap<String, Vec<Vec<f64>>>,
    /// Per task: the tests as reported.
    pub p_values: Vec<TaskTests>,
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

fn fmt_rows(rows: &[Vec<f64>]) -> String {
    let r: Vec<String> = rows
        .iter()
        .map(|r| {
            let v: Vec<String> = r.iter().map(|v| format!("{v:.3}")).collect();
            format!("[{}]", v.join(", "))
        })
        .collect();
    format!("[{}]", r.join(", "))
}

/// Write `report.md`, `results.json` and the plots (`weight_function.svg`,
/// `errors_<scenario>.svg`, `accuracy.svg`) into `dir`.
pub fn write(results: &Results, dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir)
        .map_err(|e| Error::io(format!("creating {}", dir.display()), e))?;
    let path = dir.join("results.json");
    std::fs::write(
        &path,
        serde_json::to_string_pretty(results).expect("serializes"),
    )
    .map_err(|e| Error::io(format!("writing {}", path.display()), e))?;
    let plot_err = |e: crate::plot::PlotError| Error::Invalid(format!("plot: {e}"));
    let c = &results.config;
    let params = c.params;
    let (xlabel, ylabel) = match params.formula {
        Formula::Paper => ("CV_obs", "CV_div"),
        Formula::Scaled => ("o = CV_obs / max", "n = CV_div / max"),
    };
    crate::plot::weight_heatmap(
        &dir.join("weight_function.svg"),
        |o, d| muster::infer::weight(Some(o), Some(d), &params),
        &format!(
            "Weight function ({} formula, {xlabel}, {ylabel}), α={}, β={}, τ={}, c={}, before normalisation",
            params.formula, params.alpha, params.beta, params.tau, params.c
        ),
    )
    .map_err(plot_err)?;
    let mut series: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    for s in &results.scenarios {
        let pct = |v: &[(usize, f64)]| v.iter().map(|&(n, a)| (n as f64, 100.0 * a)).collect();
        series.push((s.scenario.clone(), pct(&s.accuracy)));
        series.push((
            format!("{} (argsort)", s.scenario),
            pct(&s.accuracy_argsort),
        ));
    }
    crate::plot::line_plot(
        &dir.join("accuracy.svg"),
        "Ordering accuracy of the inferred weights",
        "demonstrations N",
        "ordering accuracy (%)",
        &series,
        Some((0.0, 100.0)),
    )
    .map_err(plot_err)?;
    let mut md = String::from("# Numerical study\n\n");
    md.push_str(&format!(
        "Construction: **{}**. Formula: **{}** (α={}, β={}, τ={}, c={}, rows normalised: {}, no-inherent value {}). \
         3 tasks, 3 species of 15 agents, 3 traits; {} repetitions per scenario, N up to {} in steps of {}, {} test teams, seed {}.\n\n\
         Objectives: {}.\n\n\
         ![weight function](weight_function.svg)\n\n## Ordering accuracy\n\n![accuracy](accuracy.svg)\n\n",
        c.construction,
        params.formula,
        params.alpha,
        params.beta,
        params.tau,
        params.c,
        params.normalize,
        params.no_inherent,
        c.repetitions,
        c.n_max,
        c.step,
        c.test_teams,
        c.seed,
        METHODS
            .iter()
            .map(|&m| format!("{} `{:?}`", method_name(m), objective_of(c, m)))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    md.push_str("Tie-insensitive rule (a task counts when every strict order of W* holds) / the authors' elementwise argsort rule (share of positions where the argsorts agree).\n\n| N |");
    for s in &results.scenarios {
        md.push_str(&format!(" {} |", s.scenario));
    }
    md.push_str(" paper (`unique`) |\n|---|");
    md.push_str(&"---|".repeat(results.scenarios.len() + 1));
    md.push('\n');
    if let Some(first) = results.scenarios.first() {
        for (i, &(n, _)) in first.accuracy.iter().enumerate() {
            md.push_str(&format!("| {n} |"));
            for s in &results.scenarios {
                md.push_str(&format!(
                    " {:.1}% / {:.1}% |",
                    100.0 * s.accuracy[i].1,
                    100.0 * s.accuracy_argsort[i].1
                ));
            }
            match PAPER_ACCURACY.iter().find(|p| p.0 == n) {
                Some(p) => md.push_str(&format!(" {:.1}% |\n", p.1)),
                None => md.push_str(" |\n"),
            }
        }
    }
    md.push_str("\n## Allocation quality\n\nGround-truth-weighted mismatch ‖W*⊙(Y* − XQ)‖₂ / ‖W*⊙Y*‖₂ per task: median (mean) over test teams; Kruskal-Wallis p across methods; Mann-Whitney U p-values for the pairs of the paper's Table I, two-sided / one-sided (alternative: the second method has smaller errors), next to Table I's.\n\n");
    for s in &results.scenarios {
        md.push_str(&format!(
            "### {}\n\nW* = {}; learned (rep 0, N = {}) = {}; no_inherent_diversity = {}\n\n| task |",
            s.scenario,
            fmt_rows(&s.true_weights),
            c.n_max,
            fmt_rows(&s.learned_weights),
            fmt_rows(&s.no_inherent_weights),
        ));
        for m in &results.methods {
            md.push_str(&format!(" {m} |"));
        }
        md.push_str(" KW p |");
        for (a, b) in PAIRS {
            md.push_str(&format!(
                " {} vs {} | Table I |",
                method_name(a),
                method_name(b)
            ));
        }
        md.push_str("\n|---|");
        md.push_str(&"---|".repeat(results.methods.len() + 1 + 2 * PAIRS.len()));
        md.push('\n');
        for (m, t) in s.p_values.iter().enumerate() {
            md.push_str(&format!("| {m} |"));
            for name in &results.methods {
                let e = &s.errors[name][m];
                md.push_str(&format!(" {:.4} ({:.4}) |", median(e), mean(e)));
            }
            md.push_str(&format!(" {} |", fmt_p(t.kruskal_p)));
            for (i, p) in t.pairs.iter().enumerate() {
                let paper = PAPER_TABLE_I[i]
                    .get(m)
                    .map(|&v| fmt_p(v))
                    .unwrap_or_default();
                md.push_str(&format!(
                    " {} / {} | {paper} |",
                    fmt_p(p.two_sided),
                    fmt_p(p.one_sided)
                ));
            }
            md.push('\n');
        }
        let file = format!("errors_{}.svg", sanitize(&s.scenario));
        let groups: Vec<crate::plot::BoxGroup> = (0..s.p_values.len())
            .map(|m| crate::plot::BoxGroup {
                label: format!("task {m}"),
                series: results
                    .methods
                    .iter()
                    .map(|name| (name.clone(), s.errors[name][m].clone()))
                    .collect(),
            })
            .collect();
        let index = |m: Method| METHODS.iter().position(|&x| x == m).expect("method listed");
        let marks: Vec<crate::plot::Significance> = s
            .p_values
            .iter()
            .enumerate()
            .flat_map(|(m, t)| {
                t.pairs
                    .iter()
                    .zip(PAIRS)
                    .map(move |(p, (a, b))| crate::plot::Significance {
                        group: m,
                        a: index(a).min(index(b)),
                        b: index(a).max(index(b)),
                        pvalue: p.two_sided,
                    })
            })
            .collect();
        crate::plot::box_plots(
            &dir.join(&file),
            &format!("Weighted allocation error, scenario {}", s.scenario),
            "‖W*⊙(Y*−XQ)‖ / ‖W*⊙Y*‖",
            &groups,
            &marks,
        )
        .map_err(plot_err)?;
        md.push_str(&format!("\n![errors]({file})\n\n"));
    }
    let path = dir.join("report.md");
    std::fs::write(&path, md).map_err(|e| Error::io(format!("writing {}", path.display()), e))?;
    Ok(())
}

fn sanitize(s: &str) -> String {
    s.chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect()
}
