#!/usr/bin/env bash
# The compose stack for real: build the image, bring the simulated Biennale up, wait for the dashboard,
# read the websocket until every tree moved, kill the trajectory's process (a crash, not a `docker stop`)
# and check that Docker restarts it, that every module reconnects (fresh values from sim, each Granier
# replay, the normaliser and is-up), that the maps were kept (`explored` not reset), then `down -v`.
#
#   tests/docker/stack-test.sh            # needs a running dockerd, python3, and the base image(s)
#
# Environment:
#   STACK               biennale (default: the above), offroad (docker/offroad.yml: the pianos of
#                       abattoirs-2014 roll, the room carries the wind and the planner's view, a killed
#                       trajectory is restarted and every module - sim, wind, offroad - reconnects) or
#                       lemon (docker/lemon.yml: a plan request pushed with `send` is answered by
#                       lemon-service over the bus and its plan file lands in the lemon-plans volume)
#   TRANSHUMUS_TARGET   runtime-prebuilt (default: host binaries staged by docker/stage-prebuilt.sh from
#                       PREBUILT_DIR, default target/release if complete else target/debug) or runtime
#                       (build from source in RUST_IMAGE)
#   RUNTIME_IMAGE       default debian:bookworm-slim; made with docker/make-base-image.sh when missing
#                       and we are root
#   STACK_TEST_TIMEOUT  bound of the whole test in seconds (default 600); COMPOSE: the compose command
#                       (default: `docker compose` when available, else `docker-compose`)
# Everything it makes (project transhumus-stacktest-PID: containers, network, volumes, image tag) is
# removed on exit, success or not. Exit: 0 pass, 1 fail, 69 docker/compose/python3 unavailable.
set -euo pipefail
cd "$(dirname "$0")/../.."

if [ -z "${STACK_TEST_INNER:-}" ]; then
    # Bound the whole run; the inner run's trap still cleans up on the TERM from timeout.
    STACK_TEST_INNER=1 exec timeout --kill-after=30 "${STACK_TEST_TIMEOUT:-600}" "$0" "$@"
fi

t0=$(date +%s)
log() { printf '[stack-test %4ss] %s\n' "$(( $(date +%s) - t0 ))" "$*"; }
fail() { log "FAIL: $*"; exit 1; }

command -v docker >/dev/null || { log "docker not found"; exit 69; }
command -v python3 >/dev/null || { log "python3 not found"; exit 69; }
docker info >/dev/null 2>&1 || { log "the docker daemon is not reachable"; exit 69; }
if [ -n "${COMPOSE:-}" ]; then read -r -a compose <<<"$COMPOSE"
elif docker compose version >/dev/null 2>&1; then compose=(docker compose)
elif command -v docker-compose >/dev/null; then compose=(docker-compose)
else log "neither 'docker compose' nor 'docker-compose' is installed"; exit 69; fi

export COMPOSE_PROJECT_NAME="transhumus-stacktest-$$"
export TRANSHUMUS_IMAGE="transhumus-stacktest:$$"
export TRANSHUMUS_TARGET="${TRANSHUMUS_TARGET:-runtime-prebuilt}"
export RUNTIME_IMAGE="${RUNTIME_IMAGE:-debian:bookworm-slim}"
# Fast enough that a tree moves within seconds and each replay pushes every 10 s (600 s log steps).
export TRANSHUMUS_SPEED="${TRANSHUMUS_SPEED:-60}"
TRANSHUMUS_DASHBOARD_PORT="$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')"
export TRANSHUMUS_DASHBOARD_PORT
export COMPOSE_HTTP_TIMEOUT=120 DOCKER_CLIENT_TIMEOUT=120
work="$(mktemp -d /tmp/transhumus-stacktest.XXXXXX)"
STACK="${STACK:-biennale}"
files=(-f docker-compose.yml)
case "$STACK" in
    biennale) ;;
    offroad) files+=(-f docker/offroad.yml) ;;
    lemon) files+=(-f docker/lemon.yml) ;;
    *) log "unknown STACK=$STACK (biennale, offroad or lemon)"; exit 2 ;;
esac
dc() { "${compose[@]}" "${files[@]}" "$@"; }

