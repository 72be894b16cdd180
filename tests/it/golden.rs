//! Golden wire tests: a committed sample of every bus message in JSON and in bincode
//! (`tests/golden/<message>.json`, `.bin`), decoded and re-encoded byte for byte, and
//! compared with the value built here. A change of a message's fields, their order or their
//! encoding changes the bytes, and fails here until the samples are deliberately
//! regenerated (`MUSTER_BLESS=1 cargo test -p muster --test golden`) together with a bump
//! of `PROTOCOL_VERSION` where bincode peers would misread each other.
//!
//! Older JSON documents that must still be read are kept as samples too
//! (`tests/golden/v1/`, `tests/golden/v2/`): allocation requests of protocols 1 and 2, a
//! `muster.model/1` and a `muster.model/2` model.

use muster::allocate::Objective;
use muster::demo::DemonstrationDoc;
use muster::infer::{Formula, Method, WeightParams};
use muster::message::allocation::{AllocateReply, AllocateRequest, ErrorBody, ErrorReply};
use muster::message::bus::{self, DemoAck, DemoBatch, Encoding, Kind};
use muster::Model;
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::fmt::Debug;
use std::path::PathBuf;

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden")
}

fn demo_batch() -> DemoBatch {
    DemoBatch {
        protocol: Some(bus::PROTOCOL_VERSION),
        producer: Some("producer-1".into()),
        seq: Some(42),
        demos: vec![
            DemonstrationDoc {
                q: vec![vec![10.5, 5.25, 20.0], vec![5.0, 20.125, 10.0]],
                x: vec![vec![4, 2], vec![1, 5], vec![2, 1]],
                available: Some(vec![15, 15]),
            },
            DemonstrationDoc {
                q: vec![vec![1.0, 2.0, 3.0]],
                x: vec![vec![1], vec![0], vec![2]],
                available: None,
            },
        ],
    }
}

fn demo_ack() -> DemoAck {
    DemoAck {
        accepted: 1,
        rejected: vec!["item 1: q[0][0] is negative (-1)".into()],
        version: 7,
        demonstrations: 1001,
        duplicate: false,
    }
}

fn request() -> AllocateRequest {
    AllocateRequest {
        protocol: Some(bus::PROTOCOL_VERSION),
        q: vec![vec![10.5, 5.25, 20.0], vec![5.0, 20.125, 10.0]],
        available: vec![15, 15],
        assign_all: true,
        task_size: Some(vec![[1, 10], [0, 30], [2, 2]]),
        top_k: Some(2),
        method: Some(Method::NoInherentDiversity),
        exact: Some(false),
        time_limit_ms: Some(250),
        y_star: Some(vec![vec![100.0, 50.0, 75.5]; 3]),
        weights: Some(vec![vec![0.5, 0.25, 0.25]; 3]),
        formula: Some(Formula::Paper),
        objective: Some(Objective::TaskNorms),
    }
}

fn reply() -> AllocateReply {
    AllocateReply {
        x: vec![vec![4, 2], vec![1, 5], vec![2, 1]],
        objective: 12.5,
        lower_bound: 12.25,
        optimal: false,
        model_version: Some(9),
        traits_used: vec![0, 2],
        solve_micros: 1234,
    }
}

fn model() -> Model {
    Model {
        format: muster::model::MODEL_FORMAT.into(),
        tasks: 2,
        traits: 2,
        demonstrations: 1000,
        y_star: vec![vec![131.25, 70.5], vec![120.0, 99.75]],
        weights: vec![vec![0.625, 0.375], vec![0.5, 0.5]],
        cv_obs: vec![vec![Some(0.125), None], vec![Some(0.25), Some(0.5)]],
        cv_div: vec![Some(0.5), None],
        params: WeightParams::scaled(),
        version: 12,
        half_life: Some(5000.0),
        task_names: Some(vec!["search".into(), "carry".into()]),
        trait_names: Some(vec!["speed".into(), "payload".into()]),
        learner: Some("learner-1".into()),
        inverse: None,
        confidence: None,
    }
}

