//! transhumus-ubisense-protocol: the Ubisense UWB installation as data, sans IO.
//!
//! The feed the Ubisense module streams (UTF-16LE text, records separated by `C`) and the tag layout
//! file that says which tags each tree carries (plus the `uwb` adapter's filter tuning, kept in the
//! same file so one file describes one installation). The `uwb` adapter parses with it; the
//! `ubisense-emulator` encodes with it and places the same tags.
//!
//! # Layout
//! - [`record`]: the incremental record parser (bytes in, records out) and its encoder.
//! - [`config`]: the TOML tag layout and filter tuning, and the defaults.

pub mod config;
pub mod record;

pub use config::{AgvTags, ConfigError, FilterConfig, Tag, UwbConfig};
pub use record::{encode_record, encode_utf16le, parse_record, Record, RecordError, RecordParser};
