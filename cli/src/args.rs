//! Command-line arguments shared by the binaries, turned into the typed configurations
//! the libraries take.
//!
//! A service's settings come from a TOML file (`--settings`, default none; see configs/),
//! then environment variables (`MUSTER_FLEET`, ...), then flags, each overriding the
//! last. zenoh's flags follow zenoh's own examples: `-c/--config FILE` (a zenoh JSON5
//! configuration), `-e/--connect ENDPOINT`, `-l/--listen ENDPOINT`, `-m/--mode`,
//! `--no-multicast-scouting`; flags override the file.

use muster::error::Result;
use muster_dashboard::DashboardConfig;
use muster_services::service::allocator::AllocatorConfig;
use muster_services::service::learner::LearnerConfig;
use muster_services::service::settings;
use muster_services::transport::net::ZenohConfig;
use std::path::PathBuf;

/// How to open a zenoh session ([`ZenohConfig`]).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ZenohArgs {
    /// A zenoh configuration file (JSON5).
    #[arg(short = 'c', long = "config", env = "MUSTER_ZENOH_CONFIG")]
    pub config: Option<PathBuf>,
    /// Endpoints to connect to, e.g. `tcp/192.0.2.1:7447` (repeatable).
    #[arg(short = 'e', long = "connect")]
    pub connect: Vec<String>,
    /// Endpoints to listen on, e.g. `tcp/127.0.0.1:7448` (repeatable).
    #[arg(short = 'l', long = "listen")]
    pub listen: Vec<String>,
    /// Session mode: peer (default), client or router.
    #[arg(short = 'm', long = "mode")]
    pub mode: Option<String>,
    /// Disable multicast scouting (discovery of peers on the LAN).
    #[arg(long)]
    pub no_multicast_scouting: bool,
    /// Take identity NAME instead of the profile's: its zenoh user name and its TLS and
    /// password files NAME.key, NAME.pem, NAME.password beside the profile's (e.g.
    /// router-a with the router profile).
    #[arg(long, value_name = "NAME", env = "MUSTER_ZENOH_IDENTITY")]
    pub identity: Option<String>,
    /// The file holding the zenoh password of a profile that names a user (default: the
    /// file the profile's password names, "file:certs/USER.password" in the shipped
    /// profiles, as `muster certs` writes it).
    #[arg(long, value_name = "FILE", env = "MUSTER_ZENOH_PASSWORD_FILE")]
    pub password_file: Option<PathBuf>,
}

impl ZenohArgs {
    /// The session configuration these flags describe.
    pub fn to_config(&self) -> ZenohConfig {
        ZenohConfig {
            config: self.config.clone(),
            connect: self.connect.clone(),
            listen: self.listen.clone(),
            mode: self.mode.clone(),
            no_multicast_scouting: self.no_multicast_scouting,
            no_listen: false,
            identity: self.identity.clone(),
            password_file: self.password_file.clone(),
        }
    }
}

/// The flags every service has: how it reaches the fleet, and how it serves.
#[derive(Debug, Clone, clap::Args)]
pub struct ServiceFlags {
    #[command(flatten)]
    #[allow(missing_docs)] // flattened: its flags document themselves
    pub zenoh: ZenohArgs,
    /// Fleet name (keys `muster/<fleet>/...`).
    #[arg(long, env = "MUSTER_FLEET")]
    pub fleet: Option<String>,
    /// Publish a status report on `muster/<fleet>/status/<role>/<id>` every this many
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

/// The settings the shared flags override, in either service's configuration.
struct Common<'a> {
    fleet: &'a mut String,
    status_interval_ms: &'a mut u64,
    busy_poll: &'a mut bool,
    ipc: &'a mut bool,
}

impl ServiceFlags {
    fn apply(&self, c: Common<'_>) {
        if let Some(f) = &self.fleet {
            c.fleet.clone_from(f);
        }
        if let Some(ms) = self.status_interval_ms {
            *c.status_interval_ms = ms;
        }
        *c.busy_poll |= self.busy_poll;
        *c.ipc &= !self.no_ipc;
    }
}

