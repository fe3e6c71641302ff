//! Forward kinematics, Jacobian and damped inverse.

use std::f64::consts::FRAC_PI_2;

use nalgebra::{Isometry3, Matrix6, Translation3, UnitQuaternion, Vector3, Vector6};

/// Standard DH parameters, one entry per joint: `A_i = Rz(q_i) · Tz(d_i) · Tx(a_i) · Rx(alpha_i)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DhParams {
    pub a_m: [f64; 6],
    pub d_m: [f64; 6],
    pub alpha_rad: [f64; 6],
}

impl DhParams {
    /// UR10 CB3 (`reference.md`).
    pub fn ur10_cb3() -> Self {
        Self {
            a_m: [0.0, -0.612, -0.5723, 0.0, 0.0, 0.0],
            d_m: [0.1273, 0.0, 0.0, 0.163941, 0.1157, 0.0922],
            alpha_rad: [FRAC_PI_2, 0.0, 0.0, FRAC_PI_2, -FRAC_PI_2, 0.0],
        }
    }

    /// UR10e (`reference.md`); same structure as the CB3, other lengths.
    pub fn ur10e() -> Self {
        Self {
            a_m: [0.0, -0.6127, -0.57155, 0.0, 0.0, 0.0],
            d_m: [0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655],
            alpha_rad: [FRAC_PI_2, 0.0, 0.0, FRAC_PI_2, -FRAC_PI_2, 0.0],
        }
    }
}

/// Where the upper arm and the forearm tubes sit beside the DH chain, along the shoulder and
/// elbow axes (which are parallel: z of DH frames 1, 2 and 3), metres. The DH table folds these
/// side steps into `d4`; a body model needs them. From Universal Robots' published link
/// geometry as carried in `ur_description` (`shoulder_offset`, `elbow_offset`); the wrist-1
/// centre sits at `d4` along the same axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkOffsets {
    /// The upper arm's centre line from the shoulder's DH origin along z1, metres.
    pub upper_arm_m: f64,
    /// The forearm's centre line along z2 (= z3), metres.
    pub forearm_m: f64,
}

impl LinkOffsets {
    /// UR10 CB3: shoulder offset 0.220941 m, elbow offset −0.1719 m (forearm at 0.049041 m).
    pub fn ur10_cb3() -> Self {
        Self {
            upper_arm_m: 0.220941,
            forearm_m: 0.220941 - 0.1719,
        }
    }

    /// UR10e: shoulder offset 0.176 m, elbow offset −0.137 m (forearm at 0.039 m).
    pub fn ur10e() -> Self {
        Self {
            upper_arm_m: 0.176,
            forearm_m: 0.176 - 0.137,
        }
    }
}

/// A typical working configuration, `q = [0, −π/2, π/2, −π/2, −π/2, 0]`: upper arm vertical,
/// forearm horizontal, tool pointing straight down (−z_base). On the CB3 its flange sits at
/// `(a3 − d5, −d4, d1 − a2 − d6) = (−0.688, −0.163941, 0.6471)` m in the base frame, well away
/// from every singularity (see the tests for the derivation).
pub fn home_q() -> [f64; 6] {
    [0.0, -FRAC_PI_2, FRAC_PI_2, -FRAC_PI_2, -FRAC_PI_2, 0.0]
}

/// Damping of the least-squares inverse (Nakamura's scheme):
/// `λ² = max_lambda² · (1 − (w / manipulability_threshold)²)` when `w < manipulability_threshold`,
/// else 0, with `w = sqrt(det(J Jᵀ))`. Whatever the configuration, `|q̇|₂ ≤ |twist|₂ / (2λ)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Damping {
    /// Below this `w` (units of `J` mix m and 1, so `w` is in m³) damping starts.
    pub manipulability_threshold: f64,
    /// `λ` at an exact singularity (m for linear rows, 1 for angular rows).
    pub max_lambda: f64,
}

