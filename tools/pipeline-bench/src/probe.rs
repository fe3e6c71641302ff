//! The figures pipeline-bench takes from `latency-probe --json` (the object built by
//! `Probe::json` in `tools/latency-probe/src/lib.rs`): end to end, the camera → detector
//! transport, detection (the detector's processing), each hop, and per service the message
//! rate, the probe's own gaps and the camera frames the detector skipped. "Pipeline overhead"
//! is the probe's per-frame end to end minus that frame's detection; the difference of the
//! two histograms' percentiles is kept beside it.

use serde::Serialize;
use serde_json::Value;

/// One measure's percentiles, ms.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Percentiles {
    /// The probe's name of it.
    pub name: String,
    /// Values.
    pub count: u64,
    /// Median.
    pub p50_ms: Option<f64>,
    /// 90th.
    pub p90_ms: Option<f64>,
    /// 99th.
    pub p99_ms: Option<f64>,
    /// 99.9th.
    pub p999_ms: Option<f64>,
    /// Largest.
    pub max_ms: Option<f64>,
}

impl Percentiles {
    fn from(v: Option<&Value>) -> Self {
        let Some(v) = v else { return Self::default() };
        let f = |k: &str| v.get(k).and_then(Value::as_f64);
        Self {
            name: v.get("name").and_then(Value::as_str).unwrap_or("").to_owned(),
            count: v.get("count").and_then(Value::as_u64).unwrap_or(0),
            p50_ms: f("p50_ms"),
            p90_ms: f("p90_ms"),
            p99_ms: f("p99_ms"),
            p999_ms: f("p999_ms"),
            max_ms: f("max_ms"),
        }
    }
}

/// The figures of one probe run.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ProbeFigures {
    /// Seconds between the probe's first and last message.
    pub elapsed_s: f64,
    /// Frame published → the command it led to left device-io.
    pub end_to_end: Percentiles,
    /// Frame published → taken by the detector.
    pub transport_camera_detector: Percentiles,
    /// The detector's processing of a frame (received → observation published).
    pub detection: Percentiles,
    /// Frame published → detector out (transport + waiting + detection).
    pub hop_frame_detector: Percentiles,
    /// Detector out → supervisor out.
    pub hop_detector_supervisor: Percentiles,
    /// Supervisor out → control out.
    pub hop_supervisor_control: Percentiles,
    /// Control out → device-io out.
    pub hop_control_device_io: Percentiles,
    /// Control's command period.
    pub control_period: Percentiles,
    /// Per frame: end to end minus that frame's detection.
    pub overhead: Percentiles,
    /// End-to-end p50 minus detection p50, ms (difference of medians).
    pub overhead_p50_diff_ms: Option<f64>,
    /// End-to-end p99 minus detection p99, ms (difference of p99s).
    pub overhead_p99_diff_ms: Option<f64>,
    /// Observations the detector published per second.
    pub hand_rate_hz: Option<f64>,
    /// Observations the probe received.
    pub hand_messages: u64,
    /// Observations the probe missed (the detector's sequence skipped).
    pub hand_probe_gaps: u64,
    /// The probe's `origin_frames_skipped` on `hand`: jumps of the frame number between the
    /// observations it received (includes frames whose observation the probe missed).
    pub origin_frames_skipped: u64,
    /// Frames the detector itself skipped: `origin_frames_skipped` − `hand_probe_gaps`.
    pub detector_frames_skipped: u64,
    /// Frames the camera produced per second in the window, from the span of frame numbers
    /// the detector's observations carried: (observations + skipped) / elapsed.
    pub camera_rate_hz: Option<f64>,
    /// Restarts the probe saw per service.
    pub service_restarts: u64,
    /// Frames left out because the probe may have missed their first publication.
    pub frames_tainted: u64,
}

fn sub(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    Some(((a? - b?) * 1000.0).round() / 1000.0)
}

