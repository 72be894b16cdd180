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
//! * [`demo`] — demonstrations and their JSON Lines format;
//! * [`infer`] — the streaming preference inference (Algorithm 1);
//! * [`model`] — the learned model document.

pub mod allocate;
pub mod client;
pub mod demo;
pub mod error;
pub mod experiment;
pub mod fifa;
pub mod infer;
pub mod matrix;
pub mod model;
pub mod plot;
pub mod protocol;
pub mod service;
pub mod sim;
pub mod stats;
pub mod transport;
pub mod wire;

pub use demo::Demonstration;
pub use error::{Error, Result};
pub use infer::{Accumulator, Method, WeightParams};
pub use model::Model;
