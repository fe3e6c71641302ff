//! The UR10 over RTDE: uploads our URScript program (`urscript/glide_control.script`, embedded
//! at build time), owns the program's input registers, and each controller cycle reads the
//! controller's state package and writes the command word, the watchdog counter and the joint
//! speed targets. The controller's clock paces the loop (`self_paced`).
//!
//! A link lost after the first connection (no state package for `receive_timeout`, a malformed
//! package, a closed socket) is reported and got back in the background: the program's own
//! watchdog has stopped the arm by then, device-io publishes no robot state meanwhile (so
//! everything downstream holds FDCM) and keeps the wearable link and its heartbeat going, and a
//! thread connects afresh with a growing pause between attempts, uploads and re-arms the
//! program with the stop command; motion resumes only from the state measured after that. The
//! first connection is not retried: a controller unreachable at start ends device-io with the
//! reason.
//!
//! The arm moves only while the controller's TCP offset is `robot.tcp_offset` (control's
//! kinematics steer that point, and the hand's distance is measured to the TCP the controller
//! reports). Freedrive is entered only when the payload matches too (a wrong payload makes the
//! arm sag), is kept alive by commanding it every cycle, is reported in the robot state, and
//! falls back to a stop when the program does not hold it.

use std::io::Write;
use std::net::{SocketAddr, TcpStream, ToSocketAddrs};
use std::os::fd::RawFd;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::params::RobotConfig;
use glide_rtde::client::{DataPackage, InputRecipe, RtdeClient, RtdeError};
use glide_rtde::program;
use glide_rtde::protocol::Value;
use glide_ur10::Model as RobotModel;
use ipc_types::{RobotMode, RobotState};
use nalgebra::{UnitQuaternion, Vector3};

use crate::driver::{DriverError, RobotDriver};
use crate::guard::RobotAction;
use glide_rtde::link::InProcessController;

/// Our program, as uploaded to the controller (`urscript/glide_control.script`, embedded by
/// `glide_rtde::program`, which also reads its constants).
pub const PROGRAM: &str = program::PROGRAM;
/// How long the controller's answer to an upload is read, seconds.
const UPLOAD_ANSWER_S: f64 = 0.5;
/// UR's runtime_state PLAYING.
const UR_RUNTIME_PLAYING: u32 = 2;

/// How long the program may take to report that it runs after the upload, seconds.
const PROGRAM_START_TIMEOUT_S: f64 = 3.0;
/// How long a commanded freedrive may go unconfirmed by the program before the driver gives up
/// on it and stops the arm instead, seconds.
const FREEDRIVE_CONFIRM_S: f64 = 0.5;
/// How long a freedrive request may go without the program in freedrive: the confirmation time,
/// plus the longest braking while the program says it brakes on its way there.
fn freedrive_deadline_s(program_state: i32) -> f64 {
    if program_state == program::STATE_BRAKING {
        FREEDRIVE_CONFIRM_S + program::MAX_BRAKING_S
    } else {
        FREEDRIVE_CONFIRM_S
    }
}
/// Controller cycles a state package stays fresh enough to act on: a command between cycles
/// acts on the newest state, never on one the controller has moved on from for long.
const STATE_FRESH_CYCLES: f64 = 2.5;
/// UR's robot mode RUNNING and safety mode NORMAL.
const UR_ROBOT_MODE_RUNNING: i32 = 7;
const UR_SAFETY_MODE_NORMAL: i32 = 1;
/// Pause after the first failed reconnection attempt, seconds; it doubles per failure up to
/// [`RECONNECT_PAUSE_MAX_S`].
const RECONNECT_PAUSE_S: f64 = 0.1;
const RECONNECT_PAUSE_MAX_S: f64 = 2.0;
/// A session lost sooner than this after it was opened is a quick loss: the next attempt
/// waits (as after a failed one), and after [`MAX_QUICK_LOSSES`] in a row the driver gives up
/// and device-io ends, so the watchdog's restart back-off and crash-loop hold take over from a
/// controller that drops every link it accepts.
const SESSION_SETTLED_S: f64 = 5.0;
const MAX_QUICK_LOSSES: u32 = 5;
const DEVICE: &str = "UR controller";

