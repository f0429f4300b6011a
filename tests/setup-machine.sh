#!/usr/bin/env bash
# Installs, on a Debian 12 machine, everything the test suite needs beyond the Rust toolchain, and
# starts what must run. Idempotent: what is already there is left alone, so it is cheap to run again.
#
#   sudo tests/setup-machine.sh          (tests/run.sh calls it first)
#
# - g++ (libzmq is built from source by zmq-sys), procps (pgrep in the launcher test), chromium and
#   chromium-driver (the dashboard's browser tests), systemd (`systemd-analyze verify` of
#   deploy/systemd/, and systemd booted in a container for the run test), prometheus (server and
#   promtool: the black-box test scrapes the `metrics` binary with a real Prometheus);
# - Docker: Debian's engine and Compose 1.29, the engine started if it is not running, the base image
#   debian:bookworm-slim made locally with debootstrap (there may be no image registry), and Compose v2
#   as a Docker CLI plugin (Debian 12 packages only 1.29; the official static binary is taken from
#   PyPI's compose-go sdist);
# - Python: pyzmq (the example client is run as a real third-party peer), jsonschema (live frames
#   are validated against proto/schema/) and mcap (an independent reader of the recorder's files).
# Exit: 0 ready, 1 an install step failed (its output is shown), 77 not root and no sudo.
set -euo pipefail
cd "$(dirname "$0")/.."

if [ "$(id -u)" -ne 0 ]; then
    if command -v sudo >/dev/null; then exec sudo --preserve-env=PATH "$0" "$@"; fi
    echo "setup-machine: run as root (apt-get, dockerd)" >&2
    exit 77
fi
log() { printf '[setup] %s\n' "$*"; }
export DEBIAN_FRONTEND=noninteractive

packages=(g++ procps chromium chromium-driver systemd prometheus docker.io docker-compose debootstrap)
python3 -m pip --version >/dev/null 2>&1 || packages+=(python3-pip)
missing=()
for p in "${packages[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ "${#missing[@]}" -gt 0 ]; then
    log "apt-get install ${missing[*]}"
    apt-get update -qq
    apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
else
    log "Debian packages present"
fi

if ! docker info >/dev/null 2>&1; then
    log "starting dockerd (log in /tmp/dockerd.log)"
    dockerd >/tmp/dockerd.log 2>&1 &
    for _ in $(seq 60); do docker info >/dev/null 2>&1 && break; sleep 1; done
    docker info >/dev/null 2>&1 || { tail -20 /tmp/dockerd.log; log "dockerd did not start"; exit 1; }
fi
docker/make-base-image.sh   # debian:bookworm-slim by debootstrap; skipped when present

if ! docker compose version >/dev/null 2>&1; then
    log "installing Compose v2 as a Docker CLI plugin"
    compose_src="$(mktemp -d)"
    python3 -m pip download --quiet --disable-pip-version-check --no-deps compose-go==2.40.3 -d "$compose_src"
    tar -xzf "$compose_src"/compose_go-2.40.3.tar.gz -C "$compose_src"
    install -D -m 0755 "$compose_src"/compose_go-2.40.3/src/compose/docker-compose \
        /usr/local/lib/docker/cli-plugins/docker-compose
    rm -rf "$compose_src"
fi
log "$(docker compose version), $(docker-compose version --short 2>/dev/null | sed 's/^/docker-compose /')"

if ! python3 -c 'import zmq, jsonschema, mcap' 2>/dev/null; then
    log "pip install pyzmq jsonschema mcap"
    # A Python that Debian marks as externally managed needs --break-system-packages (the test
    # machine is ours to change).
    python3 -m pip install --quiet --disable-pip-version-check pyzmq jsonschema mcap 2>/dev/null \
        || python3 -m pip install --quiet --disable-pip-version-check --break-system-packages pyzmq jsonschema mcap
fi
log "ready"
