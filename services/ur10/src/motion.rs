//! How a simulated UR10 moves: its joint state, speed ramps at a bounded acceleration (as
//! `speedj` and `stopj` ramp), integration within the joint limits, and the tool's pose and
//! velocity from the kinematics. Both simulated arms — device-io's in-process arm and the
//! controller simulator `glide-ur-sim` — move by this one model, so they cannot drift apart.

use nalgebra::{Isometry3, Vector6};

use crate::{MAX_JOINT_ACCEL_RAD_S2, MAX_JOINT_SPEED_RAD_S, Ur10};

/// Joint position limit of the UR10, ±2π rad on every joint.
pub const JOINT_LIMIT_RAD: f64 = 2.0 * std::f64::consts::PI;

/// A simulated arm's joints and the tool they carry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmMotion {
    arm: Ur10,
    q_rad: [f64; 6],
    qd_rad_s: [f64; 6],
    qdd_rad_s2: [f64; 6],
}

impl ArmMotion {
    /// The arm at rest at `q_rad`.
    pub fn at_rest(arm: Ur10, q_rad: [f64; 6]) -> Self {
        Self {
            arm,
            q_rad,
            qd_rad_s: [0.0; 6],
            qdd_rad_s2: [0.0; 6],
        }
    }

    /// One cycle of `dt_s`: the joint speeds ramp toward `target_rad_s` (each clamped to the
    /// joint speed limit) at `accel_rad_s2` (capped at the arm's limit), the joint furthest
    /// from its target at that rate and the others in proportion so all arrive together, as
    /// `speedj` and `stopj` do; then the positions integrate. A joint that would pass its limit
    /// stops there. In doubt it stops: a non-finite target ramps to zero, and a non-finite or
    /// non-positive acceleration ramps to zero at the arm's limit.
    pub fn step(&mut self, target_rad_s: &[f64; 6], accel_rad_s2: f64, dt_s: f64) {
        let qd_before = self.qd_rad_s;
        let accel_ok = accel_rad_s2.is_finite() && accel_rad_s2 > 0.0;
        let target: [f64; 6] = if accel_ok && target_rad_s.iter().all(|v| v.is_finite()) {
            std::array::from_fn(|i| {
                target_rad_s[i].clamp(-MAX_JOINT_SPEED_RAD_S, MAX_JOINT_SPEED_RAD_S)
            })
        } else {
            [0.0; 6]
        };
        let accel = if accel_ok {
            accel_rad_s2.min(MAX_JOINT_ACCEL_RAD_S2)
        } else {
            MAX_JOINT_ACCEL_RAD_S2
        };
        let dv: [f64; 6] = std::array::from_fn(|i| target[i] - self.qd_rad_s[i]);
        let largest = dv.iter().fold(0.0f64, |m, d| m.max(d.abs()));
        let max_change = accel * dt_s;
        if largest <= max_change {
            self.qd_rad_s = target;
        } else {
            let scale = max_change / largest;
            for (qd, d) in self.qd_rad_s.iter_mut().zip(dv) {
                *qd += d * scale;
            }
        }
        let joints = self
            .q_rad
            .iter_mut()
            .zip(&mut self.qd_rad_s)
            .zip(&mut self.qdd_rad_s2)
            .zip(qd_before);
        for (((q, qd), qdd), qd_was) in joints {
            let next = *q + *qd * dt_s;
            if !next.is_finite() {
                *qd = 0.0;
            } else if next.abs() > JOINT_LIMIT_RAD {
                *q = next.clamp(-JOINT_LIMIT_RAD, JOINT_LIMIT_RAD);
                *qd = 0.0;
            } else {
                *q = next;
            }
            *qdd = (*qd - qd_was) / dt_s;
        }
    }

    pub fn q_rad(&self) -> [f64; 6] {
        self.q_rad
    }

    pub fn qd_rad_s(&self) -> [f64; 6] {
        self.qd_rad_s
    }

    /// Joint accelerations of the last step, rad/s².
    pub fn qdd_rad_s2(&self) -> [f64; 6] {
        self.qdd_rad_s2
    }

    /// The TCP pose in the base frame.
    pub fn tcp_pose(&self) -> Isometry3<f64> {
        self.arm.forward(&self.q_rad)
    }

    /// The TCP twist in the base frame: linear m/s, then angular rad/s.
    pub fn tcp_twist(&self) -> Vector6<f64> {
        self.arm.jacobian(&self.q_rad) * Vector6::from(self.qd_rad_s)
    }

