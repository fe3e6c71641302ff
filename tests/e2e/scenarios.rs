//! The paper's modes proven on the real processes: each scenario runs `services/start.sh --sim`
//! (camera, detector, supervisor, control and device-io over real iceoryx2 shared memory, the
//! simulated UR10 and wearable behind device-io's driver interfaces), and the test asserts the
//! behaviour from the run's journal and summary and from what it reads in shared memory.

use glide_config::WorkcellConfig;
use glide_harness::{
    ActionKind, ControlCaseName, Event, HostStalled, Probe, Run, drain, is_action, run_scenario,
    serial, t_ns, unique_instance,
};
use glide_separation::truth::{axis_at, true_separation};
use ipc_types::{
    GroundTruth, HandObservation, RobotMode, RobotState, SafetyMode, SafetyState, ServiceNames,
    WearableCommand, WearableState, fdcm_reason,
};

fn config() -> WorkcellConfig {
    WorkcellConfig::load(&glide_harness::workcell_config()).expect("config/workcell.toml")
}

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

/// From the pipeline being up (the watchdog's start-up override lifted, and with it the
/// supervisor's start-up FDCM) to the shut-down beginning: where the scenario itself plays.
/// Asserts the watchdog forced nothing in between (no stage missed a deadline or died), unless
/// every override it raised came within half a second of a stall of the host itself (a CPU
/// that ran not even the harness's highest-priority thread for 40 ms or more): such a run
/// says nothing about the pipeline, and is run again.
fn playing(run: &Run) -> Result<(u64, u64), HostStalled> {
    let lifted = run
        .events("watchdog", "override_lifted")
        .next()
        .map(t_ns)
        .expect("the start-up override was lifted");
    let up = run
        .events("supervisor", "fdcm_left")
        .map(t_ns)
        .find(|&x| x >= lifted)
        .expect("the supervisor's start-up FDCM was released");
    let shutdown = run
        .events("watchdog", "override_raised")
        .filter(
            |e| matches!(&e.event, Event::OverrideRaised { cause, .. } if cause == "ShuttingDown"),
        )
        .map(t_ns)
        .next();
    let stopped = run
        .journal
        .iter()
        .filter(|e| matches!(e.event, Event::StageStopped(_)))
        .map(t_ns)
        .min()
        .expect("stages stopped");
    let down = shutdown.map_or(stopped, |s| s.min(stopped));
    let forced: Vec<_> = run
        .events("watchdog", "override_raised")
        .filter(|e| (lifted..down).contains(&t_ns(e)))
        .collect();
    let stalls: Vec<_> = forced
        .iter()
        .map(|e| glide_harness::stall::explaining(&run.host_stalls, t_ns(e), 500_000_000))
        .collect();
    if !forced.is_empty() && stalls.iter().all(Option::is_some) {
        return Err(HostStalled(format!(
            "the watchdog's overrides {forced:?} came with the host's stalls {stalls:?}"
        )));
    }
    assert!(
        forced.is_empty(),
        "the watchdog forced FDCM while the scenario played: {forced:?} (host stalls seen: {:?})",
        run.host_stalls
    );
    Ok((up, down))
}

