//! The paper's four safety modes (§II-C, design.md "The four modes") with the FDCM hysteresis,
//! and the vibration motors each mode drives.
//!
//! | mode | condition | FDCM | motors (left, right) |
//! |---|---|---|---|
//! | 1 Free | `d_RO > d_AT` | no | off, off |
//! | 2 Avoid | `d_ACT < d_RO ≤ d_AT` | no | on, off |
//! | 3 Critical | `d_RO ≤ d_ACT`, or not yet `> d_DCT` since | yes | on, on |
//! | 4 Lost | marker not visible, stale, poor or malformed | yes | on, on |
//!
//! The machine is pure: no IPC and no clock of its own; the caller passes `CLOCK_MONOTONIC`
//! nanoseconds in with every update. The rule behind every branch is **when in doubt, FDCM**,
//! and every FDCM carries the [`fdcm_reason`] bits that say why.
//!
//! Choices this module makes beyond the paper (documented so a reviewer can disagree):
//! - A hand that is usable while the robot state is not (missing, stale, malformed) gives mode
//!   **Critical** with no `d_RO`: the distance is unknown, so it is treated as the worst case.
//!   The reason bits then say `ROBOT_STATE_STALE` / `BAD_DATA`, not `HAND_TOO_CLOSE`.
//! - The `d_DCT` hysteresis latch is set by any `d_RO ≤ d_ACT` and released only by a
//!   distance `> d_DCT` computed from a fresh, well-formed hand *and* robot state. A lost
//!   marker or a stale robot state in between does not release it; while it holds,
//!   `HAND_TOO_CLOSE` is reported alongside whatever else holds.
//! - Time going backwards means the clock passed in (`now_ns` below the highest seen), or a
//!   message stamp below the highest seen from the same source, or a stamp in the future.
//!   Each is `BAD_DATA` for that update. A stamp of 0 ("not set") cannot prove freshness and
//!   counts as stale.

use ipc_types::{
    HandObservation, ObservationStatus, RobotMode, RobotState, SafetyMode, fdcm_reason,
};

/// Thresholds and trust limits of the mode machine.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyParams {
    /// `d_ACT`: at or below this TCP–hand distance FDCM starts (paper: 0.10 m), metres.
    pub d_act_m: f64,
    /// `d_AT`: at or below this distance the avoidance controller and one motor run (paper:
    /// 0.30 m), metres.
    pub d_at_m: f64,
    /// `d_DCT`: FDCM entered for a close hand ends only beyond this distance (design: 0.15 m),
    /// metres.
    pub d_dct_m: f64,
    /// Oldest hand observation to act on, measured from its frame's capture time, seconds.
    pub max_hand_age_s: f64,
    /// Oldest robot state to act on, measured from its publish time, seconds.
    pub max_robot_state_age_s: f64,
    /// Observations with a lower confidence are treated as a lost marker, in [0, 1).
    pub min_confidence: f64,
}

impl Default for SafetyParams {
    /// The paper's collaborative-task thresholds and the design's hysteresis; ages for a 30 Hz
    /// camera (a few frames) and a 125 Hz robot (a few cycles).
    fn default() -> Self {
        Self {
            d_act_m: 0.10,
            d_at_m: 0.30,
            d_dct_m: 0.15,
            max_hand_age_s: 0.2,
            max_robot_state_age_s: 0.05,
            min_confidence: 0.1,
        }
    }
}

/// A [`SafetyParams`] field that breaks its rule.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SafetyParamError {
    /// The field is NaN or infinite.
    #[error("safety parameter {field} = {value} must be a finite number")]
    NotFinite {
        /// The field's name.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// The field must be strictly positive.
    #[error("safety parameter {field} = {value} must be greater than 0")]
    NotPositive {
        /// The field's name.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// The field must be strictly greater than another one.
    #[error("safety parameter {field} = {value} must be greater than {other} = {other_value}")]
    NotGreaterThan {
        /// The field's name.
        field: &'static str,
        /// Its value.
        value: f64,
        /// The field it must exceed.
        other: &'static str,
        /// That field's value.
        other_value: f64,
    },
    /// `min_confidence` outside [0, 1): 1 or more would reject every observation.
    #[error("safety parameter min_confidence = {value} must be in [0, 1)")]
    ConfidenceOutOfRange {
        /// Its value.
        value: f64,
    },
}

impl SafetyParams {
    /// Checks the rules: `0 < d_act_m < d_dct_m`, `d_act_m < d_at_m`, both ages finite and
    /// `> 0`, `min_confidence` in [0, 1), every field finite.
    pub fn validate(&self) -> Result<(), SafetyParamError> {
        let fields = [
            ("d_act_m", self.d_act_m),
            ("d_at_m", self.d_at_m),
            ("d_dct_m", self.d_dct_m),
            ("max_hand_age_s", self.max_hand_age_s),
            ("max_robot_state_age_s", self.max_robot_state_age_s),
            ("min_confidence", self.min_confidence),
        ];
        for (field, value) in fields {
            if !value.is_finite() {
                return Err(SafetyParamError::NotFinite { field, value });
            }
        }
        for (field, value) in [
            ("d_act_m", self.d_act_m),
            ("max_hand_age_s", self.max_hand_age_s),
            ("max_robot_state_age_s", self.max_robot_state_age_s),
        ] {
            if value <= 0.0 {
                return Err(SafetyParamError::NotPositive { field, value });
            }
        }
        // Without d_DCT > d_ACT there is no hysteresis band and FDCM would chatter at d_ACT.
        if self.d_dct_m <= self.d_act_m {
            return Err(SafetyParamError::NotGreaterThan {
                field: "d_dct_m",
                value: self.d_dct_m,
                other: "d_act_m",
                other_value: self.d_act_m,
            });
        }
        if self.d_at_m <= self.d_act_m {
            return Err(SafetyParamError::NotGreaterThan {
                field: "d_at_m",
                value: self.d_at_m,
                other: "d_act_m",
                other_value: self.d_act_m,
            });
        }
        if !(0.0..1.0).contains(&self.min_confidence) {
            return Err(SafetyParamError::ConfidenceOutOfRange {
                value: self.min_confidence,
            });
        }
        Ok(())
    }
}

/// What one update sees. The references are the latest message of each kind, however old.
#[derive(Debug, Clone, Copy)]
pub struct Inputs<'a> {
    /// `CLOCK_MONOTONIC` now, ns.
    pub now_ns: u64,
    /// The latest hand observation, if any has arrived.
    pub hand: Option<&'a HandObservation>,
    /// The latest robot state, if any has arrived.
    pub robot: Option<&'a RobotState>,
    /// True while the watchdog forces FDCM.
    pub override_active: bool,
}

