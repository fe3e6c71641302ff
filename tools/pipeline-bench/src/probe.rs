//! The figures pipeline-bench takes from `latency-probe --json` (read back as the probe's
//! own [`ProbeReport`]): end to end, the camera → detector
//! transport, detection (the detector's processing), each hop, and per service the message
//! rate, the probe's own gaps and the camera frames the detector skipped. "Pipeline overhead"
//! is the probe's per-frame end to end minus that frame's detection; the difference of the
//! two histograms' percentiles is kept beside it.

use latency_probe::{MeasureReport, ProbeReport};
use serde::Serialize;

/// The figures of one probe run.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ProbeFigures {
    /// Seconds between the probe's first and last message.
    pub elapsed_s: f64,
    /// Frame published → the command it led to left device-io.
    pub end_to_end: MeasureReport,
    /// Frame published → taken by the detector.
    pub transport_camera_detector: MeasureReport,
    /// The detector's processing of a frame (received → observation published).
    pub detection: MeasureReport,
    /// Frame published → detector out (transport + waiting + detection).
    pub hop_frame_detector: MeasureReport,
    /// Detector out → supervisor out.
    pub hop_detector_supervisor: MeasureReport,
    /// Supervisor out → control out.
    pub hop_supervisor_control: MeasureReport,
    /// Control out → device-io out.
    pub hop_control_device_io: MeasureReport,
    /// Control's command period.
    pub control_period: MeasureReport,
    /// Per frame: end to end minus that frame's detection.
    pub overhead: MeasureReport,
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

/// The figures of the probe's report.
pub fn figures(v: &ProbeReport) -> ProbeFigures {
    let hop = |i: usize| v.hops.get(i).cloned().unwrap_or_default();
    let detection = v.processing.first().cloned().unwrap_or_default();
    let hand = v.service("hand");
    let hand_messages = hand.map_or(0, |h| h.messages);
    let hand_probe_gaps = hand.map_or(0, |h| h.gaps);
    let origin_frames_skipped = hand.map_or(0, |h| h.origin_frames_skipped);
    let elapsed_s = v.elapsed_s;
    ProbeFigures {
        elapsed_s,
        overhead_p50_diff_ms: sub(v.end_to_end.p50_ms, detection.p50_ms),
        overhead_p99_diff_ms: sub(v.end_to_end.p99_ms, detection.p99_ms),
        end_to_end: v.end_to_end.clone(),
        overhead: v.overhead.clone(),
        transport_camera_detector: v.frame_transport.clone(),
        detection,
        hop_frame_detector: hop(0),
        hop_detector_supervisor: hop(1),
        hop_supervisor_control: hop(2),
        hop_control_device_io: hop(3),
        control_period: v.control_period.clone(),
        hand_rate_hz: hand.map(|h| h.rate_hz),
        hand_messages,
        hand_probe_gaps,
        origin_frames_skipped,
        detector_frames_skipped: origin_frames_skipped.saturating_sub(hand_probe_gaps),
        camera_rate_hz: (elapsed_s > 0.0 && hand_messages > 0).then(|| {
            (((hand_messages + origin_frames_skipped) as f64 / elapsed_s) * 10.0).round() / 10.0
        }),
        service_restarts: v.services.iter().map(|s| s.restarts).sum(),
        frames_tainted: v.frames_tainted,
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
            "overhead": m("overhead", 3.1, 4.0),
            "control_jitter_ms": {"p99": 0.2, "max": null},
            "hops": [m("h0", 9.7, 15.6), m("h1", 0.1, 0.44), m("h2", 1.07, 2.09), m("h3", 1.93, 2.32)],
            "frame_transport": m("t", 0.15, 0.88),
            "processing": [m("det", 9.54, 14.7), m("sup", 0.002, 0.03)],
            "control_period": m("cp", 2.0, 5.5),
            "frames_tainted": 16,
            "services": [{"service": "hand", "stage": "detector", "messages": 598, "rate_hz": 29.9, "gaps": 2, "restarts": 0, "origin_frames_skipped": 3}],
        });
        let f = figures(&serde_json::from_value(v).expect("the probe's report"));
        assert_eq!(f.overhead_p50_diff_ms, Some(3.26));
        assert_eq!(f.overhead_p99_diff_ms, Some(4.2));
        assert_eq!(f.hop_supervisor_control.p50_ms, Some(1.07));
        assert_eq!(f.detector_frames_skipped, 1);
        assert_eq!(f.camera_rate_hz, Some(30.1));
        assert_eq!(f.frames_tainted, 16);
        // A probe that saw nothing leaves the figures empty instead of failing.
        assert_eq!(figures(&ProbeReport::default()).end_to_end.p50_ms, None);
    }
}
