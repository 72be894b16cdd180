//! What the bench prints: the lines for people, and the JSON document of `--json`.

use super::allocator::ServiceView;
use super::ingest::IngestFigures;
use super::round_trip::{RoundTripFigures, BLOCK, PAUSE};

/// The median and p99 of `v`.
pub(super) fn stats(mut v: Vec<f64>) -> (f64, f64) {
    v.sort_by(|a, b| a.total_cmp(b));
    let p = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    (p(0.5), p(0.99))
}

/// Where the human-readable lines go: stdout, or stderr when stdout carries the JSON.
#[derive(Clone, Copy)]
pub(super) struct Say {
    /// Whether stdout carries the JSON document.
    pub(super) json: bool,
}

impl Say {
    /// One line for people.
    pub(super) fn line(&self, s: impl std::fmt::Display) {
        if self.json {
            eprintln!("{s}");
        } else {
            println!("{s}");
        }
    }

    /// The median and p99 of the latencies `v` (µs), printed under `name`.
    pub(super) fn latency(&self, name: &str, v: Vec<f64>) -> (f64, f64) {
        let (m, p) = stats(v);
        self.line(format_args!(
            "{name:<58} median {m:>8.1} µs   p99 {p:>8.1} µs"
        ));
        (m, p)
    }
}

/// Everything one run measured, for the JSON document.
pub(super) struct Figures {
    /// `--iters`.
    pub(super) iters: usize,
    /// `--ingest-batches`.
    pub(super) ingest_batches: usize,
    /// The four round trips, paced, back to back and interleaved.
    pub(super) round_trips: RoundTripFigures,
    /// The allocator's own view of paced iceoryx2 requests.
    pub(super) inside: ServiceView,
    /// The allocator's work per fixed-layout request outside the solve, in one process.
    pub(super) served_overhead: f64,
    /// Median µs from demonstrations published to the weight update received.
    pub(super) demos_to_weights: f64,
    /// Median µs from the learner's publication to the allocator's apply.
    pub(super) publish_to_apply: f64,
    /// Learner ingest, in one process and over iceoryx2.
    pub(super) ingest: IngestFigures,
    /// The learner's and the allocator's peak RSS (KB) at the end.
    pub(super) rss_end: (Option<u64>, Option<u64>),
}

impl Figures {
    /// The JSON document `--json` prints on stdout.
    pub(super) fn json(&self) -> serde_json::Value {
        let RoundTripFigures {
            waiting,
            paced: [za, zb, ia, ib],
            paced_total: i_total,
            back_to_back: [bza, bzb, bia, bib],
            back_to_back_total: bi_total,
            interleaved: [mza, mzb, mia, mib],
        } = self.round_trips;
        let IngestFigures {
            inmem,
            inmem_view,
            produce,
            ref layout,
            ref bincode,
        } = self.ingest;
        serde_json::json!({
            "waiting": waiting,
            "iters": self.iters,
            "ingest_batches": self.ingest_batches,
            "ipc_ingest_demos_per_s": layout.rate(),
            "ipc_ingest_learner_cpu_share": layout.cpu_share,
            "ipc_ingest_bincode_demos_per_s": bincode.rate(),
            "inmem_ingest_demos_per_s": inmem,
            "inmem_layout_ingest_demos_per_s": inmem_view,
            "inmem_layout_write_demos_per_s": produce,
            "ipc_allocate_rtt_us_median": ia,
            "ipc_bare_rtt_us_median": ib,
            "ipc_allocate_total_rtt_us_median": i_total,
            "round_trip_pause_us": PAUSE.as_micros() as u64,
            "ipc_allocate_rtt_us_median_back_to_back": bia,
            "ipc_bare_rtt_us_median_back_to_back": bib,
            "ipc_allocate_total_rtt_us_median_back_to_back": bi_total,
            "zenoh_allocate_rtt_us_median_back_to_back": bza,
            "zenoh_bare_rtt_us_median_back_to_back": bzb,
            "ipc_allocate_rtt_us_median_interleaved": mia,
            "ipc_bare_rtt_us_median_interleaved": mib,
            "zenoh_allocate_rtt_us_median_interleaved": mza,
            "zenoh_bare_rtt_us_median_interleaved": mzb,
            "round_trip_block": BLOCK,
            "serve_outside_solve_us_median": self.served_overhead,
            "ipc_allocator_service_us_median": self.inside.service_us,
            "ipc_allocator_solve_us_median": self.inside.solve_us,
            "ipc_allocator_window_requests": self.inside.served,
            "zenoh_allocate_rtt_us_median": za,
            "zenoh_bare_rtt_us_median": zb,
            "ipc_demos_to_weights_us_median": self.demos_to_weights,
            "weights_publish_to_apply_us_median": self.publish_to_apply,
            "learner_peak_rss_kb": self.rss_end.0,
            "allocator_peak_rss_kb": self.rss_end.1,
        })
    }
}
