//! Choosing between the two poses a single square marker allows.
//!
//! IPPE returns two solutions; their orientations mirror each other about the line of sight,
//! their positions nearly agree. Far from the fronto-parallel view the wrong one explains the
//! corners clearly worse; near it (or on a small, noisy marker) both explain them about equally
//! well and picking by error alone flips the orientation from frame to frame (OpenCV issue
//! 8813). So:
//!
//! 1. `ratio = best error / other error`. At or below `ambiguity_ratio` the best one wins.
//! 2. Above it the pose is *ambiguous*: with a previous pose younger than
//!    `continuity_window_s`, the solution whose face normal is closer to it wins; without one,
//!    the best by error, reported as ambiguous with low confidence.
//! 3. Whatever won, it is an *orientation jump* — reported, with low confidence, never passed
//!    on silently — when its face normal turned faster than `max_orientation_rate_rad_s` (plus
//!    a noise allowance) since the previous pose, or when it is the solution farther from the
//!    previous pose (a switch between the two solutions: continuity held one, and the error
//!    now clearly prefers the other).
//!
//! Confidence is the product of four factors in [0, 1]: reprojection error against its limit,
//! marker size against its minimum, ambiguity (1, 0.7 resolved by continuity, 0.4 unresolved)
//! and continuity (0.3 after a jump).

use nalgebra::{UnitQuaternion, Vector3};

use crate::params::DetectorConfig;
use glide_vision::pose::normal_angle;

/// Normal change allowed on top of the rate limit, for pose noise, radians.
const JUMP_NOISE_RAD: f64 = 0.15;
/// How much farther from the previous pose the chosen solution must be than the other one
/// to count as a switch between the solutions, radians (1°: below it the two are the same).
const SWITCH_MARGIN_RAD: f64 = 0.0175;

/// One pose solution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseCandidate {
    /// Rotation marker → camera.
    pub rotation: UnitQuaternion<f64>,
    /// Marker origin in the camera frame, metres.
    pub translation: Vector3<f64>,
    /// RMS reprojection error, pixels.
    pub error_px: f64,
    /// Standard deviation of `translation` along the camera's axes, metres (first-order
    /// covariance from the corners; see `detect`).
    pub position_std_m: [f64; 3],
}

/// Which candidate was chosen, and how far to believe it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Selection {
    /// Index into the candidates.
    pub chosen: usize,
    /// Error of the chosen one, pixels.
    pub error_px: f64,
    /// Error of the other one (the chosen one's when there was only one), pixels.
    pub alternate_error_px: f64,
    /// `best / other` error ratio in [0, 1].
    pub ratio: f64,
    /// The two were indistinguishable by error.
    pub ambiguous: bool,
    /// The face turned implausibly fast since the previous pose.
    pub jump: bool,
    /// In [0, 1].
    pub confidence: f64,
}

/// The last accepted orientation of one marker, to resolve ambiguity by continuity.
#[derive(Debug, Clone)]
pub struct OrientationTracker {
    last: Option<(UnitQuaternion<f64>, u64)>,
    ambiguity_ratio: f64,
    window_ns: u64,
    max_rate_rad_s: f64,
    max_error_px: f64,
    min_size_px: f64,
}

impl OrientationTracker {
    /// A tracker with the detector's thresholds.
    pub fn new(config: &DetectorConfig) -> Self {
        Self {
            last: None,
            ambiguity_ratio: config.ambiguity_ratio,
            window_ns: (config.continuity_window_s * 1e9) as u64,
            max_rate_rad_s: config.max_orientation_rate_rad_s,
            max_error_px: config.max_reprojection_error_px,
            min_size_px: config.min_marker_size_px,
        }
    }

    /// Forgets the previous pose (the marker was lost for longer than the window anyway).
    pub fn reset(&mut self) {
        self.last = None;
    }