/// The decision of one update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Verdict {
    /// The paper's mode.
    pub mode: SafetyMode,
    /// True when the robot must be in Free Drive Control Mode.
    pub fdcm: bool,
    /// The [`fdcm_reason`] bits that hold; 0 exactly when `fdcm` is false.
    pub fdcm_reason: u32,
    /// When the current FDCM episode began (the caller's clock), ns; 0 when not in FDCM.
    pub fdcm_since_ns: u64,
    /// `d_RO = |tcp − hand|`, metres, when both were fresh and well-formed.
    pub d_ro_m: Option<f64>,
    /// The hand point used, base frame, metres (a fresh, usable observation only).
    pub hand_in_base_m: Option<[f64; 3]>,
    /// The TCP position used, base frame, metres (a fresh, well-formed robot state only).
    pub tcp_in_base_m: Option<[f64; 3]>,
    /// Vibration motors (left, right), see [`motors_for_mode`].
    pub motors_on: [bool; 2],
}

/// The vibration motors (left, right) each mode drives (paper §III): none when free, one (the
/// left) in the avoidance region, both when the robot is stopped (critical or marker lost).
pub fn motors_for_mode(mode: SafetyMode) -> [bool; 2] {
    match mode {
        SafetyMode::Free => [false, false],
        SafetyMode::Avoid => [true, false],
        SafetyMode::Critical | SafetyMode::Lost => [true, true],
    }
}

/// The safety mode machine: the paper's four modes, FDCM with the `d_DCT` hysteresis, and the
/// trust checks on its inputs.
#[derive(Debug, Clone)]
pub struct ModeMachine {
    params: SafetyParams,
    /// `max_hand_age_s` in ns, so the limit compares exactly (an age equal to it is fresh).
    max_hand_age_ns: u64,
    /// `max_robot_state_age_s` in ns.
    max_robot_state_age_ns: u64,
    /// Highest `now_ns` seen: the clock must not go backwards.
    clock_ns: Option<u64>,
    /// Highest hand capture time accepted (not in the future).
    last_hand_capture_ns: Option<u64>,
    /// Highest robot-state publish time accepted (not in the future).
    last_robot_publish_ns: Option<u64>,
    /// The hand came within `d_ACT` and has not yet been seen beyond `d_DCT`.
    too_close_latched: bool,
    /// Start of the current FDCM episode.
    fdcm_since_ns: Option<u64>,
}

/// One input's assessment: the position it contributes when trusted, otherwise the reason bits
/// that say why not.
struct Assessed {
    position_base_m: Option<[f64; 3]>,
    reason: u32,
}

/// Seconds to whole nanoseconds; validated, finite and positive, so the saturating cast only
/// clamps absurdly long limits.
fn seconds_to_ns(s: f64) -> u64 {
    (s * 1e9).round() as u64
}

/// Every floating-point field of a hand observation.
fn hand_numbers(h: &HandObservation) -> impl Iterator<Item = f64> + '_ {
    h.marker_in_cam_m
        .iter()
        .chain(h.marker_rotation_cam.iter())
        .chain(h.hand_in_base_m.iter())
        .chain(h.marker_rotation_base.iter())
        .copied()
        .chain([
            h.inclination_x_rad,
            h.inclination_y_rad,
            h.reprojection_error_px,
            h.alternate_reprojection_error_px,
            h.ambiguity_ratio,
            h.marker_size_px,
            h.confidence,
        ])
}

/// Every floating-point field of a robot state.
fn robot_numbers(r: &RobotState) -> impl Iterator<Item = f64> + '_ {
    std::iter::once(r.controller_time_s)
        .chain(r.q_rad.iter().copied())
        .chain(r.qd_rad_s.iter().copied())
        .chain(r.tcp_in_base_m.iter().copied())
        .chain(r.tcp_rotation_base.iter().copied())
        .chain(r.tcp_velocity_base_m_s.iter().copied())
}

