//! Who may push what: the roles of the bus's clients, the operator fields, and the client allowlist.
//!
//! On an authenticated bus (libzmq CURVE, see the bus crate) every pushed frame arrives with the name
//! of the key that sent it. The trajectory looks that name up in its [`Allowlist`] and asks
//! [`ClientPolicy::authorise`] whether the frame may change what it names. This module is pure: the
//! allowlist is parsed from TOML text, keys are Z85 strings checked for shape only (the bus crate
//! does the cryptography).
//!
//! The rule that matters most: only an `operator` may set an [`OPERATOR_FIELDS`] field — a stop held
//! from the dashboard cannot be lifted by a module, nor by anybody else on the network.

use std::collections::{BTreeMap, BTreeSet};

use serde::Deserialize;
use serde_json::{Map, Value};

use crate::wire::Target;
use crate::HostId;

/// The fields only an operator may set (thesis D.5.1: the staff's commands), on trees and pianos.
pub const OPERATOR_FIELDS: &[&str] = &[
    "stop",
    "destination",
    "boost",
    "smoothe",
    "smoothe_speed",
    "reverse",
    "back",
];

/// Whether `field` is an operator field.
pub fn is_operator_field(field: &str) -> bool {
    OPERATOR_FIELDS.contains(&field)
}

/// What a client of the bus may do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// The staff's tools (ws-bridge, `send`): every field, operator fields included.
    Operator,
    /// A module (probe, driver, simulator, planner): the fields and hosts its entry allows, never an
    /// operator field.
    Module,
    /// Reads the state only; may not push at all.
    Viewer,
}

impl Role {
    /// The role's name as written in the allowlist.
    pub fn name(self) -> &'static str {
        match self {
            Role::Operator => "operator",
            Role::Module => "module",
            Role::Viewer => "viewer",
        }
    }
}

/// Why a client's frame was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AuthError {
    /// A viewer pushed something.
    #[error("client `{client}` is a viewer and may not push")]
    Viewer {
        /// The key's name.
        client: String,
    },
    /// A non-operator set an operator field.
    #[error("client `{client}` (role {role}) may not set operator field `{field}`")]
    OperatorField {
        /// The key's name.
        client: String,
        /// Its role.
        role: &'static str,
        /// The field.
        field: String,
    },
    /// A module patched a host its entry does not list.
    #[error("client `{client}` may not patch host {host} (allowed: {allowed})")]
    Host {
        /// The key's name.
        client: String,
        /// The host addressed.
        host: HostId,
        /// The hosts it may patch.
        allowed: String,
    },
    /// A module patched the room without `room = true`.
    #[error("client `{client}` may not patch the room")]
    Room {
        /// The key's name.
        client: String,
    },
    /// A module set a field its entry does not list.
    #[error("client `{client}` may not set field `{field}` (allowed: {allowed})")]
    Field {
        /// The key's name.
        client: String,
        /// The field.
        field: String,
        /// The fields it may set.
        allowed: String,
    },
    /// The frame came with a key name the allowlist does not have (the allowlist changed under a
    /// connected client).
    #[error("client `{client}` is not in the allowlist")]
    Unknown {
        /// The key's name.
        client: String,
    },
}

impl AuthError {
    /// The key's name the refusal is about.
    pub fn client(&self) -> &str {
        match self {
            AuthError::Viewer { client }
            | AuthError::OperatorField { client, .. }
            | AuthError::Host { client, .. }
            | AuthError::Room { client }
            | AuthError::Field { client, .. }
            | AuthError::Unknown { client } => client,
        }
    }
}

/// What one client key may do.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ClientPolicy {
    /// The key's name (the ZAP user id, shown in logs and audits).
    pub name: String,
    /// Its role.
    pub role: Role,
    /// Hosts a module may patch; `None`: every host.
    pub hosts: Option<BTreeSet<HostId>>,
    /// Whether a module may patch the room (wind, visitors, planner views).
    pub room: bool,
    /// Fields a module may set; `None`: every field but the operator fields.
    pub fields: Option<BTreeSet<String>>,
}

