//! The latency probe's bookkeeping, plain logic without IPC: every frame is followed by its
//! origin sequence number through the stamps the stages put on their outputs —
//! the hand observation (detector), the safety state (supervisor), the robot command (control)
//! and the robot state (device-io) — so each hop's time is the difference of the first
//! publication carrying that origin at consecutive stages, and end to end is the moment the
//! frame's first command left device-io (reported in the next robot state) minus the frame's
//! capture.

use std::collections::BTreeMap;

use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

/// The services the probe follows, in pipeline order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Tap {
    /// `hand`: detector output.
    Hand = 0,
    /// `safety`: supervisor output.
    Safety = 1,
    /// `robot_cmd`: control output.
    Command = 2,
    /// `robot_state`: device-io output (the command has left for the robot).
    State = 3,
}

impl Tap {
    /// Every tap, in order.
    pub const ALL: [Tap; 4] = [Tap::Hand, Tap::Safety, Tap::Command, Tap::State];

    /// The producing stage.
    pub fn stage(self) -> &'static str {
        match self {
            Tap::Hand => "detector",
            Tap::Safety => "supervisor",
            Tap::Command => "control",
            Tap::State => "device-io",
        }
    }

    /// The service leaf name.
    pub fn service(self) -> &'static str {
        match self {
            Tap::Hand => "hand",
            Tap::Safety => "safety",
            Tap::Command => "robot_cmd",
            Tap::State => "robot_state",
        }
    }
}

/// What the probe needs of a message's stamp, ns.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Seen {
    /// The producer's own sequence number.
    pub seq: u64,
    /// The camera frame it derives from (0: none).
    pub origin_seq: u64,
    /// When that frame was captured.
    pub origin_capture_ns: u64,
    /// When the producer received its input.
    pub input_received_ns: u64,
    /// When the input was published.
    pub input_publish_ns: u64,
    /// When this message was published.
    pub publish_ns: u64,
    /// When what the message reports left its stage, if earlier than its publication (0:
    /// at `publish_ns`): device-io sends a command the moment it comes and reports it with
    /// the next robot state (`RobotState::origin_command_sent_ns`).
    pub left_ns: u64,
}

impl Seen {
    /// When the frame's consequence left this stage.
    pub fn out_ns(&self) -> u64 {
        if self.left_ns != 0 && self.left_ns <= self.publish_ns {
            self.left_ns
        } else {
            self.publish_ns
        }
    }
}

fn histogram() -> Histogram<u64> {
    // 1 ns to 100 s at 3 significant digits; these bounds are valid, so `new` cannot fail.
    Histogram::new_with_bounds(1, 100_000_000_000, 3)
        .unwrap_or_else(|_| Histogram::new(3).unwrap_or_else(|_| unreachable!()))
}

/// Latency percentiles of one measure.
#[derive(Debug, Clone)]
pub struct Measure {
    /// Its name.
    pub name: String,
    hist: Histogram<u64>,
}

impl Measure {
    fn new(name: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            hist: histogram(),
        }
    }

    /// Adds a value, ns.
    pub fn record(&mut self, ns: u64) {
        let _ = self.hist.record(ns.max(1));
    }

    /// Values recorded.
    pub fn count(&self) -> u64 {
        self.hist.len()
    }

    /// The `q` quantile, ms.
    pub fn ms(&self, q: f64) -> f64 {
        if self.hist.is_empty() {
            f64::NAN
        } else {
            self.hist.value_at_quantile(q) as f64 / 1e6
        }
    }

    /// The largest value, ms.
    pub fn max_ms(&self) -> f64 {
        if self.hist.is_empty() {
            f64::NAN
        } else {
            self.hist.max() as f64 / 1e6
        }
    }

    /// count, p50, p90, p99, p99.9, max (ms, to the microsecond; `None` when nothing was
    /// measured).
    pub fn report(&self) -> MeasureReport {
        let f = |v: f64| v.is_finite().then(|| (v * 1000.0).round() / 1000.0);
        MeasureReport {
            name: self.name.clone(),
            count: self.count(),
            p50_ms: f(self.ms(0.5)),
            p90_ms: f(self.ms(0.9)),
            p99_ms: f(self.ms(0.99)),
            p999_ms: f(self.ms(0.999)),
            max_ms: f(self.max_ms()),
        }
    }

    /// One table row.
    pub fn row(&self) -> String {
        format!(
            "{:<40} {:>8} {:>8.3} {:>8.3} {:>8.3} {:>8.3} {:>8.3}",
            self.name,
            self.count(),
            self.ms(0.5),
            self.ms(0.9),
            self.ms(0.99),
            self.ms(0.999),
            self.max_ms()
        )
    }
}

