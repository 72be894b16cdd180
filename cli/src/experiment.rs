//! `muster experiment`: reproduce the paper's studies and write reports.

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use muster::allocate::Objective;
use muster::infer::{Formula, WeightParams};
use muster_paper::experiment::paper::{self, Construction};
use muster_paper::experiment::{active, calibration, fifa};
use muster_paper::sim::Noise;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

#[derive(clap::Subcommand)]
pub enum Experiment {
    /// The numerical study: ordering accuracy against N and allocation quality per W*
    /// scenario (report, results, plots).
    ///
    /// `--construction authors --formula scaled` (the defaults) is the authors' published
    /// study, which reproduces the pattern of the paper's Table I; `--construction paper
    /// --formula paper` is the study as the paper's text describes it.
    Paper {
        /// `authors` (their published code: full-supply target, nearest-team pool,
        /// task-norm objective) or `paper` (the paper's text, squared objective).
        #[arg(long, default_value = "authors")]
        construction: Construction,
        /// Weight formula: `scaled` (the authors' code) or `paper` (the paper's text);
        /// each comes with its own default parameters.
        #[arg(long, default_value_t = Formula::Scaled)]
        formula: Formula,
        /// Allocate every method with this objective (`squared` or `task_norms`) instead of
        /// the construction's own.
        #[arg(long)]
        objective: Option<Objective>,
        /// Output directory (default out/paper, or out/active with --active).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Repetitions per scenario.
        #[arg(long, default_value_t = 20)]
        repetitions: usize,
        /// Largest number of demonstrations.
        #[arg(long, default_value_t = 1000)]
        demos: usize,
        /// Step between the N at which accuracy is measured.
        #[arg(long, default_value_t = 100)]
        step: usize,
        /// Test teams for allocation quality.
        #[arg(long, default_value_t = 100)]
        test_teams: usize,
        /// Scenarios (comma separated): single, unique, equal, close, equal_perm, or a JSON
        /// weight matrix of 3 rows; default equal_perm for the authors' construction and
        /// single,unique,equal,close for the paper's.
        #[arg(long, value_delimiter = ';')]
        scenarios: Option<Vec<String>>,
        /// Base seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// How the simulated expert errs: `none`, `perturbed:σ` (optimal for W* times a
        /// log-normal factor of σ per demonstration) or `mistakes:p` (with probability p
        /// one agent of the optimal team moved).
        #[arg(long, default_value = "none")]
        noise: Noise,
        /// Cap on the inverse batch learner's passes.
        #[arg(long, default_value_t = 150)]
        inverse_passes: usize,
        /// Demonstrations per step of the inverse batch learner (0: one full step per pass).
        #[arg(long, default_value_t = 0)]
        inverse_batch: usize,
        /// Repetitions whose ordering accuracy is also measured with the inverse weights
        /// (each N its own fit; 0 skips it).
        #[arg(long, default_value_t = 1)]
        inverse_repetitions: usize,
        /// Cap on the passes of those accuracy fits.
        #[arg(long, default_value_t = 30)]
        inverse_accuracy_passes: usize,
        /// Demonstrations that fix the online inverse learner's scaling.
        #[arg(long, default_value_t = 100)]
        inverse_warmup: usize,
        /// Steps of the inverse batch learner on its pools' model of the loss (no solve)
        /// after each oracle step.
        #[arg(long, default_value_t = 0)]
        inverse_pool_steps: usize,
        /// Absolute optimality tolerance of the inverse learners' oracle solves, in the
        /// units of their objective (0: the allocator's own relative gap of 1e-9).
        #[arg(long, default_value_t = 0.0)]
        inverse_oracle_tolerance: f64,
        /// Keep the inverse learner's squared surrogate where the expert minimises task
        /// norms (the authors' construction) instead of refining it in the task-norm family.
        #[arg(long)]
        inverse_squared_only: bool,
        /// Cap on the passes of the task-norm refinement.
        #[arg(long, default_value_t = 60)]
        inverse_norm_passes: usize,
        /// Instead of the study: active selection against random selection, the
        /// demonstrations the inverse learner needs to close 90 % and 95 % of the
        /// no-preference-to-oracle gap when a committee chooses each next team, against
        /// random teams (docs/confidence.md). Uses --construction, --formula,
        /// --repetitions, --test-teams, --scenarios, --seed, --noise and the --inverse-*
        /// settings; --demos and --step are not used.
        #[arg(long)]
        active: bool,
        /// With --active: the N at which the learners are measured, increasing.
        #[arg(long, value_delimiter = ',', default_values_t = [5usize, 10, 20, 40, 80, 160, 320, 640])]
        checkpoints: Vec<usize>,
        /// With --active: candidate teams per choice.
        #[arg(long, default_value_t = 20)]
        pool: usize,
        /// With --active: models of the committee (and replicates of its bootstrap).
        #[arg(long, default_value_t = 30)]
        committee: usize,
        /// With --active: random demonstrations both arms start from.
        #[arg(long, default_value_t = 2)]
        seed_demos: usize,
        /// With --active: random demonstrations of the no-preference reference of the gap.
        #[arg(long, default_value_t = 1000)]
        reference_demos: usize,
    },
    /// The FIFA 20 study: learn from line-ups, place held-out players (report, results, plots).
    Fifa {
        /// players_20.csv of the FIFA 20 data set.
        #[arg(long, default_value = "../shared/data/fifa20/players_20.csv")]
        data: PathBuf,
        /// Output directory.
        #[arg(long, default_value = "out/fifa")]
        out: PathBuf,
        /// Cross-validation folds (grouped by nationality).
        #[arg(long, default_value_t = 4)]
        folds: usize,
        /// Training line-ups per fold.
        #[arg(long, default_value_t = 1000)]
        train: usize,
        /// Test line-ups per fold.
        #[arg(long, default_value_t = 100)]
        test: usize,
        /// Values of k for top-k pruning (comma separated); default 1..=37.
        #[arg(long, value_delimiter = ',')]
        top_k: Option<Vec<usize>>,
        /// Seed of folds and line-up draws.
        #[arg(long, default_value_t = 20)]
        seed: u64,
        /// Weight formula of the main comparison and of top-k (`scaled` or `paper`).
        #[arg(long, default_value_t = Formula::Scaled)]
        formula: Formula,
        /// Skip the side-by-side runs of every formula variant.
        #[arg(long)]
        no_formula_variants: bool,
        /// Skip the inverse-optimisation learners.
        #[arg(long)]
        no_inverse: bool,
        /// Cap on the inverse batch learner's passes per fold.
        #[arg(long, default_value_t = 40)]
        inverse_passes: usize,
        /// Line-ups per step of the inverse batch learner (0: one full step per pass).
        #[arg(long, default_value_t = 100)]
        inverse_batch: usize,
        /// Steps of the inverse batch learner on its pools' model of the loss (no solve)
        /// after each oracle step.
        #[arg(long, default_value_t = 0)]
        inverse_pool_steps: usize,
        /// Absolute optimality tolerance of the inverse learners' oracle solves, in the
        /// units of their objective (0: the allocator's own relative gap of 1e-9).
        #[arg(long, default_value_t = 0.0)]
        inverse_oracle_tolerance: f64,
        /// Candidates of the margin of the inverse batch learner's structured hinge: one
        /// value is used as given (0: the plain suboptimality loss); with several, each
        /// fold chooses by cross-validation over its own training line-ups.
        #[arg(long, value_delimiter = ',', default_values_t = [0.3, 1.0, 3.0])]
        inverse_margins: Vec<f64>,
        /// Candidates of the target box κ of the inverse batch learner (each learned
        /// target within (1 ± κ) times its cell's mean), searched with the margins.
        #[arg(long, value_delimiter = ',', default_values_t = [1.0, 100.0])]
        inverse_target_boxes: Vec<f64>,
        /// Splits of the margin's cross-validation: each fits on line-ups of all training
        /// folds' players but one and scores on line-ups of that fold's (unseen
        /// nationalities), at most folds − 1.
        #[arg(long, default_value_t = 2)]
        inverse_margin_folds: usize,
        /// Cap on the passes of each fit of the margin's cross-validation (0: the same as
        /// the final fit's, --inverse-passes).
        #[arg(long, default_value_t = 0)]
        inverse_margin_passes: usize,
        /// Where the inverse batch learner starts: `logistic` (the per-player scores of
        /// the logistic regression fitted on the same training players) or `uniform`
        /// (no preference).
        #[arg(long, default_value_t = fifa::Start::Logistic)]
        inverse_start: fifa::Start,
        /// Candidates of the inverse batch learner's pass cap, searched with the margins
        /// (0 keeps the start, 40 refines it for up to 40 passes); one value caps every fit
        /// at it.
        #[arg(long, value_delimiter = ',', default_values_t = [0usize, 40])]
        inverse_pass_candidates: Vec<usize>,
        /// Leave the widest start itself (the start classifier's own placements, as far as
        /// the box allows) out of the inverse learner's cross-validation.
        #[arg(long)]
        no_inverse_widest: bool,
    },
    /// The calibration of the formula models' confidence: over many repetitions of a
    /// simulated expert, how often the bootstrap's intervals cover the formula's limit and
    /// the expert's own weights, and a reliability table of the order probability
    /// (docs/confidence.md).
    Calibration {
        /// `paper` (the paper's text: one stream per repetition) or `authors` (their
        /// nearest-team pool, built afresh per repetition and N).
        #[arg(long, default_value = "paper")]
        construction: Construction,
        /// Weight formula: `scaled` (rows normalised, comparable with W*) or `paper`.
        #[arg(long, default_value_t = Formula::Scaled)]
        formula: Formula,
        /// Scenarios (comma separated); default equal_perm for the authors' construction
        /// and single,unique,equal,close for the paper's.
        #[arg(long, value_delimiter = ';')]
        scenarios: Option<Vec<String>>,
        /// Repetitions per scenario and N.
        #[arg(long, default_value_t = 200)]
        repetitions: usize,
        /// The N at which the intervals are checked (comma separated, ascending).
        #[arg(long, value_delimiter = ',', default_values_t = [50usize, 200, 1000])]
        sizes: Vec<usize>,
        /// Bootstrap replicates per model.
        #[arg(long, default_value_t = 200)]
        replicates: usize,
        /// Nominal level of the intervals, in (0, 1).
        #[arg(long, default_value_t = 0.9)]
        level: f64,
        /// Demonstrations of the model that stands for the formula's limit.
        #[arg(long, default_value_t = 20_000)]
        reference: usize,
        /// Base seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Output directory.
        #[arg(long, default_value = "out/calibration")]
        out: PathBuf,
    },
}

