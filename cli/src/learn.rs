//! `muster learn`: stream demonstrations from a JSON Lines file into the accumulator and
//! write the model.

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use muster::demo::JsonLines;
use muster::infer::confidence::Bootstrap;
use muster::infer::{Formula, Method};
use muster::{Accumulator, Model, WeightParams};
use std::fs::File;
use std::io::{BufRead, BufReader, IsTerminal, Write};
use std::path::PathBuf;

/// Learn a model from demonstrations.
///
/// Reads one demonstration per line, `{"q": S×U traits, "x": M×S counts, "available": [S]?}`,
/// in constant memory, and prints the model to stdout or to `-o`: a `muster.model/4` JSON
/// document with its confidence (90 % bootstrap intervals of every weight and target cell,
/// and per task the probability that its order of traits is settled), or a
/// `muster.model/3` one with `--confidence 0`. Any bad line stops the run with an error
/// naming the line.
///
/// The weight formula is `scaled` by default (the authors' code: CVs scaled by their
/// maximum over traits, β = 0, rows normalised), under which learned preferences change
/// allocations; `--formula paper` is the paper's text (raw CVs, β = 0.5). Each parameter
/// flag overrides that formula's default.
#[derive(clap::Args)]
pub struct Args {
    /// Demonstrations in JSON Lines; `-` reads standard input.
    pub demos: PathBuf,
    /// Write the model here instead of standard output.
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Weight formula: `scaled` (authors' code, default) or `paper` (paper's text).
    #[arg(long, default_value_t = Formula::Scaled)]
    pub formula: Formula,
    /// α, frequency of the cosine (default 2).
    #[arg(long)]
    pub alpha: Option<f64>,
    /// β, phase of the cosine (default 0 for scaled, 0.5 for paper).
    #[arg(long, allow_hyphen_values = true)]
    pub beta: Option<f64>,
    /// τ, divisor of the diversity term (default 2).
    #[arg(long)]
    pub tau: Option<f64>,
    /// c, offset and the weight where a CV is undefined (default 0.5).
    #[arg(long)]
    pub c: Option<f64>,
    /// Normalise each task's weights to sum to 1 (default true for scaled, false for paper).
    #[arg(long)]
    pub normalize: Option<bool>,
    /// Diversity term of the no_inherent_diversity baseline, in [0, 1] (default 0.5).
    #[arg(long)]
    pub no_inherent: Option<f64>,
    /// Forget old demonstrations exponentially with this half-life (in demonstrations).
    #[arg(long)]
    pub half_life: Option<f64>,
    /// Comma-separated task names (M), carried into the model.
    #[arg(long, value_delimiter = ',')]
    pub task_names: Option<Vec<String>>,
    /// Comma-separated trait names (U), carried into the model.
    #[arg(long, value_delimiter = ',')]
    pub trait_names: Option<Vec<String>>,
    /// Model version to stamp on the output.
    #[arg(long, default_value_t = 1)]
    pub version: u64,
    /// Bootstrap replicates of the model's confidence (per-cell intervals of W and Ŷ*,
    /// per-task order probabilities, in a `muster.model/4` document); 0 writes a
    /// `muster.model/3` document without. Default 200, or 0 with --half-life (the
    /// bootstrap assumes independent, equally weighted demonstrations). Costs about one
    /// accumulation per replicate and demonstration.
    #[arg(long)]
    pub confidence: Option<usize>,
    /// Nominal level of the intervals, in (0, 1).
    #[arg(long, default_value_t = 0.9)]
    pub level: f64,
    /// Seed of the bootstrap's draws (the same seed and input give the same intervals).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// The accumulator `muster learn` feeds: the point model alone, or with its bootstrap.
enum Learning {
    Point(Accumulator),
    Bootstrap(Box<Bootstrap>),
}

impl Learning {
    fn new(a: &Args) -> Result<Learning> {
        if !(a.level > 0.0 && a.level < 1.0) {
            anyhow::bail!("--level must be in (0, 1), got {}", a.level);
        }
        Ok(match (a.half_life, a.confidence) {
            (Some(_), Some(b)) if b > 0 => anyhow::bail!(
                "--confidence needs equally weighted demonstrations: drop --half-life or use --confidence 0"
            ),
            (Some(h), _) => Learning::Point(Accumulator::with_half_life(h)?),
            (None, Some(0)) => Learning::Point(Accumulator::new()),
            (None, b) => Learning::Bootstrap(Box::new(Bootstrap::new(b.unwrap_or(200), a.seed)?)),
        })
    }

