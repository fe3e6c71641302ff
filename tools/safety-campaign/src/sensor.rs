//! The camera and detector as a real webcam makes them: a sensor model fitted from the
//! pipeline's own tracker on the simulated webcam (`perception-bench webcam --sensor-model
//! FILE` measures the frames and fits it; `glide-safety-campaign --sensor-model FILE` runs the
//! paths with it).
//!
//! What the webcam changes, and how the model carries it:
//! - **stamps and latency**: a frame is stamped at its first row's start of exposure and
//!   arrives `camera_latency_s` later; the marker it shows is the hand at the middle of its
//!   centre row's exposure, `truth_after_capture_s` after the stamp (drawn uniformly between the
//!   fitted least and most);
//! - **losses by the hand's speed**: per speed band a two-state chain, the chance that a frame
//!   loses the marker after a frame that had it and the chance that it stays lost after a frame
//!   that did not (a track lost at speed has no velocity to restore the blur from, so losses
//!   come in runs);
//! - **error by speed and distance**: per band and camera axis, the mean and standard deviation
//!   of the position error at `depth_ref_m`, scaled to other depths as a pinhole's errors
//!   scale (across the image by `z / depth_ref`, in depth by `(z / depth_ref)²`); and the
//!   standard deviation the detector reports with each pose (what the supervisor's margin
//!   grows by), scaled the same way.
//!
//! Only frames the supervisor would trust (visible, confidence at least its default
//! `min_confidence`) count as found: a pose it rejects is a lost marker to it.

use serde::{Deserialize, Serialize};

/// The speed bands, m/s: `[lo, hi)`, the last one open above.
pub const SPEED_BANDS_M_S: [(f64, f64); 3] = [(0.0, 0.5), (0.5, 1.0), (1.0, f64::INFINITY)];

/// The supervisor's default `min_confidence`: poses below it are not trusted.
pub const TRUSTED_CONFIDENCE: f64 = 0.1;

/// One webcam frame as the tracker saw it against the truth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FrameSample {
    /// The hand's true speed at the frame's truth instant, m/s.
    pub speed_m_s: f64,
    /// The marker's true distance along the camera's optical axis, m.
    pub depth_m: f64,
    /// The truth instant after the frame's capture stamp, s.
    pub truth_after_capture_s: f64,
    /// Visible and confident enough for the supervisor.
    pub trusted: bool,
    /// Observed minus true marker centre, camera frame, m (zeros when not trusted).
    pub error_cam_m: [f64; 3],
    /// The standard deviation the detector reported, camera frame, m (zeros when not trusted).
    pub reported_std_cam_m: [f64; 3],
}

/// One speed band of the fitted model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SensorBand {
    /// The band's slowest speed, m/s.
    pub lo_m_s: f64,
    /// Frames fitted.
    pub frames: u32,
    /// Trusted frames, a fraction.
    pub found: f64,
    /// Chance a frame loses the marker after a frame that had it.
    pub loss: f64,
    /// Chance a frame is still without the marker after one that had none.
    pub stay_lost: f64,
    /// Mean position error at `depth_ref_m`, camera frame, m.
    pub bias_cam_m: [f64; 3],
    /// Standard deviation of the position error at `depth_ref_m`, camera frame, m.
    pub sigma_cam_m: [f64; 3],
    /// The median standard deviation the detector reports at `depth_ref_m`, camera frame, m.
    pub reported_std_cam_m: [f64; 3],
}

/// The fitted webcam: what `--sensor-model` reads.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WebcamSensor {
    /// The simulated webcam measured: its exposure, s.
    pub exposure_s: f64,
    /// Its rolling shutter's readout, s.
    pub readout_s: f64,
    /// Its latency from a frame's stamp to its arrival, s.
    pub camera_latency_s: f64,
    /// Least and most time from a frame's stamp to its truth instant, s.
    pub truth_after_capture_s: (f64, f64),
    /// The depth the errors are given at (the frames' median), m.
    pub depth_ref_m: f64,
    /// By speed ([`SPEED_BANDS_M_S`]).
    pub bands: [SensorBand; 3],
}

/// What `--sensor-model` reads: the model and what it was measured with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensorModelFile {
    /// How the frames were made: the command, its frames and seed.
    pub measured_by: String,
    /// The webcam's intrinsics file (with its lens) the bench was given, relative to this
    /// file's folder (or absolute): the real paths' webcam uses it.
    pub intrinsics_file: std::path::PathBuf,
    /// The fitted model.
    pub model: WebcamSensor,
}