/// Where and what the controller is, from the config (and `--ur-ports-file`).
#[derive(Debug, Clone)]
pub struct RtdeSettings {
    /// RTDE, port 30004 on a real controller.
    pub rtde: SocketAddr,
    /// The primary/secondary interface that takes a URScript program, port 30002.
    pub script: SocketAddr,
    /// Connect and handshake timeout.
    pub connect_timeout: Duration,
    /// A controller cycle without a state package longer than this is a lost link.
    pub receive_timeout: Duration,
    /// The arm's model: the controller's major version must match (3 CB3, 5 e-Series).
    pub model: RobotModel,
    /// Output rate, Hz (125 CB3, 500 e-Series).
    pub rate_hz: f64,
    /// Payload the controller must report before freedrive, kg, and the tolerance.
    pub payload_kg: f64,
    /// Tolerance on the payload, kg.
    pub payload_tolerance_kg: f64,
    /// TCP offset the controller must report before any motion (x, y, z m; rx, ry, rz rad).
    pub tcp_offset: [f64; 6],
    /// Tolerance on the TCP offset, m (and rad for the rotation).
    pub tcp_tolerance: f64,
    /// The program to upload: [`PROGRAM`] (another text only for tests and debugging).
    pub program: String,
    /// Run first by the threads the driver starts beside the control loop (reconnection): the
    /// stage gives `glide_runtime::stage::this_thread_on_normal_scheduler`, so they cannot take
    /// device-io's real-time priority from the safety chain.
    pub on_side_thread: fn(),
}

impl RtdeSettings {
    /// From the robot's config; `ports` (rtde, script) replace the configured ports when given.
    pub fn from_config(
        robot: &RobotConfig,
        ports: Option<(u16, u16)>,
        on_side_thread: fn(),
    ) -> Result<Self, DriverError> {
        let cfg = &robot.rtde;
        let (rtde_port, script_port) = ports.unwrap_or((cfg.rtde_port, cfg.script_port));
        let resolve = |port: u16| -> Result<SocketAddr, DriverError> {
            (cfg.host.as_str(), port)
                .to_socket_addrs()
                .ok()
                .and_then(|mut a| a.next())
                .ok_or_else(|| DriverError::LinkLost {
                    device: "UR controller".into(),
                    why: format!("robot.rtde.host '{}' does not resolve", cfg.host),
                })
        };
        Ok(Self {
            rtde: resolve(rtde_port)?,
            script: resolve(script_port)?,
            connect_timeout: Duration::from_secs_f64(cfg.connect_timeout_s),
            receive_timeout: Duration::from_secs_f64(cfg.receive_timeout_s),
            model: robot.model,
            rate_hz: robot.rate_hz,
            payload_kg: cfg.payload_kg,
            payload_tolerance_kg: cfg.payload_tolerance_kg,
            tcp_offset: robot.tcp_offset,
            tcp_tolerance: cfg.tcp_tolerance,
            program: PROGRAM.to_string(),
            on_side_thread,
        })
    }
}

/// The arm behind a live RTDE session running our program.
pub struct RtdeUr10 {
    settings: RtdeSettings,
    /// None while the link is down and `reconnect` gets it back.
    session: Option<Session>,
    reconnect: Option<Reconnect>,
    /// When the current (or last) session was opened.
    session_opened: Instant,
    /// Sessions lost in a row within [`SESSION_SETTLED_S`] of being opened.
    quick_losses: u32,
    /// Why the driver stopped reconnecting, once it has.
    gave_up: Option<String>,
    notices: Vec<String>,
    /// The controller runs in this process ([`RtdeUr10::in_process`]): device-io paces the
    /// cycles, and a lost link is not got back.
    in_process: bool,
}

/// One reconnection attempt's outcome, and what the controller said meanwhile.
type Attempt = (Result<Session, DriverError>, Vec<String>);

/// Getting a lost link back.
struct Reconnect {
    /// Attempts made so far.
    attempts: u32,
    /// The attempt under way, if one is.
    running: Option<JoinHandle<Attempt>>,
    /// When the next attempt may start.
    next_at: Instant,
    since: Instant,
}

/// Where a session's state packages come from and its inputs go.
enum Link {
    /// A controller over RTDE (boxed: the client's buffers dwarf the other variant).
    Rtde(Box<RtdeClient>),
    /// The controller simulated in this process, stepped one cycle per package.
    InProcess(Box<dyn InProcessController>),
}

impl Link {
    fn receive(&mut self, timeout: Duration) -> Result<DataPackage, RtdeError> {
        let mut p = DataPackage::empty();
        self.receive_latest_into(timeout, &mut p)?;
        Ok(p)
    }

