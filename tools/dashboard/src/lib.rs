//! A client for the dashboard server of a Universal Robots controller (TCP port 29999): the
//! line-based text protocol the operator's `glide-dashboard` tool speaks.
//!
//! The server greets with `Connected: Universal Robots Dashboard Server` and then answers each
//! command line with one line. [`DashboardClient`] checks the greeting, sends one command at a
//! time and reads its reply with a deadline, refusing replies that are too long, not UTF-8, or
//! missing (a closed connection). The typed helpers parse the replies of `robotmode`,
//! `safetystatus` and `programstate` into enums, and send `unlock protective stop`.
//!
//! Unlocking a protective stop lets the arm move again, so the tool asks the operator to
//! confirm first; that decision is [`decide_unlock`], a pure function of the safety status and
//! the operator's answer, tested without a terminal.

use std::fmt;
use std::io::{self, BufRead, BufReader, ErrorKind, Write};
use std::net::{TcpStream, ToSocketAddrs};
use std::time::{Duration, Instant};

/// What every dashboard server's greeting starts with.
pub const GREETING: &str = "Connected: Universal Robots Dashboard Server";

/// Longest reply line accepted, bytes (without the line ending).
pub const MAX_REPLY_BYTES: usize = 1024;

/// What the operator must type to confirm an unlock.
pub const UNLOCK_WORD: &str = "unlock";

/// A dashboard exchange that failed.
#[derive(Debug, thiserror::Error)]
pub enum DashboardError {
    /// No TCP connection to the dashboard server.
    #[error("cannot connect to the dashboard server at {addr}: {source}")]
    Connect {
        /// The address tried (`host:port`).
        addr: String,
        /// What the OS said.
        source: io::Error,
    },
    /// The peer is not a UR dashboard server (or said nothing).
    #[error(
        "not a UR dashboard server: expected a greeting starting with '{GREETING}', found {found}"
    )]
    Greeting {
        /// What came instead, described.
        found: String,
    },
    /// No complete reply line within the timeout.
    #[error("no reply to '{command}' within the timeout")]
    Timeout {
        /// The command sent.
        command: String,
    },
    /// The server closed the connection before replying.
    #[error("the dashboard server closed the connection before replying to '{command}'")]
    Closed {
        /// The command sent.
        command: String,
    },
    /// A reply that is not what the command must get.
    #[error("unexpected reply to '{command}': found {found}; expected {expected}")]
    Reply {
        /// The command sent.
        command: String,
        /// The reply (quoted) or what was wrong with it.
        found: String,
        /// What the reply must be.
        expected: String,
    },
    /// A command that cannot be sent as one line.
    #[error(
        "invalid dashboard command {command:?}: it must be one non-empty line of printable ASCII"
    )]
    InvalidCommand {
        /// The command as given.
        command: String,
    },
    /// Any other I/O failure while talking to the server.
    #[error("dashboard I/O error on '{command}': {source}")]
    Io {
        /// The command being sent or answered.
        command: String,
        /// What the OS said.
        source: io::Error,
    },
}

/// One line read from the server, or why there is none.
#[derive(Debug)]
enum LineError {
    Timeout,
    Closed,
    TooLong,
    NotUtf8,
    Io(io::Error),
}

/// A connection to a dashboard server whose greeting has been checked.
#[derive(Debug)]
pub struct DashboardClient {
    reader: BufReader<TcpStream>,
    timeout: Duration,
}

