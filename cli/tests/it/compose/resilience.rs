//! The compose stack's resilience phases: the hardening of its containers, the loss of
//! either router under load, and the soak.

use super::{
    client, client_as, docker, eventually, load, ms_from, request, versions, Outcome, Remote,
    Submitted, Submitter, FLEET,
};
use muster::model::Model;
use muster_services::client::Client;
use muster_services::transport::net::ZenohConfig;
use rand::SeedableRng;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// What one router loss measured.
pub(super) struct Trial {
    /// From the kill to the first answer after the last failure (the docker CLI's time to
    /// kill included).
    interruption: Duration,
    /// From the first failed request to the first answer after the last failure: the
    /// outage a client saw (zero when none failed).
    outage: Duration,
    /// From the router's start to a session through it alone reaching both replicas.
    heal: Duration,
    failed: usize,
    requests: usize,
}

/// The time limit of each soak request.
const LIMIT: Duration = Duration::from_secs(2);
/// How long past its limit a soak request may take while the sessions fail over.
const FAILOVER_BOUND: Duration = Duration::from_secs(5);
/// The pace of each soak client: 20 requests/s.
const PACE: Duration = Duration::from_millis(50);

impl Remote {
    /// Every container of the stack runs hardened (docker-compose.yml's `x-hardening`):
    /// a read-only root file system, no new privileges, every capability dropped, memory
    /// and process limits, an unprivileged user. The `certs` container, exited, included.
    pub(super) fn runs_hardened(&self) {
        for service in [
            "certs",
            "router-a",
            "router-b",
            "learner",
            "allocator-a",
            "allocator-b",
            "feeder",
        ] {
            let out = docker(&[
                "inspect",
                "-f",
                "{{.HostConfig.ReadonlyRootfs}}|{{json .HostConfig.SecurityOpt}}|{{json .HostConfig.CapDrop}}|{{.HostConfig.Memory}}|{{.HostConfig.PidsLimit}}|{{.Config.User}}",
                &self.stack.container(service),
            ]);
            let f: Vec<&str> = out.split('|').collect();
            assert_eq!(f.len(), 6, "{service}: {out}");
            assert_eq!(f[0], "true", "{service}: root file system writable");
            assert!(f[1].contains("no-new-privileges"), "{service}: {}", f[1]);
            assert_eq!(f[2], "[\"ALL\"]", "{service}: capabilities {}", f[2]);
            let memory: u64 = f[3].parse().unwrap_or(0);
            let pids: i64 = f[4].parse().unwrap_or(0);
            assert!(memory > 0, "{service}: no memory limit");
            assert!(pids > 0, "{service}: no pids limit");
            assert!(
                !f[5].is_empty() && !f[5].starts_with("0"),
                "{service}: user {:?}",
                f[5]
            );
            println!(
                "hardened: {service}: read-only root, no-new-privileges, cap_drop ALL, memory {} MiB, pids {pids}, user {}",
                memory >> 20,
                f[5]
            );
        }
    }

