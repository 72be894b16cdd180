//! Nothing acknowledged is lost: a producer submits a stream of batches (with producer id
//! and sequence numbers, retrying until acknowledged) while the learner is SIGKILLed at
//! random moments and restarted; at the end the learner holds exactly the acknowledged
//! demonstrations and its model equals a clean run over the same batches, bit for bit.

use crate::services as common;
use common::Service;
use muster::message::bus::{self, DemoBatch, Encoding, Kind};
use muster_paper::sim::{Expert, Scenario};
use muster_services::client::Client;
use muster_services::service::learner::{Learner, LearnerConfig};
use muster_services::transport::net::ZenohConfig;
use rand::{Rng, SeedableRng};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

#[test]
fn sigkilled_learner_loses_no_acknowledged_demonstration() {
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().to_str().unwrap().to_string();
    let fleet = format!("durable-{}", std::process::id());
    let at = common::endpoint();
    let start = {
        let (fleet, at, state) = (fleet.clone(), at.clone(), state.clone());
        move || {
            Service::start(
                "learner",
                &fleet,
                &["-l", &at, "--no-ipc", "--state-dir", &state],
            )
        }
    };
    let learner = Arc::new(Mutex::new(Some(start())));
    let expert = Expert::paper(&Scenario::Close).unwrap();
    let demos: Vec<_> = expert
        .demonstrations(400, 11)
        .collect::<Result<_, _>>()
        .unwrap();
    let batches: Vec<_> = demos.chunks(20).map(|c| c.to_vec()).collect();

    // The killer: SIGKILL and restart the learner at random moments, 4 times, while the
    // producer (40 batches, paced ≥ 60 ms apart) is still submitting.
    let done = Arc::new(AtomicBool::new(false));
    let kills = {
        let (learner, done) = (learner.clone(), done.clone());
        std::thread::spawn(move || {
            let mut rng = rand::rngs::StdRng::seed_from_u64(7);
            let mut kills = 0;
            while kills < 4 && !done.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(rng.random_range(150..450)));
                let old = learner.lock().unwrap().take();
                if let Some(s) = old {
                    s.sigkill();
                    kills += 1;
                }
                *learner.lock().unwrap() = Some(start());
            }
            kills
        })
    };

    let client = Client::connect(&ZenohConfig::loopback(vec![], vec![at.clone()]), &fleet).unwrap();
    let mut acked = 0u64;
    let t0 = Instant::now();
    for (i, b) in batches.iter().enumerate() {
        loop {
            assert!(
                t0.elapsed() < Duration::from_secs(120),
                "stuck at batch {i}"
            );
            match client.submit_demos(
                b,
                Some("producer-1"),
                Some(i as u64 + 1),
                Duration::from_secs(2),
            ) {
                Ok(ack) => {
                    if !ack.duplicate {
                        assert_eq!(ack.accepted, 20);
                    }
                    acked += 20;
                    break;
                }
                Err(_) => std::thread::sleep(Duration::from_millis(50)),
            }
        }
        std::thread::sleep(Duration::from_millis(60));
    }
    done.store(true, Ordering::Relaxed);
    let kills = kills.join().unwrap();
    assert!(kills >= 3, "only {kills} kills happened during the stream");

    // What the learner holds now.
    let t0 = Instant::now();
    let model = loop {
        match client.model(Duration::from_secs(2)) {
            Ok(m) => break m,
            Err(_) if t0.elapsed() < Duration::from_secs(20) => {
                std::thread::sleep(Duration::from_millis(50))
            }
            Err(e) => panic!("{e}"),
        }
    };
    assert_eq!(model.demonstrations, acked);

    // A clean run over the same batches, in process.
    let mut clean = Learner::new(&LearnerConfig::default()).unwrap();
    for (i, b) in batches.iter().enumerate() {
        let frame = bus::encode(
            Kind::Demos,
            &DemoBatch::new(b, Some("producer-1"), Some(i as u64 + 1)),
            Encoding::Bincode,
        );
        clean.ingest(&frame, Encoding::Bincode).unwrap();
    }
    let reference = clean.model().unwrap();
    assert_eq!(model.version, reference.version);
    assert_eq!(model.y_star, reference.y_star, "targets differ");
    assert_eq!(model.weights, reference.weights, "weights differ");
    assert_eq!(model.cv_obs, reference.cv_obs);
    drop(learner.lock().unwrap().take());
}

/// A bincode batch frame of producer `p` with sequence number `seq`.
fn frame(seq: u64, demos: &[muster::Demonstration]) -> Vec<u8> {
    bus::encode(
        Kind::Demos,
        &DemoBatch::new(demos, Some("p"), Some(seq)),
        Encoding::Bincode,
    )
}

#[test]
fn restarted_learner_resumes_state_and_ignores_retried_batches() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = LearnerConfig {
        state_dir: Some(dir.path().to_path_buf()),
        ..LearnerConfig::default()
    };
    let expert = Expert::paper(&Scenario::Unique).unwrap();
    let demos: Vec<_> = expert
        .demonstrations(30, 2)
        .collect::<Result<_, _>>()
        .unwrap();
    let mut a = Learner::new(&cfg).unwrap();
    a.ingest(&frame(1, &demos[..10]), Encoding::Bincode)
        .unwrap();
    a.ingest(&frame(2, &demos[10..20]), Encoding::Bincode)
        .unwrap();
    let before = a.model().unwrap();
    drop(a);
    let mut b = Learner::new(&cfg).unwrap();
    assert_eq!(b.model().unwrap().weights, before.weights);
    assert_eq!(b.version(), 2);
    let dup = b
        .ingest(&frame(2, &demos[10..20]), Encoding::Bincode)
        .unwrap();
    assert!(dup.duplicate && dup.accepted == 0 && dup.version == 2);
    let ack = b
        .ingest(&frame(3, &demos[20..]), Encoding::Bincode)
        .unwrap();
    assert_eq!((ack.accepted, ack.version, ack.demonstrations), (10, 3, 30));
    // A corrupt state file is a clear error, not a silent reset.
    std::fs::write(
        dir.path().join(muster_services::service::state::STATE_FILE),
        b"junk",
    )
    .unwrap();
    assert!(Learner::new(&cfg)
        .unwrap_err()
        .to_string()
        .contains("not a muster learner state"));
}

