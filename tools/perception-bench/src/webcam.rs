//! `perception-bench webcam`: tracking on the realistic simulated webcam (issue 27), by the
//! hand's speed.
//!
//! An 8 cm marker moves like a hand ([`HandMotion`]: minimum-jerk reaches between random points
//! of the field of view, 0.6–1.2 m from the camera, at random peak speeds up to 1.6 m/s, its face
//! turning within 30° of facing the camera), in clutter (40 rectangles, noise σ 4, blur 0.6).
//! Each frame is drawn by the simulated workcell's webcam model (rolling shutter, motion blur
//! from sub-exposure instants, the lens of `config/camera-sim-720p-c930e.yaml`, gain noise) and,
//! for comparison, by the ideal sharp pinhole renderer at the same truth pose. The truth of a
//! webcam frame is the marker's pose at the instant the renderer documents for it
//! ([`glide_sim_workcell::webcam::DrawnMarker::truth_s`]: the middle of the exposure of the row
//! the marker's centre is on); the frame's speed band is the marker's true speed then. Both the
//! pipeline's observer (given the distorted intrinsics, so its undistortion runs) and OpenCV's
//! plain loop (`detectMarkers` + `solvePnP` IPPE_SQUARE with the distortion coefficients) run
//! on every frame.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use nalgebra::{Translation3, UnitQuaternion, Vector3};
use opencv::core::{CV_8UC1, Mat, Point2d, Point2f, Point3d, Scalar, Vector};
use opencv::prelude::*;
use opencv::{aruco, calib3d};

use glide_camera::params::WebcamConfig;
use glide_detector::DetectorConfig;
use glide_detector::observe::HandObserver;
use glide_runtime::Fatal;
use glide_safety_campaign::sensor;
use glide_sim_workcell::render::{MarkerInView, MarkerTrack, Renderer};
use glide_sim_workcell::scenario::ImageEffects;
use glide_sim_workcell::webcam::{PoseTrack, WebcamModel};
use glide_vision::markers::{ArucoDictionary, HandMarkerConfig};
use glide_vision::pose::facing_camera;
use glide_vision::{CameraIntrinsics, Pose};
use ipc_types::{HandObservation, PixelFormat};

/// The hand-speed bands reported, m/s: `[lo, hi)`, the last one closed.
pub const BANDS: [(f64, f64); 3] = [(0.0, 0.5), (0.5, 1.0), (1.0, 1.6)];

/// The band index of a true speed (m/s), or `None` beyond the last band.
pub fn band_of(speed_m_s: f64) -> Option<usize> {
    let last = BANDS.len() - 1;
    BANDS.iter().enumerate().position(|(i, (lo, hi))| {
        speed_m_s >= *lo && (speed_m_s < *hi || (i == last && speed_m_s <= *hi))
    })
}

/// Fastest peak speed of a reach, m/s.
pub const MAX_PEAK_SPEED_M_S: f64 = 1.6;
/// The marker's distance from the camera, metres.
const Z_RANGE_M: (f64, f64) = (0.6, 1.2);
/// Half the field of view the waypoints are drawn from, as normalized undistorted `x/z`, `y/z`:
/// the 8 cm marker stays inside the 1280×720 image (f = 730 px) with a margin for the lens,
/// the tilt and the rolling shutter's shift.
const VIEW_HALF: (f64, f64) = (0.6, 0.32);
/// Most angle between the marker's normal and its line of sight, and most roll, radians.
const MAX_TILT_RAD: f64 = 30.0 * std::f64::consts::PI / 180.0;
/// Shortest and longest reach, metres (a hand's reaches at a workbench).
const REACH_M: (f64, f64) = (0.2, 0.6);
/// Longest pause between reaches, seconds.
const MAX_HOLD_S: f64 = 0.25;
/// Peak speed of minimum-jerk motion over its mean speed: `s'(1/2) = 30/16`.
pub const MIN_JERK_PEAK_OVER_MEAN: f64 = 1.875;

/// SplitMix64: a small seeded generator (the bench must not depend on a random crate).
pub struct Rng(u64);

impl Rng {
    /// A generator from `seed`.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in `[lo, hi)`.
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        let unit = (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
        lo + (hi - lo) * unit
    }
}