cleanup() {
    rc=$?
    trap - EXIT INT TERM
    if [ "$rc" -ne 0 ]; then
        log "logs of the failed run (last 30 lines per service):"
        dc logs --no-color --tail 30 2>&1 | sed 's/^/    /' || true
    fi
    dc down -v --remove-orphans --timeout 10 >/dev/null 2>&1 || true
    docker image rm -f "$TRANSHUMUS_IMAGE" >/dev/null 2>&1 || true
    left="$(docker ps -aq --filter "label=com.docker.compose.project=$COMPOSE_PROJECT_NAME")$(docker volume ls -q --filter "label=com.docker.compose.project=$COMPOSE_PROJECT_NAME")$(docker network ls -q --filter "label=com.docker.compose.project=$COMPOSE_PROJECT_NAME")"
    [ -z "$left" ] || { log "cleanup left resources of $COMPOSE_PROJECT_NAME: $left"; rc=1; }
    rm -rf "$work"
    log "$([ "$rc" -eq 0 ] && echo PASS || echo "exit $rc")"
    exit "$rc"
}
trap cleanup EXIT
trap 'exit 1' INT TERM

if ! docker image inspect "$RUNTIME_IMAGE" >/dev/null 2>&1; then
    if [ "$(id -u)" -eq 0 ] && command -v debootstrap >/dev/null; then
        log "making $RUNTIME_IMAGE with docker/make-base-image.sh"; docker/make-base-image.sh "$RUNTIME_IMAGE"
    else
        log "base image $RUNTIME_IMAGE missing (docker/make-base-image.sh, as root)"; exit 69
    fi
fi
if [ "$TRANSHUMUS_TARGET" = runtime-prebuilt ]; then
    docker/stage-prebuilt.sh ${PREBUILT_DIR:+"$PREBUILT_DIR"}
fi

log "build ($TRANSHUMUS_TARGET on $RUNTIME_IMAGE) with ${compose[*]}"
dc build >"$work/build.log" 2>&1 || { tail -30 "$work/build.log"; fail "build"; }
log "up (project $COMPOSE_PROJECT_NAME, dashboard on 127.0.0.1:$TRANSHUMUS_DASHBOARD_PORT, speed $TRANSHUMUS_SPEED)"
dc up -d >"$work/up.log" 2>&1 || { cat "$work/up.log"; fail "up"; }

services="trajectory sim granier-2 granier-3 granier-4 normaliser is-up ws-bridge recorder"
[ "$STACK" = offroad ] && services="trajectory sim wind offroad is-up ws-bridge"
[ "$STACK" = lemon ] && services="trajectory sim is-up ws-bridge lemon-service"
cid() { dc ps -q "$1"; }

log "waiting for the dashboard (/healthz with the bus live)"
for _ in $(seq 120); do
    if python3 - "$TRANSHUMUS_DASHBOARD_PORT" <<'PY' 2>/dev/null; then break; fi
import json, sys, urllib.request
h = json.load(urllib.request.urlopen(f"http://127.0.0.1:{sys.argv[1]}/healthz", timeout=2))
sys.exit(0 if h.get("ok") and h.get("bus") else 1)
PY
    sleep 1
done
curl_page="$(python3 -c "import urllib.request,sys; print(urllib.request.urlopen('http://127.0.0.1:$TRANSHUMUS_DASHBOARD_PORT/', timeout=5).status)" 2>/dev/null || true)"
[ "$curl_page" = 200 ] || fail "the dashboard page did not answer 200 (got '$curl_page')"
log "dashboard up: GET / 200, /healthz bus live"

ws="ws://127.0.0.1:$TRANSHUMUS_DASHBOARD_PORT/ws"
all_healthy() {
    # Every container's health check must pass (the first runs one interval, 15-30 s, after the start).
    for _ in $(seq 90); do
        unhealthy=""
        for s in $services; do
            h="$(docker inspect --format '{{.State.Health.Status}}' "$(cid "$s")")"
            [ "$h" = healthy ] || unhealthy="$unhealthy $s:$h"
        done
        [ -z "$unhealthy" ] && break
        sleep 1
    done
    [ -z "$unhealthy" ] || fail "health checks not passing:$unhealthy"
    log "every container is healthy"
}
kill_trajectory() {
    traj="$(cid trajectory)"
    restarts0="$(docker inspect --format '{{.RestartCount}}' "$traj")"
    pid="$(docker inspect --format '{{.State.Pid}}' "$traj")"
    log "killing the trajectory (SIGKILL to pid $pid, restart count $restarts0)"
    kill -KILL "$pid"
    for _ in $(seq 60); do
        restarts="$(docker inspect --format '{{.RestartCount}} {{.State.Running}}' "$traj")"
        [ "$restarts" = "$((restarts0 + 1)) true" ] && break
        sleep 0.5
    done
    [ "$restarts" = "$((restarts0 + 1)) true" ] || fail "trajectory not restarted (restart count, running: $restarts)"
}
others_never_restarted() {
    for s in $services; do
        [ "$s" = trajectory ] && continue
        n="$(docker inspect --format '{{.RestartCount}} {{.State.Running}}' "$(cid "$s")")"
        [ "$n" = "0 true" ] || fail "$s: restart count, running = $n (a module crashed instead of reconnecting)"
    done
    log "no other container restarted"
}
if [ "$STACK" = lemon ]; then
    all_healthy
    # A 6 m x 4 m room: obstacle points every 5 cm along its walls, the robot (host 10) at (1, 1).
    request="$(python3 -c '
