//! Learner and allocator as separate processes over real iceoryx2 shared memory:
//! demonstrations in, weight versions out, allocations served with the right version;
//! garbage frames are dropped; a SIGKILLed service's stale resources are cleaned up by
//! the next start.

use muster::message::allocation::AllocateRequest;
use muster_paper::sim::{Expert, Scenario};
use muster_services::transport::ipc::IpcClient;
use std::time::{Duration, Instant};
use zenoh::Wait;

use crate::services as common;
use common::Service;

fn request(expert: &Expert) -> AllocateRequest {
    let mut rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(5);
    AllocateRequest::for_team(
        &expert.setup.draw_team(&mut rng),
        expert.setup.available.clone(),
    )
}

/// A bincode answer frame decoded as `kind`.
fn decoded<T: serde::de::DeserializeOwned>(kind: muster::message::bus::Kind, answer: &[u8]) -> T {
    muster::message::bus::decode(
        kind,
        answer,
        muster::message::bus::Encoding::Bincode,
        1 << 20,
    )
    .unwrap()
}

/// Fixed-layout frames of `demos` (paper-size, S = 4) that the learner must refuse whole:
/// truncated by 8 bytes, layout version 9, and a NaN in the last demonstration's Q.
fn bad_layout_frames(demos: &[muster::Demonstration]) -> Vec<Vec<u8>> {
    use muster::message::layout::{encode_demo_batch, Origin};
    let mut batch = muster::demo::Batch::new(demos[0].tasks(), demos[0].traits());
    for d in demos {
        batch.push(d).unwrap();
    }
    let good = encode_demo_batch(Origin::default(), &batch);
    let truncated = good[..good.len() - 8].to_vec();
    let mut version = good.clone();
    version[4..6].copy_from_slice(&9u16.to_ne_bytes());
    // Q of the last demonstration ends where X starts: X is M × rows u32 values.
    let (m_n, rows) = (demos[0].tasks(), 4 * demos.len());
    let x_at = good.len() - (4 * m_n * rows).div_ceil(8) * 8;
    let mut nan = good.clone();
    nan[x_at - 8..x_at].copy_from_slice(&f64::NAN.to_ne_bytes());
    assert!(muster::message::layout::BatchView::parse(&nan).is_err());
    vec![truncated, version, nan]
}

/// Publish bad weight updates of `m` (with a higher version, so that only their badness
/// keeps them out) on the fleet's weights service and wake the allocator.
fn bad_weight_updates(fleet: &str, m: &muster::Model) {
    use muster_services::transport::ipc;
    let keys = muster::message::bus::Keys::new(fleet).unwrap();
    let node = ipc::node("muster-test-forger").unwrap();
    let publisher = ipc::weights_service(&node, &keys)
        .unwrap()
        .publisher_builder()
        .initial_max_slice_len(1 << 12)
        .allocation_strategy(iceoryx2::prelude::AllocationStrategy::PowerOfTwo)
        .create()
        .unwrap();
    let wake = ipc::notifier(&node, &ipc::allocator_event(&keys)).unwrap();
    let newer = muster::Model {
        version: m.version + 100,
        ..m.clone()
    };
    let good = muster::message::layout::weights::encode_weights(&newer, 1).unwrap();
    assert!(muster::message::layout::weights::WeightsView::parse(&good)
        .and_then(|v| v.to_model())
        .is_ok());
    let mut version = good.clone();
    version[4..6].copy_from_slice(&9u16.to_ne_bytes());
    let mut nan = good.clone();
    let w_at = muster::message::layout::weights::WEIGHTS_HEADER + 8 * m.tasks * m.traits; // the first weight
    nan[w_at..w_at + 8].copy_from_slice(&f64::NAN.to_ne_bytes());
    for f in [
        b"garbage".to_vec(),
        good[..good.len() - 8].to_vec(),
        version,
        nan,
    ] {
        ipc::send(&publisher, &f).unwrap();
        wake.notify().unwrap();
    }
    std::thread::sleep(Duration::from_millis(200));
}

