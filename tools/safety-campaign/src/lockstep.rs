//! One path in lock-step at the controller's rate: the supervisor's mode machine and
//! separation monitor, the controller, and the arm's motion model as the robot program drives
//! it (speedj, or stopj at the program's deceleration then freedrive), fed by a measurement
//! model of camera and detector; judged every cycle against the truth. Every cycle also
//! records the controller's task progress; [`no_person_progress`] is the same without the
//! person (the hand parked out of reach), which every path's progress is measured against.

use nalgebra::{UnitQuaternion, Vector3};
use serde::Serialize;

use glide_config::WorkcellConfig;
use glide_control::controller::{Controller, JOINT_ACCEL_RAD_S2};
use glide_separation::{ArmBody, ArmLink, PersonParams};
use glide_supervisor::{Inputs, ModeMachine, SERVO_CENTRE_RAD};
use glide_ur10::ArmMotion;
use ipc_types::{
    HandObservation, ObservationStatus, RobotCommandKind, RobotMode, RobotState, Stamp,
    WearableState,
};

use crate::judge::Judge;
pub use crate::judge::PathVerdict;
use crate::paths::{
    ArmTrajectory, CameraView, MarkerTruth, PathSpec, Rng, marker_rotation_base, person_axis,
};
use crate::sensor::{self, SensorBand, WebcamSensor};
use crate::task_progress::{ProgressSample, Timeline};

/// The longest a path runs in the lock-step campaign, s.
pub const MAX_PATH_S: f64 = 30.0;

/// The no-person run's index: `run_path(world, None, …)` is [`no_person`] with this index (its
/// measurement noise follows from the index). The baseline's run `i` is this less `i`.
pub const NO_PERSON_INDEX: u64 = u64::MAX;

/// The campaign's check of its baseline: no-person runs with measurement noise of their own
/// (run `j` is this index less `j`, far from both the paths' and the baseline's), whose
/// progress ratios must come out about 1.
pub const NO_PERSON_CHECK_INDEX: u64 = 1 << 62;

/// The camera and detector as the lock-step campaign models them. Defaults from the measured
/// pipeline at 720p (BENCHMARKS.md): detection 5-14 ms after capture, 3 mm per axis of
/// position noise, 2 % of frames without the marker.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MeasurementModel {
    /// Shortest capture → observation latency, s.
    pub latency_min_s: f64,
    /// Longest capture → observation latency, s.
    pub latency_max_s: f64,
    /// Position noise per axis, m (scaled by a path's image noise).
    pub position_noise_m: f64,
    /// Orientation noise, rad.
    pub rotation_noise_rad: f64,
    /// Frames without the marker, fraction (scaled by a path's image noise).
    pub dropout: f64,
    /// Device-io's and control's share after the supervisor, s (the command then waits for
    /// the controller's next cycle).
    pub downstream_s: f64,
    /// The camera as the simulated webcam makes it (`--sensor-model`): its stamps, latency,
    /// losses and errors by the hand's speed and distance, in place of `position_noise_m`;
    /// `dropout` still loses frames for other reasons on top of the blur's, and the detector's
    /// latency (`latency_min_s`..`latency_max_s`) comes on top of the camera's. `None`: the
    /// ideal camera.
    pub webcam: Option<WebcamSensor>,
}

impl MeasurementModel {
    /// The same model with no frame lost (no dropout, the webcam's blur losing nothing): the
    /// reference run without lost frames.
    pub fn without_losses(&self) -> Self {
        Self {
            dropout: 0.0,
            webcam: self.webcam.map(|w| w.without_losses()),
            ..*self
        }
    }

    /// `T_r` of the true `S_p` the judge holds the pipeline to: a frame period, this model's
    /// longest latency and downstream share, and a controller cycle.
    pub fn reaction_s(&self, config: &WorkcellConfig) -> f64 {
        1.0 / config.camera.fps_hz
            + self.webcam.map_or(0.0, |w| w.camera_latency_s)
            + self.latency_max_s
            + self.downstream_s
            + 1.0 / config.robot.rate_hz
    }
}

impl Default for MeasurementModel {
    fn default() -> Self {
        Self {
            latency_min_s: 0.005,
            latency_max_s: 0.014,
            position_noise_m: 0.003,
            rotation_noise_rad: 0.01,
            dropout: 0.02,
            downstream_s: 0.0005,
            webcam: None,
        }
    }
}

