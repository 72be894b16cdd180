//! The compose deployment (docker-compose.yml, secure by default) under node loss and
//! partitions: a zenoh router, a learner with durable state, two allocator replicas and a
//! feeder, each in its own container, every link mutual TLS with a password and access
//! control on the router; this test is a remote client that reaches them through the
//! router with the client identity (and the producer identity to submit), its
//! certificates taken out of the stack's `certs` volume as a remote client would. It also
//! checks that a session without a certificate opens none, and that the client identity's
//! forged weight update changes no replica's model version.
//!
//! It needs a Docker engine, docker-compose and the image (scripts/build-images.sh), so
//! it is ignored by `cargo test`; `.ci/run` runs it where a Docker engine is present:
//!
//! ```text
//! scripts/build-images.sh && cargo test --test compose -- --ignored --nocapture
//! ```
//!
//! It prints the figures it measures (failover time, requests lost, convergence after a
//! partition, the learner's restart) as `figure:` lines.

use muster::message::allocation::AllocateRequest;
use muster_paper::sim::Setup;
use muster_services::client::Client;
use muster_services::transport::net::ZenohConfig;
use rand::SeedableRng;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::Wait;

use crate::services as common;

mod resilience;
mod submitter;
use submitter::{Submitted, Submitter};

const FLEET: &str = "composetest";
const COMPOSE_FILE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../docker-compose.yml");
const REPO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/..");

