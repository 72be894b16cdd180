//! `muster learn`: stream demonstrations from a JSON Lines file into the accumulator and
//! write the model.

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use muster::demo::JsonLines;
use muster::{Accumulator, Model, WeightParams};
use std::fs::File;
use std::io::{BufRead, BufReader, IsTerminal, Write};
use std::path::PathBuf;

/// Learn a model from demonstrations.
///
/// Reads one demonstration per line, `{"q": S×U traits, "x": M×S counts, "available": [S]?}`,
/// in constant memory, and prints the model (`muster.model/1` JSON) to stdout or to `-o`.
/// Any bad line stops the run with an error naming the line.
#[derive(clap::Args)]
pub struct Args {
    /// Demonstrations in JSON Lines; `-` reads standard input.
    pub demos: PathBuf,
    /// Write the model here instead of standard output.
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// α, frequency of the cosine in CV_obs.
    #[arg(long, default_value_t = WeightParams::default().alpha)]
    pub alpha: f64,
    /// β, phase of the cosine.
    #[arg(long, default_value_t = WeightParams::default().beta)]
    pub beta: f64,
    /// τ, divisor of CV_div.
    #[arg(long, default_value_t = WeightParams::default().tau)]
    pub tau: f64,
    /// c, offset and the weight where a CV is undefined.
    #[arg(long, default_value_t = WeightParams::default().c)]
    pub c: f64,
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
}

pub fn run(a: Args) -> Result<()> {
    let params = WeightParams {
        alpha: a.alpha,
        beta: a.beta,
        tau: a.tau,
        c: a.c,
    };
    params.validate()?;
    let mut acc = match a.half_life {
        Some(h) => Accumulator::with_half_life(h)?,
        None => Accumulator::new(),
    };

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
            if acc.demonstrations() - last_draw >= 4096 {
                last_draw = acc.demonstrations();
                b.set_position(lines.bytes_read());
                b.set_message(format!("{} demonstrations", acc.demonstrations()));
            }
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let st = acc
        .statistics()
        .with_context(|| format!("{name} holds no demonstrations"))?;
    let mut model =
        Model::from_statistics(&st, params, a.version).with_names(a.task_names, a.trait_names)?;
    model.half_life = acc.half_life();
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
