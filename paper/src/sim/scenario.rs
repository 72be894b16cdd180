//! The scenarios of hidden trait weights `W*` ([`Scenario`]): the named ones and custom
//! weights, with their names and JSON forms.

use muster::error::{Error, Result};
use muster::matrix;
use nalgebra::DMatrix;
use std::fmt;
use std::str::FromStr;

/// The expert's hidden trait weights `W*`.
#[derive(Debug, Clone, PartialEq)]
pub enum Scenario {
    /// Only the second trait matters: `[0, 1, 0]` for every task.
    Single,
    /// Distinct weights: `[0.6, 0.3, 0.1]` for every task.
    Unique,
    /// One dominant trait, the others tied: `[0.8, 0.1, 0.1]` for every task.
    Equal,
    /// Close weights: `[0.5, 0.3, 0.2]` for every task.
    Close,
    /// The authors' shipped per-task setting: a dominant trait that differs per task,
    /// `[[0.1, 0.8, 0.1], [0.8, 0.1, 0.1], [0.1, 0.1, 0.8]]`.
    EqualPerm,
    /// User-given weights: one row (applied to every task) or one row per task.
    Custom(Vec<Vec<f64>>),
}

impl Scenario {
    /// The named scenarios, in the paper's order.
    pub const NAMED: [&'static str; 5] = ["single", "unique", "equal", "close", "equal_perm"];

    /// The weight rows for `tasks` tasks: a named scenario's row repeated (`equal_perm`'s
    /// three rows cycled); a custom
    /// scenario's single row repeated, or its rows as given (unchecked; see
    /// [`Scenario::weight_matrix`]).
    pub fn weights(&self, tasks: usize) -> Vec<Vec<f64>> {
        let row: Vec<f64> = match self {
            Scenario::Single => vec![0.0, 1.0, 0.0],
            Scenario::Unique => vec![0.6, 0.3, 0.1],
            Scenario::Equal => vec![0.8, 0.1, 0.1],
            Scenario::Close => vec![0.5, 0.3, 0.2],
            Scenario::EqualPerm => {
                let rows = [[0.1, 0.8, 0.1], [0.8, 0.1, 0.1], [0.1, 0.1, 0.8]];
                return (0..tasks).map(|m| rows[m % 3].to_vec()).collect();
            }
            Scenario::Custom(rows) if rows.len() == 1 => rows[0].clone(),
            Scenario::Custom(rows) => return rows.clone(),
        };
        vec![row; tasks]
    }

    /// The weights as a validated M×U matrix (finite, ≥ 0).
    pub fn weight_matrix(&self, tasks: usize, traits: usize) -> Result<DMatrix<f64>> {
        let w = matrix::from_rows("weights", &self.weights(tasks))?;
        matrix::check_shape("weights", &w, tasks, traits)?;
        matrix::check_nonneg_finite("weights", &w)?;
        Ok(w)
    }
}

impl fmt::Display for Scenario {
    /// The scenario's name, or a custom scenario's rows as JSON (parseable by `FromStr`).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Scenario::Single => f.write_str("single"),
            Scenario::Unique => f.write_str("unique"),
            Scenario::Equal => f.write_str("equal"),
            Scenario::Close => f.write_str("close"),
            Scenario::EqualPerm => f.write_str("equal_perm"),
            Scenario::Custom(rows) => {
                f.write_str(&serde_json::to_string(rows).map_err(|_| fmt::Error)?)
            }
        }
    }
}

impl FromStr for Scenario {
    type Err = Error;

    /// A name (`single`, `unique`, `equal`, `close`, `equal_perm`, case-insensitive) or
    /// custom weights as
    /// JSON: one row (`[0.5, 0.3, 0.2]`) or one row per task (`[[...], [...], [...]]`).
    fn from_str(s: &str) -> Result<Scenario> {
        let t = s.trim();
        match t.to_ascii_lowercase().as_str() {
            "single" => return Ok(Scenario::Single),
            "unique" => return Ok(Scenario::Unique),
            "equal" => return Ok(Scenario::Equal),
            "close" => return Ok(Scenario::Close),
            "equal_perm" => return Ok(Scenario::EqualPerm),
            _ => {}
        }
        if t.starts_with('[') {
            let rows = serde_json::from_str::<Vec<Vec<f64>>>(t)
                .or_else(|_| serde_json::from_str::<Vec<f64>>(t).map(|r| vec![r]))
                .map_err(|e| Error::Invalid(format!("custom weights {t:?}: {e}")))?;
            let w = matrix::from_rows("weights", &rows)?;
            matrix::check_nonneg_finite("weights", &w)?;
            return Ok(Scenario::Custom(rows));
        }
        Err(Error::Invalid(format!(
            "unknown scenario {t:?} (expected single, unique, equal, close, equal_perm or a JSON weight matrix)"
        )))
    }
}
