//! The maps folder: maps are named, never given as paths.
//!
//! A name is one file name of the folder (letters, digits, `.`, `-`, `_`, not starting with `.`),
//! so it cannot leave the folder; the file is opened without following a symbolic link and without
//! blocking (a FIFO neither blocks nor is read), must be a regular file, and is read up to a size
//! limit. Errors say what was refused and never quote the file's content.

use std::fs::{File, OpenOptions};
use std::io::Read;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};

/// Longest map name accepted.
pub const MAX_NAME_LEN: usize = 128;

/// Why a map file was not read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MapFileError {
    /// The service was started without `--maps-dir`.
    #[error("this service has no maps folder (--maps-dir): send the map inline as `points`")]
    NoFolder,
    /// The name is not a plain file name.
    #[error("map name must be a file name of the maps folder (letters, digits, '.', '-', '_', not starting with '.', at most {MAX_NAME_LEN} characters)")]
    BadName,
    /// No such file (or a symbolic link, which is never followed).
    #[error("map `{0}`: no such map in the maps folder")]
    Missing(String),
    /// A directory, FIFO, device or socket.
    #[error("map `{0}`: not a regular file")]
    NotRegular(String),
    /// Over the size limit.
    #[error("map `{name}`: larger than the limit of {limit} bytes")]
    TooLarge {
        /// The map's name.
        name: String,
        /// The limit in bytes.
        limit: u64,
    },
    /// Any other read error (its kind only).
    #[error("map `{name}`: cannot be read ({kind})")]
    Unreadable {
        /// The map's name.
        name: String,
        /// The I/O error's kind.
        kind: String,
    },
}

/// The folder the service reads maps from.
#[derive(Debug, Clone)]
pub struct MapsDir {
    root: PathBuf,
    max_bytes: u64,
}

/// True when `name` is a plain file name of the folder.
pub fn valid_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= MAX_NAME_LEN
        && !name.starts_with('.')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '_'))
}

impl MapsDir {
    /// The folder `root`, reading files of at most `max_bytes`.
    pub fn new(root: &Path, max_bytes: u64) -> MapsDir {
        MapsDir {
            root: root.to_path_buf(),
            max_bytes,
        }
    }

    /// The size limit in bytes.
    pub fn max_bytes(&self) -> u64 {
        self.max_bytes
    }

    /// Reads the map called `name`.
    pub fn read(&self, name: &str) -> Result<Vec<u8>, MapFileError> {
        if !valid_name(name) {
            return Err(MapFileError::BadName);
        }
        let path = self.root.join(name);
        let file: File = OpenOptions::new()
            .read(true)
            // No symbolic link (ELOOP), and a FIFO opens at once instead of waiting for a writer.
            .custom_flags(libc::O_NOFOLLOW | libc::O_NONBLOCK)
            .open(&path)
            .map_err(|e| match e.kind() {
                std::io::ErrorKind::NotFound => MapFileError::Missing(name.to_string()),
                _ if e.raw_os_error() == Some(libc::ELOOP) => {
                    MapFileError::Missing(name.to_string())
                }
                kind => MapFileError::Unreadable {
                    name: name.to_string(),
                    kind: kind.to_string(),
                },
            })?;
        let meta = file.metadata().map_err(|e| MapFileError::Unreadable {
            name: name.to_string(),
            kind: e.kind().to_string(),
        })?;
        if !meta.file_type().is_file() {
            return Err(MapFileError::NotRegular(name.to_string()));
        }
        let too_large = || MapFileError::TooLarge {
            name: name.to_string(),
            limit: self.max_bytes,
        };
        if meta.len() > self.max_bytes {
            return Err(too_large());
        }
        // The file may grow while it is read: never read more than the limit.
        let mut bytes = Vec::with_capacity(meta.len() as usize);
        file.take(self.max_bytes + 1)
            .read_to_end(&mut bytes)
            .map_err(|e| MapFileError::Unreadable {
                name: name.to_string(),
                kind: e.kind().to_string(),
            })?;
        if bytes.len() as u64 > self.max_bytes {
            return Err(too_large());
        }
        Ok(bytes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_plain_file_names() {
        for ok in ["hall.png", "depot.yaml", "a-b_c.points.txt", "X1"] {
            assert!(valid_name(ok), "{ok}");
        }
        for bad in [
            "",
            "../etc/passwd",
            "/etc/passwd",
            "a/b",
            ".hidden",
            "..",
            "a b",
            "é.png",
            "a\0b",
        ] {
            assert!(!valid_name(bad), "{bad}");
        }
        assert!(!valid_name(&"a".repeat(MAX_NAME_LEN + 1)));
    }

    #[test]
    fn regular_files_only_within_the_limit() {
        let dir = tempfile::tempdir().expect("tempdir");
        std::fs::write(dir.path().join("small.txt"), "0 0\n1 1\n").expect("write");
        std::fs::write(dir.path().join("big.txt"), vec![b'0'; 2000]).expect("write");
        std::os::unix::fs::symlink("/etc/hostname", dir.path().join("link.txt")).expect("symlink");
        std::fs::create_dir(dir.path().join("sub")).expect("mkdir");
        let maps = MapsDir::new(dir.path(), 1000);
        assert_eq!(maps.read("small.txt").expect("small"), b"0 0\n1 1\n");
        assert!(matches!(
            maps.read("big.txt"),
            Err(MapFileError::TooLarge { .. })
        ));
        assert!(matches!(
            maps.read("link.txt"),
            Err(MapFileError::Missing(_))
        ));
        assert!(matches!(maps.read("sub"), Err(MapFileError::NotRegular(_))));
        assert!(matches!(
            maps.read("none.txt"),
            Err(MapFileError::Missing(_))
        ));
        assert_eq!(maps.read("../small.txt"), Err(MapFileError::BadName));
    }
}