impl Default for Damping {
    /// For the UR arms `w = |s3 s5 a2 a3 (a2 c2 + a3 c23 + d5 s234)|`: zero with the elbow
    /// straight (q3 = 0), the wrist aligned (q5 = 0) or the wrist centre over the base axis.
    /// On the CB3 it is 0.241 m³ at [`home_q`] and at most about 0.36 m³, so a threshold of
    /// 0.02 m³ (≈ 8 % of home; from home, q5 within ≈ 5° of 0) leaves the working space
    /// undamped and exact. `max_lambda = 0.1` bounds a 1 m/s twist to `|q̇|₂ ≤ 5 rad/s` at a
    /// singularity, which the joint-speed limit then clips.
    fn default() -> Self {
        Self {
            manipulability_threshold: 0.02,
            max_lambda: 0.1,
        }
    }
}

/// Result of [`Ur10::joint_speeds_for`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointSpeeds {
    pub qd_rad_s: [f64; 6],
    /// `w = sqrt(det(J Jᵀ))` at the configuration (m³).
    pub manipulability: f64,
    /// The damping `λ` used (0 away from singularities).
    pub lambda: f64,
}

/// A UR pose vector `[x, y, z, rx, ry, rz]` (m, rotation vector in rad), as the controller
/// reports `actual_TCP_pose` and `tcp_offset`, as an isometry.
pub fn ur_pose_to_isometry(pose: &[f64; 6]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(pose[0], pose[1], pose[2]),
        UnitQuaternion::from_scaled_axis(Vector3::new(pose[3], pose[4], pose[5])),
    )
}

/// Joint speeds that move a point of the arm at `velocity_base_m_s`, from the point's 3×6
/// linear Jacobian, by damped least squares `q̇ = Jᵀ (J Jᵀ + λ² I)⁻¹ v`: near a singularity of
/// the point (or for a point few joints move) the speeds stay bounded by `|v| / (2λ)`. Any
/// non-finite input, or a system that cannot be solved, gives zero speeds.
pub fn point_joint_speeds(
    jacobian: &nalgebra::Matrix3x6<f64>,
    velocity_base_m_s: &Vector3<f64>,
    lambda: f64,
) -> [f64; 6] {
    if !(jacobian
        .iter()
        .chain(velocity_base_m_s.iter())
        .all(|v| v.is_finite())
        && lambda.is_finite())
    {
        return [0.0; 6];
    }
    let jjt = jacobian * jacobian.transpose() + nalgebra::Matrix3::identity() * lambda * lambda;
    let Some(chol) = jjt.cholesky() else {
        return [0.0; 6];
    };
    let qd = jacobian.transpose() * chol.solve(velocity_base_m_s);
    if qd.iter().all(|v| v.is_finite()) {
        qd.into()
    } else {
        [0.0; 6]
    }
}

/// A UR10 arm described by its DH table, with a tool on its flange.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ur10 {
    dh: DhParams,
    /// The TCP in the flange frame (the controller's `tcp_offset`); identity: no tool.
    tool_in_flange: Isometry3<f64>,
}

impl Ur10 {
    pub fn new(dh: DhParams) -> Self {
        Self {
            dh,
            tool_in_flange: Isometry3::identity(),
        }
    }

    /// The same arm with its TCP at `tcp_offset` from the flange (UR pose vector, as set in
    /// the controller's installation): [`forward`](Self::forward) and
    /// [`jacobian`](Self::jacobian) are then the tool's, which is the point the controller
    /// reports as `actual_TCP_pose` and the point the hand is measured against.
    pub fn with_tcp_offset(self, tcp_offset: &[f64; 6]) -> Self {
        Self {
            tool_in_flange: ur_pose_to_isometry(tcp_offset),
            ..self
        }
    }

    pub fn cb3() -> Self {
        Self::new(DhParams::ur10_cb3())
    }

    pub fn e_series() -> Self {
        Self::new(DhParams::ur10e())
    }

    pub fn dh(&self) -> &DhParams {
        &self.dh
    }

    /// The tool's pose in the flange frame (the controller's `tcp_offset`).
    pub fn tool_in_flange(&self) -> &Isometry3<f64> {
        &self.tool_in_flange
    }