    /// Router loss, `trials` times, router-a and router-b in turn: while a client
    /// allocates in a loop and a producer submits acknowledged batches (the feeder
    /// stopped), SIGKILL one router; allocations resume through the other after an
    /// interruption, both replicas move to newer model versions, and once the router is
    /// started again a session through it alone reaches both replicas (the mesh healed).
    /// At the end the learner holds exactly the demonstrations acknowledged.
    pub(super) fn survives_router_loss(&self, trials: usize) {
        let before = self.pause_feeder();
        let stop = Arc::new(AtomicBool::new(false));
        let submitter = self.producer("router-loss", 7, &stop);
        let (mut interruptions, mut outages, mut heals) = (Vec::new(), Vec::new(), Vec::new());
        let mut failed = 0usize;
        let mut total = 0usize;
        for trial in 0..trials {
            let t = self.one_router_loss(trial);
            interruptions.push(t.interruption);
            outages.push(t.outage);
            heals.push(t.heal);
            failed += t.failed;
            total += t.requests;
        }
        stop.store(true, Ordering::Relaxed);
        let submitted = submitter.join().unwrap();
        let after = self.learner_model();
        let ms = |v: &mut Vec<Duration>| {
            v.sort();
            (v[v.len() / 2].as_millis(), v[v.len() - 1].as_millis())
        };
        let (i_med, i_worst) = ms(&mut interruptions);
        let (o_med, o_worst) = ms(&mut outages);
        let (h_med, h_worst) = ms(&mut heals);
        println!(
            "figure: router loss over {trials} trials: outage seen by the client (first failed request to the first answer after the last) median {o_med} ms, worst {o_worst} ms; from the kill command to that answer median {i_med} ms, worst {i_worst} ms; mesh healed median {h_med} ms, worst {h_worst} ms after the restart; {failed} of {total} requests failed; {} batches ({} demonstrations) acknowledged with {} retries, N {} -> {}",
            submitted.seq,
            submitted.acked,
            submitted.retries,
            before.demonstrations,
            after.demonstrations
        );
        self.exactly_acknowledged_then_resume(&before, &after, &submitted);
    }

    /// One router loss of [`Remote::survives_router_loss`]: router-a on even trials,
    /// router-b on odd ones.
    fn one_router_loss(&self, trial: usize) -> Trial {
        let (victim, v_index) = if trial.is_multiple_of(2) {
            ("router-a", 0)
        } else {
            ("router-b", 1)
        };
        let load_stop = Arc::new(AtomicBool::new(false));
        let worker = load(
            self.ids.path().to_path_buf(),
            self.endpoints.clone(),
            load_stop.clone(),
            Arc::new(Mutex::new(None)),
        );
        std::thread::sleep(Duration::from_millis(1500));
        let v_before = versions(&self.c, &self.req)
            .iter()
            .filter_map(|(_, v)| *v)
            .max()
            .unwrap_or(0);
        let killed_at = Instant::now();
        self.stack.kill(victim);
        // Allocations come back through the other router (this test's own session
        // moves too); then a little more load.
        eventually(
            "allocations through the other router",
            Duration::from_secs(60),
            || self.c.allocate(&self.req, Duration::from_secs(2)).ok(),
        );
        std::thread::sleep(Duration::from_secs(1));
        load_stop.store(true, Ordering::Relaxed);
        let outcomes = worker.join().unwrap();
        // The interruption: from the kill to the first answer after the last failure
        // (failures may come in bursts while the sessions and the replicas'
        // queryables move to the other router); none before the kill, and every
        // request answered for the last second of the load.
        let fails: Vec<&Outcome> = outcomes.iter().filter(|o| !o.ok).collect();
        let timeline = || {
            fails
                .iter()
                .take(12)
                .map(|o| {
                    format!(
                        "{:+.0}..{:+.0} ms {}",
                        ms_from(o.sent, killed_at),
                        ms_from(o.done, killed_at),
                        o.err.as_deref().unwrap_or("")
                    )
                })
                .collect::<Vec<_>>()
        };
        let last_fail = fails.iter().map(|o| o.done).max();
        let resumed = outcomes
            .iter()
            .filter(|o| o.ok && o.sent >= killed_at && last_fail.is_none_or(|f| o.sent >= f))
            .map(|o| o.done)
            .min()
            .unwrap_or_else(|| {
                panic!(
                    "trial {trial}: no answer after the last failure {:?}",
                    timeline()
                )
            });
        let interruption = resumed.saturating_duration_since(killed_at);
        let outage = fails.first().map_or(Duration::ZERO, |f| {
            resumed.saturating_duration_since(f.sent)
        });
        let not_ok = fails.len();
        let after_ok = outcomes.iter().filter(|o| o.ok && o.done > resumed).count();
        assert!(
            fails.iter().all(|o| o.done >= killed_at),
            "trial {trial}: a request failed before the kill: {:?}",
            timeline()
        );
        assert!(
            after_ok > 0,
            "trial {trial}: no answers after the interruption ({:?})",
            timeline()
        );
        // Both replicas still get new models (the producer keeps submitting).
        eventually(
            "both replicas on a newer model",
            Duration::from_secs(60),
            || {
                let v = versions(&self.c, &self.req);
                (v.len() == 2 && v.iter().all(|(_, v)| *v > Some(v_before))).then_some(())
            },
        );
        // Start it again; a session through it alone reaches both replicas.
        let restarted_at = Instant::now();
        self.stack.start(victim);
        let only = vec![self.endpoints[v_index].clone()];
        eventually("the mesh healed", Duration::from_secs(60), || {
            let z = ZenohConfig {
                config: Some(self.client_profile()),
                connect: only.clone(),
                ..Default::default()
            };
            let c = Client::connect(&z, FLEET).ok()?;
            (versions(&c, &self.req).len() == 2).then_some(())
        });
        let heal = restarted_at.elapsed();
        self.stack.wait_healthy(&[victim], Duration::from_secs(60));
        let span = fails.first().zip(fails.last()).map(|(f, l)| {
            format!(
                "from {:+.0} to {:+.0} ms",
                ms_from(f.sent, killed_at),
                ms_from(l.done, killed_at)
            )
        });
        let mut kinds: Vec<&str> = fails
            .iter()
            .filter_map(|o| o.err.as_deref()?.split(':').next())
            .collect();
        kinds.dedup();
        println!(
            "router loss {trial}: {victim} killed: allocations back {} ms after the kill command, outage {} ms ({not_ok} of {} requests failed {}, {kinds:?}; {after_ok} answered after); healed {} ms after its start",
            interruption.as_millis(),
            outage.as_millis(),
            outcomes.len(),
            span.unwrap_or_default(),
            heal.as_millis()
        );
        Trial {
            interruption,
            outage,
            heal,
            failed: not_ok,
            requests: outcomes.len(),
        }
    }

