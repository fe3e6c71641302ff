//! Vision pieces shared by the camera stage, the detector stage and the calibration tool:
//!
//! - [`intrinsics`]: camera intrinsics from OpenCV calibration YAML or ROS `camera_info` YAML;
//! - [`pose`]: rigid transforms, the extrinsic calibration of the paper's eq. (1), marker
//!   inclinations;
//! - [`extrinsics`]: the `T_B^C` file `glide-calibrate` writes and the detector reads;
//! - [`frames`]: reading a video file or a folder of images frame by frame;
//! - [`markers`]: `[markers]` and `[calibration]`: the ArUco dictionary, the hand and reference
//!   markers, where the extrinsics are kept (owned and validated here);
//! - [`mats`]: OpenCV `Mat` views over shared-memory pixels, and the ArUco dictionaries.

pub mod extrinsics;
pub mod frames;
pub mod intrinsics;
pub mod markers;
pub mod mats;
pub mod pose;

pub use extrinsics::{Extrinsics, ExtrinsicsError};
pub use intrinsics::{CameraIntrinsics, IntrinsicsError};
pub use pose::Pose;
