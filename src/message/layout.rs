//! Fixed layouts of the local (shared-memory) path: messages that a process on the same
//! host writes as plain numbers and another reads in place, without decoding. This module
//! defines the demonstration batch; [`weights`] the weight update.
//!
//! **Demonstration batch, layout version 1** (native byte order: both ends are on one
//! host; a reader of the other byte order sees a wrong magic). All offsets in bytes; every
//! array starts at a multiple of 8 (zero padding between them):
//!
//! | offset | type | field |
//! |---|---|---|
//! | 0 | u32 | magic `0x4253_4D44` ([`DEMO_BATCH_MAGIC`]) |
//! | 4 | u16 | layout version ([`DEMO_BATCH_VERSION`]) |
//! | 6 | u16 | flags (0; other values are refused) |
//! | 8 | u64 | producer id (0: anonymous, never taken for a retry) |
//! | 16 | u64 | sequence number (per producer, growing) |
//! | 24 | u32 | M (tasks) |
//! | 28 | u32 | U (traits) |
//! | 32 | u32 | count (demonstrations) |
//! | 36 | u32 | rows: Σ S_i over the demonstrations |
//! | 40 | u32 × count | S_i of each demonstration |
//! | then | f64 × rows·U | the Q_i, each S_i×U row-major, one after another |
//! | then | u32 × M·rows | the X_i, each M×S_i row-major, one after another |
//!
//! The header is [`DEMO_BATCH_HEADER`] = 40 bytes; the whole frame is
//! [`demo_batch_len`] bytes, exactly. [`BatchView::parse`] checks the frame and every
//! value before anything is applied (Q finite, ≥ 0 and ≤ [`MAX_VALUE`]; S_i ≥ 1; each
//! aggregation `Y_i = X_i Q_i` within [`MAX_VALUE`]): a batch is accepted whole or refused
//! whole. Its arrays are borrowed from the frame when the frame is 8-byte aligned (an
//! iceoryx2 sample of alignment 8 is), and copied once otherwise.

use crate::demo::{Batch, Demonstration, MAX_VALUE};
use crate::error::{Error, Result};
use std::borrow::Cow;

/// Magic number of a demonstration batch frame (`DMSB` in little-endian bytes).
pub const DEMO_BATCH_MAGIC: u32 = 0x4253_4D44;
/// Layout version of demonstration batches.
pub const DEMO_BATCH_VERSION: u16 = 1;
/// Bytes of the header (before the arrays).
pub const DEMO_BATCH_HEADER: usize = 40;

/// Whether `bytes` start like a demonstration batch frame (its magic), so that a reader
/// that also takes other frames knows which it has; [`BatchView::parse`] checks the rest.
pub fn is_demo_batch(bytes: &[u8]) -> bool {
    bytes.len() >= 4 && read_u32(bytes, 0) == DEMO_BATCH_MAGIC
}

/// Who sent a batch: the producer id and its sequence number (the acknowledged path's
/// exactly-once key). Producer 0 is anonymous: its batches are applied every time they
/// arrive. A learner keeps the last sequence number applied of each other producer and
/// acknowledges a batch whose number is not above it as a duplicate, without applying it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Origin {
    /// Producer id.
    pub producer: u64,
    /// Sequence number.
    pub seq: u64,
}

fn pad8(n: usize) -> usize {
    n.div_ceil(8) * 8
}

/// Whether every value is in `[0, MAX_VALUE]` (NaN is in no range, so it fails as a
/// negative value does), and the largest value (0 for none; meaningful only when all are
/// in range). Eight independent lanes, so that the compiler vectorises the pass instead of
/// chaining one comparison per value.
fn q_range(q: &[f64]) -> (bool, f64) {
    const LANES: usize = 8;
    let mut ok = [true; LANES];
    let mut max = [0.0f64; LANES];
    let mut step = |l: usize, v: f64| {
        ok[l] &= (0.0..=MAX_VALUE).contains(&v);
        max[l] = if v > max[l] { v } else { max[l] };
    };
    let chunks = q.chunks_exact(LANES);
    let rest = chunks.remainder();
    for c in chunks {
        for (l, &v) in c.iter().enumerate() {
            step(l, v);
        }
    }
    for (l, &v) in rest.iter().enumerate() {
        step(l, v);
    }
    (
        ok.iter().all(|&b| b),
        max.iter().copied().fold(0.0, f64::max),
    )
}

