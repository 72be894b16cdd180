//! Transports: zenoh (across hosts, any client) and iceoryx2 (zero-copy shared memory on
//! one host). Both carry the same encoded messages ([`muster::message::bus`]).

/// iceoryx2: zero-copy shared memory between processes of one host.
pub mod ipc;
/// zenoh: sessions across hosts, for any client.
pub mod net;
