//! Test support: starts the real `glide-ur-sim` binary on free ports and kills it on drop, and a
//! driver that plays the PC side of our program's register contract over RTDE (the program
//! itself is the real script, `glide_rtde::program::PROGRAM`, run by the simulator).

#![allow(dead_code)]

use std::io::{Read, Write};
use std::net::{IpAddr, Ipv4Addr, SocketAddr, TcpStream};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use glide_rtde::program::*;
use glide_rtde::{DataPackage, InputRecipe, RtdeClient, Value};
use glide_ur_sim::Ports;

pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(5);
/// Generous: the machine may be loaded.
pub const RECEIVE_TIMEOUT: Duration = Duration::from_secs(2);

/// A running simulator; killed when dropped.
pub struct Sim {
    child: Child,
    pub ip: IpAddr,
    pub ports: Ports,
    dir: tempfile::TempDir,
}

impl Sim {
    pub fn start(args: &[&str]) -> Sim {
        Self::try_start(
            IpAddr::V4(Ipv4Addr::LOCALHOST),
            &[("--rtde-port", "0")],
            args,
        )
        .unwrap_or_else(|e| panic!("{e}"))
    }

    /// Starts on `ip` with the given port arguments; Err with the simulator's log if it exits.
    pub fn try_start(ip: IpAddr, ports: &[(&str, &str)], args: &[&str]) -> Result<Sim, String> {
        let dir = tempfile::tempdir().map_err(|e| format!("tempdir: {e}"))?;
        let ports_file = dir.path().join("ports.toml");
        let log = std::fs::File::create(dir.path().join("sim.log"))
            .map_err(|e| format!("log file: {e}"))?;
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_glide-ur-sim"));
        cmd.arg("--bind").arg(ip.to_string());
        let mut all_ports = vec![
            ("--rtde-port", "0"),
            ("--script-port", "0"),
            ("--dashboard-port", "0"),
        ];
        for (k, v) in ports {
            all_ports.retain(|(a, _)| a != k);
            all_ports.push((k, v));
        }
        for (k, v) in all_ports {
            cmd.arg(k).arg(v);
        }
        cmd.arg("--ports-file").arg(&ports_file).args(args);
        cmd.stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::from(log));
        let mut child = cmd
            .spawn()
            .map_err(|e| format!("cannot start glide-ur-sim: {e}"))?;
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            if let Ok(text) = std::fs::read_to_string(&ports_file)
                && let Some(ports) = Ports::parse_toml(&text)
            {
                return Ok(Sim {
                    child,
                    ip,
                    ports,
                    dir,
                });
            }
            if let Ok(Some(status)) = child.try_wait() {
                let log = std::fs::read_to_string(dir.path().join("sim.log")).unwrap_or_default();
                return Err(format!(
                    "glide-ur-sim exited with {status} before listening:\n{log}"
                ));
            }
            if Instant::now() > deadline {
                let _ = child.kill();
                let _ = child.wait();
                return Err("glide-ur-sim did not write its ports file within 20 s".into());
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    pub fn rtde_addr(&self) -> SocketAddr {
        SocketAddr::new(self.ip, self.ports.rtde)
    }

    pub fn log_path(&self) -> PathBuf {
        self.dir.path().join("sim.log")
    }

    pub fn connect(&self) -> RtdeClient {
        RtdeClient::connect(self.rtde_addr(), CONNECT_TIMEOUT).expect("connects to the simulator")
    }

    /// Sends a script to the script port, ends the sending side, and returns what the
    /// controller answered before it closed (empty for a program that started).
    pub fn upload(&self, script: &str) -> String {
        let mut s = TcpStream::connect_timeout(
            &SocketAddr::new(self.ip, self.ports.script),
            CONNECT_TIMEOUT,
        )
        .expect("connects to the script port");
        s.write_all(script.as_bytes()).expect("sends the script");
        s.shutdown(std::net::Shutdown::Write)
            .expect("ends the upload");
        s.set_read_timeout(Some(Duration::from_secs(10)))
            .expect("timeout");
        let mut answer = String::new();
        let _ = s.read_to_string(&mut answer);
        answer
    }

    /// Uploads the real program, the file device-io uploads.
    pub fn upload_our_program(&self) {
        let answer = self.upload(PROGRAM);
        assert_eq!(answer, "", "our program is refused");
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        if std::thread::panicking()
            && let Ok(log) = std::fs::read_to_string(self.log_path())
        {
            eprintln!("--- glide-ur-sim log ---\n{log}--- end of log ---");
        }
    }
}

/// The PC side of the register contract: outputs at 125 Hz, the driver's inputs.
pub struct Driver {
    pub client: RtdeClient,
    pub inputs: InputRecipe,
    pub counter: i32,
}

pub const DRIVER_HZ: f64 = 125.0;

impl Driver {
    pub fn connect(sim: &Sim) -> Driver {
        let mut client = sim.connect();
        client
            .setup_outputs(DRIVER_HZ, &DRIVER_OUTPUTS)
            .expect("output recipe");
        // A previous owner's session may still be closing on the simulator side.
        let deadline = Instant::now() + Duration::from_secs(5);
        let inputs = loop {
            match client.setup_inputs(&DRIVER_INPUTS) {
                Ok(r) => break r,
                Err(glide_rtde::RtdeError::InputInUse { .. }) if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(20));
                }
                Err(e) => panic!("input recipe: {e}"),
            }
        };
        client.start().expect("start");
        Driver {
            client,
            inputs,
            counter: 0,
        }
    }

    /// Monitor only: outputs, no inputs.
    pub fn monitor(sim: &Sim) -> RtdeClient {
        let mut client = sim.connect();
        client
            .setup_outputs(DRIVER_HZ, &DRIVER_OUTPUTS)
            .expect("output recipe");
        client.start().expect("start");
        client
    }

    /// One cycle: send the command with the counter advanced, then take the next package.
    pub fn cycle(&mut self, cmd: i32, qd_rad_s: [f64; 6], accel_rad_s2: f64) -> DataPackage {
        self.counter = self.counter.wrapping_add(1);
        let mut values = vec![Value::Int32(cmd), Value::Int32(self.counter)];
        values.extend(qd_rad_s.iter().map(|v| Value::Double(*v)));
        values.push(Value::Double(accel_rad_s2));
        self.client
            .send(&self.inputs, &values)
            .expect("sends inputs");
        self.client
            .receive(RECEIVE_TIMEOUT)
            .expect("receives a package")
    }

    /// Cycles until `done` holds, for at most `controller_s` seconds of controller time.
    /// An unexpected watchdog stop (this thread starved for 0.1 s) is re-armed with CMD_STOP
    /// and the command resumed.
    pub fn until(
        &mut self,
        cmd: i32,
        qd_rad_s: [f64; 6],
        accel_rad_s2: f64,
        controller_s: f64,
        mut done: impl FnMut(&DataPackage) -> bool,
    ) -> Option<DataPackage> {
        let first = self.cycle(cmd, qd_rad_s, accel_rad_s2);
        let t0 = first.get_f64("timestamp").expect("timestamp");
        let mut p = first;
        loop {
            if done(&p) {
                return Some(p);
            }
            if p.get_f64("timestamp").expect("timestamp") - t0 > controller_s {
                return None;
            }
            let rearm = state(&p) == STATE_WATCHDOG_STOP && cmd != CMD_STOP;
            p = if rearm {
                self.cycle(CMD_STOP, [0.0; 6], accel_rad_s2)
            } else {
                self.cycle(cmd, qd_rad_s, accel_rad_s2)
            };
        }
    }
}

pub fn state(p: &DataPackage) -> i32 {
    p.get_i32(REG_STATE).expect("state register")
}

pub fn qd(p: &DataPackage) -> [f64; 6] {
    p.get_vec6("actual_qd").expect("actual_qd")
}

pub fn q(p: &DataPackage) -> [f64; 6] {
    p.get_vec6("actual_q").expect("actual_q")
}

pub fn max_abs_diff(a: &[f64; 6], b: &[f64; 6]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// Receives until `done` or `timeout` of wall time.
pub fn watch(
    client: &mut RtdeClient,
    timeout: Duration,
    mut done: impl FnMut(&DataPackage) -> bool,
) -> Option<DataPackage> {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        let p = client.receive(RECEIVE_TIMEOUT).expect("receives a package");
        if done(&p) {
            return Some(p);
        }
    }
    None
}