impl SensorModelFile {
    /// Reads and checks `path`.
    pub fn load(path: &std::path::Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read sensor model {}: {e}", path.display()))?;
        let file: Self = serde_json::from_str(&text).map_err(|e| {
            format!(
                "sensor model {}: {e} (expected the JSON perception-bench webcam --sensor-model writes)",
                path.display()
            )
        })?;
        let mut file = file;
        file.model
            .validate()
            .map_err(|e| format!("sensor model {}: model.{e}", path.display()))?;
        if file.intrinsics_file.is_relative() {
            let folder = path.parent().unwrap_or(std::path::Path::new("."));
            file.intrinsics_file = folder.join(&file.intrinsics_file);
        }
        if !file.intrinsics_file.is_file() {
            return Err(format!(
                "sensor model {}: intrinsics_file {}: no such file (expected the webcam's calibration the model was measured with)",
                path.display(),
                file.intrinsics_file.display()
            ));
        }
        Ok(file)
    }
}

/// Why samples cannot be fitted.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FitError {
    /// A band has too few frames to say anything.
    #[error("speed band {lo_m_s}-{hi_m_s} m/s has {frames} frames; at least {min} are needed")]
    TooFewFrames {
        /// The band's slowest speed, m/s.
        lo_m_s: f64,
        /// Its fastest, m/s.
        hi_m_s: f64,
        /// Frames in it.
        frames: usize,
        /// Frames needed.
        min: usize,
    },
    /// A sample has a number that is not finite or a depth that is not positive.
    #[error("sample {index}: {what}")]
    BadSample {
        /// Its index.
        index: usize,
        /// What is wrong.
        what: &'static str,
    },
}

/// Fewest frames a band is fitted from.
pub const MIN_BAND_FRAMES: usize = 20;

/// The band of a speed (m/s); a speed that is not a number counts as the fastest.
pub fn band_of(speed_m_s: f64) -> usize {
    SPEED_BANDS_M_S
        .iter()
        .position(|(lo, hi)| speed_m_s >= *lo && speed_m_s < *hi)
        .unwrap_or(SPEED_BANDS_M_S.len() - 1)
}

/// Scales a camera-frame error at depth `z` to `depth_ref` (lateral by `ref / z`, depth by
/// `(ref / z)²`), or back from `depth_ref` to `z` with `to_ref = false`.
pub fn scale_to_depth(v: [f64; 3], z_m: f64, depth_ref_m: f64, to_ref: bool) -> [f64; 3] {
    let k = if to_ref {
        depth_ref_m / z_m
    } else {
        z_m / depth_ref_m
    };
    [v[0] * k, v[1] * k, v[2] * k * k]
}