/// Split a `--scenarios` value on commas outside JSON brackets
/// (`single,[[0.1,0.8,0.1],[0.8,0.1,0.1],[0.1,0.1,0.8]]`).
fn split_scenarios(s: &str) -> Vec<String> {
    let (mut out, mut cur, mut depth) = (Vec::new(), String::new(), 0i32);
    for ch in s.chars() {
        match ch {
            '[' => depth += 1,
            ']' => depth -= 1,
            ',' if depth == 0 => {
                out.push(std::mem::take(&mut cur));
                continue;
            }
            _ => {}
        }
        cur.push(ch);
    }
    out.push(cur);
    out.into_iter()
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .collect()
}

/// A progress bar of `total` steps labelled `what` on a terminal, a hidden one otherwise.
pub fn progress_bar(total: u64, what: &str) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let b = ProgressBar::new(total);
    b.set_style(
        ProgressStyle::with_template(&format!("{what} {{bar:40}} {{pos}}/{{len}} ({{eta}})"))
            .expect("valid template"),
    );
    b
}

/// Run `muster experiment paper|fifa|calibration`: the study, its report, and a summary on stdout.
pub fn run(e: Experiment) -> Result<()> {
    match e {
        Experiment::Paper {
            construction,
            formula,
            objective,
            out,
            repetitions,
            demos,
            step,
            test_teams,
            scenarios,
            seed,
            noise,
            inverse_passes,
            inverse_batch,
            inverse_repetitions,
            inverse_accuracy_passes,
            inverse_warmup,
            inverse_pool_steps,
            inverse_oracle_tolerance,
            inverse_squared_only,
            inverse_norm_passes,
            active,
            checkpoints,
            pool,
            committee,
            seed_demos,
            reference_demos,
        } => {
            let cfg = paper::Config {
                construction,
                params: WeightParams::for_formula(formula),
                objective,
                scenarios: paper_scenarios(scenarios, construction),
                repetitions,
                n_max: demos,
                step,
                test_teams,
                seed,
                inverse: paper::InverseSettings {
                    max_passes: inverse_passes,
                    batch: inverse_batch,
                    repetitions: inverse_repetitions,
                    accuracy_passes: inverse_accuracy_passes,
                    warmup: inverse_warmup,
                    pool_steps: inverse_pool_steps,
                    oracle_tolerance: inverse_oracle_tolerance,
                    refine_norms: !inverse_squared_only,
                    norm_passes: inverse_norm_passes,
                },
                noise,
            };
            if active {
                let active = active::Config {
                    checkpoints,
                    seed_demos,
                    pool,
                    committee,
                    reference_demos,
                    ..active_settings(cfg)
                };
                return run_active(&active, &out.unwrap_or_else(|| "out/active".into()));
            }
            run_paper(&cfg, &out.unwrap_or_else(|| PathBuf::from("out/paper")))
        }
        Experiment::Fifa {
            data,
            out,
            folds,
            train,
            test,
            top_k,
            seed,
            formula,
            no_formula_variants,
            no_inverse,
            inverse_passes,
            inverse_batch,
            inverse_pool_steps,
            inverse_oracle_tolerance,
            inverse_margins,
            inverse_target_boxes,
            inverse_margin_folds,
            inverse_margin_passes,
            inverse_start,
            inverse_pass_candidates,
            no_inverse_widest,
        } => {
            let ds = muster_paper::fifa::Dataset::load(&data)
                .with_context(|| format!("loading {}", data.display()))?;
            let cfg = fifa::Config {
                folds,
                train_lineups: train,
                test_lineups: test,
                top_k: top_k.unwrap_or_else(|| (1..=ds.num_traits()).collect()),
                seed,
                params: WeightParams::for_formula(formula),
                formula_variants: !no_formula_variants,
                inverse: (!no_inverse).then(|| fifa::InverseSettings {
                    max_passes: inverse_passes,
                    batch: inverse_batch,
                    pool_steps: inverse_pool_steps,
                    oracle_tolerance: inverse_oracle_tolerance,
                    margins: inverse_margins,
                    target_boxes: inverse_target_boxes,
                    margin_folds: inverse_margin_folds,
                    margin_passes: inverse_margin_passes,
                    start: inverse_start,
                    pass_candidates: inverse_pass_candidates,
                    widest: !no_inverse_widest,
                    ..fifa::InverseSettings::default()
                }),
                ..fifa::Config::default()
            };
            run_fifa(&ds, &cfg, &out)
        }
        Experiment::Calibration {
            construction,
            formula,
            scenarios,
            repetitions,
            sizes,
            replicates,
            level,
            reference,
            seed,
            out,
        } => {
            let cfg = calibration::Config {
                construction,
                params: WeightParams::for_formula(formula),
                scenarios: paper_scenarios(scenarios, construction),
                repetitions,
                sizes,
                replicates,
                level,
                reference,
                seed,
            };
            run_calibration(&cfg, &out)
        }
    }
}

