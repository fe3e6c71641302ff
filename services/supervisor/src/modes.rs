//! The paper's four safety modes (§II-C, design.md "The four modes") with the FDCM hysteresis,
//! and the vibration motors each mode drives, on the whole-body separation (issue 12).
//!
//! `d_RO` is the separation [`glide_separation::SeparationMonitor`] measures between the arm's
//! capsules and the person's; `T = max(d_ACT, S_p)` is the FDCM threshold in force, with `S_p`
//! ISO/TS 15066's protective separation distance of this cycle.
//!
//! | mode | condition | FDCM | motors (left, right) |
//! |---|---|---|---|
//! | 1 Free | `d_RO > d_AT` | no | off, off |
//! | 2 Avoid | `T < d_RO ≤ d_AT` | no | on, off |
//! | 3 Critical | `d_RO ≤ T`, or not yet released since | yes | on, on |
//! | 4 Lost | marker not visible, stale, poor or malformed | yes | on, on |
//!
//! Every FDCM drives both motors, whatever raised it (the override too).
//!
//! **Deliberate release.** An FDCM episode ends only when every cause has cleared *and* the
//! separation exceeds `max(d_DCT, S_p + (d_DCT − d_ACT))`, the arm is still (every measured
//! joint speed below `still_joint_speed_rad_s`: not moving, not being pushed) and both have
//! held for `release_dwell_s`; meanwhile the reason is `RELEASE_PENDING`.
//!
//! The machine is pure: no IPC and no clock of its own; the caller passes `CLOCK_MONOTONIC`
//! nanoseconds in with every update. The rule behind every branch is **when in doubt, FDCM**,
//! and every FDCM carries the [`fdcm_reason`] bits that say why.
//!
//! Choices this module makes beyond the paper (documented so a reviewer can disagree):
//! - A hand that is usable while the robot state is not (missing, stale, malformed) gives mode
//!   **Critical** with no `d_RO`: the distance is unknown, so it is treated as the worst case.
//!   The reason bits then say `ROBOT_STATE_STALE` / `BAD_DATA`, not `HAND_TOO_CLOSE`.
//! - The hysteresis latch is set by any `d_RO ≤ max(d_ACT, S_p)` and released only by a
//!   distance beyond the release distance computed from a fresh, well-formed hand, robot state
//!   *and* wearable state. A lost
//!   marker or a stale robot state in between does not release it; while it holds,
//!   `HAND_TOO_CLOSE` is reported alongside whatever else holds.
//! - Time going backwards means the clock passed in (`now_ns` below the highest seen), or a
//!   message stamp below the highest seen from the same source, or a stamp in the future.
//!   Each is `BAD_DATA` for that update. A stamp of 0 ("not set") cannot prove freshness and
//!   counts as stale.

use glide_separation::wearable::centred_marker_rotation_cam;
use glide_separation::{Assessment, HandSample, MonitorModel, SeparationMonitor};
use glide_ur10::JOINT_LIMIT_RAD;
use ipc_types::{HandObservation, ObservationStatus, RobotMode, RobotState, SafetyMode, WearableState, fdcm_reason};
use nalgebra::{Point3, UnitQuaternion, Vector3};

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
    /// The latest wearable state (its servo angles place the forearm), if any has arrived.
    pub wearable: Option<&'a WearableState>,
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
    /// `d_RO`: the arm–person separation, metres, when the hand, the robot state and the
    /// servo angles were fresh and well-formed.
    pub d_ro_m: Option<f64>,
    /// The separation monitor's assessment behind `d_ro_m`.
    pub assessment: Option<Assessment>,
    /// The hand point used, base frame, metres (a fresh, usable observation only).
    pub hand_in_base_m: Option<[f64; 3]>,
    /// The TCP position used, base frame, metres (a fresh, well-formed robot state only).
    pub tcp_in_base_m: Option<[f64; 3]>,
    /// True while every cause has cleared but the deliberate release has not yet happened
    /// (`fdcm_reason` then holds `RELEASE_PENDING`).
    pub release_pending: bool,
    /// Vibration motors (left, right): both while in FDCM, else [`motors_for_mode`].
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

/// The safety mode machine: the paper's four modes on the whole-body separation, FDCM with
/// its hysteresis and deliberate release, and the trust checks on its inputs.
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
    /// Highest wearable-state publish time accepted.
    last_wearable_publish_ns: Option<u64>,
    /// The capture time of the observation last folded into the monitor.
    monitored_capture_ns: Option<u64>,
    /// The person came within the threshold and has not yet been seen beyond the release
    /// distance.
    too_close_latched: bool,
    /// Start of the current FDCM episode.
    fdcm_since_ns: Option<u64>,
    /// Since when every cause has been clear and the release conditions have held.
    release_since_ns: Option<u64>,
    /// The hand marker's tracked point in the marker frame (`markers.hand.hand_offset_marker_m`).
    hand_offset_marker_m: Vector3<f64>,
    monitor: SeparationMonitor,
}

