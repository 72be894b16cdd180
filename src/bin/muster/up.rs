//! `muster up`: the whole system on this host, no servers to install.

use anyhow::{bail, Context, Result};
use muster::client::Client;
use muster::sim::{Expert, Scenario};
use muster::transport::zenoh_link::ZenohArgs;
use muster::wire::AllocateRequest;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Start a learner and an allocator as separate processes on this host (iceoryx2 shared
/// memory between local processes, zenoh peers on loopback for remote clients), stream
/// simulated demonstrations from the paper's setup over shared memory, show the weights
/// converging, then allocate a few new teams. Ctrl-C stops everything.
#[derive(clap::Args)]
pub struct Args {
    /// W* scenario of the simulated expert.
    #[arg(long, default_value = "unique")]
    pub scenario: String,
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
}

fn free_port() -> Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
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
    let child = Command::new(exe)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .env(
            "MUSTER_LOG",
            std::env::var("MUSTER_LOG").unwrap_or_else(|_| "warn".into()),
        )
        .spawn()
        .with_context(|| format!("starting the {name}"))?;
    Ok((name.to_string(), child))
}

pub fn run(a: Args) -> Result<()> {
    let stop = muster::service::cli::stop_flag()?;
    let fleet = a
        .fleet
        .clone()
        .unwrap_or_else(|| format!("up-{}", std::process::id()));
    let port = if a.port == 0 { free_port()? } else { a.port };
    let endpoint = format!("tcp/127.0.0.1:{port}");
    // The allocator listens on its own loopback port too, so clients reach it directly.
    let alloc_endpoint = format!("tcp/127.0.0.1:{}", free_port()?);
    let common = |role: &str| -> Vec<String> {
        vec![
            "serve".into(),
            role.into(),
            "--fleet".into(),
            fleet.clone(),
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
    let children = Children(vec![
        spawn("learner", &learner)?,
        spawn("allocator", &allocator)?,
    ]);
    println!("muster up: fleet {fleet:?}; learner on {endpoint}, allocator on {alloc_endpoint} (remote clients: -e {endpoint} -e {alloc_endpoint})");

    let client = Client::connect(
        &ZenohArgs::loopback(vec![], vec![endpoint.clone(), alloc_endpoint.clone()]),
        &fleet,
    )?;
    let latest = Arc::new(AtomicU64::new(0));
    let n_seen = Arc::new(AtomicU64::new(0));
    let last_weights = Arc::new(std::sync::Mutex::new(Vec::<Vec<f64>>::new()));
    let _watch = {
        let (latest, n_seen, last_weights) = (latest.clone(), n_seen.clone(), last_weights.clone());
        client.watch_weights(move |m| {
            latest.fetch_max(m.version, Ordering::Relaxed);
            n_seen.fetch_max(m.demonstrations, Ordering::Relaxed);
            *last_weights.lock().expect("lock") = m.weights.clone();
        })?
    };
    // Wait for the learner to be reachable.
    client.wait_for_learner(Duration::from_secs(15))?;

    // This process is local: demonstrations and allocation requests go over iceoryx2
    // shared memory; zenoh serves the model query and the weight watch (and remote clients).
    let local = muster::transport::ipc::IpcClient::connect(&fleet)?;
    let t0 = Instant::now();
    while !local.has_allocator() {
        if t0.elapsed() > Duration::from_secs(15) || stop.load(Ordering::Relaxed) {
            bail!("the allocator did not come up within 15 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    // Let the learner's shared-memory subscriber connect before the first batch.
    std::thread::sleep(Duration::from_millis(300));

    let scenario: Scenario = a.scenario.parse()?;
    let expert = Expert::paper(&scenario)?;
    println!(
        "streaming {} demonstrations of the simulated expert (scenario {scenario}, W* row {:?})",
        a.demos,
        expert.weights.row(0).iter().collect::<Vec<_>>()
    );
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
            let w = last_weights.lock().expect("lock").clone();
            let line = format!(
                "  N = {:>6}  version {:>4}  weights task 0: {}",
                n_seen.load(Ordering::Relaxed),
                latest.load(Ordering::Relaxed),
                w.first()
                    .map(|r| format!("{:.4?}", r))
                    .unwrap_or_else(|| "-".into())
            );
            if bar.is_hidden() {
                println!("{line}");
            } else {
                bar.println(line);
            }
        }
    }
    bar.finish_and_clear();
    // Wait until the learner has every demonstration (shared memory is best effort:
    // report what arrived).
    let t0 = Instant::now();
    let model = loop {
        let m = client.model(Duration::from_secs(2))?;
        if m.demonstrations as usize >= sent || t0.elapsed() > Duration::from_secs(5) {
            break m;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    println!(
        "model version {} from {} demonstrations; weights: {:.4?}",
        model.version, model.demonstrations, model.weights
    );
    let mut rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(a.seed ^ 0xabc);
    for t in 0..a.teams {
        let q = expert.setup.draw_team(&mut rng);
        let req = AllocateRequest::for_team(&q, expert.setup.available.clone());
        let deadline = Instant::now() + Duration::from_secs(5);
        let reply = loop {
            let r = local.allocate(&req, Duration::from_secs(5))?;
            if r.model_version >= Some(model.version) || Instant::now() > deadline {
                break r;
            }
            std::thread::sleep(Duration::from_millis(50));
        };
        println!(
            "team {t} (over iceoryx2): x = {:?}  objective {:.3}  lower bound {:.3}  optimal {}  model version {:?}  ({} µs)",
            reply.x, reply.objective, reply.lower_bound, reply.optimal, reply.model_version, reply.solve_micros
        );
    }
    drop(children);
    println!("muster up: stopped the learner and the allocator");
    Ok(())
}
