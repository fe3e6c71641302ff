//! The supervisor's loop: woken by every hand observation and every robot state (or its
//! heartbeat interval), it judges the newest of each with the mode machine, publishes the
//! safety state, and commands the wearable: motors per mode, servos from the orientation
//! controller.

use std::time::Duration;

use glide_config::WorkcellConfig;
use glide_runtime::journal::{Event, Journal, StageSummary, StartDetails};
use glide_runtime::stage::{publish, take_newest};
use glide_runtime::{Fatal, Flow, HealthCounters, Stage};
use ipc_types::{
    HandObservation, Override, RobotState, SafetyState, StageId, Stamp, WearableCommand,
    WearableState, fdcm_reason, monotonic_now_ns,
};

use glide_supervisor::{Inputs, ModeMachine, ServoController, Verdict, measured_servo_angles};

/// What a finished run did.
#[derive(Debug, Clone, Copy, Default)]
pub struct SupervisorSummary {
    /// Safety states published.
    pub verdicts: u64,
    /// FDCM episodes begun.
    pub fdcm_entries: u64,
    /// Seconds spent in modes 1–4.
    pub mode_time_s: [f64; 4],
    /// Smallest `d_RO` seen, metres (infinite when never known).
    pub min_d_ro_m: f64,
    /// Lost frames bridged by the observation before them.
    pub lost_frames_bridged: u64,
    /// Time-weighted sum of `d_RO` and the time it was known, for the mean.
    d_ro_integral: f64,
    d_ro_time_s: f64,
}

impl SupervisorSummary {
    /// Time-weighted mean `d_RO`, metres.
    pub fn mean_d_ro_m(&self) -> Option<f64> {
        (self.d_ro_time_s > 0.0).then(|| self.d_ro_integral / self.d_ro_time_s)
    }

    fn account(&mut self, verdict: &Verdict, dt_s: f64) {
        self.mode_time_s[(verdict.mode as usize).saturating_sub(1).min(3)] += dt_s;
        if let Some(d) = verdict.d_ro_m {
            self.min_d_ro_m = self.min_d_ro_m.min(d);
            self.d_ro_integral += d * dt_s;
            self.d_ro_time_s += dt_s;
        }
    }
}

/// The mode machine and the servo controller of this config (what the stage builds before it
/// starts, and what `--check-config` checks). The config validated both sections when it was
/// loaded; the constructors check again.
pub fn machines(config: &WorkcellConfig) -> Result<(ModeMachine, ServoController), Fatal> {
    let path = config.source_path.display();
    let machine = ModeMachine::new(
        config.safety,
        config.monitor_model(),
        config.markers.hand.hand_offset_marker_m,
    )
    .map_err(|e| Fatal::bad_input(format!("config file {path}: {e}")))?;
    let servos = ServoController::new(config.orientation)
        .map_err(|e| Fatal::bad_input(format!("config file {path}: {e}")))?;
    Ok((machine, servos))
}

