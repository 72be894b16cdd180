//! `muster simulate`: demonstrations from the paper's simulated expert.

use anyhow::{Context, Result};
use muster_paper::sim::{Expert, Scenario};
use std::io::{BufWriter, Write};
use std::path::PathBuf;

/// Write demonstrations of the simulated expert (the paper's setup: 3 tasks, 3 species of
/// 15 agents, 3 traits) as JSON Lines. Deterministic for a seed.
#[derive(clap::Args)]
pub struct Args {
    /// W* scenario: single, unique, equal, close, or a JSON matrix (one row for all tasks
    /// or one row per task).
    #[arg(long, default_value = "unique")]
    pub scenario: String,
    /// Number of demonstrations.
    #[arg(long, default_value_t = 1000)]
    pub demos: usize,
    /// Seed of the team draws.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output file (default standard output).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
}

pub fn run(a: Args) -> Result<()> {
    let scenario: Scenario = a.scenario.parse()?;
    let expert = Expert::paper(&scenario)?;
    let mut out: Box<dyn Write> = match &a.output {
        Some(p) => Box::new(BufWriter::new(
            std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?,
        )),
        None => Box::new(BufWriter::new(std::io::stdout().lock())),
    };
    let bar = crate::experiment::progress_bar(a.demos as u64, "demonstrations");
    for d in expert.demonstrations(a.demos, a.seed) {
        serde_json::to_writer(&mut out, &d?)?;
        out.write_all(b"\n")?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    out.flush()?;
    Ok(())
}
