//! The fleet's passwords, made per deployment (`muster certs` writes them beside the
//! certificates): one random password per identity, and the router's user/password
//! dictionary made from them. Nothing secret is in the repository: the shipped profiles
//! (configs/zenoh/secure/) name each identity's user and, as its password, the file that
//! holds it (`password: "file:certs/USER.password"`,
//! [`crate::transport::net::PASSWORD_FILE_PREFIX`]), which a session reads when it opens
//! ([`crate::transport::net::ZenohConfig::password_file`] names another).
//!
//! * `DIR/NAME.password`, per identity: [`PASSWORD_LEN`] characters drawn uniformly from
//!   `[A-Za-z0-9]` by the operating system's generator (about 190 bits), then a newline;
//!   mode 0600. Kept when it exists unless `force`.
//! * `DIR/credentials.txt` ([`DICTIONARY`]): the router's `usrpwd.dictionary_file`, a
//!   `NAME:PASSWORD` line per `*.password` file of `DIR` (identities issued later
//!   included), sorted by name; mode 0600; rewritten by every run.
//!
//! A password is one line of printable ASCII without `:` (zenoh's dictionary separates
//! user and password by the first `:`), at least 16 characters; [`read_password`] refuses
//! anything else with the file's name.

use muster::error::{Error, Result};
use rand::rngs::OsRng;
use rand::TryRngCore;
use std::path::{Path, PathBuf};

/// Characters of a generated password.
pub const PASSWORD_LEN: usize = 32;

/// The shortest password [`read_password`] accepts.
pub const MIN_PASSWORD_LEN: usize = 16;

/// The router's dictionary, in the certificates' directory.
pub const DICTIONARY: &str = "credentials.txt";

/// The password file of identity `id` in `dir`: `DIR/ID.password`.
pub fn password_path(dir: &Path, id: &str) -> PathBuf {
    dir.join(format!("{id}.password"))
}

/// A new random password of [`PASSWORD_LEN`] characters of `[A-Za-z0-9]` (rejection
/// sampling of the operating system's random bytes, so each character is uniform).
pub fn generate() -> Result<String> {
    const ALPHABET: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789";
    // 62 · 4 = 248: bytes below it map uniformly onto the alphabet.
    const LIMIT: u8 = 248;
    let mut out = String::with_capacity(PASSWORD_LEN);
    let mut buf = [0u8; 64];
    while out.len() < PASSWORD_LEN {
        OsRng.try_fill_bytes(&mut buf).map_err(|e| {
            Error::io(
                "drawing a password from the operating system's generator",
                std::io::Error::other(e.to_string()),
            )
        })?;
        for &b in buf.iter().filter(|&&b| b < LIMIT) {
            if out.len() == PASSWORD_LEN {
                break;
            }
            out.push(ALPHABET[(b % 62) as usize] as char);
        }
    }
    Ok(out)
}

/// Read a password file: its first line, trimmed; refused (naming the file) when it is
/// empty, shorter than [`MIN_PASSWORD_LEN`], or holds `:`, whitespace or non-printable
/// characters.
pub fn read_password(path: &Path) -> Result<String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::io(format!("reading the password file {}", path.display()), e))?;
    let pw = text.lines().next().unwrap_or("").trim();
    let bad = |why: &str| {
        Err(Error::Invalid(format!(
            "the password file {} {why}",
            path.display()
        )))
    };
    if pw.len() < MIN_PASSWORD_LEN {
        return bad(&format!(
            "holds no password of at least {MIN_PASSWORD_LEN} characters"
        ));
    }
    if !pw.bytes().all(|b| b.is_ascii_graphic() && b != b':') {
        return bad("may hold printable ASCII only, without ':' or spaces");
    }
    Ok(pw.to_string())
}

/// One file written or kept by [`ensure`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Written {
    /// The file.
    pub path: PathBuf,
    /// Whether this run wrote it (false: it existed and was kept).
    pub written: bool,
}

/// Give every identity of `ids` a password file in `dir` (a new one where none is, or
/// every one with `force`), then rewrite the dictionary from every password file of `dir`.
pub fn ensure(dir: &Path, ids: &[String], force: bool) -> Result<Vec<Written>> {
    let mut done = Vec::new();
    for id in ids {
        let path = password_path(dir, id);
        if !force && path.exists() {
            read_password(&path)?;
            done.push(Written {
                path,
                written: false,
            });
            continue;
        }
        write_private(&path, &format!("{}\n", generate()?))?;
        done.push(Written {
            path,
            written: true,
        });
    }
    let mut lines = Vec::new();
    let entries =
        std::fs::read_dir(dir).map_err(|e| Error::io(format!("listing {}", dir.display()), e))?;
    for entry in entries {
        let entry = entry.map_err(|e| Error::io(format!("listing {}", dir.display()), e))?;
        let path = entry.path();
        let Some(id) = path
            .file_name()
            .and_then(|n| n.to_str())
            .and_then(|n| n.strip_suffix(".password"))
        else {
            continue;
        };
        lines.push(format!("{id}:{}", read_password(&path)?));
    }
    lines.sort();
    let dict = dir.join(DICTIONARY);
    let mut text = lines.join("\n");
    text.push('\n');
    write_private(&dict, &text)?;
    done.push(Written {
        path: dict,
        written: true,
    });
    Ok(done)
}

