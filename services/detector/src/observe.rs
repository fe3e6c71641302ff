//! From a grey frame to a [`HandObservation`]: search where the marker should be (`search`),
//! detect, pick the pose, check its quality and its motion, watch the camera's own pose through
//! the reference marker, and map the hand into the robot base frame through `T_B^C`.

use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use opencv::core::ToInputArray;
use opencv::prelude::MatTraitConst;

use glide_vision::markers::{ArucoDictionary, HandMarkerConfig, ReferenceMarkerConfig};

use crate::params::DetectorConfig;
use glide_vision::CameraIntrinsics;
use glide_vision::pose::{self, Pose};
use ipc_types::{CameraCheck, HandObservation, ObservationStatus, SearchKind};

use crate::ambiguity::OrientationTracker;
use crate::detect::{Area, DetectError, MAX_MARKERS, MarkerDetection, MarkerDetector};
use crate::search::{self, Half, Plan, Region, RegionTracker, SearchParams, centre};

/// Checks in a row that must find the reference marker moved, and moved alike, before the
/// camera counts as moved: a hand passing over the marker shifts its corners differently from
/// check to check, a knocked camera shifts it the same way every time.
const MOVED_AFTER_CHECKS: usize = 3;
/// How far apart the shifts of those checks may be, metres.
const CONSISTENT_SHIFT_M: f64 = 0.003;
/// A previous pose older than this is no reference for a position jump, ns.
const JUMP_WINDOW_NS: u64 = 500_000_000;
/// Position change always allowed between two frames on top of the speed limit, metres (pose
/// noise beyond what the standard deviations say).
const JUMP_NOISE_M: f64 = 0.02;

/// How the frames were searched since the observer started.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SearchCounts {
    /// Searched whole at full resolution (no track).
    pub whole: u64,
    /// Searched in the predicted region only.
    pub region: u64,
    /// The region missed; searched whole next.
    pub whole_after_region: u64,
    /// A region OpenCV refused (searched whole instead).
    pub region_errors: u64,
    /// Of the region frames, those that also swept a half of the frame at half resolution.
    pub sweeps: u64,
    /// Found in the region restored from the predicted motion blur.
    pub restored: u64,
}

/// The camera's pose, watched through the reference marker.
#[derive(Debug, Clone)]
struct CameraWatch {
    id: u32,
    side_m: f64,
    /// Where the calibration puts the reference marker's centre in the camera frame, metres.
    expected_in_cam_m: Vector3<f64>,
    max_shift_m: f64,
    /// The shifts (seen - expected) of the latest checks in a row beyond `max_shift_m`.
    beyond: Vec<Vector3<f64>>,
    state: CameraCheck,
    last_shift_m: f64,
}

impl CameraWatch {
    fn check(&mut self, seen_in_cam_m: Vector3<f64>) {
        let shift = seen_in_cam_m - self.expected_in_cam_m;
        if !shift.iter().all(|v| v.is_finite()) {
            return;
        }
        self.last_shift_m = shift.norm();
        if self.state == CameraCheck::Moved {
            // Held: the calibration no longer holds, whatever a later check sees.
            return;
        }
        if self.last_shift_m <= self.max_shift_m {
            self.beyond.clear();
            self.state = CameraCheck::AsCalibrated;
            return;
        }
        // Beyond: moved once the last checks agree on where the marker now is.
        if self
            .beyond
            .first()
            .is_some_and(|first| (shift - first).norm() > CONSISTENT_SHIFT_M)
        {
            self.beyond.clear();
        }
        self.beyond.push(shift);
        if self.beyond.len() >= MOVED_AFTER_CHECKS {
            self.state = CameraCheck::Moved;
        }
    }
}

/// The last pose that passed the quality checks, for the position jump check.
#[derive(Debug, Clone, Copy)]
struct LastPosition {
    t_ns: u64,
    in_cam_m: Vector3<f64>,
    std_m: [f64; 3],
}

/// The ids and sides (metres) of the markers posed outside the hand's region.
#[derive(Debug, Clone, Copy)]
struct MarkerSides {
    hand: (u32, f64),
    reference: Option<(u32, f64)>,
}

