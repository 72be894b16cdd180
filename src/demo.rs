//! Demonstrations: one expert allocation `X` (M×S agents per task and species) of one team
//! `Q` (S×U traits per species), and the JSON Lines file format that carries them.
//!
//! File format (one JSON object per line, blank lines skipped):
//!
//! ```json
//! {"q": [[10.0, 5.0], [5.0, 20.0]], "x": [[2, 1], [0, 3]], "available": [2, 4]}
//! ```
//!
//! * `q` — S rows of U traits, each finite, ≥ 0 and ≤ [`MAX_VALUE`];
//! * `x` — M rows of S non-negative integer counts;
//! * `available` — optional, S counts; when present each species' total in `x` must not exceed it.
//!
//! The aggregation `Y = X Q` must stay ≤ [`MAX_VALUE`] too. Unknown fields are rejected. The same type serves JSON and bincode (via serde).

use crate::error::{Error, Location, Result};
use crate::matrix;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use std::io::BufRead;

/// The largest trait value, and the largest aggregated trait `(XQ)_mu`, a demonstration may
/// carry: 1e150, so that every sum of values and of squares the learner keeps (Welford,
/// shifted block sums) stays finite for any realistic number of demonstrations. Larger
/// finite values would overflow those sums and turn the learner's statistics into NaN
/// or ±inf for good (found by fuzzing, fuzz/decode_demos).
pub const MAX_VALUE: f64 = 1e150;

/// The serialized form of a [`Demonstration`], exactly as in files and on the wire.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DemonstrationDoc {
    /// Species-trait matrix, S rows of U traits.
    pub q: Vec<Vec<f64>>,
    /// Allocation, M rows of S counts.
    pub x: Vec<Vec<u32>>,
    /// Agents available per species (optional).
    #[serde(default)]
    pub available: Option<Vec<u32>>,
}

/// A validated demonstration: `q` is S×U (finite, ≥ 0), `x` is M×S.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "DemonstrationDoc", into = "DemonstrationDoc")]
pub struct Demonstration {
    q: DMatrix<f64>,
    x: DMatrix<u32>,
    available: Option<Vec<u32>>,
}

impl Demonstration {
    /// Validate and build a demonstration.
    pub fn new(q: DMatrix<f64>, x: DMatrix<u32>, available: Option<Vec<u32>>) -> Result<Self> {
        if q.nrows() == 0 || q.ncols() == 0 {
            return Err(Error::Invalid(
                "q must have at least one species and one trait".into(),
            ));
        }
        if x.nrows() == 0 {
            return Err(Error::Invalid("x must have at least one task".into()));
        }
        matrix::check_nonneg_finite("q", &q)?;
        if let Some(k) = q.iter().position(|&v| v > MAX_VALUE) {
            let (sp, u) = (k % q.nrows(), k / q.nrows());
            return Err(Error::Invalid(format!(
                "q[{sp}][{u}] = {} is over the largest trait value {MAX_VALUE:e}",
                q[k]
            )));
        }
        if x.ncols() != q.nrows() {
            return Err(Error::Dimension(format!(
                "x has {} species columns but q has {} species rows",
                x.ncols(),
                q.nrows()
            )));
        }
        if let Some(a) = &available {
            if a.len() != q.nrows() {
                return Err(Error::Dimension(format!(
                    "available has {} entries but q has {} species",
                    a.len(),
                    q.nrows()
                )));
            }
            for (s, &cap) in a.iter().enumerate() {
                let used: u64 = x.column(s).iter().map(|&v| v as u64).sum();
                if used > cap as u64 {
                    return Err(Error::Invalid(format!(
                        "x assigns {used} agents of species {s} but only {cap} are available"
                    )));
                }
            }
        }
        // Y = X Q is bounded too: large counts times a large trait overflow the
        // learner's sums (an infinite Y turned its statistics into NaN for good; found by
        // fuzz/decode_demos).
        let y = x.map(|v| v as f64) * &q;
        if let Some(k) = y.iter().position(|&v| !v.is_finite() || v > MAX_VALUE) {
            let (m, u) = (k % y.nrows(), k / y.nrows());
            return Err(Error::Invalid(format!(
                "the trait aggregation Y = XQ overflows at task {m}, trait {u} ({:e} is over {MAX_VALUE:e})",
                y[k]
            )));
        }
        Ok(Demonstration { q, x, available })
    }