import json
w, h, pts = 6.0, 4.0, []
for i in range(int(w / 0.05) + 1):
    pts += [[round(i * 0.05, 2), 0.0], [round(i * 0.05, 2), h]]
for i in range(1, int(h / 0.05)):
    pts += [[0.0, round(i * 0.05, 2)], [w, round(i * 0.05, 2)]]
print(json.dumps({"plan_request": {"id": 1, "points": pts, "start": [1.0, 1.0, 0.0]}}))')"
    dc exec -T lemon-service send --host 10 --json "$request" >/dev/null || fail "send the plan request"
    plan=""
    for _ in $(seq 120); do
        # The plan answer travels when it changes and every 5 s (proto's views): read 7 s of states,
        # tap keeps the last plan it saw in every line it prints.
        plan="$(dc exec -T lemon-service timeout 10 tap --host 10 --fields plan --json --every 1 --count 7 2>/dev/null \
            | tail -n 1 | python3 -c 'import json,sys; p=json.loads(sys.stdin.readline())["10"].get("plan") or {}; print(p.get("status", ""), p.get("metrics", {}).get("coverage", ""), p.get("file", ""))' 2>/dev/null || true)"
        case "$plan" in done*|error*) break ;; esac
        sleep 1
    done
    case "$plan" in done*) ;; *) fail "no plan answered (last: '$plan')" ;; esac
    read -r _ coverage file <<<"$plan"
    python3 -c "import sys; sys.exit(0 if float(sys.argv[1]) > 0.9 else 1)" "$coverage" || fail "coverage $coverage <= 0.9"
    dc exec -T lemon-service test -s "$file" || fail "plan file $file not in the lemon-plans volume"
    log "lemon-service answered the plan request over the bus: coverage $coverage, $file in the volume"
    others_never_restarted
    log "down -v"
    dc down -v --remove-orphans --timeout 10 >"$work/down.log" 2>&1 || { cat "$work/down.log"; fail "down"; }
    exit 0
fi
if [ "$STACK" = offroad ]; then
    python3 tests/docker/ws_watch.py "$ws" pianos 120 >"$work/before.json" || fail "the pianos did not all roll"
    log "every piano rolled, the room has the wind, the visitors and the planner's view"
    all_healthy
    kill_trajectory
    log "trajectory restarted by Docker (unless-stopped)"
    python3 tests/docker/ws_watch.py "$ws" pianos 120 >"$work/after.json" \
        || fail "the pianos did not roll again after the restart (sim, wind or offroad did not reconnect)"
    log "sim, wind and offroad reconnected: fresh poses, wind and wheel orders, every piano rolls again"
    others_never_restarted
    log "down -v"
    dc down -v --remove-orphans --timeout 10 >"$work/down.log" 2>&1 || { cat "$work/down.log"; fail "down"; }
    exit 0
fi
python3 tests/docker/ws_watch.py "$ws" moved 120 >"$work/before.json" || fail "not every tree moved"
log "every tree moved: $(python3 -c 'import json,sys; d=json.load(open(sys.argv[1]))["agvs"]; print(", ".join("%s: (%.2f, %.2f) explored %.4f" % (h, s["x"], s["y"], s["explored"]) for h,s in sorted(d.items())))' "$work/before.json")"

# Meanwhile the trees explore, so the baseline taken after the health checks is well above a fresh map's.
all_healthy
# The state file is rewritten every 10 s (--save-every): take the baseline, then wait past one save, so
# the file holds at least the explored fractions we compare with after the crash.
python3 tests/docker/ws_watch.py "$ws" moved 30 >"$work/before.json" || fail "states stopped"
sleep 11
docker exec "$(cid trajectory)" test -s /var/lib/transhumus/venice.json || fail "no state file in the volume"
kill_trajectory
# (grep without -q reads all of its input: with pipefail, -q's early exit would SIGPIPE `logs` and fail.)
restored() { dc logs --no-color trajectory 2>&1 | grep 'state restored' >/dev/null; }
for _ in $(seq 20); do restored && break; sleep 0.5; done
restored || fail "the restarted trajectory did not restore its state file"
log "trajectory restarted by Docker (unless-stopped)"

python3 tests/docker/ws_watch.py "$ws" fresh 120 "$work/before.json" >"$work/after.json" \
    || fail "modules did not all reconnect, or a map was lost"
