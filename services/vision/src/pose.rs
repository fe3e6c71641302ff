//! Rigid transforms between the workcell's frames.
//!
//! A [`Pose`] named `a_in_b` (or the paper's `T_B^A`) maps coordinates of frame A into frame B:
//! `p_b = a_in_b * p_a`. Frames: the camera's optical frame (x right, y down, z forward), the
//! robot base, and each marker (x right, y up, z out of its printed face, OpenCV's ArUco
//! convention).

use nalgebra::{
    Isometry3, Matrix3, Point3, Rotation3, RowSVector, SMatrix, SVector, Translation3, Unit,
    UnitQuaternion, Vector3,
};

/// A rigid transform.
pub type Pose = Isometry3<f64>;

/// The pose with OpenCV's `rvec` (Rodrigues, radians) and `tvec` (metres): marker → camera.
pub fn pose_from_rvec_tvec(rvec: [f64; 3], tvec: [f64; 3]) -> Pose {
    Isometry3::from_parts(
        Translation3::new(tvec[0], tvec[1], tvec[2]),
        UnitQuaternion::from_scaled_axis(Vector3::from(rvec)),
    )
}

/// The Rodrigues vector (axis × angle, radians) of a rotation.
pub fn rodrigues(rotation: &UnitQuaternion<f64>) -> [f64; 3] {
    rotation.scaled_axis().into()
}

/// The translation of a pose as an array, metres.
pub fn position(pose: &Pose) -> [f64; 3] {
    pose.translation.vector.into()
}

/// Roll, pitch, yaw (radians) to a rotation: `R = Rz(yaw) Ry(pitch) Rx(roll)`.
pub fn rotation_from_rpy(rpy: [f64; 3]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2])
}

/// `T_B^M`: the reference marker's pose in the base frame, as the workcell file gives it.
pub fn reference_marker_in_base(reference: &crate::markers::ReferenceMarkerConfig) -> Pose {
    Pose::from_parts(
        Translation3::from(Vector3::from(reference.position_base_m)),
        rotation_from_rpy(reference.rpy_base_rad),
    )
}

/// The paper's eq. (1): `T_B^C = T_B^M (T_C^M)^-1` — the camera's pose in the base frame from
/// the reference marker's known pose in the base frame and its measured pose in the camera
/// frame.
pub fn camera_in_base(reference_in_base: &Pose, reference_in_cam: &Pose) -> Pose {
    reference_in_base * reference_in_cam.inverse()
}

/// A camera at `eye` (base frame) looking at `target`, with image "up" as close to base +z as
/// the view allows: the camera's pose in the base frame.
pub fn camera_looking_at(eye: [f64; 3], target: [f64; 3]) -> Pose {
    let eye = Point3::from(eye);
    let z = (Point3::from(target) - eye).normalize();
    // Image x is right: perpendicular to the view and to world up. Looking straight down,
    // fall back to base +x as "up".
    let up = Vector3::z();
    let mut x = z.cross(&up);
    if x.norm() < 1e-6 {
        x = z.cross(&Vector3::x());
    }
    let x = x.normalize();
    let y = z.cross(&x); // image y points down
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Isometry3::from_parts(
        Translation3::from(eye.coords),
        UnitQuaternion::from_rotation_matrix(&rotation),
    )
}

/// The marker-inclination maths is the wearable's device model, which lives with the person
/// model (`glide_separation::wearable`).
pub use glide_separation::wearable::{
    facing_camera, inclinations, marker_rotation_from_inclinations,
};

/// Angle between the face normals (z axes) of two rotations, radians.
pub fn normal_angle(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    let na: Unit<Vector3<f64>> = Unit::new_normalize(a * Vector3::z());
    let nb: Unit<Vector3<f64>> = Unit::new_normalize(b * Vector3::z());
    na.dot(&nb).clamp(-1.0, 1.0).acos()
}

