//! **Weight update, layout version 1**: what an allocator serves with, as plain numbers
//! (native byte order, every array 8-byte aligned). The learner writes it into a loaned
//! shared-memory sample; an allocator checks it and takes it without decoding.
//!
//! | offset | type | field |
//! |---|---|---|
//! | 0 | u32 | magic `0x5753_4D44` ([`WEIGHTS_MAGIC`], `DMSW` as little-endian bytes) |
//! | 4 | u16 | layout version ([`WEIGHTS_VERSION`]) |
//! | 6 | u16 | flags (0; other values are refused) |
//! | 8 | u64 | model version |
//! | 16 | u64 | demonstrations N |
//! | 24 | u64 | publication time, ns of the publisher's `CLOCK_MONOTONIC` (0: unknown) |
//! | 32 | u32 | M (tasks) |
//! | 36 | u32 | U (traits) |
//! | 40 | u32 | formula: 0 the paper's, 1 scaled ([`crate::infer::Formula`]) |
//! | 44 | u32 | model bits: 1 normalised rows, 2 made by inverse optimisation, 4 a half-life is set; others refused |
//! | 48 | f64 × 6 | α, β, τ, c, the no-inherent-diversity term, the half-life (0 when none) |
//! | 96 | u32 | L, bytes of the learner id (0: none) |
//! | 100 | u32 | 0 |
//! | 104 | f64 × M·U | Ŷ*, row-major |
//! | then | f64 × M·U | W, row-major |
//! | then | f64 × M·U | CV_obs, row-major, NaN where undefined |
//! | then | f64 × U | CV_div, NaN where undefined |
//! | then | u8 × L | the learner id, UTF-8, then zero padding to a multiple of 8 |
//!
//! The frame is [`weights_len`] bytes, exactly. It carries what serving needs and who
//! made it: a model made from it ([`WeightsView::to_model`]) has no task or trait names
//! and no report of an inverse fit (its weights and target are the fit's); the model
//! document on zenoh and the learner's model query have them.

use crate::error::{Error, Result};
use crate::infer::{Formula, WeightParams};
use crate::model::{Model, MODEL_FORMAT};
use std::borrow::Cow;

/// Magic number of a weight update frame (`DMSW` in little-endian bytes).
pub const WEIGHTS_MAGIC: u32 = 0x5753_4D44;
/// Layout version of weight updates.
pub const WEIGHTS_VERSION: u16 = 1;
/// Bytes of the header (before the arrays).
pub const WEIGHTS_HEADER: usize = 104;
/// Longest learner id a frame carries (longer ones are refused by the writer).
pub const MAX_LEARNER_ID: usize = 1024;
/// Offset of the publication time (u64) in the header.
const PUBLISHED_AT: usize = 24;

const NORMALIZED: u32 = 1;
const INVERSE: u32 = 2;
const HALF_LIFE: u32 = 4;

/// The length of the frame of a model of `tasks` tasks and `traits` traits whose learner
/// id has `learner` bytes (`None` when it overflows).
pub fn weights_len(tasks: usize, traits: usize, learner: usize) -> Option<usize> {
    let cells = tasks.checked_mul(traits)?;
    cells
        .checked_mul(3)?
        .checked_add(traits)?
        .checked_mul(8)?
        .checked_add(WEIGHTS_HEADER)?
        .checked_add(learner.checked_next_multiple_of(8)?)
}

/// The length of the frame of `m`.
pub fn model_frame_len(m: &Model) -> Option<usize> {
    weights_len(m.tasks, m.traits, m.learner.as_ref().map_or(0, String::len))
}

/// Whether `bytes` start like a weight update frame (its magic).
pub fn is_weights(bytes: &[u8]) -> bool {
    bytes.len() >= 4 && super::read_u32(bytes, 0) == WEIGHTS_MAGIC
}

