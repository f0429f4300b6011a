//! A pseudo-terminal standing in for the logger's USB serial adapter.
//!
//! The emulator writes into the master side; the slave side is a real tty (`/dev/pts/N`) that
//! `granier-serial` opens with `serialport`, exactly as it opens `/dev/ttyUSB0`. The slave is put in
//! raw mode (no echo, no line editing, EOT not taken as end-of-file) and kept open by the emulator so
//! nothing is lost before the reader opens it. Dropping the [`Pty`] is the unplug: the reader gets a
//! hang-up.

use std::fs::File;
use std::io::Write;
use std::os::fd::OwnedFd;
use std::path::{Path, PathBuf};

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

/// An open pseudo-terminal.
pub struct Pty {
    master: File,
    _slave: OwnedFd,
    path: PathBuf,
}

impl Pty {
    /// Opens a new pty with its slave in raw mode.
    pub fn open() -> Result<Pty, PtyError> {
        let sys = |what| move |source| PtyError::Sys { what, source };
        let pair = nix::pty::openpty(None, None).map_err(sys("openpty"))?;
        let mut termios = tcgetattr(&pair.slave).map_err(sys("tcgetattr"))?;
        cfmakeraw(&mut termios);
        tcsetattr(&pair.slave, SetArg::TCSANOW, &termios).map_err(sys("tcsetattr"))?;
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

    /// Writes bytes as the logger would.
    pub fn write(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.master.write_all(bytes)?;
        self.master.flush()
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
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Read;

    #[test]
    fn bytes_written_come_out_of_the_slave_raw() {
        let mut pty = Pty::open().expect("openpty");
        assert!(pty.path().starts_with("/dev/pts"));
        let mut reader = std::fs::OpenOptions::new()
            .read(true)
            .open(pty.path())
            .expect("open slave");
        pty.write(b"a\0b\x04c\r\n").expect("write");
        let mut buf = [0u8; 7];
        reader.read_exact(&mut buf).expect("read");
        assert_eq!(&buf, b"a\0b\x04c\r\n");
    }
}