/// A table header for [`Measure::row`].
pub fn header() -> String {
    format!(
        "{:<40} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}",
        "measure (ms)", "count", "p50", "p90", "p99", "p99.9", "max"
    )
}

/// Per-service counters.
#[derive(Debug, Clone, Default)]
pub struct Flow {
    /// Messages received.
    pub messages: u64,
    /// Messages the probe missed (the producer's sequence skipped): overwritten in the
    /// probe's queue or never sent.
    pub gaps: u64,
    /// Times the producer's sequence started again (the stage restarted).
    pub restarts: u64,
    last_seq: Option<u64>,
    /// Camera frames the producer skipped (its origin sequence jumped).
    pub origins_skipped: u64,
    last_origin: Option<u64>,
    /// When the newest message arrived, ns.
    pub last_ns: u64,
}

/// Partial record of one origin frame as it goes down the pipeline: first publication per tap.
#[derive(Debug, Clone, Copy, Default)]
struct Trail {
    first_publish_ns: [Option<u64>; 4],
    /// The detector's processing of this frame (received → observation published).
    detection_ns: Option<u64>,
    /// Its command has left device-io: measured; later messages carrying it are repeats.
    done: bool,
    /// The probe missed the message just before this frame's first one at some stage: the
    /// true first publication may be the one missed, so the frame is not measured.
    tainted: bool,
}

/// One measure's figures, ms (`None`: nothing measured): what `latency-probe --json` prints
/// per measure and the benchmarks read back.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MeasureReport {
    /// The measure's name.
    pub name: String,
    /// Values measured.
    pub count: u64,
    /// Median, ms.
    pub p50_ms: Option<f64>,
    /// 90th percentile, ms.
    pub p90_ms: Option<f64>,
    /// 99th percentile, ms.
    pub p99_ms: Option<f64>,
    /// 99.9th percentile, ms.
    pub p999_ms: Option<f64>,
    /// Largest, ms.
    pub max_ms: Option<f64>,
}

/// How far the control period strays from its median, ms.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JitterReport {
    /// At the 99th percentile.
    pub p99: Option<f64>,
    /// At most.
    pub max: Option<f64>,
}

/// One followed service's message counts.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FlowReport {
    /// The service leaf name (`hand`, `safety`, `robot_cmd`, `robot_state`).
    pub service: String,
    /// The producing stage.
    pub stage: String,
    /// Messages received.
    pub messages: u64,
    /// Messages per second over the probe's window.
    pub rate_hz: f64,
    /// Messages the probe missed (the producer's sequence skipped).
    pub gaps: u64,
    /// Times the producer's sequence started again.
    pub restarts: u64,
    /// Camera frames the producer's origin sequence jumped over.
    pub origin_frames_skipped: u64,
}

/// One process's heap allocations over the window, from its heartbeats (`None`: too few
/// heartbeats seen).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct AllocationReport {
    /// The stage (or `watchdog`).
    pub stage: String,
    /// Allocations per second, all of them.
    pub per_s: Option<f64>,
    /// ... less iceoryx2's loans.
    pub own_per_s: Option<f64>,
    /// The stage's own allocations over the window.
    pub own_count: Option<u64>,
    /// The window's first heartbeat, ns.
    pub from_ns: Option<u64>,
    /// The window's last heartbeat, ns.
    pub to_ns: Option<u64>,
}