/// A model made by inverse optimisation: the fit is recorded with it.
fn model_inverse() -> Model {
    use muster::infer::inverse::{Fit, Mode, Scaling, Theta};
    Model {
        y_star: vec![vec![125.0, 70.5], vec![120.0, 110.25]],
        weights: vec![vec![1.5, 0.25], vec![0.125, 0.125]],
        inverse: Some(Fit {
            mode: Mode::Batch,
            theta: Theta {
                weights: vec![vec![0.75, 0.25], vec![0.5, 0.5]],
                shift: vec![vec![0.125, 0.0], vec![0.0, -0.25]],
            },
            scaling: Scaling {
                mean: vec![vec![131.25, 70.5], vec![120.0, 99.75]],
                spread: 0.25,
            },
            loss: 0.0009765625,
            loss_bound: 0.001953125,
            optimal_share: 1.0,
            demonstrations: 1000,
            passes: 42,
            oracle_calls: 43000,
            seconds: 1.5,
            history: Vec::new(),
        }),
        ..model()
    }
}

fn error_reply() -> ErrorReply {
    ErrorReply {
        error: ErrorBody {
            kind: "infeasible".into(),
            message: "the tasks need at least 3 agents but only 2 are available".into(),
        },
    }
}

/// Decode the committed samples, compare with `value`, and re-encode byte for byte.
fn check<T: Serialize + DeserializeOwned + PartialEq + Debug>(name: &str, kind: Kind, value: T) {
    let bless = std::env::var_os("MUSTER_BLESS").is_some();
    for (enc, ext) in [(Encoding::Json, "json"), (Encoding::Bincode, "bin")] {
        let path = dir().join(format!("{name}.{ext}"));
        let bytes = bus::encode(kind, &value, enc);
        if bless {
            std::fs::create_dir_all(dir()).unwrap();
            std::fs::write(&path, &bytes).unwrap();
        }
        let golden = std::fs::read(&path)
            .unwrap_or_else(|e| panic!("{}: {e} (regenerate with MUSTER_BLESS=1)", path.display()));
        let decoded: T = bus::decode(kind, &golden, enc, 1 << 20)
            .unwrap_or_else(|e| panic!("{}: does not decode: {e}", path.display()));
        assert_eq!(
            decoded,
            value,
            "{}: decodes to another value",
            path.display()
        );
        assert_eq!(
            bus::encode(kind, &decoded, enc),
            golden,
            "{}: re-encodes to other bytes (the layout changed)",
            path.display()
        );
    }
}

#[test]
fn demo_batch_is_golden() {
    check("demo_batch", Kind::Demos, demo_batch());
}

#[test]
fn demo_ack_is_golden() {
    check("demo_ack", Kind::DemoAck, demo_ack());
}

#[test]
fn allocate_request_is_golden() {
    check("allocate_request", Kind::AllocateRequest, request());
}

#[test]
fn allocate_reply_is_golden() {
    check("allocate_reply", Kind::AllocateReply, reply());
}

#[test]
fn model_is_golden() {
    check("model", Kind::Model, model());
}

#[test]
fn inverse_model_is_golden() {
    check("model_inverse", Kind::Model, model_inverse());
    model_inverse().validate().unwrap();
}

/// The model of [`model`] with its confidence.
fn model_confidence() -> Model {
    use muster::infer::confidence::{IntervalMethod, Intervals};
    let m = model();
    let c = Intervals {
        method: IntervalMethod::PoissonBootstrap,
        level: 0.9,
        replicates: 200,
        weights_lo: vec![vec![0.25, 0.125], vec![0.5, 0.0]],
        weights_hi: vec![vec![0.75, 0.5], vec![1.0, 0.25]],
        y_star_lo: vec![vec![120.0, 60.0], vec![100.0, 90.5]],
        y_star_hi: vec![vec![130.5, 80.0], vec![140.0, 120.0]],
        order_probability: vec![0.875, 0.5],
    };
    m.with_confidence(c).unwrap()
}

