//! The fleet's certificates, made without OpenSSL (`muster certs`): a certificate
//! authority and one key and certificate per identity, for the secure zenoh profiles
//! (configs/zenoh/secure/, docs/security.md). The same files as scripts/gen-certs.sh:
//!
//! * `DIR/ca.pem`, `DIR/ca.key`: the CA (CN "muster fleet CA", CA:TRUE, key usage
//!   keyCertSign and cRLSign), the `root_ca_certificate` of every profile; its key is only
//!   needed to issue more certificates;
//! * `DIR/NAME.pem`, `DIR/NAME.key` per identity: CN = NAME, which is what zenoh's access
//!   control matches (`cert_common_names`); CA:FALSE; extended key usage serverAuth and
//!   clientAuth (every zenoh node both accepts and opens TLS links); subjectAltNames
//!   localhost, 127.0.0.1, ::1, NAME (a container's service name) and the extra names and
//!   addresses asked for, since zenoh checks the name it connects to.
//!
//! * `DIR/NAME.password` per identity and the router's dictionary `DIR/credentials.txt`
//!   ([`crate::credentials`]): a random password per identity, made with the certificates.
//!
//! Keys and passwords are written with mode 0600; keys are ECDSA P-256 in PKCS#8 PEM.
//! Files that exist are kept unless `force` is set, so a later run issues new identities
//! from the same CA.

use muster::error::{Error, Result};
use rcgen::{
    BasicConstraints, CertificateParams, DistinguishedName, DnType, ExtendedKeyUsagePurpose, IsCa,
    Issuer, KeyPair, KeyUsagePurpose,
};
use std::path::{Path, PathBuf};
use time::{Duration, OffsetDateTime};

/// The identities of a fleet when none are named.
pub const DEFAULT_IDENTITIES: [&str; 9] = [
    "learner",
    "allocator",
    "producer",
    "client",
    "dashboard",
    "ros2",
    "router",
    "router-a",
    "router-b",
];

/// What to issue.
#[derive(Debug, Clone)]
pub struct Plan {
    /// Output directory (created).
    pub out: PathBuf,
    /// Identities (common names); empty means [`DEFAULT_IDENTITIES`].
    pub identities: Vec<String>,
    /// Extra subjectAltNames of every certificate issued: host names or IP addresses
    /// (a `DNS:` or `IP:` prefix is accepted and dropped).
    pub names: Vec<String>,
    /// Validity of the identities' certificates, days.
    pub days: u32,
    /// Validity of a new CA, days.
    pub ca_days: u32,
    /// Replace the CA and every identity named.
    pub force: bool,
}

impl Plan {
    /// The defaults of `muster certs`: `out`, the default identities, 365 and 3650 days.
    pub fn new(out: impl Into<PathBuf>) -> Plan {
        Plan {
            out: out.into(),
            identities: Vec::new(),
            names: Vec::new(),
            days: 365,
            ca_days: 3650,
            force: false,
        }
    }
}

/// One file written or kept.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Issued {
    /// The file.
    pub path: PathBuf,
    /// Whether this run wrote it (false: it existed and was kept).
    pub written: bool,
}

fn cert_error(what: &str, e: rcgen::Error) -> Error {
    Error::Invalid(format!("{what}: {e}"))
}

/// Check an identity name: it becomes a file name and a common name.
fn check_identity(id: &str) -> Result<()> {
    let ok = !id.is_empty()
        && id.len() <= 64
        && id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_' || c == '.')
        && !id.starts_with('.');
    if ok {
        Ok(())
    } else {
        Err(Error::Invalid(format!(
            "identity {id:?}: use 1 to 64 letters, digits, '-', '_' or '.', not starting with '.'"
        )))
    }
}

/// A subjectAltName as rcgen reads it: `DNS:` and `IP:` prefixes dropped.
fn san(name: &str) -> Result<String> {
    let n = name
        .strip_prefix("DNS:")
        .or_else(|| name.strip_prefix("IP:"))
        .unwrap_or(name)
        .trim();
    if n.is_empty() || n.contains(char::is_whitespace) {
        return Err(Error::Invalid(format!(
            "subjectAltName {name:?} is empty or has spaces"
        )));
    }
    Ok(n.to_string())
}

fn write(path: &Path, text: &str, private: bool) -> Result<()> {
    if private {
        return crate::credentials::write_private(path, text);
    }
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, text).map_err(|e| Error::io(format!("writing {}", tmp.display()), e))?;
    std::fs::rename(&tmp, path).map_err(|e| Error::io(format!("writing {}", path.display()), e))
}

fn read(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| Error::io(format!("reading {}", path.display()), e))
}