/// Minimum-jerk profile at `τ ∈ [0, 1]`: the fraction of the way `s` and `ds/dτ`.
pub fn min_jerk(tau: f64) -> (f64, f64) {
    let t = tau.clamp(0.0, 1.0);
    let t2 = t * t;
    (
        t2 * t * (10.0 - 15.0 * t + 6.0 * t2),
        30.0 * t2 * (1.0 - 2.0 * t + t2),
    )
}

/// A point the hand passes: where the marker is and how it is turned.
#[derive(Debug, Clone, Copy)]
struct Waypoint {
    /// The marker's centre in the camera frame, metres.
    p: Vector3<f64>,
    /// Its tilt from facing the camera along its line of sight: a rotation vector in the
    /// camera's xy plane, radians (norm ≤ [`MAX_TILT_RAD`]).
    tilt: [f64; 2],
    /// Roll about its own normal, radians.
    roll: f64,
}

impl Waypoint {
    fn random(rng: &mut Rng) -> Self {
        let z = rng.uniform(Z_RANGE_M.0, Z_RANGE_M.1);
        let x = z * rng.uniform(-VIEW_HALF.0, VIEW_HALF.0);
        let y = z * rng.uniform(-VIEW_HALF.1, VIEW_HALF.1);
        let theta = rng.uniform(0.0, MAX_TILT_RAD);
        let phi = rng.uniform(0.0, std::f64::consts::TAU);
        Self {
            p: Vector3::new(x, y, z),
            tilt: [theta * phi.cos(), theta * phi.sin()],
            roll: rng.uniform(-MAX_TILT_RAD, MAX_TILT_RAD),
        }
    }
}

/// One reach from `from` to `to` over `move_s`, then a pause at `to` until the next one.
#[derive(Debug, Clone, Copy)]
struct Reach {
    t0_s: f64,
    move_s: f64,
    peak_m_s: f64,
    from: Waypoint,
    to: Waypoint,
}

/// The hand's marker over time: minimum-jerk reaches between random waypoints, with pauses.
pub struct HandMotion {
    reaches: Vec<Reach>,
}

impl HandMotion {
    /// At least `duration_s` of motion from `seed`. Each reach's peak speed is drawn uniformly
    /// from 0.25–0.6 m/s (a quarter of the reaches), 0.6–1.1 m/s (a quarter) or 1.1–1.6 m/s
    /// (half: a fast reach spends only its middle above 1 m/s, and is short), so that every
    /// band is sampled.
    pub fn new(seed: u64, duration_s: f64) -> Self {
        let mut rng = Rng::new(seed);
        let mut reaches = Vec::new();
        let mut from = Waypoint::random(&mut rng);
        let mut t = 0.0;
        while t < duration_s {
            let mut to = Waypoint::random(&mut rng);
            for _ in 0..1000 {
                let d = (to.p - from.p).norm();
                if (REACH_M.0..=REACH_M.1).contains(&d) {
                    break;
                }
                to = Waypoint::random(&mut rng);
            }
            let (lo, hi) = [
                (0.25, 0.6),
                (0.6, 1.1),
                (1.1, MAX_PEAK_SPEED_M_S),
                (1.1, MAX_PEAK_SPEED_M_S),
            ][(rng.uniform(0.0, 4.0) as usize).min(3)];
            let peak_m_s = rng.uniform(lo, hi);
            let distance = (to.p - from.p).norm();
            let move_s = MIN_JERK_PEAK_OVER_MEAN * distance / peak_m_s;
            let hold_s = rng.uniform(0.0, MAX_HOLD_S);
            reaches.push(Reach {
                t0_s: t,
                move_s,
                peak_m_s,
                from,
                to,
            });
            t += move_s + hold_s;
            from = to;
        }
        Self { reaches }
    }

    /// The reach under way at `t_s` and the fraction of its move done (clamped), with
    /// `ds/dτ`.
    fn reach_at(&self, t_s: f64) -> (&Reach, f64, f64) {
        let i = self
            .reaches
            .partition_point(|r| r.t0_s <= t_s)
            .saturating_sub(1);
        let r = &self.reaches[i];
        let tau = (t_s - r.t0_s) / r.move_s;
        let (s, ds) = min_jerk(tau);
        let ds = if (0.0..=1.0).contains(&tau) { ds } else { 0.0 };
        (r, s, ds)
    }

