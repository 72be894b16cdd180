//! iceoryx2 shared-memory transport for processes on one host.
//!
//! Services (names as the zenoh keys of the fleet):
//!
//! * `muster/<fleet>/demos` — publish-subscribe of `[u8]` frames of demonstration
//!   batches, payload alignment 8: the fixed layout of [`muster::message::layout`] (written in
//!   place by [`IpcClient::publish_demos`](crate::transport::ipc::IpcClient::publish_demos), read in place by the learner) or a bincode
//!   frame, told apart by their magic. An event service of the same name wakes the
//!   learner. Best effort: a subscriber buffer of 32 batches, oldest dropped on overflow.
//! * `muster/<fleet>/weights` — publish-subscribe of weight updates with a history of 1,
//!   so an allocator that starts late gets the latest model at once: the fixed layout of
//!   [`muster::message::layout::weights`] (payload alignment 8), written in place by the learner
//!   and stamped with its publication time ([`monotonic_ns`](crate::transport::ipc::monotonic_ns)); bincode model frames are
//!   still taken.
//! * `muster/<fleet>/demos/submit` — request-response of `[u8]` frames (requests of
//!   alignment 8, in either form as above): a batch in, the learner's acknowledgement (or
//!   error) out, bincode, once the batch is applied and durable; the acknowledged,
//!   exactly-once path (batches with producer id and sequence number).
//! * `muster/<fleet>/allocate` — request-response of `[u8]` frames.
//! * `muster/<fleet>/allocator` — an event the allocator waits on; the learner notifies it
//!   after a weight update and clients after sending a request.
//!
//! Payloads are written straight into loaned shared-memory samples. Every process cleans
//! up the stale resources of dead nodes (e.g. after a SIGKILL) when it creates its node.

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use iceoryx2::service::port_factory::request_response::PortFactory as RrFactory;
use muster::error::{Error, Result};
use muster::message::bus::Keys;
use muster::message::layout::{BatchWriter, Origin};
use muster::Demonstration;
use std::mem::MaybeUninit;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Initial sample size of demonstration batches (grows on demand; a 1,000-demonstration
/// batch of the paper's size takes about 60 KB).
pub const DEMOS_SLICE: usize = 128 << 10;
/// Initial sample size of weight updates, requests and replies.
pub const FRAME_SLICE: usize = 64 << 10;

/// A `[u8]` → `[u8]` request-response service (allocations, acknowledged submission).
pub type AllocateFactory = RrFactory<ipc::Service, [u8], (), [u8], ()>;

/// The client port of a `[u8]` → `[u8]` request-response service.
type RrClient = iceoryx2::port::client::Client<ipc::Service, [u8], (), [u8], ()>;

/// The iceoryx2 node type used throughout.
pub type IpcNode = Node<ipc::Service>;

/// An iceoryx2 failure as a typed error, naming what was being done and keeping
/// iceoryx2's error as its source.
pub(crate) fn ierr<E>(what: &str, e: E) -> Error
where
    E: std::error::Error + Send + Sync + 'static,
{
    Error::transport(format!("iceoryx2 {what}: {e:?}"), Some(Box::new(e)))
}

fn service_name(name: &str) -> Result<ServiceName> {
    name.try_into()
        .map_err(|e| ierr(&format!("service name {name:?}"), e))
}

/// Create a node, after removing the stale resources of dead nodes. iceoryx2's own log
/// level is `Error` unless `IOX2_LOG_LEVEL` says otherwise.
pub fn node(name: &str) -> Result<IpcNode> {
    set_log_level_from_env_or(LogLevel::Error);
    let node = NodeBuilder::new()
        .name(&name.try_into().map_err(|e| ierr("node name", e))?)
        .create::<ipc::Service>()
        .map_err(|e| ierr("node", e))?;
    let st = node.try_cleanup_dead_nodes();
    if st.cleanups > 0 || st.failed_cleanups > 0 {
        tracing::info!(
            cleaned = st.cleanups,
            failed = st.failed_cleanups,
            "removed resources of dead iceoryx2 nodes"
        );
    }
    Ok(node)
}

/// The payload alignment of services that carry fixed-layout frames: 8, so that their
/// f64 and u32 arrays are read in place.
fn frame_alignment() -> Alignment {
    Alignment::new(8).expect("8 is a power of two")
}

/// The `[u8]` publish-subscribe service of demonstration batches.
pub fn demos_service(node: &IpcNode, keys: &Keys) -> Result<PubSubFactory<ipc::Service, [u8], ()>> {
    node.service_builder(&service_name(&keys.demos)?)
        .publish_subscribe::<[u8]>()
        .payload_alignment(frame_alignment())
        .subscriber_max_buffer_size(32)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| ierr("demos service", e))
}