/// The calibration study: run it with a progress bar, write its report into `out` and
/// print the coverage per scenario and N.
fn run_calibration(cfg: &calibration::Config, out: &Path) -> Result<()> {
    calibration::validate(cfg)?;
    let bar = progress_bar(calibration::work(cfg) as u64, "demonstrations");
    let t = std::time::Instant::now();
    let results = calibration::run(cfg, &|| bar.inc(1))?;
    bar.finish_and_clear();
    calibration::write(&results, out)?;
    for s in &results.scenarios {
        for c in &s.coverage {
            println!(
                "{:<10} N {:>5}: W∞ {:.1}%, W* {}, Ŷ∞ {:.1}% covered; {:.0} µs per model",
                s.scenario,
                c.n,
                100.0 * c.weights_limit,
                c.weights_truth
                    .map_or("—".into(), |v| format!("{:.1}%", 100.0 * v)),
                100.0 * c.target_limit,
                c.interval_micros
            );
        }
    }
    println!(
        "{:.0} s; report: {}",
        t.elapsed().as_secs_f64(),
        out.join("report.md").display()
    );
    Ok(())
}

/// The scenarios of `--scenarios`, split ([`split_scenarios`]), or the construction's
/// default: equal_perm for the authors' and single,unique,equal,close for the paper's.
fn paper_scenarios(scenarios: Option<Vec<String>>, construction: Construction) -> Vec<String> {
    scenarios
        .map(|v| {
            v.iter()
                .flat_map(|s| split_scenarios(s))
                .collect::<Vec<_>>()
        })
        .unwrap_or_else(|| match construction {
            Construction::Authors => vec!["equal_perm".into()],
            Construction::Paper => ["single", "unique", "equal", "close"]
                .map(String::from)
                .to_vec(),
        })
}

