//! The round-trip comparison: allocations over zenoh and iceoryx2 next to the bare
//! transports (the echo server's replies of the same payload), paced, back to back and
//! interleaved.

use super::report::Say;
use anyhow::Result;
use muster::message::allocation::AllocateRequest;
use muster::message::bus::Encoding;
use muster_services::client::Client;
use muster_services::transport::ipc::IpcClient;
use muster_services::transport::net::zenoh_encoding;
use std::time::{Duration, Instant};
use zenoh::Wait;

/// The round trips of [`RoundTrips::once`], by kind.
const ROUND_TRIPS: [&str; 4] = [
    "zenoh allocate round trip minus solve time",
    "zenoh bare get, same payload (echo server)",
    "iceoryx2 allocate round trip minus solve time",
    "iceoryx2 bare request-response, same payload (echo)",
];

/// Requests of one kind per block in the round-trip comparison.
pub(super) const BLOCK: usize = 50;

/// The pause before each request of the paced blocks: long enough for every server to
/// have gone back to sleep, so that each request wakes its server (what a client that
/// asks now and then sees, and the same for the allocator and the echo server).
pub(super) const PAUSE: Duration = Duration::from_micros(200);

/// Rounds of the four kinds the interleaved comparison runs first, to warm up.
const INTERLEAVED_WARM_UP: usize = 100;

/// The four round trips the bench compares, on their clients.
pub(super) struct RoundTrips<'a> {
    /// The allocator's fleet over zenoh.
    pub(super) client: &'a Client,
    /// The echo server's fleet over zenoh.
    pub(super) echo: &'a Client,
    /// The allocator over iceoryx2.
    pub(super) local: &'a IpcClient,
    /// The echo server over iceoryx2.
    pub(super) local_echo: &'a IpcClient,
    /// The request every allocation sends.
    pub(super) req: &'a AllocateRequest,
    /// `req` as a bincode frame, what the zenoh echo gets.
    pub(super) frame: &'a [u8],
    /// `req` in the fixed layout, what the iceoryx2 echo gets.
    pub(super) layout_frame: &'a [u8],
}

/// The medians (µs) of the comparison, each array by kind in the order of [`ROUND_TRIPS`]
/// (zenoh allocate, zenoh bare, iceoryx2 allocate, iceoryx2 bare), the allocations' solve
/// subtracted.
#[derive(Clone, Copy)]
pub(super) struct RoundTripFigures {
    /// How the services wait for requests (busy-polling or event wake-ups).
    pub(super) waiting: &'static str,
    /// In blocks of one kind, each request after [`PAUSE`].
    pub(super) paced: [f64; 4],
    /// The paced iceoryx2 allocations, solve included.
    pub(super) paced_total: f64,
    /// In blocks of one kind, back to back.
    pub(super) back_to_back: [f64; 4],
    /// The back-to-back iceoryx2 allocations, solve included.
    pub(super) back_to_back_total: f64,
    /// One request of each kind in turn.
    pub(super) interleaved: [f64; 4],
}

