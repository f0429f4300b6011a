//! One MCAP file of the black box: the `state` and `patches` channels, zstd-compressed chunks, indexed.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::records::MessageHeader;
use mcap::{Compression, McapError, WriteOptions, Writer};
use serde_json::Value;

/// Topic of the published state frames (bytes unchanged).
pub const STATE_TOPIC: &str = "state";
/// Topic of the audited patches (`transhumus_proto::audit::AuditRecord`).
pub const PATCHES_TOPIC: &str = "patches";
/// MCAP profile written in the header (none of the well-known ones applies).
pub const PROFILE: &str = "transhumus";
/// A chunk is closed once this many uncompressed bytes are in it, if the recorder has not closed it
/// before (it closes one at least every second).
pub const CHUNK_SIZE: u64 = 1 << 20;

/// What can go wrong with a recording.
#[derive(Debug, thiserror::Error)]
pub enum FileError {
    /// The file could not be created or read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The file does not start with the MCAP magic bytes.
    #[error("{path}: not an MCAP file (no MCAP magic at its start)")]
    NotMcap {
        /// The file.
        path: PathBuf,
    },
    /// The MCAP writer or reader failed.
    #[error("{path}: {source}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// What the mcap crate said.
        source: McapError,
    },
}

/// A recorded channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    /// The published state.
    State,
    /// The audit of inputs.
    Patches,
}

/// The JSON Schema attached to the `state` channel: the bus schema of `proto/schema`, narrowed to the
/// published frame.
pub fn state_schema() -> Value {
    let mut schema = transhumus_proto::wire::json_schema();
    schema["oneOf"] = serde_json::json!([{"$ref": "#/$defs/published"}]);
    schema["title"] = Value::from("transhumus published state");
    schema
}

/// One MCAP file being written.
pub struct Recording {
    path: PathBuf,
    writer: Writer<BufWriter<File>>,
    state: u16,
    patches: u16,
    sequence: u32,
    messages: u64,
}

impl Recording {
    /// Creates `path` (never overwriting an existing file: a recording is evidence) and writes the
    /// header, schemas and channels.
    pub fn create(path: &Path) -> Result<Recording, FileError> {
        let io = |source| FileError::Io {
            path: path.to_owned(),
            source,
        };
        let mcap = |source| FileError::Mcap {
            path: path.to_owned(),
            source,
        };
        let file = OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(path)
            .map_err(io)?;
        let mut writer = WriteOptions::new()
            .profile(PROFILE)
            .library(concat!("transhumus-recorder ", env!("CARGO_PKG_VERSION")))
            .compression(Some(Compression::Zstd))
            // One thread: the mcap crate's default (zstd workers, one per core) makes a new
            // multi-threaded encoder, with its worker threads and their buffers, for every chunk,
            // that is every second here; a second of the bus is a few tens of kB.
            .compression_threads(0)
            .chunk_size(Some(CHUNK_SIZE))
            // Each chunk is built in memory and written whole when closed: the file on disk always ends
            // with complete chunks (plus at most one partly written record), never a chunk whose
            // header still waits for its length.
            .disable_seeking(true)
            .create(BufWriter::new(file))
            .map_err(mcap)?;
        let state_schema = serde_json::to_vec(&state_schema()).map_err(|e| io(e.into()))?;
        let audit_schema = serde_json::to_vec(&transhumus_proto::audit::json_schema())
            .map_err(|e| io(e.into()))?;
        let state_id = writer
            .add_schema("transhumus.published", "jsonschema", &state_schema)
            .map_err(mcap)?;
        let audit_id = writer
            .add_schema("transhumus.audit", "jsonschema", &audit_schema)
            .map_err(mcap)?;
        let state = writer
            .add_channel(state_id, STATE_TOPIC, "json", &BTreeMap::new())
            .map_err(mcap)?;
        let patches = writer
            .add_channel(audit_id, PATCHES_TOPIC, "json", &BTreeMap::new())
            .map_err(mcap)?;
        Ok(Recording {
            path: path.to_owned(),
            writer,
            state,
            patches,
            sequence: 0,
            messages: 0,
        })
    }

