//! `transhumus keygen`: the CURVE keys of a deployment and the trajectory's allowlist.

use transhumus_bus::{exit, exit_error};
use transhumus_proto::auth::Role;
use transhumus_proto::site::Site;

use crate::cli::KeygenArgs;
use crate::keyset::{ensure_keys, KeyFolder, KeySpec, SERVER_KEY_NAME};
use crate::{OPERATOR_KEY_NAME, VIEWER_KEY_NAME};

/// The keys a deployment of `site` runs with: the names the compose and systemd set-ups use.
pub fn deployment_specs(site: &Site) -> Vec<KeySpec> {
    let mut specs = vec![
        KeySpec::new("ws-bridge", Role::Operator),
        KeySpec::new(OPERATOR_KEY_NAME, Role::Operator),
        KeySpec::new(VIEWER_KEY_NAME, Role::Viewer),
        // The black box: reads the state and the audit, pushes nothing.
        KeySpec::new("recorder", Role::Viewer),
    ];
    for name in [
        "sim",
        "normaliser",
        "is-up",
        "uwb",
        "offroad",
        "wind",
        "lemon-service",
    ] {
        specs.push(KeySpec::new(name, Role::Module));
    }
    for host in site.hosts() {
        for prefix in ["granier", "agv-driver"] {
            specs.push(KeySpec {
                name: format!("{prefix}-{host}"),
                role: Role::Module,
                hosts: Some(vec![host]),
            });
        }
    }
    specs
}

/// Makes the keys `args` asks for (existing ones are kept) and prints how to use them.
pub fn keygen(args: &KeygenArgs) -> anyhow::Result<u8> {
    let mut specs: Vec<KeySpec> = Vec::new();
    if let Some(site) = &args.site {
        let site = Site::load(site).map_err(|e| exit_error(exit::CONFIG, format!("{e:#}")))?;
        specs.extend(deployment_specs(&site));
    }
    for (names, role) in [
        (&args.operator, Role::Operator),
        (&args.module, Role::Module),
        (&args.viewer, Role::Viewer),
    ] {
        specs.extend(names.iter().map(|n| KeySpec::new(n, role)));
    }
    // Keys made by earlier runs stay in the allowlist with their role.
    if let Ok(old) = std::fs::read_to_string(
        KeyFolder {
            dir: args.out.clone(),
        }
        .allowlist(),
    ) {
        let old = transhumus_proto::auth::Allowlist::parse(&old)
            .map_err(|e| exit_error(exit::CONFIG, format!("{e:#}")))?;
        for (_, policy) in old.clients() {
            if !specs.iter().any(|s| s.name == policy.name) {
                specs.push(KeySpec {
                    name: policy.name.clone(),
                    role: policy.role,
                    hosts: policy.hosts.as_ref().map(|h| h.iter().copied().collect()),
                });
            }
        }
    }
    if let Some(bad) = specs
        .iter()
        .map(|s| s.name.as_str())
        .find(|n| *n == SERVER_KEY_NAME)
    {
        return Err(exit_error(
            exit::USAGE,
            format!("`{bad}` is the trajectory's own key, made anyway: pick another name"),
        ));
    }
    let created = ensure_keys(&args.out, &specs)
        .map_err(|e| exit_error(exit::UNAVAILABLE, format!("{e:#}")))?;
    println!(
        "{created} key(s) made in {}; {} clients in {}",
        args.out.display(),
        specs.len(),
        KeyFolder {
            dir: args.out.clone()
        }
        .allowlist()
        .display()
    );
    println!(
        "  trajectory: --key {0}/trajectory.key --clients {0}/clients.toml",
        args.out.display()
    );
    println!(
        "  each module: --key {0}/<name>.key --server-key {0}/trajectory.pub",
        args.out.display()
    );
    Ok(exit::OK)
}