impl MarkerSides {
    /// The side of marker `id`, if it is one of these.
    fn of(self, id: u32) -> Option<f64> {
        [Some(self.hand), self.reference]
            .into_iter()
            .flatten()
            .find(|(i, _)| *i == id)
            .map(|(_, s)| s)
    }
}

/// The smears a restored region is tried with, as shares of the predicted one, in order: the
/// track's velocity is a frame old, and a hand's speed changes by a fifth within a frame of a
/// fast reach.
const RESTORE_SMEAR_SCALES: [f64; 3] = [1.0, 0.8, 1.25];

/// The oldest last sighting a smear is predicted from, ns (two frame periods at 30 Hz): a
/// velocity older than that may be far from the hand's now, and a restoration with the wrong
/// smear puts the marker centimetres off.
const MAX_SMEAR_PREDICTION_NS: u64 = 70_000_000;

/// Tracks the wearable's marker frame by frame.
pub struct HandObserver {
    detector: MarkerDetector,
    tracker: OrientationTracker,
    regions: RegionTracker,
    hand: HandMarkerConfig,
    config: DetectorConfig,
    camera_in_base: Pose,
    camera: Option<CameraWatch>,
    last_position: Option<LastPosition>,
    counts: SearchCounts,
    detections: Vec<MarkerDetection>,
    swept: Vec<MarkerDetection>,
    /// The sweep the last observation planned, run by [`HandObserver::sweep_pending`] once
    /// that observation is out.
    pending_sweep: Option<Half>,
    /// The last sweep saw another marker with the hand's id: the next observation is not
    /// trusted.
    spare_hand_seen: bool,
    /// The camera's exposure, seconds, when known: a fast marker's smear is predicted from it.
    exposure_s: Option<f64>,
    /// The smear predicted for this frame when its restoration found nothing (0: none
    /// predicted, or restored), pixels: a marker found anyway was found blurred.
    unrestored_smear_px: f64,
}

impl HandObserver {
    /// An observer of `hand` through a camera with `intrinsics` at `camera_in_base` (`T_B^C`).
    pub fn new(
        dictionary: ArucoDictionary,
        hand: &HandMarkerConfig,
        config: &DetectorConfig,
        intrinsics: &CameraIntrinsics,
        camera_in_base: Pose,
    ) -> Result<Self, DetectError> {
        let params = SearchParams {
            whole_frame_period: config.whole_frame_period,
            margin_sides: config.search_margin_sides,
            max_hand_speed_m_s: config.max_hand_speed_m_s,
        };
        Ok(Self {
            detector: MarkerDetector::new(dictionary, config.corner_refinement, intrinsics)?,
            tracker: OrientationTracker::new(config),
            regions: RegionTracker::new(params),
            hand: hand.clone(),
            config: config.clone(),
            camera_in_base,
            camera: None,
            last_position: None,
            counts: SearchCounts::default(),
            detections: Vec::with_capacity(MAX_MARKERS),
            swept: Vec::with_capacity(MAX_MARKERS),
            pending_sweep: None,
            spare_hand_seen: false,
            exposure_s: None,
            unrestored_smear_px: 0.0,
        })
    }

    /// Also watch the camera's pose: on every whole-frame search or sweep that sees `reference`, its
    /// centre is compared with where `T_B^C` puts it; `config.max_camera_shift_m` exceeded on
    /// three checks in a row that agree within 3 mm makes every later observation
    /// [`ObservationStatus::CameraMoved`]. A check while the hand's marker is next to or over
    /// the reference marker in the image is skipped (it may hide part of it).
    pub fn with_camera_check(mut self, reference: &ReferenceMarkerConfig) -> Self {
        let expected = self.camera_in_base.inverse() * pose::reference_marker_in_base(reference);
        self.camera = Some(CameraWatch {
            id: reference.id,
            side_m: reference.side_m,
            expected_in_cam_m: expected.translation.vector,
            max_shift_m: self.config.max_camera_shift_m,
            beyond: Vec::with_capacity(MOVED_AFTER_CHECKS),
            state: CameraCheck::NotYetChecked,
            last_shift_m: 0.0,
        });
        self
    }