    /// The newest package, and how many the controller sent since the last read.
    fn receive_latest_into(
        &mut self,
        timeout: Duration,
        package: &mut DataPackage,
    ) -> Result<u32, RtdeError> {
        match self {
            Link::Rtde(c) => c.receive_latest_into(timeout, package),
            Link::InProcess(c) => {
                c.cycle_into(package);
                Ok(1)
            }
        }
    }

    fn send(&mut self, inputs: &InputRecipe, values: &[Value]) -> Result<(), RtdeError> {
        match self {
            Link::Rtde(c) => c.send(inputs, values),
            Link::InProcess(c) => {
                c.write_inputs(values);
                Ok(())
            }
        }
    }

    fn take_messages(&mut self) -> Vec<glide_rtde::TextMessage> {
        match self {
            Link::Rtde(c) => c.take_messages(),
            Link::InProcess(c) => c.take_messages(),
        }
    }
}

struct Session {
    client: Link,
    inputs: InputRecipe,
    counter: i32,
    /// When the current freedrive request began (None: not asking for freedrive).
    freedrive_asked: Option<Instant>,
    /// The driver gave up on freedrive in this request (or refused it): holding a stop.
    freedrive_failed: bool,
    /// Sending the stop command until the program, stopped by its own watchdog, re-arms.
    rearming: bool,
    /// The controller's TCP offset is not `robot.tcp_offset`: holding a stop until it is.
    tcp_mismatch: bool,
    /// The newest state package, read by `read_state` into this kept buffer (no allocation
    /// per cycle); `command` acts on it (every cycle, and for each new command in between).
    latest: DataPackage,
    /// When `latest` came (None: nothing since connecting).
    latest_at: Option<Instant>,
    /// How many packages the read that brought `latest` took in (the others were older).
    latest_packages: u32,
    /// The controller's version (major, minor, bugfix, build); zeros for the in-process arm.
    version: [u32; 4],
}

/// The pause after the `n`th failure in a row (n ≥ 1), seconds.
fn reconnect_pause_s(n: u32) -> f64 {
    (RECONNECT_PAUSE_S * 2f64.powi(n.clamp(1, 16) as i32 - 1)).min(RECONNECT_PAUSE_MAX_S)
}

fn lost(why: impl std::fmt::Display) -> DriverError {
    DriverError::LinkLost {
        device: DEVICE.into(),
        why: why.to_string(),
    }
}

impl RtdeUr10 {
    /// Connects, checks the controller, uploads the program and waits until it runs.
    pub fn connect(settings: RtdeSettings) -> Result<Self, DriverError> {
        let mut notices = Vec::new();
        let session = open_session(&settings, &mut notices)?;
        Ok(Self {
            settings,
            session: Some(session),
            reconnect: None,
            session_opened: Instant::now(),
            quick_losses: 0,
            gave_up: None,
            notices,
            in_process: false,
        })
    }

    /// The arm of `robot` simulated in this process: the controller `open` makes with our
    /// program (`glide_ur_sim::in_process::InProcessArm` on a desk), driven exactly as over
    /// RTDE (same registers, same re-arming, same checks of the payload and the TCP); one
    /// controller cycle per `read_state`, paced by device-io. `open` gets the program to run
    /// and says why it could not start it.
    pub fn in_process(
        robot: &RobotConfig,
        open: impl FnOnce(&str) -> Result<Box<dyn InProcessController>, String>,
    ) -> Result<Self, DriverError> {
        let unused: SocketAddr = ([0, 0, 0, 0], 0).into();
        let settings = RtdeSettings {
            rtde: unused,
            script: unused,
            connect_timeout: Duration::from_secs_f64(robot.rtde.connect_timeout_s),
            receive_timeout: Duration::from_secs_f64(robot.rtde.receive_timeout_s),
            model: robot.model,
            rate_hz: robot.rate_hz,
            payload_kg: robot.rtde.payload_kg,
            payload_tolerance_kg: robot.rtde.payload_tolerance_kg,
            tcp_offset: robot.tcp_offset,
            tcp_tolerance: robot.rtde.tcp_tolerance,
            program: PROGRAM.to_string(),
            // No side threads: an in-process session is never reconnected.
            on_side_thread: || {},
        };
        let controller = open(&settings.program).map_err(|why| DriverError::LinkLost {
            device: "in-process UR controller".into(),
            why: format!("our program was refused: {why}"),
        })?;
        let inputs = InputRecipe {
            id: 1,
            names: program::DRIVER_INPUTS
                .iter()
                .map(|n| n.to_string())
                .collect(),
            types: program::DRIVER_INPUTS
                .iter()
                .filter_map(|n| glide_rtde::variables::input_type(n))
                .collect(),
        };
        let mut session = Session {
            client: Link::InProcess(controller),
            inputs,
            counter: 0,
            freedrive_asked: None,
            freedrive_failed: false,
            rearming: false,
            tcp_mismatch: false,
            latest: DataPackage::empty(),
            latest_at: None,
            latest_packages: 0,
            version: [0; 4],
        };
        arm_program(&mut session, &settings)?;
        let mut notices: Vec<String> = session
            .client
            .take_messages()
            .into_iter()
            .map(|m| format!("controller: {} ({})", m.text, m.source))
            .collect();
        notices.push(format!(
            "simulated UR {:?} controller in process at {} Hz, program running",
            robot.model, robot.rate_hz
        ));
        Ok(Self {
            settings,
            session: Some(session),
            reconnect: None,
            session_opened: Instant::now(),
            quick_losses: 0,
            gave_up: None,
            notices,
            in_process: true,
        })
    }

