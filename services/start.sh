#!/usr/bin/env bash
# Starts the ArUcoGlide pipeline: the watchdog, which launches camera -> detector -> supervisor
# -> control -> device-io (UR10 over RTDE, wearable over serial), forces FDCM on any stage's
# fault and restarts crashed or hung stages while the rest run on. With --sim, the UR controller
# simulator (glide-ur-sim) and the wearable simulator (glide-wearable-sim, on a pty) stand in
# for the hardware, driven through the same drivers.
#
#   services/start.sh --sim                     the simulated workcell, until Ctrl-C
#   services/start.sh --sim --duration 20       ... stops by itself after 20 s, exit 0
#   services/start.sh --config FILE             another workcell file (e.g. a real webcam)
#   services/start.sh --status                  the health of a running pipeline
#
# Options:
#   --sim              run the simulated workcell (config/workcell.toml unless --config; its
#                      camera.source "sim", or "file" for a video of it, e.g. one written by
#                      glide-camera --render-frames)
#   --config FILE      the workcell configuration
#   --scenario NAME    scenario of the simulated workcell (a name in config/scenarios/ or a file)
#   --duration S       stop after S seconds and exit 0
#   --instance NAME    instance name (service names are rooted at it; default: the config's)
#   --run-dir DIR      where stage logs go (default: runs/<timestamp>/)
#   --record           record every service and the journal into <run-dir>/run.mcap
#                      (glide-record, read-only; play it back with glide-replay)
#   --live             serve the run live to Foxglove over its WebSocket protocol on
#                      127.0.0.1:8765 (read-only: no client can publish or call anything);
#                      the same channels as a recording (glide-record --live-port)
#   --live-port PORT   ... on another port (refused before the pipeline starts if in use)
#   --frames SPEC      with --record or --live: camera frames too, "all" or "every:N" (JPEG,
#                      the detected marker drawn; default none)
#   --plots            with --record: draw the run's figures into <run-dir>/plots/ at the end
#                      (glide-report --plots; with --baseline, its recorded TCP path beside)
#   --no-build         do not install packages or build; use the binaries in target/release
#   --baseline DIR     the run folder of a no-person run: summary.json then gives the
#                      avoidance path (the extra TCP path per task cycle)
#   --status           print the robot link, the wearable link, the safety mode and FDCM
#                      reasons, and each stage's state, pid, restarts, heartbeat age and
#                      deadline misses of the running pipeline (--instance / --config say which), exit
#
# Stage output goes to <run-dir>/<stage>.log; the console shows one line per watchdog event
# (also in <run-dir>/watchdog.log); the run's records go to <run-dir>/journal.jsonl (one line
# per safety-relevant event, CLOCK_MONOTONIC ns) and <run-dir>/summary.json. If the watchdog
# itself dies, the stages run on (device-io holds the arm in FDCM) and it is restarted with
# back-off; the new one adopts them. Ctrl-C or SIGTERM: FDCM first, then every stage stops,
# device-io last. Exit codes: 0 after --duration or Ctrl-C with every stage stopped cleanly;
# 1 when something failed; 2 for bad arguments or config.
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
status_only=0
record=0
plots=0
live=0
live_port=8765
frames="none"

die_usage() { echo "start.sh: $1" >&2; echo "usage: services/start.sh (--sim | --config FILE | --status) [--scenario NAME] [--duration S] [--instance NAME] [--run-dir DIR] [--record [--plots]] [--live [--live-port PORT]] [--frames SPEC] [--no-build] [--baseline DIR]" >&2; exit 2; }

