//! The device-I/O loop, at the robot controller's rate: robot state → newest command → guard →
//! robot driver; newest wearable command → wearable driver → wearable state; heartbeat. A new
//! command between cycles goes to the robot at once.

use std::path::PathBuf;
use std::time::Duration;

use glide_config::WorkcellConfig;
use glide_device_io::params::{LinkLossPolicy, RobotDriverKind, WearableDriverKind};
use glide_runtime::journal::{ActionKind, Event, Journal, StageSummary, StartDetails};
use glide_runtime::stage::{publish, take_newest};
use glide_runtime::{Fatal, Flow, HealthCounters, Stage};
use glide_ur_sim::in_process::InProcessArm;
use ipc_types::{
    Override, RobotCommand, RobotLink, RobotMode, RobotState, StageId, Stamp, WearableCommand,
    WearableState, fdcm_reason, monotonic_now_ns,
};

use glide_device_io::driver::{DriverError, RobotDriver, WearableDriver};
use glide_device_io::guard::{self, RobotAction};
use glide_device_io::rtde_robot::{RtdeSettings, RtdeUr10};
use glide_device_io::serial_wearable::SerialWearable;
use glide_wearable_link::protocol::LINK_WATCHDOG_MS;

/// What a finished run did.
#[derive(Debug, Clone, Copy, Default)]
pub struct DeviceIoSummary {
    /// Controller cycles run.
    pub cycles: u64,
    /// Cycles in which the robot was held in freedrive.
    pub freedrive_cycles: u64,
    /// Brief command latenesses released after `robot.stale_recovery_s` instead of the hold.
    pub brief_stale_recoveries: u64,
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
    /// No wearable at this device-io: another process publishes the wearable's state (glide-replay
    /// --robot sim plays a recorded wearable into a replay). Device-io then opens no wearable,
    /// publishes no wearable state and leaves the link to the supervisor, which holds FDCM
    /// without fresh servo angles from whoever publishes them.
    pub no_wearable: bool,
}

/// Reads `rtde = N` and `script = N` from a ports file.
fn read_ports(path: &std::path::Path) -> Result<(u16, u16), Fatal> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| Fatal::bad_input(format!("--ur-ports-file {}: {e}", path.display())))?;
    let table: toml::Table = text.parse().map_err(|e| {
        Fatal::bad_input(format!("--ur-ports-file {}: not TOML: {e}", path.display()))
    })?;
    let port = |key: &str| -> Result<u16, Fatal> {
        table
            .get(key)
            .and_then(|v| v.as_integer())
            .and_then(|v| u16::try_from(v).ok())
            .filter(|p| *p != 0)
            .ok_or_else(|| {
                Fatal::bad_input(format!(
                    "--ur-ports-file {}: `{key}` must be a TCP port (1-65535)",
                    path.display()
                ))
            })
    };
    Ok((port("rtde")?, port("script")?))
}

/// The robot driver the config asks for.
fn robot_driver(
    config: &WorkcellConfig,
    endpoints: &Endpoints,
) -> Result<Box<dyn RobotDriver>, Fatal> {
    let r = &config.robot;
    match r.driver {
        RobotDriverKind::InProcess => {
            glide_runtime::say!(
                "glide-device-io: simulated {:?} controller inside device-io at {} Hz running our program, TCP {:?} from the flange",
                r.model,
                r.rate_hz,
                r.tcp_offset
            );
            // The controller simulator's own controller, stepped here (tools/sim/ur-controller).
            let setup = r.arm_setup();
            Ok(Box::new(
                RtdeUr10::in_process(r, |program| InProcessArm::open(setup, program))
                    .map_err(Fatal::runtime)?,
            ))
        }
        RobotDriverKind::Rtde => {
            let ports = endpoints
                .ur_ports_file
                .as_deref()
                .map(read_ports)
                .transpose()?;
            let settings = RtdeSettings::from_config(
                r,
                ports,
                glide_runtime::stage::this_thread_on_normal_scheduler,
            )
            .map_err(Fatal::bad_input)?;
            glide_runtime::say!(
                "glide-device-io: UR {:?} over RTDE at {} (program upload {}), {} Hz",
                r.model,
                settings.rtde,
                settings.script,
                r.rate_hz
            );
            // The arm stays stopped (the program is not even running) until this succeeds.
            let robot = RtdeUr10::connect(settings).map_err(Fatal::runtime)?;
            Ok(Box::new(robot))
        }
    }
}

