//! The `glide-rtde` client against the real `glide-ur-sim` binary: handshake, recipes,
//! streaming rates, our program's speedj / freedrive / stop, the watchdog on a stalled or
//! dropped PC side, input ownership, and the dashboard. Timing bounds are several times the
//! expected values so a loaded 2-core machine does not make them flaky.

mod common;

use std::io::{BufRead, BufReader, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};

use common::*;
use glide_rtde::program::*;
use glide_rtde::{RtdeClient, RtdeError, TextMessage};

#[test]
fn connect_reads_the_controller_version_of_each_model() {
    let sim = Sim::start(&["--model", "e-series"]);
    let v = sim.connect().controller_version();
    assert_eq!((v.major, v.minor), (5, 11));
    let sim = Sim::start(&["--model", "cb3"]);
    let v = sim.connect().controller_version();
    assert_eq!((v.major, v.minor), (3, 15));
}

#[test]
fn a_controller_that_speaks_only_rtde_version_1_is_refused_by_name() {
    let sim = Sim::start(&["--model", "cb3", "--rtde-protocol", "1"]);
    let e = RtdeClient::connect(sim.rtde_addr(), Duration::from_secs(5))
        .err()
        .expect("refused");
    assert!(
        matches!(e, RtdeError::VersionRefused { asked: 2, .. }),
        "{e:?}"
    );
    let text = e.to_string();
    assert!(
        text.contains("protocol version 2") && text.contains(&sim.rtde_addr().to_string()),
        "{text}"
    );
}

#[test]
fn connect_to_a_closed_port_names_the_address() {
    let addr: SocketAddr = "127.0.0.1:1".parse().expect("address");
    let e = RtdeClient::connect(addr, Duration::from_secs(2))
        .err()
        .expect("fails");
    assert!(matches!(e, RtdeError::Connect { .. }), "{e:?}");
    assert!(e.to_string().contains("127.0.0.1:1"), "{e}");
}

#[test]
fn unknown_output_is_named_and_too_high_a_frequency_is_refused() {
    let sim = Sim::start(&["--model", "cb3"]);
    let mut c = sim.connect();
    match c.setup_outputs(125.0, &["timestamp", "no_such_variable", "actual_q"]) {
        Err(RtdeError::UnknownVariable { name }) => assert_eq!(name, "no_such_variable"),
        other => panic!("expected UnknownVariable, got {other:?}"),
    }
    match c.setup_outputs(500.0, &["timestamp"]) {
        Err(RtdeError::SetupRefused {
            what: "SETUP_OUTPUTS",
            ..
        }) => {}
        other => panic!("expected SetupRefused for 500 Hz on CB3, got {other:?}"),
    }
    match c.setup_inputs(&["actual_q"]) {
        Err(RtdeError::UnknownVariable { name }) => assert_eq!(name, "actual_q"),
        other => panic!("expected UnknownVariable for an output used as input, got {other:?}"),
    }
    // The session is still usable after refusals.
    let r = c
        .setup_outputs(125.0, &["timestamp", "actual_q"])
        .expect("a good recipe");
    assert!(r.id > 0);
}

fn stream_for_one_second(model: &str, rate_hz: f64) {
    let sim = Sim::start(&["--model", model]);
    let mut c = sim.connect();
    c.setup_outputs(
        rate_hz,
        &[
            "timestamp",
            "actual_q",
            "robot_mode",
            "safety_mode",
            "runtime_state",
        ],
    )
    .expect("recipe at the controller rate");
    // A second recipe at a lower rate on the same session.
    c.setup_outputs(rate_hz / 5.0, &["timestamp", "payload"])
        .expect("second recipe");
    c.start().expect("start");
    let period_s = 1.0 / rate_hz;
    let mut stamps = Vec::new();
    let mut slow = 0usize;
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(1) {
        let p = c.receive(RECEIVE_TIMEOUT).expect("package");
        if p.names.len() == 2 {
            slow += 1;
            assert_eq!(p.get_f64("payload"), Some(1.2));
            continue;
        }
        assert_eq!(p.get_i32("robot_mode"), Some(7));
        assert_eq!(p.get_i32("safety_mode"), Some(1));
        assert_eq!(p.get_u32("runtime_state"), Some(1));
        stamps.push(p.get_f64("timestamp").expect("timestamp"));
    }
    let expected = rate_hz;
    assert!(
        stamps.len() as f64 >= 0.7 * expected,
        "{} packages in 1 s at {rate_hz} Hz",
        stamps.len()
    );
    assert!(
        stamps.len() as f64 <= 1.3 * expected + 50.0,
        "{} packages in 1 s at {rate_hz} Hz",
        stamps.len()
    );
    assert!(
        slow as f64 >= 0.7 * expected / 5.0 - 5.0,
        "{slow} packages of the slow recipe"
    );
    let mut exact = 0;
    for w in stamps.windows(2) {
        let dt = w[1] - w[0];
        assert!(dt > 0.0, "timestamps must increase: {w:?}");
        let cycles = dt / period_s;
        assert!(
            (cycles - cycles.round()).abs() < 1e-6,
            "timestamp step {dt} is not a multiple of {period_s}"
        );
        if (dt - period_s).abs() < 1e-9 {
            exact += 1;
        }
    }
    assert!(
        exact as f64 >= 0.95 * (stamps.len() - 1) as f64,
        "{exact} of {} steps are one period",
        stamps.len() - 1
    );
    // Pause stops the stream.
    c.pause().expect("pause");
    while c.receive(Duration::from_millis(0)).is_ok() {}
    assert!(matches!(
        c.receive(Duration::from_millis(100)),
        Err(RtdeError::Timeout { .. })
    ));
}