/// Publish batches until the learner's weight updates show `total` demonstrations.
fn feed(c: &IpcClient, demos: &[muster::Demonstration], total: u64) -> muster::Model {
    let t0 = Instant::now();
    let mut sent = false;
    let mut last = None;
    loop {
        if !sent {
            for chunk in demos.chunks(50) {
                c.publish_demos(chunk).unwrap();
                std::thread::sleep(Duration::from_millis(5));
            }
            sent = true;
        }
        if let Some(m) = c.latest_model().unwrap() {
            if m.demonstrations >= total {
                return m;
            }
            last = Some(m.demonstrations);
        }
        if t0.elapsed() > Duration::from_secs(3)
            && last.is_none_or(|n| n < total)
            && t0.elapsed() < Duration::from_secs(4)
        {
            // The very first samples may be published before the learner's subscriber
            // is connected (best effort): publish again once.
            sent = false;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "learner never reached {total} (last {last:?})"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn learner_and_allocator_over_shared_memory() {
    let fleet = format!("ipc-{}", std::process::id());
    let learner = Service::start("learner", &fleet, &["-l", &common::endpoint()]);
    let allocator_at = common::endpoint();
    let _allocator = Service::start("allocator", &fleet, &["-l", &allocator_at]);
    // The allocator's status reports, over zenoh (it has no zenoh link to the learner:
    // every weight update reaches it over shared memory).
    let z = muster_services::transport::net::ZenohConfig::loopback(vec![], vec![allocator_at])
        .open()
        .unwrap();
    let keys = muster::message::bus::Keys::new(&fleet).unwrap();
    let reports = z
        .declare_subscriber(keys.status("allocator", "*"))
        .wait()
        .unwrap();
    let c = IpcClient::connect(&fleet).unwrap();
    let t0 = Instant::now();
    while !c.has_allocator() {
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "allocator did not come up"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(300)); // let the learner's subscriber connect
    let expert = Expert::paper(&Scenario::Unique).unwrap();
    let demos: Vec<_> = expert
        .demonstrations(200, 4)
        .collect::<Result<_, _>>()
        .unwrap();
    let m = feed(&c, &demos, 200);
    assert!(m.version >= 1);
    // Garbage frames are dropped; the learner keeps its state.
    c.publish_frame(b"garbage").unwrap();
    c.publish_frame(b"MSTR\x03\x00\x01\xff").unwrap();
    // So are bad fixed-layout frames, whole: truncated, of another layout version, with a
    // NaN in the last demonstration; then a good batch counts exactly its own.
    for f in bad_layout_frames(&demos[..10]) {
        c.publish_frame(&f).unwrap();
    }
    let m = feed(&c, &demos[..10], 210);
    assert_eq!(m.demonstrations, 210, "nothing of the bad frames applied");
    let req = request(&expert);
    let t0 = Instant::now();
    let reply = loop {
        match c.allocate(&req, Duration::from_secs(5)) {
            Ok(r) if r.model_version >= Some(m.version) => break r,
            other => {
                assert!(t0.elapsed() < Duration::from_secs(20), "{other:?}");
                std::thread::sleep(Duration::from_millis(20));
            }
        }
    };
    assert!(reply.optimal);
    // The allocator timed the updates it applied from shared memory, from their
    // publication by the learner (the same host's clock) to their use.
    let t0 = Instant::now();
    let window = loop {
        let left = Duration::from_secs(10).saturating_sub(t0.elapsed());
        let sample = reports
            .recv_timeout(left)
            .unwrap()
            .expect("a status report");
        let st = muster::message::status::Status::from_json(&sample.payload().to_bytes()).unwrap();
        let w = st.allocator.unwrap().window;
        if w.updates_local > 0 {
            break w;
        }
    };
    assert_eq!(window.updates, window.updates_local, "{window:?}");
    let apply = window.apply_us.expect("applied updates are timed");
    assert!(
        apply.p50 <= apply.max && apply.max < 10_000_000,
        "{apply:?}"
    );
    // Bad weight updates on the weights service (garbage, truncated, another layout
    // version, a NaN weight) are refused: the allocator keeps serving its model.
    bad_weight_updates(&fleet, &m);
    let again = c.allocate(&req, Duration::from_secs(5)).unwrap();
    assert_eq!(again.model_version, reply.model_version);
    assert_eq!(again.x, reply.x);
    // Malformed request frames get an error reply over shared memory too.
    let answer = c
        .request_frame(b"not a frame", Duration::from_secs(5))
        .unwrap();
    let e: muster::message::allocation::ErrorReply =
        decoded(muster::message::bus::Kind::Error, &answer);
    assert_eq!(e.error.kind, "parse_error");
    // The allocate round trip above went in the fixed layout (muster::message::layout::allocate);
    // bad frames of it (truncated, another layout version, a code out of range) get an
    // `invalid_input` error reply naming the problem, a bincode request is still served
    // in bincode, and a good layout request after them is answered as before.
    use muster::message::layout::allocate::{encode_request, parse_reply};
    let good = encode_request(&req).unwrap();
    let mut version = good.clone();
    version[4] = 9;
    let mut method = good.clone();
    method[20] = 7;
    for (bad, says) in [
        (good[..good.len() - 4].to_vec(), "its header says"),
        (version, "layout version 9"),
        (method, "method code 7"),
    ] {
        let answer = c.request_frame(&bad, Duration::from_secs(5)).unwrap();
        let e: muster::message::allocation::ErrorReply =
            decoded(muster::message::bus::Kind::Error, &answer);
        assert_eq!(e.error.kind, "invalid_input", "{e:?}");
        assert!(e.error.message.contains(says), "{e:?}");
    }
    let bincode = muster::message::bus::encode(
        muster::message::bus::Kind::AllocateRequest,
        &req,
        muster::message::bus::Encoding::Bincode,
    );
    let answer = c.request_frame(&bincode, Duration::from_secs(5)).unwrap();
    let r: muster::message::allocation::AllocateReply =
        decoded(muster::message::bus::Kind::AllocateReply, &answer);
    assert_eq!(r.x, reply.x);
    let answer = c.request_frame(&good, Duration::from_secs(5)).unwrap();
    assert_eq!(parse_reply(&answer).unwrap().x, reply.x);

    // SIGKILL the learner: its resources stay behind until the next start cleans them.
    learner.sigkill();
    let _learner2 = Service::start("learner", &fleet, &["-l", &common::endpoint()]);
    let more: Vec<_> = expert
        .demonstrations(30, 5)
        .collect::<Result<_, _>>()
        .unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let m2 = feed(&c, &more, 30);
    assert!(m2.demonstrations >= 30);
    assert_ne!(
        m2.learner, m.learner,
        "the update must come from the restarted learner"
    );
}

/// Dead iceoryx2 nodes named `name` (left behind by a SIGKILL).
fn dead_nodes(name: &str) -> usize {
    use iceoryx2::node::NodeView;
    use iceoryx2::prelude::*;
    let mut n = 0;
    Node::<ipc::Service>::list(iceoryx2::config::Config::global_config(), |state| {
        if let NodeState::Dead(view) = state {
            if view
                .details()
                .as_ref()
                .is_some_and(|d| d.name().as_str() == name)
            {
                n += 1;
            }
        }
        CallbackProgression::Continue
    })
    .unwrap();
    n
}

#[test]
fn acknowledged_submission_and_allocator_restart_over_shared_memory() {
    let fleet = format!("ipcack-{}", std::process::id());
    let state = tempfile::tempdir().unwrap();
    let _learner = Service::start(
        "learner",
        &fleet,
        &[
            "-l",
            &common::endpoint(),
            "--state-dir",
            state.path().to_str().unwrap(),
        ],
    );
    let allocator = Service::start("allocator", &fleet, &["-l", &common::endpoint()]);
    let c = IpcClient::connect(&fleet).unwrap();
    let t0 = Instant::now();
    while !(c.has_learner() && c.has_allocator()) {
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "services did not come up"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let expert = Expert::paper(&Scenario::Unique).unwrap();
    let demos: Vec<_> = expert
        .demonstrations(40, 6)
        .collect::<Result<_, _>>()
        .unwrap();
    // Acknowledged once applied; a retry of the same (producer, seq) is not applied twice.
    let t = Duration::from_secs(10);
    let p1 = |seq| muster::message::layout::Origin { producer: 1, seq };
    let ack = c.submit_demos(&demos[..20], p1(1), t).unwrap();
    assert_eq!(
        (ack.accepted, ack.demonstrations, ack.duplicate),
        (20, 20, false)
    );
    let dup = c.submit_demos(&demos[..20], p1(1), t).unwrap();
    assert!(dup.duplicate && dup.accepted == 0 && dup.demonstrations == 20);
    // Bad fixed-layout frames are refused whole, with the learner's error.
    let why = [
        "its header says",
        "version 9 is not supported",
        "not a finite value",
    ];
    for (f, why) in bad_layout_frames(&demos[20..]).into_iter().zip(why) {
        let answer = c.submit_frame(&f, t).unwrap();
        let e: muster::message::allocation::ErrorReply =
            decoded(muster::message::bus::Kind::Error, &answer);
        assert_eq!(e.error.kind, "invalid_input", "{}", e.error.message);
        assert!(e.error.message.contains(why), "{}", e.error.message);
    }
    // On the bincode path, a bad demonstration is rejected in the acknowledgement, the
    // rest kept.
    let mut bad = muster::message::bus::DemoBatch::new(&demos[20..], Some("p"), Some(2));
    bad.demos[0].q[0][0] = -1.0;
    let frame = muster::message::bus::encode(
        muster::message::bus::Kind::Demos,
        &bad,
        muster::message::bus::Encoding::Bincode,
    );
    let answer = c.submit_frame(&frame, t).unwrap();
    let ack: muster::message::bus::DemoAck = decoded(muster::message::bus::Kind::DemoAck, &answer);
    assert_eq!(
        (ack.accepted, ack.rejected.len(), ack.demonstrations),
        (19, 1, 39)
    );
    // Garbage gets an error answer, and changes nothing.
    let answer = c.submit_frame(b"\x00garbage", t).unwrap();
    let e: muster::message::allocation::ErrorReply =
        decoded(muster::message::bus::Kind::Error, &answer);
    assert_eq!(e.error.kind, "parse_error");
    let version = ack.version;

    // SIGKILL the allocator: its node stays behind, dead, until the next start cleans it
    // up; the restarted allocator serves the latest model at once (weights history).
    allocator.sigkill();
    assert!(dead_nodes("muster-allocator") >= 1, "a dead node is left");
    let _allocator2 = Service::start("allocator", &fleet, &["-l", &common::endpoint()]);
    let req = request(&expert);
    let t0 = Instant::now();
    let reply = loop {
        match c.allocate(&req, Duration::from_secs(2)) {
            Ok(r) => break r,
            Err(e) => {
                assert!(t0.elapsed() < Duration::from_secs(30), "{e}");
                std::thread::sleep(Duration::from_millis(50));
            }
        }
    };
    assert_eq!(reply.model_version, Some(version));
    assert_eq!(
        dead_nodes("muster-allocator"),
        0,
        "stale resources cleaned up"
    );
}
