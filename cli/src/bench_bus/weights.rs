//! Weight updates over shared memory: from demonstrations published to the learner's
//! update received, and from the learner's publication to the allocator's apply.

use super::allocator::{p50, StatusWindows};
use super::report::Say;
use anyhow::{bail, Result};
use muster::Demonstration;
use muster_services::client::Client;
use muster_services::transport::ipc::IpcClient;
use std::time::{Duration, Instant};

/// Demonstration to weights, over shared memory: 50 times one batch `one`, then the
/// update arrives (or 2 s pass); the median µs, printed with its p99.
pub(super) fn demos_to_weights(
    local: &IpcClient,
    client: &Client,
    one: &[Demonstration],
    say: Say,
) -> Result<f64> {
    let _ = local.latest_model()?;
    let mut lat = vec![];
    for _ in 0..50 {
        let before = client.model(Duration::from_secs(2))?.version;
        let t = Instant::now();
        local.publish_demos(one)?;
        loop {
            if let Some(m) = local.latest_model()? {
                if m.version > before {
                    break;
                }
            }
            if t.elapsed() > Duration::from_secs(2) {
                break;
            }
            std::hint::spin_loop();
        }
        lat.push(t.elapsed().as_secs_f64() * 1e6);
    }
    let (median, _) = say.latency(
        "iceoryx2 demonstrations published -> weight update received",
        lat,
    );
    Ok(median)
}

/// Learner publish -> allocator apply over shared memory, in the allocator service
/// itself: its status window times each update it applies from iceoryx2 against the
/// update's publication stamp (the host's CLOCK_MONOTONIC in both processes). 200
/// versions (a batch `one` each), 2 ms apart, alone in one window. An update that
/// reached the allocator over zenoh first is applied from there and not timed: the count
/// says how many were. The median µs; an error if none was timed.
pub(super) fn publish_to_apply(
    windows: &StatusWindows,
    local: &IpcClient,
    one: &[Demonstration],
    say: Say,
) -> Result<f64> {
    windows.next()?;
    for _ in 0..200 {
        local.publish_demos(one)?;
        std::thread::sleep(Duration::from_millis(2));
    }
    let applied_over_ipc = windows.next()?;
    let publish_to_apply = p50(applied_over_ipc.apply_us);
    match applied_over_ipc.apply_us {
        Some(p) => say.line(format_args!(
            "iceoryx2 learner publish -> allocator apply (fixed layout), the allocator's view of {} updates applied ({} from shared memory, timed): median {:.1} µs   p90 {} µs   p99 {} µs",
            applied_over_ipc.updates, applied_over_ipc.updates_local, publish_to_apply, p.p90, p.p99
        )),
        None => bail!(
            "the allocator applied none of 200 weight updates over iceoryx2 ({} over zenoh)",
            applied_over_ipc.updates
        ),
    }
    Ok(publish_to_apply)
}
