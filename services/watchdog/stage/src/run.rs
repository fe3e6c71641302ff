//! The watchdog loop: launch every stage, wait on all heartbeats at once until the policy's
//! next deadline or the override's period runs out, feed what arrives to the [`Policy`], carry out its
//! decisions, publish the override and the status, and journal every step. On SIGINT/SIGTERM:
//! FDCM first, then every stage stopped in order, device-io last.

use std::path::PathBuf;
use std::time::Duration;

use glide_config::WorkcellConfig;
use glide_runtime::journal::{Event as Journalled, Journal, StageSummary, StartDetails};
use glide_runtime::stage::{open_heartbeat_service, publish, take_newest};
use glide_runtime::{Fatal, Flow, HealthCounters, Ipc, Stage};
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use ipc_types::{
    Heartbeat, Override, PipelineStatus, RobotMode, RobotState, StageId, Stamp, monotonic_now_ns,
};

use crate::launcher::{Launcher, StageProgram, resolve_programs};
use glide_runtime::process::set_own_realtime_priority;
use glide_watchdog::policy::{Decision, Event, ExitKind, Policy, secs_ns};

/// Where the watchdog finds binaries and writes the run's files.
#[derive(Debug, Clone)]
pub struct Options {
    /// Logs, journals and pid files go here.
    pub run_dir: PathBuf,
    /// Bare binary names are looked up here.
    pub bin_dir: PathBuf,
    /// A scenario for the simulated camera.
    pub scenario: Option<String>,
    /// Extra arguments for device-io: where the simulated workcell's hardware is.
    pub device_io_args: Vec<std::ffi::OsString>,
}

/// What a finished watchdog run did.
#[derive(Debug, Clone, Copy, Default)]
pub struct WatchdogSummary {
    /// Stage restarts.
    pub restarts: u32,
    /// Stages that had to be killed at shut-down.
    pub killed_at_stop: u32,
}

/// How often the health view's status is published.
const STATUS_PERIOD_NS: u64 = 200_000_000;
/// How long shut-down waits for device-io to report the arm in freedrive before stopping the
/// other stages anyway.
const FREEDRIVE_CONFIRM_TIMEOUT: Duration = Duration::from_millis(500);

/// One console line; a closed console (start.sh's tee gone) or a full disk under the log must
/// not stop the watchdog.
fn console(line: &str) {
    glide_runtime::say!("glide-watchdog: {line}");
}

/// [`console`] with `format!` arguments.
macro_rules! say {
    ($($t:tt)*) => { console(&format!($($t)*)) };
}

/// A console line on stderr, as [`console`].
macro_rules! say_err {
    ($($t:tt)*) => {
        glide_runtime::say_err!("glide-watchdog: {}", format!($($t)*))
    };
}

/// One console line and one journal entry per event.
fn report(journal: &mut Journal, event: &Event) {
    let ms = |ns: u64| (ns as f64 / 1e6 * 10.0).round() / 10.0;
    let subject = |stage: StageId| stage.as_str().to_owned();
    let (entry, line) = match *event {
        Event::Healthy { stage, after_ns } => (
            Journalled::StageHealthy {
                subject: subject(stage),
                gap_ms: ms(after_ns),
            },
            format!("{stage} healthy"),
        ),
        Event::MissedDeadline { stage, silent_ns } => (
            Journalled::MissedDeadline {
                subject: subject(stage),
                silent_ms: ms(silent_ns),
            },
            format!(
                "{stage} missed its deadline: silent {:.0} ms",
                silent_ns as f64 / 1e6
            ),
        ),
        Event::Exited { stage, how } => {
            let how_text = how.describe();
            let line = format!("{stage} exited ({how_text})");
            (
                Journalled::StageExited {
                    subject: subject(stage),
                    how: how_text,
                },
                line,
            )
        }
        Event::Kill {
            stage,
            reason,
            silent_ns,
        } => (
            Journalled::StageKilled {
                subject: subject(stage),
                reason: reason.as_str().to_owned(),
                silent_ms: ms(silent_ns),
            },
            format!(
                "{stage} {}: killing it after {:.0} ms of silence",
                reason.as_str().replace('_', " "),
                silent_ns as f64 / 1e6
            ),
        ),
        Event::BackingOff { stage, delay_ns } => (
            Journalled::BackingOff {
                subject: subject(stage),
                delay_ms: ms(delay_ns),
            },
            format!("{stage} restarts in {:.0} ms", delay_ns as f64 / 1e6),
        ),
        Event::Finished { stage } => (
            Journalled::StageFinished {
                subject: subject(stage),
            },
            format!(
                "{stage} finished by itself (its input ended): not restarted; the robot stays in FDCM"
            ),
        ),
        Event::OverrideRaised { stage, cause } => (
            Journalled::OverrideRaised {
                subject: stage.map_or("none", StageId::as_str).to_owned(),
                cause: format!("{cause:?}"),
            },
            format!(
                "FDCM forced: {} ({cause:?})",
                stage.map_or("pipeline", StageId::as_str)
            ),
        ),
        Event::OverrideLifted { forced_ns } => (
            Journalled::OverrideLifted {
                forced_ms: ms(forced_ns),
            },
            format!(
                "FDCM released after {:.2} s: every stage healthy for the hold time",
                forced_ns as f64 / 1e9
            ),
        ),
        Event::ConfigRefused { stage } => (
            Journalled::ConfigRefused {
                subject: subject(stage),
            },
            format!(
                "{stage} refused its configuration (exit code 2); not restarting it: stopping the pipeline, FDCM first"
            ),
        ),
        Event::WatchdogLate { gap_ns } => (
            Journalled::WatchdogLate { gap_ms: ms(gap_ns) },
            format!("the watchdog itself ran {:.0} ms late", gap_ns as f64 / 1e6),
        ),
    };
    console(&line);
    journal.event(&entry);
}

