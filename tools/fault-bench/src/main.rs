//! `fault-bench`: injects faults into a running simulated workcell (`services/start.sh --sim`,
//! scenario no-person) many times and measures, per stage:
//! - SIGKILL → the watchdog's override raised, and → the first robot state in freedrive that
//!   device-io publishes (the FDCM command leaving device-io);
//! - SIGSTOP → the override raised, after the stage's missed deadline (its last heartbeat
//!   plus its deadline), and → the first robot state in freedrive (whichever consumer noticed
//!   first: a stopped stage's outputs go stale downstream before its deadline passes);
//! - SIGKILL → the restarted stage's first output (its data service; for the camera, the first
//!   hand observation of a frame captured after the kill);
//! - the controller (glide-ur-sim) stalled for 1 s (SIGSTOP, then SIGCONT) → device-io's first
//!   robot state after it (the link got back in place, the program re-armed), and → the arm
//!   running again;
//!
//! and the watchdog's (and every stage's) CPU use over a quiet period. Prints a table and
//! writes the figures as JSON.
//!
//!   cargo build --release --workspace --bins
//!   target/release/fault-bench --trials 20 --json bench-results/faults.json

use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use glide_harness::pipeline::{Pipeline, send};
use glide_harness::{Probe, unique_instance};
use glide_runtime::progress::Progress;
use hdrhistogram::Histogram;
use ipc_types::{
    HandObservation, Override, RobotCommand, RobotState, SafetyState, ServiceNames, StageId,
    monotonic_now_ns,
};

/// Fault-injection benchmark of the watchdog.
#[derive(Parser)]
#[command(about)]
struct Args {
    /// Trials per stage and fault.
    #[arg(long, default_value_t = 20)]
    trials: u32,
    /// Seconds of quiet running over which CPU use is measured.
    #[arg(long, default_value_t = 20.0)]
    quiet_s: f64,
    /// Write the figures here as JSON.
    #[arg(long)]
    json: Option<std::path::PathBuf>,
}

/// CPU time (user + system) of `pid`, seconds.
fn cpu_s(pid: u32) -> Option<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let (_, rest) = stat.rsplit_once(')')?;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // After the command: state is field 3, utime 14, stime 15 (1-based) → 11, 12 here.
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    // SAFETY: sysconf reads a constant.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    Some(ticks / hz)
}

struct Figures {
    name: String,
    hist: Histogram<u64>,
}

impl Figures {
    fn new(name: String) -> Self {
        Self {
            name,
            hist: Histogram::new_with_bounds(1, 60_000_000_000, 3)
                .unwrap_or_else(|_| Histogram::new(3).expect("histogram")),
        }
    }
    fn record(&mut self, ns: u64) {
        let _ = self.hist.record(ns.max(1));
    }
    fn row(&self) -> String {
        let ms = |q: f64| self.hist.value_at_quantile(q) as f64 / 1e6;
        format!(
            "{:<44} {:>6} {:>9.1} {:>9.1} {:>9.1}",
            self.name,
            self.hist.len(),
            ms(0.5),
            ms(0.99),
            self.hist.max() as f64 / 1e6
        )
    }
    fn json(&self) -> serde_json::Value {
        let ms = |q: f64| self.hist.value_at_quantile(q) as f64 / 1e6;
        serde_json::json!({ "name": self.name, "trials": self.hist.len(), "p50_ms": ms(0.5), "p99_ms": ms(0.99), "max_ms": self.hist.max() as f64 / 1e6 })
    }
}

