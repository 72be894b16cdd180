//! `muster bench ros2`: allocation round trips from a stock rclpy client through
//! `muster ros2` to an allocator and back, next to the direct Python bus client
//! (`muster.bus`) on the same fleet, and the node's own time per call.

use anyhow::{bail, Context, Result};
use muster_services::transport::net::free_endpoint;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// What the bench needs to run the two Python clients.
pub struct Args {
    /// The environment file of ros2/scripts/rclpy-env.sh.
    pub env: PathBuf,
    /// A Python with the muster package's bus client (`pip install "./python[bus]"`).
    pub python_bus: Option<String>,
    /// Timed calls per size and client.
    pub iters: usize,
}

/// Calls made before timing (discovery, connections, caches).
const WARM_UP: usize = 20;

/// The median and p99 of `v`, nearest rank.
fn median_p99(mut v: Vec<f64>) -> (f64, f64) {
    v.sort_by(|a, b| a.total_cmp(b));
    let at = |p: f64| v[((p * v.len() as f64).ceil() as usize).max(1) - 1];
    (at(0.5), at(0.99))
}

/// The paper's setting and a FIFA-like line-up as muster's JSON requests, with their own
/// target and weights (so the fleet needs no model), as `muster bench allocate` draws them.
fn requests() -> Vec<(&'static str, Value)> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(42);
    let mut m = |r: usize, c: usize, lo: f64, hi: f64| -> Vec<Vec<f64>> {
        (0..r)
            .map(|_| (0..c).map(|_| rng.random_range(lo..hi)).collect())
            .collect()
    };
    let mu = [[10.0, 5.0, 20.0], [5.0, 20.0, 10.0], [20.0, 10.0, 5.0]];
    let scale = m(3, 3, 0.8, 1.2);
    let q: Vec<Vec<f64>> = (0..3)
        .map(|s| (0..3).map(|u| mu[s][u] * scale[s][u]).collect())
        .collect();
    let paper = json!({"q": q, "available": [15, 15, 15], "y_star": m(3, 3, 60.0, 160.0),
                       "weights": m(3, 3, 0.1, 1.0)});
    let sizes = [1.0, 4.0, 4.0, 2.0];
    let y: Vec<Vec<f64>> = m(4, 37, 0.3, 0.7)
        .into_iter()
        .zip(sizes)
        .map(|(row, s)| row.into_iter().map(|v| v * s).collect())
        .collect();
    let fifa = json!({"q": m(11, 37, 0.0, 1.0), "available": vec![1; 11], "assign_all": true,
                      "task_size": [[1, 1], [4, 4], [4, 4], [2, 2]], "y_star": y,
                      "weights": m(4, 37, 0.1, 1.0)});
    vec![("paper 3x3x3", paper), ("FIFA-like 4x11x37", fifa)]
}

/// The direct bus client's round trips, µs, from Python.
const BUS_SCRIPT: &str = r#"
import json, sys, time
import muster.bus
endpoint, fleet, path, n = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
req = json.load(open(path))
with muster.bus.Client([endpoint], fleet=fleet) as c:
    c.wait_for("allocator")
    for _ in range(n):
        t = time.perf_counter()
        c.allocate(req["q"], req["available"], y_star=req["y_star"],
                   weights=req["weights"], assign_all=req.get("assign_all", False),
                   task_size=req.get("task_size"))
        print(round((time.perf_counter() - t) * 1e6), flush=True)
"#;

fn ros_vars(env: &Path) -> Result<Vec<(String, String)>> {
    let text = std::fs::read_to_string(env).with_context(|| {
        format!(
            "reading {} (ros2/scripts/rclpy-env.sh VENV writes it)",
            env.display()
        )
    })?;
    Ok(text
        .lines()
        .filter_map(|l| l.strip_prefix("export "))
        .filter_map(|l| l.split_once('='))
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect())
}