/// The wearable driver the config asks for (none with `Endpoints::no_wearable`).
fn wearable_driver(
    config: &WorkcellConfig,
    endpoints: &Endpoints,
) -> Result<Option<Box<dyn WearableDriver>>, Fatal> {
    let w = &config.wearable;
    if endpoints.no_wearable {
        glide_runtime::say_err!(
            "glide-device-io: WARNING: no wearable here (--no-wearable): another process publishes its state; the supervisor alone judges it"
        );
        return Ok(None);
    }
    match w.driver {
        WearableDriverKind::InProcess => {
            // The wearable simulator's firmware twin, reporting the version the config expects.
            let firmware_version = w.firmware_version;
            let open = move || -> Box<dyn glide_wearable_link::Port> {
                Box::new(glide_wearable_sim::device::LoopbackPort::new(
                    firmware_version,
                ))
            };
            Ok(Some(Box::new(
                SerialWearable::in_process(w, open).map_err(Fatal::runtime)?,
            )))
        }
        WearableDriverKind::Serial => {
            let port = endpoints
                .wearable_port
                .clone()
                .unwrap_or_else(|| w.port.clone());
            glide_runtime::say!(
                "glide-device-io: wearable on {port} ({} baud), firmware {} expected",
                w.baud,
                w.firmware_version
            );
            let link = SerialWearable::open(&port, w).map_err(Fatal::runtime)?;
            Ok(Some(Box::new(link)))
        }
    }
}

/// Decides the robot's action from the newest command and override (the guard, then the
/// wearable-link policy), sends it, and journals each change of action.
struct Actuator {
    deadline_ns: u64,
    override_deadline_ns: Option<u64>,
    /// `wearable.on_link_loss = "fdcm"`.
    link_loss_fdcm: bool,
    last_action_kind: Option<(bool, u32)>,
    /// The frame behind the newest command sent, and when its first command left.
    sent_origin: Option<(u64, u64)>,
    /// The action sent between cycles since the controller's last state, if one was.
    sent_since_state: Option<RobotAction>,
    /// When the robot's link last came back (0: never lost): speed commands computed from a
    /// state before it are not followed.
    measured_since_ns: u64,
    /// Device-io's own FDCM reasons, released only after the watchdog's hold time.
    hold: guard::ReleaseHold,
    /// Flaps already journalled.
    flaps_journalled: u64,
}

impl Actuator {
    /// The action for the newest command and override: the guard, then the wearable-link
    /// policy.
    /// `link_fault` holds device-io's own findings about the robot link (a slow stream, a wrong
    /// clock).
    fn decide(
        &mut self,
        command: Option<&RobotCommand>,
        override_: Option<&Override>,
        wearable_link_up: bool,
        link_fault: u32,
        now_ns: u64,
    ) -> RobotAction {
        let command = command.filter(|c| !guard::predates(c, self.measured_since_ns));
        let action = guard::decide(
            command,
            override_,
            now_ns,
            self.deadline_ns,
            self.override_deadline_ns,
        );
        let mut own = match action {
            RobotAction::Freedrive { reason } => reason & guard::OWN_REASONS,
            _ => 0,
        };
        if !wearable_link_up && self.link_loss_fdcm {
            own |= fdcm_reason::WEARABLE_LINK_LOST;
        }
        own |= link_fault;
        // A reason of our own, or one that cleared less than the hold ago: freedrive.
        let held = self.hold.update(own, now_ns);
        match action {
            RobotAction::Freedrive { reason } => RobotAction::Freedrive {
                reason: reason | held,
            },
            _ if held != 0 => RobotAction::Freedrive { reason: held },
            _ => action,
        }
    }

