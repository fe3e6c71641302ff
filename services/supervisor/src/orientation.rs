//! The marker-orientation controller: steers the wearable's two SG90 servos so the marker's
//! face stays near 40° about the camera y axis and 20° about its x axis (paper §III, Exp. 2:
//! "a hysteresis controller, which guaranteed both angles stayed within a 10 degrees range
//! centered around the desired values"; design.md: ±5° band).
//!
//! # The wearable model
//!
//! Each servo turns the marker about one camera axis, and an angle added at the servo adds the
//! same angle to the marker's inclination (the simulated wearable is built this way; see
//! [`model_inclinations`]):
//!
//! ```text
//! inclination_y = forearm_y + (servo_lower − π/2)     // lower servo, index 0
//! inclination_x = forearm_x + (servo_upper − π/2)     // upper servo, index 1
//! ```
//!
//! with `forearm_*` the inclination the marker would have with both servos centred (π/2), set
//! by how the person holds their arm. So the servo angle that reaches a target inclination is
//! `servo + (target − measured)`, without knowing the forearm's pose, where `servo` is the
//! angle the servo had **when the frame was captured** ([`ServoHistory`]): a webcam's frame is
//! 60–90 ms old by the time its inclination is measured, and a servo still turning from the
//! last correction has moved since; adding the old frame's error to where the servo is now
//! corrects twice, and the loop overshoots and swings (the simulated webcam showed swings of
//! ±40° that ended with the marker turned out of the detector's reach). If the real device's
//! servos turn the other way, this sign is what changes.
//!
//! # The hysteresis, per axis
//!
//! - **Holding**: the command does not change while `|target − measured| ≤ band`, so a hand
//!   that shakes a little does not make the servos chatter.
//! - **Correcting**: once the error leaves the band, every update commands
//!   `servo_at_capture + error` (clamped to the servo range) until `|error| ≤ settle`; then the
//!   axis holds again at its last command.
//!
//! Measurements that are missing (`None`: no usable observation) or not finite, and servo
//! angles that are not finite, leave that axis's command and state unchanged (design.md
//! "The four modes": marker lost → keep the last orientation).

use std::f64::consts::{FRAC_PI_2, PI};

use glide_separation::ParamError;
/// The wearable's device model lives with the person model (`glide_separation::wearable`).
pub use glide_separation::wearable::{SERVO_CENTRE_RAD, model_inclinations};
use serde::Deserialize;

/// The servos' range (SG90: 0 to π), radians: commands are clamped to it.
pub const SERVO_RANGE_RAD: (f64, f64) = (0.0, PI);

/// `[orientation]` of the workcell config: the targets and the hysteresis of the orientation
/// controller. Deserialised and validated here, the crate that uses them.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OrientationParams {
    /// Target inclination about the camera x axis (paper: 20°), radians, in [−π/2, π/2].
    pub target_x_rad: f64,
    /// Target inclination about the camera y axis (paper: 40°), radians, in [−π, π].
    pub target_y_rad: f64,
    /// Half-width of the hold band around each target (paper: ±5°), radians.
    pub band_rad: f64,
    /// A correcting axis stops once within this of its target, radians; `0 < settle < band`.
    pub settle_rad: f64,
}

impl OrientationParams {
    /// The section's rules: every field finite; `target_x_rad` in [−π/2, π/2] (the range of
    /// `asin`), `target_y_rad` in [−π, π] (of `atan2`); `0 < settle_rad < band_rad`.
    pub fn validate(&self) -> Result<(), ParamError> {
        const S: &str = "orientation";
        for (field, value, limit, range) in [
            (
                "target_x_rad",
                self.target_x_rad,
                FRAC_PI_2,
                "an inclination from -pi/2 to pi/2 rad",
            ),
            (
                "target_y_rad",
                self.target_y_rad,
                PI,
                "an inclination from -pi to pi rad",
            ),
        ] {
            if !(value.is_finite() && (-limit..=limit).contains(&value)) {
                return Err(ParamError::new(S, field, value, range));
            }
        }
        for (field, value) in [("band_rad", self.band_rad), ("settle_rad", self.settle_rad)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(ParamError::new(
                    S,
                    field,
                    value,
                    "a finite angle greater than 0, radians",
                ));
            }
        }
        // Settle inside the band is the hysteresis: stop well inside, restart only outside.
        if self.settle_rad >= self.band_rad {
            return Err(ParamError::new(
                S,
                "settle_rad",
                self.settle_rad,
                format!("less than orientation.band_rad ({})", self.band_rad),
            ));
        }
        Ok(())
    }
}

