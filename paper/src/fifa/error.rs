//! The loader's errors ([`FifaError`]): I/O, malformed CSV, missing or repeated columns,
//! bad values and unknown positions.

use std::path::{Path, PathBuf};

/// Errors from loading `players_20.csv`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum FifaError {
    /// The file could not be opened.
    #[error("cannot open FIFA data file {}: {source}", path.display())]
    Io {
        /// The path given to [`Dataset::load`](super::Dataset::load).
        path: PathBuf,
        /// The underlying I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The CSV itself is malformed (unequal field counts, invalid UTF-8, read error, ...).
    /// `line` is the 1-based line number where the csv crate located the problem, if known.
    #[error("malformed FIFA CSV{}: {source}", line.map(|l| format!(" at line {l}")).unwrap_or_default())]
    Csv {
        /// 1-based line number, if known.
        line: Option<u64>,
        /// The underlying csv error.
        #[source]
        source: csv::Error,
    },
    /// A required column is absent from the header under every accepted name.
    #[error("{}: no column for \"{column}\" (looked for: {})", origin(path), aliases.join(", "))]
    MissingColumn {
        /// The file, when loaded with [`Dataset::load`](super::Dataset::load); `None` from [`Dataset::from_reader`](super::Dataset::from_reader).
        path: Option<PathBuf>,
        /// The column looked for (`"id"`, `"name"`, `"nationality"`, `"team_position"`,
        /// `"overall"` or a [`TRAIT_NAMES`](super::TRAIT_NAMES) entry).
        column: &'static str,
        /// The header names accepted for it, in order of preference.
        aliases: Vec<&'static str>,
    },
    /// The header name chosen for a required column appears more than once (ambiguous).
    #[error(
        "{}: column \"{column}\" appears more than once in the header",
        origin(path)
    )]
    DuplicateColumn {
        /// The file, when loaded with [`Dataset::load`](super::Dataset::load); `None` from [`Dataset::from_reader`](super::Dataset::from_reader).
        path: Option<PathBuf>,
        /// The repeated header name, as spelt in the file.
        column: &'static str,
    },
    /// A value could not be parsed (after trimming whitespace).
    #[error("FIFA CSV line {line}, column `{column}`: invalid value {value:?} ({expected})")]
    BadValue {
        /// 1-based line number in the file (header is line 1).
        line: u64,
        /// Name of the offending column, as spelt in the file (e.g. `sofifa_id`).
        column: &'static str,
        /// The offending value as found (trimmed).
        value: String,
        /// What was expected, e.g. `"unsigned integer"`.
        expected: &'static str,
    },
    /// A kept player has a `team_position` that is none of the 27 known codes.
    #[error("FIFA CSV line {line}: unknown team_position {value:?} for a kept player")]
    UnknownPosition {
        /// 1-based line number in the file (header is line 1).
        line: u64,
        /// The unrecognised `team_position` value.
        value: String,
    },
}

/// Where a header error comes from, for messages: the file, or `FIFA CSV` for a reader.
fn origin(path: &Option<PathBuf>) -> String {
    path.as_ref()
        .map_or_else(|| "FIFA CSV".to_owned(), |p| p.display().to_string())
}

impl FifaError {
    /// Records the file a header error was found in (other errors are returned unchanged).
    pub(super) fn in_file(mut self, file: &Path) -> Self {
        if let FifaError::MissingColumn { path, .. } | FifaError::DuplicateColumn { path, .. } =
            &mut self
        {
            *path = Some(file.to_path_buf());
        }
        self
    }
}

impl From<csv::Error> for FifaError {
    fn from(source: csv::Error) -> Self {
        let line = source.position().map(|p| p.line());
        FifaError::Csv { line, source }
    }
}
