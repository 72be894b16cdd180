//! Command-line front ends of the services, shared by the `muster-learner` and
//! `muster-allocator` binaries (services/) and `muster serve`.
//!
//! Settings come from a TOML file (`--settings`, default none; see configs/), then
//! environment variables (`MUSTER_FLEET`, ...), then flags, each overriding the last.

use super::allocator::AllocatorConfig;
use super::learner::LearnerConfig;
use crate::transport::zenoh_link::ZenohArgs;
use muster::error::{Error, Result};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Run the learner service: subscribes to demonstration batches, publishes weight updates.
#[derive(Debug, Clone, clap::Args)]
pub struct LearnerArgs {
    #[command(flatten)]
    pub zenoh: ZenohArgs,
    /// Service settings (TOML, e.g. configs/learner.toml).
    #[arg(long, env = "MUSTER_LEARNER_SETTINGS")]
    pub settings: Option<PathBuf>,
    /// Fleet name (keys `muster/<fleet>/...`).
    #[arg(long, env = "MUSTER_FLEET")]
    pub fleet: Option<String>,
    /// Learner id carried in the models it publishes.
    #[arg(long, env = "MUSTER_LEARNER_ID")]
    pub id: Option<String>,
    /// Publish at most one weight update per this many milliseconds.
    #[arg(long, env = "MUSTER_PUBLISH_INTERVAL_MS")]
    pub publish_interval_ms: Option<u64>,
    /// Publish a status report on `muster/<fleet>/status/learner/<id>` every this many
    /// milliseconds (0: never; default 1000).
    #[arg(long, env = "MUSTER_STATUS_INTERVAL_MS")]
    pub status_interval_ms: Option<u64>,
    /// Busy-poll iceoryx2 (lowest latency, one core spinning) instead of waiting on events.
    #[arg(long, env = "MUSTER_BUSY_POLL")]
    pub busy_poll: bool,
    /// Serve zenoh only (no iceoryx2 shared memory).
    #[arg(long, env = "MUSTER_NO_IPC")]
    pub no_ipc: bool,
    /// Keep the learner's state durably in this directory and resume from it.
    #[arg(long, env = "MUSTER_STATE_DIR")]
    pub state_dir: Option<PathBuf>,
    /// Weight formula (`scaled` or `paper`): replaces `[params]` by that formula's
    /// defaults unless the settings already name it.
    #[arg(long, env = "MUSTER_FORMULA")]
    pub formula: Option<muster::infer::Formula>,
    /// Which method makes the published models: `cv_formula` (the CV formulas, the
    /// default) or `inverse` (inverse optimisation, settings in `[inverse]`).
    #[arg(long = "model-kind", env = "MUSTER_MODEL_KIND")]
    pub model_kind: Option<muster::model::ModelKind>,
}

/// Run the allocator service: serves allocation requests with the latest weights.
#[derive(Debug, Clone, clap::Args)]
pub struct AllocatorArgs {
    #[command(flatten)]
    pub zenoh: ZenohArgs,
    /// Service settings (TOML, e.g. configs/allocator.toml).
    #[arg(long, env = "MUSTER_ALLOCATOR_SETTINGS")]
    pub settings: Option<PathBuf>,
    /// Fleet name (keys `muster/<fleet>/...`).
    #[arg(long, env = "MUSTER_FLEET")]
    pub fleet: Option<String>,
    /// Id of this replica (liveliness token, reply attachment); default
    /// `allocator-<host>-<pid>`.
    #[arg(long, env = "MUSTER_ALLOCATOR_ID")]
    pub id: Option<String>,
    /// A model file to serve until the learner publishes one.
    #[arg(long, env = "MUSTER_INITIAL_MODEL")]
    pub initial_model: Option<PathBuf>,
    /// Worker threads solving requests.
    #[arg(long, env = "MUSTER_WORKERS")]
    pub workers: Option<usize>,
    /// Publish a status report on `muster/<fleet>/status/allocator/<id>` every this many
    /// milliseconds (0: never; default 1000).
    #[arg(long, env = "MUSTER_STATUS_INTERVAL_MS")]
    pub status_interval_ms: Option<u64>,
    /// Busy-poll iceoryx2 (lowest latency, one core spinning) instead of waiting on events.
    #[arg(long, env = "MUSTER_BUSY_POLL")]
    pub busy_poll: bool,
    /// Serve zenoh only (no iceoryx2 shared memory).
    #[arg(long, env = "MUSTER_NO_IPC")]
    pub no_ipc: bool,
}

