//! The state file: the maps and per-AGV state, written atomically so a crash mid-write never leaves a
//! half file, and read back at start.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::trajectory::SavedState;

/// Why the state file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum PersistError {
    /// Reading or writing failed.
    #[error("state file {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not a state file.
    #[error("state file {path} is not a transhumus state file: {source}")]
    Malformed {
        /// The file.
        path: PathBuf,
        /// What the parser said.
        source: serde_json::Error,
    },
}

/// Writes `state` to `path` atomically: a temporary file beside it, flushed to disk, then renamed.
pub fn save(path: &Path, state: &SavedState) -> Result<(), PersistError> {
    let io = |source| PersistError::Io {
        path: path.to_owned(),
        source,
    };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        fs::create_dir_all(dir).map_err(io)?;
    }
    let tmp = path.with_extension("tmp");
    let bytes = serde_json::to_vec(state).map_err(|source| PersistError::Malformed {
        path: path.to_owned(),
        source,
    })?;
    let mut file = fs::File::create(&tmp).map_err(io)?;
    file.write_all(&bytes).map_err(io)?;
    file.sync_all().map_err(io)?;
    fs::rename(&tmp, path).map_err(io)?;
    Ok(())
}

/// Reads the state file; `Ok(None)` when there is none yet.
pub fn load(path: &Path) -> Result<Option<SavedState>, PersistError> {
    let bytes = match fs::read(path) {
        Ok(bytes) => bytes,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(source) => {
            return Err(PersistError::Io {
                path: path.to_owned(),
                source,
            })
        }
    };
    serde_json::from_slice(&bytes)
        .map(Some)
        .map_err(|source| PersistError::Malformed {
            path: path.to_owned(),
            source,
        })
}

/// Moves an unusable state file aside (`<name>.corrupt`) so it is kept for inspection, not overwritten.
pub fn quarantine(path: &Path) -> std::io::Result<PathBuf> {
    let aside = path.with_extension("corrupt");
    fs::rename(path, &aside)?;
    Ok(aside)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajectory::{Strategy, Trajectory};
    use transhumus_proto::site::Site;

    #[test]
    fn save_then_load_and_missing_and_corrupt() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("sub/state.json");
        assert!(load(&path).expect("missing is fine").is_none());
        let t = Trajectory::new(Site::load("mona-2017").expect("site"), Strategy::Sapflow, 0);
        save(&path, &t.saved()).expect("save");
        assert_eq!(load(&path).expect("load"), Some(t.saved()));
        assert!(!path.with_extension("tmp").exists());
        fs::write(&path, b"{ half a file").expect("write");
        assert!(matches!(load(&path), Err(PersistError::Malformed { .. })));
        let aside = quarantine(&path).expect("quarantine");
        assert!(aside.exists() && !path.exists());
    }
}
