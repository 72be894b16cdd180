//! `muster dashboard` in a real browser: a learner and two allocator replicas as separate
//! processes, the dashboard as a third, and Debian's headless Chromium driven over
//! WebDriver (chromedriver). From the rendered page it checks that the heat map holds the
//! learner's current weights, that a new model version appears without reloading after
//! more demonstrations, that a killed replica is shown gone, and that a restarted learner
//! (starting over at version 1) replaces the old model. It prints the median time from the
//! learner's publication of a version to the page showing it (a figure, not a check).
//!
//! Needs `chromium` and `chromedriver` (Debian's `chromium` and `chromium-driver`, which
//! .ci/run installs): without them the test says so and passes, except under CI (`CI`
//! set), where it fails. `MUSTER_DASHBOARD_SCREENSHOT=path.png` keeps a screenshot.

use crate::common;

use common::{dashboard_host, snapshot};
use fantoccini::{Client, ClientBuilder};
use muster::model::Model;
use muster::Demonstration;
use muster_paper::sim::{Expert, Scenario};
use muster_services::client::Client as Bus;
use muster_services::transport::net::{free_endpoint, free_port, ZenohConfig};
use serde_json::{json, Value};
use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use zenoh::Wait;

/// Children killed when dropped.
struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn muster(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_muster"));
    c.args(args)
        .stdin(Stdio::null())
        .env("MUSTER_LOG", "warn,zenoh=error");
    c
}

fn which(cmd: &str) -> bool {
    Command::new("sh")
        .args(["-c", &format!("command -v {cmd}")])
        .output()
        .is_ok_and(|o| o.status.success())
}

fn learner(fleet: &str, at: &str) -> Proc {
    Proc(
        muster(&[
            "serve",
            "learner",
            "--fleet",
            fleet,
            "--no-multicast-scouting",
            "--no-ipc",
            "--status-interval-ms",
            "200",
            "-l",
            at,
        ])
        .spawn()
        .unwrap(),
    )
}

/// `muster dashboard` of `fleet`, connected to `connect`, serving on `port`.
fn dashboard(fleet: &str, connect: &[&str], port: &str) -> Command {
    let mut args = vec!["dashboard", "--fleet", fleet, "--no-multicast-scouting"];
    for at in connect {
        args.extend(["-e", at]);
    }
    args.extend(["--port", port]);
    muster(&args)
}

fn allocator(fleet: &str, id: &str, learner: &str, at: &str) -> Proc {
    Proc(
        muster(&[
            "serve",
            "allocator",
            "--fleet",
            fleet,
            "--id",
            id,
            "--no-multicast-scouting",
            "--no-ipc",
            "--status-interval-ms",
            "200",
            "-e",
            learner,
            "-l",
            at,
        ])
        .spawn()
        .unwrap(),
    )
}

