#!/usr/bin/env bash
# The test command (CI runs exactly this, through .ci/run):
#   1. installs what is missing (system packages with apt, the Python test peers) and checks the
#      Rust toolchain (tools/install-deps.sh);
#   2. fetches the crates of the lock file for this platform, naming any it cannot get;
#   3. checks the formatting (cargo fmt --check);
#   4. builds every binary (release);
#   5. runs clippy with warnings as errors;
#   6. runs every test of the workspace: unit tests, and end-to-end tests that start the real
#      stage processes over real iceoryx2 shared memory with real OpenCV detection. Every test
#      binary runs even after one fails (--no-fail-fast), so a red run names all of them;
#   7. ends with one line that counts the tests passed, failed and skipped (#[ignore]d) over
#      every test binary.
# Exit code 0 only when every step passed.
set -euo pipefail
cd "$(dirname "$0")/.."

say() { printf 'tests/run.sh: %s\n' "$*"; }
fail() {
    printf 'tests/run.sh: %s\n' "$*" >&2
    exit 1
}

tools/install-deps.sh
cargo fmt --version >/dev/null 2>&1 ||
    fail "cargo fmt is missing: install it with 'rustup component add rustfmt'"
cargo clippy --version >/dev/null 2>&1 ||
    fail "cargo clippy is missing: install it with 'rustup component add clippy'"

host=$(rustc -vV | sed -n 's/^host: //p')
say "fetching the crates for $host"
cargo fetch --locked --target "$host" ||
    fail "cargo could not get the crates named above: they come from the crate registry, so this step needs the network (or a CARGO_HOME that already holds them)"

say "checking the formatting (cargo fmt --all --check)"
cargo fmt --all --check || fail "the code is not formatted as rustfmt.toml says: run 'cargo fmt --all'"

say "building every binary (release)"
cargo build --release --locked --workspace --bins

say "clippy (warnings are errors)"
cargo clippy --release --locked --workspace --all-targets -- -D warnings

say "every test of the workspace"
mkdir -p target
log=target/test-run.log
set +e
cargo test --release --locked --workspace --no-fail-fast 2>&1 | tee "$log"
status=${PIPESTATUS[0]}
set -e

if [ "$status" -ne 0 ]; then
    say "FAILED (cargo test exit code $status): the failing test binaries are listed above" >&2
fi
# cargo prints one `test result:` line per test binary (doc tests included); the count is the
# last line.
awk '
    /^test result: / {
        binaries++
        for (i = 1; i <= NF; i++) {
            if ($(i + 1) ~ /^passed;?$/) passed += $i
            if ($(i + 1) ~ /^failed;?$/) failed += $i
            if ($(i + 1) ~ /^ignored;?$/) ignored += $i
        }
    }
    END {
        printf "tests/run.sh: %d test binaries ran; skipped counts the tests marked #[ignore]\n", binaries
        printf "tests: %d passed, %d failed, %d skipped\n", passed, failed, ignored
    }
' "$log"
exit "$status"