    /// Text the controller sent and what the driver decided, for the journal.
    pub fn take_notices(&mut self) -> Vec<String> {
        std::mem::take(&mut self.notices)
    }

    /// The session ended: say why and start getting it back, or give up after too many
    /// quick losses in a row.
    fn link_lost(&mut self, why: impl std::fmt::Display) -> DriverError {
        self.session = None;
        if self.in_process {
            let gave_up = format!("the in-process controller failed: {why}");
            self.notices.push(gave_up.clone());
            self.gave_up = Some(gave_up.clone());
            return lost(gave_up);
        }
        let now = Instant::now();
        if now.duration_since(self.session_opened).as_secs_f64() < SESSION_SETTLED_S {
            self.quick_losses += 1;
        } else {
            self.quick_losses = 0;
        }
        if self.quick_losses >= MAX_QUICK_LOSSES {
            let gave_up = format!(
                "link to the controller at {} lost {MAX_QUICK_LOSSES} times in a row within {SESSION_SETTLED_S} s of connecting (last: {why}); no more reconnecting here",
                self.settings.rtde
            );
            self.notices.push(gave_up.clone());
            self.gave_up = Some(gave_up.clone());
            self.reconnect = None;
            return lost(gave_up);
        }
        // A session that lived is got back at once; after a quick loss, the next attempt waits.
        let pause = if self.quick_losses == 0 {
            0.0
        } else {
            reconnect_pause_s(self.quick_losses)
        };
        self.notices.push(format!("link to the controller at {} lost: {why}; reconnecting in {pause:.1} s (the program's own watchdog stops the arm meanwhile)", self.settings.rtde));
        self.reconnect = Some(Reconnect {
            attempts: 0,
            running: None,
            next_at: now + Duration::from_secs_f64(pause),
            since: now,
        });
        self.poll_reconnect();
        DriverError::Reconnecting { device: DEVICE }
    }

    /// Moves the reconnection on: collects a finished attempt, starts the next one when due.
    fn poll_reconnect(&mut self) {
        let Some(mut r) = self.reconnect.take() else {
            return;
        };
        if let Some(attempt) = r.running.take() {
            if !attempt.is_finished() {
                r.running = Some(attempt);
                self.reconnect = Some(r);
                return;
            }
            r.attempts += 1;
            let failure = match attempt.join() {
                Ok((Ok(session), notices)) => {
                    self.notices.extend(notices);
                    self.notices.push(format!("reconnected to the controller at {} after {:.1} s ({} attempt(s)); motion resumes from the measured state", self.settings.rtde, r.since.elapsed().as_secs_f64(), r.attempts));
                    self.session = Some(session);
                    self.session_opened = Instant::now();
                    return;
                }
                Ok((Err(e), notices)) => {
                    self.notices.extend(notices);
                    e.to_string()
                }
                Err(_) => "the connecting thread panicked".to_string(),
            };
            let pause = reconnect_pause_s(r.attempts);
            self.notices.push(format!(
                "reconnection attempt {} failed: {failure}; next in {pause:.1} s",
                r.attempts
            ));
            r.next_at = Instant::now() + Duration::from_secs_f64(pause);
        }
        if Instant::now() >= r.next_at {
            let settings = self.settings.clone();
            let spawned = std::thread::Builder::new()
                .name("rtde-reconnect".into())
                .spawn(move || {
                    // The handshake and the upload need no real-time priority: leave device-io's
                    // SCHED_FIFO to its control loop, so this thread cannot delay the safety chain.
                    (settings.on_side_thread)();
                    let mut notices = Vec::new();
                    let session = open_session(&settings, &mut notices);
                    (session, notices)
                });
            match spawned {
                Ok(handle) => r.running = Some(handle),
                Err(e) => {
                    self.notices
                        .push(format!("cannot start a reconnection attempt: {e}"));
                    r.next_at = Instant::now() + Duration::from_secs_f64(RECONNECT_PAUSE_MAX_S);
                }
            }
        }
        self.reconnect = Some(r);
    }