    /// The marker's pose in the camera frame at `t_s`.
    pub fn at(&self, t_s: f64) -> Pose {
        let (r, s, _) = self.reach_at(t_s);
        let p = r.from.p + (r.to.p - r.from.p) * s;
        let lerp = |a: f64, b: f64| a + (b - a) * s;
        let tilt = Vector3::new(
            lerp(r.from.tilt[0], r.to.tilt[0]),
            lerp(r.from.tilt[1], r.to.tilt[1]),
            0.0,
        );
        let roll = lerp(r.from.roll, r.to.roll);
        // Facing the camera's centre along the line of sight, then tilted from it.
        let line_of_sight = UnitQuaternion::rotation_between(&-Vector3::z(), &-p)
            .unwrap_or_else(UnitQuaternion::identity);
        let rotation = line_of_sight
            * UnitQuaternion::from_scaled_axis(tilt)
            * facing_camera()
            * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll);
        Pose::from_parts(Translation3::from(p), rotation)
    }

    /// The marker centre's true speed at `t_s`, m/s.
    pub fn speed(&self, t_s: f64) -> f64 {
        let (r, _, ds) = self.reach_at(t_s);
        (r.to.p - r.from.p).norm() * ds / r.move_s
    }

    /// The peak speeds of the reaches, m/s.
    pub fn peak_speeds(&self) -> impl Iterator<Item = f64> + '_ {
        self.reaches.iter().map(|r| r.peak_m_s)
    }

    /// The motion over `[t0_s, t0_s + span_s]` as the webcam renderer takes it: knots every
    /// `dt_s` (with one beyond each end).
    pub fn track(&self, t0_s: f64, span_s: f64, dt_s: f64) -> PoseTrack {
        let start = t0_s - dt_s;
        let n = ((span_s + 2.0 * dt_s) / dt_s).ceil() as usize + 1;
        PoseTrack {
            t0_s: start,
            dt_s,
            poses: (0..n).map(|k| self.at(start + k as f64 * dt_s)).collect(),
        }
    }
}

/// OpenCV's plain loop: `detectMarkers` on the whole frame, `solvePnP` IPPE_SQUARE on the hand's
/// corners with the camera's distortion.
struct PlainLoop {
    dictionary: opencv::core::Ptr<aruco::Dictionary>,
    parameters: opencv::core::Ptr<aruco::DetectorParameters>,
    camera_matrix: Mat,
    distortion: Mat,
    object: Vector<Point3d>,
    corners: Vector<Vector<Point2f>>,
    ids: Vector<i32>,
    rejected: Vector<Vector<Point2f>>,
}

fn cv(e: opencv::Error) -> Fatal {
    Fatal::runtime(format!("OpenCV: {e}"))
}

impl PlainLoop {
    fn new(k: &CameraIntrinsics, side_m: f64) -> Result<Self, Fatal> {
        let half = side_m / 2.0;
        Ok(Self {
            dictionary: glide_vision::mats::dictionary(ArucoDictionary::DICT_4X4_50).map_err(cv)?,
            parameters: aruco::DetectorParameters::create().map_err(cv)?,
            camera_matrix: Mat::from_slice_2d(&[
                [k.fx, 0.0, k.cx],
                [0.0, k.fy, k.cy],
                [0.0, 0.0, 1.0],
            ])
            .map_err(cv)?,
            distortion: Mat::from_slice(&k.distortion)
                .map_err(cv)?
                .try_clone()
                .map_err(cv)?,
            object: [(-half, half), (half, half), (half, -half), (-half, -half)]
                .iter()
                .map(|(x, y)| Point3d::new(*x, *y, 0.0))
                .collect(),
            corners: Vector::new(),
            ids: Vector::new(),
            rejected: Vector::new(),
        })
    }

