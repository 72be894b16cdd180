//! Service status reports: what a learner or an allocator publishes about itself every
//! `status_interval_ms` (default 1000) on `muster/<fleet>/status/<role>/<id>`
//! ([`crate::message::bus::Keys::status`]), as JSON, for dashboards and monitoring.
//!
//! A report is `{"format": "muster.status/1", "role", "id", "seq", "uptime_ms",
//! "interval_ms", "published_ms", "model_version", "learner"?, "allocator"?}`: counters
//! since the service started, and for an allocator the requests of the last interval (the
//! *window*) with their latency percentiles and its last few allocations. Readers refuse
//! another `format` (and unknown fields), as for every muster message.
//!
//! Conventions:
//! * Percentiles are *nearest rank*: the p-th percentile of n sorted values is the value
//!   of rank ⌈p/100 · n⌉ (1-based), so it is always one of the values; none for an empty
//!   window.
//! * A window's latencies are in microseconds: `solve_us` as the reply's `solve_micros`,
//!   `service_us` from the request's arrival at the allocator to its reply being ready
//!   (queueing, decoding, solving, encoding; the network is not in it).
//! * The *gap* of an allocation is `(objective − lower_bound) / |objective|`, 0 when the
//!   objective is 0 (the optimum is proven at 0) and never below 0.

use crate::error::{Error, Result};
use crate::message::allocation::AllocateReply;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The format of a status report.
pub const STATUS_FORMAT: &str = "muster.status/1";

/// How many of its last allocations an allocator reports.
pub const RECENT_ALLOCATIONS: usize = 5;

/// Largest team (M·S cells) a report carries in full; a larger one is reported as its
/// non-zero cells only, at most this many.
pub const MAX_TEAM_CELLS: usize = 256;

/// A service's status report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Status {
    /// [`STATUS_FORMAT`].
    pub format: String,
    /// `learner` or `allocator`.
    pub role: String,
    /// The service's id, as in its liveliness token.
    pub id: String,
    /// Reports published by this service instance so far (1 for the first).
    pub seq: u64,
    /// Milliseconds since the service started.
    pub uptime_ms: u64,
    /// The service's reporting interval, milliseconds.
    pub interval_ms: u64,
    /// Wall-clock time of the report, milliseconds since the Unix epoch.
    pub published_ms: u64,
    /// Version of the model the service holds (the learner's latest, the one an allocator
    /// serves); none before any.
    pub model_version: Option<u64>,
    /// A learner's counters.
    #[serde(default)]
    pub learner: Option<LearnerReport>,
    /// An allocator's counters and traffic.
    #[serde(default)]
    pub allocator: Option<AllocatorReport>,
}

/// A learner's counters since it started.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LearnerReport {
    /// Demonstrations N in the model.
    pub demonstrations: u64,
    /// Batches with at least one accepted demonstration.
    pub batches: u64,
    /// Demonstrations accepted.
    pub accepted: u64,
    /// Demonstrations rejected.
    pub rejected: u64,
    /// Messages that could not be read at all.
    pub bad_messages: u64,
    /// Batches refused because the durable state could not be written.
    pub state_errors: u64,
    /// Accepted demonstrations the inverse learner could not learn from.
    pub inverse_errors: u64,
}

/// An allocator's counters since it started, and its traffic of the last interval.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AllocatorReport {
    /// Requests answered with an allocation.
    pub served: u64,
    /// Requests answered with an error.
    pub errors: u64,
    /// Error replies by kind (`invalid_input`, `no_model`, ...).
    pub errors_by_kind: BTreeMap<String, u64>,
    /// Weight updates applied.
    pub updates_applied: u64,
    /// Weight updates ignored (not newer, or unreadable).
    pub updates_ignored: u64,
    /// The requests of the last interval.
    pub window: Window,
    /// The last allocations served, newest last (at most [`RECENT_ALLOCATIONS`]).
    pub recent: Vec<RecentAllocation>,
}

/// The requests an allocator answered, and the weight updates it applied, in one reporting
/// interval.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Window {
    /// Length of the window, milliseconds (from the previous report).
    pub ms: u64,
    /// Requests answered with an allocation.
    pub served: u64,
    /// Requests answered with an error.
    pub errors: u64,
    /// Solve time of the allocations, µs.
    pub solve_us: Option<Percentiles>,
    /// Time from arrival to reply, µs.
    pub service_us: Option<Percentiles>,
    /// Weight updates applied in the window, over either transport.
    #[serde(default)]
    pub updates: u64,
    /// Of those, the ones applied from iceoryx2 shared memory (the fixed layout).
    #[serde(default)]
    pub updates_local: u64,
    /// Time from a weight update's publication by the learner to the moment it is in use
    /// here, µs, over the `updates_local` updates of the window that carry a publication
    /// stamp (the learner stamps every one; both ends read the host's `CLOCK_MONOTONIC`);
    /// none without any. Updates over zenoh carry no comparable clock and are not in it.
    ///
    /// `updates`, `updates_local` and `apply_us` are absent from the reports of allocators
    /// that predate them, and read as 0 and none.
    #[serde(default)]
    pub apply_us: Option<Percentiles>,
}

