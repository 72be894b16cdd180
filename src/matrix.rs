//! Conversions between the nested-list form of matrices used on the wire and in files
//! (`[[row0...], [row1...]]`, row-major) and nalgebra's `DMatrix`, with validation.

use crate::error::{Error, Result};
use nalgebra::DMatrix;

/// Build an `rows × cols` matrix from nested rows, checking that the rows are not ragged
/// and that at least one row and one column exist. `name` is used in error messages.
pub fn from_rows<T: nalgebra::Scalar + Copy>(name: &str, rows: &[Vec<T>]) -> Result<DMatrix<T>> {
    let n = rows.len();
    if n == 0 {
        return Err(Error::Invalid(format!("{name} has no rows")));
    }
    let cols = rows[0].len();
    if cols == 0 {
        return Err(Error::Invalid(format!("{name} has no columns")));
    }
    for (i, r) in rows.iter().enumerate() {
        if r.len() != cols {
            return Err(Error::Invalid(format!(
                "{name} is ragged: row {i} has {} entries, row 0 has {cols}",
                r.len()
            )));
        }
    }
    Ok(DMatrix::from_fn(n, cols, |i, j| rows[i][j]))
}

/// The nested-rows form of a matrix (row-major).
pub fn to_rows<T: nalgebra::Scalar + Copy>(m: &DMatrix<T>) -> Vec<Vec<T>> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
        .collect()
}

/// Check that every entry is finite and ≥ 0; the error names the first bad entry.
pub fn check_nonneg_finite(name: &str, m: &DMatrix<f64>) -> Result<()> {
    for i in 0..m.nrows() {
        for j in 0..m.ncols() {
            let v = m[(i, j)];
            if !v.is_finite() {
                return Err(Error::Invalid(format!(
                    "{name}[{i}][{j}] is not finite ({v})"
                )));
            }
            if v < 0.0 {
                return Err(Error::Invalid(format!(
                    "{name}[{i}][{j}] is negative ({v})"
                )));
            }
        }
    }
    Ok(())
}

/// Check a matrix has the expected shape.
pub fn check_shape<T: nalgebra::Scalar>(
    name: &str,
    m: &DMatrix<T>,
    rows: usize,
    cols: usize,
) -> Result<()> {
    if m.nrows() != rows || m.ncols() != cols {
        return Err(Error::Dimension(format!(
            "{name} is {}×{}, expected {rows}×{cols}",
            m.nrows(),
            m.ncols()
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_ragged() {
        let rows = vec![vec![1.0, 2.0], vec![3.0, 4.0], vec![5.0, 6.0]];
        let m = from_rows("q", &rows).unwrap();
        assert_eq!(m.nrows(), 3);
        assert_eq!(m[(2, 1)], 6.0);
        assert_eq!(to_rows(&m), rows);
        let err = from_rows("q", &[vec![1.0], vec![1.0, 2.0]]).unwrap_err();
        assert!(err.to_string().contains("row 1 has 2"), "{err}");
        assert!(from_rows::<f64>("q", &[]).is_err());
        assert!(from_rows::<f64>("q", &[vec![]]).is_err());
    }

    #[test]
    fn nonneg_finite() {
        let m = from_rows("q", &[vec![1.0, -2.0]]).unwrap();
        let e = check_nonneg_finite("q", &m).unwrap_err().to_string();
        assert!(e.contains("q[0][1] is negative"), "{e}");
        let m = from_rows("q", &[vec![f64::NAN]]).unwrap();
        assert!(check_nonneg_finite("q", &m).is_err());
    }
}
