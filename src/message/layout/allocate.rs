//! **Allocation request and reply, layout version 1**: the local client's allocate round
//! trip as plain numbers (native byte order, every array 8-byte aligned), written into a
//! loaned shared-memory sample and read without a serde decoder. Error replies stay
//! bincode frames (`MSTR` header), told apart by their magic.
//!
//! Request:
//!
//! | offset | type | field |
//! |---|---|---|
//! | 0 | u32 | magic `0x5153_4D44` ([`REQUEST_MAGIC`], `DMSQ` as little-endian bytes) |
//! | 4 | u16 | layout version ([`ALLOCATE_VERSION`]) |
//! | 6 | u16 | flags: 1 `assign_all`, 2 `task_size` given, 4 `y_star` given, 8 `weights` given, 16 `top_k` given, 32 `time_limit_ms` given, 64 `exact` given, 128 `exact` is true; others refused |
//! | 8 | u32 | S (species) |
//! | 12 | u32 | U (traits) |
//! | 16 | u32 | M (tasks): the rows of `task_size`, `y_star` and `weights`; 0 when none is given |
//! | 20 | u8 | method: 0 none (the default), 1 `preference`, 2 `no_preference`, 3 `no_inherent_diversity` |
//! | 21 | u8 | formula: 0 none (the model's), 1 `paper`, 2 `scaled` |
//! | 22 | u8 | objective: 0 none (the default), 1 `squared`, 2 `task_norms` |
//! | 23 | u8 | 0 |
//! | 24 | u64 | `top_k` (when given) |
//! | 32 | u64 | `time_limit_ms` (when given) |
//! | 40 | f64 × S·U | `q`, row-major |
//! | then | u32 × S | `available` (then zero padding to 8) |
//! | then | u32 × 2M | `task_size` as `lo, hi` per task, when given (then padding to 8) |
//! | then | f64 × M·U | `y_star`, row-major, when given |
//! | then | f64 × M·U | `weights`, row-major, when given |
//!
//! Reply:
//!
//! | offset | type | field |
//! |---|---|---|
//! | 0 | u32 | magic `0x5253_4D44` ([`REPLY_MAGIC`], `DMSR`) |
//! | 4 | u16 | layout version ([`ALLOCATE_VERSION`]) |
//! | 6 | u16 | flags: 1 `optimal`, 2 `model_version` given; others refused |
//! | 8 | u32 | M |
//! | 12 | u32 | S |
//! | 16 | u32 | K, the number of `traits_used` |
//! | 20 | u32 | 0 |
//! | 24 | u64 | `model_version` (when given) |
//! | 32 | u64 | `solve_micros` |
//! | 40 | f64 | `objective` |
//! | 48 | f64 | `lower_bound` |
//! | 56 | u32 × M·S | `x`, row-major |
//! | then | u32 × K | `traits_used` (then zero padding to 8) |
//!
//! Each frame is exactly its [`request_len`] / [`reply_len`] bytes. Parsing checks the
//! structure (length, magic, version, flags, codes); the values of a request are checked
//! where every request's are, when it is answered ([`crate::serve::answer`]).

use super::{pad8, put_f64s, put_u32s, read_u32, read_u64, u32_of};
use crate::allocate::Objective;
use crate::error::{Error, Result};
use crate::infer::{Formula, Method};
use crate::message::allocation::{AllocateReply, AllocateRequest};

/// Magic number of an allocation request frame (`DMSQ` in little-endian bytes).
pub const REQUEST_MAGIC: u32 = 0x5153_4D44;
/// Magic number of an allocation reply frame (`DMSR` in little-endian bytes).
pub const REPLY_MAGIC: u32 = 0x5253_4D44;
/// Layout version of both.
pub const ALLOCATE_VERSION: u16 = 1;
/// Bytes of the request's header.
pub const REQUEST_HEADER: usize = 40;
/// Bytes of the reply's header.
pub const REPLY_HEADER: usize = 56;

const ASSIGN_ALL: u16 = 1;
const TASK_SIZE: u16 = 2;
const Y_STAR: u16 = 4;
const WEIGHTS: u16 = 8;
const TOP_K: u16 = 16;
const TIME_LIMIT: u16 = 32;
const EXACT_GIVEN: u16 = 64;
const EXACT: u16 = 128;
const REQUEST_FLAGS: u16 = 255;

