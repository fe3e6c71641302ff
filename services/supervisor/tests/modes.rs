//! The mode machine (`glide_supervisor::modes`) judged with the shipped workcell config: the
//! paper's four modes on the whole-body separation, FDCM entry, hysteresis and deliberate
//! release, and the trust checks on every input. Integration tests because the shipped config
//! is composed by `glide-runtime`, which sits above this logic crate.

use glide_config::WorkcellConfig;
use glide_separation::MonitorModel;
use glide_supervisor::SERVO_CENTRE_RAD;
use glide_supervisor::modes::*;
use ipc_types::Stamp;
use ipc_types::fdcm_reason::*;
use ipc_types::{
    HandObservation, ObservationStatus, RobotMode, RobotState, SafetyMode, WearableState,
};
use nalgebra::{UnitQuaternion, Vector3};

const T0: u64 = 10_000_000_000; // 10 s of monotonic time
const MS: u64 = 1_000_000;

/// The shipped config's parameters and models, with the dwell of the deliberate release
/// set to 0 (the tests below step a few ms at a time; the dwell has its own test).
fn shipped() -> (SafetyParams, MonitorModel, [f64; 6]) {
    let (safety, mut model, q) = shipped_as_is();
    model.ssm.release_dwell_s = 0.0;
    (safety, model, q)
}

/// The shipped config's parameters and models as they are.
fn shipped_as_is() -> (SafetyParams, MonitorModel, [f64; 6]) {
    let config = match WorkcellConfig::load(&WorkcellConfig::shipped_path()) {
        Ok(c) => c,
        Err(e) => panic!("{e}"),
    };
    (
        config.safety,
        config.monitor_model(),
        config.robot.initial_q_rad,
    )
}

fn machine() -> ModeMachine {
    let (safety, model, _) = shipped();
    match ModeMachine::new(safety, model, [0.0; 3]) {
        Ok(m) => m,
        Err(e) => panic!("shipped params rejected: {e}"),
    }
}

/// The marker face up with the forearm along base +y (the marker's x along base −y).
fn face_up_rotation() -> [f64; 3] {
    [0.0, 0.0, -std::f64::consts::FRAC_PI_2]
}

/// A visible, confident hand captured at `capture_ns`, its marker at `p` (base frame),
/// face up, the forearm along base y.
fn hand_at_point(p: [f64; 3], capture_ns: u64) -> HandObservation {
    HandObservation {
        stamp: Stamp {
            origin_capture_ns: capture_ns,
            publish_ns: capture_ns,
            ..Stamp::default()
        },
        status: ObservationStatus::Visible as u32,
        visible: 1,
        hand_in_base_m: p,
        marker_rotation_base: face_up_rotation(),
        // The camera's rotation is whatever these two imply; with the servos centred the
        // person model uses marker_rotation_base alone.
        marker_rotation_cam: [std::f64::consts::PI, 0.0, 0.0],
        marker_in_cam_m: [0.0, 0.0, 1.0],
        confidence: 0.9,
        ..HandObservation::default()
    }
}

/// A hand whose person model is `d` from the arm at the shipped initial joints: the
/// marker straight below the TCP, lowered until the forearm's capsule is `d` below the
/// tool's (valid to about 0.45 m, beyond which the base would be nearer).
fn hand_at(d: f64, capture_ns: u64) -> HandObservation {
    let (_, model, q) = shipped();
    let tcp = model.arm.arm().forward(&q).translation.vector;
    let probe = |z: f64| {
        let axis = glide_separation::forearm_axis(
            &model.person,
            Vector3::new(tcp.x, tcp.y, z),
            &UnitQuaternion::from_scaled_axis(Vector3::from(face_up_rotation())),
        );
        let person = glide_separation::person_capsules(
            &model.person,
            &axis,
            model.person.margin_m(0.0, [0.0; 3], false),
        );
        glide_separation::min_separation(&model.arm.capsules(&q), &person)
    };
    let z0 = tcp.z - 0.3;
    let z = z0 + (probe(z0).separation_m - d);
    let placed = probe(z);
    // Without a tool the tool's capsule is a sphere at the flange, where wrist 3 ends.
    assert!(
        matches!(
            placed.arm_link,
            glide_separation::ArmLink::Tool | glide_separation::ArmLink::Wrist3
        ),
        "d = {d}: {placed:?}"
    );
    assert!(
        (placed.separation_m - d).abs() < 1e-12,
        "d = {d}: {placed:?}"
    );
    hand_at_point([tcp.x, tcp.y, z], capture_ns)
}

/// The arm at rest at the shipped initial joints.
fn robot_at(publish_ns: u64) -> RobotState {
    let (_, model, q) = shipped();
    RobotState {
        stamp: Stamp {
            publish_ns,
            ..Stamp::default()
        },
        mode: RobotMode::Running as u32,
        q_rad: q,
        tcp_in_base_m: model.arm.arm().forward(&q).translation.vector.into(),
        ..RobotState::default()
    }
}

/// The wearable's link up, both servos centred, received at `publish_ns`.
fn wearable_at(publish_ns: u64) -> WearableState {
    WearableState {
        stamp: Stamp {
            publish_ns,
            ..Stamp::default()
        },
        servo_angle_rad: [SERVO_CENTRE_RAD; 2],
        link_up: 1,
        ..WearableState::default()
    }
}

fn step(m: &mut ModeMachine, now: u64, d: f64) -> Verdict {
    let h = hand_at(d, now);
    let r = robot_at(now);
    let w = wearable_at(now);
    m.update(&Inputs {
        now_ns: now,
        hand: Some(&h),
        robot: Some(&r),
        wearable: Some(&w),
        override_active: false,
    })
}

fn run(
    m: &mut ModeMachine,
    now: u64,
    h: Option<&HandObservation>,
    r: Option<&RobotState>,
) -> Verdict {
    let w = wearable_at(now);
    m.update(&Inputs {
        now_ns: now,
        hand: h,
        robot: r,
        wearable: Some(&w),
        override_active: false,
    })
}

