//! Every message muster puts on a wire, one module per kind.
//!
//! * [`bus`] — the bus's frames (demonstration batches, acknowledgements, model queries),
//!   their JSON and bincode encodings, the protocol version and the zenoh keys;
//! * [`allocation`] — allocation requests and replies, and remote errors;
//! * [`layout`] — the fixed layouts of the shared-memory path (iceoryx2), read in place;
//! * [`status`] — the services' periodic status reports;
//! * [`suggest`] — which team to demonstrate next, asked of the learner.
//!
//! The model document, the crate's central type, is [`crate::model::Model`]; its JSON
//! form is what [`bus`] carries as a weight update.

pub mod allocation;
pub mod bus;
pub mod layout;
pub mod status;
pub mod suggest;
