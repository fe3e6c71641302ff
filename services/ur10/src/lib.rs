//! UR10 kinematics for the control stage: forward kinematics of the TCP (the flange and the
//! configured tool offset), the geometric Jacobian in the base frame, its damped least-squares
//! inverse, and the joint limits that common drivers use (`reference.md`, "UR10 kinematics");
//! and the one motion model both simulated arms move by ([`ArmMotion`]).
//!
//! Conventions: standard (distal) DH, metres and radians, every vector in the robot base frame.

mod kinematics;
mod limits;
mod model;
mod motion;

pub use kinematics::{
    Damping, DhParams, JointSpeeds, LinkOffsets, Ur10, home_q, point_joint_speeds,
    ur_pose_to_isometry,
};
pub use limits::{
    MAX_JOINT_ACCEL_RAD_S2, MAX_JOINT_SPEED_RAD_S, MAX_TCP_SPEED_M_S, limit_joint_speeds,
};
pub use model::{ArmSetup, Model};
pub use motion::{ArmMotion, JOINT_LIMIT_RAD};
