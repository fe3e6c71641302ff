//! The extrinsic calibration file: `T_B^C`, the camera's pose in the robot base frame (the
//! paper's eq. (1)), as `glide-calibrate` writes it and the detector reads it, with the spread
//! it was measured with so a reader can judge it.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::pose::{Pose, pose_from_rvec_tvec};

/// An extrinsics file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ExtrinsicsError {
    /// The file could not be read or written.
    #[error("extrinsics file {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// Not valid TOML or not the schema.
    #[error("extrinsics file {path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's message, naming the key.
        message: String,
    },
    /// A value is not a finite number.
    #[error(
        "extrinsics file {path}: field `{field}` has a value that is not a finite number; expected finite metres / radians"
    )]
    NotFinite {
        /// The file.
        path: PathBuf,
        /// The field.
        field: String,
    },
}

/// `[camera_in_base]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraInBase {
    /// Camera origin in the base frame, metres.
    pub position_m: [f64; 3],
    /// Rotation camera → base, Rodrigues vector, radians.
    pub rotation_rodrigues_rad: [f64; 3],
}

/// `[spread]`: how consistent the calibration frames were.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationSpread {
    /// Frames in which the reference marker was found and used.
    pub frames_used: u32,
    /// Frames watched.
    pub frames_watched: u32,
    /// Standard deviation of the camera position over the frames, per base axis, metres.
    pub position_std_m: [f64; 3],
    /// RMS angle between each frame's camera rotation and the mean, radians.
    pub rotation_rms_rad: f64,
    /// Mean RMS reprojection error of the reference marker, pixels.
    pub mean_reprojection_error_px: f64,
}

/// The whole file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Extrinsics {
    /// `T_B^C`.
    pub camera_in_base: CameraInBase,
    /// The spread, when the file came from `glide-calibrate`.
    #[serde(default)]
    pub spread: Option<CalibrationSpread>,
}

impl Extrinsics {
    /// Reads and checks a file.
    pub fn load(path: &Path) -> Result<Self, ExtrinsicsError> {
        let text = std::fs::read_to_string(path).map_err(|source| ExtrinsicsError::Io {
            path: path.to_owned(),
            source,
        })?;
        let parsed: Extrinsics = toml::from_str(&text).map_err(|e| ExtrinsicsError::Parse {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
        let c = &parsed.camera_in_base;
        for (field, values) in [
            ("camera_in_base.position_m", &c.position_m),
            (
                "camera_in_base.rotation_rodrigues_rad",
                &c.rotation_rodrigues_rad,
            ),
        ] {
            if values.iter().any(|v| !v.is_finite()) {
                return Err(ExtrinsicsError::NotFinite {
                    path: path.to_owned(),
                    field: field.to_owned(),
                });
            }
        }
        Ok(parsed)
    }

    /// Writes the file with a header comment saying what it is.
    pub fn save(&self, path: &Path, comment: &str) -> Result<(), ExtrinsicsError> {
        let body = toml::to_string(self).map_err(|e| ExtrinsicsError::Parse {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
        let header: String = comment.lines().map(|l| format!("# {l}\n")).collect();
        std::fs::write(path, format!("{header}{body}")).map_err(|source| ExtrinsicsError::Io {
            path: path.to_owned(),
            source,
        })
    }

    /// `T_B^C` as a pose.
    pub fn camera_in_base(&self) -> Pose {
        pose_from_rvec_tvec(
            self.camera_in_base.rotation_rodrigues_rad,
            self.camera_in_base.position_m,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_bad_values() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("extrinsics.toml");
        let e = Extrinsics {
            camera_in_base: CameraInBase {
                position_m: [1.5, 0.2, 1.1],
                rotation_rodrigues_rad: [2.0, -0.5, 0.3],
            },
            spread: Some(CalibrationSpread {
                frames_used: 30,
                frames_watched: 30,
                position_std_m: [0.001, 0.002, 0.003],
                rotation_rms_rad: 0.001,
                mean_reprojection_error_px: 0.1,
            }),
        };
        e.save(&path, "test file").expect("save");
        assert_eq!(Extrinsics::load(&path).expect("load"), e);
        let text = std::fs::read_to_string(&path).expect("read");
        assert!(text.starts_with("# test file\n"));

        std::fs::write(&path, text.replace("1.5", "nan")).expect("write");
        let err = Extrinsics::load(&path).expect_err("nan refused");
        assert!(
            err.to_string().contains("camera_in_base.position_m"),
            "{err}"
        );
        std::fs::write(&path, "[camera_in_base]\nposition_m = [1, 2]\n").expect("write");
        assert!(matches!(
            Extrinsics::load(&path),
            Err(ExtrinsicsError::Parse { .. })
        ));
    }
}