/// A `muster.model/4` document (a model with its confidence) is read and written byte for
/// byte; the model's bus messages leave the confidence out, so they are the
/// `muster.model/3` samples' bytes, and older readers are not affected.
#[test]
fn model_document_with_confidence_is_golden() {
    let m = model_confidence();
    let path = dir().join("model_confidence.json");
    if std::env::var_os("MUSTER_BLESS").is_some() {
        std::fs::write(&path, m.to_json_pretty()).unwrap();
    }
    let golden = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("{}: {e} (regenerate with MUSTER_BLESS=1)", path.display()));
    assert!(golden.contains("\"format\": \"muster.model/4\""));
    let back = Model::from_json(&golden).unwrap();
    assert_eq!(back, m);
    assert_eq!(back.to_json_pretty(), golden, "the layout changed");
    for enc in [Encoding::Json, Encoding::Bincode] {
        assert_eq!(
            bus::encode(Kind::Model, &m, enc),
            bus::encode(Kind::Model, &model(), enc)
        );
    }
    // Without a confidence the document is the muster.model/3 one.
    let mut plain = m.clone();
    plain.confidence = None;
    assert_eq!(plain.to_json_pretty(), model().to_json_pretty());
    // Refused: a confidence in an older format, of another shape, or out of range.
    let v3 = golden.replace("muster.model/4", "muster.model/3");
    assert!(Model::from_json(&v3)
        .unwrap_err()
        .to_string()
        .contains("muster.model/4"));
    for (from, to) in [
        ("0.875", "1.5"),
        ("\"level\": 0.9", "\"level\": 1.0"),
        ("\"replicates\": 200", "\"replicates\": 1"),
        ("\"method\": \"poisson_bootstrap\"", "\"method\": \"guess\""),
    ] {
        let bad = golden.replacen(from, to, 1);
        assert_ne!(bad, golden, "{from}");
        assert!(Model::from_json(&bad).is_err(), "{to}");
    }
    let mut narrow = m.confidence.clone().unwrap();
    narrow.weights_hi[1].pop();
    assert!(model().with_confidence(narrow).is_err());
    let mut crossed = m.confidence.clone().unwrap();
    crossed.y_star_lo[0][0] = 200.0;
    assert!(model().with_confidence(crossed).is_err());
}

fn suggest_request() -> muster::message::suggest::SuggestRequest {
    use muster::message::suggest::{SuggestRequest, TeamDoc};
    SuggestRequest {
        protocol: Some(bus::PROTOCOL_VERSION),
        teams: vec![
            TeamDoc {
                q: vec![vec![10.5, 5.25], vec![5.0, 20.125]],
                available: vec![3, 4],
            },
            TeamDoc {
                q: vec![vec![1.0, 2.0]],
                available: vec![7],
            },
        ],
        models: Some(20),
        top: None,
    }
}

fn suggest_reply() -> muster::message::suggest::SuggestReply {
    use muster::message::suggest::{SuggestReply, SuggestionDoc};
    SuggestReply {
        suggestions: vec![
            SuggestionDoc {
                team: 1,
                disagreement: 0.25,
                distinct: 3,
            },
            SuggestionDoc {
                team: 0,
                disagreement: 0.0,
                distinct: 1,
            },
        ],
        version: 12,
        demonstrations: 1000,
    }
}

#[test]
fn suggest_messages_are_golden() {
    check("suggest_request", Kind::SuggestRequest, suggest_request());
    check("suggest_reply", Kind::SuggestReply, suggest_reply());
}

#[test]
fn error_reply_is_golden() {
    check("error_reply", Kind::Error, error_reply());
}

/// The bincode header carries this build's protocol version: a sample of another version
/// is refused with both versions named, never misread.
#[test]
fn bincode_header_names_the_version() {
    let golden = std::fs::read(dir().join("allocate_request.bin")).unwrap();
    assert_eq!(&golden[..4], b"MSTR");
    assert_eq!(
        u16::from_le_bytes([golden[4], golden[5]]),
        bus::PROTOCOL_VERSION
    );
    assert_eq!(golden[6], Kind::AllocateRequest as u8);
    let mut other = golden.clone();
    other[4] = other[4].wrapping_add(1);
    let e =
        bus::decode::<AllocateRequest>(Kind::AllocateRequest, &other, Encoding::Bincode, 1 << 20)
            .unwrap_err();
    assert_eq!(e.kind(), "protocol_mismatch", "{e}");
}