/// What `latency-probe --json` prints: the one definition the benchmarks and tests read.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ProbeReport {
    /// The pipeline's instance name.
    #[serde(default)]
    pub instance: String,
    /// Seconds between the first and the last message seen.
    pub elapsed_s: f64,
    /// Frame captured → its command left device-io.
    pub end_to_end: MeasureReport,
    /// Per frame, end to end minus that frame's detection.
    pub overhead: MeasureReport,
    /// The four hops, in pipeline order (see [`Probe::hops`]).
    pub hops: Vec<MeasureReport>,
    /// Frame published → taken by the detector.
    pub frame_transport: MeasureReport,
    /// Each stage's own processing, in pipeline order (detector first).
    pub processing: Vec<MeasureReport>,
    /// Intervals between control commands.
    pub control_period: MeasureReport,
    /// The control period's jitter.
    pub control_jitter_ms: JitterReport,
    /// Frames not measured (the probe missed a sample where they first appeared).
    pub frames_tainted: u64,
    /// Per followed service, in pipeline order.
    pub services: Vec<FlowReport>,
    /// Per process.
    #[serde(default)]
    pub allocations_per_s: Vec<AllocationReport>,
}

impl ProbeReport {
    /// The counts of the service with this leaf name.
    pub fn service(&self, name: &str) -> Option<&FlowReport> {
        self.services.iter().find(|s| s.service == name)
    }
}

/// Everything the probe measures.
#[derive(Debug)]
pub struct Probe {
    /// capture → detector out, detector → supervisor out, supervisor → control out,
    /// control → device-io out.
    pub hops: [Measure; 4],
    /// Capture → the robot state that carried the frame's command (the command left device-io).
    pub end_to_end: Measure,
    /// Per frame, end to end minus that frame's detection: what the pipeline adds to the
    /// detector's own work (transport, waiting, the other stages).
    pub overhead: Measure,
    /// The camera → detector transport alone (frame published → detector received).
    pub frame_transport: Measure,
    /// Each stage's own processing: publish − input received.
    pub processing: [Measure; 4],
    /// Intervals between control commands minus their median... recorded raw here.
    pub control_period: Measure,
    /// Per tap.
    pub flows: [Flow; 4],
    /// Frames not measured because the probe missed a sample where the frame first appeared.
    pub frames_tainted: u64,
    /// Trails by the frame's capture time (unique and increasing, across camera restarts).
    trails: BTreeMap<u64, Trail>,
    last_command_ns: Option<u64>,
    /// The robot state the last command answered (its publication).
    last_command_input_ns: Option<u64>,
    first_ns: Option<u64>,
    last_ns: u64,
}

impl Default for Probe {
    fn default() -> Self {
        Self::new()
    }
}

/// Origins kept waiting for later stages (older ones are dropped: the frame's command was
/// never sent, e.g. during FDCM).
const MAX_TRAILS: usize = 4096;

impl Probe {
    /// An empty probe.
    pub fn new() -> Self {
        Self {
            hops: [
                Measure::new("hop frame published -> detector out"),
                Measure::new("hop detector -> supervisor out"),
                Measure::new("hop supervisor -> control out"),
                Measure::new("hop control -> device-io out"),
            ],
            end_to_end: Measure::new("end to end: frame published -> command left device-io"),
            overhead: Measure::new("pipeline overhead: end to end - detection, per frame"),
            frame_transport: Measure::new("transport camera -> detector"),
            processing: [
                Measure::new("processing detector"),
                Measure::new("processing supervisor"),
                Measure::new("processing control"),
                Measure::new("processing device-io"),
            ],
            control_period: Measure::new("control period"),
            flows: Default::default(),
            frames_tainted: 0,
            trails: BTreeMap::new(),
            last_command_ns: None,
            last_command_input_ns: None,
            first_ns: None,
            last_ns: 0,
        }
    }