#[test]
fn mode_boundaries() {
    // With the arm at rest and the hand still, S_p is below d_ACT: the paper's thresholds.
    let e = 1e-9;
    let cases = [
        (0.0, SafetyMode::Critical),
        (0.05, SafetyMode::Critical),
        (0.10 - e, SafetyMode::Critical),
        (0.10 + e, SafetyMode::Avoid),
        (0.20, SafetyMode::Avoid),
        (0.30 - e, SafetyMode::Avoid),
        (0.30 + e, SafetyMode::Free),
        (0.45, SafetyMode::Free),
    ];
    for (d, want) in cases {
        // A fresh machine each time, so no hysteresis from the previous case.
        let v = step(&mut machine(), T0, d);
        assert_eq!(v.mode, want, "d = {d}");
        assert!(
            v.d_ro_m.is_some_and(|got| (got - d).abs() < 1e-11),
            "d = {d}: {:?}",
            v.d_ro_m
        );
        let a = v
            .assessment
            .unwrap_or_else(|| panic!("no assessment at d = {d}"));
        assert_eq!(a.fdcm_threshold_m, 0.10, "d = {d}: {:?}", a.terms);
        assert!(matches!(
            a.separation.arm_link,
            glide_separation::ArmLink::Tool | glide_separation::ArmLink::Wrist3
        ));
        let critical = want == SafetyMode::Critical;
        assert_eq!(v.fdcm, critical, "d = {d}");
        assert_eq!(
            v.fdcm_reason,
            if critical { HAND_TOO_CLOSE } else { 0 },
            "d = {d}"
        );
        assert_eq!(v.motors_on, motors_for_mode(want), "d = {d}");
    }
}

#[test]
fn the_whole_arm_is_protected_not_the_tcp() {
    // A forearm held 0.2 m above the middle of the arm's forearm, across it: 0.2 − 0.08
    // (the arm's forearm with its buffer) − 0.065 (the person's, with the margin) = 0.055 m,
    // inside d_ACT, while the TCP is more than d_AT away from the hand.
    let (_, model, q) = shipped();
    let c = model.arm.capsules(&q).capsules[glide_separation::ArmLink::Forearm as usize - 1];
    let mid = (c.a + c.b) / 2.0;
    let marker = mid + Vector3::new(0.0, 0.0, 0.2 + model.person.marker_above_axis_m);
    let h = hand_at_point(marker.into(), T0);
    let r = robot_at(T0);
    let v = run(&mut machine(), T0, Some(&h), Some(&r));
    let a = v.assessment.unwrap_or_else(|| panic!("no assessment"));
    assert_eq!(
        a.separation.arm_link,
        glide_separation::ArmLink::Forearm,
        "{a:?}"
    );
    assert!((a.separation.separation_m - 0.055).abs() < 1e-9, "{a:?}");
    assert_eq!(
        (v.mode, v.fdcm, v.fdcm_reason),
        (SafetyMode::Critical, true, HAND_TOO_CLOSE)
    );
    let tcp = Vector3::from(r.tcp_in_base_m);
    assert!(
        (tcp - marker).norm() > 0.30,
        "the TCP is {} m from the hand",
        (tcp - marker).norm()
    );
    // The closest points lie on the two centre lines' common perpendicular (vertical here).
    let gap = Vector3::from(a.separation.arm_point_base_m)
        - Vector3::from(a.separation.person_point_base_m);
    assert!((gap.norm() - 0.055).abs() < 1e-9 && gap.z < 0.0, "{a:?}");
}

#[test]
fn hysteresis_sequence() {
    // Steps a second apart: the hand moves slowly between them (a jump of 0.16 m in 10 ms
    // would be a 16 m/s hand, and the velocity filter would rightly widen S_p).
    const S: u64 = 1000 * MS;
    let mut m = machine();
    let v = step(&mut m, T0, 0.25);
    assert_eq!(
        (v.mode, v.fdcm, v.fdcm_reason),
        (SafetyMode::Avoid, false, 0)
    );

    let v = step(&mut m, T0 + S, 0.09);
    assert_eq!(
        (v.mode, v.fdcm, v.fdcm_reason),
        (SafetyMode::Critical, true, HAND_TOO_CLOSE)
    );
    assert_eq!(v.fdcm_since_ns, T0 + S);

    // Between d_ACT and d_DCT after being critical: still critical.
    for (k, d) in [(2, 0.12), (3, 0.149), (4, 0.15)] {
        let v = step(&mut m, T0 + k * S, d);
        assert_eq!(
            (v.mode, v.fdcm, v.fdcm_reason),
            (SafetyMode::Critical, true, HAND_TOO_CLOSE),
            "d = {d}"
        );
        assert_eq!(v.motors_on, [true, true]);
        assert_eq!(v.fdcm_since_ns, T0 + S, "d = {d}");
    }

    let v = step(&mut m, T0 + 5 * S, 0.151);
    assert_eq!(
        (v.mode, v.fdcm, v.fdcm_reason),
        (SafetyMode::Avoid, false, 0)
    );
    assert_eq!(v.fdcm_since_ns, 0);
    assert_eq!(v.motors_on, [true, false]);

    // Released: 0.12 is plain avoidance again, no FDCM.
    let v = step(&mut m, T0 + 6 * S, 0.12);
    assert_eq!((v.mode, v.fdcm), (SafetyMode::Avoid, false));
}