/// Nearest-rank percentiles of a set of values (see the module's conventions).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Percentiles {
    /// Median.
    pub p50: u64,
    /// 90th percentile.
    pub p90: u64,
    /// 99th percentile.
    pub p99: u64,
    /// Largest value.
    pub max: u64,
}

impl Percentiles {
    /// The percentiles of `values` (sorted in place); none when empty.
    pub fn of(values: &mut [u64]) -> Option<Percentiles> {
        if values.is_empty() {
            return None;
        }
        values.sort_unstable();
        let n = values.len();
        // Rank ⌈p·n/100⌉, 1-based, in integers.
        let at = |p: usize| values[(p * n).div_ceil(100).max(1) - 1];
        Some(Percentiles {
            p50: at(50),
            p90: at(90),
            p99: at(99),
            max: values[n - 1],
        })
    }
}

/// One allocation an allocator served.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecentAllocation {
    /// When it was answered, milliseconds since the Unix epoch.
    pub at_ms: u64,
    /// The model version used, if any.
    pub model_version: Option<u64>,
    /// What was minimised (`squared` or `task_norms`).
    pub objective_kind: crate::allocate::Objective,
    /// Which weights (`preference`, `no_preference`, `no_inherent_diversity`).
    pub method: crate::infer::Method,
    /// f(X).
    pub objective: f64,
    /// The proven lower bound.
    pub lower_bound: f64,
    /// The relative gap (see the module's conventions).
    pub gap: f64,
    /// Whether it was proven optimal.
    pub optimal: bool,
    /// Solve time, µs.
    pub solve_us: u64,
    /// Tasks M and species S of the team.
    pub tasks: usize,
    /// Species S.
    pub species: usize,
    /// The team as `[task, species, agents]` for every non-zero cell, in row-major order,
    /// at most [`MAX_TEAM_CELLS`] of them.
    pub team: Vec<[u32; 3]>,
    /// Whether `team` was cut at [`MAX_TEAM_CELLS`] cells.
    pub team_truncated: bool,
}

/// The relative gap of `objective` against `lower_bound` (see the module's conventions).
pub fn gap(objective: f64, lower_bound: f64) -> f64 {
    if objective == 0.0 || !objective.is_finite() || !lower_bound.is_finite() {
        return if objective == 0.0 { 0.0 } else { f64::NAN };
    }
    ((objective - lower_bound) / objective.abs()).max(0.0)
}

impl RecentAllocation {
    /// The report of `reply`, answered at `at_ms` with `objective_kind` and `method`.
    pub fn of(
        reply: &AllocateReply,
        objective_kind: crate::allocate::Objective,
        method: crate::infer::Method,
        at_ms: u64,
    ) -> RecentAllocation {
        let mut team = Vec::new();
        let mut truncated = false;
        'rows: for (m, row) in reply.x.iter().enumerate() {
            for (s, &n) in row.iter().enumerate() {
                if n == 0 {
                    continue;
                }
                if team.len() == MAX_TEAM_CELLS {
                    truncated = true;
                    break 'rows;
                }
                team.push([m as u32, s as u32, n]);
            }
        }
        RecentAllocation {
            at_ms,
            model_version: reply.model_version,
            objective_kind,
            method,
            objective: reply.objective,
            lower_bound: reply.lower_bound,
            gap: gap(reply.objective, reply.lower_bound),
            optimal: reply.optimal,
            solve_us: reply.solve_micros,
            tasks: reply.x.len(),
            species: reply.x.first().map_or(0, Vec::len),
            team,
            team_truncated: truncated,
        }
    }
}

impl Status {
    /// A report of no service yet: the format set, every other field empty, for a
    /// publisher to fill in.
    pub fn empty() -> Status {
        Status {
            format: STATUS_FORMAT.into(),
            role: String::new(),
            id: String::new(),
            seq: 0,
            uptime_ms: 0,
            interval_ms: 0,
            published_ms: 0,
            model_version: None,
            learner: None,
            allocator: None,
        }
    }

    /// Read a report from JSON, refusing another format.
    pub fn from_json(bytes: &[u8]) -> Result<Status> {
        let s: Status = serde_json::from_slice(bytes)
            .map_err(|e| Error::Parse(format!("status report: {e}")))?;
        if s.format != STATUS_FORMAT {
            return Err(Error::Protocol(format!(
                "status report of format {:?}, this build reads {STATUS_FORMAT:?}",
                s.format
            )));
        }
        Ok(s)
    }