impl DashboardClient {
    /// Connects to `addr` (`host:port`), waiting at most `timeout` for the connection and again
    /// for the greeting, which must start with [`GREETING`]. `timeout` is also each request's
    /// reply timeout.
    pub fn connect(addr: &str, timeout: Duration) -> Result<Self, DashboardError> {
        let connect_err = |source| DashboardError::Connect {
            addr: addr.to_owned(),
            source,
        };
        if timeout.is_zero() {
            return Err(connect_err(io::Error::new(
                ErrorKind::InvalidInput,
                "the timeout must be positive",
            )));
        }
        let candidates: Vec<_> = addr.to_socket_addrs().map_err(connect_err)?.collect();
        let mut last = io::Error::new(ErrorKind::NotFound, "the name resolved to no address");
        let mut stream = None;
        for candidate in candidates {
            match TcpStream::connect_timeout(&candidate, timeout) {
                Ok(s) => {
                    stream = Some(s);
                    break;
                }
                Err(e) => last = e,
            }
        }
        let stream = stream.ok_or_else(|| connect_err(last))?;
        // One line out per command: do not let Nagle hold it back.
        let _ = stream.set_nodelay(true);
        let mut client = DashboardClient {
            reader: BufReader::new(stream),
            timeout,
        };
        match client.read_line() {
            Ok(line) if line.starts_with(GREETING) => Ok(client),
            Ok(line) => Err(DashboardError::Greeting {
                found: format!("'{line}'"),
            }),
            Err(LineError::Timeout) => Err(DashboardError::Greeting {
                found: format!("nothing within {:.1} s", timeout.as_secs_f64()),
            }),
            Err(LineError::Closed) => Err(DashboardError::Greeting {
                found: "a closed connection".into(),
            }),
            Err(LineError::TooLong) => Err(DashboardError::Greeting {
                found: format!("a line over {MAX_REPLY_BYTES} bytes"),
            }),
            Err(LineError::NotUtf8) => Err(DashboardError::Greeting {
                found: "a line that is not UTF-8".into(),
            }),
            Err(LineError::Io(source)) => Err(DashboardError::Io {
                command: "(greeting)".into(),
                source,
            }),
        }
    }

    /// Sends `command` as one line and returns the one-line reply (without its line ending).
    pub fn request(&mut self, command: &str) -> Result<String, DashboardError> {
        let valid = !command.trim().is_empty()
            && command.bytes().all(|b| b == b' ' || b.is_ascii_graphic());
        if !valid {
            return Err(DashboardError::InvalidCommand {
                command: command.to_owned(),
            });
        }
        let line = format!("{command}\n");
        let stream = self.reader.get_mut();
        // A write timeout too, so a peer that stops reading cannot hang the tool.
        let _ = stream.set_write_timeout(Some(self.timeout));
        if let Err(e) = stream
            .write_all(line.as_bytes())
            .and_then(|()| stream.flush())
        {
            return Err(match e.kind() {
                ErrorKind::WouldBlock | ErrorKind::TimedOut => DashboardError::Timeout {
                    command: command.to_owned(),
                },
                k if is_closed(k) => DashboardError::Closed {
                    command: command.to_owned(),
                },
                _ => DashboardError::Io {
                    command: command.to_owned(),
                    source: e,
                },
            });
        }
        self.read_line().map_err(|e| match e {
            LineError::Timeout => DashboardError::Timeout {
                command: command.to_owned(),
            },
            LineError::Closed => DashboardError::Closed {
                command: command.to_owned(),
            },
            LineError::TooLong => DashboardError::Reply {
                command: command.to_owned(),
                found: format!("a reply over {MAX_REPLY_BYTES} bytes"),
                expected: format!("one line of at most {MAX_REPLY_BYTES} bytes"),
            },
            LineError::NotUtf8 => DashboardError::Reply {
                command: command.to_owned(),
                found: "a reply that is not UTF-8".into(),
                expected: "one line of UTF-8 text".into(),
            },
            LineError::Io(source) => DashboardError::Io {
                command: command.to_owned(),
                source,
            },
        })
    }

    /// `robotmode`: the robot's mode.
    pub fn robot_mode(&mut self) -> Result<RobotMode, DashboardError> {
        let reply = self.request("robotmode")?;
        parse_robot_mode(&reply)
    }