#[test]
fn release_is_deliberate_far_still_and_after_the_dwell() {
    // The shipped dwell this time (0.5 s, the figures below).
    let (safety, model, _) = shipped_as_is();
    assert_eq!(model.ssm.release_dwell_s, 0.5);
    let mut m = match ModeMachine::new(safety, model, [0.0; 3]) {
        Ok(m) => m,
        Err(e) => panic!("{e}"),
    };
    const S: u64 = 1000 * MS;
    let v = step(&mut m, T0, 0.05);
    assert_eq!((v.fdcm, v.fdcm_reason), (true, HAND_TOO_CLOSE));
    // Far again, but the arm is being pushed in freedrive (0.1 rad/s on joint 1): no
    // release, however long.
    let mut pushed = robot_at(T0 + S);
    pushed.qd_rad_s[0] = 0.1;
    for k in 1..4 {
        let now = T0 + k * S;
        let h = hand_at(0.35, now);
        let mut r = pushed;
        r.stamp.publish_ns = now;
        let v = run(&mut m, now, Some(&h), Some(&r));
        assert_eq!(
            (v.fdcm, v.fdcm_reason, v.release_pending),
            (true, RELEASE_PENDING, true),
            "{k}"
        );
        assert_eq!(v.mode, SafetyMode::Free, "the mode reflects the separation");
        assert_eq!(v.motors_on, [true, true]);
    }
    // Still now: the dwell starts; just before it ends FDCM holds, at its end it is lifted.
    let t1 = T0 + 4 * S;
    assert!(step(&mut m, t1, 0.35).release_pending);
    assert!(step(&mut m, t1 + 499 * MS, 0.35).fdcm);
    let v = step(&mut m, t1 + 500 * MS, 0.35);
    assert_eq!(
        (v.fdcm, v.fdcm_reason, v.fdcm_since_ns, v.release_pending),
        (false, 0, 0, false)
    );
    // A lost marker is an episode like any other: released only after the dwell too.
    let t2 = t1 + S;
    let r = robot_at(t2);
    assert_eq!(run(&mut m, t2, None, Some(&r)).fdcm_reason, MARKER_LOST);
    // The hand back, still, far: pending for the dwell from its first far update.
    for t in [1, 100, 200, 300, 400, 500] {
        assert_eq!(
            step(&mut m, t2 + t * MS, 0.35).fdcm_reason,
            RELEASE_PENDING,
            "{t} ms"
        );
    }
    assert!(!step(&mut m, t2 + 501 * MS, 0.35).fdcm);
}

#[test]
fn missing_or_untrusted_servo_angles_mean_fdcm_with_their_reason() {
    let h = hand_at(0.30, T0);
    let r = robot_at(T0);
    let judge = |w: Option<&WearableState>| {
        machine().update(&Inputs {
            now_ns: T0,
            hand: Some(&h),
            robot: Some(&r),
            wearable: w,
            override_active: false,
        })
    };
    let v = judge(None);
    assert_eq!(
        (v.mode, v.fdcm_reason, v.d_ro_m),
        (SafetyMode::Critical, SERVO_ANGLES_UNKNOWN, None)
    );
    let mut w = wearable_at(T0);
    w.link_up = 0;
    assert_eq!(judge(Some(&w)).fdcm_reason, SERVO_ANGLES_UNKNOWN);
    let mut w = wearable_at(T0);
    w.servo_angle_rad[1] = f64::NAN;
    assert_eq!(judge(Some(&w)).fdcm_reason, SERVO_ANGLES_UNKNOWN);
    // Older than the hand's age limit (0.2 s): stale.
    let w = wearable_at(T0 - 200 * MS - 1);
    assert_eq!(judge(Some(&w)).fdcm_reason, SERVO_ANGLES_UNKNOWN);
    // From the future: corrupt.
    let w = wearable_at(T0 + 1);
    assert_eq!(judge(Some(&w)).fdcm_reason, SERVO_ANGLES_UNKNOWN | BAD_DATA);
    // Fresh: the separation is computed.
    let w = wearable_at(T0);
    assert!(!judge(Some(&w)).fdcm);
}

#[test]
fn joints_out_of_range_or_nan_are_bad_data_never_a_separation() {
    let h = hand_at(0.30, T0);
    let mut r = robot_at(T0);
    r.q_rad[2] = 7.0; // beyond ±2π
    let v = run(&mut machine(), T0, Some(&h), Some(&r));
    assert_eq!(
        (v.mode, v.fdcm_reason, v.d_ro_m),
        (SafetyMode::Critical, BAD_DATA, None)
    );
    let mut r = robot_at(T0);
    r.q_rad[0] = f64::NAN;
    let v = run(&mut machine(), T0, Some(&h), Some(&r));
    assert_eq!((v.fdcm_reason, v.d_ro_m), (BAD_DATA, None));
}

#[test]
fn a_fast_hand_stops_the_arm_before_d_act() {
    // The hand comes down onto the tool at 1.2 m/s, seen at 30 Hz, the arm at rest. S_p
    // grows with the speed: FDCM comes while d_RO is still above d_ACT.
    let mut m = machine();
    let frame = 33_333_333u64;
    let mut entered = None;
    for k in 0..12u64 {
        let d = 0.40 - 1.2 * (k as f64 * frame as f64 * 1e-9);
        let now = T0 + k * frame;
        let v = step(&mut m, now, d);
        if v.fdcm && entered.is_none() {
            entered = Some((d, v));
        }
    }
    let (d, v) = entered.unwrap_or_else(|| panic!("never FDCM"));
    let a = v.assessment.unwrap_or_else(|| panic!("no assessment"));
    assert!(d > 0.10 + 0.02, "FDCM only at {d} m");
    assert!(
        a.terms.s_p_m > 0.12 && a.fdcm_threshold_m == a.terms.s_p_m,
        "{:?}",
        a.terms
    );
    assert!(a.terms.v_h_m_s > 1.0, "{:?}", a.terms);
    assert_eq!(v.fdcm_reason, HAND_TOO_CLOSE);
}

