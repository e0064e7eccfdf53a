#!/usr/bin/env bash
# Runs every fuzz target for SECONDS seconds each (default 30) with libFuzzer through
# cargo-fuzz, on the stable toolchain (-s none: coverage-guided, no sanitizer), starting from
# the seed corpus in fuzz/corpus/<target> (new inputs go to a scratch directory, the
# committed corpus is not changed). Runs every target, then fails (exit 1) if any crashed,
# panicked, broke the memory limits or timed out; the input that broke it is left in
# fuzz/artifacts/<target>/. Prints the executions of every target.
#
#   fuzz/run-bounded.sh 30              # CI: about 2 minutes of fuzzing plus the build
#   fuzz/run-bounded.sh 3600 rob_parse  # by hand: one target for an hour
#
# Installs cargo-fuzz (about 2 minutes on 2 cores) if it is missing.
set -euo pipefail

secs="${1:-30}"
shift || true
cd "$(dirname "$0")"

if ! cargo fuzz --version >/dev/null 2>&1; then
    echo "== installing cargo-fuzz"
    cargo install cargo-fuzz --locked
fi

if [[ $# -gt 0 ]]; then
    targets=("$@")
else
    targets=(rob_parse rob_fast_parse ethernet_config plan_file capture_file state_file)
fi

# Per-target input size limits: a datagram is at most 64 KiB; files are kept small enough
# for libFuzzer to explore.
max_len() {
    case "$1" in
        rob_parse | rob_fast_parse) echo 65536 ;;
        ethernet_config) echo 16384 ;;
        plan_file) echo 16384 ;;
        capture_file) echo 16384 ;;
        state_file) echo 1024 ;;
        *) echo 4096 ;;
    esac
}

echo "== building the fuzz targets (release, -s none)"
for t in "${targets[@]}"; do
    if ! cargo fuzz build -s none "$t" >"${TMPDIR:-/tmp}/fuzz-build-$$.log" 2>&1; then
        tail -n 40 "${TMPDIR:-/tmp}/fuzz-build-$$.log"
        echo "fuzz build of $t failed"
        exit 1
    fi
done
rm -f "${TMPDIR:-/tmp}/fuzz-build-$$.log"

scratch="$(mktemp -d)"
trap 'rm -rf "$scratch"' EXIT
summary=""
failed=()
for t in "${targets[@]}"; do
    mkdir -p "$scratch/$t" "artifacts/$t"
    echo "== fuzzing $t for ${secs}s"
    log="$scratch/$t.log"
    dict=()
    if [[ "$t" == rob_parse || "$t" == rob_fast_parse || "$t" == ethernet_config ]]; then
        dict=(-dict=rsi.dict)
    fi
    set +e
    cargo fuzz run -s none "$t" "$scratch/$t" "corpus/$t" -- \
        -max_total_time="$secs" -max_len="$(max_len "$t")" \
        -rss_limit_mb=2048 -malloc_limit_mb=256 -timeout=10 \
        -print_final_stats=1 "${dict[@]}" >"$log" 2>&1
    rc=$?
    set -e
    execs="$(grep -m1 -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || true)"
    cov="$(grep -o 'cov: [0-9]*' "$log" | tail -n 1 || true)"
    if [[ $rc -ne 0 ]]; then
        echo "!! $t failed (exit $rc):"
        grep -m1 -B2 -A6 "panicked at\|ERROR: libFuzzer" "$log" | cut -c1-300 || tail -n 20 "$log"
        echo "the input is in fuzz/artifacts/$t/; reproduce: cargo fuzz run -s none $t fuzz/artifacts/$t/<file>"
        failed+=("$t")
        summary+="$t: FAILED after ${execs:-?} executions"$'\n'
        continue
    fi
    summary+="$t: ${execs:-?} executions in ${secs}s, ${cov:-cov ?}, corpus $(ls "$scratch/$t" | wc -l) new + $(ls "corpus/$t" | wc -l) seeds"$'\n'
done
echo "== fuzz summary"
printf '%s' "$summary"
if [[ ${#failed[@]} -gt 0 ]]; then
    echo "fuzzing failed: ${failed[*]}"
    exit 1
fi
