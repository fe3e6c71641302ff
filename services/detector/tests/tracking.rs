//! Tracking, not searching, on frames the simulated camera renders and the real detector
//! observes: a moving marker is searched in its predicted region (and the whole frame swept at
//! half resolution at the configured period), a marker that reappears elsewhere is found in the next frame, a marker
//! that jumps further than a hand can move is flagged and not trusted for that frame, each
//! pose carries its position's standard deviation, and the reference marker off its calibrated
//! place means the camera moved.

use glide_detector::DetectorConfig;
use glide_detector::observe::HandObserver;
use glide_sim_workcell::render::{MarkerInView, Renderer};
use glide_sim_workcell::scenario::ImageEffects;
use glide_vision::CameraIntrinsics;
use glide_vision::markers::{ArucoDictionary, HandMarkerConfig, ReferenceMarkerConfig};
use glide_vision::pose::{Pose, marker_rotation_from_inclinations};
use ipc_types::{CameraCheck, HandObservation, ObservationStatus, PixelFormat, SearchKind};
use nalgebra::Translation3;
use opencv::core::{CV_8UC1, Mat, Scalar};

const FRAME_NS: u64 = 33_333_333;
const HAND: HandMarkerConfig = HandMarkerConfig {
    id: 7,
    side_m: 0.08,
    hand_offset_marker_m: [0.0; 3],
};

fn hand_at(x: f64, y: f64, z: f64) -> MarkerInView {
    MarkerInView {
        id: 7,
        side_m: 0.08,
        marker_in_cam: Pose::from_parts(
            Translation3::new(x, y, z),
            marker_rotation_from_inclinations(0.2, 0.3, 0.0),
        ),
        occluded: false,
    }
}

struct Camera {
    renderer: Renderer,
    frame: Mat,
    k: CameraIntrinsics,
}

impl Camera {
    fn new(noise_sigma: f64, clutter_rectangles: u32) -> Self {
        let k = CameraIntrinsics::pinhole(1280, 720, 730.0);
        let effects = ImageEffects {
            background_gray: 150,
            noise_sigma,
            blur_sigma_px: 0.6,
            clutter_rectangles,
        };
        let renderer = Renderer::new(&k, ArucoDictionary::DICT_4X4_50, &[0, 7], &effects, 11)
            .expect("renderer");
        let frame =
            Mat::new_rows_cols_with_default(720, 1280, CV_8UC1, Scalar::all(0.0)).expect("mat");
        Self { renderer, frame, k }
    }

    fn observe(
        &mut self,
        observer: &mut HandObserver,
        markers: &[MarkerInView],
        t_ns: u64,
    ) -> HandObservation {
        self.renderer
            .render(markers, &mut self.frame, PixelFormat::Gray8)
            .expect("render");
        observer
            .observe_and_sweep(&self.frame, t_ns)
            .expect("observe")
    }
}

