//! # muster-services
//!
//! muster's deployment: the learner and allocator services ([`service`]), their transports
//! ([`transport`]: zenoh across hosts, iceoryx2 shared memory on one host) and the Rust
//! client ([`client`]). The binaries `muster-learner` and `muster-allocator` (and
//! `muster serve`) run [`service::cli`]. [`certs`] makes the fleet's certificates for the
//! secure profiles (`muster certs`).

pub mod certs;
pub mod client;
pub mod service;
pub mod transport;