    /// The camera exposes each frame (each row) for `exposure_s` seconds: a tracked marker whose
    /// image moves further than `[detector] deblur_min_smear_px` in that time is looked for
    /// first in its region restored from that motion blur ([`crate::deblur`]). Ignored unless
    /// finite and positive.
    pub fn with_exposure(mut self, exposure_s: f64) -> Self {
        self.exposure_s = (exposure_s.is_finite() && exposure_s > 0.0).then_some(exposure_s);
        self
    }

    /// How the frames were searched so far.
    pub fn search_counts(&self) -> SearchCounts {
        self.counts
    }

    /// An observation that says the marker is not usable, and why.
    pub fn not_visible(&self, status: ObservationStatus) -> HandObservation {
        let (camera_check, camera_shift_m) = self.camera_state();
        HandObservation {
            status: status as u32,
            marker_id: self.hand.id,
            camera_check: camera_check as u8,
            camera_shift_m,
            ..HandObservation::default()
        }
    }

    /// What the reference marker says of the camera, and its last measured shift, metres.
    fn camera_state(&self) -> (CameraCheck, f64) {
        self.camera
            .as_ref()
            .map_or((CameraCheck::NotYetChecked, 0.0), |c| {
                (c.state, c.last_shift_m)
            })
    }

    /// Observes the hand marker in `gray`, captured at `t_ns` (for continuity and prediction).
    /// The stamp is left for the caller. A sweep this frame's plan holds is left for
    /// [`HandObserver::sweep_pending`], to run once the observation is published: it looks for
    /// other markers, so it need not delay this one; what it finds applies from the next
    /// observation (one frame later).
    pub fn observe(
        &mut self,
        gray: &(impl MatTraitConst + ToInputArray),
        t_ns: u64,
    ) -> Result<HandObservation, DetectError> {
        let (width, height) = (gray.cols().max(0) as u32, gray.rows().max(0) as u32);
        let plan = self
            .regions
            .plan(t_ns, width, height, self.detector.intrinsics().fx);
        // A sweep planned and never run is dropped: the next one is due soon.
        self.pending_sweep = None;
        let (searched_whole, kind) = self.search(gray, plan, t_ns)?;
        if searched_whole {
            self.check_camera();
        }
        let mut observation = self.assess(t_ns);
        if std::mem::take(&mut self.spare_hand_seen) && observation.visible != 0 {
            // The last sweep saw a second marker with the hand's id: which one is the hand is
            // not known. Searched whole next frame, where both are seen (Duplicated again).
            self.regions.lost();
            observation = self.not_visible(ObservationStatus::Duplicated);
        }
        if self
            .camera
            .as_ref()
            .is_some_and(|c| c.state == CameraCheck::Moved)
        {
            // T_B^C is wrong: no hand position from it is trusted.
            observation = HandObservation {
                position_jump: observation.position_jump,
                ..self.not_visible(ObservationStatus::CameraMoved)
            };
        }
        let (camera_check, camera_shift_m) = self.camera_state();
        observation.camera_check = camera_check as u8;
        observation.camera_shift_m = camera_shift_m;
        observation.search = kind as u8;
        if let Plan::Region {
            sweep: Some(half), ..
        } = plan
            && !searched_whole
        {
            self.pending_sweep = Some(half);
        }
        Ok(observation)
    }

