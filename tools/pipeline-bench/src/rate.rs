//! The `--max-rate` decision: a camera rate is sustained when the camera achieved it within
//! 5 % over the measuring window, with no deadline miss, no frame skipped by the detector and
//! a run that started and stopped cleanly; the highest sustained rate is the highest such step.

use serde::Serialize;

/// How close the achieved rate must be to the asked one (fraction).
pub const RATE_TOLERANCE: f64 = 0.05;

/// One step of the rate sweep.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RateStep {
    /// `camera.fps_hz` asked.
    pub asked_hz: f64,
    /// The camera's rate in the window (from the probe's frame numbers).
    pub achieved_hz: Option<f64>,
    /// Frames the detector skipped in the window.
    pub detector_frames_skipped: u64,
    /// Deadline misses in the window.
    pub deadline_misses: u64,
    /// start.sh exited 0.
    pub clean_run: bool,
}

impl RateStep {
    /// Why this step is not sustained (empty: it is).
    pub fn shortfalls(&self) -> Vec<String> {
        let mut why = Vec::new();
        match self.achieved_hz {
            Some(a) if (a - self.asked_hz).abs() <= RATE_TOLERANCE * self.asked_hz => {}
            Some(a) => why.push(format!("camera at {a:.1} Hz")),
            None => why.push("no camera rate measured".to_owned()),
        }
        if self.detector_frames_skipped > 0 {
            why.push(format!("{} frames skipped", self.detector_frames_skipped));
        }
        if self.deadline_misses > 0 {
            why.push(format!("{} deadline misses", self.deadline_misses));
        }
        if !self.clean_run {
            why.push("start.sh failed".to_owned());
        }
        why
    }

    /// Sustained: see the module docs.
    pub fn sustained(&self) -> bool {
        self.shortfalls().is_empty()
    }
}

/// The highest sustained rate, and whether some lower rate failed (a result to look at twice).
pub fn highest_sustained(steps: &[RateStep]) -> (Option<f64>, bool) {
    let best = steps
        .iter()
        .filter(|s| s.sustained())
        .map(|s| s.asked_hz)
        .fold(None, |m: Option<f64>, r| Some(m.map_or(r, |m| m.max(r))));
    let lower_failed = best.is_some_and(|b| steps.iter().any(|s| s.asked_hz < b && !s.sustained()));
    (best, lower_failed)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(asked: f64, achieved: f64, skipped: u64, misses: u64) -> RateStep {
        RateStep {
            asked_hz: asked,
            achieved_hz: Some(achieved),
            detector_frames_skipped: skipped,
            deadline_misses: misses,
            clean_run: true,
        }
    }

    #[test]
    fn the_highest_sustained_rate_needs_the_rate_no_skips_and_no_misses() {
        let steps = [
            step(30.0, 30.0, 0, 0),
            step(45.0, 44.9, 0, 0),
            step(60.0, 57.2, 0, 0),
            step(75.0, 74.0, 3, 0),
            step(90.0, 89.0, 0, 1),
            step(120.0, 80.0, 40, 2),
        ];
        assert!(steps[2].sustained(), "57.2 is within 5 % of 60");
        assert!(!steps[3].sustained() && !steps[4].sustained());
        assert_eq!(highest_sustained(&steps), (Some(60.0), false));
        assert_eq!(highest_sustained(&[step(30.0, 25.0, 0, 0)]), (None, false));
        // A lower step failing is flagged.
        assert_eq!(
            highest_sustained(&[step(30.0, 30.0, 0, 1), step(45.0, 45.0, 0, 0)]),
            (Some(45.0), true)
        );
        let mut unclean = step(30.0, 30.0, 0, 0);
        unclean.clean_run = false;
        assert!(!unclean.sustained());
    }
}