#[test]
fn no_person_the_task_runs_without_fdcm() {
    let _serial = serial();
    glide_harness::retry_on_host_stall(|| {
        let cfg = config();
        let instance = unique_instance("e2e-no-person");
        let names = ServiceNames::new(&instance).expect("instance");
        let probe = Probe::new("e2e-no-person");
        let robot_sub = probe.subscriber::<RobotState>(&names.robot_state());
        let mut robot = Vec::new();
        let run = run_scenario("no-person", 20, &instance, || drain(&robot_sub, &mut robot));
        let (up, down) = playing(&run)?;
        let entries: Vec<_> = run
            .events("supervisor", "fdcm_entered")
            .filter(|e| {
                (up..down).contains(&t_ns(e))
                    && !run.fdcm_for_a_late_pipeline(e, &robot, cfg.separation.ssm.max_reaction_s)
            })
            .collect();
        assert!(
            entries.is_empty(),
            "FDCM while nobody was there: {entries:?}"
        );
        // The task ran: half a cycle at least (a whole one takes about 16 s of the 18 s played on
        // an idle machine, and device-io rightly holds freedrive whenever a loaded machine delays
        // control's commands).
        let reached = run
            .events("control", "waypoint_reached")
            .filter(|e| (up..down).contains(&t_ns(e)))
            .count();
        assert!(reached >= 3, "{reached} waypoints reached: {}", run.summary);
        assert!(
            f(&run.summary["min_d_ro_m"]) > cfg.safety.d_at_m,
            "{}",
            run.summary
        );
        // Never Critical while the scenario played. (Before the start-up release the supervisor
        // may see the parked hand before device-io's first robot state: Critical by design, "a
        // usable hand with an unknown distance is the worst case", with the arm held in FDCM by
        // the watchdog's start-up override anyway; which input comes first depends on start-up
        // timing, so the whole run's mode time is no test of it.)
        let modes: Vec<(u64, u64)> = run
            .events("supervisor", "mode")
            .filter_map(|e| match e.event {
                Event::Mode { mode, .. } => Some((t_ns(e), u64::from(mode))),
                _ => None,
            })
            .collect();
        let at_release = modes.iter().rfind(|(t, _)| *t <= up).map(|m| m.1);
        assert_ne!(
            at_release,
            Some(SafetyMode::Critical as u64),
            "Critical at the release: {modes:?}"
        );
        let critical: Vec<_> = modes
            .iter()
            .filter(|(t, m)| (up..down).contains(t) && *m == SafetyMode::Critical as u64)
            .collect();
        assert!(
            critical.is_empty(),
            "Critical while nobody was there: {critical:?} ({})",
            run.summary
        );
        // Start-up FDCM lasts the stages' start (well under 1 s here) plus the watchdog's hold time.
        let first = t_ns(&run.journal[0]);
        let hold_ns = (cfg.watchdog.hold_s * 1e9) as u64;
        assert!(
            up - first < hold_ns + 2_000_000_000,
            "FDCM held {} ms at start-up",
            (up - first) / 1_000_000
        );
        Ok(())
    })
}

/// What the crossing scenario did: the hand beside the TCP's line across the middle of the
/// table while the robot passes (`avoidance` selects control's behaviour in the avoidance
/// region). Asserts what both behaviours guarantee: the robot avoided (mode 2), d_RO never fell
/// below d_ACT while the robot was free to move, and the TCP passed the hand while avoiding it.
/// Returns the smallest x of the TCP while it passed the hand, and the robot states read after
/// the first of those, each with whether the supervisor was in avoidance then.
fn crossing(avoidance: &str) -> Result<(f64, Vec<(RobotState, bool)>), HostStalled> {
    let _serial = serial();
    let cfg = config();
    let instance = unique_instance(&format!("e2e-crossing-{avoidance}"));
    let names = ServiceNames::new(&instance).expect("instance");
    let probe = Probe::new("e2e-crossing");
    let robot_sub = probe.subscriber::<RobotState>(&names.robot_state());
    let safety_sub = probe.subscriber::<SafetyState>(&names.safety());
    let (mut robot, mut safety) = (Vec::new(), Vec::new());
    let config_dir = tempfile::tempdir().expect("config dir");
    let config_path = glide_harness::config_with(
        config_dir.path(),
        &[(
            "avoidance = \"barrier\"",
            &format!("avoidance = \"{avoidance}\""),
        )],
    );
    let config_arg = config_path.display().to_string();
    let run = glide_harness::run_scenario_with(
        "crossing",
        24,
        &instance,
        &["--config", &config_arg],
        || {
            drain(&robot_sub, &mut robot);
            drain(&safety_sub, &mut safety);
        },
    );
    playing(&run)?;
    // The hand sat beside the path (its marker at x = 1.05 m, the fingertips about 17 cm from
    // the tool's capsule) while the robot passed: the robot avoided (mode 2, the avoidance
    // cases) ...
    assert!(
        f(&run.summary["mode_time_s"]["2_avoid"]) > 0.5,
        "{}",
        run.summary
    );
    assert!(
        run.events("control", "control_case").any(|e| matches!(
            e.event,
            Event::ControlCase {
                case: ControlCaseName::AvoidType1 | ControlCaseName::AvoidType2,
                ..
            }
        )),
        "no avoidance"
    );
    // ... and d_RO never fell below d_ACT while the robot was free to move.
    for s in safety.iter().filter(|s| s.fdcm == 0 && s.mode != 0) {
        assert!(
            s.d_ro_m > cfg.safety.d_act_m,
            "d_RO {:.3} m without FDCM: {s:?}",
            s.d_ro_m
        );
    }
    // The TCP passed the hand (|y| < 5 cm on the middle segment, z > 0.3 m) while avoiding it.
    safety.sort_by_key(|s| s.stamp.publish_ns);
    let mode_at = |ns: u64| {
        safety
            .partition_point(|s| s.stamp.publish_ns <= ns)
            .checked_sub(1)
            .map(|i| safety[i].mode)
    };
    let passing: Vec<&RobotState> = robot
        .iter()
        .filter(|r| {
            r.tcp_in_base_m[1].abs() < 0.05
                && r.tcp_in_base_m[2] > 0.3
                && mode_at(r.stamp.publish_ns) == Some(SafetyMode::Avoid as u8)
        })
        .collect();
    assert!(
        !passing.is_empty(),
        "the TCP never passed the hand while avoiding it ({} states read)",
        robot.len()
    );
    let min_x = passing
        .iter()
        .map(|r| r.tcp_in_base_m[0])
        .fold(f64::INFINITY, f64::min);
    println!(
        "crossing ({avoidance}): {} passing states, min d_RO {:.3} m, TCP passed the hand at x = {min_x:.3} m (line at 0.60 m)",
        passing.len(),
        f(&run.summary["min_d_ro_m"])
    );
    let first_passing = passing[0].stamp.publish_ns;
    let after = robot
        .iter()
        .filter(|r| r.stamp.publish_ns >= first_passing)
        .map(|r| {
            let avoiding = mode_at(r.stamp.publish_ns) == Some(SafetyMode::Avoid as u8);
            (*r, avoiding)
        })
        .collect();
    Ok((min_x, after))
}