#[test]
fn a_measured_reaction_beyond_its_bound_is_fdcm() {
    let mut m = machine();
    let h = hand_at(0.30, T0);
    let mut r = robot_at(T0);
    r.stamp.origin_capture_ns = T0 - 400 * MS;
    r.origin_command_sent_ns = T0 - 100 * MS; // 0.3 s from capture to command > 0.15 s
    let v = run(&mut m, T0, Some(&h), Some(&r));
    assert_eq!(v.fdcm_reason, PIPELINE_LATE);
    // A measured 20 ms is taken as T_r's latency.
    let mut m = machine();
    let mut r = robot_at(T0);
    r.stamp.origin_capture_ns = T0 - 40 * MS;
    r.origin_command_sent_ns = T0 - 20 * MS;
    let v = run(&mut m, T0, Some(&h), Some(&r));
    let a = v.assessment.unwrap_or_else(|| panic!("no assessment"));
    assert!(
        !v.fdcm
            && a.latency_measured
            && (a.terms.t_r_s - (1.0 / 30.0 + 0.020 + 0.002)).abs() < 1e-6,
        "{:?}",
        a.terms
    );
}

#[test]
fn hysteresis_survives_a_lost_marker() {
    let mut m = machine();
    step(&mut m, T0, 0.08);
    let r = robot_at(T0 + 10 * MS);
    let v = run(&mut m, T0 + 10 * MS, None, Some(&r));
    assert_eq!(v.mode, SafetyMode::Lost);
    assert_eq!(v.fdcm_reason, MARKER_LOST | HAND_TOO_CLOSE);
    // Back at 0.12: never proven beyond d_DCT, so still critical.
    let v = step(&mut m, T0 + 20 * MS, 0.12);
    assert_eq!(
        (v.mode, v.fdcm_reason),
        (SafetyMode::Critical, HAND_TOO_CLOSE)
    );
    assert_eq!(
        v.fdcm_since_ns, T0,
        "one episode from the first critical update"
    );
}

#[test]
fn stale_robot_state_does_not_release_hysteresis() {
    let mut m = machine();
    step(&mut m, T0, 0.05);
    let now = T0 + 100 * MS;
    let h = hand_at(0.5, now);
    let r = robot_at(T0); // 100 ms old > 50 ms
    let v = run(&mut m, now, Some(&h), Some(&r));
    assert_eq!(v.mode, SafetyMode::Critical);
    assert_eq!(v.fdcm_reason, ROBOT_STATE_STALE | HAND_TOO_CLOSE);
    assert!(m.too_close_latched());
    // A fresh robot state at the same far distance releases it.
    let v = step(&mut m, now + MS, 0.5);
    assert_eq!((v.mode, v.fdcm), (SafetyMode::Free, false));
}

#[test]
fn hand_age_limit() {
    // max_hand_age_s = 0.2: an age of exactly 200 ms is fresh, 1 ns more is stale.
    let now = T0 + 200 * MS;
    let r = robot_at(now);

    let mut m = machine();
    let h = hand_at(0.5, T0);
    let v = run(&mut m, now, Some(&h), Some(&r));
    assert_eq!((v.mode, v.fdcm), (SafetyMode::Free, false));

    let mut m = machine();
    let h = hand_at(0.5, T0 - 1);
    let v = run(&mut m, now, Some(&h), Some(&r));
    assert_eq!(v.mode, SafetyMode::Lost);
    assert_eq!(v.fdcm_reason, HAND_STALE);
    assert_eq!(v.motors_on, [true, true]);
    assert_eq!(v.hand_in_base_m, None);
    assert_eq!(v.d_ro_m, None);
    assert_eq!(v.tcp_in_base_m, Some(robot_at(0).tcp_in_base_m));
}

#[test]
fn hand_age_is_from_capture_not_publish() {
    let mut m = machine();
    let now = T0 + 300 * MS;
    let mut h = hand_at(0.5, T0); // captured 300 ms ago ...
    h.stamp.publish_ns = now; // ... though just published
    let r = robot_at(now);
    let v = run(&mut m, now, Some(&h), Some(&r));
    assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Lost, HAND_STALE));
}

#[test]
fn robot_state_age_limit_and_absence() {
    // max_robot_state_age_s = 0.05.
    let now = T0 + 50 * MS;
    let h = hand_at(0.5, now);

    let r = robot_at(T0);
    let v = run(&mut machine(), now, Some(&h), Some(&r));
    assert_eq!(
        (v.mode, v.fdcm),
        (SafetyMode::Free, false),
        "exactly 50 ms is fresh"
    );

    let r = robot_at(T0 - 1);
    let v = run(&mut machine(), now, Some(&h), Some(&r));
    assert_eq!(v.fdcm_reason, ROBOT_STATE_STALE);
    // The hand is known but the distance is not: the worst case.
    assert_eq!(v.mode, SafetyMode::Critical);
    assert_eq!((v.d_ro_m, v.tcp_in_base_m), (None, None));
    assert_eq!(v.hand_in_base_m, Some(h.hand_in_base_m));
    assert_eq!(v.motors_on, [true, true]);

    let v = run(&mut machine(), now, Some(&h), None);
    assert_eq!(
        (v.mode, v.fdcm_reason),
        (SafetyMode::Critical, ROBOT_STATE_STALE)
    );

    // Neither input: Lost, with both reasons.
    let v = run(&mut machine(), now, None, None);
    assert_eq!((v.mode, v.fdcm), (SafetyMode::Lost, true));
    assert_eq!(v.fdcm_reason, MARKER_LOST | ROBOT_STATE_STALE);
    assert_eq!(v.fdcm_since_ns, now);
}

#[test]
fn nan_in_hand_is_bad_data() {
    let r = robot_at(T0);
    let mut h = hand_at(0.5, T0);
    h.hand_in_base_m[2] = f64::NAN;
    let v = run(&mut machine(), T0, Some(&h), Some(&r));
    assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Lost, BAD_DATA));
    assert_eq!(v.hand_in_base_m, None);

    // A field the distance does not use still condemns the message.
    let mut h = hand_at(0.5, T0);
    h.reprojection_error_px = f64::INFINITY;
    let v = run(&mut machine(), T0, Some(&h), Some(&r));
    assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Lost, BAD_DATA));

    let mut h = hand_at(0.5, T0);
    h.confidence = f64::NAN;
    let v = run(&mut machine(), T0, Some(&h), Some(&r));
    assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Lost, BAD_DATA));
}

