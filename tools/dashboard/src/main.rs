//! `glide-dashboard`: the operator's command-line client for the UR controller's dashboard
//! server. Reads the robot mode, safety status and program state, and releases a protective
//! stop only after the operator confirms the cell is clear.
//!
//! ```text
//! glide-dashboard safety-status
//! glide-dashboard --host 192.168.1.10 unlock-protective-stop
//! ```
//!
//! Exit codes: 0 done; 1 a dashboard error, or an unlock refused or not confirmed (nothing
//! sent); 2 bad arguments or config.

use std::io::{BufRead, IsTerminal, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;
use clap::{Parser, Subcommand};
use glide_config::WorkcellConfig;
use glide_dashboard::{
    Confirmation, DashboardClient, UNLOCK_WARNING, UNLOCK_WORD, UnlockDecision, decide_unlock,
    needs_confirmation, socket_addr,
};

const PROGRAM: &str = "glide-dashboard";
const DEFAULT_CONFIG: &str = "config/workcell.toml";

/// Talk to the UR controller's dashboard server (port 29999).
#[derive(Debug, Parser)]
#[command(name = "glide-dashboard", version)]
struct Args {
    /// The workcell configuration (host and port default from its [robot.rtde]); default
    /// config/workcell.toml, not read when both --host and --port are given.
    #[arg(long)]
    config: Option<PathBuf>,
    /// The controller's address (default: the config's robot.rtde.host).
    #[arg(long)]
    host: Option<String>,
    /// The dashboard port (default: the config's robot.rtde.dashboard_port).
    #[arg(long)]
    port: Option<u16>,
    /// Connect and reply timeout, seconds.
    #[arg(long, default_value_t = 2.0)]
    timeout: f64,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Print the robot mode (e.g. RUNNING, POWER_OFF).
    RobotMode,
    /// Print the safety status (e.g. NORMAL, PROTECTIVE_STOP).
    SafetyStatus,
    /// Print the program state (STOPPED, PLAYING or PAUSED, and the program's name).
    ProgramState,
    /// Release a protective stop, after checking the arm is in one and the operator confirms.
    UnlockProtectiveStop {
        /// Confirm without the prompt (for use without a terminal): you have checked that the
        /// cell is clear and the cause of the stop is dealt with.
        #[arg(long)]
        yes_i_checked_the_cell: bool,
    },
}

/// Why the tool stops short: exit code and message.
struct Failure {
    code: u8,
    message: String,
}

impl Failure {
    fn usage(e: impl std::fmt::Display) -> Self {
        Failure {
            code: 2,
            message: format!("error: {e}"),
        }
    }
    fn error(e: impl std::fmt::Display) -> Self {
        Failure {
            code: 1,
            message: format!("error: {e}"),
        }
    }
    fn refused(message: String) -> Self {
        Failure { code: 1, message }
    }
}

impl From<glide_dashboard::DashboardError> for Failure {
    fn from(e: glide_dashboard::DashboardError) -> Self {
        Failure::error(e)
    }
}

fn main() -> ExitCode {
    let args = Args::parse();
    match run(args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("{PROGRAM}: {}", f.message);
            ExitCode::from(f.code)
        }
    }
}

/// Host and port: the flags, falling back to the config.
fn target(args: &Args) -> Result<(String, u16), Failure> {
    if let (Some(host), Some(port), None) = (&args.host, args.port, &args.config) {
        return Ok((host.clone(), port));
    }
    let path = args
        .config
        .clone()
        .unwrap_or_else(|| PathBuf::from(DEFAULT_CONFIG));
    let config = WorkcellConfig::load(&path)
        .context("the dashboard address defaults from the config (or give --host and --port)")
        .map_err(|e| Failure::usage(format!("{e:#}")))?;
    let rtde = &config.robot.rtde;
    Ok((
        args.host.clone().unwrap_or_else(|| rtde.host.clone()),
        args.port.unwrap_or(rtde.dashboard_port),
    ))
}

fn run(args: Args) -> Result<(), Failure> {
    if !(args.timeout.is_finite() && args.timeout > 0.0 && args.timeout <= 3600.0) {
        return Err(Failure::usage(format!(
            "--timeout is {}; expected seconds in (0, 3600]",
            args.timeout
        )));
    }
    let timeout = Duration::from_secs_f64(args.timeout);
    let (host, port) = target(&args)?;
    if host.trim().is_empty() {
        return Err(Failure::usage("the controller's host is empty"));
    }
    let addr = socket_addr(&host, port);
    let mut client = DashboardClient::connect(&addr, timeout)?;
    match args.command {
        Command::RobotMode => println!("{}", client.robot_mode()?),
        Command::SafetyStatus => println!("{}", client.safety_status()?),
        Command::ProgramState => println!("{}", client.program_state()?),
        Command::UnlockProtectiveStop {
            yes_i_checked_the_cell,
        } => unlock(&mut client, &addr, yes_i_checked_the_cell)?,
    }
    Ok(())
}

/// The confirmed unlock: status check, warning, confirmation, a second status check, send.
fn unlock(client: &mut DashboardClient, addr: &str, flag: bool) -> Result<(), Failure> {
    let status = client.safety_status()?;
    if !needs_confirmation(status) {
        return Err(refusal(UnlockDecision::NotProtectiveStop(status)));
    }
    eprintln!("{PROGRAM}: the controller at {addr} reports safety status {status}.");
    eprintln!("{PROGRAM}: {UNLOCK_WARNING}");
    let confirmation = if flag {
        eprintln!("{PROGRAM}: confirmed by --yes-i-checked-the-cell.");
        Confirmation::Flag
    } else if std::io::stdin().is_terminal() {
        eprint!("Type '{UNLOCK_WORD}' to send it (anything else aborts): ");
        let _ = std::io::stderr().flush();
        let mut answer = String::new();
        match std::io::stdin().lock().read_line(&mut answer) {
            Ok(0) | Err(_) => Confirmation::NoAnswer,
            Ok(_) => Confirmation::Typed(answer),
        }
    } else {
        Confirmation::NotATerminal
    };
    match decide_unlock(status, &confirmation) {
        UnlockDecision::Send => {}
        other => return Err(refusal(other)),
    }
    // The operator may have taken a while: the stop must still be there.
    let now = client.safety_status()?;
    match decide_unlock(now, &confirmation) {
        UnlockDecision::Send => {
            client.unlock_protective_stop()?;
            println!("Protective stop releasing");
            Ok(())
        }
        other => Err(refusal(other)),
    }
}

/// The message and exit code of a decision not to send.
fn refusal(decision: UnlockDecision) -> Failure {
    Failure::refused(match decision {
        UnlockDecision::Send => "internal error: a decision to send taken as a refusal; \
                                 nothing sent"
            .to_owned(),
        UnlockDecision::NotProtectiveStop(status) => format!(
            "refused: the safety status is {status}, not PROTECTIVE_STOP, so there is no \
             protective stop to unlock; nothing sent"
        ),
        UnlockDecision::NotConfirmed(why) => format!("aborted: {why}; nothing sent"),
    })
}
