//! # muster-cli
//!
//! What the binaries `muster`, `muster-learner` and `muster-allocator` share: their
//! command-line arguments ([`args`], turned into the typed configurations the libraries
//! take) and the process around the work ([`process`]: logging, signals, running one
//! service). The libraries (`muster`, `muster-services`, `muster-dashboard`,
//! `muster-ros2`) parse no arguments, install no signal handler and set up no logging.

#![warn(missing_docs)]

pub mod args;
pub mod process;
