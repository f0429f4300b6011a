#!/usr/bin/env bash
# Runs every fuzz target of tests/fuzz (libFuzzer through cargo-fuzz, stable toolchain, no sanitizer,
# debug assertions on) for a given time or number of executions each, one after the other, and prints
# one line per target: executions, speed, corpus size, and whether it crashed.
#
#   tests/fuzz/run-all.sh                      # 60 s per target
#   tests/fuzz/run-all.sh --time 10            # the CI smoke run
#   tests/fuzz/run-all.sh --runs 1000000       # a fixed number of executions per target
#   tests/fuzz/run-all.sh --time 300 uwb_toml ubisense_records    # some targets only
#
# The committed seeds (tests/fuzz/corpus/<target>) are read, never written: what the fuzzer finds
# goes to tests/fuzz/corpus-run/<target> (ignored by git, kept between runs). A crash or hang leaves
# its input in tests/fuzz/artifacts/<target>/ and makes the script exit 1 once all targets have run.
# Needs cargo-fuzz (installed here if missing) and a C++ compiler (libFuzzer is built from the
# libfuzzer-sys crate's sources).
set -euo pipefail
cd "$(dirname "$0")"
fuzz_dir="$(pwd)"
time_s=60
runs=-1
targets=()
while [ $# -gt 0 ]; do
    case "$1" in
        --time) time_s="$2"; shift 2 ;;
        --runs) runs="$2"; time_s=0; shift 2 ;;
        -h|--help) sed -n '2,16p' "$0"; exit 0 ;;
        *) targets+=("$1"); shift ;;
    esac
done
if ! cargo fuzz --version >/dev/null 2>&1; then
    cargo install cargo-fuzz --locked --version 0.13.2
fi
if [ ${#targets[@]} -eq 0 ]; then
    mapfile -t targets < <(cargo fuzz list --fuzz-dir "$fuzz_dir")
fi
cargo fuzz build -s none -a --fuzz-dir "$fuzz_dir"
failed=()
printf '%-22s %12s %10s %8s %s\n' target executions exec/s corpus result
for target in "${targets[@]}"; do
    mkdir -p "corpus-run/$target" "artifacts/$target"
    log="$(mktemp)"
    status=0
    # -timeout: one input taking over 10 s is a hang; -rss_limit_mb: over 2 GiB is a leak or a bomb.
    cargo fuzz run -s none -a --fuzz-dir "$fuzz_dir" "$target" \
        "corpus-run/$target" "corpus/$target" -- \
        -max_total_time="$time_s" -runs="$runs" -timeout=10 -rss_limit_mb=2048 \
        -artifact_prefix="artifacts/$target/" -print_final_stats=1 >"$log" 2>&1 || status=$?
    execs="$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)"
    speed="$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -1)"
    corpus="$(find "corpus-run/$target" -type f | wc -l)"
    if [ "$status" -eq 0 ]; then
        result=ok
    else
        result="FAILED (exit $status, see artifacts/$target/)"
        failed+=("$target")
        grep -E 'panicked|ERROR|SUMMARY|Test unit written' "$log" | head -5 >&2 || true
    fi
    printf '%-22s %12s %10s %8s %s\n' "$target" "${execs:-?}" "${speed:-?}" "$corpus" "$result"
    rm -f "$log"
done
echo "fuzz: $((${#targets[@]} - ${#failed[@]})) passed, ${#failed[@]} failed"
if [ ${#failed[@]} -gt 0 ]; then
    echo "crashed or hung: ${failed[*]}" >&2
    exit 1
fi
