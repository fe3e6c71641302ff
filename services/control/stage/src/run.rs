//! The control loop, woken by every robot state and by every new safety verdict: judge the newest safety state, then either
//! freedrive (FDCM, with the supervisor's reasons, or because the safety state is missing,
//! stale or malformed) or the APF velocity for the task's current goal, turned into joint
//! speeds through the UR10's damped inverse Jacobian with the tool orientation held, and
//! limited in speed and acceleration *from the measured joint speeds* — so motion after FDCM,
//! a restart or a reconnect always ramps up from where the arm really is.

use std::time::Duration;

use nalgebra::Vector3;

use glide_config::WorkcellConfig;
use glide_runtime::journal::{ControlCaseName, Event, Journal, StageSummary, StartDetails};
use glide_runtime::stage::{publish, take_newest};
use glide_runtime::{Fatal, Flow, HealthCounters, Stage};
use ipc_types::{
    RobotCommand, RobotCommandKind, RobotState, SafetyState, StageId, Stamp, monotonic_now_ns,
};

use glide_control::apf::ApfCase;
use glide_control::{Controller, Decision, JOINT_ACCEL_RAD_S2};

/// What a finished run did.
#[derive(Debug, Clone, Copy, Default)]
pub struct ControlSummary {
    /// Commands published.
    pub commands: u64,
    /// Commands that were freedrive.
    pub freedrive: u64,
    /// Task cycles completed.
    pub cycles: u32,
    /// Waypoints reached, every cycle's.
    pub waypoints_reached: u64,
    /// Distance the TCP travelled, metres.
    pub tcp_path_m: f64,
}

/// The controller of this config (what the stage builds before it starts, and what
/// `--check-config` checks).
pub fn controller(config: &WorkcellConfig) -> Result<Controller, Fatal> {
    Controller::new(
        &config.control,
        &config.safety,
        config.arm_body(),
        config.robot.rate_hz,
        config.monitor_model().onset_limit(),
    )
    .map_err(|e| Fatal::bad_input(format!("config file {}: {e}", config.source_path.display())))
}