    /// Runs the sweep the last [`HandObserver::observe`] planned on the same frame, if any: that
    /// half of the frame at half resolution. Another marker with the hand's id makes the next
    /// observation [`ObservationStatus::Duplicated`]; the reference marker is checked against the
    /// calibration. A sweep OpenCV refuses is counted with the region errors.
    pub fn sweep_pending(&mut self, gray: &(impl MatTraitConst + ToInputArray)) {
        let Some(half) = self.pending_sweep.take() else {
            return;
        };
        let hand_id = self.hand.id;
        let sides = self.sides();
        self.counts.sweeps += 1;
        // The other markers the sweep looks for are not the moving hand's.
        self.detector.assume_smear(0.0);
        if self
            .detector
            .detect(
                gray,
                Area::HalfResolution(half),
                |id| sides.of(id),
                &mut self.swept,
            )
            .is_err()
        {
            self.counts.region_errors += 1;
            return;
        }
        // The tracked marker found again by the sweep is the same marker; any other one joins
        // the frame's detections (a second hand id, the reference marker). (No allocation: the
        // region's detections are at most MAX_MARKERS.)
        let region_found = self.detections.len();
        for d in self.swept.drain(..) {
            let c = centre(&d.corners_px);
            let same = d.id == hand_id
                && self.detections[..region_found].iter().any(|t| {
                    let tc = centre(&t.corners_px);
                    t.id == hand_id && (c.0 - tc.0).hypot(c.1 - tc.1) < t.size_px / 2.0
                });
            if !same && self.detections.len() < MAX_MARKERS {
                self.spare_hand_seen |= d.id == hand_id;
                self.detections.push(d);
            }
        }
        self.check_camera();
    }

    /// The markers a whole-frame search or a sweep poses: the hand's, and the reference marker
    /// when it is watched.
    fn sides(&self) -> MarkerSides {
        MarkerSides {
            hand: (self.hand.id, self.hand.side_m),
            reference: self.camera.as_ref().map(|c| (c.id, c.side_m)),
        }
    }

    /// [`HandObserver::observe`] and then [`HandObserver::sweep_pending`], for offline use where
    /// no one waits for the observation.
    pub fn observe_and_sweep(
        &mut self,
        gray: &(impl MatTraitConst + ToInputArray),
        t_ns: u64,
    ) -> Result<HandObservation, DetectError> {
        let observation = self.observe(gray, t_ns)?;
        self.sweep_pending(gray);
        Ok(observation)
    }

    /// Detects by `plan`: the region (its sweep is left for `sweep_pending`), or the whole frame
    /// when there is no region, the region misses the hand's marker or OpenCV refuses it.
    /// Whether the whole frame was looked at, and how.
    fn search(
        &mut self,
        gray: &(impl MatTraitConst + ToInputArray),
        plan: Plan,
        t_ns: u64,
    ) -> Result<(bool, SearchKind), DetectError> {
        let (hand_id, side_m) = (self.hand.id, self.hand.side_m);
        let sides = self.sides();
        // A smeared marker found as it is (its restoration failed) has corners anywhere along
        // the smear: the detector widens their noise, and the observation's confidence falls.
        let smear_px = self.predicted_smear_px(t_ns);
        let smear_length_px = smear_px.map_or(0.0, |s| s.0.hypot(s.1));
        self.detector.assume_smear(smear_length_px);
        self.unrestored_smear_px = smear_length_px;
        if let Plan::Region { region, .. } = plan {
            if let Some(smear_px) = smear_px
                && self.found_restored(gray, region, smear_px)?
            {
                self.counts.restored += 1;
                self.unrestored_smear_px = 0.0;
                return Ok((false, SearchKind::RestoredRegion));
            }
            match self.detector.detect(
                gray,
                Area::Region(region),
                |id| (id == hand_id).then_some(side_m),
                &mut self.detections,
            ) {
                Ok(()) if self.detections.iter().any(|d| d.id == hand_id) => {
                    self.counts.region += 1;
                    return Ok((false, search::kind(plan, false)));
                }
                Ok(()) => self.counts.whole_after_region += 1,
                Err(_) => {
                    self.counts.region_errors += 1;
                    self.counts.whole_after_region += 1;
                }
            }
        } else {
            self.counts.whole += 1;
        }
        self.detector
            .detect(gray, Area::Whole, |id| sides.of(id), &mut self.detections)?;
        Ok((
            true,
            search::kind(plan, matches!(plan, Plan::Region { .. })),
        ))
    }

