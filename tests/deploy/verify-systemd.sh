#!/usr/bin/env bash
# Check every unit of deploy/systemd/ with `systemd-analyze verify` against a throw-away root that holds
# the binaries the units start (from BIN_DIR), the example environment files and this machine's
# systemd units: unknown keys, bad syntax, missing binaries, broken dependencies all fail. Instances of
# the template units are checked as @2. Needs systemd-analyze (Debian's `systemd` package), no running
# systemd. Exit: 0 clean, 1 a unit has a problem (printed), 69 systemd-analyze or a binary is missing.
#
#   BIN_DIR=target/debug tests/deploy/verify-systemd.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
BIN_DIR="${BIN_DIR:-target/debug}"
command -v systemd-analyze >/dev/null || { echo "verify-systemd: systemd-analyze not found (apt-get install systemd)" >&2; exit 69; }
root="$(mktemp -d /tmp/transhumus-systemd-root.XXXXXX)"
trap 'rm -rf "$root"' EXIT
mkdir -p "$root/etc/systemd/system" "$root/usr/local/bin" "$root/etc/transhumus" "$root/usr/lib/systemd"
cp -a /usr/lib/systemd/system "$root/usr/lib/systemd/"
cp deploy/systemd/* "$root/etc/systemd/system/"
cp deploy/transhumus.env.example "$root/etc/transhumus/transhumus.env"
for f in deploy/*.env.example; do
    name="$(basename "$f" .env.example)"
    [ "$name" = transhumus ] && continue
    cp "$f" "$root/etc/transhumus/$name-2.env"
done
units=()
for unit in deploy/systemd/*; do
    name="$(basename "$unit")"
    case "$name" in *@.service) name="${name%@.service}@2.service" ;; esac
    units+=("$name")
    for bin in $(sed -n 's|^ExecStart=/usr/local/bin/\([^ ]*\).*|\1|p' "$unit"); do
        [ -x "$BIN_DIR/$bin" ] || { echo "verify-systemd: $BIN_DIR/$bin is missing (build it first)" >&2; exit 69; }
        cp "$BIN_DIR/$bin" "$root/usr/local/bin/$bin"
    done
done
out="$(cd "$root/etc/systemd/system" && systemd-analyze verify --root="$root" "${units[@]}" 2>&1)" || true
if [ -n "$out" ]; then
    echo "$out" | sed "s|$root||g" >&2
    exit 1
fi
echo "verify-systemd: ${#units[@]} units clean: ${units[*]}"
