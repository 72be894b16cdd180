//! numpy arrays in and out of the extension, read in place.
//!
//! Inputs are arrays of the extension's dtypes: float64 for traits, targets and weights,
//! int64 for agent counts, of any strides. They are read through numpy's own buffer
//! (rust-numpy's read-only borrow), never as nested lists: a C-contiguous array in one
//! copy of its buffer, another one element by element. The pure-Python layer
//! (python/muster/__init__.py) converts anything else once (`numpy.asarray`: other dtypes,
//! lists). Outputs are new arrays of row-major (C) layout.
//!
//! Convention: row `i` of an array is row `i` of the matrix (nalgebra stores columns
//! first, so reading an array into a matrix is one transposing copy, as reading the
//! wire's rows is).

use crate::errors::{dimension, invalid};
use nalgebra::DMatrix;
use numpy::ndarray::ArrayView2;
use numpy::PyArrayMethods;
use numpy::{IntoPyArray, PyArray2, PyReadonlyArray2, PyReadonlyArray3};
use pyo3::prelude::*;

/// A 2-d float64 array as a matrix: one copy, straight from the array's buffer when it is
/// C-contiguous, element by element through its strides otherwise.
pub(crate) fn matrix(a: &PyReadonlyArray2<'_, f64>) -> DMatrix<f64> {
    let v = a.as_array();
    let (r, c) = v.dim();
    match v.as_slice() {
        Some(s) => DMatrix::from_row_slice(r, c, s),
        None => DMatrix::from_fn(r, c, |i, j| v[[i, j]]),
    }
}

/// Counts (agents, or agents per task and species) as `u32`, refusing negative values and
/// values over `u32::MAX` with the position of the first one.
fn count(what: &str, at: impl FnOnce() -> String, v: i64) -> PyResult<u32> {
    u32::try_from(v).map_err(|_| {
        invalid(format!(
            "{what} must hold non-negative integers of at most {}, got {v} at {}",
            u32::MAX,
            at()
        ))
    })
}

/// A list of counts (availability per species).
pub(crate) fn counts(what: &str, v: &[i64]) -> PyResult<Vec<u32>> {
    v.iter()
        .enumerate()
        .map(|(i, &c)| count(what, || format!("index {i}"), c))
        .collect()
}

/// A 2-d view of counts as a matrix of `u32`.
fn count_view(what: &str, v: ArrayView2<'_, i64>) -> PyResult<DMatrix<u32>> {
    let (r, c) = v.dim();
    let mut m = DMatrix::zeros(r, c);
    for i in 0..r {
        for j in 0..c {
            m[(i, j)] = count(what, || format!("row {i}, column {j}"), v[[i, j]])?;
        }
    }
    Ok(m)
}

/// A 2-d int64 array of counts (X) as a matrix.
pub(crate) fn count_array(what: &str, a: &PyReadonlyArray2<'_, i64>) -> PyResult<DMatrix<u32>> {
    count_view(what, a.as_array())
}

/// The matrices of a 3-d float64 array, one per index of its first axis.
pub(crate) fn matrices(a: &PyReadonlyArray3<'_, f64>) -> Vec<DMatrix<f64>> {
    let v = a.as_array();
    let (_, r, c) = v.dim();
    v.outer_iter()
        .map(|m| match m.as_slice() {
            Some(s) => DMatrix::from_row_slice(r, c, s),
            None => DMatrix::from_fn(r, c, |i, j| m[[i, j]]),
        })
        .collect()
}

/// The count matrices of a 3-d int64 array, one per index of its first axis.
pub(crate) fn count_arrays(
    what: &str,
    a: &PyReadonlyArray3<'_, i64>,
) -> PyResult<Vec<DMatrix<u32>>> {
    a.as_array()
        .outer_iter()
        .enumerate()
        .map(|(k, m)| count_view(&format!("{what}[{k}]"), m))
        .collect()
}

/// Rows of equal length (a model's Ŷ*, W, CV_obs) as a 2-d float64 array, each cell
/// through `value` (which maps an undefined CV to NaN).
pub(crate) fn rows_array<'py, T: Copy>(
    py: Python<'py>,
    rows: &[Vec<T>],
    value: impl Fn(T) -> f64,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let cols = rows.first().map_or(0, Vec::len);
    if rows.iter().any(|r| r.len() != cols) {
        return Err(dimension("ragged rows in a model".into()));
    }
    let flat: Vec<f64> = rows.iter().flatten().map(|&v| value(v)).collect();
    shaped(py, rows.len(), cols, flat)
}

/// A row-major vector as one new 2-d array (no second array object for a reshape).
fn shaped<T: numpy::Element>(
    py: Python<'_>,
    rows: usize,
    cols: usize,
    flat: Vec<T>,
) -> PyResult<Bound<'_, PyArray2<T>>> {
    let a = numpy::ndarray::Array2::from_shape_vec((rows, cols), flat)
        .map_err(|e| dimension(format!("an array of {rows}×{cols}: {e}")))?;
    Ok(a.into_pyarray(py))
}

/// A matrix of counts (X) as a 2-d int64 array.
pub(crate) fn counts_out<'py>(
    py: Python<'py>,
    x: &DMatrix<u32>,
) -> PyResult<Bound<'py, PyArray2<i64>>> {
    let (r, c) = x.shape();
    let flat: Vec<i64> = (0..r)
        .flat_map(|i| (0..c).map(move |j| i64::from(x[(i, j)])))
        .collect();
    shaped(py, r, c, flat)
}

/// `a` as a read-only float64 array of `D`'s dimensions: the array itself when it is one
/// (read in place), else `numpy.asarray(a, dtype=float64)` once (lists, other dtypes, a
/// foreign byte order). What numpy cannot convert, or an array of another number of
/// dimensions, is an `InvalidInputError` naming `what`.
pub(crate) fn f64_array<'py, D: numpy::ndarray::Dimension>(
    a: &Bound<'py, PyAny>,
    what: &str,
) -> PyResult<numpy::PyReadonlyArray<'py, f64, D>> {
    let borrowed = |arr: &Bound<'py, numpy::PyArray<f64, D>>| {
        arr.try_readonly()
            .map_err(|e| invalid(format!("{what}: the array is being written ({e})")))
    };
    if let Ok(arr) = a.cast::<numpy::PyArray<f64, D>>() {
        return borrowed(arr);
    }
    let py = a.py();
    let kwargs = pyo3::types::PyDict::new(py);
    kwargs.set_item("dtype", "float64")?;
    let converted = py
        .import("numpy")?
        .call_method("asarray", (a,), Some(&kwargs))
        .map_err(|e| invalid(format!("{what}: not an array of numbers ({e})")))?;
    match converted.cast::<numpy::PyArray<f64, D>>() {
        Ok(arr) => borrowed(arr),
        Err(_) => {
            let ndim: usize = converted.getattr("ndim")?.extract()?;
            let want = D::NDIM.unwrap_or(0);
            Err(invalid(format!("{what} must be {want}-d, got {ndim}-d")))
        }
    }
}

/// A sequence of counts (availability) from any Python sequence of integers, refused with
/// an `InvalidInputError` naming `what` when it is not one.
pub(crate) fn count_list(a: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<u32>> {
    let v: Vec<i64> = a
        .extract()
        .map_err(|e| invalid(format!("{what} must be a sequence of integers ({e})")))?;
    counts(what, &v)
}
