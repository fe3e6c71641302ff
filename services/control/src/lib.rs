//! The control stage's logic: the paper's APF controller (§II-C) in [`apf`] and the looped task
//! it follows in [`task`]. Both are pure; [`run`] wires them to the robot state, the
//! supervisor's safety state and the UR10 Jacobian (`glide-ur10`).

pub mod apf;
pub mod run;
pub mod task;
pub mod whole_arm;
