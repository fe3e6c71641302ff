//! `glide-dashboard` against the real controller simulator `glide-ur-sim`: the client library's
//! typed requests, the binary's read commands, the unlock refused outside a protective stop,
//! and a closed port reported with its address.

use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::thread;
use std::time::{Duration, Instant};

use glide_dashboard::{DashboardClient, DashboardError, ProgramRun, RobotMode, SafetyStatus};

const TIMEOUT: Duration = Duration::from_secs(3);

/// A running `glide-ur-sim` on free loopback ports, killed on drop.
struct Sim {
    child: Child,
    dir: PathBuf,
    dashboard: u16,
}

impl Drop for Sim {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// The simulator binary: next to this test's `deps/` folder, i.e. `target/release/`.
fn sim_binary() -> PathBuf {
    let exe = std::env::current_exe().expect("the test executable's path");
    let bin_dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("the test executable sits in <target>/<profile>/deps/");
    let sim = bin_dir.join("glide-ur-sim");
    assert!(
        sim.is_file(),
        "{} is missing: build the workspace first (cargo build --release), or at least \
         cargo build --release -p glide-ur-sim",
        sim.display()
    );
    sim
}

/// A fresh folder under the system's temp dir.
fn temp_dir() -> PathBuf {
    static N: AtomicUsize = AtomicUsize::new(0);
    let dir = std::env::temp_dir().join(format!(
        "glide-dashboard-test-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create a temp dir");
    dir
}

/// `key = N` from the simulator's ports file.
fn port_of(text: &str, key: &str) -> Option<u16> {
    text.lines().find_map(|line| {
        let (k, v) = line.split_once('=')?;
        (k.trim() == key).then(|| v.trim().parse().ok()).flatten()
    })
}

impl Sim {
    fn start() -> Sim {
        let dir = temp_dir();
        let ports_file = dir.join("ports.toml");
        let child = Command::new(sim_binary())
            .args([
                "--rtde-port",
                "0",
                "--script-port",
                "0",
                "--dashboard-port",
                "0",
            ])
            .arg("--ports-file")
            .arg(&ports_file)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start glide-ur-sim");
        let mut sim = Sim {
            child,
            dir,
            dashboard: 0,
        };
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            if let Ok(text) = std::fs::read_to_string(&ports_file) {
                let all = ["rtde", "script", "dashboard"].map(|k| port_of(&text, k));
                if let [Some(_), Some(_), Some(dashboard)] = all {
                    sim.dashboard = dashboard;
                    return sim;
                }
            }
            if let Ok(Some(status)) = sim.child.try_wait() {
                panic!("glide-ur-sim exited before writing its ports file: {status}");
            }
            assert!(
                Instant::now() < deadline,
                "glide-ur-sim wrote no complete ports file within 10 s"
            );
            thread::sleep(Duration::from_millis(20));
        }
    }

    fn addr(&self) -> String {
        format!("127.0.0.1:{}", self.dashboard)
    }
}

/// Runs the `glide-dashboard` binary with stdin not a terminal.
fn dashboard(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_glide-dashboard"))
        .args(args)
        .stdin(Stdio::null())
        .output()
        .expect("run glide-dashboard")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

#[test]
fn client_reads_the_simulators_state() {
    let sim = Sim::start();
    let mut c = DashboardClient::connect(&sim.addr(), TIMEOUT).expect("connect to the sim");
    assert_eq!(c.robot_mode().expect("robot mode"), RobotMode::Running);
    assert_eq!(
        c.safety_status().expect("safety status"),
        SafetyStatus::Normal
    );
    let program = c.program_state().expect("program state");
    assert!(
        matches!(program.run, ProgramRun::Stopped | ProgramRun::Playing),
        "{program:?}"
    );
    assert_eq!(
        c.request("no such command").expect("a reply"),
        "could not understand: 'no such command'"
    );
    // The connection still works after an unknown command.
    assert_eq!(c.robot_mode().expect("robot mode"), RobotMode::Running);
}

#[test]
fn binary_prints_the_state() {
    let sim = Sim::start();
    let port = sim.dashboard.to_string();
    let base = ["--host", "127.0.0.1", "--port", port.as_str()];
    for (command, expected) in [("robot-mode", "RUNNING"), ("safety-status", "NORMAL")] {
        let out = dashboard(&[&base[..], &[command]].concat());
        assert!(out.status.success(), "{command}: {}", text(&out.stderr));
        assert_eq!(text(&out.stdout).trim(), expected, "{command}");
    }
    let out = dashboard(&[&base[..], &["program-state"]].concat());
    assert!(out.status.success(), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert!(
        stdout.starts_with("STOPPED") || stdout.starts_with("PLAYING"),
        "{stdout}"
    );
}

#[test]
fn unlock_is_refused_when_status_is_normal() {
    let sim = Sim::start();
    let port = sim.dashboard.to_string();
    // Even with the confirmation flag: there is no protective stop to unlock.
    for extra in [&[][..], &["--yes-i-checked-the-cell"][..]] {
        let args = [
            &[
                "--host",
                "127.0.0.1",
                "--port",
                port.as_str(),
                "unlock-protective-stop",
            ][..],
            extra,
        ]
        .concat();
        let out = dashboard(&args);
        let stderr = text(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
        assert!(stderr.contains("NORMAL"), "{stderr}");
        assert!(stderr.contains("not PROTECTIVE_STOP"), "{stderr}");
        assert!(stderr.contains("nothing sent"), "{stderr}");
        assert!(
            !text(&out.stdout).contains("releasing"),
            "{}",
            text(&out.stdout)
        );
    }
    // The simulator is still in its normal state and answering.
    let mut c = DashboardClient::connect(&sim.addr(), TIMEOUT).expect("connect to the sim");
    assert_eq!(
        c.safety_status().expect("safety status"),
        SafetyStatus::Normal
    );
}

/// A loopback port nothing listens on (bound, then released).
fn closed_port() -> u16 {
    let listener = TcpListener::bind("127.0.0.1:0").expect("bind a free port");
    listener.local_addr().expect("its address").port()
}

#[test]
fn closed_port_is_an_error_naming_the_address() {
    let port = closed_port();
    let addr = format!("127.0.0.1:{port}");
    let e = DashboardClient::connect(&addr, TIMEOUT).expect_err("nothing listens there");
    assert!(matches!(&e, DashboardError::Connect { addr: a, .. } if *a == addr));

    let port = port.to_string();
    let out = dashboard(&["--host", "127.0.0.1", "--port", &port, "robot-mode"]);
    let stderr = text(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.starts_with("glide-dashboard: error: "), "{stderr}");
    assert!(stderr.contains(&addr), "{stderr}");
}

#[test]
fn bad_arguments_and_config_exit_2() {
    let out = dashboard(&["--port", "not-a-port", "robot-mode"]);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    let out = dashboard(&[
        "--host",
        "127.0.0.1",
        "--port",
        "1",
        "--timeout",
        "0",
        "robot-mode",
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    let missing = temp_dir().join("no-such-workcell.toml");
    let missing = missing.to_string_lossy().into_owned();
    let out = dashboard(&["--config", &missing, "robot-mode"]);
    let stderr = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("no-such-workcell.toml"), "{stderr}");
}

#[test]
fn host_and_port_default_from_the_config() {
    let sim = Sim::start();
    let config = glide_config::WorkcellConfig::shipped_path();
    let config = config.to_string_lossy().into_owned();
    // The config's host (127.0.0.1) with the simulator's port.
    let port = sim.dashboard.to_string();
    let out = dashboard(&["--config", &config, "--port", &port, "robot-mode"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert_eq!(text(&out.stdout).trim(), "RUNNING");
}
