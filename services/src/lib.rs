//! # muster-services
//!
//! muster's deployment: the learner and allocator services ([`service`]), their transports
//! ([`transport`]: zenoh across hosts, iceoryx2 shared memory on one host) and the Rust
//! client ([`client`]). [`certs`] makes the fleet's certificates for the secure profiles
//! (`muster certs`), and [`credentials`] the passwords made with them.
//!
//! The library takes typed configurations ([`transport::net::ZenohConfig`],
//! [`service::learner::LearnerConfig`], [`service::allocator::AllocatorConfig`]); the
//! binaries `muster-learner`, `muster-allocator` and `muster serve` (crate `muster-cli`)
//! parse the flags, install the signal handlers and run [`service::runtime`].

#![warn(missing_docs)]

pub mod certs;
pub mod client;
pub mod credentials;
pub mod service;
pub mod transport;
