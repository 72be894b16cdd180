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
    /// Take this identity instead of the profile's own: the user name of
    /// `transport.auth.usrpwd` (where the profile names one), and the file names of its
    /// TLS keys and certificates and of its password file (`NAME.key`, `NAME.pem`,
    /// `NAME.password` in the directories the profile names). One profile then serves
    /// several identities of one role, e.g. the routers `router-a` and `router-b`.
    pub identity: Option<String>,
    /// The file holding the session's password, for a profile that names a user
    /// (`transport.auth.usrpwd.user`). Without it a profile's password
    /// `"file:PATH"` ([`PASSWORD_FILE_PREFIX`]) is read from PATH: the shipped profiles
    /// name `certs/USER.password`, where `muster certs` writes it
    /// ([`crate::credentials`]).
    pub password_file: Option<PathBuf>,
}

/// The TLS file settings that [`ZenohConfig::identity`] renames.
const TLS_FILES: [&str; 4] = [
    "transport/link/tls/connect_certificate",
    "transport/link/tls/connect_private_key",
    "transport/link/tls/listen_certificate",
    "transport/link/tls/listen_private_key",
];

/// A string setting of `c` at `key`, or `None` when it is unset (zenoh's `null`).
fn get_string(c: &zenoh::Config, key: &str) -> Result<Option<String>> {
    let json = c.get_json(key).map_err(|e| zerr(key, e))?;
    match serde_json::from_str::<serde_json::Value>(&json) {
        Ok(serde_json::Value::String(v)) => Ok(Some(v)),
        Ok(serde_json::Value::Null) => Ok(None),
        _ => Err(Error::Invalid(format!(
            "zenoh setting {key} should be a string, not {json}"
        ))),
    }
}

fn set_string(c: &mut zenoh::Config, key: &str, value: &str) -> Result<()> {
    let json = serde_json::to_string(value).expect("strings serialize");
    c.insert_json5(key, &json).map_err(|e| zerr(key, e))
}

/// The prefix of a password setting that names the file holding the password
/// (`password: "file:certs/client.password"`), as the shipped profiles do: zenoh's own
/// loader takes the setting as it is, muster's ([`ZenohConfig::config`]) reads the file.
pub const PASSWORD_FILE_PREFIX: &str = "file:";

