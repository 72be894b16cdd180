//! `muster suggest`: which team the expert should demonstrate next.

use anyhow::{Context, Result};
use muster::allocate::{AllocationOptions, Team};
use muster::demo::JsonLines;
use muster::infer::confidence::Bootstrap;
use muster::infer::suggest::rank;
use muster::infer::{Formula, Method, WeightParams};
use muster::message::allocation::AllocateRequest;
use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;

/// Rank candidate teams by how much the expert's allocation of each would tell the
/// learner.
///
/// Learns the bootstrap of the demonstrations (as `muster learn` does for a model's
/// confidence), lets a committee of its models allocate every team of the pool, and
/// prints one JSON line per team, most informative first:
/// `{"team": i, "disagreement": d, "distinct": k}`, where `d = 1 − (models agreeing with
/// the most common allocation) / (models)` and `k` is the number of distinct allocations
/// (docs/confidence.md#which-team-to-demonstrate-next). Pool lines are allocation
/// requests (`{"q": S×U, "available": [S]}`; their other fields are not used). Instead of
/// a pool, `--fleet` draws the candidates from a fleet description:
/// `{"mu": S×U, "sigma": S×U, "available": [S], "teams": N}`, each team's traits
/// `max(0, μ + σ·z)` entrywise with z standard normal (the simulated expert's teams).
#[derive(clap::Args)]
pub struct Args {
    /// Demonstrations in JSON Lines (`-` reads standard input).
    pub demos: PathBuf,
    /// Candidate teams, one allocation request per line.
    #[arg(long, required_unless_present = "fleet", conflicts_with = "fleet")]
    pub pool: Option<PathBuf>,
    /// Or a fleet description (JSON) to draw the candidate teams from.
    #[arg(long)]
    pub fleet: Option<PathBuf>,
    /// Models in the committee (at most the replicates).
    #[arg(long, default_value_t = 30)]
    pub models: usize,
    /// Bootstrap replicates.
    #[arg(long, default_value_t = 200)]
    pub replicates: usize,
    /// Print only the first this many teams (0: all).
    #[arg(long, default_value_t = 0)]
    pub top: usize,
    /// Weight formula of the models (`scaled` or `paper`).
    #[arg(long, default_value_t = Formula::Scaled)]
    pub formula: Formula,
    /// Seed of the bootstrap's draws (and of the teams drawn from `--fleet`).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

fn reader(path: &PathBuf) -> Result<Box<dyn BufRead>> {
    if path.as_os_str() == "-" {
        return Ok(Box::new(std::io::stdin().lock()));
    }
    let f = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    Ok(Box::new(BufReader::new(f)))
}

/// The pool's teams, with the line of each bad one named.
fn pool(path: &PathBuf) -> Result<Vec<Team>> {
    let mut teams = Vec::new();
    for (i, line) in reader(path)?.lines().enumerate() {
        let line = line.with_context(|| format!("reading {}", path.display()))?;
        if line.trim().is_empty() {
            continue;
        }
        let req = AllocateRequest::from_json(&line)
            .and_then(|r| Team::new(muster::matrix::from_rows("q", &r.q)?, r.available))
            .with_context(|| format!("{}: line {}", path.display(), i + 1))?;
        teams.push(req);
    }
    anyhow::ensure!(!teams.is_empty(), "{} holds no teams", path.display());
    Ok(teams)
}

/// A fleet description: the species' trait means and spreads, their availability, and
/// how many teams to draw.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Fleet {
    mu: Vec<Vec<f64>>,
    sigma: Vec<Vec<f64>>,
    available: Vec<u32>,
    teams: usize,
}

/// The teams drawn from the fleet description at `path` (tasks: the demonstrations').
fn drawn(path: &PathBuf, seed: u64) -> Result<Vec<Team>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let f: Fleet = serde_json::from_str(&text).with_context(|| format!("{}", path.display()))?;
    anyhow::ensure!(
        (1..=muster::message::suggest::MAX_SUGGEST_TEAMS).contains(&f.teams),
        "{}: draw 1 to {} teams",
        path.display(),
        muster::message::suggest::MAX_SUGGEST_TEAMS
    );
    let setup = muster_paper::sim::Setup::new(
        muster::matrix::from_rows("mu", &f.mu)?,
        muster::matrix::from_rows("sigma", &f.sigma)?,
        f.available.clone(),
        1,
    )
    .with_context(|| format!("{}", path.display()))?;
    let mut rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(seed);
    (0..f.teams)
        .map(|_| Ok(Team::new(setup.draw_team(&mut rng), f.available.clone())?))
        .collect()
}

pub fn run(a: Args) -> Result<()> {
    let teams = match (&a.pool, &a.fleet) {
        (Some(p), _) => pool(p)?,
        (None, Some(f)) => drawn(f, a.seed)?,
        (None, None) => anyhow::bail!("give --pool or --fleet"),
    };
    let mut boot = Bootstrap::new(a.replicates, a.seed)?;
    let name = a.demos.display().to_string();
    for item in JsonLines::new(reader(&a.demos)?) {
        let (line, d) = item.with_context(|| format!("in {name}"))?;
        boot.add(&d)
            .with_context(|| format!("in {name}: line {line}"))?;
    }
    anyhow::ensure!(boot.demonstrations() > 0, "{name} holds no demonstrations");
    let params = WeightParams::for_formula(a.formula);
    let ranked = rank(
        boot.replicates(),
        Method::Preference,
        &params,
        &teams,
        a.models.min(a.replicates),
        &AllocationOptions::new(),
    )?;
    let shown = if a.top == 0 { ranked.len() } else { a.top };
    let mut out = std::io::stdout().lock();
    for s in ranked.iter().take(shown) {
        writeln!(out, "{}", serde_json::to_string(s)?)?;
    }
    Ok(())
}
