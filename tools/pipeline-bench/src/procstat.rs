//! CPU use of processes from `/proc/<pid>/stat`: user + system time (all threads) in clock
//! ticks, sampled over a window; a process that is replaced (a restarted stage: another pid,
//! or the same pid with another start time) starts a new baseline, so its share is the rate over
//! the part of the window it was seen in.

use std::collections::BTreeMap;

use serde::Serialize;

/// One reading of a process.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stat {
    /// Parent pid.
    pub ppid: u32,
    /// utime + stime, clock ticks.
    pub ticks: u64,
    /// Start time since boot, clock ticks (tells a reused pid apart).
    pub start_time: u64,
}

/// Parses the text of `/proc/<pid>/stat`; returns the command name too.
pub fn parse_stat(text: &str) -> Option<(String, Stat)> {
    // "pid (comm) state ppid ...": comm may hold spaces and parentheses; it ends at the last ')'.
    let open = text.find('(')?;
    let close = text.rfind(')')?;
    let comm = text.get(open + 1..close)?.to_owned();
    let rest: Vec<&str> = text.get(close + 1..)?.split_whitespace().collect();
    // rest[0] is field 3 (state): field n is rest[n - 3].
    let field = |n: usize| rest.get(n - 3).and_then(|v| v.parse::<u64>().ok());
    let ppid = u32::try_from(field(4)?).ok()?;
    Some((
        comm,
        Stat {
            ppid,
            ticks: field(14)? + field(15)?,
            start_time: field(22)?,
        },
    ))
}

/// Reads `/proc/<pid>/stat`.
pub fn read_stat(pid: u32) -> Option<(String, Stat)> {
    parse_stat(&std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?)
}

/// Clock ticks per second (`sysconf(_SC_CLK_TCK)`).
pub fn clock_ticks_per_s() -> u64 {
    // SAFETY: sysconf reads a constant of the system; no memory is involved.
    let v = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    if v > 0 { v as u64 } else { 100 }
}

/// CPU use between two readings of one process, % of one core; `None` when they are not of
/// the same process or no time passed.
pub fn cpu_percent(before: &Stat, after: &Stat, wall_s: f64, ticks_per_s: u64) -> Option<f64> {
    if before.start_time != after.start_time
        || after.ticks < before.ticks
        || wall_s.is_nan()
        || wall_s <= 0.0
        || ticks_per_s == 0
    {
        return None;
    }
    Some((after.ticks - before.ticks) as f64 / ticks_per_s as f64 / wall_s * 100.0)
}

/// The pid whose parent is `parent` and whose command name is `comm`.
pub fn child_named(parent: u32, comm: &str) -> Option<u32> {
    let entries = std::fs::read_dir("/proc").ok()?;
    for e in entries.flatten() {
        let Some(pid) = e.file_name().to_str().and_then(|s| s.parse::<u32>().ok()) else {
            continue;
        };
        if let Some((c, s)) = read_stat(pid)
            && s.ppid == parent
            && c == comm
        {
            return Some(pid);
        }
    }
    None
}

/// CPU use of one named process over a window.
#[derive(Debug, Clone, Default, Serialize)]
pub struct CpuUse {
    /// The process (a stage, the watchdog, a simulator, the probe).
    pub process: String,
    /// % of one core over the part of the window it was seen in (null: never seen twice).
    pub percent_of_one_core: Option<f64>,
    /// Seconds of the window it was measured over.
    pub measured_s: f64,
    /// The pids seen (more than one: it was restarted in the window).
    pub pids: Vec<u32>,
}

#[derive(Debug, Default)]
struct Track {
    last: Option<(u32, Stat, f64)>,
    ticks: u64,
    covered_s: f64,
    pids: Vec<u32>,
}

/// Samples a set of named processes; their pids are looked up afresh at every sample.
#[derive(Debug, Default)]
pub struct CpuSampler {
    tracks: BTreeMap<usize, (String, Track)>,
}

impl CpuSampler {
    /// Records one reading of `name` (its pid now, if any) at `t_s` seconds; `order` keeps the
    /// report in the caller's order.
    pub fn sample(&mut self, order: usize, name: &str, pid: Option<u32>, t_s: f64) {
        self.tracks
            .entry(order)
            .or_insert_with(|| (name.to_owned(), Track::default()));
        let Some(pid) = pid else { return };
        let Some((_, stat)) = read_stat(pid) else {
            return;
        };
        self.add(order, pid, stat, t_s);
    }