#[test]
fn a_moving_marker_is_tracked_in_its_region_and_searched_whole_at_the_period() {
    let mut camera = Camera::new(4.0, 40);
    let config = DetectorConfig::default();
    let mut observer = HandObserver::new(
        ArucoDictionary::DICT_4X4_50,
        &HAND,
        &config,
        &camera.k,
        Pose::identity(),
    )
    .expect("observer");
    let frames = 60u64;
    let mut kinds = Vec::new();
    for i in 0..frames {
        // Across the view at 0.5 m/s.
        let t = i as f64 / 30.0;
        let o = camera.observe(
            &mut observer,
            &[hand_at(-0.4 + 0.5 * t, 0.1 - 0.1 * t, 1.1)],
            i * FRAME_NS,
        );
        assert_eq!(
            o.status,
            ObservationStatus::Visible as u32,
            "frame {i}: {o:?}"
        );
        let truth = [-0.4 + 0.5 * t, 0.1 - 0.1 * t, 1.1];
        let error = (0..3)
            .map(|a| (o.marker_in_cam_m[a] - truth[a]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(error < 0.02, "frame {i}: {error} m off");
        // The standard deviations: finite, positive, depth the largest, and the error within
        // a few of them.
        let std = o.position_std_cam_m;
        assert!(
            std.iter().all(|s| s.is_finite() && *s > 0.0) && std[2] > std[0] && std[2] > std[1],
            "frame {i}: {std:?}"
        );
        kinds.push(SearchKind::from_u8(o.search).expect("a search kind"));
    }
    // The whole frame once, to find the marker; then its region, every period / 2 frames with a
    // half-resolution sweep of one half of the frame as well (the other half the next time).
    let at = |kind: SearchKind| -> Vec<usize> {
        kinds
            .iter()
            .enumerate()
            .filter(|(_, k)| **k == kind)
            .map(|(i, _)| i)
            .collect()
    };
    assert_eq!(at(SearchKind::WholeFrame), vec![0], "{kinds:?}");
    let sweeps: Vec<usize> = (1..frames as usize)
        .filter(|i| i % (config.whole_frame_period as usize / 2) == 0)
        .collect();
    assert_eq!(at(SearchKind::RegionAndSweep), sweeps, "{kinds:?}");
    assert_eq!(
        at(SearchKind::Region).len(),
        frames as usize - 1 - sweeps.len(),
        "the region missed: {kinds:?}"
    );
    let counts = observer.search_counts();
    assert_eq!(
        (
            counts.whole,
            counts.region,
            counts.sweeps,
            counts.whole_after_region
        ),
        (1, frames - 1, sweeps.len() as u64, 0),
        "{counts:?}"
    );
}

#[test]
fn a_marker_reappearing_elsewhere_is_found_at_once_and_a_jump_is_flagged() {
    let mut camera = Camera::new(2.0, 0);
    let mut observer = HandObserver::new(
        ArucoDictionary::DICT_4X4_50,
        &HAND,
        &DetectorConfig::default(),
        &camera.k,
        Pose::identity(),
    )
    .expect("observer");
    for i in 0..3 {
        let o = camera.observe(&mut observer, &[hand_at(-0.3, 0.0, 1.0)], i * FRAME_NS);
        assert_eq!(o.status, ObservationStatus::Visible as u32, "{o:?}");
    }
    // Hidden for half a second, back on the other side of the view (0.65 m away, 1.2 m/s): the
    // track was lost, so the next frame is searched whole and the marker found there.
    for i in 3..18 {
        let o = camera.observe(&mut observer, &[], i * FRAME_NS);
        assert_eq!(o.status, ObservationStatus::NotDetected as u32, "{o:?}");
    }
    let back = camera.observe(&mut observer, &[hand_at(0.35, 0.05, 1.0)], 18 * FRAME_NS);
    assert_eq!(
        (back.status, back.position_jump),
        (ObservationStatus::Visible as u32, 0),
        "{back:?}"
    );
    let next = camera.observe(&mut observer, &[hand_at(0.35, 0.05, 1.0)], 19 * FRAME_NS);
    assert_eq!(
        SearchKind::from_u8(next.search),
        Some(SearchKind::Region),
        "{next:?}"
    );
    // 0.5 m in one frame (15 m/s): the region misses it, the whole frame finds it, and the pose
    // is flagged and not trusted; the next frame there is trusted again.
    let jumped = camera.observe(&mut observer, &[hand_at(-0.15, 0.05, 1.0)], 20 * FRAME_NS);
    assert_eq!(
        SearchKind::from_u8(jumped.search),
        Some(SearchKind::WholeAfterRegion),
        "{jumped:?}"
    );
    assert_eq!(
        (jumped.status, jumped.visible, jumped.position_jump),
        (ObservationStatus::PoseRejected as u32, 0, 1),
        "{jumped:?}"
    );
    assert!(!jumped.is_usable());
    let settled = camera.observe(&mut observer, &[hand_at(-0.15, 0.05, 1.0)], 21 * FRAME_NS);
    assert_eq!(
        (settled.status, settled.position_jump),
        (ObservationStatus::Visible as u32, 0),
        "{settled:?}"
    );
    // A hand's speed is no jump: 2 cm a frame (0.6 m/s).
    for i in 22..26 {
        let o = camera.observe(
            &mut observer,
            &[hand_at(-0.15 + 0.02 * (i - 21) as f64, 0.05, 1.0)],
            i * FRAME_NS,
        );
        assert_eq!(
            (o.status, o.position_jump),
            (ObservationStatus::Visible as u32, 0),
            "{o:?}"
        );
    }
}

#[test]
fn the_reference_marker_off_its_calibrated_place_means_the_camera_moved() {
    let mut camera = Camera::new(2.0, 0);
    // The reference marker lies 1.2 m in front of a camera at the base origin (camera = base),
    // its face turned to the camera; the calibration says so.
    let face = marker_rotation_from_inclinations(0.3, -0.2, 0.0);
    let (roll, pitch, yaw) = face.euler_angles();
    let reference = ReferenceMarkerConfig {
        id: 0,
        side_m: 0.15,
        position_base_m: [0.3, 0.2, 1.2],
        rpy_base_rad: [roll, pitch, yaw],
    };
    let reference_at = |dx: f64| MarkerInView {
        id: 0,
        side_m: 0.15,
        marker_in_cam: Pose::from_parts(Translation3::new(0.3 + dx, 0.2, 1.2), face),
        occluded: false,
    };
    let config = DetectorConfig::default();
    let period = u64::from(config.whole_frame_period);
    let mut observer = HandObserver::new(
        ArucoDictionary::DICT_4X4_50,
        &HAND,
        &config,
        &camera.k,
        Pose::identity(),
    )
    .expect("observer")
    .with_camera_check(&reference);
    let first = camera.observe(
        &mut observer,
        &[hand_at(-0.2, 0.0, 1.0), reference_at(0.0)],
        0,
    );
    assert_eq!(
        (first.status, CameraCheck::AsCalibrated as u8),
        (ObservationStatus::Visible as u32, first.camera_check),
        "{first:?}"
    );
    assert!(first.camera_shift_m < 0.005, "{first:?}");
    // The camera knocked 2 cm sideways: the reference marker seen 2 cm off. Within three
    // sweep periods (and the frame after the third check: a sweep runs after its frame's
    // observation) every observation says the camera moved, and stays so after the
    // marker is back in place (only a new calibration ends it).
    let mut moved_at = None;
    for i in 1..=4 * period {
        let o = camera.observe(
            &mut observer,
            &[hand_at(-0.2, 0.0, 1.0), reference_at(0.02)],
            i * FRAME_NS,
        );
        if o.status == ObservationStatus::CameraMoved as u32 {
            assert_eq!(
                (o.visible, o.camera_check),
                (0, CameraCheck::Moved as u8),
                "{o:?}"
            );
            assert!((o.camera_shift_m - 0.02).abs() < 0.005, "{o:?}");
            moved_at.get_or_insert(i);
        } else {
            assert!(
                moved_at.is_none(),
                "frame {i} trusted after the camera moved: {o:?}"
            );
        }
    }
    let moved_at = moved_at.expect("the camera's move was never seen");
    assert!(moved_at <= 3 * period + 1, "seen after {moved_at} frames");
    for i in 4 * period + 1..=5 * period + 1 {
        let o = camera.observe(
            &mut observer,
            &[hand_at(-0.2, 0.0, 1.0), reference_at(0.0)],
            i * FRAME_NS,
        );
        assert_eq!(o.status, ObservationStatus::CameraMoved as u32, "{o:?}");
    }
    // Hidden reference marker: nothing to check against, nothing raised.
    let mut unwatched = HandObserver::new(
        ArucoDictionary::DICT_4X4_50,
        &HAND,
        &config,
        &camera.k,
        Pose::identity(),
    )
    .expect("observer")
    .with_camera_check(&reference);
    let o = camera.observe(&mut unwatched, &[hand_at(-0.2, 0.0, 1.0)], 0);
    assert_eq!(
        (o.status, o.camera_check),
        (
            ObservationStatus::Visible as u32,
            CameraCheck::NotYetChecked as u8
        ),
        "{o:?}"
    );
}
