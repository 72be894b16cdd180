//! The cores that concurrent solves share: a count of idle cores, taken by each request a
//! service works on and by each helper thread a solve starts, so that a solve only starts
//! a helper thread on a core nobody else is using.

use std::sync::atomic::{AtomicIsize, Ordering};
use std::sync::Arc;

/// Idle cores shared by solves (cloned handles count the same cores). A service makes one
/// with its machine's cores, [`occupy`](SpareCores::occupy)s one for each request it works
/// on, and gives it to the solves in [`super::Options::cores`]; a solve with
/// `threads ≥ 2` then starts its helper thread only when [`take`](SpareCores::take) finds
/// a core left over.
#[derive(Debug, Clone)]
pub struct SpareCores(Arc<AtomicIsize>);

/// One core held until dropped.
#[derive(Debug)]
pub struct CoreGuard(Arc<AtomicIsize>);

impl SpareCores {
    /// `cores` idle cores.
    pub fn new(cores: usize) -> SpareCores {
        SpareCores(Arc::new(AtomicIsize::new(cores as isize)))
    }

    /// The machine's cores (`std::thread::available_parallelism`, 1 when unknown).
    pub fn of_machine() -> SpareCores {
        SpareCores::new(std::thread::available_parallelism().map_or(1, |n| n.get()))
    }

    /// Hold a core whether or not one is idle (a request being worked on uses its
    /// worker's thread anyway): the count may go below zero.
    pub fn occupy(&self) -> CoreGuard {
        self.0.fetch_sub(1, Ordering::AcqRel);
        CoreGuard(self.0.clone())
    }

    /// Hold a core only if one is idle.
    pub fn take(&self) -> Option<CoreGuard> {
        self.0
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| (n > 0).then(|| n - 1))
            .ok()
            .map(|_| CoreGuard(self.0.clone()))
    }

    /// Idle cores now (negative when more threads work than there are cores).
    pub fn idle(&self) -> isize {
        self.0.load(Ordering::Acquire)
    }
}

impl Default for SpareCores {
    /// The machine's cores ([`SpareCores::of_machine`]).
    fn default() -> Self {
        SpareCores::of_machine()
    }
}

impl PartialEq for SpareCores {
    /// The same cores (handles of one count).
    fn eq(&self, o: &Self) -> bool {
        Arc::ptr_eq(&self.0, &o.0)
    }
}

impl Drop for CoreGuard {
    fn drop(&mut self) {
        self.0.fetch_add(1, Ordering::AcqRel);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cores_are_taken_only_when_idle_and_given_back_on_drop() {
        let cores = SpareCores::new(2);
        let a = cores.occupy();
        let b = cores.take().expect("one core was idle");
        assert_eq!(cores.idle(), 0);
        assert!(cores.take().is_none());
        let c = cores.occupy(); // a second request on a busy machine
        assert_eq!(cores.idle(), -1);
        drop((a, c));
        assert_eq!(cores.idle(), 1);
        drop(b);
        assert_eq!(cores.clone().idle(), 2);
    }
}