    fn add(&mut self, order: usize, pid: u32, stat: Stat, t_s: f64) {
        let Some((_, track)) = self.tracks.get_mut(&order) else {
            return;
        };
        if !track.pids.contains(&pid) {
            track.pids.push(pid);
        }
        if let Some((last_pid, last, last_t)) = track.last
            && last_pid == pid
            && last.start_time == stat.start_time
            && stat.ticks >= last.ticks
            && t_s > last_t
        {
            track.ticks += stat.ticks - last.ticks;
            track.covered_s += t_s - last_t;
        }
        track.last = Some((pid, stat, t_s));
    }

    /// Every process's use, in the order given.
    pub fn report(&self, ticks_per_s: u64) -> Vec<CpuUse> {
        self.tracks
            .values()
            .map(|(name, t)| CpuUse {
                process: name.clone(),
                percent_of_one_core: (t.covered_s > 0.0 && ticks_per_s > 0).then(|| {
                    (t.ticks as f64 / ticks_per_s as f64 / t.covered_s * 1000.0).round() / 10.0
                }),
                measured_s: (t.covered_s * 100.0).round() / 100.0,
                pids: t.pids.clone(),
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stat_text(pid: u32, comm: &str, utime: u64, stime: u64, start: u64) -> String {
        // Fields 3.. : state ppid pgrp session tty tpgid flags minflt cminflt majflt cmajflt
        // utime stime cutime cstime priority nice threads itrealvalue starttime ...
        format!(
            "{pid} ({comm}) S 77 {pid} {pid} 0 -1 4194560 100 0 0 0 {utime} {stime} 5 5 20 0 4 0 {start} 1000 50 18446744073709551615"
        )
    }

    #[test]
    fn cpu_from_two_proc_stat_samples() {
        let (comm, a) =
            parse_stat(&stat_text(42, "glide-detector", 1000, 200, 5555)).expect("parsed");
        assert_eq!(comm, "glide-detector");
        assert_eq!(
            a,
            Stat {
                ppid: 77,
                ticks: 1200,
                start_time: 5555
            }
        );
        let (_, b) = parse_stat(&stat_text(42, "glide-detector", 1900, 300, 5555)).expect("parsed");
        // 1000 ticks at 100 per second over 20 s: 0.5 core.
        let p = cpu_percent(&a, &b, 20.0, 100).expect("same process");
        assert!((p - 50.0).abs() < 1e-9, "{p}");
        // Children's time (cutime, cstime) is not counted; a reused pid is not the same process.
        let (_, other) =
            parse_stat(&stat_text(42, "glide-detector", 1900, 300, 6666)).expect("parsed");
        assert_eq!(cpu_percent(&a, &other, 20.0, 100), None);
        assert_eq!(cpu_percent(&a, &b, 0.0, 100), None);
    }

    #[test]
    fn a_command_name_with_spaces_and_parentheses_parses() {
        let (comm, s) = parse_stat(&stat_text(7, "a (b) c", 3, 4, 9)).expect("parsed");
        assert_eq!((comm.as_str(), s.ticks, s.start_time), ("a (b) c", 7, 9));
        assert_eq!(parse_stat("garbage"), None);
    }

    #[test]
    fn a_restarted_process_is_measured_over_the_time_it_was_seen() {
        let mut s = CpuSampler::default();
        s.tracks.insert(0, ("camera".into(), Track::default()));
        s.add(
            0,
            10,
            Stat {
                ppid: 1,
                ticks: 100,
                start_time: 1,
            },
            0.0,
        );
        s.add(
            0,
            10,
            Stat {
                ppid: 1,
                ticks: 150,
                start_time: 1,
            },
            1.0,
        );
        // Restarted: new pid, new baseline; the second second is lost, the third counts.
        s.add(
            0,
            11,
            Stat {
                ppid: 1,
                ticks: 5,
                start_time: 9,
            },
            2.0,
        );
        s.add(
            0,
            11,
            Stat {
                ppid: 1,
                ticks: 35,
                start_time: 9,
            },
            3.0,
        );
        let r = s.report(100);
        assert_eq!(r[0].pids, vec![10, 11]);
        assert_eq!(r[0].measured_s, 2.0);
        assert_eq!(r[0].percent_of_one_core, Some(40.0));
    }
}