#[test]
fn nan_in_robot_state_is_bad_data() {
    let h = hand_at(0.5, T0);
    let mut r = robot_at(T0);
    r.tcp_in_base_m[0] = f64::NAN;
    let v = run(&mut machine(), T0, Some(&h), Some(&r));
    assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Critical, BAD_DATA));
    assert_eq!(v.tcp_in_base_m, None);

    let mut r = robot_at(T0);
    r.qd_rad_s[4] = f64::NEG_INFINITY;
    let v = run(&mut machine(), T0, Some(&h), Some(&r));
    assert_eq!(v.fdcm_reason, BAD_DATA);

    let mut r = robot_at(T0);
    r.mode = 0; // not a RobotMode
    let v = run(&mut machine(), T0, Some(&h), Some(&r));
    assert_eq!(v.fdcm_reason, BAD_DATA);
}

#[test]
fn overflowing_distance_is_bad_data() {
    let h = hand_at_point([1e200, 1e200, 0.0], T0);
    let r = robot_at(T0);
    let v = run(&mut machine(), T0, Some(&h), Some(&r));
    assert_eq!(v.d_ro_m, None);
    assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Critical, BAD_DATA));
}

#[test]
fn status_values() {
    let r = robot_at(T0);

    let mut h = hand_at(0.5, T0);
    h.status = 42;
    let v = run(&mut machine(), T0, Some(&h), Some(&r));
    assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Lost, BAD_DATA));

    // Not detected, reported properly: a lost marker.
    let h = HandObservation {
        stamp: Stamp {
            origin_capture_ns: T0,
            ..Stamp::default()
        },
        status: ObservationStatus::NotDetected as u32,
        ..HandObservation::default()
    };
    let v = run(&mut machine(), T0, Some(&h), Some(&r));
    assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Lost, MARKER_LOST));
    assert_eq!(v.motors_on, [true, true]);

    let mut h2 = h;
    h2.status = ObservationStatus::PoseRejected as u32;
    let v = run(&mut machine(), T0, Some(&h2), Some(&r));
    assert_eq!(v.fdcm_reason, MARKER_LOST);
    // Two markers with the hand's id: neither is the hand for sure.
    h2.status = ObservationStatus::Duplicated as u32;
    let v = run(&mut machine(), T0, Some(&h2), Some(&r));
    assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Lost, MARKER_LOST));
    // The camera moved since its calibration: its own reason.
    h2.status = ObservationStatus::CameraMoved as u32;
    let v = run(&mut machine(), T0, Some(&h2), Some(&r));
    assert_eq!(
        (v.mode, v.fdcm_reason),
        (SafetyMode::Lost, ipc_types::fdcm_reason::CAMERA_MOVED)
    );

    // Flag and status disagree: corrupt.
    let mut h = hand_at(0.5, T0);
    h.visible = 0;
    let v = run(&mut machine(), T0, Some(&h), Some(&r));
    assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Lost, BAD_DATA));
    let mut h = hand_at(0.5, T0);
    h.status = ObservationStatus::NotDetected as u32;
    let v = run(&mut machine(), T0, Some(&h), Some(&r));
    assert_eq!(v.fdcm_reason, BAD_DATA);
}

#[test]
fn low_confidence_is_lost() {
    let r = robot_at(T0);
    let mut h = hand_at(0.5, T0);
    h.confidence = 0.1; // exactly min_confidence: accepted
    let v = run(&mut machine(), T0, Some(&h), Some(&r));
    assert_eq!((v.mode, v.fdcm), (SafetyMode::Free, false));
    h.confidence = 0.099;
    let v = run(&mut machine(), T0, Some(&h), Some(&r));
    assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Lost, MARKER_LOST));
    h.confidence = 1.5; // outside the documented [0, 1]
    let v = run(&mut machine(), T0, Some(&h), Some(&r));
    assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Lost, BAD_DATA));
}

#[test]
fn no_hand_is_lost_with_both_motors() {
    let r = robot_at(T0);
    let v = run(&mut machine(), T0, None, Some(&r));
    assert_eq!(
        (v.mode, v.fdcm, v.fdcm_reason),
        (SafetyMode::Lost, true, MARKER_LOST)
    );
    assert_eq!(v.motors_on, [true, true]);
    assert_eq!(v.tcp_in_base_m, Some(robot_at(0).tcp_in_base_m));
}

#[test]
fn override_forces_fdcm_whatever_the_distance() {
    let mut m = machine();
    let h = hand_at(0.45, T0);
    let r = robot_at(T0);
    let w = wearable_at(T0);
    let v = m.update(&Inputs {
        now_ns: T0,
        hand: Some(&h),
        robot: Some(&r),
        wearable: Some(&w),
        override_active: true,
    });
    assert_eq!(v.mode, SafetyMode::Free, "the mode still reflects the hand");
    assert_eq!((v.fdcm, v.fdcm_reason), (true, OVERRIDE));
    assert_eq!(v.motors_on, [true, true], "every FDCM drives both motors");
    assert_eq!(v.fdcm_since_ns, T0);
    assert!(v.d_ro_m.is_some_and(|d| (d - 0.45).abs() < 1e-11));

    let v = step(&mut m, T0 + MS, 0.45);
    assert_eq!(
        (v.fdcm, v.fdcm_since_ns, v.motors_on),
        (false, 0, [false, false]),
        "released with the override"
    );
}