/// Checks a message stamp against the clock, the source's previous stamp and the age limit.
/// Returns the reason bits (0: fresh) and whether the stamp may advance the source's
/// high-water mark.
fn check_stamp(
    stamp_ns: u64,
    now_ns: u64,
    last_ns: Option<u64>,
    max_age_ns: u64,
    stale_bit: u32,
) -> (u32, bool) {
    if stamp_ns == 0 {
        // "Not set": its age cannot be known, so it cannot be shown fresh.
        return (stale_bit, false);
    }
    if stamp_ns > now_ns {
        // From the future: a clock that is not ours, or a corrupt stamp.
        return (fdcm_reason::BAD_DATA, false);
    }
    if last_ns.is_some_and(|last| stamp_ns < last) {
        // Older than one already accepted from the same source: time went backwards.
        return (fdcm_reason::BAD_DATA, false);
    }
    let reason = if now_ns - stamp_ns > max_age_ns {
        stale_bit
    } else {
        0
    };
    (reason, true)
}

impl ModeMachine {
    /// A machine in its start state (no FDCM episode yet, hysteresis released). Its first
    /// update without inputs is FDCM like any other.
    pub fn new(params: SafetyParams) -> Result<Self, SafetyParamError> {
        params.validate()?;
        Ok(Self {
            params,
            max_hand_age_ns: seconds_to_ns(params.max_hand_age_s),
            max_robot_state_age_ns: seconds_to_ns(params.max_robot_state_age_s),
            clock_ns: None,
            last_hand_capture_ns: None,
            last_robot_publish_ns: None,
            too_close_latched: false,
            fdcm_since_ns: None,
        })
    }

    /// The parameters in force.
    pub fn params(&self) -> &SafetyParams {
        &self.params
    }

    /// True while the `d_DCT` hysteresis holds FDCM for a hand that came too close.
    pub fn too_close_latched(&self) -> bool {
        self.too_close_latched
    }

    /// Decides the mode, FDCM and motors from the latest inputs.
    pub fn update(&mut self, inputs: &Inputs<'_>) -> Verdict {
        let now_ns = inputs.now_ns;
        let mut reason = 0u32;

        // The clock itself: 0 is "not set", and CLOCK_MONOTONIC never goes backwards.
        if now_ns == 0 || self.clock_ns.is_some_and(|c| now_ns < c) {
            reason |= fdcm_reason::BAD_DATA;
        }
        let clock_ns = now_ns.max(self.clock_ns.unwrap_or(0));
        self.clock_ns = Some(clock_ns);

        let hand = self.assess_hand(inputs.hand, now_ns);
        let robot = self.assess_robot(inputs.robot, now_ns);
        reason |= hand.reason | robot.reason;

        let mut d_ro_m = None;
        if let (Some(h), Some(t)) = (hand.position_base_m, robot.position_base_m) {
            let d = ((t[0] - h[0]).powi(2) + (t[1] - h[1]).powi(2) + (t[2] - h[2]).powi(2)).sqrt();
            if d.is_finite() {
                d_ro_m = Some(d);
            } else {
                // Finite inputs can still overflow (e.g. 1e200 m): not a distance to act on.
                reason |= fdcm_reason::BAD_DATA;
            }
        }

        // Hysteresis (paper Case 3): enter at d ≤ d_ACT, leave only at d > d_DCT. Only a
        // distance from trusted inputs moves the latch (d_ro_m exists only then).
        if let Some(d) = d_ro_m {
            if d <= self.params.d_act_m {
                self.too_close_latched = true;
            } else if d > self.params.d_dct_m {
                self.too_close_latched = false;
            }
        }
        if self.too_close_latched {
            reason |= fdcm_reason::HAND_TOO_CLOSE;
        }

        let mode = match (hand.position_base_m, d_ro_m) {
            (None, _) => SafetyMode::Lost,
            // Hand known, distance not (robot state untrusted): assume the worst.
            (Some(_), None) => SafetyMode::Critical,
            (Some(_), Some(_)) if self.too_close_latched => SafetyMode::Critical,
            (Some(_), Some(d)) if d <= self.params.d_at_m => SafetyMode::Avoid,
            (Some(_), Some(_)) => SafetyMode::Free,
        };

        if inputs.override_active {
            reason |= fdcm_reason::OVERRIDE;
        }

        let fdcm = reason != 0;
        let fdcm_since_ns = if fdcm {
            // 0 means "not in FDCM" on the wire, so an episode starting at a clock of 0 (itself
            // bad data) is stamped 1.
            *self.fdcm_since_ns.get_or_insert(clock_ns.max(1))
        } else {
            self.fdcm_since_ns = None;
            0
        };

        Verdict {
            mode,
            fdcm,
            fdcm_reason: reason,
            fdcm_since_ns,
            d_ro_m,
            hand_in_base_m: hand.position_base_m,
            tcp_in_base_m: robot.position_base_m,
            motors_on: motors_for_mode(mode),
        }
    }

