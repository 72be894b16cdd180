//! What a muster process does before and around its work: logging, signals, and running
//! one service until it is told to stop.

use crate::args::{AllocatorArgs, LearnerArgs, RouterArgs};
use muster::error::{Error, Result};
use muster_services::service::runtime;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// The log filter of `muster` without `MUSTER_LOG`: warnings, only errors of zenoh, and
/// nothing of the DDS stack of `muster ros2`, which warns of every discovery race it
/// recovers from and logs errors while a participant shuts down
/// (`MUSTER_LOG=rustdds=warn` shows them).
pub const DEFAULT_LOG: &str = "warn,zenoh=error,rustdds=off,ros2_client=off";

/// The log filter of the `muster-learner` and `muster-allocator` binaries without
/// `MUSTER_LOG`: what a service's log in a container should say.
pub const SERVICE_LOG: &str = "info";

/// Logs to stderr, filtered by `MUSTER_LOG` (a `tracing` filter), else by `default`.
/// Colours only on a terminal, not in log files or `docker logs`.
pub fn init_logging(default: &str) {
    let _ = tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("MUSTER_LOG")
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default)),
        )
        .try_init();
}

/// A flag set by SIGINT or SIGTERM (one handler per process).
pub fn stop_flag() -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    ctrlc::set_handler(move || s.store(true, Ordering::Relaxed))
        .map_err(|e| Error::Invalid(format!("installing the signal handler: {e}")))?;
    Ok(stop)
}

/// Run the learner until SIGINT/SIGTERM.
pub fn serve_learner(args: &LearnerArgs) -> Result<()> {
    let cfg = args.resolve()?;
    let stop = stop_flag()?;
    runtime::run_learner(&cfg, &args.service.zenoh.to_config(), &stop)
}

/// Run the allocator until SIGINT/SIGTERM.
pub fn serve_allocator(args: &AllocatorArgs) -> Result<()> {
    let cfg = args.resolve()?;
    let stop = stop_flag()?;
    runtime::run_allocator(&cfg, &args.service.zenoh.to_config(), &stop)
}

/// Run a zenoh router until SIGINT/SIGTERM.
pub fn serve_router(args: &RouterArgs) -> Result<()> {
    let stop = stop_flag()?;
    runtime::run_router(&args.zenoh.to_config(), &stop)
}
