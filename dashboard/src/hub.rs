//! Where observations meet pages: the [`FleetView`] behind a lock, and a broadcast channel
//! of its [`Update`]s. An observation is applied and its updates sent under the one lock,
//! and a page subscribes under it too, so a page's snapshot plus the updates after it are
//! exactly the state: none missed, none applied twice.

use crate::fleet::{FleetView, Observation, Update};
use serde_json::Value;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use tokio::sync::broadcast;

/// Updates a slow page may fall behind by before it is sent a fresh snapshot instead.
const BACKLOG: usize = 256;

/// The shared state of the dashboard.
#[derive(Debug)]
pub struct Hub {
    view: Mutex<FleetView>,
    tx: broadcast::Sender<Update>,
    /// Messages on the bus the dashboard could not read (counted, logged, skipped).
    pub unreadable: AtomicU64,
}

impl Hub {
    /// A hub over an empty view of `fleet`.
    pub fn new(fleet: &str) -> Hub {
        Hub {
            view: Mutex::new(FleetView::new(fleet, muster::message::status::unix_ms())),
            tx: broadcast::channel(BACKLOG).0,
            unreadable: AtomicU64::new(0),
        }
    }

    fn view(&self) -> std::sync::MutexGuard<'_, FleetView> {
        // The view is only changed by `observe`, whose steps leave it whole; a panic
        // elsewhere while the lock was held cannot leave it half-written.
        self.view.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Apply an observation now and send its updates to the pages.
    pub fn observe(&self, o: Observation) {
        let mut view = self.view();
        for u in view.observe(o, muster::message::status::unix_ms()) {
            // No page listening is no error.
            let _ = self.tx.send(u);
        }
    }

    /// Count a message that could not be read, and tell the pages the new count.
    pub fn unreadable(&self) {
        let n = self.unreadable.fetch_add(1, Ordering::Relaxed) + 1;
        let _ = self.tx.send(Update {
            event: "unreadable",
            data: serde_json::json!({ "count": n }),
        });
    }

    /// The version of the model shown.
    pub fn model_version(&self) -> Option<u64> {
        self.view().model_version()
    }

    /// The whole state now and the updates from here on.
    pub fn subscribe(&self) -> (Value, broadcast::Receiver<Update>) {
        let view = self.view();
        let mut snap = view.snapshot();
        snap["unreadable"] = self.unreadable.load(Ordering::Relaxed).into();
        (snap, self.tx.subscribe())
    }
}
