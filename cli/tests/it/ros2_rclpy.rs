//! `muster ros2` against a stock rclpy client (the ROS 2 wheels from PyPI, with
//! muster_interfaces generated from ros2/muster_interfaces by their rosidl generators):
//! allocation as `muster allocate` computes it, refusals with their error kinds, 1000
//! acknowledged demonstrations exactly once, the model to a late subscriber and its new
//! versions, the best-effort stream, status reports, an allocator replica and the node
//! itself killed, and every DDS packet on loopback; and, with `--rmw-zenoh`, a plain
//! zenoh peer calling the node as an rmw_zenoh node would (keys from rosidl's hashes,
//! payloads serialised and read by rclpy).
//!
//! `MUSTER_ROS2_ENV` names the environment file that ros2/scripts/rclpy-env.sh writes
//! (`.ci/run` makes it); without it the test says so and passes, except under CI.
//!
//! This module holds the DDS test and what both tests share; `rmw_zenoh` the test of
//! `--rmw-zenoh`.

// A child process stopped (SIGTERM, then SIGKILL) when dropped: the bus tests' own.
use crate::services::Service as Proc;
use serde_json::Value;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, Stdio};
use std::time::{Duration, Instant};

mod rmw_zenoh;

const MUSTER: &str = env!("CARGO_BIN_EXE_muster");

/// The rclpy environment: its Python and the variables of its `ros2.env`.
struct Ros {
    python: PathBuf,
    vars: Vec<(String, String)>,
}

fn ros() -> Option<Ros> {
    let Some(file) = std::env::var_os("MUSTER_ROS2_ENV") else {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must make the rclpy environment (ros2/scripts/rclpy-env.sh) and set MUSTER_ROS2_ENV"
        );
        eprintln!("skipping: MUSTER_ROS2_ENV is not set (ros2/scripts/rclpy-env.sh makes it)");
        return None;
    };
    let text = std::fs::read_to_string(&file).unwrap();
    let vars: Vec<(String, String)> = text
        .lines()
        .filter_map(|l| l.strip_prefix("export "))
        .filter_map(|l| l.split_once('='))
        .map(|(k, v)| {
            (
                k.to_string(),
                v.trim_matches('"').trim_matches('\'').to_string(),
            )
        })
        .collect();
    let venv = Path::new(&file).parent().unwrap();
    Some(Ros {
        python: venv.join("bin/python"),
        vars,
    })
}

fn muster(args: &[&str]) -> Proc {
    Proc(
        Command::new(MUSTER)
            .args(args)
            .env("MUSTER_LOG", "warn")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    )
}

struct Setup {
    ros: Ros,
    fleet: String,
    learner_at: String,
    domain: String,
    dir: tempfile::TempDir,
}

impl Setup {
    fn node(&self) -> Proc {
        let mut c = Command::new(MUSTER);
        c.args(["ros2", "--fleet", &self.fleet, "-e", &self.learner_at])
            .args(["--no-multicast-scouting", "--status-interval-ms", "300"])
            .env("ROS_DOMAIN_ID", &self.domain)
            .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
            .env("MUSTER_LOG", "warn,zenoh=error,rustdds=off,ros2_client=off")
            .stdin(Stdio::null())
            .stdout(Stdio::null());
        Proc(c.spawn().unwrap())
    }

    fn client_command(&self, args: &[&str]) -> Command {
        let mut c = Command::new(&self.ros.python);
        c.arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../examples/ros2/muster_client.py"
        ))
        .args(args)
        .envs(self.ros.vars.iter().map(|(k, v)| (k.as_str(), v.as_str())))
        .env("ROS_DOMAIN_ID", &self.domain)
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .stdin(Stdio::null());
        c
    }

    /// Run the rclpy client to the end and return the JSON lines it printed.
    fn client(&self, args: &[&str]) -> Vec<Value> {
        let out = self.client_command(args).output().unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "muster_client.py {args:?} failed:\n{stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        stdout
            .lines()
            .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{l}: {e}")))
            .collect()
    }

    fn path(&self, name: &str) -> String {
        self.dir.path().join(name).to_str().unwrap().to_string()
    }

    fn write(&self, name: &str, value: &Value) -> String {
        let p = self.path(name);
        std::fs::write(&p, value.to_string()).unwrap();
        p
    }
}