#[test]
fn streams_at_500_hz_on_e_series() {
    stream_for_one_second("e-series", 500.0);
}

#[test]
fn streams_at_125_hz_on_cb3() {
    stream_for_one_second("cb3", 125.0);
}

#[test]
fn speedj_moves_the_arm_at_the_target_speed() {
    let sim = Sim::start(&[
        "--model",
        "e-series",
        "--initial-q",
        "0,-1.5,1.5,-1.5,-1.5,0",
    ]);
    let mut d = Driver::connect(&sim);
    sim.upload_our_program();
    let p = d
        .until(CMD_STOP, [0.0; 6], 1.0, 5.0, |p| state(p) == STATE_STOPPED)
        .expect("program runs");
    assert_eq!(p.get_u32("runtime_state"), Some(2));
    let q0 = q(&p);
    let target = [0.2, -0.1, 0.05, 0.0, 0.0, 0.3];
    let p = d
        .until(CMD_SPEEDJ, target, 2.0, 5.0, |p| {
            state(p) == STATE_SPEEDJ && max_abs_diff(&qd(p), &target) < 1e-9
        })
        .expect("reaches the target speed");
    assert!(max_abs_diff(&q(&p), &q0) > 0.005, "the arm moved");
    // The TCP moves too.
    let v = p.get_vec6("actual_TCP_speed").expect("tcp speed");
    assert!(
        v.iter().take(3).map(|x| x * x).sum::<f64>().sqrt() > 0.01,
        "{v:?}"
    );
    let msgs: Vec<TextMessage> = d.client.take_messages();
    assert!(
        msgs.iter()
            .any(|m| m.text.contains("Program glide_control started")),
        "{msgs:?}"
    );
    // A target of 10 rad/s moves the joint at the limit, the script's clamp.
    let p = d
        .until(
            CMD_SPEEDJ,
            [10.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            40.0,
            5.0,
            |p| qd(p)[0] >= glide_ur10::MAX_JOINT_SPEED_RAD_S - 1e-9,
        )
        .expect("reaches the limit");
    assert_eq!(qd(&p)[0], glide_ur10::MAX_JOINT_SPEED_RAD_S);
    for _ in 0..10 {
        let p = d.cycle(CMD_SPEEDJ, [10.0, 0.0, 0.0, 0.0, 0.0, 0.0], 40.0);
        assert_eq!(
            (state(&p), qd(&p)[0]),
            (STATE_SPEEDJ, glide_ur10::MAX_JOINT_SPEED_RAD_S)
        );
    }
    // A NaN register is no command: the program stops the arm.
    let p = d
        .until(
            CMD_SPEEDJ,
            [0.2, 0.0, f64::NAN, 0.0, 0.0, 0.0],
            40.0,
            5.0,
            |p| qd(p) == [0.0; 6],
        )
        .expect("a NaN target stops the arm");
    assert_eq!(state(&p), STATE_STOPPED);
    // CMD_STOP stops it.
    d.until(CMD_STOP, [0.0; 6], 1.0, 5.0, |p| {
        state(p) == STATE_STOPPED && qd(p) == [0.0; 6]
    })
    .expect("stops");
}

/// Controller time from the last counter sent to the watchdog stop of `script`, which then
/// needs a re-arm.
fn watchdog_time_over_rtde(script: &str) -> f64 {
    let sim = Sim::start(&["--model", "e-series"]);
    let mut d = Driver::connect(&sim);
    assert_eq!(sim.upload(script), "");
    let target = [0.2, 0.0, 0.0, 0.0, 0.0, 0.0];
    let p = d
        .until(CMD_SPEEDJ, target, 4.0, 5.0, |p| {
            state(p) == STATE_SPEEDJ && max_abs_diff(&qd(p), &target) < 1e-9
        })
        .expect("moving");
    let t_last_send = p.get_f64("timestamp").expect("timestamp");
    // Stop sending; keep reading.
    let p = watch(&mut d.client, Duration::from_secs(5), |p| {
        state(p) == STATE_WATCHDOG_STOP
    })
    .expect("watchdog stop");
    let t_stop = p.get_f64("timestamp").expect("timestamp");
    let p = watch(&mut d.client, Duration::from_secs(5), |p| qd(p) == [0.0; 6]).expect("arm stops");
    assert_eq!(state(&p), STATE_WATCHDOG_STOP);
    let msgs = d.client.take_messages();
    assert!(
        msgs.iter()
            .any(|m| m.text.contains("Watchdog: counter unchanged for more than")),
        "{msgs:?}"
    );
    // Advancing the counter with SPEEDJ does not re-arm: the arm stays still.
    for _ in 0..30 {
        let p = d.cycle(CMD_SPEEDJ, target, 4.0);
        assert_eq!(state(&p), STATE_WATCHDOG_STOP);
        assert_eq!(qd(&p), [0.0; 6]);
    }
    // CMD_STOP with the counter advancing re-arms; then SPEEDJ is accepted again.
    d.until(CMD_STOP, [0.0; 6], 4.0, 5.0, |p| state(p) == STATE_STOPPED)
        .expect("re-armed");
    d.until(CMD_SPEEDJ, target, 4.0, 5.0, |p| state(p) == STATE_SPEEDJ)
        .expect("speedj after re-arm");
    t_stop - t_last_send
}

#[test]
fn a_stalled_pc_side_trips_the_scripts_own_watchdog_and_needs_a_rearm() {
    // The last counter reaches the controller at or after `t_last_send`: the stop comes no
    // sooner than WATCHDOG_S after it, and later only by the link's delay (wide bound).
    let t = watchdog_time_over_rtde(PROGRAM);
    assert!(
        (WATCHDOG_S - 0.01..=WATCHDOG_S + 0.4).contains(&t),
        "watchdog after {t} s of controller time, WATCHDOG_S {WATCHDOG_S}"
    );
    // The same with the constant rewritten in a copy of the script: the test reads the script.
    let edited = PROGRAM.replace("WATCHDOG_S = 0.1\n", "WATCHDOG_S = 0.6\n");
    assert_eq!(script_constant(&edited, "WATCHDOG_S"), Some(0.6));
    let t = watchdog_time_over_rtde(&edited);
    assert!(
        (0.59..=0.6 + 0.4).contains(&t),
        "watchdog after {t} s of controller time, the copy's WATCHDOG_S 0.6"
    );
}

#[test]
fn a_dropped_connection_stops_the_arm_and_a_reconnect_sees_no_jump() {
    let sim = Sim::start(&["--model", "e-series"]);
    let mut monitor = Driver::monitor(&sim);
    let mut d = Driver::connect(&sim);
    sim.upload_our_program();
    let target = [0.0, 0.0, 0.0, 0.0, 0.0, 0.4];
    let p = d
        .until(CMD_SPEEDJ, target, 4.0, 5.0, |p| {
            state(p) == STATE_SPEEDJ && max_abs_diff(&qd(p), &target) < 1e-9
        })
        .expect("moving");
    let q_last = q(&p);
    let t_last = p.get_f64("timestamp").expect("timestamp");
    drop(d);
    // The monitor's queue still holds the packages from before the motion (the program starts
    // stopped and unarmed): look only after the last command.
    let p = watch(&mut monitor, Duration::from_secs(5), |p| {
        p.get_f64("timestamp").expect("timestamp") > t_last
            && state(p) == STATE_WATCHDOG_STOP
            && qd(p) == [0.0; 6]
    })
    .expect("the arm stops after the link drops");
    let q_stopped = q(&p);
    // Bounded travel: at most the watchdog bound at full speed plus the stopping distance.
    let bound = 0.4 * 0.5 + 0.4 * 0.4 / (2.0 * STOP_DECEL_RAD_S2);
    assert!(
        max_abs_diff(&q_stopped, &q_last) <= bound,
        "travelled {}",
        max_abs_diff(&q_stopped, &q_last)
    );
    // A new connection reads the same measured joints.
    let mut d2 = Driver::connect(&sim);
    let p = d2.client.receive(RECEIVE_TIMEOUT).expect("package");
    assert_eq!(q(&p), q_stopped);
    assert_eq!(state(&p), STATE_WATCHDOG_STOP);
    // And re-engaging starts from there: re-arm, then a slow move begins at q_stopped.
    d2.until(CMD_STOP, [0.0; 6], 4.0, 5.0, |p| state(p) == STATE_STOPPED)
        .expect("re-armed");
    let p = d2
        .until(CMD_SPEEDJ, [0.0, 0.0, 0.0, 0.0, 0.0, 0.01], 0.1, 5.0, |p| {
            state(p) == STATE_SPEEDJ
        })
        .expect("speedj");
    assert!(max_abs_diff(&q(&p), &q_stopped) < 1e-3);
}

#[test]
fn freedrive_is_entered_and_left_by_the_command_word() {
    let sim = Sim::start(&["--model", "cb3"]);
    let mut d = Driver::connect(&sim);
    sim.upload_our_program();
    let target = [0.1; 6];
    d.until(CMD_SPEEDJ, target, 2.0, 5.0, |p| {
        max_abs_diff(&qd(p), &target) < 1e-9
    })
    .expect("moving");
    let p = d
        .until(CMD_FREEDRIVE, [0.0; 6], 2.0, 5.0, |p| {
            state(p) == STATE_FREEDRIVE
        })
        .expect("freedrive");
    assert_eq!(state(&p), STATE_FREEDRIVE);
    let p = d
        .until(CMD_FREEDRIVE, [0.0; 6], 2.0, 5.0, |p| qd(p) == [0.0; 6])
        .expect("holds");
    assert_eq!(state(&p), STATE_FREEDRIVE);
    let q_held = q(&p);
    for _ in 0..20 {
        let p = d.cycle(CMD_FREEDRIVE, [0.0; 6], 2.0);
        assert_eq!(q(&p), q_held);
    }
    d.until(CMD_STOP, [0.0; 6], 2.0, 5.0, |p| state(p) == STATE_STOPPED)
        .expect("freedrive left");
}

#[test]
fn an_input_owned_by_one_client_is_in_use_for_another() {
    let sim = Sim::start(&["--model", "e-series"]);
    let d = Driver::connect(&sim);
    let mut other = sim.connect();
    match other.setup_inputs(&["input_double_register_10", REG_COMMAND]) {
        Err(RtdeError::InputInUse { name }) => assert_eq!(name, REG_COMMAND),
        other => panic!("expected InputInUse, got {other:?}"),
    }
    other
        .setup_inputs(&["input_double_register_10"])
        .expect("a free register");
    drop(d);
    // Once the owner is gone the register is free again.
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        match other.setup_inputs(&[REG_COMMAND]) {
            Ok(_) => break,
            Err(RtdeError::InputInUse { .. }) if Instant::now() < deadline => {
                std::thread::sleep(Duration::from_millis(20))
            }
            Err(e) => panic!("register not freed: {e}"),
        }
    }
}