    /// The hand point if the observation is visible, well-formed, confident and fresh.
    fn assess_hand(&mut self, hand: Option<&HandObservation>, now_ns: u64) -> Assessed {
        let Some(h) = hand else {
            return Assessed {
                position_base_m: None,
                reason: fdcm_reason::MARKER_LOST,
            };
        };
        let mut reason = 0;
        if !hand_numbers(h).all(f64::is_finite) {
            reason |= fdcm_reason::BAD_DATA;
        }
        let visible = h.visible != 0;
        match h.status() {
            None => reason |= fdcm_reason::BAD_DATA,
            // The flag and the status must agree; a message that contradicts itself is corrupt.
            Some(ObservationStatus::Visible) if !visible => reason |= fdcm_reason::BAD_DATA,
            Some(ObservationStatus::Visible) => {}
            Some(_) if visible => reason |= fdcm_reason::BAD_DATA,
            Some(_) => reason |= fdcm_reason::MARKER_LOST,
        }
        if visible && h.confidence.is_finite() {
            if !(0.0..=1.0).contains(&h.confidence) {
                reason |= fdcm_reason::BAD_DATA;
            } else if h.confidence < self.params.min_confidence {
                // Too doubtful to locate the hand with: as good as not seen.
                reason |= fdcm_reason::MARKER_LOST;
            }
        }
        let (stamp_reason, accept) = check_stamp(
            h.stamp.origin_capture_ns,
            now_ns,
            self.last_hand_capture_ns,
            self.max_hand_age_ns,
            fdcm_reason::HAND_STALE,
        );
        reason |= stamp_reason;
        if accept {
            self.last_hand_capture_ns = Some(h.stamp.origin_capture_ns);
        }
        // Belt and braces: the contract's own predicate must agree.
        if reason == 0 && !h.is_usable() {
            reason |= fdcm_reason::BAD_DATA;
        }
        Assessed {
            position_base_m: (reason == 0).then_some(h.hand_in_base_m),
            reason,
        }
    }