/// The hysteresis controller of the wearable's two servos. Servo arrays are `[lower, upper]`:
/// the lower servo turns the marker about the camera y axis, the upper about the x axis.
#[derive(Debug, Clone)]
pub struct ServoController {
    params: OrientationParams,
    /// The last command, `[lower, upper]`, radians; `None` before the first update.
    command_rad: Option<[f64; 2]>,
    /// Per servo: true while correcting (left the band, not yet settled).
    correcting: [bool; 2],
}

/// `a` wrapped into [−π, π]: the shortest turn between two angles.
fn wrap_pi(a: f64) -> f64 {
    let w = a.rem_euclid(2.0 * PI);
    if w > PI { w - 2.0 * PI } else { w }
}

impl ServoController {
    /// A controller holding, with no command yet.
    pub fn new(params: OrientationParams) -> Result<Self, ParamError> {
        params.validate()?;
        Ok(Self {
            params,
            command_rad: None,
            correcting: [false; 2],
        })
    }

    /// The parameters in force.
    pub fn params(&self) -> &OrientationParams {
        &self.params
    }

    /// The last command `[lower, upper]`, radians, if any.
    pub fn command_rad(&self) -> Option<[f64; 2]> {
        self.command_rad
    }

    /// Per servo `[lower, upper]`: true while the axis is correcting.
    pub fn correcting(&self) -> [bool; 2] {
        self.correcting
    }

    /// From the measured inclinations (only when the observation is usable; None → hold the
    /// last command) and the servos' angles when that frame was captured
    /// ([`ServoHistory::at`] its capture stamp; the angles now only when the history does not
    /// reach back that far), the servo targets [lower, upper].
    ///
    /// Before the first command, holding means staying where the servos are (clamped to the
    /// range), or the range's middle for a servo whose angle is not finite.
    pub fn update(
        &mut self,
        measured_x_rad: Option<f64>,
        measured_y_rad: Option<f64>,
        servo_now_rad: [f64; 2],
    ) -> [f64; 2] {
        let (lo, hi) = SERVO_RANGE_RAD;
        let clamp = |a: f64| a.clamp(lo, hi);
        let mut command = self.command_rad.unwrap_or_else(|| {
            servo_now_rad.map(|a| {
                if a.is_finite() {
                    clamp(a)
                } else {
                    0.5 * (lo + hi)
                }
            })
        });
        // Index by servo: the lower one serves the y inclination, the upper one the x.
        let measured = [measured_y_rad, measured_x_rad];
        let target = [self.params.target_y_rad, self.params.target_x_rad];
        for servo in 0..2 {
            let (Some(m), now) = (measured[servo], servo_now_rad[servo]) else {
                continue;
            };
            if !m.is_finite() || !now.is_finite() {
                continue;
            }
            let error = wrap_pi(target[servo] - m);
            if self.correcting[servo] {
                if error.abs() <= self.params.settle_rad {
                    // Settled: hold at the last command.
                    self.correcting[servo] = false;
                    continue;
                }
            } else if error.abs() > self.params.band_rad {
                self.correcting[servo] = true;
            } else {
                continue;
            }
            // The model is additive, so the angle that cancels the error is the servo's angle
            // when the frame was captured + the error.
            command[servo] = clamp(now + error);
        }
        self.command_rad = Some(command);
        command
    }
}

/// Most wearable states a [`ServoHistory`] keeps: 0.64 s at device-io's 100 Hz, longer than
/// any frame the supervisor trusts is old.
pub const SERVO_HISTORY_LEN: usize = 64;

/// The servos' measured angles over the last moments, to know where they were when a frame
/// was captured. A fixed ring, no allocation after construction.
#[derive(Debug, Clone)]
pub struct ServoHistory {
    /// `(t_ns, [lower, upper])`, oldest first from `start`.
    samples: [(u64, [f64; 2]); SERVO_HISTORY_LEN],
    start: usize,
    len: usize,
}