/// Cycles (with `d`) until a text message containing `needle` arrives; all messages so far.
fn messages_until(d: &mut Driver, needle: &str) -> Vec<TextMessage> {
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut msgs = Vec::new();
    while Instant::now() < deadline && !msgs.iter().any(|m: &TextMessage| m.text.contains(needle)) {
        d.cycle(CMD_SPEEDJ, [0.5; 6], 2.0);
        msgs.extend(d.client.take_messages());
    }
    msgs
}

#[test]
fn programs_with_a_syntax_error_or_an_unknown_function_are_refused_with_line_and_reason() {
    let sim = Sim::start(&["--model", "e-series"]);
    let mut d = Driver::connect(&sim);
    for (script, reason) in [
        (
            "def broken():\n  x = 1\n  if x == 1\n    sync()\n  end\nend\n",
            "line 3: syntax error: expected ':', found the end of the line",
        ),
        (
            "def unknown():\n  sync()\n  movej_to_the_moon(1)\nend\n",
            "line 3: unknown function 'movej_to_the_moon'",
        ),
    ] {
        let answer = sim.upload(script);
        assert_eq!(
            answer.trim_end(),
            format!("Program refused: {reason}"),
            "the script port's answer"
        );
        let msgs = messages_until(&mut d, reason);
        assert!(
            msgs.iter()
                .any(|m| m.text == format!("Program refused: {reason}")
                    && m.level == TextMessage::ERROR),
            "{msgs:?}"
        );
        let log = std::fs::read_to_string(sim.log_path()).expect("log");
        assert!(log.contains(reason), "{log}");
        for _ in 0..20 {
            let p = d.cycle(CMD_SPEEDJ, [0.5; 6], 2.0);
            assert_eq!(qd(&p), [0.0; 6]);
            assert_eq!(p.get_u32("runtime_state"), Some(1), "stopped");
        }
    }
}