/// Runs the controller until SIGINT/SIGTERM.
pub fn run(config: &WorkcellConfig, journal: &mut Journal) -> Result<ControlSummary, Fatal> {
    let c = &config.control;
    let mut controller = controller(config)?;

    let mut stage = Stage::start(
        StageId::Control,
        &config.instance,
        config.stages.control.timing(),
    )?;
    let names = stage.names().clone();
    let robot_sub = stage.subscriber::<RobotState>(&names.robot_state())?;
    let safety_sub = stage.subscriber::<SafetyState>(&names.safety())?;
    let command_pub = stage.publisher::<RobotCommand>(&names.robot_cmd())?;
    let command_wakeup = stage.wakeup_notifier(&names.robot_cmd())?;
    let robot_listener = stage.wakeup_listener(&names.robot_state())?;
    let safety_listener = stage.wakeup_listener(&names.safety())?;
    let beat_period = Duration::from_secs_f64(config.stages.control.heartbeat_period_s);
    glide_runtime::say!(
        "glide-control: {} + {} -> {} ({} waypoints, TCP limit {} m/s)",
        names.robot_state(),
        names.safety(),
        names.robot_cmd(),
        c.waypoints_base_m.len(),
        c.max_tcp_speed_m_s
    );
    journal.event(&Event::StageStarted(StartDetails::Plain {}));

    let valid_ns = (c.command_valid_s * 1e9) as u64;
    let (mut robot, mut safety): (Option<RobotState>, Option<SafetyState>) = (None, None);
    let mut last_tcp: Option<Vector3<f64>> = None;
    let mut last_case: Option<(Option<ApfCase>, u32)> = None;
    let mut summary = ControlSummary::default();
    let mut counters = HealthCounters::default();
    let mut last_robot_seq = 0u64;
    let mut last_verdict: Option<(u64, u8, u32)> = None;
    let mut seq = 0u64;
    let mut last_beat_ns = 0u64;
    let beat_ns = (config.stages.control.heartbeat_period_s * 1e9) as u64;
    loop {
        if stage.wait_for_events(&[&robot_listener, &safety_listener], beat_period)? == Flow::Stop {
            break;
        }
        take_newest(&robot_sub, &mut robot);
        take_newest(&safety_sub, &mut safety);
        let now = monotonic_now_ns();
        if now.saturating_sub(last_beat_ns) >= beat_ns / 2 {
            stage.beat(counters);
            last_beat_ns = now;
        }
        // A command per new robot state (the robot's clock paces the controller), and one as
        // soon as the safety verdict changes (a new frame, FDCM raised or lifted), so a
        // frame's consequence does not wait for the robot's next cycle. The supervisor also
        // publishes on every robot state; those repeat the verdict and wake nothing here.
        let verdict = safety.map(|s| (s.stamp.origin_seq, s.fdcm, s.fdcm_reason));
        let new_robot = robot.is_some_and(|r| r.stamp.seq != last_robot_seq);
        if !new_robot && verdict == last_verdict {
            continue;
        }
        let Some(r) = robot else { continue };
        last_verdict = verdict;
        stage.injected_delay();
        if new_robot {
            last_robot_seq = r.stamp.seq;
            let tcp = Vector3::from(r.tcp_in_base_m);
            if let Some(prev) = last_tcp {
                summary.tcp_path_m += (tcp - prev).norm();
            }
            last_tcp = Some(tcp);
        }
        let Decision {
            kind,
            qd_rad_s: qd,
            reason,
            case,
            waypoint_reached,
        } = controller.decide(&r, safety.as_ref(), now);
        if waypoint_reached {
            summary.waypoints_reached += 1;
            journal.event(&Event::WaypointReached {
                cycles: controller.task().cycles_completed(),
            });
        }
        if last_case != Some((case, reason)) {
            let label = match case {
                None => ControlCaseName::Freedrive,
                Some(ApfCase::Position) => ControlCaseName::Position,
                Some(ApfCase::AvoidType1) => ControlCaseName::AvoidType1,
                Some(ApfCase::AvoidType2) => ControlCaseName::AvoidType2,
                Some(ApfCase::Critical) => ControlCaseName::Critical,
            };
            // Type 1 and 2 alternate cycle by cycle while going round a hand; journal only the
            // transitions that matter for safety.
            let avoiding = matches!(case, Some(ApfCase::AvoidType1 | ApfCase::AvoidType2));
            let was_avoiding = matches!(
                last_case,
                Some((Some(ApfCase::AvoidType1 | ApfCase::AvoidType2), _))
            );
            if !(avoiding && was_avoiding) {
                journal.event(&Event::ControlCase {
                    case: label,
                    reason,
                });
            }
            last_case = Some((case, reason));
        }

        seq += 1;
        let origin = safety.map(|s| s.stamp).unwrap_or_default();
        let publish_ns = monotonic_now_ns();
        let command = RobotCommand {
            stamp: Stamp {
                seq,
                origin_seq: origin.origin_seq,
                origin_capture_ns: origin.origin_capture_ns,
                input_publish_ns: r.stamp.publish_ns,
                input_received_ns: now,
                publish_ns,
            },
            kind: kind as u32,
            reason,
            joint_speed_rad_s: qd,
            joint_accel_rad_s2: JOINT_ACCEL_RAD_S2,
            valid_until_ns: publish_ns + valid_ns,
        };
        publish(&command_pub, command);
        let _ = command_wakeup.notify();
        summary.commands += 1;
        summary.freedrive += u64::from(kind == RobotCommandKind::Freedrive);
        summary.cycles = controller.task().cycles_completed();
        counters.processed += 1;
        counters.succeeded += u64::from(kind == RobotCommandKind::JointSpeed);
    }
    journal.event(&Event::StageStopped(StageSummary::Control {
        messages: summary.commands,
        freedrive_commands: summary.freedrive,
        task_cycles: summary.cycles,
        waypoints_reached: summary.waypoints_reached,
        task_waypoints: config.control.waypoints_base_m.len() as u32,
        tcp_path_m: summary.tcp_path_m,
    }));
    Ok(summary)
}
