#!/usr/bin/env bash
# Make a Rust builder image locally from this machine's rustup toolchain, for machines with no image
# registry: it stands in for `rust:1-bookworm` so the Dockerfile's default path (build from source)
# can be run and tested offline from a registry.
#
#   docker/make-rust-image.sh [IMAGE] [BASE]     # default: transhumus-rust:local debian:bookworm-slim
#   docker build --build-arg RUST_IMAGE=transhumus-rust:local -t transhumus .
#
# Needs: a running docker daemon, BASE present (docker/make-base-image.sh makes debian:bookworm-slim),
# the host's toolchain (`rustup which cargo`, a Debian bookworm-compatible glibc), and a Debian mirror
# reachable from containers (g++ and make for libzmq, which zmq-sys builds). ~700 MB; 1-3 minutes.
# Skips the work if IMAGE already exists (FORCE=1 to remake it).
# Exit codes: 0 ok, 69 a tool, the daemon, the base image or the toolchain is unavailable.
set -euo pipefail
IMAGE="${1:-transhumus-rust:local}"
BASE="${2:-debian:bookworm-slim}"

command -v docker >/dev/null || { echo "make-rust-image: docker not found" >&2; exit 69; }
docker info >/dev/null 2>&1 || { echo "make-rust-image: the docker daemon is not reachable" >&2; exit 69; }
if [ "${FORCE:-0}" != 1 ] && docker image inspect "$IMAGE" >/dev/null 2>&1; then
    echo "make-rust-image: $IMAGE already exists (FORCE=1 to remake it)"; exit 0
fi
docker image inspect "$BASE" >/dev/null 2>&1 || {
    echo "make-rust-image: base image $BASE is missing (docker/make-base-image.sh makes it)" >&2; exit 69; }
cargo_bin="$(rustup which cargo 2>/dev/null || command -v cargo || true)"
[ -n "$cargo_bin" ] || { echo "make-rust-image: no Rust toolchain on this machine" >&2; exit 69; }
toolchain="$(cd "$(dirname "$cargo_bin")/.." && pwd)"
[ -x "$toolchain/bin/rustc" ] && [ -d "$toolchain/lib/rustlib" ] || {
    echo "make-rust-image: $toolchain does not look like a toolchain (bin/rustc, lib/rustlib)" >&2; exit 69; }

context="$(mktemp -d /tmp/transhumus-rust-image.XXXXXX)"
trap 'rm -rf "$context"' EXIT
# Only what compiling needs: the binaries and libraries, not the documentation (share/, ~800 MB).
mkdir -p "$context/rust"
cp -a "$toolchain/bin" "$toolchain/lib" "$context/rust/"
# The host's CA bundle, so cargo reaches crates.io from the builder behind the same TLS-inspecting
# proxy or private CA as this machine (CA_BUNDLE to use another file).
CA_BUNDLE="${CA_BUNDLE:-/etc/ssl/certs/ca-certificates.crt}"
if [ -f "$CA_BUNDLE" ]; then cp "$CA_BUNDLE" "$context/ca-certificates.crt"; else : >"$context/ca-certificates.crt"; fi
cat >"$context/Dockerfile" <<EOF
FROM $BASE
RUN apt-get update && apt-get install -y --no-install-recommends g++ make ca-certificates \\
    && rm -rf /var/lib/apt/lists/*
COPY rust/ /usr/local/rust/
COPY ca-certificates.crt /usr/local/share/transhumus-host-ca.crt
RUN if [ -s /usr/local/share/transhumus-host-ca.crt ]; then \
        cp /usr/local/share/transhumus-host-ca.crt /etc/ssl/certs/ca-certificates.crt; fi
ENV PATH=/usr/local/rust/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \\
    CARGO_HOME=/usr/local/cargo
RUN cargo --version && rustc --version
EOF
echo "make-rust-image: $IMAGE from $toolchain on $BASE"
docker build -q -t "$IMAGE" "$context" >/dev/null
echo "make-rust-image: $IMAGE ($(docker run --rm "$IMAGE" rustc --version))"