/// The `[u8]` publish-subscribe service of weight updates (history 1).
pub fn weights_service(
    node: &IpcNode,
    keys: &Keys,
) -> Result<PubSubFactory<ipc::Service, [u8], ()>> {
    node.service_builder(&service_name(&keys.weights)?)
        .publish_subscribe::<[u8]>()
        .payload_alignment(frame_alignment())
        .subscriber_max_buffer_size(4)
        .history_size(1)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| ierr("weights service", e))
}

/// The `[u8]` request-response service of allocations.
pub fn allocate_service(node: &IpcNode, keys: &Keys) -> Result<AllocateFactory> {
    node.service_builder(&service_name(&keys.allocate)?)
        .request_response::<[u8], [u8]>()
        .max_active_requests_per_client(4)
        .max_response_buffer_size(4)
        .open_or_create()
        .map_err(|e| ierr("allocate service", e))
}

/// The `[u8]` request-response service of acknowledged demonstration batches.
pub fn submit_service(node: &IpcNode, keys: &Keys) -> Result<AllocateFactory> {
    node.service_builder(&service_name(&format!("{}/submit", keys.demos))?)
        .request_response::<[u8], [u8]>()
        .request_payload_alignment(frame_alignment())
        .max_active_requests_per_client(4)
        .max_response_buffer_size(4)
        .open_or_create()
        .map_err(|e| ierr("submit service", e))
}

/// An event service's listener and notifier.
pub fn event(
    node: &IpcNode,
    name: &str,
) -> Result<(Listener<ipc::Service>, Notifier<ipc::Service>)> {
    let ev = node
        .service_builder(&service_name(name)?)
        .event()
        .open_or_create()
        .map_err(|e| ierr("event service", e))?;
    let l = ev
        .listener_builder()
        .create()
        .map_err(|e| ierr("listener", e))?;
    let n = ev
        .notifier_builder()
        .create()
        .map_err(|e| ierr("notifier", e))?;
    Ok((l, n))
}

/// A notifier only.
pub fn notifier(node: &IpcNode, name: &str) -> Result<Notifier<ipc::Service>> {
    let ev = node
        .service_builder(&service_name(name)?)
        .event()
        .open_or_create()
        .map_err(|e| ierr("event service", e))?;
    ev.notifier_builder()
        .create()
        .map_err(|e| ierr("notifier", e))
}

/// How a service's iceoryx2 loop waits for work: on its event (a listener that clients
/// and the learner notify), or by spinning in busy-poll mode.
///
/// Waiting is `poll(2)` on the listener's socket, which leaves the notification in it;
/// the loop takes its samples first and consumes the notifications after, so that a
/// wake-up costs no system call between the notification and the work. What arrived
/// between the work and the consuming is taken by a second pass of the work (a notifier
/// does not signal again while an earlier notification is pending), so nothing waits for
/// the next tick.
pub struct Wake {
    listener: Listener<ipc::Service>,
    busy_poll: bool,
}

impl Wake {
    /// Wait on `listener` (spin instead when `busy_poll`).
    pub fn new(listener: Listener<ipc::Service>, busy_poll: bool) -> Wake {
        Wake {
            listener,
            busy_poll,
        }
    }