    /// A message from `tap` arrived at `now_ns`.
    pub fn on_message(&mut self, tap: Tap, m: Seen, now_ns: u64) {
        self.first_ns.get_or_insert(now_ns);
        self.last_ns = now_ns;
        let flow = &mut self.flows[tap as usize];
        flow.messages += 1;
        flow.last_ns = now_ns;
        // Whether the message just before this one (from the same producer) was seen too.
        let contiguous = match flow.last_seq {
            Some(last) if m.seq <= last => {
                flow.restarts += 1;
                false
            }
            Some(last) => {
                flow.gaps += m.seq - last - 1;
                m.seq == last + 1
            }
            None => false,
        };
        flow.last_seq = Some(m.seq);
        let previous_origin = flow.last_origin;
        if m.origin_seq != 0 {
            if let Some(last) = previous_origin
                && tap == Tap::Hand
                && m.origin_seq > last.saturating_add(1)
            {
                flow.origins_skipped += m.origin_seq - last - 1;
            }
            flow.last_origin = Some(m.origin_seq);
        }
        if m.input_received_ns >= m.input_publish_ns
            && m.input_publish_ns > 0
            && m.publish_ns >= m.input_received_ns
        {
            self.processing[tap as usize].record(m.publish_ns - m.input_received_ns);
            if tap == Tap::Hand {
                self.frame_transport
                    .record(m.input_received_ns - m.input_publish_ns);
            }
        }
        if tap == Tap::Command {
            // The loop's period: between commands answering successive robot states, seen back
            // to back from one process. A command on a new safety verdict answers the same
            // robot state as the one before it, and is not a tick of the loop.
            let answers_new_state = self.last_command_input_ns != Some(m.input_publish_ns);
            if answers_new_state {
                if let (true, Some(last)) = (contiguous, self.last_command_ns)
                    && m.publish_ns > last
                {
                    self.control_period.record(m.publish_ns - last);
                }
                self.last_command_ns = Some(m.publish_ns);
            } else if !contiguous {
                self.last_command_ns = None;
            }
            self.last_command_input_ns = Some(m.input_publish_ns);
        }
        if m.origin_seq == 0 || m.origin_capture_ns == 0 {
            return;
        }
        let trail = self.trails.entry(m.origin_capture_ns).or_insert(Trail {
            first_publish_ns: [None; 4],
            detection_ns: None,
            done: false,
            tainted: false,
        });
        if trail.done || trail.first_publish_ns[tap as usize].is_some() {
            return;
        }
        // The first message of this frame seen here is its first publication only if the
        // probe saw the one before it and that one carried another frame (the detector
        // publishes exactly one observation per frame: its first is always its only one).
        if tap != Tap::Hand && (!contiguous || previous_origin == Some(m.origin_seq)) {
            trail.tainted = true;
        }
        trail.first_publish_ns[tap as usize] = Some(m.out_ns());
        if tap == Tap::Hand && m.input_received_ns > 0 && m.publish_ns >= m.input_received_ns {
            trail.detection_ns = Some(m.publish_ns - m.input_received_ns);
        }
        let t = *trail;
        if tap == Tap::State {
            if let Some(trail) = self.trails.get_mut(&m.origin_capture_ns) {
                trail.done = true;
            }
            if t.tainted {
                self.frames_tainted += 1;
            } else {
                // Each hop from the previous stage's first publication; a stage that published
                // nothing for it (lost sample) leaves its hops out.
                let mut previous = Some(m.origin_capture_ns);
                for (i, at) in t.first_publish_ns.iter().enumerate() {
                    if let (Some(p), Some(a)) = (previous, at)
                        && *a >= p
                    {
                        self.hops[i].record(a - p);
                    }
                    previous = *at;
                }
                if m.out_ns() >= m.origin_capture_ns {
                    let end_to_end = m.out_ns() - m.origin_capture_ns;
                    self.end_to_end.record(end_to_end);
                    if let Some(detection) = t.detection_ns.filter(|d| *d <= end_to_end) {
                        self.overhead.record(end_to_end - detection);
                    }
                }
            }
        }
        // The oldest frames go first.
        while self.trails.len() > MAX_TRAILS {
            self.trails.pop_first();
        }
    }

