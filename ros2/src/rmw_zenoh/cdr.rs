//! The payload rmw_zenoh sends: a value in plain CDR (XCDR version 1, what Fast CDR writes
//! for ROS 2), after a 4-byte encapsulation header.
//!
//! Conventions:
//! * header `00 01 00 00` (CDR, little endian, no options) on everything [`encode`] writes;
//! * the body is the struct's fields in declaration order (serde's field order, which the
//!   `interfaces` types keep equal to the IDL's), each aligned to its own size (1, 4 or 8)
//!   counted from the end of the header, padding written as zeros; a `bool` is one byte; a
//!   `string` a `u32` length counting its terminating NUL, the bytes and the NUL; a sequence
//!   a `u32` element count then the elements. The body is written by `cdr-encoding` (the
//!   serde CDR of RustDDS / ros2-client);
//! * [`decode`] accepts the header `00 01` (little endian) and `00 00` (big endian) with any
//!   options bytes, refuses input shorter than the header, other representations
//!   (XCDR2, parameter lists) and a body that ends before the value does; it ignores what
//!   follows the value (alignment padding that may close a CDR stream, or the few bytes
//!   past the data that rmw_fastrtps' `rmw_serialize` — rclpy's `serialize_message` —
//!   reports), and it does not check that padding bytes are zero (Fast CDR leaves them
//!   uninitialised).
//!
//! The tests compare [`encode`] with bytes rclpy serialised (`golden.rs`).

use byteorder::{BigEndian, LittleEndian};
use serde::de::DeserializeOwned;
use serde::Serialize;

/// The encapsulation header [`encode`] writes: plain CDR, little endian.
pub const HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// What [`decode`] (or [`try_encode`]) refused.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CdrError {
    /// Fewer bytes than the 4-byte encapsulation header.
    #[error("a CDR payload of {0} bytes, shorter than its 4-byte header")]
    TooShort(usize),
    /// A representation other than plain CDR (`00 00` big endian, `00 01` little endian).
    #[error("CDR representation {0:02x} {1:02x} is not plain CDR (00 00 or 00 01)")]
    BadHeader(u8, u8),
    /// The body does not hold a value of the type (too short, a bool not 0 or 1, a string
    /// not UTF-8), or the value has no CDR form.
    #[error("CDR body: {0}")]
    Body(#[from] cdr_encoding::Error),
}

/// `value` as a CDR payload: [`HEADER`] then the body.
///
/// # Panics
/// If the type has no CDR form (maps, sequences of unknown length), which never holds for
/// the `interfaces` types; see [`try_encode`].
pub fn encode<T: Serialize>(value: &T) -> Vec<u8> {
    try_encode(value).expect("a type with a CDR form")
}

/// `value` as a CDR payload, or why it has none.
pub fn try_encode<T: Serialize>(value: &T) -> Result<Vec<u8>, CdrError> {
    let body = cdr_encoding::to_vec::<T, LittleEndian>(value)?;
    let mut out = Vec::with_capacity(HEADER.len() + body.len());
    out.extend_from_slice(&HEADER);
    out.extend_from_slice(&body);
    Ok(out)
}

/// The value a CDR payload holds (see the module's conventions for what is refused).
pub fn decode<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, CdrError> {
    if bytes.len() < HEADER.len() {
        return Err(CdrError::TooShort(bytes.len()));
    }
    let body = &bytes[HEADER.len()..];
    let (value, _consumed) = match (bytes[0], bytes[1]) {
        (0x00, 0x01) => cdr_encoding::from_bytes::<T, LittleEndian>(body)?,
        (0x00, 0x00) => cdr_encoding::from_bytes::<T, BigEndian>(body)?,
        (a, b) => return Err(CdrError::BadHeader(a, b)),
    };
    Ok(value)
}

#[cfg(test)]
mod tests {
    use super::super::golden;
    use super::*;
    use crate::interfaces::{
        AllocateRequest, AllocateResponse, Demonstration, Model, SubmitDemonstrationsRequest, Team,
    };