/// Configuration errors stop the start, not the pipeline later: every file the config names,
/// then every stage binary with `--check-config` and the arguments it will be launched with
/// (each loads exactly what it loads at start). The first refusal is returned in the stage's
/// own words (exit code 2).
fn check_before_start(config: &WorkcellConfig, programs: &[StageProgram]) -> Result<(), Fatal> {
    config.check_files()?;
    config.check_wearable_port()?;
    for program in programs {
        let output = std::process::Command::new(&program.path)
            .args(&program.args)
            .arg("--check-config")
            .stdin(std::process::Stdio::null())
            .output()
            .map_err(|e| {
                Fatal::runtime(format!(
                    "checking {}'s config: cannot run {}: {e}",
                    program.id,
                    program.path.display()
                ))
            })?;
        if !output.status.success() {
            let stderr = String::from_utf8_lossy(&output.stderr);
            let said = stderr
                .lines()
                .rev()
                .find(|l| !l.trim().is_empty())
                .unwrap_or("(no message)");
            let message = format!("{} refuses the configuration: {said}", program.id);
            return Err(
                if output.status.code() == Some(glide_watchdog::policy::EXIT_BAD_CONFIG) {
                    Fatal::bad_input(message)
                } else {
                    Fatal::runtime(message)
                },
            );
        }
    }
    Ok(())
}

/// `glide-watchdog --check-config`: the check every start makes, on its own.
pub fn check_pipeline(
    config: &WorkcellConfig,
    bin_dir: &std::path::Path,
    run_dir: &std::path::Path,
    scenario: Option<&str>,
    device_io_args: &[std::ffi::OsString],
) -> Result<(), Fatal> {
    let programs = resolve_programs(config, bin_dir, run_dir, scenario, device_io_args)
        .map_err(Fatal::bad_input)?;
    check_before_start(config, &programs)
}

/// Refuses to start beside a live pipeline of the same instance that this run did not start
/// (two would fight over the same services).
fn check_no_foreign_pipeline(
    instance: &str,
    launcher: &Launcher,
    programs: &[StageProgram],
) -> Result<(), Fatal> {
    let suffix = format!("@{instance}");
    let mut foreign = Vec::new();
    let _ = Node::<Ipc>::list(glide_runtime::stage::iceoryx2_config(), |state| {
        if let NodeState::Alive(view) = state
            && let Some(details) = view.details()
        {
            let name = details.name().to_string();
            let pid = view
                .id()
                .pid::<Ipc>()
                .map(|p| p.value() as u32)
                .unwrap_or(0);
            let ours = programs.iter().any(|p| launcher.pid(p.id) == Some(pid));
            if name.ends_with(&suffix) && !ours {
                foreign.push(format!("{name} (pid {pid})"));
            }
        }
        CallbackProgression::Continue
    });
    if foreign.is_empty() {
        Ok(())
    } else {
        Err(Fatal::runtime(format!(
            "a pipeline of instance '{instance}' is already running: {}; stop it first (services/start.sh --status --instance {instance} shows it) or use another --instance",
            foreign.join(", ")
        )))
    }
}