    /// `safetystatus`: the safety system's status.
    pub fn safety_status(&mut self) -> Result<SafetyStatus, DashboardError> {
        let reply = self.request("safetystatus")?;
        parse_safety_status(&reply)
    }

    /// `programstate`: whether a program is playing, paused or stopped, and its name.
    pub fn program_state(&mut self) -> Result<ProgramState, DashboardError> {
        let reply = self.request("programstate")?;
        parse_program_state(&reply)
    }

    /// `unlock protective stop`: asks the controller to release a protective stop. The arm may
    /// move again once the program resumes; call this only after the operator confirmed (see
    /// [`decide_unlock`]). Succeeds only on the reply `Protective stop releasing`.
    pub fn unlock_protective_stop(&mut self) -> Result<(), DashboardError> {
        let reply = self.request(UNLOCK_COMMAND)?;
        parse_unlock_reply(&reply)
    }

    /// Reads one line within the timeout, at most [`MAX_REPLY_BYTES`] before its line ending.
    fn read_line(&mut self) -> Result<String, LineError> {
        let deadline = Instant::now() + self.timeout;
        let mut line: Vec<u8> = Vec::new();
        loop {
            let remaining = deadline.saturating_duration_since(Instant::now());
            if remaining.is_zero() {
                return Err(LineError::Timeout);
            }
            self.reader
                .get_ref()
                .set_read_timeout(Some(remaining))
                .map_err(LineError::Io)?;
            let available = match self.reader.fill_buf() {
                Ok([]) => return Err(LineError::Closed),
                Ok(bytes) => bytes,
                Err(e) => {
                    return Err(match e.kind() {
                        ErrorKind::Interrupted => continue,
                        ErrorKind::WouldBlock | ErrorKind::TimedOut => LineError::Timeout,
                        k if is_closed(k) => LineError::Closed,
                        _ => LineError::Io(e),
                    });
                }
            };
            let (taken, done) = match available.iter().position(|&b| b == b'\n') {
                Some(i) => (i + 1, true),
                None => (available.len(), false),
            };
            line.extend_from_slice(available.get(..taken).unwrap_or(&[]));
            self.reader.consume(taken);
            if done {
                line.pop(); // the '\n'
                if line.last() == Some(&b'\r') {
                    line.pop();
                }
                if line.len() > MAX_REPLY_BYTES {
                    return Err(LineError::TooLong);
                }
                return String::from_utf8(line).map_err(|_| LineError::NotUtf8);
            }
            // Allow for a '\r' before the '\n'; anything longer is refused without waiting.
            if line.len() > MAX_REPLY_BYTES + 1 {
                return Err(LineError::TooLong);
            }
        }
    }
}

fn is_closed(kind: ErrorKind) -> bool {
    matches!(
        kind,
        ErrorKind::ConnectionReset
            | ErrorKind::ConnectionAborted
            | ErrorKind::BrokenPipe
            | ErrorKind::UnexpectedEof
            | ErrorKind::NotConnected
    )
}

/// The command that releases a protective stop.
pub const UNLOCK_COMMAND: &str = "unlock protective stop";

