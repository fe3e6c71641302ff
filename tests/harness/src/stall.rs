//! Telling the host's stalls from the pipeline's: while a test's pipeline runs, one thread
//! pinned to each CPU at SCHED_FIFO 99 (above every stage, so no stage can starve it) wakes
//! every 2 ms and records each gap longer than [`STALL_NS`]. A gap there means the machine
//! did not run that CPU at all (the hypervisor took it, the kernel held it): a deadline the
//! watchdog saw missed in it is the host's doing, not the pipeline's. Where the threads cannot
//! get SCHED_FIFO 99 (not root) nothing is recorded, so nothing is ever excused.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

/// The shortest gap recorded, ns: well above a FIFO-99 thread's wake-up jitter (under 1 ms),
/// well below the stages' deadlines (0.1–0.2 s).
pub const STALL_NS: u64 = 40_000_000;

/// A gap in which a CPU ran nothing of ours, the highest-priority thread included.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stall {
    /// The CPU.
    pub cpu: usize,
    /// When the gap ended, `CLOCK_MONOTONIC` ns.
    pub end_ns: u64,
    /// How long it was, ns.
    pub gap_ns: u64,
}

/// The watching threads, until [`StallWatch::finish`].
pub struct StallWatch {
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<Vec<Stall>>>,
}

/// Pins the calling thread to `cpu` at SCHED_FIFO 99; false where it may not.
fn pin_realtime(cpu: usize) -> bool {
    // SAFETY: plain syscalls on this thread with structs they only read.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
            return false;
        }
        let param = libc::sched_param { sched_priority: 99 };
        libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) == 0
    }
}

impl StallWatch {
    /// Starts a thread on every CPU this process may run on.
    pub fn start() -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        let threads = (0..cpus)
            .map(|cpu| {
                let stop = Arc::clone(&stop);
                std::thread::spawn(move || {
                    let mut stalls = Vec::new();
                    if !pin_realtime(cpu) {
                        return stalls;
                    }
                    let mut last = ipc_types::monotonic_now_ns();
                    while !stop.load(Ordering::Relaxed) {
                        std::thread::sleep(Duration::from_millis(2));
                        let now = ipc_types::monotonic_now_ns();
                        if now - last > STALL_NS {
                            stalls.push(Stall {
                                cpu,
                                end_ns: now,
                                gap_ns: now - last,
                            });
                        }
                        last = now;
                    }
                    stalls
                })
            })
            .collect();
        Self { stop, threads }
    }

    /// Stops the threads: every stall they saw, in time order.
    pub fn finish(self) -> Vec<Stall> {
        self.stop.store(true, Ordering::Relaxed);
        let mut all: Vec<Stall> = self
            .threads
            .into_iter()
            .flat_map(|t| t.join().unwrap_or_default())
            .collect();
        all.sort_by_key(|s| s.end_ns);
        all
    }
}

/// The stall that explains something the watchdog saw at `t_ns` after a silence of up to
/// `window_ns`: one that ended in `[t_ns - window_ns, t_ns + 50 ms]`.
pub fn explaining(stalls: &[Stall], t_ns: u64, window_ns: u64) -> Option<Stall> {
    stalls
        .iter()
        .copied()
        .filter(|s| s.end_ns + window_ns >= t_ns && s.end_ns <= t_ns + 50_000_000)
        .max_by_key(|s| s.gap_ns)
}

/// A run the host stalled in, so it says nothing about the pipeline: run it again.
#[derive(Debug, Clone)]
pub struct HostStalled(pub String);

/// Runs `attempt` again while it reports that the host stalled (at most three attempts);
/// panics, with every stall said, when even the third one stalled.
pub fn retry_on_host_stall<T>(mut attempt: impl FnMut() -> Result<T, HostStalled>) -> T {
    let mut said = Vec::new();
    for n in 1..=3 {
        match attempt() {
            Ok(t) => return t,
            Err(HostStalled(why)) => {
                eprintln!(
                    "attempt {n}: the host stalled ({why}); the run says nothing about the pipeline: run again"
                );
                said.push(why);
            }
        }
    }
    panic!("the host stalled in three runs in a row: {said:?}");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stall_explains_what_the_watchdog_saw_in_it_and_nothing_else() {
        let stalls = [
            Stall {
                cpu: 0,
                end_ns: 1_000_000_000,
                gap_ns: 150_000_000,
            },
            Stall {
                cpu: 1,
                end_ns: 5_000_000_000,
                gap_ns: 60_000_000,
            },
        ];
        // A deadline missed 0.1 s after the first stall ended (silent for 0.2 s in all).
        assert_eq!(
            explaining(&stalls, 1_100_000_000, 300_000_000),
            Some(stalls[0])
        );
        // Long after: not the host's doing.
        assert_eq!(explaining(&stalls, 2_000_000_000, 300_000_000), None);
        // Before the stall ended by more than 50 ms: not it either.
        assert_eq!(explaining(&stalls, 4_900_000_000, 300_000_000), None);
    }

    #[test]
    fn the_third_stalled_run_fails_and_a_clean_one_passes() {
        let mut n = 0;
        let got = retry_on_host_stall(|| {
            n += 1;
            if n < 3 {
                Err(HostStalled(format!("stall {n}")))
            } else {
                Ok(n)
            }
        });
        assert_eq!(got, 3);
        let failed = std::panic::catch_unwind(|| {
            retry_on_host_stall(|| Err::<(), _>(HostStalled("always".into())))
        });
        assert!(failed.is_err());
    }

    #[test]
    fn the_watch_runs_and_stops() {
        let watch = StallWatch::start();
        std::thread::sleep(Duration::from_millis(20));
        // On an idle machine a 2 ms sleeper at FIFO 99 sees no 40 ms gap; either way it stops.
        let _ = watch.finish();
    }
}