/// Runs the watchdog until SIGINT/SIGTERM.
pub fn run(
    config: &WorkcellConfig,
    options: &Options,
    journal: &mut Journal,
) -> Result<WatchdogSummary, Fatal> {
    glide_runtime::stage::quiet_iceoryx2_logs();
    // Every binary checked before anything starts: no half-started pipeline.
    let mut programs = resolve_programs(
        config,
        &options.bin_dir,
        &options.run_dir,
        options.scenario.as_deref(),
        &options.device_io_args,
    )
    .map_err(Fatal::bad_input)?;
    check_before_start(config, &programs)?;
    let mut launcher = Launcher::new(&options.run_dir).map_err(Fatal::bad_input)?;
    let mut adopted = Vec::new();
    for program in &programs {
        if let Some(pid) = launcher.adopt(program) {
            adopted.push((program.id, pid));
        }
    }
    check_no_foreign_pipeline(&config.instance, &launcher, &programs)?;

    // Creating the node cleans up the nodes of processes that died (stale shared memory from a
    // SIGKILLed run); the explicit call reports how many.
    let mut stage = Stage::start(StageId::Watchdog, &config.instance, config.stages.watchdog)?;
    let cleaned = stage.node().try_cleanup_dead_nodes();
    let names = stage.names().clone();
    let own_priority = config.watchdog.realtime_priority;
    let own_priority_refused = (own_priority > 0)
        .then(|| set_own_realtime_priority(own_priority).err())
        .flatten();
    if let Some(e) = &own_priority_refused {
        // No stage may run above the watchdog that would stop it.
        say_err!(
            "real-time priority {own_priority} refused ({e}): the watchdog runs on the normal scheduler, and so does every stage"
        );
        for program in &mut programs {
            program.realtime_priority = 0;
        }
    }

    let mut listeners = Vec::new();
    let mut health = Vec::new();
    let mut heartbeat_services = Vec::new();
    for program in &programs {
        let timing = config
            .stages
            .get(program.id)
            .map(|s| s.timing())
            .ok_or_else(|| Fatal::runtime(format!("no timing for {}", program.id)))?;
        let service = open_heartbeat_service(stage.node(), &names, program.id, timing)?;
        let listener = service.listener_builder().create().map_err(|e| {
            Fatal::runtime(format!("listen to {}: {e:?}", names.heartbeat(program.id)))
        })?;
        listeners.push(listener);
        health.push((
            program.id,
            stage.subscriber::<Heartbeat>(&names.health(program.id))?,
        ));
        heartbeat_services.push(service);
    }
    let override_pub = stage.publisher::<Override>(&names.override_())?;
    let status_pub = stage.publisher::<PipelineStatus>(&names.status())?;
    let robot_state_sub = stage.subscriber::<RobotState>(&names.robot_state())?;

    let listener_refs: Vec<_> = listeners.iter().collect();
    let mut exit_fds = Vec::with_capacity(programs.len());

    let w = &config.watchdog;
    let limits = w.limits();
    let deadlines = config
        .stages
        .launch_order()
        .map(|(id, s)| (id, secs_ns(s.deadline_s)));
    let start_ns = monotonic_now_ns();
    let mut policy = Policy::new(limits, deadlines, start_ns);
    say!(
        "instance {}, run folder {}; FDCM until every stage has been healthy for {} s",
        config.instance,
        options.run_dir.display(),
        w.hold_s
    );
    journal.event(&Journalled::StageStarted(StartDetails::Watchdog {
        dead_nodes_cleaned: cleaned.cleanups,
        adopted: adopted.len() as u64,
        realtime_priority: if own_priority_refused.is_some() {
            0
        } else {
            own_priority
        },
    }));
    for (id, pid) in &adopted {
        policy.on_started(*id, *pid, start_ns);
        say!("adopted {id} (pid {pid}), still running from this run's previous watchdog");
        journal.event(&Journalled::StageAdopted {
            subject: id.as_str().to_owned(),
            pid: *pid,
        });
    }

    let publish_override = |policy: &Policy, now: u64| {
        publish(&override_pub, policy.override_at(now));
    };
    publish_override(&policy, start_ns);
    let override_period_ns = secs_ns(w.override_period_s);
    // Publishes on every change of the verdict, and at least every override period.
    let publish_due = |policy: &Policy, last_forced: &mut bool, last_ns: &mut u64| {
        let now = monotonic_now_ns();
        let forced = policy.is_forced();
        if forced != *last_forced || now.saturating_sub(*last_ns) >= override_period_ns * 9 / 10 {
            publish_override(policy, now);
            *last_ns = now;
            *last_forced = forced;
        }
    };

    let own_deadline_ns = secs_ns(config.stages.watchdog.deadline_s);
    let own_beat_ns = secs_ns(config.stages.watchdog.heartbeat_period_s);
    let (mut decisions, mut events) = (Vec::new(), Vec::new());
    let mut newest: Vec<Option<Heartbeat>> = vec![None; health.len()];
    let mut last_round_ns = start_ns;
    let mut last_override_ns = start_ns;
    let mut last_forced = true;
    let mut last_beat_ns = 0u64;
    let mut last_status_ns = 0u64;
    let mut counters = HealthCounters::default();
    let mut summary = WatchdogSummary::default();
    loop {
        let now = monotonic_now_ns();
        policy.on_own_gap(
            now.saturating_sub(last_round_ns),
            own_deadline_ns,
            now,
            &mut events,
        );
        last_round_ns = now;
        for (i, (id, sub)) in health.iter().enumerate() {
            if take_newest(sub, &mut newest[i])
                && let Some(h) = newest[i]
            {
                policy.on_heartbeat(
                    *id,
                    h.pid,
                    h.stamp.seq,
                    h.stamp.publish_ns,
                    h.allocations,
                    now,
                    &mut events,
                );
            }
        }
        let mut any_exit = false;
        for program in &programs {
            if let Some(how) = launcher.poll_exit(program.id) {
                policy.on_exited(program.id, how, now, &mut events);
                any_exit = true;
            }
        }
        policy.tick(now, &mut decisions, &mut events);
        // A raised override leaves first: killing, reaping, cleaning up and journaling take
        // milliseconds. A release leaves only after it is journaled, so the journal never shows
        // the arm moving before the release.
        if policy.is_forced() {
            publish_due(&policy, &mut last_forced, &mut last_override_ns);
        }
        for decision in decisions.drain(..) {
            match decision {
                Decision::Kill(id) => {
                    let how = launcher.kill(id).unwrap_or(ExitKind::Unknown);
                    policy.on_exited(id, how, monotonic_now_ns(), &mut events);
                    any_exit = true;
                }
                Decision::Start(id) => {
                    let Some(program) = programs.iter().find(|p| p.id == id) else {
                        continue;
                    };
                    match launcher.start(program) {
                        Ok(pid) => {
                            policy.on_started(id, pid, monotonic_now_ns());
                            let restarts = policy.restarts(id);
                            summary.restarts += u32::from(restarts > 0);
                            say!(
                                "started {id} (pid {pid}){}",
                                if restarts > 0 {
                                    format!(", restart {restarts}")
                                } else {
                                    String::new()
                                }
                            );
                            journal.event(&Journalled::StageLaunched {
                                subject: id.as_str().to_owned(),
                                pid,
                                restarts,
                            });
                            for notice in launcher.take_notices() {
                                say_err!("{notice}");
                                journal.event(&Journalled::LaunchNotice {
                                    subject: id.as_str().to_owned(),
                                    text: notice,
                                });
                            }
                        }
                        Err(e) => {
                            say_err!("{e}");
                            journal.event(&Journalled::LaunchFailed {
                                subject: id.as_str().to_owned(),
                                error: e.to_string(),
                            });
                            policy.on_start_failed(id, monotonic_now_ns(), &mut events);
                        }
                    }
                }
            }
        }
        if any_exit {
            // The dead node's resources go now, before its successor opens the same services.
            let _ = stage.node().try_cleanup_dead_nodes();
        }
        for event in events.drain(..) {
            report(journal, &event);
        }

        publish_due(&policy, &mut last_forced, &mut last_override_ns);
        let now = monotonic_now_ns();
        if now.saturating_sub(last_status_ns) >= STATUS_PERIOD_NS {
            let status = PipelineStatus {
                stamp: Stamp {
                    publish_ns: now,
                    ..Stamp::default()
                },
                watchdog_pid: std::process::id(),
                override_: policy.override_at(now),
                stages: policy.status_at(now),
                ..PipelineStatus::default()
            };
            publish(&status_pub, status);
            last_status_ns = now;
        }
        counters.processed += 1;
        if now.saturating_sub(last_beat_ns) >= own_beat_ns {
            stage.beat(counters);
            last_beat_ns = now;
        }
        // Sleep until a heartbeat comes, a stage's process ends (its pidfd), the policy's next
        // deadline runs out, or the override is due again, whichever is first (the runtime's
        // wait allocates nothing).
        let now = monotonic_now_ns();
        let until = policy
            .next_due_ns(now)
            .unwrap_or(u64::MAX)
            .min(last_override_ns.saturating_add(override_period_ns))
            .min(last_beat_ns.saturating_add(own_beat_ns));
        launcher.exit_fds_into(&mut exit_fds);
        if policy.config_refused().is_some() {
            break;
        }
        let (flow, _) = stage
            .wait_readable(
                &listener_refs,
                &exit_fds,
                Duration::from_nanos(until.saturating_sub(now)),
            )
            .map_err(Fatal::runtime)?;
        if flow == Flow::Stop {
            break;
        }
    }

    // Shut-down: FDCM first, confirmed by device-io where it can be, then the stages in order.
    let now = monotonic_now_ns();
    policy.begin_shutdown(now, &mut events);
    for event in events.drain(..) {
        report(journal, &event);
    }
    publish_override(&policy, now);
    let until = now + FREEDRIVE_CONFIRM_TIMEOUT.as_nanos() as u64;
    let mut state = None;
    let confirmed = loop {
        take_newest(&robot_state_sub, &mut state);
        if state.is_some_and(|s: RobotState| {
            s.stamp.publish_ns > now && RobotMode::from_u32(s.mode) == Some(RobotMode::Freedrive)
        }) {
            break true;
        }
        if monotonic_now_ns() > until || launcher.pid(StageId::DeviceIo).is_none() {
            break false;
        }
        publish_override(&policy, monotonic_now_ns());
        std::thread::sleep(Duration::from_millis(2));
    };
    say!(
        "stopping: robot in FDCM {}",
        if confirmed {
            "(confirmed by device-io)"
        } else {
            "(not confirmed by device-io within 0.5 s)"
        }
    );
    journal.event(&Journalled::Stopping {
        freedrive_confirmed: confirmed,
    });
    let stop_timeout = Duration::from_secs_f64(w.stop_timeout_s);
    for id in [
        StageId::Control,
        StageId::Camera,
        StageId::Detector,
        StageId::Supervisor,
        StageId::DeviceIo,
    ] {
        if launcher.pid(id).is_none() {
            continue;
        }
        policy.on_stopping(id);
        publish_override(&policy, monotonic_now_ns());
        let (how, killed) = launcher.stop(id, stop_timeout);
        summary.killed_at_stop += u32::from(killed);
        let how_text = how.unwrap_or(ExitKind::Unknown).describe();
        if killed {
            say_err!("{id} did not stop within {} s; killed", w.stop_timeout_s);
        }
        say!("stopped {id} ({how_text})");
        journal.event(&Journalled::StageStop {
            subject: id.as_str().to_owned(),
            how: how_text,
            killed,
        });
    }
    journal.event(&Journalled::StageStopped(StageSummary::Watchdog {
        restarts: summary.restarts,
        killed_at_stop: summary.killed_at_stop,
    }));
    drop(heartbeat_services);
    if let Some(id) = policy.config_refused() {
        let log = options.run_dir.join(format!("{id}.log"));
        return Err(Fatal::bad_input(format!(
            "{id} refused its configuration: {} (its log: {})",
            last_error_line(&log),
            log.display()
        )));
    }
    Ok(summary)
}

/// The stage's own words for its refusal: the last `error:` line of its log.
fn last_error_line(log: &std::path::Path) -> String {
    std::fs::read_to_string(log)
        .ok()
        .and_then(|text| {
            text.lines()
                .rev()
                .find(|l| l.contains("error:"))
                .map(str::to_owned)
        })
        .unwrap_or_else(|| "no error line in its log".to_owned())
}