    /// Species-trait matrix Q (S×U).
    pub fn q(&self) -> &DMatrix<f64> {
        &self.q
    }
    /// Allocation X (M×S).
    pub fn x(&self) -> &DMatrix<u32> {
        &self.x
    }
    /// Availability per species, when given.
    pub fn available(&self) -> Option<&[u32]> {
        self.available.as_deref()
    }
    /// Number of tasks M.
    pub fn tasks(&self) -> usize {
        self.x.nrows()
    }
    /// Number of species S.
    pub fn species(&self) -> usize {
        self.q.nrows()
    }
    /// Number of traits U.
    pub fn traits(&self) -> usize {
        self.q.ncols()
    }
    /// Trait aggregation Y = X Q (M×U).
    pub fn aggregation(&self) -> DMatrix<f64> {
        self.x.map(|v| v as f64) * &self.q
    }

    /// Parse one demonstration from JSON text.
    pub fn from_json(text: &str) -> Result<Self> {
        serde_json::from_str(text).map_err(json_error)
    }
}

/// Turn a serde_json error into a typed error. Validation errors raised by
/// [`Demonstration::new`] during deserialization come back as `Invalid`.
pub(crate) fn json_error(e: serde_json::Error) -> Error {
    match e.classify() {
        serde_json::error::Category::Data => Error::Invalid(e.to_string()),
        _ => Error::Parse(e.to_string()),
    }
}

impl TryFrom<DemonstrationDoc> for Demonstration {
    type Error = Error;
    fn try_from(d: DemonstrationDoc) -> Result<Self> {
        let q = matrix::from_rows("q", &d.q)?;
        let x = matrix::from_rows("x", &d.x)?;
        Demonstration::new(q, x, d.available)
    }
}

impl From<Demonstration> for DemonstrationDoc {
    fn from(d: Demonstration) -> Self {
        DemonstrationDoc {
            q: matrix::to_rows(&d.q),
            x: matrix::to_rows(&d.x),
            available: d.available,
        }
    }
}

/// Streams demonstrations from JSON Lines, one per non-blank line, with constant memory.
/// Errors carry the 1-based line number.
pub struct JsonLines<R> {
    reader: R,
    line: usize,
    buf: String,
    bytes: u64,
}

impl<R: BufRead> JsonLines<R> {
    /// Wrap a buffered reader.
    pub fn new(reader: R) -> Self {
        JsonLines {
            reader,
            line: 0,
            buf: String::new(),
            bytes: 0,
        }
    }
    /// Bytes consumed so far (for progress reporting).
    pub fn bytes_read(&self) -> u64 {
        self.bytes
    }
}