/// Defines a dashboard enum with its upper-case wire names.
macro_rules! wire_enum {
    ($(#[$meta:meta])* $name:ident { $($(#[$vmeta:meta])* $variant:ident = $wire:literal,)+ }) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum $name {
            $($(#[$vmeta])* $variant,)+
        }

        impl $name {
            /// Every value, in the controller's order.
            pub const ALL: &'static [$name] = &[$($name::$variant,)+];

            /// The controller's name for this value.
            pub fn as_str(self) -> &'static str {
                match self {
                    $($name::$variant => $wire,)+
                }
            }

            /// The value the controller calls `name` (exactly, upper case).
            pub fn from_wire(name: &str) -> Option<Self> {
                match name {
                    $($wire => Some($name::$variant),)+
                    _ => None,
                }
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(self.as_str())
            }
        }
    };
}

wire_enum! {
    /// The robot's mode, as `robotmode` reports it.
    RobotMode {
        /// No controller.
        NoController = "NO_CONTROLLER",
        /// The controller is not connected to the arm.
        Disconnected = "DISCONNECTED",
        /// Safety configuration awaits confirmation.
        ConfirmSafety = "CONFIRM_SAFETY",
        /// The arm is booting.
        Booting = "BOOTING",
        /// The arm is powered off.
        PowerOff = "POWER_OFF",
        /// The arm is powered on, brakes engaged.
        PowerOn = "POWER_ON",
        /// Brakes released, ready to run.
        Idle = "IDLE",
        /// Backdrive mode.
        Backdrive = "BACKDRIVE",
        /// Running.
        Running = "RUNNING",
    }
}

wire_enum! {
    /// The safety system's status, as `safetystatus` reports it.
    SafetyStatus {
        /// Normal operation.
        Normal = "NORMAL",
        /// Reduced mode.
        Reduced = "REDUCED",
        /// A protective stop: the arm stopped; the operator may unlock it.
        ProtectiveStop = "PROTECTIVE_STOP",
        /// Recovery mode (a limit was exceeded).
        Recovery = "RECOVERY",
        /// A safeguard stop (safety input).
        SafeguardStop = "SAFEGUARD_STOP",
        /// A system emergency stop.
        SystemEmergencyStop = "SYSTEM_EMERGENCY_STOP",
        /// The robot's own emergency stop.
        RobotEmergencyStop = "ROBOT_EMERGENCY_STOP",
        /// A safety violation.
        Violation = "VIOLATION",
        /// A safety fault.
        Fault = "FAULT",
        /// A safeguard stop in automatic mode.
        AutomaticModeSafeguardStop = "AUTOMATIC_MODE_SAFEGUARD_STOP",
        /// A stop from the three-position enabling device.
        SystemThreePositionEnablingStop = "SYSTEM_THREE_POSITION_ENABLING_STOP",
    }
}

wire_enum! {
    /// Whether a program runs, as the first word of `programstate`'s reply.
    ProgramRun {
        /// No program running.
        Stopped = "STOPPED",
        /// A program is running.
        Playing = "PLAYING",
        /// A program is paused.
        Paused = "PAUSED",
    }
}

/// The reply to `programstate`: the run state and the loaded program's name.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ProgramState {
    /// Stopped, playing or paused.
    pub run: ProgramRun,
    /// The loaded program as the controller names it (may be `<unnamed>`).
    pub program: String,
}

impl fmt::Display for ProgramState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.program.is_empty() {
            write!(f, "{}", self.run)
        } else {
            write!(f, "{} {}", self.run, self.program)
        }
    }
}

fn names<T: Copy + fmt::Display>(all: &[T]) -> String {
    all.iter()
        .map(ToString::to_string)
        .collect::<Vec<_>>()
        .join(", ")
}

/// The value after `prefix` (matched without regard to case, e.g. `Robotmode: `), if present.
fn after_prefix<'a>(reply: &'a str, prefix: &str) -> Option<&'a str> {
    let head = reply.get(..prefix.len())?;
    head.eq_ignore_ascii_case(prefix)
        .then(|| reply.get(prefix.len()..))
        .flatten()
        .map(str::trim)
}

/// Parses `Robotmode: <MODE>`.
pub fn parse_robot_mode(reply: &str) -> Result<RobotMode, DashboardError> {
    after_prefix(reply, "Robotmode:")
        .and_then(RobotMode::from_wire)
        .ok_or_else(|| DashboardError::Reply {
            command: "robotmode".into(),
            found: format!("'{reply}'"),
            expected: format!("'Robotmode: <mode>' with one of {}", names(RobotMode::ALL)),
        })
}

