#!/usr/bin/env bash
# Make the runtime base image locally, for machines with no image registry (CI):
# debootstrap a minimal Debian and `docker import` it under the name the Dockerfile expects.
#
#   sudo docker/make-base-image.sh [IMAGE] [SUITE]      # default: debian:bookworm-slim bookworm
#
# Needs: root (debootstrap chroots and creates device nodes), the `debootstrap` package, a running
# docker daemon, and network access to a Debian mirror (MIRROR, default http://deb.debian.org/debian;
# an apt proxy or a local mirror works too). Takes 1-3 minutes; the image is ~100 MB.
# Skips the work if IMAGE already exists (FORCE=1 to remake it).
# Exit codes: 0 ok, 69 a tool or the daemon is unavailable, 77 not root.
set -euo pipefail
IMAGE="${1:-debian:bookworm-slim}"
SUITE="${2:-bookworm}"
MIRROR="${MIRROR:-http://deb.debian.org/debian}"

if [ "$(id -u)" -ne 0 ]; then echo "make-base-image: must run as root" >&2; exit 77; fi
for tool in debootstrap docker tar; do
    command -v "$tool" >/dev/null || { echo "make-base-image: $tool not found (apt-get install debootstrap docker.io)" >&2; exit 69; }
done
docker info >/dev/null 2>&1 || { echo "make-base-image: the docker daemon is not reachable" >&2; exit 69; }
if [ "${FORCE:-0}" != 1 ] && docker image inspect "$IMAGE" >/dev/null 2>&1; then
    echo "make-base-image: $IMAGE already exists (FORCE=1 to remake it)"; exit 0
fi

rootfs="$(mktemp -d /tmp/transhumus-rootfs.XXXXXX)"
trap 'rm -rf "$rootfs"' EXIT
echo "make-base-image: debootstrap --variant=minbase $SUITE from $MIRROR"
debootstrap --variant=minbase "$SUITE" "$rootfs" "$MIRROR" >"$rootfs.log" 2>&1 || {
    tail -20 "$rootfs.log" >&2; rm -f "$rootfs.log"; exit 69; }
rm -f "$rootfs.log"
# Slim it like the official -slim images: no apt lists, caches, docs or man pages.
rm -rf "$rootfs"/var/lib/apt/lists/* "$rootfs"/var/cache/apt/*.bin "$rootfs"/var/cache/apt/archives/*.deb \
       "$rootfs"/usr/share/doc/* "$rootfs"/usr/share/man/* "$rootfs"/usr/share/info/* "$rootfs"/var/log/*.log
tar --numeric-owner -C "$rootfs" -c . | docker import \
    --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
    --change 'CMD ["bash"]' \
    --message "debootstrap --variant=minbase $SUITE ($MIRROR)" - "$IMAGE" >/dev/null
echo "make-base-image: $IMAGE ($(docker image inspect --format '{{.Size}}' "$IMAGE" | awk '{printf "%d MB", $1/1e6}'))"
