#!/usr/bin/env bash
# Sets up this machine and runs every check and test of the project, in the order CI runs them:
#
#   tests/run.sh                 # setup (sudo when needed), then every step below
#   tests/run.sh --no-setup      # the steps only, on a machine already set up
#
# 1. tests/setup-machine.sh: the Debian packages, Docker engine, base image, Compose v2, pyzmq and
#    jsonschema the tests need (idempotent);
# 2. cargo fmt --check;
# 3. cargo clippy --workspace --all-targets -- -D warnings;
# 4. cargo doc --workspace --no-deps with warnings denied;
# 5. cargo test --workspace (unit tests beside the code, integration tests on real processes in tests/);
# 6. tests/fuzz/run-all.sh --time 5: every fuzz target built and run 5 s (installs cargo-fuzz if
#    missing).
# Each step's duration is printed at the end. Exit: the first failing step's code (later steps are not
# run), 0 when everything passed.
set -euo pipefail
cd "$(dirname "$0")/.."

setup=1
for arg in "$@"; do
    case "$arg" in
        --no-setup) setup="" ;;
        -h|--help) sed -n '2,17p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
        *) echo "run.sh: unknown argument '$arg' (--no-setup, --help)" >&2; exit 2 ;;
    esac
done

t0=$(date +%s)
durations=()
step() {
    local name="$1"; shift
    local start; start=$(date +%s)
    printf '\n=== %s: %s\n' "$name" "$*"
    local rc=0
    "$@" || rc=$?
    durations+=("$(printf '%-8s %5ss  %s' "$name" "$(( $(date +%s) - start ))" "$([ "$rc" -eq 0 ] && echo ok || echo "FAILED ($rc)")")")
    if [ "$rc" -ne 0 ]; then summary; exit "$rc"; fi
}
summary() {
    printf '\n=== durations (total %ss)\n' "$(( $(date +%s) - t0 ))"
    printf '  %s\n' "${durations[@]}"
}

[ -n "$setup" ] && step setup tests/setup-machine.sh
step fmt cargo fmt --all --check
step clippy cargo clippy --workspace --all-targets -- -D warnings
step doc env RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --quiet
step test cargo test --workspace
step fuzz tests/fuzz/run-all.sh --time 5
summary