    /// This cycle's action to a live session.
    fn command_session(
        &mut self,
        session: &mut Session,
        action: &RobotAction,
    ) -> Result<(), DriverError> {
        // Only while the controller is heard: without a fresh state say nothing new (the
        // counter stops, so the program's own watchdog stops the arm).
        let fresh = session.latest_at.is_some_and(|at| {
            at.elapsed().as_secs_f64() <= STATE_FRESH_CYCLES / self.settings.rate_hz
        });
        if !fresh {
            return Ok(());
        }
        let package = &session.latest;
        let program_state = package
            .get_i32(program::REG_STATE)
            .unwrap_or(program::STATE_NOT_RUNNING);
        let payload_check = (matches!(action, RobotAction::Freedrive { .. })
            && !session.freedrive_failed)
            .then(|| self.payload_matches(package));
        let (tcp, tcp_ok) = self.tcp_offset_matches(package);
        // A program whose own watchdog stopped the arm (this process was stopped or starved)
        // moves again only after the stop command with a live counter: re-arm first, whatever
        // is asked, so every re-engagement starts from a standstill.
        if program_state == program::STATE_WATCHDOG_STOP {
            if !session.rearming {
                self.notices.push(format!("the program is stopped and not armed (its watchdog saw no fresh counter for {} s, or it has just started); re-arming it with the stop command", program::WATCHDOG_S));
                session.rearming = true;
            }
            session.freedrive_asked = None;
            session.send(program::CMD_STOP, &[0.0; 6], 0.0)?;
            return Ok(());
        }
        session.rearming = false;
        // Control steers the TCP of robot.tcp_offset and the supervisor measures the hand to
        // the TCP the controller reports: with another TCP on the controller both would be
        // wrong, so nothing moves (and freedrive, which needs the right tool too, is not
        // entered) until they agree.
        if !tcp_ok {
            if !session.tcp_mismatch {
                self.notices.push(format!(
                    "controller TCP offset {tcp:?} is not robot.tcp_offset {:?} (± {} per component): holding a stop until they agree",
                    self.settings.tcp_offset, self.settings.tcp_tolerance
                ));
                session.tcp_mismatch = true;
            }
            session.freedrive_asked = None;
            session.send(program::CMD_STOP, &[0.0; 6], 0.0)?;
            return Ok(());
        }
        if session.tcp_mismatch {
            self.notices
                .push("controller TCP offset now matches robot.tcp_offset".into());
            session.tcp_mismatch = false;
        }
        let (command, qd, accel) = match action {
            RobotAction::JointSpeed {
                qd_rad_s,
                accel_rad_s2,
            } => {
                session.freedrive_asked = None;
                session.freedrive_failed = false;
                (program::CMD_SPEEDJ, *qd_rad_s, *accel_rad_s2)
            }
            RobotAction::Freedrive { .. } => {
                let since = *session.freedrive_asked.get_or_insert_with(Instant::now);
                if let Some(check) = payload_check {
                    if let Err(why) = check {
                        session.freedrive_failed = true;
                        self.notices
                            .push(format!("freedrive refused, holding a stop instead: {why}"));
                    } else if program_state != program::STATE_FREEDRIVE
                        && since.elapsed().as_secs_f64() > freedrive_deadline_s(program_state)
                    {
                        session.freedrive_failed = true;
                        self.notices.push(format!("freedrive not held by the program within {FREEDRIVE_CONFIRM_S} s (program state {program_state}), holding a stop instead"));
                    }
                }
                let command = if session.freedrive_failed {
                    program::CMD_STOP
                } else {
                    program::CMD_FREEDRIVE
                };
                (command, [0.0; 6], 0.0)
            }
            RobotAction::Stop { .. } => {
                session.freedrive_asked = None;
                session.freedrive_failed = false;
                (program::CMD_STOP, [0.0; 6], 0.0)
            }
        };
        session.send(command, &qd, accel)
    }

