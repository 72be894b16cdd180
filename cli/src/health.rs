//! `muster health`: is a service (or the zenoh router) up? For container health checks,
//! which run it inside images that have no shell: exit status 0 when healthy.

use anyhow::{bail, Result};
use muster_cli::args::ZenohArgs;
use muster_services::client::Client;
use std::time::{Duration, Instant};

/// What `muster health` looks for.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum Role {
    /// A zenoh router: a client session to the endpoint opens.
    Router,
    /// The fleet's learner: its liveliness token is seen through the endpoint.
    Learner,
    /// An allocator replica of the fleet: its liveliness token is seen.
    Allocator,
}

/// Check that a zenoh router, a learner or an allocator is up, through a zenoh client
/// session (the zenoh options below or `MUSTER_ZENOH_CONFIG`, in client mode). Exits
/// with status 0 when healthy, 1 otherwise, printing what was found.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub zenoh: ZenohArgs,
    /// What to check.
    #[arg(long, value_enum, default_value = "router")]
    pub role: Role,
    /// Fleet name.
    #[arg(long, env = "MUSTER_FLEET", default_value = "default")]
    pub fleet: String,
    /// The service instance to look for (default: any instance of the role).
    #[arg(long)]
    pub id: Option<String>,
    /// Give up after this many milliseconds.
    #[arg(long, default_value_t = 2000)]
    pub timeout_ms: u64,
}

pub fn run(a: Args) -> Result<()> {
    // A checker never listens (it would take the service's port) and always goes
    // through the endpoint it is given.
    let mut zenoh = a.zenoh.to_config();
    zenoh.mode = Some("client".into());
    zenoh.no_listen = true;
    let timeout = Duration::from_millis(a.timeout_ms);
    let start = Instant::now();
    // Try the endpoint for the time allowed, then fail (a service's own configuration
    // may say to wait forever).
    let mut config = zenoh.config()?;
    for (key, value) in [
        ("connect/timeout_ms", a.timeout_ms.to_string()),
        ("connect/exit_on_failure", "true".into()),
    ] {
        config
            .insert_json5(key, &value)
            .map_err(|e| anyhow::anyhow!("zenoh {key}: {e}"))?;
    }
    let client = Client::open(config, &a.fleet)?;
    let role = match a.role {
        Role::Router => {
            println!("router reachable ({} ms)", start.elapsed().as_millis());
            return Ok(());
        }
        Role::Learner => "learner",
        Role::Allocator => "allocator",
    };
    loop {
        let left = timeout.saturating_sub(start.elapsed());
        let ids = client.alive(role, left.max(Duration::from_millis(100)))?;
        let found = match &a.id {
            Some(id) => ids.iter().any(|i| i == id),
            None => !ids.is_empty(),
        };
        if found {
            println!("{role} alive: {}", ids.join(", "));
            return Ok(());
        }
        if start.elapsed() >= timeout {
            bail!(
                "no {role}{} of fleet {} alive (seen: {:?})",
                a.id.as_deref().map(|i| format!(" {i}")).unwrap_or_default(),
                a.fleet,
                ids
            );
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}