while (($#)); do
    case "$1" in
        --sim) sim=1 ;;
        --config) [[ $# -ge 2 ]] || die_usage "--config needs a file"; config="$2"; shift ;;
        --scenario) [[ $# -ge 2 ]] || die_usage "--scenario needs a name"; scenario="$2"; shift ;;
        --duration) [[ $# -ge 2 ]] || die_usage "--duration needs seconds"; duration="$2"; shift ;;
        --instance) [[ $# -ge 2 ]] || die_usage "--instance needs a name"; instance="$2"; shift ;;
        --run-dir) [[ $# -ge 2 ]] || die_usage "--run-dir needs a folder"; run_dir="$2"; shift ;;
        --no-build) build=0 ;;
        --record) record=1 ;;
        --plots) plots=1 ;;
        --live) live=1 ;;
        --frames) [[ $# -ge 2 ]] || die_usage "--frames needs none, all or every:N"; frames="$2"; shift ;;
        --live-port) [[ $# -ge 2 ]] || die_usage "--live-port needs a port"; live_port="$2"; live=1; shift ;;
        --baseline) [[ $# -ge 2 ]] || die_usage "--baseline needs a run folder"; baseline="$2"; shift ;;
        --status) status_only=1 ;;
        -h|--help) awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"; exit 0 ;;
        *) die_usage "unknown argument '$1'" ;;
    esac
    shift
done

((plots && !record)) && die_usage "--plots draws from the run's recording: add --record"
[[ "$frames" == none || "$frames" == all || "$frames" =~ ^every:[1-9][0-9]*$ ]] || die_usage "--frames '$frames': expected none, all or every:N"
[[ "$frames" == none ]] || ((record || live)) || die_usage "--frames goes into a recording or the live view: add --record or --live"
if ((live)); then
    [[ "$live_port" =~ ^[0-9]+$ ]] && ((live_port >= 1 && live_port <= 65535)) || die_usage "--live-port '$live_port': expected a TCP port, 1 to 65535"
    # Said now, not after the pipeline is up: another live view (or anything) on the port.
    if (exec 3<>"/dev/tcp/127.0.0.1/$live_port") 2>/dev/null; then
        echo "start.sh: --live: port $live_port on 127.0.0.1 is in use (another live view?); choose one with --live-port" >&2
        exit 2
    fi
fi
bin_dir="${GLIDE_BIN_DIR:-$root/target/release}"
if ((status_only)); then
    [[ -x "$bin_dir/glide-watchdog" ]] || { echo "start.sh: $bin_dir/glide-watchdog is missing (build with cargo build --release)" >&2; exit 1; }
    args=(--config "${config:-$root/config/workcell.toml}")
    [[ -n "$instance" ]] && args+=(--instance "$instance")
    exec "$bin_dir/glide-watchdog" "${args[@]}" status
fi

[[ $sim -eq 1 || -n "$config" ]] || die_usage "say --sim for the simulated workcell, or --config FILE"
[[ -n "$config" ]] || config="$root/config/workcell.toml"
[[ -f "$config" ]] || die_usage "config file '$config' does not exist"
if [[ -n "$duration" ]] && ! [[ "$duration" =~ ^[0-9]+([.][0-9]+)?$ && "$duration" != "0" ]]; then
    die_usage "--duration '$duration' is not a positive number of seconds"
fi
# The simulated hardware goes with the simulated workcell's frames: rendered live ("sim") or
# played from a recording or a pre-rendered video of it ("file"); never with a real webcam.
if [[ $sim -eq 1 ]] && ! grep -Eq '^[[:space:]]*source[[:space:]]*=[[:space:]]*"(sim|file)"' "$config"; then
    die_usage "--sim needs a config whose camera.source is \"sim\" or \"file\" (a video of the simulated workcell); '$config' is not one"
fi

if [[ $build -eq 1 ]]; then
    "$root/tools/install-deps.sh" || exit 1
    echo "start.sh: building the pipeline (release) where anything changed"
    (cd "$root" && cargo build --release --bins -q) || { echo "start.sh: build failed" >&2; exit 1; }
fi
needed=(glide-watchdog glide-report)
((record || live)) && needed+=(glide-record)
for b in "${needed[@]}"; do
    [[ -x "$bin_dir/$b" ]] || { echo "start.sh: $bin_dir/$b is missing or not executable (build with cargo build --release)" >&2; exit 1; }
done

bin_dir="$(cd "$bin_dir" && pwd -P)"

[[ -n "$run_dir" ]] || run_dir="$root/runs/$(date +%Y%m%d-%H%M%S)"
mkdir -p "$run_dir" || { echo "start.sh: cannot create run folder $run_dir" >&2; exit 1; }
run_dir="$(cd "$run_dir" && pwd)"
# Every journal line of the run names it (the run folder's name), and so does a recording.
export GLIDE_RUN_ID="$(basename "$run_dir")"

watchdog_args=(--config "$config" --run-dir "$run_dir" --bin-dir "$bin_dir" --journal "$run_dir/watchdog.journal.jsonl" --exit-with-parent)
[[ -n "$instance" ]] && watchdog_args+=(--instance "$instance")
[[ -n "$scenario" ]] && watchdog_args+=(--scenario "$scenario")

wd_pid=""
stopping=0
on_signal() {
    stopping=1
    [[ -n "$wd_pid" ]] && kill -TERM "$wd_pid" 2>/dev/null
}
# SIGHUP too: a lost terminal must stop the pipeline in order, not orphan it.
trap on_signal INT TERM HUP

# The simulated workcell's hardware: a UR controller simulator (RTDE, program upload) and the
# wearable on a pseudo-terminal, each only when the config drives that device through its real
# driver. They stand where the robot and the wearable stand: outside the pipeline, started
# before it and stopped after it (the robot is in FDCM by then); they die with start.sh
# (setpriv --pdeathsig), so a killed start.sh leaves none behind.
sim_pids=()
# They run at a SCHED_FIFO priority (glide_watchdog::SIMULATOR_REALTIME_PRIORITY says why and
# which). Refused (no root, CAP_SYS_NICE or RLIMIT_RTPRIO): the normal scheduler, said once.
sim_sched=()
if [[ $sim -eq 1 ]]; then
    SIM_REALTIME_PRIORITY=$("$bin_dir/glide-watchdog" sim-priority) || exit 1
    if chrt -f "$SIM_REALTIME_PRIORITY" true 2>/dev/null; then
        sim_sched=(chrt -f "$SIM_REALTIME_PRIORITY")
    else
        echo "start.sh: SCHED_FIFO refused; the simulators run on the normal scheduler (a busy machine can starve them)" >&2
    fi
fi
stop_sims() {
    local pid
    for pid in "${sim_pids[@]}"; do kill -TERM "$pid" 2>/dev/null; done
    for pid in "${sim_pids[@]}"; do
        for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
        kill -KILL "$pid" 2>/dev/null
        wait "$pid" 2>/dev/null
    done
    sim_pids=()
    rm -f "$run_dir/pids/ur-sim.pid" "$run_dir/pids/wearable-sim.pid"
}
# Waits up to 10 s for $1 to exist while process $2 runs.
wait_for_file() {
    for _ in $(seq 100); do
        [[ -e "$1" ]] && return 0
        kill -0 "$2" 2>/dev/null || return 1
        sleep 0.1
    done
    return 1
}
if [[ $sim -eq 1 ]]; then
    sim_args_of() { "$bin_dir/glide-watchdog" --config "$config" ${instance:+--instance "$instance"} sim-args "$1"; }
    ur_args=$(sim_args_of robot) || exit 2
    if [[ -n "$ur_args" ]]; then
        [[ -x "$bin_dir/glide-ur-sim" ]] || { echo "start.sh: $bin_dir/glide-ur-sim is missing (build with cargo build --release)" >&2; exit 1; }
        mapfile -t ur_list <<<"$ur_args"
        rm -f "$run_dir/ur-sim.ports"
        # GLIDE_UR_SIM_ARGS: extra simulator arguments for tests (e.g. --stream-divisor 10,
        # a controller streaming at a tenth of its rate).
        read -r -a ur_extra <<<"${GLIDE_UR_SIM_ARGS:-}"
        "${sim_sched[@]}" setpriv --pdeathsig TERM -- "$bin_dir/glide-ur-sim" "${ur_list[@]}" "${ur_extra[@]}" --rtde-port 0 --script-port 0 --dashboard-port 0 --ports-file "$run_dir/ur-sim.ports" >"$run_dir/ur-sim.log" 2>&1 &
        sim_pids+=($!)
        mkdir -p "$run_dir/pids" && echo "$!" >"$run_dir/pids/ur-sim.pid"
        wait_for_file "$run_dir/ur-sim.ports" "$!" || { echo "start.sh: the UR controller simulator did not come up; see $run_dir/ur-sim.log" >&2; stop_sims; exit 1; }
        watchdog_args+=(--ur-ports-file "$run_dir/ur-sim.ports")
        echo "start.sh: UR controller simulator on $(tr '\n' ' ' <"$run_dir/ur-sim.ports")(log $run_dir/ur-sim.log)"
    fi
    wear_args=$(sim_args_of wearable) || { stop_sims; exit 2; }
    if [[ -n "$wear_args" ]]; then
        [[ -x "$bin_dir/glide-wearable-sim" ]] || { echo "start.sh: $bin_dir/glide-wearable-sim is missing (build with cargo build --release)" >&2; stop_sims; exit 1; }
        mapfile -t wear_list <<<"$wear_args"
        "${sim_sched[@]}" setpriv --pdeathsig TERM -- "$bin_dir/glide-wearable-sim" "${wear_list[@]}" --link "$run_dir/wearable.tty" >"$run_dir/wearable-sim.log" 2>&1 &
        sim_pids+=($!)
        mkdir -p "$run_dir/pids" && echo "$!" >"$run_dir/pids/wearable-sim.pid"
        wait_for_file "$run_dir/wearable.tty" "$!" || { echo "start.sh: the wearable simulator did not come up; see $run_dir/wearable-sim.log" >&2; stop_sims; exit 1; }
        watchdog_args+=(--wearable-port "$run_dir/wearable.tty")
        echo "start.sh: wearable simulator on $run_dir/wearable.tty (log $run_dir/wearable-sim.log)"
    fi
fi


now_s() { date +%s.%N; }
elapsed_since() { awk -v s="$1" -v n="$(now_s)" 'BEGIN { printf "%.3f", n - s }'; }
watchdog_came_up() { grep -q '"event":"stage_started"' "$run_dir/watchdog.journal.jsonl" 2>/dev/null; }

echo "start.sh: config $config${instance:+, instance $instance}${scenario:+, scenario $scenario}; run folder $run_dir"
start_s=$(now_s)
status=0
# A dead watchdog is restarted with the back-off it restarts the stages with (the config's
# watchdog.backoff_initial_s, doubling up to watchdog.backoff_max_s), back to the initial one
# after a run of WATCHDOG_HEALTHY_S. A config that does not load leaves them empty: the
# watchdog then refuses it at its start, and nothing is restarted.
WATCHDOG_HEALTHY_S=10
read -r backoff_initial backoff_max <<<"$("$bin_dir/glide-watchdog" --config "$config" backoff 2>/dev/null)"
backoff=$backoff_initial
rec_pid=""
RECORD_REALTIME_PRIORITY=10
# The recorder attaches once the watchdog is up (the instance is then ours) and ends after the
# run's records are written, adding the journal.
start_recorder() {
    ((record || live)) && [[ -z "$rec_pid" ]] && watchdog_came_up || return 0
    local sched=()
    # Below every stage of the safety chain, above the camera and detector: the recorder's
    # queues hold 0.128 s, and a recorder starved for longer would lose messages.
    chrt -f "$RECORD_REALTIME_PRIORITY" true 2>/dev/null && sched=(chrt -f "$RECORD_REALTIME_PRIORITY")
    local outputs=()
    ((record)) && outputs+=(--out "$run_dir/run.mcap" --journal "$run_dir/journal.jsonl")
    ((live)) && outputs+=(--live-port "$live_port" --journal-dir "$run_dir")
    outputs+=(--frames "$frames")
    "${sched[@]}" setpriv --pdeathsig TERM -- "$bin_dir/glide-record" --config "$config" ${instance:+--instance "$instance"} "${outputs[@]}" --run-id "$GLIDE_RUN_ID" >"$run_dir/record.log" 2>&1 &
    rec_pid=$!
    ((record)) && echo "start.sh: recording into $run_dir/run.mcap (log $run_dir/record.log)"
    ((live)) && echo "start.sh: live view on ws://127.0.0.1:$live_port (open it in Foxglove; log $run_dir/record.log)"
}
while true; do
    ((stopping)) && break
    "$bin_dir/glide-watchdog" "${watchdog_args[@]}" > >(tee -a "$run_dir/watchdog.log") 2>&1 &
    wd_pid=$!
    wd_start_s=$(now_s)
    ((stopping)) && kill -TERM "$wd_pid" 2>/dev/null
    while kill -0 "$wd_pid" 2>/dev/null; do
        start_recorder
        if ((!stopping)) && [[ -n "$duration" ]] && awk -v e="$(elapsed_since "$start_s")" -v d="$duration" 'BEGIN { exit !(e >= d) }'; then
            stopping=1
            kill -TERM "$wd_pid" 2>/dev/null
        fi
        sleep 0.2
    done
    # A trapped signal ends `wait` early (code > 128) while the watchdog may still be stopping
    # the stages; once it is gone, `wait` gives its own exit code.
    while true; do
        wait "$wd_pid" 2>/dev/null
        rc=$?
        kill -0 "$wd_pid" 2>/dev/null || break
        sleep 0.1
    done
    wd_pid=""
    if ((stopping)); then
        if [[ $rc -eq 2 ]]; then
            echo "start.sh: a stage refused its configuration; the pipeline is down (see above)" >&2
            status=2
        elif [[ $rc -ne 0 ]]; then
            echo "start.sh: the watchdog exited with code $rc while stopping; see $run_dir/watchdog.log" >&2
            status=1
        fi
        break
    fi
    if ! watchdog_came_up; then
        # Bad config, a missing stage binary, or another pipeline of this instance: nothing was
        # started, so there is nothing to keep alive.
        echo "start.sh: the watchdog could not start the pipeline (exit code $rc); see above" >&2
        stop_sims
        [[ $rc -eq 2 ]] && exit 2
        exit 1
    fi
    if [[ $rc -eq 2 ]]; then
        # A stage refused its configuration while running (exit code 2): the watchdog did not
        # restart it, brought the pipeline down with FDCM first and said why (above).
        echo "start.sh: a stage refused its configuration; the pipeline is down (see above)" >&2
        status=2
        break
    fi
    if [[ -z "$backoff_initial" || -z "$backoff_max" ]]; then
        echo "start.sh: the watchdog exited (code $rc) and $config gives no restart back-off now (glide-watchdog --config $config backoff): not restarting it; stopping what it left running" >&2
        status=1
        break
    fi
    if awk -v e="$(elapsed_since "$wd_start_s")" -v h="$WATCHDOG_HEALTHY_S" 'BEGIN { exit !(e > h) }'; then backoff=$backoff_initial; fi
    echo "start.sh: the watchdog exited (code $rc); the stages run on with the robot in FDCM (device-io sees no override); restarting it in ${backoff} s" >&2
    sleep "$backoff" & wait $! 2>/dev/null
    backoff=$(awk -v b="$backoff" -v m="$backoff_max" 'BEGIN { b *= 2; if (b > m) b = m; print b }')
done

# Anything the watchdog left running (it died while stopping, or was killed): its pid file names it.
for stage in control camera detector supervisor device-io; do
    pid_file="$run_dir/pids/$stage.pid"
    [[ -f "$pid_file" ]] || continue
    pid=$(cat "$pid_file" 2>/dev/null)
    [[ "$pid" =~ ^[0-9]+$ ]] || continue
    if kill -0 "$pid" 2>/dev/null && [[ "$(readlink "/proc/$pid/exe" 2>/dev/null)" == "$bin_dir"/* ]]; then
        echo "start.sh: $stage (pid $pid) still runs after the watchdog; stopping it" >&2
        kill -CONT "$pid" 2>/dev/null; kill -TERM "$pid" 2>/dev/null
        for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
        kill -0 "$pid" 2>/dev/null && kill -KILL "$pid" 2>/dev/null
        status=1
    fi
    rm -f "$pid_file"
done

stop_sims

# The run's records: journal.jsonl (every stage's events in time order) and summary.json.
"$bin_dir/glide-report" --run-dir "$run_dir" ${baseline:+--baseline "$baseline"} || status=1
if [[ -n "$rec_pid" ]]; then
    kill -TERM "$rec_pid" 2>/dev/null
    wait "$rec_pid" 2>/dev/null
    rec_rc=$?
    if [[ $rec_rc -eq 0 ]]; then
        echo "start.sh: $(grep -h '^glide-record: .* \(messages\|served\)' "$run_dir/record.log" | tail -n 1)"
        if ((plots)); then
            "$bin_dir/glide-report" --run-dir "$run_dir" ${baseline:+--baseline "$baseline"} --plots || status=1
        fi
    else
        echo "start.sh: the recorder failed (exit code $rec_rc): $(grep -h '^glide-record' "$run_dir/record.log" | tail -n 1)" >&2
        status=1
    fi
fi

elapsed=$(awk -v e="$(elapsed_since "$start_s")" 'BEGIN { printf "%.1f", e }')
echo "start.sh: summary after ${elapsed} s (logs, journal.jsonl and summary.json in $run_dir)"
# The camera's and the detector's last summaries and the restarts, from the journals' typed events.
"$bin_dir/glide-report" --run-dir "$run_dir" --print-summary || status=1
exit $status
