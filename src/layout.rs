//! Fixed layouts of the local (shared-memory) path: messages that a process on the same
//! host writes as plain numbers and another reads in place, without decoding.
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
//! | 8 | u64 | producer id |
//! | 16 | u64 | sequence number |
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

use crate::demo::{Batch, MAX_VALUE};
use crate::error::{Error, Result};
use std::borrow::Cow;

/// Magic number of a demonstration batch frame (`DMSB` in little-endian bytes).
pub const DEMO_BATCH_MAGIC: u32 = 0x4253_4D44;
/// Layout version of demonstration batches.
pub const DEMO_BATCH_VERSION: u16 = 1;
/// Bytes of the header (before the arrays).
pub const DEMO_BATCH_HEADER: usize = 40;

/// Who sent a batch: the producer id and its sequence number (the acknowledged path's
/// exactly-once key).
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

/// Offsets of the three arrays and the total length, for `count` demonstrations of `rows`
/// species rows in all; `None` when it overflows `usize`.
fn offsets(tasks: usize, traits: usize, count: usize, rows: usize) -> Option<[usize; 4]> {
    let species = DEMO_BATCH_HEADER;
    let q = pad8(species.checked_add(count.checked_mul(4)?)?);
    let x = q.checked_add(rows.checked_mul(traits)?.checked_mul(8)?)?;
    let end = pad8(x.checked_add(tasks.checked_mul(rows)?.checked_mul(4)?)?);
    Some([species, q, x, end])
}

/// The length in bytes of the frame of `batch`.
pub fn demo_batch_len(batch: &Batch) -> usize {
    let (species, _, _) = batch.parts();
    let rows: usize = species.iter().map(|&s| s as usize).sum();
    offsets(batch.tasks(), batch.traits(), batch.len(), rows).expect("a batch in memory fits")[3]
}

/// Write the frame of `batch` into `out` (at least [`demo_batch_len`] bytes, for instance
/// a loaned shared-memory sample) and return its length. Padding bytes are written as 0.
///
/// Errors: [`Error::Invalid`] when `out` is too short or a dimension does not fit a u32.
pub fn write_demo_batch(origin: Origin, batch: &Batch, out: &mut [u8]) -> Result<usize> {
    let (species, q, x) = batch.parts();
    let rows: usize = species.iter().map(|&s| s as usize).sum();
    let [s_off, q_off, x_off, end] =
        offsets(batch.tasks(), batch.traits(), batch.len(), rows).expect("a batch in memory fits");
    if out.len() < end {
        return Err(Error::Invalid(format!(
            "the frame needs {end} bytes, the buffer has {}",
            out.len()
        )));
    }
    let u32_of = |v: usize, what: &str| {
        u32::try_from(v).map_err(|_| Error::Invalid(format!("{what} {v} does not fit a u32")))
    };
    let out = &mut out[..end];
    out.fill(0);
    out[0..4].copy_from_slice(&DEMO_BATCH_MAGIC.to_ne_bytes());
    out[4..6].copy_from_slice(&DEMO_BATCH_VERSION.to_ne_bytes());
    out[8..16].copy_from_slice(&origin.producer.to_ne_bytes());
    out[16..24].copy_from_slice(&origin.seq.to_ne_bytes());
    out[24..28].copy_from_slice(&u32_of(batch.tasks(), "tasks")?.to_ne_bytes());
    out[28..32].copy_from_slice(&u32_of(batch.traits(), "traits")?.to_ne_bytes());
    out[32..36].copy_from_slice(&u32_of(batch.len(), "count")?.to_ne_bytes());
    out[36..40].copy_from_slice(&u32_of(rows, "rows")?.to_ne_bytes());
    for (i, &s) in species.iter().enumerate() {
        out[s_off + 4 * i..s_off + 4 * i + 4].copy_from_slice(&s.to_ne_bytes());
    }
    for (i, &v) in q.iter().enumerate() {
        out[q_off + 8 * i..q_off + 8 * i + 8].copy_from_slice(&v.to_ne_bytes());
    }
    for (i, &v) in x.iter().enumerate() {
        out[x_off + 4 * i..x_off + 4 * i + 4].copy_from_slice(&v.to_ne_bytes());
    }
    Ok(end)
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
        if bytes.len() < DEMO_BATCH_HEADER {
            return Err(Error::Invalid(format!(
                "demonstration batch frame of {} bytes is shorter than its {DEMO_BATCH_HEADER}-byte header",
                bytes.len()
            )));
        }
        let magic = read_u32(bytes, 0);
        if magic != DEMO_BATCH_MAGIC {
            return Err(Error::Invalid(format!(
                "not a demonstration batch frame (magic {magic:#010x}, expected {DEMO_BATCH_MAGIC:#010x})"
            )));
        }
        let version = u16::from_ne_bytes([bytes[4], bytes[5]]);
        if version != DEMO_BATCH_VERSION {
            return Err(Error::Invalid(format!(
                "demonstration batch layout version {version} is not supported (this build reads {DEMO_BATCH_VERSION})"
            )));
        }
        let flags = u16::from_ne_bytes([bytes[6], bytes[7]]);
        if flags != 0 {
            return Err(Error::Invalid(format!(
                "demonstration batch flags {flags:#06x} are not supported"
            )));
        }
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

    /// Q finite, ≥ 0, ≤ MAX_VALUE; each aggregation within MAX_VALUE.
    fn check_values(&self) -> Result<()> {
        let (m_n, u_n) = (self.tasks, self.traits);
        let (mut qo, mut xo) = (0, 0);
        for (i, &s) in self.species.iter().enumerate() {
            let s_n = s as usize;
            let q = &self.q[qo..qo + s_n * u_n];
            let x = &self.x[xo..xo + m_n * s_n];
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
                qo += s_n * u_n;
                xo += m_n * s_n;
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
            qo += s_n * u_n;
            xo += m_n * s_n;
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
}

#[cfg(test)]
mod tests;
