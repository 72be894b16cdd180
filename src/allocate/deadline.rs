//! Settings of one solve and when it must stop: the time limit, counted from a start
//! that a service sets to a request's arrival, a cancellation flag, and in the
//! deterministic mode a budget of work.
//!
//! **Work units.** Every phase of a solve asks its [`Deadline`] whether to stop at points
//! of its own work: a branch-and-bound node, an iteration of a task QP or of the
//! trait-space dual, a pass of the local search, 64 species of a descent sweep, 1024 nodes
//! of the table search, a part of the neighbourhood search. With
//! [`Options::work_limit`] set, each such check spends one unit of a budget shared by
//! the whole solve, and the phases divide that budget (not the time) among themselves;
//! as a single-threaded solve makes the same checks in the same order on every run, it
//! then gives the same answer to the same problem on any machine and under any load, as
//! long as the work budget and not the time limit ends it ([`super::Solution::timed_out`]
//! says which). A unit is not a fixed amount of time: measured on the 2-core dev machine
//! (`muster bench allocate --scale`, individual robots, release build), a second holds
//! 3.5–6·10⁵ units from M = 5, S = 30 to M = 20, S = 1000.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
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
    /// The deterministic mode: a budget of work units (see the [module
    /// documentation](self)) that the phases share instead of the time, on one thread
    /// (`threads` and `cores` are then ignored). The same problem and options give the
    /// same answer whenever the budget, not `time_limit`, stops the solve; the time limit
    /// still holds as the outer bound. None (the default): the phases share the time.
    pub work_limit: Option<u64>,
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
            work_limit: None,
        }
    }
}

impl Options {
    /// The deadline of a solve that starts now: `time_limit` from `started`, metered by
    /// `work_limit` when that is set.
    pub fn deadline(&self) -> Deadline {
        let start = self.started.unwrap_or_else(Instant::now);
        let at = start + self.time_limit;
        Deadline {
            start,
            at,
            cancel: self.cancel.clone(),
            halt: None,
            clock: Arc::new(Clock {
                limit: at,
                spent: AtomicU64::new(0),
                timed_out: AtomicBool::new(false),
            }),
            work: self.work_limit.map(|n| Work { start: 0, at: n }),
        }
    }

    /// The single-threaded solve, metered by `work_limit` (the deterministic mode).
    pub fn deterministic(&self) -> bool {
        self.work_limit.is_some()
    }
}

/// When a solve must stop: an instant, or earlier when its cancellation flag is set or,
/// metered, when its share of the work budget is spent. Phases of a solve get shares of
/// the time (of the work, metered) with [`Deadline::share`] and [`Deadline::of_rest`];
/// every share keeps the solve's one clock, so the solve's whole spending and whether its
/// limit was reached are read from any of them.
#[derive(Debug, Clone)]
pub struct Deadline {
    start: Instant,
    at: Instant,
    cancel: Option<Cancel>,
    /// A stop set by the solve itself (a phase no longer needed): not a time-out.
    halt: Option<Cancel>,
    clock: Arc<Clock>,
    /// The span of work units `[start, at)` of this share (metered solves only).
    work: Option<Work>,
}

/// What the shares of one solve's deadline have in common.
#[derive(Debug)]
struct Clock {
    /// The solve's own time limit (a share may end before it).
    limit: Instant,
    /// Work units spent (counted only when metered).
    spent: AtomicU64,
    /// Whether the time limit or a cancellation has stopped a phase.
    timed_out: AtomicBool,
}

#[derive(Debug, Clone, Copy)]
struct Work {
    start: u64,
    at: u64,
}

impl Deadline {
    /// A deadline `limit` from now, not cancellable.
    pub fn after(limit: Duration) -> Deadline {
        Options {
            time_limit: limit,
            ..Options::default()
        }
        .deadline()
    }

    /// Whether the time is up, the solve was cancelled or (metered) this share of the
    /// work is spent. Each call spends one work unit of a metered solve.
    #[inline]
    pub fn passed(&self) -> bool {
        if let Some(w) = self.work {
            let spent = self.clock.spent.fetch_add(1, Ordering::Relaxed) + 1;
            if spent >= w.at {
                return true;
            }
        }
        let now = Instant::now();
        if now >= self.at || self.cancelled() {
            if now >= self.clock.limit || self.cancelled() {
                self.clock.timed_out.store(true, Ordering::Relaxed);
            }
            return true;
        }
        self.halt.as_ref().is_some_and(Cancel::is_cancelled)
    }

    /// The same deadline, also passed once `halt` is set (when given): the solve's own
    /// stop of a phase it no longer needs, which is not a time-out.
    pub fn halted_by(self, halt: Option<&Cancel>) -> Deadline {
        Deadline {
            halt: halt.cloned().or(self.halt.clone()),
            ..self
        }
    }

    /// Whether the solve is metered (the deterministic mode): its phases must then decide
    /// by work, never by the time they measure.
    pub fn metered(&self) -> bool {
        self.work.is_some()
    }

    /// Work units spent by the whole solve so far (metered; `None` otherwise).
    pub fn work_spent(&self) -> Option<u64> {
        self.work.map(|_| self.clock.spent.load(Ordering::Relaxed))
    }

