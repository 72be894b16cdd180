//! Typed errors of the muster library.
//!
//! Every error has a stable machine-readable [`Error::kind`] (used in wire error replies
//! `{"error": {"kind", "message"}}`) and a human message that says *where* the problem is.

use std::fmt;

/// Result alias used throughout the library.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Where in an input a problem was found: a line of a JSON Lines file, an index in a batch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Location {
    /// 1-based line number in a JSON Lines input.
    Line(usize),
    /// 0-based index of an item in a batch or list.
    Index(usize),
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Location::Line(n) => write!(f, "line {n}"),
            Location::Index(i) => write!(f, "item {i}"),
        }
    }
}

/// Errors returned by the library.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Input that parses but breaks a rule: a NaN or negative trait, a ragged matrix, ...
    #[error("{0}")]
    Invalid(String),
    /// Input that does not parse (syntax, wrong types, unknown fields).
    #[error("{0}")]
    Parse(String),
    /// Dimensions that do not agree with each other or with a model.
    #[error("{0}")]
    Dimension(String),
    /// An allocation request whose constraints cannot all hold.
    #[error("infeasible: {0}")]
    Infeasible(String),
    /// A request that needs a model while none is loaded.
    #[error("no model: {0}")]
    NoModel(String),
    /// A numerical solver failed; the message says which and why.
    #[error("solver: {0}")]
    Solver(String),
    /// Nobody answered in time.
    #[error("timeout: {0}")]
    Timeout(String),
    /// A peer speaks another protocol version.
    #[error("protocol mismatch: {0}")]
    Protocol(String),
    /// A configured limit was exceeded.
    #[error("limit exceeded: {0}")]
    Limit(String),
    /// An I/O error, with what was being done.
    #[error("{context}: {source}")]
    Io {
        /// What was being done ("reading demos.jsonl").
        context: String,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// An error located in an input stream (line or item), wrapping the cause.
    #[error("{at}: {source}")]
    At {
        /// Where the error was found.
        at: Location,
        /// The cause.
        #[source]
        source: Box<Error>,
    },
}

impl Error {
    /// Stable machine-readable kind, as used in wire error replies.
    pub fn kind(&self) -> &'static str {
        match self {
            Error::Invalid(_) => "invalid_input",
            Error::Parse(_) => "parse_error",
            Error::Dimension(_) => "dimension_mismatch",
            Error::Infeasible(_) => "infeasible",
            Error::NoModel(_) => "no_model",
            Error::Solver(_) => "solver_error",
            Error::Limit(_) => "limit_exceeded",
            Error::Protocol(_) => "protocol_mismatch",
            Error::Timeout(_) => "timeout",
            Error::Io { .. } => "io_error",
            Error::At { source, .. } => source.kind(),
        }
    }

    /// Attach a location (line or index) to this error.
    pub fn at(self, at: Location) -> Error {
        Error::At {
            at,
            source: Box::new(self),
        }
    }

    /// Wrap an I/O error with context.
    pub fn io(context: impl Into<String>, source: std::io::Error) -> Error {
        Error::Io {
            context: context.into(),
            source,
        }
    }
}
