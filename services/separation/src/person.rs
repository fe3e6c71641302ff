//! The person's forearm and hand as two capsules, placed from the wearable's marker.
//!
//! The device holds the marker on the back of the forearm. With both servos centred the
//! marker frame is rigid with the forearm: the forearm's axis (elbow → hand) is
//! `forearm_axis_marker` in the marker frame, and passes `marker_above_axis_m` behind the
//! marker's face (along the marker's −z). Along the axis, the wrist is `marker_to_wrist_m`
//! ahead of the point under the marker; the elbow `forearm_length_m` behind the wrist; the hand
//! a capsule of `hand_length_m` ahead of it, kept straight (wrist flexion is not observed: the
//! hand's radius and the margin must cover it). [`crate::wearable`] undoes the servos' turn.
//!
//! Both capsules are inflated by the observation's margin ([`PersonParams::margin_m`]): the
//! tracking error (`Z_d` of ISO/TS 15066), larger when the reprojection error is larger or the
//! marker's orientation is ambiguous (an orientation error swings the hand's tip on a 0.3 m
//! lever).

use nalgebra::{UnitQuaternion, Vector3};
use serde::Deserialize;

use crate::geometry::Capsule;
use crate::params::{ParamError, check_range};

/// One capsule of the person. The wire value travels in `SafetyState::person_part`.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PersonPart {
    /// Elbow to wrist.
    Forearm = 1,
    /// Wrist to fingertips.
    Hand = 2,
}

impl PersonPart {
    /// The part with this wire value, if any.
    pub fn from_u8(value: u8) -> Option<Self> {
        [Self::Forearm, Self::Hand]
            .into_iter()
            .find(|p| *p as u8 == value)
    }

    /// A short name for logs and journals.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Forearm => "forearm",
            Self::Hand => "hand",
        }
    }
}

/// `[separation.person]`: body dimensions (defaults from adult anthropometry, 95th
/// percentile, in the shipped config with their source) and the device's place on the forearm.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PersonParams {
    /// Elbow to wrist, metres.
    pub forearm_length_m: f64,
    /// The forearm's radius, metres.
    pub forearm_radius_m: f64,
    /// Wrist to fingertip, metres.
    pub hand_length_m: f64,
    /// The hand's half breadth (with the thumb), metres.
    pub hand_radius_m: f64,
    /// Along the forearm, from the point under the marker to the wrist, metres.
    pub marker_to_wrist_m: f64,
    /// The marker's centre above the forearm's axis (along the marker's normal with the servos
    /// centred), metres.
    pub marker_above_axis_m: f64,
    /// The forearm's axis, elbow → hand, in the marker frame with the servos centred (a unit
    /// vector; x right, y up on the marker's face, z out of it).
    pub forearm_axis_marker: [f64; 3],
    /// The tracking error every observation has (the measured radial error's tail), metres.
    pub tracking_margin_m: f64,
    /// Added per pixel of RMS reprojection error, metres.
    pub margin_per_reprojection_px_m: f64,
    /// Added when the marker's orientation is ambiguous or jumped, metres.
    pub ambiguity_margin_m: f64,
    /// Standard deviations of the observation's position added (times the length of its
    /// per-axis standard deviation, `HandObservation::position_std_cam_m`), a count.
    pub margin_position_stds: f64,
}