    /// The TCP pose as a UR pose vector `[x, y, z, rx, ry, rz]` (`actual_TCP_pose`).
    pub fn tcp_pose_vector(&self) -> [f64; 6] {
        let pose = self.tcp_pose();
        let (t, r) = (pose.translation.vector, pose.rotation.scaled_axis());
        [t.x, t.y, t.z, r.x, r.y, r.z]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::home_q;

    const DT: f64 = 0.002;

    #[test]
    fn speeds_ramp_together_at_the_acceleration_and_positions_integrate() {
        let mut m = ArmMotion::at_rest(Ur10::cb3(), [0.0; 6]);
        let target = [0.2, 0.0, 0.0, 0.0, 0.0, -0.1];
        m.step(&target, 1.0, DT);
        // 1 rad/s² for 2 ms on the joint furthest from its target, the other in proportion.
        assert!((m.qd_rad_s()[0] - 0.002).abs() < 1e-12 && (m.qd_rad_s()[5] + 0.001).abs() < 1e-12);
        assert!((m.qdd_rad_s2()[0] - 1.0).abs() < 1e-9);
        for _ in 0..500 {
            m.step(&target, 1.0, DT);
        }
        assert_eq!(m.qd_rad_s(), target);
        // Ramp 0.2 s (0.02 rad), then 0.802 s at 0.2 rad/s: about 0.18 rad.
        assert!((m.q_rad()[0] - 0.18).abs() < 0.002, "{}", m.q_rad()[0]);
    }

    #[test]
    fn limits_hold_and_bad_targets_stop() {
        let mut m = ArmMotion::at_rest(
            Ur10::cb3(),
            [JOINT_LIMIT_RAD - 0.001, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        for _ in 0..100 {
            m.step(&[10.0, 0.0, 0.0, 0.0, 0.0, 0.0], 1000.0, DT);
            assert!(m.qd_rad_s()[0] <= MAX_JOINT_SPEED_RAD_S && m.q_rad()[0] <= JOINT_LIMIT_RAD);
        }
        assert_eq!((m.q_rad()[0], m.qd_rad_s()[0]), (JOINT_LIMIT_RAD, 0.0));
        let mut m = ArmMotion::at_rest(Ur10::cb3(), home_q());
        for _ in 0..50 {
            m.step(&[1.0; 6], 40.0, DT);
        }
        // NaN target: a stop at the given deceleration, never a NaN state.
        m.step(&[f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0], 4.0, DT);
        assert!(m.q_rad().iter().chain(&m.qd_rad_s()).all(|v| v.is_finite()));
        assert!((m.qd_rad_s()[0] - (1.0 - 4.0 * DT)).abs() < 1e-12);
        // NaN acceleration: a stop at the arm's limit.
        m.step(&[1.0; 6], f64::NAN, DT);
        assert!((m.qd_rad_s()[0] - (1.0 - 4.0 * DT - MAX_JOINT_ACCEL_RAD_S2 * DT)).abs() < 1e-12);
        // Still within 0.25 s at 4 rad/s².
        for _ in 0..125 {
            m.step(&[0.0; 6], 4.0, DT);
        }
        assert_eq!(m.qd_rad_s(), [0.0; 6]);
    }

    #[test]
    fn tool_state_comes_from_the_kinematics_with_the_offset() {
        let tool = [0.0, 0.0, 0.15, 0.0, 0.0, 0.0];
        let q = [0.1, -1.4, 1.5, -1.6, -1.57, 0.2];
        let arm = Ur10::cb3().with_tcp_offset(&tool);
        let mut m = ArmMotion::at_rest(arm, q);
        assert_eq!(m.tcp_pose(), arm.forward(&q));
        m.step(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.5], 40.0, DT);
        let qd6 = m.qd_rad_s()[5];
        assert!((qd6 - 40.0 * DT).abs() < 1e-12);
        // Turning the last joint turns the tool about its own axis (the offset lies on it).
        let twist = m.tcp_twist();
        assert!(
            twist.fixed_rows::<3>(0).norm() < 1e-9
                && (twist.fixed_rows::<3>(3).norm() - qd6).abs() < 1e-9
        );
        // Turning the base joint moves the tool tangentially: speed = q̇1 × radius in xy.
        let mut m = ArmMotion::at_rest(arm, q);
        m.step(&[0.3, 0.0, 0.0, 0.0, 0.0, 0.0], 1000.0, 0.01);
        let p = m.tcp_pose().translation.vector;
        let v = m.tcp_twist();
        assert!((v[0].hypot(v[1]) - 0.3 * p.x.hypot(p.y)).abs() < 1e-9);
    }
}