const OPTIMAL: u16 = 1;
const MODEL_VERSION: u16 = 2;

/// Whether `bytes` start like an allocation request frame.
pub fn is_request(bytes: &[u8]) -> bool {
    bytes.len() >= 4 && read_u32(bytes, 0) == REQUEST_MAGIC
}

/// Whether `bytes` start like an allocation reply frame.
pub fn is_reply(bytes: &[u8]) -> bool {
    bytes.len() >= 4 && read_u32(bytes, 0) == REPLY_MAGIC
}

/// Offsets of `available`, `task_size`, `y_star`, `weights` and the end.
fn request_offsets(s: usize, u: usize, m: usize, flags: u16) -> Option<[usize; 5]> {
    let available = REQUEST_HEADER.checked_add(s.checked_mul(u)?.checked_mul(8)?)?;
    let task_size = pad8(available.checked_add(s.checked_mul(4)?)?);
    let given = |bit: u16, n: usize| if flags & bit != 0 { n } else { 0 };
    let y_star = pad8(task_size.checked_add(given(TASK_SIZE, m.checked_mul(8)?))?);
    let cells = m.checked_mul(u)?.checked_mul(8)?;
    let weights = y_star.checked_add(given(Y_STAR, cells))?;
    let end = weights.checked_add(given(WEIGHTS, cells))?;
    Some([available, task_size, y_star, weights, end])
}

/// The shape and flags of `req`: S, U, M, flags.
fn request_shape(req: &AllocateRequest) -> Result<(usize, usize, usize, u16)> {
    let s = req.q.len();
    let u = req.q.first().map_or(0, Vec::len);
    if req.q.iter().any(|r| r.len() != u) {
        return Err(Error::Dimension("q: rows of different lengths".into()));
    }
    let mut flags = 0;
    let mut m: Option<usize> = None;
    let mut tasks = |what: &str, n: usize, bit: u16, flags: &mut u16| -> Result<()> {
        *flags |= bit;
        match m {
            Some(prev) if prev != n => Err(Error::Dimension(format!(
                "{what} has {n} tasks where another field has {prev}"
            ))),
            _ => {
                m = Some(n);
                Ok(())
            }
        }
    };
    if let Some(t) = &req.task_size {
        tasks("task_size", t.len(), TASK_SIZE, &mut flags)?;
    }
    for (what, rows, bit) in [
        ("y_star", &req.y_star, Y_STAR),
        ("weights", &req.weights, WEIGHTS),
    ] {
        if let Some(r) = rows {
            if r.iter().any(|row| row.len() != u) {
                return Err(Error::Dimension(format!(
                    "{what}: rows are not {u} traits long"
                )));
            }
            tasks(what, r.len(), bit, &mut flags)?;
        }
    }
    if req.assign_all {
        flags |= ASSIGN_ALL;
    }
    if req.top_k.is_some() {
        flags |= TOP_K;
    }
    if req.time_limit_ms.is_some() {
        flags |= TIME_LIMIT;
    }
    match req.exact {
        Some(true) => flags |= EXACT_GIVEN | EXACT,
        Some(false) => flags |= EXACT_GIVEN,
        None => {}
    }
    Ok((s, u, m.unwrap_or(0), flags))
}

fn too_large(what: &str) -> Error {
    Error::Limit(format!("{what} is too large for a frame"))
}

/// The length of the frame of `req`.
///
/// Errors: [`Error::Dimension`] when its fields disagree on U or M.
pub fn request_len(req: &AllocateRequest) -> Result<usize> {
    let (s, u, m, flags) = request_shape(req)?;
    Ok(request_offsets(s, u, m, flags).ok_or_else(|| too_large("the request"))?[4])
}