    /// Poses of the DH frames 0..=6 in the base frame (frame 0 is the base, frame 6 the
    /// flange); joint i+1 turns about the z axis of frame i.
    pub fn joint_frames(&self, q_rad: &[f64; 6]) -> [Isometry3<f64>; 7] {
        self.frames(q_rad)
    }

    /// Poses of frames 0..=6 in the base frame (frame 0 is the base, frame 6 the flange).
    fn frames(&self, q_rad: &[f64; 6]) -> [Isometry3<f64>; 7] {
        let mut frames = [Isometry3::identity(); 7];
        for i in 0..6 {
            let joint = Isometry3::from_parts(
                Translation3::new(0.0, 0.0, self.dh.d_m[i]),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), q_rad[i]),
            );
            let link = Isometry3::from_parts(
                Translation3::new(self.dh.a_m[i], 0.0, 0.0),
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), self.dh.alpha_rad[i]),
            );
            frames[i + 1] = frames[i] * joint * link;
        }
        frames
    }

    /// Flange pose in the base frame.
    pub fn flange(&self, q_rad: &[f64; 6]) -> Isometry3<f64> {
        self.frames(q_rad)[6]
    }

    /// TCP pose in the base frame: the flange's, then the tool offset.
    pub fn forward(&self, q_rad: &[f64; 6]) -> Isometry3<f64> {
        self.frames(q_rad)[6] * self.tool_in_flange
    }

    /// Geometric Jacobian of the TCP in the base frame: rows 0..3 linear TCP velocity (m/s
    /// per rad/s), rows 3..6 angular velocity. Column i is `[z_i × (p_tcp − p_i); z_i]`, joint
    /// i+1 turning about the z axis of frame i.
    pub fn jacobian(&self, q_rad: &[f64; 6]) -> Matrix6<f64> {
        let frames = self.frames(q_rad);
        let p_tcp = (frames[6] * self.tool_in_flange).translation.vector;
        let mut j = Matrix6::zeros();
        for (i, frame) in frames.iter().take(6).enumerate() {
            let z = frame.rotation * Vector3::z();
            let linear = z.cross(&(p_tcp - frame.translation.vector));
            j.fixed_view_mut::<3, 1>(0, i).copy_from(&linear);
            j.fixed_view_mut::<3, 1>(3, i).copy_from(&z);
        }
        j
    }

    /// Joint speeds for a TCP twist (linear m/s, angular rad/s, base frame) by damped least
    /// squares `q̇ = Jᵀ (J Jᵀ + λ² I)⁻¹ ẋ`, `λ` from [`Damping`], so near singularities the arm
    /// slows instead of spiking. Any non-finite input, or a system that cannot be solved
    /// (an exact singularity with damping switched off), gives zero speeds: stop when in doubt.
    pub fn joint_speeds_for(
        &self,
        q_rad: &[f64; 6],
        linear_base_m_s: Vector3<f64>,
        angular_base_rad_s: Vector3<f64>,
        damping: &Damping,
    ) -> JointSpeeds {
        let j = self.jacobian(q_rad);
        let jjt = j * j.transpose();
        // det(J Jᵀ) ≥ 0 in exact arithmetic; clamp the rounding error at a singularity.
        let manipulability = jjt.determinant().max(0.0).sqrt();
        let lambda_sq = if manipulability < damping.manipulability_threshold {
            let ratio = manipulability / damping.manipulability_threshold;
            damping.max_lambda.powi(2) * (1.0 - ratio * ratio)
        } else {
            0.0
        };
        let lambda = lambda_sq.sqrt();
        let twist = Vector6::new(
            linear_base_m_s.x,
            linear_base_m_s.y,
            linear_base_m_s.z,
            angular_base_rad_s.x,
            angular_base_rad_s.y,
            angular_base_rad_s.z,
        );
        let stop = JointSpeeds {
            qd_rad_s: [0.0; 6],
            manipulability,
            lambda,
        };
        if !(j.iter().all(|v| v.is_finite()) && twist.iter().all(|v| v.is_finite())) {
            return stop;
        }
        // J Jᵀ + λ² I is symmetric positive definite whenever λ > 0 or J has full rank.
        let Some(chol) = (jjt + Matrix6::identity() * lambda_sq).cholesky() else {
            return stop;
        };
        let qd = j.transpose() * chol.solve(&twist);
        if !qd.iter().all(|v| v.is_finite()) {
            return stop;
        }
        JointSpeeds {
            qd_rad_s: qd.into(),
            manipulability,
            lambda,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    /// Small deterministic generator for the "random" configurations (no extra dependency).
    struct Lcg(u64);
    impl Lcg {
        fn next_unit(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
        fn q(&mut self) -> [f64; 6] {
            std::array::from_fn(|_| (self.next_unit() * 2.0 - 1.0) * std::f64::consts::PI)
        }
    }

    fn assert_vec_close(a: Vector3<f64>, b: Vector3<f64>, tol: f64) {
        assert!((a - b).norm() < tol, "{a:?} vs {b:?}");
    }

    #[test]
    fn forward_at_zero_matches_dh_table() {
        // q = 0, A_i = Tz(d_i) Tx(a_i) Rx(alpha_i):
        // A1: p = (0, 0, d1); Rx(π/2) turns the axes to x1 = x0, y1 = z0, z1 = −y0.
        // A2, A3: a2 then a3 along x1 = x0 → p = (a2 + a3, 0, d1), axes unchanged.
        // A4: d4 along z3 = −y0 → y = −d4; Rx(π/2): y4 = −y0, z4 = −z0.
        // A5: d5 along z4 = −z0 → z = d1 − d5; Rx(−π/2): y5 = z0, z5 = −y0.
        // A6: d6 along z5 = −y0 → y = −(d4 + d6). Flange axes x6 = x0, y6 = z0, z6 = −y0.
        // CB3: x = −0.612 − 0.5723 = −1.1843, y = −(0.163941 + 0.0922) = −0.256141,
        // z = 0.1273 − 0.1157 = 0.0116.
        let pose = Ur10::cb3().forward(&[0.0; 6]);
        assert_vec_close(
            pose.translation.vector,
            Vector3::new(-1.1843, -0.256141, 0.0116),
            1e-12,
        );
        let r_expected = Matrix3::from_columns(&[Vector3::x(), Vector3::z(), -Vector3::y()]);
        assert!((pose.rotation.to_rotation_matrix().matrix() - r_expected).norm() < 1e-12);
    }

    #[test]
    fn forward_at_home_matches_hand_derivation() {
        // q = [0, −π/2, π/2, −π/2, −π/2, 0], frame 1 as above (x1 = x0, y1 = z0, z1 = −y0).
        // Rz(−π/2): x2 = −y1 = −z0, so a2 x2 = +0.612 z0 (upper arm up): p = (0, 0, d1 + 0.612).
        //   y2 = x1 = x0.
        // Rz(π/2): x3 = y2 = x0, a3 x3 → x = −0.5723; y3 = −x2 = z0.
        // Rz(−π/2): x4 = −y3 = −z0, y = x3 = x0; d4 along z3 = −y0 → y = −d4;
        //   Rx(π/2): y4 = z3 = −y0, z4 = −y = −x0.
        // d5 along z4 = −x0 → x = −0.5723 − 0.1157 = −0.688; Rz(−π/2): x5 = −y4 = y0,
        //   y = x4 = −z0; Rx(−π/2): z5 = y = −z0.
        // d6 along z5 = −z0 → z = 0.1273 + 0.612 − 0.0922 = 0.6471.
        // Flange: p = (−0.688, −0.163941, 0.6471), x6 = y0, y6 = x0, z6 = −z0 (tool down).
        let pose = Ur10::cb3().forward(&home_q());
        assert_vec_close(
            pose.translation.vector,
            Vector3::new(-0.688, -0.163941, 0.6471),
            1e-12,
        );
        let r_expected = Matrix3::from_columns(&[Vector3::y(), Vector3::x(), -Vector3::z()]);
        assert!((pose.rotation.to_rotation_matrix().matrix() - r_expected).norm() < 1e-12);
    }

    #[test]
    fn e_series_at_zero_uses_its_own_table() {
        // Same derivation as the CB3: (a2 + a3, −(d4 + d6), d1 − d5).
        let pose = Ur10::e_series().forward(&[0.0; 6]);
        let expected = Vector3::new(-0.6127 - 0.57155, -(0.17415 + 0.11655), 0.1807 - 0.11985);
        assert_vec_close(pose.translation.vector, expected, 1e-12);
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let robot = Ur10::cb3();
        let mut rng = Lcg(7);
        let h = 1e-6;
        for _ in 0..20 {
            let q = rng.q();
            let j = robot.jacobian(&q);
            let pose = robot.forward(&q);
            for i in 0..6 {
                let (mut qp, mut qm) = (q, q);
                qp[i] += h;
                qm[i] -= h;
                let (fp, fm) = (robot.forward(&qp), robot.forward(&qm));
                let linear = (fp.translation.vector - fm.translation.vector) / (2.0 * h);
                // Angular velocity ω from Ṙ Rᵀ = [ω]×, by central difference of R.
                let r_dot = (fp.rotation.to_rotation_matrix().matrix()
                    - fm.rotation.to_rotation_matrix().matrix())
                    / (2.0 * h);
                let w = r_dot * pose.rotation.to_rotation_matrix().matrix().transpose();
                let angular = Vector3::new(w[(2, 1)], w[(0, 2)], w[(1, 0)]);
                assert_vec_close(j.fixed_view::<3, 1>(0, i).into(), linear, 1e-6);
                assert_vec_close(j.fixed_view::<3, 1>(3, i).into(), angular, 1e-6);
            }
        }
    }

    /// A gripper-like tool: 0.15 m along the flange's z, turned a little.
    const TOOL: [f64; 6] = [0.01, -0.02, 0.15, 0.0, 0.0, 0.3];

    #[test]
    fn tool_pose_is_the_flange_pose_then_the_offset() {
        let robot = Ur10::cb3().with_tcp_offset(&TOOL);
        let pose = robot.forward(&home_q());
        // At home the flange's z points down (−z_base), x6 = y0, y6 = x0 (see above): the
        // offset (0.01, −0.02, 0.15) in the flange is (−0.02, 0.01, −0.15) in the base.
        let expected = Vector3::new(-0.688 - 0.02, -0.163941 + 0.01, 0.6471 - 0.15);
        assert_vec_close(pose.translation.vector, expected, 1e-12);
        assert_eq!(robot.flange(&home_q()), Ur10::cb3().forward(&home_q()));
        let turn = pose.rotation * robot.flange(&home_q()).rotation.inverse();
        assert!((turn.angle() - 0.3).abs() < 1e-12);
    }

    #[test]
    fn tool_jacobian_matches_finite_differences() {
        let robot = Ur10::e_series().with_tcp_offset(&TOOL);
        let mut rng = Lcg(11);
        let h = 1e-6;
        for _ in 0..20 {
            let q = rng.q();
            let j = robot.jacobian(&q);
            for i in 0..6 {
                let (mut qp, mut qm) = (q, q);
                qp[i] += h;
                qm[i] -= h;
                let linear = (robot.forward(&qp).translation.vector
                    - robot.forward(&qm).translation.vector)
                    / (2.0 * h);
                assert_vec_close(j.fixed_view::<3, 1>(0, i).into(), linear, 1e-6);
            }
            // The angular rows do not depend on the tool.
            let bare = Ur10::e_series().jacobian(&q);
            assert!((j.fixed_rows::<3>(3) - bare.fixed_rows::<3>(3)).norm() < 1e-12);
        }
    }

    #[test]
    fn a_twist_commanded_for_the_tool_moves_the_tool() {
        // Turning about the tool while holding it in place must move the flange: the flange
        // Jacobian would move the tool tip instead (by ω × lever, 0.15 m × 0.5 rad/s here).
        let robot = Ur10::cb3().with_tcp_offset(&TOOL);
        let q = [0.1, -1.4, 1.5, -1.6, -1.57, 0.2];
        let angular = Vector3::new(0.0, 0.5, 0.0);
        let out = robot.joint_speeds_for(&q, Vector3::zeros(), angular, &Damping::default());
        let dt = 1e-6;
        let qd = out.qd_rad_s;
        let q_next: [f64; 6] = std::array::from_fn(|i| q[i] + qd[i] * dt);
        let tool_motion =
            (robot.forward(&q_next).translation.vector - robot.forward(&q).translation.vector) / dt;
        assert!(
            tool_motion.norm() < 1e-4,
            "tool moved at {} m/s",
            tool_motion.norm()
        );
        // The flange swings round the tool: v_flange = ω × (p_flange − p_tcp).
        let flange_motion =
            (robot.flange(&q_next).translation.vector - robot.flange(&q).translation.vector) / dt;
        let lever_base = robot.flange(&q).rotation * Vector3::new(TOOL[0], TOOL[1], TOOL[2]);
        assert_vec_close(flange_motion, angular.cross(&-lever_base), 1e-4);
        assert!(flange_motion.norm() > 0.05);
    }

    #[test]
    fn damped_inverse_is_exact_away_from_singularities() {
        let robot = Ur10::cb3();
        let damping = Damping::default();
        let q = home_q();
        let linear = Vector3::new(0.1, -0.05, 0.2);
        let angular = Vector3::new(0.0, 0.3, -0.1);
        let out = robot.joint_speeds_for(&q, linear, angular, &damping);
        // Closed form at home: s3 = 1, s5 = −1, c2 = 0, c23 = 1, s234 = −1 →
        // w = |a2 a3 (a3 − d5)| = 0.612 · 0.5723 · 0.688 = 0.240970.
        assert!((out.manipulability - 0.612 * 0.5723 * 0.688).abs() < 1e-9);
        assert_eq!(out.lambda, 0.0);
        let twist = robot.jacobian(&q) * Vector6::from(out.qd_rad_s);
        assert_vec_close(twist.fixed_rows::<3>(0).into(), linear, 1e-6);
        assert_vec_close(twist.fixed_rows::<3>(3).into(), angular, 1e-6);
    }

    #[test]
    fn damped_inverse_stays_bounded_at_singularities() {
        // With λ = max_lambda = 0.1 each singular value σ maps to σ/(σ² + λ²) ≤ 1/(2λ) = 5,
        // so a unit twist gives |q̇|₂ ≤ 5 rad/s (an undamped inverse is unbounded here).
        let robot = Ur10::cb3();
        let damping = Damping::default();
        let wrist = [0.3, -1.2, 1.5, -1.0, 0.0, 0.4]; // q5 = 0: axes 4 and 6 line up.
        let elbow = [0.3, -1.2, 0.0, -1.0, -1.2, 0.4]; // q3 = 0: arm stretched.
        for q in [wrist, elbow] {
            for twist in [Vector3::x(), Vector3::y(), Vector3::z()] {
                let out = robot.joint_speeds_for(&q, twist, Vector3::zeros(), &damping);
                assert!(out.manipulability < 1e-6, "w = {}", out.manipulability);
                assert!((out.lambda - damping.max_lambda).abs() < 1e-6);
                let norm = Vector6::from(out.qd_rad_s).norm();
                assert!(
                    norm <= 1.0 / (2.0 * damping.max_lambda) + 1e-9,
                    "|qd| = {norm}"
                );
            }
        }
    }

    #[test]
    fn non_finite_input_stops() {
        let robot = Ur10::cb3();
        let d = Damping::default();
        let nan = Vector3::new(f64::NAN, 0.0, 0.0);
        let out = robot.joint_speeds_for(&home_q(), nan, Vector3::zeros(), &d);
        assert_eq!(out.qd_rad_s, [0.0; 6]);
        let mut q = home_q();
        q[2] = f64::INFINITY;
        let out = robot.joint_speeds_for(&q, Vector3::x(), Vector3::zeros(), &d);
        assert_eq!(out.qd_rad_s, [0.0; 6]);
    }
}