    /// Where it is written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Messages written so far.
    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// Writes one message received at `log_time` (ns since the Unix epoch).
    pub fn write(&mut self, channel: Channel, log_time: u64, data: &[u8]) -> Result<(), FileError> {
        let channel_id = match channel {
            Channel::State => self.state,
            Channel::Patches => self.patches,
        };
        self.sequence = self.sequence.wrapping_add(1);
        self.writer
            .write_to_known_channel(
                &MessageHeader {
                    channel_id,
                    sequence: self.sequence,
                    log_time,
                    publish_time: log_time,
                },
                data,
            )
            .map_err(|source| FileError::Mcap {
                path: self.path.clone(),
                source,
            })?;
        self.messages += 1;
        Ok(())
    }

    /// Closes the current chunk and hands it to the OS: what was written survives a `kill -9` (not a
    /// power cut: no fsync).
    pub fn flush(&mut self) -> Result<(), FileError> {
        self.writer.flush().map_err(|source| FileError::Mcap {
            path: self.path.clone(),
            source,
        })
    }

    /// Size of the file on disk, bytes (after the last flush).
    pub fn bytes_on_disk(&self) -> u64 {
        std::fs::metadata(&self.path).map_or(0, |m| m.len())
    }

    /// Writes the summary, indexes and footer: the file is complete.
    pub fn finish(mut self) -> Result<PathBuf, FileError> {
        self.writer.finish().map_err(|source| FileError::Mcap {
            path: self.path.clone(),
            source,
        })?;
        Ok(self.path)
    }
}

/// What [`recover`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Recovered {
    /// Messages copied to the new file.
    pub messages: u64,
    /// The input ended before its footer (cut short by a crash): its last, unfinished chunk is lost.
    pub truncated: bool,
}

/// Copies every message readable in `input` (a recording cut short by a crash, without summary or
/// footer) into a complete, indexed new file `output`.
///
/// The recorder closes a chunk at least every second, so at most the last second before the crash is
/// lost. The Python `mcap` reader and Foxglove need the footer of a complete file; this is how to get one.
pub fn recover(input: &Path, output: &Path) -> Result<Recovered, FileError> {
    let bytes = std::fs::read(input).map_err(|source| FileError::Io {
        path: input.to_owned(),
        source,
    })?;
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(FileError::NotMcap {
            path: input.to_owned(),
        });
    }
    let stream =
        mcap::MessageStream::new_with_options(&bytes, mcap::read::Options::IgnoreEndMagic.into())
            .map_err(|source| FileError::Mcap {
            path: input.to_owned(),
            source,
        })?;
    let mut out = Recording::create(output)?;
    let mut truncated = false;
    for message in stream {
        let message = match message {
            Ok(message) => message,
            Err(e) => {
                tracing::warn!(file = %input.display(), "stopped at the first unreadable record: {e}");
                truncated = true;
                break;
            }
        };
        let channel = match message.channel.topic.as_str() {
            STATE_TOPIC => Channel::State,
            PATCHES_TOPIC => Channel::Patches,
            other => {
                tracing::warn!(topic = other, "not a black-box channel, skipped");
                continue;
            }
        };
        out.write(channel, message.log_time, &message.data)?;
    }
    let messages = out.messages();
    out.finish()?;
    Ok(Recovered {
        messages,
        truncated: truncated || !bytes.ends_with(mcap::MAGIC),
    })
}

/// One message read back.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Read {
    /// The channel's topic.
    pub topic: String,
    /// Receive time, ns since the Unix epoch.
    pub log_time: u64,
    /// The message's bytes.
    pub data: Vec<u8>,
}