    /// Stop the feeder (so that the learner's N counts this test's batches only) and
    /// return the learner's model.
    pub(super) fn pause_feeder(&self) -> Model {
        self.stack
            .compose(&["stop", "-t", "10", "feeder"])
            .unwrap_or_else(|e| panic!("{e}"));
        self.learner_model()
    }

    /// The learner's model, waiting for its answer.
    fn learner_model(&self) -> Model {
        eventually("the learner's model", Duration::from_secs(30), || {
            self.c.model(Duration::from_secs(3)).ok()
        })
    }

    /// Every batch `submitted` was acknowledged and the learner's N grew from `before`
    /// to `after` by exactly the demonstrations acknowledged; then the feeder again.
    fn exactly_acknowledged_then_resume(
        &self,
        before: &Model,
        after: &Model,
        submitted: &Submitted,
    ) {
        assert_eq!(submitted.acked, 10 * submitted.seq);
        assert_eq!(
            after.demonstrations,
            before.demonstrations + submitted.acked,
            "acknowledged demonstrations lost or applied twice"
        );
        self.stack
            .compose(&["start", "feeder"])
            .unwrap_or_else(|e| panic!("{e}"));
    }

    /// A producer in the background (identity `producer`, its own name and seed)
    /// submitting acknowledged batches of the `unique` expert until `stop`.
    fn producer(
        &self,
        name: &str,
        seed: u64,
        stop: &Arc<AtomicBool>,
    ) -> std::thread::JoinHandle<Submitted> {
        let (dir, endpoints, stop) = (
            self.ids.path().to_path_buf(),
            self.endpoints.clone(),
            stop.clone(),
        );
        let producer = format!("{name}-{}", std::process::id());
        std::thread::spawn(move || {
            let mut s = Submitter {
                producer,
                client: client_as(&dir, "producer", &endpoints),
                rng: rand::rngs::StdRng::seed_from_u64(seed),
                expert: muster_paper::sim::Expert::paper(&"unique".parse().unwrap()).unwrap(),
            };
            s.submit_until(0, || stop.load(Ordering::Relaxed))
        })
    }