/// Write the frame of `req` into `out` (at least [`request_len`] bytes, zeroed, such as a
/// loaned sample); returns its length.
///
/// Errors: [`Error::Dimension`] as [`request_len`]; [`Error::Invalid`] when `out` is too
/// short, or `available` is not S long.
pub fn write_request(req: &AllocateRequest, out: &mut [u8]) -> Result<usize> {
    let (s, u, m, flags) = request_shape(req)?;
    if req.available.len() != s {
        return Err(Error::Dimension(format!(
            "available has {} species, q has {s}",
            req.available.len()
        )));
    }
    let [available, task_size, y_star, weights, end] =
        request_offsets(s, u, m, flags).ok_or_else(|| too_large("the request"))?;
    if out.len() < end {
        return Err(Error::Invalid(format!(
            "the request frame needs {end} bytes, the buffer has {}",
            out.len()
        )));
    }
    out[0..4].copy_from_slice(&REQUEST_MAGIC.to_ne_bytes());
    out[4..6].copy_from_slice(&ALLOCATE_VERSION.to_ne_bytes());
    out[6..8].copy_from_slice(&flags.to_ne_bytes());
    out[8..12].copy_from_slice(&u32_of(s, "S")?.to_ne_bytes());
    out[12..16].copy_from_slice(&u32_of(u, "U")?.to_ne_bytes());
    out[16..20].copy_from_slice(&u32_of(m, "M")?.to_ne_bytes());
    out[20] = match req.method {
        None => 0,
        Some(Method::Preference) => 1,
        Some(Method::NoPreference) => 2,
        Some(Method::NoInherentDiversity) => 3,
    };
    out[21] = match req.formula {
        None => 0,
        Some(Formula::Paper) => 1,
        Some(Formula::Scaled) => 2,
    };
    out[22] = match req.objective {
        None => 0,
        Some(Objective::Squared) => 1,
        Some(Objective::TaskNorms) => 2,
    };
    out[23] = 0;
    let top_k = req.top_k.map_or(0, |k| k as u64);
    out[24..32].copy_from_slice(&top_k.to_ne_bytes());
    out[32..40].copy_from_slice(&req.time_limit_ms.unwrap_or(0).to_ne_bytes());
    put_f64s(&mut out[REQUEST_HEADER..], req.q.iter().flatten().copied());
    put_u32s(&mut out[available..], req.available.iter().copied());
    if let Some(t) = &req.task_size {
        put_u32s(&mut out[task_size..], t.iter().flatten().copied());
    }
    if let Some(y) = &req.y_star {
        put_f64s(&mut out[y_star..], y.iter().flatten().copied());
    }
    if let Some(w) = &req.weights {
        put_f64s(&mut out[weights..], w.iter().flatten().copied());
    }
    Ok(end)
}

/// The frame of `req`, in a new buffer.
pub fn encode_request(req: &AllocateRequest) -> Result<Vec<u8>> {
    let mut out = vec![0u8; request_len(req)?];
    write_request(req, &mut out)?;
    Ok(out)
}

/// `n` rows of `cols` values of `T` from `bytes` at `at`, read through [`super::array`].
fn rows<T: bytemuck::Pod>(bytes: &[u8], at: usize, n: usize, cols: usize) -> Vec<Vec<T>> {
    if cols == 0 {
        return vec![Vec::new(); n];
    }
    let len = n * cols * std::mem::size_of::<T>();
    super::array::<T>(&bytes[at..at + len])
        .chunks(cols)
        .map(<[T]>::to_vec)
        .collect()
}

/// `n` u32 values from `bytes` at `at`.
fn u32s(bytes: &[u8], at: usize, n: usize) -> Vec<u32> {
    super::array::<u32>(&bytes[at..at + 4 * n]).into_owned()
}

