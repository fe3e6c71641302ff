//! The device-I/O loop, at the robot controller's rate: newest command → guard → robot driver
//! → robot state; newest wearable command → wearable driver → wearable state; heartbeat.

use std::path::PathBuf;
use std::time::Duration;

use glide_runtime::config::{LinkLossPolicy, RobotDriverKind, RobotModel, WearableDriverKind, WorkcellConfig};
use glide_runtime::journal::Journal;
use glide_runtime::stage::take_newest;
use glide_runtime::{Fatal, Flow, HealthCounters, Stage};
use glide_ur10::Ur10;
use ipc_types::{
    Override, RobotCommand, RobotMode, RobotState, Stamp, StageId, WearableCommand, WearableState, fdcm_reason, monotonic_now_ns,
};

use crate::driver::{RobotDriver, WearableDriver};
use crate::guard::{self, RobotAction};
use crate::rtde_robot::{RtdeSettings, RtdeUr10};
use crate::serial_wearable::SerialWearable;
use crate::sim_robot::SimUr10;
use crate::sim_wearable::SimWearable;

/// What a finished run did.
#[derive(Debug, Clone, Copy, Default)]
pub struct DeviceIoSummary {
    /// Controller cycles run.
    pub cycles: u64,
    /// Cycles in which the robot was held in freedrive.
    pub freedrive_cycles: u64,
}

/// Where the hardware is when the command line says otherwise than the config (the simulated
/// workcell's controller simulator and pseudo-terminal, from `start.sh --sim`).
#[derive(Debug, Clone, Default)]
pub struct Endpoints {
    /// A ports file written by `glide-ur-sim --ports-file` (`rtde = N`, `script = N`): replaces
    /// `robot.rtde.rtde_port` and `script_port`.
    pub ur_ports_file: Option<PathBuf>,
    /// Replaces `wearable.port`.
    pub wearable_port: Option<String>,
}

/// Reads `rtde = N` and `script = N` from a ports file.
fn read_ports(path: &std::path::Path) -> Result<(u16, u16), Fatal> {
    let text = std::fs::read_to_string(path).map_err(|e| Fatal::bad_input(format!("--ur-ports-file {}: {e}", path.display())))?;
    let table: toml::Table = text.parse().map_err(|e| Fatal::bad_input(format!("--ur-ports-file {}: not TOML: {e}", path.display())))?;
    let port = |key: &str| -> Result<u16, Fatal> {
        table
            .get(key)
            .and_then(|v| v.as_integer())
            .and_then(|v| u16::try_from(v).ok())
            .filter(|p| *p != 0)
            .ok_or_else(|| Fatal::bad_input(format!("--ur-ports-file {}: `{key}` must be a TCP port (1-65535)", path.display())))
    };
    Ok((port("rtde")?, port("script")?))
}

/// The robot driver the config asks for.
fn robot_driver(config: &WorkcellConfig, endpoints: &Endpoints) -> Result<Box<dyn RobotDriver>, Fatal> {
    let r = &config.robot;
    match r.driver {
        RobotDriverKind::InProcess => {
            let arm = match r.model {
                RobotModel::Cb3 => Ur10::cb3(),
                RobotModel::ESeries => Ur10::e_series(),
            };
            println!("glide-device-io: simulated {:?} inside device-io at {} Hz", r.model, r.rate_hz);
            Ok(Box::new(SimUr10::new(arm, r.initial_q_rad, r.rate_hz)))
        }
        RobotDriverKind::Rtde => {
            let ports = endpoints.ur_ports_file.as_deref().map(read_ports).transpose()?;
            let settings = RtdeSettings::from_config(&r.rtde, r.model, r.rate_hz, ports).map_err(Fatal::bad_input)?;
            println!("glide-device-io: UR {:?} over RTDE at {} (program upload {}), {} Hz", r.model, settings.rtde, settings.script, r.rate_hz);
            // The arm stays stopped (the program is not even running) until this succeeds.
            let robot = RtdeUr10::connect(settings).map_err(Fatal::runtime)?;
            Ok(Box::new(robot))
        }
    }
}