    /// Run `work` whenever the event is notified, and at least every `tick` (so that
    /// `stop` is seen), until `stop` is set or `work` fails (its error comes back); in
    /// busy-poll mode on every spin.
    pub fn serve(
        &self,
        stop: &AtomicBool,
        tick: Duration,
        mut work: impl FnMut() -> Result<()>,
    ) -> Result<()> {
        while !stop.load(Ordering::Relaxed) {
            if self.busy_poll {
                let _ = self.listener.try_wait(|_| {});
                work()?;
                std::hint::spin_loop();
                continue;
            }
            self.pending(tick);
            work()?;
            // Drain and work again until a drain finds nothing. One drain is not enough:
            // a notifier whose datagram that drain took may mark the event notified only
            // after it (iceoryx2's notifier sends, then sets the state), and while the
            // state says notified every later notifier sends nothing, so a poll on the
            // empty socket would sleep through them until `tick`. A drain that took such
            // a datagram also took its event (activated before the send) and so counts
            // it; the next drain then resets the state.
            while matches!(self.listener.try_wait(|_| {}), Ok(n) if n > 0) {
                work()?;
            }
            work()?;
        }
        Ok(())
    }

    /// Block until a notification is pending on the listener's socket or `timeout`
    /// passes (or a signal interrupts); the notification stays in the socket.
    fn pending(&self, timeout: Duration) {
        let ms = timeout.as_millis().min(i32::MAX as u128) as i32;
        // SAFETY: the descriptor is used for this one call while the listener, which owns
        // it and keeps it open, is borrowed; it is neither stored nor closed. poll gets one
        // pollfd that we own.
        unsafe {
            let mut fd = libc::pollfd {
                fd: self.listener.file_descriptor().native_handle(),
                events: libc::POLLIN,
                revents: 0,
            };
            libc::poll(&mut fd, 1, ms);
        }
    }
}

/// The name of the allocator's wake-up event.
pub fn allocator_event(keys: &Keys) -> String {
    format!("{}/allocator", keys.demos.trim_end_matches("/demos"))
}

/// Publish one frame on a `[u8]` publisher (copied once, into the loaned sample).
pub fn send(
    publisher: &iceoryx2::port::publisher::Publisher<ipc::Service, [u8], ()>,
    bytes: &[u8],
) -> Result<()> {
    let sample = publisher
        .loan_slice_uninit(bytes.len())
        .map_err(|e| ierr("loan", e))?;
    sample
        .write_from_slice(bytes)
        .send()
        .map_err(|e| ierr("send", e))?;
    Ok(())
}

/// Nanoseconds of `CLOCK_MONOTONIC`: one clock for every process of the host, so a time
/// stamped by one (a weight update's publication) can be compared with another's.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the timespec we own; CLOCK_MONOTONIC always exists.
    unsafe {
        libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts);
    }
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Publish a model as a fixed-layout weight update written in place, stamped with the
/// time it is sent: the stamp is written last, after the model, just before the sample
/// is sent, so that an allocator's publish → apply time covers the sending, the wake-up
/// and the application, not the learner's writing of the frame.
pub fn publish_weights(
    publisher: &iceoryx2::port::publisher::Publisher<ipc::Service, [u8], ()>,
    m: &muster::Model,
) -> Result<()> {
    use muster::message::layout::weights::{model_frame_len, stamp, write_weights};
    let len =
        model_frame_len(m).ok_or_else(|| Error::Invalid("model dimensions overflow".into()))?;
    send_with(publisher, len, |out| {
        write_weights(m, 0, out)?;
        stamp(out, monotonic_ns())
    })
}

/// A weight update of either form (fixed layout, else a bincode model frame) as a model.
pub fn decode_weights(bytes: &[u8]) -> Result<muster::Model> {
    use muster::message::layout::weights::{is_weights, WeightsView};
    if is_weights(bytes) {
        WeightsView::parse(bytes)?.to_model()
    } else {
        use muster::message::bus::{decode, Encoding, Kind};
        decode(Kind::Model, bytes, Encoding::Bincode, 64 << 20)
    }
}

/// Publish a frame of `len` bytes that `write` writes straight into the loaned sample
/// (zeroed first, by one memset); nothing is sent when `write` fails.
fn send_with(
    publisher: &iceoryx2::port::publisher::Publisher<ipc::Service, [u8], ()>,
    len: usize,
    write: impl FnOnce(&mut [u8]) -> Result<()>,
) -> Result<()> {
    let mut sample = publisher
        .loan_slice_uninit(len)
        .map_err(|e| ierr("loan", e))?;
    sample.payload_mut().fill(MaybeUninit::new(0));
    // SAFETY: every byte of the payload was initialised just above.
    let mut sample = unsafe { sample.assume_init() };
    write(sample.payload_mut())?;
    sample.send().map_err(|e| ierr("send", e))?;
    Ok(())
}