fn main() -> ExitCode {
    let args = Args::parse();
    // Bad arguments or config: exit code 2 before anything starts, as docs/running.md documents.
    if args.trials == 0
        || !(args.quiet_s.is_finite() && args.quiet_s > 0.0 && args.quiet_s < 3600.0)
    {
        eprintln!(
            "fault-bench: --trials {} --quiet-s {}: expected at least one trial and 0 < quiet-s < 3600 seconds",
            args.trials, args.quiet_s
        );
        return ExitCode::from(2);
    }
    let config = match glide_config::WorkcellConfig::load(&glide_harness::workcell_config()) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("fault-bench: {e}");
            return ExitCode::from(2);
        }
    };
    let instance = unique_instance("fault-bench");
    let Ok(names) = ServiceNames::new(&instance) else {
        eprintln!("fault-bench: instance name {instance:?} is not a valid service name");
        return ExitCode::from(2);
    };
    println!("fault-bench: starting the simulated workcell (instance {instance})");
    let mut p = Pipeline::start("no-person", &instance, None, &[]);
    let probe = Probe::new("fault-bench");
    let hand_sub = probe.subscriber::<HandObservation>(&names.hand());
    let safety_sub = probe.subscriber::<SafetyState>(&names.safety());
    let cmd_sub = probe.subscriber::<RobotCommand>(&names.robot_cmd());
    let override_sub = probe.subscriber::<Override>(&names.override_());
    let state_sub = probe.subscriber::<RobotState>(&names.robot_state());

    // CPU while all is well.
    p.watch_for(Duration::from_secs(2));
    let mut pids: Vec<(String, u32)> = p
        .stage_pids()
        .into_iter()
        .filter_map(|(s, pid)| pid.map(|pid| (s.as_str().to_owned(), pid)))
        .collect();
    pids.push(("watchdog".to_owned(), p.watchdog_pid.expect("watchdog pid")));
    let before: Vec<Option<f64>> = pids.iter().map(|(_, pid)| cpu_s(*pid)).collect();
    let t0 = monotonic_now_ns();
    p.watch_for(Duration::from_secs_f64(args.quiet_s));
    let wall = (monotonic_now_ns() - t0) as f64 / 1e9;
    let mut cpu = Vec::new();
    println!("\nCPU use over {wall:.1} s with every stage healthy (% of one core):");
    for ((name, pid), b) in pids.iter().zip(before) {
        let pct = match (b, cpu_s(*pid)) {
            (Some(b), Some(a)) => 100.0 * (a - b) / wall,
            _ => f64::NAN,
        };
        println!("  {name:<11} {pct:6.2} %");
        cpu.push(serde_json::json!({ "stage": name, "cpu_percent": pct }));
    }

    let stages = [
        StageId::Camera,
        StageId::Detector,
        StageId::Supervisor,
        StageId::Control,
        StageId::DeviceIo,
    ];
    // Progress on stderr, one unit per trial: a kill and a stop per stage and trial, then the
    // controller stalls.
    let kinds = ["kill", "stop"];
    let trials = u64::from(args.trials);
    let progress = Progress::new(
        "fault-bench",
        "trials",
        stages.len() as u64 * kinds.len() as u64 * trials + trials,
    );
    let mut rows: Vec<Figures> = Vec::new();
    for stage in stages {
        let deadline_ns = (config.stages.get(stage).expect("stage").deadline_s * 1e9) as u64;
        let mut kill_override = Figures::new(format!("{stage} SIGKILL -> override raised"));
        let mut kill_fdcm = Figures::new(format!("{stage} SIGKILL -> FDCM leaves device-io"));
        let mut kill_back = Figures::new(format!("{stage} SIGKILL -> restarted stage publishes"));
        let mut stop_override = Figures::new(format!("{stage} missed deadline -> override raised"));
        let mut stop_fdcm = Figures::new(format!("{stage} SIGSTOP -> FDCM leaves device-io"));
        let health_sub = probe.subscriber::<ipc_types::Heartbeat>(&names.health(stage));
        for trial in 0..args.trials {
            for kind in kinds {
                progress.set_message(format!(
                    "{stage} {kind}, trial {} of {}",
                    trial + 1,
                    args.trials
                ));
                let pid = p.pid(stage).expect("pid");
                drain_all(&hand_sub, &safety_sub, &cmd_sub, &override_sub, &state_sub);
                while let Ok(Some(_)) = health_sub.receive() {}
                p.watch_for(Duration::from_millis(100));
                let fault_ns = monotonic_now_ns();
                send(
                    pid,
                    if kind == "kill" {
                        libc::SIGKILL
                    } else {
                        libc::SIGSTOP
                    },
                );
                // The stage's last heartbeat before the fault: its deadline runs from there.
                let mut last_beat_ns = 0;
                while let Ok(Some(h)) = health_sub.receive() {
                    if h.payload().stamp.publish_ns <= fault_ns {
                        last_beat_ns = last_beat_ns.max(h.payload().stamp.publish_ns);
                    }
                }
                let (mut raised, mut fdcm, mut back) = (None, None, None);
                let mut continued = kind == "kill";
                // A stopped device-io sends nothing: its FDCM is measured only for kills.
                let want_fdcm = !(kind == "stop" && stage == StageId::DeviceIo);
                let until = fault_ns + 20_000_000_000;
                while monotonic_now_ns() < until
                    && (raised.is_none()
                        || (want_fdcm && fdcm.is_none())
                        || (kind == "kill" && back.is_none()))
                {
                    if !continued && raised.is_some() {
                        send(pid, libc::SIGCONT);
                        continued = true;
                    }
                    while let Ok(Some(o)) = override_sub.receive() {
                        if raised.is_none()
                            && o.payload().force_fdcm == 1
                            && o.payload().since_ns > fault_ns
                        {
                            raised = Some(o.payload().since_ns);
                        }
                    }
                    while let Ok(Some(s)) = state_sub.receive() {
                        let s = s.payload();
                        if fdcm.is_none()
                            && s.stamp.publish_ns > fault_ns
                            && ipc_types::RobotMode::from_u32(s.mode)
                                == Some(ipc_types::RobotMode::Freedrive)
                        {
                            fdcm = Some(s.stamp.publish_ns);
                        }
                        if stage == StageId::DeviceIo
                            && back.is_none()
                            && s.stamp.publish_ns > fault_ns
                        {
                            back = Some(s.stamp.publish_ns);
                        }
                    }
                    let first_after = |t: u64| (t > fault_ns).then_some(t);
                    while let Ok(Some(h)) = hand_sub.receive() {
                        let h = h.payload();
                        let t = if stage == StageId::Camera {
                            first_after(h.stamp.origin_capture_ns).map(|_| h.stamp.publish_ns)
                        } else {
                            first_after(h.stamp.publish_ns)
                        };
                        if matches!(stage, StageId::Camera | StageId::Detector) && back.is_none() {
                            back = t;
                        }
                    }
                    while let Ok(Some(s)) = safety_sub.receive() {
                        if stage == StageId::Supervisor && back.is_none() {
                            back = first_after(s.payload().stamp.publish_ns);
                        }
                    }
                    while let Ok(Some(c)) = cmd_sub.receive() {
                        if stage == StageId::Control && back.is_none() {
                            back = first_after(c.payload().stamp.publish_ns);
                        }
                    }
                    p.poll();
                    std::thread::sleep(Duration::from_micros(200));
                }
                if !continued {
                    send(pid, libc::SIGCONT);
                }
                let miss_ns = if last_beat_ns > 0 {
                    last_beat_ns + deadline_ns
                } else {
                    fault_ns + deadline_ns
                };
                match kind {
                    "kill" => {
                        if let Some(t) = raised {
                            kill_override.record(t - fault_ns)
                        }
                        if let Some(t) = fdcm {
                            kill_fdcm.record(t - fault_ns)
                        }
                        if let Some(t) = back {
                            kill_back.record(t - fault_ns)
                        }
                    }
                    _ => {
                        if let Some(t) = raised {
                            stop_override.record(t.saturating_sub(miss_ns))
                        }
                        if want_fdcm && let Some(t) = fdcm {
                            stop_fdcm.record(t - fault_ns)
                        }
                    }
                }
                if raised.is_none() || (want_fdcm && fdcm.is_none()) {
                    progress.println(format!("fault-bench: {stage} {kind} trial {trial}: override {raised:?}, freedrive {fdcm:?}"));
                }
                p.wait_released_and_moving(Duration::from_secs(60), "a fault trial");
                progress.inc(1);
            }
        }
        rows.extend([
            kill_override,
            kill_fdcm,
            kill_back,
            stop_override,
            stop_fdcm,
        ]);
        progress.suspend(|| println!("fault-bench: {stage} done"));
    }
    rows.extend(controller_stalls(
        &mut p,
        &state_sub,
        args.trials,
        &progress,
    ));
    progress.finish();
    let run = p.stop();
    if run.code != Some(0) {
        eprintln!(
            "fault-bench: start.sh exited with {:?}:\n{}",
            run.code, run.output
        );
    }
    println!(
        "\n{:<44} {:>6} {:>9} {:>9} {:>9}",
        "measure", "trials", "p50 ms", "p99 ms", "max ms"
    );
    for r in &rows {
        println!("{}", r.row());
    }
    println!(
        "(missed deadline: from the stage's last heartbeat before SIGSTOP plus its deadline; start.sh exit code {:?})",
        run.code
    );
    if let Some(path) = args.json {
        let json = serde_json::json!({ "cpu": cpu, "quiet_s": wall, "rows": rows.iter().map(Figures::json).collect::<Vec<_>>() });
        if let Err(e) = std::fs::write(
            &path,
            serde_json::to_string_pretty(&json).unwrap_or_default(),
        ) {
            eprintln!("fault-bench: cannot write {}: {e}", path.display());
            return ExitCode::FAILURE;
        }
    }
    if run.code == Some(0) {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}