    /// The report as JSON.
    pub fn to_json(&self) -> Vec<u8> {
        serde_json::to_vec(self).expect("a status report serialises")
    }
}

/// Milliseconds since the Unix epoch now (0 if the clock is before it).
pub fn unix_ms() -> u64 {
    unix_us() / 1000
}

/// Microseconds since the Unix epoch now (0 if the clock is before it).
pub fn unix_us() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::allocate::Objective;
    use crate::infer::Method;

    #[test]
    fn percentiles_are_nearest_rank_computed_by_hand() {
        assert_eq!(Percentiles::of(&mut []), None);
        let one = Percentiles::of(&mut [7]).unwrap();
        assert_eq!((one.p50, one.p90, one.p99, one.max), (7, 7, 7, 7));
        // 1..=10 shuffled: p50 is rank ⌈5⌉ = 5, p90 rank 9, p99 rank ⌈9.9⌉ = 10.
        let mut v = [4, 9, 1, 10, 3, 8, 2, 7, 6, 5];
        let p = Percentiles::of(&mut v).unwrap();
        assert_eq!((p.p50, p.p90, p.p99, p.max), (5, 9, 10, 10));
        // Four values: p50 rank 2, p90 rank ⌈3.6⌉ = 4.
        let p = Percentiles::of(&mut [40, 10, 30, 20]).unwrap();
        assert_eq!((p.p50, p.p90, p.p99), (20, 40, 40));
        // 200 values 1..=200: p99 is rank 198.
        let mut v: Vec<u64> = (1..=200).rev().collect();
        assert_eq!(Percentiles::of(&mut v).unwrap().p99, 198);
    }

    #[test]
    fn the_gap_is_relative_and_zero_at_a_zero_optimum() {
        assert_eq!(gap(2.0, 1.5), 0.25);
        assert_eq!(gap(0.0, 0.0), 0.0);
        assert_eq!(gap(1.0, 1.0 + 1e-12), 0.0); // a bound a hair above is no negative gap
        assert!(gap(f64::NAN, 0.0).is_nan());
    }

    fn reply(x: Vec<Vec<u32>>) -> AllocateReply {
        AllocateReply {
            x,
            objective: 4.0,
            lower_bound: 3.0,
            optimal: false,
            model_version: Some(3),
            traits_used: vec![0],
            solve_micros: 120,
        }
    }

    #[test]
    fn a_recent_allocation_keeps_the_non_zero_cells_of_the_team() {
        let r = RecentAllocation::of(
            &reply(vec![vec![0, 2, 0], vec![1, 0, 0]]),
            Objective::TaskNorms,
            Method::Preference,
            5,
        );
        assert_eq!(r.team, vec![[0, 1, 2], [1, 0, 1]]);
        assert_eq!((r.tasks, r.species, r.team_truncated), (2, 3, false));
        assert_eq!((r.gap, r.model_version, r.solve_us), (0.25, Some(3), 120));
        // A team of more cells than a report carries is cut, and says so.
        let big = RecentAllocation::of(
            &reply(vec![vec![1; 300]]),
            Objective::Squared,
            Method::NoPreference,
            5,
        );
        assert_eq!(big.team.len(), MAX_TEAM_CELLS);
        assert!(big.team_truncated);
    }

    #[test]
    fn reports_round_trip_through_json_and_other_formats_are_refused() {
        let s = Status {
            format: STATUS_FORMAT.into(),
            role: "allocator".into(),
            id: "a1".into(),
            seq: 1,
            uptime_ms: 10,
            interval_ms: 1000,
            published_ms: 1,
            model_version: Some(2),
            learner: None,
            allocator: Some(AllocatorReport {
                served: 3,
                errors_by_kind: [("no_model".to_string(), 1)].into(),
                errors: 1,
                recent: vec![RecentAllocation::of(
                    &reply(vec![vec![1]]),
                    Objective::Squared,
                    Method::Preference,
                    9,
                )],
                ..AllocatorReport::default()
            }),
        };
        assert_eq!(Status::from_json(&s.to_json()).unwrap(), s);
        let mut other = s.clone();
        other.format = "muster.status/2".into();
        let e = Status::from_json(&other.to_json()).unwrap_err();
        assert_eq!(e.kind(), "protocol_mismatch");
        let e = Status::from_json(br#"{"format": "muster.status/1", "x": 1}"#).unwrap_err();
        assert_eq!(e.kind(), "parse_error");
    }

    /// A window from an allocator that predates `apply_us` reads as one without it.
    #[test]
    fn a_window_without_apply_latencies_reads_as_none() {
        let w: Window = serde_json::from_str(
            r#"{"ms":5,"served":0,"errors":0,"solve_us":null,"service_us":null}"#,
        )
        .unwrap();
        assert_eq!(
            w,
            Window {
                ms: 5,
                ..Window::default()
            }
        );
    }
}
