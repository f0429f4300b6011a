#!/usr/bin/env bash
# The systemd units for real: boot systemd (PID 1) in a container, install the built binaries, the units
# of deploy/systemd/ and the example configuration as deploy/OPERATIONS.md says, enable the simulated
# Biennale (trajectory, sim, three Granier replays, normaliser, is-up, ws-bridge, recorder) on the
# bus keys made by transhumus-keys.service, and check that every
# tree comes up with probe values, that logs reach the journal, that a SIGKILLed trajectory is
# restarted by Restart=always and the modules reconnect, and that stopping transhumus.target stops
# every unit. The container is removed on exit, success or not.
#
#   BIN_DIR=target/debug tests/deploy/systemd-run-test.sh
#
# Needs: a running docker daemon, the base image (RUNTIME_IMAGE, default debian:bookworm-slim, made by
# docker/make-base-image.sh) and a Debian mirror reachable from containers (systemd is installed into a
# test image, transhumus-systemd-test:<base id>, kept for the next run). The container gets CAP_SYS_ADMIN
# (systemd mounts its own /run and the units' private /tmp), nothing else.
# Exit: 0 pass, 1 fail, 69 docker, the base image or a binary is unavailable.
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -z "${SYSTEMD_TEST_INNER:-}" ]; then
    SYSTEMD_TEST_INNER=1 exec timeout --kill-after=20 "${SYSTEMD_TEST_TIMEOUT:-420}" "$0" "$@"
fi
BIN_DIR="${BIN_DIR:-target/debug}"
RUNTIME_IMAGE="${RUNTIME_IMAGE:-debian:bookworm-slim}"
t0=$(date +%s)
log() { printf '[systemd-test %4ss] %s\n' "$(( $(date +%s) - t0 ))" "$*"; }
fail() { log "FAIL: $*"; exit 1; }

command -v docker >/dev/null && docker info >/dev/null 2>&1 || { log "no docker daemon"; exit 69; }
base_id="$(docker image inspect --format '{{.Id}}' "$RUNTIME_IMAGE" 2>/dev/null | cut -c8-19)" \
    || { log "base image $RUNTIME_IMAGE missing (docker/make-base-image.sh)"; exit 69; }
BINS=(transhumus trajectory sim granier normaliser is-up ws-bridge tap send record)
for b in "${BINS[@]}"; do [ -x "$BIN_DIR/$b" ] || { log "$BIN_DIR/$b missing (build it first)"; exit 69; }; done

image="transhumus-systemd-test:$base_id"
if ! docker image inspect "$image" >/dev/null 2>&1; then
    log "making $image (systemd on $RUNTIME_IMAGE)"
    context="$(mktemp -d)"
    printf 'FROM %s\nRUN apt-get update && apt-get install -y --no-install-recommends systemd systemd-sysv \\\n    && rm -rf /var/lib/apt/lists/*\nCMD ["/lib/systemd/systemd"]\n' \
        "$RUNTIME_IMAGE" >"$context/Dockerfile"
    docker build -q -t "$image" "$context" >/dev/null || { rm -rf "$context"; log "cannot build $image"; exit 69; }
    rm -rf "$context"
fi

name="transhumus-systemd-test-$$"
work="$(mktemp -d /tmp/transhumus-systemd-test.XXXXXX)"
cleanup() {
    rc=$?
    trap - EXIT INT TERM
    if [ "$rc" -ne 0 ] && docker inspect "$name" >/dev/null 2>&1; then
        log "journal of the failed run (last 40 lines):"
        docker exec "$name" journalctl --no-pager -n 40 2>&1 | sed 's/^/    /' || true
    fi
    docker rm -f "$name" >/dev/null 2>&1 || true
    rm -rf "$work"
    log "$([ "$rc" -eq 0 ] && echo PASS || echo "exit $rc")"
    exit "$rc"
}
trap cleanup EXIT
trap 'exit 1' INT TERM

docker run -d --name "$name" --cap-add SYS_ADMIN --tmpfs /run --tmpfs /run/lock \
    -v /sys/fs/cgroup:/sys/fs/cgroup:ro "$image" >/dev/null || fail "cannot start systemd in a container"
on() { docker exec "$name" "$@"; }
for _ in $(seq 60); do
    state="$(on systemctl is-system-running 2>/dev/null || true)"
    case "$state" in running|degraded) break ;; esac
    sleep 0.5
done
case "$state" in running|degraded) ;; *) fail "systemd did not boot (state '$state')" ;; esac
log "systemd $(on systemctl --version | head -1 | cut -d' ' -f2) booted in $name ($state)"

# Install as deploy/OPERATIONS.md section 1 says (binaries stripped: debug builds are large).
mkdir -p "$work/bin"
for b in "${BINS[@]}"; do strip --strip-debug -o "$work/bin/$b" "$BIN_DIR/$b" 2>/dev/null || cp "$BIN_DIR/$b" "$work/bin/$b"; done
docker cp "$work/bin/." "$name:/usr/local/bin/"
on useradd --system --user-group --home-dir /var/lib/transhumus --shell /usr/sbin/nologin transhumus
on mkdir -p /etc/transhumus /opt/transhumus
docker cp data "$name:/opt/transhumus/data"
docker cp deploy "$name:/opt/transhumus/deploy"
on sh -c 'cp /opt/transhumus/deploy/systemd/* /etc/systemd/system/ && systemctl daemon-reload'
on cp /opt/transhumus/deploy/transhumus.env.example /etc/transhumus/transhumus.env
# A demo on one machine: the bus on loopback, 60x so that the trees move within the test.
on sed -i -e 's/^TRANSHUMUS_SPEED=.*/TRANSHUMUS_SPEED=60/' -e 's/^TRANSHUMUS_BIND=.*/TRANSHUMUS_BIND=127.0.0.1/' \
    /etc/transhumus/transhumus.env
