//! The camera stage's logic: frames from a V4L2 webcam or a video file / image folder, each
//! written into the `Mat` it is given (the stage's view over a loaned shared-memory sample,
//! published with a [`ipc_types::FrameHeader`]).
//!
//! - [`source`]: the sources behind one interface, [`source::FrameSource`] (the simulated
//!   workcell, `glide-sim-workcell` in `tools/sim/workcell`, is one more behind it);
//! - [`v4l2`]: `glide-camera --list-devices`, the V4L2 devices and their modes;
//! - [`params`]: `[camera]`, owned and validated here (`[camera.sim]` names the simulated
//!   workcell's scenario and camera pose; the simulator reads it).
//!
//! Logic only: no IPC, no stage runtime (the stage, `glide-camera-stage`, writes the frames
//! into loaned shared memory and publishes them) and no simulator.

pub mod params;
pub mod source;
pub mod v4l2;