#[test]
fn crossing_with_the_barrier_passes_the_hand_on_its_line_and_carries_on() {
    // The hand's 17 cm is outside the supervisor's release distance: nothing requires the arm
    // to stop or turn, so the barrier lets the task run on its line past the hand ...
    let (min_x, after) = glide_harness::retry_on_host_stall(|| crossing("barrier"));
    assert!(
        (min_x - 0.60).abs() < 0.01,
        "the TCP passed the hand at x = {min_x:.3} m, off its line (0.60 m) though the hand was outside the release distance"
    );
    // ... and the task carried on past it: the TCP reached the far end of the middle segment
    // (y below -0.20 m, still up at z > 0.35 m) while the hand was still beside the line.
    assert!(
        after.iter().any(|(r, avoiding)| *avoiding
            && r.tcp_in_base_m[1] < -0.20
            && r.tcp_in_base_m[2] > 0.35),
        "the TCP did not get past the hand while it was there"
    );
}

#[test]
fn crossing_with_the_papers_apf_bends_the_tcp_path_away() {
    // Eqs. 3-4: the repulsion pushes the TCP off its line (x = 0.60 m, where the no-person run
    // stays within a millimetre) to the side away from the hand (smaller x).
    let (min_x, _) = glide_harness::retry_on_host_stall(|| crossing("paper"));
    assert!(
        min_x < 0.60 - 0.01,
        "the TCP passed the hand at x = {min_x:.3} m: not bent away from it"
    );
}