    /// Marker `id`'s centre in the camera frame, metres, when found.
    fn locate(&mut self, image: &Mat, id: i32) -> Result<Option<[f64; 3]>, Fatal> {
        aruco::detect_markers(
            image,
            &self.dictionary,
            &mut self.corners,
            &mut self.ids,
            &self.parameters,
            &mut self.rejected,
        )
        .map_err(cv)?;
        let Some(j) = self.ids.iter().position(|i| i == id) else {
            return Ok(None);
        };
        let points: Vector<Point2d> = self
            .corners
            .get(j)
            .map_err(cv)?
            .iter()
            .map(|p| Point2d::new(f64::from(p.x), f64::from(p.y)))
            .collect();
        let (mut rvec, mut tvec) = (Mat::default(), Mat::default());
        if !calib3d::solve_pnp(
            &self.object,
            &points,
            &self.camera_matrix,
            &self.distortion,
            &mut rvec,
            &mut tvec,
            false,
            calib3d::SOLVEPNP_IPPE_SQUARE,
        )
        .map_err(cv)?
        {
            return Ok(None);
        }
        Ok(Some([
            *tvec.at::<f64>(0).map_err(cv)?,
            *tvec.at::<f64>(1).map_err(cv)?,
            *tvec.at::<f64>(2).map_err(cv)?,
        ]))
    }
}

/// Position error beyond which a reported pose counts as confidently wrong, cm.
const WRONG_CM: f64 = 5.0;
/// The supervisor's `safety.min_confidence` of the shipped workcell: below it an observation
/// is treated as a lost marker.
const MIN_CONFIDENCE: f64 = 0.1;

/// One tracker's results in one band.
#[derive(Default)]
struct BandStats {
    /// Frames whose marker was drawn whole (the found rate's denominator).
    frames: u32,
    errors_cm: Vec<f64>,
    /// Confidence of every found frame (ours only).
    confidence: Vec<f64>,
    /// Of the frames more than [`WRONG_CM`] off: confidence and |σ| (cm), ours only.
    wrong: Vec<(f64, f64)>,
    wrong_count: u32,
}

impl BandStats {
    fn record(&mut self, error_cm: Option<f64>, observation: Option<&HandObservation>) {
        self.frames += 1;
        let Some(e) = error_cm else { return };
        self.errors_cm.push(e);
        if let Some(o) = observation {
            self.confidence.push(o.confidence);
        }
        if e > WRONG_CM {
            self.wrong_count += 1;
            if let Some(o) = observation {
                let s = o.position_std_cam_m;
                self.wrong.push((
                    o.confidence,
                    100.0 * (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt(),
                ));
            }
        }
    }

    fn row(&mut self, camera: &str, tracker: &str, band: usize, ours: bool) -> String {
        self.errors_cm.sort_by(f64::total_cmp);
        let q = |v: &[f64], q: f64| glide_report::stats::nearest_rank(v, q).unwrap_or(f64::NAN);
        let mean = |v: &mut dyn Iterator<Item = f64>| {
            let (n, s) = v.fold((0usize, 0.0), |(n, s), x| (n + 1, s + x));
            if n == 0 { f64::NAN } else { s / n as f64 }
        };
        let (lo, hi) = BANDS[band];
        let flagged = if ours {
            format!(
                "{:>9.2} {:>9.2} {:>8.2} {:>7}",
                mean(&mut self.confidence.iter().copied()),
                mean(&mut self.wrong.iter().map(|w| w.0)),
                mean(&mut self.wrong.iter().map(|w| w.1)),
                self.wrong.iter().filter(|w| w.0 >= MIN_CONFIDENCE).count()
            )
        } else {
            format!("{:>9} {:>9} {:>8} {:>7}", "-", "-", "-", "-")
        };
        format!(
            "{camera:<7} {tracker:<6} {:<8} {:>6} {:>6.1}% {:>7.2} {:>7.2} {:>7.2} {:>6} {flagged}",
            format!("{lo:.1}-{hi:.1}"),
            self.frames,
            100.0 * self.errors_cm.len() as f64 / f64::from(self.frames.max(1)),
            q(&self.errors_cm, 0.5),
            q(&self.errors_cm, 0.95),
            q(&self.errors_cm, 1.0),
            self.wrong_count,
        )
    }
}

/// One camera's renderer, trackers, results and times.
struct Camera {
    name: &'static str,
    renderer: Renderer,
    ours: HandObserver,
    plain: PlainLoop,
    stats: [[BandStats; 3]; 2],
    render: Duration,
    ours_time: Duration,
    plain_time: Duration,
}

impl Camera {
    /// `exposure_s`: what the observer is told of the camera's exposure (0: an instant, so
    /// nothing to restore).
    fn new(
        name: &'static str,
        k: &CameraIntrinsics,
        renderer: Renderer,
        exposure_s: f64,
    ) -> Result<Self, Fatal> {
        let hand = HandMarkerConfig {
            id: HAND_ID,
            side_m: SIDE_M,
            hand_offset_marker_m: [0.0; 3],
        };
        Ok(Self {
            name,
            renderer,
            ours: HandObserver::new(
                ArucoDictionary::DICT_4X4_50,
                &hand,
                &DetectorConfig::default(),
                k,
                Pose::identity(),
            )
            .map_err(Fatal::runtime)?
            .with_exposure(exposure_s),
            plain: PlainLoop::new(k, SIDE_M)?,
            stats: Default::default(),
            render: Duration::ZERO,
            ours_time: Duration::ZERO,
            plain_time: Duration::ZERO,
        })
    }

