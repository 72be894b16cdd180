//! numpy arrays in and out of the extension, read in place.
//!
//! Inputs are C-contiguous arrays of the extension's dtypes: float64 for traits, targets
//! and weights, int64 for agent counts. They are read through numpy's own buffer
//! (rust-numpy's read-only borrow), never as nested lists. The pure-Python layer
//! (python/muster/__init__.py) hands over arrays that already have that layout, and
//! copies anything else once (`numpy.ascontiguousarray`: other dtypes, strided views,
//! lists). Outputs are new arrays of row-major (C) layout.
//!
//! Convention: row `i` of an array is row `i` of the matrix (nalgebra stores columns
//! first, so reading an array into a matrix is one transposing copy, as reading the
//! wire's rows is).

use crate::errors::{dimension, invalid};
use nalgebra::DMatrix;
use numpy::{IntoPyArray, PyArray2, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::prelude::*;

/// The numbers of a read-only array, or an error naming `what` if it is not contiguous.
fn contiguous<'a, T: numpy::Element, D: numpy::ndarray::Dimension>(
    what: &str,
    a: &'a numpy::PyReadonlyArray<'_, T, D>,
) -> PyResult<&'a [T]> {
    a.as_slice().map_err(|_| {
        invalid(format!(
            "{what} must be a C-contiguous array (muster's Python layer copies other arrays)"
        ))
    })
}

/// A 2-d float64 array as a matrix.
pub(crate) fn matrix(what: &str, a: &PyReadonlyArray2<'_, f64>) -> PyResult<DMatrix<f64>> {
    let (r, c) = (a.shape()[0], a.shape()[1]);
    Ok(DMatrix::from_row_slice(r, c, contiguous(what, a)?))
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

/// Rows × columns of counts from a row-major slice.
fn count_matrix(what: &str, r: usize, c: usize, data: &[i64]) -> PyResult<DMatrix<u32>> {
    let mut m = DMatrix::zeros(r, c);
    for i in 0..r {
        for j in 0..c {
            m[(i, j)] = count(what, || format!("row {i}, column {j}"), data[i * c + j])?;
        }
    }
    Ok(m)
}

/// A 2-d int64 array of counts (X) as a matrix.
pub(crate) fn count_array(what: &str, a: &PyReadonlyArray2<'_, i64>) -> PyResult<DMatrix<u32>> {
    let (r, c) = (a.shape()[0], a.shape()[1]);
    count_matrix(what, r, c, contiguous(what, a)?)
}

/// The matrices of a 3-d float64 array, one per index of its first axis.
pub(crate) fn matrices(what: &str, a: &PyReadonlyArray3<'_, f64>) -> PyResult<Vec<DMatrix<f64>>> {
    let sh = a.shape();
    let (n, r, c) = (sh[0], sh[1], sh[2]);
    let data = contiguous(what, a)?;
    Ok((0..n)
        .map(|k| DMatrix::from_row_slice(r, c, &data[k * r * c..(k + 1) * r * c]))
        .collect())
}

/// The count matrices of a 3-d int64 array, one per index of its first axis.
pub(crate) fn count_arrays(
    what: &str,
    a: &PyReadonlyArray3<'_, i64>,
) -> PyResult<Vec<DMatrix<u32>>> {
    let sh = a.shape();
    let (n, r, c) = (sh[0], sh[1], sh[2]);
    let data = contiguous(what, a)?;
    (0..n)
        .map(|k| {
            count_matrix(
                &format!("{what}[{k}]"),
                r,
                c,
                &data[k * r * c..(k + 1) * r * c],
            )
        })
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