/// Send one request, wake the server, and wait for its answer ([`answer`]).
fn round_trip(
    client: &RrClient,
    wake: &Notifier<ipc::Service>,
    frame: &[u8],
    timeout: Duration,
    who: &str,
) -> Result<Vec<u8>> {
    let req = client
        .loan_slice_uninit(frame.len())
        .map_err(|e| ierr("loan", e))?;
    let pending = req
        .write_from_slice(frame)
        .send()
        .map_err(|e| ierr("send", e))?;
    answer(&pending, wake, timeout, who)
}

/// [`round_trip`] of a request of `len` bytes that `write` writes straight into the
/// loaned request (zeroed first); nothing is sent when `write` fails.
fn round_trip_with(
    client: &RrClient,
    wake: &Notifier<ipc::Service>,
    len: usize,
    write: impl FnOnce(&mut [u8]) -> Result<()>,
    timeout: Duration,
    who: &str,
) -> Result<Vec<u8>> {
    let mut req = client.loan_slice_uninit(len).map_err(|e| ierr("loan", e))?;
    req.payload_mut().fill(MaybeUninit::new(0));
    // SAFETY: every byte of the payload was initialised just above.
    let mut req = unsafe { req.assume_init() };
    write(req.payload_mut())?;
    let pending = req.send().map_err(|e| ierr("send", e))?;
    answer(&pending, wake, timeout, who)
}

/// How long a local client spins on a pending answer before it sleeps between checks
/// ([`CHECK_EVERY`]): a request answered within it (the allocator's solves of the paper's
/// size take 40–80 µs here) is seen the moment its answer is written; a longer one is
/// seen within about one sleep, small next to its own time.
pub const SPIN_FOR: Duration = Duration::from_millis(1);
/// The sleep between checks of a pending answer after [`SPIN_FOR`].
pub const CHECK_EVERY: Duration = Duration::from_micros(50);

/// Wake the server of a sent request and wait for its answer: spinning for
/// [`SPIN_FOR`], then sleeping [`CHECK_EVERY`] between checks, until `timeout`.
fn answer(
    pending: &iceoryx2::pending_response::PendingResponse<ipc::Service, [u8], (), [u8], ()>,
    wake: &Notifier<ipc::Service>,
    timeout: Duration,
    who: &str,
) -> Result<Vec<u8>> {
    wake.notify().map_err(|e| ierr("notify", e))?;
    let start = Instant::now();
    loop {
        if let Some(r) = pending.receive().map_err(|e| ierr("receive", e))? {
            return Ok(r.payload().to_vec());
        }
        let waited = start.elapsed();
        if waited > timeout {
            return Err(Error::Timeout(format!(
                "no {who} answered over iceoryx2 within {timeout:?}"
            )));
        }
        if waited < SPIN_FOR {
            std::hint::spin_loop();
        } else {
            std::thread::sleep(CHECK_EVERY);
        }
    }
}

/// A local client: publishes demonstrations and requests allocations over shared memory.
pub struct IpcClient {
    node: IpcNode,
    demos: iceoryx2::port::publisher::Publisher<ipc::Service, [u8], ()>,
    wake_learner: Notifier<ipc::Service>,
    alloc_service: AllocateFactory,
    alloc: RrClient,
    wake_allocator: Notifier<ipc::Service>,
    submit_service: AllocateFactory,
    submit: RrClient,
    weights: iceoryx2::port::subscriber::Subscriber<ipc::Service, [u8], ()>,
}