/// The numerical study: run it with a progress bar, write its report into `out` and
/// print a summary per scenario.
/// The active-selection study's settings that `experiment paper` shares with the study
/// (the rest the study's defaults).
fn active_settings(cfg: paper::Config) -> active::Config {
    active::Config {
        construction: cfg.construction,
        params: cfg.params,
        scenarios: cfg.scenarios,
        repetitions: cfg.repetitions,
        test_teams: cfg.test_teams,
        seed: cfg.seed,
        inverse: cfg.inverse,
        noise: cfg.noise,
        ..active::Config::default()
    }
}

fn run_active(cfg: &active::Config, out: &Path) -> Result<()> {
    active::validate(cfg)?;
    let bar = progress_bar(active::work(cfg) as u64, "demonstrations");
    let results = active::run(cfg, &|| bar.inc(1))?;
    bar.finish_and_clear();
    active::write(&results, out)?;
    let last = cfg.checkpoints.last().copied().unwrap_or(0);
    let shown = |v: Option<f64>| v.map_or(format!(">{last}"), |n| format!("{n}"));
    for s in &results.scenarios {
        let per: Vec<String> = active::THRESHOLDS
            .iter()
            .enumerate()
            .map(|(k, t)| {
                format!(
                    "{:.0}%: random {} active {}",
                    100.0 * t,
                    shown(s.random.needed[k].median),
                    shown(s.active.needed[k].median)
                )
            })
            .collect();
        println!(
            "{:<10} demonstrations needed, {}",
            s.scenario,
            per.join("; ")
        );
    }
    println!(
        "{:.0} s; report: {}",
        results.seconds,
        out.join("report.md").display()
    );
    Ok(())
}