    /// Seconds between the first and the newest message.
    pub fn elapsed_s(&self) -> f64 {
        self.first_ns
            .map_or(0.0, |f| (self.last_ns.saturating_sub(f)) as f64 / 1e9)
    }

    /// Messages per second of `tap`.
    pub fn rate_hz(&self, tap: Tap) -> f64 {
        let e = self.elapsed_s();
        if e > 0.0 {
            self.flows[tap as usize].messages as f64 / e
        } else {
            0.0
        }
    }

    /// The control period's jitter: how far intervals stray from their median, ms (p99, max).
    pub fn control_jitter_ms(&self) -> (f64, f64) {
        let median = self.control_period.ms(0.5);
        (
            self.control_period.ms(0.99) - median,
            self.control_period.max_ms() - median,
        )
    }

    /// Every figure as one report (`instance` and `allocations_per_s` are filled in by the
    /// caller, which watches the heartbeats).
    pub fn report(&self) -> ProbeReport {
        let (jitter_p99, jitter_max) = self.control_jitter_ms();
        let finite = |v: f64| v.is_finite().then_some(v);
        let services = Tap::ALL
            .iter()
            .map(|t| {
                let f = &self.flows[*t as usize];
                FlowReport {
                    service: t.service().to_owned(),
                    stage: t.stage().to_owned(),
                    messages: f.messages,
                    rate_hz: (self.rate_hz(*t) * 10.0).round() / 10.0,
                    gaps: f.gaps,
                    restarts: f.restarts,
                    origin_frames_skipped: f.origins_skipped,
                }
            })
            .collect();
        ProbeReport {
            instance: String::new(),
            elapsed_s: self.elapsed_s(),
            end_to_end: self.end_to_end.report(),
            overhead: self.overhead.report(),
            hops: self.hops.iter().map(Measure::report).collect(),
            frame_transport: self.frame_transport.report(),
            processing: self.processing.iter().map(Measure::report).collect(),
            control_period: self.control_period.report(),
            control_jitter_ms: JitterReport {
                p99: finite(jitter_p99),
                max: finite(jitter_max),
            },
            frames_tainted: self.frames_tainted,
            services,
            allocations_per_s: Vec::new(),
        }
    }