/// Run `script` (a function body) in the page until it returns a value `ok` accepts.
async fn wait_for(page: &Client, what: &str, script: &str, ok: impl Fn(&Value) -> bool) -> Value {
    let t0 = Instant::now();
    loop {
        let v = page.execute(script, vec![]).await.unwrap();
        if ok(&v) {
            return v;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "the page never showed {what}; last seen {v}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

const VERSION: &str = "return document.getElementById('model-version').textContent";
const HEATMAP: &str = "return Array.from(document.querySelectorAll('#weights-svg rect')).map(r => \
     [Number(r.dataset.task), Number(r.dataset.trait), Number(r.dataset.value)])";

/// The heat map shows exactly `weights`.
async fn heatmap_shows(page: &Client, weights: &[Vec<f64>]) {
    let cells = page.execute(HEATMAP, vec![]).await.unwrap();
    let cells = cells.as_array().unwrap();
    assert_eq!(cells.len(), weights.len() * weights[0].len(), "{cells:?}");
    for c in cells {
        let (m, u, v) = (
            c[0].as_u64().unwrap() as usize,
            c[1].as_u64().unwrap() as usize,
            c[2].as_f64().unwrap(),
        );
        assert!(
            (v - weights[m][u]).abs() <= 1e-12 * weights[m][u].abs().max(1.0),
            "cell ({m}, {u}) shows {v}, the learner's weight is {}",
            weights[m][u]
        );
    }
}

fn state_of(id: &str) -> String {
    format!(
        "const r = document.querySelector('#services tr[data-id=\"{id}\"]'); \
         return r ? r.dataset.state : null"
    )
}

fn demos(expert: &Expert, n: usize, seed: u64) -> Vec<Demonstration> {
    expert
        .demonstrations(n, seed)
        .collect::<muster::Result<_>>()
        .unwrap()
}

/// What the page's bus indicator says.
const BUS: &str = "return document.getElementById('bus').textContent";
/// What the page's link to the dashboard says.
const LINK: &str = "return document.getElementById('link').textContent";

/// `muster dashboard` of `fleet`, connected to `connect`, on a port of its choosing.
/// Returns it and the host:port it said it serves on.
fn start_dashboard(fleet: &str, connect: &[&str]) -> (Proc, String) {
    let mut dash = Proc(
        dashboard(fleet, connect, "0")
            .stdout(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let mut line = String::new();
    BufReader::new(dash.0.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let host = dashboard_host(&line).unwrap_or_else(|| panic!("no URL in {line:?}"));
    (dash, host)
}

/// chromedriver on a free port, and a headless Chromium it started, showing `url`.
async fn open_page(url: &str) -> (Proc, Client) {
    let driver_port = free_port().unwrap();
    let driver = Proc(
        Command::new("chromedriver")
            .arg(format!("--port={driver_port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let caps = json!({
        "goog:chromeOptions": {
            "args": ["--headless=new", "--no-sandbox", "--disable-gpu",
                     "--disable-dev-shm-usage", "--window-size=1500,1300"],
        }
    });
    let caps = caps.as_object().unwrap().clone();
    let t0 = Instant::now();
    let page = loop {
        let c = ClientBuilder::new(hyper_util_connector())
            .capabilities(caps.clone())
            .connect(&format!("http://127.0.0.1:{driver_port}"))
            .await;
        match c {
            Ok(c) => break c,
            Err(e) if t0.elapsed() < Duration::from_secs(30) => {
                let _ = e;
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
            Err(e) => panic!("chromedriver did not start a browser: {e}"),
        }
    };
    page.goto(url).await.unwrap();
    (driver, page)
}

/// Phase 1: the heat map holds the learner's current weights (those of `first`), and both
/// replicas are shown alive.
async fn the_first_model_shows(page: &Client, first: &Model) {
    let v = first.version.to_string();
    wait_for(page, "the first model", VERSION, |x| x.as_str() == Some(&v)).await;
    heatmap_shows(page, &first.weights).await;
    for id in ["alloc-a", "alloc-b"] {
        wait_for(page, "both replicas alive", &state_of(id), |x| {
            x.as_str() == Some("alive")
        })
        .await;
    }
}

/// Phase 2: more demonstrations, and each new version after `first` appears without a
/// reload; the page notes how long after the learner's publication (printed). Returns the
/// latest model.
async fn new_versions_show_without_a_reload(
    page: &Client,
    bus: &Bus,
    expert: &Expert,
    first: &Model,
) -> Model {
    let mut latest = first.clone();
    for seed in 2..12 {
        bus.submit_demos(
            &demos(expert, 50, seed),
            None,
            None,
            Duration::from_secs(10),
        )
        .unwrap();
        latest = bus.model(Duration::from_secs(5)).unwrap();
        let v = latest.version.to_string();
        wait_for(page, "a new model version", VERSION, |x| {
            x.as_str() == Some(&v)
        })
        .await;
    }
    assert!(latest.version > first.version);
    heatmap_shows(page, &latest.weights).await;
    // The learner publishes each model's confidence beside it: a band per task and trait
    // on the history, and each task's order probability in its chart's title.
    let cells = (latest.tasks * latest.traits) as u64;
    wait_for(
        page,
        "the confidence bands",
        "return document.querySelectorAll('#history polygon.band').length",
        |x| x.as_u64() == Some(cells),
    )
    .await;
    let title = page
        .execute(
            "return document.querySelector('#history .task-title').textContent",
            vec![],
        )
        .await
        .unwrap();
    assert!(
        title
            .as_str()
            .unwrap_or("")
            .contains("order settled with probability"),
        "{title:?}"
    );
    let n = latest.demonstrations.to_string();
    let shown = page
        .execute(
            "return document.getElementById('model-n').textContent",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(shown.as_str(), Some(n.as_str()));
    let lags = page
        .execute("return window.musterLag.map(x => x.ms)", vec![])
        .await
        .unwrap();
    let mut lags: Vec<f64> = lags
        .as_array()
        .unwrap()
        .iter()
        .filter_map(Value::as_f64)
        .collect();
    assert!(lags.len() >= 10, "lags {lags:?}");
    lags.sort_by(f64::total_cmp);
    println!(
        "publication to page: median {:.1} ms, max {:.1} ms over {} versions",
        lags[lags.len() / 2],
        lags[lags.len() - 1],
        lags.len()
    );
    latest
}

/// Garbage on the keys the dashboard (at `host`) reads is counted and skipped, and so is
/// a status report over its 1 MiB; the page stays on `latest`.
async fn garbage_is_counted_and_skipped(
    page: &Client,
    bus: &Bus,
    fleet: &str,
    host: &str,
    latest: &Model,
) {
    let raw = bus.session();
    for key in ["weights", "confidence", "status/allocator/rogue"] {
        raw.put(format!("muster/{fleet}/{key}"), "garbage")
            .wait()
            .unwrap();
    }
    // And a status report over the dashboard's 1 MiB, refused before it is parsed.
    raw.put(
        format!("muster/{fleet}/status/allocator/rogue"),
        vec![b' '; 2 << 20],
    )
    .congestion_control(zenoh::qos::CongestionControl::Block)
    .wait()
    .unwrap();
    let t0 = Instant::now();
    while snapshot(host)["unreadable"].as_u64() < Some(4) {
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "garbage not counted"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    wait_for(
        page,
        "the unreadable messages",
        "return document.getElementById('services').textContent",
        |x| {
            x.as_str()
                .is_some_and(|t| t.contains("could not read (skipped): 4"))
        },
    )
    .await;
    let shown = page.execute(VERSION, vec![]).await.unwrap();
    assert_eq!(shown, json!(latest.version.to_string()));
}

/// Traffic: a few allocations show in the last allocations and the replicas' rows, and
/// an error reply is counted by its kind.
async fn traffic_shows(page: &Client, bus: &Bus, expert: &Expert) {
    let q = expert
        .setup
        .draw_team(&mut <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(3));
    let req =
        muster::message::allocation::AllocateRequest::for_team(&q, expert.setup.available.clone());
    for _ in 0..4 {
        bus.allocate(&req, Duration::from_secs(10)).unwrap();
    }
    // An error reply is counted by its kind.
    let mut bad = req.clone();
    bad.available.pop();
    let e = bus.allocate(&bad, Duration::from_secs(10)).unwrap_err();
    wait_for(
        page,
        "the error's kind",
        "return document.getElementById('traffic').textContent",
        |x| {
            x.as_str()
                .is_some_and(|t| t.contains(&format!("errors by kind: {}", e.kind())))
        },
    )
    .await;
    wait_for(
        page,
        "the last allocations",
        "return document.querySelectorAll('#recent tr').length",
        |x| x.as_u64().is_some_and(|n| n > 4),
    )
    .await;
}

/// Phase 3: a killed replica (`b`, alloc-b) is shown gone; the other stays alive. Keeps a
/// screenshot where `MUSTER_DASHBOARD_SCREENSHOT` says.
async fn a_killed_replica_shows_gone(page: &Client, b: &mut Proc) {
    b.0.kill().unwrap();
    b.0.wait().unwrap();
    wait_for(page, "alloc-b gone", &state_of("alloc-b"), |x| {
        x.as_str() == Some("gone")
    })
    .await;
    let a_state = page.execute(&state_of("alloc-a"), vec![]).await.unwrap();
    assert_eq!(a_state.as_str(), Some("alive"));
    if let Some(path) = std::env::var_os("MUSTER_DASHBOARD_SCREENSHOT") {
        std::fs::write(&path, page.screenshot().await.unwrap()).unwrap();
    }
}

/// Phase 4: the learner (`old`) restarts at `l_at` without its state: its versions start
/// over (below `latest`'s), and the page follows the new learner instead of keeping the old
/// model; the surviving replica is shown stale. Returns the new learner.
async fn a_restarted_learner_replaces_the_model(
    page: &Client,
    bus: &Bus,
    expert: &Expert,
    (fleet, l_at): (&str, &str),
    mut old: Proc,
    latest: &Model,
) -> Proc {
    old.0.kill().unwrap();
    old.0.wait().unwrap();
    drop(old);
    let new_learner = learner(fleet, l_at);
    bus.wait_for_learner(Duration::from_secs(20)).unwrap();
    let t0 = Instant::now();
    let restarted = loop {
        let r = bus.submit_demos(&demos(expert, 20, 99), None, None, Duration::from_secs(5));
        if r.is_ok() {
            break bus.model(Duration::from_secs(5)).unwrap();
        }
        assert!(t0.elapsed() < Duration::from_secs(20), "{r:?}");
    };
    assert!(restarted.version < latest.version);
    let v = restarted.version.to_string();
    wait_for(page, "the restarted learner's model", VERSION, |x| {
        x.as_str() == Some(&v)
    })
    .await;
    heatmap_shows(page, &restarted.weights).await;
    // The surviving replica keeps the old learner's model (allocators apply only newer
    // versions): it no longer runs the learner's latest, and the page says so.
    wait_for(page, "alloc-a stale", &state_of("alloc-a"), |x| {
        x.as_str() == Some("stale")
    })
    .await;
    let note = page
        .execute(
            "return document.getElementById('history').textContent",
            vec![],
        )
        .await
        .unwrap();
    assert!(
        note.as_str().is_some_and(|t| t.contains("started over")),
        "{note}"
    );
    new_learner
}

/// Phase 5: the dashboard loses the fleet (`bus`, this test's own session, closed and every
/// process of `connected` killed): the page says so, shows the services gone, and recovers
/// when a learner is back at `l_at`. Returns that learner.
async fn the_fleet_is_lost_and_found_again(
    page: &Client,
    bus: Bus,
    connected: [&mut Proc; 2],
    (fleet, l_at): (&str, &str),
) -> Proc {
    drop(bus);
    for p in connected {
        p.0.kill().unwrap();
        p.0.wait().unwrap();
    }
    wait_for(page, "the fleet unreachable", BUS, |x| {
        x.as_str()
            .is_some_and(|t| t.starts_with("fleet unreachable"))
    })
    .await;
    wait_for(page, "alloc-a gone", &state_of("alloc-a"), |x| {
        x.as_str() == Some("gone")
    })
    .await;
    let back = learner(fleet, l_at);
    wait_for(page, "the fleet reachable again", BUS, |x| {
        x.as_str() == Some("fleet reachable")
    })
    .await;
    back
}

/// Phase 6: the dashboard (`dash`, at `host`) itself restarts on the same port, connected
/// to `l_at`: the page says it lost it, reconnects by itself and shows the fleet again from
/// the new dashboard's snapshot. Returns the new dashboard.
async fn the_dashboard_restarts(
    page: &Client,
    dash: Proc,
    host: &str,
    (fleet, l_at): (&str, &str),
) -> Proc {
    drop(dash);
    wait_for(page, "the dashboard lost", LINK, |x| {
        x.as_str() == Some("reconnecting")
    })
    .await;
    let port = host.rsplit(':').next().unwrap();
    let new_dash = Proc(
        dashboard(fleet, &[l_at], port)
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    );
    wait_for(page, "the page live again", LINK, |x| {
        x.as_str() == Some("live")
    })
    .await;
    let banner = page
        .execute("return document.getElementById('banner').className", vec![])
        .await
        .unwrap();
    assert_eq!(
        banner.as_str(),
        Some(""),
        "the lost-connection banner stays"
    );
    new_dash
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_page_shows_the_fleet_live() {
    if !(which("chromium") && which("chromedriver")) {
        assert!(
            std::env::var_os("CI").is_none(),
            "chromium and chromedriver are needed in CI (apt-get install chromium chromium-driver)"
        );
        eprintln!("skipped: chromium or chromedriver not installed");
        return;
    }
    let fleet = format!("dash-{}", std::process::id());
    let (l_at, a_at, b_at) = (
        free_endpoint().unwrap(),
        free_endpoint().unwrap(),
        free_endpoint().unwrap(),
    );
    let at = (fleet.as_str(), l_at.as_str());
    let the_learner = learner(&fleet, &l_at);
    let mut a = allocator(&fleet, "alloc-a", &l_at, &a_at);
    let mut b = allocator(&fleet, "alloc-b", &l_at, &b_at);
    let (dash, host) = start_dashboard(&fleet, &[&l_at, &a_at, &b_at]);
    let url = format!("http://{host}/");

    let bus = Bus::connect(
        &ZenohConfig::loopback(vec![], vec![l_at.clone(), a_at.clone(), b_at.clone()]),
        &fleet,
    )
    .unwrap();
    bus.wait_for_learner(Duration::from_secs(20)).unwrap();
    let expert = Expert::authors(&Scenario::EqualPerm, 0).unwrap();
    bus.submit_demos(&demos(&expert, 200, 1), None, None, Duration::from_secs(10))
        .unwrap();
    let first = bus.model(Duration::from_secs(5)).unwrap();
    let (_driver, page) = open_page(&url).await;

    the_first_model_shows(&page, &first).await;
    let latest = new_versions_show_without_a_reload(&page, &bus, &expert, &first).await;
    garbage_is_counted_and_skipped(&page, &bus, &fleet, &host, &latest).await;
    traffic_shows(&page, &bus, &expert).await;
    a_killed_replica_shows_gone(&page, &mut b).await;
    let mut new_learner =
        a_restarted_learner_replaces_the_model(&page, &bus, &expert, at, the_learner, &latest)
            .await;
    let _back = the_fleet_is_lost_and_found_again(&page, bus, [&mut new_learner, &mut a], at).await;
    let _dash = the_dashboard_restarts(&page, dash, &host, at).await;
    page.close().await.unwrap();
}

fn hyper_util_connector() -> hyper_util::client::legacy::connect::HttpConnector {
    hyper_util::client::legacy::connect::HttpConnector::new()
}