/// Offsets of the three arrays and the total length, for `count` demonstrations of `rows`
/// species rows in all; `None` when it overflows `usize`.
fn offsets(tasks: usize, traits: usize, count: usize, rows: usize) -> Option<[usize; 4]> {
    let species = DEMO_BATCH_HEADER;
    let q = pad8(species.checked_add(count.checked_mul(4)?)?);
    let x = q.checked_add(rows.checked_mul(traits)?.checked_mul(8)?)?;
    let end = pad8(x.checked_add(tasks.checked_mul(rows)?.checked_mul(4)?)?);
    Some([species, q, x, end])
}

/// The checks every fixed-layout frame starts with, the same for each kind (`what`): at
/// least `header` bytes, its magic, its layout version, no flags outside `flags` (0 for
/// the kinds that have none).
fn check_header(
    bytes: &[u8],
    what: &str,
    (magic, version, flags_known): (u32, u16, u16),
    header: usize,
) -> Result<()> {
    if bytes.len() < header {
        return Err(Error::Invalid(format!(
            "{what} frame of {} bytes is shorter than its {header}-byte header",
            bytes.len()
        )));
    }
    let found = read_u32(bytes, 0);
    if found != magic {
        return Err(Error::Invalid(format!(
            "not a {what} frame (magic {found:#010x}, expected {magic:#010x})"
        )));
    }
    let found = u16::from_ne_bytes([bytes[4], bytes[5]]);
    if found != version {
        return Err(Error::Invalid(format!(
            "{what} layout version {found} is not supported (this build reads {version})"
        )));
    }
    let flags = u16::from_ne_bytes([bytes[6], bytes[7]]);
    if flags & !flags_known != 0 {
        return Err(Error::Invalid(format!(
            "{what} flags {flags:#06x} are not supported"
        )));
    }
    Ok(())
}

/// The demonstrations of flat parts (S_i, then the Q_i rows and the X_i rows one after
/// another, as [`Batch::parts`]) one at a time: S_i, Q_i (S_i×U) and X_i (M×S_i).
fn each_demo<'a>(
    tasks: usize,
    traits: usize,
    species: &'a [u32],
    q: &'a [f64],
    x: &'a [u32],
) -> impl Iterator<Item = (usize, &'a [f64], &'a [u32])> + 'a {
    let (mut qo, mut xo) = (0, 0);
    species.iter().map(move |&s| {
        let s_n = s as usize;
        let demo = (s_n, &q[qo..qo + s_n * traits], &x[xo..xo + tasks * s_n]);
        qo += s_n * traits;
        xo += tasks * s_n;
        demo
    })
}

/// The length in bytes of the frame of `batch`.
pub fn demo_batch_len(batch: &Batch) -> usize {
    BatchWriter::frame_len(batch.tasks(), batch.traits(), batch.parts().0)
        .expect("a batch in memory fits")
}

/// Write the frame of `batch` into `out` (at least [`demo_batch_len`] bytes, for instance
/// a loaned shared-memory sample) and return its length. Padding bytes are written as 0.
///
/// Errors: [`Error::Invalid`] when `out` is too short or a dimension does not fit a u32.
pub fn write_demo_batch(origin: Origin, batch: &Batch, out: &mut [u8]) -> Result<usize> {
    let (species, q, x) = batch.parts();
    let (m_n, u_n) = (batch.tasks(), batch.traits());
    let mut w = BatchWriter::new(out, origin, m_n, u_n, species)?;
    for (_, q, x) in each_demo(m_n, u_n, species, q, x) {
        w.push_rows(q, x)?;
    }
    w.finish()
}