    /// The smear (pixels over the exposure) the track predicts for a frame captured at `t_ns`:
    /// its image velocity half way through the exposure × the exposure, when the exposure is
    /// known, the last sighting at most [`MAX_SMEAR_PREDICTION_NS`] old, and the smear at
    /// least `deblur_min_smear_px`.
    fn predicted_smear_px(&self, t_ns: u64) -> Option<(f64, f64)> {
        let exposure_s = self.exposure_s?;
        let last_ns = self.regions.last_seen_ns()?;
        if t_ns < last_ns || t_ns - last_ns > MAX_SMEAR_PREDICTION_NS {
            return None;
        }
        // The velocity when the frame's rows are half exposed (the first row starts at t_ns).
        let mid_exposure_ns = t_ns + (exposure_s * 0.5e9) as u64;
        let velocity = self.regions.image_velocity_at_px_s(mid_exposure_ns)?;
        let smear_px = (velocity.0 * exposure_s, velocity.1 * exposure_s);
        let length = smear_px.0.hypot(smear_px.1);
        (length.is_finite() && length >= self.config.deblur_min_smear_px).then_some(smear_px)
    }

    /// Looks for the hand's marker in `region` restored from the motion blur its track predicts
    /// (`smear_px`, from [`HandObserver::predicted_smear_px`]): that smear, then shorter and
    /// longer ones ([`RESTORE_SMEAR_SCALES`]: the hand may be braking or speeding up), until
    /// one finds it. An OpenCV failure counts as not found.
    fn found_restored(
        &mut self,
        gray: &(impl MatTraitConst + ToInputArray),
        region: Region,
        smear_px: (f64, f64),
    ) -> Result<bool, DetectError> {
        let (hand_id, side_m) = (self.hand.id, self.hand.side_m);
        for scale in RESTORE_SMEAR_SCALES {
            let area = Area::Restored {
                region,
                smear_px: (scale * smear_px.0, scale * smear_px.1),
                nsr: self.config.deblur_noise_to_signal,
            };
            let found = self.detector.detect(
                gray,
                area,
                |id| (id == hand_id).then_some(side_m),
                &mut self.detections,
            );
            match found {
                Ok(()) if self.detections.iter().any(|d| d.id == hand_id) => return Ok(true),
                Ok(()) => {}
                Err(_) => self.counts.region_errors += 1,
            }
        }
        self.detections.clear();
        Ok(false)
    }

    /// The reference marker's check, on this frame's detections (a whole-frame search or sweep).
    fn check_camera(&mut self) {
        let Some(camera) = self.camera.as_mut() else {
            return;
        };
        let mut with_id = self.detections.iter().filter(|d| d.id == camera.id);
        let (Some(reference), None) = (with_id.next(), with_id.next()) else {
            return;
        };
        // The candidates' positions nearly agree (IPPE's two solutions mirror the orientation);
        // a pose too poor to trust is no check.
        let Some(best) = reference
            .candidates()
            .iter()
            .filter(|c| c.error_px <= self.config.max_reprojection_error_px)
            .min_by(|a, b| a.error_px.total_cmp(&b.error_px))
        else {
            return;
        };
        if reference.size_px < self.config.min_marker_size_px {
            return;
        }
        // The hand over or beside the reference marker may cover part of it: no check.
        let near = |d: &MarkerDetection| {
            let (a, b) = (centre(&d.corners_px), centre(&reference.corners_px));
            (a.0 - b.0).abs() < d.size_px + reference.size_px
                && (a.1 - b.1).abs() < d.size_px + reference.size_px
        };
        if self
            .detections
            .iter()
            .any(|d| d.id == self.hand.id && near(d))
        {
            return;
        }
        camera.check(best.translation);
    }

    /// The hand's observation from this frame's detections; the search track follows it.
    fn assess(&mut self, t_ns: u64) -> HandObservation {
        let observation = self.hand_observation(t_ns);
        if observation.visible != 0 {
            let corners = self
                .detections
                .iter()
                .find(|d| d.id == self.hand.id)
                .map(|d| d.corners_px);
            if let Some(corners) = corners {
                self.regions
                    .seen(t_ns, &corners, observation.marker_in_cam_m[2]);
            }
        } else if observation.status != ObservationStatus::NotDetected as u32 {
            // A pose rejected, a duplicate, a moved camera: the track is not trusted.
            self.regions.lost();
        }
        // Merely not found (a blur too strong, a hand passing behind something), the track
        // coasts on its last sightings: the next frame is still searched (and restored) where
        // the marker should be, within the tracker's prediction limit, and whole when that
        // misses.
        observation
    }

