//! A UR controller simulator for tests and development, faithful to the RTDE protocol: an RTDE
//! server, a script port whose uploads are run by a URScript interpreter ([`urscript`]; our
//! program is `glide_rtde::program::PROGRAM`), a small dashboard server, and UR10 kinematics
//! stepped at the controller rate (125 Hz CB3, 500 Hz e-Series) on a thread of its own. The
//! [`Controller`] is usable without the servers: [`in_process::InProcessArm`] is the one
//! device-io steps itself for desk runs.

pub mod controller;
pub mod in_process;
pub mod server;
pub mod urscript;

use std::net::{IpAddr, SocketAddr, TcpListener};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::thread;
use std::time::{Duration, Instant};

use anyhow::Context;
use glide_rtde::ControllerVersion;

pub use controller::Controller;

/// Which controller generation to simulate (rate, version and kinematics from the one model
/// definition, `glide_ur10::Model`).
pub use glide_ur10::Model;

/// The software version the simulated controller of `model` reports: the one its model says.
pub fn version_of(model: Model) -> ControllerVersion {
    let (major, minor) = model.controller_version();
    ControllerVersion {
        major,
        minor,
        bugfix: 0,
        build: 0,
    }
}

/// Everything the simulator is started with.
#[derive(Debug, Clone)]
pub struct Config {
    pub bind: IpAddr,
    /// 0 = any free port.
    pub rtde_port: u16,
    pub script_port: u16,
    pub dashboard_port: u16,
    pub model: Model,
    pub initial_q_rad: [f64; 6],
    pub payload_kg: f64,
    /// Flange → TCP, `[x, y, z, rx, ry, rz]` (m, rotation vector in rad).
    pub tcp_offset: [f64; 6],
    /// The highest RTDE protocol version the controller speaks: 2, or 1 for a controller
    /// whose software predates version 2 (it refuses a client asking for 2).
    pub rtde_protocol_version: u16,
    pub ports_file: Option<PathBuf>,
    /// Each RTDE output package goes out only every this many times it is due (1: as asked):
    /// a controller that streams its state slower than its rate, for tests of the PC side.
    pub stream_divisor: u64,
}

/// The ports actually bound.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ports {
    pub rtde: u16,
    pub script: u16,
    pub dashboard: u16,
}

impl Ports {
    pub fn to_toml(&self) -> String {
        format!(
            "rtde = {}\nscript = {}\ndashboard = {}\n",
            self.rtde, self.script, self.dashboard
        )
    }

    /// Reads a ports file as written by [`write_ports_file`].
    pub fn parse_toml(text: &str) -> Option<Ports> {
        let get = |key: &str| -> Option<u16> {
            text.lines().find_map(|l| {
                let (k, v) = l.split_once('=')?;
                (k.trim() == key).then(|| v.trim().parse().ok()).flatten()
            })
        };
        Some(Ports {
            rtde: get("rtde")?,
            script: get("script")?,
            dashboard: get("dashboard")?,
        })
    }
}

/// Writes the ports file atomically: a temporary file beside it, then a rename.
pub fn write_ports_file(path: &Path, ports: &Ports) -> anyhow::Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(format!(".tmp{}", std::process::id()));
    let tmp = PathBuf::from(tmp);
    std::fs::write(&tmp, ports.to_toml()).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path)
        .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))?;
    Ok(())
}

/// Checks the configuration; the message says what was expected and what was found.
pub fn validate(config: &Config) -> anyhow::Result<()> {
    anyhow::ensure!(
        (1..=1000).contains(&config.stream_divisor),
        "--stream-divisor: expected 1 (every package) to 1000, found {}",
        config.stream_divisor
    );
    for (i, q) in config.initial_q_rad.iter().enumerate() {
        anyhow::ensure!(
            q.is_finite() && q.abs() <= controller::JOINT_LIMIT_RAD,
            "--initial-q: joint {} must be a finite angle within ±2π rad, found {q}",
            i + 1
        );
    }
    anyhow::ensure!(
        config.payload_kg.is_finite() && (0.0..=12.5).contains(&config.payload_kg),
        "--payload-kg: expected 0..=12.5 kg (the UR10's rated payload is 10 kg), found {}",
        config.payload_kg
    );
    anyhow::ensure!(
        (1..=glide_rtde::protocol::PROTOCOL_VERSION).contains(&config.rtde_protocol_version),
        "--rtde-protocol: expected 1 or {}, found {}",
        glide_rtde::protocol::PROTOCOL_VERSION,
        config.rtde_protocol_version
    );
    anyhow::ensure!(
        config.tcp_offset.iter().all(|v| v.is_finite()),
        "--tcp-offset: expected six finite numbers, found {:?}",
        config.tcp_offset
    );
    Ok(())
}