    fn names(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    /// The values golden.rs's script gave rclpy.
    fn allocate_request() -> AllocateRequest {
        AllocateRequest {
            team: Team {
                species: 2,
                traits: 3,
                q: vec![1.0, 0.5, 0.0, 0.25, 2.0, 1.5],
                available: vec![3, 2],
                species_names: names(&["drone", "rover"]),
                trait_names: names(&["speed", "payload", "range"]),
            },
            assign_all: true,
            task_size: vec![1, 3, 0, 2],
            top_k: 0,
            method: "no_preference".into(),
            formula: String::new(),
            objective: "squared".into(),
            heuristic: false,
            time_limit_ms: 1500,
            tasks: 2,
            y_star: vec![1.0, 2.0, 0.5, 0.0, 1.25, 3.0],
            weights: vec![],
        }
    }

    fn allocate_response() -> AllocateResponse {
        AllocateResponse {
            ok: true,
            error_kind: String::new(),
            error_message: String::new(),
            tasks: 2,
            species: 2,
            x: vec![1, 1, 2, 1],
            objective: 0.125,
            lower_bound: 0.0625,
            optimal: false,
            gap: 0.5,
            has_model_version: true,
            model_version: 7,
            traits_used: vec![0, 1, 2],
            served_by: "allocator-a".into(),
            solve_micros: 1234,
        }
    }

    fn model() -> Model {
        Model {
            version: 7,
            demonstrations: 12,
            kind: "cv_formula".into(),
            formula: "scaled".into(),
            tasks: 2,
            traits: 3,
            weights: vec![0.5, 1.0, 1.5, 2.0, 2.5, 3.0],
            y_star: vec![1.0, 2.0, 0.5, 0.0, 1.25, 3.0],
            task_names: names(&["survey", "deliver"]),
            trait_names: names(&["speed", "payload", "range"]),
            learner: "learner-1".into(),
            document_json: "{\"schema\":\"muster.model/3\"}".into(),
        }
    }

    fn submit_demonstrations_request() -> SubmitDemonstrationsRequest {
        SubmitDemonstrationsRequest {
            producer: "p".into(),
            seq: 3,
            demonstrations: vec![
                Demonstration {
                    tasks: 1,
                    species: 2,
                    traits: 1,
                    x: vec![1, 2],
                    q: vec![0.5, 1.5],
                    available: vec![],
                },
                Demonstration {
                    tasks: 1,
                    species: 1,
                    traits: 2,
                    x: vec![4],
                    q: vec![2.0, 0.25],
                    available: vec![4],
                },
            ],
        }
    }

    fn check<T>(value: T, canonical: &[u8], raw: &[u8])
    where
        T: Serialize + DeserializeOwned + PartialEq + std::fmt::Debug,
    {
        assert_eq!(encode(&value), canonical, "{value:?}");
        assert_eq!(decode::<T>(canonical).unwrap(), value);
        assert_eq!(decode::<T>(raw).unwrap(), value, "rclpy's own bytes");
    }

    #[test]
    fn encodes_as_rclpy_does_and_decodes_rclpys_bytes() {
        check(
            allocate_request(),
            golden::ALLOCATE_REQUEST,
            golden::ALLOCATE_REQUEST_RAW,
        );
        check(
            allocate_response(),
            golden::ALLOCATE_RESPONSE,
            golden::ALLOCATE_RESPONSE_RAW,
        );
        check(model(), golden::MODEL, golden::MODEL_RAW);
        check(
            submit_demonstrations_request(),
            golden::SUBMIT_DEMONSTRATIONS_REQUEST,
            golden::SUBMIT_DEMONSTRATIONS_REQUEST_RAW,
        );
    }

    #[test]
    fn the_golden_bytes_differ_from_rclpys_only_in_padding_and_tail() {
        for (canonical, raw) in [
            (golden::ALLOCATE_REQUEST, golden::ALLOCATE_REQUEST_RAW),
            (golden::ALLOCATE_RESPONSE, golden::ALLOCATE_RESPONSE_RAW),
            (golden::MODEL, golden::MODEL_RAW),
            (
                golden::SUBMIT_DEMONSTRATIONS_REQUEST,
                golden::SUBMIT_DEMONSTRATIONS_REQUEST_RAW,
            ),
        ] {
            assert!(raw.len() >= canonical.len() && raw.len() - canonical.len() < 16);
            for (i, (c, r)) in canonical.iter().zip(raw).enumerate() {
                assert!(c == r || *c == 0, "byte {i}: {c:#x} against rclpy's {r:#x}");
            }
        }
    }

    #[test]
    fn refuses_what_is_not_a_value() {
        let bytes = encode(&allocate_response());
        assert!(matches!(
            decode::<AllocateResponse>(&bytes[..3]),
            Err(CdrError::TooShort(3))
        ));
        assert!(matches!(
            decode::<AllocateResponse>(&bytes[..4]),
            Err(CdrError::Body(_))
        ));
        assert!(matches!(
            decode::<AllocateResponse>(&bytes[..bytes.len() - 1]),
            Err(CdrError::Body(_))
        ));
        let mut xcdr2 = bytes.clone();
        xcdr2[1] = 0x07;
        assert!(matches!(
            decode::<AllocateResponse>(&xcdr2),
            Err(CdrError::BadHeader(0, 7))
        ));
        let mut bad_bool = bytes.clone();
        bad_bool[4] = 2;
        assert!(matches!(
            decode::<AllocateResponse>(&bad_bool),
            Err(CdrError::Body(_))
        ));
        // What follows the value is ignored.
        let mut longer = bytes.clone();
        longer.extend_from_slice(&[0xaa; 5]);
        assert_eq!(
            decode::<AllocateResponse>(&longer).unwrap(),
            allocate_response()
        );
    }

    #[test]
    fn decodes_big_endian_too() {
        let value = model();
        let mut bytes = vec![0x00, 0x00, 0x00, 0x00];
        bytes.extend(cdr_encoding::to_vec::<Model, BigEndian>(&value).unwrap());
        assert_eq!(decode::<Model>(&bytes).unwrap(), value);
    }

    #[test]
    fn layout_of_a_small_value() {
        // bool, pad to 4, string "ab" (length 3 with its NUL), pad, u64 aligned to 8 from
        // the end of the header.
        #[derive(Serialize)]
        struct S {
            b: bool,
            s: String,
            n: u64,
        }
        let bytes = encode(&S {
            b: true,
            s: "ab".into(),
            n: 5,
        });
        assert_eq!(
            bytes,
            [
                0, 1, 0, 0, // header
                1, 0, 0, 0, // b, padding
                3, 0, 0, 0, b'a', b'b', 0, // s
                0, 0, 0, 0, 0, // padding to 16 (8-aligned after the header)
                5, 0, 0, 0, 0, 0, 0, 0, // n
            ]
        );
    }
}