/// Writes a demonstration batch frame in place, one demonstration after another, into a
/// buffer the caller owns (for instance a loaned shared-memory sample of
/// [`BatchWriter::frame_len`] bytes): no intermediate copy of the batch. The values are
/// not checked here; the reader ([`BatchView::parse`]) checks them all.
///
/// ```
/// use muster::message::layout::{BatchView, BatchWriter, Origin};
/// // One demonstration: 2 tasks, 1 species, 2 traits.
/// let species = [1u32];
/// let mut buf = vec![0u8; BatchWriter::frame_len(2, 2, &species).unwrap()];
/// let mut w = BatchWriter::new(&mut buf, Origin::default(), 2, 2, &species).unwrap();
/// w.push_rows(&[1.0, 2.0], &[3, 1]).unwrap(); // Q is 1×2, X is 2×1 (row-major)
/// let len = w.finish().unwrap();
/// let view = BatchView::parse(&buf[..len]).unwrap();
/// assert_eq!((view.len(), view.tasks(), view.traits()), (1, 2, 2));
/// ```
#[derive(Debug)]
pub struct BatchWriter<'a> {
    out: &'a mut [u8],
    tasks: usize,
    traits: usize,
    /// Offset of the S_i array.
    species_at: usize,
    /// Next byte of the Q and X arrays.
    q_at: usize,
    x_at: usize,
    count: usize,
    next: usize,
    end: usize,
}

impl<'a> BatchWriter<'a> {
    /// The length of the frame of `species.len()` demonstrations of `tasks` tasks and
    /// `traits` traits with S_i = `species[i]`.
    ///
    /// Errors: [`Error::Invalid`] when the dimensions overflow.
    pub fn frame_len(tasks: usize, traits: usize, species: &[u32]) -> Result<usize> {
        let rows: usize = species.iter().map(|&s| s as usize).sum();
        offsets(tasks, traits, species.len(), rows)
            .map(|o| o[3])
            .ok_or_else(|| Error::Invalid("demonstration batch dimensions overflow".into()))
    }