/// The campaign's fixed world: the config, the bodies, the camera.
pub struct World {
    /// The workcell config.
    pub config: WorkcellConfig,
    /// The arm's body.
    pub body: ArmBody,
    /// The person's body (real radii for the truth).
    pub person: PersonParams,
    /// The simulated camera's true pose and view.
    pub camera: CameraView,
    /// The controller's cycle, s.
    pub dt_s: f64,
    /// The arm's no-person joint trajectory at every cycle, for aiming the paths.
    pub nominal_q: Vec<[f64; 6]>,
}

impl World {
    /// The world of `config` (its simulated camera's true pose), with the arm's no-person
    /// trajectory run once through the lock-step.
    pub fn new(
        config: WorkcellConfig,
        model: &MeasurementModel,
        seed: u64,
    ) -> anyhow::Result<Self> {
        let Some(sim) = config.camera.sim.as_ref() else {
            anyhow::bail!(
                "config file {}: the campaign needs [camera.sim] (the simulated camera's pose)",
                config.source_path.display()
            );
        };
        let camera = glide_vision::pose::camera_looking_at(
            sim.camera_position_base_m,
            sim.camera_look_at_base_m,
        );
        let mut world = World {
            body: config.arm_body(),
            person: config.separation.person,
            camera: CameraView {
                position_base_m: camera.translation.vector,
                rotation_base: camera.rotation,
            },
            dt_s: 1.0 / config.robot.rate_hz,
            nominal_q: Vec::new(),
            config,
        };
        // The arm's trajectory with nobody near: what the paths aim at.
        world.nominal_q = run_path(&world, None, model, seed, 14.0).q_rad;
        Ok(world)
    }
}

impl ArmTrajectory for World {
    fn link_point(&self, t_s: f64, link: ArmLink, s: f64) -> (Vector3<f64>, Vector3<f64>) {
        let k = ((t_s / self.dt_s) as usize).min(self.nominal_q.len().saturating_sub(1));
        let q = self
            .nominal_q
            .get(k)
            .copied()
            .unwrap_or(self.config.robot.initial_q_rad);
        let c = self.body.capsules(&q).capsules[link as usize - 1];
        let dir = c.b - c.a;
        (
            c.a + dir * s,
            if dir.norm() > 1e-9 {
                dir.normalize()
            } else {
                Vector3::z()
            },
        )
    }

    fn clearance(&self, t0_s: f64, t1_s: f64, axis: &glide_separation::ForearmAxis) -> f64 {
        let person = glide_separation::person_capsules(&self.person, axis, 0.0);
        let last = self.nominal_q.len().saturating_sub(1);
        let (k0, k1) = (
            ((t0_s / self.dt_s) as usize).min(last),
            ((t1_s / self.dt_s) as usize).min(last),
        );
        let step = ((0.05 / self.dt_s) as usize).max(1);
        let qs = self.nominal_q.get(k0..=k1).unwrap_or(&[]);
        let mut clearance = qs
            .iter()
            .step_by(step)
            .chain(qs.last())
            .map(|q| glide_separation::min_separation(&self.body.capsules(q), &person).separation_m)
            .fold(f64::INFINITY, f64::min);
        if qs.is_empty() {
            clearance = glide_separation::min_separation(
                &self.body.capsules(&self.config.robot.initial_q_rad),
                &person,
            )
            .separation_m;
        }
        clearance
    }
}

const T0_NS: u64 = 10_000_000_000;

/// The shipped workcell's world with the default measurement model and seed 1, for the crate's
/// unit tests.
#[cfg(test)]
pub(crate) fn shipped_world() -> World {
    let config =
        WorkcellConfig::load(&WorkcellConfig::shipped_path()).unwrap_or_else(|e| panic!("{e}"));
    World::new(config, &MeasurementModel::default(), 1).unwrap_or_else(|e| panic!("{e}"))
}