/// Runs the supervisor until SIGINT/SIGTERM.
pub fn run(config: &WorkcellConfig, journal: &mut Journal) -> Result<SupervisorSummary, Fatal> {
    let (mut machine, mut servos) = machines(config)?;

    let mut stage = Stage::start(
        StageId::Supervisor,
        &config.instance,
        config.stages.supervisor.timing(),
    )?;
    let names = stage.names().clone();
    let hand_sub = stage.subscriber::<HandObservation>(&names.hand())?;
    let robot_sub = stage.subscriber::<RobotState>(&names.robot_state())?;
    let override_sub = stage.subscriber::<Override>(&names.override_())?;
    let wearable_sub = stage.subscriber::<WearableState>(&names.wearable_state())?;
    let safety_pub = stage.publisher::<SafetyState>(&names.safety())?;
    let safety_wakeup = stage.wakeup_notifier(&names.safety())?;
    let wearable_pub = stage.publisher::<WearableCommand>(&names.wearable_cmd())?;
    let hand_listener = stage.wakeup_listener(&names.hand())?;
    let robot_listener = stage.wakeup_listener(&names.robot_state())?;

    let beat_period = Duration::from_secs_f64(config.stages.supervisor.heartbeat_period_s);
    glide_runtime::say!(
        "glide-supervisor: {} + {} -> {}, {} (d_ACT {} m, d_AT {} m, d_DCT {} m)",
        names.hand(),
        names.robot_state(),
        names.safety(),
        names.wearable_cmd(),
        config.safety.d_act_m,
        config.safety.d_at_m,
        config.safety.d_dct_m
    );
    journal.event(&Event::StageStarted(StartDetails::Plain {}));

    let (mut hand, mut robot, mut override_, mut wearable) = (None, None, None, None);
    let mut servo_measured = [glide_supervisor::SERVO_CENTRE_RAD; 2];
    let mut summary = SupervisorSummary {
        min_d_ro_m: f64::INFINITY,
        ..SupervisorSummary::default()
    };
    let mut last_verdict_ns = 0u64;
    let mut counters = HealthCounters::default();
    let mut last: Option<Verdict> = None;
    let mut seq = 0u64;
    let mut last_beat_ns = 0u64;
    let mut last_notified: Option<(u64, u8, u32)> = None;
    let beat_ns = (config.stages.supervisor.heartbeat_period_s * 1e9) as u64;
    loop {
        if stage.wait_for_events(&[&hand_listener, &robot_listener], beat_period)? == Flow::Stop {
            break;
        }
        let new_hand = take_newest(&hand_sub, &mut hand);
        take_newest(&robot_sub, &mut robot);
        take_newest(&override_sub, &mut override_);
        take_newest(&wearable_sub, &mut wearable);

        let now = monotonic_now_ns();
        stage.injected_delay();
        let verdict = machine.update(&Inputs {
            now_ns: now,
            hand: hand.as_ref(),
            robot: robot.as_ref(),
            wearable: wearable.as_ref(),
            override_active: override_.is_some_and(|o: Override| o.force_fdcm != 0),
        });
        record_changes(journal, last.as_ref(), &verdict, &mut summary);
        if let Some(prev) = last.as_ref() {
            summary.account(prev, now.saturating_sub(last_verdict_ns) as f64 * 1e-9);
        }
        last = Some(verdict);
        last_verdict_ns = now;

        seq += 1;
        let origin = hand.map(|h: HandObservation| h.stamp).unwrap_or_default();
        let stamp = Stamp {
            seq,
            origin_seq: origin.origin_seq,
            origin_capture_ns: origin.origin_capture_ns,
            input_publish_ns: origin.publish_ns,
            input_received_ns: now,
            publish_ns: monotonic_now_ns(),
        };
        let state = verdict.safety_state(stamp);
        publish(&safety_pub, state);
        // Wake control only for a new verdict (a new frame judged, FDCM raised or lifted, its
        // reasons changed); the states published on every robot state only refresh d_RO,
        // which control reads on its own 500 Hz cycle.
        let verdict_key = (state.stamp.origin_seq, state.fdcm, state.fdcm_reason);
        if last_notified != Some(verdict_key) {
            let _ = safety_wakeup.notify();
            last_notified = Some(verdict_key);
        }

        // The servos follow the marker's measured inclination only when a new, usable
        // observation came in; otherwise they hold.
        let usable = hand.filter(|h| new_hand && h.is_usable() && verdict.hand_in_base_m.is_some());
        // Hold where the servos were last measured (see `measured_servo_angles`).
        if let Some(angles) = wearable
            .and_then(|w: WearableState| measured_servo_angles(w.link_up, w.servo_angle_rad))
        {
            servo_measured = angles;
        }
        // The inclination is the frame's: corrected from where the servos were when it was
        // captured (a webcam's frame is 60-90 ms old by now; see glide_supervisor::orientation).
        let servo_then = usable
            .and_then(|h| machine.servo_angles_at(h.stamp.origin_capture_ns))
            .unwrap_or(servo_measured);
        let servo_cmd = servos.update(
            usable.map(|h| h.inclination_x_rad),
            usable.map(|h| h.inclination_y_rad),
            servo_then,
        );
        let command = WearableCommand {
            stamp,
            servo_angle_rad: servo_cmd,
            motor_on: verdict.motors_on.map(u8::from),
            mode: verdict.mode as u8,
            fdcm: u8::from(verdict.fdcm),
            ..WearableCommand::default()
        };
        publish(&wearable_pub, command);

        summary.verdicts += 1;
        counters.processed += 1;
        counters.succeeded += u64::from(!verdict.fdcm);
        if now.saturating_sub(last_beat_ns) >= beat_ns / 2 {
            stage.beat(counters);
            last_beat_ns = now;
        }
    }
    journal.event(&Event::StageStopped(StageSummary::Supervisor {
        messages: summary.verdicts,
        fdcm_entries: summary.fdcm_entries,
        mode_time_s: summary.mode_time_s,
        min_d_ro_m: Some(summary.min_d_ro_m).filter(|d| d.is_finite()),
        mean_d_ro_m: summary.mean_d_ro_m(),
        lost_frames_bridged: summary.lost_frames_bridged,
    }));
    Ok(summary)
}

/// Journals mode changes (with `d_RO`) and FDCM entry and exit (with why).
fn record_changes(
    journal: &mut Journal,
    last: Option<&Verdict>,
    now: &Verdict,
    summary: &mut SupervisorSummary,
) {
    let d_ro_m = now.d_ro_m;
    if now.marker_bridged && !last.is_some_and(|l| l.marker_bridged) {
        summary.lost_frames_bridged += 1;
    }
    if last.is_none_or(|l| l.mode != now.mode) {
        journal.event(&Event::Mode {
            mode: now.mode as u8,
            d_ro_m,
        });
    }
    let was_fdcm = last.is_some_and(|l| l.fdcm);
    if now.fdcm && !was_fdcm {
        summary.fdcm_entries += 1;
        let threshold_m = now.assessment.map(|a| a.fdcm_threshold_m);
        let arm_link = now
            .assessment
            .map(|a| a.separation.arm_link.as_str().to_owned());
        journal.event(&Event::FdcmEntered {
            reason: now.fdcm_reason,
            d_ro_m,
            threshold_m,
            arm_link,
        });
    } else if !now.fdcm && was_fdcm {
        journal.event(&Event::FdcmLeft { d_ro_m });
    } else if now.fdcm && last.is_some_and(|l| l.fdcm_reason != now.fdcm_reason) {
        journal.event(&Event::FdcmReason {
            reason: now.fdcm_reason,
        });
    }
    // Why the pipeline counts as late: the latency that broke the bound.
    let late = |v: &Verdict| v.fdcm_reason & fdcm_reason::PIPELINE_LATE != 0;
    if late(now) && !last.is_some_and(late) {
        journal.event(&Event::PipelineLate {
            latency_s: now.assessment.and_then(|a| a.latest_latency_s),
        });
    }
}