/// Parses `Safetystatus: <STATUS>`.
pub fn parse_safety_status(reply: &str) -> Result<SafetyStatus, DashboardError> {
    after_prefix(reply, "Safetystatus:")
        .and_then(SafetyStatus::from_wire)
        .ok_or_else(|| DashboardError::Reply {
            command: "safetystatus".into(),
            found: format!("'{reply}'"),
            expected: format!(
                "'Safetystatus: <status>' with one of {}",
                names(SafetyStatus::ALL)
            ),
        })
}

/// Parses `<STOPPED|PLAYING|PAUSED> <program name>`.
pub fn parse_program_state(reply: &str) -> Result<ProgramState, DashboardError> {
    let trimmed = reply.trim();
    let (word, program) = trimmed.split_once(' ').unwrap_or((trimmed, ""));
    ProgramRun::from_wire(word)
        .map(|run| ProgramState {
            run,
            program: program.trim().to_owned(),
        })
        .ok_or_else(|| DashboardError::Reply {
            command: "programstate".into(),
            found: format!("'{reply}'"),
            expected: format!(
                "'<state> <program>' with a state of {}",
                names(ProgramRun::ALL)
            ),
        })
}

/// Accepts only `Protective stop releasing`; any other reply (e.g. the controller's refusal
/// within 5 s of the stop) is an error that quotes it.
pub fn parse_unlock_reply(reply: &str) -> Result<(), DashboardError> {
    if reply
        .trim()
        .eq_ignore_ascii_case("Protective stop releasing")
    {
        Ok(())
    } else {
        Err(DashboardError::Reply {
            command: UNLOCK_COMMAND.into(),
            found: format!("'{reply}'"),
            expected: "'Protective stop releasing'".into(),
        })
    }
}

/// What the operator said to the unlock confirmation.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Confirmation {
    /// `--yes-i-checked-the-cell` was given: confirmed beforehand, no prompt.
    Flag,
    /// The operator typed this line on the terminal.
    Typed(String),
    /// The terminal's input ended without an answer.
    NoAnswer,
    /// stdin is not a terminal and the flag was not given: nobody can be asked.
    NotATerminal,
}

/// Whether to send `unlock protective stop`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum UnlockDecision {
    /// Send it.
    Send,
    /// The arm is not in a protective stop: there is nothing to unlock; send nothing.
    NotProtectiveStop(SafetyStatus),
    /// The operator did not confirm; send nothing.
    NotConfirmed(String),
}

/// What the operator is told before being asked to confirm the unlock.
pub const UNLOCK_WARNING: &str = "About to send 'unlock protective stop' to the controller: this \
releases the protective stop, and the arm may move again as soon as the program resumes; check \
the cell is clear.";

/// Whether the status must be read and the operator asked at all: only in a protective stop.
pub fn needs_confirmation(status: SafetyStatus) -> bool {
    status == SafetyStatus::ProtectiveStop
}

/// The unlock decision: send only when the safety status is PROTECTIVE_STOP *and* the operator
/// confirmed, by typing exactly [`UNLOCK_WORD`] (surrounding white space ignored, case
/// significant) or by the flag.
pub fn decide_unlock(status: SafetyStatus, confirmation: &Confirmation) -> UnlockDecision {
    if !needs_confirmation(status) {
        return UnlockDecision::NotProtectiveStop(status);
    }
    match confirmation {
        Confirmation::Flag => UnlockDecision::Send,
        Confirmation::Typed(answer) if answer.trim() == UNLOCK_WORD => UnlockDecision::Send,
        Confirmation::Typed(answer) => UnlockDecision::NotConfirmed(format!(
            "the operator typed {:?}, not '{UNLOCK_WORD}'",
            answer.trim()
        )),
        Confirmation::NoAnswer => {
            UnlockDecision::NotConfirmed("the terminal gave no answer".into())
        }
        Confirmation::NotATerminal => UnlockDecision::NotConfirmed(
            "stdin is not a terminal, so the operator cannot confirm; after checking the cell, \
             pass --yes-i-checked-the-cell"
                .into(),
        ),
    }
}

