//! The learner and allocator as separate processes over real zenoh sessions on loopback:
//! demonstrations in, weight versions out, allocations served with the right version,
//! live retraining, malformed payloads, and the Python client.

use muster::message::allocation::AllocateRequest;
use muster::message::bus::Encoding;
use muster_paper::sim::{Expert, Scenario};
use muster_services::client::Client;
use muster_services::transport::net::ZenohConfig;
use std::process::Command;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::Wait;

use crate::services as common;
use common::Service;

struct Fleet {
    _learner: Service,
    _allocator: Service,
    endpoints: Vec<String>,
    fleet: String,
}

fn fleet(name: &str) -> Fleet {
    fleet_with(name, &[])
}

/// A fleet whose learner gets `learner_args` besides its endpoint.
fn fleet_with(name: &str, learner_args: &[&str]) -> Fleet {
    let learner_at = common::endpoint();
    let allocator_at = common::endpoint();
    let fleet = format!("{name}-{}", std::process::id());
    let mut args = vec!["-l", learner_at.as_str()];
    args.extend_from_slice(learner_args);
    let learner = Service::start("learner", &fleet, &args);
    let allocator = Service::start(
        "allocator",
        &fleet,
        &["-e", &learner_at, "-l", &allocator_at],
    );
    Fleet {
        _learner: learner,
        _allocator: allocator,
        endpoints: vec![learner_at, allocator_at],
        fleet,
    }
}

fn client(f: &Fleet) -> Client {
    let c = Client::connect(
        &ZenohConfig::loopback(vec![], f.endpoints.clone()),
        &f.fleet,
    )
    .unwrap();
    c.wait_for_learner(Duration::from_secs(20)).unwrap();
    c
}

fn team_request(expert: &Expert, seed: u64) -> AllocateRequest {
    let mut rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(seed);
    let q = expert.setup.draw_team(&mut rng);
    AllocateRequest::for_team(&q, expert.setup.available.clone())
}

/// Allocate until the reply uses at least `version` (the allocator applies updates
/// asynchronously); returns the reply.
fn allocate_at(
    f: &mut Fleet,
    c: &Client,
    req: &AllocateRequest,
    version: u64,
) -> muster::message::allocation::AllocateReply {
    let t0 = Instant::now();
    loop {
        match c.allocate(req, Duration::from_secs(5)) {
            Ok(r) if r.model_version >= Some(version) => return r,
            Ok(_) | Err(_) if t0.elapsed() < Duration::from_secs(20) => {
                std::thread::sleep(Duration::from_millis(50))
            }
            other => panic!(
                "allocator never served version {version}: {other:?} (learner exited: {:?}, allocator exited: {:?})",
                f._learner.0.try_wait(),
                f._allocator.0.try_wait()
            ),
        }
    }
}