impl ClientPolicy {
    /// An operator with every right (also what an unauthenticated plaintext bus grants everybody).
    pub fn operator(name: &str) -> ClientPolicy {
        ClientPolicy {
            name: name.to_owned(),
            role: Role::Operator,
            hosts: None,
            room: true,
            fields: None,
        }
    }

    /// Whether this client may push `patch` to `target`; the first reason to refuse otherwise.
    pub fn authorise(&self, target: Target, patch: &Map<String, Value>) -> Result<(), AuthError> {
        let client = || self.name.clone();
        match self.role {
            Role::Operator => return Ok(()),
            Role::Viewer => return Err(AuthError::Viewer { client: client() }),
            Role::Module => {}
        }
        match target {
            Target::Room if !self.room => return Err(AuthError::Room { client: client() }),
            Target::Room => {}
            Target::Host(host) => {
                if let Some(hosts) = &self.hosts {
                    if !hosts.contains(&host) {
                        return Err(AuthError::Host {
                            client: client(),
                            host,
                            allowed: join(hosts.iter()),
                        });
                    }
                }
            }
        }
        for field in patch.keys() {
            if is_operator_field(field) {
                return Err(AuthError::OperatorField {
                    client: client(),
                    role: self.role.name(),
                    field: field.clone(),
                });
            }
            if let Some(fields) = &self.fields {
                // `host` only restates the address; it is checked by the patch itself.
                if field != "host" && !fields.contains(field) {
                    return Err(AuthError::Field {
                        client: client(),
                        field: field.clone(),
                        allowed: join(fields.iter()),
                    });
                }
            }
        }
        Ok(())
    }
}

fn join<T: std::fmt::Display>(items: impl Iterator<Item = T>) -> String {
    items.map(|i| i.to_string()).collect::<Vec<_>>().join(", ")
}

/// A CURVE public key written in Z85 (40 characters), as the key files and the allowlist hold it.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Z85Key(String);

/// The Z85 alphabet (ZeroMQ RFC 32).
const Z85_ALPHABET: &str =
    "0123456789abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ.-:+=^!/*?&<>()[]{}@%$#";

impl Z85Key {
    /// Checks that `text` is a 40-character Z85 string (a 32-byte key).
    pub fn parse(text: &str) -> Result<Z85Key, String> {
        let t = text.trim();
        if t.len() != 40 {
            return Err(format!(
                "a CURVE key is 40 Z85 characters, got {} characters",
                t.chars().count()
            ));
        }
        if let Some(bad) = t.chars().find(|c| !Z85_ALPHABET.contains(*c)) {
            return Err(format!("`{bad}` is not a Z85 character"));
        }
        Ok(Z85Key(t.to_owned()))
    }