#[test]
fn failed_state_write_is_not_acknowledged_and_the_retry_applies() {
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("state");
    let cfg = LearnerConfig {
        state_dir: Some(state.clone()),
        ..LearnerConfig::default()
    };
    let expert = Expert::paper(&Scenario::Unique).unwrap();
    let demos: Vec<_> = expert
        .demonstrations(20, 3)
        .collect::<Result<_, _>>()
        .unwrap();
    let mut l = Learner::new(&cfg).unwrap();
    l.ingest(&frame(1, &demos[..10]), Encoding::Bincode)
        .unwrap();
    let model = l.model().unwrap();
    // The disk goes away: the write fails, the batch is refused and undone.
    std::fs::remove_dir_all(&state).unwrap();
    let e = l
        .ingest(&frame(2, &demos[10..]), Encoding::Bincode)
        .unwrap_err();
    assert_eq!(e.kind(), "io_error", "{e}");
    assert_eq!((l.version(), l.demonstrations()), (1, 10));
    assert_eq!(l.model().unwrap(), model);
    assert_eq!(l.counters.state_errors.load(Ordering::Relaxed), 1);
    // The disk is back: the retry is applied (not taken for a duplicate) and durable.
    std::fs::create_dir_all(&state).unwrap();
    let ack = l
        .ingest(&frame(2, &demos[10..]), Encoding::Bincode)
        .unwrap();
    assert!(!ack.duplicate);
    assert_eq!((ack.accepted, ack.version, ack.demonstrations), (10, 2, 20));
    let resumed = Learner::new(&cfg).unwrap();
    assert_eq!(resumed.model().unwrap(), l.model().unwrap());
}

#[test]
fn allocator_outlives_the_learner_and_catches_up() {
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().to_str().unwrap().to_string();
    let fleet = format!("outlive-{}", std::process::id());
    let (l_at, a_at) = (common::endpoint(), common::endpoint());
    let learner_args = ["-l", l_at.as_str(), "--state-dir", state.as_str()];
    let learner = Service::start("learner", &fleet, &learner_args);
    let allocator = Service::start("allocator", &fleet, &["-e", &l_at, "-l", &a_at]);
    let client = Client::connect(
        &ZenohConfig::loopback(vec![], vec![l_at.clone(), a_at.clone()]),
        &fleet,
    )
    .unwrap();
    let expert = Expert::paper(&Scenario::Equal).unwrap();
    let demos: Vec<_> = expert
        .demonstrations(60, 4)
        .collect::<Result<_, _>>()
        .unwrap();
    let submit = |seq: u64, d: &[muster::Demonstration]| {
        let t0 = Instant::now();
        loop {
            match client.submit_demos(d, Some("p"), Some(seq), Duration::from_secs(2)) {
                Ok(a) => return a,
                Err(e) if t0.elapsed() < Duration::from_secs(20) => {
                    let _ = e;
                    std::thread::sleep(Duration::from_millis(50))
                }
                Err(e) => panic!("{e}"),
            }
        }
    };
    let v1 = submit(1, &demos[..30]).version;
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    let req = muster::message::allocation::AllocateRequest::for_team(
        &expert.setup.draw_team(&mut rng),
        vec![15; 3],
    );
    let at_version = |v: u64| {
        let t0 = Instant::now();
        loop {
            match client.allocate(&req, Duration::from_secs(2)) {
                Ok(r) if r.model_version == Some(v) => return r,
                _ if t0.elapsed() < Duration::from_secs(20) => {
                    std::thread::sleep(Duration::from_millis(50))
                }
                other => panic!("never served version {v}: {other:?}"),
            }
        }
    };
    at_version(v1);
    // The learner dies: the allocator keeps serving the last model and says which.
    learner.sigkill();
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(at_version(v1).model_version, Some(v1));
    // The learner returns on the same state and learns more: the allocator catches up.
    let _learner = Service::start("learner", &fleet, &learner_args);
    let v2 = submit(2, &demos[30..]).version;
    assert_eq!(v2, v1 + 1, "the restarted learner resumed its version");
    at_version(v2);
    // A restarted allocator gets the latest model at once (it asks at start).
    drop(allocator);
    let _allocator = Service::start("allocator", &fleet, &["-e", &l_at, "-l", &a_at]);
    let t0 = Instant::now();
    let first = loop {
        // Timeouts while it starts are fine; its first answer must carry the latest model.
        match client.allocate(&req, Duration::from_secs(2)) {
            Err(e) if e.kind() == "timeout" && t0.elapsed() < Duration::from_secs(20) => {
                std::thread::sleep(Duration::from_millis(20))
            }
            other => break other,
        }
    };
    assert_eq!(first.unwrap().model_version, Some(v2));
}