impl IpcClient {
    /// Open the fleet's services (creating them if no service has yet).
    pub fn connect(fleet: &str) -> Result<IpcClient> {
        let keys = Keys::new(fleet)?;
        let node = node("muster-client")?;
        let demos = demos_service(&node, &keys)?
            .publisher_builder()
            .initial_max_slice_len(DEMOS_SLICE)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(|e| ierr("publisher", e))?;
        let wake_learner = notifier(&node, &keys.demos)?;
        let alloc_service = allocate_service(&node, &keys)?;
        let alloc = alloc_service
            .client_builder()
            .initial_max_slice_len(FRAME_SLICE)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(|e| ierr("client", e))?;
        let wake_allocator = notifier(&node, &allocator_event(&keys))?;
        let submit_service = submit_service(&node, &keys)?;
        let submit = submit_service
            .client_builder()
            .initial_max_slice_len(DEMOS_SLICE)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(|e| ierr("client", e))?;
        let weights = weights_service(&node, &keys)?
            .subscriber_builder()
            .create()
            .map_err(|e| ierr("subscriber", e))?;
        Ok(IpcClient {
            node,
            demos,
            wake_learner,
            alloc_service,
            alloc,
            wake_allocator,
            submit_service,
            submit,
            weights,
        })
    }

    /// Publish an encoded demonstration batch (a bincode or fixed-layout frame, copied
    /// into the sample) and wake the learner.
    pub fn publish_frame(&self, frame: &[u8]) -> Result<()> {
        send(&self.demos, frame)?;
        self.wake_learner.notify().map_err(|e| ierr("notify", e))?;
        Ok(())
    }

    /// Whether an allocator serves the fleet.
    pub fn has_allocator(&self) -> bool {
        self.alloc_service.dynamic_config().number_of_servers() > 0
    }

    /// Whether a learner serves the fleet's acknowledged submission.
    pub fn has_learner(&self) -> bool {
        self.submit_service.dynamic_config().number_of_servers() > 0
    }

    /// Send an encoded request (bincode frame) and wait for the encoded answer.
    pub fn request_frame(&self, frame: &[u8], timeout: Duration) -> Result<Vec<u8>> {
        round_trip(
            &self.alloc,
            &self.wake_allocator,
            frame,
            timeout,
            "allocator",
        )
    }

    /// Submit an encoded demonstration batch (a bincode or fixed-layout frame) and wait
    /// for the learner's encoded (bincode) acknowledgement or error.
    pub fn submit_frame(&self, frame: &[u8], timeout: Duration) -> Result<Vec<u8>> {
        round_trip(&self.submit, &self.wake_learner, frame, timeout, "learner")
    }

    /// The newest weight-update frame received since the last call, if any.
    pub fn latest_weights_frame(&self) -> Result<Option<Vec<u8>>> {
        let mut last = None;
        while let Some(s) = self.weights.receive().map_err(|e| ierr("receive", e))? {
            last = Some(s.payload().to_vec());
        }
        Ok(last)
    }

    /// The node (for waiting or inspection).
    pub fn node(&self) -> &IpcNode {
        &self.node
    }
}

/// The species counts of `demos` and the frame length of their batch: every
/// demonstration must have the first one's tasks and traits.
fn layout_of(demos: &[Demonstration]) -> Result<(Vec<u32>, usize)> {
    let first = demos
        .first()
        .ok_or_else(|| Error::Invalid("a batch needs at least one demonstration".into()))?;
    let species: Vec<u32> = demos.iter().map(|d| d.species() as u32).collect();
    let len = BatchWriter::frame_len(first.tasks(), first.traits(), &species)?;
    Ok((species, len))
}

/// Write the fixed-layout frame of `demos` into `out`.
fn write_demos(
    out: &mut [u8],
    origin: Origin,
    demos: &[Demonstration],
    species: &[u32],
) -> Result<()> {
    let first = &demos[0];
    let mut w = BatchWriter::new(out, origin, first.tasks(), first.traits(), species)?;
    for (i, d) in demos.iter().enumerate() {
        w.push(d)
            .map_err(|e| Error::Dimension(format!("demonstration {i} of the batch: {e}")))?;
    }
    w.finish().map(|_| ())
}

