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

use crate::orientation::ServoHistory;
use glide_separation::wearable::centred_marker_rotation_cam;
use glide_separation::{Assessment, HandSample, MonitorModel, ParamError, SeparationMonitor};
use glide_ur10::JOINT_LIMIT_RAD;
use ipc_types::{
    HandObservation, ObservationStatus, RobotMode, RobotState, SafetyMode, SafetyState, Stamp,
    WearableState, fdcm_reason,
};
use nalgebra::{Point3, UnitQuaternion, Vector3};
use serde::Deserialize;

/// `[safety]` of the workcell config: the thresholds and trust limits of the mode machine.
/// Deserialised and validated here, the crate that uses them; the workcell config composes
/// them and checks what spans sections (the ages against the camera's frame and the
/// controller's cycle, `d_ACT` against the protective distance of a still hand).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SafetyParams {
    /// `d_ACT`: at or below this separation FDCM starts (paper: 0.10 m), metres.
    pub d_act_m: f64,
    /// `d_AT`: at or below this separation the avoidance controller and one motor run (paper:
    /// 0.30 m), metres.
    pub d_at_m: f64,
    /// `d_DCT`: FDCM entered for a close hand ends only beyond this separation (design:
    /// 0.15 m), metres.
    pub d_dct_m: f64,
    /// Oldest hand observation to act on, measured from its frame's capture time, seconds.
    pub max_hand_age_s: f64,
    /// Oldest robot state to act on, measured from its publish time, seconds.
    pub max_robot_state_age_s: f64,
    /// Observations with a lower confidence are treated as a lost marker, in [0, 1).
    pub min_confidence: f64,
    /// How long an observation that says the marker was not found may be bridged by the one
    /// before it, from that one's capture to the lost frame's, seconds (0: never, the paper's
    /// rule; at most `max_hand_age_s`). While bridged, `S_p` is an unmonitored person's (the
    /// reaction time grown by the bridged time, the hand at least the onset speed) and nothing
    /// is released; beyond it, or for any other doubt, Mode 4 and FDCM as the paper says.
    #[serde(default)]
    pub marker_lost_grace_s: f64,
}