impl<R: BufRead> Iterator for JsonLines<R> {
    /// The 1-based line number and the demonstration, or a located error.
    type Item = Result<(usize, Demonstration)>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            self.buf.clear();
            self.line += 1;
            match self.reader.read_line(&mut self.buf) {
                Ok(0) => return None,
                Ok(n) => self.bytes += n as u64,
                Err(e) => {
                    return Some(Err(
                        Error::io("reading demonstrations", e).at(Location::Line(self.line))
                    ))
                }
            }
            let text = self.buf.trim();
            if text.is_empty() {
                continue;
            }
            return Some(
                Demonstration::from_json(text)
                    .map(|d| (self.line, d))
                    .map_err(|e| e.at(Location::Line(self.line))),
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_aggregates() {
        let d =
            Demonstration::from_json(r#"{"q": [[1, 2], [3, 4]], "x": [[1, 0], [2, 1]]}"#).unwrap();
        assert_eq!((d.tasks(), d.species(), d.traits()), (2, 2, 2));
        let y = d.aggregation();
        // Y = X Q: row 0 = q0 = [1, 2]; row 1 = 2*q0 + q1 = [5, 8].
        assert_eq!(matrix::to_rows(&y), vec![vec![1.0, 2.0], vec![5.0, 8.0]]);
    }

    #[test]
    fn rejects_bad_input_with_location() {
        let cases = [
            (r#"{"q": [[1, -2]], "x": [[1]]}"#, "q[0][1] is negative"),
            (r#"{"q": [[1, 2]], "x": [[-1]]}"#, "invalid value"),
            (
                r#"{"q": [[1, 2]], "x": [[1]], "extra": 1}"#,
                "unknown field",
            ),
            (r#"{"q": [[1, 2]], "x": [[1, 1]]}"#, "x has 2 species"),
            (r#"{"q": [[1, 2], [3]], "x": [[1, 1]]}"#, "ragged"),
            (r#"{"q": [[1e999]], "x": [[1]]}"#, "number out of range"),
            (
                r#"{"q": [[1]], "x": [[3]], "available": [2]}"#,
                "only 2 are available",
            ),
            (
                r#"{"q": [[1]], "x": [[1]], "available": [2, 3]}"#,
                "available has 2",
            ),
            (r#"{"q": [[1]], "x": [[1]"#, "EOF"),
        ];
        for (text, want) in cases {
            let e = Demonstration::from_json(text).unwrap_err().to_string();
            assert!(e.contains(want), "{text}: {e}");
        }
    }

    #[test]
    fn json_lines_skip_blank_and_name_line() {
        let text =
            "\n{\"q\": [[1]], \"x\": [[1]]}\n\n{\"q\": [[1]], \"x\": [[1], [2]], \"bad\": 0}\n";
        let items: Vec<_> = JsonLines::new(text.as_bytes()).collect();
        assert_eq!(items.len(), 2);
        assert_eq!(items[0].as_ref().unwrap().0, 2);
        let e = items[1].as_ref().unwrap_err().to_string();
        assert!(e.starts_with("line 4:"), "{e}");
    }

    #[test]
    fn bincode_round_trip_validates() {
        let d = Demonstration::from_json(r#"{"q": [[1, 2]], "x": [[1], [0]]}"#).unwrap();
        let cfg = bincode::config::standard();
        let bytes = bincode::serde::encode_to_vec(&d, cfg).unwrap();
        let (back, _): (Demonstration, usize) =
            bincode::serde::decode_from_slice(&bytes, cfg).unwrap();
        assert_eq!(back, d);
        let bad = DemonstrationDoc {
            q: vec![vec![-1.0]],
            x: vec![vec![1]],
            available: None,
        };
        let bytes = bincode::serde::encode_to_vec(&bad, cfg).unwrap();
        let r: std::result::Result<(Demonstration, usize), _> =
            bincode::serde::decode_from_slice(&bytes, cfg);
        assert!(r.is_err());
    }
}

/// A batch of demonstrations sharing M and U, stored flat (struct of arrays, row-major,
/// no per-demonstration allocation): the layout a learner ingests fastest and the one a
/// shared-memory transport can carry without pointers.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Batch {
    tasks: usize,
    traits: usize,
    /// S_i of each demonstration.
    species: Vec<u32>,
    /// Concatenated Q_i, each S_i×U row-major.
    q: Vec<f64>,
    /// Concatenated X_i, each M×S_i row-major.
    x: Vec<u32>,
}

impl Batch {
    /// An empty batch for M tasks and U traits.
    pub fn new(tasks: usize, traits: usize) -> Batch {
        Batch {
            tasks,
            traits,
            ..Batch::default()
        }
    }

    /// Append a validated demonstration; its M and U must match the batch.
    pub fn push(&mut self, d: &Demonstration) -> Result<()> {
        if d.tasks() != self.tasks || d.traits() != self.traits {
            return Err(Error::Dimension(format!(
                "demonstration has {} tasks and {} traits, the batch {} and {}",
                d.tasks(),
                d.traits(),
                self.tasks,
                self.traits
            )));
        }
        let s_n = d.species();
        self.species.push(s_n as u32);
        // nalgebra is column-major; the batch is row-major.
        let (q, x) = (d.q().as_slice(), d.x().as_slice());
        self.q.reserve(s_n * self.traits);
        for s in 0..s_n {
            self.q.extend((0..self.traits).map(|u| q[s + u * s_n]));
        }
        self.x.reserve(self.tasks * s_n);
        for m in 0..self.tasks {
            self.x.extend((0..s_n).map(|s| x[m + s * self.tasks]));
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
    /// The flat parts: species counts, concatenated Q rows, concatenated X rows.
    pub fn parts(&self) -> (&[u32], &[f64], &[u32]) {
        (&self.species, &self.q, &self.x)
    }
}