/// Run the learner service: subscribes to demonstration batches, publishes weight updates.
#[derive(Debug, Clone, clap::Args)]
pub struct LearnerArgs {
    #[command(flatten)]
    #[allow(missing_docs)] // flattened: its flags document themselves
    pub service: ServiceFlags,
    /// Service settings (TOML, e.g. configs/learner.toml).
    #[arg(long, env = "MUSTER_LEARNER_SETTINGS")]
    pub settings: Option<PathBuf>,
    /// Learner id carried in the models it publishes.
    #[arg(long, env = "MUSTER_LEARNER_ID")]
    pub id: Option<String>,
    /// Publish at most one weight update per this many milliseconds.
    #[arg(long, env = "MUSTER_PUBLISH_INTERVAL_MS")]
    pub publish_interval_ms: Option<u64>,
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
    /// Bootstrap replicates behind each model's confidence (`[confidence] replicates`,
    /// default 200); 0 publishes models without, and ingests fastest.
    #[arg(long, env = "MUSTER_CONFIDENCE_REPLICATES")]
    pub confidence_replicates: Option<usize>,
}

impl LearnerArgs {
    /// The effective settings: the file's, overridden by the flags, validated.
    pub fn resolve(&self) -> Result<LearnerConfig> {
        let mut c: LearnerConfig = settings::load(self.settings.as_deref())?;
        self.service.apply(Common {
            fleet: &mut c.fleet,
            status_interval_ms: &mut c.status_interval_ms,
            busy_poll: &mut c.busy_poll,
            ipc: &mut c.ipc,
        });
        if let Some(i) = &self.id {
            c.id = Some(i.clone());
        }
        if let Some(ms) = self.publish_interval_ms {
            c.publish_interval_ms = ms;
        }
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
        if let Some(b) = self.confidence_replicates {
            c.confidence.replicates = b;
        }
        c.params.validate()?;
        c.inverse.validate()?;
        Ok(c)
    }
}

/// Run the allocator service: serves allocation requests with the latest weights.
#[derive(Debug, Clone, clap::Args)]
pub struct AllocatorArgs {
    #[command(flatten)]
    #[allow(missing_docs)] // flattened: its flags document themselves
    pub service: ServiceFlags,
    /// Service settings (TOML, e.g. configs/allocator.toml).
    #[arg(long, env = "MUSTER_ALLOCATOR_SETTINGS")]
    pub settings: Option<PathBuf>,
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
    /// Threads one request's solve may use: 2 gives a large request a second thread
    /// (the neighbourhood search) while a core is idle; 1 never does.
    #[arg(long, env = "MUSTER_SOLVE_THREADS")]
    pub solve_threads: Option<usize>,
    /// Deterministic mode: each solve shares this many work units among its phases
    /// instead of the time, on one thread, so that the same request gets the same reply
    /// on every replica (docs/allocation.md, "The deterministic mode").
    #[arg(long, env = "MUSTER_WORK_LIMIT", value_parser = clap::value_parser!(u64).range(1..))]
    pub work_limit: Option<u64>,
}

impl AllocatorArgs {
    /// The effective settings: the file's, overridden by the flags.
    pub fn resolve(&self) -> Result<AllocatorConfig> {
        let mut c: AllocatorConfig = settings::load(self.settings.as_deref())?;
        self.service.apply(Common {
            fleet: &mut c.fleet,
            status_interval_ms: &mut c.status_interval_ms,
            busy_poll: &mut c.busy_poll,
            ipc: &mut c.ipc,
        });
        if let Some(i) = &self.id {
            c.id = Some(i.clone());
        }
        if let Some(m) = &self.initial_model {
            c.initial_model = Some(m.clone());
        }
        if let Some(w) = self.workers {
            c.workers = w;
        }
        if let Some(t) = self.solve_threads {
            c.solve_threads = t;
        }
        if let Some(n) = self.work_limit {
            c.work_limit = Some(n);
        }
        Ok(c)
    }
}

/// Run a zenoh router: zenoh's own router runtime (a session in router mode, which is what
/// zenohd runs, without zenohd's plugin loader) with the given configuration, for images
/// and hosts without zenohd. The configurations of configs/zenoh/ serve both.
#[derive(Debug, Clone, clap::Args)]
pub struct RouterArgs {
    #[command(flatten)]
    #[allow(missing_docs)] // flattened: its flags document themselves
    pub zenoh: ZenohArgs,
}

