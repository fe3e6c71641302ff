//! `glide-ur-sim`: runs the UR controller simulator (RTDE, script port, dashboard) until killed.

use std::net::IpAddr;
use std::path::PathBuf;

use clap::Parser;
use glide_ur_sim::{Config, Model};

/// A UR controller simulator speaking RTDE on loopback.
#[derive(Debug, Parser)]
#[command(name = "glide-ur-sim", version)]
struct Args {
    /// Address to listen on.
    #[arg(long, default_value = "127.0.0.1")]
    bind: IpAddr,
    /// RTDE port (0 = any free port).
    #[arg(long, default_value_t = 30004)]
    rtde_port: u16,
    /// Script port (0 = any free port).
    #[arg(long, default_value_t = 30002)]
    script_port: u16,
    /// Dashboard port (0 = any free port).
    #[arg(long, default_value_t = 29999)]
    dashboard_port: u16,
    /// Controller generation: cb3 (125 Hz, version 3.15) or e-series (500 Hz, version 5.11).
    #[arg(long, default_value = "e-series")]
    model: Model,
    /// Initial joint positions q1,..,q6 in radians.
    #[arg(long, allow_hyphen_values = true, value_parser = parse_six, default_value = "0,-1.5708,1.5708,-1.5708,-1.5708,0")]
    initial_q: Six,
    /// Configured payload mass, kg.
    #[arg(long, allow_hyphen_values = true, default_value_t = 1.2)]
    payload_kg: f64,
    /// TCP offset from the flange x,y,z,rx,ry,rz (m, rotation vector rad).
    #[arg(long, allow_hyphen_values = true, value_parser = parse_six, default_value = "0,0,0,0,0,0")]
    tcp_offset: Six,
    /// Highest RTDE protocol version to speak: 2, or 1 to act as a controller whose software
    /// predates version 2.
    #[arg(long, default_value_t = 2)]
    rtde_protocol: u16,
    /// Write the bound ports here as TOML once listening (atomically).
    #[arg(long)]
    ports_file: Option<PathBuf>,
    /// Send each RTDE output package only every N-th time it is due: a controller that
    /// streams its state at 1/N of its rate (for tests of the PC side).
    #[arg(long, default_value_t = 1)]
    stream_divisor: u64,
}

#[derive(Debug, Clone, Copy)]
struct Six([f64; 6]);

fn parse_six(s: &str) -> Result<Six, String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 6 {
        return Err(format!(
            "expected six comma-separated numbers, found {} in '{s}'",
            parts.len()
        ));
    }
    let mut v = [0.0; 6];
    for (slot, p) in v.iter_mut().zip(&parts) {
        let x: f64 = p
            .parse()
            .map_err(|_| format!("expected a number, found '{p}'"))?;
        if !x.is_finite() {
            return Err(format!("expected a finite number, found '{p}'"));
        }
        *slot = x;
    }
    Ok(Six(v))
}

fn main() {
    let args = Args::parse();
    let config = Config {
        bind: args.bind,
        rtde_port: args.rtde_port,
        script_port: args.script_port,
        dashboard_port: args.dashboard_port,
        model: args.model,
        initial_q_rad: args.initial_q.0,
        payload_kg: args.payload_kg,
        tcp_offset: args.tcp_offset.0,
        rtde_protocol_version: args.rtde_protocol,
        ports_file: args.ports_file,
        stream_divisor: args.stream_divisor,
    };
    // Bad arguments end in clap's exit code 2 above; a bad configuration is 2 as well, a
    // failure at run time (a port in use) 1.
    if let Err(e) = glide_ur_sim::run(config) {
        eprintln!("glide-ur-sim: error: {e}");
        std::process::exit(e.exit_code());
    }
}