#[test]
fn demos_in_weights_out_allocations_versioned_and_live_retraining() {
    let mut f = fleet("live");
    let c = client(&f);
    let versions = Arc::new(Mutex::new(Vec::new()));
    let _w = {
        let v = versions.clone();
        c.watch_weights(move |m| v.lock().unwrap().push(m.version))
            .unwrap()
    };
    let unique = Expert::paper(&Scenario::Unique).unwrap();
    let demos: Vec<_> = unique
        .demonstrations(300, 1)
        .collect::<Result<_, _>>()
        .unwrap();
    let mut last = 0;
    for chunk in demos.chunks(100) {
        let ack = c
            .submit_demos(chunk, Some("test"), None, Duration::from_secs(10))
            .unwrap();
        assert_eq!(ack.accepted, 100);
        assert!(ack.version > last);
        last = ack.version;
    }
    let m1 = c.model(Duration::from_secs(5)).unwrap();
    assert_eq!(m1.demonstrations, 300);
    assert_eq!(m1.version, last);
    let req = team_request(&unique, 9);
    let r1 = allocate_at(&mut f, &c, &req, m1.version);
    assert_eq!(r1.model_version, Some(m1.version));

    // A changed expert: only trait 1 matters now. The served weights and target move.
    let single = Expert::paper(&Scenario::Single).unwrap();
    let demos: Vec<_> = single
        .demonstrations(600, 2)
        .collect::<Result<_, _>>()
        .unwrap();
    for chunk in demos.chunks(200) {
        c.publish_demos(chunk).unwrap(); // best effort path
    }
    let t0 = Instant::now();
    let m2 = loop {
        let m = c.model(Duration::from_secs(5)).unwrap();
        if m.demonstrations == 900 || t0.elapsed() > Duration::from_secs(20) {
            break m;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    assert_eq!(m2.demonstrations, 900);
    assert!(m2.version > m1.version);
    assert_ne!(m2.weights, m1.weights);
    let r2 = allocate_at(&mut f, &c, &req, m2.version);
    assert_eq!(r2.model_version, Some(m2.version));
    std::thread::sleep(Duration::from_millis(200));
    let seen = versions.lock().unwrap().clone();
    assert!(!seen.is_empty());
    assert!(
        seen.windows(2).all(|w| w[0] < w[1]),
        "versions not increasing: {seen:?}"
    );
    assert_eq!(*seen.last().unwrap(), m2.version);
}

/// The learner's inverse model kind across processes: the CV-formula model during the
/// warm-up, then inverse models that say so, which the allocator serves like any other
/// (its reply is the exact optimum under the published weights and target).
#[test]
fn inverse_models_over_the_bus() {
    let mut f = fleet_with("inverse", &["--model-kind", "inverse"]);
    let c = client(&f);
    let expert = Expert::paper(&Scenario::Unique).unwrap();
    let demos: Vec<_> = expert
        .demonstrations(150, 4)
        .collect::<Result<_, _>>()
        .unwrap();
    c.submit_demos(&demos[..50], Some("t"), Some(1), Duration::from_secs(10))
        .unwrap();
    let m = c.model(Duration::from_secs(5)).unwrap();
    assert_eq!(m.kind(), muster::model::ModelKind::CvFormula, "warming up");
    let ack = c
        .submit_demos(&demos[50..], Some("t"), Some(2), Duration::from_secs(60))
        .unwrap();
    assert_eq!(ack.accepted, 100);
    let m = c.model(Duration::from_secs(5)).unwrap();
    assert_eq!(m.kind(), muster::model::ModelKind::Inverse);
    m.validate().unwrap();
    let fit = m.inverse.as_ref().unwrap();
    assert!(
        fit.loss >= 0.0 && fit.loss <= fit.loss_bound + 1e-12,
        "{fit:?}"
    );
    let req = team_request(&expert, 5);
    let r = allocate_at(&mut f, &c, &req, m.version);
    let q = muster::matrix::from_rows("q", &req.q).unwrap();
    let team = muster::allocate::Team::new(q, req.available.clone()).unwrap();
    let local = m
        .allocate(&team, &muster::allocate::AllocationOptions::new())
        .unwrap();
    assert!(r.optimal && local.optimal);
    let scale = local.objective.abs().max(1.0);
    assert!(
        (r.objective - local.objective).abs() <= 1e-9 * scale,
        "served {} vs local {}",
        r.objective,
        local.objective
    );
}

#[test]
fn malformed_payloads_get_errors_and_change_nothing() {
    let mut f = fleet("bad");
    let c = client(&f);
    let expert = Expert::paper(&Scenario::Equal).unwrap();
    let demos: Vec<_> = expert
        .demonstrations(50, 3)
        .collect::<Result<_, _>>()
        .unwrap();
    c.submit_demos(&demos, None, None, Duration::from_secs(10))
        .unwrap();
    let before = c.model(Duration::from_secs(5)).unwrap();
    // The allocator is reachable (and serves the model) before it is sent garbage: a query
    // sent before the client knows of its queryable gets no reply at all.
    allocate_at(&mut f, &c, &team_request(&expert, 1), before.version);
    let s = c.session();
    let keys = c.keys().clone();
    let garbage: Vec<Vec<u8>> = vec![
        b"\x00\x01garbage".to_vec(),
        b"MSTR\x03\x00\x01\xff\xff".to_vec(), // truncated bincode
        b"MSTR\x09\x00\x01".to_vec(),         // other protocol version
        br#"{"demos": "no"}"#.to_vec(),       // wrong type
        br#"{"demos": [{"q": [[NaN]], "x": [[1]]}]}"#.to_vec(),
        br#"{"demos": [{"q": [[-1, 0, 0]], "x": [[1], [1], [1]]}]}"#.to_vec(), // negative
        br#"{"demos": [{"q": [[1, 2]], "x": [[1]]}]}"#.to_vec(), // wrong shape for the model
        format!(r#"{{"demos": [], "pad": "{}"}}"#, "x".repeat(100)).into_bytes(),
    ];
    for g in &garbage {
        s.put(keys.demos.clone(), g.clone()).wait().unwrap();
        s.put(keys.weights.clone(), g.clone()).wait().unwrap();
        // Acknowledged path: an error reply or an ack with nothing accepted.
        match c
            .session()
            .get(format!("{}/submit", keys.demos))
            .payload(g.clone())
            .timeout(Duration::from_secs(5))
            .wait()
            .unwrap()
            .recv()
        {
            Ok(reply) => {
                if let Ok(sample) = reply.result() {
                    let ack: serde_json::Value =
                        serde_json::from_slice(&sample.payload().to_bytes()).unwrap();
                    assert_eq!(ack["accepted"], 0, "{ack}");
                }
            }
            Err(_) => panic!("no reply to a malformed submit"),
        }
        // Allocation requests: an error reply with a kind.
        let reply = s
            .get(keys.allocate.clone())
            .payload(g.clone())
            .timeout(Duration::from_secs(5))
            .wait()
            .unwrap()
            .recv()
            .unwrap();
        let err = reply.result().expect_err("garbage must get an error reply");
        let bytes = err.payload().to_bytes();
        let enc = muster_services::transport::net::encoding_of(Some(err.encoding()), &bytes);
        let e: muster::message::allocation::ErrorReply =
            muster::message::bus::decode(muster::message::bus::Kind::Error, &bytes, enc, 1 << 20)
                .unwrap();
        assert!(!e.error.kind.is_empty());
    }
    // A JSON request of a future protocol is refused clearly.
    let mut req = team_request(&expert, 1);
    req.protocol = Some(muster::message::bus::PROTOCOL_VERSION + 1);
    let e = c.allocate(&req, Duration::from_secs(5)).unwrap_err();
    assert_eq!(e.kind(), "protocol_mismatch", "{e}");
    // Huge dimensions are refused by the limits.
    let mut huge = team_request(&expert, 1);
    huge.q = vec![vec![1.0; 3]; 10_000];
    huge.available = vec![1; 10_000];
    assert_eq!(
        c.allocate(&huge, Duration::from_secs(5))
            .unwrap_err()
            .kind(),
        "limit_exceeded"
    );
    std::thread::sleep(Duration::from_millis(300));
    let after = c.model(Duration::from_secs(5)).unwrap();
    assert_eq!(after.demonstrations, before.demonstrations);
    assert_eq!(after.version, before.version);
    assert_eq!(after.weights, before.weights);
    // Still serving, with the same model.
    let r = allocate_at(&mut f, &c, &team_request(&expert, 2), before.version);
    assert_eq!(r.model_version, Some(before.version));
    // JSON client path through the Rust client too.
    let cj = Client::connect(
        &ZenohConfig::loopback(vec![], f.endpoints.clone()),
        &f.fleet,
    )
    .unwrap()
    .with_encoding(Encoding::Json);
    assert_eq!(
        cj.model(Duration::from_secs(5)).unwrap().version,
        before.version
    );
}

#[test]
fn python_client_against_the_services() {
    let Some(python) = common::python_with_bus() else {
        return;
    };
    let f = fleet("py");
    let _c = client(&f);
    let out = Command::new(&python)
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../examples/python/client.py"
        ))
        .args([
            "--connect",
            &f.endpoints[0],
            "--connect",
            &f.endpoints[1],
            "--fleet",
            &f.fleet,
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "python client failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let steps: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(steps.len(), 4);
    assert_eq!(steps[0]["reply"]["accepted"], 2);
    assert_eq!(steps[2]["reply"]["model_version"], steps[1]["version"]);
    assert!(steps[3]["reply"]["error"]["kind"].is_string());
}

/// Each model's confidence through the learner process: on `muster/<fleet>/confidence`
/// and to `model?confidence`, never in the model message; and its bootstrap ranks a pool
/// of teams on `muster/<fleet>/suggest`, with clear errors before demonstrations and for
/// a bad team.
#[test]
fn confidence_and_suggestions_over_the_bus() {
    use muster::message::suggest::{SuggestRequest, TeamDoc};
    let f = fleet("confidence");
    let c = client(&f);
    let expert = Expert::paper(&Scenario::Close).unwrap();
    let mut rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(8);
    let pool: Vec<TeamDoc> = (0..10)
        .map(|_| TeamDoc {
            q: muster::matrix::to_rows(&expert.setup.draw_team(&mut rng)),
            available: expert.setup.available.clone(),
        })
        .collect();
    let ask = |teams: Vec<TeamDoc>| {
        let req = SuggestRequest {
            protocol: None,
            teams,
            models: Some(20),
            top: Some(5),
        };
        c.suggest(&req, Duration::from_secs(20))
    };
    let e = ask(pool.clone()).unwrap_err();
    assert_eq!(e.kind(), "no_model", "{e}");
    let docs = Arc::new(Mutex::new(Vec::new()));
    let _sub = {
        let docs = docs.clone();
        c.session()
            .declare_subscriber(format!("muster/{}/confidence", f.fleet))
            .callback(move |s| {
                let text = String::from_utf8(s.payload().to_bytes().to_vec()).unwrap();
                docs.lock()
                    .unwrap()
                    .push(muster::Model::from_json(&text).unwrap());
            })
            .wait()
            .unwrap()
    };
    std::thread::sleep(Duration::from_millis(300));
    let demos: Vec<_> = expert
        .demonstrations(40, 2)
        .collect::<Result<_, _>>()
        .unwrap();
    let ack = c
        .submit_demos(&demos, Some("p"), Some(1), Duration::from_secs(10))
        .unwrap();
    let m = c.model_with_confidence(Duration::from_secs(5)).unwrap();
    assert_eq!((m.demonstrations, m.version), (40, ack.version));
    let conf = m.confidence.as_ref().expect("a confidence");
    assert_eq!((conf.weights_lo.len(), conf.weights_lo[0].len()), (3, 3));
    assert!(conf.replicates >= 190 && conf.level == 0.9, "{conf:?}");
    assert_eq!(c.model(Duration::from_secs(5)).unwrap().confidence, None);
    let t0 = Instant::now();
    while !docs
        .lock()
        .unwrap()
        .iter()
        .any(|d| d.version == ack.version)
    {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "no confidence published"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let published = docs.lock().unwrap().last().cloned().unwrap();
    assert_eq!(published.confidence, m.confidence);
    let r = ask(pool.clone()).unwrap();
    assert_eq!(
        (r.suggestions.len(), r.version, r.demonstrations),
        (5, ack.version, 40)
    );
    assert!(r
        .suggestions
        .iter()
        .all(|s| s.team < 10 && s.disagreement < 1.0));
    assert!(r
        .suggestions
        .windows(2)
        .all(|w| w[0].disagreement >= w[1].disagreement));
    let mut bad = pool;
    bad[3].q[0][1] = -1.0;
    let e = ask(bad).unwrap_err();
    assert_eq!(e.kind(), "invalid_input", "{e}");
    assert!(e.to_string().contains("item 3"), "{e}");
}
