//! The machine a measurement ran on, recorded with its figures: processors (`nproc`), the CPU
//! model (`/proc/cpuinfo`), the kernel (`uname -r`), memory, the OS, the load when it began,
//! the workspace's commit, and the exact command line.

use serde::Serialize;

/// See the module docs.
#[derive(Debug, Clone, Serialize)]
pub struct Machine {
    /// Processors this process may use (what `nproc` prints).
    pub nproc: usize,
    /// `model name` in /proc/cpuinfo.
    pub cpu_model: String,
    /// The kernel release (`uname -r`).
    pub kernel: String,
    /// MemTotal, GiB.
    pub memory_gib: Option<f64>,
    /// PRETTY_NAME of /etc/os-release.
    pub os: String,
    /// /proc/loadavg when the benchmark began.
    pub load_at_start: String,
    /// `git rev-parse HEAD` of the workspace (the checkout may hold changes on top).
    pub git_head: Option<String>,
    /// The command line, shell-quoted.
    pub command_line: String,
    /// When it began (UTC).
    pub started_utc: String,
}

fn read(path: &str) -> String {
    std::fs::read_to_string(path).unwrap_or_default()
}

/// Quotes `arg` for a POSIX shell when it needs it.
pub fn shell_quote(arg: &str) -> String {
    if !arg.is_empty()
        && arg
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=,:+@%".contains(c))
    {
        arg.to_owned()
    } else {
        format!("'{}'", arg.replace('\'', "'\\''"))
    }
}

/// Now, UTC, as `YYYYMMDD-HHMMSS`.
pub fn utc_stamp() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let t = libc::time_t::try_from(secs).unwrap_or(0);
    // SAFETY: gmtime_r fills the tm we own from the time_t we own.
    let mut tm: libc::tm = unsafe { std::mem::zeroed() };
    if unsafe { libc::gmtime_r(&t, &mut tm) }.is_null() {
        return secs.to_string();
    }
    format!(
        "{:04}{:02}{:02}-{:02}{:02}{:02}",
        tm.tm_year + 1900,
        tm.tm_mon + 1,
        tm.tm_mday,
        tm.tm_hour,
        tm.tm_min,
        tm.tm_sec
    )
}

/// Reads the machine's description.
pub fn describe(root: &std::path::Path) -> Machine {
    let cpuinfo = read("/proc/cpuinfo");
    let cpu_model = cpuinfo
        .lines()
        .find_map(|l| {
            l.strip_prefix("model name")
                .map(|v| v.trim_start_matches([' ', '\t', ':']).trim().to_owned())
        })
        .unwrap_or_else(|| "unknown".into());
    let memory_gib = read("/proc/meminfo")
        .lines()
        .find_map(|l| {
            l.strip_prefix("MemTotal:")
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        })
        .map(|kb| (kb / 1024.0 / 1024.0 * 10.0).round() / 10.0);
    let os = read("/etc/os-release")
        .lines()
        .find_map(|l| {
            l.strip_prefix("PRETTY_NAME=")
                .map(|v| v.trim_matches('"').to_owned())
        })
        .unwrap_or_default();
    let git_head = std::process::Command::new("git")
        .args(["rev-parse", "HEAD"])
        .current_dir(root)
        .stderr(std::process::Stdio::null())
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_owned());
    Machine {
        nproc: std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1),
        cpu_model,
        kernel: read("/proc/sys/kernel/osrelease").trim().to_owned(),
        memory_gib,
        os,
        load_at_start: read("/proc/loadavg").trim().to_owned(),
        git_head,
        command_line: std::env::args()
            .map(|a| shell_quote(&a))
            .collect::<Vec<_>>()
            .join(" "),
        started_utc: utc_stamp(),
    }
}