#[test]
fn time_going_backwards_is_bad_data() {
    let mut m = machine();
    step(&mut m, T0, 0.5);
    // The clock steps back 1 ms (messages stamped at that earlier time too).
    let v = step(&mut m, T0 - MS, 0.5);
    assert!(v.fdcm);
    assert_ne!(v.fdcm_reason & BAD_DATA, 0);
    // fdcm_since never goes below the highest clock seen.
    assert_eq!(v.fdcm_since_ns, T0);

    // A hand older than one already used, at a clock that is fine.
    let mut m = machine();
    step(&mut m, T0, 0.5);
    let h = hand_at(0.5, T0 - MS);
    let r = robot_at(T0 + MS);
    let v = run(&mut m, T0 + MS, Some(&h), Some(&r));
    assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Lost, BAD_DATA));

    // A robot state from the future.
    let mut m = machine();
    let h = hand_at(0.5, T0);
    let r = robot_at(T0 + 1);
    let v = run(&mut m, T0, Some(&h), Some(&r));
    assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Critical, BAD_DATA));

    // A clock of 0 ("not set").
    let v = run(&mut machine(), 0, None, None);
    assert_ne!(v.fdcm_reason & BAD_DATA, 0);
    assert_eq!(v.fdcm_since_ns, 1, "0 would read as 'not in FDCM'");
}

#[test]
fn unset_stamps_are_stale() {
    let h = hand_at(0.5, 0);
    let r = robot_at(0);
    let v = run(&mut machine(), T0, Some(&h), Some(&r));
    assert_eq!(v.mode, SafetyMode::Lost);
    assert_eq!(v.fdcm_reason, HAND_STALE | ROBOT_STATE_STALE);
}

#[test]
fn fdcm_since_constant_across_an_episode_and_reset_after() {
    let mut m = machine();
    assert_eq!(step(&mut m, T0, 0.5).fdcm_since_ns, 0);
    // Episode 1: too close, then the marker is lost, then too close again — one episode,
    // whatever the reasons in between.
    assert_eq!(step(&mut m, T0 + MS, 0.05).fdcm_since_ns, T0 + MS);
    let r = robot_at(T0 + 2 * MS);
    let v = run(&mut m, T0 + 2 * MS, None, Some(&r));
    assert_eq!(v.fdcm_since_ns, T0 + MS);
    assert_eq!(step(&mut m, T0 + 3 * MS, 0.12).fdcm_since_ns, T0 + MS);
    // Released.
    let v = step(&mut m, T0 + 4 * MS, 0.2);
    assert_eq!((v.fdcm, v.fdcm_reason, v.fdcm_since_ns), (false, 0, 0));
    // Episode 2 starts afresh.
    assert_eq!(step(&mut m, T0 + 5 * MS, 0.01).fdcm_since_ns, T0 + 5 * MS);
    assert_eq!(step(&mut m, T0 + 6 * MS, 0.01).fdcm_since_ns, T0 + 5 * MS);
}

#[test]
fn motors_per_mode_table() {
    assert_eq!(motors_for_mode(SafetyMode::Free), [false, false]);
    assert_eq!(motors_for_mode(SafetyMode::Avoid), [true, false]);
    assert_eq!(motors_for_mode(SafetyMode::Critical), [true, true]);
    assert_eq!(motors_for_mode(SafetyMode::Lost), [true, true]);
    // And the verdicts carry them.
    assert_eq!(step(&mut machine(), T0, 0.5).motors_on, [false, false]);
    assert_eq!(step(&mut machine(), T0, 0.2).motors_on, [true, false]);
    assert_eq!(step(&mut machine(), T0, 0.05).motors_on, [true, true]);
    assert_eq!(run(&mut machine(), T0, None, None).motors_on, [true, true]);
}

#[test]
fn every_fdcm_has_a_reason() {
    let mut m = machine();
    let h_lost = HandObservation::default();
    for (k, d) in [0.5, 0.2, 0.05, 0.12, 0.2, f64::NAN, 0.3]
        .into_iter()
        .enumerate()
    {
        let now = T0 + k as u64 * MS;
        let v = if d.is_nan() {
            run(&mut m, now, Some(&h_lost), None)
        } else {
            step(&mut m, now, d)
        };
        assert_eq!(v.fdcm, v.fdcm_reason != 0, "step {k}");
        assert_eq!(v.fdcm, v.fdcm_since_ns != 0, "step {k}");
    }
}

#[test]
fn param_validation() {
    let ok = shipped().0;
    assert_eq!(ok.validate(), Ok(()));
    let bad = |f: fn(&mut SafetyParams)| {
        let mut p = ok;
        f(&mut p);
        p.validate().err().map(|e| (e.field, e.found))
    };
    let named = |field: &str, found: &str| Some((format!("safety.{field}"), found.to_string()));
    assert_eq!(bad(|p| p.d_act_m = 0.0), named("d_act_m", "0"));
    assert_eq!(
        bad(|p| p.d_dct_m = p.d_act_m),
        named("d_dct_m", &ok.d_act_m.to_string())
    );
    assert_eq!(
        bad(|p| p.d_at_m = p.d_act_m / 2.0),
        named("d_act_m", &ok.d_act_m.to_string())
    );
    assert_eq!(
        bad(|p| p.max_hand_age_s = f64::INFINITY),
        named("max_hand_age_s", "inf")
    );
    assert_eq!(bad(|p| p.d_at_m = f64::NAN), named("d_at_m", "NaN"));
    assert_eq!(
        bad(|p| p.max_robot_state_age_s = -0.01),
        named("max_robot_state_age_s", "-0.01")
    );
    assert_eq!(
        bad(|p| p.min_confidence = 1.0),
        named("min_confidence", "1")
    );
    assert_eq!(
        bad(|p| p.marker_lost_grace_s = -0.01),
        named("marker_lost_grace_s", "-0.01")
    );
    assert_eq!(
        bad(|p| p.marker_lost_grace_s = f64::NAN),
        named("marker_lost_grace_s", "NaN")
    );
    assert_eq!(
        bad(|p| p.marker_lost_grace_s = p.max_hand_age_s * 2.0),
        named(
            "marker_lost_grace_s",
            &(ok.max_hand_age_s * 2.0).to_string()
        )
    );
    assert_eq!(
        bad(|p| p.min_confidence = -0.1),
        named("min_confidence", "-0.1")
    );
    // d_DCT beyond d_AT is allowed (rules are only relative to d_ACT).
    assert_eq!(bad(|p| p.d_dct_m = p.d_at_m + 0.05), None);
    assert!(
        ModeMachine::new(
            SafetyParams {
                d_act_m: -1.0,
                ..ok
            },
            shipped().1,
            [0.0; 3]
        )
        .is_err()
    );
    // The message names the field and the rule.
    let msg = SafetyParams {
        d_dct_m: 0.05,
        ..ok
    }
    .validate()
    .err()
    .map(|e| e.to_string())
    .unwrap_or_default();
    assert!(
        msg.contains("safety.d_dct_m = 0.05") && msg.contains("more than safety.d_act_m"),
        "{msg}"
    );
}