/// Write `text` to `path` with mode 0600 (through a temporary file, renamed).
pub(crate) fn write_private(path: &Path, text: &str) -> Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, text).map_err(|e| Error::io(format!("writing {}", tmp.display()), e))?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&tmp, std::fs::Permissions::from_mode(0o600))
            .map_err(|e| Error::io(format!("restricting {}", tmp.display()), e))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| Error::io(format!("writing {}", path.display()), e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn passwords_are_random_alphanumeric_and_private_and_kept() {
        let dir = tempfile::tempdir().unwrap();
        let ids = vec!["learner".to_string(), "client".to_string()];
        let first = ensure(dir.path(), &ids, false).unwrap();
        assert!(first.iter().all(|w| w.written));
        let a = read_password(&password_path(dir.path(), "learner")).unwrap();
        let b = read_password(&password_path(dir.path(), "client")).unwrap();
        assert_eq!(a.len(), PASSWORD_LEN);
        assert!(a.bytes().all(|c| c.is_ascii_alphanumeric()));
        assert_ne!(a, b);
        #[cfg(unix)]
        for f in ["learner.password", "client.password", DICTIONARY] {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(dir.path().join(f))
                .unwrap()
                .permissions()
                .mode();
            assert_eq!(mode & 0o777, 0o600, "{f}");
        }
        let dict = std::fs::read_to_string(dir.path().join(DICTIONARY)).unwrap();
        assert_eq!(dict, format!("client:{b}\nlearner:{a}\n"));
        // A second run keeps them; a new identity joins the dictionary.
        let again = ensure(
            dir.path(),
            &["learner".to_string(), "ros2".to_string()],
            false,
        )
        .unwrap();
        assert!(!again[0].written && again[1].written);
        assert_eq!(
            read_password(&password_path(dir.path(), "learner")).unwrap(),
            a
        );
        let dict = std::fs::read_to_string(dir.path().join(DICTIONARY)).unwrap();
        assert_eq!(dict.lines().count(), 3);
        assert!(dict.contains(&format!("learner:{a}\n")));
        // force replaces.
        ensure(dir.path(), &["learner".to_string()], true).unwrap();
        assert_ne!(
            read_password(&password_path(dir.path(), "learner")).unwrap(),
            a
        );
    }

    #[test]
    fn characters_are_spread_over_the_alphabet() {
        // 200 passwords, 6,400 characters: each of the 62 is expected about 103 times; a
        // generator stuck on part of the alphabet (or the modulo bias of an unfiltered
        // byte) would leave some far from that.
        let mut counts = std::collections::BTreeMap::new();
        for _ in 0..200 {
            for c in generate().unwrap().chars() {
                *counts.entry(c).or_insert(0usize) += 1;
            }
        }
        assert_eq!(counts.len(), 62);
        assert!(
            counts.values().all(|&n| (50..170).contains(&n)),
            "{counts:?}"
        );
    }

    /// Nothing secret is committed: no shipped zenoh profile holds a password, and no
    /// dictionary is shipped.
    #[test]
    fn shipped_profiles_hold_no_password() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/zenoh");
        let mut dirs = vec![root.clone()];
        let mut profiles = 0;
        while let Some(dir) = dirs.pop() {
            for entry in std::fs::read_dir(&dir).unwrap() {
                let path = entry.unwrap().path();
                if path.is_dir() {
                    dirs.push(path);
                    continue;
                }
                let name = path.file_name().unwrap().to_string_lossy().to_string();
                assert!(
                    !name.ends_with(".txt") && !name.ends_with(".password"),
                    "{} is shipped",
                    path.display()
                );
                if name.ends_with(".json5") {
                    let c = zenoh::Config::from_file(&path).unwrap();
                    let pw: Option<String> = serde_json::from_str(
                        &c.get_json("transport/auth/usrpwd/password").unwrap(),
                    )
                    .unwrap();
                    let user: Option<String> =
                        serde_json::from_str(&c.get_json("transport/auth/usrpwd/user").unwrap())
                            .unwrap();
                    // None, or the file of its own user in the certificates' directory.
                    if let Some(pw) = pw {
                        assert_eq!(
                            Some(pw.as_str()),
                            user.map(|u| format!("file:certs/{u}.password")).as_deref(),
                            "{} holds a password",
                            path.display()
                        );
                    }
                    profiles += 1;
                }
            }
        }
        assert!(
            profiles >= 12,
            "{profiles} profiles found under {}",
            root.display()
        );
    }

    #[test]
    fn bad_password_files_are_refused_with_their_name() {
        let dir = tempfile::tempdir().unwrap();
        for (name, text) in [
            ("empty", ""),
            ("short", "abc\n"),
            ("colon", "aaaaaaaa:bbbbbbbbbbbb\n"),
            ("space", "aaaaaaaa bbbbbbbbbbbb\n"),
        ] {
            let p = dir.path().join(name);
            std::fs::write(&p, text).unwrap();
            let e = read_password(&p).unwrap_err().to_string();
            assert!(e.contains(name), "{e}");
        }
        let p = dir.path().join("ok");
        std::fs::write(&p, "  0123456789abcdefXYZ  \nignored\n").unwrap();
        assert_eq!(read_password(&p).unwrap(), "0123456789abcdefXYZ");
        assert!(read_password(&dir.path().join("missing")).is_err());
    }
}