fn run_paper(cfg: &paper::Config, out: &Path) -> Result<()> {
    let bar = progress_bar(paper::work(cfg) as u64, "demonstrations");
    let results = paper::run(cfg, &|| bar.inc(1))?;
    bar.finish_and_clear();
    paper::write(&results, out)?;
    for s in &results.scenarios {
        print_scenario(&results, s);
    }
    println!("report: {}", out.join("report.md").display());
    Ok(())
}

/// One scenario's summary: ordering accuracy, mean errors, the gap closed and the
/// Mann-Whitney p-values per task.
fn print_scenario(results: &paper::Results, s: &paper::ScenarioResults) {
    let acc: Vec<String> = s
        .accuracy
        .iter()
        .map(|(n, a)| format!("{n}:{:.0}%", 100.0 * a))
        .collect();
    println!("{:<10} ordering accuracy {}", s.scenario, acc.join(" "));
    let err: Vec<String> = results
        .methods
        .iter()
        .map(|m| {
            let all: Vec<f64> = s.errors[m].iter().flatten().copied().collect();
            format!("{m} {:.4}", muster_paper::experiment::mean(&all))
        })
        .collect();
    println!("{:<10} mean weighted error: {}", "", err.join(", "));
    let closed: Vec<String> = s
        .gap
        .closed
        .iter()
        .filter(|(m, _)| m.as_str() != "no_preference" && m.as_str() != "oracle")
        .map(|(m, v)| match v {
            Some(v) => format!("{m} {:.1}%", 100.0 * v),
            None => format!("{m} –"),
        })
        .collect();
    println!(
        "{:<10} gap closed (gap {:.1}% of no_preference): {}; pooled p preference vs inverse {}",
        "",
        100.0 * s.gap.relative,
        closed.join(", "),
        s.pooled
            .first()
            .map(|t| muster_paper::experiment::fmt_p(t.one_sided))
            .unwrap_or_default()
    );
    for (m, t) in s.p_values.iter().enumerate() {
        let p: Vec<String> = t
            .pairs
            .iter()
            .map(|p| {
                format!(
                    "{} vs {} {}",
                    p.a,
                    p.b,
                    muster_paper::experiment::fmt_p(p.two_sided)
                )
            })
            .collect();
        println!("{:<10} task {m}: Mann-Whitney p {}", "", p.join(", "));
    }
}

/// The FIFA 20 study: run it with a progress bar, write its report into `out` and print
/// a line per variant and the best top-k.
fn run_fifa(ds: &muster_paper::fifa::Dataset, cfg: &fifa::Config, out: &Path) -> Result<()> {
    let bar = progress_bar((cfg.folds * cfg.test_lineups) as u64, "test line-ups");
    let results = fifa::run(ds, cfg, |done, _| bar.set_position(done as u64))?;
    bar.finish_and_clear();
    fifa::write(&results, out)?;
    for v in results
        .methods
        .iter()
        .chain(&results.inverse)
        .chain(&results.formulas)
    {
        println!(
            "{:<22} {:.2} of 11 correct ({:.1}%), {:.3} x baseline, {:.2} ms per allocation",
            v.name,
            v.mean_correct,
            100.0 * v.mean_score,
            v.normalized_score,
            v.mean_solve_ms
        );
    }
    if let Some(best) = results
        .top_k
        .iter()
        .max_by(|a, b| a.mean_score.total_cmp(&b.mean_score))
    {
        println!(
            "best top-k: {} with {:.2} of 11 ({:.3} x baseline)",
            best.name, best.mean_correct, best.normalized_score
        );
    }
    println!("report: {}", out.join("report.md").display());
    Ok(())
}