    /// Chooses among `candidates` (one or two) seen at `t_ns` on a marker of `size_px`, and
    /// remembers the choice. `None` for no candidates.
    pub fn select(
        &mut self,
        candidates: &[PoseCandidate],
        t_ns: u64,
        size_px: f64,
    ) -> Option<Selection> {
        let (best, other) = match candidates {
            [] => return None,
            [_] => (0usize, None),
            [a, b, ..] => {
                if a.error_px <= b.error_px {
                    (0, Some(1))
                } else {
                    (1, Some(0))
                }
            }
        };
        let best_err = candidates[best].error_px;
        let other_err = other.map_or(best_err, |o| candidates[o].error_px);
        let ratio = match other {
            None => 0.0,
            Some(_) if other_err <= 0.0 => 1.0,
            Some(_) => (best_err / other_err).clamp(0.0, 1.0),
        };
        let ambiguous = other.is_some() && ratio > self.ambiguity_ratio;
        let previous = self
            .last
            .filter(|(_, t)| t_ns >= *t && t_ns - *t <= self.window_ns);

        let mut chosen = best;
        let mut ambiguity_factor = 1.0;
        if ambiguous {
            match (previous, other) {
                (Some((prev, _)), Some(o)) => {
                    if normal_angle(&candidates[o].rotation, &prev)
                        < normal_angle(&candidates[best].rotation, &prev)
                    {
                        chosen = o;
                    }
                    ambiguity_factor = 0.7;
                }
                _ => ambiguity_factor = 0.4,
            }
        }

        let jump = previous.is_some_and(|(prev, t)| {
            let dt = (t_ns - t) as f64 * 1e-9;
            let turned = normal_angle(&candidates[chosen].rotation, &prev);
            let too_fast = turned > self.max_rate_rad_s * dt + JUMP_NOISE_RAD;
            let alternative = if chosen == best { other } else { Some(best) };
            let switched = alternative.is_some_and(|a| {
                turned > normal_angle(&candidates[a].rotation, &prev) + SWITCH_MARGIN_RAD
            });
            too_fast || switched
        });
        self.last = Some((candidates[chosen].rotation, t_ns));

        let error_px = candidates[chosen].error_px;
        let alternate_error_px = if chosen == best { other_err } else { best_err };
        let error_factor = (1.0 - error_px / self.max_error_px).clamp(0.0, 1.0);
        let size_factor = ((size_px - self.min_size_px) / (2.0 * self.min_size_px)).clamp(0.0, 1.0);
        let jump_factor = if jump { 0.3 } else { 1.0 };
        Some(Selection {
            chosen,
            error_px,
            alternate_error_px,
            ratio,
            ambiguous,
            jump,
            confidence: error_factor * size_factor * ambiguity_factor * jump_factor,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glide_vision::pose::marker_rotation_from_inclinations;

    fn candidate(ix: f64, iy: f64, error_px: f64) -> PoseCandidate {
        PoseCandidate {
            position_std_m: [0.001; 3],
            rotation: marker_rotation_from_inclinations(ix, iy, 0.0),
            translation: Vector3::new(0.0, 0.0, 1.0),
            error_px,
        }
    }

    fn tracker() -> OrientationTracker {
        OrientationTracker::new(&DetectorConfig::default())
    }

    const MS: u64 = 1_000_000;

    #[test]
    fn clear_case_takes_the_smaller_error() {
        let mut t = tracker();
        let sel = t
            .select(
                &[candidate(0.3, 0.7, 1.0), candidate(-0.3, -0.7, 0.2)],
                0,
                60.0,
            )
            .expect("some");
        assert_eq!(sel.chosen, 1);
        assert!(!sel.ambiguous && !sel.jump);
        assert!((sel.ratio - 0.2).abs() < 1e-12);
        assert!((sel.alternate_error_px - 1.0).abs() < 1e-12);
        // error 0.2 of 2.0 → 0.9; size 60 px ≥ 3 × 12 → 1.
        assert!((sel.confidence - 0.9).abs() < 1e-12, "{}", sel.confidence);
    }

    #[test]
    fn ambiguous_case_follows_the_previous_pose() {
        let mut t = tracker();
        t.select(
            &[candidate(0.05, 0.10, 0.1), candidate(-0.05, -0.10, 0.9)],
            0,
            60.0,
        );
        // Now the mirrored solution is (slightly) better by error: ambiguous, continuity wins.
        let sel = t
            .select(
                &[candidate(0.05, 0.11, 0.50), candidate(-0.05, -0.11, 0.45)],
                33 * MS,
                60.0,
            )
            .expect("some");
        assert!(sel.ambiguous);
        assert_eq!(
            sel.chosen, 0,
            "kept the orientation consistent with the previous frame"
        );
        assert!(!sel.jump);
        // error 0.5/2 → 0.75, ambiguity resolved by continuity → 0.7.
        assert!(
            (sel.confidence - 0.75 * 0.7).abs() < 1e-12,
            "{}",
            sel.confidence
        );
    }

    #[test]
    fn ambiguous_without_history_is_low_confidence() {
        let mut t = tracker();
        let sel = t
            .select(
                &[candidate(0.05, 0.1, 0.5), candidate(-0.05, -0.1, 0.55)],
                0,
                60.0,
            )
            .expect("some");
        assert!(sel.ambiguous);
        assert_eq!(sel.chosen, 0);
        assert!((sel.confidence - 0.75 * 0.4).abs() < 1e-12);
        // A previous pose older than the window does not count either.
        let sel = t
            .select(
                &[candidate(-0.05, -0.1, 0.5), candidate(0.05, 0.1, 0.55)],
                600 * MS,
                60.0,
            )
            .expect("some");
        assert!(!sel.jump, "no recent history, no jump");
        assert!((sel.confidence - 0.75 * 0.4).abs() < 1e-12);
    }

    #[test]
    fn an_unambiguous_flip_is_reported_as_a_jump() {
        let mut t = tracker();
        t.select(
            &[candidate(0.3, 0.7, 0.1), candidate(-0.3, -0.7, 1.0)],
            0,
            60.0,
        );
        // 33 ms later the error clearly prefers a face turned by ~1.5 rad: impossible at
        // 6 rad/s (0.2 rad + 0.15 allowance).
        let sel = t
            .select(
                &[candidate(0.3, 0.7, 1.0), candidate(-0.3, -0.7, 0.1)],
                33 * MS,
                60.0,
            )
            .expect("some");
        assert_eq!(sel.chosen, 1);
        assert!(sel.jump);
        assert!(sel.confidence < 0.3);
        // A slow turn is no jump: 0.1 rad in 100 ms.
        let mut t = tracker();
        t.select(&[candidate(0.3, 0.7, 0.1)], 0, 60.0);
        let sel = t
            .select(&[candidate(0.3, 0.8, 0.1)], 100 * MS, 60.0)
            .expect("some");
        assert!(!sel.jump);
    }

    #[test]
    fn a_switch_to_the_solution_farther_from_the_previous_pose_is_a_jump() {
        let mut t = tracker();
        // Held by continuity on the solution at (−0.05, −0.04) …
        t.select(
            &[candidate(-0.05, -0.04, 0.3), candidate(0.06, 0.03, 0.4)],
            0,
            60.0,
        );
        // … until the error clearly prefers the mirrored one: a slow turn by the rate limit
        // (0.15 rad), but the solution farther from the previous pose won.
        let sel = t
            .select(
                &[candidate(-0.05, -0.04, 0.6), candidate(0.06, 0.03, 0.1)],
                33 * MS,
                60.0,
            )
            .expect("some");
        assert_eq!(sel.chosen, 1);
        assert!(!sel.ambiguous);
        assert!(
            sel.jump,
            "a switch between the two solutions is never silent"
        );
        // Staying on the nearer solution is no jump.
        let sel = t
            .select(
                &[candidate(-0.05, -0.04, 0.6), candidate(0.06, 0.035, 0.1)],
                66 * MS,
                60.0,
            )
            .expect("some");
        assert_eq!(sel.chosen, 1);
        assert!(!sel.jump);
    }

    #[test]
    fn small_marker_and_large_error_lower_confidence() {
        let mut t = tracker();
        let sel = t
            .select(&[candidate(0.3, 0.7, 1.0)], 0, 18.0)
            .expect("some");
        // error 1/2 → 0.5; size (18−12)/24 → 0.25.
        assert!((sel.confidence - 0.125).abs() < 1e-12, "{}", sel.confidence);
        assert_eq!(sel.ratio, 0.0);
        assert!(t.select(&[], 0, 18.0).is_none());
    }
}