/// Formats `host:port` as a socket address string, bracketing a bare IPv6 address.
pub fn socket_addr(host: &str, port: u16) -> String {
    if host.contains(':') && !host.starts_with('[') {
        format!("[{host}]:{port}")
    } else {
        format!("{host}:{port}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Read;
    use std::net::TcpListener;
    use std::thread;

    #[test]
    fn parses_every_robot_mode() {
        for &mode in RobotMode::ALL {
            let reply = format!("Robotmode: {mode}");
            assert_eq!(parse_robot_mode(&reply).ok(), Some(mode), "{reply}");
        }
        assert_eq!(RobotMode::ALL.len(), 9);
        assert_eq!(
            parse_robot_mode("robotmode:  POWER_OFF ").ok(),
            Some(RobotMode::PowerOff)
        );
    }

    #[test]
    fn unknown_robot_mode_is_named() {
        let e = parse_robot_mode("Robotmode: DANCING").unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("'Robotmode: DANCING'"), "{msg}");
        assert!(msg.contains("RUNNING"), "{msg}");
        let e = parse_robot_mode("could not understand: 'robotmode'").unwrap_err();
        assert!(e.to_string().contains("could not understand"), "{e}");
        assert!(parse_robot_mode("").is_err());
        assert!(parse_robot_mode("Robotmode:").is_err());
        assert!(parse_robot_mode("Robotmode: running").is_err());
    }

    #[test]
    fn parses_every_safety_status() {
        for &status in SafetyStatus::ALL {
            let reply = format!("Safetystatus: {status}");
            assert_eq!(parse_safety_status(&reply).ok(), Some(status), "{reply}");
        }
        assert_eq!(SafetyStatus::ALL.len(), 11);
        assert_eq!(
            parse_safety_status("Safetystatus: SYSTEM_THREE_POSITION_ENABLING_STOP").ok(),
            Some(SafetyStatus::SystemThreePositionEnablingStop)
        );
    }

    #[test]
    fn unknown_safety_status_is_named() {
        let e = parse_safety_status("Safetystatus: SLEEPY").unwrap_err();
        assert!(matches!(&e, DashboardError::Reply { command, found, .. }
            if command == "safetystatus" && found == "'Safetystatus: SLEEPY'"));
        // The safety *mode* reply is not a status reply.
        assert!(parse_safety_status("Safetymode: NORMAL").is_err());
    }

    #[test]
    fn parses_program_state() {
        assert_eq!(
            parse_program_state("PLAYING glide.urp").ok(),
            Some(ProgramState {
                run: ProgramRun::Playing,
                program: "glide.urp".into()
            })
        );
        let stopped = parse_program_state("STOPPED <unnamed>").unwrap();
        assert_eq!(stopped.run, ProgramRun::Stopped);
        assert_eq!(stopped.program, "<unnamed>");
        assert_eq!(stopped.to_string(), "STOPPED <unnamed>");
        let paused = parse_program_state("PAUSED my program.urp").unwrap();
        assert_eq!(paused.program, "my program.urp");
        assert_eq!(parse_program_state("STOPPED").unwrap().program, "");
        let e = parse_program_state("RUNNING x").unwrap_err();
        assert!(e.to_string().contains("'RUNNING x'"), "{e}");
        assert!(parse_program_state("").is_err());
    }

    #[test]
    fn unlock_reply_must_be_releasing() {
        assert!(parse_unlock_reply("Protective stop releasing").is_ok());
        let refusal = "Cannot unlock protective stop until 5s after occurrence. Always inspect \
                       cause of protective stop before unlocking";
        let e = parse_unlock_reply(refusal).unwrap_err();
        assert!(e.to_string().contains("Cannot unlock"), "{e}");
    }

    #[test]
    fn unlock_is_sent_only_in_protective_stop_and_confirmed() {
        let ps = SafetyStatus::ProtectiveStop;
        assert_eq!(decide_unlock(ps, &Confirmation::Flag), UnlockDecision::Send);
        assert_eq!(
            decide_unlock(ps, &Confirmation::Typed("unlock".into())),
            UnlockDecision::Send
        );
        assert_eq!(
            decide_unlock(ps, &Confirmation::Typed("  unlock\n".into())),
            UnlockDecision::Send
        );
        for answer in ["", "y", "yes", "UNLOCK", "Unlock", "unlock now", "unlok"] {
            assert!(
                matches!(
                    decide_unlock(ps, &Confirmation::Typed(answer.into())),
                    UnlockDecision::NotConfirmed(_)
                ),
                "{answer:?}"
            );
        }
        assert!(matches!(
            decide_unlock(ps, &Confirmation::NoAnswer),
            UnlockDecision::NotConfirmed(_)
        ));
        match decide_unlock(ps, &Confirmation::NotATerminal) {
            UnlockDecision::NotConfirmed(why) => {
                assert!(why.contains("--yes-i-checked-the-cell"), "{why}")
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn unlock_is_never_sent_outside_protective_stop() {
        for &status in SafetyStatus::ALL {
            if status == SafetyStatus::ProtectiveStop {
                continue;
            }
            for c in [
                Confirmation::Flag,
                Confirmation::Typed("unlock".into()),
                Confirmation::NoAnswer,
                Confirmation::NotATerminal,
            ] {
                assert_eq!(
                    decide_unlock(status, &c),
                    UnlockDecision::NotProtectiveStop(status)
                );
            }
        }
    }

    #[test]
    fn the_warning_says_why_it_matters() {
        assert!(UNLOCK_WARNING.contains("the arm may move again as soon as the program resumes"));
        assert!(UNLOCK_WARNING.contains("check the cell is clear"));
    }

    #[test]
    fn socket_addr_brackets_ipv6() {
        assert_eq!(socket_addr("127.0.0.1", 29999), "127.0.0.1:29999");
        assert_eq!(socket_addr("::1", 29999), "[::1]:29999");
        assert_eq!(socket_addr("[::1]", 29999), "[::1]:29999");
        assert_eq!(socket_addr("ur10.local", 1), "ur10.local:1");
    }

    /// A one-connection server: writes `greeting`; then, unless `reply` is empty and `hold`
    /// zero, reads once (the command) and writes `reply`; then holds the connection for `hold`
    /// and closes it.
    fn fake_server(greeting: &'static [u8], reply: &'static [u8], hold: Duration) -> String {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = listener.local_addr().unwrap().to_string();
        thread::spawn(move || {
            let Ok((mut s, _)) = listener.accept() else {
                return;
            };
            let _ = s.write_all(greeting);
            let mut buf = [0u8; 256];
            let _ = s.set_read_timeout(Some(Duration::from_secs(5)));
            if !reply.is_empty() || hold > Duration::ZERO {
                let _ = s.read(&mut buf);
                let _ = s.write_all(reply);
            }
            thread::sleep(hold);
        });
        addr
    }

    const GREET: &[u8] = b"Connected: Universal Robots Dashboard Server\n";
    const SHORT: Duration = Duration::from_millis(300);

    #[test]
    fn wrong_greeting_is_named() {
        let addr = fake_server(b"SSH-2.0-OpenSSH_9.6\r\n", b"", Duration::ZERO);
        let e = DashboardClient::connect(&addr, SHORT).unwrap_err();
        assert!(matches!(&e, DashboardError::Greeting { found } if found.contains("SSH-2.0")));
    }

    #[test]
    fn silent_peer_has_no_greeting() {
        let addr = fake_server(b"", b"", Duration::from_secs(2));
        let e = DashboardClient::connect(&addr, SHORT).unwrap_err();
        assert!(
            matches!(&e, DashboardError::Greeting { found } if found.starts_with("nothing")),
            "{e}"
        );
    }

    #[test]
    fn request_round_trip_with_crlf() {
        let addr = fake_server(GREET, b"Robotmode: IDLE\r\n", Duration::from_millis(100));
        let mut c = DashboardClient::connect(&addr, SHORT).unwrap();
        assert_eq!(c.robot_mode().unwrap(), RobotMode::Idle);
    }

    #[test]
    fn request_times_out() {
        let addr = fake_server(GREET, b"", Duration::from_secs(2));
        let mut c = DashboardClient::connect(&addr, SHORT).unwrap();
        let t0 = Instant::now();
        let e = c.request("robotmode").unwrap_err();
        assert!(matches!(&e, DashboardError::Timeout { command } if command == "robotmode"));
        assert!(t0.elapsed() < Duration::from_secs(2));
    }

    #[test]
    fn partial_line_times_out() {
        let addr = fake_server(GREET, b"Robotmode: RUN", Duration::from_secs(2));
        let mut c = DashboardClient::connect(&addr, SHORT).unwrap();
        assert!(matches!(
            c.request("robotmode"),
            Err(DashboardError::Timeout { .. })
        ));
    }

    #[test]
    fn closed_connection_is_reported() {
        let addr = fake_server(GREET, b"", Duration::ZERO);
        let mut c = DashboardClient::connect(&addr, SHORT).unwrap();
        thread::sleep(Duration::from_millis(50));
        let e = c.request("safetystatus").unwrap_err();
        assert!(
            matches!(&e, DashboardError::Closed { command } if command == "safetystatus"),
            "{e}"
        );
    }

    #[test]
    fn oversized_reply_is_refused() {
        static LONG: [u8; 4000] = [b'x'; 4000];
        let addr = fake_server(GREET, &LONG, Duration::from_secs(1));
        let mut c = DashboardClient::connect(&addr, SHORT).unwrap();
        let e = c.request("robotmode").unwrap_err();
        assert!(e.to_string().contains("over 1024 bytes"), "{e}");
    }

    #[test]
    fn reply_of_exactly_the_limit_is_accepted() {
        static EXACT: [u8; MAX_REPLY_BYTES + 2] = {
            let mut b = [b'y'; MAX_REPLY_BYTES + 2];
            b[MAX_REPLY_BYTES] = b'\r';
            b[MAX_REPLY_BYTES + 1] = b'\n';
            b
        };
        let addr = fake_server(GREET, &EXACT, Duration::from_millis(200));
        let mut c = DashboardClient::connect(&addr, SHORT).unwrap();
        assert_eq!(c.request("x").unwrap().len(), MAX_REPLY_BYTES);
    }

    #[test]
    fn non_utf8_reply_is_refused() {
        let addr = fake_server(GREET, b"Robotmode: \xff\xfe\n", Duration::from_millis(200));
        let mut c = DashboardClient::connect(&addr, SHORT).unwrap();
        let e = c.request("robotmode").unwrap_err();
        assert!(e.to_string().contains("not UTF-8"), "{e}");
    }

    #[test]
    fn multi_line_commands_are_refused_before_sending() {
        let addr = fake_server(GREET, b"", Duration::from_millis(200));
        let mut c = DashboardClient::connect(&addr, SHORT).unwrap();
        for bad in ["stop\nunlock protective stop", "", "  ", "robotmode\r"] {
            assert!(
                matches!(c.request(bad), Err(DashboardError::InvalidCommand { .. })),
                "{bad:?}"
            );
        }
    }

    #[test]
    fn refused_connection_names_the_address() {
        let port = {
            let l = TcpListener::bind("127.0.0.1:0").unwrap();
            l.local_addr().unwrap().port()
        };
        let addr = format!("127.0.0.1:{port}");
        let e = DashboardClient::connect(&addr, SHORT).unwrap_err();
        assert!(matches!(&e, DashboardError::Connect { addr: a, .. } if *a == addr));
        assert!(e.to_string().contains(&addr));
    }
}
