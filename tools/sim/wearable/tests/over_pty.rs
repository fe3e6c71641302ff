//! End to end over a real pseudo-terminal: starts the `glide-wearable-sim` binary, opens its
//! symlink with `WearableLink::open` as device-io would open `/dev/rfcomm0`, and checks
//! commands, resynchronisation after garbage, the device's own watchdog, link loss and the
//! firmware-version check. Waits on conditions with generous deadlines (loaded 2-core CI).

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use glide_wearable_link::link::{FAULT_DEVICE_WATCHDOG, FAULT_FIRMWARE_MISMATCH};
use glide_wearable_link::protocol::{FAULT_TARGET_CLAMPED, FIRMWARE_VERSION};
use glide_wearable_link::{LinkError, WearableCommand, WearableLink, WearableState};

const DEADLINE: Duration = Duration::from_secs(30);
const BAUD: u32 = 115_200;

/// The simulator child; killed on drop.
struct Sim {
    child: Child,
    link: PathBuf,
    _dir: tempfile::TempDir,
}

impl Sim {
    fn start(extra: &[&str]) -> Sim {
        let dir = tempfile::tempdir().expect("tempdir");
        let link = dir.path().join("rfcomm0");
        let child = Command::new(env!("CARGO_BIN_EXE_glide-wearable-sim"))
            .arg("--link")
            .arg(&link)
            .args(extra)
            .stdin(Stdio::null())
            .spawn()
            .expect("start glide-wearable-sim");
        let sim = Sim {
            child,
            link,
            _dir: dir,
        };
        let t0 = Instant::now();
        while std::fs::symlink_metadata(&sim.link).is_err() {
            assert!(t0.elapsed() < DEADLINE, "the sim never created its symlink");
            std::thread::sleep(Duration::from_millis(10));
        }
        sim
    }

    fn path(&self) -> &str {
        self.link.to_str().expect("utf-8 temp path")
    }

