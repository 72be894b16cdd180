//! `muster allocate`: serve allocation requests from files with an optional model.

use anyhow::{Context, Result};
use muster::message::allocation::{AllocateRequest, ErrorReply};
use muster::Model;
use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;

/// Allocate a team (or a stream of teams) the way the learned expert would.
///
/// A request is `{"q": S×U, "available": [S], "assign_all"?, "task_size"?: [[lo, hi]; M],
/// "top_k"?, "method"?, "exact"?, "time_limit_ms"?, "y_star"?, "weights"?}`; what it leaves
/// out (target, weights) comes from `--model`. The reply is printed as one JSON line.
#[derive(clap::Args)]
pub struct Args {
    /// The learned model (`muster learn` output).
    #[arg(short, long, env = "MUSTER_MODEL")]
    pub model: Option<PathBuf>,
    /// One request as a JSON file (`-` for standard input).
    #[arg(required_unless_present = "requests", conflicts_with = "requests")]
    pub request: Option<PathBuf>,
    /// Requests in JSON Lines (`-` for standard input): one reply line per request, in
    /// order; a bad line gets an error reply and the rest go on.
    #[arg(long)]
    pub requests: Option<PathBuf>,
    /// Threads per solve: 2 (the default) runs the neighbourhood search on a second
    /// thread beside the bound for problems not settled at once; 1 keeps one thread.
    #[arg(long, default_value_t = 2, env = "MUSTER_SOLVE_THREADS")]
    pub threads: usize,
    /// Deterministic mode: each solve shares this many work units among its phases
    /// instead of the time, on one thread, so that the same request gets the same reply
    /// on any machine and under any load (as long as the request's time limit does not
    /// end it first; a warning says so). A second holds 3.5–6·10⁵ units on the 2-core
    /// dev machine; see docs/allocation.md.
    #[arg(long, env = "MUSTER_WORK_LIMIT", value_parser = clap::value_parser!(u64).range(1..))]
    pub work_limit: Option<u64>,
}

fn open(path: &PathBuf) -> Result<Box<dyn BufRead>> {
    Ok(if path.as_os_str() == "-" {
        Box::new(BufReader::new(std::io::stdin()))
    } else {
        Box::new(BufReader::new(
            std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?,
        ))
    })
}

fn reply_line(text: &str, model: Option<&Model>, a: &Args) -> (String, bool) {
    let serving = muster::serve::Serving {
        threads: a.threads,
        work_limit: a.work_limit,
        ..Default::default()
    };
    let result =
        AllocateRequest::from_json(text).and_then(|r| muster::serve::answer(&r, model, &serving));
    match result {
        Ok(reply) => (
            serde_json::to_string(&reply).expect("reply serializes"),
            true,
        ),
        Err(e) => (
            serde_json::to_string(&ErrorReply::from(&e)).expect("error serializes"),
            false,
        ),
    }
}

pub fn run(a: Args) -> Result<()> {
    let model = a.model.as_deref().map(Model::load).transpose()?;
    let mut out = std::io::stdout().lock();
    if let Some(path) = &a.request {
        let mut text = String::new();
        open(path)?.read_to_string(&mut text)?;
        let (line, ok) = reply_line(&text, model.as_ref(), &a);
        writeln!(out, "{line}")?;
        if !ok {
            anyhow::bail!("the request failed (the error reply is on standard output)");
        }
        return Ok(());
    }
    let path = a
        .requests
        .clone()
        .expect("clap requires one of request/requests");
    let (mut served, mut failed) = (0u64, 0u64);
    for line in open(&path)?.lines() {
        let line = line.with_context(|| format!("reading {}", path.display()))?;
        if line.trim().is_empty() {
            continue;
        }
        let (reply, ok) = reply_line(&line, model.as_ref(), &a);
        writeln!(out, "{reply}")?;
        out.flush()?;
        if ok {
            served += 1;
        } else {
            failed += 1;
        }
    }
    tracing::info!(served, failed, "requests done");
    Ok(())
}

use std::io::Read;