/// Fits the model to `samples` (in frame order, one webcam's consecutive frames) of a webcam
/// with `exposure_s`, `readout_s` and `camera_latency_s`.
pub fn fit(
    samples: &[FrameSample],
    exposure_s: f64,
    readout_s: f64,
    camera_latency_s: f64,
) -> Result<WebcamSensor, FitError> {
    for (index, s) in samples.iter().enumerate() {
        let numbers = [s.speed_m_s, s.depth_m, s.truth_after_capture_s]
            .into_iter()
            .chain(s.error_cam_m)
            .chain(s.reported_std_cam_m);
        if numbers.clone().any(|v| !v.is_finite()) {
            return Err(FitError::BadSample {
                index,
                what: "a number that is not finite",
            });
        }
        if s.depth_m <= 0.0 {
            return Err(FitError::BadSample {
                index,
                what: "a depth that is not positive",
            });
        }
    }
    let mut depths: Vec<f64> = samples.iter().map(|s| s.depth_m).collect();
    depths.sort_by(f64::total_cmp);
    let depth_ref_m = depths.get(depths.len() / 2).copied().unwrap_or(1.0);
    let truth_after = samples
        .iter()
        .map(|s| s.truth_after_capture_s)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), t| {
            (a.min(t), b.max(t))
        });
    let mut bands = [SensorBand {
        lo_m_s: 0.0,
        frames: 0,
        found: 0.0,
        loss: 0.0,
        stay_lost: 0.0,
        bias_cam_m: [0.0; 3],
        sigma_cam_m: [0.0; 3],
        reported_std_cam_m: [0.0; 3],
    }; 3];
    for (b, band) in bands.iter_mut().enumerate() {
        let (lo, hi) = SPEED_BANDS_M_S[b];
        let in_band: Vec<usize> = (0..samples.len())
            .filter(|&i| band_of(samples[i].speed_m_s) == b)
            .collect();
        if in_band.len() < MIN_BAND_FRAMES {
            return Err(FitError::TooFewFrames {
                lo_m_s: lo,
                hi_m_s: hi,
                frames: in_band.len(),
                min: MIN_BAND_FRAMES,
            });
        }
        // The chain's transitions into this band's frames from the frame before.
        let (mut had, mut lost_after_had, mut had_not, mut lost_after_not) =
            (0u32, 0u32, 0u32, 0u32);
        for &i in in_band.iter().filter(|&&i| i > 0) {
            let now_lost = !samples[i].trusted;
            if samples[i - 1].trusted {
                had += 1;
                lost_after_had += u32::from(now_lost);
            } else {
                had_not += 1;
                lost_after_not += u32::from(now_lost);
            }
        }
        let ratio = |a: u32, b: u32| {
            if b == 0 {
                0.0
            } else {
                f64::from(a) / f64::from(b)
            }
        };
        let trusted: Vec<&FrameSample> = in_band
            .iter()
            .map(|&i| &samples[i])
            .filter(|s| s.trusted)
            .collect();
        let at_ref = |s: &FrameSample, v: [f64; 3]| scale_to_depth(v, s.depth_m, depth_ref_m, true);
        let n = trusted.len().max(1) as f64;
        let mut bias = [0.0; 3];
        for s in &trusted {
            let e = at_ref(s, s.error_cam_m);
            for k in 0..3 {
                bias[k] += e[k] / n;
            }
        }
        let mut sigma = [0.0; 3];
        for s in &trusted {
            let e = at_ref(s, s.error_cam_m);
            for k in 0..3 {
                sigma[k] += (e[k] - bias[k]).powi(2) / n;
            }
        }
        let mut reported = [0.0; 3];
        for (k, r) in reported.iter_mut().enumerate() {
            let mut v: Vec<f64> = trusted
                .iter()
                .map(|s| at_ref(s, s.reported_std_cam_m)[k])
                .collect();
            v.sort_by(f64::total_cmp);
            *r = v.get(v.len() / 2).copied().unwrap_or(0.0);
        }
        *band = SensorBand {
            lo_m_s: lo,
            frames: in_band.len() as u32,
            found: trusted.len() as f64 / in_band.len() as f64,
            loss: ratio(lost_after_had, had),
            stay_lost: ratio(lost_after_not, had_not),
            bias_cam_m: bias,
            sigma_cam_m: sigma.map(f64::sqrt),
            reported_std_cam_m: reported,
        };
    }
    Ok(WebcamSensor {
        exposure_s,
        readout_s,
        camera_latency_s,
        truth_after_capture_s: truth_after,
        depth_ref_m,
        bands,
    })
}

impl WebcamSensor {
    /// The same webcam that never loses the marker (the campaign's no-frame-lost run).
    pub fn without_losses(mut self) -> Self {
        for band in &mut self.bands {
            band.found = 1.0;
            band.loss = 0.0;
            band.stay_lost = 0.0;
        }
        self
    }

    /// The band for a hand at `speed_m_s`.
    pub fn band(&self, speed_m_s: f64) -> &SensorBand {
        &self.bands[band_of(speed_m_s)]
    }

