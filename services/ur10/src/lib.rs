//! UR10 kinematics for the control stage: forward kinematics of the flange, the geometric
//! Jacobian in the base frame, its damped least-squares inverse, and the joint limits that
//! common drivers use (`reference.md`, "UR10 kinematics").
//!
//! Conventions: standard (distal) DH, metres and radians, every vector in the robot base frame.

mod kinematics;
mod limits;

pub use kinematics::{Damping, DhParams, JointSpeeds, Ur10, home_q};
pub use limits::{MAX_JOINT_ACCEL_RAD_S2, MAX_JOINT_SPEED_RAD_S, MAX_TCP_SPEED_M_S, limit_joint_speeds};
