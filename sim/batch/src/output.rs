//! The output folder: the only part of the library that touches the file system.
//!
//! Files: `summary.json`, `summary.txt`, and for each figure (`paths`, `wheels`, `coverage`,
//! `sapflow`) an `.svg` and a `.png`.

use std::path::{Path, PathBuf};

use crate::exhibition::Exhibition;
use crate::figures;
use crate::summary::Summary;

/// Why the outputs could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The folder or a file could not be written.
    #[error("cannot write {path}: {source}")]
    Write {
        /// The path.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// The names of the files [`write()`] produces, in order.
pub const FILES: &[&str] = &[
    "summary.json",
    "summary.txt",
    "paths.svg",
    "paths.png",
    "wheels.svg",
    "wheels.png",
    "coverage.svg",
    "coverage.png",
    "sapflow.svg",
    "sapflow.png",
];

fn put(dir: &Path, name: &str, bytes: &[u8]) -> Result<(), OutputError> {
    let path = dir.join(name);
    std::fs::write(&path, bytes).map_err(|source| OutputError::Write { path, source })
}

/// Writes the summary and the figures of a run into `dir` (created if needed); returns the summary.
pub fn write(dir: &Path, run: &Exhibition) -> Result<Summary, OutputError> {
    std::fs::create_dir_all(dir).map_err(|source| OutputError::Write {
        path: dir.to_owned(),
        source,
    })?;
    let summary = Summary::of(run);
    put(dir, "summary.json", summary.to_json().as_bytes())?;
    put(dir, "summary.txt", summary.table().as_bytes())?;
    for (name, figure) in [
        ("paths", figures::paths(run)),
        ("wheels", figures::wheels(run)),
        ("coverage", figures::coverage(run)),
        ("sapflow", figures::sapflow(run)),
    ] {
        put(dir, &format!("{name}.svg"), figure.svg().as_bytes())?;
        put(dir, &format!("{name}.png"), &figure.png())?;
    }
    Ok(summary)
}
