//! `muster certs`: the fleet's CA and one key and certificate per identity for the secure
//! zenoh profiles, without OpenSSL (muster_services::certs).

use anyhow::Result;
use muster_services::certs::{issue, Plan};
use std::path::PathBuf;

#[derive(clap::Args)]
#[command(
    after_help = "Files (keys ECDSA P-256 PKCS#8 PEM, mode 0600; certificates PEM X.509 v3):
  DIR/ca.pem, DIR/ca.key       the CA: root_ca_certificate of every profile; keep ca.key offline
  DIR/NAME.pem, DIR/NAME.key   one per identity, CN = NAME (what zenoh's access control matches),
                               serverAuth + clientAuth, names localhost 127.0.0.1 ::1 NAME and --name
  DIR/NAME.password            one per identity: 32 random letters and digits, mode 0600; the
                               secure profiles read it (zenoh user NAME)
  DIR/credentials.txt          the routers' dictionary, NAME:PASSWORD per NAME.password, mode 0600
Files that exist are kept unless --force: a later run issues new identities from the same CA
(and rewrites the dictionary with them).

Examples:
  muster certs                                   # certs/ for learner allocator producer client
                                                 # dashboard ros2 router router-a router-b
  muster certs -n router.example.org -n 192.0.2.10
  muster certs -i producer-2                     # one more identity from the same CA"
)]
pub struct Args {
    /// Output directory.
    #[arg(short, long, default_value = "certs", env = "MUSTER_CERTS_DIR")]
    out: PathBuf,
    /// An identity to issue, its certificate's common name and zenoh user name
    /// (repeatable; default: learner allocator producer client dashboard ros2 router
    /// router-a router-b).
    #[arg(short, long = "identity", value_name = "NAME")]
    identities: Vec<String>,
    /// An extra subjectAltName of every certificate issued by this run: a host name or an
    /// IP address (`DNS:` or `IP:` prefixes accepted; repeatable).
    #[arg(short, long = "name", value_name = "NAME")]
    names: Vec<String>,
    /// Validity of the identities' certificates, days.
    #[arg(long, default_value_t = 365)]
    days: u32,
    /// Validity of a new CA, days.
    #[arg(long, default_value_t = 3650)]
    ca_days: u32,
    /// Replace the CA and every identity named.
    #[arg(long)]
    force: bool,
}

pub fn run(a: Args) -> Result<()> {
    let plan = Plan {
        out: a.out,
        identities: a.identities,
        names: a.names,
        days: a.days,
        ca_days: a.ca_days,
        force: a.force,
    };
    for f in issue(&plan)? {
        let what = if f.written { "wrote" } else { "kept " };
        println!("{what} {}", f.path.display());
    }
    Ok(())
}
