//! The paper's numerical study, per W* scenario:
//!
//! * **Ordering accuracy**: for each repetition, one stream of `n_max` demonstrations from
//!   the simulated expert; after every `step` demonstrations, the share of tasks whose
//!   learned weights order the traits as W* does (ties in W* may come in either order).
//!   Accuracy at N is over all (task, repetition) pairs.
//! * **Allocation quality**: the model of repetition 0 at N = `n_max` allocates
//!   `test_teams` new teams, drawn with an independent seed, with each method; per task the
//!   ground-truth-weighted mismatch `‖W*⊙(Y* − XQ)‖₂ / ‖W*⊙Y*‖₂` (Y*, W* the expert's
//!   hidden ones).
//! * **Statistics** per task: Kruskal-Wallis across the methods and pairwise two-sided
//!   Mann-Whitney U on those errors (the paper's Table I).

use super::{compare, fmt_p, mean, median, method_name, Comparison, METHODS};
use crate::error::{Error, Result};
use crate::infer::{Accumulator, Method, WeightParams};
use crate::matrix;
use crate::model::Model;
use crate::sim::{self, Expert, Scenario};
use crate::wire::{self, AllocateRequest};
use rand::rngs::StdRng;
use rand::SeedableRng;
use serde::Serialize;
use std::path::Path;

/// Settings of the study.
#[derive(Debug, Clone, Serialize)]
pub struct Config {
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
            scenarios: Scenario::NAMED.iter().map(|s| s.to_string()).collect(),
            repetitions: 20,
            n_max: 1000,
            step: 100,
            test_teams: 100,
            seed: 1,
        }
    }
}

/// Results of one scenario.
#[derive(Debug, Clone, Serialize)]
pub struct ScenarioResults {
    /// Scenario name.
    pub scenario: String,
    /// The hidden weights W* (M×U).
    pub true_weights: Vec<Vec<f64>>,
    /// (N, ordering accuracy) pairs.
    pub accuracy: Vec<(usize, f64)>,
    /// The learned weights of repetition 0 at `n_max`.
    pub learned_weights: Vec<Vec<f64>>,
    /// errors[method][task][team].
    pub errors: Vec<Vec<Vec<f64>>>,
    /// Per task: the comparison across methods.
    pub comparisons: Vec<Comparison>,
}

