//! What a Zenoh-native peer of rmw_zenoh (the Zenoh RMW of ROS 2 Jazzy and Kilted) needs to
//! agree on with it, as pure functions: no Zenoh session here.
//!
//! * [`type_hash`]: the REP-2016 `RIHS01_…` hashes and DDS type names of the
//!   `muster_interfaces` types, computed from the package's `.msg`/`.srv` files;
//! * [`keys`]: data keys, liveliness tokens and their QoS text;
//! * [`cdr`]: payloads, plain CDR after a 4-byte encapsulation header;
//! * [`attachment`]: the 33-byte attachment (sequence number, source timestamp, GID) and
//!   the GIDs (XXH3-128 of a liveliness token's key).
//!
//! Written from rmw_zenoh's design notes and sources and REP-2016; checked against rosidl's
//! generated hashes and rclpy's CDR bytes (see each module's tests), not against a running
//! rmw_zenoh.

pub mod attachment;
pub mod cdr;
#[cfg(test)]
mod golden;
pub mod keys;
pub mod type_hash;

pub use attachment::{gid, Attachment, AttachmentError};
pub use cdr::{decode, encode, CdrError};
pub use keys::{data_key, entity_token, node_token, qos_string, EntityKind, NodeIds};
pub use type_hash::{message_dds_type, message_hash, service_dds_type, service_hash};