    /// The TCP position if the robot state is fresh and well-formed.
    fn assess_robot(&mut self, robot: Option<&RobotState>, now_ns: u64) -> Assessed {
        let Some(r) = robot else {
            return Assessed {
                position_base_m: None,
                reason: fdcm_reason::ROBOT_STATE_STALE,
            };
        };
        let mut reason = 0;
        if !robot_numbers(r).all(f64::is_finite) {
            reason |= fdcm_reason::BAD_DATA;
        }
        // An unknown robot mode is a message this version cannot read. (What a known mode such
        // as Fault means for motion is the control stage's business, not the distance's.)
        if RobotMode::from_u32(r.mode).is_none() {
            reason |= fdcm_reason::BAD_DATA;
        }
        let (stamp_reason, accept) = check_stamp(
            r.stamp.publish_ns,
            now_ns,
            self.last_robot_publish_ns,
            self.max_robot_state_age_ns,
            fdcm_reason::ROBOT_STATE_STALE,
        );
        reason |= stamp_reason;
        if accept {
            self.last_robot_publish_ns = Some(r.stamp.publish_ns);
        }
        Assessed {
            position_base_m: (reason == 0).then_some(r.tcp_in_base_m),
            reason,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::Stamp;
    use ipc_types::fdcm_reason::*;

    const T0: u64 = 10_000_000_000; // 10 s of monotonic time
    const MS: u64 = 1_000_000;

    fn machine() -> ModeMachine {
        match ModeMachine::new(SafetyParams::default()) {
            Ok(m) => m,
            Err(e) => panic!("default params rejected: {e}"),
        }
    }

    /// A visible, confident hand captured at `capture_ns`.
    fn hand_at(p: [f64; 3], capture_ns: u64) -> HandObservation {
        HandObservation {
            stamp: Stamp {
                origin_capture_ns: capture_ns,
                publish_ns: capture_ns,
                ..Stamp::default()
            },
            status: ObservationStatus::Visible as u32,
            visible: 1,
            hand_in_base_m: p,
            marker_in_cam_m: [0.0, 0.0, 1.0],
            confidence: 0.9,
            ..HandObservation::default()
        }
    }

    fn robot_at(p: [f64; 3], publish_ns: u64) -> RobotState {
        RobotState {
            stamp: Stamp {
                publish_ns,
                ..Stamp::default()
            },
            mode: RobotMode::Running as u32,
            tcp_in_base_m: p,
            ..RobotState::default()
        }
    }

    /// One update with a hand at `d` metres along x from a TCP at the origin, both fresh.
    fn step(m: &mut ModeMachine, now: u64, d: f64) -> Verdict {
        let h = hand_at([d, 0.0, 0.0], now);
        let r = robot_at([0.0; 3], now);
        m.update(&Inputs {
            now_ns: now,
            hand: Some(&h),
            robot: Some(&r),
            override_active: false,
        })
    }

    fn run(
        m: &mut ModeMachine,
        now: u64,
        h: Option<&HandObservation>,
        r: Option<&RobotState>,
    ) -> Verdict {
        m.update(&Inputs {
            now_ns: now,
            hand: h,
            robot: r,
            override_active: false,
        })
    }

    #[test]
    fn mode_boundaries_exactly() {
        // Along one axis from the origin the distance is exactly |d| (sqrt(d²) = |d| in IEEE).
        let cases = [
            (0.0, SafetyMode::Critical),
            (0.05, SafetyMode::Critical),
            (0.10, SafetyMode::Critical),
            (0.1001, SafetyMode::Avoid),
            (0.20, SafetyMode::Avoid),
            (0.30, SafetyMode::Avoid),
            (0.3001, SafetyMode::Free),
            (2.0, SafetyMode::Free),
        ];
        for (d, want) in cases {
            // A fresh machine each time, so no hysteresis from the previous case.
            let v = step(&mut machine(), T0, d);
            assert_eq!(v.mode, want, "d = {d}");
            assert_eq!(v.d_ro_m, Some(d), "d = {d}");
            let critical = want == SafetyMode::Critical;
            assert_eq!(v.fdcm, critical, "d = {d}");
            assert_eq!(
                v.fdcm_reason,
                if critical { HAND_TOO_CLOSE } else { 0 },
                "d = {d}"
            );
            assert_eq!(v.motors_on, motors_for_mode(want), "d = {d}");
        }
    }

    #[test]
    fn distance_is_euclidean_in_base_frame() {
        // A 3-4-5 triangle scaled by 1/16: dx = 0.1875, dy = 0.25 → 0.3125 m, all exact in binary.
        let mut m = machine();
        let h = hand_at([0.6875, 0.0, 1.0], T0);
        let r = robot_at([0.5, -0.25, 1.0], T0);
        let v = run(&mut m, T0, Some(&h), Some(&r));
        assert_eq!(v.d_ro_m, Some(0.3125));
        assert_eq!(v.mode, SafetyMode::Free);
        assert_eq!(v.hand_in_base_m, Some([0.6875, 0.0, 1.0]));
        assert_eq!(v.tcp_in_base_m, Some([0.5, -0.25, 1.0]));
        assert!(!v.fdcm);
        assert_eq!(v.fdcm_since_ns, 0);
    }

    #[test]
    fn hysteresis_sequence() {
        let mut m = machine();
        let v = step(&mut m, T0, 0.25);
        assert_eq!(
            (v.mode, v.fdcm, v.fdcm_reason),
            (SafetyMode::Avoid, false, 0)
        );

        let v = step(&mut m, T0 + 10 * MS, 0.09);
        assert_eq!(
            (v.mode, v.fdcm, v.fdcm_reason),
            (SafetyMode::Critical, true, HAND_TOO_CLOSE)
        );
        assert_eq!(v.fdcm_since_ns, T0 + 10 * MS);

        // Between d_ACT and d_DCT after being critical: still critical.
        for (k, d) in [(2, 0.12), (3, 0.149), (4, 0.15)] {
            let v = step(&mut m, T0 + k * 10 * MS, d);
            assert_eq!(
                (v.mode, v.fdcm, v.fdcm_reason),
                (SafetyMode::Critical, true, HAND_TOO_CLOSE),
                "d = {d}"
            );
            assert_eq!(v.motors_on, [true, true]);
            assert_eq!(v.fdcm_since_ns, T0 + 10 * MS, "d = {d}");
        }

        let v = step(&mut m, T0 + 50 * MS, 0.151);
        assert_eq!(
            (v.mode, v.fdcm, v.fdcm_reason),
            (SafetyMode::Avoid, false, 0)
        );
        assert_eq!(v.fdcm_since_ns, 0);
        assert_eq!(v.motors_on, [true, false]);

        // Released: 0.12 is plain avoidance again, no FDCM.
        let v = step(&mut m, T0 + 60 * MS, 0.12);
        assert_eq!((v.mode, v.fdcm), (SafetyMode::Avoid, false));
    }

    #[test]
    fn hysteresis_survives_a_lost_marker() {
        let mut m = machine();
        step(&mut m, T0, 0.08);
        let r = robot_at([0.0; 3], T0 + 10 * MS);
        let v = run(&mut m, T0 + 10 * MS, None, Some(&r));
        assert_eq!(v.mode, SafetyMode::Lost);
        assert_eq!(v.fdcm_reason, MARKER_LOST | HAND_TOO_CLOSE);
        // Back at 0.12: never proven beyond d_DCT, so still critical.
        let v = step(&mut m, T0 + 20 * MS, 0.12);
        assert_eq!(
            (v.mode, v.fdcm_reason),
            (SafetyMode::Critical, HAND_TOO_CLOSE)
        );
        assert_eq!(
            v.fdcm_since_ns, T0,
            "one episode from the first critical update"
        );
    }

    #[test]
    fn stale_robot_state_does_not_release_hysteresis() {
        let mut m = machine();
        step(&mut m, T0, 0.05);
        let now = T0 + 100 * MS;
        let h = hand_at([0.5, 0.0, 0.0], now);
        let r = robot_at([0.0; 3], T0); // 100 ms old > 50 ms
        let v = run(&mut m, now, Some(&h), Some(&r));
        assert_eq!(v.mode, SafetyMode::Critical);
        assert_eq!(v.fdcm_reason, ROBOT_STATE_STALE | HAND_TOO_CLOSE);
        assert!(m.too_close_latched());
        // A fresh robot state at the same far distance releases it.
        let v = step(&mut m, now + MS, 0.5);
        assert_eq!((v.mode, v.fdcm), (SafetyMode::Free, false));
    }

    #[test]
    fn hand_age_limit() {
        // max_hand_age_s = 0.2: an age of exactly 200 ms is fresh, 1 ns more is stale.
        let now = T0 + 200 * MS;
        let r = robot_at([0.0; 3], now);

        let mut m = machine();
        let h = hand_at([0.5, 0.0, 0.0], T0);
        let v = run(&mut m, now, Some(&h), Some(&r));
        assert_eq!((v.mode, v.fdcm), (SafetyMode::Free, false));

        let mut m = machine();
        let h = hand_at([0.5, 0.0, 0.0], T0 - 1);
        let v = run(&mut m, now, Some(&h), Some(&r));
        assert_eq!(v.mode, SafetyMode::Lost);
        assert_eq!(v.fdcm_reason, HAND_STALE);
        assert_eq!(v.motors_on, [true, true]);
        assert_eq!(v.hand_in_base_m, None);
        assert_eq!(v.d_ro_m, None);
        assert_eq!(v.tcp_in_base_m, Some([0.0; 3]));
    }

    #[test]
    fn hand_age_is_from_capture_not_publish() {
        let mut m = machine();
        let now = T0 + 300 * MS;
        let mut h = hand_at([0.5, 0.0, 0.0], T0); // captured 300 ms ago ...
        h.stamp.publish_ns = now; // ... though just published
        let r = robot_at([0.0; 3], now);
        let v = run(&mut m, now, Some(&h), Some(&r));
        assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Lost, HAND_STALE));
    }