/// Nobody near the arm for `duration_s`: the hand parked out of reach (1.3 m out along x, 1.1 m
/// along y) and in the band of orientations, so the supervisor sees it and lets the arm run.
/// `index` seeds its measurement noise.
pub fn no_person(duration_s: f64, index: u64) -> PathSpec {
    PathSpec {
        index,
        kind: crate::paths::PathKind::Approach,
        target: "none",
        speed_m_s: 0.0,
        arrival_s: 0.0,
        duration_s,
        keyframes: vec![(0.0, [1.3, 1.1, 0.2], 0.349, 0.698, 0.0)],
        occlusions: Vec::new(),
        noise_scale: 1.0,
        orientation_drift: false,
        start_in_view: true,
    }
}

/// One path's run: its verdict, the arm's joints and the task's progress at every cycle.
pub struct PathRun {
    /// The verdict, with the path's own progress (no baseline yet).
    pub verdict: PathVerdict,
    /// The arm's joints at every cycle, rad.
    pub q_rad: Vec<[f64; 6]>,
    /// The task's progress after every cycle's decision, from the path's start.
    pub progress: Timeline,
    /// Time in the supervisor's modes 1–4, s.
    pub mode_time_s: [f64; 4],
}

/// Where the hand truly is, cycle by cycle: a path's open-loop keyframes, or a person who
/// feels the wearable's motors and sees the arm ([`crate::wearer_run`]).
pub trait HandMotion {
    /// The marker at `t_s` (called with increasing times), with the motors (left, right) the
    /// supervisor drove last cycle and the arm's joints now, rad.
    fn marker_at(&mut self, t_s: f64, motors_on: [bool; 2], q_rad: &[f64; 6]) -> MarkerTruth;
}

impl HandMotion for &PathSpec {
    fn marker_at(&mut self, t_s: f64, _motors_on: [bool; 2], _q_rad: &[f64; 6]) -> MarkerTruth {
        PathSpec::marker_at(self, t_s)
    }
}

/// Runs `path` (or the no-person trajectory with `path = None`, the hand parked out of reach)
/// and judges it, for at most `duration_s`.
pub fn run_path(
    world: &World,
    path: Option<&PathSpec>,
    model: &MeasurementModel,
    seed: u64,
    duration_s: f64,
) -> PathRun {
    let parked = no_person(duration_s, NO_PERSON_INDEX);
    let path = path.unwrap_or(&parked);
    run_motion(world, path, &mut { path }, model, seed, duration_s)
}