/// All results.
#[derive(Debug, Clone, Serialize)]
pub struct Results {
    /// The settings.
    pub config: Config,
    /// Methods, in the order of `errors`.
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

fn run_scenario(
    cfg: &Config,
    name: &str,
    index: usize,
    tick: &(dyn Fn() + Sync),
) -> Result<ScenarioResults> {
    let scenario: Scenario = name.parse()?;
    let expert = Expert::paper(&scenario)?;
    let (m_n, u_n) = (expert.setup.tasks, expert.setup.traits());
    let steps: Vec<usize> = (1..=cfg.n_max / cfg.step).map(|k| k * cfg.step).collect();
    let mut ordered = vec![0usize; steps.len()];
    let mut model0: Option<Model> = None;
    for rep in 0..cfg.repetitions {
        let seed = cfg.seed.wrapping_mul(1_000_003) ^ ((index as u64) << 32) ^ rep as u64;
        let mut acc = Accumulator::new();
        let mut next = 0;
        for (i, d) in expert.demonstrations(cfg.n_max, seed).enumerate() {
            acc.add(&d?)?;
            if next < steps.len() && i + 1 == steps[next] {
                let st = acc.statistics().expect("demonstrations seen");
                let w = st.weights(Method::Preference, &WeightParams::default());
                ordered[next] += sim::tasks_ordered(&w, &expert.weights)
                    .iter()
                    .filter(|&&b| b)
                    .count();
                next += 1;
            }
            tick();
        }
        if rep == 0 {
            let st = acc.statistics().expect("demonstrations seen");
            model0 = Some(Model::from_statistics(&st, WeightParams::default(), 1));
        }
    }
    let model = model0.ok_or_else(|| Error::Invalid("no repetitions".into()))?;
    let accuracy = steps
        .iter()
        .zip(&ordered)
        .map(|(&n, &c)| (n, c as f64 / (m_n * cfg.repetitions) as f64))
        .collect();

    // Allocation quality on independent test teams.
    let mut rng = StdRng::seed_from_u64(cfg.seed ^ 0x7e57_0000 ^ index as u64);
    let mut errors = vec![vec![Vec::with_capacity(cfg.test_teams); m_n]; METHODS.len()];
    let w_true = matrix::to_rows(&expert.weights);
    let y_true = matrix::to_rows(&expert.y_star);
    for _ in 0..cfg.test_teams {
        let q = expert.setup.draw_team(&mut rng);
        for (mi, &method) in METHODS.iter().enumerate() {
            let req = AllocateRequest {
                protocol: None,
                q: matrix::to_rows(&q),
                available: expert.setup.available.clone(),
                assign_all: false,
                task_size: None,
                top_k: None,
                method: Some(method),
                exact: Some(true),
                time_limit_ms: Some(5000),
                y_star: None,
                weights: None,
            };
            let reply = wire::allocate(&req, Some(&model))?;
            let x = matrix::from_rows("x", &reply.x)?.map(|v| v as f64);
            let y = x * &q;
            for m in 0..m_n {
                let yrow: Vec<f64> = (0..u_n).map(|u| y[(m, u)]).collect();
                errors[mi][m].push(weighted_mismatch(&w_true[m], &y_true[m], &yrow));
            }
        }
        tick();
    }
    let names: Vec<&str> = METHODS.iter().map(|&m| method_name(m)).collect();
    let comparisons = (0..m_n)
        .map(|m| {
            let samples: Vec<Vec<f64>> = errors.iter().map(|e| e[m].clone()).collect();
            compare(&names, &samples)
        })
        .collect();
    Ok(ScenarioResults {
        scenario: name.to_string(),
        true_weights: w_true,
        accuracy,
        learned_weights: model.weights.clone(),
        errors,
        comparisons,
    })
}

/// Total work units (demonstrations and test teams) for progress reporting.
pub fn work(cfg: &Config) -> usize {
    cfg.scenarios.len() * (cfg.repetitions * cfg.n_max + cfg.test_teams)
}

/// Run the study; scenarios run on parallel threads. `tick` is called once per
/// demonstration and per test team.
pub fn run(cfg: &Config, tick: &(dyn Fn() + Sync)) -> Result<Results> {
    if cfg.step == 0 || cfg.n_max < cfg.step || cfg.repetitions == 0 {
        return Err(Error::Invalid(
            "need repetitions ≥ 1 and 1 ≤ step ≤ n_max".into(),
        ));
    }
    for s in &cfg.scenarios {
        s.parse::<Scenario>()?;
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
    let params = WeightParams::default();
    crate::plot::weight_heatmap(
        &dir.join("weight_function.svg"),
        |o, d| crate::infer::weight(Some(o), Some(d), &params),
        "Weight function W(CV_obs, CV_div), α=2, β=0.5, τ=2, c=0.5",
    )
    .map_err(plot_err)?;
    let series: Vec<(String, Vec<(f64, f64)>)> = results
        .scenarios
        .iter()
        .map(|s| {
            (
                s.scenario.clone(),
                s.accuracy
                    .iter()
                    .map(|&(n, a)| (n as f64, 100.0 * a))
                    .collect(),
            )
        })
        .collect();
    crate::plot::line_plot(
        &dir.join("accuracy.svg"),
        "Ordering accuracy of the inferred weights",
        "demonstrations N",
        "tasks ordered as W* (%)",
        &series,
        Some((0.0, 100.0)),
    )
    .map_err(plot_err)?;
    let mut md = String::from("# Numerical study\n\n");
    let c = &results.config;
    md.push_str(&format!(
        "3 tasks, 3 species of 15 agents, 3 traits; {} repetitions per scenario, N up to {} in steps of {}, {} test teams, seed {}.\n\n![weight function](weight_function.svg)\n\n## Ordering accuracy\n\n![accuracy](accuracy.svg)\n\n",
        c.repetitions, c.n_max, c.step, c.test_teams, c.seed
    ));
    md.push_str("| N |");
    for s in &results.scenarios {
        md.push_str(&format!(" {} |", s.scenario));
    }
    md.push_str("\n|---|");
    md.push_str(&"---|".repeat(results.scenarios.len()));
    md.push('\n');
    if let Some(first) = results.scenarios.first() {
        for (i, &(n, _)) in first.accuracy.iter().enumerate() {
            md.push_str(&format!("| {n} |"));
            for s in &results.scenarios {
                md.push_str(&format!(" {:.1}% |", 100.0 * s.accuracy[i].1));
            }
            md.push('\n');
        }
    }
    md.push_str("\nThe paper reports 100% at 1000, 98.5% at 900, 95.4% at 800, 86.3% at 200 and 81.3% at 100.\n\n## Allocation quality\n\nGround-truth-weighted mismatch ‖W*⊙(Y* − XQ)‖₂ / ‖W*⊙Y*‖₂ per task (median over test teams), Kruskal-Wallis p across methods and pairwise Mann-Whitney U p-values.\n\n");
    for s in &results.scenarios {
        md.push_str(&format!(
            "### {}\n\nW* = {:?}; learned (rep 0, N = {}) = {:?}\n\n| task | {} | KW p | {} |\n|---|{}---|{}\n",
            s.scenario,
            s.true_weights[0],
            c.n_max,
            s.learned_weights
                .iter()
                .map(|r| r.iter().map(|v| format!("{v:.3}")).collect::<Vec<_>>())
                .collect::<Vec<_>>(),
            results.methods.join(" | "),
            s.comparisons[0]
                .pairs
                .iter()
                .map(|p| format!("{} vs {}", p.0, p.1))
                .collect::<Vec<_>>()
                .join(" | "),
            "---|".repeat(results.methods.len()),
            "---|".repeat(s.comparisons[0].pairs.len()),
        ));
        for (m, cmp) in s.comparisons.iter().enumerate() {
            md.push_str(&format!("| {m} |"));
            for e in &s.errors {
                md.push_str(&format!(
                    " {:.4} (mean {:.4}) |",
                    median(&e[m]),
                    mean(&e[m])
                ));
            }
            md.push_str(&format!(" {} |", fmt_p(cmp.kruskal_p)));
            for p in &cmp.pairs {
                md.push_str(&format!(" {} |", fmt_p(p.3)));
            }
            md.push('\n');
        }
        let file = format!("errors_{}.svg", sanitize(&s.scenario));
        let groups: Vec<crate::plot::BoxGroup> = (0..s.comparisons.len())
            .map(|m| crate::plot::BoxGroup {
                label: format!("task {m}"),
                series: results
                    .methods
                    .iter()
                    .zip(&s.errors)
                    .map(|(name, e)| (name.clone(), e[m].clone()))
                    .collect(),
            })
            .collect();
        let marks: Vec<crate::plot::Significance> = s
            .comparisons
            .iter()
            .enumerate()
            .flat_map(|(m, cmp)| {
                cmp.pairs
                    .iter()
                    .enumerate()
                    .map(move |(i, p)| crate::plot::Significance {
                        group: m,
                        a: [0, 0, 1][i],
                        b: [1, 2, 2][i],
                        pvalue: p.3,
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