    /// The model's own rules (a file edited by hand can break them): times positive and
    /// ordered, chances in [0, 1], errors finite and spreads not negative.
    pub fn validate(&self) -> Result<(), String> {
        let (a, b) = self.truth_after_capture_s;
        if !(self.camera_latency_s.is_finite() && self.camera_latency_s > 0.0) {
            return Err(format!(
                "camera_latency_s {}: expected a positive number of seconds",
                self.camera_latency_s
            ));
        }
        if !(a.is_finite() && b.is_finite() && 0.0 <= a && a <= b && b < self.camera_latency_s) {
            return Err(format!(
                "truth_after_capture_s [{a}, {b}]: expected 0 <= least <= most < camera_latency_s"
            ));
        }
        if !(self.depth_ref_m.is_finite() && self.depth_ref_m > 0.0) {
            return Err(format!(
                "depth_ref_m {}: expected a positive distance",
                self.depth_ref_m
            ));
        }
        for (i, band) in self.bands.iter().enumerate() {
            for (name, p) in [
                ("found", band.found),
                ("loss", band.loss),
                ("stay_lost", band.stay_lost),
            ] {
                if !(0.0..=1.0).contains(&p) {
                    return Err(format!(
                        "bands[{i}].{name} {p}: expected a chance from 0 to 1"
                    ));
                }
            }
            let spreads = band.sigma_cam_m.iter().chain(&band.reported_std_cam_m);
            if spreads.clone().any(|s| !(s.is_finite() && *s >= 0.0))
                || band.bias_cam_m.iter().any(|v| !v.is_finite())
            {
                return Err(format!(
                    "bands[{i}]: expected finite errors and spreads that are not negative"
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(speed: f64, depth: f64, trusted: bool, error_z: f64) -> FrameSample {
        FrameSample {
            speed_m_s: speed,
            depth_m: depth,
            truth_after_capture_s: 0.02,
            trusted,
            error_cam_m: if trusted {
                [0.0, 0.0, error_z]
            } else {
                [0.0; 3]
            },
            reported_std_cam_m: if trusted {
                [0.001, 0.001, 0.01]
            } else {
                [0.0; 3]
            },
        }
    }

    #[test]
    fn the_fit_counts_losses_as_a_chain_and_scales_errors_to_the_reference_depth() {
        let mut samples = Vec::new();
        // Slow and middle: always found, depth error +1 cm at 1 m and +4 cm at 2 m (the same
        // error at the reference depth 1 m once scaled by (1/2)²).
        for i in 0..40 {
            let depth = if i % 2 == 0 { 1.0 } else { 2.0 };
            let error = 0.01 * depth * depth;
            samples.push(sample(0.2, depth, true, error));
            samples.push(sample(0.7, 1.0, true, 0.01));
        }
        // Fast: found, lost, lost, lost, found, lost, lost, lost, ...
        for i in 0..40 {
            samples.push(sample(1.3, 1.0, i % 4 == 0, 0.02));
        }
        let model = fit(&samples, 0.02, 0.025, 0.06).expect("fit");
        assert_eq!(model.depth_ref_m, 1.0);
        let slow = model.bands[0];
        assert_eq!((slow.frames, slow.found, slow.loss), (40, 1.0, 0.0));
        assert!((slow.bias_cam_m[2] - 0.01).abs() < 1e-12, "{slow:?}");
        assert!(slow.sigma_cam_m[2] < 1e-12, "{slow:?}");
        let fast = model.bands[2];
        assert_eq!(fast.found, 0.25);
        // After a found frame the next is lost (but for the first, after the middle band's
        // last); after a lost one, 2 of 3 stay lost.
        assert!((fast.loss - 10.0 / 11.0).abs() < 1e-12, "{fast:?}");
        assert!((fast.stay_lost - 2.0 / 3.0).abs() < 0.03, "{fast:?}");
        assert_eq!(fast.reported_std_cam_m, [0.001, 0.001, 0.01]);
        assert!(model.validate().is_ok());
        assert_eq!(model.band(1.59).lo_m_s, 1.0);
        assert_eq!(model.band(5.0).lo_m_s, 1.0);
        assert_eq!(model.band(0.5).lo_m_s, 0.5);
    }

    #[test]
    fn too_few_frames_or_bad_numbers_are_refused() {
        let few: Vec<FrameSample> = (0..30).map(|_| sample(0.2, 1.0, true, 0.0)).collect();
        assert!(matches!(
            fit(&few, 0.02, 0.025, 0.06),
            Err(FitError::TooFewFrames { frames: 0, .. })
        ));
        let mut bad = few.clone();
        bad[3].depth_m = f64::NAN;
        assert_eq!(
            fit(&bad, 0.02, 0.025, 0.06),
            Err(FitError::BadSample {
                index: 3,
                what: "a number that is not finite"
            })
        );
        let model = WebcamSensor {
            exposure_s: 0.02,
            readout_s: 0.025,
            camera_latency_s: 0.06,
            truth_after_capture_s: (0.01, 0.07),
            depth_ref_m: 1.0,
            bands: [SensorBand {
                lo_m_s: 0.0,
                frames: 1,
                found: 1.0,
                loss: 0.0,
                stay_lost: 0.0,
                bias_cam_m: [0.0; 3],
                sigma_cam_m: [0.0; 3],
                reported_std_cam_m: [0.0; 3],
            }; 3],
        };
        assert!(
            model
                .validate()
                .unwrap_err()
                .contains("truth_after_capture_s")
        );
    }
}
