//! muster in a ROS 2 graph.
//!
//! * [`interfaces`]: the `muster_interfaces` package (ros2/muster_interfaces/) as Rust
//!   types, serialised as CDR by ros2-client;
//! * [`convert`]: between those types and muster's bus messages;
//! * [`discovery`]: the DDS domain and discovery range, from the variables ROS 2 users set;
//! * [`node`]: the node `muster ros2` runs, a RustDDS participant that offers a fleet's
//!   allocation, demonstrations, model and status reports (docs/ros2.md);
//! * [`rmw_zenoh`] and [`native`]: rmw_zenoh's layout (type hashes, keys, tokens, CDR,
//!   attachments), and the same services and model topic declared natively on zenoh in
//!   it (`--rmw-zenoh`).

#![warn(missing_docs)]

pub mod convert;
pub mod discovery;
pub mod interfaces;
pub mod native;
pub mod node;
pub mod rmw_zenoh;

pub use discovery::DiscoveryRange;
pub use node::{run, NodeConfig, NodeError};
