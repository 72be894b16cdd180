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

/// The stable, machine-readable kind of an [`Error`]: what wire error replies carry in
/// `{"error": {"kind", ...}}`, and what a client maps a remote error back from. One table
/// ([`ErrorKind::ALL`], [`ErrorKind::as_str`]) serves both directions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum ErrorKind {
    /// `invalid_input`: input that parses but breaks a rule.
    InvalidInput,
    /// `parse_error`: input that does not parse.
    ParseError,
    /// `dimension_mismatch`: dimensions that do not agree.
    DimensionMismatch,
    /// `infeasible`: constraints that cannot all hold.
    Infeasible,
    /// `no_model`: a model is needed and none is loaded.
    NoModel,
    /// `solver_error`: a numerical solver failed.
    SolverError,
    /// `timeout`: nobody answered in time.
    Timeout,
    /// `protocol_mismatch`: a peer speaks another protocol version.
    ProtocolMismatch,
    /// `limit_exceeded`: a configured limit was exceeded.
    LimitExceeded,
    /// `io_error`: a file or device operation failed.
    IoError,
    /// `transport_error`: zenoh or iceoryx2 failed (session, publisher, service, ...).
    TransportError,
    /// `internal_error`: the service is in a state it cannot serve from (e.g. a lock
    /// poisoned by an earlier panic).
    InternalError,
}

impl ErrorKind {
    /// Every kind, in declaration order.
    pub const ALL: [ErrorKind; 12] = [
        ErrorKind::InvalidInput,
        ErrorKind::ParseError,
        ErrorKind::DimensionMismatch,
        ErrorKind::Infeasible,
        ErrorKind::NoModel,
        ErrorKind::SolverError,
        ErrorKind::Timeout,
        ErrorKind::ProtocolMismatch,
        ErrorKind::LimitExceeded,
        ErrorKind::IoError,
        ErrorKind::TransportError,
        ErrorKind::InternalError,
    ];

    /// The wire string (`invalid_input`, ...).
    pub fn as_str(self) -> &'static str {
        match self {
            ErrorKind::InvalidInput => "invalid_input",
            ErrorKind::ParseError => "parse_error",
            ErrorKind::DimensionMismatch => "dimension_mismatch",
            ErrorKind::Infeasible => "infeasible",
            ErrorKind::NoModel => "no_model",
            ErrorKind::SolverError => "solver_error",
            ErrorKind::Timeout => "timeout",
            ErrorKind::ProtocolMismatch => "protocol_mismatch",
            ErrorKind::LimitExceeded => "limit_exceeded",
            ErrorKind::IoError => "io_error",
            ErrorKind::TransportError => "transport_error",
            ErrorKind::InternalError => "internal_error",
        }
    }

    /// The kind of a wire string; `None` for a string no kind has (a newer peer's).
    pub fn from_wire(s: &str) -> Option<ErrorKind> {
        ErrorKind::ALL.into_iter().find(|k| k.as_str() == s)
    }
}

impl fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// How a numerical solver stopped without an answer (clarabel's status, in muster's
/// words, so that no solver's type is part of muster's API).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum SolverStop {
    /// The time limit passed.
    MaxTime,
    /// The iteration limit passed.
    MaxIterations,
    /// The solver could not make progress (numerical trouble).
    NumericalError,
    /// The solver made too little progress to go on.
    InsufficientProgress,
    /// The solver found the problem infeasible (primal or dual).
    Infeasible,
    /// Any other status.
    Other,
}

