//! The best team found so far, shared by the threads of one solve: the branch and bound
//! prunes against the neighbourhood search's teams, and the search continues from the
//! branch and bound's.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;

/// A team (flat, `x[m·S + s]`) and its objective, replaced only by a better one.
#[derive(Debug)]
pub struct SharedIncumbent {
    /// The objective's bits, read without the lock to tell whether there is news.
    f: AtomicU64,
    team: Mutex<(f64, Vec<u32>)>,
}

impl SharedIncumbent {
    /// Start with team `x` of value `f`.
    pub fn new(f: f64, x: Vec<u32>) -> SharedIncumbent {
        SharedIncumbent {
            f: AtomicU64::new(f.to_bits()),
            team: Mutex::new((f, x)),
        }
    }

    /// The shared objective.
    pub fn value(&self) -> f64 {
        f64::from_bits(self.f.load(Ordering::Acquire))
    }

    /// Bring `(f, x)` and the shared team level: the shared one takes the caller's when
    /// that is better, the caller's takes the shared one when that is better. Returns
    /// whether the caller's changed. Costs one atomic load when both are equal.
    pub fn exchange(&self, f: &mut f64, x: &mut Vec<u32>) -> bool {
        let shared = self.value();
        if *f == shared {
            return false;
        }
        let mut team = self.team.lock().unwrap_or_else(|p| p.into_inner());
        if *f < team.0 {
            *team = (*f, x.clone());
            self.f.store(f.to_bits(), Ordering::Release);
            false
        } else if team.0 < *f {
            *f = team.0;
            x.clone_from(&team.1);
            true
        } else {
            false
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_better_team_wins_both_ways() {
        let shared = SharedIncumbent::new(10.0, vec![1, 0]);
        // A better team is offered: the shared one takes it, the caller's stays.
        let (mut f, mut x) = (4.0, vec![0, 1]);
        assert!(!shared.exchange(&mut f, &mut x));
        assert_eq!(shared.value(), 4.0);
        // A worse caller gets the shared team.
        let (mut g, mut y) = (7.0, vec![1, 1]);
        assert!(shared.exchange(&mut g, &mut y));
        assert_eq!((g, y), (4.0, vec![0, 1]));
        // Level: nothing changes.
        assert!(!shared.exchange(&mut f, &mut x));
        assert_eq!((f, x), (4.0, vec![0, 1]));
    }
}