    fn payload_matches(&self, p: &DataPackage) -> Result<(), String> {
        let s = &self.settings;
        let payload = p.get_f64("payload").unwrap_or(f64::NAN);
        // Written negated so that a NaN payload (not reported) fails the check.
        #[allow(clippy::neg_cmp_op_on_partial_ord)]
        if !((payload - s.payload_kg).abs() <= s.payload_tolerance_kg) {
            return Err(format!(
                "controller payload {payload} kg, robot.rtde.payload_kg expects {} ± {} kg",
                s.payload_kg, s.payload_tolerance_kg
            ));
        }
        Ok(())
    }

    /// The controller's TCP offset, and whether it is the configured one: each position
    /// component within the tolerance (m), and the rotations within it (rad) as rotations, so
    /// two rotation vectors of one rotation (near π, r and −r) agree. No allocation: this runs
    /// every cycle.
    fn tcp_offset_matches(&self, p: &DataPackage) -> ([f64; 6], bool) {
        let s = &self.settings;
        let tcp = p.get_vec6("tcp_offset").unwrap_or([f64::NAN; 6]);
        let position_ok = tcp[..3]
            .iter()
            .zip(&s.tcp_offset[..3])
            .all(|(a, b)| (a - b).abs() <= s.tcp_tolerance);
        let rotation =
            |v: &[f64; 6]| UnitQuaternion::from_scaled_axis(Vector3::new(v[3], v[4], v[5]));
        let finite = tcp.iter().all(|v| v.is_finite());
        let rotation_ok =
            finite && rotation(&tcp).angle_to(&rotation(&s.tcp_offset)) <= s.tcp_tolerance;
        (tcp, position_ok && rotation_ok)
    }
}

/// Connects, checks the controller, sets up the recipes, uploads the program and arms it with
/// the stop command until it reports stopped; what the controller said goes to `notices`.
fn open_session(s: &RtdeSettings, notices: &mut Vec<String>) -> Result<Session, DriverError> {
    let mut client = RtdeClient::connect(s.rtde, s.connect_timeout).map_err(lost)?;
    let version = client.controller_version();
    let expected_major = s.model.controller_version().0;
    if version.major != expected_major {
        return Err(lost(format!(
            "robot.model {:?} expects controller version {expected_major}.x, the controller at {} is {}.{}.{}",
            s.model, s.rtde, version.major, version.minor, version.bugfix
        )));
    }
    client
        .setup_outputs(s.rate_hz, &program::DRIVER_OUTPUTS)
        .map_err(lost)?;
    let inputs = client.setup_inputs(&program::DRIVER_INPUTS).map_err(lost)?;
    let answer = upload(s.script, s.connect_timeout, &s.program)?;
    if let Some(refusal) = answer {
        return Err(lost(format!(
            "the controller at {} refused the program: {refusal}",
            s.script
        )));
    }
    client.start().map_err(lost)?;
    let mut session = Session {
        client: Link::Rtde(Box::new(client)),
        inputs,
        counter: 0,
        freedrive_asked: None,
        freedrive_failed: false,
        rearming: false,
        tcp_mismatch: false,
        latest: DataPackage::empty(),
        latest_at: None,
        latest_packages: 0,
        version: [version.major, version.minor, version.bugfix, version.build],
    };
    // Arm the program: the stop command with an advancing counter, until it reports stopped
    // (armed) while the controller says a program plays.
    arm_program(&mut session, s)?;
    for m in session.client.take_messages() {
        notices.push(format!("controller: {} ({})", m.text, m.source));
    }
    notices.push(format!(
        "connected to UR controller {}.{}.{} at {}, program running",
        version.major, version.minor, version.bugfix, s.rtde
    ));
    Ok(session)
}

/// Arms the program just uploaded: the stop command with an advancing counter, until it
/// reports stopped (armed) while the controller says a program plays.
fn arm_program(session: &mut Session, s: &RtdeSettings) -> Result<(), DriverError> {
    let deadline = Instant::now() + Duration::from_secs_f64(PROGRAM_START_TIMEOUT_S);
    loop {
        let package = session.client.receive(s.receive_timeout).map_err(lost)?;
        let state = package
            .get_i32(program::REG_STATE)
            .unwrap_or(program::STATE_NOT_RUNNING);
        let playing = package.get_u32("runtime_state") == Some(UR_RUNTIME_PLAYING);
        if state == program::STATE_STOPPED && playing {
            break;
        }
        if Instant::now() > deadline {
            // The refusal may have come as a text message over RTDE instead.
            let said: Vec<String> = session
                .client
                .take_messages()
                .into_iter()
                .map(|m| m.text)
                .collect();
            let what = if said.is_empty() {
                "the controller said nothing".to_string()
            } else {
                format!("the controller said: {}", said.join(" | "))
            };
            return Err(lost(format!(
                "the program did not start within {PROGRAM_START_TIMEOUT_S} s of its upload to {} (program state {state}, runtime_state {}); {what}. Likely causes: the robot is not in remote control, the program was rejected (see the controller's log), or {} is not the controller's secondary interface (port 30002)",
                s.script,
                package
                    .get_u32("runtime_state")
                    .map_or("absent".into(), |r| r.to_string()),
                s.script
            )));
        }
        session.send(program::CMD_STOP, &[0.0; 6], 0.0)?;
    }
    Ok(())
}