#[test]
fn textmsg_of_any_program_reaches_the_log_and_the_rtde_sessions() {
    let sim = Sim::start(&["--model", "cb3"]);
    let mut d = Driver::connect(&sim);
    // It waits for the driver's command word (1, CMD_SPEEDJ), so the register is really read.
    assert_eq!(sim.upload("def greet():\n  while read_input_integer_register(0) != 1:\n    sync()\n  end\n  n = read_input_integer_register(0)\n  textmsg(\"hello from line \", 3 + n)\nend\n"), "");
    let msgs = messages_until(&mut d, "Program greet finished");
    assert!(
        msgs.iter().any(|m| m.text == "hello from line 4"),
        "{msgs:?}"
    );
    let log = std::fs::read_to_string(sim.log_path()).expect("log");
    assert!(log.contains("hello from line 4"), "{log}");
}

#[test]
fn sending_values_that_do_not_match_the_recipe_is_refused() {
    let sim = Sim::start(&["--model", "e-series"]);
    let mut d = Driver::connect(&sim);
    let recipe = d.inputs.clone();
    let e = d
        .client
        .send(&recipe, &[glide_rtde::Value::Double(1.0)])
        .expect_err("refused");
    assert!(matches!(e, RtdeError::RecipeMismatch { .. }), "{e:?}");
    assert!(e.to_string().contains("INT32"), "{e}");
}

