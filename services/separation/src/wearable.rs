//! The wearable's device model: how its two servos turn the marker relative to the forearm
//! (the one model the orientation controller, the simulated camera and the person model use).
//!
//! The marker's inclinations (about the camera x and y axes, see [`inclinations`]) are the
//! forearm's — what the marker would show with both servos centred — plus each servo's turn
//! from its centre:
//!
//! ```text
//! inclination_y = forearm_y + (servo_lower − π/2)     // lower servo, index 0
//! inclination_x = forearm_x + (servo_upper − π/2)     // upper servo, index 1
//! ```
//!
//! The roll about the marker's own normal is the forearm's: the servos cannot change it. So
//! from a marker pose and the servo angles the wearable reports, [`centred_marker_rotation_cam`]
//! undoes the servos and gives the pose the device holds the marker at with both servos
//! centred, which is rigid with the forearm (the person model's input). This is the model the
//! simulated workcell renders; a real device whose servos turn about body-fixed axes departs
//! from it by the servos' cross-coupling, which the person model's margin must cover until it
//! is measured on the device.

use nalgebra::{UnitQuaternion, Vector3};

/// The servos' centre, radians: there the marker shows the forearm's inclinations.
pub const SERVO_CENTRE_RAD: f64 = std::f64::consts::FRAC_PI_2;

/// The rotation marker → camera of a marker whose face looks straight back along the camera's
/// optical axis (its z = camera −z, its x = camera x, its y = camera −y).
pub fn facing_camera() -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
}

/// Inclinations of a marker's face about the camera x and y axes, radians.
///
/// With `n` the marker's z axis in the camera frame: `θx = asin(n_y)` and
/// `θy = atan2(−n_x, −n_z)`, so that the rotation `R_y(θy) R_x(θx)` applied to a marker that
/// faces the camera ([`facing_camera`]) gives this normal. The in-plane roll of the marker
/// does not enter: it is what the wearable's two servos cannot and need not change.
pub fn inclinations(marker_rotation_cam: &UnitQuaternion<f64>) -> (f64, f64) {
    let n = marker_rotation_cam * Vector3::z();
    let x = n.y.clamp(-1.0, 1.0).asin();
    let y = (-n.x).atan2(-n.z);
    (x, y)
}

/// The marker → camera rotation with the given inclinations (see [`inclinations`]) and roll
/// about its own normal, radians.
pub fn marker_rotation_from_inclinations(
    inclination_x: f64,
    inclination_y: f64,
    roll: f64,
) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::y_axis(), inclination_y)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), inclination_x)
        * facing_camera()
        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll)
}

/// The roll of a marker about its own normal: `marker_rotation_from_inclinations(x, y, roll)`
/// with `(x, y) = inclinations(r)` gives `r` back.
pub fn roll(marker_rotation_cam: &UnitQuaternion<f64>) -> f64 {
    let (x, y) = inclinations(marker_rotation_cam);
    let residual = marker_rotation_from_inclinations(x, y, 0.0).inverse() * marker_rotation_cam;
    let m = residual.to_rotation_matrix();
    m[(1, 0)].atan2(m[(0, 0)])
}

/// The marker inclinations `(about camera x, about camera y)` for a forearm at
/// `(forearm_x_rad, forearm_y_rad)` and the servo angles `[lower, upper]`, radians.
pub fn model_inclinations(
    forearm_x_rad: f64,
    forearm_y_rad: f64,
    servo_rad: [f64; 2],
) -> (f64, f64) {
    (
        forearm_x_rad + (servo_rad[1] - SERVO_CENTRE_RAD),
        forearm_y_rad + (servo_rad[0] - SERVO_CENTRE_RAD),
    )
}

/// The marker → camera rotation the device would hold with both servos centred, from the
/// marker's measured rotation and the servo angles `[lower, upper]` (see the module docs).
pub fn centred_marker_rotation_cam(
    marker_rotation_cam: &UnitQuaternion<f64>,
    servo_rad: [f64; 2],
) -> UnitQuaternion<f64> {
    let (x, y) = inclinations(marker_rotation_cam);
    let forearm_x = x - (servo_rad[1] - SERVO_CENTRE_RAD);
    let forearm_y = y - (servo_rad[0] - SERVO_CENTRE_RAD);
    marker_rotation_from_inclinations(forearm_x, forearm_y, roll(marker_rotation_cam))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inclinations_and_roll_round_trip() {
        for (x, y, r) in [
            (0.349, 0.698, 0.0),
            (-0.3, 0.2, 0.7),
            (0.1, -1.2, -2.5),
            (0.0, 0.0, 0.0),
        ] {
            let q = marker_rotation_from_inclinations(x, y, r);
            let (ix, iy) = inclinations(&q);
            assert!(
                (ix - x).abs() < 1e-12 && (iy - y).abs() < 1e-12,
                "{x} {y}: {ix} {iy}"
            );
            assert!((roll(&q) - r).abs() < 1e-12, "roll {r}: {}", roll(&q));
        }
    }

    #[test]
    fn servo_turns_are_undone() {
        // The forearm at 10°/30° with roll 0.2; servos at centre + 10° (upper) and −15°
        // (lower) show the marker at 20°/15°. Undoing them gives the forearm's pose back.
        let d = |v: f64| v.to_radians();
        let servo = [SERVO_CENTRE_RAD - d(15.0), SERVO_CENTRE_RAD + d(10.0)];
        let (mx, my) = model_inclinations(d(10.0), d(30.0), servo);
        assert!((mx - d(20.0)).abs() < 1e-12 && (my - d(15.0)).abs() < 1e-12);
        let seen = marker_rotation_from_inclinations(mx, my, 0.2);
        let centred = centred_marker_rotation_cam(&seen, servo);
        let forearm = marker_rotation_from_inclinations(d(10.0), d(30.0), 0.2);
        assert!(centred.angle_to(&forearm) < 1e-12);
        // Centred servos change nothing.
        assert!(centred_marker_rotation_cam(&seen, [SERVO_CENTRE_RAD; 2]).angle_to(&seen) < 1e-12);
    }
}