impl Session {
    fn send(
        &mut self,
        command: i32,
        qd_rad_s: &[f64; 6],
        accel_rad_s2: f64,
    ) -> Result<(), DriverError> {
        self.counter = self.counter.wrapping_add(1);
        let mut values = [
            Value::Int32(command),
            Value::Int32(self.counter),
            Value::Double(0.0),
            Value::Double(0.0),
            Value::Double(0.0),
            Value::Double(0.0),
            Value::Double(0.0),
            Value::Double(0.0),
            Value::Double(accel_rad_s2),
        ];
        for (slot, v) in values[2..8].iter_mut().zip(qd_rad_s) {
            *slot = Value::Double(*v);
        }
        self.client.send(&self.inputs, &values).map_err(lost)
    }
}

/// Sends the program to the controller's script port, ends the sending side, and reads the
/// answer for up to [`UPLOAD_ANSWER_S`]: Some(text) when the controller refused the program.
///
/// The simulator answers a refused program with one line of text and closes, and closes
/// silently on a program that started. A real controller's secondary interface instead streams
/// binary packages (robot state, and for a refused program a runtime-exception message with line
/// and column) and keeps the connection open: those bytes are not decoded here — the read
/// simply ends after [`UPLOAD_ANSWER_S`] — and a refusal is then seen as a program that does not
/// start, reported with the likely causes and whatever the controller said over RTDE.
fn upload(
    addr: SocketAddr,
    timeout: Duration,
    script: &str,
) -> Result<Option<String>, DriverError> {
    use std::io::Read;
    let mut stream = TcpStream::connect_timeout(&addr, timeout)
        .map_err(|e| lost(format!("cannot reach the script port {addr}: {e}")))?;
    stream
        .set_write_timeout(Some(timeout))
        .map_err(|e| lost(format!("script port {addr}: {e}")))?;
    stream
        .write_all(script.as_bytes())
        .map_err(|e| lost(format!("uploading the program to {addr}: {e}")))?;
    let _ = stream.shutdown(std::net::Shutdown::Write);
    let until = Instant::now() + Duration::from_secs_f64(UPLOAD_ANSWER_S);
    let mut answer = Vec::new();
    let mut buf = [0u8; 4096];
    while answer.len() < 64 * 1024 {
        let left = until.saturating_duration_since(Instant::now());
        if left.is_zero() || stream.set_read_timeout(Some(left)).is_err() {
            break;
        }
        match stream.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => answer.extend_from_slice(buf.get(..n).unwrap_or(&[])),
        }
    }
    // Only text is an answer we can show; binary packages are a real controller talking.
    let text = String::from_utf8(answer).ok().filter(|t| {
        !t.trim().is_empty() && t.chars().all(|c| !c.is_control() || c.is_whitespace())
    });
    Ok(text.map(|t| t.trim().to_string()))
}

/// The robot state in our terms from one state package.
fn robot_state(p: &DataPackage, mode: RobotMode) -> Result<RobotState, RtdeError> {
    let missing = |name: &str| RtdeError::RecipeMismatch {
        expected: format!("output '{name}' in the state package"),
        found: "absent or of another type".into(),
    };
    let pose = p
        .get_vec6("actual_TCP_pose")
        .ok_or_else(|| missing("actual_TCP_pose"))?;
    let speed = p
        .get_vec6("actual_TCP_speed")
        .ok_or_else(|| missing("actual_TCP_speed"))?;
    let state = RobotState {
        mode: mode as u32,
        safety_mode: p
            .get_i32("safety_mode")
            .ok_or_else(|| missing("safety_mode"))? as u32,
        controller_time_s: p.get_f64("timestamp").ok_or_else(|| missing("timestamp"))?,
        q_rad: p.get_vec6("actual_q").ok_or_else(|| missing("actual_q"))?,
        qd_rad_s: p
            .get_vec6("actual_qd")
            .ok_or_else(|| missing("actual_qd"))?,
        tcp_in_base_m: [pose[0], pose[1], pose[2]],
        tcp_rotation_base: [pose[3], pose[4], pose[5]],
        tcp_velocity_base_m_s: [speed[0], speed[1], speed[2]],
        ..RobotState::default()
    };
    let finite = state
        .q_rad
        .iter()
        .chain(&state.qd_rad_s)
        .chain(&state.tcp_in_base_m)
        .chain(&state.tcp_rotation_base)
        .all(|v| v.is_finite());
    if !finite {
        return Err(RtdeError::RecipeMismatch {
            expected: "finite joint and TCP values".into(),
            found: format!("{:?}", state.q_rad),
        });
    }
    Ok(state)
}