impl Default for ServoHistory {
    fn default() -> Self {
        Self {
            samples: [(0, [SERVO_CENTRE_RAD; 2]); SERVO_HISTORY_LEN],
            start: 0,
            len: 0,
        }
    }
}

impl ServoHistory {
    fn get(&self, k: usize) -> (u64, [f64; 2]) {
        self.samples[(self.start + k) % SERVO_HISTORY_LEN]
    }

    /// The servos measured `angles` at `t_ns`. Ignored unless later than the newest sample and
    /// finite (a state seen again, or one from before, adds nothing).
    pub fn record(&mut self, t_ns: u64, angles: [f64; 2]) {
        if !angles.iter().all(|a| a.is_finite())
            || (self.len > 0 && t_ns <= self.get(self.len - 1).0)
        {
            return;
        }
        if self.len == SERVO_HISTORY_LEN {
            self.start = (self.start + 1) % SERVO_HISTORY_LEN;
            self.len -= 1;
        }
        self.samples[(self.start + self.len) % SERVO_HISTORY_LEN] = (t_ns, angles);
        self.len += 1;
    }

    /// The angles at `t_ns`: linear between the samples around it, the newest at or after the
    /// newest sample; `None` before the oldest one (or with no sample).
    pub fn at(&self, t_ns: u64) -> Option<[f64; 2]> {
        if self.len == 0 || t_ns < self.get(0).0 {
            return None;
        }
        let newest = self.get(self.len - 1);
        if t_ns >= newest.0 {
            return Some(newest.1);
        }
        // The first sample after t (there is one: t is before the newest).
        let after = (1..self.len).find(|&k| self.get(k).0 > t_ns)?;
        let (a, b) = (self.get(after - 1), self.get(after));
        let f = (t_ns - a.0) as f64 / (b.0 - a.0) as f64;
        Some([0, 1].map(|i| a.1[i] + f * (b.1[i] - a.1[i])))
    }
}