    /// Sends `action` (decided from `command`), journalling each change of action.
    fn send(
        &mut self,
        robot: &mut dyn RobotDriver,
        action: RobotAction,
        command: Option<&RobotCommand>,
        journal: &mut Journal,
        cycles: u64,
    ) -> Result<(), Fatal> {
        let freedrive = matches!(action, RobotAction::Freedrive { .. });
        let reason = match action {
            RobotAction::Freedrive { reason } | RobotAction::Stop { reason } => reason,
            RobotAction::JointSpeed { .. } => 0,
        };
        if self.hold.flaps() > self.flaps_journalled {
            // A held reason came back before its release: the link comes and goes.
            self.flaps_journalled = self.hold.flaps();
            journal.event(&Event::LinkFlapping {
                reason,
                flaps: self.flaps_journalled,
            });
        }
        if self.last_action_kind != Some((freedrive, reason)) {
            let kind = match action {
                RobotAction::JointSpeed { .. } => ActionKind::JointSpeed,
                RobotAction::Freedrive { .. } => ActionKind::Freedrive,
                RobotAction::Stop { .. } => ActionKind::Stop,
            };
            journal.event(&Event::RobotAction {
                action: kind,
                reason,
            });
            self.last_action_kind = Some((freedrive, reason));
        }
        if let Err(e) = robot.command(&action) {
            journal.event(&Event::RobotLinkLost { why: e.to_string() });
            return Err(Fatal::runtime(format!(
                "robot link lost after {cycles} cycles: {e}"
            )));
        }
        if let Some(origin) = command.map(|c| c.stamp.origin_seq).filter(|o| *o != 0)
            && self.sent_origin.is_none_or(|(sent, _)| sent != origin)
        {
            self.sent_origin = Some((origin, monotonic_now_ns()));
        }
        Ok(())
    }
}

