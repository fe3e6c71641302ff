//! From a grey frame to a [`HandObservation`]: detect, pick the pose, check its quality, and
//! map the hand into the robot base frame through `T_B^C`.

use nalgebra::{Isometry3, Point3, Translation3};
use opencv::core::ToInputArray;
use opencv::prelude::MatTraitConst;

use glide_runtime::config::{DetectorConfig, HandMarkerConfig};
use glide_vision::pose::{self, Pose};
use glide_vision::CameraIntrinsics;
use ipc_types::{HandObservation, ObservationStatus};

use crate::ambiguity::OrientationTracker;
use crate::detect::{DetectError, MarkerDetection, MarkerDetector, MAX_MARKERS};

/// Tracks the wearable's marker frame by frame.
pub struct HandObserver {
    detector: MarkerDetector,
    tracker: OrientationTracker,
    hand: HandMarkerConfig,
    config: DetectorConfig,
    camera_in_base: Pose,
    detections: Vec<MarkerDetection>,
}

impl HandObserver {
    /// An observer of `hand` through a camera with `intrinsics` at `camera_in_base` (`T_B^C`).
    pub fn new(
        dictionary: glide_runtime::config::ArucoDictionary,
        hand: &HandMarkerConfig,
        config: &DetectorConfig,
        intrinsics: &CameraIntrinsics,
        camera_in_base: Pose,
    ) -> Result<Self, DetectError> {
        Ok(Self {
            detector: MarkerDetector::new(dictionary, config.corner_refinement, intrinsics)?,
            tracker: OrientationTracker::new(config),
            hand: hand.clone(),
            config: config.clone(),
            camera_in_base,
            detections: Vec::with_capacity(MAX_MARKERS),
        })
    }

    /// An observation that says the marker is not usable, and why.
    pub fn not_visible(&self, status: ObservationStatus) -> HandObservation {
        HandObservation { status: status as u32, marker_id: self.hand.id, ..HandObservation::default() }
    }

    /// Observes the hand marker in `gray`, captured at `t_ns` (for continuity). The stamp is
    /// left for the caller.
    pub fn observe(&mut self, gray: &(impl MatTraitConst + ToInputArray), t_ns: u64) -> Result<HandObservation, DetectError> {
        let hand_id = self.hand.id;
        let side_m = self.hand.side_m;
        self.detector.detect(gray, |id| (id == hand_id).then_some(side_m), &mut self.detections)?;
        let mut with_hand_id = self.detections.iter().filter(|d| d.id == hand_id);
        let Some(detection) = with_hand_id.next().copied() else {
            return Ok(self.not_visible(ObservationStatus::NotDetected));
        };
        if with_hand_id.next().is_some() {
            // Taking the first would follow whichever OpenCV happened to list first.
            return Ok(self.not_visible(ObservationStatus::Duplicated));
        }
        if detection.size_px < self.config.min_marker_size_px || detection.candidate_count == 0 {
            return Ok(self.not_visible(ObservationStatus::PoseRejected));
        }
        let Some(selection) = self.tracker.select(detection.candidates(), t_ns, detection.size_px) else {
            return Ok(self.not_visible(ObservationStatus::PoseRejected));
        };
        if selection.error_px > self.config.max_reprojection_error_px {
            return Ok(self.not_visible(ObservationStatus::PoseRejected));
        }
        let chosen = detection.candidates[selection.chosen];
        let marker_in_cam = Isometry3::from_parts(Translation3::from(chosen.translation), chosen.rotation);
        let marker_in_base = self.camera_in_base * marker_in_cam;
        let hand_in_base = marker_in_base * Point3::from(self.hand.hand_offset_marker_m);
        let (inclination_x_rad, inclination_y_rad) = pose::inclinations(&chosen.rotation);
        Ok(HandObservation {
            status: ObservationStatus::Visible as u32,
            marker_id: hand_id,
            visible: 1,
            ambiguous: u8::from(selection.ambiguous),
            orientation_jump: u8::from(selection.jump),
            marker_in_cam_m: pose::position(&marker_in_cam),
            marker_rotation_cam: pose::rodrigues(&chosen.rotation),
            hand_in_base_m: hand_in_base.coords.into(),
            marker_rotation_base: pose::rodrigues(&marker_in_base.rotation),
            inclination_x_rad,
            inclination_y_rad,
            reprojection_error_px: selection.error_px,
            alternate_reprojection_error_px: selection.alternate_error_px,
            ambiguity_ratio: selection.ratio,
            marker_size_px: detection.size_px,
            confidence: selection.confidence,
            ..HandObservation::default()
        })
    }
}