log "sim, granier-2/3/4, normaliser reconnected (fresh values); explored kept: $(python3 -c 'import json,sys; a=json.load(open(sys.argv[1]))["agvs"]; b=json.load(open(sys.argv[2]))["agvs"]; print(", ".join("%s: %.4f -> %.4f" % (h, b[h]["explored"], a[h]["explored"]) for h in sorted(a)))' "$work/after.json" "$work/before.json")"

# is-up: its value is restored from the state file, so prove its pushes arrive by making it change:
# freeze the simulator (last_seen_agv stops) until every tree is down, then thaw it.
docker pause "$(cid sim)" >/dev/null
python3 tests/docker/ws_watch.py "$ws" down 30 >/dev/null || { docker unpause "$(cid sim)"; fail "is-up did not report the frozen trees down"; }
docker unpause "$(cid sim)" >/dev/null
python3 tests/docker/ws_watch.py "$ws" up 30 >/dev/null || fail "is-up did not report the trees up again"
log "is-up reconnected (trees down while sim was paused, up again after)"
for s in $services; do
    # The trajectory's own key is no client key: its container's tools use the viewer key.
    key=(); [ "$s" = trajectory ] && key=(--key /etc/transhumus-keys/viewer.key)
    docker exec "$(cid "$s")" timeout 8 tap "${key[@]}" --count 1 >/dev/null 2>&1 || fail "$s: the bus is not reachable from its container"
done
log "the bus is reachable from every container (tap --count 1 in each, each with its own key)"

# The bus is authenticated: without a key a container on the mesh network hears nothing, and a module's
# key cannot set an operator field (the trajectory refuses it and says who tried).
if docker exec "$(cid sim)" env -u TRANSHUMUS_KEY -u TRANSHUMUS_SERVER_KEY timeout 6 tap --count 1 >/dev/null 2>&1; then
    fail "a tap without a key received the state: the bus is not authenticated"
fi
docker exec "$(cid sim)" send --host 2 --json '{"boost": true}' >/dev/null 2>&1 || true
refused() { dc logs --no-color trajectory 2>&1 | grep 'client `sim` (role module) may not set operator field `boost`' >/dev/null; }
for _ in $(seq 20); do refused && break; sleep 0.5; done
refused || fail "the trajectory did not refuse an operator field from the simulator's module key"
log "authenticated bus: a keyless tap hears nothing, a module key's operator field is refused"

# The black box records by default: hourly files in the `recordings` volume, and an incident file for
# the trees that went down while the simulator was paused (written 10 s after the alert).
rec() { docker exec "$(cid recorder)" sh -c "$1" 2>/dev/null; }
rec 'test -s "$(ls /var/lib/transhumus/recordings/mesh-*.mcap | head -1)"' \
    || fail "the recorder wrote no recording into its volume"
for _ in $(seq 40); do rec 'ls /var/lib/transhumus/recordings/incidents/incident-*.mcap' >/dev/null && break; sleep 1; done
incident="$(rec 'ls /var/lib/transhumus/recordings/incidents/ | head -1')" || true
case "$incident" in incident-*.mcap) ;; *) fail "no incident file after the trees went down (got '$incident')" ;; esac
log "black box: recording in the volume, incident file $incident"
# The dashboard lists the recorder's incident files (the `recordings` volume, read-only in ws-bridge)
# and keeps its alert board in the `dashboard` volume (the trees that went down are on it).
listed=""
for _ in $(seq 20); do
    listed="$(python3 - "$TRANSHUMUS_DASHBOARD_PORT" "$incident" <<'PY' 2>/dev/null || true
import json, sys, urllib.request
r = json.load(urllib.request.urlopen(f"http://127.0.0.1:{sys.argv[1]}/api/incidents", timeout=5))
print("yes" if any(f["name"] == sys.argv[2] for f in r.get("files", [])) else r)
PY
)"
    [ "$listed" = yes ] && break
    sleep 1
done
[ "$listed" = yes ] || fail "the dashboard's /api/incidents does not list $incident (got: $listed)"
docker exec "$(cid ws-bridge)" sh -c 'grep -q "\"key\"" /var/lib/transhumus/dashboard/alerts.json' \
    || fail "the dashboard kept no alert board in its volume (/var/lib/transhumus/dashboard/alerts.json)"
if docker exec "$(cid ws-bridge)" sh -c 'touch /var/lib/transhumus/recordings/incidents/x' 2>/dev/null; then
    fail "the recordings volume is writable from ws-bridge (it must be read-only there)"
fi
log "dashboard: /api/incidents lists $incident, alert board in the dashboard volume, recordings read-only"

others_never_restarted

log "down -v"
dc down -v --remove-orphans --timeout 10 >"$work/down.log" 2>&1 || { cat "$work/down.log"; fail "down"; }
