//! The camera stage's logic: frames from the simulated workcell, a V4L2 webcam, or a video file /
//! image folder, each written into the `Mat` it is given (the stage's view over a loaned
//! shared-memory sample, published with a [`ipc_types::FrameHeader`]). The simulated workcell
//! also says its ground truth.
//!
//! - [`scenario`]: scenario files (hand path, marker orientation, occlusions, image effects);
//! - [`render`]: the OpenCV marker renderer with blur and noise;
//! - [`sim`]: the simulated workcell (camera, reference marker, hand marker);
//! - [`source`]: the three sources behind one interface;
//! - [`prerender`]: `glide-camera --render-frames`, the simulated workcell written to images;
//! - [`v4l2`]: `glide-camera --list-devices`, the V4L2 devices and their modes;
//! - [`params`]: `[camera]`, owned and validated here.
//!
//! Logic only: no IPC, no stage runtime (the stage, `glide-camera-stage`, writes the frames
//! into loaned shared memory and publishes them).

pub mod params;
pub mod prerender;
pub mod render;
pub mod scenario;
pub mod sim;
pub mod source;
pub mod v4l2;