fn validity(params: &mut CertificateParams, days: u32) {
    let now = OffsetDateTime::now_utc();
    // An hour back: clocks of the hosts of a fleet differ a little.
    params.not_before = now - Duration::hours(1);
    params.not_after = now + Duration::days(days as i64);
}

/// Issue what `plan` asks; returns every file of the PKI with whether it was written.
pub fn issue(plan: &Plan) -> Result<Vec<Issued>> {
    let ids: Vec<String> = if plan.identities.is_empty() {
        DEFAULT_IDENTITIES.iter().map(|s| s.to_string()).collect()
    } else {
        plan.identities.clone()
    };
    for id in &ids {
        check_identity(id)?;
    }
    if plan.days == 0 || plan.ca_days == 0 {
        return Err(Error::Invalid("validity must be at least one day".into()));
    }
    let extra: Vec<String> = plan.names.iter().map(|n| san(n)).collect::<Result<_>>()?;
    std::fs::create_dir_all(&plan.out)
        .map_err(|e| Error::io(format!("creating {}", plan.out.display()), e))?;
    let (ca_pem, ca_key) = (plan.out.join("ca.pem"), plan.out.join("ca.key"));
    let mut done = Vec::new();
    let keep_ca = !plan.force && ca_pem.exists() && ca_key.exists();
    let issuer = if keep_ca {
        let key = KeyPair::from_pem(&read(&ca_key)?).map_err(|e| cert_error("ca.key", e))?;
        done.push(Issued {
            path: ca_pem.clone(),
            written: false,
        });
        done.push(Issued {
            path: ca_key.clone(),
            written: false,
        });
        Issuer::from_ca_cert_pem(&read(&ca_pem)?, key).map_err(|e| cert_error("ca.pem", e))?
    } else {
        let key = KeyPair::generate().map_err(|e| cert_error("CA key", e))?;
        let mut params = CertificateParams::default();
        params.distinguished_name = DistinguishedName::new();
        params
            .distinguished_name
            .push(DnType::CommonName, "muster fleet CA");
        params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
        params.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
        validity(&mut params, plan.ca_days);
        let cert = params
            .self_signed(&key)
            .map_err(|e| cert_error("CA certificate", e))?;
        write(&ca_key, &key.serialize_pem(), true)?;
        write(&ca_pem, &cert.pem(), false)?;
        done.push(Issued {
            path: ca_pem.clone(),
            written: true,
        });
        done.push(Issued {
            path: ca_key.clone(),
            written: true,
        });
        Issuer::new(params, key)
    };
    for id in &ids {
        let (pem, key_path) = (
            plan.out.join(format!("{id}.pem")),
            plan.out.join(format!("{id}.key")),
        );
        if !plan.force && pem.exists() && key_path.exists() {
            done.push(Issued {
                path: pem,
                written: false,
            });
            done.push(Issued {
                path: key_path,
                written: false,
            });
            continue;
        }
        let mut names = vec![
            "localhost".to_string(),
            "127.0.0.1".to_string(),
            "::1".to_string(),
            id.clone(),
        ];
        for n in &extra {
            if !names.contains(n) {
                names.push(n.clone());
            }
        }
        let mut params =
            CertificateParams::new(names).map_err(|e| cert_error(&format!("{id}: names"), e))?;
        params.distinguished_name = DistinguishedName::new();
        params
            .distinguished_name
            .push(DnType::CommonName, id.as_str());
        params.is_ca = IsCa::ExplicitNoCa;
        params.key_usages = vec![KeyUsagePurpose::DigitalSignature];
        params.extended_key_usages = vec![
            ExtendedKeyUsagePurpose::ServerAuth,
            ExtendedKeyUsagePurpose::ClientAuth,
        ];
        validity(&mut params, plan.days);
        let key = KeyPair::generate().map_err(|e| cert_error(&format!("{id}: key"), e))?;
        let cert = params
            .signed_by(&key, &issuer)
            .map_err(|e| cert_error(&format!("{id}: certificate"), e))?;
        write(&key_path, &key.serialize_pem(), true)?;
        write(&pem, &cert.pem(), false)?;
        done.push(Issued {
            path: pem,
            written: true,
        });
        done.push(Issued {
            path: key_path,
            written: true,
        });
    }
    // The passwords of the same identities, and the router's dictionary.
    for w in crate::credentials::ensure(&plan.out, &ids, plan.force)? {
        done.push(Issued {
            path: w.path,
            written: w.written,
        });
    }
    Ok(done)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn subject_and_names(pem: &Path) -> (String, Vec<String>, bool) {
        let text = std::fs::read(pem).unwrap();
        let (_, der) = x509_parser::pem::parse_x509_pem(&text).unwrap();
        let cert = der.parse_x509().unwrap();
        let cn = cert
            .subject()
            .iter_common_name()
            .next()
            .and_then(|c| c.as_str().ok())
            .unwrap()
            .to_string();
        let names = cert
            .subject_alternative_name()
            .unwrap()
            .map(|ext| {
                ext.value
                    .general_names
                    .iter()
                    .map(|n| n.to_string())
                    .collect()
            })
            .unwrap_or_default();
        (cn, names, cert.is_ca())
    }

    #[test]
    fn issues_a_ca_and_identities_and_keeps_them_unless_forced() {
        let dir = tempfile::tempdir().unwrap();
        let mut plan = Plan::new(dir.path());
        plan.identities = vec!["learner".into(), "client".into()];
        plan.names = vec!["DNS:fleet.example.org".into(), "IP:192.0.2.10".into()];
        let first = issue(&plan).unwrap();
        assert!(first.iter().all(|f| f.written));
        // CA, two keys and certificates, two passwords and the dictionary.
        assert_eq!(first.len(), 9);
        let dict = std::fs::read_to_string(dir.path().join("credentials.txt")).unwrap();
        let users: Vec<&str> = dict.lines().map(|l| l.split(':').next().unwrap()).collect();
        assert_eq!(users, ["client", "learner"]);
        let (cn, _, ca) = subject_and_names(&dir.path().join("ca.pem"));
        assert_eq!((cn.as_str(), ca), ("muster fleet CA", true));
        let (cn, names, ca) = subject_and_names(&dir.path().join("learner.pem"));
        assert_eq!((cn.as_str(), ca), ("learner", false));
        for want in [
            "DNSName(localhost)",
            "DNSName(learner)",
            "DNSName(fleet.example.org)",
        ] {
            assert!(names.iter().any(|n| n == want), "{want} not in {names:?}");
        }
        // 192.0.2.10 and 127.0.0.1 as IP addresses.
        assert!(
            names.iter().any(|n| n == "IPAddress(c0:00:02:0a)"),
            "{names:?}"
        );
        assert!(
            names.iter().any(|n| n == "IPAddress(7f:00:00:01)"),
            "{names:?}"
        );
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(dir.path().join("learner.key"))
                .unwrap()
                .permissions()
                .mode();
            assert_eq!(mode & 0o777, 0o600);
        }
        // A second run keeps the CA and issues only the new identity from it.
        let ca_before = std::fs::read(dir.path().join("ca.pem")).unwrap();
        plan.identities = vec!["learner".into(), "producer-2".into()];
        let second = issue(&plan).unwrap();
        let written: Vec<_> = second
            .iter()
            .filter(|f| f.written)
            .map(|f| f.path.clone())
            .collect();
        assert_eq!(
            written,
            vec![
                dir.path().join("producer-2.pem"),
                dir.path().join("producer-2.key"),
                dir.path().join("producer-2.password"),
                // The dictionary is rewritten from every password file: now three users.
                dir.path().join("credentials.txt"),
            ]
        );
        let dict = std::fs::read_to_string(dir.path().join("credentials.txt")).unwrap();
        assert_eq!(dict.lines().count(), 3);
        assert_eq!(std::fs::read(dir.path().join("ca.pem")).unwrap(), ca_before);
        // The new identity is signed by the kept CA: its issuer is the CA's subject.
        let text = std::fs::read(dir.path().join("producer-2.pem")).unwrap();
        let (_, der) = x509_parser::pem::parse_x509_pem(&text).unwrap();
        let cert = der.parse_x509().unwrap();
        let ca_text = std::fs::read(dir.path().join("ca.pem")).unwrap();
        let (_, ca_der) = x509_parser::pem::parse_x509_pem(&ca_text).unwrap();
        let ca_cert = ca_der.parse_x509().unwrap();
        assert_eq!(cert.issuer(), ca_cert.subject());
        assert!(cert.verify_signature(Some(ca_cert.public_key())).is_ok());
        // --force: a new CA.
        plan.force = true;
        issue(&plan).unwrap();
        assert_ne!(std::fs::read(dir.path().join("ca.pem")).unwrap(), ca_before);
    }

    #[test]
    fn bad_names_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let mut plan = Plan::new(dir.path());
        plan.identities = vec!["../evil".into()];
        assert_eq!(issue(&plan).unwrap_err().kind(), "invalid_input");
        plan.identities = vec!["ok".into()];
        plan.names = vec!["two words".into()];
        assert_eq!(issue(&plan).unwrap_err().kind(), "invalid_input");
        plan.names = vec![];
        plan.days = 0;
        assert_eq!(issue(&plan).unwrap_err().kind(), "invalid_input");
    }
}
