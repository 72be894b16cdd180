//! Demonstration batches (`muster/<fleet>/demos`), JSON or bincode: the typed decoder,
//! the per-item validating decoder (`decode_batch`) and the learner that ingests them.
//!
//! Input: a selector byte (bit 0: 0 = JSON, 1 = bincode) and the payload.
//!
//! Checks, beyond "no panic": every demonstration `decode_batch` accepts re-encodes and
//! validates again in both encodings; a batch the learner accepts yields a model that
//! passes `Model::validate` and survives JSON (the allocators refuse anything else).
#![no_main]

#[path = "common.rs"]
mod common;

use libfuzzer_sys::fuzz_target;
use muster::message::bus::{self, DemoBatch, Encoding, Kind};
use muster_services::service::learner::{Learner, LearnerConfig, LearnerRequest};
use muster::{Demonstration, Model};

fuzz_target!(|data: &[u8]| {
    let Some((_, enc, payload)) = common::split(data) else {
        return;
    };
    let _ = common::decode_round_trip::<DemoBatch>(Kind::Demos, payload, enc);

    let Ok(batch) = bus::decode_batch(payload, enc, common::LIMIT, 64) else {
        return;
    };
    assert!(batch.rejected.windows(2).all(|w| w[0].0 < w[1].0));
    for d in &batch.demos {
        let doc: muster::demo::DemonstrationDoc = d.clone().into();
        let text = serde_json::to_string(&doc).expect("a demonstration serializes");
        let again = Demonstration::from_json(&text)
            .unwrap_or_else(|e| panic!("valid demonstration fails to re-parse: {e}\n{text}"));
        assert_eq!(again.x(), d.x());
        assert_eq!(again.available(), d.available());
        assert_eq!(again.q().shape(), d.q().shape());
        let one = DemoBatch {
            protocol: None,
            producer: None,
            seq: None,
            demos: vec![doc],
        };
        let frame = bus::encode(Kind::Demos, &one, Encoding::Bincode);
        let b = bus::decode_batch(&frame, Encoding::Bincode, usize::MAX, 1).unwrap();
        assert_eq!((b.demos.len(), b.rejected.len()), (1, 0));
        assert_eq!(&b.demos[0], d);
    }

    // The learner, as the service runs it (in memory, no transports).
    let cfg = LearnerConfig {
        id: Some("fuzz".into()),
        ipc: false,
        ..LearnerConfig::default()
    };
    let mut learner = Learner::new(&cfg).expect("default learner");
    let ack = learner
        .ingest(payload, enc)
        .expect("a readable batch is acknowledged");
    assert_eq!(
        ack.accepted as usize + ack.rejected.len(),
        batch.demos.len() + batch.rejected.len()
    );
    if let Some(model) = learner.model() {
        model
            .validate()
            .unwrap_or_else(|e| panic!("the learner published an invalid model: {e}"));
        for e in [Encoding::Json, Encoding::Bincode] {
            let bytes = learner.model_bytes(LearnerRequest::Model, e).unwrap();
            let back: Model = bus::decode(Kind::Model, &bytes, e, usize::MAX)
                .unwrap_or_else(|err| panic!("the learner's {e:?} model does not decode: {err}"));
            back.validate()
                .unwrap_or_else(|err| panic!("the learner's {e:?} model is invalid: {err}"));
        }
    }
});
