//! The control loop, woken by every robot state and by every new safety verdict: judge the newest safety state, then either
//! freedrive (FDCM, with the supervisor's reasons, or because the safety state is missing,
//! stale or malformed) or the APF velocity for the task's current goal, turned into joint
//! speeds through the UR10's damped inverse Jacobian with the tool orientation held, and
//! limited in speed and acceleration *from the measured joint speeds* — so motion after FDCM,
//! a restart or a reconnect always ramps up from where the arm really is.

use std::time::Duration;

use nalgebra::{UnitQuaternion, Vector3};

use glide_runtime::config::WorkcellConfig;
use glide_runtime::journal::Journal;
use glide_runtime::stage::{publish, take_newest};
use glide_runtime::{Fatal, Flow, HealthCounters, Stage};
use glide_ur10::{Damping, MAX_JOINT_SPEED_RAD_S, limit_joint_speeds};
use ipc_types::{RobotCommand, RobotCommandKind, RobotState, SafetyMode, SafetyState, Stamp, StageId, fdcm_reason, monotonic_now_ns};

use crate::apf::{ApfCase, ApfParams};
use crate::whole_arm::{arm_step, closest_point};
use crate::task::Task;

/// Joint acceleration the controller commands, rad/s²: a tenth of the UR10's limit, so speed
/// changes (resuming after FDCM, avoidance) are smooth ramps, never jumps.
pub const JOINT_ACCEL_RAD_S2: f64 = 4.0;

/// What a finished run did.
#[derive(Debug, Clone, Copy, Default)]
pub struct ControlSummary {
    /// Commands published.
    pub commands: u64,
    /// Commands that were freedrive.
    pub freedrive: u64,
    /// Task cycles completed.
    pub cycles: u32,
    /// Distance the TCP travelled, metres.
    pub tcp_path_m: f64,
}

/// The APF parameters from the config.
pub fn apf_params(config: &WorkcellConfig) -> Result<ApfParams, Fatal> {
    let c = &config.control;
    let p = ApfParams {
        d_act_m: config.safety.d_act_m,
        d_at_m: config.safety.d_at_m,
        tau_per_m: c.tau_per_m,
        k_pc1_m_s: c.k_pc1_m_s,
        k_pc2_per_m: c.k_pc2_per_m,
        theta_obs_rad: c.theta_obs_rad,
        k_rep1_normal_m_s: c.k_rep1_normal_m_s,
        k_rep1_tangent_m_s: c.k_rep1_tangent_m_s,
        k_rep1_binormal_m_s: c.k_rep1_binormal_m_s,
        k_rep2_m_s: c.k_rep2_m_s,
        max_tcp_speed_m_s: c.max_tcp_speed_m_s,
    };
    p.validate().map_err(|e| Fatal::bad_input(format!("config file {}: [control]: {e}", config.source_path.display())))?;
    Ok(p)
}

/// Why the arm may not follow the APF this cycle, if it may not.
fn hold_reason(safety: Option<&SafetyState>, now_ns: u64, max_age_ns: u64) -> Option<u32> {
    let Some(s) = safety else { return Some(fdcm_reason::SAFETY_STALE | fdcm_reason::STARTING) };
    if s.stamp.publish_ns > now_ns || now_ns - s.stamp.publish_ns > max_age_ns {
        return Some(fdcm_reason::SAFETY_STALE);
    }
    let finite = [s.d_ro_m, s.speed_scale, s.protective_distance_m, s.fdcm_threshold_m]
        .iter()
        .chain(s.hand_in_base_m.iter())
        .chain(s.arm_point_base_m.iter())
        .chain(s.person_point_base_m.iter())
        .all(|v| v.is_finite());
    if SafetyMode::from_u8(s.mode).is_none() || !finite || !(0.0..=1.0).contains(&s.speed_scale) {
        return Some(fdcm_reason::BAD_DATA);
    }
    if s.fdcm != 0 {
        return Some(if s.fdcm_reason == 0 { fdcm_reason::BAD_DATA } else { s.fdcm_reason });
    }
    // Motion without a known separation would ignore the person: the supervisor never
    // releases so, and a state that says it did is malformed.
    if s.separation_known == 0 {
        return Some(fdcm_reason::BAD_DATA);
    }
    None
}

