//! The allocator's side of a request: its own view from its status reports, and its
//! work per request besides the solve, timed in this process.

use super::report::Say;
use super::round_trip::PAUSE;
use anyhow::{bail, Result};
use muster::message::allocation::{AllocateReply, AllocateRequest};
use muster::message::bus::{self, Encoding, Kind};
use muster::message::status::{Percentiles, Status, Window};
use muster_services::client::Client;
use muster_services::service::allocator::Allocator;
use muster_services::transport::ipc::IpcClient;
use std::time::{Duration, Instant};
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::Subscriber;
use zenoh::sample::Sample;
use zenoh::Wait;

/// The allocator's status reports: a block of requests (or weight updates) alone in one
/// reporting window, between two calls of [`StatusWindows::next`].
pub(super) struct StatusWindows {
    /// The subscription to the allocator's reports.
    reports: Subscriber<FifoChannelHandler<Sample>>,
}

impl StatusWindows {
    /// Subscribes to the status reports of the allocators of `client`'s fleet.
    pub(super) fn subscribe(client: &Client) -> Result<Self> {
        let reports = client
            .session()
            .declare_subscriber(client.keys().status("allocator", "*"))
            .wait()
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        Ok(Self { reports })
    }

    /// The window of the next allocator report (a new window starts as it returns);
    /// waits at most 5 s.
    pub(super) fn next(&self) -> Result<Window> {
        let t0 = Instant::now();
        loop {
            let left = Duration::from_secs(5).saturating_sub(t0.elapsed());
            let Some(s) = self
                .reports
                .recv_timeout(left)
                .map_err(|e| anyhow::anyhow!("{e}"))?
            else {
                bail!("no status report from the allocator within 5 s");
            };
            let st = Status::from_json(&s.payload().to_bytes())?;
            if let Some(a) = st.allocator {
                return Ok(a.window);
            }
        }
    }
}

/// The median of a window's percentiles, NaN without any.
pub(super) fn p50(p: Option<Percentiles>) -> f64 {
    p.map_or(f64::NAN, |p| p.p50 as f64)
}

/// The allocator's view of paced iceoryx2 requests, from one status window.
#[derive(Clone, Copy)]
pub(super) struct ServiceView {
    /// Requests served in the window.
    pub(super) served: u64,
    /// Median µs from a request's arrival to its reply sent.
    pub(super) service_us: f64,
    /// Median µs of the solves.
    pub(super) solve_us: f64,
}

/// The allocator's service time per request, in a window of its own: it runs from the
/// request's arrival (after the wake-up) to the reply sent, so the round trip minus it
/// is the wake-up, the transport and the client's wait. Paced like the first blocks of
/// the round trips: the allocator asleep before each request, its caches as such a
/// request finds them.
pub(super) fn service_view(
    windows: &StatusWindows,
    local: &IpcClient,
    req: &AllocateRequest,
    iters: usize,
    say: Say,
) -> Result<ServiceView> {
    windows.next()?; // a window starts now
    for _ in 0..iters.min(2000) {
        std::thread::sleep(PAUSE);
        local.allocate(req, Duration::from_secs(5))?;
    }
    let w = windows.next()?;
    let view = ServiceView {
        served: w.served,
        service_us: p50(w.service_us),
        solve_us: p50(w.solve_us),
    };
    say.line(format_args!(
        "iceoryx2 allocate, the allocator's view ({} requests in one status window, each after a pause of {} µs): arrival -> reply sent median {:.0} µs, solve median {:.0} µs",
        view.served,
        PAUSE.as_micros(),
        view.service_us,
        view.solve_us
    ));
    Ok(view)
}

/// What the allocator does per request besides solving, in one process, on the model
/// `client`'s learner serves: decode the bincode request `frame`, serve it (checks,
/// set-up, the solve), encode the reply; then the same over the fixed layouts. The
/// solve's own time subtracted; both printed, the fixed layout's median returned.
pub(super) fn in_process_overhead(
    client: &Client,
    frame: &[u8],
    layout_frame: &[u8],
    iters: usize,
    say: Say,
) -> Result<f64> {
    let alloc = Allocator::default();
    alloc.apply(client.model(Duration::from_secs(2))?)?;
    let serving = muster::serve::Serving::default();
    let v = outside_solve_bincode(&alloc, &serving, frame, iters)?;
    say.latency(
        "allocator work per request outside the solve (one process, bincode)",
        v,
    );
    let v = outside_solve_layout(&alloc, &serving, layout_frame, iters)?;
    Ok(say
        .latency(
            "allocator work per request outside the solve (one process, fixed layout)",
            v,
        )
        .0)
}

/// `iters` times (µs) of serving the bincode request `frame`, its reply decoded, minus
/// the solve.
fn outside_solve_bincode(
    alloc: &Allocator,
    serving: &muster::serve::Serving,
    frame: &[u8],
    iters: usize,
) -> Result<Vec<f64>> {
    let mut v = Vec::with_capacity(iters);
    for _ in 0..iters {
        let t = Instant::now();
        let (body, is_err) = alloc.serve_bytes(frame, Encoding::Bincode, serving);
        let total = t.elapsed().as_secs_f64() * 1e6;
        if is_err {
            bail!("the in-process allocator refused the request");
        }
        let r: AllocateReply = bus::decode(Kind::AllocateReply, &body, Encoding::Bincode, 1 << 20)?;
        v.push(total - r.solve_micros as f64);
    }
    Ok(v)
}

/// `iters` times (µs) of serving the fixed-layout request `layout_frame`: parse the
/// request frame, serve, write the reply frame (as into a loaned response), minus the
/// solve.
fn outside_solve_layout(
    alloc: &Allocator,
    serving: &muster::serve::Serving,
    layout_frame: &[u8],
    iters: usize,
) -> Result<Vec<f64>> {
    let mut v = Vec::with_capacity(iters);
    let mut out = vec![0u8; 1 << 16];
    for _ in 0..iters {
        let t = Instant::now();
        let mut solve = None;
        alloc.serve_local(
            layout_frame,
            serving,
            |r| {
                if let Ok(n) = muster::message::layout::allocate::reply_len(r) {
                    if n <= out.len() {
                        let _ = muster::message::layout::allocate::write_reply(r, &mut out[..n]);
                    }
                }
                solve = Some(r.solve_micros);
            },
            |_| {},
        );
        let total = t.elapsed().as_secs_f64() * 1e6;
        let Some(solve) = solve else {
            bail!("the in-process allocator refused the layout request");
        };
        v.push(total - solve as f64);
    }
    Ok(v)
}
