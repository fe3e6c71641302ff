//! A controller in the driver's own process: RTDE's state and input packages without the
//! socket. A desk run drives a simulated controller (`glide-ur-sim`'s, running our program)
//! through the same driver as a real one: the same registers, re-arming and checks.

use crate::client::DataPackage;
use crate::protocol::{TextMessage, Value};

/// A controller the driver steps itself, one cycle per state package, in the driver's recipes
/// ([`crate::program::DRIVER_INPUTS`], [`crate::program::DRIVER_OUTPUTS`]).
pub trait InProcessController: Send {
    /// One controller cycle, then its state package in the driver's output recipe (the
    /// package's buffers are reused: no allocation per cycle).
    fn cycle_into(&mut self, package: &mut DataPackage);
    /// Writes the driver's input registers, as an RTDE input package does.
    fn write_inputs(&mut self, values: &[Value]);
    /// Text the controller sent since the last call (the program's `textmsg`, its errors).
    fn take_messages(&mut self) -> Vec<TextMessage>;
}
