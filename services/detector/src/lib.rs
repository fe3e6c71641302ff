//! The detector stage's logic: finds the wearable's ArUco marker in each frame, estimates its pose,
//! and publishes a [`ipc_types::HandObservation`] for every frame, visible or not.
//!
//! - [`refine`]: edge-line corner refinement (pure Rust, unbiased under blur);
//! - [`ambiguity`]: choosing between the two IPPE pose solutions, with continuity;
//! - [`detect`]: OpenCV detection and `solvePnPGeneric` (IPPE_SQUARE);
//! - [`search`]: where to look: a region around the predicted marker, the whole frame regularly;
//! - [`observe`]: the hand observation in the camera and base frames, its motion checked, the
//!   camera's pose watched through the reference marker;
//! - [`track`]: offline tracking of recordings into JSON lines;
//! - [`params`]: `[detector]`, owned and validated here.
//!
//! Logic only: no IPC, no stage runtime (the stage, `glide-detector-stage`, wires it to its
//! services).

pub mod ambiguity;
pub mod deblur;
pub mod detect;
pub mod observe;
pub mod params;
pub mod refine;
pub mod search;
pub mod track;

pub use params::{CornerRefinement, DetectorConfig};