    fn hand_observation(&mut self, t_ns: u64) -> HandObservation {
        let hand_id = self.hand.id;
        let mut with_hand_id = self.detections.iter().filter(|d| d.id == hand_id);
        let Some(detection) = with_hand_id.next().copied() else {
            return self.not_visible(ObservationStatus::NotDetected);
        };
        if with_hand_id.next().is_some() {
            // Taking the first would follow whichever OpenCV happened to list first.
            return self.not_visible(ObservationStatus::Duplicated);
        }
        if detection.size_px < self.config.min_marker_size_px || detection.candidate_count == 0 {
            return self.not_visible(ObservationStatus::PoseRejected);
        }
        let Some(selection) = self
            .tracker
            .select(detection.candidates(), t_ns, detection.size_px)
        else {
            return self.not_visible(ObservationStatus::PoseRejected);
        };
        if selection.error_px > self.config.max_reprojection_error_px {
            return self.not_visible(ObservationStatus::PoseRejected);
        }
        let chosen = detection.candidates[selection.chosen];
        if self.position_jumped(t_ns, &chosen.translation, chosen.position_std_m) {
            return HandObservation {
                position_jump: 1,
                ..self.not_visible(ObservationStatus::PoseRejected)
            };
        }
        let marker_in_cam =
            Isometry3::from_parts(Translation3::from(chosen.translation), chosen.rotation);
        let marker_in_base = self.camera_in_base * marker_in_cam;
        let hand_in_base = marker_in_base * Point3::from(self.hand.hand_offset_marker_m);
        let (inclination_x_rad, inclination_y_rad) = pose::inclinations(&chosen.rotation);
        HandObservation {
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
            confidence: selection.confidence * self.blur_trust(),
            position_std_cam_m: chosen.position_std_m,
            ..HandObservation::default()
        }
    }

    /// How far a marker found blurred is trusted, from 0 to 1: 1 unless a smear of at least
    /// `deblur_min_smear_px` was predicted and its restoration failed; then
    /// `(deblur_min_smear_px / smear)²` (a quarter at twice the least smear, under the
    /// supervisor's default `min_confidence` of 0.1 beyond about three times it), since OpenCV's
    /// contour of a smeared marker has its corners anywhere along the smear.
    fn blur_trust(&self) -> f64 {
        if self.unrestored_smear_px > 0.0 {
            (self.config.deblur_min_smear_px / self.unrestored_smear_px)
                .min(1.0)
                .powi(2)
        } else {
            1.0
        }
    }

    /// True when the marker is further from the previous frame's pose than a hand at
    /// `max_hand_speed_m_s` gets in the time between, plus three standard deviations of both
    /// poses and [`JUMP_NOISE_M`]. Either way this pose becomes the next reference, so a marker
    /// that really is elsewhere now (after an occlusion, say) is trusted from the next frame.
    fn position_jumped(&mut self, t_ns: u64, in_cam_m: &Vector3<f64>, std_m: [f64; 3]) -> bool {
        let previous = self.last_position.replace(LastPosition {
            t_ns,
            in_cam_m: *in_cam_m,
            std_m,
        });
        let Some(p) = previous.filter(|p| t_ns >= p.t_ns && t_ns - p.t_ns <= JUMP_WINDOW_NS) else {
            return false;
        };
        let dt_s = (t_ns - p.t_ns) as f64 * 1e-9;
        let spread = |s: [f64; 3]| (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt();
        let allowed = self.config.max_hand_speed_m_s * dt_s
            + 3.0 * (spread(std_m) + spread(p.std_m))
            + JUMP_NOISE_M;
        (in_cam_m - p.in_cam_m).norm() > allowed
    }
}
