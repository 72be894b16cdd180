//! `muster._muster`: the extension module behind the Python package `muster`. It wraps the
//! root crate's method (learning from demonstrations, the model, allocation); numpy arrays
//! go in and out as arrays, read in place (module `arrays`). python/muster/__init__.py
//! documents the API and converts other inputs. Errors are `MusterError` subclasses named
//! for the wire's error kinds, with the same messages (module `errors`).

mod allocate;
mod arrays;
mod errors;
mod learn;

use pyo3::prelude::*;

/// The extension module.
#[pymodule]
fn _muster(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(learn::weight_params, m)?)?;
    m.add_function(wrap_pyfunction!(allocate::allocate, m)?)?;
    m.add_function(wrap_pyfunction!(allocate::allocate_many, m)?)?;
    m.add_class::<learn::WeightParamsPy>()?;
    m.add_class::<learn::AccumulatorPy>()?;
    m.add_class::<learn::ModelPy>()?;
    m.add_class::<learn::ConfidencePy>()?;
    m.add_class::<allocate::AllocationPy>()?;
    errors::register(m)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
