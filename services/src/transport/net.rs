//! zenoh sessions and payload helpers.
//!
//! [`ZenohConfig`](crate::transport::net::ZenohConfig) says how to open a session: a zenoh JSON5 configuration file and what
//! overrides it (the `muster` binaries fill it from zenoh's usual flags, `-c/--config`,
//! `-e/--connect`, `-l/--listen`, `-m/--mode`, `--no-multicast-scouting`).

use muster::error::{Error, Result};
use muster::message::bus::Encoding;
use std::path::PathBuf;
use zenoh::bytes::Encoding as ZEncoding;
use zenoh::Wait;

/// How to open a zenoh session: a configuration file, and what overrides it. The
/// default is zenoh's own default configuration (a peer with multicast scouting).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ZenohConfig {
    /// A zenoh configuration file (JSON5).
    pub config: Option<PathBuf>,
    /// Endpoints to connect to, e.g. `tcp/192.0.2.1:7447`.
    pub connect: Vec<String>,
    /// Endpoints to listen on, e.g. `tcp/127.0.0.1:7448`.
    pub listen: Vec<String>,
    /// Session mode: `peer` (zenoh's default), `client` or `router`.
    pub mode: Option<String>,
    /// Disable multicast scouting (discovery of peers on the LAN).
    pub no_multicast_scouting: bool,
    /// Listen on no endpoint, whatever the configuration file says (for short-lived
    /// clients such as health checks that share a service's configuration).
    pub no_listen: bool,
}

/// A zenoh failure as a typed error, naming what was being done and keeping zenoh's error
/// as its source.
pub fn zerr(what: &str, e: impl Into<Box<dyn std::error::Error + Send + Sync + 'static>>) -> Error {
    let source = e.into();
    Error::transport(format!("zenoh {what}: {source}"), Some(source))
}

impl ZenohConfig {
    /// Loopback-only peer settings for tests and `muster up`: listen on `listen`, connect
    /// to `connect`, no multicast scouting.
    pub fn loopback(listen: Vec<String>, connect: Vec<String>) -> ZenohConfig {
        ZenohConfig {
            config: None,
            connect,
            listen,
            mode: Some("peer".into()),
            no_multicast_scouting: true,
            no_listen: false,
        }
    }

    /// The zenoh configuration these options describe.
    pub fn config(&self) -> Result<zenoh::Config> {
        let mut c = match &self.config {
            Some(p) => zenoh::Config::from_file(p)
                .map_err(|e| zerr(&format!("config {}", p.display()), e))?,
            None => zenoh::Config::default(),
        };
        let json = |v: &[String]| serde_json::to_string(v).expect("strings serialize");
        if let Some(m) = &self.mode {
            c.insert_json5("mode", &format!("{m:?}"))
                .map_err(|e| zerr("mode", e))?;
        }
        if !self.connect.is_empty() {
            c.insert_json5("connect/endpoints", &json(&self.connect))
                .map_err(|e| zerr("connect", e))?;
        }
        if self.no_listen {
            c.insert_json5("listen/endpoints", "[]")
                .map_err(|e| zerr("listen", e))?;
        } else if !self.listen.is_empty() {
            c.insert_json5("listen/endpoints", &json(&self.listen))
                .map_err(|e| zerr("listen", e))?;
        }
        if self.no_multicast_scouting {
            c.insert_json5("scouting/multicast/enabled", "false")
                .map_err(|e| zerr("scouting", e))?;
        }
        Ok(c)
    }

    /// Open a session.
    pub fn open(&self) -> Result<zenoh::Session> {
        zenoh::open(self.config()?)
            .wait()
            .map_err(|e| zerr("open", e))
    }
}

/// First port of the kernel's ephemeral range (`/proc/sys/net/ipv4/ip_local_port_range`,
/// 32768 when it cannot be read).
fn ephemeral_low() -> u16 {
    std::fs::read_to_string("/proc/sys/net/ipv4/ip_local_port_range")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse().ok())
        .unwrap_or(32768)
}

/// A free loopback TCP port for a service of this host to listen on.
///
/// The port is found below the kernel's ephemeral range, from 10000 up: the kernel never
/// gives those ports to outgoing connections, so a port found free stays free until the
/// service binds it unless someone binds it on purpose. (A port found by binding port 0
/// lies in the ephemeral range, where any process's next outgoing connection, a zenoh
/// session's for instance, can take it before the service starts listening.) The search
/// starts at a point drawn from the process id and moves on with a counter, so that
/// concurrent callers spread out.
///
/// Errors: [`Error::Transport`] when no port is free there.
pub fn free_port() -> Result<u16> {
    use std::sync::atomic::{AtomicU32, Ordering};
    static NEXT: AtomicU32 = AtomicU32::new(0);
    const FIRST: u32 = 10_000;
    let span = (ephemeral_low() as u32).saturating_sub(FIRST).max(1);
    let base = std::process::id().wrapping_mul(7919) % span;
    for _ in 0..span.min(4096) {
        let k = NEXT.fetch_add(1, Ordering::Relaxed);
        let port = (FIRST + (base + k) % span) as u16;
        if std::net::TcpListener::bind(("127.0.0.1", port)).is_ok() {
            return Ok(port);
        }
    }
    Err(Error::transport(
        "no free loopback port below the ephemeral range",
        None,
    ))
}

/// [`free_port`] as a zenoh endpoint, `tcp/127.0.0.1:<port>`.
pub fn free_endpoint() -> Result<String> {
    Ok(format!("tcp/127.0.0.1:{}", free_port()?))
}

/// The muster encoding of a zenoh payload: from its zenoh encoding when known, else sniffed.
pub fn encoding_of(enc: Option<&ZEncoding>, bytes: &[u8]) -> Encoding {
    enc.and_then(|e| Encoding::from_mime(&e.to_string()))
        .unwrap_or_else(|| Encoding::sniff(bytes))
}

/// The zenoh encoding to put on a payload of `enc`.
pub fn zenoh_encoding(enc: Encoding) -> ZEncoding {
    match enc {
        Encoding::Json => ZEncoding::APPLICATION_JSON,
        Encoding::Bincode => ZEncoding::from(muster::message::bus::BINCODE_MIME),
        other => ZEncoding::from(other.mime()),
    }
}