/// The homography mapping the four `src` points onto the four `dst` points (DLT with h33 = 1).
pub fn homography(src: &[(f64, f64); 4], dst: &[(f64, f64); 4]) -> Option<Matrix3<f64>> {
    let mut a = SMatrix::<f64, 8, 8>::zeros();
    let mut b = SVector::<f64, 8>::zeros();
    for k in 0..4 {
        let (x, y) = src[k];
        let (u, v) = dst[k];
        a.set_row(
            2 * k,
            &RowSVector::<f64, 8>::from_row_slice(&[x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y]),
        );
        a.set_row(
            2 * k + 1,
            &RowSVector::<f64, 8>::from_row_slice(&[0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y]),
        );
        b[2 * k] = u;
        b[2 * k + 1] = v;
    }
    let h = a.lu().solve(&b)?;
    Some(Matrix3::new(
        h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], 1.0,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    fn close3(a: [f64; 3], b: [f64; 3]) -> bool {
        (0..3).all(|i| (a[i] - b[i]).abs() < 1e-9)
    }

    /// Worked by hand: the reference marker lies flat on the table at (1, 0, 0) in the base
    /// frame; the camera hangs 2 m above it looking straight down, image x along base x. Then
    /// the camera sees the marker 2 m ahead, its face towards the camera, and the camera must
    /// come out at (1, 0, 2) with its z axis pointing down.
    #[test]
    fn extrinsic_calibration_composition_by_hand() {
        let reference_in_base =
            Isometry3::from_parts(Translation3::new(1.0, 0.0, 0.0), UnitQuaternion::identity());
        // Camera axes in base: x = +x, y = −y, z = −z (a rotation of π about x).
        let cam_rot_base = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI);
        let truth = Isometry3::from_parts(Translation3::new(1.0, 0.0, 2.0), cam_rot_base);
        // Measured marker in camera: straight ahead at 2 m; marker axes in camera: x = +x,
        // y = −y, z = −z, i.e. the same rotation of π about x.
        let reference_in_cam =
            Isometry3::from_parts(Translation3::new(0.0, 0.0, 2.0), cam_rot_base);
        let estimate = camera_in_base(&reference_in_base, &reference_in_cam);
        assert!(close3(position(&estimate), [1.0, 0.0, 2.0]), "{estimate}");
        assert!(estimate.rotation.angle_to(&truth.rotation) < 1e-9);
        // And a point 0.5 m in front of the camera lies 1.5 m above the table.
        let p = estimate * Point3::new(0.0, 0.0, 0.5);
        assert!(close3(p.coords.into(), [1.0, 0.0, 1.5]));
    }

    #[test]
    fn calibration_inverts_a_random_setup() {
        let camera = camera_looking_at([1.6, 0.3, 1.2], [0.5, 0.0, 0.1]);
        let reference = Isometry3::from_parts(
            Translation3::new(0.6, -0.4, 0.0),
            rotation_from_rpy([0.0, 0.0, 0.7]),
        );
        let seen = camera.inverse() * reference;
        let recovered = camera_in_base(&reference, &seen);
        assert!(close3(position(&recovered), position(&camera)));
        assert!(recovered.rotation.angle_to(&camera.rotation) < 1e-12);
    }

    #[test]
    fn look_at_axes() {
        // From (0, −2, 0) looking at the origin along +y: image z = +y, x = +y × z = +x,
        // image y (down) = z × x = −z.
        let cam = camera_looking_at([0.0, -2.0, 0.0], [0.0, 0.0, 0.0]);
        let r = cam.rotation.to_rotation_matrix();
        assert!(close3(
            r.matrix().column(0).into_owned().into(),
            [1.0, 0.0, 0.0]
        ));
        assert!(close3(
            r.matrix().column(1).into_owned().into(),
            [0.0, 0.0, -1.0]
        ));
        assert!(close3(
            r.matrix().column(2).into_owned().into(),
            [0.0, 1.0, 0.0]
        ));
    }

    #[test]
    fn inclinations_by_hand() {
        // Facing the camera: no inclination.
        let (x, y) = inclinations(&facing_camera());
        assert!(close(x, 0.0) && close(y, 0.0));
        // Turned 40° about the camera y axis: the normal (0,0,−1) becomes
        // (−sin 40°, 0, −cos 40°), so θy = 40°, θx = 0.
        let r = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 40f64.to_radians())
            * facing_camera();
        let (x, y) = inclinations(&r);
        assert!(close(x, 0.0) && close(y, 40f64.to_radians()), "{x} {y}");
        // Turned 20° about the camera x axis: normal (0, sin 20°, −cos 20°).
        let r = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 20f64.to_radians())
            * facing_camera();
        let (x, y) = inclinations(&r);
        assert!(close(x, 20f64.to_radians()) && close(y, 0.0), "{x} {y}");
        // Face pointing along camera −x (turned 90° about y): θy = 90°.
        let r = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), FRAC_PI_2) * facing_camera();
        assert!(close(inclinations(&r).1, FRAC_PI_2));
    }

    #[test]
    fn inclinations_round_trip_and_ignore_roll() {
        for (ix, iy, roll) in [(0.35, 0.7, 0.0), (-0.2, 0.4, 1.3), (0.5, -0.6, -2.0)] {
            let r = marker_rotation_from_inclinations(ix, iy, roll);
            let (x, y) = inclinations(&r);
            assert!(
                close(x, ix) && close(y, iy),
                "({ix},{iy},{roll}) -> ({x},{y})"
            );
        }
        let a = marker_rotation_from_inclinations(0.3, 0.6, 0.0);
        let b = marker_rotation_from_inclinations(0.3, 0.6, 2.0);
        assert!(normal_angle(&a, &b) < 1e-9);
    }

    #[test]
    fn rodrigues_round_trip() {
        let p = pose_from_rvec_tvec([0.1, -0.2, 0.3], [1.0, 2.0, 3.0]);
        assert!(close3(rodrigues(&p.rotation), [0.1, -0.2, 0.3]));
        assert!(close3(position(&p), [1.0, 2.0, 3.0]));
        // rpy: a pure yaw of 90° maps base x to base y.
        let r = rotation_from_rpy([0.0, 0.0, FRAC_PI_2]);
        assert!(close3((r * Vector3::x()).into(), [0.0, 1.0, 0.0]));
    }

    #[test]
    fn homography_maps_the_corners() {
        let src = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)];
        let dst = [(5.0, 5.0), (25.0, 7.0), (24.0, 30.0), (3.0, 26.0)];
        let h = homography(&src, &dst).expect("solvable");
        for k in 0..4 {
            let p = h * nalgebra::Vector3::new(src[k].0, src[k].1, 1.0);
            assert!((p.x / p.z - dst[k].0).abs() < 1e-9 && (p.y / p.z - dst[k].1).abs() < 1e-9);
        }
    }
}