/// Write the frame of `m` into `out` (at least [`weights_len`] bytes, for instance a
/// loaned shared-memory sample), stamped `published_ns`; returns its length.
///
/// Errors: [`Error::Invalid`] when `out` is too short, or the model's shape is not what
/// it says ([`Model::validate`] checks the rest).
pub fn write_weights(m: &Model, published_ns: u64, out: &mut [u8]) -> Result<usize> {
    let (m_n, u_n) = (m.tasks, m.traits);
    let learner = m.learner.as_deref().unwrap_or("").as_bytes();
    if learner.len() > MAX_LEARNER_ID {
        return Err(Error::Invalid(format!(
            "learner id of {} bytes is over {MAX_LEARNER_ID}",
            learner.len()
        )));
    }
    let len =
        model_frame_len(m).ok_or_else(|| Error::Invalid("model dimensions overflow".into()))?;
    if out.len() < len {
        return Err(Error::Invalid(format!(
            "the frame needs {len} bytes, the buffer has {}",
            out.len()
        )));
    }
    let rows_ok = |rows: usize, r: &[Vec<f64>]| r.len() == rows && r.iter().all(|x| x.len() == u_n);
    if !(rows_ok(m_n, &m.y_star)
        && rows_ok(m_n, &m.weights)
        && m.cv_obs.len() == m_n
        && m.cv_obs.iter().all(|r| r.len() == u_n)
        && m.cv_div.len() == u_n)
    {
        return Err(Error::Dimension(format!(
            "the model's arrays are not {m_n}×{u_n} (and {u_n} for CV_div)"
        )));
    }
    let p = &m.params;
    let mut bits = 0;
    if p.normalize {
        bits |= NORMALIZED;
    }
    if m.inverse.is_some() {
        bits |= INVERSE;
    }
    if m.half_life.is_some() {
        bits |= HALF_LIFE;
    }
    let formula: u32 = match p.formula {
        Formula::Paper => 0,
        Formula::Scaled => 1,
    };
    let out = &mut out[..len];
    out[0..4].copy_from_slice(&WEIGHTS_MAGIC.to_ne_bytes());
    out[4..6].copy_from_slice(&WEIGHTS_VERSION.to_ne_bytes());
    out[6..8].fill(0);
    out[8..16].copy_from_slice(&m.version.to_ne_bytes());
    out[16..24].copy_from_slice(&m.demonstrations.to_ne_bytes());
    out[PUBLISHED_AT..PUBLISHED_AT + 8].copy_from_slice(&published_ns.to_ne_bytes());
    out[32..36].copy_from_slice(&super::u32_of(m_n, "tasks")?.to_ne_bytes());
    out[36..40].copy_from_slice(&super::u32_of(u_n, "traits")?.to_ne_bytes());
    out[40..44].copy_from_slice(&formula.to_ne_bytes());
    out[44..48].copy_from_slice(&bits.to_ne_bytes());
    let scalars = [
        p.alpha,
        p.beta,
        p.tau,
        p.c,
        p.no_inherent,
        m.half_life.unwrap_or(0.0),
    ];
    let values = m
        .y_star
        .iter()
        .flatten()
        .copied()
        .chain(m.weights.iter().flatten().copied())
        .chain(m.cv_obs.iter().flatten().map(|v| v.unwrap_or(f64::NAN)))
        .chain(m.cv_div.iter().map(|v| v.unwrap_or(f64::NAN)));
    let (head, arrays) = out.split_at_mut(WEIGHTS_HEADER);
    super::put_f64s(&mut head[48..96], scalars);
    head[96..100].copy_from_slice(&(learner.len() as u32).to_ne_bytes());
    head[100..104].fill(0);
    let n = 8 * (3 * m_n * u_n + u_n);
    super::put_f64s(&mut arrays[..n], values);
    arrays[n..n + learner.len()].copy_from_slice(learner);
    arrays[n + learner.len()..].fill(0);
    Ok(len)
}

/// Set the publication time of a written frame (at least its header long): a publisher
/// stamps the frame last, just before sending it, so that the time covers the sending
/// and not the writing.
///
/// Errors: [`Error::Invalid`] when `frame` is not a weight update frame.
pub fn stamp(frame: &mut [u8], published_ns: u64) -> Result<()> {
    if frame.len() < WEIGHTS_HEADER || !is_weights(frame) {
        return Err(Error::Invalid(
            "only a written weight update frame can be stamped".into(),
        ));
    }
    frame[PUBLISHED_AT..PUBLISHED_AT + 8].copy_from_slice(&published_ns.to_ne_bytes());
    Ok(())
}

/// The frame of `m` in a new buffer.
pub fn encode_weights(m: &Model, published_ns: u64) -> Result<Vec<u8>> {
    let len =
        model_frame_len(m).ok_or_else(|| Error::Invalid("model dimensions overflow".into()))?;
    let mut out = vec![0u8; len];
    write_weights(m, published_ns, &mut out)?;
    Ok(out)
}

