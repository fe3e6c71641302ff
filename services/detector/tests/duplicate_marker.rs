//! Two markers with the hand's id in one frame (a spare marker on the table, a printout): the
//! detector cannot tell which is the hand and trusts neither (`ObservationStatus::Duplicated`,
//! not visible, so the supervisor holds FDCM as for a lost marker). While the hand is tracked
//! only its region is searched, so a spare that appears elsewhere is seen by the sweep of its
//! part of the frame and flagged from the next frame: within `detector.whole_frame_period` + 1
//! frames. Frames rendered by the
//! simulated camera, observed by the real detector.

use glide_detector::DetectorConfig;
use glide_detector::observe::HandObserver;
use glide_sim_workcell::render::{MarkerInView, Renderer};
use glide_sim_workcell::scenario::ImageEffects;
use glide_vision::CameraIntrinsics;
use glide_vision::markers::{ArucoDictionary, HandMarkerConfig};
use glide_vision::pose::{Pose, marker_rotation_from_inclinations};
use ipc_types::{ObservationStatus, PixelFormat};
use nalgebra::Translation3;
use opencv::core::{CV_8UC1, Mat, Scalar};

#[test]
fn a_second_marker_with_the_hands_id_means_no_trusted_hand() {
    let k = CameraIntrinsics::pinhole(1280, 720, 730.0);
    let hand = HandMarkerConfig {
        id: 7,
        side_m: 0.08,
        hand_offset_marker_m: [0.0; 3],
    };
    let effects = ImageEffects {
        background_gray: 150,
        noise_sigma: 0.0,
        blur_sigma_px: 0.0,
        clutter_rectangles: 0,
    };
    let mut renderer =
        Renderer::new(&k, ArucoDictionary::DICT_4X4_50, &[7], &effects, 5).expect("renderer");
    let mut observer = HandObserver::new(
        ArucoDictionary::DICT_4X4_50,
        &hand,
        &DetectorConfig::default(),
        &k,
        Pose::identity(),
    )
    .expect("observer");
    let mut frame =
        Mat::new_rows_cols_with_default(720, 1280, CV_8UC1, Scalar::all(0.0)).expect("mat");
    let at = |x: f64| MarkerInView {
        id: 7,
        side_m: 0.08,
        marker_in_cam: Pose::from_parts(
            Translation3::new(x, 0.0, 1.0),
            marker_rotation_from_inclinations(0.1, 0.2, 0.0),
        ),
        occluded: false,
    };

    renderer
        .render(&[at(-0.2)], &mut frame, PixelFormat::Gray8)
        .expect("render");
    let one = observer.observe_and_sweep(&frame, 0).expect("observe");
    assert_eq!(
        (one.status, one.visible),
        (ObservationStatus::Visible as u32, 1),
        "{one:?}"
    );

    // The spare appears: seen by a sweep within the whole-frame period and flagged from the
    // next frame (the sweep runs after its frame's observation), and from then on neither
    // marker is trusted while both are there.
    let period = DetectorConfig::default().whole_frame_period as u64;
    renderer
        .render(&[at(-0.2), at(0.25)], &mut frame, PixelFormat::Gray8)
        .expect("render");
    let mut statuses = Vec::new();
    for k in 1..=period + 3 {
        let o = observer
            .observe_and_sweep(&frame, k * 33_333_333)
            .expect("observe");
        if o.status == ObservationStatus::Duplicated as u32 {
            assert_eq!(o.visible, 0, "{o:?}");
            assert!(!o.is_usable());
        }
        statuses.push(o.status);
    }
    let first = statuses
        .iter()
        .position(|s| *s == ObservationStatus::Duplicated as u32)
        .unwrap_or_else(|| panic!("never duplicated: {statuses:?}"));
    assert!(
        first <= period as usize,
        "flagged after {} frames, more than the period + 1: {statuses:?}",
        first + 1
    );
    assert!(
        statuses[first..]
            .iter()
            .all(|s| *s == ObservationStatus::Duplicated as u32),
        "{statuses:?}"
    );

    // The spare taken away: the hand is tracked again.
    renderer
        .render(&[at(-0.2)], &mut frame, PixelFormat::Gray8)
        .expect("render");
    let back = observer
        .observe_and_sweep(&frame, (period + 4) * 33_333_333)
        .expect("observe");
    assert_eq!(back.status, ObservationStatus::Visible as u32, "{back:?}");
}