fn robot_state_ok(r: &RobotState, now_ns: u64, max_age_ns: u64) -> bool {
    let finite = r
        .q_rad
        .iter()
        .chain(r.qd_rad_s.iter())
        .chain(r.tcp_in_base_m.iter())
        .chain(r.tcp_rotation_base.iter())
        .chain(r.tcp_velocity_base_m_s.iter())
        .all(|v| v.is_finite());
    finite && r.stamp.publish_ns <= now_ns && now_ns - r.stamp.publish_ns <= max_age_ns
}

/// Runs the controller until SIGINT/SIGTERM.
pub fn run(config: &WorkcellConfig, journal: &mut Journal) -> Result<ControlSummary, Fatal> {
    let params = apf_params(config)?;
    let c = &config.control;
    let waypoints = c.waypoints_base_m.iter().map(|w| Vector3::from(*w)).collect();
    let mut task = Task::new(waypoints, c.waypoint_tolerance_m).map_err(|e| Fatal::bad_input(format!("config file {}: control.waypoints_base_m: {e}", config.source_path.display())))?;
    // The arm's body: the TCP's kinematics (the point the robot reports) and the capsules
    // whose closest point the repulsion pushes.
    let body = config.arm_body();
    let damping = Damping::default();
    let dt_s = 1.0 / config.robot.rate_hz;

    let mut stage = Stage::start(StageId::Control, &config.instance, config.stages.control.timing())?;
    let names = stage.names().clone();
    let robot_sub = stage.subscriber::<RobotState>(&names.robot_state())?;
    let safety_sub = stage.subscriber::<SafetyState>(&names.safety())?;
    let command_pub = stage.publisher::<RobotCommand>(&names.robot_cmd())?;
    let command_wakeup = stage.wakeup_notifier(&names.robot_cmd())?;
    let robot_listener = stage.wakeup_listener(&names.robot_state())?;
    let safety_listener = stage.wakeup_listener(&names.safety())?;
    let beat_period = Duration::from_secs_f64(config.stages.control.heartbeat_period_s);
    println!(
        "glide-control: {} + {} -> {} ({} waypoints, TCP limit {} m/s)",
        names.robot_state(),
        names.safety(),
        names.robot_cmd(),
        c.waypoints_base_m.len(),
        c.max_tcp_speed_m_s
    );
    journal.event("stage_started", &[]);

    let max_safety_age_ns = (c.max_safety_age_s * 1e9) as u64;
    let max_robot_age_ns = (config.safety.max_robot_state_age_s * 1e9) as u64;
    let valid_ns = (c.command_valid_s * 1e9) as u64;
    let (mut robot, mut safety): (Option<RobotState>, Option<SafetyState>) = (None, None);
    let mut hold_rotation: Option<UnitQuaternion<f64>> = None;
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
        let tcp = Vector3::from(r.tcp_in_base_m);

        let mut case = None;
        let reason = if !robot_state_ok(&r, now, max_robot_age_ns) {
            Some(fdcm_reason::ROBOT_STATE_STALE)
        } else {
            hold_reason(safety.as_ref(), now, max_safety_age_ns)
        };
        let (kind, qd, reason) = match reason {
            Some(reason) => {
                // In freedrive a person may turn the tool: hold the orientation it has when
                // motion resumes, not the one from before.
                hold_rotation = None;
                (RobotCommandKind::Freedrive, [0.0; 6], reason)
            }
            None => {
                let s = safety.unwrap_or_default();
                if task.update(tcp).is_some() {
                    journal.event("waypoint_reached", &[("cycles", task.cycles_completed().into())]);
                }
                match closest_point(&s, &body, &r) {
                    Err(()) => {
                        hold_rotation = None;
                        (RobotCommandKind::Freedrive, [0.0; 6], fdcm_reason::BAD_DATA)
                    }
                    Ok(closest) => {
                        let rotation = UnitQuaternion::from_scaled_axis(Vector3::from(r.tcp_rotation_base));
                        let hold = *hold_rotation.get_or_insert(rotation);
                        let step = arm_step(&params, &body, &damping, c.orientation_gain_per_s, &r, closest.as_ref(), s.speed_scale, task.goal(), hold);
                        case = Some(step.apf.case);
                        if step.apf.case == ApfCase::Critical {
                            hold_rotation = None;
                            (RobotCommandKind::Freedrive, [0.0; 6], fdcm_reason::HAND_TOO_CLOSE)
                        } else {
                            let qd = limit_joint_speeds(&step.qd_target_rad_s, &r.qd_rad_s, MAX_JOINT_SPEED_RAD_S, JOINT_ACCEL_RAD_S2, dt_s);
                            (RobotCommandKind::JointSpeed, qd, 0)
                        }
                    }
                }
            }
        };
        if last_case != Some((case, reason)) {
            let label = match case {
                None => "freedrive",
                Some(ApfCase::Position) => "position",
                Some(ApfCase::AvoidType1) => "avoid_type1",
                Some(ApfCase::AvoidType2) => "avoid_type2",
                Some(ApfCase::Critical) => "critical",
            };
            // Type 1 and 2 alternate cycle by cycle while going round a hand; journal only the
            // transitions that matter for safety.
            let avoiding = matches!(case, Some(ApfCase::AvoidType1 | ApfCase::AvoidType2));
            let was_avoiding = matches!(last_case, Some((Some(ApfCase::AvoidType1 | ApfCase::AvoidType2), _)));
            if !(avoiding && was_avoiding) {
                journal.event("control_case", &[("case", label.into()), ("reason", reason.into())]);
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
        summary.cycles = task.cycles_completed();
        counters.processed += 1;
        counters.succeeded += u64::from(kind == RobotCommandKind::JointSpeed);
    }
    journal.event(
        "stage_stopped",
        &[
            ("messages", summary.commands.into()),
            ("freedrive_commands", summary.freedrive.into()),
            ("task_cycles", summary.cycles.into()),
            ("tcp_path_m", summary.tcp_path_m.into()),
        ],
    );
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn safety(publish_ns: u64, fdcm: bool, reason: u32) -> SafetyState {
        SafetyState {
            stamp: Stamp { publish_ns, ..Stamp::default() },
            mode: SafetyMode::Free as u8,
            fdcm: u8::from(fdcm),
            fdcm_reason: reason,
            d_ro_m: 0.5,
            separation_known: 1,
            speed_scale: 1.0,
            ..SafetyState::default()
        }
    }

    #[test]
    fn the_arm_moves_only_on_a_fresh_clean_safety_state() {
        let max_age = 50 * MS;
        assert_eq!(hold_reason(None, 100 * MS, max_age), Some(fdcm_reason::SAFETY_STALE | fdcm_reason::STARTING));
        assert_eq!(hold_reason(Some(&safety(100 * MS, false, 0)), 120 * MS, max_age), None);
        assert_eq!(hold_reason(Some(&safety(100 * MS, false, 0)), 151 * MS, max_age), Some(fdcm_reason::SAFETY_STALE));
        assert_eq!(hold_reason(Some(&safety(100 * MS, false, 0)), 99 * MS, max_age), Some(fdcm_reason::SAFETY_STALE));
        assert_eq!(hold_reason(Some(&safety(100 * MS, true, fdcm_reason::MARKER_LOST)), 110 * MS, max_age), Some(fdcm_reason::MARKER_LOST));
        // FDCM without a reason is malformed, and still FDCM.
        assert_eq!(hold_reason(Some(&safety(100 * MS, true, 0)), 110 * MS, max_age), Some(fdcm_reason::BAD_DATA));
        let mut nan = safety(100 * MS, false, 0);
        nan.d_ro_m = f64::NAN;
        assert_eq!(hold_reason(Some(&nan), 110 * MS, max_age), Some(fdcm_reason::BAD_DATA));
        let mut unknown_separation = safety(100 * MS, false, 0);
        unknown_separation.separation_known = 0;
        assert_eq!(hold_reason(Some(&unknown_separation), 110 * MS, max_age), Some(fdcm_reason::BAD_DATA));
        let mut scale = safety(100 * MS, false, 0);
        scale.speed_scale = 1.5;
        assert_eq!(hold_reason(Some(&scale), 110 * MS, max_age), Some(fdcm_reason::BAD_DATA));
        let mut unknown = safety(100 * MS, false, 0);
        unknown.mode = 9;
        assert_eq!(hold_reason(Some(&unknown), 110 * MS, max_age), Some(fdcm_reason::BAD_DATA));
    }

    #[test]
    fn a_stale_or_malformed_robot_state_is_refused() {
        let mut r = RobotState { stamp: Stamp { publish_ns: 100 * MS, ..Stamp::default() }, ..RobotState::default() };
        assert!(robot_state_ok(&r, 110 * MS, 50 * MS));
        assert!(!robot_state_ok(&r, 151 * MS, 50 * MS));
        r.qd_rad_s[3] = f64::INFINITY;
        assert!(!robot_state_ok(&r, 110 * MS, 50 * MS));
        r.qd_rad_s[3] = 0.0;
        r.tcp_rotation_base[1] = f64::NAN;
        assert!(!robot_state_ok(&r, 110 * MS, 50 * MS));
    }
}
