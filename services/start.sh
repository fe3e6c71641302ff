#!/usr/bin/env bash
# Starts the ArUcoGlide pipeline: camera -> detector -> supervisor -> control -> device-io
# (simulated UR10 and wearable).
#
#   services/start.sh --sim                     the simulated workcell, until Ctrl-C
#   services/start.sh --sim --duration 20       ... stops by itself after 20 s, exit 0
#   services/start.sh --config FILE             another workcell file (e.g. a real webcam)
#
# Options:
#   --sim              run the simulated workcell (config/workcell.toml unless --config)
#   --config FILE      the workcell configuration
#   --scenario NAME    scenario of the simulated workcell (a name in config/scenarios/ or a file)
#   --duration S       stop after S seconds and exit 0
#   --instance NAME    instance name (service names are rooted at it; default: the config's)
#   --run-dir DIR      where stage logs go (default: runs/<timestamp>/)
#   --no-build         do not install packages or build; use the binaries in target/release
#   --baseline DIR     the run folder of a no-person run: summary.json then gives the
#                      avoidance path (the extra TCP path per task cycle)
#
# Stage output goes to <run-dir>/<stage>.log; the run's records to <run-dir>/journal.jsonl (one
# line per safety-relevant event, CLOCK_MONOTONIC ns) and <run-dir>/summary.json; the console
# shows what runs and, at the end, a summary. Exit codes: 0 after --duration or Ctrl-C with every stage stopped cleanly; 1 when a
# stage failed or stopped by itself; 2 for bad arguments.
set -uo pipefail

root="$(cd "$(dirname "$0")/.." && pwd)"
sim=0
config=""
scenario=""
duration=""
instance=""
run_dir=""
build=1
baseline=""

die_usage() { echo "start.sh: $1" >&2; echo "usage: services/start.sh (--sim | --config FILE) [--scenario NAME] [--duration S] [--instance NAME] [--run-dir DIR] [--no-build]" >&2; exit 2; }