impl SafetyParams {
    /// The section's own rules: every field finite; `d_ACT`, both ages `> 0`;
    /// `d_ACT < d_AT`; `d_ACT < d_DCT` (the hysteresis band); `min_confidence` in [0, 1).
    pub fn validate(&self) -> Result<(), ParamError> {
        const S: &str = "safety";
        for (field, value) in [
            ("d_act_m", self.d_act_m),
            ("d_at_m", self.d_at_m),
            ("d_dct_m", self.d_dct_m),
            ("max_hand_age_s", self.max_hand_age_s),
            ("max_robot_state_age_s", self.max_robot_state_age_s),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(ParamError::new(
                    S,
                    field,
                    value,
                    "a finite number greater than 0",
                ));
            }
        }
        if self.d_act_m >= self.d_at_m {
            return Err(ParamError::new(
                S,
                "d_act_m",
                self.d_act_m,
                format!("less than safety.d_at_m ({}): d_ACT < d_AT", self.d_at_m),
            ));
        }
        // Without d_DCT > d_ACT there is no hysteresis band and FDCM would chatter at d_ACT.
        if self.d_dct_m <= self.d_act_m {
            return Err(ParamError::new(
                S,
                "d_dct_m",
                self.d_dct_m,
                format!(
                    "more than safety.d_act_m ({}): FDCM needs d_DCT > d_ACT for its hysteresis",
                    self.d_act_m
                ),
            ));
        }
        if !(self.marker_lost_grace_s.is_finite()
            && (0.0..=self.max_hand_age_s).contains(&self.marker_lost_grace_s))
        {
            return Err(ParamError::new(
                S,
                "marker_lost_grace_s",
                self.marker_lost_grace_s,
                format!(
                    "0 (never bridge a lost frame) to safety.max_hand_age_s ({})",
                    self.max_hand_age_s
                ),
            ));
        }
        if !(0.0..1.0).contains(&self.min_confidence) {
            return Err(ParamError::new(
                S,
                "min_confidence",
                self.min_confidence,
                "0 to below 1 (1 would reject every observation)",
            ));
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
    /// True while a lost frame is bridged by the observation before it
    /// (`safety.marker_lost_grace_s`).
    pub marker_bridged: bool,
    /// The TCP position used, base frame, metres (a fresh, well-formed robot state only).
    pub tcp_in_base_m: Option<[f64; 3]>,
    /// True while every cause has cleared but the deliberate release has not yet happened
    /// (`fdcm_reason` then holds `RELEASE_PENDING`).
    pub release_pending: bool,
    /// Vibration motors (left, right): both while in FDCM, else [`motors_for_mode`].
    pub motors_on: [bool; 2],
}

impl Verdict {
    /// The safety state published for this verdict (the separation's fields only while
    /// known), stamped `stamp`.
    pub fn safety_state(&self, stamp: Stamp) -> SafetyState {
        let mut state = SafetyState {
            stamp,
            mode: self.mode as u8,
            fdcm: u8::from(self.fdcm),
            fdcm_reason: self.fdcm_reason,
            fdcm_since_ns: self.fdcm_since_ns,
            hand_in_base_m: self.hand_in_base_m.unwrap_or_default(),
            tcp_in_base_m: self.tcp_in_base_m.unwrap_or_default(),
            speed_scale: 1.0,
            ..SafetyState::default()
        };
        if let Some(a) = self.assessment {
            state.separation_known = 1;
            state.d_ro_m = a.separation.separation_m;
            state.arm_link = a.separation.arm_link as u8;
            state.person_part = a.separation.person_part as u8;
            state.arm_point_base_m = a.separation.arm_point_base_m.into();
            state.person_point_base_m = a.separation.person_point_base_m.into();
            state.protective_distance_m = a.terms.s_p_m;
            state.fdcm_threshold_m = a.fdcm_threshold_m;
            state.speed_scale = a.speed_scale;
            state.hand_velocity_base_m_s = a.hand_velocity_base_m_s.into();
            state.reaction_time_s = a.terms.t_r_s;
        }
        state
    }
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
    /// The servos' measured angles over the last moments: a frame is seen with the angles
    /// they had when it was captured.
    servo_history: ServoHistory,
    /// The capture time of the observation last folded into the monitor.
    monitored_capture_ns: Option<u64>,
    /// The newest trusted observation (it stands in for a briefly lost one).
    last_trusted_hand: Option<HandObservation>,
    /// `marker_lost_grace_s` in ns.
    marker_lost_grace_ns: u64,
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
    pub fn new(
        params: SafetyParams,
        model: MonitorModel,
        hand_offset_marker_m: [f64; 3],
    ) -> Result<Self, ParamError> {
        params.validate()?;
        Ok(Self {
            params,
            max_hand_age_ns: seconds_to_ns(params.max_hand_age_s),
            max_robot_state_age_ns: seconds_to_ns(params.max_robot_state_age_s),
            clock_ns: None,
            last_hand_capture_ns: None,
            last_robot_publish_ns: None,
            last_wearable_publish_ns: None,
            servo_history: ServoHistory::default(),
            monitored_capture_ns: None,
            last_trusted_hand: None,
            marker_lost_grace_ns: seconds_to_ns(params.marker_lost_grace_s),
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
        // A lost frame bridged by the observation before it, or the hand as assessed.
        let mut bridged = self.bridge(&hand, inputs.hand, now_ns);
        let (mut hand_trusted, hand_reason, coast_s) = match &bridged {
            Some((h, coast_s)) => (Some(h), 0, *coast_s),
            None => {
                if let Some(h) = hand.trusted {
                    self.last_trusted_hand = Some(*h);
                }
                (hand.trusted, hand.reason, 0.0)
            }
        };
        reason |= hand_reason | robot.reason | servo.1;

        // The pipeline's reaction as measured: a frame's capture to the first command derived
        // from it leaving device-io, both stamps in the robot state.
        if let Some(r) = robot.trusted {
            let (sent, captured) = (r.origin_command_sent_ns, r.stamp.origin_capture_ns);
            if captured > 0 && sent >= captured {
                self.monitor
                    .observe_latency(now_ns, (sent - captured) as f64 * 1e-9);
            }
        }

        // The person model: a trusted observation and the servo angles it was seen with (when
        // its frame was captured; the angles now if the history does not reach back so far).
        match (hand_trusted, servo.0) {
            (Some(h), Some(servo_now_rad)) => {
                if self.monitored_capture_ns != Some(h.stamp.origin_capture_ns) {
                    let servo_rad = self
                        .servo_angles_at(h.stamp.origin_capture_ns)
                        .unwrap_or(servo_now_rad);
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
        if let (true, Some(r)) = (
            hand_trusted.is_some() && servo.0.is_some() && reason & fdcm_reason::BAD_DATA == 0,
            robot.trusted,
        ) {
            match self
                .monitor
                .assess_coasting(now_ns, &r.q_rad, &r.qd_rad_s, coast_s)
            {
                Some(a) if a.separation.separation_m.is_finite() && a.terms.s_p_m.is_finite() => {
                    assessment = Some(a)
                }
                // Finite inputs can still overflow (e.g. 1e200 m): not a distance to act on.
                _ => reason |= fdcm_reason::BAD_DATA,
            }
        }
        // A bridge is for a person well clear: one the unmonitored S_p does not clear (or with
        // no distance to judge) is a lost marker, as the paper has it, not a close hand.
        if bridged.is_some()
            && !assessment.is_some_and(|a| a.separation.separation_m > a.fdcm_threshold_m)
        {
            bridged = None;
            hand_trusted = None;
            assessment = None;
            reason |= fdcm_reason::MARKER_LOST;
            self.lose_hand();
        }
        let d_ro_m = assessment.map(|a| a.separation.separation_m);
        if assessment.is_some_and(|a| a.latency_too_long) {
            reason |= fdcm_reason::PIPELINE_LATE;
        }

        // Hysteresis (paper Case 3, with S_p): enter at d ≤ max(d_ACT, S_p), leave only beyond
        // the release distance. Only a distance from trusted inputs moves the latch.
        let release_distance_m = assessment.map(|a| {
            self.params
                .d_dct_m
                .max(a.terms.s_p_m + (self.params.d_dct_m - self.params.d_act_m))
        });
        if let (Some(a), Some(release)) = (assessment, release_distance_m) {
            if a.separation.separation_m <= a.fdcm_threshold_m {
                self.too_close_latched = true;
            } else if a.separation.separation_m > release && bridged.is_none() {
                // Only a hand seen releases the latch: a bridged one stands in to keep the arm
                // working, never to let it go again.
                self.too_close_latched = false;
            }
        }
        if self.too_close_latched {
            reason |= fdcm_reason::HAND_TOO_CLOSE;
        }

        let mode = match (hand_trusted, d_ro_m) {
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
            // A bridged frame keeps an episode as it is: the release waits for a hand seen.
            let ready = bridged.is_none()
                && matches!((assessment, d_ro_m, release_distance_m), (Some(a), Some(d), Some(release)) if d > release && a.arm_still);
            if ready {
                let since = *self.release_since_ns.get_or_insert(clock_ns);
                release_pending = clock_ns.saturating_sub(since)
                    < seconds_to_ns(self.monitor.model().ssm.release_dwell_s);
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
            hand_in_base_m: hand_trusted.map(|h| h.hand_in_base_m),
            marker_bridged: bridged.is_some(),
            tcp_in_base_m: robot.trusted.map(|r| r.tcp_in_base_m),
            release_pending,
            motors_on: if fdcm {
                [true, true]
            } else {
                motors_for_mode(mode)
            },
        }
    }

    fn lose_hand(&mut self) {
        self.monitor.lose_hand();
        self.monitored_capture_ns = None;
    }

    /// The observation that bridges a lost frame, with how much older it is than the lost
    /// one (s): only when the newest observation is well-formed, fresh and says no more than
    /// "not found" (any other doubt is FDCM at once), the one before it is the hand the
    /// monitor holds, and it was captured within `marker_lost_grace_s` of the lost frame.
    fn bridge(
        &self,
        hand: &Assessed<'_, HandObservation>,
        newest: Option<&HandObservation>,
        now_ns: u64,
    ) -> Option<(HandObservation, f64)> {
        if self.marker_lost_grace_ns == 0 || hand.reason != fdcm_reason::MARKER_LOST {
            return None;
        }
        let (lost, last) = (newest?, self.last_trusted_hand?);
        let (lost_ns, last_ns) = (lost.stamp.origin_capture_ns, last.stamp.origin_capture_ns);
        let held = self.monitored_capture_ns == Some(last_ns);
        let within = lost_ns > last_ns && lost_ns - last_ns <= self.marker_lost_grace_ns;
        let fresh = now_ns.saturating_sub(last_ns) <= self.max_hand_age_ns;
        (held && within && fresh).then(|| (last, (lost_ns - last_ns) as f64 * 1e-9))
    }

    /// The person model's input from a trusted observation and the servo angles: the marker's
    /// centre (the tracked point less its offset) and its servo-centred rotation in the base
    /// frame, through the camera's rotation the observation itself carries
    /// (`R_B^C = R_B^M (R_C^M)⁻¹`). `None` when the rotations are not rotations.
    fn hand_sample(&self, h: &HandObservation, servo_rad: [f64; 2]) -> Option<HandSample> {
        let rotation = |v: [f64; 3]| {
            let v = Vector3::from(v);
            (v.iter().all(|x| x.is_finite()) && v.norm() < 1e3)
                .then(|| UnitQuaternion::from_scaled_axis(v))
        };
        let marker_base = rotation(h.marker_rotation_base)?;
        let marker_cam = rotation(h.marker_rotation_cam)?;
        let camera_base = marker_base * marker_cam.inverse();
        let centred_rotation_base =
            camera_base * centred_marker_rotation_cam(&marker_cam, servo_rad);
        let marker_base_m =
            Point3::from(h.hand_in_base_m) - marker_base * self.hand_offset_marker_m;
        let orientation_uncertain = h.ambiguous != 0 || h.orientation_jump != 0;
        Some(HandSample {
            capture_ns: h.stamp.origin_capture_ns,
            marker_base_m: marker_base_m.coords,
            centred_rotation_base,
            margin_m: self.monitor.model().person.margin_m(
                h.reprojection_error_px,
                h.position_std_cam_m,
                orientation_uncertain,
            ),
        })
    }

    /// The hand observation if it is visible, well-formed, confident and fresh.
    fn assess_hand<'a>(
        &mut self,
        hand: Option<&'a HandObservation>,
        now_ns: u64,
    ) -> Assessed<'a, HandObservation> {
        let Some(h) = hand else {
            return Assessed {
                trusted: None,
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
            // The detector saw the reference marker off its calibrated place: T_B^C is wrong.
            Some(ObservationStatus::CameraMoved) => reason |= fdcm_reason::CAMERA_MOVED,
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
            trusted: (reason == 0).then_some(h),
            reason,
        }
    }

    /// The robot state if it is fresh and well-formed, its joints within their range.
    fn assess_robot<'a>(
        &mut self,
        robot: Option<&'a RobotState>,
        now_ns: u64,
    ) -> Assessed<'a, RobotState> {
        let Some(r) = robot else {
            return Assessed {
                trusted: None,
                reason: fdcm_reason::ROBOT_STATE_STALE,
            };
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
            trusted: (reason == 0).then_some(r),
            reason,
        }
    }

    /// The servo angles `[lower, upper]` if the wearable's state is fresh (its age limit is the
    /// hand's), its link up and both angles finite; else `SERVO_ANGLES_UNKNOWN`.
    fn assess_wearable(
        &mut self,
        wearable: Option<&WearableState>,
        now_ns: u64,
    ) -> (Option<[f64; 2]>, u32) {
        let unknown = (None, fdcm_reason::SERVO_ANGLES_UNKNOWN);
        let Some(w) = wearable else { return unknown };
        let (stamp_reason, accept) = check_stamp(
            w.stamp.publish_ns,
            now_ns,
            self.last_wearable_publish_ns,
            self.max_hand_age_ns,
            fdcm_reason::SERVO_ANGLES_UNKNOWN,
        );
        if accept {
            self.last_wearable_publish_ns = Some(w.stamp.publish_ns);
        }
        if stamp_reason != 0 {
            // A stamp from the future or from before one already seen is corrupt.
            return (
                None,
                if stamp_reason == fdcm_reason::BAD_DATA {
                    fdcm_reason::BAD_DATA | fdcm_reason::SERVO_ANGLES_UNKNOWN
                } else {
                    stamp_reason
                },
            );
        }
        match crate::measured_servo_angles(w.link_up, w.servo_angle_rad) {
            Some(angles) => {
                self.servo_history.record(w.stamp.publish_ns, angles);
                (Some(angles), 0)
            }
            None => unknown,
        }
    }

    /// The servos' measured angles `[lower, upper]` at `t_ns` (a frame's capture time), from
    /// the fresh wearable states this machine has seen; `None` before the oldest it keeps.
    pub fn servo_angles_at(&self, t_ns: u64) -> Option<[f64; 2]> {
        self.servo_history.at(t_ns)
    }
}
