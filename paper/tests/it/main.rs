//! The integration tests of `muster-paper`, in one test binary
//! (`cargo test -p muster-paper --test it`).

mod active;
mod experiment;
mod fifa_data;
mod sim;
mod stats_scipy;