while (($#)); do
    case "$1" in
        --sim) sim=1 ;;
        --config) [[ $# -ge 2 ]] || die_usage "--config needs a file"; config="$2"; shift ;;
        --scenario) [[ $# -ge 2 ]] || die_usage "--scenario needs a name"; scenario="$2"; shift ;;
        --duration) [[ $# -ge 2 ]] || die_usage "--duration needs seconds"; duration="$2"; shift ;;
        --instance) [[ $# -ge 2 ]] || die_usage "--instance needs a name"; instance="$2"; shift ;;
        --run-dir) [[ $# -ge 2 ]] || die_usage "--run-dir needs a folder"; run_dir="$2"; shift ;;
        --no-build) build=0 ;;
        --baseline) [[ $# -ge 2 ]] || die_usage "--baseline needs a run folder"; baseline="$2"; shift ;;
        -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
        *) die_usage "unknown argument '$1'" ;;
    esac
    shift
done

[[ $sim -eq 1 || -n "$config" ]] || die_usage "say --sim for the simulated workcell, or --config FILE"
[[ -n "$config" ]] || config="$root/config/workcell.toml"
[[ -f "$config" ]] || die_usage "config file '$config' does not exist"
if [[ -n "$duration" ]] && ! [[ "$duration" =~ ^[0-9]+([.][0-9]+)?$ && "$duration" != "0" ]]; then
    die_usage "--duration '$duration' is not a positive number of seconds"
fi
if [[ $sim -eq 1 ]] && ! grep -Eq '^[[:space:]]*source[[:space:]]*=[[:space:]]*"sim"' "$config"; then
    die_usage "--sim needs a config whose camera.source is \"sim\"; '$config' is not one"
fi

bin_dir="${GLIDE_BIN_DIR:-$root/target/release}"
if [[ $build -eq 1 ]]; then
    "$root/tools/install-deps.sh" || exit 1
    echo "start.sh: building the pipeline (release) where anything changed"
    (cd "$root" && cargo build --release --bins -q) || { echo "start.sh: build failed" >&2; exit 1; }
fi
for b in glide-camera glide-detector glide-supervisor glide-control glide-device-io glide-report; do
    [[ -x "$bin_dir/$b" ]] || { echo "start.sh: stage binary $bin_dir/$b is missing or not executable (build with cargo build --release)" >&2; exit 1; }
done

[[ -n "$run_dir" ]] || run_dir="$root/runs/$(date +%Y%m%d-%H%M%S)"
mkdir -p "$run_dir" || { echo "start.sh: cannot create run folder $run_dir" >&2; exit 1; }

common=(--config "$config")
[[ -n "$instance" ]] && common+=(--instance "$instance")
camera_args=("${common[@]}")
[[ -n "$scenario" ]] && camera_args+=(--scenario "$scenario")

names=()
pids=()
start_stage() {
    local name="$1"; shift
    "$@" >"$run_dir/$name.log" 2>&1 &
    pids+=($!)
    names+=("$name")
    echo "start.sh: started $name (pid $!), log $run_dir/$name.log"
}

stopping=0
trap 'stopping=1' INT TERM

echo "start.sh: config $config${instance:+, instance $instance}${scenario:+, scenario $scenario}"
# Consumers first, so each is listening when its input starts; device-io holds the robot in
# freedrive until fresh commands arrive.
start_stage device-io "$bin_dir/glide-device-io" "${common[@]}" --journal "$run_dir/device-io.journal.jsonl"
start_stage supervisor "$bin_dir/glide-supervisor" "${common[@]}" --journal "$run_dir/supervisor.journal.jsonl"
start_stage control "$bin_dir/glide-control" "${common[@]}" --journal "$run_dir/control.journal.jsonl"
start_stage detector "$bin_dir/glide-detector" "${common[@]}" --journal "$run_dir/detector.journal.jsonl"
start_stage camera "$bin_dir/glide-camera" "${camera_args[@]}" --journal "$run_dir/camera.journal.jsonl"

start_s=$(date +%s.%N)
failed=""
while true; do
    sleep 0.2
    if ((stopping)); then
        echo "start.sh: stop requested"
        break
    fi
    for i in "${!pids[@]}"; do
        if ! kill -0 "${pids[$i]}" 2>/dev/null; then
            failed="${names[$i]}"
            break
        fi
    done
    if [[ -n "$failed" ]]; then
        echo "start.sh: stage $failed stopped by itself; stopping the pipeline" >&2
        break
    fi
    if [[ -n "$duration" ]] && awk -v s="$start_s" -v d="$duration" -v n="$(date +%s.%N)" 'BEGIN { exit !(n - s >= d) }'; then
        break
    fi
done

# Stop the controller first (device-io then holds the arm in freedrive: its commands go stale),
# then the camera, the detector, the supervisor, and device-io last, each with SIGTERM (clean
# exit, shared memory released); anything still alive after 5 s is killed.
status=0
for i in 2 4 3 1 0; do
    pid="${pids[$i]}"
    kill -TERM "$pid" 2>/dev/null
    for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    if kill -0 "$pid" 2>/dev/null; then
        echo "start.sh: ${names[$i]} did not stop within 5 s; killing it" >&2
        kill -KILL "$pid" 2>/dev/null
        status=1
    fi
    wait "$pid"
    rc=$?
    if [[ $rc -ne 0 ]]; then
        echo "start.sh: ${names[$i]} exited with code $rc; see $run_dir/${names[$i]}.log" >&2
        tail -n 3 "$run_dir/${names[$i]}.log" | sed 's/^/    /' >&2
        status=1
    fi
done
[[ -n "$failed" ]] && status=1

# The run's records: journal.jsonl (every stage's events in time order) and summary.json.
"$bin_dir/glide-report" --run-dir "$run_dir" ${baseline:+--baseline "$baseline"} || status=1

elapsed=$(awk -v s="$start_s" -v n="$(date +%s.%N)" 'BEGIN { printf "%.1f", n - s }')
cam=$(grep -h "summary" "$run_dir/camera.log" 2>/dev/null | tail -n 1)
det=$(grep -h "summary" "$run_dir/detector.log" 2>/dev/null | tail -n 1)
field() { sed -n "s/.*$1=\([0-9.]*\).*/\1/p" <<<"$2"; }
frames=$(field frames "$cam"); rate=$(field rate_hz "$cam")
observed=$(field frames "$det"); visible=$(field visible "$det"); dropped=$(field dropped "$det")
echo "start.sh: summary after ${elapsed} s (logs, journal.jsonl and summary.json in $run_dir)"
echo "  camera:   ${frames:-?} frames captured at ${rate:-?} Hz"
if [[ -n "$observed" && -n "$visible" && "$observed" -gt 0 ]]; then
    pct=$(awk -v v="$visible" -v o="$observed" 'BEGIN { printf "%.1f", 100 * v / o }')
    echo "  detector: ${observed} frames observed, marker found in ${visible} (${pct}%), ${dropped:-0} skipped or rejected"
else
    echo "  detector: ${observed:-?} frames observed, marker found in ${visible:-?}"
fi
exit $status