/// Apply [`ZenohConfig::identity`] and [`ZenohConfig::password_file`] to `c`, and read a
/// password given as [`PASSWORD_FILE_PREFIX`]`PATH`.
fn apply_identity(
    c: &mut zenoh::Config,
    identity: Option<&str>,
    password_file: Option<&std::path::Path>,
) -> Result<()> {
    const USER: &str = "transport/auth/usrpwd/user";
    const PASSWORD: &str = "transport/auth/usrpwd/password";
    let renamed = |path: &str, id: &str| -> String {
        let path = PathBuf::from(path);
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or("pem")
            .to_string();
        path.with_file_name(format!("{id}.{ext}"))
            .to_string_lossy()
            .into_owned()
    };
    if let Some(id) = identity {
        if id.is_empty()
            || !id
                .chars()
                .all(|ch| ch.is_ascii_alphanumeric() || matches!(ch, '-' | '_' | '.'))
            || id.starts_with('.')
        {
            return Err(Error::Invalid(format!(
                "identity {id:?}: letters, digits, '-', '_' and '.' only"
            )));
        }
        for key in TLS_FILES {
            if let Some(path) = get_string(c, key)? {
                set_string(c, key, &renamed(&path, id))?;
            }
        }
        if get_string(c, USER)?.is_some() {
            set_string(c, USER, id)?;
            if let Some(p) = get_string(c, PASSWORD)? {
                if let Some(path) = p.strip_prefix(PASSWORD_FILE_PREFIX) {
                    set_string(
                        c,
                        PASSWORD,
                        &format!("{PASSWORD_FILE_PREFIX}{}", renamed(path, id)),
                    )?;
                }
            }
        }
    }
    let user = get_string(c, USER)?;
    let file = match (password_file, &user) {
        (Some(p), None) => {
            return Err(Error::Invalid(format!(
                "a password file ({}) was given but the zenoh profile names no user (transport.auth.usrpwd.user)",
                p.display()
            )))
        }
        (Some(p), Some(_)) => p.to_path_buf(),
        (None, _) => match get_string(c, PASSWORD)? {
            Some(p) if p.starts_with(PASSWORD_FILE_PREFIX) => {
                PathBuf::from(&p[PASSWORD_FILE_PREFIX.len()..])
            }
            // No password, or the profile's own.
            _ => return Ok(()),
        },
    };
    let user = user.unwrap_or_default();
    let password = crate::credentials::read_password(&file).map_err(|e| match e {
        Error::Io { .. } => Error::Invalid(format!(
            "the password of zenoh user {user:?}: {e} (muster certs writes it beside the certificates; or give --password-file / MUSTER_ZENOH_PASSWORD_FILE)"
        )),
        other => other,
    })?;
    set_string(c, PASSWORD, &password)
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
            identity: None,
            password_file: None,
        }
    }

    /// The zenoh configuration these options describe. Errors: the file cannot be read or
    /// parsed, an override is not valid, or the profile names a user whose password cannot
    /// be found ([`ZenohConfig::password_file`]).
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
        apply_identity(
            &mut c,
            self.identity.as_deref(),
            self.password_file.as_deref(),
        )?;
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A profile naming user `client` and password `pw` with TLS files under `dir`.
    fn profile(dir: &std::path::Path, pw: &str) -> PathBuf {
        let path = dir.join("client.json5");
        let certs = dir.join("certs");
        std::fs::write(
            &path,
            format!(
                r#"{{ mode: "client",
  transport: {{
    link: {{ tls: {{ connect_certificate: "{c}/client.pem", connect_private_key: "{c}/client.key" }} }},
    auth: {{ usrpwd: {{ user: "client", password: "{pw}" }} }} }} }}"#,
                c = certs.display(),
                pw = pw.replace("CERTS", &certs.display().to_string()),
            ),
        )
        .unwrap();
        path
    }

    fn get(c: &zenoh::Config, key: &str) -> Option<String> {
        get_string(c, key).unwrap()
    }

    #[test]
    fn a_profile_s_password_comes_from_the_file_it_names_or_the_one_given() {
        let dir = tempfile::tempdir().unwrap();
        let certs = dir.path().join("certs");
        std::fs::create_dir(&certs).unwrap();
        let ids = ["client".to_string(), "producer-2".to_string()];
        crate::credentials::ensure(&certs, &ids, false).unwrap();
        let read = |id: &str| {
            crate::credentials::read_password(&crate::credentials::password_path(&certs, id))
                .unwrap()
        };
        let z = |identity: Option<&str>, password_file: Option<PathBuf>| ZenohConfig {
            config: Some(profile(dir.path(), "file:CERTS/client.password")),
            identity: identity.map(str::to_string),
            password_file,
            ..Default::default()
        };
        // From the file the profile names.
        let c = z(None, None).config().unwrap();
        assert_eq!(
            get(&c, "transport/auth/usrpwd/password"),
            Some(read("client"))
        );
        // Another identity: its user, its TLS files, its password file.
        let c = z(Some("producer-2"), None).config().unwrap();
        assert_eq!(
            get(&c, "transport/auth/usrpwd/user").as_deref(),
            Some("producer-2")
        );
        assert_eq!(
            get(&c, "transport/link/tls/connect_certificate"),
            Some(certs.join("producer-2.pem").display().to_string())
        );
        assert_eq!(
            get(&c, "transport/link/tls/connect_private_key"),
            Some(certs.join("producer-2.key").display().to_string())
        );
        assert_eq!(
            get(&c, "transport/auth/usrpwd/password"),
            Some(read("producer-2"))
        );
        // A file given wins.
        let given = dir.path().join("given");
        std::fs::write(&given, "0123456789abcdefghij\n").unwrap();
        let c = z(None, Some(given.clone())).config().unwrap();
        assert_eq!(
            get(&c, "transport/auth/usrpwd/password").as_deref(),
            Some("0123456789abcdefghij")
        );
        // Missing: an error that says where it looked and what to do.
        let e = z(Some("nobody"), None).config().unwrap_err().to_string();
        assert!(
            e.contains("nobody.password") && e.contains("muster certs"),
            "{e}"
        );
        // A bad identity name, and a password file for a profile without a user.
        assert!(z(Some("../x"), None).config().is_err());
        let no_user = ZenohConfig {
            password_file: Some(given),
            ..Default::default()
        };
        assert!(no_user
            .config()
            .unwrap_err()
            .to_string()
            .contains("no user"));
        // A profile that holds its own password keeps it.
        let own = ZenohConfig {
            config: Some(profile(dir.path(), "own-password-of-the-operator")),
            ..Default::default()
        };
        let c = own.config().unwrap();
        assert_eq!(
            get(&c, "transport/auth/usrpwd/password").as_deref(),
            Some("own-password-of-the-operator")
        );
        // No user, no password: nothing to do (zenoh's default configuration).
        assert!(ZenohConfig::default().config().is_ok());
    }
}
