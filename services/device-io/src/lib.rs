//! The device-I/O stage's logic: the only stage that touches hardware.
//!
//! Every controller cycle it reads the controller's state, takes the newest robot command and
//! the watchdog's override, decides what the robot may do ([`guard`]: a missing, expired, malformed or overridden
//! command means FDCM), drives the robot and the wearable through their driver interfaces
//! ([`driver`]), and publishes the measured robot and wearable state. Between cycles it waits on
//! the controller's socket and on control's command event at once, and sends a new command the
//! moment it comes, so it makes the controller's next cycle. The real drivers are the
//! UR10 over RTDE with our URScript program ([`rtde_robot`]) and the wearable's framed serial
//! link ([`serial_wearable`]); the simulated workcell runs them against `glide-ur-sim` and
//! `glide-wearable-sim`. For desk runs without them the arm can be stepped inside device-io
//! ([`rtde_robot::RtdeUr10::in_process`]: the driver over `glide_rtde::link::InProcessController`,
//! which the stage gives it as the simulator's controller running our real program), and the
//! wearable driven behind the real link over a byte stream the stage gives it, the wearable
//! simulator's firmware twin ([`serial_wearable::SerialWearable::in_process`]).
//!
//! This crate is the logic: the guard, the drivers and `[robot]`/`[wearable]` ([`params`]), with
//! no IPC and no stage runtime; the loop is the stage's (`services/device-io/stage`, binary
//! `glide-device-io`) and no simulator.

pub mod driver;
pub mod guard;
#[cfg(test)]
mod in_process_arm_tests;
pub mod params;
pub mod rtde_robot;
pub mod serial_wearable;