for h in 2 3 4; do
    on sh -c "sed 's/^TRANSHUMUS_REPLAY_OFFSET=.*/TRANSHUMUS_REPLAY_OFFSET=$(( 8 + 48 * (h - 2) ))h/' \
        /opt/transhumus/deploy/granier.env.example > /etc/transhumus/granier-$h.env"
done
units="transhumus-keys transhumus-trajectory transhumus-sim transhumus-granier-replay@2 transhumus-granier-replay@3 transhumus-granier-replay@4 transhumus-normaliser transhumus-is-up transhumus-ws-bridge transhumus-recorder"
# shellcheck disable=SC2086
on systemctl enable --now $units transhumus.target >"$work/enable.log" 2>&1 || { cat "$work/enable.log"; fail "enable --now"; }
log "enabled: $units"

# The staff's tools on the authenticated bus: the viewer key made by transhumus-keys.service.
keys=/var/lib/transhumus/keys
tap_() { on env TRANSHUMUS_KEY=$keys/viewer.key TRANSHUMUS_SERVER_KEY=$keys/trajectory.pub timeout 5 tap "$@"; }
trees_up() {
    tap_ --json --count 1 --fields is_up,granier 2>/dev/null | python3 -c '
import json, sys
state = json.loads(sys.stdin.readline())
trees = {h: s for h, s in state.items() if h.isdigit()}
ok = sorted(trees) == ["2", "3", "4"] and all(s["is_up"] and s["granier"][0] > 0 for s in trees.values())
sys.exit(0 if ok else 1)' 2>/dev/null
}
for _ in $(seq 60); do trees_up && break; sleep 1; done
trees_up || fail "the trees did not all come up with probe values"
log "every tree is up with probe values (sim, replays, normaliser, is-up under systemd)"
for u in $units; do
    [ "$(on systemctl is-active "$u.service")" = active ] || fail "$u is not active"
done
on journalctl -u transhumus-trajectory.service --no-pager | grep 'trajectory running' >/dev/null \
    || fail "the trajectory's start-up line is not in the journal"
# Authenticated: without a key nothing is heard; the simulator's module key cannot lift a stop.
on test -s $keys/clients.toml || fail "transhumus-keys.service wrote no allowlist"
if on timeout 5 tap --count 1 >/dev/null 2>&1; then fail "a tap without a key received the state"; fi
on env TRANSHUMUS_KEY=$keys/sim.key TRANSHUMUS_SERVER_KEY=$keys/trajectory.pub send --host 2 --json '{"stop": false}' \
    >/dev/null 2>&1 || true
refused() { on journalctl -u transhumus-trajectory.service --no-pager | grep 'client `sim` (role module) may not set operator field `stop`' >/dev/null; }
for _ in $(seq 20); do refused && break; sleep 0.5; done
refused || fail "the trajectory did not refuse an operator field from the simulator's key"
log "bus authenticated with the keys made at install: a keyless tap hears nothing, a module key's stop is refused"
on sh -c 'test -s "$(ls /var/lib/transhumus/recordings/venice-*.mcap | head -1)"' 2>/dev/null \
    || fail "transhumus-recorder.service wrote no recording"
log "the black box records into /var/lib/transhumus/recordings"
healthz() {
    on bash -c 'exec 3<>/dev/tcp/127.0.0.1/8080 && printf "GET /healthz HTTP/1.0\r\n\r\n" >&3 && timeout 5 cat <&3' \
        2>/dev/null | grep '"bus":true' >/dev/null
}
for _ in $(seq 20); do healthz && break; sleep 0.5; done
healthz || fail "ws-bridge /healthz does not report the bus live"
log "logs in the journal, dashboard /healthz live"

n0="$(on systemctl show -p NRestarts --value transhumus-trajectory.service)"
on systemctl kill -s KILL transhumus-trajectory.service
for _ in $(seq 40); do
    n="$(on systemctl show -p NRestarts --value transhumus-trajectory.service)"
    [ "$n" = "$((n0 + 1))" ] && [ "$(on systemctl is-active transhumus-trajectory.service)" = active ] && break
    sleep 0.5
done
[ "$n" = "$((n0 + 1))" ] || fail "trajectory not restarted after SIGKILL (NRestarts $n0 -> $n)"
# The restarted trajectory restores is_up and the probes from its state file: prove the simulator
# reconnected by its fresh poses (last_seen_agv changing), and every tree up again.
seen() { tap_ --json --count 1 --fields last_seen_agv 2>/dev/null || true; }
fresh=""
for _ in $(seq 30); do
    a="$(seen)"; sleep 1; b="$(seen)"
    if [ -n "$a" ] && [ -n "$b" ] && [ "$a" != "$b" ] && trees_up; then fresh=1; break; fi
done
[ -n "$fresh" ] || fail "the simulator did not reconnect to the restarted trajectory"
log "SIGKILLed trajectory restarted by Restart=always (NRestarts $n0 -> $n); sim reconnected, trees up"

on systemctl stop transhumus.target
sleep 1
for u in $units; do
    s="$(on systemctl is-active "$u.service" || true)"
    [ "$s" = inactive ] || fail "$u is '$s' after stopping transhumus.target"
done
log "systemctl stop transhumus.target stopped every unit"
