//! Writes the seed corpus: a few valid messages of every kind in both encodings, each
//! prefixed with the selector byte its target expects. Not a fuzz target:
//! `cargo fuzz build -O seed_corpus && target/x86_64-unknown-linux-gnu/release/seed_corpus`
//! (from `fuzz/`; the directory defaults to `fuzz/corpus`).

use muster::message::bus::{self, DemoAck, DemoBatch, Encoding, Kind};
use muster::message::allocation::{self, AllocateRequest, ErrorReply};
use muster::{Demonstration, Model};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// The fuzzer's entry point is never called here; defined so that libFuzzer's objects,
/// which the coverage instrumentation pulls in, link.
#[no_mangle]
pub extern "C" fn LLVMFuzzerTestOneInput(_data: *const u8, _size: usize) -> i32 {
    0
}

fn write(dir: &Path, target: &str, name: &str, bytes: &[u8]) {
    let d = dir.join(target);
    std::fs::create_dir_all(&d).unwrap();
    std::fs::write(d.join(format!("seed-{name}")), bytes).unwrap();
}

/// Both encodings of `msg`, with selector bytes `extra` (JSON) and `extra | 1` (bincode).
fn both<T: Serialize>(dir: &Path, target: &str, name: &str, kind: Kind, msg: &T, extra: u8) {
    for (enc, tag, sel) in [
        (Encoding::Json, "json", extra & !1),
        (Encoding::Bincode, "bincode", extra | 1),
    ] {
        let mut bytes = vec![sel];
        bytes.extend(bus::encode(kind, msg, enc));
        write(dir, target, &format!("{name}-{tag}"), &bytes);
    }
}

fn demo(text: &str) -> Demonstration {
    Demonstration::from_json(text).unwrap()
}

fn main() {
    let dir: PathBuf = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("corpus"));
    let d1 = demo(r#"{"q": [[1, 2], [3, 4]], "x": [[1, 0], [2, 1]], "available": [3, 3]}"#);
    let d2 = demo(r#"{"q": [[0.5, 2]], "x": [[2], [0]]}"#);

    // Demonstration batches.
    let batch = DemoBatch {
        protocol: Some(1),
        producer: Some("p".into()),
        seq: Some(3),
        demos: vec![d1.clone().into(), d2.clone().into()],
    };
    both(&dir, "decode_demos", "batch", Kind::Demos, &batch, 0);
    let mixed = DemoBatch {
        protocol: None,
        producer: None,
        seq: None,
        demos: vec![
            d2.clone().into(),
            muster::demo::DemonstrationDoc {
                q: vec![vec![-1.0]],
                x: vec![vec![1]],
                available: None,
            },
        ],
    };
    both(&dir, "decode_demos", "mixed", Kind::Demos, &mixed, 0);

    // Allocation requests: self-contained, and relying on the model (selector bit 1).
    let full = AllocateRequest::from_json(
        r#"{"q": [[1, 2], [2, 0.5]], "available": [3, 2], "y_star": [[2, 5], [3, 1]], "weights": [[1, 1], [0.5, 2]], "task_size": [[0, 3], [1, 4]], "top_k": 2, "exact": true, "time_limit_ms": 10}"#,
    )
    .unwrap();
    both(
        &dir,
        "decode_allocate_request",
        "full",
        Kind::AllocateRequest,
        &full,
        0,
    );
    let with_model = AllocateRequest::from_json(
        r#"{"protocol": 1, "q": [[1, 2], [3, 0.5]], "available": [2, 2], "assign_all": true, "method": "no_inherent_diversity", "exact": false}"#,
    )
    .unwrap();
    both(
        &dir,
        "decode_allocate_request",
        "model",
        Kind::AllocateRequest,
        &with_model,
        2,
    );

    // Allocation replies.
    let reply = muster::serve::answer(&full, None, &Default::default()).unwrap();
    both(
        &dir,
        "decode_allocate_reply",
        "reply",
        Kind::AllocateReply,
        &reply,
        0,
    );

    // Models.
    let mut acc = muster::Accumulator::new();
    acc.add(&d1).unwrap();
    acc.add(&demo(r#"{"q": [[2, 1]], "x": [[1], [1]]}"#))
        .unwrap();
    let model = Model::from_statistics(&acc.statistics().unwrap(), Default::default(), 4)
        .with_names(
            Some(vec!["a".into(), "b".into()]),
            Some(vec!["speed".into(), "reach".into()]),
        )
        .unwrap();
    both(&dir, "decode_model", "model", Kind::Model, &model, 0);

    // Error replies and acknowledgements.
    let err = ErrorReply::from(&muster::Error::NoModel("none yet".into()));
    both(&dir, "decode_error_reply", "no_model", Kind::Error, &err, 0);
    let ack = DemoAck {
        accepted: 1,
        rejected: vec!["item 1: q[0][0] is negative (-1)".into()],
        version: 2,
        demonstrations: 3,
        duplicate: true,
    };
    both(&dir, "decode_ack", "ack", Kind::DemoAck, &ack, 0);

    // Single demonstrations (JSON text, no selector).
    for (name, text) in [
        (
            "plain",
            r#"{"q": [[10.0, 5.0], [5.0, 20.0]], "x": [[2, 1], [0, 3]]}"#,
        ),
        (
            "available",
            r#"{"q": [[1, 2], [3, 4]], "x": [[1, 0], [2, 1]], "available": [3, 3]}"#,
        ),
        ("over", r#"{"q": [[1]], "x": [[3]], "available": [2]}"#),
    ] {
        write(&dir, "demo_from_json", name, text.as_bytes());
    }

    // JSON Lines files (selector: buffer capacity - 1).
    let lines = "{\"q\": [[1, 2]], \"x\": [[1], [0]]}\n\n{\"q\": [[1]], \"x\": [[1]], \"bad\": 0}\r\n  {\"q\": [[0.5, 1], [2, 0]], \"x\": [[1, 1], [0, 2]], \"available\": [1, 3]}";
    let mut bytes = vec![7u8];
    bytes.extend_from_slice(lines.as_bytes());
    write(&dir, "json_lines", "three", &bytes);
    println!("seed corpus written to {}", dir.display());
}