    /// Runs both trackers on `image` (stamped `t_ns`) and records them against `truth` in
    /// `band` (when the marker was drawn whole).
    fn track(
        &mut self,
        image: &Mat,
        t_ns: u64,
        truth: &Pose,
        band: Option<usize>,
    ) -> Result<HandObservation, Fatal> {
        let error_cm = |p: [f64; 3]| {
            let t = truth.translation.vector;
            100.0 * ((p[0] - t[0]).powi(2) + (p[1] - t[1]).powi(2) + (p[2] - t[2]).powi(2)).sqrt()
        };
        let start = Instant::now();
        let obs = self.ours.observe(image, t_ns).map_err(Fatal::runtime)?;
        self.ours.sweep_pending(image);
        self.ours_time += start.elapsed();
        let start = Instant::now();
        let plain = self.plain.locate(image, HAND_ID as i32)?;
        self.plain_time += start.elapsed();
        if let Some(b) = band {
            let ours_error = (obs.visible != 0).then(|| error_cm(obs.marker_in_cam_m));
            self.stats[0][b].record(ours_error, Some(&obs));
            self.stats[1][b].record(plain.map(error_cm), None);
        }
        Ok(obs)
    }
}

const HAND_ID: u32 = 7;
const SIDE_M: f64 = 0.08;
const FPS_HZ: f64 = 30.0;
/// Between the knots of a frame's pose track, seconds (finer than the sub-exposure instants of
/// a fast marker's smear are apart: 20 ms over up to 32 instants).
const KNOT_S: f64 = 0.0005;

/// The default intrinsics file of the realistic camera.
pub fn default_intrinsics() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/camera-sim-720p-c930e.yaml")
}