/// Reads the probe's JSON object.
pub fn figures(v: &Value) -> ProbeFigures {
    let hop = |i: usize| Percentiles::from(v.get("hops").and_then(|h| h.get(i)));
    let end_to_end = Percentiles::from(v.get("end_to_end"));
    let detection = Percentiles::from(v.get("processing").and_then(|p| p.get(0)));
    let services = v.get("services").and_then(Value::as_array).cloned().unwrap_or_default();
    let hand = services.iter().find(|s| s.get("service").and_then(Value::as_str) == Some("hand"));
    let u = |s: Option<&Value>, k: &str| s.and_then(|s| s.get(k)).and_then(Value::as_u64).unwrap_or(0);
    let elapsed_s = v.get("elapsed_s").and_then(Value::as_f64).unwrap_or(0.0);
    let hand_messages = u(hand, "messages");
    let hand_probe_gaps = u(hand, "gaps");
    let origin_frames_skipped = u(hand, "origin_frames_skipped");
    ProbeFigures {
        elapsed_s,
        overhead_p50_diff_ms: sub(end_to_end.p50_ms, detection.p50_ms),
        overhead_p99_diff_ms: sub(end_to_end.p99_ms, detection.p99_ms),
        end_to_end,
        overhead: Percentiles::from(v.get("overhead")),
        transport_camera_detector: Percentiles::from(v.get("frame_transport")),
        detection,
        hop_frame_detector: hop(0),
        hop_detector_supervisor: hop(1),
        hop_supervisor_control: hop(2),
        hop_control_device_io: hop(3),
        control_period: Percentiles::from(v.get("control_period")),
        hand_rate_hz: hand.and_then(|h| h.get("rate_hz")).and_then(Value::as_f64),
        hand_messages,
        hand_probe_gaps,
        origin_frames_skipped,
        detector_frames_skipped: origin_frames_skipped.saturating_sub(hand_probe_gaps),
        camera_rate_hz: (elapsed_s > 0.0 && hand_messages > 0).then(|| (((hand_messages + origin_frames_skipped) as f64 / elapsed_s) * 10.0).round() / 10.0),
        service_restarts: services.iter().map(|s| u(Some(s), "restarts")).sum(),
        frames_tainted: v.get("frames_tainted").and_then(Value::as_u64).unwrap_or(0),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_probe_json_is_read() {
        let m = |n: &str, p50: f64, p99: f64| serde_json::json!({"name": n, "count": 600, "p50_ms": p50, "p90_ms": p50, "p99_ms": p99, "p999_ms": p99, "max_ms": p99});
        let v = serde_json::json!({
            "elapsed_s": 20.0,
            "end_to_end": m("e2e", 12.8, 18.9),
            "hops": [m("h0", 9.7, 15.6), m("h1", 0.1, 0.44), m("h2", 1.07, 2.09), m("h3", 1.93, 2.32)],
            "frame_transport": m("t", 0.15, 0.88),
            "processing": [m("det", 9.54, 14.7), m("sup", 0.002, 0.03)],
            "control_period": m("cp", 2.0, 5.5),
            "frames_tainted": 16,
            "services": [{"service": "hand", "stage": "detector", "messages": 598, "rate_hz": 29.9, "gaps": 2, "restarts": 0, "origin_frames_skipped": 3}],
        });
        let f = figures(&v);
        assert_eq!(f.overhead_p50_diff_ms, Some(3.26));
        assert_eq!(f.overhead_p99_diff_ms, Some(4.2));
        assert_eq!(f.hop_supervisor_control.p50_ms, Some(1.07));
        assert_eq!(f.detector_frames_skipped, 1);
        assert_eq!(f.camera_rate_hz, Some(30.1));
        assert_eq!(f.frames_tainted, 16);
        // A probe that saw nothing leaves the figures empty instead of failing.
        assert_eq!(figures(&serde_json::json!({})).end_to_end.p50_ms, None);
    }
}