/// Runs the hand of `motion` for at most `duration_s` (and `header.duration_s`) and judges it;
/// `header` names it in the verdict and gives its image noise, orientation drift and the
/// measurement noise's stream (its index).
pub fn run_motion(
    world: &World,
    header: &PathSpec,
    motion: &mut dyn HandMotion,
    model: &MeasurementModel,
    seed: u64,
    duration_s: f64,
) -> PathRun {
    let path = header;
    let cfg = &world.config;
    let mut machine = match ModeMachine::new(
        cfg.safety,
        cfg.monitor_model(),
        cfg.markers.hand.hand_offset_marker_m,
    ) {
        Ok(m) => m,
        Err(e) => panic!("{e}"),
    };
    let mut controller = match Controller::new(
        &cfg.control,
        &cfg.safety,
        world.body,
        cfg.robot.rate_hz,
        cfg.monitor_model().onset_limit(),
    ) {
        Ok(c) => c,
        Err(e) => panic!("{e:?}"),
    };
    let ssm = cfg.separation.ssm;
    let stop_decel = glide_rtde::program::STOP_DECEL_RAD_S2;
    let dt = world.dt_s;
    let dt_ns = (dt * 1e9).round() as u64;
    let frame_ns = (1e9 / cfg.camera.fps_hz).round() as u64;
    let mut rng = Rng::new(seed ^ 0x5EED, path.index);
    let mut arm = ArmMotion::at_rest(*world.body.arm(), cfg.robot.initial_q_rad);
    let mut motors_on = [true; 2];
    let mut mode_time_s = [0.0; 4];
    let cycles = (path.duration_s.min(duration_s) / dt) as u64;

    let mut pending: Vec<(u64, HandObservation)> = Vec::new();
    let mut hand: Option<HandObservation> = None;
    let mut next_frame_ns = T0_NS + (rng.unit() * frame_ns as f64) as u64;
    let mut frame_seq = 0u64;
    // The webcam's chain of losses: the last frame had no trusted marker.
    let mut webcam_lost = false;
    // The marker's last truth, for its speed.
    let mut last_marker: Option<Vector3<f64>> = None;
    // The command in force at device-io.
    let mut command = (RobotCommandKind::Freedrive, [0.0; 6]);
    let mut sent: Option<(u64, u64)> = None; // (frame capture, first command sent)
    let mut trajectory = Vec::with_capacity(cycles as usize);
    let mut progress = Timeline::with_capacity(cycles as usize);
    let mut judge = Judge::new(world, path, model.reaction_s(cfg), cycles);
    let mut fdcm_entries = 0u64;
    let mut was_fdcm = true;
    // Device-io's freedrive began then (the start-up FDCM from the first cycle).
    let mut freedrive_since: Option<u64> = Some(T0_NS);

    for k in 0..cycles {
        let now = T0_NS + k * dt_ns;
        let t_s = k as f64 * dt;
        // device-io: the robot program follows the command in force for one controller step.
        match command.0 {
            RobotCommandKind::JointSpeed => arm.step(&command.1, JOINT_ACCEL_RAD_S2, dt),
            _ => arm.step(&[0.0; 6], stop_decel, dt),
        }
        let q = arm.q_rad();
        let qd = arm.qd_rad_s();
        trajectory.push(q);
        let tcp = arm.tcp_pose();
        let twist = arm.tcp_twist();
        let robot = RobotState {
            stamp: Stamp {
                seq: k + 1,
                origin_capture_ns: sent.map_or(0, |s| s.0),
                publish_ns: now,
                ..Stamp::default()
            },
            mode: if command.0 == RobotCommandKind::JointSpeed {
                RobotMode::Running
            } else {
                RobotMode::Freedrive
            } as u32,
            q_rad: q,
            qd_rad_s: qd,
            tcp_in_base_m: tcp.translation.vector.into(),
            tcp_rotation_base: tcp.rotation.scaled_axis().into(),
            tcp_velocity_base_m_s: [twist[0], twist[1], twist[2]],
            origin_command_sent_ns: sent.map_or(0, |s| s.1),
            ..RobotState::default()
        };

        // The camera: a frame at its period; its observation arrives after the detector.
        let truth = motion.marker_at(t_s, motors_on, &q);
        let speed_m_s = last_marker.map_or(0.0, |p| (truth.position_base_m - p).norm() / dt);
        last_marker = Some(truth.position_base_m);
        if now >= next_frame_ns {
            frame_seq += 1;
            // Frames lost for reasons other than the webcam's blur: the share `dropout` (scaled
            // by the path's image noise) and a drifting orientation's.
            let dropout = (model.dropout * path.noise_scale).min(0.5)
                + if path.orientation_drift { 0.05 } else { 0.0 };
            match model.webcam {
                None => {
                    let latency = rng.range(model.latency_min_s, model.latency_max_s);
                    let seen = !truth.occluded && !rng.chance(dropout);
                    let obs = observe(
                        world,
                        &truth,
                        seen,
                        now,
                        frame_seq,
                        model,
                        FrameNoise::Sharp(path.noise_scale),
                        &mut rng,
                    );
                    pending.push((now + (latency * 1e9) as u64, obs));
                }
                Some(w) => {
                    // The frame shows the hand now; its stamp is `after` earlier (its first
                    // row's start of exposure) and it arrives the camera's latency after that,
                    // then the detector's.
                    let band = w.band(speed_m_s);
                    let chance = if webcam_lost {
                        band.stay_lost
                    } else {
                        band.loss
                    };
                    // The blur's losses run in a chain; the others come on top, as in the
                    // ideal model.
                    let blurred = rng.chance(chance);
                    webcam_lost = blurred;
                    let lost = blurred || rng.chance(dropout);
                    let after_s = rng.range(w.truth_after_capture_s.0, w.truth_after_capture_s.1);
                    let detect_s = rng.range(model.latency_min_s, model.latency_max_s);
                    let capture_ns = now.saturating_sub((after_s * 1e9) as u64);
                    let obs = observe(
                        world,
                        &truth,
                        !truth.occluded && !lost,
                        capture_ns,
                        frame_seq,
                        model,
                        FrameNoise::Webcam {
                            band,
                            depth_ref_m: w.depth_ref_m,
                            noise_scale: path.noise_scale,
                        },
                        &mut rng,
                    );
                    let arrival_s = (w.camera_latency_s - after_s).max(0.0) + detect_s;
                    pending.push((now + (arrival_s * 1e9) as u64, obs));
                }
            }
            next_frame_ns += frame_ns;
        }
        while let Some(i) = pending.iter().position(|(at, _)| *at <= now) {
            hand = Some(pending.remove(i).1);
        }

        // The supervisor, then control, on this cycle's inputs.
        let wearable = WearableState {
            stamp: Stamp {
                publish_ns: now,
                ..Stamp::default()
            },
            servo_angle_rad: [SERVO_CENTRE_RAD; 2],
            link_up: 1,
            ..WearableState::default()
        };
        let verdict = machine.update(&Inputs {
            now_ns: now,
            hand: hand.as_ref(),
            robot: Some(&robot),
            wearable: Some(&wearable),
            override_active: false,
        });
        // What the wearable's motors do from this verdict on (the person feels them next cycle).
        motors_on = verdict.motors_on;
        if let Some(t) = mode_time_s.get_mut((verdict.mode as usize).wrapping_sub(1)) {
            *t += dt;
        }
        if verdict.fdcm && !was_fdcm {
            fdcm_entries += 1;
        }
        was_fdcm = verdict.fdcm;
        let origin = hand.map(|h| h.stamp).unwrap_or_default();
        let state = verdict.safety_state(Stamp {
            origin_seq: origin.origin_seq,
            origin_capture_ns: origin.origin_capture_ns,
            publish_ns: now,
            ..Stamp::default()
        });
        let decision = controller.decide(&robot, Some(&state), now);
        // The task's progress after this cycle's decision (which may have reached a waypoint),
        // with the TCP it decided on.
        let task = controller.task();
        progress.push(ProgressSample {
            t_s,
            progress_m: task.progress_m(tcp.translation.vector),
            waypoints_reached: task.waypoints_reached(),
        });
        let leaves_ns = now + (model.downstream_s * 1e9) as u64;
        if origin.origin_capture_ns > 0 && sent.is_none_or(|s| s.0 != origin.origin_capture_ns) {
            sent = Some((origin.origin_capture_ns, leaves_ns));
        }

        // The truth: the person where the path puts them, the arm where it is.
        let axis = person_axis(&world.person, &world.camera.rotation_base, &truth);
        let moving = command.0 == RobotCommandKind::JointSpeed
            || qd.iter().any(|x| x.abs() > ssm.still_joint_speed_rad_s);
        judge.observe(now, &q, &qd, moving, freedrive_since, &axis);

        // The command reaches the controller for its next step.
        command = (decision.kind, decision.qd_rad_s);
        if command.0 == RobotCommandKind::JointSpeed {
            freedrive_since = None;
        } else if freedrive_since.is_none() {
            freedrive_since = Some(now + dt_ns);
            judge.freedrive_began(now + dt_ns);
        }
    }
    let mut v = judge.finish(T0_NS + cycles * dt_ns);
    v.fdcm_entries = fdcm_entries;
    crate::task_progress::apply_own(&mut v, &progress);
    PathRun {
        verdict: v,
        q_rad: trajectory,
        progress,
        mode_time_s,
    }
}

