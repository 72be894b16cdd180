//! The learner and allocator services. The cores ([`learner::Learner::handle`],
//! [`allocator::Allocator::serve_bytes`] and `apply_bytes`) take encoded messages and return
//! encoded answers and know no transport; [`runtime`] wires them to the zenoh and iceoryx2
//! front ends ([`crate::transport`]), which only move bytes; [`settings`] reads their
//! settings files; [`state`] is the learner's durable state.

pub mod allocator;
pub mod confidence;
pub mod inverse;
pub mod learner;
pub mod runtime;
pub mod settings;
pub mod state;

use serde::{Deserialize, Serialize};

/// What a learner accepts; anything over gets a `limit_exceeded` error
/// (`[limits]` of configs/learner.toml).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LearnerLimits {
    /// Largest payload, bytes.
    pub max_payload_bytes: usize,
    /// Most demonstrations in one batch.
    pub max_batch: usize,
    /// Most tasks M.
    pub max_tasks: usize,
    /// Most species S.
    pub max_species: usize,
    /// Most traits U.
    pub max_traits: usize,
}

impl Default for LearnerLimits {
    fn default() -> Self {
        LearnerLimits {
            max_payload_bytes: 16 << 20,
            max_batch: 100_000,
            max_tasks: 256,
            max_species: 4096,
            max_traits: 1024,
        }
    }
}

/// What an allocator accepts; anything over gets a `limit_exceeded` error
/// (`[limits]` of configs/allocator.toml).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AllocatorLimits {
    /// Largest payload, bytes.
    pub max_payload_bytes: usize,
    /// Most tasks M.
    pub max_tasks: usize,
    /// Most species S.
    pub max_species: usize,
    /// Most traits U.
    pub max_traits: usize,
    /// Largest `time_limit_ms` a request may ask for (longer ones are capped).
    pub max_time_limit_ms: u64,
    /// Largest problem M·S·U: setting a problem up and building its first team cost
    /// O(M·S·U) before any time limit can act (on the 2-core dev machine about 35 ms at
    /// M=20, S=1000, U=60 and 80 ms at the default limit, M=64, S=4000, U=62), so past it
    /// a request could not be answered in time.
    pub max_problem_size: u64,
}

impl Default for AllocatorLimits {
    fn default() -> Self {
        AllocatorLimits {
            max_payload_bytes: 16 << 20,
            max_tasks: 256,
            max_species: 4096,
            max_traits: 1024,
            max_time_limit_ms: 10_000,
            max_problem_size: 16_000_000,
        }
    }
}

/// Check M, S, U against the largest allowed (tasks, species, traits).
fn check_shape(
    max: (usize, usize, usize),
    tasks: usize,
    species: usize,
    traits: usize,
) -> muster::Result<()> {
    let over = |what: &str, n: usize, max: usize| {
        muster::Error::Limit(format!("{n} {what} is over the limit of {max}"))
    };
    if tasks > max.0 {
        return Err(over("tasks", tasks, max.0));
    }
    if species > max.1 {
        return Err(over("species", species, max.1));
    }
    if traits > max.2 {
        return Err(over("traits", traits, max.2));
    }
    Ok(())
}

impl LearnerLimits {
    /// Check M, S, U against the limits.
    pub fn check_shape(&self, tasks: usize, species: usize, traits: usize) -> muster::Result<()> {
        check_shape(
            (self.max_tasks, self.max_species, self.max_traits),
            tasks,
            species,
            traits,
        )
    }
}

impl AllocatorLimits {
    /// Check M, S, U and M·S·U against the limits.
    pub fn check_shape(&self, tasks: usize, species: usize, traits: usize) -> muster::Result<()> {
        check_shape(
            (self.max_tasks, self.max_species, self.max_traits),
            tasks,
            species,
            traits,
        )?;
        let size = (tasks as u64) * (species as u64) * (traits as u64);
        if size > self.max_problem_size {
            return Err(muster::Error::Limit(format!(
                "the problem has M·S·U = {tasks}·{species}·{traits} = {size}, over the limit of {} \
                 (max_problem_size): split the fleet or drop traits (top_k)",
                self.max_problem_size
            )));
        }
        Ok(())
    }
}

pub use muster::message::bus::Keys;

/// The id of a service instance: `explicit` when given, else `<role>-<host>-<pid>`, so
/// that replicas on different hosts (or containers) differ.
pub fn instance_id(role: &str, explicit: Option<&str>) -> String {
    if let Some(id) = explicit {
        return id.to_string();
    }
    let mut buf = [0u8; 256];
    // SAFETY: gethostname writes at most buf.len() bytes into our buffer.
    let rc = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) };
    let host = if rc == 0 {
        let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
        String::from_utf8_lossy(&buf[..end]).into_owned()
    } else {
        String::new()
    };
    // Key chunks may not hold wildcards or separators.
    let host: String = host
        .chars()
        .filter(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
        .collect();
    if host.is_empty() {
        format!("{role}-{}", std::process::id())
    } else {
        format!("{role}-{host}-{}", std::process::id())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_problem_size_is_limited_as_a_product() {
        let l = AllocatorLimits::default();
        assert!(l.check_shape(20, 1000, 60).is_ok());
        assert!(l.check_shape(256, 4096, 1).is_ok());
        let e = l.check_shape(256, 4096, 1024).unwrap_err();
        assert_eq!(e.kind(), "limit_exceeded");
        assert!(e.to_string().contains("max_problem_size"), "{e}");
    }
}