/// Serve a live web page of a fleet: the learner's current weights (a task × trait heat
/// map) and their history, the services alive and the model each allocator serves, the
/// allocation traffic and the last allocations. Read-only: it sends nothing to the fleet.
#[derive(Debug, Clone, clap::Args)]
pub struct DashboardArgs {
    #[command(flatten)]
    #[allow(missing_docs)] // flattened: its flags document themselves
    pub zenoh: ZenohArgs,
    /// Fleet name (keys `muster/<fleet>/...`).
    #[arg(long, env = "MUSTER_FLEET", default_value = "default")]
    pub fleet: String,
    /// Address the web server binds (127.0.0.1: this host only).
    #[arg(long, env = "MUSTER_DASHBOARD_BIND", default_value = "127.0.0.1")]
    pub bind: std::net::IpAddr,
    /// Port of the web server (0: any free port; the URL is printed).
    #[arg(long, env = "MUSTER_DASHBOARD_PORT", default_value_t = 7070)]
    pub port: u16,
}

impl DashboardArgs {
    /// The dashboard's configuration.
    pub fn to_config(&self) -> DashboardConfig {
        DashboardConfig {
            zenoh: self.zenoh.to_config(),
            fleet: self.fleet.clone(),
            bind: self.bind,
            port: self.port,
        }
    }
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

    fn configs(file: &str) -> String {
        format!("{}/../configs/{file}", env!("CARGO_MANIFEST_DIR"))
    }

    #[test]
    fn shipped_settings_parse_and_flags_override() {
        let learner = configs("learner.toml");
        let l = L::parse_from(["x", "--settings", &learner, "--fleet", "f1", "--busy-poll"]);
        let c = l.a.resolve().unwrap();
        assert_eq!(c.fleet, "f1");
        assert!(c.busy_poll && c.ipc);
        assert_eq!(c.params, muster::WeightParams::default());
        let l = L::parse_from(["x", "--settings", &learner, "--formula", "paper"]);
        assert_eq!(l.a.resolve().unwrap().params, muster::WeightParams::paper());
        let l = L::parse_from(["x", "--settings", &learner, "--model-kind", "inverse"]);
        let c = l.a.resolve().unwrap();
        assert_eq!(c.model, muster::model::ModelKind::Inverse);
        assert_eq!(
            c.inverse,
            muster_services::service::inverse::InverseLearnerConfig::default()
        );
        let allocator = configs("allocator.toml");
        let a = A::parse_from(["x", "--settings", &allocator, "--no-ipc", "--workers", "3"]);
        let c = a.a.resolve().unwrap();
        assert_eq!((c.fleet.as_str(), c.workers, c.ipc), ("default", 3, false));
        assert_eq!(c.solve_threads, 2);
        let a = A::parse_from(["x", "--settings", &allocator, "--solve-threads", "1"]);
        assert_eq!(a.a.resolve().unwrap().solve_threads, 1);
        assert_eq!(a.a.resolve().unwrap().work_limit, None);
        let a = A::parse_from(["x", "--settings", &allocator, "--work-limit", "500000"]);
        assert_eq!(a.a.resolve().unwrap().work_limit, Some(500_000));
        assert!(A::try_parse_from(["x", "--work-limit", "0"]).is_err());
    }

    #[test]
    fn settings_files_with_unknown_or_foreign_keys_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let bad = dir.path().join("muster-bad.toml");
        std::fs::write(&bad, "fleet = \"x\"\nbogus = 1\n").unwrap();
        let l = L::parse_from(["x", "--settings", bad.to_str().unwrap()]);
        let e = l.a.resolve().unwrap_err().to_string();
        assert!(e.contains("bogus") && e.contains("muster-bad"), "{e}");
        // Each service has its own limits: the allocator's time cap is not a learner key.
        let limits = dir.path().join("muster-limits.toml");
        std::fs::write(&limits, "[limits]\nmax_time_limit_ms = 5\n").unwrap();
        let l = L::parse_from(["x", "--settings", limits.to_str().unwrap()]);
        let e = l.a.resolve().unwrap_err().to_string();
        assert!(e.contains("max_time_limit_ms"), "{e}");
        let a = A::parse_from(["x", "--settings", limits.to_str().unwrap()]);
        assert_eq!(a.a.resolve().unwrap().limits.max_time_limit_ms, 5);
    }
}
