//! `--bench-monitor N`: the cost of the whole-body monitoring per cycle on this machine — the
//! supervisor's whole update (trust checks, person model, separation, `S_p`, modes) and the
//! separation alone — over N cycles of a hand moving past the arm at 1 m/s, the arm running.

use std::time::Instant;

use nalgebra::Vector3;
use serde::Serialize;

use glide_separation::{min_separation, person_capsules};
use glide_supervisor::{Inputs, ModeMachine, SERVO_CENTRE_RAD};
use ipc_types::{HandObservation, ObservationStatus, RobotMode, RobotState, Stamp, WearableState};

use crate::lockstep::World;
use crate::paths::{MarkerTruth, marker_rotation_base, person_axis};

/// Percentiles of one measured call, microseconds.
#[derive(Debug, Clone, Serialize)]
pub struct Timing {
    /// What was timed.
    pub what: &'static str,
    /// Calls.
    pub calls: usize,
    /// p50, p99, p99.9 and max, µs.
    pub p50_us: f64,
    /// p99.
    pub p99_us: f64,
    /// p99.9.
    pub p999_us: f64,
    /// max.
    pub max_us: f64,
}

fn timing(what: &'static str, mut ns: Vec<u64>) -> Timing {
    ns.sort_unstable();
    let q = |p: f64| glide_report::stats::nearest_rank(&ns, p).map_or(f64::NAN, |v| v as f64 / 1e3);
    Timing {
        what,
        calls: ns.len(),
        p50_us: q(0.5),
        p99_us: q(0.99),
        p999_us: q(0.999),
        max_us: q(1.0),
    }
}

/// Times `cycles` supervisor updates and separations.
pub fn bench_monitor(world: &World, cycles: usize) -> anyhow::Result<Vec<Timing>> {
    let cfg = &world.config;
    let mut machine = ModeMachine::new(
        cfg.safety,
        cfg.monitor_model(),
        cfg.markers.hand.hand_offset_marker_m,
    )?;
    let q0 = cfg.robot.initial_q_rad;
    let tcp = world.body.arm().forward(&q0).translation.vector;
    let dt_ns = (world.dt_s * 1e9) as u64;
    let (mut update_ns, mut separation_ns) =
        (Vec::with_capacity(cycles), Vec::with_capacity(cycles));
    let inclinations = (0.349, 0.698, 0.0);
    let rotation_base = marker_rotation_base(&world.camera.rotation_base, inclinations);
    let rotation_cam = world.camera.rotation_base.inverse() * rotation_base;
    for k in 0..cycles {
        let now = 10_000_000_000 + k as u64 * dt_ns;
        let t = k as f64 * world.dt_s;
        // The hand sweeps past the tool at 1 m/s, 0.35 m in front of it, back and forth.
        let y = ((t * 1.0) % 1.2 - 0.6).abs() - 0.3;
        let marker = tcp + Vector3::new(0.35, y, 0.0);
        let capture = now - now % 33_333_333;
        let hand = HandObservation {
            stamp: Stamp {
                origin_capture_ns: capture,
                publish_ns: capture,
                ..Stamp::default()
            },
            status: ObservationStatus::Visible as u32,
            visible: 1,
            hand_in_base_m: marker.into(),
            marker_rotation_base: rotation_base.scaled_axis().into(),
            marker_rotation_cam: rotation_cam.scaled_axis().into(),
            marker_in_cam_m: [0.0, 0.0, 1.0],
            confidence: 0.9,
            reprojection_error_px: 0.3,
            ..HandObservation::default()
        };
        let q: [f64; 6] = std::array::from_fn(|i| q0[i] + 0.1 * (t * 0.5).sin());
        let robot = RobotState {
            stamp: Stamp {
                publish_ns: now,
                ..Stamp::default()
            },
            mode: RobotMode::Running as u32,
            q_rad: q,
            qd_rad_s: [0.05; 6],
            tcp_in_base_m: world.body.arm().forward(&q).translation.vector.into(),
            ..RobotState::default()
        };
        let wearable = WearableState {
            stamp: Stamp {
                publish_ns: now,
                ..Stamp::default()
            },
            servo_angle_rad: [SERVO_CENTRE_RAD; 2],
            link_up: 1,
            ..WearableState::default()
        };
        let started = Instant::now();
        let verdict = machine.update(&Inputs {
            now_ns: now,
            hand: Some(&hand),
            robot: Some(&robot),
            wearable: Some(&wearable),
            override_active: false,
        });
        update_ns.push(started.elapsed().as_nanos() as u64);
        std::hint::black_box(verdict);
        let axis = person_axis(
            &world.person,
            &world.camera.rotation_base,
            &MarkerTruth {
                position_base_m: marker,
                inclinations,
                occluded: false,
            },
        );
        let started = Instant::now();
        let s = min_separation(
            &world.body.capsules(&q),
            &person_capsules(&world.person, &axis, 0.02),
        );
        separation_ns.push(started.elapsed().as_nanos() as u64);
        std::hint::black_box(s);
    }
    Ok(vec![
        timing(
            "supervisor update (trust checks, person model, filter, separation twice, S_p, modes)",
            update_ns,
        ),
        timing(
            "separation alone (9 arm x 2 person capsules, forward kinematics)",
            separation_ns,
        ),
    ])
}
