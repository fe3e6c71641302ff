//! The control stage's logic: the paper's APF controller (§II-C) in [`apf`], its mapping to the
//! whole arm's joints in [`whole_arm`], the looped task it follows in [`task`], and one cycle's
//! decision in [`controller`]. All pure; [`run`] wires them to the robot state and the
//! supervisor's safety state.

pub mod apf;
pub mod controller;
pub mod run;
pub mod task;
pub mod whole_arm;