    /// Start a frame in `out` (at least [`BatchWriter::frame_len`] bytes): the header, the
    /// S_i and the padding are written now, each demonstration by a push.
    ///
    /// Errors: [`Error::Invalid`] when `out` is too short, M or U is 0, an S_i is 0 or a
    /// dimension does not fit a u32.
    pub fn new(
        out: &'a mut [u8],
        origin: Origin,
        tasks: usize,
        traits: usize,
        species: &[u32],
    ) -> Result<BatchWriter<'a>> {
        if tasks == 0 || traits == 0 {
            return Err(Error::Invalid(
                "a demonstration batch needs at least one task and one trait".into(),
            ));
        }
        if let Some(i) = species.iter().position(|&s| s == 0) {
            return Err(Error::Invalid(format!("demonstration {i} has no species")));
        }
        let rows: usize = species.iter().map(|&s| s as usize).sum();
        let [s_off, q_off, x_off, end] = offsets(tasks, traits, species.len(), rows)
            .ok_or_else(|| Error::Invalid("demonstration batch dimensions overflow".into()))?;
        if out.len() < end {
            return Err(Error::Invalid(format!(
                "the frame needs {end} bytes, the buffer has {}",
                out.len()
            )));
        }
        let header = [
            u32_of(tasks, "tasks")?,
            u32_of(traits, "traits")?,
            u32_of(species.len(), "count")?,
            u32_of(rows, "rows")?,
        ];
        out[0..4].copy_from_slice(&DEMO_BATCH_MAGIC.to_ne_bytes());
        out[4..6].copy_from_slice(&DEMO_BATCH_VERSION.to_ne_bytes());
        out[6..8].fill(0);
        out[8..16].copy_from_slice(&origin.producer.to_ne_bytes());
        out[16..24].copy_from_slice(&origin.seq.to_ne_bytes());
        put_u32s(&mut out[24..40], header);
        put_u32s(&mut out[s_off..], species.iter().copied());
        out[s_off + 4 * species.len()..q_off].fill(0);
        out[x_off + 4 * tasks * rows..end].fill(0);
        Ok(BatchWriter {
            out,
            tasks,
            traits,
            species_at: s_off,
            q_at: q_off,
            x_at: x_off,
            count: species.len(),
            next: 0,
            end,
        })
    }

    /// S_i of the next demonstration (`None` when all are written).
    fn next_species(&self) -> Option<usize> {
        (self.next < self.count)
            .then(|| read_u32(self.out, self.species_at + 4 * self.next) as usize)
    }

    /// The checked S_i of the next demonstration for `q` and `x` of the given lengths.
    fn expect(&self, q_len: usize, x_len: usize) -> Result<usize> {
        let s_n = self.next_species().ok_or_else(|| {
            Error::Invalid(format!(
                "the frame holds {} demonstrations, all written",
                self.count
            ))
        })?;
        if q_len != s_n * self.traits || x_len != self.tasks * s_n {
            return Err(Error::Dimension(format!(
                "demonstration {}: expected Q of {s_n}×{} and X of {}×{s_n} values, got {q_len} and {x_len}",
                self.next, self.traits, self.tasks
            )));
        }
        Ok(s_n)
    }

    /// Write the next demonstration from row-major Q (S_i×U) and X (M×S_i).
    ///
    /// Errors: [`Error::Dimension`] when the lengths are not those of S_i of the header,
    /// [`Error::Invalid`] when every demonstration is already written.
    pub fn push_rows(&mut self, q: &[f64], x: &[u32]) -> Result<()> {
        self.expect(q.len(), x.len())?;
        self.put(q.len(), q.iter().copied(), x.len(), x.iter().copied());
        Ok(())
    }

    /// Write the next demonstration (its species count must be the header's S_i).
    pub fn push(&mut self, d: &Demonstration) -> Result<()> {
        if (d.tasks(), d.traits()) != (self.tasks, self.traits) {
            return Err(Error::Dimension(format!(
                "demonstration has {} tasks and {} traits, the frame {} and {}",
                d.tasks(),
                d.traits(),
                self.tasks,
                self.traits
            )));
        }
        let (s_n, m_n, u_n) = (d.species(), self.tasks, self.traits);
        self.expect(s_n * u_n, m_n * s_n)?;
        // nalgebra is column-major; the frame is row-major.
        let (q, x) = (d.q().as_slice(), d.x().as_slice());
        let q_rows = (0..s_n).flat_map(|sp| (0..u_n).map(move |u| q[sp + u * s_n]));
        let x_rows = (0..m_n).flat_map(|m| (0..s_n).map(move |sp| x[m + sp * m_n]));
        self.put(s_n * u_n, q_rows, m_n * s_n, x_rows);
        Ok(())
    }

    /// Write the next demonstration's `nq` Q values and `nx` X values (row-major, lengths
    /// already checked) and move on.
    fn put(
        &mut self,
        nq: usize,
        q: impl Iterator<Item = f64>,
        nx: usize,
        x: impl Iterator<Item = u32>,
    ) {
        put_f64s(&mut self.out[self.q_at..self.q_at + 8 * nq], q);
        put_u32s(&mut self.out[self.x_at..self.x_at + 4 * nx], x);
        self.q_at += 8 * nq;
        self.x_at += 4 * nx;
        self.next += 1;
    }

    /// The frame's length, once every demonstration is written.
    ///
    /// Errors: [`Error::Invalid`] when some are missing.
    pub fn finish(self) -> Result<usize> {
        if self.next != self.count {
            return Err(Error::Invalid(format!(
                "the frame holds {} demonstrations, {} written",
                self.count, self.next
            )));
        }
        Ok(self.end)
    }
}

/// The frame of `batch` in a new buffer.
pub fn encode_demo_batch(origin: Origin, batch: &Batch) -> Vec<u8> {
    let mut out = vec![0u8; demo_batch_len(batch)];
    write_demo_batch(origin, batch, &mut out).expect("the buffer has the frame's length");
    out
}

/// A demonstration batch read from its frame, checked whole (see the module
/// documentation); the arrays borrow the frame when it is 8-byte aligned.
#[derive(Debug, Clone)]
pub struct BatchView<'a> {
    /// Producer and sequence number.
    pub origin: Origin,
    tasks: usize,
    traits: usize,
    species: Cow<'a, [u32]>,
    q: Cow<'a, [f64]>,
    x: Cow<'a, [u32]>,
}

fn read_u32(b: &[u8], at: usize) -> u32 {
    u32::from_ne_bytes(b[at..at + 4].try_into().expect("4 bytes"))
}

fn read_u64(b: &[u8], at: usize) -> u64 {
    u64::from_ne_bytes(b[at..at + 8].try_into().expect("8 bytes"))
}

/// `v` as a frame's u32 field `what`, or an error naming it.
fn u32_of(v: usize, what: &str) -> Result<u32> {
    u32::try_from(v).map_err(|_| Error::Invalid(format!("{what} {v} does not fit a u32")))
}