/// A weight update read from its frame; the arrays borrow the frame when it is 8-byte
/// aligned.
#[derive(Debug, Clone)]
pub struct WeightsView<'a> {
    /// Model version.
    pub version: u64,
    /// Demonstrations N.
    pub demonstrations: u64,
    /// Publication time (ns of the publisher's `CLOCK_MONOTONIC`; 0: unknown).
    pub published_ns: u64,
    /// Whether inverse optimisation made the weights and target.
    pub inverse: bool,
    /// The forgetting half-life, when set.
    pub half_life: Option<f64>,
    /// The id of the learner that published it, when given.
    pub learner: Option<&'a str>,
    /// Weight formula and parameters.
    pub params: WeightParams,
    tasks: usize,
    traits: usize,
    /// Ŷ*, W, CV_obs (M·U each) and CV_div (U), one after another.
    values: Cow<'a, [f64]>,
}

impl<'a> WeightsView<'a> {
    /// Check a frame and read it in place.
    ///
    /// Errors ([`Error::Invalid`]): shorter than the header, a wrong magic, an unknown
    /// layout version, flags, formula or model bits; M or U of 0; a length other than the
    /// header says. Values are checked by [`WeightsView::to_model`].
    pub fn parse(bytes: &'a [u8]) -> Result<WeightsView<'a>> {
        use super::{read_u32, read_u64};
        super::check_header(
            bytes,
            "weight update",
            (WEIGHTS_MAGIC, WEIGHTS_VERSION, 0),
            WEIGHTS_HEADER,
        )?;
        let (tasks, traits) = (read_u32(bytes, 32) as usize, read_u32(bytes, 36) as usize);
        if tasks == 0 || traits == 0 {
            return Err(Error::Invalid(
                "a weight update needs at least one task and one trait".into(),
            ));
        }
        let learner_len = read_u32(bytes, 96) as usize;
        if learner_len > MAX_LEARNER_ID {
            return Err(Error::Invalid(format!(
                "weight update learner id of {learner_len} bytes is over {MAX_LEARNER_ID}"
            )));
        }
        let len = weights_len(tasks, traits, learner_len)
            .ok_or_else(|| Error::Invalid("weight update dimensions overflow".into()))?;
        if bytes.len() != len {
            return Err(Error::Invalid(format!(
                "weight update frame has {} bytes, its header says {len}",
                bytes.len()
            )));
        }
        let formula = match read_u32(bytes, 40) {
            0 => Formula::Paper,
            1 => Formula::Scaled,
            f => {
                return Err(Error::Invalid(format!(
                    "weight update formula {f} is unknown"
                )))
            }
        };
        let bits = read_u32(bytes, 44);
        if bits & !(NORMALIZED | INVERSE | HALF_LIFE) != 0 {
            return Err(Error::Invalid(format!(
                "weight update model bits {bits:#x} are not supported"
            )));
        }
        let f = |at: usize| f64::from_ne_bytes(bytes[at..at + 8].try_into().expect("8 bytes"));
        let arrays_end = WEIGHTS_HEADER + 8 * (3 * tasks * traits + traits);
        let learner = match learner_len {
            0 => None,
            n => Some(
                std::str::from_utf8(&bytes[arrays_end..arrays_end + n])
                    .map_err(|_| Error::Invalid("weight update learner id is not UTF-8".into()))?,
            ),
        };
        let params = WeightParams {
            formula,
            alpha: f(48),
            beta: f(56),
            tau: f(64),
            c: f(72),
            normalize: bits & NORMALIZED != 0,
            no_inherent: f(80),
        };
        Ok(WeightsView {
            version: read_u64(bytes, 8),
            demonstrations: read_u64(bytes, 16),
            published_ns: read_u64(bytes, PUBLISHED_AT),
            inverse: bits & INVERSE != 0,
            half_life: (bits & HALF_LIFE != 0).then(|| f(88)),
            learner,
            params,
            tasks,
            traits,
            values: super::array(&bytes[WEIGHTS_HEADER..arrays_end]),
        })
    }

    /// Number of tasks M.
    pub fn tasks(&self) -> usize {
        self.tasks
    }
    /// Number of traits U.
    pub fn traits(&self) -> usize {
        self.traits
    }
    /// Whether the arrays are read in place (the frame was 8-byte aligned).
    pub fn in_place(&self) -> bool {
        matches!(self.values, Cow::Borrowed(_))
    }
    /// Ŷ*, row-major.
    pub fn y_star(&self) -> &[f64] {
        &self.values[..self.cells()]
    }
    /// W, row-major.
    pub fn weights(&self) -> &[f64] {
        &self.values[self.cells()..2 * self.cells()]
    }

    fn cells(&self) -> usize {
        self.tasks * self.traits
    }

    /// The model to serve with (see the module documentation for what it lacks), checked
    /// by [`Model::validate`] (finite values, shapes, parameters).
    pub fn to_model(&self) -> Result<Model> {
        let mut m = Model {
            format: String::new(),
            tasks: 0,
            traits: 0,
            demonstrations: 0,
            y_star: Vec::new(),
            weights: Vec::new(),
            cv_obs: Vec::new(),
            cv_div: Vec::new(),
            params: self.params,
            version: 0,
            half_life: None,
            task_names: None,
            trait_names: None,
            learner: None,
            inverse: None,
            confidence: None,
        };
        self.fill_model(&mut m)?;
        Ok(m)
    }

    /// Make `m` the model of [`WeightsView::to_model`] in place, reusing its buffers: a
    /// model of the same shape (the one an allocator replaced at the last update) takes
    /// the update without allocating. Checked by [`Model::validate`]; on an error `m`
    /// holds the update's values unchecked and must not be served.
    pub fn fill_model(&self, m: &mut Model) -> Result<()> {
        let (c, u_n) = (self.cells(), self.traits);
        let defined = |v: f64| (!v.is_nan()).then_some(v);
        if m.format != MODEL_FORMAT {
            m.format = MODEL_FORMAT.into();
        }
        m.tasks = self.tasks;
        m.traits = u_n;
        m.demonstrations = self.demonstrations;
        fill_rows(&mut m.y_star, &self.values[..c], u_n, |v| v);
        fill_rows(&mut m.weights, &self.values[c..2 * c], u_n, |v| v);
        fill_rows(&mut m.cv_obs, &self.values[2 * c..3 * c], u_n, defined);
        m.cv_div.clear();
        m.cv_div
            .extend(self.values[3 * c..].iter().map(|&v| defined(v)));
        m.params = self.params;
        m.version = self.version;
        m.half_life = self.half_life;
        m.task_names = None;
        m.trait_names = None;
        match (self.learner, &mut m.learner) {
            (Some(id), Some(held)) => {
                held.clear();
                held.push_str(id);
            }
            (id, held) => *held = id.map(str::to_string),
        }
        m.inverse = None;
        m.validate()
    }
}

/// Make `rows` the rows of `values` (`width` values each, mapped by `f`), reusing the
/// rows it has.
fn fill_rows<T>(rows: &mut Vec<Vec<T>>, values: &[f64], width: usize, f: impl Fn(f64) -> T) {
    rows.resize_with(values.len() / width, Vec::new);
    for (row, v) in rows.iter_mut().zip(values.chunks(width)) {
        row.clear();
        row.extend(v.iter().map(|&x| f(x)));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 2-task, 2-trait model with one undefined CV of each kind.
    fn model() -> Model {
        Model {
            format: MODEL_FORMAT.into(),
            tasks: 2,
            traits: 2,
            demonstrations: 12,
            y_star: vec![vec![1.0, 2.0], vec![3.0, 4.0]],
            weights: vec![vec![0.25, 0.75], vec![0.5, 0.5]],
            cv_obs: vec![vec![Some(0.1), None], vec![Some(0.3), Some(0.4)]],
            cv_div: vec![None, Some(0.6)],
            params: WeightParams::default(),
            version: 7,
            half_life: Some(50.0),
            task_names: Some(vec!["a".into(), "b".into()]),
            trait_names: None,
            learner: Some("learner-1".into()),
            inverse: None,
            confidence: None,
        }
    }

    fn f64_at(b: &[u8], at: usize) -> f64 {
        f64::from_ne_bytes(b[at..at + 8].try_into().unwrap())
    }

    #[test]
    fn frame_by_hand() {
        // 104 header bytes + 8 · (3 · 4 + 2) = 216, + "learner-1" (9 bytes, padded to 16).
        assert_eq!(weights_len(2, 2, 9), Some(232));
        let f = encode_weights(&model(), 99).unwrap();
        assert_eq!(f.len(), 232);
        assert_eq!(super::super::read_u32(&f, 0), WEIGHTS_MAGIC);
        assert_eq!(&f[0..4], &WEIGHTS_MAGIC.to_ne_bytes());
        let u64_at = |at| super::super::read_u64(&f, at);
        assert_eq!((u64_at(8), u64_at(16), u64_at(24)), (7, 12, 99));
        let u32_at = |at| super::super::read_u32(&f, at);
        // Scaled formula (1), normalised rows and a half-life (1 | 4).
        assert_eq!(
            (u32_at(32), u32_at(36), u32_at(40), u32_at(44)),
            (2, 2, 1, 5)
        );
        let p = WeightParams::default();
        let scalars: Vec<f64> = (0..6).map(|i| f64_at(&f, 48 + 8 * i)).collect();
        assert_eq!(scalars, [p.alpha, p.beta, p.tau, p.c, p.no_inherent, 50.0]);
        assert_eq!((u32_at(96), u32_at(100)), (9, 0));
        let arrays: Vec<f64> = (0..14).map(|i| f64_at(&f, 104 + 8 * i)).collect();
        assert_eq!(&arrays[..8], &[1.0, 2.0, 3.0, 4.0, 0.25, 0.75, 0.5, 0.5]);
        assert_eq!((arrays[8], arrays[10], arrays[11]), (0.1, 0.3, 0.4));
        assert!(arrays[9].is_nan() && arrays[12].is_nan());
        assert_eq!(arrays[13], 0.6);
        assert_eq!(&f[216..232], b"learner-1\0\0\0\0\0\0\0");
    }

    /// tests/golden/layout/weights_v1.bin: the frame of `model()` stamped 99 on a
    /// little-endian host, written from the table of the module documentation. A change
    /// of layout fails here.
    #[test]
    fn golden_frame_is_read_and_rewritten_byte_for_byte() {
        let golden = include_bytes!("../../../tests/golden/layout/weights_v1.bin");
        if cfg!(target_endian = "little") {
            assert_eq!(&encode_weights(&model(), 99).unwrap()[..], &golden[..]);
            let v = WeightsView::parse(golden).unwrap();
            assert_eq!((v.version, v.published_ns), (7, 99));
        }
    }

    #[test]
    fn a_stamp_sets_the_publication_time_only() {
        let mut f = encode_weights(&model(), 0).unwrap();
        let before = f.clone();
        stamp(&mut f, 1234).unwrap();
        assert_eq!(WeightsView::parse(&f).unwrap().published_ns, 1234);
        assert_eq!((&f[..24], &f[32..]), (&before[..24], &before[32..]));
        assert!(stamp(&mut f[..50], 1).is_err());
        assert!(stamp(&mut [0u8; 128], 1).is_err());
    }

    /// What serving needs comes back; names, learner id and an inverse fit's report stay
    /// behind (documented).
    #[test]
    fn the_model_comes_back_without_its_texts() {
        let m = model();
        let f = encode_weights(&m, 5).unwrap();
        let mut words = vec![0u64; f.len() / 8];
        bytemuck::cast_slice_mut::<u64, u8>(&mut words).copy_from_slice(&f);
        let v = WeightsView::parse(bytemuck::cast_slice(&words)).unwrap();
        assert!(v.in_place());
        assert_eq!(
            (v.y_star(), v.weights()),
            (&[1.0, 2.0, 3.0, 4.0][..], &[0.25, 0.75, 0.5, 0.5][..])
        );
        let back = v.to_model().unwrap();
        assert_eq!(v.learner, Some("learner-1"));
        let expected = Model {
            task_names: None,
            ..m
        };
        assert_eq!(back, expected);
        // Misaligned: the same model from a copy.
        let mut shifted = vec![0u8; f.len() + 1];
        shifted[1..].copy_from_slice(&f);
        let v2 = WeightsView::parse(&shifted[1..]).unwrap();
        assert!(!v2.in_place());
        assert_eq!(v2.to_model().unwrap(), expected);
    }

    /// Filling a model in place gives what `to_model` builds, whatever the model held;
    /// one of the same shape keeps its buffers (no allocation).
    #[test]
    fn a_model_filled_in_place_is_the_model_of_the_frame() {
        let m = model();
        let f = encode_weights(&m, 5).unwrap();
        let v = WeightsView::parse(&f).unwrap();
        let expected = v.to_model().unwrap();
        // A model of another shape, with names, another learner and no half-life.
        let mut other = model();
        other.tasks = 3;
        other.y_star.push(vec![9.0, 9.0]);
        other.weights.push(vec![1.0, 1.0]);
        other.cv_obs.push(vec![None, None]);
        other.cv_div = vec![Some(1.0), Some(1.0), Some(2.0)];
        other.trait_names = Some(vec!["x".into(), "y".into()]);
        other.learner = Some("someone-else-with-a-long-id".into());
        other.half_life = None;
        other.format = crate::model::MODEL_FORMAT_V1.into();
        v.fill_model(&mut other).unwrap();
        assert_eq!(other, expected);
        // The same shape again: every row buffer and the id's buffer are reused.
        let buffers = |m: &Model| -> Vec<*const f64> {
            m.y_star
                .iter()
                .chain(&m.weights)
                .map(|r| r.as_ptr())
                .collect()
        };
        let rows = buffers(&other);
        let id = other.learner.as_ref().unwrap().as_ptr();
        let mut newer = m.clone();
        newer.version = 8;
        newer.y_star[1][0] = 30.0;
        let f = encode_weights(&newer, 6).unwrap();
        let v = WeightsView::parse(&f).unwrap();
        v.fill_model(&mut other).unwrap();
        assert_eq!(other, v.to_model().unwrap());
        assert_eq!((other.version, other.y_star[1][0]), (8, 30.0));
        assert_eq!(buffers(&other), rows);
        assert_eq!(other.learner.as_ref().unwrap().as_ptr(), id);
        // A frame with a bad value is refused (the model is then not to be served).
        let mut bad = f.clone();
        bad[104 + 8 * 4..112 + 8 * 4].copy_from_slice(&(-1.0f64).to_ne_bytes());
        let e = WeightsView::parse(&bad)
            .unwrap()
            .fill_model(&mut other)
            .unwrap_err();
        assert!(e.to_string().contains("weights[0][0]"), "{e}");
    }

    #[test]
    fn bad_frames_are_refused_with_what_is_wrong() {
        let good = encode_weights(&model(), 0).unwrap();
        let bad = |edit: &dyn Fn(&mut Vec<u8>)| {
            let mut f = good.clone();
            edit(&mut f);
            match WeightsView::parse(&f).and_then(|v| v.to_model()) {
                Ok(_) => panic!("accepted"),
                Err(e) => e.to_string(),
            }
        };
        assert!(bad(&|f| f.truncate(40)).contains("shorter than its 104-byte header"));
        assert!(bad(&|f| f.truncate(224)).contains("its header says 232"));
        assert!(bad(&|f| f[216] = 0xff).contains("not UTF-8"));
        assert!(bad(&|f| f[96..100].copy_from_slice(&5000u32.to_ne_bytes())).contains("over 1024"));
        assert!(bad(&|f| f[0] ^= 1).contains("not a weight update frame"));
        assert!(bad(&|f| f[4..6].copy_from_slice(&2u16.to_ne_bytes())).contains("version 2"));
        assert!(bad(&|f| f[6] = 1).contains("flags"));
        assert!(bad(&|f| f[40..44].copy_from_slice(&7u32.to_ne_bytes())).contains("formula 7"));
        assert!(bad(&|f| f[44..48].copy_from_slice(&8u32.to_ne_bytes())).contains("bits"));
        assert!(bad(&|f| f[32..36].fill(0)).contains("at least one task"));
        // Values: a negative weight, a NaN target, a negative CV.
        let at = |k: usize, v: f64| {
            move |f: &mut Vec<u8>| f[104 + 8 * k..112 + 8 * k].copy_from_slice(&v.to_ne_bytes())
        };
        assert!(bad(&at(4, -1.0)).contains("weights[0][0]"));
        assert!(bad(&at(0, f64::NAN)).contains("y_star[0][0]"));
        assert!(bad(&at(8, -0.5)).contains("cv_obs[0][0]"));
        // A model whose arrays are not its shape is not written.
        let mut m = model();
        m.weights.pop();
        assert!(encode_weights(&m, 0).is_err());
    }
}