/// Errors returned by the library.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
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
    /// A numerical solver failed; `stop` says how it stopped when it got that far
    /// (`MaxTime`, `NumericalError`, ...), the message says which solve and why.
    #[error("solver: {message}")]
    Solver {
        /// How the solver stopped, when it reported it.
        stop: Option<SolverStop>,
        /// What failed.
        message: String,
    },
    /// Nobody answered in time.
    #[error("timeout: {0}")]
    Timeout(String),
    /// A peer speaks another protocol version.
    #[error("protocol mismatch: {0}")]
    Protocol(String),
    /// A configured limit was exceeded.
    #[error("limit exceeded: {0}")]
    Limit(String),
    /// A transport (zenoh, iceoryx2) failed: what was being done, and the transport's own
    /// error as the source when there is one.
    #[error("transport: {context}")]
    Transport {
        /// What was being done, with the transport's message ("zenoh open: ...").
        context: String,
        /// The transport's error.
        #[source]
        source: Option<Box<dyn std::error::Error + Send + Sync + 'static>>,
    },
    /// A state the service cannot serve from, e.g. a lock poisoned by an earlier panic.
    #[error("internal: {0}")]
    Internal(String),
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
    /// The error's kind.
    pub fn error_kind(&self) -> ErrorKind {
        match self {
            Error::Invalid(_) => ErrorKind::InvalidInput,
            Error::Parse(_) => ErrorKind::ParseError,
            Error::Dimension(_) => ErrorKind::DimensionMismatch,
            Error::Infeasible(_) => ErrorKind::Infeasible,
            Error::NoModel(_) => ErrorKind::NoModel,
            Error::Solver { .. } => ErrorKind::SolverError,
            Error::Limit(_) => ErrorKind::LimitExceeded,
            Error::Protocol(_) => ErrorKind::ProtocolMismatch,
            Error::Timeout(_) => ErrorKind::Timeout,
            Error::Io { .. } => ErrorKind::IoError,
            Error::Transport { .. } => ErrorKind::TransportError,
            Error::Internal(_) => ErrorKind::InternalError,
            Error::At { source, .. } => source.error_kind(),
        }
    }

    /// Stable machine-readable kind, as used in wire error replies
    /// (`self.error_kind().as_str()`).
    pub fn kind(&self) -> &'static str {
        self.error_kind().as_str()
    }

    /// An error of `kind` with `message`, e.g. from a peer's error reply. An `io_error`
    /// becomes [`Error::Io`] with the message as context; a solver error has no status.
    pub fn from_kind(kind: ErrorKind, message: String) -> Error {
        match kind {
            ErrorKind::InvalidInput => Error::Invalid(message),
            ErrorKind::ParseError => Error::Parse(message),
            ErrorKind::DimensionMismatch => Error::Dimension(message),
            ErrorKind::Infeasible => Error::Infeasible(message),
            ErrorKind::NoModel => Error::NoModel(message),
            ErrorKind::SolverError => Error::Solver {
                stop: None,
                message,
            },
            ErrorKind::Timeout => Error::Timeout(message),
            ErrorKind::ProtocolMismatch => Error::Protocol(message),
            ErrorKind::LimitExceeded => Error::Limit(message),
            ErrorKind::IoError => Error::Io {
                context: message,
                source: std::io::Error::other("reported by the peer"),
            },
            ErrorKind::TransportError => Error::Transport {
                context: message,
                source: None,
            },
            ErrorKind::InternalError => Error::Internal(message),
        }
    }

    /// A solver failure, with how the solver stopped when known.
    pub fn solver(stop: Option<SolverStop>, message: impl Into<String>) -> Error {
        Error::Solver {
            stop,
            message: message.into(),
        }
    }

    /// A transport failure: `context` says what was being done (and the transport's
    /// message), `source` is the transport's error.
    pub fn transport(
        context: impl Into<String>,
        source: Option<Box<dyn std::error::Error + Send + Sync + 'static>>,
    ) -> Error {
        Error::Transport {
            context: context.into(),
            source,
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

/// Lock a mutex; a lock poisoned by a panic in an earlier holder is an
/// [`Error::Internal`] naming `what`, not a second panic.
pub fn lock<'a, T>(m: &'a std::sync::Mutex<T>, what: &str) -> Result<std::sync::MutexGuard<'a, T>> {
    m.lock().map_err(|_| {
        Error::Internal(format!(
            "the {what} lock is poisoned: an earlier request panicked while holding it"
        ))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_kind_round_trips_through_its_wire_string() {
        for k in ErrorKind::ALL {
            assert_eq!(ErrorKind::from_wire(k.as_str()), Some(k));
            assert_eq!(Error::from_kind(k, "m".into()).error_kind(), k);
            assert_eq!(
                serde_json::to_string(&k).unwrap(),
                format!("\"{}\"", k.as_str())
            );
        }
        assert_eq!(ErrorKind::from_wire("bogus"), None);
        let e = Error::Invalid("x".into()).at(Location::Line(3));
        assert_eq!(e.kind(), "invalid_input");
    }

    #[test]
    fn a_poisoned_lock_is_an_error() {
        let m = std::sync::Arc::new(std::sync::Mutex::new(1));
        let m2 = m.clone();
        let _ = std::thread::spawn(move || {
            let _g = m2.lock().unwrap();
            panic!("poison it");
        })
        .join();
        let e = lock(&m, "learner").unwrap_err();
        assert_eq!(e.error_kind(), ErrorKind::InternalError);
        assert!(e.to_string().contains("learner lock is poisoned"), "{e}");
    }
}