    #[test]
    fn robot_state_age_limit_and_absence() {
        // max_robot_state_age_s = 0.05.
        let now = T0 + 50 * MS;
        let h = hand_at([0.5, 0.0, 0.0], now);

        let r = robot_at([0.0; 3], T0);
        let v = run(&mut machine(), now, Some(&h), Some(&r));
        assert_eq!(
            (v.mode, v.fdcm),
            (SafetyMode::Free, false),
            "exactly 50 ms is fresh"
        );

        let r = robot_at([0.0; 3], T0 - 1);
        let v = run(&mut machine(), now, Some(&h), Some(&r));
        assert_eq!(v.fdcm_reason, ROBOT_STATE_STALE);
        // The hand is known but the distance is not: the worst case.
        assert_eq!(v.mode, SafetyMode::Critical);
        assert_eq!((v.d_ro_m, v.tcp_in_base_m), (None, None));
        assert_eq!(v.hand_in_base_m, Some([0.5, 0.0, 0.0]));
        assert_eq!(v.motors_on, [true, true]);

        let v = run(&mut machine(), now, Some(&h), None);
        assert_eq!(
            (v.mode, v.fdcm_reason),
            (SafetyMode::Critical, ROBOT_STATE_STALE)
        );

        // Neither input: Lost, with both reasons.
        let v = run(&mut machine(), now, None, None);
        assert_eq!((v.mode, v.fdcm), (SafetyMode::Lost, true));
        assert_eq!(v.fdcm_reason, MARKER_LOST | ROBOT_STATE_STALE);
        assert_eq!(v.fdcm_since_ns, now);
    }

