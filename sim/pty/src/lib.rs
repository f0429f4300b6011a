//! transhumus-pty: a pseudo-terminal standing in for a device's USB serial adapter, shared by the
//! device emulators (`granier-emulator`, `weather-station-emulator`).
//!
//! The emulator writes into the master side; the slave side is a real tty (`/dev/pts/N`) that the
//! adapter under test (`granier-serial`, `wind serial`) opens with `serialport`, as it opens
//! `/dev/ttyUSB0`. The slave is put in raw mode (no echo, no line editing, EOT not taken as
//! end-of-file) and kept open by the emulator so the device exists, and nothing is lost, before the
//! reader opens it. [`WhenFull`] says what a write does when nobody reads and the kernel's buffer is
//! full: wait (a logger that never loses a line) or drop (a live serial line). Dropping the [`Pty`]
//! is the unplug: the reader gets a hang-up. A stable link (like a udev `/dev/serial/by-id` name)
//! can follow the current pty across unplug/replug.

use std::fs::File;
use std::io::{ErrorKind, Write};
use std::os::fd::{AsRawFd, OwnedFd};
use std::path::{Path, PathBuf};

use nix::fcntl::{fcntl, FcntlArg, OFlag};
use nix::sys::termios::{cfmakeraw, tcgetattr, tcsetattr, SetArg};

/// Why the pty could not be made.
#[derive(Debug, thiserror::Error)]
pub enum PtyError {
    /// A system call failed.
    #[error("{what}: {source}")]
    Sys {
        /// What was being done.
        what: &'static str,
        /// The error.
        source: nix::Error,
    },
    /// The stable link could not be made.
    #[error("cannot link {link} to {target}: {source}")]
    Link {
        /// The link path.
        link: String,
        /// The slave path.
        target: String,
        /// The error.
        source: std::io::Error,
    },
}

/// What a write does when the kernel's buffer is full (nobody reads).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WhenFull {
    /// Block until the reader takes the bytes: nothing is ever lost.
    Wait,
    /// Drop the bytes that do not fit, as a serial line with nobody listening.
    Drop,
}

/// An open pseudo-terminal.
pub struct Pty {
    master: File,
    _slave: OwnedFd,
    path: PathBuf,
}

impl Pty {
    /// Opens a new pty, its slave in raw mode; with [`WhenFull::Drop`] its master non-blocking.
    pub fn open(when_full: WhenFull) -> Result<Pty, PtyError> {
        let sys = |what| move |source| PtyError::Sys { what, source };
        let pair = nix::pty::openpty(None, None).map_err(sys("openpty"))?;
        let mut termios = tcgetattr(&pair.slave).map_err(sys("tcgetattr"))?;
        cfmakeraw(&mut termios);
        tcsetattr(&pair.slave, SetArg::TCSANOW, &termios).map_err(sys("tcsetattr"))?;
        if when_full == WhenFull::Drop {
            let flags =
                fcntl(pair.master.as_raw_fd(), FcntlArg::F_GETFL).map_err(sys("fcntl F_GETFL"))?;
            let flags = OFlag::from_bits_truncate(flags) | OFlag::O_NONBLOCK;
            fcntl(pair.master.as_raw_fd(), FcntlArg::F_SETFL(flags))
                .map_err(sys("fcntl F_SETFL"))?;
        }
        let path = nix::unistd::ttyname(&pair.slave).map_err(sys("ttyname"))?;
        Ok(Pty {
            master: File::from(pair.master),
            _slave: pair.slave,
            path,
        })
    }

    /// The slave's path (`/dev/pts/N`), what a serial reader opens.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes bytes as the device would; `Ok(false)` when (some of) them were dropped because the
    /// kernel's buffer is full and the pty drops ([`WhenFull::Drop`]); a waiting pty blocks instead.
    pub fn write(&mut self, mut bytes: &[u8]) -> std::io::Result<bool> {
        while !bytes.is_empty() {
            match self.master.write(bytes) {
                Ok(0) => return Ok(false),
                Ok(n) => bytes = &bytes[n..],
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) if e.kind() == ErrorKind::WouldBlock => return Ok(false),
                Err(e) => return Err(e),
            }
        }
        Ok(true)
    }

    /// Points `link` at this pty's slave (replacing an old link), like a udev `/dev/serial/by-id` name.
    pub fn link(&self, link: &Path) -> Result<(), PtyError> {
        let _ = std::fs::remove_file(link);
        std::os::unix::fs::symlink(&self.path, link).map_err(|source| PtyError::Link {
            link: link.display().to_string(),
            target: self.path.display().to_string(),
            source,
        })
    }

    /// Removes `link` if it still points at this pty (a later emulator may have taken it over).
    pub fn unlink(&self, link: &Path) {
        if std::fs::read_link(link).is_ok_and(|target| target == self.path) {
            let _ = std::fs::remove_file(link);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Read;

    #[test]
    fn bytes_written_come_out_of_the_slave_raw() {
        let mut pty = Pty::open(WhenFull::Wait).expect("openpty");
        assert!(pty.path().starts_with("/dev/pts"));
        let mut reader = std::fs::OpenOptions::new()
            .read(true)
            .open(pty.path())
            .expect("open slave");
        assert!(pty.write(b"a\0b\x04c\r\n").expect("write"));
        let mut buf = [0u8; 7];
        reader.read_exact(&mut buf).expect("read");
        assert_eq!(&buf, b"a\0b\x04c\r\n");
    }

    #[test]
    fn a_full_buffer_drops_instead_of_blocking() {
        let mut pty = Pty::open(WhenFull::Drop).expect("openpty");
        let line = [b'W'; 1024];
        let dropped = (0..100_000).any(|_| !pty.write(&line).expect("write"));
        assert!(dropped, "nobody reads: the buffer must fill");
    }

    #[test]
    fn the_link_follows_the_pty_and_is_removed_only_by_its_owner() {
        let dir = std::env::temp_dir().join(format!("wse-link-{}", std::process::id()));
        let _ = std::fs::remove_file(&dir);
        let first = Pty::open(WhenFull::Drop).expect("openpty");
        first.link(&dir).expect("link");
        let second = Pty::open(WhenFull::Drop).expect("openpty");
        second.link(&dir).expect("relink");
        assert_eq!(std::fs::read_link(&dir).expect("link"), second.path());
        first.unlink(&dir);
        assert!(
            dir.exists() || std::fs::symlink_metadata(&dir).is_ok(),
            "not first's to remove"
        );
        second.unlink(&dir);
        assert!(
            std::fs::symlink_metadata(&dir).is_err(),
            "removed by its owner"
        );
    }
}