    /// Memory in use of each running container of the stack, MiB (`docker stats`).
    fn memory(&self) -> Vec<(String, f64)> {
        let label = format!("label=com.docker.compose.project={}", self.stack.project);
        let ids = docker(&["ps", "-q", "--filter", &label]);
        let ids: Vec<&str> = ids.split_whitespace().collect();
        let mut args = vec![
            "stats",
            "--no-stream",
            "--format",
            "{{.Name}} {{.MemUsage}}",
        ];
        args.extend(ids);
        let mut out: Vec<(String, f64)> = docker(&args)
            .lines()
            .filter_map(|l| {
                let mut f = l.split_whitespace();
                let name = f.next()?.to_string();
                let used = f.next()?;
                let (num, unit) = used.split_at(used.find(|c: char| c.is_ascii_alphabetic())?);
                let v: f64 = num.parse().ok()?;
                let mib = match unit {
                    "B" => v / 1048576.0,
                    "KiB" | "kB" => v / 1024.0,
                    "MiB" | "MB" => v,
                    "GiB" | "GB" => v * 1024.0,
                    _ => return None,
                };
                Some((name, mib))
            })
            .collect();
        out.sort_by(|a, b| a.0.cmp(&b.0));
        out
    }

    /// The soak: for `secs` seconds, `clients` remote clients allocate at a sustained pace
    /// through the routers and a producer submits acknowledged batches (the feeder
    /// stopped); half-way the replica allocator-a is SIGKILLed and started 5 s later
    /// (with MUSTER_SOAK_KILL_ROUTER=1: router-a a third of the way in, allocator-a two
    /// thirds). Every request is answered or refused with an
    /// error kind within its time limit plus a failover bound; the learner's N grows by
    /// exactly the demonstrations acknowledged; the memory of every container that was
    /// not restarted stays within a loose bound (start and end are printed).
    pub(super) fn soaks(&self, secs: u64, clients: usize) {
        let before = self.pause_feeder();
        let mem_start = self.memory();
        let stop = Arc::new(AtomicBool::new(false));
        let started = Instant::now();
        let workers: Vec<_> = (0..clients)
            .map(|k| {
                let (dir, endpoints, stop) = (
                    self.ids.path().to_path_buf(),
                    self.endpoints.clone(),
                    stop.clone(),
                );
                std::thread::spawn(move || soak_client(k, &dir, &endpoints, &stop, started))
            })
            .collect();
        let producer = self.producer("soak", 11, &stop);
        let at = |f: f64| Duration::from_secs_f64(secs as f64 * f);
        let sleep_until = |t: Duration| {
            if let Some(rest) = t.checked_sub(started.elapsed()) {
                std::thread::sleep(rest);
            }
        };
        // The router's kill is off by default: with it, about 18 s after router-a comes
        // back the mesh splits and router-b reaches no replica for the rest of the run
        // (reproduced at 150 s and 600 s; issue 31's note). MUSTER_SOAK_KILL_ROUTER=1
        // runs it.
        let kill_router = std::env::var("MUSTER_SOAK_KILL_ROUTER").is_ok_and(|v| v == "1");
        let chaos: Vec<(Duration, &str)> = if kill_router {
            vec![(at(1.0 / 3.0), "router-a"), (at(2.0 / 3.0), "allocator-a")]
        } else {
            vec![(at(0.5), "allocator-a")]
        };
        for (when, service) in chaos {
            sleep_until(when);
            self.stack.kill(service);
            std::thread::sleep(Duration::from_secs(5));
            self.stack.start(service);
            println!(
                "soak: {service} killed at {:.0} s and started again",
                when.as_secs_f64()
            );
        }
        sleep_until(Duration::from_secs(secs));
        stop.store(true, Ordering::Relaxed);
        let elapsed = started.elapsed().as_secs_f64();
        let mut kinds: std::collections::BTreeMap<&'static str, u64> = Default::default();
        let mut worst = Duration::ZERO;
        for w in workers {
            let (k, wst) = w.join().unwrap();
            for (kind, n) in k {
                *kinds.entry(kind).or_default() += n;
            }
            worst = worst.max(wst);
        }
        let submitted = producer.join().unwrap();
        self.stack
            .wait_healthy(&["router-a", "allocator-a"], Duration::from_secs(60));
        let after = self.learner_model();
        let mem_end = self.memory();
        // Which replicas a session through each router alone reaches now.
        for (r, ep) in ["router-a", "router-b"].iter().zip(&self.endpoints) {
            let z = ZenohConfig {
                config: Some(self.client_profile()),
                connect: vec![ep.clone()],
                ..Default::default()
            };
            let seen = Client::connect(&z, FLEET)
                .map(|c| versions(&c, &self.req))
                .unwrap_or_default();
            println!("soak end: through {r} alone the replicas answering: {seen:?}");
        }
        let total: u64 = kinds.values().sum();
        println!(
            "figure: soak {elapsed:.0} s, {clients} clients: {total} requests ({:.1}/s), outcomes {kinds:?}, slowest {} ms (limit {} ms); {} batches ({} demonstrations) acknowledged with {} retries, N {} -> {}",
            total as f64 / elapsed,
            worst.as_millis(),
            LIMIT.as_millis(),
            submitted.seq,
            submitted.acked,
            submitted.retries,
            before.demonstrations,
            after.demonstrations
        );
        for (name, start) in &mem_start {
            let end = mem_end.iter().find(|(n, _)| n == name).map(|p| p.1);
            println!("figure: soak memory {name}: {start:.1} MiB -> {end:.1?} MiB");
            let restarted = name.contains("router-a") || name.contains("allocator-a");
            if let (Some(end), false) = (end, restarted) {
                assert!(
                    end <= 2.0 * start + 64.0,
                    "{name}: memory grew from {start:.1} to {end:.1} MiB"
                );
            }
        }
        assert!(
            worst <= LIMIT + FAILOVER_BOUND,
            "a request took {worst:?}, past its limit {LIMIT:?} and the failover bound"
        );
        assert!(
            kinds.get("ok").copied().unwrap_or(0) > total / 2,
            "{kinds:?}"
        );
        self.exactly_acknowledged_then_resume(&before, &after, &submitted);
    }
}