    #[test]
    fn nan_in_hand_is_bad_data() {
        let r = robot_at([0.0; 3], T0);
        let mut h = hand_at([0.5, 0.0, 0.0], T0);
        h.hand_in_base_m[2] = f64::NAN;
        let v = run(&mut machine(), T0, Some(&h), Some(&r));
        assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Lost, BAD_DATA));
        assert_eq!(v.hand_in_base_m, None);

        // A field the distance does not use still condemns the message.
        let mut h = hand_at([0.5, 0.0, 0.0], T0);
        h.reprojection_error_px = f64::INFINITY;
        let v = run(&mut machine(), T0, Some(&h), Some(&r));
        assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Lost, BAD_DATA));

        let mut h = hand_at([0.5, 0.0, 0.0], T0);
        h.confidence = f64::NAN;
        let v = run(&mut machine(), T0, Some(&h), Some(&r));
        assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Lost, BAD_DATA));
    }

    #[test]
    fn nan_in_robot_state_is_bad_data() {
        let h = hand_at([0.5, 0.0, 0.0], T0);
        let mut r = robot_at([0.0; 3], T0);
        r.tcp_in_base_m[0] = f64::NAN;
        let v = run(&mut machine(), T0, Some(&h), Some(&r));
        assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Critical, BAD_DATA));
        assert_eq!(v.tcp_in_base_m, None);

        let mut r = robot_at([0.0; 3], T0);
        r.qd_rad_s[4] = f64::NEG_INFINITY;
        let v = run(&mut machine(), T0, Some(&h), Some(&r));
        assert_eq!(v.fdcm_reason, BAD_DATA);

        let mut r = robot_at([0.0; 3], T0);
        r.mode = 0; // not a RobotMode
        let v = run(&mut machine(), T0, Some(&h), Some(&r));
        assert_eq!(v.fdcm_reason, BAD_DATA);
    }

    #[test]
    fn overflowing_distance_is_bad_data() {
        let h = hand_at([1e200, 0.0, 0.0], T0);
        let r = robot_at([-1e200, 0.0, 0.0], T0);
        let v = run(&mut machine(), T0, Some(&h), Some(&r));
        assert_eq!(v.d_ro_m, None);
        assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Critical, BAD_DATA));
    }

    #[test]
    fn status_values() {
        let r = robot_at([0.0; 3], T0);

        let mut h = hand_at([0.5, 0.0, 0.0], T0);
        h.status = 42;
        let v = run(&mut machine(), T0, Some(&h), Some(&r));
        assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Lost, BAD_DATA));

        // Not detected, reported properly: a lost marker.
        let h = HandObservation {
            stamp: Stamp {
                origin_capture_ns: T0,
                ..Stamp::default()
            },
            status: ObservationStatus::NotDetected as u32,
            ..HandObservation::default()
        };
        let v = run(&mut machine(), T0, Some(&h), Some(&r));
        assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Lost, MARKER_LOST));
        assert_eq!(v.motors_on, [true, true]);

        let mut h2 = h;
        h2.status = ObservationStatus::PoseRejected as u32;
        let v = run(&mut machine(), T0, Some(&h2), Some(&r));
        assert_eq!(v.fdcm_reason, MARKER_LOST);

        // Flag and status disagree: corrupt.
        let mut h = hand_at([0.5, 0.0, 0.0], T0);
        h.visible = 0;
        let v = run(&mut machine(), T0, Some(&h), Some(&r));
        assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Lost, BAD_DATA));
        let mut h = hand_at([0.5, 0.0, 0.0], T0);
        h.status = ObservationStatus::NotDetected as u32;
        let v = run(&mut machine(), T0, Some(&h), Some(&r));
        assert_eq!(v.fdcm_reason, BAD_DATA);
    }

    #[test]
    fn low_confidence_is_lost() {
        let r = robot_at([0.0; 3], T0);
        let mut h = hand_at([0.5, 0.0, 0.0], T0);
        h.confidence = 0.1; // exactly min_confidence: accepted
        let v = run(&mut machine(), T0, Some(&h), Some(&r));
        assert_eq!((v.mode, v.fdcm), (SafetyMode::Free, false));
        h.confidence = 0.099;
        let v = run(&mut machine(), T0, Some(&h), Some(&r));
        assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Lost, MARKER_LOST));
        h.confidence = 1.5; // outside the documented [0, 1]
        let v = run(&mut machine(), T0, Some(&h), Some(&r));
        assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Lost, BAD_DATA));
    }

    #[test]
    fn no_hand_is_lost_with_both_motors() {
        let r = robot_at([0.0; 3], T0);
        let v = run(&mut machine(), T0, None, Some(&r));
        assert_eq!(
            (v.mode, v.fdcm, v.fdcm_reason),
            (SafetyMode::Lost, true, MARKER_LOST)
        );
        assert_eq!(v.motors_on, [true, true]);
        assert_eq!(v.tcp_in_base_m, Some([0.0; 3]));
    }

    #[test]
    fn override_forces_fdcm_whatever_the_distance() {
        let mut m = machine();
        let h = hand_at([1.0, 0.0, 0.0], T0);
        let r = robot_at([0.0; 3], T0);
        let v = m.update(&Inputs {
            now_ns: T0,
            hand: Some(&h),
            robot: Some(&r),
            override_active: true,
        });
        assert_eq!(v.mode, SafetyMode::Free, "the mode still reflects the hand");
        assert_eq!((v.fdcm, v.fdcm_reason), (true, OVERRIDE));
        assert_eq!(v.motors_on, [false, false]);
        assert_eq!(v.fdcm_since_ns, T0);
        assert_eq!(v.d_ro_m, Some(1.0));

        let v = step(&mut m, T0 + MS, 1.0);
        assert_eq!(
            (v.fdcm, v.fdcm_since_ns),
            (false, 0),
            "released with the override"
        );
    }

    #[test]
    fn time_going_backwards_is_bad_data() {
        let mut m = machine();
        step(&mut m, T0, 0.5);
        // The clock steps back 1 ms (messages stamped at that earlier time too).
        let v = step(&mut m, T0 - MS, 0.5);
        assert!(v.fdcm);
        assert_ne!(v.fdcm_reason & BAD_DATA, 0);
        // fdcm_since never goes below the highest clock seen.
        assert_eq!(v.fdcm_since_ns, T0);

        // A hand older than one already used, at a clock that is fine.
        let mut m = machine();
        step(&mut m, T0, 0.5);
        let h = hand_at([0.5, 0.0, 0.0], T0 - MS);
        let r = robot_at([0.0; 3], T0 + MS);
        let v = run(&mut m, T0 + MS, Some(&h), Some(&r));
        assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Lost, BAD_DATA));

        // A robot state from the future.
        let mut m = machine();
        let h = hand_at([0.5, 0.0, 0.0], T0);
        let r = robot_at([0.0; 3], T0 + 1);
        let v = run(&mut m, T0, Some(&h), Some(&r));
        assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Critical, BAD_DATA));

        // A clock of 0 ("not set").
        let v = run(&mut machine(), 0, None, None);
        assert_ne!(v.fdcm_reason & BAD_DATA, 0);
        assert_eq!(v.fdcm_since_ns, 1, "0 would read as 'not in FDCM'");
    }

    #[test]
    fn unset_stamps_are_stale() {
        let h = hand_at([0.5, 0.0, 0.0], 0);
        let r = robot_at([0.0; 3], 0);
        let v = run(&mut machine(), T0, Some(&h), Some(&r));
        assert_eq!(v.mode, SafetyMode::Lost);
        assert_eq!(v.fdcm_reason, HAND_STALE | ROBOT_STATE_STALE);
    }

    #[test]
    fn fdcm_since_constant_across_an_episode_and_reset_after() {
        let mut m = machine();
        assert_eq!(step(&mut m, T0, 0.5).fdcm_since_ns, 0);
        // Episode 1: too close, then the marker is lost, then too close again — one episode,
        // whatever the reasons in between.
        assert_eq!(step(&mut m, T0 + MS, 0.05).fdcm_since_ns, T0 + MS);
        let r = robot_at([0.0; 3], T0 + 2 * MS);
        let v = run(&mut m, T0 + 2 * MS, None, Some(&r));
        assert_eq!(v.fdcm_since_ns, T0 + MS);
        assert_eq!(step(&mut m, T0 + 3 * MS, 0.12).fdcm_since_ns, T0 + MS);
        // Released.
        let v = step(&mut m, T0 + 4 * MS, 0.2);
        assert_eq!((v.fdcm, v.fdcm_reason, v.fdcm_since_ns), (false, 0, 0));
        // Episode 2 starts afresh.
        assert_eq!(step(&mut m, T0 + 5 * MS, 0.01).fdcm_since_ns, T0 + 5 * MS);
        assert_eq!(step(&mut m, T0 + 6 * MS, 0.01).fdcm_since_ns, T0 + 5 * MS);
    }

    #[test]
    fn motors_per_mode_table() {
        assert_eq!(motors_for_mode(SafetyMode::Free), [false, false]);
        assert_eq!(motors_for_mode(SafetyMode::Avoid), [true, false]);
        assert_eq!(motors_for_mode(SafetyMode::Critical), [true, true]);
        assert_eq!(motors_for_mode(SafetyMode::Lost), [true, true]);
        // And the verdicts carry them.
        assert_eq!(step(&mut machine(), T0, 0.5).motors_on, [false, false]);
        assert_eq!(step(&mut machine(), T0, 0.2).motors_on, [true, false]);
        assert_eq!(step(&mut machine(), T0, 0.05).motors_on, [true, true]);
        assert_eq!(run(&mut machine(), T0, None, None).motors_on, [true, true]);
    }

    #[test]
    fn every_fdcm_has_a_reason() {
        let mut m = machine();
        let h_lost = HandObservation::default();
        for (k, d) in [0.5, 0.2, 0.05, 0.12, 0.2, f64::NAN, 0.3]
            .into_iter()
            .enumerate()
        {
            let now = T0 + k as u64 * MS;
            let v = if d.is_nan() {
                run(&mut m, now, Some(&h_lost), None)
            } else {
                step(&mut m, now, d)
            };
            assert_eq!(v.fdcm, v.fdcm_reason != 0, "step {k}");
            assert_eq!(v.fdcm, v.fdcm_since_ns != 0, "step {k}");
        }
    }

    #[test]
    fn param_validation() {
        let ok = SafetyParams::default();
        assert_eq!(ok.validate(), Ok(()));
        let bad = |f: fn(&mut SafetyParams)| {
            let mut p = ok;
            f(&mut p);
            p.validate()
        };
        assert_eq!(
            bad(|p| p.d_act_m = 0.0),
            Err(SafetyParamError::NotPositive {
                field: "d_act_m",
                value: 0.0
            })
        );
        assert_eq!(
            bad(|p| p.d_dct_m = 0.10),
            Err(SafetyParamError::NotGreaterThan {
                field: "d_dct_m",
                value: 0.10,
                other: "d_act_m",
                other_value: 0.10
            })
        );
        assert_eq!(
            bad(|p| p.d_at_m = 0.05),
            Err(SafetyParamError::NotGreaterThan {
                field: "d_at_m",
                value: 0.05,
                other: "d_act_m",
                other_value: 0.10
            })
        );
        assert!(matches!(
            bad(|p| p.max_hand_age_s = f64::INFINITY),
            Err(SafetyParamError::NotFinite {
                field: "max_hand_age_s",
                ..
            })
        ));
        assert!(matches!(
            bad(|p| p.d_at_m = f64::NAN),
            Err(SafetyParamError::NotFinite {
                field: "d_at_m",
                ..
            })
        ));
        assert_eq!(
            bad(|p| p.max_robot_state_age_s = -0.01),
            Err(SafetyParamError::NotPositive {
                field: "max_robot_state_age_s",
                value: -0.01
            })
        );
        assert_eq!(
            bad(|p| p.min_confidence = 1.0),
            Err(SafetyParamError::ConfidenceOutOfRange { value: 1.0 })
        );
        assert_eq!(
            bad(|p| p.min_confidence = -0.1),
            Err(SafetyParamError::ConfidenceOutOfRange { value: -0.1 })
        );
        // d_DCT beyond d_AT is allowed (rules are only relative to d_ACT).
        assert_eq!(bad(|p| p.d_dct_m = 0.35), Ok(()));
        assert!(
            ModeMachine::new(SafetyParams {
                d_act_m: -1.0,
                ..ok
            })
            .is_err()
        );
        // The message names the field and the rule.
        let msg = bad(|p| p.d_dct_m = 0.05)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(
            msg.contains("d_dct_m") && msg.contains("greater than d_act_m"),
            "{msg}"
        );
    }
}
