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

use serde_json::Value;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, Stdio};
use std::time::{Duration, Instant};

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

/// A child process stopped (SIGTERM, then SIGKILL) when dropped.
struct Proc(Child);

impl Proc {
    fn kill(mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
        std::mem::forget(self);
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        // SAFETY: kill(2) on our own child.
        unsafe {
            libc::kill(self.0.id() as i32, libc::SIGTERM);
        }
        let deadline = Instant::now() + Duration::from_secs(5);
        while Instant::now() < deadline {
            if let Ok(Some(_)) = self.0.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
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

#[test]
fn an_rclpy_client_allocates_submits_and_watches_through_the_node() {
    let Some(ros) = ros() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let fleet = format!("ros2-{}", std::process::id());
    let free = || muster_services::transport::zenoh_link::free_endpoint().unwrap();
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

    let z = ["--fleet", s.fleet.as_str(), "--no-multicast-scouting"];
    let _learner = muster(&[&["serve", "learner"][..], &z, &["-l", &s.learner_at]].concat());
    let a1 = muster(
        &[
            &["serve", "allocator", "--id", "a1"][..],
            &z,
            &["-e", &s.learner_at, "-l", &a1_at],
        ]
        .concat(),
    );
    let _a2 = muster(
        &[
            &["serve", "allocator", "--id", "a2"][..],
            &z,
            &["-e", &s.learner_at, "-l", &a2_at],
        ]
        .concat(),
    );
    let node = s.node();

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
    let (first, later, streamed) = (
        part("first.jsonl", 0..1000),
        part("later.jsonl", 1000..1100),
        part("stream.jsonl", 1100..1200),
    );
    let request = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/data/request.json");

    // Before any demonstration: the fleet's error kind, in the response.
    let r = s.client(&["allocate", request]);
    assert_eq!(
        (r[0]["ok"].as_bool(), r[0]["error_kind"].as_str()),
        (Some(false), Some("no_model")),
        "{r:?}"
    );

    // 1000 demonstrations in 10 acknowledged batches: N rises by exactly 1000.
    let acks = s.client(&[
        "submit",
        &first,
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
        &first,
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

    // Once the node has published the learner's current model (the learner's weight
    // updates come over zenoh), a subscriber that starts late gets it at once (transient
    // local, keep last 1).
    let model_file = s.path("model.json");
    let t0 = Instant::now();
    while current_model(&s, &model_file)["version"].as_u64() != Some(version)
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

    // The same team as `muster allocate` with that model.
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
        .args(["allocate", "--model", &model_file, request])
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

    // Bad requests get their error kinds, and the node keeps serving.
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

    // A subscriber that is watching sees the next version.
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
        &later,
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

    // The best-effort stream reaches the learner (on loopback, all of it or nearly).
    s.client(&["stream", &streamed, "--rate", "500"]);
    let t0 = Instant::now();
    let mut n = 0;
    while n < 1190 && t0.elapsed() < Duration::from_secs(20) {
        n = current_model(&s, &s.path("streamed-model.json"))["demonstrations"]
            .as_u64()
            .unwrap();
        std::thread::sleep(Duration::from_millis(200));
    }
    assert!(
        n >= 1190,
        "only {} of 100 streamed demonstrations reached the learner",
        n.saturating_sub(1100)
    );

    // Status reports: the fleet's services, and the node's own, whose peers announced
    // loopback locators only.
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

    // One allocator replica killed: the calls keep succeeding.
    a1.kill();
    let after = s.client(&["allocate", request, "--repeat", "5"]);
    assert!(
        after
            .iter()
            .all(|r| r["ok"] == true && r["served_by"] == "a2"),
        "{after:?}"
    );

    // The node killed and restarted: the client's next calls succeed.
    node.kill();
    let _node = s.node();
    let after = s.client(&["allocate", request, "--timeout", "30"]);
    assert_eq!(after[0]["ok"], true, "{after:?}");
    assert_eq!(after[0]["x"], direct["x"]);

    // Nothing of all that left loopback.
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

/// The RIHS01 hash rosidl wrote for `type_name` (e.g. `muster_interfaces/srv/Allocate`)
/// into the generated package's type description `file`.
fn rosidl_hash(file: &str, type_name: &str) -> String {
    let env = std::env::var("MUSTER_ROS2_ENV").unwrap();
    let share = Path::new(&env)
        .parent()
        .unwrap()
        .join("muster_interfaces/share/muster_interfaces");
    let doc: Value =
        serde_json::from_str(&std::fs::read_to_string(share.join(file)).unwrap()).unwrap();
    doc["type_hashes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|h| h["type_name"] == type_name)
        .unwrap()["hash_string"]
        .as_str()
        .unwrap()
        .to_string()
}

/// rclpy's CDR helper (cli/tests/ros2/cdr.py).
fn cdr(ros: &Ros, args: &[&str]) -> String {
    let out = Command::new(&ros.python)
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/ros2/cdr.py"))
        .args(args)
        .envs(ros.vars.iter().map(|(k, v)| (k.as_str(), v.as_str())))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "cdr.py {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap().trim().to_string()
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

#[test]
fn rmw_zenoh_peers_reach_the_node_natively_on_zenoh() {
    use zenoh::Wait;
    let Some(ros) = ros() else {
        return;
    };
    let fleet = format!("ros2z-{}", std::process::id());
    let free = || muster_services::transport::zenoh_link::free_endpoint().unwrap();
    let (learner_at, alloc_at, node_at) = (free(), free(), free());
    let domain = 201 + std::process::id() % 30;
    let z = ["--fleet", fleet.as_str(), "--no-multicast-scouting"];
    let _learner = muster(&[&["serve", "learner"][..], &z, &["-l", &learner_at]].concat());
    let _alloc = muster(
        &[
            &["serve", "allocator", "--id", "z1"][..],
            &z,
            &["-e", &learner_at, "-l", &alloc_at],
        ]
        .concat(),
    );
    let d = domain.to_string();
    let _node = Proc(
        Command::new(MUSTER)
            .args([
                "ros2",
                "--rmw-zenoh",
                "--domain-id",
                &d,
                "--discovery-range",
                "LOCALHOST",
            ])
            .args(["-e", &learner_at, "-e", &alloc_at, "-l", &node_at])
            .args(z)
            .env("MUSTER_LOG", "warn,zenoh=error,rustdds=off,ros2_client=off")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    );
    // A plain zenoh peer, as an rmw_zenoh node would be: keys built from rmw_zenoh's
    // documented layout with the hashes rosidl wrote (not muster's own computation).
    let zargs = muster_services::transport::zenoh_link::ZenohArgs::loopback(
        vec![],
        vec![node_at.clone(), learner_at.clone()],
    );
    let session = zenoh::open(zargs.config().unwrap()).wait().unwrap();
    let h_alloc = rosidl_hash("srv/Allocate.json", "muster_interfaces/srv/Allocate");
    let h_model = rosidl_hash("msg/Model.json", "muster_interfaces/msg/Model");
    let key = format!("{domain}/muster/allocate/muster_interfaces::srv::dds_::Allocate_/{h_alloc}");
    let model_key = format!("{domain}/muster/model/muster_interfaces::msg::dds_::Model_/{h_model}");

    // The graph: the node's token and its service server's, as rmw_zenoh writes them.
    let t0 = Instant::now();
    let mut tokens: Vec<String> = Vec::new();
    while t0.elapsed() < Duration::from_secs(20) {
        let replies = session
            .liveliness()
            .get(format!("@ros2_lv/{domain}/**"))
            .wait()
            .unwrap();
        tokens = std::iter::from_fn(|| replies.recv().ok())
            .filter_map(|r| r.result().ok().map(|s| s.key_expr().as_str().to_string()))
            .collect();
        if tokens.len() >= 4 {
            break;
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    assert!(
        tokens.iter().any(|t| t.ends_with("/NN/%/%/muster")),
        "{tokens:?}"
    );
    let ss = format!(
        "/SS/%/%/muster/%muster%allocate/muster_interfaces::srv::dds_::Allocate_/{h_alloc}/"
    );
    assert!(
        tokens.iter().any(|t| t.contains(&ss)),
        "no {ss} in {tokens:?}"
    );
    let mp =
        format!("/MP/%/%/muster/%muster%model/muster_interfaces::msg::dds_::Model_/{h_model}/");
    assert!(
        tokens.iter().any(|t| t.contains(&mp)),
        "no {mp} in {tokens:?}"
    );

    // A call: rclpy's CDR bytes of the request and an attachment in, the reply decoded by
    // rclpy, the same team as `muster allocate` computes.
    let dir = tempfile::tempdir().unwrap();
    let req = serde_json::json!({
        "q": [[10.4, 5.1, 19.2], [4.8, 20.5, 9.9], [20.3, 9.6, 5.4]], "available": [15, 15, 15],
        "y_star": [[120.0, 90.0, 150.0], [80.0, 160.0, 100.0], [150.0, 110.0, 70.0]],
        "weights": [[0.5, 0.2, 0.3], [0.2, 0.6, 0.2], [0.3, 0.3, 0.4]]});
    let req_path = dir.path().join("req.json");
    std::fs::write(&req_path, req.to_string()).unwrap();
    let payload = unhex(&cdr(&ros, &["encode-allocate", req_path.to_str().unwrap()]));
    let mut att = Vec::new();
    att.extend_from_slice(&41i64.to_le_bytes());
    att.extend_from_slice(&1_700_000_000_000_000_000i64.to_le_bytes());
    att.push(16);
    let gid: [u8; 16] = std::array::from_fn(|i| i as u8 * 7);
    att.extend_from_slice(&gid);
    let call = |payload: Vec<u8>| {
        let replies = session
            .get(&key)
            .payload(payload)
            .attachment(att.clone())
            .target(zenoh::query::QueryTarget::AllComplete)
            .consolidation(zenoh::query::ConsolidationMode::None)
            .timeout(Duration::from_secs(10))
            .wait()
            .unwrap();
        let reply = replies.recv().expect("a reply");
        let sample = reply.result().expect("a sample, not an error");
        let a = sample
            .attachment()
            .expect("an attachment")
            .to_bytes()
            .into_owned();
        (sample.payload().to_bytes().into_owned(), a)
    };
    let (bytes, a) = call(payload.clone());
    assert_eq!(&bytes[..4], &[0, 1, 0, 0], "CDR little endian header");
    assert_eq!(a.len(), 33);
    assert_eq!(
        &a[..8],
        &41i64.to_le_bytes(),
        "the sequence number is echoed"
    );
    assert_eq!(
        (a[16], &a[17..]),
        (16, &gid[..]),
        "the client's GID is echoed"
    );
    let resp: Value = serde_json::from_str(&cdr(&ros, &["decode-allocate", &hex(&bytes)])).unwrap();
    assert_eq!(resp["ok"], true, "{resp}");
    assert_eq!(resp["served_by"], "z1");
    let direct = Command::new(MUSTER)
        .args(["allocate", req_path.to_str().unwrap()])
        .output()
        .unwrap();
    let direct: Value = serde_json::from_slice(&direct.stdout).unwrap();
    assert_eq!(resp["x"], direct["x"], "{resp} / {direct}");

    // A payload that is no request gets the service's response with its error kind.
    let (bytes, _) = call(vec![0, 1, 0, 0, 9]);
    let resp: Value = serde_json::from_str(&cdr(&ros, &["decode-allocate", &hex(&bytes)])).unwrap();
    assert_eq!(
        (resp["ok"].as_bool(), resp["error_kind"].as_str()),
        (Some(false), Some("parse_error")),
        "{resp}"
    );

    // The model topic: a new version after demonstrations, in CDR with an attachment.
    let sub = session.declare_subscriber(&model_key).wait().unwrap();
    let client = muster_services::client::Client::open(zargs.config().unwrap(), &fleet).unwrap();
    client.wait_for_learner(Duration::from_secs(20)).unwrap();
    let demos: Vec<muster::Demonstration> = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/data/tiny.jsonl"
    ))
    .unwrap()
    .lines()
    .map(|l| serde_json::from_str(l).unwrap())
    .collect();
    let ack = client
        .submit_demos(&demos, Some("zenoh-test"), Some(1), Duration::from_secs(10))
        .unwrap();
    let sample = sub
        .recv_timeout(Duration::from_secs(20))
        .unwrap()
        .expect("a model sample");
    assert_eq!(sample.attachment().map(|a| a.to_bytes().len()), Some(33));
    let model: Value = serde_json::from_str(&cdr(
        &ros,
        &["decode-model", &hex(&sample.payload().to_bytes())],
    ))
    .unwrap();
    assert_eq!(model["version"].as_u64(), Some(ack.version), "{model}");
    assert_eq!(model["demonstrations"].as_u64(), Some(demos.len() as u64));
    assert_eq!(
        (model["tasks"].as_u64(), model["traits"].as_u64()),
        (Some(3), Some(3))
    );
}
