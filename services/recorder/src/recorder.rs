//! The recording policy: which file is open, when its chunk is closed, when it rotates. Time is passed
//! in as ns since the Unix epoch; the `record` binary owns the sockets and the clock.

use std::path::{Path, PathBuf};
use std::time::Duration;

use crate::file::{Channel, FileError, Recording};

/// A chunk is closed (and handed to the OS) at least this often: after a `kill -9`, at most this much
/// is lost.
pub const FLUSH_EVERY: Duration = Duration::from_secs(1);

/// When to start a new file.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Rotation {
    /// Start a new file after this long (`--split-every`).
    pub every: Option<Duration>,
    /// Start a new file once the current one has this many bytes on disk (`--max-bytes`; checked at
    /// each chunk close, so a file can pass it by up to one second of data).
    pub max_bytes: Option<u64>,
}

impl Rotation {
    /// Whether rotation is on at all.
    pub fn is_on(&self) -> bool {
        self.every.is_some() || self.max_bytes.is_some()
    }

    /// Whether a file opened at `opened` (ns) with `bytes` on disk is done at `now` (ns).
    pub fn due(&self, opened: u64, now: u64, bytes: u64) -> bool {
        let age = Duration::from_nanos(now.saturating_sub(opened));
        self.every.is_some_and(|every| age >= every)
            || self.max_bytes.is_some_and(|max| bytes >= max)
    }
}

/// The name of the `seq`-th file of a rotating recording whose first message arrived at `opened` (ns
/// since the Unix epoch): `<stem>-<UTC date and time>-<seq>.mcap` beside `out`, so the file of a given
/// time is found by name.
pub fn rotated_path(out: &Path, opened: u64, seq: u32) -> PathBuf {
    let stem = out
        .file_stem()
        .map_or_else(|| "transhumus".into(), |s| s.to_string_lossy().into_owned());
    let secs = i64::try_from(opened / 1_000_000_000).unwrap_or(i64::MAX);
    let stamp = chrono::DateTime::from_timestamp(secs, 0).map_or_else(
        || "unknown-time".to_owned(),
        |t| t.format("%Y%m%dT%H%M%SZ").to_string(),
    );
    out.with_file_name(format!("{stem}-{stamp}-{seq:04}.mcap"))
}

/// Writes the received messages to the current file, closes chunks every [`FLUSH_EVERY`] and rotates.
pub struct Recorder {
    out: PathBuf,
    rotation: Rotation,
    current: Option<Open>,
    next_seq: u32,
    closed: Vec<PathBuf>,
}

struct Open {
    recording: Recording,
    opened: u64,
    last_flush: u64,
    dirty: bool,
}

impl Recorder {
    /// Records to `out` (exactly that file without rotation; numbered files beside it with rotation).
    /// No file is created before the first message.
    pub fn new(out: PathBuf, rotation: Rotation) -> Recorder {
        Recorder {
            out,
            rotation,
            current: None,
            next_seq: 0,
            closed: Vec::new(),
        }
    }

    /// Writes one message received at `now`.
    pub fn record(&mut self, channel: Channel, now: u64, data: &[u8]) -> Result<(), FileError> {
        if self.current.is_none() {
            let path = if self.rotation.is_on() {
                rotated_path(&self.out, now, self.next_seq)
            } else {
                self.out.clone()
            };
            self.next_seq += 1;
            tracing::info!(file = %path.display(), "recording to a new file");
            self.current = Some(Open {
                recording: Recording::create(&path)?,
                opened: now,
                last_flush: now,
                dirty: false,
            });
        }
        // Just set: `current` is Some here.
        let Some(open) = self.current.as_mut() else {
            unreachable!("a file was opened above")
        };
        open.recording.write(channel, now, data)?;
        open.dirty = true;
        Ok(())
    }

    /// Closes the chunk if [`FLUSH_EVERY`] passed since the last close, and starts a new file if the
    /// rotation says so. Call it often (every receive timeout).
    pub fn tick(&mut self, now: u64) -> Result<(), FileError> {
        let Some(open) = self.current.as_mut() else {
            return Ok(());
        };
        if Duration::from_nanos(now.saturating_sub(open.last_flush)) < FLUSH_EVERY {
            return Ok(());
        }
        if open.dirty {
            open.recording.flush()?;
            open.dirty = false;
        }
        open.last_flush = now;
        if self
            .rotation
            .due(open.opened, now, open.recording.bytes_on_disk())
        {
            self.close()?;
        }
        Ok(())
    }

    /// Finishes the current file (summary, indexes, footer), if any.
    pub fn close(&mut self) -> Result<(), FileError> {
        if let Some(open) = self.current.take() {
            let path = open.recording.finish()?;
            tracing::info!(file = %path.display(), "recording file complete");
            self.closed.push(path);
        }
        Ok(())
    }

    /// The files completed so far, oldest first.
    pub fn closed(&self) -> &[PathBuf] {
        &self.closed
    }

    /// The file being written, if any.
    pub fn current(&self) -> Option<&Path> {
        self.current.as_ref().map(|o| o.recording.path())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000_000;

    #[test]
    fn rotation_by_age_and_size() {
        let r = Rotation {
            every: Some(Duration::from_secs(3600)),
            max_bytes: Some(1000),
        };
        assert!(!r.due(0, 3599 * S, 999));
        assert!(r.due(0, 3600 * S, 0));
        assert!(r.due(0, S, 1000));
        assert!(!Rotation::default().due(0, u64::MAX, u64::MAX));
        assert!(!Rotation::default().is_on());
    }

    #[test]
    fn rotated_names_carry_the_utc_time_and_sequence() {
        let p = rotated_path(Path::new("/var/rec/biennale.mcap"), 1_766_051_669 * S, 3);
        assert_eq!(p, Path::new("/var/rec/biennale-20251218T095429Z-0003.mcap"));
    }

    #[test]
    fn chunks_close_every_second_and_files_rotate() {
        let dir = tempfile::tempdir().expect("tempdir");
        let mut rec = Recorder::new(
            dir.path().join("day.mcap"),
            Rotation {
                every: Some(Duration::from_secs(10)),
                max_bytes: None,
            },
        );
        rec.tick(0).expect("no file yet");
        assert!(rec.current().is_none());
        let t0 = 1_766_051_669 * S;
        for i in 0..250u64 {
            let now = t0 + i * S / 10;
            rec.record(Channel::State, now, format!("{{\"i\":{i}}}").as_bytes())
                .expect("record");
            rec.tick(now).expect("tick");
        }
        // 25 s of data: two complete 10 s files and one open.
        assert_eq!(rec.closed().len(), 2, "{:?}", rec.closed());
        let open = rec.current().expect("open").to_owned();
        // The open file was flushed within the last second: readable up to there.
        let bytes = std::fs::read(&open).expect("read");
        let (messages, truncated) = crate::file::read_all(&bytes, &open).expect("read");
        assert!(truncated);
        assert!(messages.len() >= 40, "{}", messages.len());
        rec.close().expect("close");
        let mut total = 0;
        for path in rec.closed() {
            let bytes = std::fs::read(path).expect("read");
            let (messages, truncated) = crate::file::read_all(&bytes, path).expect("read");
            assert!(!truncated);
            total += messages.len();
        }
        assert_eq!(total, 250);
    }
}
