#!/usr/bin/env bash
# Copy host-built binaries into docker/prebuilt/bin/ for `docker build --target runtime-prebuilt`
# (the CI / no-registry path: no Rust image is needed). Strips debug info (debug binaries are ~65 MB).
#
#   docker/stage-prebuilt.sh [PROFILE_DIR]     # default: target/release if complete, else target/debug
#
# Exits 69 if a binary is missing: build them first with
#   cargo build --bins -p transhumus-trajectory -p transhumus-sim -p transhumus-granier \
#     -p transhumus-normaliser -p transhumus-is-up -p transhumus-ws-bridge -p transhumus-tools \
#     -p transhumus-agv-driver -p transhumus-uwb -p transhumus-granier-serial -p transhumus-lemon-service \
#     -p transhumus-offroad-service -p transhumus-wind -p transhumus -p transhumus-recorder
set -euo pipefail
cd "$(dirname "$0")/.."
BINS=(trajectory sim granier normaliser is-up ws-bridge tap send agv-driver uwb granier-serial lemon-service
      offroad-service wind transhumus record replay metrics)
complete() { local b; for b in "${BINS[@]}"; do [ -x "$1/$b" ] || return 1; done; }
dir="${1:-}"
if [ -z "$dir" ]; then
    if complete target/release; then dir=target/release; else dir=target/debug; fi
fi
if ! complete "$dir"; then
    for b in "${BINS[@]}"; do [ -x "$dir/$b" ] || echo "stage-prebuilt: missing $dir/$b" >&2; done
    exit 69
fi
out=docker/prebuilt/bin
rm -rf "$out"; mkdir -p "$out"
for b in "${BINS[@]}"; do
    if command -v strip >/dev/null; then strip --strip-debug -o "$out/$b" "$dir/$b"; else cp "$dir/$b" "$out/$b"; fi
    chmod 0755 "$out/$b"
done
echo "stage-prebuilt: $(du -sh "$out" | cut -f1) from $dir into $out"
