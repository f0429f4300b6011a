//! The keys of an authenticated bus: one CURVE key pair per process plus the trajectory's allowlist.
//!
//! [`KeySpec`]s say which keys a mesh needs (pure: a name, a role, the hosts a module may patch);
//! [`ensure_keys`] writes the missing ones into a folder and (re)writes `clients.toml`, the
//! trajectory's allowlist, from every public key in the folder's specs. Existing keys are kept, so
//! restarting the launcher does not rotate them; rotating a key is deleting its files.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use transhumus_bus::{KeyError, KeyPair, PublicKey};
use transhumus_proto::auth::Role;
use transhumus_proto::HostId;

/// Name of the trajectory's key (its `.pub` is every client's `--server-key`).
pub const SERVER_KEY_NAME: &str = "trajectory";
/// File name of the allowlist written beside the keys.
pub const ALLOWLIST_FILE: &str = "clients.toml";

/// One key a mesh needs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct KeySpec {
    /// The key's name: the process that uses it (`granier-2`, `ws-bridge`).
    pub name: String,
    /// What it may do.
    pub role: Role,
    /// For a module: the only hosts it may patch (`None`: every host and the room).
    pub hosts: Option<Vec<HostId>>,
}

impl KeySpec {
    /// A key with `role` and no host restriction.
    pub fn new(name: &str, role: Role) -> KeySpec {
        KeySpec {
            name: name.to_owned(),
            role,
            hosts: None,
        }
    }
}

/// The allowlist entry of one client key, as TOML.
pub fn allowlist_entry(spec: &KeySpec, public: &PublicKey) -> String {
    let mut entry = format!(
        "[[client]]\nname = \"{}\"\npublic = \"{}\"\nrole = \"{}\"\n",
        spec.name,
        public.public,
        spec.role.name()
    );
    if let (Role::Module, Some(hosts)) = (spec.role, &spec.hosts) {
        let list: Vec<String> = hosts.iter().map(HostId::to_string).collect();
        let _ = writeln!(entry, "hosts = [{}]", list.join(", "));
    }
    entry
}

/// Paths of a mesh's keys.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct KeyFolder {
    /// The folder.
    pub dir: PathBuf,
}

impl KeyFolder {
    /// The key pair file of `name`.
    pub fn key(&self, name: &str) -> PathBuf {
        self.dir.join(format!("{name}.key"))
    }
    /// The public key file of `name`.
    pub fn public(&self, name: &str) -> PathBuf {
        self.dir.join(format!("{name}.pub"))
    }
    /// The trajectory's allowlist.
    pub fn allowlist(&self) -> PathBuf {
        self.dir.join(ALLOWLIST_FILE)
    }
}

/// Writes the trajectory's key and every client key of `specs` that is missing in `dir`, then the
/// allowlist of all of them. Returns how many keys were created.
pub fn ensure_keys(dir: &Path, specs: &[KeySpec]) -> Result<usize, KeyError> {
    let folder = KeyFolder {
        dir: dir.to_owned(),
    };
    let mut created = 0;
    let mut allowlist = String::from(
        "# transhumus bus allowlist: the client keys the trajectory accepts and what each may do.\n\
         # Written by `transhumus keygen` / the launcher; roles: operator, module, viewer.\n\n",
    );
    let server = KeySpec::new(SERVER_KEY_NAME, Role::Operator);
    for spec in std::iter::once(&server).chain(specs) {
        if !folder.key(&spec.name).exists() {
            KeyPair::generate(&spec.name)?.save(dir, spec.role.name())?;
            created += 1;
        }
        if spec.name != SERVER_KEY_NAME {
            let public = PublicKey::load(&folder.public(&spec.name))?;
            allowlist.push_str(&allowlist_entry(spec, &public));
            allowlist.push('\n');
        }
    }
    let path = folder.allowlist();
    let tmp = dir.join(format!(".{ALLOWLIST_FILE}.tmp"));
    let io = |source| KeyError::Io {
        path: path.clone(),
        source,
    };
    let _ = std::fs::remove_file(&tmp);
    std::fs::write(&tmp, allowlist).map_err(io)?;
    std::fs::rename(&tmp, &path).map_err(io)?;
    Ok(created)
}

#[cfg(test)]
mod tests {
    use super::*;
    use transhumus_proto::auth::Allowlist;

    #[test]
    fn a_key_set_is_written_once_and_its_allowlist_parses() {
        let dir = tempfile::tempdir().expect("tempdir");
        let specs = vec![
            KeySpec::new("ws-bridge", Role::Operator),
            KeySpec {
                name: "granier-2".into(),
                role: Role::Module,
                hosts: Some(vec![2]),
            },
            KeySpec::new("viewer", Role::Viewer),
        ];
        assert_eq!(ensure_keys(dir.path(), &specs).expect("keys"), 4);
        assert_eq!(ensure_keys(dir.path(), &specs).expect("again"), 0, "kept");
        let text = std::fs::read_to_string(dir.path().join(ALLOWLIST_FILE)).expect("read");
        let list = Allowlist::parse(&text).expect("valid allowlist");
        assert_eq!(list.len(), 3);
        let probe = list.by_name("granier-2").expect("listed");
        assert_eq!(probe.role, Role::Module);
        assert!(probe
            .hosts
            .as_ref()
            .is_some_and(|h| h.contains(&2) && h.len() == 1));
        assert!(
            list.by_name("trajectory").is_none(),
            "the server is no client"
        );
        KeyPair::load(&dir.path().join("trajectory.key")).expect("server key");
    }
}