/// This host's IPv4 addresses (`ip -4 -o addr`).
fn host_addresses() -> Vec<String> {
    let out = Command::new("ip")
        .args(["-4", "-o", "addr"])
        .output()
        .unwrap();
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().skip_while(|w| *w != "inet").nth(1))
        .map(|a| a.split('/').next().unwrap().to_string())
        .collect()
}

/// The newest model a subscriber that starts now receives within a second (saved to
/// `save`).
fn current_model(s: &Setup, save: &str) -> Value {
    let models = s.client(&["watch-model", "--save", save, "--settle", "1.0"]);
    models
        .into_iter()
        .max_by_key(|m| m["version"].as_u64())
        .unwrap()
}

/// The next JSON line of a client running in the background.
fn next_line(out: &mut BufReader<ChildStdout>) -> Value {
    let mut line = String::new();
    assert!(
        out.read_line(&mut line).unwrap() > 0,
        "the client ended early"
    );
    serde_json::from_str(&line).unwrap()
}

/// The DDS sniffer (cli/tests/ros2/dds_sniff.py), counting every DDS packet from now on
/// until its stdin closes, and its output past the "ready" line.
fn start_sniffer(s: &Setup) -> (Child, BufReader<ChildStdout>) {
    let mut sniffer = Command::new(&s.ros.python)
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/ros2/dds_sniff.py"
        ))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut sniffed = BufReader::new(sniffer.stdout.take().unwrap());
    let mut ready = String::new();
    sniffed.read_line(&mut ready).unwrap();
    assert_eq!(
        ready.trim(),
        "ready",
        "the DDS sniffer needs root (AF_PACKET)"
    );
    (sniffer, sniffed)
}

/// The fleet's processes: a learner, two allocator replicas (a1, a2) and the node.
struct Fleet {
    /// The node (the ROS 2 bridge).
    node: Proc,
    /// The replica killed first.
    a1: Proc,
    /// The replica that keeps serving.
    _a2: Proc,
    /// The learner.
    _learner: Proc,
}