/// `perception-bench webcam`.
pub fn run(
    frames: u32,
    seed: u64,
    intrinsics_file: &Path,
    sensor_model: Option<&Path>,
) -> Result<(), Fatal> {
    // One core, as the brief's run time is measured on (and the trackers' times comparable).
    opencv::core::set_num_threads(1).map_err(cv)?;
    let k = CameraIntrinsics::load_for(intrinsics_file, 1280, 720).map_err(Fatal::bad_input)?;
    let sharp_k = CameraIntrinsics::pinhole(1280, 720, 730.0);
    let config = WebcamConfig::default();
    config.validate(FPS_HZ).map_err(Fatal::bad_input)?;
    let effects = ImageEffects {
        background_gray: 150,
        noise_sigma: 4.0,
        blur_sigma_px: 0.6,
        clutter_rectangles: 40,
    };
    let model = WebcamModel::new(config, &k, intrinsics_file).map_err(Fatal::bad_input)?;
    let webcam_renderer = Renderer::with_webcam(
        &k,
        ArucoDictionary::DICT_4X4_50,
        &[HAND_ID],
        &effects,
        seed,
        model,
    )
    .map_err(Fatal::runtime)?;
    let sharp_renderer = Renderer::new(
        &sharp_k,
        ArucoDictionary::DICT_4X4_50,
        &[HAND_ID],
        &effects,
        seed,
    )
    .map_err(Fatal::runtime)?;
    let period_s = 1.0 / FPS_HZ;
    let motion = HandMotion::new(seed, f64::from(frames) * period_s + 1.0);
    println!(
        "webcam tracking: {frames} frames at 1280x720 / {FPS_HZ} Hz ({:.1} s of hand motion), seed {seed}; webcam model: exposure {:.1} ms, rolling-shutter readout {:.1} ms, distortion {:?} ({}), noise 4 x gain {:.2}, clutter 40 rectangles, blur 0.6; sharp: the ideal pinhole renderer (f 730 px, no distortion) at the same truth poses; OpenCV on 1 thread",
        f64::from(frames) * period_s,
        config.exposure_s * 1e3,
        config.readout_s * 1e3,
        k.distortion,
        intrinsics_file.display(),
        config.noise_gain()
    );
    let peaks: Vec<f64> = motion.peak_speeds().collect();
    println!(
        "motion: an 8 cm marker, minimum-jerk reaches of {:.1}-{:.1} m between random points {:.1}-{:.1} m away in the field of view (peak speeds {:.2}-{:.2} m/s, {} reaches), pauses up to {:.2} s, face within 30 deg of its line of sight, roll within +-30 deg; truth: the pose at DrawnMarker::truth_s (mid-exposure of the centre's row), band by the true speed then",
        REACH_M.0,
        REACH_M.1,
        Z_RANGE_M.0,
        Z_RANGE_M.1,
        peaks.iter().copied().fold(f64::INFINITY, f64::min),
        peaks.iter().copied().fold(0.0, f64::max),
        peaks.len(),
        MAX_HOLD_S
    );
    println!(
        "ours: HandObserver (DetectorConfig::default(): edge lines, a whole-frame search every {} frames) given each camera's intrinsics (the webcam's distorted ones, so its undistortion runs) and exposure (the webcam's, so a fast marker's region is restored from its predicted motion blur); plain: OpenCV detectMarkers + solvePnP IPPE_SQUARE with the same intrinsics and distortion",
        DetectorConfig::default().whole_frame_period
    );
    let mut cameras = [
        Camera::new("webcam", &k, webcam_renderer, config.exposure_s)?,
        Camera::new("sharp", &sharp_k, sharp_renderer, 0.0)?,
    ];
    let blank = || Mat::new_rows_cols_with_default(720, 1280, CV_8UC1, Scalar::all(0.0));
    let mut image = blank().map_err(cv)?;
    let mut not_whole = 0u32;
    let mut samples = Vec::with_capacity(frames as usize);
    let mut subsamples_max = 0u32;
    for i in 0..frames {
        let t0_s = f64::from(i) * period_s;
        // The webcam frame: its first row starts exposing at t0 (the V4L2 start-of-exposure
        // stamp the camera stage gives it).
        let marker = MarkerTrack {
            id: HAND_ID,
            side_m: SIDE_M,
            track: motion.track(t0_s, config.readout_s + config.exposure_s, KNOT_S),
            occluded: false,
        };
        let start = Instant::now();
        let drawn = cameras[0]
            .renderer
            .render_webcam(
                std::slice::from_ref(&marker),
                t0_s,
                &mut image,
                PixelFormat::Gray8,
            )
            .map_err(Fatal::runtime)?[0];
        cameras[0].render += start.elapsed();
        subsamples_max = subsamples_max.max(drawn.subsamples);
        let truth = motion.at(drawn.truth_s);
        let band = band_of(motion.speed(drawn.truth_s));
        let whole = drawn.visible;
        not_whole += u32::from(!whole);
        let obs = cameras[0].track(&image, (t0_s * 1e9) as u64, &truth, band.filter(|_| whole))?;
        if whole {
            let t = truth.translation.vector;
            let trusted = obs.visible != 0 && obs.confidence >= sensor::TRUSTED_CONFIDENCE;
            samples.push(sensor::FrameSample {
                speed_m_s: motion.speed(drawn.truth_s),
                depth_m: t[2],
                truth_after_capture_s: drawn.truth_s - t0_s,
                trusted,
                error_cam_m: if trusted {
                    std::array::from_fn(|k| obs.marker_in_cam_m[k] - t[k])
                } else {
                    [0.0; 3]
                },
                reported_std_cam_m: if trusted {
                    obs.position_std_cam_m
                } else {
                    [0.0; 3]
                },
            });
        }
        // The sharp camera sees the same truth pose at one instant (its stamp).
        let start = Instant::now();
        let visible = cameras[1]
            .renderer
            .render(
                &[MarkerInView {
                    id: HAND_ID,
                    side_m: SIDE_M,
                    marker_in_cam: truth,
                    occluded: false,
                }],
                &mut image,
                PixelFormat::Gray8,
            )
            .map_err(Fatal::runtime)?;
        cameras[1].render += start.elapsed();
        let _ = cameras[1].track(
            &image,
            (drawn.truth_s * 1e9) as u64,
            &truth,
            band.filter(|_| whole && visible & 1 != 0),
        )?;
    }
    println!(
        "frames whose marker was not drawn whole (left out): {not_whole}; most sub-exposure instants a row: {subsamples_max}"
    );
    println!(
        "position error of the marker's centre, cm; >5cm: frames reported visible more than 5 cm off; ours also: mean confidence of all found frames, of the >5cm ones, their mean |sigma| (position_std_cam_m), and how many of them pass safety.min_confidence {MIN_CONFIDENCE}"
    );
    println!(
        "{:<7} {:<6} {:<8} {:>6} {:>7} {:>7} {:>7} {:>7} {:>6} {:>9} {:>9} {:>8} {:>7}",
        "camera",
        "track",
        "band m/s",
        "frames",
        "found",
        "p50 cm",
        "p95 cm",
        "max cm",
        ">5cm",
        "conf all",
        "conf >5",
        "sig>5 cm",
        "pass>5"
    );
    for camera in &mut cameras {
        for band in 0..BANDS.len() {
            for (t, name) in ["ours", "plain"].iter().enumerate() {
                println!(
                    "{}",
                    camera.stats[t][band].row(camera.name, name, band, t == 0)
                );
            }
        }
    }
    for camera in &cameras {
        let per_frame = |d: Duration| 1e3 * d.as_secs_f64() / f64::from(frames.max(1));
        println!(
            "{}: rendering {:.1} s ({:.1} ms a frame); tracking ours {:.1} s ({:.2} ms a frame), plain {:.1} s ({:.2} ms a frame)",
            camera.name,
            camera.render.as_secs_f64(),
            per_frame(camera.render),
            camera.ours_time.as_secs_f64(),
            per_frame(camera.ours_time),
            camera.plain_time.as_secs_f64(),
            per_frame(camera.plain_time)
        );
    }
    if let Some(file) = sensor_model {
        write_sensor_model(file, &samples, &config, intrinsics_file, frames, seed)?;
    }
    Ok(())
}

