//! Joint and tool limits, and the limiter that keeps a joint-speed command within them.

/// Joint speed limit used by common UR drivers (`reference.md`).
// Not π: the drivers' own rounded figure.
#[allow(clippy::approx_constant)]
pub const MAX_JOINT_SPEED_RAD_S: f64 = 3.14;
/// Joint acceleration limit used by common UR drivers.
pub const MAX_JOINT_ACCEL_RAD_S2: f64 = 40.0;
/// Tool speed limit used by common UR drivers.
pub const MAX_TCP_SPEED_M_S: f64 = 3.0;

/// Limits a joint-speed command: every joint within `max_speed_rad_s`, and the change from
/// `previous` within `max_accel_rad_s2 · dt_s` per joint. Each limit scales a whole vector by
/// one factor, so the direction in joint space is kept: the target is first scaled into the
/// speed box, then the step from `previous` toward it is scaled into the acceleration box
/// (the command moves straight toward the target in joint-speed space).
///
/// The result is within both limits whenever `previous` is within the speed limit (it is then a
/// convex combination of two points of the box); if `previous` is not, the speed limit wins.
/// A non-finite target is treated as a stop request (ramp to zero at the acceleration limit);
/// a non-finite `previous` or limit, or a limit ≤ 0, gives zero: stop when in doubt.
pub fn limit_joint_speeds(
    target: &[f64; 6],
    previous: &[f64; 6],
    max_speed_rad_s: f64,
    max_accel_rad_s2: f64,
    dt_s: f64,
) -> [f64; 6] {
    let limits_ok = [max_speed_rad_s, max_accel_rad_s2, dt_s]
        .iter()
        .all(|v| v.is_finite() && *v > 0.0);
    if !limits_ok || !previous.iter().all(|v| v.is_finite()) {
        return [0.0; 6];
    }
    let target = if target.iter().all(|v| v.is_finite()) {
        *target
    } else {
        [0.0; 6]
    };
    let target = scale_into(target, max_speed_rad_s);
    let step = scale_into(
        std::array::from_fn(|i| target[i] - previous[i]),
        max_accel_rad_s2 * dt_s,
    );
    scale_into(
        std::array::from_fn(|i| previous[i] + step[i]),
        max_speed_rad_s,
    )
}

/// Scales `v` by one factor so that its largest component is at most `bound` in magnitude.
fn scale_into(v: [f64; 6], bound: f64) -> [f64; 6] {
    let largest = v.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    if largest > bound {
        v.map(|x| x * bound / largest)
    } else {
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const V: f64 = MAX_JOINT_SPEED_RAD_S;
    const A: f64 = MAX_JOINT_ACCEL_RAD_S2;

    fn max_abs(v: &[f64; 6]) -> f64 {
        v.iter().fold(0.0, |m, x| m.max(x.abs()))
    }

    /// `a` is a non-negative multiple of `b`.
    fn assert_parallel(a: &[f64; 6], b: &[f64; 6]) {
        let k = a[0] / b[0];
        assert!(k >= 0.0);
        for i in 0..6 {
            assert!((a[i] - k * b[i]).abs() < 1e-12, "{a:?} is not along {b:?}");
        }
    }

    #[test]
    fn within_limits_passes_through() {
        let target = [0.1, -0.2, 0.3, 0.0, 0.05, -0.1];
        let out = limit_joint_speeds(&target, &target, V, A, 0.008);
        assert_eq!(out, target);
    }

    #[test]
    fn speed_limit_scales_all_joints() {
        // Largest joint 2 · 3.14 → factor 0.5: [2, −3.14, 1, 0, 0.5, −1] keeps the direction.
        let target = [4.0, -2.0 * V, 2.0, 0.0, 1.0, -2.0];
        let out = limit_joint_speeds(&target, &target, V, A, 1.0);
        assert!((max_abs(&out) - V).abs() < 1e-12);
        assert!((out[0] - 2.0).abs() < 1e-12);
        assert_parallel(&out, &target);
    }

    #[test]
    fn acceleration_limit_scales_the_step() {
        // From rest, 40 rad/s² over 8 ms allows 0.32 rad/s: target 1.6 on joint 2 → factor 0.2.
        let target = [0.8, 1.6, -0.4, 0.0, 0.0, 0.2];
        let out = limit_joint_speeds(&target, &[0.0; 6], V, A, 0.008);
        assert!((max_abs(&out) - 0.32).abs() < 1e-12);
        assert!((out[0] - 0.16).abs() < 1e-12);
        assert_parallel(&out, &target);

        // From motion, the step toward the target is what is scaled and kept in direction.
        let previous = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let target = [-1.0, 0.5, 0.0, 0.0, 0.0, 0.0];
        let out = limit_joint_speeds(&target, &previous, V, A, 0.008);
        let step: [f64; 6] = std::array::from_fn(|i| out[i] - previous[i]);
        let wanted: [f64; 6] = std::array::from_fn(|i| target[i] - previous[i]);
        assert!((max_abs(&step) - 0.32).abs() < 1e-12);
        assert_parallel(&step, &wanted);
    }

    #[test]
    fn both_limits_hold_along_a_ramp() {
        let target = [10.0, -5.0, 2.0, 1.0, 0.0, -8.0];
        let dt = 0.002;
        let mut previous = [0.0; 6];
        for _ in 0..200 {
            let out = limit_joint_speeds(&target, &previous, V, A, dt);
            assert!(max_abs(&out) <= V + 1e-12);
            let step: [f64; 6] = std::array::from_fn(|i| out[i] - previous[i]);
            assert!(max_abs(&step) <= A * dt + 1e-12);
            previous = out;
        }
        // 3.14 / 0.08 rad/s per step: at the speed-limited target after ~40 steps.
        assert!((max_abs(&previous) - V).abs() < 1e-12);
        assert_parallel(&previous, &target);
    }

    #[test]
    fn bad_input_stops() {
        let moving = [1.0; 6];
        let nan = [f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0];
        // A NaN target decelerates toward zero: 1.0 − 40 · 0.01 = 0.6 on every joint.
        let out = limit_joint_speeds(&nan, &moving, V, A, 0.01);
        assert!(out.iter().all(|v| (v - 0.6).abs() < 1e-12));
        assert_eq!(limit_joint_speeds(&moving, &nan, V, A, 0.01), [0.0; 6]);
        assert_eq!(limit_joint_speeds(&moving, &moving, V, A, 0.0), [0.0; 6]);
        assert_eq!(
            limit_joint_speeds(&moving, &moving, f64::NAN, A, 0.01),
            [0.0; 6]
        );
    }
}