/// Reads every message of a file in file order, stopping (and saying so) at a cut-short end.
/// Returns the messages and whether the file was truncated.
pub fn read_all(bytes: &[u8], path: &Path) -> Result<(Vec<Read>, bool), FileError> {
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(FileError::NotMcap {
            path: path.to_owned(),
        });
    }
    let stream =
        mcap::MessageStream::new_with_options(bytes, mcap::read::Options::IgnoreEndMagic.into())
            .map_err(|source| FileError::Mcap {
                path: path.to_owned(),
                source,
            })?;
    let mut out = Vec::new();
    for message in stream {
        match message {
            Ok(m) => out.push(Read {
                topic: m.channel.topic.clone(),
                log_time: m.log_time,
                data: m.data.into_owned(),
            }),
            Err(_) => return Ok((out, true)),
        }
    }
    Ok((out, !bytes.ends_with(mcap::MAGIC)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write_sample(path: &Path, n: u64, flush_every: u64) -> Recording {
        let mut r = Recording::create(path).expect("create");
        for i in 0..n {
            let state = format!("{{\"3\":{{\"host\":3,\"x\":{i}}},\"trajectory\":\"sapflow\"}}");
            r.write(Channel::State, 1_000 + i, state.as_bytes())
                .expect("write");
            if i % 10 == 0 {
                r.write(Channel::Patches, 1_000 + i, b"{\"verdict\":\"accepted\"}")
                    .expect("write");
            }
            if (i + 1) % flush_every == 0 {
                r.flush().expect("flush");
            }
        }
        r
    }

    #[test]
    fn a_finished_file_reads_back_in_order_with_schemas() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("a.mcap");
        write_sample(&path, 100, 7).finish().expect("finish");
        let bytes = std::fs::read(&path).expect("read");
        let (messages, truncated) = read_all(&bytes, &path).expect("read");
        assert!(!truncated);
        assert_eq!(messages.len(), 110);
        let states: Vec<_> = messages.iter().filter(|m| m.topic == STATE_TOPIC).collect();
        assert_eq!(states.len(), 100);
        assert_eq!(states[5].log_time, 1_005);
        assert!(String::from_utf8_lossy(&states[5].data).contains("\"x\":5"));
        let summary = mcap::Summary::read(&bytes).expect("summary").expect("some");
        assert_eq!(summary.channels.len(), 2);
        assert!(
            summary.chunk_indexes.len() >= 14,
            "{}",
            summary.chunk_indexes.len()
        );
        for schema in summary.schemas.values() {
            assert_eq!(schema.encoding, "jsonschema");
            let _: Value = serde_json::from_slice(&schema.data).expect("schema is json");
        }
    }

    #[test]
    fn refuses_to_overwrite() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("a.mcap");
        std::fs::write(&path, b"evidence").expect("write");
        let err = Recording::create(&path).err().expect("must refuse");
        assert!(err.to_string().contains("a.mcap"), "{err}");
        assert_eq!(std::fs::read(&path).expect("read"), b"evidence");
    }

    #[test]
    fn a_file_cut_after_a_flush_recovers_up_to_that_flush() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("cut.mcap");
        let mut r = write_sample(&path, 50, 50);
        // Written and flushed: 50 states + 5 patches. Then more, not flushed, then a crash.
        r.write(Channel::State, 9_999, b"{\"trajectory\":\"x\"}")
            .expect("write");
        let size_at_crash = r.bytes_on_disk();
        std::mem::forget(r);
        let bytes = std::fs::read(&path).expect("read");
        assert_eq!(bytes.len() as u64, size_at_crash);
        // Cut it in the middle of a record too, as a crash during a write would.
        let cut_path = dir.path().join("cut2.mcap");
        std::fs::write(&cut_path, [&bytes[..], &bytes[..20]].concat()).expect("write");
        for input in [&path, &cut_path] {
            let out = dir.path().join(format!(
                "{}.recovered.mcap",
                input.file_stem().unwrap().to_string_lossy()
            ));
            let recovered = recover(input, &out).expect("recover");
            assert!(recovered.truncated);
            assert_eq!(recovered.messages, 55);
            let bytes = std::fs::read(&out).expect("read");
            assert!(bytes.ends_with(mcap::MAGIC));
            assert!(mcap::Summary::read(&bytes).expect("summary").is_some());
        }
    }
}