/// The servo angles a wearable state measures, if it measures any: only while the link is up
/// (a down link's state carries zeros, which are no measurement) and only finite ones. Holding
/// the servos at a state's zeros would turn the marker away from the camera for good.
pub fn measured_servo_angles(link_up: u8, servo_angle_rad: [f64; 2]) -> Option<[f64; 2]> {
    (link_up != 0 && servo_angle_rad.iter().all(|a| a.is_finite())).then_some(servo_angle_rad)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn deg(d: f64) -> f64 {
        d.to_radians()
    }

    /// The paper's targets and band exactly, with a 1° settle (about an SG90's resolution):
    /// the hand-worked numbers below use these; the shipped file rounds them to 3 digits
    /// (checked in `shipped_values_are_the_papers`).
    fn paper() -> OrientationParams {
        OrientationParams {
            target_x_rad: deg(20.0),
            target_y_rad: deg(40.0),
            band_rad: deg(5.0),
            settle_rad: deg(1.0),
        }
    }

    fn controller() -> ServoController {
        match ServoController::new(paper()) {
            Ok(c) => c,
            Err(e) => panic!("default params rejected: {e}"),
        }
    }

    fn close(a: [f64; 2], b: [f64; 2]) -> bool {
        (a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12
    }

    const C: f64 = SERVO_CENTRE_RAD;

    #[test]
    fn shipped_values_are_the_papers() {
        let text = match std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/workcell.toml"
        )) {
            Ok(t) => t,
            Err(e) => panic!("the shipped config: {e}"),
        };
        #[derive(Deserialize)]
        struct File {
            orientation: OrientationParams,
        }
        let p = match toml::from_str::<File>(&text) {
            Ok(f) => f.orientation,
            Err(e) => panic!("the shipped [orientation]: {e}"),
        };
        let paper = paper();
        for (shipped, exact) in [
            (p.target_x_rad, paper.target_x_rad),
            (p.target_y_rad, paper.target_y_rad),
            (p.band_rad, paper.band_rad),
            (p.settle_rad, paper.settle_rad),
        ] {
            assert!(
                (shipped - exact).abs() < 1e-3,
                "{shipped} against the paper's {exact}"
            );
        }
        assert_eq!(p.validate(), Ok(()));
        assert_eq!(paper.validate(), Ok(()));
        assert_eq!(SERVO_RANGE_RAD, (0.0, PI));
    }

    #[test]
    fn model_is_additive_about_the_centre() {
        let (x, y) = model_inclinations(deg(10.0), deg(30.0), [C + deg(10.0), C + deg(10.0)]);
        assert!((x - deg(20.0)).abs() < 1e-12 && (y - deg(40.0)).abs() < 1e-12);
        let (x, y) = model_inclinations(0.0, 0.0, [C, C]);
        assert_eq!((x, y), (0.0, 0.0));
    }

    #[test]
    fn inside_band_holds() {
        let mut c = controller();
        // First update: +4.9° on y, −4.9° on x, both inside ±5° → stay where the servos are.
        let cmd = c.update(Some(deg(20.0 - 4.9)), Some(deg(40.0 + 4.9)), [C, C]);
        assert_eq!(cmd, [C, C]);
        assert_eq!(c.correcting(), [false, false]);
        // The servos read back slightly elsewhere (dead band); the command does not follow.
        let cmd = c.update(Some(deg(24.0)), Some(deg(36.0)), [C + 0.01, C - 0.01]);
        assert_eq!(cmd, [C, C]);
        // Just inside the band edge still holds.
        let cmd = c.update(Some(deg(24.999)), Some(deg(35.001)), [C, C]);
        assert_eq!(cmd, [C, C]);
    }

    #[test]
    fn outside_band_moves_by_the_error() {
        let mut c = controller();
        // y measured 46° (6° above 40°): lower servo from 90° to 84°.
        // x measured 12° (8° below 20°): upper servo from 90° to 98°.
        let cmd = c.update(Some(deg(12.0)), Some(deg(46.0)), [C, C]);
        assert!(close(cmd, [C - deg(6.0), C + deg(8.0)]), "{cmd:?}");
        assert_eq!(c.correcting(), [true, true]);
    }

    #[test]
    fn corrects_until_settled_then_holds() {
        let mut c = controller();
        // y 6° out → correct: lower = 90° − 6° = 84°.
        let cmd = c.update(Some(deg(20.0)), Some(deg(46.0)), [C, C]);
        assert!(close(cmd, [C - deg(6.0), C]), "{cmd:?}");
        // The servo has only reached 87° and the marker reads 43°: inside the band but not
        // settled → keep correcting from where the servo is: 87° − 3° = 84°.
        let cmd = c.update(Some(deg(20.0)), Some(deg(43.0)), [C - deg(3.0), C]);
        assert!(close(cmd, [C - deg(6.0), C]), "{cmd:?}");
        assert_eq!(c.correcting(), [true, false]);
        // 1.5° off, still more than the 1° settle: 84° + (−1.5°) = 82.5° from an 84° servo.
        let cmd = c.update(Some(deg(20.0)), Some(deg(41.5)), [C - deg(6.0), C]);
        assert!(close(cmd, [C - deg(7.5), C]), "{cmd:?}");
        // 0.5° off: settled → hold at 82.5°.
        let held = c.update(Some(deg(20.0)), Some(deg(40.5)), [C - deg(7.5), C]);
        assert!(close(held, [C - deg(7.5), C]), "{held:?}");
        assert_eq!(c.correcting(), [false, false]);
        // Drifting back to 4° off stays held (inside the band again).
        let cmd = c.update(Some(deg(20.0)), Some(deg(44.0)), [C - deg(7.5), C]);
        assert_eq!(cmd, held);
    }

    #[test]
    fn clamps_at_the_range_ends() {
        let mut c = controller();
        // Needs +30° on the upper servo from 170°: clamps at 180°.
        let cmd = c.update(Some(deg(-10.0)), Some(deg(40.0)), [C, deg(170.0)]);
        assert_eq!(cmd[1], PI);
        assert_eq!(cmd[0], C);
        // Still 20° short: keeps correcting, the command stays clamped (no chatter).
        let cmd = c.update(Some(deg(0.0)), Some(deg(40.0)), [C, PI]);
        assert_eq!(cmd[1], PI);
        assert_eq!(c.correcting(), [false, true]);

        let mut c = controller();
        // Needs −30° on the lower servo from 10°: clamps at 0.
        let cmd = c.update(Some(deg(20.0)), Some(deg(70.0)), [deg(10.0), C]);
        assert_eq!(cmd[0], 0.0);

        // A servo reading outside the range is clamped when held too.
        let mut c = controller();
        let cmd = c.update(None, None, [-0.2, 3.5]);
        assert_eq!(cmd, [0.0, PI]);
    }

    #[test]
    fn none_and_non_finite_hold() {
        let mut c = controller();
        let first = c.update(Some(deg(10.0)), Some(deg(50.0)), [C, C]);
        assert!(close(first, [C - deg(10.0), C + deg(10.0)]));
        for (mx, my) in [
            (None, None),
            (Some(f64::NAN), Some(f64::NAN)),
            (Some(f64::INFINITY), Some(f64::NEG_INFINITY)),
        ] {
            let cmd = c.update(mx, my, [C, C]);
            assert_eq!(cmd, first, "{mx:?} {my:?}");
            assert_eq!(c.correcting(), [true, true], "the axis state is kept");
        }
        // A servo angle that is not finite cannot be corrected from: hold.
        let cmd = c.update(Some(deg(10.0)), Some(deg(50.0)), [f64::NAN, f64::NAN]);
        assert_eq!(cmd, first);
        // Before any command, holding with unreadable servos means the range's middle.
        let mut c = controller();
        assert_eq!(c.update(None, None, [f64::NAN, C - 0.1]), [C, C - 0.1]);
        assert_eq!(c.command_rad(), Some([C, C - 0.1]));
    }

    #[test]
    fn axes_are_independent() {
        let mut c = controller();
        // x 7° out, y inside: only the upper servo moves; y measurement missing later holds y.
        let cmd = c.update(Some(deg(27.0)), Some(deg(41.0)), [C, C]);
        assert!(close(cmd, [C, C - deg(7.0)]), "{cmd:?}");
        let cmd = c.update(Some(deg(24.0)), None, [C + 0.3, C - deg(7.0)]);
        assert!(close(cmd, [C, C - deg(11.0)]), "{cmd:?}");
    }

    #[test]
    fn closed_loop_settles_and_stops() {
        // The simulated wearable: servos reach their command each step, the forearm tilts once.
        let mut c = controller();
        let mut servo = [C, C];
        let mut forearm = (deg(5.0), deg(25.0)); // needs +15° on both servos
        let mut moves = 0;
        for step in 0..40 {
            if step == 20 {
                forearm = (deg(-3.0), deg(31.0));
            }
            let (mx, my) = model_inclinations(forearm.0, forearm.1, servo);
            let cmd = c.update(Some(mx), Some(my), servo);
            if cmd != servo {
                moves += 1;
            }
            servo = cmd;
        }
        let (mx, my) = model_inclinations(forearm.0, forearm.1, servo);
        assert!((mx - deg(20.0)).abs() <= deg(1.0) && (my - deg(40.0)).abs() <= deg(1.0));
        // One correction per tilt: no chatter.
        assert_eq!(moves, 2);
        assert_eq!(c.correcting(), [false, false]);
    }

    /// A wearable whose marker is measured 78 ms after its frame's capture (a webcam's
    /// latency) and whose servos slew as an SG90's: the controller given the servo angles at
    /// each frame's capture settles; given the angles now it swings. Returns how often the
    /// command changed and the last error, radians.
    fn delayed_loop(at_capture: bool) -> (usize, f64) {
        let mut c = controller();
        let forearm = (deg(-10.0), deg(5.0)); // needs +30° and +35°
        // 2 ms steps; an SG90 turns 60° in 0.1 s: 1.2° a step.
        let slew = deg(1.2);
        let mut servo_log: Vec<[f64; 2]> = vec![[C, C]];
        let mut command = [C, C];
        let mut commands_changed = 0;
        for step in 1..600 {
            let prev = *servo_log.last().unwrap_or(&[C, C]);
            let servo = [0, 1].map(|i| prev[i] + (command[i] - prev[i]).clamp(-slew, slew));
            servo_log.push(servo);
            // A frame every 15 steps (30 Hz), its inclination measured 39 steps (78 ms: the
            // webcam's 60 ms and the detector's) after its capture.
            if step % 15 == 0 && step >= 39 {
                let captured = step - 39;
                let then = servo_log[captured];
                let (mx, my) = model_inclinations(forearm.0, forearm.1, then);
                let new = c.update(Some(mx), Some(my), if at_capture { then } else { servo });
                commands_changed += usize::from(new != command);
                command = new;
            }
        }
        let last = *servo_log.last().unwrap_or(&[C, C]);
        let (mx, my) = model_inclinations(forearm.0, forearm.1, last);
        let error = (mx - deg(20.0)).abs().max((my - deg(40.0)).abs());
        (commands_changed, error)
    }

    #[test]
    fn a_late_frame_is_corrected_from_where_the_servo_was_when_it_was_captured() {
        let (changes, error) = delayed_loop(true);
        assert!(error <= deg(1.0), "settled {:.1}° off", error.to_degrees());
        assert!(changes <= 4, "{changes} commands for one tilt");
        // The same loop from the servo's angle now overshoots and keeps correcting.
        let (changes_now, _) = delayed_loop(false);
        assert!(changes_now > 2 * changes, "{changes_now} against {changes}");
    }

    #[test]
    fn the_history_interpolates_between_samples_and_knows_its_reach() {
        let mut h = ServoHistory::default();
        assert_eq!(h.at(5), None);
        h.record(100, [1.0, 2.0]);
        h.record(200, [2.0, 4.0]);
        h.record(200, [9.0, 9.0]); // seen again: ignored
        h.record(150, [9.0, 9.0]); // from before: ignored
        h.record(300, [f64::NAN, 1.0]); // not finite: ignored
        assert_eq!(h.at(99), None);
        assert_eq!(h.at(100), Some([1.0, 2.0]));
        assert_eq!(h.at(150), Some([1.5, 3.0]));
        assert_eq!(h.at(1_000), Some([2.0, 4.0]));
        // A full ring forgets its oldest.
        for k in 0..SERVO_HISTORY_LEN as u64 {
            h.record(1_000 + k, [0.5, 0.5]);
        }
        assert_eq!(h.at(150), None);
        assert_eq!(h.at(1_000), Some([0.5, 0.5]));
    }

    #[test]
    fn error_wraps_to_the_shorter_turn() {
        let mut c = controller();
        // y measured −170°: 40 − (−170) = 210°, i.e. −150° the short way → clamps at 0 from 90°.
        let cmd = c.update(Some(deg(20.0)), Some(deg(-170.0)), [C, C]);
        assert_eq!(cmd[0], 0.0);
    }

    #[test]
    fn param_validation() {
        let ok = paper();
        let bad = |f: fn(&mut OrientationParams)| {
            let mut p = ok;
            f(&mut p);
            p.validate().err().map(|e| (e.field, e.found))
        };
        let named =
            |field: &str, found: &str| Some((format!("orientation.{field}"), found.to_string()));
        assert_eq!(bad(|p| p.band_rad = 0.0), named("band_rad", "0"));
        assert_eq!(bad(|p| p.settle_rad = -0.01), named("settle_rad", "-0.01"));
        assert_eq!(
            bad(|p| p.settle_rad = p.band_rad),
            named("settle_rad", &ok.band_rad.to_string())
        );
        assert_eq!(
            bad(|p| p.target_y_rad = f64::NAN),
            named("target_y_rad", "NaN")
        );
        assert_eq!(bad(|p| p.target_x_rad = 2.0), named("target_x_rad", "2"));
        assert_eq!(bad(|p| p.target_y_rad = -4.0), named("target_y_rad", "-4"));
        assert!(
            ServoController::new(OrientationParams {
                band_rad: -1.0,
                ..ok
            })
            .is_err()
        );
        let msg = OrientationParams {
            settle_rad: 1.0,
            ..ok
        }
        .validate()
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
        assert!(
            msg.contains("orientation.settle_rad = 1")
                && msg.contains("less than orientation.band_rad"),
            "{msg}"
        );
    }

    #[test]
    fn only_an_up_link_measures_the_servos() {
        assert_eq!(measured_servo_angles(1, [0.3, 1.2]), Some([0.3, 1.2]));
        assert_eq!(measured_servo_angles(0, [0.0, 0.0]), None);
        assert_eq!(measured_servo_angles(1, [f64::NAN, 1.2]), None);
    }
}