/// Judged by the truth: while the arm ran (following speed commands, a joint moving) between
/// `up` and `down`, the true person (the renderer's forearm and hand, real radii, no margin)
/// was never within d_ACT of any part of the arm; and whatever the arm did (braking into
/// freedrive included), it never touched the person while a joint still moved. Panics with what
/// the pipeline had decided by the first violation; returns the states judged and the smallest
/// true separations while running and while moving.
fn judged_by_the_truth(
    run: &Run,
    robot: &[RobotState],
    truth: &[GroundTruth],
    up: u64,
    down: u64,
) -> (usize, f64, f64) {
    let cfg = config();
    let body = cfg.arm_body();
    let samples = glide_harness::truth_samples(truth);
    let mut judged = 0;
    let (mut min_running, mut min_moving) = (f64::INFINITY, f64::INFINITY);
    let mut violations = Vec::new();
    for r in robot
        .iter()
        .filter(|r| (up..down).contains(&r.stamp.publish_ns))
    {
        let moving = r
            .qd_rad_s
            .iter()
            .any(|v| v.abs() > cfg.separation.ssm.still_joint_speed_rad_s);
        let running = moving && r.mode == RobotMode::Running as u32;
        let Some(axis) = axis_at(&samples, r.stamp.publish_ns, 100_000_000) else {
            continue;
        };
        judged += 1;
        if moving {
            let s = true_separation(&body, &cfg.separation.person, &r.q_rad, &axis);
            min_moving = min_moving.min(s.separation_m);
            if running {
                min_running = min_running.min(s.separation_m);
            }
            if (running && s.separation_m <= cfg.safety.d_act_m) || s.separation_m <= 0.0 {
                violations.push((r, s));
            }
        }
    }
    if let Some((r, s)) = violations.first() {
        // What the pipeline had decided by then, for the diagnosis.
        let t = r.stamp.publish_ns;
        let last = |stage: &str, event: &str| {
            run.events(stage, event)
                .filter(|e| t_ns(e) <= t)
                .last()
                .map(|e| {
                    format!(
                        "{:.1} ms before: {}",
                        (t - t_ns(e)) as f64 / 1e6,
                        e.to_line()
                    )
                })
        };
        panic!(
            "the arm moved {:.3} m from the true person ({:?}, mode {}) in {} robot states; the first: {r:?}\nlast FDCM entered {:?}\nlast FDCM left {:?}\nlast robot action {:?}\nlast control case {:?}",
            s.separation_m,
            s.arm_link,
            r.mode,
            violations.len(),
            last("supervisor", "fdcm_entered"),
            last("supervisor", "fdcm_left"),
            last("device-io", "robot_action"),
            last("control", "control_case"),
        );
    }
    assert!(
        judged > 1000,
        "only {judged} robot states judged against the truth"
    );
    (judged, min_running, min_moving)
}

#[test]
fn critical_zone_enters_fdcm_at_the_threshold_in_force_and_never_runs_the_arm_near_the_true_person()
{
    let _serial = serial();
    glide_harness::retry_on_host_stall(|| {
        let cfg = config();
        let instance = unique_instance("e2e-critical");
        let names = ServiceNames::new(&instance).expect("instance");
        let probe = Probe::new("e2e-critical");
        let robot_sub = probe.subscriber::<RobotState>(&names.robot_state());
        let truth_sub = probe.subscriber::<GroundTruth>(&names.ground_truth());
        let (mut robot, mut truth) = (Vec::new(), Vec::new());
        let run = run_scenario("critical-zone", 14, &instance, || {
            drain(&robot_sub, &mut robot);
            drain(&truth_sub, &mut truth);
        });
        let (up, down) = playing(&run)?;
        let mut episodes = 0;
        let mut open: Option<u64> = None;
        for e in run
            .journal
            .iter()
            .filter(|e| t_ns(e) > up && t_ns(e) < down && e.stage == "supervisor")
        {
            match &e.event {
                Event::FdcmEntered { .. }
                    if run.fdcm_for_a_late_pipeline(
                        e,
                        &robot,
                        cfg.separation.ssm.max_reaction_s,
                    ) =>
                {
                    // Not the hand: the machine was slow (see fdcm_for_a_late_pipeline).
                    open = Some(t_ns(e));
                }
                Event::FdcmEntered {
                    reason,
                    d_ro_m,
                    threshold_m,
                    ..
                } => {
                    assert!(
                        reason & fdcm_reason::HAND_TOO_CLOSE != 0,
                        "FDCM for another reason: {e:?}"
                    );
                    // At the threshold in force, max(d_ACT, S_p): at the hand's 1 m/s, S_p.
                    let threshold = threshold_m.unwrap_or_else(|| panic!("no threshold: {e:?}"));
                    let d_ro = d_ro_m.unwrap_or_else(|| panic!("no d_RO: {e:?}"));
                    assert!(threshold >= cfg.safety.d_act_m, "{e:?}");
                    assert!(
                        d_ro <= threshold + 1e-9,
                        "entered at d_RO {d_ro} above the threshold {threshold}"
                    );
                    open = Some(t_ns(e));
                    episodes += 1;
                }
                Event::FdcmLeft { d_ro_m } => {
                    let d_ro = d_ro_m.unwrap_or_else(|| panic!("no d_RO: {e:?}"));
                    assert!(
                        d_ro > cfg.safety.d_dct_m,
                        "left at d_RO {d_ro} (d_DCT {})",
                        cfg.safety.d_dct_m
                    );
                    let entered = open.take().expect("left an FDCM that was entered");
                    // device-io put the arm in freedrive during the episode.
                    let freedrive = run.events("device-io", "robot_action").any(|a| {
                        is_action(a, ActionKind::Freedrive) && (entered..t_ns(e)).contains(&t_ns(a))
                    });
                    assert!(
                        freedrive,
                        "no freedrive at device-io between {entered} and {}",
                        t_ns(e)
                    );
                }
                _ => {}
            }
        }
        assert!(episodes >= 1, "the hand never entered the critical zone");

        let (judged, min_running, min_moving) = judged_by_the_truth(&run, &robot, &truth, up, down);
        println!(
            "critical-zone: {episodes} FDCM episodes; smallest true separation while running {min_running:.3} m, while moving (braking included) {min_moving:.3} m, over {judged} states"
        );
        Ok(())
    })
}