/// The task's progress without the person over `duration_s`, the measurement noise that of
/// run `index`: the paths' baseline. A no-person run's every cycle is the same whatever its
/// length (its noise is drawn cycle by cycle from its index's generator), so a run as long as
/// the longest path gives each path's baseline at its own length exactly.
pub fn no_person_progress(
    world: &World,
    model: &MeasurementModel,
    seed: u64,
    index: u64,
    duration_s: f64,
) -> Timeline {
    run_path(
        world,
        Some(&no_person(duration_s, index)),
        model,
        seed,
        duration_s,
    )
    .progress
}

/// The detector's observation of a frame: the true marker with noise, or not found.
#[allow(clippy::too_many_arguments)]
/// How a frame's position error is drawn.
#[derive(Clone, Copy)]
enum FrameNoise<'a> {
    /// The ideal camera: `position_noise_m` per base axis, times the path's image noise.
    Sharp(f64),
    /// The webcam's band: its bias and spread per camera axis at `depth_ref_m`, scaled to the
    /// marker's depth, spread times the path's image noise beyond the fitted frames' (the bench
    /// renders noise σ 4, a path's `noise_scale` 2); the detector's reported deviation with it.
    Webcam {
        band: &'a SensorBand,
        depth_ref_m: f64,
        noise_scale: f64,
    },
}