impl RobotDriver for RtdeUr10 {
    fn controller_version(&self) -> Option<[u32; 4]> {
        self.session
            .as_ref()
            .map(|s| s.version)
            .filter(|v| v.iter().any(|x| *x != 0))
    }

    fn states_in_last_read(&self) -> u32 {
        self.session
            .as_ref()
            .map_or(1, |s| s.latest_packages.max(1))
    }

    fn read_state(&mut self) -> Result<RobotState, DriverError> {
        if let Some(why) = &self.gave_up {
            return Err(lost(why));
        }
        if self.session.is_none() {
            self.poll_reconnect();
        }
        let Some(session) = self.session.as_mut() else {
            return Err(DriverError::Reconnecting { device: DEVICE });
        };
        // The newest state: after a stall (a stopped or starved device-io) the socket holds
        // old packages, and acting on those would be acting on the past.
        match session
            .client
            .receive_latest_into(self.settings.receive_timeout, &mut session.latest)
        {
            Ok(packages) => session.latest_packages = packages,
            Err(e) => return Err(self.link_lost(e)),
        }
        session.latest_at = Some(Instant::now());
        let package = &session.latest;
        for m in session.client.take_messages() {
            self.notices
                .push(format!("controller: {} ({})", m.text, m.source));
        }
        let program_state = package
            .get_i32(program::REG_STATE)
            .unwrap_or(program::STATE_NOT_RUNNING);
        // A program that stopped (a runtime error, the dashboard's stop) leaves its last state
        // in the output registers: only runtime_state PLAYING makes them the program's word.
        let controller_ok = package.get_i32("robot_mode") == Some(UR_ROBOT_MODE_RUNNING)
            && package.get_i32("safety_mode") == Some(UR_SAFETY_MODE_NORMAL)
            && package.get_u32("runtime_state") == Some(UR_RUNTIME_PLAYING);
        let holding_stop = session.freedrive_failed || session.tcp_mismatch;
        let mode =
            if !controller_ok || (holding_stop && program_state != program::STATE_WATCHDOG_STOP) {
                RobotMode::Fault
            } else {
                match program_state {
                    program::STATE_SPEEDJ => RobotMode::Running,
                    program::STATE_FREEDRIVE => RobotMode::Freedrive,
                    program::STATE_BRAKING => RobotMode::Braking,
                    program::STATE_STOPPED | program::STATE_WATCHDOG_STOP => RobotMode::Stopped,
                    _ => RobotMode::Fault,
                }
            };
        match robot_state(package, mode) {
            Ok(state) => Ok(state),
            Err(e) => Err(self.link_lost(e)),
        }
    }

    /// Sends the action to the program. While the link is down there is nothing to send to
    /// (the program's watchdog holds the arm); a send that fails loses the link, which the
    /// next `read_state` reports.
    fn command(&mut self, action: &RobotAction) -> Result<(), DriverError> {
        let Some(mut session) = self.session.take() else {
            self.poll_reconnect();
            return Ok(());
        };
        match self.command_session(&mut session, action) {
            Ok(()) => self.session = Some(session),
            Err(e) => {
                drop(session);
                self.link_lost(e);
            }
        }
        Ok(())
    }

    fn period_s(&self) -> f64 {
        1.0 / self.settings.rate_hz
    }

    fn self_paced(&self) -> bool {
        !self.in_process
    }

    fn ready_fd(&self) -> Option<RawFd> {
        match self.session.as_ref().map(|s| &s.client) {
            Some(Link::Rtde(c)) => Some(c.as_raw_fd()),
            _ => None,
        }
    }

    fn take_notices(&mut self) -> Vec<String> {
        RtdeUr10::take_notices(self)
    }
}
