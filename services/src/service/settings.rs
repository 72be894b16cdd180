//! Reading a service's settings file (TOML, see configs/learner.toml and
//! configs/allocator.toml). Unknown keys are refused with the file named.

use muster::error::{Error, Result};
use std::path::Path;

/// The settings in the TOML file at `path`, or the defaults without one.
///
/// Errors: [`Error::Io`] when the file cannot be read; [`Error::Invalid`] naming the file
/// and the key when it does not parse into `T` (unknown keys included, as every settings
/// type denies them).
pub fn load<T: serde::de::DeserializeOwned + Default>(path: Option<&Path>) -> Result<T> {
    match path {
        None => Ok(T::default()),
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .map_err(|e| Error::io(format!("reading {}", p.display()), e))?;
            toml::from_str(&text)
                .map_err(|e| Error::Invalid(format!("settings {}: {e}", p.display())))
        }
    }
}
