//! The whole-arm APF step (`glide_control::whole_arm`) on the shipped workcell's arm:
//! integration tests because the shipped config is composed by `glide-runtime`, which sits
//! above this logic crate.

use glide_config::WorkcellConfig;
use glide_control::apf::ApfCase;
use glide_control::whole_arm::{arm_step, closest_point};
use glide_separation::{ArmBody, ArmLink};
use ipc_types::{RobotState, SafetyState};
use nalgebra::{UnitQuaternion, Vector3, Vector6};

fn shipped() -> WorkcellConfig {
    match WorkcellConfig::load(&WorkcellConfig::shipped_path()) {
        Ok(c) => c,
        Err(e) => panic!("{e}"),
    }
}

fn state(body: &ArmBody, q: [f64; 6]) -> RobotState {
    let tcp = body.arm().forward(&q);
    RobotState {
        q_rad: q,
        tcp_in_base_m: tcp.translation.vector.into(),
        tcp_rotation_base: tcp.rotation.scaled_axis().into(),
        ..RobotState::default()
    }
}

#[test]
fn a_hand_over_the_forearm_bends_the_elbow_away_while_the_task_goes_on() {
    let config = shipped();
    let body = config.arm_body();
    let params = glide_control::apf::ApfParams::new(&config.control, &config.safety);
    let q = config.robot.initial_q_rad;
    let r = state(&body, q);
    // The person 0.15 m above the middle of the arm's forearm (horizontal at these joints;
    // the upper arm is vertical, so only the elbow's bend can lower it).
    let forearm = body.capsules(&q).capsules[ArmLink::Forearm as usize - 1];
    let arm_point = (forearm.a + forearm.b) / 2.0 + Vector3::new(0.0, 0.0, forearm.radius_m);
    let person_point = arm_point + Vector3::new(0.0, 0.0, 0.15);
    let s = SafetyState {
        separation_known: 1,
        arm_link: ArmLink::Forearm as u8,
        d_ro_m: 0.15,
        arm_point_base_m: arm_point.into(),
        person_point_base_m: person_point.into(),
        speed_scale: 1.0,
        ..SafetyState::default()
    };
    let closest = closest_point(&s, &body, &r)
        .unwrap_or_else(|e| panic!("malformed: {e}"))
        .unwrap_or_else(|| panic!("none"));
    let tcp = Vector3::from(r.tcp_in_base_m);
    let goal = tcp + Vector3::new(0.0, -0.3, 0.0);
    let hold = UnitQuaternion::from_scaled_axis(Vector3::from(r.tcp_rotation_base));
    let step = arm_step(
        &params,
        &body,
        &glide_ur10::Damping::default(),
        2.0,
        &r,
        Some(&closest),
        1.0,
        goal,
        hold,
    );
    assert!(
        matches!(step.apf.case, ApfCase::AvoidType1 | ApfCase::AvoidType2),
        "{:?}",
        step.apf
    );
    let qd = Vector6::from(step.qd_target_rad_s);
    let elbow_velocity = body.point_jacobian(&q, ArmLink::Forearm, &arm_point) * qd;
    let tcp_velocity = (body.arm().jacobian(&q) * qd)
        .fixed_rows::<3>(0)
        .into_owned();
    // The forearm moves down, away from the hand above it (the elbow bends); the TCP
    // still heads for its goal.
    assert!(elbow_velocity.z < -0.01, "elbow {elbow_velocity:?}");
    assert!(
        tcp_velocity.dot(&(goal - tcp)) > 0.0,
        "tcp {tcp_velocity:?}"
    );
    // Without the repulsion at the elbow (the person known only at the TCP, as in the
    // paper) the elbow would not move away.
    let paper = arm_step(
        &params,
        &body,
        &glide_ur10::Damping::default(),
        2.0,
        &r,
        None,
        1.0,
        goal,
        hold,
    );
    let elbow_paper = body.point_jacobian(&q, ArmLink::Forearm, &arm_point)
        * Vector6::from(paper.qd_target_rad_s);
    assert!(
        elbow_paper.z > elbow_velocity.z + 0.01,
        "{elbow_paper:?} vs {elbow_velocity:?}"
    );
}

#[test]
fn the_speed_scale_slows_the_task_not_the_repulsion() {
    let config = shipped();
    let body = config.arm_body();
    let params = glide_control::apf::ApfParams::new(&config.control, &config.safety);
    let q = config.robot.initial_q_rad;
    let r = state(&body, q);
    let tcp = Vector3::from(r.tcp_in_base_m);
    let hold = UnitQuaternion::from_scaled_axis(Vector3::from(r.tcp_rotation_base));
    let goal = tcp + Vector3::new(0.0, -0.3, 0.0);
    let full = arm_step(
        &params,
        &body,
        &glide_ur10::Damping::default(),
        2.0,
        &r,
        None,
        1.0,
        goal,
        hold,
    );
    let half = arm_step(
        &params,
        &body,
        &glide_ur10::Damping::default(),
        2.0,
        &r,
        None,
        0.5,
        goal,
        hold,
    );
    for i in 0..6 {
        assert!(
            (half.qd_target_rad_s[i] - 0.5 * full.qd_target_rad_s[i]).abs() < 1e-9,
            "{half:?} vs {full:?}"
        );
    }
    let nan = arm_step(
        &params,
        &body,
        &glide_ur10::Damping::default(),
        2.0,
        &r,
        None,
        f64::NAN,
        goal,
        hold,
    );
    assert!(
        nan.qd_target_rad_s.iter().all(|v| v.abs() < 1e-9),
        "a NaN scale stops the task"
    );
}

#[test]
fn a_malformed_closest_point_is_refused() {
    let config = shipped();
    let body = config.arm_body();
    let r = state(&body, config.robot.initial_q_rad);
    let mut s = SafetyState {
        separation_known: 1,
        arm_link: 42,
        d_ro_m: 0.2,
        ..SafetyState::default()
    };
    assert!(closest_point(&s, &body, &r).is_err());
    s.arm_link = ArmLink::Tool as u8;
    s.person_point_base_m[1] = f64::NAN;
    assert!(closest_point(&s, &body, &r).is_err());
    s.separation_known = 0;
    assert_eq!(closest_point(&s, &body, &r), Ok(None));
}