fn bind(ip: IpAddr, port: u16, what: &str) -> anyhow::Result<TcpListener> {
    TcpListener::bind(SocketAddr::new(ip, port))
        .with_context(|| format!("cannot listen for {what} on {ip}:{port}"))
}

/// Why the simulator could not run: the exit code tells a bad configuration (2) from a
/// failure at run time (1), as docs/running.md documents.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// An argument or the configuration is wrong.
    #[error("{0:#}")]
    BadConfig(anyhow::Error),
    /// Something failed while starting or running (a port in use, a thread that died).
    #[error("{0:#}")]
    Runtime(anyhow::Error),
}

impl RunError {
    pub fn exit_code(&self) -> i32 {
        match self {
            RunError::BadConfig(_) => 2,
            RunError::Runtime(_) => 1,
        }
    }
}

/// Binds everything, writes the ports file, and runs until the process is ended.
pub fn run(config: Config) -> Result<(), RunError> {
    validate(&config).map_err(RunError::BadConfig)?;
    serve(config).map_err(RunError::Runtime)
}

fn serve(config: Config) -> anyhow::Result<()> {
    let rtde = bind(config.bind, config.rtde_port, "RTDE")?;
    let script = bind(config.bind, config.script_port, "scripts")?;
    let dashboard = bind(config.bind, config.dashboard_port, "the dashboard")?;
    let ports = Ports {
        rtde: rtde.local_addr()?.port(),
        script: script.local_addr()?.port(),
        dashboard: dashboard.local_addr()?.port(),
    };
    let mut controller = Controller::new(
        config.model,
        config.initial_q_rad,
        config.payload_kg,
        config.tcp_offset,
    );
    controller.rtde_protocol_version = config.rtde_protocol_version;
    controller.stream_divisor = config.stream_divisor;
    let shared: server::Shared = Arc::new(Mutex::new(controller));

    let tick_shared = shared.clone();
    let rate_hz = config.model.rtde_rate_hz();
    let ticker = thread::Builder::new()
        .name("controller".into())
        .spawn(move || tick_loop(tick_shared, rate_hz))?;
    {
        let s = shared.clone();
        thread::Builder::new()
            .name("rtde-accept".into())
            .spawn(move || server::serve_rtde(rtde, s))?;
        let s = shared.clone();
        thread::Builder::new()
            .name("script-accept".into())
            .spawn(move || server::serve_script(script, s))?;
        let s = shared.clone();
        thread::Builder::new()
            .name("dashboard-accept".into())
            .spawn(move || server::serve_dashboard(dashboard, s))?;
    }
    if let Some(path) = &config.ports_file {
        write_ports_file(path, &ports)?;
    }
    eprintln!(
        "glide-ur-sim: {:?} at {rate_hz} Hz on {}: rtde {}, script {}, dashboard {}",
        config.model, config.bind, ports.rtde, ports.script, ports.dashboard
    );
    ticker
        .join()
        .map_err(|_| anyhow::anyhow!("the controller thread panicked"))?;
    Ok(())
}

/// The controller clock: one [`Controller::step`] per period, sleeping to absolute deadlines.
/// A late thread catches up cycle by cycle (the controller time stays on its grid); more than
/// 50 cycles behind, it gives up the backlog and restarts the deadlines from now.
fn tick_loop(shared: server::Shared, rate_hz: f64) {
    let period = Duration::from_secs_f64(1.0 / rate_hz);
    let mut next = Instant::now() + period;
    loop {
        let now = Instant::now();
        if next > now {
            thread::sleep(next - now);
        }
        server::lock(&shared).step();
        next += period;
        let now = Instant::now();
        if now > next + period * 50 {
            next = now + period;
        }
    }
}