impl IpcClient {
    /// Publish demonstrations (best effort) and wake the learner: their fixed-layout frame
    /// ([`muster::message::layout`]) is written straight into a loaned shared-memory sample, which
    /// the learner reads in place. All must have the same tasks and traits (else
    /// [`Error::Dimension`], and nothing is sent); an empty slice sends nothing. The
    /// learner takes the batch whole or refuses it whole (counting it).
    pub fn publish_demos(&self, demos: &[Demonstration]) -> Result<()> {
        if demos.is_empty() {
            return Ok(());
        }
        let (species, len) = layout_of(demos)?;
        send_with(&self.demos, len, |out| {
            write_demos(out, Origin::default(), demos, &species)
        })?;
        self.wake_learner.notify().map_err(|e| ierr("notify", e))?;
        Ok(())
    }

    /// Submit demonstrations on the acknowledged path and wait for the learner's
    /// acknowledgement (the batch is applied, and durable with a state directory, when
    /// this returns), the frame written in place as by [`IpcClient::publish_demos`]. The
    /// batch is applied whole, or refused whole with the learner's error (a value that
    /// is not finite or negative, a shape unlike the learner's, a limit). With a producer
    /// id (not 0) and a sequence number in `origin`, a retried batch is applied once.
    pub fn submit_demos(
        &self,
        demos: &[Demonstration],
        origin: Origin,
        timeout: Duration,
    ) -> Result<muster::message::bus::DemoAck> {
        use muster::message::bus::Kind;
        let (species, len) = layout_of(demos)?;
        let answer = round_trip_with(
            &self.submit,
            &self.wake_learner,
            len,
            |out| write_demos(out, origin, demos, &species),
            timeout,
            "learner",
        )?;
        decode_answer(Kind::DemoAck, &answer)
    }

    /// Request an allocation: the request is written in the fixed layout
    /// ([`muster::message::layout::allocate`]) straight into the loaned request, and the allocator
    /// answers in the same layout; an error reply (a bincode frame) becomes an error of
    /// the same kind. `request_frame` sends bincode frames instead.
    pub fn allocate(
        &self,
        req: &muster::message::allocation::AllocateRequest,
        timeout: Duration,
    ) -> Result<muster::message::allocation::AllocateReply> {
        use muster::message::layout::allocate::{
            is_reply, parse_reply, request_len, write_request,
        };
        let answer = round_trip_with(
            &self.alloc,
            &self.wake_allocator,
            request_len(req)?,
            |out| write_request(req, out).map(drop),
            timeout,
            "allocator",
        )?;
        if is_reply(&answer) {
            return parse_reply(&answer);
        }
        decode_answer(muster::message::bus::Kind::AllocateReply, &answer)
    }

    /// The newest model received since the last call, if any (from a weight update of
    /// either form, [`decode_weights`]).
    pub fn latest_model(&self) -> Result<Option<muster::Model>> {
        self.latest_weights_frame()?
            .map(|f| decode_weights(&f))
            .transpose()
    }
}

