//! Transports: zenoh (across hosts, any client) and iceoryx2 (zero-copy shared memory on
//! one host). Both carry the same encoded messages ([`muster::protocol`]).

pub mod ipc;
pub mod zenoh_link;