/// Run a zenoh router: zenoh's own router runtime (a session in router mode, which is what
/// zenohd runs, without zenohd's plugin loader) with the given configuration, for images
/// and hosts without zenohd. The configurations of configs/zenoh/ serve both.
#[derive(Debug, Clone, clap::Args)]
pub struct RouterArgs {
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

/// Run the router until SIGINT/SIGTERM.
///
/// Errors: [`Error::Invalid`] for a `--mode` other than `router`; the configuration's or
/// the session's errors (a port in use, a certificate that cannot be read).
pub fn router_main(args: &RouterArgs) -> Result<()> {
    let mut z = args.zenoh.clone();
    if let Some(m) = z.mode.as_deref().filter(|m| *m != "router") {
        return Err(Error::Invalid(format!(
            "a router runs in router mode, not {m:?}"
        )));
    }
    z.mode = Some("router".into());
    let stop = stop_flag()?;
    let session = z.open()?;
    tracing::info!(zid = %session.zid(), "zenoh router running");
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    zenoh::Wait::wait(session.close())
        .map_err(|e| Error::Transport(format!("zenoh close: {e}")))?;
    tracing::info!("zenoh router stopped");
    Ok(())
}

fn read_settings<T: serde::de::DeserializeOwned + Default>(path: Option<&Path>) -> Result<T> {
    match path {
        None => Ok(T::default()),
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .map_err(|e| Error::io(format!("reading {}", p.display()), e))?;
            toml::from_str(&text)
                .map_err(|e| Error::Invalid(format!("settings {}: {e}", p.display())))
        }
    }
}

impl LearnerArgs {
    /// The effective settings.
    pub fn resolve(&self) -> Result<LearnerConfig> {
        let mut c: LearnerConfig = read_settings(self.settings.as_deref())?;
        if let Some(f) = &self.fleet {
            c.fleet.clone_from(f);
        }
        if let Some(i) = &self.id {
            c.id = Some(i.clone());
        }
        if let Some(ms) = self.publish_interval_ms {
            c.publish_interval_ms = ms;
        }
        if let Some(ms) = self.status_interval_ms {
            c.status_interval_ms = ms;
        }
        c.busy_poll |= self.busy_poll;
        c.ipc &= !self.no_ipc;
        if let Some(d) = &self.state_dir {
            c.state_dir = Some(d.clone());
        }
        if let Some(f) = self.formula {
            if f != c.params.formula {
                c.params = muster::infer::WeightParams::for_formula(f);
            }
        }
        if let Some(k) = self.model_kind {
            c.model = k;
        }
        c.params.validate()?;
        c.inverse.validate()?;
        Ok(c)
    }
}

impl AllocatorArgs {
    /// The effective settings.
    pub fn resolve(&self) -> Result<AllocatorConfig> {
        let mut c: AllocatorConfig = read_settings(self.settings.as_deref())?;
        if let Some(f) = &self.fleet {
            c.fleet.clone_from(f);
        }
        if let Some(i) = &self.id {
            c.id = Some(i.clone());
        }
        if let Some(m) = &self.initial_model {
            c.initial_model = Some(m.clone());
        }
        if let Some(w) = self.workers {
            c.workers = w;
        }
        if let Some(ms) = self.status_interval_ms {
            c.status_interval_ms = ms;
        }
        c.busy_poll |= self.busy_poll;
        c.ipc &= !self.no_ipc;
        Ok(c)
    }
}