/// Read a request frame into the request it carries.
///
/// Errors ([`Error::Invalid`]): shorter than the header, a wrong magic, another layout
/// version, unknown flags or codes, a length other than the header says.
pub fn parse_request(bytes: &[u8]) -> Result<AllocateRequest> {
    super::check_header(
        bytes,
        "allocation request",
        (REQUEST_MAGIC, ALLOCATE_VERSION, REQUEST_FLAGS),
        REQUEST_HEADER,
    )?;
    let (flags, [s, u, m]) = flags_and_dims(bytes);
    let [available, task_size, y_star, weights, end] = request_offsets(s, u, m, flags)
        .ok_or_else(|| Error::Invalid("allocation request dimensions overflow".into()))?;
    if bytes.len() != end {
        return Err(Error::Invalid(format!(
            "allocation request frame has {} bytes, its header says {end}",
            bytes.len()
        )));
    }
    let code = |at: usize, what: &str, max: u8| -> Result<u8> {
        match bytes[at] {
            c if c <= max => Ok(c),
            c => Err(Error::Invalid(format!(
                "allocation request {what} code {c} is unknown"
            ))),
        }
    };
    let method = match code(20, "method", 3)? {
        0 => None,
        1 => Some(Method::Preference),
        2 => Some(Method::NoPreference),
        _ => Some(Method::NoInherentDiversity),
    };
    let formula = match code(21, "formula", 2)? {
        0 => None,
        1 => Some(Formula::Paper),
        _ => Some(Formula::Scaled),
    };
    let objective = match code(22, "objective", 2)? {
        0 => None,
        1 => Some(Objective::Squared),
        _ => Some(Objective::TaskNorms),
    };
    if bytes[23] != 0 {
        return Err(Error::Invalid(
            "allocation request byte 23 must be 0".into(),
        ));
    }
    let given = |bit: u16| flags & bit != 0;
    let top_k = read_u64(bytes, 24);
    Ok(AllocateRequest {
        protocol: None,
        q: rows(bytes, REQUEST_HEADER, s, u),
        available: u32s(bytes, available, s),
        assign_all: given(ASSIGN_ALL),
        task_size: given(TASK_SIZE).then(|| {
            rows::<u32>(bytes, task_size, m, 2)
                .into_iter()
                .map(|t| [t[0], t[1]])
                .collect()
        }),
        top_k: given(TOP_K)
            .then(|| usize::try_from(top_k))
            .transpose()
            .map_err(|_| Error::Invalid(format!("top_k {top_k} does not fit")))?,
        method,
        exact: given(EXACT_GIVEN).then_some(given(EXACT)),
        time_limit_ms: given(TIME_LIMIT).then(|| read_u64(bytes, 32)),
        y_star: given(Y_STAR).then(|| rows(bytes, y_star, m, u)),
        weights: given(WEIGHTS).then(|| rows(bytes, weights, m, u)),
        formula,
        objective,
    })
}

/// Offsets of `traits_used` and the end of a reply of M×S and K traits used.
fn reply_offsets(m: usize, s: usize, k: usize) -> Option<[usize; 2]> {
    let traits = REPLY_HEADER.checked_add(m.checked_mul(s)?.checked_mul(4)?)?;
    Some([traits, pad8(traits.checked_add(k.checked_mul(4)?)?)])
}

/// The length of the frame of `reply`.
pub fn reply_len(reply: &AllocateReply) -> Result<usize> {
    let s = reply.x.first().map_or(0, Vec::len);
    Ok(reply_offsets(reply.x.len(), s, reply.traits_used.len())
        .ok_or_else(|| too_large("the reply"))?[1])
}

/// Write the frame of `reply` into `out` (at least [`reply_len`] bytes, zeroed); returns
/// its length.
///
/// Errors: [`Error::Dimension`] for rows of `x` of different lengths; [`Error::Invalid`]
/// when `out` is too short.
pub fn write_reply(reply: &AllocateReply, out: &mut [u8]) -> Result<usize> {
    let (m, s) = (reply.x.len(), reply.x.first().map_or(0, Vec::len));
    if reply.x.iter().any(|r| r.len() != s) {
        return Err(Error::Dimension("x: rows of different lengths".into()));
    }
    let [traits, end] =
        reply_offsets(m, s, reply.traits_used.len()).ok_or_else(|| too_large("the reply"))?;
    if out.len() < end {
        return Err(Error::Invalid(format!(
            "the reply frame needs {end} bytes, the buffer has {}",
            out.len()
        )));
    }
    let mut flags = 0u16;
    if reply.optimal {
        flags |= OPTIMAL;
    }
    if reply.model_version.is_some() {
        flags |= MODEL_VERSION;
    }
    out[0..4].copy_from_slice(&REPLY_MAGIC.to_ne_bytes());
    out[4..6].copy_from_slice(&ALLOCATE_VERSION.to_ne_bytes());
    out[6..8].copy_from_slice(&flags.to_ne_bytes());
    out[8..12].copy_from_slice(&u32_of(m, "M")?.to_ne_bytes());
    out[12..16].copy_from_slice(&u32_of(s, "S")?.to_ne_bytes());
    out[16..20].copy_from_slice(&u32_of(reply.traits_used.len(), "K")?.to_ne_bytes());
    out[20..24].copy_from_slice(&0u32.to_ne_bytes());
    out[24..32].copy_from_slice(&reply.model_version.unwrap_or(0).to_ne_bytes());
    out[32..40].copy_from_slice(&reply.solve_micros.to_ne_bytes());
    out[40..48].copy_from_slice(&reply.objective.to_ne_bytes());
    out[48..56].copy_from_slice(&reply.lower_bound.to_ne_bytes());
    put_u32s(&mut out[REPLY_HEADER..], reply.x.iter().flatten().copied());
    let used = reply
        .traits_used
        .iter()
        .map(|&t| u32_of(t, "trait index"))
        .collect::<Result<Vec<_>>>()?;
    put_u32s(&mut out[traits..], used);
    Ok(end)
}