    /// Whether the solve's time limit or a cancellation has stopped one of its phases (or
    /// [`Deadline::note_timed_out`] said so).
    pub fn timed_out(&self) -> bool {
        self.clock.timed_out.load(Ordering::Relaxed)
    }

    /// Record that a phase cut its work short for lack of time (a decision by the clock
    /// that a metered solve cannot repeat exactly).
    pub fn note_timed_out(&self) {
        self.clock.timed_out.store(true, Ordering::Relaxed);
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

    /// The same deadline, ending once `fraction` (0..=1) of the time left now has passed
    /// (metered: of the work left; the time limit is then not divided).
    pub fn of_rest(&self, fraction: f64) -> Deadline {
        let fraction = fraction.clamp(0.0, 1.0);
        if let Some(w) = self.work {
            let spent = self.clock.spent.load(Ordering::Relaxed).min(w.at);
            let at = spent + ((w.at - spent) as f64 * fraction) as u64;
            return self.with_work(Work { start: w.start, at });
        }
        let now = Instant::now().min(self.at);
        let left = self.at.saturating_duration_since(now);
        Deadline {
            at: now + left.mul_f64(fraction),
            ..self.clone()
        }
    }

    /// The same deadline, ending once `fraction` (0..=1) of the whole span has passed
    /// (metered: of the whole work span; the time limit is then not divided).
    pub fn share(&self, fraction: f64) -> Deadline {
        let fraction = fraction.clamp(0.0, 1.0);
        if let Some(w) = self.work {
            let at = w.start + ((w.at - w.start) as f64 * fraction) as u64;
            return self.with_work(Work { start: w.start, at });
        }
        let span = self.at.saturating_duration_since(self.start);
        Deadline {
            at: self.start + span.mul_f64(fraction),
            ..self.clone()
        }
    }

    /// A deadline for a sub-solve starting now: at most `time` from now (not metered) or
    /// `work` more units (metered; the time limit is then not divided), and never later
    /// than this one. Its shares divide its own span.
    pub fn part(&self, time: Duration, work: u64) -> Deadline {
        let now = Instant::now();
        if let Some(w) = self.work {
            let spent = self.clock.spent.load(Ordering::Relaxed);
            let at = spent.saturating_add(work).min(w.at);
            return Deadline {
                start: now,
                ..self.with_work(Work { start: spent, at })
            };
        }
        Deadline {
            start: now,
            at: self.at.min(now + time),
            ..self.clone()
        }
    }

    fn with_work(&self, work: Work) -> Deadline {
        Deadline {
            work: Some(work),
            ..self.clone()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn metered(units: u64) -> Deadline {
        Options {
            time_limit: Duration::from_secs(60),
            work_limit: Some(units),
            ..Options::default()
        }
        .deadline()
    }

    /// Checks until a deadline passes (at most `cap`).
    fn checks_until_passed(d: &Deadline, cap: u64) -> u64 {
        (1..=cap).find(|_| d.passed()).unwrap_or(cap)
    }

    #[test]
    fn a_metered_deadline_passes_after_its_units_and_its_shares_divide_them() {
        let d = metered(1000);
        // A quarter of the whole span: passed at the 250th check.
        assert_eq!(checks_until_passed(&d.share(0.25), 10_000), 250);
        assert_eq!(d.work_spent(), Some(250));
        // Half of the 750 left: 375 more.
        assert_eq!(checks_until_passed(&d.of_rest(0.5), 10_000), 375);
        // A part of 100 units from here (625 spent): passed after 100 more checks.
        assert_eq!(checks_until_passed(&d.part(Duration::ZERO, 100), 10_000), 100);
        // The rest of the whole: 1000 − 725.
        assert_eq!(checks_until_passed(&d, 10_000), 275);
        // Work, not the clock, ended it.
        assert!(!d.timed_out());
        // A part never outlives its parent: 10⁶ units asked, none left.
        assert!(d.part(Duration::ZERO, 1_000_000).passed());
    }

    #[test]
    fn a_metered_deadline_still_stops_at_its_time_limit_and_says_so() {
        let d = Options {
            time_limit: Duration::ZERO,
            work_limit: Some(u64::MAX),
            ..Options::default()
        }
        .deadline();
        assert!(d.passed());
        assert!(d.timed_out());
        // A cancellation counts as a time-out; the solve's own halt does not.
        let c = Cancel::new();
        let halted = metered(1000).halted_by(Some(&c));
        assert!(!halted.passed());
        c.cancel();
        assert!(halted.passed());
        assert!(!halted.timed_out());
    }

    #[test]
    fn a_timed_deadline_counts_no_work_and_its_shares_do_not_time_out() {
        let d = Deadline::after(Duration::from_secs(60));
        assert_eq!(d.work_spent(), None);
        assert!(!d.metered());
        // A share already over is passed, but the solve's limit is not reached.
        let gone = d.share(0.0);
        assert!(gone.passed());
        assert!(!d.timed_out());
        assert!(Deadline::after(Duration::ZERO).passed());
    }
}