impl PersonParams {
    /// The rules: lengths and radii positive and within a human's (a forearm over 0.5 m or a
    /// hand over 0.35 m is a unit mistake), the axis a unit vector, margins within [0, 0.2].
    pub fn validate(&self, section: &str) -> Result<(), ParamError> {
        check_range(
            section,
            "forearm_length_m",
            self.forearm_length_m,
            0.1,
            0.5,
            "metres from 0.1 to 0.5 (an adult's elbow-wrist length is 0.26-0.30)",
        )?;
        check_range(
            section,
            "forearm_radius_m",
            self.forearm_radius_m,
            0.02,
            0.1,
            "metres from 0.02 to 0.1",
        )?;
        check_range(
            section,
            "hand_length_m",
            self.hand_length_m,
            0.1,
            0.35,
            "metres from 0.1 to 0.35 (an adult's hand is 0.18-0.21)",
        )?;
        check_range(
            section,
            "hand_radius_m",
            self.hand_radius_m,
            0.02,
            0.15,
            "metres from 0.02 to 0.15",
        )?;
        check_range(
            section,
            "marker_to_wrist_m",
            self.marker_to_wrist_m,
            -0.1,
            0.4,
            "metres from -0.1 to 0.4",
        )?;
        check_range(
            section,
            "marker_above_axis_m",
            self.marker_above_axis_m,
            0.0,
            0.2,
            "metres from 0 to 0.2",
        )?;
        let axis = Vector3::from(self.forearm_axis_marker);
        if !(axis.iter().all(|v| v.is_finite()) && (axis.norm() - 1.0).abs() < 1e-3) {
            return Err(ParamError::new(
                section,
                "forearm_axis_marker",
                format!("{:?}", self.forearm_axis_marker),
                "a unit vector (length 1 within 0.001)",
            ));
        }
        check_range(
            section,
            "tracking_margin_m",
            self.tracking_margin_m,
            0.0,
            0.2,
            "metres from 0 to 0.2",
        )?;
        check_range(
            section,
            "margin_per_reprojection_px_m",
            self.margin_per_reprojection_px_m,
            0.0,
            0.2,
            "metres per pixel from 0 to 0.2",
        )?;
        check_range(
            section,
            "ambiguity_margin_m",
            self.ambiguity_margin_m,
            0.0,
            0.2,
            "metres from 0 to 0.2",
        )?;
        check_range(
            section,
            "margin_position_stds",
            self.margin_position_stds,
            0.0,
            10.0,
            "a count of standard deviations from 0 to 10",
        )?;
        Ok(())
    }

    /// The margin for one observation, metres: the tracking margin, plus the reprojection
    /// term, plus `margin_position_stds` times the length of the position's standard
    /// deviation (`position_std_m`, per axis), plus the ambiguity term when the orientation is
    /// uncertain. A non-finite or negative reprojection error or deviation gives that term the
    /// largest value the rules allow (0.2 m).
    pub fn margin_m(
        &self,
        reprojection_error_px: f64,
        position_std_m: [f64; 3],
        orientation_uncertain: bool,
    ) -> f64 {
        let reprojection = if reprojection_error_px.is_finite() && reprojection_error_px >= 0.0 {
            (self.margin_per_reprojection_px_m * reprojection_error_px).min(0.2)
        } else {
            0.2
        };
        let position = if position_std_m.iter().all(|s| s.is_finite() && *s >= 0.0) {
            (self.margin_position_stds * Vector3::from(position_std_m).norm()).min(0.2)
        } else {
            0.2
        };
        self.tracking_margin_m
            + reprojection
            + position
            + if orientation_uncertain {
                self.ambiguity_margin_m
            } else {
                0.0
            }
    }
}

/// The person's capsules, base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PersonCapsules {
    /// Elbow → wrist.
    pub forearm: Capsule,
    /// Wrist → fingertips.
    pub hand: Capsule,
}

impl PersonCapsules {
    /// The capsules with their parts.
    pub fn parts(&self) -> [(PersonPart, Capsule); 2] {
        [
            (PersonPart::Forearm, self.forearm),
            (PersonPart::Hand, self.hand),
        ]
    }

    /// The same body moved by `offset_base_m`.
    pub fn translated(&self, offset_base_m: Vector3<f64>) -> Self {
        let shift = |c: Capsule| Capsule::new(c.a + offset_base_m, c.b + offset_base_m, c.radius_m);
        Self {
            forearm: shift(self.forearm),
            hand: shift(self.hand),
        }
    }
}

