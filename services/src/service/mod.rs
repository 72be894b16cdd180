//! The learner and allocator services, independent of transport: each takes encoded
//! messages and returns encoded answers, so the zenoh and iceoryx2 front ends
//! ([`crate::transport`]) and the tests drive the same logic.

pub mod allocator;
pub mod cli;
pub mod learner;
pub mod runtime;
pub mod state;

use serde::{Deserialize, Serialize};

/// Safe limits on what a service accepts; anything over gets a `limit_exceeded` error.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Limits {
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
    /// Largest `time_limit_ms` a request may ask for (longer ones are capped).
    pub max_time_limit_ms: u64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_payload_bytes: 16 << 20,
            max_batch: 100_000,
            max_tasks: 256,
            max_species: 4096,
            max_traits: 1024,
            max_time_limit_ms: 10_000,
        }
    }
}

impl Limits {
    /// Check M, S, U against the limits.
    pub fn check_shape(&self, tasks: usize, species: usize, traits: usize) -> muster::Result<()> {
        let over = |what: &str, n: usize, max: usize| {
            muster::Error::Limit(format!("{n} {what} is over the limit of {max}"))
        };
        if tasks > self.max_tasks {
            return Err(over("tasks", tasks, self.max_tasks));
        }
        if species > self.max_species {
            return Err(over("species", species, self.max_species));
        }
        if traits > self.max_traits {
            return Err(over("traits", traits, self.max_traits));
        }
        Ok(())
    }
}

/// Keys (zenoh key expressions and iceoryx2 service names) of one fleet.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Keys {
    /// `muster/<fleet>/demos`: demonstration batches (publish/subscribe).
    pub demos: String,
    /// `muster/<fleet>/weights`: weight updates (publish/subscribe).
    pub weights: String,
    /// `muster/<fleet>/model`: the latest model (query).
    pub model: String,
    /// `muster/<fleet>/allocate`: allocation requests (query / request-response).
    pub allocate: String,
    /// `muster/<fleet>/alive`: prefix of the services' zenoh liveliness tokens,
    /// `muster/<fleet>/alive/<role>/<id>` (see [`Keys::alive`]).
    pub alive: String,
}

impl Keys {
    /// The keys of `fleet`, which must be a single non-empty key chunk without wildcards.
    pub fn new(fleet: &str) -> muster::Result<Keys> {
        if fleet.is_empty()
            || fleet
                .chars()
                .any(|c| matches!(c, '/' | '*' | '$' | '?' | '#' | ' '))
        {
            return Err(muster::Error::Invalid(format!(
                "fleet name {fleet:?} must be one non-empty key chunk (no '/', '*', '$', '?', '#', spaces)"
            )));
        }
        let k = |s: &str| format!("muster/{fleet}/{s}");
        Ok(Keys {
            demos: k("demos"),
            weights: k("weights"),
            model: k("model"),
            allocate: k("allocate"),
            alive: k("alive"),
        })
    }

    /// The liveliness token of the service `role` (`learner`, `allocator`) with `id`;
    /// `id` may be `*` to match every instance.
    pub fn alive(&self, role: &str, id: &str) -> String {
        format!("{}/{role}/{id}", self.alive)
    }
}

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