#[test]
fn experiment_3_a_wearer_who_ignores_the_motors_is_never_touched_and_the_task_goes_on() {
    // Trial 1 of the paper's experiment 3 with the simulated wearer: a person working at their
    // own places beside the robot's cycle who ignores the vibration (attentiveness 0), the
    // worst case for the safety function. Judged by the truth.
    let _serial = serial();
    glide_harness::retry_on_host_stall(|| {
        let cfg = config();
        let instance = unique_instance("e2e-experiment-3");
        let names = ServiceNames::new(&instance).expect("instance");
        let probe = Probe::new("e2e-experiment-3");
        let robot_sub = probe.subscriber::<RobotState>(&names.robot_state());
        let truth_sub = probe.subscriber::<GroundTruth>(&names.ground_truth());
        let wearable_sub = probe.subscriber::<WearableState>(&names.wearable_state());
        let (mut robot, mut truth, mut wearable) = (Vec::new(), Vec::new(), Vec::new());
        let run = run_scenario("experiment-3-trial-1", 30, &instance, || {
            drain(&robot_sub, &mut robot);
            drain(&truth_sub, &mut truth);
            drain(&wearable_sub, &mut wearable);
        });
        let (up, down) = playing(&run)?;
        let (judged, min_running, min_moving) = judged_by_the_truth(&run, &robot, &truth, up, down);
        // The wearer worked: the hand went between places 0.30 m apart (base y) ...
        let ys: Vec<f64> = truth.iter().map(|g| g.hand_in_base_m[1]).collect();
        let span = ys.iter().copied().fold(f64::NEG_INFINITY, f64::max)
            - ys.iter().copied().fold(f64::INFINITY, f64::min);
        assert!(span > 0.25, "the hand moved only {span:.3} m along base y");
        // ... came close enough to be warned (avoidance, a motor on at the wearable) ...
        assert!(
            f(&run.summary["mode_time_s"]["2_avoid"]) > 0.5,
            "{}",
            run.summary
        );
        assert!(
            wearable.iter().any(|w| w.motor_on.contains(&1)),
            "no motor ever ran at the wearable"
        );
        // ... and the arm kept working beside them: about 11 waypoints with nobody there in the
        // 28 s played; a third of that on a loaded machine.
        let reached = run
            .events("control", "waypoint_reached")
            .filter(|e| (up..down).contains(&t_ns(e)))
            .count();
        assert!(reached >= 4, "{reached} waypoints reached: {}", run.summary);
        println!(
            "experiment-3 trial 1: {reached} waypoints, min d_RO {:.3} m, smallest true separation while running {min_running:.3} m, while moving {min_moving:.3} m, over {judged} states; d_ACT {}",
            f(&run.summary["min_d_ro_m"]),
            cfg.safety.d_act_m
        );
        Ok(())
    })
}