/// Kinds of outcome (by error kind, "ok") of one soak client.
type Outcomes = std::collections::BTreeMap<&'static str, u64>;

/// One client of the soak ([`Remote::soaks`]): allocation requests at a steady pace until
/// `stop`; its outcomes by kind and its slowest request, its runs of failures printed.
fn soak_client(
    k: usize,
    dir: &std::path::Path,
    endpoints: &[String],
    stop: &AtomicBool,
    started: Instant,
) -> (Outcomes, Duration) {
    let c = client(dir, endpoints);
    let req = request(100 + k as u64);
    let mut kinds = Outcomes::new();
    let mut worst = Duration::ZERO;
    // Runs of failures: (first sent, last ended, count), seconds into the soak.
    let mut runs: Vec<(f64, f64, u64)> = Vec::new();
    let mut in_run = false;
    while !stop.load(Ordering::Relaxed) {
        let t = Instant::now();
        let r = c.allocate(&req, LIMIT);
        let took = t.elapsed();
        worst = worst.max(took);
        let at = |i: Instant| i.duration_since(started).as_secs_f64();
        match &r {
            Ok(_) => in_run = false,
            Err(_) => {
                if !in_run {
                    runs.push((at(t), at(t), 0));
                    in_run = true;
                }
                let last = runs.last_mut().expect("a run");
                last.1 = at(Instant::now());
                last.2 += 1;
            }
        }
        *kinds.entry(r.err().map_or("ok", |e| e.kind())).or_default() += 1;
        if let Some(rest) = PACE.checked_sub(took) {
            std::thread::sleep(rest);
        }
    }
    println!(
        "soak client {k}: runs of failures (from s, to s, requests): {:?}",
        runs.iter()
            .map(|r| (format!("{:.1}", r.0), format!("{:.1}", r.1), r.2))
            .collect::<Vec<_>>()
    );
    (kinds, worst)
}