/// Write `values` one after another from the start of `out`, native byte order (as many
/// as `out` holds).
fn put_f64s(out: &mut [u8], values: impl IntoIterator<Item = f64>) {
    for (c, v) in out.chunks_exact_mut(8).zip(values) {
        c.copy_from_slice(&v.to_ne_bytes());
    }
}

/// [`put_f64s`] for u32 values.
fn put_u32s(out: &mut [u8], values: impl IntoIterator<Item = u32>) {
    for (c, v) in out.chunks_exact_mut(4).zip(values) {
        c.copy_from_slice(&v.to_ne_bytes());
    }
}

/// The array of `T` in `bytes`, borrowed when aligned, else copied.
fn array<T: bytemuck::Pod>(bytes: &[u8]) -> Cow<'_, [T]> {
    match bytemuck::try_cast_slice(bytes) {
        Ok(s) => Cow::Borrowed(s),
        Err(_) => {
            let mut v = vec![T::zeroed(); bytes.len() / std::mem::size_of::<T>()];
            bytemuck::cast_slice_mut::<T, u8>(&mut v).copy_from_slice(bytes);
            Cow::Owned(v)
        }
    }
}

impl<'a> BatchView<'a> {
    /// Check a frame and read it in place.
    ///
    /// Errors ([`Error::Invalid`] unless said otherwise): shorter than the header, a wrong
    /// magic, an unknown layout version or flags; M or U of 0; a length other than the
    /// header says; S_i of 0 or species counts that do not add up to `rows`
    /// ([`Error::Dimension`]); a Q value that is not finite, negative or over
    /// [`MAX_VALUE`], or an aggregation over it (with the demonstration's index).
    pub fn parse(bytes: &'a [u8]) -> Result<BatchView<'a>> {
        check_header(
            bytes,
            "demonstration batch",
            (DEMO_BATCH_MAGIC, DEMO_BATCH_VERSION, 0),
            DEMO_BATCH_HEADER,
        )?;
        let origin = Origin {
            producer: read_u64(bytes, 8),
            seq: read_u64(bytes, 16),
        };
        let tasks = read_u32(bytes, 24) as usize;
        let traits = read_u32(bytes, 28) as usize;
        let count = read_u32(bytes, 32) as usize;
        let rows = read_u32(bytes, 36) as usize;
        if tasks == 0 || traits == 0 {
            return Err(Error::Invalid(
                "a demonstration batch needs at least one task and one trait".into(),
            ));
        }
        let [s_off, q_off, x_off, end] = offsets(tasks, traits, count, rows)
            .ok_or_else(|| Error::Invalid("demonstration batch dimensions overflow".into()))?;
        if bytes.len() != end {
            return Err(Error::Invalid(format!(
                "demonstration batch frame has {} bytes, its header says {end}",
                bytes.len()
            )));
        }
        let species: Cow<'a, [u32]> = array(&bytes[s_off..s_off + 4 * count]);
        let q: Cow<'a, [f64]> = array(&bytes[q_off..x_off]);
        let x: Cow<'a, [u32]> = array(&bytes[x_off..x_off + 4 * tasks * rows]);
        if let Some(i) = species.iter().position(|&s| s == 0) {
            return Err(Error::Dimension(format!(
                "demonstration {i} of the batch has no species"
            )));
        }
        let total: u64 = species.iter().map(|&s| s as u64).sum();
        if total != rows as u64 {
            return Err(Error::Dimension(format!(
                "the batch's species counts add up to {total}, its header says {rows} rows"
            )));
        }
        let view = BatchView {
            origin,
            tasks,
            traits,
            species,
            q,
            x,
        };
        view.check_values()?;
        Ok(view)
    }

    /// Q finite, ≥ 0, ≤ MAX_VALUE; each aggregation within MAX_VALUE. The common case
    /// costs two passes over the batch's flat arrays: every Q value at once, and a bound
    /// on every aggregation, `Y_mu ≤ max S_i · max X · max Q`; only when one of them fails
    /// is the batch checked demonstration by demonstration (which names the culprit).
    fn check_values(&self) -> Result<()> {
        let (q_ok, q_max) = q_range(&self.q);
        if q_ok {
            let x_max = self.x.iter().copied().max().unwrap_or(0) as f64;
            let s_max = self.species.iter().copied().max().unwrap_or(0) as f64;
            if s_max * x_max * q_max * (1.0 + 1e-9) <= MAX_VALUE {
                return Ok(());
            }
        }
        self.check_each()
    }

    /// [`BatchView::check_values`] one demonstration at a time: the first error, with the
    /// demonstration's index.
    fn check_each(&self) -> Result<()> {
        let (m_n, u_n) = (self.tasks, self.traits);
        let (species, q, x) = self.parts();
        for (i, (s_n, q, x)) in each_demo(m_n, u_n, species, q, x).enumerate() {
            // One pass: the first value that is not finite or negative, and the largest.
            let mut q_max = 0.0f64;
            let mut invalid = None;
            for (k, &v) in q.iter().enumerate() {
                if !(v.is_finite() && v >= 0.0) {
                    invalid = Some(k);
                    break;
                }
                q_max = q_max.max(v);
            }
            if let Some(k) = invalid {
                return Err(Error::Invalid(format!(
                    "demonstration {i}: q[{}][{}] = {} is not a finite value ≥ 0",
                    k / u_n,
                    k % u_n,
                    q[k]
                )));
            }
            if q_max > MAX_VALUE {
                let k = q
                    .iter()
                    .position(|&v| v > MAX_VALUE)
                    .expect("the largest is over");
                return Err(Error::Invalid(format!(
                    "demonstration {i}: q[{}][{}] = {} is over the largest trait value {MAX_VALUE:e}",
                    k / u_n,
                    k % u_n,
                    q[k]
                )));
            }
            // `Y_mu ≤ (Σ_s X_ms)·max Q`: when that bound (with a margin for rounding) is
            // within MAX_VALUE, no product is needed.
            let row_max = x
                .chunks_exact(s_n)
                .map(|r| r.iter().map(|&v| v as f64).sum::<f64>())
                .fold(0.0f64, f64::max);
            if row_max * q_max * (1.0 + 1e-9) <= MAX_VALUE {
                continue;
            }
            for m in 0..m_n {
                let row = &x[m * s_n..(m + 1) * s_n];
                for u in 0..u_n {
                    let y: f64 = (0..s_n).map(|sp| row[sp] as f64 * q[sp * u_n + u]).sum();
                    if !y.is_finite() || y > MAX_VALUE {
                        return Err(Error::Invalid(format!(
                            "demonstration {i}: the trait aggregation Y = XQ overflows at task {m}, trait {u} ({y:e} is over {MAX_VALUE:e})"
                        )));
                    }
                }
            }
        }
        Ok(())
    }

    /// Number of tasks M.
    pub fn tasks(&self) -> usize {
        self.tasks
    }
    /// Number of traits U.
    pub fn traits(&self) -> usize {
        self.traits
    }
    /// Number of demonstrations.
    pub fn len(&self) -> usize {
        self.species.len()
    }
    /// True when the batch holds no demonstration.
    pub fn is_empty(&self) -> bool {
        self.species.is_empty()
    }
    /// Whether the arrays are read in place (the frame was 8-byte aligned) rather than
    /// copied.
    pub fn in_place(&self) -> bool {
        matches!(
            (&self.species, &self.q, &self.x),
            (Cow::Borrowed(_), Cow::Borrowed(_), Cow::Borrowed(_))
        )
    }
    /// The flat parts, as [`Batch::parts`]: species counts, Q rows, X rows.
    pub fn parts(&self) -> (&[u32], &[f64], &[u32]) {
        (&self.species, &self.q, &self.x)
    }

    /// The demonstrations as owned values (for the paths that keep them: forgetting, the
    /// inverse learner), without availability (the frame carries none).
    pub fn demonstrations(&self) -> Result<Vec<Demonstration>> {
        let (m_n, u_n) = (self.tasks, self.traits);
        let (species, q, x) = self.parts();
        each_demo(m_n, u_n, species, q, x)
            .map(|(s_n, q, x)| {
                let q = nalgebra::DMatrix::from_row_slice(s_n, u_n, q);
                let x = nalgebra::DMatrix::from_row_slice(m_n, s_n, x);
                Demonstration::new(q, x, None)
            })
            .collect()
    }
}

pub mod allocate;
pub mod weights;

#[cfg(test)]
mod tests;