    /// SIGTERM, then waits; returns whether it exited successfully.
    fn terminate(&mut self) -> bool {
        let pid = libc::pid_t::try_from(self.child.id()).expect("pid");
        // SAFETY: signalling our own child by its pid.
        unsafe { libc::kill(pid, libc::SIGTERM) };
        self.child.wait().is_ok_and(|s| s.success())
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn open(sim: &Sim) -> WearableLink {
    WearableLink::open(sim.path(), BAUD).unwrap_or_else(|e| panic!("open: {e}"))
}

/// Cycles every 2 ms with `command` until `done` holds; panics at the deadline.
fn cycle_until(
    link: &mut WearableLink,
    command: Option<&WearableCommand>,
    what: &str,
    mut done: impl FnMut(&WearableState, &WearableLink) -> bool,
) -> WearableState {
    let t0 = Instant::now();
    loop {
        let s = link
            .cycle(command, Instant::now())
            .unwrap_or_else(|e| panic!("{what}: {e}"));
        if done(&s, link) {
            return s;
        }
        assert!(
            t0.elapsed() < DEADLINE,
            "{what}: not reached; last state {s:?}, counters {:?}",
            link.counters()
        );
        std::thread::sleep(Duration::from_millis(2));
    }
}

fn command(servo_rad: [f64; 2], motors: [u8; 2]) -> WearableCommand {
    WearableCommand {
        servo_angle_rad: servo_rad,
        motor_on: motors,
        ..WearableCommand::default()
    }
}

#[test]
fn commands_reach_the_device_at_sg90_speed() {
    let sim = Sim::start(&[]);
    let mut link = open(&sim);
    // The port is exclusive: a second opener is told so, by path.
    match WearableLink::open(sim.path(), BAUD) {
        Err(e @ LinkError::Open { .. }) => assert!(e.to_string().contains(sim.path()), "{e}"),
        other => panic!("second open: {:?}", other.map(|_| ())),
    }
    let c = command([std::f64::consts::PI, -0.5], [1, 0]);
    let sg90_deg_s = 600.0;
    let t0 = Instant::now();
    let mut moving_seen = false;
    let s = cycle_until(&mut link, Some(&c), "servos at target", |s, l| {
        let Some(d) = l.device_state() else {
            return false;
        };
        let elapsed_s = t0.elapsed().as_secs_f64();
        let lower_deg = f64::from(d.servo_lower_centideg) / 100.0;
        let upper_deg = f64::from(d.servo_upper_centideg) / 100.0;
        // Never faster than an SG90: the device cannot have moved further than that since the
        // command was first sent, give or take one device step (the firmware applies a new
        // target over the whole step it arrived in; a stalled sim makes that step long, hence
        // 0.1 s of slack: still far from the 90° a jump to the target would be).
        let slack_s = 0.1;
        let reach_deg = sg90_deg_s * (elapsed_s + slack_s);
        assert!(
            lower_deg <= 90.0 + reach_deg,
            "lower {lower_deg}° after {elapsed_s} s"
        );
        assert!(
            upper_deg >= 90.0 - reach_deg,
            "upper {upper_deg}° after {elapsed_s} s"
        );
        moving_seen |= lower_deg > 90.0 && lower_deg < 180.0;
        s.link_up == 1 && d.servo_lower_centideg == 18000 && d.servo_upper_centideg == 0
    });
    assert!((s.servo_angle_rad[0] - std::f64::consts::PI).abs() < 1e-9);
    assert_eq!(s.servo_angle_rad[1], 0.0, "clamped to the servo's range");
    assert_eq!(s.motor_on, [1, 0]);
    assert_ne!(
        s.faults & u32::from(FAULT_TARGET_CLAMPED),
        0,
        "the clamp is reported"
    );
    assert_eq!(s.faults & FAULT_DEVICE_WATCHDOG, 0);
    assert_eq!(s.firmware_version, FIRMWARE_VERSION);
    eprintln!("intermediate position observed: {moving_seen}");
    // And back, with the other motor.
    let c = command(
        [std::f64::consts::FRAC_PI_2, std::f64::consts::FRAC_PI_2],
        [0, 1],
    );
    let s = cycle_until(&mut link, Some(&c), "back to centre", |s, l| {
        l.device_state()
            .is_some_and(|d| d.servo_lower_centideg == 9000 && d.servo_upper_centideg == 9000)
            && s.motor_on == [0, 1]
    });
    assert_eq!(s.link_up, 1);
    assert!(link.counters().commands_sent >= 2);
}

#[test]
fn garbage_is_skipped_and_the_link_resynchronises() {
    let sim = Sim::start(&["--garbage-every-s", "0.1"]);
    let mut link = open(&sim);
    cycle_until(&mut link, None, "link up", |s, _| s.link_up == 1);
    cycle_until(&mut link, None, "garbage rejected", |_, l| {
        l.frames_rejected() >= 3
    });
    let received = link.counters().frames_received;
    let rejected = link.frames_rejected();
    let s = cycle_until(&mut link, None, "states keep coming", |s, l| {
        s.link_up == 1
            && l.counters().frames_received >= received + 20
            && l.frames_rejected() > rejected
    });
    assert_eq!(
        s.faults & FAULT_DEVICE_WATCHDOG,
        0,
        "our heartbeats got through the noise"
    );
}

#[test]
fn silence_from_the_pc_makes_the_device_warn_by_itself() {
    let sim = Sim::start(&[]);
    let mut link = open(&sim);
    let quiet = command([1.0, 2.0], [0, 0]);
    cycle_until(&mut link, Some(&quiet), "link up, motors off", |s, l| {
        s.link_up == 1 && s.motor_on == [0, 0] && l.counters().commands_sent >= 1
    });
    // Not a byte from the PC for well over the device's 0.5 s watchdog.
    std::thread::sleep(Duration::from_millis(1500));
    let s = cycle_until(&mut link, None, "device watchdog", |s, _| {
        s.faults & FAULT_DEVICE_WATCHDOG != 0
    });
    assert_eq!(s.motor_on, [1, 1], "both motors warn the wearer");
    // Heartbeats alone do not clear it; a command does.
    let s = link.cycle(None, Instant::now()).expect("cycle");
    assert_ne!(s.faults & FAULT_DEVICE_WATCHDOG, 0);
    let s = cycle_until(&mut link, Some(&quiet), "cleared by a command", |s, _| {
        s.faults & FAULT_DEVICE_WATCHDOG == 0 && s.motor_on == [0, 0]
    });
    assert_eq!(s.link_up, 1);
}

#[test]
fn stopping_the_sim_drops_link_up_within_the_timeout() {
    let mut sim = Sim::start(&[]);
    let mut link = open(&sim);
    cycle_until(&mut link, None, "link up", |s, _| s.link_up == 1);
    assert!(sim.terminate(), "the sim exits cleanly on SIGTERM");
    assert!(
        std::fs::symlink_metadata(&sim.link).is_err(),
        "the sim removed its symlink"
    );
    let dead = Instant::now();
    let timeout = Duration::from_secs_f64(link.config().link_timeout_s);
    // Whatever was still in flight is read now ...
    while dead.elapsed() < Duration::from_millis(50) {
        link.cycle(None, Instant::now()).expect("cycle");
        std::thread::sleep(Duration::from_millis(2));
    }
    // ... so one timeout after that the link is down, exactly.
    let drained = Instant::now();
    let s = link
        .cycle(None, drained + timeout + Duration::from_millis(1))
        .expect("cycle");
    assert_eq!(s.link_up, 0);
    // And in real time too.
    let s = cycle_until(&mut link, None, "link down", |s, _| s.link_up == 0);
    assert_eq!(s.link_up, 0);
    assert!(
        dead.elapsed() < timeout + Duration::from_secs(5),
        "took {:?}",
        dead.elapsed()
    );
}

#[test]
fn a_wrong_firmware_version_is_reported_once() {
    let sim = Sim::start(&["--firmware-version", "0x00020000"]);
    let mut link = open(&sim);
    let t0 = Instant::now();
    let mut mismatches = 0;
    let mut flagged = None;
    while t0.elapsed() < DEADLINE {
        match link.cycle(None, Instant::now()) {
            Err(LinkError::FirmwareMismatch { expected, found }) => {
                assert_eq!((expected, found), (FIRMWARE_VERSION, 0x0002_0000));
                mismatches += 1;
            }
            Err(e) => panic!("{e}"),
            Ok(s) if mismatches > 0 && s.link_up == 1 && link.counters().frames_received > 30 => {
                flagged = Some(s);
                break;
            }
            Ok(_) => {}
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    assert_eq!(mismatches, 1, "reported exactly once");
    let s = flagged.expect("state after the mismatch");
    assert_ne!(s.faults & FAULT_FIRMWARE_MISMATCH, 0);
    assert_eq!(s.firmware_version, 0x0002_0000);
}