/// The wearable driver the config asks for.
fn wearable_driver(config: &WorkcellConfig, endpoints: &Endpoints) -> Result<Box<dyn WearableDriver>, Fatal> {
    let w = &config.wearable;
    match w.driver {
        WearableDriverKind::InProcess => Ok(Box::new(SimWearable::default())),
        WearableDriverKind::Serial => {
            let port = endpoints.wearable_port.clone().unwrap_or_else(|| w.port.clone());
            println!("glide-device-io: wearable on {port} ({} baud), firmware {} expected", w.baud, w.firmware_version);
            let link = SerialWearable::open(&port, w).map_err(Fatal::runtime)?;
            Ok(Box::new(link))
        }
    }
}

/// Runs device-io with the drivers the config names until SIGINT/SIGTERM.
pub fn run(config: &WorkcellConfig, endpoints: &Endpoints, journal: &mut Journal) -> Result<DeviceIoSummary, Fatal> {
    let robot_cfg = &config.robot;
    let mut robot = robot_driver(config, endpoints)?;
    let mut wearable = wearable_driver(config, endpoints)?;

    let mut stage = Stage::start(StageId::DeviceIo, &config.instance, config.stages.device_io.timing())?;
    let names = stage.names().clone();
    let command_sub = stage.subscriber::<RobotCommand>(&names.robot_cmd())?;
    let override_sub = stage.subscriber::<Override>(&names.override_())?;
    let wearable_cmd_sub = stage.subscriber::<WearableCommand>(&names.wearable_cmd())?;
    let state_pub = stage.publisher::<RobotState>(&names.robot_state())?;
    let state_wakeup = stage.wakeup_notifier(&names.robot_state())?;
    let wearable_pub = stage.publisher::<WearableState>(&names.wearable_state())?;
    println!("glide-device-io: commands older than {} s mean freedrive", robot_cfg.command_deadline_s);
    let override_deadline_ns = robot_cfg.require_watchdog_override.then_some((robot_cfg.override_deadline_s * 1e9) as u64);
    if override_deadline_ns.is_none() {
        eprintln!("glide-device-io: WARNING: robot.require_watchdog_override is false: a dead or silent watchdog does not stop the arm (only an active override does)");
    }
    journal.event("stage_started", &[("watchdog_override_required", robot_cfg.require_watchdog_override.into())]);

    let period_s = robot.period_s();
    let period_ns = (period_s * 1e9) as u64;
    let deadline_ns = (robot_cfg.command_deadline_s * 1e9) as u64;
    let (mut command, mut override_, mut wearable_cmd) = (None, None, None);
    let mut summary = DeviceIoSummary::default();
    let mut counters = HealthCounters::default();
    let mut last_action_kind: Option<(bool, u32)> = None;
    let mut seq = 0u64;
    // Until the device has answered once, the wearer cannot be warned.
    let mut wearable_link_up = false;
    let start_ns = monotonic_now_ns();
    let heartbeat_every = ((config.stages.device_io.heartbeat_period_s / period_s).round() as u64).max(1);
    loop {
        if !robot.self_paced() {
            let due = start_ns + summary.cycles * period_ns;
            let now = monotonic_now_ns();
            if due > now && stage.wait(Duration::from_nanos(due - now)) == Flow::Stop {
                break;
            }
        }
        if stage.poll_stop() == Flow::Stop {
            break;
        }
        // The controller's state first (a real controller's clock: it waits here), then the
        // newest inputs, so this cycle's action is decided from commands as fresh as can be.
        let measured = robot.read_state();
        for notice in robot.take_notices() {
            println!("glide-device-io: robot: {notice}");
            journal.event("robot_notice", &[("text", notice.into())]);
        }
        let mut state = match measured {
            Ok(state) => state,
            Err(e) => {
                // The program's watchdog stops the arm; the watchdog restarts this stage, which
                // connects afresh.
                journal.event("robot_link_lost", &[("why", e.to_string().into())]);
                return Err(Fatal::runtime(format!("robot link lost after {} cycles: {e}", summary.cycles)));
            }
        };
        take_newest(&command_sub, &mut command);
        take_newest(&override_sub, &mut override_);
        take_newest(&wearable_cmd_sub, &mut wearable_cmd);
        let now = monotonic_now_ns();
        let mut action = guard::decide(command.as_ref(), override_.as_ref(), now, deadline_ns, override_deadline_ns);
        if !wearable_link_up && config.wearable.on_link_loss == LinkLossPolicy::Fdcm && !matches!(action, RobotAction::Freedrive { .. }) {
            action = RobotAction::Freedrive { reason: fdcm_reason::WEARABLE_LINK_LOST };
        }
        let freedrive = matches!(action, RobotAction::Freedrive { .. });
        let reason = match action {
            RobotAction::Freedrive { reason } | RobotAction::Stop { reason } => reason,
            RobotAction::JointSpeed { .. } => 0,
        };
        if last_action_kind != Some((freedrive, reason)) {
            let kind = match action {
                RobotAction::JointSpeed { .. } => "joint_speed",
                RobotAction::Freedrive { .. } => "freedrive",
                RobotAction::Stop { .. } => "stop",
            };
            journal.event("robot_action", &[("action", kind.into()), ("reason", reason.into())]);
            last_action_kind = Some((freedrive, reason));
        }
        summary.freedrive_cycles += u64::from(freedrive);

        if let Err(e) = robot.command(&action) {
            journal.event("robot_link_lost", &[("why", e.to_string().into())]);
            return Err(Fatal::runtime(format!("robot link lost after {} cycles: {e}", summary.cycles)));
        }
        seq += 1;
        state.stamp = Stamp {
            seq,
            origin_seq: command.map_or(0, |c| c.stamp.origin_seq),
            origin_capture_ns: command.map_or(0, |c| c.stamp.origin_capture_ns),
            input_publish_ns: command.map_or(0, |c| c.stamp.publish_ns),
            // Taken when this cycle read its inputs, before the guard and the driver; published
            // once the command has left for the controller.
            input_received_ns: now,
            publish_ns: monotonic_now_ns(),
        };
        debug_assert!(RobotMode::from_u32(state.mode).is_some());
        if let Ok(s) = state_pub.loan_uninit() {
            let _ = s.write_payload(state).send();
        }
        let _ = state_wakeup.notify();

        // A wearable command from the future, or older than the device's own link watchdog, is
        // no command: the device then warns the wearer by itself.
        let fresh_wearable = wearable_cmd.filter(|c| c.stamp.publish_ns <= now && (now - c.stamp.publish_ns) as f64 * 1e-9 < crate::sim_wearable::LINK_WATCHDOG_S / 2.0);
        let mut wstate = wearable.cycle(fresh_wearable.as_ref(), period_s).map_err(Fatal::runtime)?;
        for notice in wearable.take_notices() {
            println!("glide-device-io: wearable: {notice}");
            journal.event("wearable_notice", &[("text", notice.into())]);
        }
        if (wstate.link_up != 0) != wearable_link_up {
            wearable_link_up = wstate.link_up != 0;
            journal.event(if wearable_link_up { "wearable_link_up" } else { "wearable_link_lost" }, &[("policy", format!("{:?}", config.wearable.on_link_loss).into())]);
        }
        wstate.stamp = Stamp { seq, publish_ns: monotonic_now_ns(), ..Stamp::default() };
        if let Ok(s) = wearable_pub.loan_uninit() {
            let _ = s.write_payload(wstate).send();
        }

        summary.cycles += 1;
        counters.processed += 1;
        counters.succeeded += u64::from(!freedrive);
        if summary.cycles % heartbeat_every == 0 {
            stage.beat(counters);
        }
    }
    journal.event("stage_stopped", &[("messages", summary.cycles.into()), ("freedrive_cycles", summary.freedrive_cycles.into())]);
    Ok(summary)
}