#[test]
fn a_late_frame_places_the_forearm_with_the_servo_angles_of_its_capture() {
    // Frames are 80 ms old when judged (a webcam's latency); meanwhile both servos turned
    // 0.5 rad. The person model must take the angles the frame was seen with, so the person
    // comes out where they would be had the servos not moved since; the angles now would
    // turn the forearm 0.5 rad.
    let judge = |turned: bool| {
        let mut m = machine();
        let capture = T0 - 80 * MS;
        let mut v = None;
        for k in 0..=10u64 {
            let now = T0 - 100 * MS + k * 10 * MS;
            let mut w = wearable_at(now);
            if turned && now > capture {
                let turn = 0.5 * (now - capture) as f64 / (80 * MS) as f64;
                w.servo_angle_rad = [SERVO_CENTRE_RAD + turn, SERVO_CENTRE_RAD - turn];
            }
            // The frame arrives only now, 80 ms after its capture.
            let h = hand_at(0.30, capture);
            let r = robot_at(now);
            v = Some(m.update(&Inputs {
                now_ns: now,
                hand: (k == 10).then_some(&h),
                robot: Some(&r),
                wearable: Some(&w),
                override_active: false,
            }));
        }
        let at_capture = m.servo_angles_at(capture);
        let person = v
            .and_then(|v| v.assessment)
            .map(|a| (a.separation.separation_m, a.separation.person_point_base_m));
        (person, at_capture)
    };
    let (still, still_angles) = judge(false);
    let (turned, turned_angles) = judge(true);
    assert_eq!(still_angles, Some([SERVO_CENTRE_RAD; 2]));
    assert_eq!(turned_angles, Some([SERVO_CENTRE_RAD; 2]));
    let (Some(still), Some(turned)) = (still, turned) else {
        panic!("no separation: {still:?} {turned:?}");
    };
    assert!(
        (still.0 - turned.0).abs() < 1e-9 && (still.1 - turned.1).norm() < 1e-9,
        "d_RO and the person's closest point {still:?} with the servos still, {turned:?} with them turned since the capture"
    );
}

/// An observation captured at `capture_ns` that says the marker was not found.
fn not_found_at(capture_ns: u64) -> HandObservation {
    HandObservation {
        stamp: Stamp {
            origin_capture_ns: capture_ns,
            publish_ns: capture_ns,
            ..Stamp::default()
        },
        status: ObservationStatus::NotDetected as u32,
        ..HandObservation::default()
    }
}

/// The machine of the shipped config with `safety.marker_lost_grace_s` = `grace_s`.
fn machine_with_grace(grace_s: f64) -> ModeMachine {
    let (mut safety, model, _) = shipped();
    safety.marker_lost_grace_s = grace_s;
    ModeMachine::new(safety, model, [0.0; 3]).expect("valid")
}

#[test]
fn one_lost_frame_is_bridged_with_a_longer_reaction_and_a_second_is_fdcm() {
    const FRAME: u64 = 33_333_333;
    let mut m = machine_with_grace(0.05);
    let far = step(&mut m, T0, 0.40);
    assert!(!far.fdcm, "{far:?}");
    let seen_t_r = far.assessment.expect("assessed").terms.t_r_s;
    // The next frame lost: bridged by the one before, its mode and motors kept, S_p's reaction
    // time longer by the frame unseen.
    let t1 = T0 + FRAME;
    let lost = not_found_at(t1);
    let v = run(&mut m, t1 + MS, Some(&lost), Some(&robot_at(t1 + MS)));
    assert_eq!(
        (v.mode, v.fdcm, v.fdcm_reason),
        (SafetyMode::Free, false, 0)
    );
    assert!(v.marker_bridged && v.hand_in_base_m.is_some());
    let t_r = v.assessment.expect("assessed").terms.t_r_s;
    assert!(
        (t_r - seen_t_r - FRAME as f64 * 1e-9).abs() < 1e-6,
        "{t_r} vs {seen_t_r}"
    );
    // The frame after it lost too: 67 ms since the hand was seen, beyond the grace.
    let t2 = t1 + FRAME;
    let v = run(
        &mut m,
        t2 + MS,
        Some(&not_found_at(t2)),
        Some(&robot_at(t2 + MS)),
    );
    assert_eq!(
        (v.mode, v.fdcm, v.fdcm_reason),
        (SafetyMode::Lost, true, MARKER_LOST)
    );
    assert!(!v.marker_bridged);
    assert_eq!(v.motors_on, [true, true]);
}