/// The forearm's axis from a marker pose: the elbow, the wrist and the fingertips, base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForearmAxis {
    /// The elbow, metres.
    pub elbow_base_m: Vector3<f64>,
    /// The wrist, metres.
    pub wrist_base_m: Vector3<f64>,
    /// The fingertips, metres.
    pub fingertips_base_m: Vector3<f64>,
}

/// The forearm's axis for a marker at `marker_base_m` whose servo-centred rotation (marker →
/// base) is `centred_rotation_base`.
pub fn forearm_axis(
    p: &PersonParams,
    marker_base_m: Vector3<f64>,
    centred_rotation_base: &UnitQuaternion<f64>,
) -> ForearmAxis {
    let u = centred_rotation_base * Vector3::from(p.forearm_axis_marker).normalize();
    let normal = centred_rotation_base * Vector3::z();
    let under_marker = marker_base_m - normal * p.marker_above_axis_m;
    let wrist = under_marker + u * p.marker_to_wrist_m;
    ForearmAxis {
        elbow_base_m: wrist - u * p.forearm_length_m,
        wrist_base_m: wrist,
        fingertips_base_m: wrist + u * p.hand_length_m,
    }
}

/// The forearm's axis for a marker at `marker_base_m` held (with the servos centred) at the
/// inclinations `(about camera x, about camera y, roll)` in front of a camera whose rotation in
/// the base frame is `camera_rotation_base`: how the simulated workcell places the true person.
pub fn forearm_axis_from_inclinations(
    p: &PersonParams,
    marker_base_m: Vector3<f64>,
    camera_rotation_base: &UnitQuaternion<f64>,
    inclinations: (f64, f64, f64),
) -> ForearmAxis {
    let (x, y, roll) = inclinations;
    forearm_axis(
        p,
        marker_base_m,
        &(camera_rotation_base * crate::wearable::marker_rotation_from_inclinations(x, y, roll)),
    )
}

