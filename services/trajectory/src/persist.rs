//! The state file: the maps and per-AGV state, written atomically so a crash mid-write never leaves a
//! half file, and read back at start.

use std::fs;
use std::io::{Read, Write};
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

/// Largest state file read back, bytes: a file larger than this is not ours.
pub const MAX_STATE_FILE: u64 = 256 << 20;

/// Writes `state` to `path` atomically and durably: a temporary file with a random name beside it,
/// created new (never following or reusing anything planted there), flushed to disk, renamed over
/// the old file, and the directory flushed so the rename survives a power cut.
pub fn save(path: &Path, state: &SavedState) -> Result<(), PersistError> {
    let io = |source| PersistError::Io {
        path: path.to_owned(),
        source,
    };
    let dir = match path.parent().filter(|d| !d.as_os_str().is_empty()) {
        Some(dir) => {
            fs::create_dir_all(dir).map_err(io)?;
            dir.to_owned()
        }
        None => PathBuf::from("."),
    };
    let bytes = serde_json::to_vec(state).map_err(|source| PersistError::Malformed {
        path: path.to_owned(),
        source,
    })?;
    let name = path
        .file_name()
        .map_or_else(|| "state".into(), |n| n.to_string_lossy().into_owned());
    let tmp = dir.join(format!(".{name}.{:016x}.tmp", rand::random::<u64>()));
    let mut file = create_new_nofollow(&tmp).map_err(io)?;
    let written = file
        .write_all(&bytes)
        .and_then(|()| file.sync_all())
        .and_then(|()| fs::rename(&tmp, path));
    if let Err(e) = written {
        let _ = fs::remove_file(&tmp);
        return Err(io(e));
    }
    // The rename is only durable once the directory entry is on disk.
    if let Ok(handle) = fs::File::open(&dir) {
        handle.sync_all().map_err(io)?;
    }
    Ok(())
}

fn create_new_nofollow(path: &Path) -> std::io::Result<fs::File> {
    let mut options = fs::OpenOptions::new();
    options.write(true).create_new(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.custom_flags(libc::O_NOFOLLOW).mode(0o600);
    }
    options.open(path)
}

/// Reads the state file; `Ok(None)` when there is none yet.
pub fn load(path: &Path) -> Result<Option<SavedState>, PersistError> {
    let io = |source| PersistError::Io {
        path: path.to_owned(),
        source,
    };
    let file = match fs::File::open(path) {
        Ok(file) => file,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(source) => return Err(io(source)),
    };
    let mut bytes = Vec::new();
    std::io::Read::take(file, MAX_STATE_FILE + 1)
        .read_to_end(&mut bytes)
        .map_err(io)?;
    if bytes.len() as u64 > MAX_STATE_FILE {
        return Err(io(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("larger than {MAX_STATE_FILE} bytes: not a transhumus state file"),
        )));
    }
    serde_json::from_slice(&bytes)
        .map(Some)
        .map_err(|source| PersistError::Malformed {
            path: path.to_owned(),
            source,
        })
}

/// Moves an unusable state file aside (`<name>.corrupt-<unix seconds>`) so it is kept for
/// inspection, never overwritten by the next save nor by a later quarantine.
pub fn quarantine(path: &Path) -> std::io::Result<PathBuf> {
    let stamp = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let name = path
        .file_name()
        .map_or_else(|| "state".into(), |n| n.to_string_lossy().into_owned());
    let mut aside = path.with_file_name(format!("{name}.corrupt-{stamp}"));
    let mut n = 1;
    while aside.exists() {
        aside = path.with_file_name(format!("{name}.corrupt-{stamp}-{n}"));
        n += 1;
    }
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
        let leftovers: Vec<_> = fs::read_dir(path.parent().expect("dir"))
            .expect("list")
            .filter_map(Result::ok)
            .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
            .collect();
        assert!(leftovers.is_empty(), "no temporary file left behind");
        fs::write(&path, b"{ half a file").expect("write");
        assert!(matches!(load(&path), Err(PersistError::Malformed { .. })));
        let aside = quarantine(&path).expect("quarantine");
        assert!(aside.exists() && !path.exists());
        fs::write(&path, b"{ again").expect("write");
        let second = quarantine(&path).expect("quarantine again");
        assert_ne!(aside, second, "a second quarantine keeps the first file");
        assert!(aside.exists() && second.exists());
    }

    #[cfg(unix)]
    #[test]
    fn a_planted_symlink_is_never_written_through() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("state.json");
        let victim = dir.path().join("victim");
        fs::write(&victim, b"precious").expect("write");
        // The old fixed temporary name, and a guess at any name: neither is followed.
        std::os::unix::fs::symlink(&victim, dir.path().join("state.tmp")).expect("symlink");
        std::os::unix::fs::symlink(&victim, dir.path().join(".state.json.tmp")).expect("symlink");
        let t = Trajectory::new(Site::load("mona-2017").expect("site"), Strategy::Sapflow, 0);
        save(&path, &t.saved()).expect("save");
        assert_eq!(fs::read(&victim).expect("read"), b"precious");
        assert!(create_new_nofollow(&dir.path().join("state.tmp")).is_err());
        assert_eq!(load(&path).expect("load"), Some(t.saved()));
    }
}