    /// The figures as a table.
    pub fn table(&self) -> String {
        let mut out = format!(
            "{}\n{}\n{}\n",
            header(),
            self.end_to_end.row(),
            self.overhead.row()
        );
        for m in self
            .hops
            .iter()
            .chain([&self.frame_transport])
            .chain(self.processing.iter())
            .chain([&self.control_period])
        {
            out.push_str(&m.row());
            out.push('\n');
        }
        let (j99, jmax) = self.control_jitter_ms();
        out.push_str(&format!(
            "control period jitter (vs median): p99 {j99:.3} ms, max {jmax:.3} ms\n"
        ));
        out.push_str(&format!(
            "frames not measured (the probe missed a sample where they first appeared): {}\n",
            self.frames_tainted
        ));
        out.push_str(&format!(
            "{:<12} {:>10} {:>9} {:>7} {:>9} {:>15}\n",
            "service", "messages", "rate Hz", "gaps", "restarts", "frames skipped"
        ));
        for t in Tap::ALL {
            let f = &self.flows[t as usize];
            out.push_str(&format!(
                "{:<12} {:>10} {:>9.1} {:>7} {:>9} {:>15}\n",
                t.service(),
                f.messages,
                self.rate_hz(t),
                f.gaps,
                f.restarts,
                f.origins_skipped
            ));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_report_reads_back_as_it_was_written() {
        let mut probe = Probe::new();
        probe.end_to_end.record(12 * 1_000_000);
        let report = probe.report();
        assert!(
            report
                .end_to_end
                .p50_ms
                .is_some_and(|ms| (ms - 12.0).abs() < 0.01),
            "{:?}",
            report.end_to_end
        );
        assert_eq!(
            report.overhead.p50_ms, None,
            "nothing measured is None, written as null"
        );
        let text = serde_json::to_string(&report).expect("serialises");
        assert!(text.contains("\"p50_ms\":null"), "{text}");
        assert_eq!(
            serde_json::from_str::<ProbeReport>(&text).expect("reads back"),
            report
        );
        assert_eq!(
            report.service("hand").map(|h| h.stage.as_str()),
            Some("detector")
        );
    }

    const MS: u64 = 1_000_000;

    fn seen(
        seq: u64,
        origin: u64,
        capture: u64,
        input_pub: u64,
        received: u64,
        publish: u64,
    ) -> Seen {
        Seen {
            seq,
            origin_seq: origin,
            origin_capture_ns: capture,
            input_publish_ns: input_pub,
            input_received_ns: received,
            publish_ns: publish,
            left_ns: 0,
        }
    }

    /// A probe that has seen frame 4 at every stage (each producer's previous message, so
    /// frame 5's first appearances are known to be first), then frame 5 captured at 100 ms,
    /// detected by 108 ms (7 ms detection).
    fn probe_with_frame_5_detected() -> Probe {
        let mut p = Probe::new();
        for tap in Tap::ALL {
            p.on_message(tap, seen(1, 4, 60 * MS, 60 * MS, 61 * MS, 70 * MS), 70 * MS);
        }
        p.on_message(
            Tap::Hand,
            seen(2, 5, 100 * MS, 100 * MS, 101 * MS, 108 * MS),
            108 * MS,
        );
        p
    }

    #[test]
    fn a_command_sent_between_cycles_counts_from_when_it_left() {
        let mut p = probe_with_frame_5_detected();
        p.on_message(
            Tap::Safety,
            seen(2, 5, 100 * MS, 108 * MS, 108 * MS, 109 * MS),
            109 * MS,
        );
        p.on_message(
            Tap::Command,
            seen(2, 5, 100 * MS, 70 * MS, 109 * MS, 110 * MS),
            110 * MS,
        );
        // Sent at 110.5 ms, reported with the controller's next state at 112 ms.
        let state = Seen {
            left_ns: 110 * MS + MS / 2,
            ..seen(2, 5, 100 * MS, 110 * MS, 112 * MS, 112 * MS)
        };
        p.on_message(Tap::State, state, 112 * MS);
        assert!(
            (p.end_to_end.ms(0.5) - 10.5).abs() < 0.01,
            "{}",
            p.end_to_end.ms(0.5)
        );
        assert!(
            (p.hops[3].ms(0.5) - 0.5).abs() < 0.01,
            "{}",
            p.hops[3].ms(0.5)
        );
        assert!((p.overhead.ms(0.5) - 3.5).abs() < 0.01);
    }

    #[test]
    fn the_control_period_counts_only_commands_on_new_robot_states() {
        let mut p = Probe::new();
        // Robot states published at 0, 2, 4 ms; a command on a new verdict at 3 ms answers
        // the state of 2 ms again.
        for (seq, input, publish) in [(1, 0, 1), (2, 2, 3), (3, 2, 3 + 1), (4, 4, 5)] {
            p.on_message(
                Tap::Command,
                seen(seq, 0, 0, input * MS, publish * MS, publish * MS),
                publish * MS,
            );
        }
        assert_eq!(p.control_period.count(), 2);
        assert!((p.control_period.ms(0.5) - 2.0).abs() < 0.01);
    }

    #[test]
    fn a_frame_is_followed_hop_by_hop_by_its_origin() {
        // Frame 5 captured at 100 ms: detected by 108, judged by 109, commanded at 111, sent at 112.
        let mut p = probe_with_frame_5_detected();
        p.on_message(
            Tap::Safety,
            seen(2, 5, 100 * MS, 108 * MS, 108 * MS + MS / 2, 109 * MS),
            109 * MS,
        );
        // A second verdict on the same frame does not count again.
        p.on_message(
            Tap::Safety,
            seen(3, 5, 100 * MS, 108 * MS, 110 * MS, 110 * MS),
            110 * MS,
        );
        p.on_message(
            Tap::Command,
            seen(2, 5, 100 * MS, 110 * MS, 110 * MS, 111 * MS),
            111 * MS,
        );
        p.on_message(
            Tap::State,
            seen(2, 5, 100 * MS, 111 * MS, 112 * MS, 112 * MS),
            112 * MS,
        );
        // Every later command and state still carries frame 5 until the next frame: repeats.
        p.on_message(
            Tap::Command,
            seen(3, 5, 100 * MS, 112 * MS, 112 * MS, 113 * MS),
            113 * MS,
        );
        p.on_message(
            Tap::State,
            seen(3, 5, 100 * MS, 113 * MS, 114 * MS, 114 * MS),
            114 * MS,
        );
        assert_eq!(p.end_to_end.count(), 1);
        assert!((p.end_to_end.ms(0.5) - 12.0).abs() < 0.02);
        // 12 ms end to end, of which 7 ms detection.
        assert!(
            (p.overhead.ms(0.5) - 5.0).abs() < 0.01,
            "{}",
            p.overhead.ms(0.5)
        );
        assert!(p.hops.iter().all(|h| h.count() == 1));
        // Frame 6's first robot state was missed by the probe (seq 5 seen after 3): not measured.
        p.on_message(
            Tap::Hand,
            seen(3, 6, 133 * MS, 133 * MS, 134 * MS, 141 * MS),
            141 * MS,
        );
        p.on_message(
            Tap::Safety,
            seen(4, 6, 133 * MS, 141 * MS, 141 * MS, 142 * MS),
            142 * MS,
        );
        p.on_message(
            Tap::Command,
            seen(4, 6, 133 * MS, 142 * MS, 142 * MS, 143 * MS),
            143 * MS,
        );
        p.on_message(
            Tap::State,
            seen(5, 6, 133 * MS, 145 * MS, 146 * MS, 146 * MS),
            146 * MS,
        );
        // Frame 4 too: the probe had seen nothing before it at the later stages.
        assert_eq!((p.end_to_end.count(), p.frames_tainted), (1, 2));
        let hops: Vec<f64> = p.hops.iter().map(|h| h.ms(0.5)).collect();
        for (got, want) in hops.iter().zip([8.0, 1.0, 2.0, 1.0]) {
            assert!((got - want).abs() < 0.01, "{hops:?}");
        }
        assert!((p.frame_transport.ms(0.5) - 1.0).abs() < 0.01);
        assert!((p.processing[0].ms(0.5) - 7.0).abs() < 0.01);
        assert_eq!(p.flows[Tap::Safety as usize].messages, 4);
    }

    #[test]
    fn gaps_restarts_and_skipped_frames_are_counted() {
        let mut p = Probe::new();
        for (seq, origin) in [(1, 1), (2, 2), (5, 6), (6, 7), (1, 1)] {
            p.on_message(Tap::Hand, seen(seq, origin, 0, 0, 0, 0), 0);
        }
        let f = &p.flows[Tap::Hand as usize];
        assert_eq!((f.gaps, f.restarts, f.origins_skipped), (2, 1, 3));
    }

    #[test]
    fn the_control_period_is_measured_between_commands() {
        let mut p = Probe::new();
        for (i, t) in [0u64, 2, 4, 7, 9].iter().enumerate() {
            p.on_message(
                Tap::Command,
                seen(i as u64 + 1, 0, 0, t * MS, t * MS, t * MS),
                t * MS,
            );
        }
        assert_eq!(p.control_period.count(), 4);
        // A missed command (seq 7 after 5) gives no period.
        p.on_message(
            Tap::Command,
            seen(7, 0, 0, 13 * MS, 13 * MS, 13 * MS),
            13 * MS,
        );
        assert_eq!(p.control_period.count(), 4);
        let (_, jitter_max) = p.control_jitter_ms();
        assert!((jitter_max - 1.0).abs() < 0.01, "{jitter_max}");
    }
}