/// A flag set by SIGINT or SIGTERM.
pub fn stop_flag() -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    ctrlc::set_handler(move || s.store(true, Ordering::Relaxed))
        .map_err(|e| Error::Invalid(format!("installing the signal handler: {e}")))?;
    Ok(stop)
}

/// Run the learner until SIGINT/SIGTERM.
pub fn learner_main(args: &LearnerArgs) -> Result<()> {
    let cfg = args.resolve()?;
    let stop = stop_flag()?;
    super::runtime::run_learner(&cfg, &args.zenoh, &stop)
}

/// Run the allocator until SIGINT/SIGTERM.
pub fn allocator_main(args: &AllocatorArgs) -> Result<()> {
    let cfg = args.resolve()?;
    let stop = stop_flag()?;
    super::runtime::run_allocator(&cfg, &args.zenoh, &stop)
}

/// Logging to stderr, filtered by `MUSTER_LOG` (default `info`).
pub fn init_logging() {
    let _ = tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        // Colours only on a terminal, not in log files or `docker logs`.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("MUSTER_LOG")
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .try_init();
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct L {
        #[command(flatten)]
        a: LearnerArgs,
    }
    #[derive(Parser)]
    struct A {
        #[command(flatten)]
        a: AllocatorArgs,
    }

    #[test]
    fn shipped_settings_parse_and_flags_override() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs");
        let l = L::parse_from([
            "x",
            "--settings",
            &format!("{dir}/learner.toml"),
            "--fleet",
            "f1",
            "--busy-poll",
        ]);
        let c = l.a.resolve().unwrap();
        assert_eq!(c.fleet, "f1");
        assert!(c.busy_poll && c.ipc);
        assert_eq!(c.params, muster::WeightParams::default());
        let l = L::parse_from([
            "x",
            "--settings",
            &format!("{dir}/learner.toml"),
            "--formula",
            "paper",
        ]);
        assert_eq!(l.a.resolve().unwrap().params, muster::WeightParams::paper());
        let l = L::parse_from([
            "x",
            "--settings",
            &format!("{dir}/learner.toml"),
            "--model-kind",
            "inverse",
        ]);
        let c = l.a.resolve().unwrap();
        assert_eq!(c.model, muster::model::ModelKind::Inverse);
        assert_eq!(
            c.inverse,
            super::super::inverse::InverseLearnerConfig::default()
        );
        let a = A::parse_from([
            "x",
            "--settings",
            &format!("{dir}/allocator.toml"),
            "--no-ipc",
            "--workers",
            "3",
        ]);
        let c = a.a.resolve().unwrap();
        assert_eq!((c.fleet.as_str(), c.workers, c.ipc), ("default", 3, false));
        // Unknown keys are refused with the file named.
        let bad = std::env::temp_dir().join(format!("muster-bad-{}.toml", std::process::id()));
        std::fs::write(&bad, "fleet = \"x\"\nbogus = 1\n").unwrap();
        let l = L::parse_from(["x", "--settings", bad.to_str().unwrap()]);
        let e = l.a.resolve().unwrap_err().to_string();
        assert!(e.contains("bogus") && e.contains("muster-bad"), "{e}");
        let _ = std::fs::remove_file(bad);
        // Each service has its own limits: the allocator's time cap is not a learner key.
        let bad = std::env::temp_dir().join(format!("muster-limits-{}.toml", std::process::id()));
        std::fs::write(&bad, "[limits]\nmax_time_limit_ms = 5\n").unwrap();
        let l = L::parse_from(["x", "--settings", bad.to_str().unwrap()]);
        let e = l.a.resolve().unwrap_err().to_string();
        assert!(e.contains("max_time_limit_ms"), "{e}");
        let a = A::parse_from(["x", "--settings", bad.to_str().unwrap()]);
        assert_eq!(a.a.resolve().unwrap().limits.max_time_limit_ms, 5);
        let _ = std::fs::remove_file(bad);
    }
}