/// One input's assessment: the message when trusted, otherwise the reason bits that say why
/// not.
struct Assessed<'a, T> {
    trusted: Option<&'a T>,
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
    /// A machine in its start state (no FDCM episode yet, hysteresis released), measuring the
    /// separation with `model`; `hand_offset_marker_m` is the tracked hand point in the marker
    /// frame. Its first update without inputs is FDCM like any other.
    pub fn new(params: SafetyParams, model: MonitorModel, hand_offset_marker_m: [f64; 3]) -> Result<Self, SafetyParamError> {
        params.validate()?;
        Ok(Self {
            params,
            max_hand_age_ns: seconds_to_ns(params.max_hand_age_s),
            max_robot_state_age_ns: seconds_to_ns(params.max_robot_state_age_s),
            clock_ns: None,
            last_hand_capture_ns: None,
            last_robot_publish_ns: None,
            last_wearable_publish_ns: None,
            monitored_capture_ns: None,
            too_close_latched: false,
            fdcm_since_ns: None,
            release_since_ns: None,
            hand_offset_marker_m: Vector3::from(hand_offset_marker_m),
            monitor: SeparationMonitor::new(model),
        })
    }

    /// The parameters in force.
    pub fn params(&self) -> &SafetyParams {
        &self.params
    }

    /// The separation monitor (its model, the person it holds).
    pub fn monitor(&self) -> &SeparationMonitor {
        &self.monitor
    }

    /// True while the hysteresis holds FDCM for a person that came too close.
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
        let servo = self.assess_wearable(inputs.wearable, now_ns);
        reason |= hand.reason | robot.reason | servo.1;

        // The pipeline's reaction as measured: a frame's capture to the first command derived
        // from it leaving device-io, both stamps in the robot state.
        if let Some(r) = robot.trusted {
            let (sent, captured) = (r.origin_command_sent_ns, r.stamp.origin_capture_ns);
            if captured > 0 && sent >= captured {
                self.monitor.observe_latency(now_ns, (sent - captured) as f64 * 1e-9);
            }
        }

        // The person model: a trusted observation and the servo angles it was seen with.
        match (hand.trusted, servo.0) {
            (Some(h), Some(servo_rad)) => {
                if self.monitored_capture_ns != Some(h.stamp.origin_capture_ns) {
                    match self.hand_sample(h, servo_rad) {
                        Some(sample) => {
                            self.monitor.observe_hand(sample);
                            self.monitored_capture_ns = Some(h.stamp.origin_capture_ns);
                        }
                        None => {
                            reason |= fdcm_reason::BAD_DATA;
                            self.lose_hand();
                        }
                    }
                }
            }
            _ => self.lose_hand(),
        }

        let mut assessment = None;
        if let (true, Some(r)) = (hand.trusted.is_some() && servo.0.is_some() && reason & fdcm_reason::BAD_DATA == 0, robot.trusted) {
            match self.monitor.assess(now_ns, &r.q_rad, &r.qd_rad_s) {
                Some(a) if a.separation.separation_m.is_finite() && a.terms.s_p_m.is_finite() => assessment = Some(a),
                // Finite inputs can still overflow (e.g. 1e200 m): not a distance to act on.
                _ => reason |= fdcm_reason::BAD_DATA,
            }
        }
        let d_ro_m = assessment.map(|a| a.separation.separation_m);
        if assessment.is_some_and(|a| a.latency_too_long) {
            reason |= fdcm_reason::PIPELINE_LATE;
        }

        // Hysteresis (paper Case 3, with S_p): enter at d ≤ max(d_ACT, S_p), leave only beyond
        // the release distance. Only a distance from trusted inputs moves the latch.
        let release_distance_m = assessment.map(|a| self.params.d_dct_m.max(a.terms.s_p_m + (self.params.d_dct_m - self.params.d_act_m)));
        if let (Some(a), Some(release)) = (assessment, release_distance_m) {
            if a.separation.separation_m <= a.fdcm_threshold_m {
                self.too_close_latched = true;
            } else if a.separation.separation_m > release {
                self.too_close_latched = false;
            }
        }
        if self.too_close_latched {
            reason |= fdcm_reason::HAND_TOO_CLOSE;
        }

        let mode = match (hand.trusted, d_ro_m) {
            (None, _) => SafetyMode::Lost,
            // Hand known, distance not (robot state or servo angles untrusted): the worst.
            (Some(_), None) => SafetyMode::Critical,
            (Some(_), Some(_)) if self.too_close_latched => SafetyMode::Critical,
            (Some(_), Some(d)) if d <= self.params.d_at_m => SafetyMode::Avoid,
            (Some(_), Some(_)) => SafetyMode::Free,
        };

        if inputs.override_active {
            reason |= fdcm_reason::OVERRIDE;
        }

        // Deliberate release: the causes have cleared; the separation, the arm's stillness
        // and the dwell decide when the episode ends.
        let mut release_pending = false;
        if reason != 0 {
            self.release_since_ns = None;
        } else if self.fdcm_since_ns.is_some() {
            let ready = matches!((assessment, d_ro_m, release_distance_m), (Some(a), Some(d), Some(release)) if d > release && a.arm_still);
            if ready {
                let since = *self.release_since_ns.get_or_insert(clock_ns);
                release_pending = clock_ns.saturating_sub(since) < seconds_to_ns(self.monitor.model().ssm.release_dwell_s);
            } else {
                self.release_since_ns = None;
                release_pending = true;
            }
            if release_pending {
                reason |= fdcm_reason::RELEASE_PENDING;
            }
        }

        let fdcm = reason != 0;
        let fdcm_since_ns = if fdcm {
            // 0 means "not in FDCM" on the wire, so an episode starting at a clock of 0 (itself
            // bad data) is stamped 1.
            *self.fdcm_since_ns.get_or_insert(clock_ns.max(1))
        } else {
            self.fdcm_since_ns = None;
            self.release_since_ns = None;
            0
        };

        Verdict {
            mode,
            fdcm,
            fdcm_reason: reason,
            fdcm_since_ns,
            d_ro_m,
            assessment,
            hand_in_base_m: hand.trusted.map(|h| h.hand_in_base_m),
            tcp_in_base_m: robot.trusted.map(|r| r.tcp_in_base_m),
            release_pending,
            motors_on: if fdcm { [true, true] } else { motors_for_mode(mode) },
        }
    }

    fn lose_hand(&mut self) {
        self.monitor.lose_hand();
        self.monitored_capture_ns = None;
    }

    /// The person model's input from a trusted observation and the servo angles: the marker's
    /// centre (the tracked point less its offset) and its servo-centred rotation in the base
    /// frame, through the camera's rotation the observation itself carries
    /// (`R_B^C = R_B^M (R_C^M)⁻¹`). `None` when the rotations are not rotations.
    fn hand_sample(&self, h: &HandObservation, servo_rad: [f64; 2]) -> Option<HandSample> {
        let rotation = |v: [f64; 3]| {
            let v = Vector3::from(v);
            (v.iter().all(|x| x.is_finite()) && v.norm() < 1e3).then(|| UnitQuaternion::from_scaled_axis(v))
        };
        let marker_base = rotation(h.marker_rotation_base)?;
        let marker_cam = rotation(h.marker_rotation_cam)?;
        let camera_base = marker_base * marker_cam.inverse();
        let centred_rotation_base = camera_base * centred_marker_rotation_cam(&marker_cam, servo_rad);
        let marker_base_m = Point3::from(h.hand_in_base_m) - marker_base * self.hand_offset_marker_m;
        let orientation_uncertain = h.ambiguous != 0 || h.orientation_jump != 0;
        Some(HandSample {
            capture_ns: h.stamp.origin_capture_ns,
            marker_base_m: marker_base_m.coords,
            centred_rotation_base,
            margin_m: self.monitor.model().person.margin_m(h.reprojection_error_px, orientation_uncertain),
        })
    }

    /// The hand observation if it is visible, well-formed, confident and fresh.
    fn assess_hand<'a>(&mut self, hand: Option<&'a HandObservation>, now_ns: u64) -> Assessed<'a, HandObservation> {
        let Some(h) = hand else {
            return Assessed { trusted: None, reason: fdcm_reason::MARKER_LOST };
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
        let (stamp_reason, accept) = check_stamp(h.stamp.origin_capture_ns, now_ns, self.last_hand_capture_ns, self.max_hand_age_ns, fdcm_reason::HAND_STALE);
        reason |= stamp_reason;
        if accept {
            self.last_hand_capture_ns = Some(h.stamp.origin_capture_ns);
        }
        // Belt and braces: the contract's own predicate must agree.
        if reason == 0 && !h.is_usable() {
            reason |= fdcm_reason::BAD_DATA;
        }
        Assessed { trusted: (reason == 0).then_some(h), reason }
    }

    /// The robot state if it is fresh and well-formed, its joints within their range.
    fn assess_robot<'a>(&mut self, robot: Option<&'a RobotState>, now_ns: u64) -> Assessed<'a, RobotState> {
        let Some(r) = robot else {
            return Assessed { trusted: None, reason: fdcm_reason::ROBOT_STATE_STALE };
        };
        let mut reason = 0;
        if !robot_numbers(r).all(f64::is_finite) {
            reason |= fdcm_reason::BAD_DATA;
        }
        // Joint positions beyond the UR10's ±2π cannot be a real arm: no body to place.
        if r.q_rad.iter().any(|q| q.abs() > JOINT_LIMIT_RAD) {
            reason |= fdcm_reason::BAD_DATA;
        }
        // An unknown robot mode is a message this version cannot read. (What a known mode such
        // as Fault means for motion is the control stage's business, not the distance's.)
        if RobotMode::from_u32(r.mode).is_none() {
            reason |= fdcm_reason::BAD_DATA;
        }
        let (stamp_reason, accept) = check_stamp(r.stamp.publish_ns, now_ns, self.last_robot_publish_ns, self.max_robot_state_age_ns, fdcm_reason::ROBOT_STATE_STALE);
        reason |= stamp_reason;
        if accept {
            self.last_robot_publish_ns = Some(r.stamp.publish_ns);
        }
        Assessed { trusted: (reason == 0).then_some(r), reason }
    }

    /// The servo angles `[lower, upper]` if the wearable's state is fresh (its age limit is the
    /// hand's), its link up and both angles finite; else `SERVO_ANGLES_UNKNOWN`.
    fn assess_wearable(&mut self, wearable: Option<&WearableState>, now_ns: u64) -> (Option<[f64; 2]>, u32) {
        let unknown = (None, fdcm_reason::SERVO_ANGLES_UNKNOWN);
        let Some(w) = wearable else { return unknown };
        let (stamp_reason, accept) = check_stamp(w.stamp.publish_ns, now_ns, self.last_wearable_publish_ns, self.max_hand_age_ns, fdcm_reason::SERVO_ANGLES_UNKNOWN);
        if accept {
            self.last_wearable_publish_ns = Some(w.stamp.publish_ns);
        }
        if stamp_reason != 0 {
            // A stamp from the future or from before one already seen is corrupt.
            return (None, if stamp_reason == fdcm_reason::BAD_DATA { fdcm_reason::BAD_DATA | fdcm_reason::SERVO_ANGLES_UNKNOWN } else { stamp_reason });
        }
        match crate::measured_servo_angles(w.link_up, w.servo_angle_rad) {
            Some(angles) => (Some(angles), 0),
            None => unknown,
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

    /// The shipped config's parameters and models, with the dwell of the deliberate release
    /// set to 0 (the tests below step a few ms at a time; the dwell has its own test).
    fn shipped() -> (SafetyParams, MonitorModel, [f64; 6]) {
        let (safety, mut model, q) = shipped_as_is();
        model.ssm.release_dwell_s = 0.0;
        (safety, model, q)
    }

    /// The shipped config's parameters and models as they are.
    fn shipped_as_is() -> (SafetyParams, MonitorModel, [f64; 6]) {
        let config = match glide_runtime::config::WorkcellConfig::load(&glide_runtime::config::WorkcellConfig::shipped_path()) {
            Ok(c) => c,
            Err(e) => panic!("{e}"),
        };
        let (safety, model, _) = match crate::run::params(&config) {
            Ok(p) => p,
            Err(e) => panic!("{e:?}"),
        };
        (safety, model, config.robot.initial_q_rad)
    }

    fn machine() -> ModeMachine {
        let (safety, model, _) = shipped();
        match ModeMachine::new(safety, model, [0.0; 3]) {
            Ok(m) => m,
            Err(e) => panic!("shipped params rejected: {e}"),
        }
    }

    /// The marker face up with the forearm along base +y (the marker's x along base −y).
    fn face_up_rotation() -> [f64; 3] {
        [0.0, 0.0, -std::f64::consts::FRAC_PI_2]
    }

    /// A visible, confident hand captured at `capture_ns`, its marker at `p` (base frame),
    /// face up, the forearm along base y.
    fn hand_at_point(p: [f64; 3], capture_ns: u64) -> HandObservation {
        HandObservation {
            stamp: Stamp { origin_capture_ns: capture_ns, publish_ns: capture_ns, ..Stamp::default() },
            status: ObservationStatus::Visible as u32,
            visible: 1,
            hand_in_base_m: p,
            marker_rotation_base: face_up_rotation(),
            // The camera's rotation is whatever these two imply; with the servos centred the
            // person model uses marker_rotation_base alone.
            marker_rotation_cam: [std::f64::consts::PI, 0.0, 0.0],
            marker_in_cam_m: [0.0, 0.0, 1.0],
            confidence: 0.9,
            ..HandObservation::default()
        }
    }

    /// A hand whose person model is `d` from the arm at the shipped initial joints: the
    /// marker straight below the TCP, lowered until the forearm's capsule is `d` below the
    /// tool's (valid to about 0.45 m, beyond which the base would be nearer).
    fn hand_at(d: f64, capture_ns: u64) -> HandObservation {
        let (_, model, q) = shipped();
        let tcp = model.arm.arm().forward(&q).translation.vector;
        let probe = |z: f64| {
            let axis = glide_separation::forearm_axis(
                &model.person,
                Vector3::new(tcp.x, tcp.y, z),
                &UnitQuaternion::from_scaled_axis(Vector3::from(face_up_rotation())),
            );
            let person = glide_separation::person_capsules(&model.person, &axis, model.person.margin_m(0.0, false));
            glide_separation::min_separation(&model.arm.capsules(&q), &person)
        };
        let z0 = tcp.z - 0.3;
        let z = z0 + (probe(z0).separation_m - d);
        let placed = probe(z);
        // Without a tool the tool's capsule is a sphere at the flange, where wrist 3 ends.
        assert!(matches!(placed.arm_link, glide_separation::ArmLink::Tool | glide_separation::ArmLink::Wrist3), "d = {d}: {placed:?}");
        assert!((placed.separation_m - d).abs() < 1e-12, "d = {d}: {placed:?}");
        hand_at_point([tcp.x, tcp.y, z], capture_ns)
    }

    /// The arm at rest at the shipped initial joints.
    fn robot_at(publish_ns: u64) -> RobotState {
        let (_, model, q) = shipped();
        RobotState {
            stamp: Stamp { publish_ns, ..Stamp::default() },
            mode: RobotMode::Running as u32,
            q_rad: q,
            tcp_in_base_m: model.arm.arm().forward(&q).translation.vector.into(),
            ..RobotState::default()
        }
    }

    /// The wearable's link up, both servos centred, received at `publish_ns`.
    fn wearable_at(publish_ns: u64) -> WearableState {
        WearableState {
            stamp: Stamp { publish_ns, ..Stamp::default() },
            servo_angle_rad: [crate::SERVO_CENTRE_RAD; 2],
            link_up: 1,
            ..WearableState::default()
        }
    }

    fn step(m: &mut ModeMachine, now: u64, d: f64) -> Verdict {
        let h = hand_at(d, now);
        let r = robot_at(now);
        let w = wearable_at(now);
        m.update(&Inputs { now_ns: now, hand: Some(&h), robot: Some(&r), wearable: Some(&w), override_active: false })
    }

    fn run(m: &mut ModeMachine, now: u64, h: Option<&HandObservation>, r: Option<&RobotState>) -> Verdict {
        let w = wearable_at(now);
        m.update(&Inputs { now_ns: now, hand: h, robot: r, wearable: Some(&w), override_active: false })
    }

    #[test]
    fn mode_boundaries() {
        // With the arm at rest and the hand still, S_p is below d_ACT: the paper's thresholds.
        let e = 1e-9;
        let cases = [
            (0.0, SafetyMode::Critical),
            (0.05, SafetyMode::Critical),
            (0.10 - e, SafetyMode::Critical),
            (0.10 + e, SafetyMode::Avoid),
            (0.20, SafetyMode::Avoid),
            (0.30 - e, SafetyMode::Avoid),
            (0.30 + e, SafetyMode::Free),
            (0.45, SafetyMode::Free),
        ];
        for (d, want) in cases {
            // A fresh machine each time, so no hysteresis from the previous case.
            let v = step(&mut machine(), T0, d);
            assert_eq!(v.mode, want, "d = {d}");
            assert!(v.d_ro_m.is_some_and(|got| (got - d).abs() < 1e-11), "d = {d}: {:?}", v.d_ro_m);
            let a = v.assessment.unwrap_or_else(|| panic!("no assessment at d = {d}"));
            assert_eq!(a.fdcm_threshold_m, 0.10, "d = {d}: {:?}", a.terms);
            assert!(matches!(a.separation.arm_link, glide_separation::ArmLink::Tool | glide_separation::ArmLink::Wrist3));
            let critical = want == SafetyMode::Critical;
            assert_eq!(v.fdcm, critical, "d = {d}");
            assert_eq!(v.fdcm_reason, if critical { HAND_TOO_CLOSE } else { 0 }, "d = {d}");
            assert_eq!(v.motors_on, motors_for_mode(want), "d = {d}");
        }
    }

    #[test]
    fn the_whole_arm_is_protected_not_the_tcp() {
        // A forearm held 0.2 m above the middle of the arm's forearm, across it: 0.2 − 0.08
        // (the arm's forearm with its buffer) − 0.065 (the person's, with the margin) = 0.055 m,
        // inside d_ACT, while the TCP is more than d_AT away from the hand.
        let (_, model, q) = shipped();
        let c = model.arm.capsules(&q).capsules[glide_separation::ArmLink::Forearm as usize - 1];
        let mid = (c.a + c.b) / 2.0;
        let marker = mid + Vector3::new(0.0, 0.0, 0.2 + model.person.marker_above_axis_m);
        let h = hand_at_point(marker.into(), T0);
        let r = robot_at(T0);
        let v = run(&mut machine(), T0, Some(&h), Some(&r));
        let a = v.assessment.unwrap_or_else(|| panic!("no assessment"));
        assert_eq!(a.separation.arm_link, glide_separation::ArmLink::Forearm, "{a:?}");
        assert!((a.separation.separation_m - 0.055).abs() < 1e-9, "{a:?}");
        assert_eq!((v.mode, v.fdcm, v.fdcm_reason), (SafetyMode::Critical, true, HAND_TOO_CLOSE));
        let tcp = Vector3::from(r.tcp_in_base_m);
        assert!((tcp - marker).norm() > 0.30, "the TCP is {} m from the hand", (tcp - marker).norm());
        // The closest points lie on the two centre lines' common perpendicular (vertical here).
        let gap = Vector3::from(a.separation.arm_point_base_m) - Vector3::from(a.separation.person_point_base_m);
        assert!((gap.norm() - 0.055).abs() < 1e-9 && gap.z < 0.0, "{a:?}");
    }

    #[test]
    fn hysteresis_sequence() {
        // Steps a second apart: the hand moves slowly between them (a jump of 0.16 m in 10 ms
        // would be a 16 m/s hand, and the velocity filter would rightly widen S_p).
        const S: u64 = 1000 * MS;
        let mut m = machine();
        let v = step(&mut m, T0, 0.25);
        assert_eq!(
            (v.mode, v.fdcm, v.fdcm_reason),
            (SafetyMode::Avoid, false, 0)
        );

        let v = step(&mut m, T0 + S, 0.09);
        assert_eq!(
            (v.mode, v.fdcm, v.fdcm_reason),
            (SafetyMode::Critical, true, HAND_TOO_CLOSE)
        );
        assert_eq!(v.fdcm_since_ns, T0 + S);

        // Between d_ACT and d_DCT after being critical: still critical.
        for (k, d) in [(2, 0.12), (3, 0.149), (4, 0.15)] {
            let v = step(&mut m, T0 + k * S, d);
            assert_eq!(
                (v.mode, v.fdcm, v.fdcm_reason),
                (SafetyMode::Critical, true, HAND_TOO_CLOSE),
                "d = {d}"
            );
            assert_eq!(v.motors_on, [true, true]);
            assert_eq!(v.fdcm_since_ns, T0 + S, "d = {d}");
        }

        let v = step(&mut m, T0 + 5 * S, 0.151);
        assert_eq!(
            (v.mode, v.fdcm, v.fdcm_reason),
            (SafetyMode::Avoid, false, 0)
        );
        assert_eq!(v.fdcm_since_ns, 0);
        assert_eq!(v.motors_on, [true, false]);

        // Released: 0.12 is plain avoidance again, no FDCM.
        let v = step(&mut m, T0 + 6 * S, 0.12);
        assert_eq!((v.mode, v.fdcm), (SafetyMode::Avoid, false));
    }

    #[test]
    fn release_is_deliberate_far_still_and_after_the_dwell() {
        // The shipped dwell this time (0.5 s, the figures below).
        let (safety, model, _) = shipped_as_is();
        assert_eq!(model.ssm.release_dwell_s, 0.5);
        let mut m = match ModeMachine::new(safety, model, [0.0; 3]) {
            Ok(m) => m,
            Err(e) => panic!("{e}"),
        };
        const S: u64 = 1000 * MS;
        let v = step(&mut m, T0, 0.05);
        assert_eq!((v.fdcm, v.fdcm_reason), (true, HAND_TOO_CLOSE));
        // Far again, but the arm is being pushed in freedrive (0.1 rad/s on joint 1): no
        // release, however long.
        let mut pushed = robot_at(T0 + S);
        pushed.qd_rad_s[0] = 0.1;
        for k in 1..4 {
            let now = T0 + k * S;
            let h = hand_at(0.35, now);
            let mut r = pushed;
            r.stamp.publish_ns = now;
            let v = run(&mut m, now, Some(&h), Some(&r));
            assert_eq!((v.fdcm, v.fdcm_reason, v.release_pending), (true, RELEASE_PENDING, true), "{k}");
            assert_eq!(v.mode, SafetyMode::Free, "the mode reflects the separation");
            assert_eq!(v.motors_on, [true, true]);
        }
        // Still now: the dwell starts; just before it ends FDCM holds, at its end it is lifted.
        let t1 = T0 + 4 * S;
        assert!(step(&mut m, t1, 0.35).release_pending);
        assert!(step(&mut m, t1 + 499 * MS, 0.35).fdcm);
        let v = step(&mut m, t1 + 500 * MS, 0.35);
        assert_eq!((v.fdcm, v.fdcm_reason, v.fdcm_since_ns, v.release_pending), (false, 0, 0, false));
        // A lost marker is an episode like any other: released only after the dwell too.
        let t2 = t1 + S;
        let r = robot_at(t2);
        assert_eq!(run(&mut m, t2, None, Some(&r)).fdcm_reason, MARKER_LOST);
        // The hand back, still, far: pending for the dwell from its first far update.
        for t in [1, 100, 200, 300, 400, 500] {
            assert_eq!(step(&mut m, t2 + t * MS, 0.35).fdcm_reason, RELEASE_PENDING, "{t} ms");
        }
        assert!(!step(&mut m, t2 + 501 * MS, 0.35).fdcm);
    }

    #[test]
    fn missing_or_untrusted_servo_angles_mean_fdcm_with_their_reason() {
        let h = hand_at(0.30, T0);
        let r = robot_at(T0);
        let judge = |w: Option<&WearableState>| machine().update(&Inputs { now_ns: T0, hand: Some(&h), robot: Some(&r), wearable: w, override_active: false });
        let v = judge(None);
        assert_eq!((v.mode, v.fdcm_reason, v.d_ro_m), (SafetyMode::Critical, SERVO_ANGLES_UNKNOWN, None));
        let mut w = wearable_at(T0);
        w.link_up = 0;
        assert_eq!(judge(Some(&w)).fdcm_reason, SERVO_ANGLES_UNKNOWN);
        let mut w = wearable_at(T0);
        w.servo_angle_rad[1] = f64::NAN;
        assert_eq!(judge(Some(&w)).fdcm_reason, SERVO_ANGLES_UNKNOWN);
        // Older than the hand's age limit (0.2 s): stale.
        let w = wearable_at(T0 - 200 * MS - 1);
        assert_eq!(judge(Some(&w)).fdcm_reason, SERVO_ANGLES_UNKNOWN);
        // From the future: corrupt.
        let w = wearable_at(T0 + 1);
        assert_eq!(judge(Some(&w)).fdcm_reason, SERVO_ANGLES_UNKNOWN | BAD_DATA);
        // Fresh: the separation is computed.
        let w = wearable_at(T0);
        assert_eq!(judge(Some(&w)).fdcm, false);
    }

    #[test]
    fn joints_out_of_range_or_nan_are_bad_data_never_a_separation() {
        let h = hand_at(0.30, T0);
        let mut r = robot_at(T0);
        r.q_rad[2] = 7.0; // beyond ±2π
        let v = run(&mut machine(), T0, Some(&h), Some(&r));
        assert_eq!((v.mode, v.fdcm_reason, v.d_ro_m), (SafetyMode::Critical, BAD_DATA, None));
        let mut r = robot_at(T0);
        r.q_rad[0] = f64::NAN;
        let v = run(&mut machine(), T0, Some(&h), Some(&r));
        assert_eq!((v.fdcm_reason, v.d_ro_m), (BAD_DATA, None));
    }

    #[test]
    fn a_fast_hand_stops_the_arm_before_d_act() {
        // The hand comes down onto the tool at 1.2 m/s, seen at 30 Hz, the arm at rest. S_p
        // grows with the speed: FDCM comes while d_RO is still above d_ACT.
        let mut m = machine();
        let frame = 33_333_333u64;
        let mut entered = None;
        for k in 0..12u64 {
            let d = 0.40 - 1.2 * (k as f64 * frame as f64 * 1e-9);
            let now = T0 + k * frame;
            let v = step(&mut m, now, d);
            if v.fdcm && entered.is_none() {
                entered = Some((d, v));
            }
        }
        let (d, v) = entered.unwrap_or_else(|| panic!("never FDCM"));
        let a = v.assessment.unwrap_or_else(|| panic!("no assessment"));
        assert!(d > 0.10 + 0.02, "FDCM only at {d} m");
        assert!(a.terms.s_p_m > 0.12 && a.fdcm_threshold_m == a.terms.s_p_m, "{:?}", a.terms);
        assert!(a.terms.v_h_m_s > 1.0, "{:?}", a.terms);
        assert_eq!(v.fdcm_reason, HAND_TOO_CLOSE);
    }

    #[test]
    fn a_measured_reaction_beyond_its_bound_is_fdcm() {
        let mut m = machine();
        let h = hand_at(0.30, T0);
        let mut r = robot_at(T0);
        r.stamp.origin_capture_ns = T0 - 400 * MS;
        r.origin_command_sent_ns = T0 - 100 * MS; // 0.3 s from capture to command > 0.15 s
        let v = run(&mut m, T0, Some(&h), Some(&r));
        assert_eq!(v.fdcm_reason, PIPELINE_LATE);
        // A measured 20 ms is taken as T_r's latency.
        let mut m = machine();
        let mut r = robot_at(T0);
        r.stamp.origin_capture_ns = T0 - 40 * MS;
        r.origin_command_sent_ns = T0 - 20 * MS;
        let v = run(&mut m, T0, Some(&h), Some(&r));
        let a = v.assessment.unwrap_or_else(|| panic!("no assessment"));
        assert!(!v.fdcm && a.latency_measured && (a.terms.t_r_s - (1.0 / 30.0 + 0.020 + 0.002)).abs() < 1e-6, "{:?}", a.terms);
    }

    #[test]
    fn hysteresis_survives_a_lost_marker() {
        let mut m = machine();
        step(&mut m, T0, 0.08);
        let r = robot_at(T0 + 10 * MS);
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
        let h = hand_at(0.5, now);
        let r = robot_at(T0); // 100 ms old > 50 ms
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
        let r = robot_at(now);

        let mut m = machine();
        let h = hand_at(0.5, T0);
        let v = run(&mut m, now, Some(&h), Some(&r));
        assert_eq!((v.mode, v.fdcm), (SafetyMode::Free, false));

        let mut m = machine();
        let h = hand_at(0.5, T0 - 1);
        let v = run(&mut m, now, Some(&h), Some(&r));
        assert_eq!(v.mode, SafetyMode::Lost);
        assert_eq!(v.fdcm_reason, HAND_STALE);
        assert_eq!(v.motors_on, [true, true]);
        assert_eq!(v.hand_in_base_m, None);
        assert_eq!(v.d_ro_m, None);
        assert_eq!(v.tcp_in_base_m, Some(robot_at(0).tcp_in_base_m));
    }

    #[test]
    fn hand_age_is_from_capture_not_publish() {
        let mut m = machine();
        let now = T0 + 300 * MS;
        let mut h = hand_at(0.5, T0); // captured 300 ms ago ...
        h.stamp.publish_ns = now; // ... though just published
        let r = robot_at(now);
        let v = run(&mut m, now, Some(&h), Some(&r));
        assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Lost, HAND_STALE));
    }

    #[test]
    fn robot_state_age_limit_and_absence() {
        // max_robot_state_age_s = 0.05.
        let now = T0 + 50 * MS;
        let h = hand_at(0.5, now);

        let r = robot_at(T0);
        let v = run(&mut machine(), now, Some(&h), Some(&r));
        assert_eq!(
            (v.mode, v.fdcm),
            (SafetyMode::Free, false),
            "exactly 50 ms is fresh"
        );

        let r = robot_at(T0 - 1);
        let v = run(&mut machine(), now, Some(&h), Some(&r));
        assert_eq!(v.fdcm_reason, ROBOT_STATE_STALE);
        // The hand is known but the distance is not: the worst case.
        assert_eq!(v.mode, SafetyMode::Critical);
        assert_eq!((v.d_ro_m, v.tcp_in_base_m), (None, None));
        assert_eq!(v.hand_in_base_m, Some(h.hand_in_base_m));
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
        let r = robot_at(T0);
        let mut h = hand_at(0.5, T0);
        h.hand_in_base_m[2] = f64::NAN;
        let v = run(&mut machine(), T0, Some(&h), Some(&r));
        assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Lost, BAD_DATA));
        assert_eq!(v.hand_in_base_m, None);

        // A field the distance does not use still condemns the message.
        let mut h = hand_at(0.5, T0);
        h.reprojection_error_px = f64::INFINITY;
        let v = run(&mut machine(), T0, Some(&h), Some(&r));
        assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Lost, BAD_DATA));

        let mut h = hand_at(0.5, T0);
        h.confidence = f64::NAN;
        let v = run(&mut machine(), T0, Some(&h), Some(&r));
        assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Lost, BAD_DATA));
    }

    #[test]
    fn nan_in_robot_state_is_bad_data() {
        let h = hand_at(0.5, T0);
        let mut r = robot_at(T0);
        r.tcp_in_base_m[0] = f64::NAN;
        let v = run(&mut machine(), T0, Some(&h), Some(&r));
        assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Critical, BAD_DATA));
        assert_eq!(v.tcp_in_base_m, None);

        let mut r = robot_at(T0);
        r.qd_rad_s[4] = f64::NEG_INFINITY;
        let v = run(&mut machine(), T0, Some(&h), Some(&r));
        assert_eq!(v.fdcm_reason, BAD_DATA);

        let mut r = robot_at(T0);
        r.mode = 0; // not a RobotMode
        let v = run(&mut machine(), T0, Some(&h), Some(&r));
        assert_eq!(v.fdcm_reason, BAD_DATA);
    }

    #[test]
    fn overflowing_distance_is_bad_data() {
        let h = hand_at_point([1e200, 1e200, 0.0], T0);
        let r = robot_at(T0);
        let v = run(&mut machine(), T0, Some(&h), Some(&r));
        assert_eq!(v.d_ro_m, None);
        assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Critical, BAD_DATA));
    }

    #[test]
    fn status_values() {
        let r = robot_at(T0);

        let mut h = hand_at(0.5, T0);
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
        let mut h = hand_at(0.5, T0);
        h.visible = 0;
        let v = run(&mut machine(), T0, Some(&h), Some(&r));
        assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Lost, BAD_DATA));
        let mut h = hand_at(0.5, T0);
        h.status = ObservationStatus::NotDetected as u32;
        let v = run(&mut machine(), T0, Some(&h), Some(&r));
        assert_eq!(v.fdcm_reason, BAD_DATA);
    }

    #[test]
    fn low_confidence_is_lost() {
        let r = robot_at(T0);
        let mut h = hand_at(0.5, T0);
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
        let r = robot_at(T0);
        let v = run(&mut machine(), T0, None, Some(&r));
        assert_eq!(
            (v.mode, v.fdcm, v.fdcm_reason),
            (SafetyMode::Lost, true, MARKER_LOST)
        );
        assert_eq!(v.motors_on, [true, true]);
        assert_eq!(v.tcp_in_base_m, Some(robot_at(0).tcp_in_base_m));
    }

    #[test]
    fn override_forces_fdcm_whatever_the_distance() {
        let mut m = machine();
        let h = hand_at(0.45, T0);
        let r = robot_at(T0);
        let w = wearable_at(T0);
        let v = m.update(&Inputs { now_ns: T0, hand: Some(&h), robot: Some(&r), wearable: Some(&w), override_active: true });
        assert_eq!(v.mode, SafetyMode::Free, "the mode still reflects the hand");
        assert_eq!((v.fdcm, v.fdcm_reason), (true, OVERRIDE));
        assert_eq!(v.motors_on, [true, true], "every FDCM drives both motors");
        assert_eq!(v.fdcm_since_ns, T0);
        assert!(v.d_ro_m.is_some_and(|d| (d - 0.45).abs() < 1e-11));

        let v = step(&mut m, T0 + MS, 0.45);
        assert_eq!((v.fdcm, v.fdcm_since_ns, v.motors_on), (false, 0, [false, false]), "released with the override");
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
        let h = hand_at(0.5, T0 - MS);
        let r = robot_at(T0 + MS);
        let v = run(&mut m, T0 + MS, Some(&h), Some(&r));
        assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Lost, BAD_DATA));

        // A robot state from the future.
        let mut m = machine();
        let h = hand_at(0.5, T0);
        let r = robot_at(T0 + 1);
        let v = run(&mut m, T0, Some(&h), Some(&r));
        assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Critical, BAD_DATA));

        // A clock of 0 ("not set").
        let v = run(&mut machine(), 0, None, None);
        assert_ne!(v.fdcm_reason & BAD_DATA, 0);
        assert_eq!(v.fdcm_since_ns, 1, "0 would read as 'not in FDCM'");
    }

    #[test]
    fn unset_stamps_are_stale() {
        let h = hand_at(0.5, 0);
        let r = robot_at(0);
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
        let r = robot_at(T0 + 2 * MS);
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
            ModeMachine::new(SafetyParams { d_act_m: -1.0, ..ok }, shipped().1, [0.0; 3]).is_err()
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