#[test]
fn dashboard_answers_its_small_command_set() {
    let sim = Sim::start(&[]);
    let s = TcpStream::connect_timeout(
        &SocketAddr::new(sim.ip, sim.ports.dashboard),
        CONNECT_TIMEOUT,
    )
    .expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(5)))
        .expect("timeout");
    let mut w = s.try_clone().expect("clone");
    let mut r = BufReader::new(s);
    let mut line = String::new();
    let mut ask = |cmd: &str, line: &mut String| {
        if !cmd.is_empty() {
            w.write_all(format!("{cmd}\n").as_bytes()).expect("send");
        }
        line.clear();
        r.read_line(line).expect("reply");
        line.trim_end().to_string()
    };
    assert_eq!(
        ask("", &mut line),
        "Connected: Universal Robots Dashboard Server"
    );
    assert_eq!(ask("robotmode", &mut line), "Robotmode: RUNNING");
    assert_eq!(ask("safetystatus", &mut line), "Safetystatus: NORMAL");
    assert_eq!(
        ask("unlock protective stop", &mut line),
        "Protective stop releasing"
    );
    assert_eq!(
        ask("fly away", &mut line),
        "could not understand: 'fly away'"
    );
}

#[test]
fn bad_arguments_give_clear_errors() {
    for (args, needle) in [
        (vec!["--initial-q", "1,2,3"], "six"),
        (vec!["--initial-q", "0,0,0,0,0,99"], "2π"),
        (vec!["--model", "cb4"], "cb4"),
        (vec!["--payload-kg", "-1"], "payload"),
        (vec!["--bind", "not-an-ip"], "not-an-ip"),
    ] {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_glide-ur-sim"))
            .args([
                "--rtde-port",
                "0",
                "--script-port",
                "0",
                "--dashboard-port",
                "0",
            ])
            .args(&args)
            .output()
            .expect("runs");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(
            out.status.code(),
            Some(2),
            "{args:?}: bad arguments exit with 2: {stderr}"
        );
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    }
}

#[test]
fn a_port_in_use_is_a_run_time_failure_with_exit_code_1() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").expect("a port");
    let port = taken.local_addr().expect("addr").port().to_string();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_glide-ur-sim"))
        .args([
            "--rtde-port",
            &port,
            "--script-port",
            "0",
            "--dashboard-port",
            "0",
        ])
        .output()
        .expect("runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(&format!("127.0.0.1:{port}")) && stderr.contains("RTDE"),
        "{stderr}"
    );
}
