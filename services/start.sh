#!/usr/bin/env bash
# Starts the ArUcoGlide pipeline: builds it where anything changed (installing the system
# packages first, tools/install-deps.sh), then runs glide-launch (tools/launch), which checks the
# command line and the workcell file, starts the simulated hardware with --sim, supervises the
# watchdog (which launches and supervises the stages) and the recorder, and writes the run's
# records at the end.
#
#   services/start.sh --sim                     the simulated workcell, until Ctrl-C
#   services/start.sh --sim --duration 20       ... stops by itself after 20 s, exit 0
#   services/start.sh --config FILE             another workcell file (e.g. a real webcam)
#   services/start.sh --status                  the health of a running pipeline
#   services/start.sh --help                    every option, the run folder, the exit codes
#
# Its own option: --no-build (do not install packages or build; use the binaries in
# target/release, or in GLIDE_BIN_DIR). --status and --help build only when glide-launch is not
# built yet. Every other argument is glide-launch's.
set -uo pipefail

root="$(cd "$(dirname "$0")/.." && pwd)"
bin_dir="${GLIDE_BIN_DIR:-$root/target/release}"
build=1
for arg in "$@"; do
    case "$arg" in
        --no-build) build=0 ;;
        --status|-h|--help|-V|--version) [[ -x "$bin_dir/glide-launch" ]] && build=0 ;;
    esac
done

if ((build)); then
    "$root/tools/install-deps.sh" || exit 1
    echo "start.sh: building the pipeline (release) where anything changed"
    (cd "$root" && cargo build --release --bins -q) || { echo "start.sh: build failed" >&2; exit 1; }
fi
[[ -x "$bin_dir/glide-launch" ]] || { echo "start.sh: $bin_dir/glide-launch is missing (build with cargo build --release)" >&2; exit 1; }
# The launcher takes over this process (same pid: a signal to start.sh reaches it).
exec "$bin_dir/glide-launch" --root "$root" --bin-dir "$bin_dir" "$@"
