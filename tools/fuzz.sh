#!/usr/bin/env bash
# Benchmark-style fuzzing run of the workcell's binary parsers (RTDE packets, wearable frames)
# with cargo-fuzz/libFuzzer: builds the targets in fuzz/, runs each for a bounded time, keeps the
# growing corpus in fuzz/corpus/<target> (gitignored; fuzz/seeds/<target> are the committed
# seeds), prints executions, exec/s, corpus entries and crashes per target, and exits non-zero
# if any target crashed. Not run by CI.
#
# Usage:  tools/fuzz.sh [target...]
#   FUZZ_SECONDS=120      seconds per target (libFuzzer -max_total_time)
#   FUZZ_SANITIZER=address  or none (faster, catches panics and property failures only)
#   FUZZ_JOBS=1           libFuzzer -jobs/-workers (1 = one core)
#   FUZZ_ARGS="..."       extra libFuzzer flags
#
# Only a stable toolchain is needed: cargo-fuzz passes nightly-only flags (-Zsanitizer,
# -Cpasses=sancov-module, ...), which RUSTC_BOOTSTRAP=1 lets a stable rustc accept. The stable
# toolchain ships the ASan runtime for x86_64-unknown-linux-gnu, so the address sanitizer works.
set -euo pipefail

CARGO_FUZZ_VERSION=0.13.2
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
FUZZ_DIR="$ROOT/fuzz"
SECONDS_PER_TARGET="${FUZZ_SECONDS:-120}"
SANITIZER="${FUZZ_SANITIZER:-address}"
JOBS="${FUZZ_JOBS:-1}"
ALL_TARGETS=(rtde_client_stream rtde_server_stream wearable_frames)
if [ "$#" -gt 0 ]; then TARGETS=("$@"); else TARGETS=("${ALL_TARGETS[@]}"); fi

export RUSTC_BOOTSTRAP=1

if ! cargo fuzz --version 2>/dev/null | grep -q "$CARGO_FUZZ_VERSION"; then
    echo "== installing cargo-fuzz $CARGO_FUZZ_VERSION"
    cargo install cargo-fuzz --version "$CARGO_FUZZ_VERSION" --locked
fi

# -a: debug assertions and overflow checks in the fuzzed crates.
FUZZ_FLAGS=(--fuzz-dir "$FUZZ_DIR" -a -s "$SANITIZER")
# Other sanitizers build with other RUSTFLAGS: give them their own target directory so that
# switching does not rebuild the address-sanitizer build from scratch.
if [ "$SANITIZER" != address ]; then FUZZ_FLAGS+=(--target-dir "$FUZZ_DIR/target/sanitizer-$SANITIZER"); fi

echo "== building fuzz targets (sanitizer: $SANITIZER)"
build_start=$(date +%s)
cargo fuzz build "${FUZZ_FLAGS[@]}" "${TARGETS[@]:0:1}" >/dev/null
for t in "${TARGETS[@]:1}"; do cargo fuzz build "${FUZZ_FLAGS[@]}" "$t" >/dev/null; done
echo "   built in $(( $(date +%s) - build_start )) s"

count_files() { find "$1" -maxdepth 1 -type f 2>/dev/null | wc -l; }
count_crashes() {
    find "$1" -maxdepth 1 -type f \( -name 'crash-*' -o -name 'oom-*' -o -name 'timeout-*' -o -name 'leak-*' \) 2>/dev/null | wc -l
}

failed=0
summary=()
for t in "${TARGETS[@]}"; do
    corpus="$FUZZ_DIR/corpus/$t"
    seeds="$FUZZ_DIR/seeds/$t"
    artifacts="$FUZZ_DIR/artifacts/$t"
    logdir="$FUZZ_DIR/logs/$t"
    mkdir -p "$corpus" "$artifacts" "$logdir"
    corpus_before=$(count_files "$corpus")
    crashes_before=$(count_crashes "$artifacts")
    log="$logdir/run.log"
    echo "== $t: ${SECONDS_PER_TARGET}s, corpus $corpus ($corpus_before entries), seeds $seeds"
    start=$(date +%s.%N)
    set +e
    # libFuzzer's -jobs mode writes the child's output to fuzz-<n>.log in the working directory
    # (and copies it to stderr at the end), so run from the log directory.
    (cd "$logdir" && cargo fuzz run "${FUZZ_FLAGS[@]}" "$t" "$corpus" "$seeds" -- \
        -max_total_time="$SECONDS_PER_TARGET" -jobs="$JOBS" -workers="$JOBS" \
        -print_final_stats=1 -timeout=10 -rss_limit_mb=2048 ${FUZZ_ARGS:-}) >"$log" 2>&1
    rc=$?
    set -e
    end=$(date +%s.%N)
    duration=$(awk -v a="$start" -v b="$end" 'BEGIN { printf "%.1f", b - a }')
    # run.log holds the job's output too (libFuzzer copies fuzz-<n>.log to stderr at the end).
    execs=$(grep -h 'stat::number_of_executed_units' "$log" 2>/dev/null | awk '{ s += $2 } END { print s + 0 }' || true)
    fuzz_secs=$(grep -h -o 'Done [0-9]* runs in [0-9]* second' "$log" 2>/dev/null | awk '{ s += $5 } END { print s + 0 }' || true)
    # libFuzzer's own run time when it got to the end, else the wall time (a crash stops early).
    if [ "$fuzz_secs" -gt 0 ]; then rate=$(( execs / fuzz_secs )); else
        rate=$(awk -v n="$execs" -v d="$duration" 'BEGIN { printf "%d", d > 0 ? n / d : 0 }'); fi
    corpus_after=$(count_files "$corpus")
    crashes=$(( $(count_crashes "$artifacts") - crashes_before ))
    if [ "$crashes" -gt 0 ] || [ "$rc" -ne 0 ]; then
        failed=1
        echo "!! $t: exit code $rc, $crashes new artifact(s) in $artifacts; log $log"
        grep -h -E '^(==[0-9]+==ERROR|thread .* panicked|SUMMARY|artifact_prefix|Test unit written)' "$log" | head -20 || true
        echo "   minimise with: RUSTC_BOOTSTRAP=1 cargo fuzz tmin ${FUZZ_FLAGS[*]} $t <artifact>"
    fi
    line=$(printf '%-20s execs %10s  fuzz %4ss (wall %6ss)  exec/s %7s  corpus %5s (+%s)  crashes %s  rc %s' \
        "$t" "$execs" "$fuzz_secs" "$duration" "$rate" "$corpus_after" "$(( corpus_after - corpus_before ))" "$crashes" "$rc")
    echo "   $line"
    summary+=("$line")
done

echo "== summary ($(nproc) cores, $(uname -m), sanitizer $SANITIZER, ${SECONDS_PER_TARGET}s per target, jobs $JOBS)"
printf '   %s\n' "${summary[@]}"
exit "$failed"
