//! From the APF's velocities to joint speeds for the whole arm (issue 12): the task part moves
//! the TCP through its Jacobian (the tool's orientation held), scaled by the supervisor's
//! speed scale so a slow approach slows the arm before anything stops; the repulsion moves the
//! arm's closest point away from the person through that point's Jacobian, so a hand over the
//! elbow bends the elbow away while the task goes on. When the TCP is the closest point the two
//! add up to the paper's controller exactly (the same `J⁻¹` of their sum).

use nalgebra::{Matrix3x6, UnitQuaternion, Vector3, Vector6};

use glide_separation::{ArmBody, ArmLink};
use glide_ur10::{Damping, point_joint_speeds};
use ipc_types::{RobotState, SafetyState};

use crate::apf::{ApfCase, ApfOutput, ApfParams, Obstacle, apf_velocity_from};

/// Damping of the closest point's inverse, m: bounds the repulsion's joint speeds by
/// `|v| / (2λ)` for a point near a joint's axis (0.05 m: 2 rad/s for a 0.2 m/s push).
pub const POINT_DAMPING_M: f64 = 0.05;

/// The arm's closest point to the person as the safety state carries it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClosestPoint {
    /// The arm's capsule.
    pub link: ArmLink,
    /// The point, base frame, metres.
    pub point_base_m: Vector3<f64>,
    /// The point's linear Jacobian at the measured joints (its velocity and the repulsion's
    /// joint speeds both come from it).
    pub jacobian: Matrix3x6<f64>,
    /// The APF's obstacle at that point.
    pub obstacle: Obstacle,
}

/// A safety state whose closest point control cannot use: control holds FDCM (`BAD_DATA`).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum MalformedClosestPoint {
    /// `arm_link` names no link of the arm.
    #[error("arm_link {0} names no link of the arm")]
    UnknownLink(u8),
    /// The closest points or the separation are NaN or infinite.
    #[error("the closest points or d_RO are not finite")]
    NotFinite,
}

/// The closest point from a safety state whose separation is known, with its velocity from
/// the measured joints; `None` without a known separation; an error when the state's closest
/// point is malformed (an unknown link, non-finite numbers).
pub fn closest_point(
    s: &SafetyState,
    body: &ArmBody,
    r: &RobotState,
) -> Result<Option<ClosestPoint>, MalformedClosestPoint> {
    if s.separation_known == 0 {
        return Ok(None);
    }
    let link =
        ArmLink::from_u8(s.arm_link).ok_or(MalformedClosestPoint::UnknownLink(s.arm_link))?;
    let point = Vector3::from(s.arm_point_base_m);
    let person = Vector3::from(s.person_point_base_m);
    if !(point.iter().chain(person.iter()).all(|v| v.is_finite()) && s.d_ro_m.is_finite()) {
        return Err(MalformedClosestPoint::NotFinite);
    }
    let away = point - person;
    let normal_base = if away.norm() > 1e-9 {
        away / away.norm()
    } else {
        Vector3::zeros()
    };
    let jacobian = body.point_jacobian(&r.q_rad, link, &point);
    let velocity = jacobian * Vector6::from(r.qd_rad_s);
    Ok(Some(ClosestPoint {
        link,
        point_base_m: point,
        jacobian,
        obstacle: Obstacle {
            distance_m: s.d_ro_m,
            normal_base,
            point_velocity_base_m_s: velocity,
        },
    }))
}

/// One step: the APF for the current goal and closest point, mapped to joint speed targets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmStep {
    /// The APF's output.
    pub apf: ApfOutput,
    /// Joint speed targets before the speed and acceleration limits, rad/s (zero in case 3).
    pub qd_target_rad_s: [f64; 6],
}

/// The joint speeds for `goal_base_m` with the tool's orientation held at `hold`, from the
/// measured robot state and the closest point (if a person is known; from [`closest_point`]
/// for the same robot state).
#[allow(clippy::too_many_arguments)]
pub fn arm_step(
    params: &ApfParams,
    body: &ArmBody,
    damping: &Damping,
    orientation_gain_per_s: f64,
    r: &RobotState,
    closest: Option<&ClosestPoint>,
    speed_scale: f64,
    goal_base_m: Vector3<f64>,
    hold: UnitQuaternion<f64>,
) -> ArmStep {
    let tcp = Vector3::from(r.tcp_in_base_m);
    let apf = apf_velocity_from(
        params,
        tcp,
        goal_base_m,
        Vector3::zeros(),
        closest.map(|c| c.obstacle),
    );
    if apf.case == ApfCase::Critical {
        return ArmStep {
            apf,
            qd_target_rad_s: [0.0; 6],
        };
    }
    let rotation = UnitQuaternion::from_scaled_axis(Vector3::from(r.tcp_rotation_base));
    let angular = (hold * rotation.inverse()).scaled_axis() * orientation_gain_per_s;
    let scale = if speed_scale.is_finite() {
        speed_scale.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let task = body
        .arm()
        .joint_speeds_for(
            &r.q_rad,
            apf.task_velocity_base_m_s * scale,
            angular,
            damping,
        )
        .qd_rad_s;
    let repulsion = match closest {
        Some(c) => point_joint_speeds(
            &c.jacobian,
            &apf.repulsion_velocity_base_m_s,
            POINT_DAMPING_M,
        ),
        None => [0.0; 6],
    };
    ArmStep {
        apf,
        qd_target_rad_s: std::array::from_fn(|i| task[i] + repulsion[i]),
    }
}