/// The controller stalled for longer than `robot.rtde.receive_timeout_s`: device-io loses the
/// link and gets it back by itself once the controller answers again.
fn controller_stalls(
    p: &mut Pipeline,
    state_sub: &iceoryx2::port::subscriber::Subscriber<glide_harness::Ipc, RobotState, ()>,
    trials: u32,
    progress: &Progress,
) -> [Figures; 2] {
    const STALL: Duration = Duration::from_secs(1);
    let mut back = Figures::new("controller 1 s stall: SIGCONT -> robot state again".into());
    let mut running = Figures::new("controller 1 s stall: SIGCONT -> arm running again".into());
    let pid_file = p.dir.path().join("pids").join("ur-sim.pid");
    let Some(sim) = std::fs::read_to_string(&pid_file)
        .ok()
        .and_then(|t| t.trim().parse::<u32>().ok())
    else {
        progress.println(format!("fault-bench: no controller simulator pid in {} (robot.driver is not rtde?): no stall trials", pid_file.display()));
        return [back, running];
    };
    for trial in 0..trials {
        progress.set_message(format!("controller stall, trial {} of {trials}", trial + 1));
        p.wait_released_and_moving(Duration::from_secs(60), "a stall trial");
        send(sim, libc::SIGSTOP);
        p.watch_for(STALL);
        while let Ok(Some(_)) = state_sub.receive() {}
        let resumed_ns = monotonic_now_ns();
        send(sim, libc::SIGCONT);
        let (mut first, mut moving) = (None, None);
        let until = resumed_ns + 30_000_000_000;
        while monotonic_now_ns() < until && moving.is_none() {
            while let Ok(Some(s)) = state_sub.receive() {
                let s = s.payload();
                if s.stamp.publish_ns > resumed_ns {
                    first.get_or_insert(s.stamp.publish_ns);
                    if ipc_types::RobotMode::from_u32(s.mode) == Some(ipc_types::RobotMode::Running)
                    {
                        moving.get_or_insert(s.stamp.publish_ns);
                    }
                }
            }
            p.poll();
            std::thread::sleep(Duration::from_micros(200));
        }
        if let Some(t) = first {
            back.record(t - resumed_ns)
        }
        if let Some(t) = moving {
            running.record(t - resumed_ns)
        }
        if moving.is_none() {
            progress.println(format!("fault-bench: controller stall trial {trial}: state again {first:?}, running {moving:?}"));
        }
        progress.inc(1);
    }
    progress.suspend(|| println!("fault-bench: controller stalls done"));
    [back, running]
}

fn drain_all(
    a: &iceoryx2::port::subscriber::Subscriber<glide_harness::Ipc, HandObservation, ()>,
    b: &iceoryx2::port::subscriber::Subscriber<glide_harness::Ipc, SafetyState, ()>,
    c: &iceoryx2::port::subscriber::Subscriber<glide_harness::Ipc, RobotCommand, ()>,
    d: &iceoryx2::port::subscriber::Subscriber<glide_harness::Ipc, Override, ()>,
    e: &iceoryx2::port::subscriber::Subscriber<glide_harness::Ipc, RobotState, ()>,
) {
    while let Ok(Some(_)) = a.receive() {}
    while let Ok(Some(_)) = b.receive() {}
    while let Ok(Some(_)) = c.receive() {}
    while let Ok(Some(_)) = d.receive() {}
    while let Ok(Some(_)) = e.receive() {}
}
