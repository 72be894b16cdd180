//! # muster
//!
//! Learn which traits an expert really cares about from demonstrations of task allocation,
//! then allocate heterogeneous teams the way that expert would. The method is that of
//! Mallampati & Ravichandar, "Inferring Implicit Trait Preferences for Task Allocation in
//! Heterogeneous Teams".
//!
//! Notation: M tasks, S species (agent types), U traits. A team is a species-trait matrix
//! `Q` (S×U, ≥ 0) with `a_s` agents available per species; an allocation is an integer
//! matrix `X` (M×S) whose trait aggregation is `Y = X Q` (M×U).
//!
//! This crate is the method, with no transport, CLI or plotting dependency:
//!
//! * [`demo`] — demonstrations, their JSON Lines format and flat batches;
//! * [`infer`] — the streaming preference inference (Algorithm 1) and both weight formulas;
//! * [`model`] — the learned model document;
//! * [`allocate`] — the integer allocator (squared and task-norm objectives);
//! * [`message`] — every message on the wire: bus frames and their encodings
//!   ([`message::bus`]), allocation requests and replies ([`message::allocation`]), the
//!   fixed layouts of the shared-memory path ([`message::layout`]) and status reports
//!   ([`message::status`]);
//! * [`serve`] — answering a request with a model, within its time limit;
//! * [`matrix`], [`error`] — shared helpers and the typed error.
//!
//! The deployment (services, transports, client) is the crate `muster-services`, the
//! paper's reproduction `muster-paper`, the command line `muster-cli`.

#![warn(missing_docs)]

pub mod allocate;
pub mod demo;
pub mod error;
pub mod infer;
pub mod matrix;
pub mod message;
pub mod model;
pub mod serve;

pub use demo::Demonstration;
pub use error::{Error, Result};
pub use infer::{Accumulator, Method, WeightParams};
pub use model::Model;