/// Run a command: its trimmed stdout, or what it printed when it failed.
fn output(cmd: &mut Command) -> Result<String, String> {
    let what = format!("{cmd:?}");
    let out = cmd.output().map_err(|e| format!("{what}: {e}"))?;
    if out.status.success() {
        Ok(String::from_utf8_lossy(&out.stdout).trim().to_string())
    } else {
        Err(format!(
            "{what}: {}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        ))
    }
}

fn run(program: &str, args: &[&str]) -> Result<String, String> {
    output(Command::new(program).args(args))
}

fn docker(args: &[&str]) -> String {
    run("docker", args).unwrap_or_else(|e| panic!("{e}"))
}

/// One compose project, torn down (containers, network, volume) when dropped.
struct Stack {
    project: String,
    /// The loopback ports router-a's and router-b's 7447 are published on (fixed, so that
    /// a restarted router is reached where it was).
    ports: [u16; 2],
}

impl Stack {
    fn compose(&self, args: &[&str]) -> Result<String, String> {
        output(
            Command::new("docker-compose")
                .args(["-f", COMPOSE_FILE, "-p", &self.project])
                .args(args)
                // The routers' ports on free host ports of loopback; a brisk feeder.
                .env(
                    "MUSTER_ROUTER_PUBLISH",
                    format!("127.0.0.1:{}", self.ports[0]),
                )
                .env(
                    "MUSTER_ROUTER_B_PUBLISH",
                    format!("127.0.0.1:{}", self.ports[1]),
                )
                .env("MUSTER_FLEET", FLEET)
                .env("MUSTER_FEED_RATE", "100")
                // The services' log filter: MUSTER_COMPOSE_LOG to diagnose (e.g.
                // "info,zenoh::net::routing=debug" for the routers' routing decisions).
                .env(
                    "MUSTER_LOG",
                    std::env::var("MUSTER_COMPOSE_LOG").unwrap_or_else(|_| "info".into()),
                ),
        )
    }

    fn up() -> Stack {
        let free = || muster_services::transport::net::free_port().expect("a free port");
        let stack = Stack {
            project: format!("mustertest{}", std::process::id()),
            ports: [free(), free()],
        };
        assert_ne!(stack.ports[0], stack.ports[1]);
        stack
            .compose(&["up", "-d"])
            .unwrap_or_else(|e| panic!("compose up: {e}"));
        stack
    }

    fn container(&self, service: &str) -> String {
        let id = self
            .compose(&["ps", "-q", service])
            .unwrap_or_else(|e| panic!("{e}"));
        assert!(!id.is_empty(), "no container for {service}");
        id
    }

    fn health(&self, service: &str) -> String {
        docker(&[
            "inspect",
            "-f",
            "{{if .State.Health}}{{.State.Health.Status}}{{else}}{{.State.Status}}{{end}}",
            &self.container(service),
        ])
    }

    fn wait_healthy(&self, services: &[&str], timeout: Duration) {
        let start = Instant::now();
        for s in services {
            loop {
                let h = self.health(s);
                if h == "healthy" {
                    break;
                }
                if start.elapsed() > timeout {
                    let logs = self.compose(&["logs", "--tail=30", s]).unwrap_or_default();
                    panic!("{s} is {h} after {timeout:?}:\n{logs}");
                }
                std::thread::sleep(Duration::from_millis(250));
            }
        }
    }

    /// The endpoints of router-a and router-b, as a client on the Docker host reaches them.
    fn router_endpoints(&self) -> Vec<String> {
        self.ports
            .iter()
            .map(|p| format!("tls/127.0.0.1:{p}"))
            .collect()
    }

    /// What a remote client is given (docs/deploy.md): the stack's certificates, copied
    /// out of the `certs` volume, and the router profiles of the client and the producer
    /// with their paths made absolute.
    /// The passwords were made by this deployment: one per identity, random, and the
    /// routers' dictionary holds exactly them.
    fn identities(&self, dir: &Path) {
        docker(&[
            "cp",
            &format!("{}:/certs", self.container("certs")),
            &dir.join("certs").display().to_string(),
        ]);
        let certs = dir.join("certs");
        let dict = std::fs::read_to_string(certs.join("credentials.txt")).unwrap();
        let mut seen = std::collections::BTreeSet::new();
        for id in muster_services::certs::DEFAULT_IDENTITIES {
            let pw =
                muster_services::credentials::read_password(&certs.join(format!("{id}.password")))
                    .unwrap_or_else(|e| panic!("{id}: {e}"));
            assert_eq!(pw.len(), muster_services::credentials::PASSWORD_LEN, "{id}");
            assert!(
                dict.lines().any(|l| l == format!("{id}:{pw}")),
                "{id} not in the dictionary"
            );
            assert!(seen.insert(pw), "{id}: a password repeated");
        }
        assert_eq!(dict.lines().count(), seen.len(), "{dict}");
        for role in ["client", "producer"] {
            let text = std::fs::read_to_string(
                Path::new(REPO).join(format!("configs/zenoh/secure/router/{role}.json5")),
            )
            .unwrap();
            let certs = dir.join("certs").display().to_string();
            let text = text
                .replace("\"certs/", &format!("\"{certs}/"))
                .replace("\"file:certs/", &format!("\"file:{certs}/"));
            std::fs::write(dir.join(format!("{role}.json5")), text).unwrap();
        }
    }

    fn network(&self) -> String {
        format!("{}_bus", self.project)
    }

    /// Kill the service's process with SIGKILL, as a crash would.
    fn kill(&self, service: &str) {
        docker(&["kill", "-s", "KILL", &self.container(service)]);
    }

    /// Start the service's container again (Docker's restart policy may already have).
    fn start(&self, service: &str) {
        let id = self.container(service);
        eventually(
            "the container running again",
            Duration::from_secs(30),
            || {
                let _ = run("docker", &["start", &id]);
                (docker(&["inspect", "-f", "{{.State.Running}}", &id]) == "true").then_some(())
            },
        );
    }
}

impl Drop for Stack {
    fn drop(&mut self) {
        if std::env::var_os("MUSTER_COMPOSE_KEEP").is_some() {
            eprintln!("leaving project {} running", self.project);
            return;
        }
        if let Err(e) = self.compose(&["down", "-v", "--remove-orphans", "-t", "5"]) {
            eprintln!("compose down: {e}");
        }
    }
}

/// The profile of `role` (client or producer) written by [`Stack::identities`].
fn profile(dir: &Path, role: &str) -> PathBuf {
    dir.join(format!("{role}.json5"))
}

/// A client session through the routers at `endpoints` with the identity `role` (its
/// password found beside its certificate, as `muster certs` left it).
fn client_as(dir: &Path, role: &str, endpoints: &[String]) -> Client {
    let z = ZenohConfig {
        config: Some(profile(dir, role)),
        connect: endpoints.to_vec(),
        ..Default::default()
    };
    Client::connect(&z, FLEET).expect("a client session through the router")
}

fn client(dir: &Path, endpoints: &[String]) -> Client {
    client_as(dir, "client", endpoints)
}

fn request(seed: u64) -> AllocateRequest {
    let setup = Setup::paper();
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let q = setup.draw_team(&mut rng);
    AllocateRequest::for_team(&q, setup.available.clone())
}

/// Poll `f` every 100 ms until it returns `Some`, or panic after `timeout`.
fn eventually<T>(what: &str, timeout: Duration, mut f: impl FnMut() -> Option<T>) -> T {
    let start = Instant::now();
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(start.elapsed() < timeout, "{what}: not within {timeout:?}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The model version every allocator replica serves, by replica id.
fn versions(c: &Client, req: &AllocateRequest) -> Vec<(String, Option<u64>)> {
    let mut v: Vec<_> = c
        .allocate_each(req, Duration::from_secs(3))
        .unwrap_or_default()
        .into_iter()
        .filter_map(|s| Some((s.by?, s.reply.ok()?.model_version)))
        .collect();
    v.sort();
    v
}

/// One request's outcome in the background load.
struct Outcome {
    sent: Instant,
    done: Instant,
    by: Option<String>,
    ok: bool,
    /// The error of a failed request.
    err: Option<String>,
}

/// Requests sent back to back from a thread until `stop`; `last_by` is the replica
/// that answered the latest one.
fn load(
    dir: PathBuf,
    endpoints: Vec<String>,
    stop: Arc<AtomicBool>,
    last_by: Arc<Mutex<Option<String>>>,
) -> std::thread::JoinHandle<Vec<Outcome>> {
    std::thread::spawn(move || {
        let c = client(&dir, &endpoints);
        let req = request(99);
        let mut out = Vec::new();
        while !stop.load(Ordering::Relaxed) {
            let sent = Instant::now();
            let (r, by) = c.allocate_served(&req, Duration::from_secs(2));
            if r.is_ok() {
                last_by.lock().unwrap().clone_from(&by);
            }
            out.push(Outcome {
                sent,
                done: Instant::now(),
                by,
                ok: r.is_ok(),
                err: r.err().map(|e| e.to_string()),
            });
            std::thread::sleep(Duration::from_millis(5));
        }
        out
    })
}

/// The stack under test, and this test as its remote client: the routers' endpoints
/// (`endpoint` is router-a's, for the checks of one router's port), the identities taken
/// out of the stack and a session of the client identity through either router.
struct Remote {
    stack: Stack,
    endpoints: Vec<String>,
    endpoint: String,
    ids: tempfile::TempDir,
    c: Client,
    req: AllocateRequest,
}

impl Remote {
    /// The stack up and healthy, and a client session through its router.
    fn up() -> Remote {
        let stack = Stack::up();
        stack.wait_healthy(
            &[
                "router-a",
                "router-b",
                "learner",
                "allocator-a",
                "allocator-b",
            ],
            Duration::from_secs(120),
        );
        let endpoints = stack.router_endpoints();
        let endpoint = endpoints[0].clone();
        let ids = tempfile::tempdir().unwrap();
        stack.identities(ids.path());
        let c = client(ids.path(), &endpoints);
        let req = request(1);
        Remote {
            stack,
            endpoints,
            endpoint,
            ids,
            c,
            req,
        }
    }

    /// The router profile of the client identity.
    fn client_profile(&self) -> PathBuf {
        profile(self.ids.path(), "client")
    }

    /// Allocation requests through the router, answered with the feeder's model, by
    /// both replicas.
    fn allocates_through_the_router(&self) {
        let (c, req) = (&self.c, &self.req);
        let reply = eventually(
            "a reply with a learned model",
            Duration::from_secs(60),
            || {
                c.allocate(req, Duration::from_secs(3))
                    .ok()
                    .filter(|r| r.model_version.is_some_and(|v| v > 0))
            },
        );
        let setup = Setup::paper();
        assert_eq!(reply.x.len(), setup.tasks, "M rows");
        for (s, &avail) in setup.available.iter().enumerate() {
            let used: u32 = reply.x.iter().map(|row| row[s]).sum();
            assert!(used <= avail, "species {s}: {used} agents of {avail}");
        }
        let alive = c.alive("allocator", Duration::from_secs(2)).unwrap();
        assert_eq!(alive, ["allocator-a", "allocator-b"]);
        let both = eventually("both replicas on a model", Duration::from_secs(30), || {
            let v = versions(c, req);
            (v.len() == 2 && v.iter().all(|(_, v)| v.is_some())).then_some(v)
        });
        println!("replicas serving: {both:?}");
    }

    /// The router's port is TLS only with mutual authentication: plain TCP, or TLS
    /// without the client's certificate, opens no session.
    fn refuses_sessions_without_the_identity(&self) {
        let fails = |edits: &[(&str, &str)]| {
            let mut z = ZenohConfig {
                config: Some(self.client_profile()),
                connect: vec![self.endpoint.clone()],
                ..Default::default()
            }
            .config()
            .unwrap();
            for (k, v) in [
                ("connect/timeout_ms", "0"),
                ("connect/exit_on_failure", "true"),
            ]
            .iter()
            .chain(edits)
            {
                z.insert_json5(k, v).unwrap();
            }
            zenoh::open(z).wait().is_err()
        };
        assert!(!fails(&[]), "the client identity does not connect");
        let plain = format!("[{:?}]", self.endpoint.replacen("tls/", "tcp/", 1));
        assert!(
            fails(&[
                ("connect/endpoints", &plain),
                ("transport/link/protocols", "[\"tcp\"]")
            ]),
            "a plain TCP session opened through the router's port"
        );
        assert!(
            fails(&[("transport/link/tls/enable_mtls", "false")]),
            "a session without a client certificate opened"
        );
    }

    /// The attack on the plain stack: the current model, far newer, put as a weight
    /// update by an authenticated client. The router drops it.
    fn drops_a_forged_update(&self) {
        let mut forged = self.c.model(Duration::from_secs(5)).unwrap();
        forged.version += 1_000_000;
        let forged_version = forged.version;
        let raw = ZenohConfig {
            config: Some(self.client_profile()),
            connect: vec![self.endpoint.clone()],
            ..Default::default()
        }
        .open()
        .unwrap();
        for _ in 0..3 {
            raw.put(
                format!("muster/{FLEET}/weights"),
                muster::message::bus::encode(
                    muster::message::bus::Kind::Model,
                    &forged,
                    muster::message::bus::Encoding::Json,
                ),
            )
            .encoding(zenoh::bytes::Encoding::APPLICATION_JSON)
            .wait()
            .unwrap();
        }
        std::thread::sleep(Duration::from_secs(1));
        let after_forgery = versions(&self.c, &self.req);
        assert_eq!(after_forgery.len(), 2);
        assert!(
            after_forgery.iter().all(|(_, v)| *v < Some(forged_version)),
            "the client's forged update was applied: {after_forgery:?}"
        );
        raw.close().wait().unwrap();
    }

    /// The Python client (eclipse-zenoh only, JSON) as a remote client of the router,
    /// where such a Python is found.
    fn python_client_works(&self) {
        if let Some(python) = common::python_with_bus() {
            let out = Command::new(&python)
                .arg(concat!(
                    env!("CARGO_MANIFEST_DIR"),
                    "/../examples/python/client.py"
                ))
                .arg("--config")
                .arg(self.client_profile())
                .args(["--connect", &self.endpoint, "--fleet", FLEET, "--no-demos"])
                .output()
                .unwrap();
            assert!(
                out.status.success(),
                "python client through the router: {}{}",
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
            println!("python client through the router: ok");
        }
    }

    /// Failover: kill the replica that is answering; the other takes over, and only the
    /// requests of the failover window fail. The killed replica is started again.
    fn fails_over(&self) {
        let stop = Arc::new(AtomicBool::new(false));
        let last_by = Arc::new(Mutex::new(None));
        let worker = load(
            self.ids.path().to_path_buf(),
            self.endpoints.clone(),
            stop.clone(),
            last_by.clone(),
        );
        std::thread::sleep(Duration::from_secs(2));
        let victim = last_by
            .lock()
            .unwrap()
            .clone()
            .expect("replies name their replica");
        let survivor = if victim == "allocator-a" {
            "allocator-b"
        } else {
            "allocator-a"
        };
        let killed_at = Instant::now();
        self.stack.kill(&victim);
        std::thread::sleep(Duration::from_secs(4));
        stop.store(true, Ordering::Relaxed);
        let outcomes = worker.join().unwrap();
        only_the_failover_window_fails(&outcomes, killed_at, &victim, survivor);
        self.stack.start(&victim);
        self.stack.wait_healthy(&[&victim], Duration::from_secs(60));
    }

    /// Partition: cut the learner off; the allocators keep serving its last version, and
    /// every replica moves past it once the partition heals.
    fn survives_a_partition(&self) {
        let (c, req) = (&self.c, &self.req);
        let network = self.stack.network();
        let learner = self.stack.container("learner");
        docker(&["network", "disconnect", &network, &learner]);
        std::thread::sleep(Duration::from_secs(1));
        let during = eventually(
            "both replicas answer in the partition",
            Duration::from_secs(20),
            || {
                let v = versions(c, req);
                (v.len() == 2).then_some(v)
            },
        );
        let v_partition = during.iter().filter_map(|(_, v)| *v).max().unwrap();
        let partition_started = Instant::now();
        while partition_started.elapsed() < Duration::from_secs(12) {
            // Long enough for zenoh's lease (10 s) to expire on both sides.
            let v = versions(c, req);
            assert_eq!(
                v.len(),
                2,
                "a replica stopped answering in the partition: {v:?}"
            );
            assert!(v.iter().all(|(_, v)| *v <= Some(v_partition)), "{v:?}");
            std::thread::sleep(Duration::from_millis(500));
        }
        let still = versions(c, req);
        println!("in the partition (12 s): replicas serve {still:?}, version {v_partition}");
        let reconnected_at = Instant::now();
        docker(&["network", "connect", &network, &learner]);
        let converged = eventually(
            "every replica on a newer version after the partition",
            Duration::from_secs(120),
            || {
                let v = versions(c, req);
                (v.len() == 2 && v.iter().all(|(_, v)| *v > Some(v_partition))).then_some(v)
            },
        );
        println!(
            "figure: convergence after the partition healed: {} ms (all replicas past version {v_partition}: {converged:?})",
            reconnected_at.elapsed().as_millis()
        );
    }

    /// Kill and restart the learner while this test submits (the feeder stopped):
    /// nothing acknowledged is lost.
    fn learner_restarts_lose_nothing(&self) {
        let before = self.pause_feeder();
        let mut submitter = Submitter {
            producer: format!("compose-test-{}", std::process::id()),
            client: client_as(self.ids.path(), "producer", &self.endpoints),
            rng: rand::rngs::StdRng::seed_from_u64(5),
            expert: muster_paper::sim::Expert::paper(&"unique".parse().unwrap()).unwrap(),
        };
        // A second thread SIGKILLs the learner twice, at moments unrelated to the batches
        // (one second apart), and has it started again; this thread keeps submitting, each
        // batch retried until acknowledged.
        let killer = {
            let (project, ports) = (self.stack.project.clone(), self.stack.ports);
            std::thread::spawn(move || {
                let stack = Stack { project, ports };
                let mut kills = Vec::new();
                for pause in [700u64, 1300] {
                    std::thread::sleep(Duration::from_millis(pause));
                    stack.kill("learner");
                    kills.push(Instant::now());
                    stack.start("learner");
                }
                std::mem::forget(stack); // not ours to tear down
                kills
            })
        };
        let submitted = submitter.submit_until(30, || killer.is_finished());
        let kills = killer.join().unwrap();
        // From each kill to the next acknowledgement: the learner's restart as a producer sees it.
        let restart_times: Vec<Duration> = kills
            .iter()
            .filter_map(|k| {
                submitted
                    .acks
                    .iter()
                    .find(|a| *a > k)
                    .map(|a| a.duration_since(*k))
            })
            .collect();
        let after = self.c.model(Duration::from_secs(3)).unwrap();
        let Submitted {
            seq,
            acked,
            retries,
            ..
        } = submitted;
        println!(
            "figure: learner SIGKILLed twice while {seq} batches were submitted; acknowledging again {:?} ms after each kill; {acked} demonstrations acknowledged, N {} -> {} ({} retries)",
            restart_times.iter().map(|d| d.as_millis()).collect::<Vec<_>>(),
            before.demonstrations,
            after.demonstrations,
            retries
        );
        assert_eq!(acked, 10 * seq);
        assert_eq!(restart_times.len(), 2, "acknowledgements after both kills");
        assert_eq!(after.demonstrations, before.demonstrations + acked);
        assert!(after.version > before.version);
    }

    /// Tear down and check that nothing of the project is left.
    fn tear_down(self) {
        let Remote { stack, .. } = self;
        let project = stack.project.clone();
        drop(stack);
        if std::env::var_os("MUSTER_COMPOSE_KEEP").is_some() {
            println!("kept for inspection (MUSTER_COMPOSE_KEEP): {project}");
            return;
        }
        let label = format!("label=com.docker.compose.project={project}");
        let left = [
            docker(&["ps", "-aq", "--filter", &label]),
            docker(&["network", "ls", "-q", "--filter", &label]),
            docker(&["volume", "ls", "-q", "--filter", &label]),
        ];
        assert!(left.iter().all(|s| s.is_empty()), "left behind: {left:?}");
        println!("figure: torn down, nothing of {project} left");
    }
}

/// Milliseconds from `origin` to `t`, negative when `t` is earlier.
fn ms_from(t: Instant, origin: Instant) -> f64 {
    if t >= origin {
        t.duration_since(origin).as_secs_f64() * 1e3
    } else {
        -(origin.duration_since(t).as_secs_f64() * 1e3)
    }
}

/// Of the background load's `outcomes`, with `victim` killed at `killed_at`: the victim
/// was serving, `survivor` takes over, and only the requests of the failover window
/// failed (the figures printed).
fn only_the_failover_window_fails(
    outcomes: &[Outcome],
    killed_at: Instant,
    victim: &str,
    survivor: &str,
) {
    let after: Vec<&Outcome> = outcomes.iter().filter(|o| o.sent >= killed_at).collect();
    let before_kill = outcomes.len() - after.len();
    let by_victim = outcomes
        .iter()
        .filter(|o| o.sent < killed_at && o.by.as_deref() == Some(victim))
        .count();
    println!("before the kill: {by_victim} of {before_kill} requests answered by {victim}");
    assert!(by_victim > 0, "the killed replica was serving this client");
    let lost = outcomes.iter().filter(|o| !o.ok).count();
    let first_survivor = after
        .iter()
        .find(|o| o.ok && o.by.as_deref() == Some(survivor))
        .expect("the surviving replica answers");
    let failover = first_survivor.sent.duration_since(killed_at);
    let after_ok = after.iter().filter(|o| o.ok).count();
    println!(
        "figure: failover {victim} killed -> {survivor} answering: {} ms; requests {} total, {} failed (in flight at the kill), {} answered after the kill",
        failover.as_millis(),
        outcomes.len(),
        lost,
        after_ok
    );
    // Only the request in flight when the replica died, and those of the failover window
    // may fail: none before the kill, and none once the dead replica's queryable is gone
    // from the routers (a query may still be routed to it until its session's close
    // reaches every router of the mesh, so failures may interleave with the survivor's
    // first answers; 5 s bounds that).
    let in_flight = outcomes
        .iter()
        .filter(|o| o.sent < killed_at)
        .map(|o| o.sent)
        .max()
        .expect("requests before the kill");
    let window = Duration::from_secs(5);
    let last_failure = outcomes
        .iter()
        .filter(|o| !o.ok)
        .map(|o| ms_from(o.done, killed_at))
        .fold(f64::NEG_INFINITY, f64::max);
    for o in outcomes.iter().filter(|o| !o.ok) {
        assert!(
            o.sent >= in_flight && o.done <= killed_at + window,
            "a request failed outside the failover window ({lost} failed, failover {} ms): sent {:+.0} ms, {}",
            failover.as_millis(),
            ms_from(o.sent, killed_at),
            o.err.as_deref().unwrap_or("")
        );
    }
    if lost > 0 {
        println!("figure: the last failed request ended {last_failure:.0} ms after the kill");
    }
}

#[test]
#[ignore = "needs Docker and the muster:local image (scripts/build-images.sh); run by .ci/run"]
fn compose_stack_survives_node_loss_and_partitions() {
    let remote = Remote::up();
    remote.allocates_through_the_router();
    remote.refuses_sessions_without_the_identity();
    remote.drops_a_forged_update();
    println!("security: plain TCP and certificate-less sessions refused, forged update dropped");
    remote.python_client_works();
    remote.runs_hardened();
    let trials = std::env::var("MUSTER_ROUTER_TRIALS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(10);
    remote.survives_router_loss(trials);
    let soak_secs = std::env::var("MUSTER_SOAK_SECS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(60);
    remote.soaks(soak_secs, 3);
    remote.fails_over();
    remote.survives_a_partition();
    remote.learner_restarts_lose_nothing();
    remote.tear_down();
}
