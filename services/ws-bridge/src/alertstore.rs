//! The shared alert board on disk (`--alerts-state`): who acknowledged which alert, and when, kept
//! across a bridge restart. A small JSON file written atomically (a temporary file beside it, synced,
//! then renamed over it), so a crash leaves the old board or the new one, never half of one.

use std::io::Write;
use std::path::{Path, PathBuf};

use transhumus_alerts::{AlertBoard, SavedBoard};

/// Why the board file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The file exists but cannot be read.
    #[error("cannot read the alert board {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// What failed.
        source: std::io::Error,
    },
    /// The file is not a board of this version.
    #[error("the alert board {path} is not a valid board file: {reason}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What was wrong.
        reason: String,
    },
    /// The board cannot be written.
    #[error("cannot write the alert board {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// What failed.
        source: std::io::Error,
    },
}

/// Where the board is kept.
#[derive(Debug, Clone)]
pub struct AlertStore {
    path: PathBuf,
}

impl AlertStore {
    /// A store at `path` (nothing is read or written yet).
    pub fn new(path: impl Into<PathBuf>) -> AlertStore {
        AlertStore { path: path.into() }
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The saved board; `None` when there is no file yet.
    pub fn load(&self) -> Result<Option<SavedBoard>, StoreError> {
        let text = match std::fs::read_to_string(&self.path) {
            Ok(text) => text,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(source) => {
                return Err(StoreError::Read {
                    path: self.path.clone(),
                    source,
                })
            }
        };
        let invalid = |reason: String| StoreError::Invalid {
            path: self.path.clone(),
            reason,
        };
        let board: SavedBoard = serde_json::from_str(&text).map_err(|e| invalid(e.to_string()))?;
        if board.version != 1 {
            return Err(invalid(format!(
                "version {} (this bridge reads version 1)",
                board.version
            )));
        }
        Ok(Some(board))
    }

    /// The board to start with: the saved one, an empty one when there is no file, or — when the
    /// file cannot be used — an empty one and a warning saying why (the bad file is renamed
    /// `<file>.bad` so it is kept, not overwritten).
    pub fn open(&self) -> (AlertBoard, Option<String>) {
        match self.load() {
            Ok(saved) => (saved.map(AlertBoard::restore).unwrap_or_default(), None),
            Err(e) => {
                let mut aside = self.path.as_os_str().to_owned();
                aside.push(".bad");
                let kept = match std::fs::rename(&self.path, &aside) {
                    Ok(()) => format!(" (the bad file is kept as {})", aside.to_string_lossy()),
                    Err(_) => String::new(),
                };
                (
                    AlertBoard::default(),
                    Some(format!("{e}; starting with an empty alert board{kept}")),
                )
            }
        }
    }

    /// Writes `board` atomically.
    pub fn save(&self, board: &SavedBoard) -> Result<(), StoreError> {
        let failed = |source| StoreError::Write {
            path: self.path.clone(),
            source,
        };
        let mut name = self.path.file_name().unwrap_or_default().to_owned();
        name.push(".tmp");
        let tmp = self.path.with_file_name(name);
        let text = serde_json::to_vec_pretty(board).map_err(|e| failed(e.into()))?;
        let mut file = std::fs::File::create(&tmp).map_err(failed)?;
        file.write_all(&text).map_err(failed)?;
        file.sync_all().map_err(failed)?;
        std::fs::rename(&tmp, &self.path).map_err(failed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_missing_and_bad_files() {
        let dir = std::env::temp_dir().join(format!("alertstore-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let store = AlertStore::new(dir.join("alerts.json"));
        let _ = std::fs::remove_file(store.path());
        assert!(store.load().expect("no file").is_none());
        let board = SavedBoard {
            version: 1,
            entries: Vec::new(),
        };
        store.save(&board).expect("save");
        assert_eq!(store.load().expect("load"), Some(board));
        assert!(!dir.join("alerts.json.tmp").exists());
        std::fs::write(store.path(), "{not json").expect("write");
        let e = store.load().expect_err("bad");
        assert!(e.to_string().contains("not a valid board file"), "{e}");
        std::fs::write(store.path(), r#"{"version":2,"entries":[]}"#).expect("write");
        assert!(store
            .load()
            .expect_err("version")
            .to_string()
            .contains("version 2"));
        let (board, warning) = store.open();
        assert!(board.entries().is_empty());
        assert!(
            warning.is_some_and(|w| w.contains("empty alert board") && w.contains(".bad")),
            "a warning naming the kept file"
        );
        assert!(dir.join("alerts.json.bad").exists() && !store.path().exists());
        assert_eq!(store.open().1, None, "no file: no warning");
        let _ = std::fs::remove_dir_all(dir);
    }
}
