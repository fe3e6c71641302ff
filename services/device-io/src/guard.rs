//! What the robot may do this cycle, decided from the newest command, the watchdog's
//! override and the clock — and nothing else. A command that is missing, expired, malformed or
//! overridden means Free Drive Control Mode, whatever any other process thinks.

use ipc_types::{Override, RobotCommand, RobotCommandKind, fdcm_reason};

/// What the robot driver is told to do.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RobotAction {
    /// Follow these joint speeds (rad/s), reaching them at most at `accel_rad_s2`.
    JointSpeed {
        /// Targets, joints 1–6, rad/s.
        qd_rad_s: [f64; 6],
        /// Acceleration bound, rad/s².
        accel_rad_s2: f64,
    },
    /// Free Drive Control Mode, for the given [`fdcm_reason`] bits.
    Freedrive {
        /// Why.
        reason: u32,
    },
    /// Decelerate to standstill.
    Stop {
        /// Why (the controller's bits).
        reason: u32,
    },
}

/// Decides the action from the newest command and override at `now_ns`.
///
/// `command_deadline_ns` bounds a command's age by its publish time in addition to its own
/// `valid_until_ns`, so a controller with a wrong clock cannot keep the robot moving.
/// `override_deadline_ns`, when given, makes the watchdog's override mandatory: a missing one,
/// or one older than that (a dead or hung watchdog), means freedrive as much as an active one.
pub fn decide(
    command: Option<&RobotCommand>,
    override_: Option<&Override>,
    now_ns: u64,
    command_deadline_ns: u64,
    override_deadline_ns: Option<u64>,
) -> RobotAction {
    if override_.is_some_and(|o| o.force_fdcm != 0) {
        return RobotAction::Freedrive { reason: fdcm_reason::OVERRIDE };
    }
    if let Some(deadline) = override_deadline_ns {
        let fresh = override_.is_some_and(|o| o.stamp.publish_ns <= now_ns && now_ns - o.stamp.publish_ns <= deadline);
        if !fresh {
            return RobotAction::Freedrive { reason: fdcm_reason::WATCHDOG_STALE };
        }
    }
    let Some(c) = command else {
        return RobotAction::Freedrive { reason: fdcm_reason::COMMAND_STALE | fdcm_reason::STARTING };
    };
    let expired = now_ns > c.valid_until_ns || now_ns.saturating_sub(c.stamp.publish_ns) > command_deadline_ns || c.stamp.publish_ns > now_ns;
    if expired {
        return RobotAction::Freedrive { reason: fdcm_reason::COMMAND_STALE };
    }
    match RobotCommandKind::from_u32(c.kind) {
        Some(RobotCommandKind::JointSpeed) => {
            let finite = c.joint_speed_rad_s.iter().all(|v| v.is_finite()) && c.joint_accel_rad_s2.is_finite() && c.joint_accel_rad_s2 > 0.0;
            if finite {
                RobotAction::JointSpeed { qd_rad_s: c.joint_speed_rad_s, accel_rad_s2: c.joint_accel_rad_s2 }
            } else {
                RobotAction::Freedrive { reason: fdcm_reason::BAD_DATA }
            }
        }
        Some(RobotCommandKind::Freedrive) => RobotAction::Freedrive { reason: c.reason },
        Some(RobotCommandKind::Stop) => RobotAction::Stop { reason: c.reason },
        None => RobotAction::Freedrive { reason: fdcm_reason::BAD_DATA },
    }
}

