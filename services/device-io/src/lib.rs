//! The device-I/O stage: the only stage that touches hardware.
//!
//! Every controller cycle it takes the newest robot command and the watchdog's override,
//! decides what the robot may do ([`guard`]: a missing, expired, malformed or overridden
//! command means FDCM), drives the robot and the wearable through their driver interfaces
//! ([`driver`]), and publishes the measured robot and wearable state. The simulated UR10
//! ([`sim_robot`]) and wearable ([`sim_wearable`]) stand behind those interfaces now.

pub mod driver;
pub mod guard;
pub mod run;
pub mod sim_robot;
pub mod sim_wearable;
