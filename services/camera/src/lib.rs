//! The camera stage: frames from the simulated workcell, a V4L2 webcam, or a video file /
//! image folder, written straight into loaned iceoryx2 shared memory and published with a
//! [`ipc_types::FrameHeader`]. The simulated workcell also publishes its ground truth.
//!
//! - [`scenario`]: scenario files (hand path, marker orientation, occlusions, image effects);
//! - [`render`]: the OpenCV marker renderer with blur and noise;
//! - [`sim`]: the simulated workcell (camera, reference marker, hand marker);
//! - [`source`]: the three sources behind one interface;
//! - [`prerender`]: `glide-camera --render-frames`, the simulated workcell written to images;
//! - [`run`]: the stage loop that wires a source to its services;
//! - [`v4l2`]: `glide-camera --list-devices`, the V4L2 devices and their modes.

pub mod prerender;
pub mod render;
pub mod run;
pub mod scenario;
pub mod sim;
pub mod source;
pub mod v4l2;