/// The person's capsules for that axis, inflated by `margin_m`.
pub fn person_capsules(p: &PersonParams, axis: &ForearmAxis, margin_m: f64) -> PersonCapsules {
    PersonCapsules {
        forearm: Capsule::new(
            axis.elbow_base_m,
            axis.wrist_base_m,
            p.forearm_radius_m + margin_m,
        ),
        hand: Capsule::new(
            axis.wrist_base_m,
            axis.fingertips_base_m,
            p.hand_radius_m + margin_m,
        ),
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::wearable::{
        SERVO_CENTRE_RAD, centred_marker_rotation_cam, marker_rotation_from_inclinations,
    };

    pub(crate) fn params() -> PersonParams {
        PersonParams {
            forearm_length_m: 0.30,
            forearm_radius_m: 0.045,
            hand_length_m: 0.20,
            hand_radius_m: 0.05,
            marker_to_wrist_m: 0.08,
            marker_above_axis_m: 0.07,
            forearm_axis_marker: [-1.0, 0.0, 0.0],
            tracking_margin_m: 0.02,
            margin_per_reprojection_px_m: 0.01,
            ambiguity_margin_m: 0.05,
            margin_position_stds: 3.0,
        }
    }

    #[test]
    fn the_axis_from_a_marker_facing_the_camera() {
        // Camera frame = base frame here. A marker facing the camera at (0.1, 0.2, 1.0): its
        // x = camera x, z = camera −z. The axis runs along marker −x = −x, 0.07 behind the face
        // (at z = 1.07); the wrist 0.08 further along −x (x = 0.02), the elbow 0.30 back
        // (x = 0.32), the fingertips 0.20 ahead (x = −0.18).
        let p = params();
        let axis = forearm_axis(
            &p,
            Vector3::new(0.1, 0.2, 1.0),
            &marker_rotation_from_inclinations(0.0, 0.0, 0.0),
        );
        assert!(
            (axis.wrist_base_m - Vector3::new(0.02, 0.2, 1.07)).norm() < 1e-12,
            "{axis:?}"
        );
        assert!((axis.elbow_base_m - Vector3::new(0.32, 0.2, 1.07)).norm() < 1e-12);
        assert!((axis.fingertips_base_m - Vector3::new(-0.18, 0.2, 1.07)).norm() < 1e-12);
        let c = person_capsules(&p, &axis, 0.03);
        assert!(
            (c.forearm.radius_m - 0.075).abs() < 1e-12 && (c.hand.radius_m - 0.08).abs() < 1e-12
        );
    }

    #[test]
    fn the_axis_does_not_move_when_the_servos_turn_the_marker() {
        // The forearm held at 20°/40° (roll 0.1). The servos turn the marker by −12° (lower)
        // and +7° (upper): the marker's rotation changes, the recovered axis does not.
        let p = params();
        let d = |v: f64| v.to_radians();
        let forearm = marker_rotation_from_inclinations(d(20.0), d(40.0), 0.1);
        let servo = [SERVO_CENTRE_RAD - d(12.0), SERVO_CENTRE_RAD + d(7.0)];
        let seen = marker_rotation_from_inclinations(d(27.0), d(28.0), 0.1);
        assert!(seen.angle_to(&forearm) > d(10.0));
        let m = Vector3::new(0.6, 0.1, 0.4);
        let truth = forearm_axis(&p, m, &forearm);
        let recovered = forearm_axis(&p, m, &centred_marker_rotation_cam(&seen, servo));
        assert!((truth.elbow_base_m - recovered.elbow_base_m).norm() < 1e-12);
        assert!((truth.fingertips_base_m - recovered.fingertips_base_m).norm() < 1e-12);
        // Ignoring the servos would swing the fingertips by centimetres.
        let wrong = forearm_axis(&p, m, &seen);
        assert!((truth.fingertips_base_m - wrong.fingertips_base_m).norm() > 0.03);
    }

    #[test]
    fn margin_grows_with_uncertainty() {
        let p = params();
        let none = [0.0; 3];
        assert!((p.margin_m(0.0, none, false) - 0.02).abs() < 1e-12);
        assert!((p.margin_m(1.5, none, false) - 0.035).abs() < 1e-12);
        assert!((p.margin_m(1.5, none, true) - 0.085).abs() < 1e-12);
        assert!((p.margin_m(f64::NAN, none, false) - 0.22).abs() < 1e-12);
        // 3 standard deviations of a (2, 3, 6) mm deviation: 3 * 7 mm.
        assert!((p.margin_m(0.0, [0.002, 0.003, 0.006], false) - 0.041).abs() < 1e-12);
        assert!((p.margin_m(0.0, [0.0, f64::INFINITY, 0.0], false) - 0.22).abs() < 1e-12);
        assert!((p.margin_m(0.0, [0.0, -0.001, 0.0], false) - 0.22).abs() < 1e-12);
    }

    #[test]
    fn absurd_bodies_are_refused_by_name() {
        let bad = |f: fn(&mut PersonParams)| {
            let mut p = params();
            f(&mut p);
            p.validate("separation.person").err().map(|e| e.field)
        };
        assert_eq!(
            bad(|p| p.forearm_length_m = 1.2).as_deref(),
            Some("separation.person.forearm_length_m")
        );
        assert_eq!(
            bad(|p| p.hand_radius_m = -0.05).as_deref(),
            Some("separation.person.hand_radius_m")
        );
        assert_eq!(
            bad(|p| p.tracking_margin_m = f64::NAN).as_deref(),
            Some("separation.person.tracking_margin_m")
        );
        assert_eq!(
            bad(|p| p.forearm_axis_marker = [1.0, 1.0, 0.0]).as_deref(),
            Some("separation.person.forearm_axis_marker")
        );
        assert_eq!(params().validate("separation.person"), Ok(()));
    }
}
