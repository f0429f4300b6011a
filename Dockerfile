# transhumus: one image holding every binary of the mesh, web/ and the shipped sap-flow data.
# Each compose service runs one binary from it (see docker-compose.yml).
#
#   docker build -t transhumus .                         # default: builds the workspace from source
#   docker build --target runtime-prebuilt -t transhumus .   # copies host-built binaries from
#                                                        # docker/prebuilt/bin/ (docker/stage-prebuilt.sh)
#
# Base images are build arguments, so a machine without a registry can use local ones
# (docker/make-base-image.sh makes RUNTIME_IMAGE with debootstrap):
#   RUST_IMAGE     builder with cargo >= 1.87 and a C++ compiler (libzmq is built by zmq-sys);
#                  without a registry, docker/make-rust-image.sh makes one from the host's toolchain
#   RUNTIME_IMAGE  a Debian bookworm (glibc + libstdc++ are all the binaries need)
#
# Stage order matters for the legacy builder (docker-compose 1.29, DOCKER_BUILDKIT=0), which builds
# every stage up to the target: runtime-prebuilt comes before the Rust builder so that the CI path never
# needs RUST_IMAGE, and the default (last) stage is the one users run.
ARG RUST_IMAGE=rust:1-bookworm
ARG RUNTIME_IMAGE=debian:bookworm-slim

# ---- common runtime layer -------------------------------------------------------------------------
FROM ${RUNTIME_IMAGE} AS runtime-base
# Non-root user; dialout for granier-serial's /dev/ttyUSB*. The state, plan, recording, dashboard
# (alert board), probe-log and key directories are created here so that named volumes mounted on them
# start owned by the user.
RUN set -eu; \
    (getent group dialout >/dev/null || groupadd --system dialout); \
    useradd --system --uid 10001 --user-group --groups dialout \
        --home-dir /var/lib/transhumus --shell /usr/sbin/nologin transhumus; \
    mkdir -p /var/lib/transhumus/plans /var/lib/transhumus/recordings /var/lib/transhumus/dashboard \
        /var/log/transhumus /etc/transhumus /usr/share/transhumus /etc/transhumus-keys; \
    chown transhumus:transhumus /var/lib/transhumus /var/lib/transhumus/plans \
        /var/lib/transhumus/recordings /var/lib/transhumus/dashboard /var/log/transhumus \
        /etc/transhumus-keys; \
    chmod 0700 /etc/transhumus-keys
COPY web/ /usr/share/transhumus/web/
COPY data/ /usr/share/transhumus/data/
ENV TRANSHUMUS_SITE=venice-2015 \
    TRANSHUMUS_MAIN=trajectory \
    RUST_LOG=info
WORKDIR /var/lib/transhumus
USER transhumus
# Bus (trajectory), dashboard (ws-bridge), Ubisense feed (uwb).
EXPOSE 1337 1338 8080 1336

# ---- CI / offline path: binaries built on the host ------------------------------------------------
# docker/stage-prebuilt.sh copies (and strips) target/{debug,release}/<bin> into docker/prebuilt/bin/.
# That directory is empty in a clone (only a README), so this stage is harmless when the legacy
# builder runs it on the way to the default target.
FROM runtime-base AS runtime-prebuilt
COPY docker/prebuilt/ /usr/local/lib/transhumus-prebuilt/
USER root
RUN set -eu; \
    if [ -d /usr/local/lib/transhumus-prebuilt/bin ]; then \
        cp -a /usr/local/lib/transhumus-prebuilt/bin/. /usr/local/bin/; \
    fi; \
    rm -rf /usr/local/lib/transhumus-prebuilt
USER transhumus

# ---- default path: build from source --------------------------------------------------------------
FROM ${RUST_IMAGE} AS builder
# g++ for libzmq (vendored by zmq-sys); the official rust images have it, this is for other builders.
RUN if ! command -v g++ >/dev/null; then \
        apt-get update && apt-get install -y --no-install-recommends g++ make && rm -rf /var/lib/apt/lists/*; \
    fi
WORKDIR /src
COPY . .
ARG CARGO_PROFILE=release
RUN set -eu; \
    cargo build --locked --profile "${CARGO_PROFILE}" --bins \
        -p transhumus-trajectory -p transhumus-sim -p transhumus-granier -p transhumus-normaliser \
        -p transhumus-is-up -p transhumus-ws-bridge -p transhumus-tools -p transhumus-agv-driver \
        -p transhumus-uwb -p transhumus-granier-serial -p transhumus-lemon-service \
        -p transhumus-offroad-service -p transhumus-wind -p transhumus -p transhumus-recorder; \
    dir="target/${CARGO_PROFILE}"; \
    if [ "${CARGO_PROFILE}" = dev ]; then dir=target/debug; fi; \
    mkdir -p /out; \
    for b in trajectory sim granier normaliser is-up ws-bridge tap send agv-driver uwb granier-serial \
             lemon-service offroad-service wind transhumus record replay metrics; do \
        install -m 0755 "$dir/$b" /out/; \
    done

FROM runtime-base AS runtime
COPY --from=builder /out/ /usr/local/bin/