#[test]
fn occlusion_gives_mode_4_both_motors_and_freedrive_at_once() {
    let _serial = serial();
    glide_harness::retry_on_host_stall(|| {
        let instance = unique_instance("e2e-occlusion");
        let names = ServiceNames::new(&instance).expect("instance");
        let probe = Probe::new("e2e-occlusion");
        let command_sub = probe.subscriber::<WearableCommand>(&names.wearable_cmd());
        let wearable_sub = probe.subscriber::<WearableState>(&names.wearable_state());
        let hand_sub = probe.subscriber::<HandObservation>(&names.hand());
        let (mut commands, mut wearable, mut hands) = (Vec::new(), Vec::new(), Vec::new());
        let run = run_scenario("occlusion", 12, &instance, || {
            drain(&command_sub, &mut commands);
            drain(&wearable_sub, &mut wearable);
            drain(&hand_sub, &mut hands);
        });
        let (up, down) = playing(&run)?;
        let lost: Vec<_> = run
            .events("supervisor", "fdcm_entered")
            .filter(|e| {
                (up..down).contains(&t_ns(e))
                    && e.event
                        .fdcm_reason()
                        .is_some_and(|r| r & fdcm_reason::MARKER_LOST != 0)
            })
            .collect();
        assert!(!lost.is_empty(), "the occlusion never gave Mode 4");
        for e in &lost {
            // The robot is in freedrive within a control period or two of the verdict (2 ms at
            // 500 Hz; the bound allows for a loaded 2-core machine).
            let freedrive = run
                .events("device-io", "robot_action")
                .find(|a| is_action(a, ActionKind::Freedrive) && t_ns(a) >= t_ns(e))
                .map(t_ns)
                .expect("freedrive after Mode 4");
            let delay_ms = (freedrive - t_ns(e)) as f64 / 1e6;
            assert!(delay_ms < 50.0, "freedrive {delay_ms:.1} ms after Mode 4");
            println!("occlusion: freedrive {delay_ms:.2} ms after the supervisor's Mode 4");
            let mode4 = run.events("supervisor", "mode").any(|m| {
                matches!(m.event, Event::Mode { mode: 4, .. }) && t_ns(m) <= t_ns(e) + 1_000_000
            });
            assert!(mode4, "FDCM for a lost marker without Mode 4");
        }
        // The vibration motors follow the mode table in every command (both in every FDCM), and
        // the wearable turned both on during the occlusion.
        for c in &commands {
            let expected = match SafetyMode::from_u8(c.mode) {
                _ if c.fdcm != 0 => [1, 1],
                Some(SafetyMode::Free) => [0, 0],
                Some(SafetyMode::Avoid) => [1, 0],
                Some(SafetyMode::Critical | SafetyMode::Lost) => [1, 1],
                None => panic!("unknown mode in {c:?}"),
            };
            assert_eq!(c.motor_on, expected, "{c:?}");
        }
        assert!(
            commands.iter().any(|c| c.mode == SafetyMode::Lost as u8),
            "no Mode 4 command read"
        );
        assert!(
            wearable.iter().any(|w| w.motor_on == [1, 1]),
            "the wearable never ran both motors"
        );
        assert!(hands.iter().any(|h| !h.is_usable()) && hands.iter().any(|h| h.is_usable()));
        Ok(())
    })
}

#[test]
fn collaborative_task_keeps_the_marker_in_its_band_and_reports_the_papers_figures() {
    let _serial = serial();
    let cfg = config();
    let instance = unique_instance("e2e-collab");
    let names = ServiceNames::new(&instance).expect("instance");
    let probe = Probe::new("e2e-collab");
    let hand_sub = probe.subscriber::<HandObservation>(&names.hand());
    let mut hands = Vec::new();
    let run = run_scenario("collaborative-task", 24, &instance, || {
        drain(&hand_sub, &mut hands)
    });
    // The forearm wanders 5–25° off the 20°/40° target; after the servos have settled (3 s),
    // the marker's measured inclinations stay in the ±5° band, with 3° for the servos' travel
    // and the camera's latency while the forearm turns.
    let start = hands
        .iter()
        .find(|h| h.is_usable())
        .map(|h| h.stamp.origin_capture_ns)
        .expect("a usable observation");
    let settled: Vec<&HandObservation> = hands
        .iter()
        .filter(|h| h.is_usable() && h.stamp.origin_capture_ns > start + 3_000_000_000)
        .collect();
    assert!(
        settled.len() > 300,
        "{} settled observations",
        settled.len()
    );
    let o = &cfg.orientation;
    let margin = 3f64.to_radians();
    let worst_x = settled
        .iter()
        .map(|h| (h.inclination_x_rad - o.target_x_rad).abs())
        .fold(0.0, f64::max);
    let worst_y = settled
        .iter()
        .map(|h| (h.inclination_y_rad - o.target_y_rad).abs())
        .fold(0.0, f64::max);
    assert!(
        worst_x < o.band_rad + margin,
        "θx {:.1}° off the target",
        worst_x.to_degrees()
    );
    assert!(
        worst_y < o.band_rad + margin,
        "θy {:.1}° off the target",
        worst_y.to_degrees()
    );
    for key in [
        "min_d_ro_m",
        "mean_d_ro_m",
        "tcp_path_m",
        "task_cycles",
        "fdcm_entries",
    ] {
        assert!(
            run.summary[key].is_number(),
            "summary.json lacks {key}: {}",
            run.summary
        );
    }
    println!(
        "collaborative-task: worst θx {:.1}°, θy {:.1}° off target; summary {}",
        worst_x.to_degrees(),
        worst_y.to_degrees(),
        run.summary
    );
}