/// A service's answer: the expected message, or its error reply as an error of the same
/// kind.
fn decode_answer<T: serde::de::DeserializeOwned>(
    kind: muster::message::bus::Kind,
    answer: &[u8],
) -> Result<T> {
    use muster::message::bus::{decode, Encoding, Kind};
    match decode(kind, answer, Encoding::Bincode, 64 << 20) {
        Ok(r) => Ok(r),
        Err(_) => {
            let e: muster::message::allocation::ErrorReply =
                decode(Kind::Error, answer, Encoding::Bincode, 64 << 20)?;
            Err(e.into_error())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use muster::message::layout::BatchView;
    use nalgebra::DMatrix;

    /// A notification that comes while the loop is between its work and the consuming of
    /// the notifications (the notifier sends nothing then, one is still pending) is not
    /// lost: the work's second pass takes it. The work goes on for 20 µs after taking an
    /// item (as a service replies and keeps its books), and the producer posts the next
    /// item the moment it sees the previous one taken, so most notifications land in that
    /// window; the tick is a minute, so a lost wake-up stalls the item past the
    /// producer's 30 s bound.
    #[test]
    fn wake_loses_no_notification_between_work_and_drain() {
        use std::sync::atomic::AtomicU64;
        use std::sync::Arc;
        let name = format!("muster-wake-test-{}", std::process::id());
        let (posted, taken) = (Arc::new(AtomicU64::new(0)), Arc::new(AtomicU64::new(0)));
        let (stop, ready) = (
            Arc::new(AtomicBool::new(false)),
            Arc::new(AtomicBool::new(false)),
        );
        let (p, t, st, r, n) = (
            posted.clone(),
            taken.clone(),
            stop.clone(),
            ready.clone(),
            name.clone(),
        );
        // A listener stays on the thread that made it (it is not Send).
        let consumer = std::thread::spawn(move || {
            let node = node("muster-test-listener").unwrap();
            let (listener, _) = event(&node, &n).unwrap();
            r.store(true, Ordering::SeqCst);
            let mut passes = 0u64;
            Wake::new(listener, false)
                .serve(&st, Duration::from_secs(60), || {
                    passes += 1;
                    let item = p.load(Ordering::SeqCst);
                    if t.swap(item, Ordering::SeqCst) != item {
                        let busy = Instant::now();
                        while busy.elapsed() < Duration::from_micros(20) {
                            std::hint::spin_loop();
                        }
                    }
                    Ok(())
                })
                .unwrap();
            passes
        });
        let node = node("muster-test-notifier").unwrap();
        let notifier = notifier(&node, &name).unwrap();
        while !ready.load(Ordering::SeqCst) {
            std::thread::yield_now();
        }
        const ITEMS: u64 = 2000;
        for k in 1..=ITEMS {
            posted.store(k, Ordering::SeqCst);
            notifier.notify().unwrap();
            let t0 = Instant::now();
            while taken.load(Ordering::SeqCst) < k {
                assert!(
                    t0.elapsed() < Duration::from_secs(30),
                    "item {k} was not taken: a wake-up was lost"
                );
                std::hint::spin_loop();
            }
        }
        stop.store(true, Ordering::SeqCst);
        notifier.notify().unwrap();
        let passes = consumer.join().unwrap();
        // A pass per item at least; three per wake-up (work, drain, work until a drain finds
        // nothing, work), and a wake-up per notification (one more for a notification that
        // raced the drain), at most: a notification left in the socket would make poll
        // return at once and the loop spin.
        assert!(
            (ITEMS..=4 * (ITEMS + 1)).contains(&passes),
            "{passes} passes"
        );
    }

    /// A batch published by the client arrives as a fixed-layout frame in an 8-aligned
    /// sample, which the reader borrows in place (no copy), with the demonstrations sent.
    #[test]
    fn published_batches_are_read_in_place() {
        let fleet = format!("ipc-layout-{}", std::process::id());
        let keys = Keys::new(&fleet).unwrap();
        let node = node("muster-test").unwrap();
        let sub = demos_service(&node, &keys)
            .unwrap()
            .subscriber_builder()
            .create()
            .unwrap();
        let client = IpcClient::connect(&fleet).unwrap();
        let demos: Vec<Demonstration> = (1..=3)
            .map(|k| {
                let q = DMatrix::from_row_slice(k, 2, &vec![k as f64; 2 * k]);
                let x = DMatrix::from_element(2, k, 1u32);
                Demonstration::new(q, x, None).unwrap()
            })
            .collect();
        let t0 = Instant::now();
        let sample = loop {
            client.publish_demos(&demos).unwrap();
            if let Some(s) = sub.receive().unwrap() {
                break s;
            }
            assert!(t0.elapsed() < Duration::from_secs(5), "nothing received");
            std::thread::sleep(Duration::from_millis(10));
        };
        assert_eq!(sample.payload().as_ptr() as usize % 8, 0);
        let view = BatchView::parse(sample.payload()).unwrap();
        assert!(view.in_place());
        let back = view.demonstrations().unwrap();
        assert_eq!(back.len(), 3);
        for (a, d) in back.iter().zip(&demos) {
            assert_eq!((a.q(), a.x()), (d.q(), d.x()));
        }
        // Demonstrations of different shapes are refused before anything is sent.
        let odd = Demonstration::new(
            DMatrix::from_element(1, 3, 1.0),
            DMatrix::from_element(2, 1, 1u32),
            None,
        )
        .unwrap();
        let e = client.publish_demos(&[demos[0].clone(), odd]).unwrap_err();
        assert!(matches!(e, Error::Dimension(_)), "{e}");
    }
}