/// The frame of `reply`, in a new buffer.
pub fn encode_reply(reply: &AllocateReply) -> Result<Vec<u8>> {
    let mut out = vec![0u8; reply_len(reply)?];
    write_reply(reply, &mut out)?;
    Ok(out)
}

/// The flags (bytes 6–7) and the three dimensions (bytes 8–19) that both frames' headers
/// carry, of a frame whose header [`super::check_header`] passed.
fn flags_and_dims(bytes: &[u8]) -> (u16, [usize; 3]) {
    let flags = u16::from_ne_bytes([bytes[6], bytes[7]]);
    (flags, [8, 12, 16].map(|at| read_u32(bytes, at) as usize))
}

/// Read a reply frame.
///
/// Errors ([`Error::Invalid`]): as [`parse_request`].
pub fn parse_reply(bytes: &[u8]) -> Result<AllocateReply> {
    super::check_header(
        bytes,
        "allocation reply",
        (REPLY_MAGIC, ALLOCATE_VERSION, OPTIMAL | MODEL_VERSION),
        REPLY_HEADER,
    )?;
    let (flags, [m, s, k]) = flags_and_dims(bytes);
    let [traits, end] = reply_offsets(m, s, k)
        .ok_or_else(|| Error::Invalid("allocation reply dimensions overflow".into()))?;
    if bytes.len() != end {
        return Err(Error::Invalid(format!(
            "allocation reply frame has {} bytes, its header says {end}",
            bytes.len()
        )));
    }
    let f = |at: usize| f64::from_ne_bytes(bytes[at..at + 8].try_into().expect("8 bytes"));
    Ok(AllocateReply {
        x: rows(bytes, REPLY_HEADER, m, s),
        objective: f(40),
        lower_bound: f(48),
        optimal: flags & OPTIMAL != 0,
        model_version: (flags & MODEL_VERSION != 0).then(|| read_u64(bytes, 24)),
        traits_used: u32s(bytes, traits, k)
            .into_iter()
            .map(|t| t as usize)
            .collect(),
        solve_micros: read_u64(bytes, 32),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn full_request() -> AllocateRequest {
        AllocateRequest {
            protocol: None,
            q: vec![vec![1.0, 2.5, 0.0], vec![4.0, 0.5, 3.0]],
            available: vec![3, 2],
            assign_all: true,
            task_size: Some(vec![[1, 2], [0, 3]]),
            top_k: Some(2),
            method: Some(Method::NoInherentDiversity),
            exact: Some(false),
            time_limit_ms: Some(250),
            y_star: Some(vec![vec![5.0, 6.0, 7.0], vec![1.0, 0.0, 2.0]]),
            weights: Some(vec![vec![0.2, 0.3, 0.5], vec![1.0, 1.0, 1.0]]),
            formula: Some(Formula::Paper),
            objective: Some(Objective::TaskNorms),
        }
    }

    #[test]
    fn requests_round_trip_with_every_field_and_with_none() {
        let full = full_request();
        let frame = encode_request(&full).unwrap();
        // 40 + 6 q + 2 available (8) + 4 task_size (16) + 6 y_star + 6 weights.
        assert_eq!(frame.len(), 40 + 48 + 8 + 16 + 48 + 48);
        assert_eq!(parse_request(&frame).unwrap(), full);
        let bare = AllocateRequest::for_team(
            &nalgebra::DMatrix::from_row_slice(1, 2, &[1.0, 2.0]),
            vec![4],
        );
        let frame = encode_request(&bare).unwrap();
        assert_eq!(frame.len(), 40 + 16 + 8);
        assert_eq!(parse_request(&frame).unwrap(), bare);
    }

    fn golden_reply() -> AllocateReply {
        AllocateReply {
            x: vec![vec![1, 0, 2], vec![0, 3, 0]],
            objective: 1.25,
            lower_bound: 1.0,
            optimal: true,
            model_version: Some(7),
            traits_used: vec![0, 2, 5],
            solve_micros: 42,
        }
    }

    /// tests/golden/layout/allocate_{request,reply}_v1.bin: the frames of
    /// `full_request()` and `golden_reply()` on a little-endian host, written with Python's
    /// `struct` from the tables of the module documentation. A change of layout fails here.
    #[test]
    fn golden_frames_are_read_and_rewritten_byte_for_byte() {
        let request = include_bytes!("../../../tests/golden/layout/allocate_request_v1.bin");
        let reply = include_bytes!("../../../tests/golden/layout/allocate_reply_v1.bin");
        if cfg!(target_endian = "little") {
            assert_eq!(parse_request(request).unwrap(), full_request());
            assert_eq!(&encode_request(&full_request()).unwrap()[..], &request[..]);
            assert_eq!(parse_reply(reply).unwrap(), golden_reply());
            assert_eq!(&encode_reply(&golden_reply()).unwrap()[..], &reply[..]);
        }
    }

    #[test]
    fn replies_round_trip() {
        for (model_version, optimal) in [(Some(7), true), (None, false)] {
            let r = AllocateReply {
                x: vec![vec![1, 0, 2], vec![0, 3, 0]],
                objective: 1.25,
                lower_bound: 1.0,
                optimal,
                model_version,
                traits_used: vec![0, 2, 5],
                solve_micros: 42,
            };
            let frame = encode_reply(&r).unwrap();
            assert_eq!(frame.len(), 56 + 24 + 16);
            assert_eq!(parse_reply(&frame).unwrap(), r);
        }
    }

    #[test]
    fn inconsistent_requests_are_not_written() {
        let mut r = full_request();
        r.weights = Some(vec![vec![1.0, 1.0, 1.0]]); // one task where y_star has two
        assert_eq!(encode_request(&r).unwrap_err().kind(), "dimension_mismatch");
        let mut r = full_request();
        r.available.pop();
        assert_eq!(encode_request(&r).unwrap_err().kind(), "dimension_mismatch");
        let mut r = full_request();
        r.q[1].pop();
        assert_eq!(encode_request(&r).unwrap_err().kind(), "dimension_mismatch");
    }

    #[test]
    fn bad_frames_are_refused_with_what_is_wrong() {
        let good = encode_request(&full_request()).unwrap();
        let msg = |b: &[u8]| parse_request(b).unwrap_err().to_string();
        assert!(msg(&good[..good.len() - 8]).contains("its header says"));
        assert!(msg(&good[..10]).contains("shorter than its 40-byte header"));
        let mut v = good.clone();
        v[4] = 9;
        assert!(msg(&v).contains("version"), "{}", msg(&v));
        let mut v = good.clone();
        v[20] = 9;
        assert!(msg(&v).contains("method code 9"));
        let mut v = good.clone();
        v[23] = 1;
        assert!(msg(&v).contains("byte 23"));
        let mut v = good.clone();
        v[7] = 1; // flag 256: unknown
        assert!(msg(&v).contains("flags 0x017f"), "{}", msg(&v));
        let mut v = good.clone();
        v[0] ^= 0xff;
        assert!(msg(&v).contains("magic"));
        // A flag claiming an array the frame does not have: the length no longer matches.
        let bare = encode_request(&AllocateRequest::for_team(
            &nalgebra::DMatrix::from_row_slice(1, 1, &[1.0]),
            vec![1],
        ))
        .unwrap();
        let mut v = bare.clone();
        v[6] |= Y_STAR as u8;
        v[16] = 1;
        assert!(msg(&v).contains("its header says"));
        let reply = encode_reply(&AllocateReply {
            x: vec![vec![1]],
            objective: 0.0,
            lower_bound: 0.0,
            optimal: true,
            model_version: None,
            traits_used: vec![0],
            solve_micros: 1,
        })
        .unwrap();
        let mut v = reply.clone();
        v[6] = 0x80;
        assert!(parse_reply(&v).unwrap_err().to_string().contains("flags"));
        assert!(parse_reply(&good).is_err());
        assert!(is_request(&good) && !is_reply(&good) && is_reply(&reply));
    }
}