/// Protocol-2 JSON documents still decode: a request, and a `muster.model/2` model (a
/// CV-formula model, no `inverse` field).
#[test]
fn protocol_2_json_still_reads() {
    let text = std::fs::read(dir().join("v2/allocate_request.json")).unwrap();
    let r: AllocateRequest =
        bus::decode(Kind::AllocateRequest, &text, Encoding::Json, 1 << 20).unwrap();
    assert_eq!(r.protocol, Some(2));
    muster::message::bus::check_protocol(r.protocol).unwrap();
    let text = std::fs::read_to_string(dir().join("v2/model.json")).unwrap();
    let m = Model::from_json(&text).unwrap();
    assert_eq!(m.format, muster::model::MODEL_FORMAT_V2);
    assert_eq!(m.kind(), muster::model::ModelKind::CvFormula);
    assert_eq!(m.weights, model().weights);
}

/// Protocol-1 JSON documents still decode: an allocation request without `formula` and
/// `objective`, and a `muster.model/1` model (paper formula, no normalisation).
#[test]
fn protocol_1_json_still_reads() {
    let text = std::fs::read(dir().join("v1/allocate_request.json")).unwrap();
    let r: AllocateRequest =
        bus::decode(Kind::AllocateRequest, &text, Encoding::Json, 1 << 20).unwrap();
    assert_eq!(r.protocol, Some(1));
    assert_eq!((r.formula, r.objective), (None, None));
    muster::message::bus::check_protocol(r.protocol).unwrap();
    let text = std::fs::read_to_string(dir().join("v1/model.json")).unwrap();
    let m = Model::from_json(&text).unwrap();
    assert_eq!(m.format, muster::model::MODEL_FORMAT_V1);
    assert_eq!(m.params, WeightParams::paper());
}

/// A status report (JSON only, `muster::message::status`): the committed samples decode to these
/// values and re-encode byte for byte.
fn check_status(name: &str, value: &muster::message::status::Status) {
    let path = dir().join(format!("{name}.json"));
    if std::env::var_os("MUSTER_BLESS").is_some() {
        std::fs::write(&path, value.to_json()).unwrap();
    }
    let golden = std::fs::read(&path)
        .unwrap_or_else(|e| panic!("{}: {e} (regenerate with MUSTER_BLESS=1)", path.display()));
    let decoded = muster::message::status::Status::from_json(&golden).unwrap();
    assert_eq!(
        &decoded,
        value,
        "{}: decodes to another value",
        path.display()
    );
    assert_eq!(
        decoded.to_json(),
        golden,
        "{}: the layout changed",
        path.display()
    );
}

#[test]
fn status_reports_are_golden() {
    use muster::message::status::*;
    let base = Status {
        format: STATUS_FORMAT.into(),
        role: "allocator".into(),
        id: "allocator-a".into(),
        seq: 12,
        uptime_ms: 12_004,
        interval_ms: 1000,
        published_ms: 1_797_000_000_000,
        model_version: Some(7),
        learner: None,
        allocator: None,
    };
    let allocator = Status {
        allocator: Some(AllocatorReport {
            served: 40,
            errors: 2,
            errors_by_kind: [
                ("invalid_input".to_string(), 1),
                ("no_model".to_string(), 1),
            ]
            .into(),
            updates_applied: 7,
            updates_ignored: 1,
            window: Window {
                ms: 1001,
                served: 4,
                errors: 1,
                solve_us: Some(Percentiles {
                    p50: 40,
                    p90: 95,
                    p99: 95,
                    max: 95,
                }),
                service_us: Some(Percentiles {
                    p50: 52,
                    p90: 110,
                    p99: 130,
                    max: 130,
                }),
                updates: 3,
                updates_local: 2,
                apply_us: Some(Percentiles {
                    p50: 14,
                    p90: 30,
                    p99: 61,
                    max: 61,
                }),
            },
            recent: vec![RecentAllocation::of(
                &reply(),
                muster::allocate::Objective::TaskNorms,
                muster::Method::Preference,
                1_796_999_999_500,
            )],
        }),
        ..base.clone()
    };
    check_status("status_allocator", &allocator);
    let learner = Status {
        role: "learner".into(),
        id: "learner-1".into(),
        learner: Some(LearnerReport {
            demonstrations: 1200,
            batches: 12,
            accepted: 1200,
            rejected: 3,
            bad_messages: 1,
            state_errors: 0,
            inverse_errors: 0,
        }),
        ..base
    };
    check_status("status_learner", &learner);
}