pub fn run(a: Args) -> Result<()> {
    let vars = ros_vars(&a.env)?;
    let venv = a.env.parent().context("the environment file's folder")?;
    let python = venv.join("bin/python");
    let client_py = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/ros2/muster_client.py"
    );
    if !Path::new(client_py).exists() {
        bail!("{client_py} is missing: run the bench from a checkout of muster");
    }
    let dir = tempfile::tempdir()?;
    let fleet = format!("bench-ros2-{}", std::process::id());
    let domain = (1 + std::process::id() % 200).to_string();
    let (learner_at, allocator_at) = (free_endpoint()?, free_endpoint()?);
    let z = ["--fleet", fleet.as_str(), "--no-multicast-scouting"];
    let _learner = crate::bench_bus::spawn_service(
        &[&["serve", "learner"][..], &z, &["-l", &learner_at]].concat(),
    )?;
    let _allocator = crate::bench_bus::spawn_service(
        &[
            &["serve", "allocator"][..],
            &z,
            &["-e", &learner_at, "-l", &allocator_at],
        ]
        .concat(),
    )?;
    let rclpy = |args: &[&str]| -> Result<Vec<Value>> {
        let out = Command::new(&python)
            .arg(client_py)
            .args(args)
            .envs(vars.iter().map(|(k, v)| (k.as_str(), v.as_str())))
            .env("ROS_DOMAIN_ID", &domain)
            .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
            .stdin(Stdio::null())
            .output()?;
        if !out.status.success() {
            bail!(
                "muster_client.py {args:?}: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        Ok(String::from_utf8_lossy(&out.stdout)
            .lines()
            .filter_map(|l| serde_json::from_str(l).ok())
            .collect())
    };
    println!(
        "bench ros2: {} timed calls per size and client after {WARM_UP} untimed; one learner, one allocator, the node, DDS on loopback (domain {domain})",
        a.iters
    );
    for (name, req) in requests() {
        let path = dir.path().join("request.json");
        std::fs::write(&path, req.to_string())?;
        let path = path.to_str().context("temporary path")?;
        // A node per size, so that its timing window holds this size's calls alone.
        let node = crate::bench_bus::spawn_service_env(
            &[
                "ros2",
                "-e",
                &learner_at,
                "--fleet",
                &fleet,
                "--no-multicast-scouting",
                "--status-interval-ms",
                "500",
            ],
            &[
                ("ROS_DOMAIN_ID", &domain),
                ("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"),
            ],
        )?;
        let n = (a.iters + WARM_UP).to_string();
        let calls = rclpy(&["allocate", path, "--repeat", &n, "--timeout", "60"])?;
        if let Some(bad) = calls.iter().find(|c| c["ok"] != true) {
            bail!("{name}: a call was refused: {bad}");
        }
        let rtt: Vec<f64> = calls[WARM_UP..]
            .iter()
            .filter_map(|c| c["round_trip_us"].as_f64())
            .collect();
        let solve: Vec<f64> = calls[WARM_UP..]
            .iter()
            .filter_map(|c| c["solve_micros"].as_f64())
            .collect();
        let (rm, rp) = median_p99(rtt);
        let (sm, _) = median_p99(solve);
        // The node's own report after the calls: its time per call without the fleet's.
        std::thread::sleep(Duration::from_millis(600));
        let status = rclpy(&["status", "--role", "ros2", "--timeout", "10"])?;
        let timing = &status[0]["report"]["allocate_timing"];
        println!(
            "  {name:<18} rclpy -> node -> allocator: median {:>7.0} us, p99 {:>7.0} us (solve median {sm:.0} us)",
            rm, rp
        );
        println!(
            "  {:<18} the node's own time per call (DDS request taken -> response written, minus the fleet's round trip): median {} us, p99 {} us over {} calls; fleet round trip median {} us",
            "",
            timing["own_us"]["p50"],
            timing["own_us"]["p99"],
            timing["own_us"]["n"],
            timing["fleet_us"]["p50"]
        );
        drop(node);
        let bus_python = a.python_bus.as_ref().filter(|py| {
            Command::new(py.as_str())
                .args(["-c", "import muster.bus"])
                .stderr(Stdio::null())
                .status()
                .is_ok_and(|s| s.success())
        });
        match bus_python {
            Some(py) => {
                let t = Instant::now();
                let out = Command::new(py)
                    .args(["-c", BUS_SCRIPT, &learner_at, &fleet, path, &n])
                    .stdin(Stdio::null())
                    .output()?;
                if !out.status.success() {
                    bail!(
                        "muster.bus client: {}",
                        String::from_utf8_lossy(&out.stderr)
                    );
                }
                let v: Vec<f64> = String::from_utf8_lossy(&out.stdout)
                    .lines()
                    .skip(WARM_UP)
                    .filter_map(|l| l.trim().parse().ok())
                    .collect();
                let (bm, bp) = median_p99(v);
                println!(
                    "  {:<18} muster.bus (zenoh, JSON) directly:   median {bm:>7.0} us, p99 {bp:>7.0} us ({:.1} s); rclpy path / direct: {:.2}x",
                    "",
                    t.elapsed().as_secs_f64(),
                    rm / bm
                );
            }
            None => println!(
                "  {:<18} muster.bus: skipped (no --python-bus / $PYTHON with muster.bus)",
                ""
            ),
        }
    }
    Ok(())
}