    /// The 40 characters.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl std::fmt::Display for Z85Key {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// Why an allowlist file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum AllowlistError {
    /// Not TOML, or a field of the wrong type or unknown.
    #[error("allowlist: {0}")]
    Toml(#[from] toml::de::Error),
    /// A client entry is unusable.
    #[error("allowlist: client `{name}`: {reason}")]
    Client {
        /// The entry's name.
        name: String,
        /// What is wrong.
        reason: String,
    },
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct AllowlistFile {
    #[serde(default)]
    client: Vec<ClientEntry>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ClientEntry {
    name: String,
    public: String,
    role: Role,
    #[serde(default)]
    hosts: Option<Vec<HostId>>,
    #[serde(default)]
    room: Option<bool>,
    #[serde(default)]
    fields: Option<Vec<String>>,
}

/// The trajectory's list of client keys and what each may do.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Allowlist {
    by_key: BTreeMap<Z85Key, ClientPolicy>,
}

impl Allowlist {
    /// Parses an allowlist file:
    ///
    /// ```toml
    /// [[client]]
    /// name = "granier-2"
    /// public = "<40 Z85 characters>"
    /// role = "module"          # operator | module | viewer
    /// hosts = [2]              # module only: hosts it may patch (default: all)
    /// fields = ["granier"]     # module only: fields it may set (default: all but operator fields)
    /// room = false             # module only: may patch the room (default: true when hosts is absent)
    /// ```
    pub fn parse(text: &str) -> Result<Allowlist, AllowlistError> {
        let file: AllowlistFile = toml::from_str(text)?;
        let mut list = Allowlist::default();
        let mut names = BTreeSet::new();
        for entry in file.client {
            let bad = |reason: String| AllowlistError::Client {
                name: entry.name.clone(),
                reason,
            };
            if entry.name.is_empty()
                || entry.name.len() > 64
                || !entry
                    .name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
            {
                return Err(bad(
                    "a name is 1 to 64 characters among letters, digits, `-`, `_` and `.`".into(),
                ));
            }
            if !names.insert(entry.name.clone()) {
                return Err(bad("this name is listed twice".into()));
            }
            let key = Z85Key::parse(&entry.public).map_err(|e| bad(format!("public: {e}")))?;
            if list.by_key.contains_key(&key) {
                return Err(bad("this public key is listed twice".into()));
            }
            if entry.role != Role::Module
                && (entry.hosts.is_some() || entry.fields.is_some() || entry.room.is_some())
            {
                return Err(bad(format!(
                    "hosts, fields and room only apply to modules, not to a {}",
                    entry.role.name()
                )));
            }
            if let Some(field) = entry.fields.iter().flatten().find(|f| is_operator_field(f)) {
                return Err(bad(format!(
                    "`{field}` is an operator field: a module may never set it"
                )));
            }
            let policy = ClientPolicy {
                name: entry.name.clone(),
                role: entry.role,
                room: entry.room.unwrap_or(entry.hosts.is_none()),
                hosts: entry.hosts.map(|h| h.into_iter().collect()),
                fields: entry.fields.map(|f| f.into_iter().collect()),
            };
            list.by_key.insert(key, policy);
        }
        Ok(list)
    }

    /// The client holding `key`, if listed.
    pub fn by_key(&self, key: &str) -> Option<&ClientPolicy> {
        Z85Key::parse(key).ok().and_then(|k| self.by_key.get(&k))
    }

    /// The client named `name`, if listed.
    pub fn by_name(&self, name: &str) -> Option<&ClientPolicy> {
        self.by_key.values().find(|p| p.name == name)
    }

    /// Every listed client.
    pub fn clients(&self) -> impl Iterator<Item = (&Z85Key, &ClientPolicy)> {
        self.by_key.iter()
    }

    /// How many clients are listed.
    pub fn len(&self) -> usize {
        self.by_key.len()
    }

    /// Whether no client is listed.
    pub fn is_empty(&self) -> bool {
        self.by_key.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    const KEY_A: &str = "rq:rM>}U?@Lns47E1%kR.o@n%FcmmsL/@{H8]yf7";
    const KEY_B: &str = "Yne@$w-vo<fVvi]a<NY6T1ed:M$fCG*[IaLV{hID";
    const KEY_C: &str = "JTKVSB%%)wK0E.X)V>+}o?pNmC{O&4W4b!Ni{Lh6";

    fn patch(value: Value) -> Map<String, Value> {
        value.as_object().expect("object").clone()
    }

    fn list() -> Allowlist {
        Allowlist::parse(&format!(
            r#"
            [[client]]
            name = "ws-bridge"
            public = "{KEY_A}"
            role = "operator"

            [[client]]
            name = "granier-2"
            public = "{KEY_B}"
            role = "module"
            hosts = [2]
            fields = ["granier"]

            [[client]]
            name = "wall-screen"
            public = "{KEY_C}"
            role = "viewer"
            "#
        ))
        .expect("valid allowlist")
    }

    #[test]
    fn an_operator_may_stop_and_resume() {
        let list = list();
        let bridge = list.by_key(KEY_A).expect("listed");
        assert_eq!(bridge.name, "ws-bridge");
        let resume = patch(json!({"stop": false, "destination": [20, 10], "boost": true}));
        assert_eq!(bridge.authorise(Target::Host(3), &resume), Ok(()));
    }

    #[test]
    fn a_module_may_never_lift_a_stop() {
        let list = list();
        let probe = list.by_name("granier-2").expect("listed");
        let attack = patch(json!({"granier": [1, 2, 3], "stop": false}));
        let err = probe
            .authorise(Target::Host(2), &attack)
            .expect_err("refused");
        assert_eq!(
            err.to_string(),
            "client `granier-2` (role module) may not set operator field `stop`"
        );
        for field in OPERATOR_FIELDS {
            let one = patch(json!({ *field: true }));
            assert!(matches!(
                probe.authorise(Target::Host(2), &one),
                Err(AuthError::OperatorField { .. })
            ));
        }
    }

    #[test]
    fn a_module_keeps_to_its_hosts_fields_and_room() {
        let list = list();
        let probe = list.by_name("granier-2").expect("listed");
        let ok = patch(json!({"granier": [1, 2, 3], "host": 2}));
        assert_eq!(probe.authorise(Target::Host(2), &ok), Ok(()));
        let err = probe.authorise(Target::Host(3), &ok).expect_err("host");
        assert!(err
            .to_string()
            .contains("may not patch host 3 (allowed: 2)"));
        let err = probe
            .authorise(Target::Host(2), &patch(json!({"x": 1.0})))
            .expect_err("field");
        assert!(err.to_string().contains("may not set field `x`"));
        let err = probe
            .authorise(Target::Room, &patch(json!({"wind": null})))
            .expect_err("room");
        assert_eq!(
            err,
            AuthError::Room {
                client: "granier-2".into()
            }
        );
    }

    #[test]
    fn a_module_without_restrictions_may_patch_any_host_and_the_room() {
        let list = Allowlist::parse(&format!(
            "[[client]]\nname = \"sim\"\npublic = \"{KEY_A}\"\nrole = \"module\"\n"
        ))
        .expect("valid");
        let sim = list.by_name("sim").expect("listed");
        assert!(sim.room);
        assert_eq!(
            sim.authorise(Target::Host(4), &patch(json!({"x": 1, "y": 2}))),
            Ok(())
        );
        assert_eq!(
            sim.authorise(Target::Room, &patch(json!({"visitors": []}))),
            Ok(())
        );
        assert!(sim
            .authorise(Target::Host(4), &patch(json!({"back": true})))
            .is_err());
    }

    #[test]
    fn a_viewer_may_not_push() {
        let list = list();
        let screen = list.by_key(KEY_C).expect("listed");
        assert_eq!(
            screen.authorise(Target::Host(2), &patch(json!({}))),
            Err(AuthError::Viewer {
                client: "wall-screen".into()
            })
        );
    }

    #[test]
    fn bad_allowlists_name_what_is_wrong() {
        let cases = [
            ("[[client]]\nname = \"a\"\npublic = \"short\"\nrole = \"module\"", "public: a CURVE key is 40 Z85 characters"),
            (&format!("[[client]]\nname = \"a\"\npublic = \"{KEY_A}\"\nrole = \"admin\""), "unknown variant `admin`"),
            (&format!("[[client]]\nname = \"a\"\npublic = \"{KEY_A}\"\nrole = \"module\"\nfields = [\"stop\"]"), "`stop` is an operator field"),
            (&format!("[[client]]\nname = \"a\"\npublic = \"{KEY_A}\"\nrole = \"viewer\"\nhosts = [2]"), "only apply to modules"),
            (&format!("[[client]]\nname = \"a\"\npublic = \"{KEY_A}\"\nrole = \"module\"\n[[client]]\nname = \"a\"\npublic = \"{KEY_B}\"\nrole = \"module\""), "listed twice"),
            (&format!("[[client]]\nname = \"a\"\npublic = \"{KEY_A}\"\nrole = \"module\"\n[[client]]\nname = \"b\"\npublic = \"{KEY_A}\"\nrole = \"module\""), "public key is listed twice"),
            (&format!("[[client]]\nname = \"a b\"\npublic = \"{KEY_A}\"\nrole = \"module\""), "a name is 1 to 64"),
            (&format!("[[client]]\nname = \"a\"\npublic = \"{KEY_A}\"\nrole = \"module\"\nsecret = \"x\""), "unknown field `secret`"),
        ];
        for (text, expected) in cases {
            let err = Allowlist::parse(text).expect_err(text).to_string();
            assert!(err.contains(expected), "{err} should contain {expected}");
        }
    }

    #[test]
    fn z85_keys_are_checked_for_shape() {
        assert!(Z85Key::parse(KEY_A).is_ok());
        assert!(Z85Key::parse(&"a".repeat(39)).is_err());
        assert!(Z85Key::parse(&format!("{}~", &KEY_A[..39])).is_err());
    }
}