/// Whether `command` is a speed command computed from a robot state published before
/// `measured_since_ns` (the first state after the robot's link came back): acting on it would
/// resume the motion of before the loss instead of starting from the arm as measured now.
pub fn predates(command: &RobotCommand, measured_since_ns: u64) -> bool {
    RobotCommandKind::from_u32(command.kind) == Some(RobotCommandKind::JointSpeed) && command.stamp.input_publish_ns < measured_since_ns
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::Stamp;

    const MS: u64 = 1_000_000;

    fn speed_command(publish_ns: u64, valid_for_ns: u64) -> RobotCommand {
        RobotCommand {
            stamp: Stamp { publish_ns, ..Stamp::default() },
            kind: RobotCommandKind::JointSpeed as u32,
            reason: 0,
            joint_speed_rad_s: [0.1, -0.2, 0.0, 0.0, 0.0, 0.05],
            joint_accel_rad_s2: 2.0,
            valid_until_ns: publish_ns + valid_for_ns,
        }
    }

    #[test]
    fn a_fresh_command_is_followed() {
        let c = speed_command(1000 * MS, 20 * MS);
        assert_eq!(
            decide(Some(&c), None, 1010 * MS, 50 * MS, None),
            RobotAction::JointSpeed { qd_rad_s: c.joint_speed_rad_s, accel_rad_s2: 2.0 }
        );
    }

    #[test]
    fn missing_expired_or_future_commands_mean_freedrive() {
        assert!(matches!(decide(None, None, 5, 50 * MS, None), RobotAction::Freedrive { reason } if reason & fdcm_reason::COMMAND_STALE != 0));
        let c = speed_command(1000 * MS, 20 * MS);
        // 21 ms later: past its own validity.
        assert_eq!(decide(Some(&c), None, 1021 * MS, 50 * MS, None), RobotAction::Freedrive { reason: fdcm_reason::COMMAND_STALE });
        // A long validity cannot outlast the device-side deadline.
        let long = speed_command(1000 * MS, 10_000 * MS);
        assert_eq!(decide(Some(&long), None, 1051 * MS, 50 * MS, None), RobotAction::Freedrive { reason: fdcm_reason::COMMAND_STALE });
        // Published "in the future": a clock that is not ours.
        assert_eq!(decide(Some(&c), None, 999 * MS, 50 * MS, None), RobotAction::Freedrive { reason: fdcm_reason::COMMAND_STALE });
    }

    #[test]
    fn override_and_bad_data_mean_freedrive() {
        let c = speed_command(1000 * MS, 20 * MS);
        let o = Override { force_fdcm: 1, ..Override::default() };
        assert_eq!(decide(Some(&c), Some(&o), 1001 * MS, 50 * MS, None), RobotAction::Freedrive { reason: fdcm_reason::OVERRIDE });
        let released = Override::default();
        assert!(matches!(decide(Some(&c), Some(&released), 1001 * MS, 50 * MS, None), RobotAction::JointSpeed { .. }));
        let mut nan = c;
        nan.joint_speed_rad_s[2] = f64::NAN;
        assert_eq!(decide(Some(&nan), None, 1001 * MS, 50 * MS, None), RobotAction::Freedrive { reason: fdcm_reason::BAD_DATA });
        let mut unknown = c;
        unknown.kind = 99;
        assert_eq!(decide(Some(&unknown), None, 1001 * MS, 50 * MS, None), RobotAction::Freedrive { reason: fdcm_reason::BAD_DATA });
        // A mandatory override: missing or stale means freedrive; fresh and released lets the
        // command through.
        let watchdog = Some(100 * MS);
        assert_eq!(decide(Some(&c), None, 1001 * MS, 50 * MS, watchdog), RobotAction::Freedrive { reason: fdcm_reason::WATCHDOG_STALE });
        let fresh = Override { stamp: Stamp { publish_ns: 950 * MS, ..Stamp::default() }, ..Override::default() };
        assert!(matches!(decide(Some(&c), Some(&fresh), 1001 * MS, 50 * MS, watchdog), RobotAction::JointSpeed { .. }));
        let old = Override { stamp: Stamp { publish_ns: 900 * MS, ..Stamp::default() }, ..Override::default() };
        assert_eq!(decide(Some(&c), Some(&old), 1001 * MS, 50 * MS, watchdog), RobotAction::Freedrive { reason: fdcm_reason::WATCHDOG_STALE });
        let mut stop = c;
        stop.kind = RobotCommandKind::Stop as u32;
        stop.reason = fdcm_reason::SAFETY_STALE;
        assert_eq!(decide(Some(&stop), None, 1001 * MS, 50 * MS, None), RobotAction::Stop { reason: fdcm_reason::SAFETY_STALE });
    }

    #[test]
    fn speed_commands_from_before_a_reconnection_predate_it() {
        let mut c = speed_command(100 * MS, 20 * MS);
        c.stamp.input_publish_ns = 90 * MS;
        assert!(predates(&c, 95 * MS), "computed from a state before the link came back");
        assert!(!predates(&c, 90 * MS) && !predates(&c, 0), "computed from a state since");
        // Freedrive and stop commands are safe whatever they were computed from.
        c.kind = RobotCommandKind::Freedrive as u32;
        assert!(!predates(&c, 95 * MS));
    }
}
