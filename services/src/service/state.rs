//! The learner's durable state: accumulators, version and the last sequence number
//! applied per producer, written atomically (temporary file, fsync, rename, fsync of the
//! directory) so a crash at any point leaves either the old or the new state on disk.

use muster::error::{Error, Result};
use muster::infer::Accumulator;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

/// File name of the state inside the state directory.
pub const STATE_FILE: &str = "learner.state";
const MAGIC: &[u8; 8] = b"MSTRLRN3";
/// The format before the bootstrap's replicates, still read.
const MAGIC_V2: &[u8; 8] = b"MSTRLRN2";
/// The format before the inverse learner's snapshot, still read.
const MAGIC_V1: &[u8; 8] = b"MSTRLRN1";

/// Everything a learner needs to resume exactly where it stopped.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LearnerState {
    /// The statistics.
    pub acc: Accumulator,
    /// The model version.
    pub version: u64,
    /// Per producer, the last batch sequence number applied.
    pub applied: BTreeMap<String, u64>,
    /// The inverse learner's scaling and points (model kind `inverse`, once warmed up).
    pub inverse: Option<super::inverse::InverseSnapshot>,
    /// The bootstrap's replicates behind the models' confidence, when kept.
    pub replicates: Option<muster::infer::confidence::Replicates>,
}

/// The state as `MSTRLRN2` files hold it.
#[derive(Deserialize)]
struct LearnerStateV2 {
    acc: Accumulator,
    version: u64,
    applied: BTreeMap<String, u64>,
    inverse: Option<super::inverse::InverseSnapshot>,
}

/// The state as `MSTRLRN1` files hold it.
#[derive(Deserialize)]
struct LearnerStateV1 {
    acc: Accumulator,
    version: u64,
    applied: BTreeMap<String, u64>,
}

/// Where the state lives.
#[derive(Debug, Clone)]
pub struct StateStore {
    dir: PathBuf,
}

impl StateStore {
    /// A store in `dir` (created if needed).
    pub fn open(dir: &Path) -> Result<StateStore> {
        std::fs::create_dir_all(dir)
            .map_err(|e| Error::io(format!("creating state directory {}", dir.display()), e))?;
        Ok(StateStore {
            dir: dir.to_path_buf(),
        })
    }

    /// The state file's path.
    pub fn path(&self) -> PathBuf {
        self.dir.join(STATE_FILE)
    }

    /// Load the state, if one was saved.
    pub fn load(&self) -> Result<Option<LearnerState>> {
        let path = self.path();
        let bytes = match std::fs::read(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(Error::io(format!("reading {}", path.display()), e)),
        };
        let magic = bytes.get(..MAGIC.len());
        if magic != Some(MAGIC) && magic != Some(MAGIC_V2) && magic != Some(MAGIC_V1) {
            return Err(Error::Invalid(format!(
                "{} is not a muster learner state file",
                path.display()
            )));
        }
        let config = bincode::config::standard().with_limit::<{ 1 << 30 }>();
        let bad =
            |e: bincode::error::DecodeError| Error::Invalid(format!("{}: {e}", path.display()));
        let body = &bytes[MAGIC.len()..];
        if magic == Some(MAGIC_V1) {
            let (v1, _): (LearnerStateV1, usize) =
                bincode::serde::decode_from_slice(body, config).map_err(bad)?;
            return Ok(Some(LearnerState {
                acc: v1.acc,
                version: v1.version,
                applied: v1.applied,
                inverse: None,
                replicates: None,
            }));
        }
        if magic == Some(MAGIC_V2) {
            let (v2, _): (LearnerStateV2, usize) =
                bincode::serde::decode_from_slice(body, config).map_err(bad)?;
            return Ok(Some(LearnerState {
                acc: v2.acc,
                version: v2.version,
                applied: v2.applied,
                inverse: v2.inverse,
                replicates: None,
            }));
        }
        let (state, _): (LearnerState, usize) =
            bincode::serde::decode_from_slice(body, config).map_err(bad)?;
        Ok(Some(state))
    }

    /// Save the state durably and atomically.
    pub fn save(&self, state: &LearnerState) -> Result<()> {
        let path = self.path();
        let tmp = self.dir.join(format!("{STATE_FILE}.tmp"));
        let io = |what: &str, e| Error::io(format!("{what} {}", tmp.display()), e);
        let mut bytes = MAGIC.to_vec();
        bincode::serde::encode_into_std_write(state, &mut bytes, bincode::config::standard())
            .map_err(|e| Error::Invalid(format!("encoding the learner state: {e}")))?;
        let mut f = OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(true)
            .open(&tmp)
            .map_err(|e| io("creating", e))?;
        f.write_all(&bytes).map_err(|e| io("writing", e))?;
        f.sync_all().map_err(|e| io("syncing", e))?;
        drop(f);
        std::fs::rename(&tmp, &path)
            .map_err(|e| Error::io(format!("renaming to {}", path.display()), e))?;
        File::open(&self.dir)
            .and_then(|d| d.sync_all())
            .map_err(|e| Error::io(format!("syncing {}", self.dir.display()), e))?;
        Ok(())
    }
}