/// Fits the campaign's sensor model to our tracker's webcam `samples` and writes it to `file`,
/// with a summary on the console.
fn write_sensor_model(
    file: &Path,
    samples: &[sensor::FrameSample],
    config: &WebcamConfig,
    intrinsics_file: &Path,
    frames: u32,
    seed: u64,
) -> Result<(), Fatal> {
    let model = sensor::fit(
        samples,
        config.exposure_s,
        config.readout_s,
        config.latency_s,
    )
    .map_err(|e| Fatal::runtime(format!("sensor model: {e} (run more --frames)")))?;
    // Relative to the model's folder when it is in or under it (a file kept in the repository
    // opens from any clone), absolute otherwise.
    let intrinsics = std::fs::canonicalize(intrinsics_file).map_err(|e| {
        Fatal::bad_input(format!("--intrinsics {}: {e}", intrinsics_file.display()))
    })?;
    let folder = file
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let intrinsics = std::fs::canonicalize(folder)
        .ok()
        .and_then(|f| intrinsics.strip_prefix(f).ok().map(Path::to_path_buf))
        .unwrap_or(intrinsics);
    let doc = sensor::SensorModelFile {
        measured_by: format!(
            "perception-bench webcam --frames {frames} --seed {seed} (our tracker, {} frames drawn whole)",
            samples.len()
        ),
        intrinsics_file: intrinsics,
        model,
    };
    let text = serde_json::to_string_pretty(&doc).map_err(|e| Fatal::runtime(e.to_string()))?;
    std::fs::write(file, text + "\n")
        .map_err(|e| Fatal::runtime(format!("cannot write {}: {e}", file.display())))?;
    println!(
        "sensor model ({}): depth reference {:.2} m, truth {:.1}-{:.1} ms after the stamp",
        file.display(),
        model.depth_ref_m,
        1e3 * model.truth_after_capture_s.0,
        1e3 * model.truth_after_capture_s.1
    );
    let cm = |v: [f64; 3]| {
        format!(
            "{:.2} {:.2} {:.2}",
            100.0 * v[0],
            100.0 * v[1],
            100.0 * v[2]
        )
    };
    for b in &model.bands {
        println!(
            "  from {:.1} m/s: {} frames, found {:.3}, loss {:.3}, stay lost {:.3}; bias {} cm, sigma {} cm, reported std {} cm (x y z, camera)",
            b.lo_m_s,
            b.frames,
            b.found,
            b.loss,
            b.stay_lost,
            cm(b.bias_cam_m),
            cm(b.sigma_cam_m),
            cm(b.reported_std_cam_m)
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn speeds_fall_in_their_bands() {
        assert_eq!(band_of(0.0), Some(0));
        assert_eq!(band_of(0.4999), Some(0));
        assert_eq!(band_of(0.5), Some(1));
        assert_eq!(band_of(0.9999), Some(1));
        assert_eq!(band_of(1.0), Some(2));
        assert_eq!(band_of(1.6), Some(2));
        assert_eq!(band_of(1.6001), None);
        assert_eq!(band_of(-0.1), None);
    }

    #[test]
    fn min_jerk_peaks_at_the_middle_at_its_known_ratio() {
        let (s, ds) = min_jerk(0.5);
        assert!((s - 0.5).abs() < 1e-12);
        assert!((ds - MIN_JERK_PEAK_OVER_MEAN).abs() < 1e-12);
        assert_eq!(min_jerk(0.0), (0.0, 0.0));
        assert_eq!(min_jerk(1.0), (1.0, 0.0));
        for i in 0..=100 {
            assert!(min_jerk(f64::from(i) / 100.0).1 <= MIN_JERK_PEAK_OVER_MEAN + 1e-12);
        }
    }

    #[test]
    fn the_motion_reaches_its_peak_speeds_and_stays_in_view_facing_the_camera() {
        let motion = HandMotion::new(27, 20.0);
        let (mut fastest, dt) = (0.0f64, 0.0005);
        for r in &motion.reaches {
            // The peak is the drawn one, in the middle of the move, and never above 1.6 m/s.
            let mid = motion.speed(r.t0_s + r.move_s / 2.0);
            assert!((mid - r.peak_m_s).abs() < 1e-9, "{mid} vs {}", r.peak_m_s);
            assert!(r.peak_m_s <= MAX_PEAK_SPEED_M_S);
        }
        let mut t = 0.0;
        while t < 20.0 {
            let v = motion.speed(t);
            fastest = fastest.max(v);
            // The analytic speed is the pose's.
            let (a, b) = (motion.at(t - 1e-6), motion.at(t + 1e-6));
            let numeric = (b.translation.vector - a.translation.vector).norm() / 2e-6;
            assert!((numeric - v).abs() < 1e-4, "at {t}: {numeric} vs {v}");
            let pose = motion.at(t);
            let p = pose.translation.vector;
            assert!(p.z >= Z_RANGE_M.0 - 1e-9 && p.z <= Z_RANGE_M.1 + 1e-9);
            assert!((p.x / p.z).abs() <= VIEW_HALF.0 + 1e-9);
            assert!((p.y / p.z).abs() <= VIEW_HALF.1 + 1e-9);
            let normal = pose.rotation * Vector3::z();
            let tilt = normal.angle(&-p);
            assert!(tilt <= MAX_TILT_RAD + 1e-9, "tilt {tilt} at {t}");
            t += dt;
        }
        assert!(fastest > 1.4 && fastest <= MAX_PEAK_SPEED_M_S + 1e-9);
    }

    #[test]
    fn a_frame_track_covers_its_span_and_matches_the_motion() {
        let motion = HandMotion::new(3, 2.0);
        let track = motion.track(0.5, 0.045, KNOT_S);
        for t in [0.5, 0.52, 0.545] {
            let (a, b) = (track.at(t), motion.at(t));
            assert!((a.translation.vector - b.translation.vector).norm() < 1e-5);
            assert!(a.rotation.angle_to(&b.rotation) < 1e-4);
        }
        assert!(track.t0_s < 0.5);
        assert!(track.t0_s + track.dt_s * (track.poses.len() - 1) as f64 > 0.545);
    }
}
