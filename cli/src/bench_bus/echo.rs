//! The bare-transport side of the round-trip comparison: an echo server that answers
//! like the allocator but does no work.

use anyhow::Result;
use muster_services::transport::ipc;
use muster_services::transport::net::ZenohConfig;
use std::time::Duration;
use zenoh::Wait;

/// The echo server: answers `muster/<fleet>/allocate` on zenoh and iceoryx2 with the
/// request's own bytes, waiting like the allocator does.
pub fn echo_server(fleet: &str, listen: &str, busy: bool) -> Result<()> {
    let stop = muster_cli::process::stop_flag()?;
    let keys = muster_services::service::Keys::new(fleet)?;
    let session = ZenohConfig::loopback(vec![listen.to_string()], vec![]).open()?;
    let _q = session
        .declare_queryable(keys.allocate.clone())
        .callback(|q| {
            if let Some(p) = q.payload() {
                let enc = q.encoding().cloned().unwrap_or_default();
                let _ = q
                    .reply(q.key_expr().clone(), p.to_bytes().to_vec())
                    .encoding(enc)
                    .wait();
            }
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let node = ipc::node("muster-echo")?;
    let server = ipc::allocate_service(&node, &keys)?
        .server_builder()
        .initial_max_slice_len(ipc::FRAME_SLICE)
        .allocation_strategy(iceoryx2::prelude::AllocationStrategy::PowerOfTwo)
        .create()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let (wake, _) = ipc::event(&node, &ipc::allocator_event(&keys))?;
    ipc::Wake::new(wake, busy).serve(&stop, Duration::from_millis(20), || {
        while let Ok(Some(active)) = server.receive() {
            let body = active.payload().to_vec();
            if let Ok(resp) = active.loan_slice_uninit(body.len()) {
                let _ = resp.write_from_slice(&body).send();
            }
        }
        Ok(())
    })?;
    Ok(())
}