#[test]
fn a_bridged_frame_adds_the_hands_unseen_motion_to_s_p() {
    const FRAME: u64 = 33_333_333;
    // A hand well clear, moving toward the arm at 0.15 m/s: while a frame is unseen it is taken
    // to move at the unmonitored person's speed (1.6 m/s) at least, over the reaction time
    // grown by the frame.
    let mut m = machine_with_grace(0.05);
    let mut last = None;
    for k in 0..6u64 {
        let t = T0 + k * FRAME;
        last = Some(step(&mut m, t, 0.45 - 0.005 * k as f64));
    }
    let seen = last.expect("stepped");
    let a = seen.assessment.expect("assessed");
    assert!(!seen.fdcm, "{seen:?}");
    let t = T0 + 6 * FRAME;
    let v = run(
        &mut m,
        t + MS,
        Some(&not_found_at(t)),
        Some(&robot_at(t + MS)),
    );
    let b = v.assessment.expect("bridged: assessed");
    assert!(v.marker_bridged);
    let onset = shipped().1.ssm.onset_hand_speed_m_s;
    assert!(a.terms.v_h_m_s < onset, "{:?}", a.terms);
    assert_eq!(b.terms.v_h_m_s, onset);
    assert!(
        (b.terms.s_h_m - onset * (b.terms.t_r_s + b.terms.t_s_s)).abs() < 1e-9,
        "{:?}",
        b.terms
    );
    assert!(
        b.terms.s_p_m > a.terms.s_p_m + 0.05,
        "S_p {} -> {}",
        a.terms.s_p_m,
        b.terms.s_p_m
    );
    // Which is what the threshold max(d_ACT, S_p) compares the separation with.
    assert_eq!(b.fdcm_threshold_m, b.terms.s_p_m.max(0.10));
    assert!(!v.fdcm && b.separation.separation_m > b.fdcm_threshold_m);

    // A hand nearer than that threshold: its lost frame is a lost marker, as the paper has it
    // (mode 4, MARKER_LOST), not a close hand, and no latch is set.
    let mut m = machine_with_grace(0.05);
    let near = step(&mut m, T0, 0.25);
    assert!(!near.fdcm, "{near:?}");
    let t1 = T0 + FRAME;
    let v = run(&mut m, t1, Some(&not_found_at(t1)), Some(&robot_at(t1)));
    assert_eq!(
        (v.mode, v.fdcm, v.fdcm_reason, v.marker_bridged),
        (SafetyMode::Lost, true, MARKER_LOST, false)
    );
    assert!(!m.too_close_latched());
}

#[test]
fn only_a_plain_lost_frame_is_bridged_and_never_with_no_grace() {
    const FRAME: u64 = 33_333_333;
    let t1 = T0 + FRAME;
    // The paper's rule: no grace, FDCM at the first lost frame.
    let mut m = machine_with_grace(0.0);
    step(&mut m, T0, 0.40);
    let v = run(&mut m, t1, Some(&not_found_at(t1)), Some(&robot_at(t1)));
    assert_eq!((v.mode, v.fdcm_reason), (SafetyMode::Lost, MARKER_LOST));
    // The camera moved, a malformed frame, a stale one: each FDCM at once, whatever the grace.
    let mut moved = not_found_at(t1);
    moved.status = ObservationStatus::CameraMoved as u32;
    let mut nan = not_found_at(t1);
    nan.confidence = f64::NAN;
    nan.marker_in_cam_m = [f64::NAN; 3];
    for (what, h, now) in [
        ("camera moved", moved, t1),
        ("malformed", nan, t1),
        ("stale", not_found_at(t1), t1 + 300 * MS),
    ] {
        let mut m = machine_with_grace(0.05);
        step(&mut m, T0, 0.40);
        let v = run(&mut m, now, Some(&h), Some(&robot_at(now)));
        assert!(v.fdcm && !v.marker_bridged, "{what}: {v:?}");
    }
    // No hand message at all is no lost frame to bridge.
    let mut m = machine_with_grace(0.05);
    step(&mut m, T0, 0.40);
    let v = run(&mut m, t1, None, Some(&robot_at(t1)));
    assert_eq!(v.fdcm_reason, MARKER_LOST);
    // A hand lost and found again: a lost frame is bridged only by the hand the monitor
    // holds, never by one from before the loss.
    let mut m = machine_with_grace(0.05);
    step(&mut m, T0, 0.40);
    let t3 = T0 + 3 * FRAME;
    run(&mut m, t3, Some(&not_found_at(t3)), Some(&robot_at(t3)));
    let t4 = t3 + 10 * MS;
    let v = run(&mut m, t4, Some(&not_found_at(t4)), Some(&robot_at(t4)));
    assert!(v.fdcm && !v.marker_bridged, "{v:?}");
}

#[test]
fn a_bridged_frame_never_ends_an_fdcm_episode_or_the_latch() {
    const FRAME: u64 = 33_333_333;
    // The shipped dwell (0.5 s): a hand too close, then seen far for 0.4 s (release pending),
    // then one frame lost and bridged, then seen far again. The bridged frame counts for
    // nothing: the dwell starts again after it, so the release comes 0.5 s after the first
    // frame seen beyond it, not 0.5 s after the hand first went far.
    let (mut safety, model, _) = shipped_as_is();
    safety.marker_lost_grace_s = 0.05;
    let mut m = ModeMachine::new(safety, model, [0.0; 3]).expect("valid");
    assert!(step(&mut m, T0, 0.05).fdcm);
    let mut t = T0;
    for _ in 0..12 {
        t += FRAME;
        let v = step(&mut m, t, 0.45);
        assert!(v.fdcm && v.fdcm_reason == RELEASE_PENDING, "{v:?}");
    }
    t += FRAME;
    let v = run(&mut m, t, Some(&not_found_at(t)), Some(&robot_at(t)));
    assert!(v.marker_bridged && v.fdcm, "{v:?}");
    let seen_again = t + FRAME;
    t = seen_again;
    let released = loop {
        let v = step(&mut m, t, 0.45);
        if !v.fdcm {
            break t;
        }
        t += 10 * MS;
        assert!(t < seen_again + 2_000 * MS, "never released");
    };
    assert!(
        released >= seen_again + 500 * MS,
        "released {:.0} ms after the hand was seen again",
        (released - seen_again) as f64 / 1e6
    );
    // The latch: a close hand latched, its next frame bridged beyond the release distance (a
    // jump no hand makes in a frame, but the rule is what is tested): still latched.
    let mut m = machine_with_grace(0.05);
    step(&mut m, T0, 0.05);
    assert!(m.too_close_latched());
    let t1 = T0 + FRAME;
    run(&mut m, t1, Some(&not_found_at(t1)), Some(&robot_at(t1)));
    assert!(m.too_close_latched());
}
