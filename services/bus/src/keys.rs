//! CURVE key pairs and key files: what `transhumus keygen` writes and every binary's `--key` reads.
//!
//! A key file is a few lines of TOML, one per service:
//!
//! ```toml
//! # transhumus bus key `ws-bridge` (role operator). The secret line must stay private.
//! name = "ws-bridge"
//! public = "<40 Z85 characters>"
//! secret = "<40 Z85 characters>"
//! ```
//!
//! A public file (`<name>.pub`) is the same without `secret`: it is what a client needs of the
//! trajectory (`--server-key`), and what goes into the trajectory's allowlist for a client.

use std::fmt;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use transhumus_proto::auth::Z85Key;

/// Why a key file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum KeyError {
    /// Reading or writing the file failed.
    #[error("key file {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not a key file.
    #[error("key file {path}: {reason}")]
    Malformed {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// libzmq could not make a key pair (it was built without CURVE).
    #[error("cannot generate a CURVE key pair: {0} (is libzmq built with CURVE?)")]
    Generate(zmq::Error),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct KeyFile {
    name: String,
    public: String,
    secret: Option<String>,
}

/// A CURVE key pair with the name it is known by on the bus. `Debug` never shows the secret.
#[derive(Clone, PartialEq, Eq)]
pub struct KeyPair {
    /// The key's name (ZAP user id: the allowlist entry, logs and audits).
    pub name: String,
    /// Public key, Z85.
    pub public: Z85Key,
    secret: Z85Key,
}

impl fmt::Debug for KeyPair {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("KeyPair")
            .field("name", &self.name)
            .field("public", &self.public.as_str())
            .field("secret", &"<hidden>")
            .finish()
    }
}

/// A named public key (the trajectory's, as a client knows it).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PublicKey {
    /// The key's name.
    pub name: String,
    /// The key, Z85.
    pub public: Z85Key,
}

impl KeyPair {
    /// A fresh key pair from libzmq's generator (libsodium's random source).
    pub fn generate(name: &str) -> Result<KeyPair, KeyError> {
        let pair = zmq::CurveKeyPair::new().map_err(KeyError::Generate)?;
        let z85 = |bytes: &[u8]| {
            zmq::z85_encode(bytes)
                .ok()
                .and_then(|t| Z85Key::parse(&t).ok())
                .ok_or(KeyError::Generate(zmq::Error::EINVAL))
        };
        Ok(KeyPair {
            name: name.to_owned(),
            public: z85(&pair.public_key)?,
            secret: z85(&pair.secret_key)?,
        })
    }

    /// The secret key, Z85 (only the bus's socket set-up needs it).
    pub(crate) fn secret(&self) -> &str {
        self.secret.as_str()
    }

    /// The public half.
    pub fn public_key(&self) -> PublicKey {
        PublicKey {
            name: self.name.clone(),
            public: self.public.clone(),
        }
    }

    /// Reads a key file that holds a secret. Warns when others may read it.
    pub fn load(path: &Path) -> Result<KeyPair, KeyError> {
        let file = read(path)?;
        let malformed = |reason: String| KeyError::Malformed {
            path: path.to_owned(),
            reason,
        };
        let secret = file.secret.ok_or_else(|| {
            malformed(
                "no `secret`: this is a public key file, the service needs its own key pair".into(),
            )
        })?;
        let public = Z85Key::parse(&file.public).map_err(|e| malformed(format!("public: {e}")))?;
        let secret = Z85Key::parse(&secret).map_err(|e| malformed(format!("secret: {e}")))?;
        warn_if_readable_by_others(path);
        Ok(KeyPair {
            name: file.name,
            public,
            secret,
        })
    }