/// The learner at `s.learner_at`, allocators a1 and a2 at `a1_at` and `a2_at`, and the
/// node.
fn start_fleet(s: &Setup, a1_at: &str, a2_at: &str) -> Fleet {
    let z = ["--fleet", s.fleet.as_str(), "--no-multicast-scouting"];
    let learner = muster(&[&["serve", "learner"][..], &z, &["-l", &s.learner_at]].concat());
    let a1 = muster(
        &[
            &["serve", "allocator", "--id", "a1"][..],
            &z,
            &["-e", &s.learner_at, "-l", a1_at],
        ]
        .concat(),
    );
    let a2 = muster(
        &[
            &["serve", "allocator", "--id", "a2"][..],
            &z,
            &["-e", &s.learner_at, "-l", a2_at],
        ]
        .concat(),
    );
    // Both allocators alive as the node will see them (through the learner's endpoint)
    // before the node starts: a request sent before they are routed ends at once with
    // "none was reachable", which is not what the first request checks.
    for id in ["a1", "a2"] {
        let t0 = Instant::now();
        loop {
            let up = Command::new(MUSTER)
                .args(["health", "--role", "allocator", "--id", id])
                .args(z)
                .args(["-e", &s.learner_at, "--timeout-ms", "2000"])
                .stdin(Stdio::null())
                .output()
                .unwrap();
            if up.status.success() {
                break;
            }
            assert!(
                t0.elapsed() < Duration::from_secs(30),
                "allocator {id} never came up"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
    }
    Fleet {
        node: s.node(),
        a1,
        _a2: a2,
        _learner: learner,
    }
}

/// 1200 simulated demonstrations, written as three parts: the first 1000, the next 100
/// and the last 100 (to stream). Returns their paths.
fn demonstration_files(s: &Setup) -> (String, String, String) {
    let demos = s.path("demos.jsonl");
    let status = Command::new(MUSTER)
        .args([
            "simulate",
            "--scenario",
            "unique",
            "--demos",
            "1200",
            "--seed",
            "11",
            "-o",
            &demos,
        ])
        .stderr(Stdio::null())
        .status()
        .unwrap();
    assert!(status.success());
    let text = std::fs::read_to_string(&demos).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let part = |name: &str, r: std::ops::Range<usize>| {
        let p = s.path(name);
        std::fs::write(&p, lines[r].join("\n") + "\n").unwrap();
        p
    };
    (
        part("first.jsonl", 0..1000),
        part("later.jsonl", 1000..1100),
        part("stream.jsonl", 1100..1200),
    )
}

/// 1000 demonstrations (`first`) in 10 acknowledged batches: N rises by exactly 1000,
/// and sequence numbers already applied are acknowledged again, not applied twice.
/// Returns the learner's version after them.
fn submit_exactly_once(s: &Setup, first: &str) -> u64 {
    let acks = s.client(&[
        "submit",
        first,
        "--producer",
        "rclpy-test",
        "--batch",
        "100",
    ]);
    assert_eq!(acks.len(), 10);
    assert!(
        acks.iter()
            .all(|a| a["ok"] == true && a["duplicate"] == false),
        "{acks:?}"
    );
    assert_eq!(
        acks.iter()
            .map(|a| a["accepted"].as_u64().unwrap())
            .sum::<u64>(),
        1000
    );
    assert_eq!(acks[9]["demonstrations"], 1000);
    let version = acks[9]["version"].as_u64().unwrap();
    // Sequence numbers already applied are acknowledged again, not applied twice.
    let again = s.client(&[
        "submit",
        first,
        "--producer",
        "rclpy-test",
        "--batch",
        "100",
        "--seqs",
        "3,10",
    ]);
    assert_eq!(again.len(), 2);
    assert!(
        again
            .iter()
            .all(|a| a["ok"] == true && a["duplicate"] == true),
        "{again:?}"
    );
    assert!(
        again.iter().all(|a| a["demonstrations"] == 1000),
        "{again:?}"
    );
    version
}

/// Once the node has published the learner's current model (the learner's weight
/// updates come over zenoh), a subscriber that starts late gets it at once (transient
/// local, keep last 1). Returns the file the model of `version` was saved to.
fn a_late_subscriber_gets_the_model(s: &Setup, version: u64) -> String {
    let model_file = s.path("model.json");
    let t0 = Instant::now();
    while current_model(s, &model_file)["version"].as_u64() != Some(version)
        && t0.elapsed() < Duration::from_secs(20)
    {
        std::thread::sleep(Duration::from_millis(100));
    }
    eprintln!(
        "the node published version {version} within {:?}",
        t0.elapsed()
    );
    // RustDDS may still hold earlier versions (until every reader that was matched when
    // they were written has acknowledged them), which then come first, oldest first.
    let late = s.client(&["watch-model", "--save", &model_file, "--settle", "1.5"]);
    let last = late.last().unwrap();
    eprintln!(
        "a late subscriber got versions {:?}",
        late.iter()
            .map(|m| m["version"].clone())
            .collect::<Vec<_>>()
    );
    assert!(
        late.windows(2)
            .all(|w| w[0]["version"].as_u64() < w[1]["version"].as_u64()),
        "{late:?}"
    );
    assert_eq!(last["version"].as_u64(), Some(version), "{late:?}");
    assert_eq!(last["demonstrations"], 1000, "{late:?}");
    assert!(last["after_ms"].as_u64().unwrap() < 3000, "{late:?}");
    model_file
}

/// The same team through the node as `muster allocate` computes with the model of
/// `version` (saved in `model_file`). Returns `muster allocate`'s output.
fn allocates_as_muster_allocate(s: &Setup, request: &str, model_file: &str, version: u64) -> Value {
    let mut via_ros = s.client(&["allocate", request]);
    let t0 = Instant::now();
    while via_ros[0]["model_version"].as_u64() != Some(version)
        && t0.elapsed() < Duration::from_secs(20)
    {
        std::thread::sleep(Duration::from_millis(200));
        via_ros = s.client(&["allocate", request]);
    }
    assert_eq!(via_ros[0]["ok"], true, "{via_ros:?}");
    let direct = Command::new(MUSTER)
        .args(["allocate", "--model", model_file, request])
        .output()
        .unwrap();
    assert!(
        direct.status.success(),
        "{}",
        String::from_utf8_lossy(&direct.stderr)
    );
    let direct: Value = serde_json::from_slice(&direct.stdout).unwrap();
    assert_eq!(
        via_ros[0]["x"], direct["x"],
        "rclpy {via_ros:?}\nmuster allocate {direct}"
    );
    assert_eq!(via_ros[0]["objective"], direct["objective"]);
    assert!(["a1", "a2"].contains(&via_ros[0]["served_by"].as_str().unwrap()));
    direct
}

/// Bad requests get their error kinds, and the node keeps serving: twenty calls in
/// flight at once are all answered, each with the team of `direct`.
fn bad_requests_get_their_error_kinds(s: &Setup, request: &str, direct: &Value) {
    let good: Value = serde_json::from_str(&std::fs::read_to_string(request).unwrap()).unwrap();
    let with = |k: &str, v: Value| {
        let mut r = good.clone();
        r[k] = v;
        r
    };
    let nan = with(
        "q",
        serde_json::json!([["NaN", 5.1, 19.2], [4.8, 20.5, 9.9], [20.3, 9.6, 5.4]]),
    );
    for (name, bad, kind) in [
        ("nan.json", nan, "invalid_input"),
        ("dims.json", with("traits", 2.into()), "dimension_mismatch"),
        (
            "method.json",
            with("method", "telepathy".into()),
            "invalid_input",
        ),
        (
            "avail.json",
            with("available", serde_json::json!([1, 2])),
            "dimension_mismatch",
        ),
    ] {
        let r = s.client(&["allocate", &s.write(name, &bad)]);
        assert_eq!(
            (r[0]["ok"].as_bool(), r[0]["error_kind"].as_str()),
            (Some(false), Some(kind)),
            "{name}: {r:?}"
        );
        assert!(!r[0]["error_message"].as_str().unwrap().is_empty());
    }
    // Twenty calls in flight at once: all answered, each with the same team.
    let many = s.client(&["allocate", request, "--repeat", "20", "--concurrent"]);
    assert_eq!(many.len(), 20);
    assert!(
        many.iter()
            .all(|r| r["ok"] == true && r["x"] == direct["x"]),
        "{many:?}"
    );
}

/// A subscriber that is watching (from `version`) sees the next version, which the
/// demonstrations of `later` make.
fn a_watcher_sees_the_next_version(s: &Setup, later: &str, version: u64) {
    let above = version.to_string();
    let mut watcher = s
        .client_command(&["watch-model", "--above", &above, "--timeout", "30"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut watched = BufReader::new(watcher.stdout.take().unwrap());
    let mut seen = next_line(&mut watched); // it is subscribed: the current model, or the one before
    while seen["version"].as_u64() != Some(version) {
        seen = next_line(&mut watched);
    }
    let more = s.client(&[
        "submit",
        later,
        "--producer",
        "rclpy-test",
        "--first-seq",
        "11",
        "--batch",
        "100",
    ]);
    assert_eq!(more[0]["demonstrations"], 1100, "{more:?}");
    let newer = next_line(&mut watched);
    assert!(newer["version"].as_u64().unwrap() > version, "{newer}");
    assert!(watcher.wait().unwrap().success());
}

/// The best-effort stream (`streamed`) reaches the learner (on loopback, all of it or
/// nearly).
fn the_stream_reaches_the_learner(s: &Setup, streamed: &str) {
    s.client(&["stream", streamed, "--rate", "500"]);
    let t0 = Instant::now();
    let mut n = 0;
    while n < 1190 && t0.elapsed() < Duration::from_secs(20) {
        n = current_model(s, &s.path("streamed-model.json"))["demonstrations"]
            .as_u64()
            .unwrap();
        std::thread::sleep(Duration::from_millis(200));
    }
    assert!(
        n >= 1190,
        "only {} of 100 streamed demonstrations reached the learner",
        n.saturating_sub(1100)
    );
}

/// Status reports: the fleet's services, and the node's own, whose peers announced
/// loopback locators only.
fn status_reports(s: &Setup) {
    let learner = s.client(&["status", "--role", "learner"]);
    assert_eq!(learner[0]["report"]["format"], "muster.status/1");
    let alloc = s.client(&["status", "--role", "allocator"]);
    assert!(
        alloc[0]["report"]["allocator"]["served"].as_u64().is_some(),
        "{alloc:?}"
    );
    let own = s.client(&["status", "--role", "ros2", "--count", "2"]);
    let report = &own[1]["report"];
    assert!(report["allocations"].as_u64().unwrap() >= 21, "{report}");
    assert_eq!(
        report["errors_by_kind"]["dimension_mismatch"], 2,
        "{report}"
    );
    // Fast DDS under LOCALHOST discovers on loopback only but announces every address of
    // the host (and its shared-memory locators): UDP locators must be loopback or this
    // host's own addresses, which the kernel delivers without leaving the host (the
    // sniffer below checks that nothing did).
    let peers = report["peer_locators"].as_object().unwrap();
    assert!(!peers.is_empty(), "{report}");
    let own = host_addresses();
    for l in peers
        .values()
        .flat_map(|ls| ls.as_array().unwrap())
        .map(|l| l.as_str().unwrap())
    {
        if let Some(addr) = l.strip_prefix("UdpV4(").and_then(|a| a.split(':').next()) {
            assert!(
                addr.starts_with("127.") || own.contains(&addr.to_string()),
                "a peer announced {l}: {peers:?}"
            );
        } else {
            assert!(!l.starts_with("UdpV6"), "a peer announced {l}: {peers:?}");
        }
    }
}

/// Nothing of all that left loopback: the sniffer, stopped, counted DDS packets on
/// loopback only.
fn nothing_left_loopback(mut sniffer: Child, mut sniffed: BufReader<ChildStdout>) {
    drop(sniffer.stdin.take());
    let counts = next_line(&mut sniffed);
    let _ = sniffer.wait();
    assert_eq!(
        counts["dds_packets_off_loopback"], 0,
        "DDS traffic off loopback: {counts}"
    );
    assert!(
        counts["dds_packets_on_loopback"].as_u64().unwrap() > 0,
        "the sniffer saw no DDS at all: {counts}"
    );
    let mut stdout = std::io::stdout();
    writeln!(stdout, "dds sniffer: {counts}").unwrap();
}

#[test]
fn an_rclpy_client_allocates_submits_and_watches_through_the_node() {
    let Some(ros) = ros() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let fleet = format!("ros2-{}", std::process::id());
    let free = || muster_services::transport::net::free_endpoint().unwrap();
    let (learner_at, a1_at, a2_at) = (free(), free(), free());
    // A domain of this run's own, so concurrent runs on one host do not meet.
    let domain = (1 + std::process::id() % 200).to_string();
    let s = Setup {
        ros,
        fleet,
        learner_at,
        domain,
        dir,
    };

    // Every DDS packet off loopback is counted from here to the end.
    let (sniffer, sniffed) = start_sniffer(&s);
    let fleet = start_fleet(&s, &a1_at, &a2_at);
    let (first, later, streamed) = demonstration_files(&s);
    let request = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/data/request.json");

    // Before any demonstration: the fleet's error kind, in the response.
    let r = s.client(&["allocate", request]);
    assert_eq!(
        (r[0]["ok"].as_bool(), r[0]["error_kind"].as_str()),
        (Some(false), Some("no_model")),
        "{r:?}"
    );

    let version = submit_exactly_once(&s, &first);
    let model_file = a_late_subscriber_gets_the_model(&s, version);
    let direct = allocates_as_muster_allocate(&s, request, &model_file, version);
    bad_requests_get_their_error_kinds(&s, request, &direct);
    a_watcher_sees_the_next_version(&s, &later, version);
    the_stream_reaches_the_learner(&s, &streamed);
    status_reports(&s);

    // One allocator replica killed: the calls keep succeeding.
    fleet.a1.sigkill();
    let after = s.client(&["allocate", request, "--repeat", "5"]);
    assert!(
        after
            .iter()
            .all(|r| r["ok"] == true && r["served_by"] == "a2"),
        "{after:?}"
    );

    // The node killed and restarted: the client's next calls succeed.
    fleet.node.sigkill();
    let _node = s.node();
    let after = s.client(&["allocate", request, "--timeout", "30"]);
    assert_eq!(after[0]["ok"], true, "{after:?}");
    assert_eq!(after[0]["x"], direct["x"]);

    nothing_left_loopback(sniffer, sniffed);
}