/// The image noise of the frames the webcam model was fitted on, as a path's `noise_scale`.
const FITTED_NOISE_SCALE: f64 = 2.0;

#[allow(clippy::too_many_arguments)]
fn observe(
    world: &World,
    truth: &crate::paths::MarkerTruth,
    seen: bool,
    capture_ns: u64,
    seq: u64,
    model: &MeasurementModel,
    frame_noise: FrameNoise<'_>,
    rng: &mut Rng,
) -> HandObservation {
    let stamp = Stamp {
        seq,
        origin_seq: seq,
        origin_capture_ns: capture_ns,
        publish_ns: capture_ns,
        ..Stamp::default()
    };
    if !seen {
        return HandObservation {
            stamp,
            status: ObservationStatus::NotDetected as u32,
            ..HandObservation::default()
        };
    }
    let normal = Vector3::new(rng.normal(), rng.normal(), rng.normal());
    let (noise, std_cam_m, noise_scale) = match frame_noise {
        FrameNoise::Sharp(noise_scale) => (
            normal * (model.position_noise_m * noise_scale),
            [0.0; 3],
            noise_scale,
        ),
        FrameNoise::Webcam {
            band,
            depth_ref_m,
            noise_scale,
        } => {
            let cam = &world.camera;
            let depth_m =
                (cam.rotation_base.inverse() * (truth.position_base_m - cam.position_base_m)).z;
            let depth_m = depth_m.max(0.1);
            let spread = (noise_scale / FITTED_NOISE_SCALE).max(1.0);
            let error_at_ref: [f64; 3] = std::array::from_fn(|k| {
                band.bias_cam_m[k] + spread * band.sigma_cam_m[k] * normal[k]
            });
            let error_cam = sensor::scale_to_depth(error_at_ref, depth_m, depth_ref_m, false);
            let std = sensor::scale_to_depth(band.reported_std_cam_m, depth_m, depth_ref_m, false);
            (cam.rotation_base * Vector3::from(error_cam), std, 1.0)
        }
    };
    let turn = Vector3::new(rng.normal(), rng.normal(), rng.normal())
        * model.rotation_noise_rad
        * noise_scale;
    let rotation_base = UnitQuaternion::from_scaled_axis(turn)
        * marker_rotation_base(&world.camera.rotation_base, truth.inclinations);
    let rotation_cam = world.camera.rotation_base.inverse() * rotation_base;
    let (ix, iy) = glide_separation::wearable::inclinations(&rotation_cam);
    let position = truth.position_base_m + noise;
    let offset = rotation_base * Vector3::from(world.config.markers.hand.hand_offset_marker_m);
    HandObservation {
        stamp,
        status: ObservationStatus::Visible as u32,
        marker_id: world.config.markers.hand.id,
        visible: 1,
        marker_in_cam_m: [0.0, 0.0, 1.0],
        marker_rotation_cam: rotation_cam.scaled_axis().into(),
        hand_in_base_m: (position + offset).into(),
        marker_rotation_base: rotation_base.scaled_axis().into(),
        inclination_x_rad: ix,
        inclination_y_rad: iy,
        reprojection_error_px: 0.3 * noise_scale,
        alternate_reprojection_error_px: 3.0,
        ambiguity_ratio: 0.1,
        marker_size_px: 40.0,
        confidence: 0.9,
        position_std_cam_m: std_cam_m,
        ..HandObservation::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shorter_no_person_run_is_the_longer_ones_start() {
        let config =
            WorkcellConfig::load(&WorkcellConfig::shipped_path()).unwrap_or_else(|e| panic!("{e}"));
        let model = MeasurementModel::default();
        let world = World::new(config, &model, 3).unwrap_or_else(|e| panic!("{e}"));
        let long = no_person_progress(&world, &model, 3, NO_PERSON_INDEX, 12.0);
        let short = run_path(&world, None, &model, 3, 7.0).progress;
        assert_eq!(short.samples(), &long.samples()[..short.samples().len()]);
        // And the arm got on with its task in that time.
        assert!(
            long.last().is_some_and(|l| l.progress_m > 0.5),
            "{:?}",
            long.last()
        );
    }
}