/// Runs device-io with the drivers the config names until SIGINT/SIGTERM.
pub fn run(
    config: &WorkcellConfig,
    endpoints: &Endpoints,
    journal: &mut Journal,
) -> Result<DeviceIoSummary, Fatal> {
    let robot_cfg = &config.robot;
    let mut robot = robot_driver(config, endpoints)?;
    let mut wearable = wearable_driver(config, endpoints)?;

    let mut stage = Stage::start(
        StageId::DeviceIo,
        &config.instance,
        config.stages.device_io.timing(),
    )?;
    let names = stage.names().clone();
    let command_sub = stage.subscriber::<RobotCommand>(&names.robot_cmd())?;
    let override_sub = stage.subscriber::<Override>(&names.override_())?;
    let wearable_cmd_sub = stage.subscriber::<WearableCommand>(&names.wearable_cmd())?;
    let command_listener = stage.wakeup_listener(&names.robot_cmd())?;
    let state_pub = stage.publisher::<RobotState>(&names.robot_state())?;
    // The link as the health view shows it: up or down since when, the controller, its rate.
    let link_pub = stage.publisher::<RobotLink>(&names.robot_link())?;
    let state_wakeup = stage.wakeup_notifier(&names.robot_state())?;
    let wearable_pub = match wearable {
        Some(_) => Some(stage.publisher::<WearableState>(&names.wearable_state())?),
        None => None,
    };
    glide_runtime::say!(
        "glide-device-io: commands older than {} s mean freedrive",
        robot_cfg.command_deadline_s
    );
    let override_deadline_ns = robot_cfg
        .require_watchdog_override
        .then_some((robot_cfg.override_deadline_s * 1e9) as u64);
    if override_deadline_ns.is_none() {
        glide_runtime::say_err!(
            "glide-device-io: WARNING: robot.require_watchdog_override is false: a dead or silent watchdog does not stop the arm (only an active override does)"
        );
    }
    journal.event(&Event::StageStarted(StartDetails::DeviceIo {
        watchdog_override_required: robot_cfg.require_watchdog_override,
        wearable: wearable.is_some(),
    }));

    let period_s = robot.period_s();
    let period_ns = (period_s * 1e9) as u64;
    let self_paced = robot.self_paced();
    // Silence from a self-paced controller this long ends a wait; `read_state` then waits its
    // own receive timeout and reports the link lost.
    let silence = Duration::from_secs_f64(period_s * 4.0);
    let mut actuator = Actuator {
        deadline_ns: (robot_cfg.command_deadline_s * 1e9) as u64,
        override_deadline_ns,
        link_loss_fdcm: config.wearable.on_link_loss == LinkLossPolicy::Fdcm,
        last_action_kind: None,
        sent_origin: None,
        sent_since_state: None,
        measured_since_ns: 0,
        hold: guard::ReleaseHold::new(
            (config.watchdog.hold_s * 1e9) as u64,
            (robot_cfg.stale_recovery_s > 0.0).then_some(guard::BriefStale {
                recovery_ns: (robot_cfg.stale_recovery_s * 1e9) as u64,
                max_per_s: robot_cfg.stale_recoveries_per_s,
            }),
        ),
        flaps_journalled: 0,
    };
    let (mut command, mut override_, mut wearable_cmd) = (None, None, None);
    let mut summary = DeviceIoSummary::default();
    let mut counters = HealthCounters::default();
    let mut seq = 0u64;
    // Until the device has answered once, the wearer cannot be warned. Without a wearable here,
    // its link is not device-io's to judge.
    let mut wearable_link_up = wearable.is_none();
    // The robot's link is down and its driver reconnecting.
    let mut robot_down = false;
    let mut link_since_ns = monotonic_now_ns();
    // Not yet connected counts as down.
    let mut link_was_down = true;
    let mut link_seq = 0u64;
    let start_ns = monotonic_now_ns();
    let beat_ns = (config.stages.device_io.heartbeat_period_s * 1e9) as u64;
    let mut last_beat_ns = 0u64;
    let mut stream = guard::StreamMonitor::new(robot_cfg.rate_hz);
    // ROBOT_LINK_SLOW while the stream monitor finds the controller's stream wrong.
    let mut link_fault = 0u32;
    let mut stream_fault_reported = false;
    'cycles: loop {
        // Between controller cycles: wait for the next one (its state arriving on the socket,
        // or the simulated arm's clock), and send each new command the moment it comes, so it
        // makes the controller's very next cycle.
        loop {
            let now = monotonic_now_ns();
            let due = start_ns + summary.cycles * period_ns;
            if !self_paced && now >= due {
                break;
            }
            let controller = robot.ready_fd();
            // A self-paced driver without its socket is reconnecting: cycle at its period
            // meanwhile (the wearable link and the heartbeat go on).
            let timeout = match (self_paced, controller) {
                (true, Some(_)) => silence,
                (true, None) => Duration::from_secs_f64(period_s),
                (false, _) => Duration::from_nanos(due - now),
            };
            let (flow, woken) =
                stage.wait_readable(&[&command_listener], controller.as_slice(), timeout)?;
            if flow == Flow::Stop {
                break 'cycles;
            }
            if self_paced && (woken.by_fd(0) || !woken.by_listener(0)) {
                break;
            }
            if take_newest(&command_sub, &mut command) {
                take_newest(&override_sub, &mut override_);
                let action = actuator.decide(
                    command.as_ref(),
                    override_.as_ref(),
                    wearable_link_up,
                    link_fault,
                    monotonic_now_ns(),
                );
                actuator.send(
                    robot.as_mut(),
                    action,
                    command.as_ref(),
                    journal,
                    summary.cycles,
                )?;
                actuator.sent_since_state = Some(action);
            }
        }
        if stage.poll_stop() == Flow::Stop {
            break;
        }
        // The controller's state first (a real controller's clock: it waits here), then the
        // newest inputs, so this cycle's action is decided from commands as fresh as can be.
        let measured = robot.read_state();
        for notice in robot.take_notices() {
            glide_runtime::say!("glide-device-io: robot: {notice}");
            journal.event(&Event::RobotNotice { text: notice });
        }
        let measured = match measured {
            Ok(state) => {
                if robot_down {
                    // Motion resumes from this state: control's commands from before it are old.
                    robot_down = false;
                    actuator.measured_since_ns = monotonic_now_ns();
                    stream.reset();
                    journal.event(&Event::RobotLinkBack);
                }
                // A controller that streams too slowly or whose clock is wrong cannot be
                // steered at its rate: FDCM, said once per episode, device-io kept alive.
                let fault = stream.observe(
                    monotonic_now_ns(),
                    state.controller_time_s,
                    robot.states_in_last_read(),
                );
                match (fault, stream_fault_reported) {
                    (Some(f), false) => {
                        glide_runtime::say!("glide-device-io: robot: {f}; holding the arm in FDCM");
                        journal.event(&Event::RobotLinkSlow { why: f.to_string() });
                        stream_fault_reported = true;
                    }
                    (None, true) => {
                        glide_runtime::say!(
                            "glide-device-io: robot: the controller's state stream is back to its rate and its clock runs"
                        );
                        journal.event(&Event::RobotLinkRateOk);
                        stream_fault_reported = false;
                    }
                    _ => {}
                }
                // The rate is judged once a whole window of this connection has been watched;
                // the first second of a connection is judged by the watchdog's and the
                // program's own checks, as before.
                link_fault = if fault.is_some() {
                    fdcm_reason::ROBOT_LINK_SLOW
                } else {
                    0
                };
                Some(state)
            }
            Err(e @ DriverError::Reconnecting { .. }) => {
                // No state, so none is published: the supervisor and control hold FDCM on its
                // staleness, and the program's own watchdog has stopped the arm.
                if !robot_down {
                    robot_down = true;
                    journal.event(&Event::RobotLinkLost { why: e.to_string() });
                }
                // Whatever went out between cycles went nowhere.
                actuator.sent_since_state = None;
                None
            }
            Err(e) => {
                // A link its driver does not get back by itself: the controller's own watchdog
                // stops the arm, and the watchdog restarts this stage, which connects afresh.
                journal.event(&Event::RobotLinkLost { why: e.to_string() });
                return Err(Fatal::runtime(format!(
                    "robot link lost after {} cycles: {e}",
                    summary.cycles
                )));
            }
        };
        if (measured.is_none()) != link_was_down {
            link_was_down = measured.is_none();
            link_since_ns = monotonic_now_ns();
        }
        link_seq += 1;
        publish(
            &link_pub,
            RobotLink {
                stamp: Stamp {
                    seq: link_seq,
                    publish_ns: monotonic_now_ns(),
                    ..Stamp::default()
                },
                connected: u8::from(measured.is_some()),
                link_fault: if measured.is_some() { link_fault } else { 0 },
                since_ns: link_since_ns,
                controller_version: robot.controller_version().unwrap_or_default(),
                state_rate_hz: if measured.is_some() {
                    stream.rate_hz()
                } else {
                    0.0
                },
                ..RobotLink::default()
            },
        );
        take_newest(&command_sub, &mut command);
        take_newest(&override_sub, &mut override_);
        take_newest(&wearable_cmd_sub, &mut wearable_cmd);
        let now = monotonic_now_ns();
        // Without the controller this cycle is no success.
        let mut freedrive = true;
        if let Some(mut state) = measured {
            let action = actuator.decide(
                command.as_ref(),
                override_.as_ref(),
                wearable_link_up,
                link_fault,
                now,
            );
            // The action already went out since the last state, unchanged: the controller has it
            // (and its counter moved on), so this cycle need not say it again.
            if actuator.sent_since_state != Some(action) {
                actuator.send(
                    robot.as_mut(),
                    action,
                    command.as_ref(),
                    journal,
                    summary.cycles,
                )?;
            }
            actuator.sent_since_state = None;
            freedrive = matches!(action, RobotAction::Freedrive { .. });
            summary.freedrive_cycles += u64::from(freedrive);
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
            state.origin_command_sent_ns = actuator
                .sent_origin
                .filter(|(origin, _)| command.is_some_and(|c| c.stamp.origin_seq == *origin))
                .map_or(0, |(_, at)| at);
            debug_assert!(RobotMode::from_u32(state.mode).is_some());
            publish(&state_pub, state);
            let _ = state_wakeup.notify();
        }

        // A wearable command from the future, or older than the device's own link watchdog, is
        // no command: the device then warns the wearer by itself.
        let fresh_wearable = wearable_cmd.filter(|c| {
            c.stamp.publish_ns <= now
                && now - c.stamp.publish_ns < u64::from(LINK_WATCHDOG_MS) * 1_000_000 / 2
        });
        // Every FDCM drives both motors, whatever raised it (device-io's own guard too: a stale
        // command, the override, a lost robot link), so the wearer always knows.
        let fresh_wearable = fresh_wearable.map(|c| with_fdcm_motors(c, freedrive));
        if let (Some(wearable), Some(wearable_pub)) = (wearable.as_mut(), wearable_pub.as_ref()) {
            let mut wstate = wearable
                .cycle(fresh_wearable.as_ref(), period_s)
                .map_err(Fatal::runtime)?;
            for notice in wearable.take_notices() {
                glide_runtime::say!("glide-device-io: wearable: {notice}");
                journal.event(&Event::WearableNotice { text: notice });
            }
            if (wstate.link_up != 0) != wearable_link_up {
                wearable_link_up = wstate.link_up != 0;
                let policy = format!("{:?}", config.wearable.on_link_loss);
                journal.event(&if wearable_link_up {
                    Event::WearableLinkUp { policy }
                } else {
                    Event::WearableLinkLost { policy }
                });
            }
            wstate.stamp = Stamp {
                seq,
                publish_ns: monotonic_now_ns(),
                ..Stamp::default()
            };
            publish(wearable_pub, wstate);
        }

        summary.cycles += 1;
        counters.processed += 1;
        counters.succeeded += u64::from(!freedrive);
        // By time, not by cycles: a controller that streams slowly slows the cycles, and must
        // not make device-io look hung (it says what is wrong instead).
        // (The period counts from the end of the last beat, so a beat that itself took long
        // leaves the cycles their time.)
        if monotonic_now_ns().saturating_sub(last_beat_ns) >= beat_ns {
            stage.beat(counters);
            last_beat_ns = monotonic_now_ns();
        }
    }
    summary.brief_stale_recoveries = actuator.hold.brief_releases();
    journal.event(&Event::StageStopped(StageSummary::DeviceIo {
        messages: summary.cycles,
        freedrive_cycles: summary.freedrive_cycles,
    }));
    Ok(summary)
}

/// The wearable command as sent: both motors on while the arm is in freedrive.
pub fn with_fdcm_motors(mut command: WearableCommand, freedrive: bool) -> WearableCommand {
    if freedrive {
        command.motor_on = [1, 1];
    }
    command
}

#[cfg(test)]
mod fdcm_motor_tests {
    use super::*;

    #[test]
    fn every_fdcm_drives_both_motors() {
        let avoid = WearableCommand {
            motor_on: [1, 0],
            ..WearableCommand::default()
        };
        assert_eq!(with_fdcm_motors(avoid, true).motor_on, [1, 1]);
        assert_eq!(with_fdcm_motors(avoid, false).motor_on, [1, 0]);
        let free = WearableCommand::default();
        assert_eq!(with_fdcm_motors(free, true).motor_on, [1, 1]);
    }
}