    /// Writes the key pair as `<dir>/<name>.key` (mode 0600) and its public half as `<dir>/<name>.pub`.
    /// Refuses to overwrite an existing key (rotating a key is deleting it first, on purpose).
    pub fn save(&self, dir: &Path, role: &str) -> Result<(PathBuf, PathBuf), KeyError> {
        let io = |path: &Path| {
            let path = path.to_owned();
            move |source| KeyError::Io { path, source }
        };
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let key_path = dir.join(format!("{}.key", self.name));
        let pub_path = dir.join(format!("{}.pub", self.name));
        let header = format!("# transhumus bus key `{}` (role {role}).", self.name);
        let secret_text = format!(
            "{header} The secret line must stay private.\nname = \"{}\"\npublic = \"{}\"\nsecret = \"{}\"\n",
            self.name, self.public, self.secret
        );
        let public_text = format!(
            "{header} Public: give it to whoever must know this key.\nname = \"{}\"\npublic = \"{}\"\n",
            self.name, self.public
        );
        write_new(&key_path, secret_text.as_bytes(), 0o600).map_err(io(&key_path))?;
        write_new(&pub_path, public_text.as_bytes(), 0o644).map_err(io(&pub_path))?;
        Ok((key_path, pub_path))
    }
}

impl PublicKey {
    /// Reads a public key file (a full key file is accepted too; only its public half is used).
    pub fn load(path: &Path) -> Result<PublicKey, KeyError> {
        let file = read(path)?;
        let public = Z85Key::parse(&file.public).map_err(|e| KeyError::Malformed {
            path: path.to_owned(),
            reason: format!("public: {e}"),
        })?;
        Ok(PublicKey {
            name: file.name,
            public,
        })
    }
}

fn read(path: &Path) -> Result<KeyFile, KeyError> {
    let text = std::fs::read_to_string(path).map_err(|source| KeyError::Io {
        path: path.to_owned(),
        source,
    })?;
    toml::from_str(&text).map_err(|e| KeyError::Malformed {
        path: path.to_owned(),
        reason: e.message().to_owned(),
    })
}

fn write_new(path: &Path, bytes: &[u8], mode: u32) -> std::io::Result<()> {
    use std::io::Write;
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create_new(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.mode(mode);
    }
    #[cfg(not(unix))]
    let _ = mode;
    let mut file = options.open(path)?;
    file.write_all(bytes)?;
    file.sync_all()
}

fn warn_if_readable_by_others(path: &Path) {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        if let Ok(meta) = std::fs::metadata(path) {
            if meta.permissions().mode() & 0o077 != 0 {
                tracing::warn!(
                    path = %path.display(),
                    "key file is readable by other users: chmod 600 it"
                );
            }
        }
    }
    #[cfg(not(unix))]
    let _ = path;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn generated_keys_round_trip_through_their_files() {
        let dir = tempfile::tempdir().expect("tempdir");
        let pair = KeyPair::generate("ws-bridge").expect("libzmq has CURVE");
        let (key, public) = pair.save(dir.path(), "operator").expect("save");
        assert_eq!(KeyPair::load(&key).expect("load"), pair);
        assert_eq!(
            PublicKey::load(&public).expect("load pub"),
            pair.public_key()
        );
        assert_eq!(
            PublicKey::load(&key).expect("a key file has a public half"),
            pair.public_key()
        );
        let err = KeyPair::load(&public).expect_err("no secret");
        assert!(err.to_string().contains("no `secret`"), "{err}");
        let err = pair.save(dir.path(), "operator").expect_err("no overwrite");
        assert!(err.to_string().contains("exists"), "{err}");
        assert!(!format!("{pair:?}").contains(pair.secret()));
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(&key).expect("meta").permissions().mode();
            assert_eq!(mode & 0o777, 0o600);
        }
    }

    #[test]
    fn malformed_key_files_name_the_problem() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("bad.key");
        std::fs::write(
            &path,
            "name = \"x\"\npublic = \"short\"\nsecret = \"short\"\n",
        )
        .expect("write");
        let err = KeyPair::load(&path).expect_err("bad");
        assert!(
            err.to_string().contains("public: a CURVE key is 40"),
            "{err}"
        );
        std::fs::write(&path, "not toml at all [").expect("write");
        assert!(KeyPair::load(&path).is_err());
        assert!(KeyPair::load(&dir.path().join("missing.key")).is_err());
    }
}
