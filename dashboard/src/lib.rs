//! # muster-dashboard
//!
//! A live view of a fleet for operators: `muster dashboard` connects to the fleet over
//! zenoh like any client (the same connection flags and configurations, the secure
//! profiles included), keeps what it sees ([`fleet::FleetView`]: the learner's current
//! weights and their history, the services alive with the model each serves, the
//! allocators' traffic and last allocations from their status reports), and serves one
//! page on 127.0.0.1 that updates itself from server-sent events ([`server`]).
//!
//! It only reads ([`watch`]): it declares no publisher, queryable or liveliness token.

#![warn(missing_docs)]

pub mod fleet;
pub mod hub;
pub mod server;
pub mod watch;

use muster::error::{Error, Result};
use muster_services::transport::net::ZenohConfig;
use std::future::IntoFuture;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// What the dashboard serves and how it reaches the fleet.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DashboardConfig {
    /// How to reach the fleet (any client profile; it only reads).
    pub zenoh: ZenohConfig,
    /// Fleet name (keys `muster/<fleet>/...`).
    pub fleet: String,
    /// Address the web server binds (127.0.0.1: this host only).
    pub bind: std::net::IpAddr,
    /// Port of the web server (0: any free port; the URL is printed).
    pub port: u16,
}

/// Run the dashboard until `stop` is set, printing its URL on stdout once it serves.
///
/// Errors: the zenoh session's (configuration, certificates), and [`Error::Io`] when the
/// address cannot be bound (a port in use).
pub fn run(args: &DashboardConfig, stop: Arc<AtomicBool>) -> Result<()> {
    let session = Arc::new(args.zenoh.open()?);
    let hub = Arc::new(hub::Hub::new(&args.fleet));
    let _watch = watch::start(session.clone(), &args.fleet, hub.clone(), stop.clone())?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .thread_name("dashboard-web")
        .build()
        .map_err(|e| Error::io("starting the web server's runtime", e))?;
    let addr = SocketAddr::new(args.bind, args.port);
    rt.block_on(async move {
        let listener = tokio::net::TcpListener::bind(addr)
            .await
            .map_err(|e| Error::io(format!("binding {addr}"), e))?;
        let local = listener
            .local_addr()
            .map_err(|e| Error::io("reading the bound address", e))?;
        println!(
            "muster dashboard: http://{local}/ (fleet {:?}; Ctrl-C stops)",
            args.fleet
        );
        tracing::info!(%local, fleet = %args.fleet, "dashboard serving");
        let stopped = async move {
            while !stop.load(Ordering::Relaxed) {
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
        };
        // Not a graceful shutdown: the pages' event streams never end on their own, so it
        // would wait for ever; the pages reconnect to the next dashboard by themselves.
        tokio::select! {
            r = axum::serve(listener, server::router(hub)).into_future() => {
                r.map_err(|e| Error::io("serving the dashboard", e))
            }
            () = stopped => Ok(()),
        }
    })?;
    rt.shutdown_timeout(Duration::from_secs(1));
    Ok(())
}
