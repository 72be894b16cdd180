//! Settings of one solve and when it must stop: the time limit, counted from a start
//! that a service sets to a request's arrival, and a cancellation flag.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Default time limit of an allocation, ms.
pub const DEFAULT_TIME_LIMIT_MS: u64 = 1000;

/// Settings of one solve.
#[derive(Debug, Clone)]
pub struct Options {
    /// Prove optimality by branch and bound (default) or stop after rounding and local search.
    pub exact: bool,
    /// Wall-clock limit of the whole solve: a feasible team comes first, then the
    /// relaxation, the local search and the branch and bound share what is left, and the
    /// solve returns the best team found and the best bound proven when it runs out.
    pub time_limit: Duration,
    /// Relative optimality gap at which the search stops.
    pub gap: f64,
    /// When the `time_limit` clock started (default: when the solve starts). A service
    /// sets it to the request's arrival, so that parsing and queueing count too.
    pub started: Option<Instant>,
    /// Set by the caller to stop the solve early (a client gone, a service shutting
    /// down): it then returns as at its deadline.
    pub cancel: Option<Cancel>,
    /// A feasible team the caller already knows (for instance the answer to the same
    /// team a moment ago), M×S. The squared objective's solver ([`super::solve`]) starts
    /// from it instead of its greedy team, and the tabulated searches (both objectives)
    /// from it when it beats their heuristic team, so that the search prunes against it
    /// from the first node; one that is infeasible for the problem (or of the wrong
    /// shape) is ignored, as it is by the task-norm objective's branch and bound on its
    /// relaxation. Default none.
    pub incumbent: Option<nalgebra::DMatrix<u32>>,
    /// Solve exact problems whose task boxes are small enough to tabulate on tabulated
    /// task costs ([`super::norms::solve_squared`]; the default). `false` sends them to
    /// the branch and bound as larger ones are (for tests and benchmarks of that path).
    pub tabulate: bool,
    /// Threads the solve may use (default 1). With 2 or more, a problem the branch and
    /// bound or the bounds do not settle at once gets the neighbourhood search on a
    /// second thread beside the bound (a portfolio: the reply takes the better team and
    /// the better bound); with 1 the same phases share one thread, the search after the
    /// bound. One thread and the same time gives the same answer to the same problem
    /// only as far as the phases' time shares allow: for reproducible results set a
    /// limit the solve does not reach (it then stops when proven or when no phase can
    /// improve).
    pub threads: usize,
    /// Idle cores shared with other solves (a service's): a helper thread starts only
    /// when one is idle. None (the default): `threads` alone decides.
    pub cores: Option<super::SpareCores>,
    /// Improve the team by large-neighbourhood search where the bounds do not settle it
    /// at once (default true; `false` skips the phase, for measurements of what it adds).
    pub neighbourhoods: bool,
}

/// A flag that stops the solves holding it: cloned into their [`Options`], set once by
/// whoever decides the answer is no longer wanted. Two handles are equal when they are
/// the same flag.
#[derive(Debug, Clone, Default)]
pub struct Cancel(Arc<AtomicBool>);

impl Cancel {
    /// A flag not set.
    pub fn new() -> Cancel {
        Cancel::default()
    }
    /// Set it: every solve holding it returns as at its deadline.
    pub fn cancel(&self) {
        self.0.store(true, Ordering::Relaxed);
    }
    /// Whether it is set.
    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

impl PartialEq for Cancel {
    fn eq(&self, o: &Self) -> bool {
        Arc::ptr_eq(&self.0, &o.0)
    }
}

impl Default for Options {
    fn default() -> Self {
        Options {
            exact: true,
            time_limit: Duration::from_millis(1000),
            gap: 1e-9,
            started: None,
            cancel: None,
            incumbent: None,
            tabulate: true,
            threads: 1,
            cores: None,
            neighbourhoods: true,
        }
    }
}

impl Options {
    /// The deadline of a solve that starts now.
    pub fn deadline(&self) -> Deadline {
        let start = self.started.unwrap_or_else(Instant::now);
        Deadline {
            start,
            at: start + self.time_limit,
            cancel: self.cancel.clone(),
        }
    }
}

/// When a solve must stop: an instant, or earlier when its cancellation flag is set.
/// Phases of a solve get shares of the time with [`Deadline::share`].
#[derive(Debug, Clone)]
pub struct Deadline {
    start: Instant,
    at: Instant,
    cancel: Option<Cancel>,
}

impl Deadline {
    /// A deadline `limit` from now, not cancellable.
    pub fn after(limit: Duration) -> Deadline {
        let start = Instant::now();
        Deadline {
            start,
            at: start + limit,
            cancel: None,
        }
    }

    /// Whether the time is up or the solve was cancelled.
    #[inline]
    pub fn passed(&self) -> bool {
        Instant::now() >= self.at || self.cancelled()
    }

    /// Whether the cancellation flag is set.
    pub fn cancelled(&self) -> bool {
        self.cancel.as_ref().is_some_and(Cancel::is_cancelled)
    }

    /// Time since the clock started.
    pub fn elapsed(&self) -> Duration {
        self.start.elapsed()
    }

    /// Time left (zero once passed or cancelled).
    pub fn left(&self) -> Duration {
        if self.cancelled() {
            return Duration::ZERO;
        }
        self.at.saturating_duration_since(Instant::now())
    }

    /// The same deadline, ending once `fraction` (0..=1) of the time left now has passed.
    pub fn of_rest(&self, fraction: f64) -> Deadline {
        let now = Instant::now().min(self.at);
        let left = self.at.saturating_duration_since(now);
        Deadline {
            start: self.start,
            at: now + left.mul_f64(fraction.clamp(0.0, 1.0)),
            cancel: self.cancel.clone(),
        }
    }

    /// The same deadline, ending once `fraction` (0..=1) of the whole span has passed.
    pub fn share(&self, fraction: f64) -> Deadline {
        let span = self.at.saturating_duration_since(self.start);
        Deadline {
            start: self.start,
            at: self.start + span.mul_f64(fraction.clamp(0.0, 1.0)),
            cancel: self.cancel.clone(),
        }
    }
}