impl RoundTrips<'_> {
    /// The four round trips, timed one kind after the other in blocks of [`BLOCK`]
    /// requests (after one block of each to warm up): paced, each request after a pause
    /// in which its server goes back to sleep, so that every request pays one wake-up,
    /// the allocator's and the echo server's alike; back to back, where a request often
    /// comes while its server is still finishing the last one and needs no wake-up (the
    /// faster the server's own work, the less often: this favours the allocator over the
    /// echo); and interleaved request by request, where each request follows three of
    /// other kinds and so meets caches and a scheduler that the other processes just
    /// used. Printed once all are timed.
    pub(super) fn compare(&self, iters: usize, busy: bool, say: Say) -> Result<RoundTripFigures> {
        let (paced, paced_total) = self.blocks(iters, Some(PAUSE))?;
        let (blocks, blocks_total) = self.blocks(iters, None)?;
        let mixed = self.interleaved(iters)?;
        let waiting = if busy {
            "services busy-polling"
        } else {
            "event wake-ups"
        };
        say.line(format_args!(
            "in blocks of {BLOCK} requests of one kind, each after a pause of {} µs (the server asleep when it comes):",
            PAUSE.as_micros()
        ));
        let paced = report_kinds(say, paced, "", waiting);
        let (paced_total, _) =
            say.latency("iceoryx2 allocate round trip, solve included", paced_total);
        say.line(format_args!(
            "in blocks of {BLOCK} requests of one kind, back to back (a request may come before the server sleeps again):"
        ));
        let back_to_back = report_kinds(say, blocks, ", back to back", waiting);
        let (back_to_back_total, _) =
            say.latency("iceoryx2 allocate round trip, solve included", blocks_total);
        say.line("interleaved, one request of each kind in turn:");
        let interleaved = report_kinds(say, mixed, ", interleaved", waiting);
        Ok(RoundTripFigures {
            waiting,
            paced,
            paced_total,
            back_to_back,
            back_to_back_total,
            interleaved,
        })
    }

    /// Round trips of each kind in blocks of [`BLOCK`] (after one block of each to warm
    /// up), `pause` before each request when given: each kind's times minus the solve,
    /// and the iceoryx2 allocations' whole times.
    fn blocks(&self, iters: usize, pause: Option<Duration>) -> Result<([Vec<f64>; 4], Vec<f64>)> {
        let mut blocks: [Vec<f64>; 4] = Default::default();
        let mut total_ipc = Vec::new();
        for round in 0..=iters.div_ceil(BLOCK) {
            for (kind, into) in blocks.iter_mut().enumerate() {
                for _ in 0..BLOCK {
                    if let Some(p) = pause {
                        std::thread::sleep(p);
                    }
                    let (minus_solve, total) = self.once(kind)?;
                    if round > 0 {
                        into.push(minus_solve);
                        if kind == 2 {
                            total_ipc.push(total);
                        }
                    }
                }
            }
        }
        Ok((blocks, total_ipc))
    }

    /// `iters` rounds of one round trip of each kind in turn (after
    /// [`INTERLEAVED_WARM_UP`] rounds to warm up): each kind's times minus the solve.
    fn interleaved(&self, iters: usize) -> Result<[Vec<f64>; 4]> {
        let mut mixed: [Vec<f64>; 4] = Default::default();
        for i in 0..iters + INTERLEAVED_WARM_UP {
            for (kind, into) in mixed.iter_mut().enumerate() {
                let (minus_solve, _) = self.once(kind)?;
                if i >= INTERLEAVED_WARM_UP {
                    into.push(minus_solve);
                }
            }
        }
        Ok(mixed)
    }

    /// One round trip of `kind` (0 zenoh allocate, 1 zenoh echo, 2 iceoryx2 allocate,
    /// 3 iceoryx2 echo): its µs minus the allocator's solve time, and its whole µs.
    fn once(&self, kind: usize) -> Result<(f64, f64)> {
        let timeout = Duration::from_secs(5);
        let t = Instant::now();
        let solve = match kind {
            0 => self.client.allocate(self.req, timeout)?.solve_micros,
            1 => {
                let replies = self
                    .echo
                    .session()
                    .get(self.echo.keys().allocate.clone())
                    .payload(self.frame.to_vec())
                    .encoding(zenoh_encoding(Encoding::Bincode))
                    .timeout(timeout)
                    .wait()
                    .map_err(|e| anyhow::anyhow!("{e}"))?;
                replies
                    .recv()
                    .map_err(|e| anyhow::anyhow!("echo reply: {e}"))?;
                0
            }
            2 => self.local.allocate(self.req, timeout)?.solve_micros,
            _ => {
                self.local_echo.request_frame(self.layout_frame, timeout)?;
                0
            }
        };
        let total = t.elapsed().as_secs_f64() * 1e6;
        Ok((total - solve as f64, total))
    }
}

/// The medians of the four round-trip kinds of [`RoundTrips::once`], each printed with
/// its p99, then the two ratios of allocation to bare transport (`which` names the order
/// they were timed in, if not blocks).
fn report_kinds(say: Say, samples: [Vec<f64>; 4], which: &str, waiting: &str) -> [f64; 4] {
    let mut medians = [0.0; 4];
    for ((median, name), v) in medians.iter_mut().zip(ROUND_TRIPS).zip(samples) {
        *median = say.latency(name, v).0;
    }
    let [za, zb, ia, ib] = medians;
    say.line(format_args!(
        "overhead ratio vs bare{which}: zenoh {:.2}x, iceoryx2 {:.2}x ({waiting})",
        za / zb,
        ia / ib,
    ));
    medians
}