    fn add(&mut self, d: &muster::Demonstration) -> muster::error::Result<()> {
        match self {
            Learning::Point(acc) => acc.add(d),
            Learning::Bootstrap(b) => b.add(d),
        }
    }

    fn point(&self) -> &Accumulator {
        match self {
            Learning::Point(acc) => acc,
            Learning::Bootstrap(b) => b.point(),
        }
    }
}

pub fn run(a: Args) -> Result<()> {
    let d = WeightParams::for_formula(a.formula);
    let params = WeightParams {
        formula: a.formula,
        alpha: a.alpha.unwrap_or(d.alpha),
        beta: a.beta.unwrap_or(d.beta),
        tau: a.tau.unwrap_or(d.tau),
        c: a.c.unwrap_or(d.c),
        normalize: a.normalize.unwrap_or(d.normalize),
        no_inherent: a.no_inherent.unwrap_or(d.no_inherent),
    };
    params.validate()?;
    let mut acc = Learning::new(&a)?;

    let (reader, len): (Box<dyn BufRead>, Option<u64>) = if a.demos.as_os_str() == "-" {
        (Box::new(std::io::stdin().lock()), None)
    } else {
        let f = File::open(&a.demos).with_context(|| format!("opening {}", a.demos.display()))?;
        let len = f.metadata().ok().map(|m| m.len());
        (Box::new(BufReader::with_capacity(1 << 20, f)), len)
    };
    let bar = progress(len);
    let mut lines = JsonLines::new(reader);
    let mut last_draw = 0u64;
    let name = a.demos.display().to_string();
    while let Some(item) = lines.next() {
        let (line, d) = item.with_context(|| format!("in {name}"))?;
        acc.add(&d)
            .with_context(|| format!("in {name}: line {line}"))?;
        if let Some(b) = &bar {
            let n = acc.point().demonstrations();
            if n - last_draw >= 4096 {
                last_draw = n;
                b.set_position(lines.bytes_read());
                b.set_message(format!("{n} demonstrations"));
            }
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let st = acc
        .point()
        .statistics()
        .with_context(|| format!("{name} holds no demonstrations"))?;
    let mut model =
        Model::from_statistics(&st, params, a.version).with_names(a.task_names, a.trait_names)?;
    model.half_life = acc.point().half_life();
    let intervals = match &acc {
        Learning::Bootstrap(b) => match b.intervals(Method::Preference, &params, a.level) {
            Ok(iv) => Some(iv),
            Err(e @ muster::Error::NoModel(_)) => {
                tracing::warn!(error = %e, "the model is written without a confidence");
                None
            }
            Err(e) => return Err(e.into()),
        },
        Learning::Point(_) => None,
    };
    if let Some(iv) = intervals {
        let p: Vec<String> = iv
            .order_probability
            .iter()
            .map(|p| format!("{p:.2}"))
            .collect();
        tracing::info!(
            replicates = iv.replicates,
            level = iv.level,
            order_probability = %p.join(", "),
            "confidence: the share of bootstrap models ranking each task's traits as this one"
        );
        model = model.with_confidence(iv)?;
    }
    let text = model.to_json_pretty();
    match a.output {
        Some(p) => {
            std::fs::write(&p, text + "\n").with_context(|| format!("writing {}", p.display()))?
        }
        None => {
            let mut out = std::io::stdout().lock();
            writeln!(out, "{text}")?;
        }
    }
    tracing::info!(demonstrations = st.demonstrations, "model learned");
    Ok(())
}

/// A byte-progress bar on a terminal for inputs of known length; none otherwise.
fn progress(len: Option<u64>) -> Option<ProgressBar> {
    let len = len?;
    if !std::io::stderr().is_terminal() || len < (8 << 20) {
        return None;
    }
    let b = ProgressBar::new(len);
    b.set_style(
        ProgressStyle::with_template("{bar:40} {bytes}/{total_bytes} {msg} ({eta})")
            .expect("valid template"),
    );
    Some(b)
}
