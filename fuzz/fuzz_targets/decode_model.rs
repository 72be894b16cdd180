//! Models / weight updates (`muster/<fleet>/model`), JSON or bincode, as an allocator
//! receives them: decode, `Model::validate`, `Allocator::apply_bytes`, and for a model that
//! validates the weights under every method and one small allocation with each.
//!
//! Input: a selector byte (bit 0: 0 = JSON, 1 = bincode) and the payload. Checks, beyond
//! "no panic": a valid model survives JSON (as the learner publishes it to Python clients)
//! and still validates; `weights_for` has the model's shape; the allocator applies exactly
//! the models that validate.
#![no_main]

#[path = "common.rs"]
mod common;

use libfuzzer_sys::fuzz_target;
use muster::message::bus::{Encoding, Kind};
use muster_services::service::allocator::{Allocator, AllocatorConfig};
use muster::message::allocation::{self, AllocateRequest};
use muster::{Method, Model};

fuzz_target!(|data: &[u8]| {
    let Some((_, enc, payload)) = common::split(data) else {
        return;
    };
    if enc == Encoding::Json {
        if let Ok(text) = std::str::from_utf8(payload) {
            let _ = Model::from_json(text);
        }
    }
    let decoded = common::decode_round_trip::<Model>(Kind::Model, payload, enc);

    let cfg = AllocatorConfig {
        id: Some("fuzz".into()),
        ipc: false,
        ..AllocatorConfig::default()
    };
    let allocator = Allocator::new(&cfg).unwrap();
    let applied = allocator.apply_bytes(payload, enc);

    let Some(model) = decoded else {
        assert!(applied.is_err());
        return;
    };
    let valid = model.validate();
    assert_eq!(valid.is_ok(), applied.is_ok(), "apply_bytes vs validate");
    if valid.is_err() {
        return;
    }
    let again = common::json_again(Kind::Model, &model).expect("a valid model survives JSON");
    again
        .validate()
        .unwrap_or_else(|e| panic!("a valid model is invalid after JSON: {e}"));

    let (m_n, u_n) = (model.tasks, model.traits);
    for method in [
        Method::Preference,
        Method::NoPreference,
        Method::NoInherentDiversity,
    ] {
        let w = model.weights_for(method);
        assert_eq!(w.len(), m_n);
        assert!(w.iter().all(|r| r.len() == u_n));
        if m_n > 4 || u_n > 4 {
            continue;
        }
        // One species with every trait 1, two agents: validation and a tiny solve.
        let req = AllocateRequest {
            method: Some(method),
            time_limit_ms: Some(10),
            ..AllocateRequest::for_team(
                &muster::matrix::from_rows("q", &[vec![1.0; u_n]]).unwrap(),
                vec![2],
            )
        };
        let _ = muster::serve::answer(&req, Some(&model), &Default::default());
    }
});
