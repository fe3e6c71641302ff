//! The device-I/O stage: the only stage that touches hardware.
//!
//! Every controller cycle it reads the controller's state, takes the newest robot command and
//! the watchdog's override, decides what the robot may do ([`guard`]: a missing, expired, malformed or overridden
//! command means FDCM), drives the robot and the wearable through their driver interfaces
//! ([`driver`]), and publishes the measured robot and wearable state. Between cycles it waits on
//! the controller's socket and on control's command event at once, and sends a new command the
//! moment it comes, so it makes the controller's next cycle. The real drivers are the
//! UR10 over RTDE with our URScript program ([`rtde_robot`]) and the wearable's framed serial
//! link ([`serial_wearable`]); the simulated workcell runs them against `glide-ur-sim` and
//! `glide-wearable-sim`. For desk runs without them the arm can be simulated inside device-io
//! ([`sim_robot`]: the simulator's controller running our real program, behind the same
//! driver), and the wearable's firmware twin run behind the real link over an
//! in-memory stream ([`serial_wearable::SerialWearable::in_process`]).

pub mod driver;
pub mod guard;
pub mod rtde_robot;
pub mod run;
pub mod serial_wearable;
pub mod sim_robot;
