//! `muster up`: the whole system on this host, no servers to install.

use anyhow::{bail, Context, Result};
use muster::allocate::Objective;
use muster::infer::Method;
use muster::message::allocation::{AllocateReply, AllocateRequest};
use muster::Model;
use muster_paper::experiment::paper::weighted_mismatch;
use muster_paper::sim::{self, Expert, Scenario};
use muster_services::client::Client;
use muster_services::transport::ipc::IpcClient;
use muster_services::transport::net::ZenohConfig;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Start a learner and an allocator as separate processes on this host (iceoryx2 shared
/// memory between local processes, zenoh peers on loopback for remote clients), stream
/// simulated demonstrations over shared memory, show the weights converging, compare the
/// learned weights with the expert's hidden ones, then allocate new teams with the learned
/// preferences next to the no-preference baseline. Ctrl-C stops everything.
///
/// The default expert is the authors' (per-task preferences `equal_perm`, a full-supply
/// target, the task-norm objective): one where learning the preferences matters.
#[derive(clap::Args)]
pub struct Args {
    /// W* scenario of the simulated expert: single, unique, equal, close, equal_perm or a
    /// JSON matrix.
    #[arg(long, default_value = "equal_perm")]
    pub scenario: String,
    /// The simulated expert: `authors` (full-supply target, task-norm objective) or
    /// `paper` (the paper's text: reachable target, squared objective).
    #[arg(long, default_value = "authors")]
    pub expert: muster_paper::experiment::paper::Construction,
    /// Demonstrations to stream.
    #[arg(long, default_value_t = 2000)]
    pub demos: usize,
    /// Demonstrations per batch.
    #[arg(long, default_value_t = 100)]
    pub batch: usize,
    /// Demonstrations per second (0: as fast as the expert simulator goes).
    #[arg(long, default_value_t = 2000)]
    pub rate: u64,
    /// New teams to allocate at the end.
    #[arg(long, default_value_t = 3)]
    pub teams: usize,
    /// Fleet name (default: unique to this run).
    #[arg(long)]
    pub fleet: Option<String>,
    /// Loopback port the learner listens on for remote clients (0: any free port).
    #[arg(long, default_value_t = 0)]
    pub port: u16,
    /// Seed of the simulated teams.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Also serve the live dashboard (`muster dashboard`) on 127.0.0.1, and keep the
    /// fleet running after the teams are allocated, until Ctrl-C.
    #[arg(long)]
    pub dashboard: bool,
    /// Port of the dashboard (0: any free port).
    #[arg(long, default_value_t = 7070)]
    pub dashboard_port: u16,
}

fn fmt_row(r: &[f64]) -> String {
    let v: Vec<String> = r.iter().map(|x| format!("{x:.3}")).collect();
    format!("[{}]", v.join(", "))
}

fn fmt_rows(rows: &[Vec<f64>]) -> String {
    let v: Vec<String> = rows.iter().map(|r| fmt_row(r)).collect();
    format!("[{}]", v.join(", "))
}

/// Children stopped with SIGTERM (so they clean up) when dropped.
struct Children(Vec<(String, Child)>);

impl Drop for Children {
    fn drop(&mut self) {
        for (_, c) in &mut self.0 {
            // SAFETY: kill(2) on our own child's pid.
            unsafe {
                libc::kill(c.id() as i32, libc::SIGTERM);
            }
        }
        for (name, c) in &mut self.0 {
            let deadline = Instant::now() + Duration::from_secs(5);
            loop {
                match c.try_wait() {
                    Ok(Some(_)) => break,
                    Ok(None) if Instant::now() < deadline => {
                        std::thread::sleep(Duration::from_millis(20))
                    }
                    _ => {
                        eprintln!("muster up: {name} did not stop; killing it");
                        let _ = c.kill();
                        let _ = c.wait();
                        break;
                    }
                }
            }
        }
    }
}

fn spawn(name: &str, args: &[String]) -> Result<(String, Child)> {
    let exe = std::env::current_exe()?;
    // The dashboard prints its URL; the services' output is their logs on stderr.
    let stdout = if name == "dashboard" {
        Stdio::inherit()
    } else {
        Stdio::null()
    };
    let child = Command::new(exe)
        .args(args)
        .stdin(Stdio::null())
        .stdout(stdout)
        .stderr(Stdio::inherit())
        .env(
            "MUSTER_LOG",
            // zenoh's start-up warnings (scouting, no peers yet) are not news in a normal run.
            std::env::var("MUSTER_LOG").unwrap_or_else(|_| "warn,zenoh=error".into()),
        )
        .spawn()
        .with_context(|| format!("starting the {name}"))?;
    Ok((name.to_string(), child))
}

/// `muster up`: see [`Args`].
pub fn run(a: Args) -> Result<()> {
    let stop = muster_cli::process::stop_flag()?;
    let fleet = a
        .fleet
        .clone()
        .unwrap_or_else(|| format!("up-{}", std::process::id()));
    let endpoints = Endpoints::pick(a.port)?;
    let mut children = start_fleet(&a, &fleet, &endpoints)?;
    let Endpoints { learner, allocator } = &endpoints;
    println!("muster up: fleet {fleet:?}; learner on {learner}, allocator on {allocator} (remote clients: -e {learner} -e {allocator})");

    let client = Client::connect(
        &ZenohConfig::loopback(vec![], vec![learner.clone(), allocator.clone()]),
        &fleet,
    )?;
    let progress = Progress::default();
    let _watch = progress.watch(&client)?;
    // Wait for the learner to be reachable.
    client.wait_for_learner(Duration::from_secs(15))?;
    let local = connect_local(&fleet, &stop)?;

    let scenario: Scenario = a.scenario.parse()?;
    let expert = match a.expert {
        muster_paper::experiment::paper::Construction::Authors => Expert::authors(&scenario, 0)?,
        muster_paper::experiment::paper::Construction::Paper => Expert::paper(&scenario)?,
    };
    let truth = muster::matrix::to_rows(&expert.weights);
    println!(
        "streaming {} demonstrations of the simulated expert ({} expert, scenario {scenario}, W* = {}, objective {})",
        a.demos,
        a.expert,
        fmt_rows(&truth),
        expert.objective
    );
    let sent = stream_demos(&a, &expert, &local, &progress, &stop)?;
    let model = wait_for_demos(&client, sent)?;
    report_weights(&model, &truth);
    allocate_teams(&a, &expert, &local, &truth, model.version)?;
    if a.dashboard {
        keep_running(&mut children, &stop)?;
    }
    drop(children);
    println!("muster up: stopped the learner and the allocator");
    Ok(())
}

/// The loopback zenoh endpoints the learner and the allocator listen on.
struct Endpoints {
    /// The learner's: on `--port`, or a free port.
    learner: String,
    /// The allocator's own, so that clients reach it directly: a free port.
    allocator: String,
}

impl Endpoints {
    /// The learner on `port` (0: any free port), the allocator on a free port.
    fn pick(port: u16) -> Result<Self> {
        let port = if port == 0 {
            muster_services::transport::net::free_port()?
        } else {
            port
        };
        let learner = format!("tcp/127.0.0.1:{port}");
        // The allocator listens on its own loopback port too, so clients reach it directly.
        let allocator = format!(
            "tcp/127.0.0.1:{}",
            muster_services::transport::net::free_port()?
        );
        Ok(Self { learner, allocator })
    }
}

/// Starts the learner, the allocator and (with `--dashboard`) the dashboard of `fleet`
/// as child processes, listening on `endpoints`.
fn start_fleet(a: &Args, fleet: &str, endpoints: &Endpoints) -> Result<Children> {
    let Endpoints {
        learner: endpoint,
        allocator: alloc_endpoint,
    } = endpoints;
    let common = |role: &str| -> Vec<String> {
        vec![
            "serve".into(),
            role.into(),
            "--fleet".into(),
            fleet.to_string(),
            "--no-multicast-scouting".into(),
        ]
    };
    let mut learner = common("learner");
    learner.extend(["-l".into(), endpoint.clone()]);
    let mut allocator = common("allocator");
    allocator.extend([
        "-e".into(),
        endpoint.clone(),
        "-l".into(),
        alloc_endpoint.clone(),
    ]);
    let mut children = Children(vec![
        spawn("learner", &learner)?,
        spawn("allocator", &allocator)?,
    ]);
    if a.dashboard {
        let dashboard: Vec<String> = vec![
            "dashboard".into(),
            "--fleet".into(),
            fleet.to_string(),
            "--no-multicast-scouting".into(),
            "-e".into(),
            endpoint.clone(),
            "-e".into(),
            alloc_endpoint.clone(),
            "--port".into(),
            a.dashboard_port.to_string(),
        ];
        children.0.push(spawn("dashboard", &dashboard)?);
    }
    Ok(children)
}

/// The learner's progress as the weight watch sees it: the latest model version, the
/// demonstrations it came from, and its weights.
#[derive(Default)]
struct Progress {
    /// The highest model version seen.
    latest: Arc<AtomicU64>,
    /// The most demonstrations a model came from.
    n_seen: Arc<AtomicU64>,
    /// The weights of the last update (empty before any).
    last_weights: Arc<std::sync::Mutex<Vec<Vec<f64>>>>,
}

impl Progress {
    /// Follows `client`'s weight updates until the returned subscriber drops.
    fn watch(&self, client: &Client) -> Result<zenoh::pubsub::Subscriber<()>> {
        let (latest, n_seen, last_weights) = (
            self.latest.clone(),
            self.n_seen.clone(),
            self.last_weights.clone(),
        );
        Ok(client.watch_weights(move |m| {
            latest.fetch_max(m.version, Ordering::Relaxed);
            n_seen.fetch_max(m.demonstrations, Ordering::Relaxed);
            *last_weights.lock().expect("lock") = m.weights.clone();
        })?)
    }

    /// The progress line: demonstrations, version and weights so far.
    fn line(&self) -> String {
        let w = self.last_weights.lock().expect("lock").clone();
        format!(
            "  N = {:>6}  version {:>4}  weights: {}",
            self.n_seen.load(Ordering::Relaxed),
            self.latest.load(Ordering::Relaxed),
            if w.is_empty() {
                "-".to_string()
            } else {
                fmt_rows(&w)
            }
        )
    }
}

/// This process's client over iceoryx2 shared memory, once `fleet`'s allocator is up
/// (15 s at most, or until `stop`). This process is local: demonstrations and
/// allocation requests go over iceoryx2 shared memory; zenoh serves the model query and
/// the weight watch (and remote clients).
fn connect_local(fleet: &str, stop: &AtomicBool) -> Result<IpcClient> {
    let local = IpcClient::connect(fleet)?;
    let t0 = Instant::now();
    while !local.has_allocator() {
        if t0.elapsed() > Duration::from_secs(15) || stop.load(Ordering::Relaxed) {
            bail!("the allocator did not come up within 15 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    // Let the learner's shared-memory subscriber connect before the first batch.
    std::thread::sleep(Duration::from_millis(300));
    Ok(local)
}

/// Streams `--demos` demonstrations of `expert` over `local` in batches of `--batch` at
/// `--rate`, with a progress bar and, every 500 ms and at the end, the progress line;
/// stops early on `stop`. The demonstrations sent.
fn stream_demos(
    a: &Args,
    expert: &Expert,
    local: &IpcClient,
    progress: &Progress,
    stop: &AtomicBool,
) -> Result<usize> {
    let bar = crate::experiment::progress_bar(a.demos as u64, "demonstrations");
    let mut demos = expert.demonstrations(a.demos, a.seed);
    let start = Instant::now();
    let mut sent = 0usize;
    let mut last_print = Instant::now();
    while sent < a.demos && !stop.load(Ordering::Relaxed) {
        let n = a.batch.min(a.demos - sent).max(1);
        let batch: Vec<_> = demos.by_ref().take(n).collect::<muster::Result<_>>()?;
        local.publish_demos(&batch)?;
        sent += batch.len();
        bar.set_position(sent as u64);
        if a.rate > 0 {
            let due = start + Duration::from_secs_f64(sent as f64 / a.rate as f64);
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
        }
        if last_print.elapsed() > Duration::from_millis(500) || sent == a.demos {
            last_print = Instant::now();
            let line = progress.line();
            if bar.is_hidden() {
                println!("{line}");
            } else {
                bar.println(line);
            }
        }
    }
    bar.finish_and_clear();
    Ok(sent)
}

/// The learner's model once it has all `sent` demonstrations, or what it has after 5 s
/// (shared memory is best effort: report what arrived).
fn wait_for_demos(client: &Client, sent: usize) -> Result<Model> {
    let t0 = Instant::now();
    loop {
        let m = client.model_with_confidence(Duration::from_secs(2))?;
        if m.demonstrations as usize >= sent || t0.elapsed() > Duration::from_secs(5) {
            return Ok(m);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// `[lo, hi]` per trait.
fn fmt_intervals(lo: &[f64], hi: &[f64]) -> String {
    let v: Vec<String> = lo
        .iter()
        .zip(hi)
        .map(|(l, h)| format!("[{l:.3}, {h:.3}]"))
        .collect();
    v.join(" ")
}

/// Prints the model, then per task its learned weights next to the expert's `truth`,
/// whether they order the traits alike and, with the model's confidence, its intervals
/// and order probability.
fn report_weights(model: &Model, truth: &[Vec<f64>]) {
    println!(
        "model version {} from {} demonstrations ({} formula)",
        model.version, model.demonstrations, model.params.formula
    );
    let mut matched = 0;
    for (m, (learned, t)) in model.weights.iter().zip(truth).enumerate() {
        let ok = sim::order_recovered(learned, t);
        matched += ok as usize;
        println!(
            "  task {m}: learned {}  true {}  order {}",
            fmt_row(learned),
            fmt_row(t),
            if ok { "matches" } else { "differs" }
        );
        if let Some(c) = &model.confidence {
            println!(
                "          {:.0} % intervals {}  order settled with probability {:.2}",
                100.0 * c.level,
                fmt_intervals(&c.weights_lo[m], &c.weights_hi[m]),
                c.order_probability[m]
            );
        }
    }
    println!(
        "  the learned weights order the traits as the expert does in {matched} of {} tasks",
        truth.len()
    );
}

/// Allocates `--teams` new teams over `local`, each with the learned preferences
/// (`version` of the model or later) and without, and prints each allocation's
/// ground-truth error against the expert's `truth` and target.
fn allocate_teams(
    a: &Args,
    expert: &Expert,
    local: &IpcClient,
    truth: &[Vec<f64>],
    version: u64,
) -> Result<()> {
    let mut rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(a.seed ^ 0xabc);
    let y_true = muster::matrix::to_rows(&expert.y_star);
    let error = |x: &[Vec<u32>], q: &nalgebra::DMatrix<f64>| -> Result<f64> {
        let y = muster::matrix::from_rows("x", x)?.map(|v| v as f64) * q;
        let per_task: Vec<f64> = (0..truth.len())
            .map(|m| {
                let row: Vec<f64> = y.row(m).iter().copied().collect();
                weighted_mismatch(&truth[m], &y_true[m], &row)
            })
            .collect();
        Ok(per_task.iter().sum::<f64>() / per_task.len() as f64)
    };
    for t in 0..a.teams {
        let q = expert.setup.draw_team(&mut rng);
        let mut errors = Vec::new();
        for method in [Method::Preference, Method::NoPreference] {
            let reply = allocate_team(expert, local, &q, method, version)?;
            let e = error(&reply.x, &q)?;
            errors.push(e);
            println!(
                "team {t} {:<14} (over iceoryx2): x = {:?}  objective {:.3}  optimal {}  model version {}  ground-truth error {e:.4}  ({} µs)",
                muster_paper::experiment::method_name(method),
                reply.x,
                reply.objective,
                reply.optimal,
                reply
                    .model_version
                    .map(|v| v.to_string())
                    .unwrap_or_else(|| "none".into()),
                reply.solve_micros
            );
        }
        println!(
            "team {t}: ground-truth error with preferences {:.4}, without {:.4}",
            errors[0], errors[1]
        );
    }
    Ok(())
}

/// Team `q` allocated over `local` with `method` (the no-preference baseline with the
/// squared objective, else the expert's), retried for 5 s until the reply comes from
/// model `version` or later.
fn allocate_team(
    expert: &Expert,
    local: &IpcClient,
    q: &nalgebra::DMatrix<f64>,
    method: Method,
    version: u64,
) -> Result<AllocateReply> {
    let objective = match method {
        Method::NoPreference => Objective::Squared,
        _ => expert.objective,
    };
    let req = AllocateRequest {
        method: Some(method),
        objective: Some(objective),
        ..AllocateRequest::for_team(q, expert.setup.available.clone())
    };
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        let r = local.allocate(&req, Duration::from_secs(5))?;
        if r.model_version >= Some(version) || Instant::now() > deadline {
            return Ok(r);
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// With `--dashboard`: keeps the fleet running until `stop`, or fails once the
/// dashboard has exited.
fn keep_running(children: &mut Children, stop: &AtomicBool) -> Result<()> {
    println!("muster up: the fleet and its dashboard keep running; Ctrl-C stops them");
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(100));
        // A dashboard that could not start (its port in use, say) has said why on
        // stderr; there is nothing left to keep running for.
        let gone = children
            .0
            .iter_mut()
            .find(|(name, _)| name == "dashboard")
            .and_then(|(_, c)| c.try_wait().ok().flatten());
        if let Some(status) = gone {
            bail!("the dashboard exited ({status}); the fleet is stopped");
        }
    }
    Ok(())
}