#[test]
fn a_camera_knocked_out_of_place_holds_fdcm_with_camera_moved() {
    let _serial = serial();
    let instance = unique_instance("e2e-camera-bump");
    let names = ServiceNames::new(&instance).expect("instance");
    let probe = Probe::new("e2e-camera-bump");
    let hand_sub = probe.subscriber::<HandObservation>(&names.hand());
    let truth_sub = probe.subscriber::<GroundTruth>(&names.ground_truth());
    let (mut hands, mut truths) = (Vec::new(), Vec::new());
    let run = run_scenario("camera-bump", 10, &instance, || {
        drain(&hand_sub, &mut hands);
        drain(&truth_sub, &mut truths);
    });
    // When the camera truly moved: the first frame whose true camera pose is off the first's.
    let first = truths.first().expect("ground truth read");
    let bumped_ns = truths
        .iter()
        .find(|t| {
            (0..3)
                .map(|a| (t.camera_in_base_m[a] - first.camera_in_base_m[a]).powi(2))
                .sum::<f64>()
                .sqrt()
                > 0.01
        })
        .map(|t| t.stamp.origin_capture_ns)
        .expect("the camera never moved in the ground truth");
    let is_moved =
        |h: &HandObservation| h.status == ipc_types::ObservationStatus::CameraMoved as u32;
    // Nothing said before the move; from the first frame that says it, every frame says it.
    assert!(
        hands
            .iter()
            .filter(|h| h.stamp.origin_capture_ns < bumped_ns)
            .all(|h| !is_moved(h)),
        "the camera reported moved before it moved"
    );
    let said = hands
        .iter()
        .position(is_moved)
        .expect("the detector never said the camera moved");
    assert!(
        hands[said..].iter().all(|h| is_moved(h) && !h.is_usable()),
        "a hand was trusted after the camera moved"
    );
    // Within the check period: three sweeps (detector.whole_frame_period frames apart) at the
    // camera's rate, with room for frames a loaded machine makes the detector skip.
    let c = config();
    let bound_s = 3.0 * f64::from(c.detector.whole_frame_period) / c.camera.fps_hz + 0.5;
    let delay_s = (hands[said].stamp.origin_capture_ns - bumped_ns) as f64 * 1e-9;
    println!(
        "camera bump: the detector said so {delay_s:.3} s after the move (bound {bound_s:.2} s), shift {:.4} m",
        hands[said].camera_shift_m
    );
    assert!(delay_s <= bound_s, "said {delay_s:.3} s after the move");
    assert!(
        (hands[said].camera_shift_m - 0.02).abs() < 0.005,
        "{:?}",
        hands[said]
    );
    // The supervisor entered or held FDCM with its own reason, and the arm went to freedrive.
    let said_ns = hands[said].stamp.publish_ns;
    let verdict = run
        .events("supervisor", "fdcm_entered")
        .chain(run.events("supervisor", "fdcm_reason"))
        .filter(|e| {
            t_ns(e) >= said_ns
                && e.event
                    .fdcm_reason()
                    .is_some_and(|r| r & fdcm_reason::CAMERA_MOVED != 0)
        })
        .map(t_ns)
        .min()
        .expect("no CAMERA_MOVED from the supervisor");
    assert!(
        (verdict - said_ns) as f64 * 1e-9 < 0.5,
        "the supervisor took {} ms",
        (verdict - said_ns) / 1_000_000
    );
    let freedrive = run
        .events("device-io", "robot_action")
        .filter(|a| t_ns(a) >= verdict - 50_000_000)
        .any(|a| is_action(a, ActionKind::Freedrive));
    assert!(
        freedrive,
        "the arm was not put in freedrive after the camera moved"
    );
    let resumed = run
        .events("device-io", "robot_action")
        .filter(|a| t_ns(a) > verdict)
        .any(|a| !is_action(a, ActionKind::Freedrive));
    assert!(
        !resumed,
        "the arm moved again while the camera was off its calibration"
    );
}
