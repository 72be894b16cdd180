//! The package's exceptions: `MusterError` and one subclass per error kind of the wire,
//! each with `kind` set and the Rust error's message.

use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;

create_exception!(
    _muster,
    MusterError,
    PyException,
    "A muster error; `kind` says which (the wire's error kinds)."
);
create_exception!(
    _muster,
    InvalidInputError,
    MusterError,
    "invalid_input: a value or argument is not acceptable."
);
create_exception!(
    _muster,
    ParseError,
    MusterError,
    "parse_error: a document could not be read."
);
create_exception!(
    _muster,
    DimensionMismatchError,
    MusterError,
    "dimension_mismatch: shapes that do not agree."
);
create_exception!(
    _muster,
    InfeasibleError,
    MusterError,
    "infeasible: no team satisfies the constraints."
);
create_exception!(
    _muster,
    NoModelError,
    MusterError,
    "no_model: no model to take weights or a target from."
);
create_exception!(
    _muster,
    SolverError,
    MusterError,
    "solver_error: the relaxation's solver failed."
);
create_exception!(
    _muster,
    TimeoutError,
    MusterError,
    "timeout: no answer in time."
);
create_exception!(
    _muster,
    LimitExceededError,
    MusterError,
    "limit_exceeded: over a configured limit."
);
create_exception!(
    _muster,
    IoError,
    MusterError,
    "io_error: a file could not be read or written."
);

/// A muster error as the Python exception of its kind, with `kind` set.
pub(crate) fn py_err(e: muster::Error) -> PyErr {
    of_kind(e.kind(), e.to_string())
}

/// The Python exception of the wire's error `kind` (`MusterError` itself for a kind
/// without a class of its own), with `kind` set.
pub(crate) fn of_kind(kind: &str, msg: String) -> PyErr {
    let err = match kind {
        "invalid_input" => InvalidInputError::new_err(msg),
        "parse_error" => ParseError::new_err(msg),
        "dimension_mismatch" => DimensionMismatchError::new_err(msg),
        "infeasible" => InfeasibleError::new_err(msg),
        "no_model" => NoModelError::new_err(msg),
        "solver_error" => SolverError::new_err(msg),
        "timeout" => TimeoutError::new_err(msg),
        "limit_exceeded" => LimitExceededError::new_err(msg),
        "io_error" => IoError::new_err(msg),
        _ => MusterError::new_err(msg),
    };
    Python::attach(|py| {
        let _ = err.value(py).setattr("kind", kind);
    });
    err
}

/// The exception for an error reply of the wire (`kind`, `message`), as the package's
/// own errors are: used by `muster.bus` for the services' replies.
#[pyfunction]
pub(crate) fn error_of_kind(
    py: Python<'_>,
    kind: &str,
    message: String,
) -> Py<pyo3::exceptions::PyBaseException> {
    of_kind(kind, message).into_value(py)
}

pub(crate) fn invalid(msg: String) -> PyErr {
    py_err(muster::Error::Invalid(msg))
}

/// A dimension mismatch (`DimensionMismatchError`).
pub(crate) fn dimension(msg: String) -> PyErr {
    py_err(muster::Error::Dimension(msg))
}

/// Register the exceptions on the module.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add_function(wrap_pyfunction!(error_of_kind, m)?)?;
    m.add("MusterError", py.get_type::<MusterError>())?;
    m.add("InvalidInputError", py.get_type::<InvalidInputError>())?;
    m.add("ParseError", py.get_type::<ParseError>())?;
    m.add(
        "DimensionMismatchError",
        py.get_type::<DimensionMismatchError>(),
    )?;
    m.add("InfeasibleError", py.get_type::<InfeasibleError>())?;
    m.add("NoModelError", py.get_type::<NoModelError>())?;
    m.add("SolverError", py.get_type::<SolverError>())?;
    m.add("TimeoutError", py.get_type::<TimeoutError>())?;
    m.add("LimitExceededError", py.get_type::<LimitExceededError>())?;
    m.add("IoError", py.get_type::<IoError>())?;
    Ok(())
}
