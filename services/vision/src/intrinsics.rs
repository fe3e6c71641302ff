//! Camera intrinsics, read from the YAML files people already have:
//!
//! - OpenCV's calibration output (`FileStorage`): `image_width`, `image_height`,
//!   `camera_matrix` and `distortion_coefficients` as `!!opencv-matrix` (`rows`, `cols`, `dt`,
//!   `data`), after a `%YAML:1.0` line;
//! - ROS `camera_info` YAML: `image_width`, `image_height`, `camera_matrix: {rows, cols, data}`,
//!   `distortion_model`, `distortion_coefficients: {rows, cols, data}`.
//!
//! Both are read by one strict reader: the OpenCV-only directive and tags are removed first,
//! then the matrices must have the shapes they claim. The distortion vector keeps exactly the
//! length the file gives (4, 5, 8, 12 or 14); reading a 4-vector as 5 would silently drop
//! distortion.

use std::path::{Path, PathBuf};

use serde_yaml::Value;

/// An intrinsics file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum IntrinsicsError {
    /// The file could not be read.
    #[error("cannot read camera calibration {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The file is not YAML.
    #[error("camera calibration {path}: not valid YAML: {message}")]
    Yaml {
        /// The file.
        path: PathBuf,
        /// The parser's message.
        message: String,
    },
    /// A field is missing or wrong.
    #[error("camera calibration {path}: field `{field}`: {problem}")]
    Field {
        /// The file.
        path: PathBuf,
        /// The field.
        field: String,
        /// What is wrong, and what was expected.
        problem: String,
    },
    /// The calibration is for another image size than the camera delivers.
    #[error(
        "camera calibration {path} is for {file_w}x{file_h} images but the camera is configured for {cam_w}x{cam_h}; calibrate at the resolution you run"
    )]
    SizeMismatch {
        /// The file.
        path: PathBuf,
        /// Width in the file.
        file_w: u32,
        /// Height in the file.
        file_h: u32,
        /// Configured width.
        cam_w: u32,
        /// Configured height.
        cam_h: u32,
    },
}

/// A pinhole camera with OpenCV's distortion model.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraIntrinsics {
    /// Image width, pixels.
    pub width_px: u32,
    /// Image height, pixels.
    pub height_px: u32,
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// OpenCV distortion coefficients (k1, k2, p1, p2[, k3[, k4, k5, k6[, s1..s4[, τx, τy]]]]).
    pub distortion: Vec<f64>,
}

const DISTORTION_LENGTHS: [usize; 6] = [0, 4, 5, 8, 12, 14];

impl CameraIntrinsics {
    /// A distortion-free camera (the simulated one).
    pub fn pinhole(width_px: u32, height_px: u32, f_px: f64) -> Self {
        Self {
            width_px,
            height_px,
            fx: f_px,
            fy: f_px,
            cx: width_px as f64 / 2.0,
            cy: height_px as f64 / 2.0,
            distortion: vec![0.0; 5],
        }
    }

    /// Reads an OpenCV or ROS calibration YAML.
    pub fn load(path: &Path) -> Result<Self, IntrinsicsError> {
        let text = std::fs::read_to_string(path).map_err(|source| IntrinsicsError::Read {
            path: path.to_owned(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Reads and checks that the calibration is for `width_px` × `height_px` images.
    pub fn load_for(path: &Path, width_px: u32, height_px: u32) -> Result<Self, IntrinsicsError> {
        let intrinsics = Self::load(path)?;
        if intrinsics.width_px != width_px || intrinsics.height_px != height_px {
            return Err(IntrinsicsError::SizeMismatch {
                path: path.to_owned(),
                file_w: intrinsics.width_px,
                file_h: intrinsics.height_px,
                cam_w: width_px,
                cam_h: height_px,
            });
        }
        Ok(intrinsics)
    }

    /// Parses the text of an OpenCV or ROS calibration YAML as if read from `path`.
    pub fn parse(text: &str, path: &Path) -> Result<Self, IntrinsicsError> {
        // OpenCV writes a non-standard `%YAML:1.0` directive and `!!opencv-matrix` tags; both
        // carry no information the reader needs.
        let cleaned: String = text
            .lines()
            .filter(|l| !l.trim_start().starts_with("%YAML"))
            .map(|l| l.replace("!!opencv-matrix", ""))
            .collect::<Vec<_>>()
            .join("\n");
        let doc: Value = serde_yaml::from_str(&cleaned).map_err(|e| IntrinsicsError::Yaml {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
        let field_err = |field: &str, problem: String| IntrinsicsError::Field {
            path: path.to_owned(),
            field: field.to_owned(),
            problem,
        };
        let dimension = |field: &str| -> Result<u32, IntrinsicsError> {
            match doc.get(field).and_then(Value::as_u64) {
                Some(v) if (1..=16384).contains(&v) => Ok(v as u32),
                Some(v) => Err(field_err(
                    field,
                    format!("{v} is not an image size of 1 to 16384 pixels"),
                )),
                None => Err(field_err(
                    field,
                    "missing; expected a whole number of pixels".into(),
                )),
            }
        };
        let width_px = dimension("image_width")?;
        let height_px = dimension("image_height")?;

        let k = matrix(&doc, "camera_matrix").map_err(|p| field_err("camera_matrix", p))?;
        if k.rows * k.cols != 9 || k.rows != 3 {
            return Err(field_err(
                "camera_matrix",
                format!("is {}x{}; expected 3x3", k.rows, k.cols),
            ));
        }
        let (fx, fy, cx, cy) = (k.data[0], k.data[4], k.data[2], k.data[5]);
        let structure_ok = k.data[1].abs() < 1e-9 * fx.abs().max(1.0)
            && k.data[3] == 0.0
            && k.data[6] == 0.0
            && k.data[7] == 0.0
            && (k.data[8] - 1.0).abs() < 1e-9;
        if !structure_ok {
            return Err(field_err(
                "camera_matrix",
                format!("{:?} is not [fx 0 cx; 0 fy cy; 0 0 1]", k.data),
            ));
        }
        if !(fx > 0.0 && fy > 0.0) {
            return Err(field_err(
                "camera_matrix",
                format!("focal lengths fx={fx}, fy={fy}; expected both > 0"),
            ));
        }
        if !(0.0..=width_px as f64).contains(&cx) || !(0.0..=height_px as f64).contains(&cy) {
            return Err(field_err(
                "camera_matrix",
                format!(
                    "principal point ({cx}, {cy}) lies outside the {width_px}x{height_px} image"
                ),
            ));
        }

        if let Some(model) = doc.get("distortion_model").and_then(Value::as_str)
            && !matches!(model, "plumb_bob" | "rational_polynomial")
        {
            return Err(field_err(
                "distortion_model",
                format!("'{model}' is not supported; expected plumb_bob or rational_polynomial"),
            ));
        }
        let distortion = match doc.get("distortion_coefficients") {
            None => Vec::new(),
            Some(_) => {
                let d = matrix(&doc, "distortion_coefficients")
                    .map_err(|p| field_err("distortion_coefficients", p))?;
                if d.rows != 1 && d.cols != 1 {
                    return Err(field_err(
                        "distortion_coefficients",
                        format!("is {}x{}; expected a vector", d.rows, d.cols),
                    ));
                }
                if !DISTORTION_LENGTHS.contains(&d.data.len()) {
                    return Err(field_err(
                        "distortion_coefficients",
                        format!(
                            "has {} coefficients; expected 4, 5, 8, 12 or 14",
                            d.data.len()
                        ),
                    ));
                }
                d.data
            }
        };
        Ok(Self {
            width_px,
            height_px,
            fx,
            fy,
            cx,
            cy,
            distortion,
        })
    }

    /// The camera matrix, row-major.
    pub fn camera_matrix(&self) -> [f64; 9] {
        [self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0]
    }

    /// Writes the intrinsics in OpenCV's calibration YAML format.
    pub fn to_opencv_yaml(&self) -> String {
        let join = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{x:e}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        format!(
            "%YAML:1.0\n---\nimage_width: {}\nimage_height: {}\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ {} ]\ndistortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: {}\n   dt: d\n   data: [ {} ]\n",
            self.width_px,
            self.height_px,
            join(&self.camera_matrix()),
            self.distortion.len(),
            join(&self.distortion)
        )
    }
}

struct Matrix {
    rows: usize,
    cols: usize,
    data: Vec<f64>,
}

fn matrix(doc: &Value, field: &str) -> Result<Matrix, String> {
    let node = doc
        .get(field)
        .ok_or("missing; expected {rows, cols, data}")?;
    let count = |key: &str| -> Result<usize, String> {
        node.get(key)
            .and_then(Value::as_u64)
            .map(|v| v as usize)
            .ok_or_else(|| format!("`{key}` missing or not a whole number"))
    };
    let rows = count("rows")?;
    let cols = count("cols")?;
    if let Some(dt) = node.get("dt").and_then(Value::as_str)
        && !matches!(dt, "d" | "f")
    {
        return Err(format!("element type `dt: {dt}`; expected d or f"));
    }
    let data = node
        .get("data")
        .and_then(Value::as_sequence)
        .ok_or("`data` missing or not a list")?;
    let data: Vec<f64> = data
        .iter()
        .map(|v| v.as_f64().filter(|x| x.is_finite()))
        .collect::<Option<_>>()
        .ok_or("`data` has an entry that is not a finite number")?;
    if data.len() != rows * cols {
        return Err(format!(
            "`data` has {} numbers but rows x cols is {rows}x{cols}",
            data.len()
        ));
    }
    Ok(Matrix { rows, cols, data })
}

#[cfg(test)]
mod tests {
    use super::*;

    const OPENCV: &str = "%YAML:1.0\n---\ncalibration_time: \"Mon 01 Jan\"\nimage_width: 1280\nimage_height: 720\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 9.1e+02, 0., 6.4e+02, 0., 9.05e+02, 3.6e+02, 0., 0., 1. ]\ndistortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 4\n   dt: d\n   data: [ 0.1, -0.2, 0.001, 0.002 ]\n";

    const ROS: &str = "image_width: 640\nimage_height: 480\ncamera_name: c930e\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [600.0, 0.0, 320.5, 0.0, 601.0, 240.5, 0.0, 0.0, 1.0]\ndistortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0.05, -0.1, 0.0, 0.0, 0.02]\nrectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n";

    #[test]
    fn reads_opencv_calibration_and_keeps_four_coefficients() {
        let k = CameraIntrinsics::parse(OPENCV, Path::new("cam.yaml")).expect("valid");
        assert_eq!((k.width_px, k.height_px), (1280, 720));
        assert_eq!((k.fx, k.fy, k.cx, k.cy), (910.0, 905.0, 640.0, 360.0));
        assert_eq!(k.distortion, vec![0.1, -0.2, 0.001, 0.002]);
    }

    #[test]
    fn reads_ros_camera_info() {
        let k = CameraIntrinsics::parse(ROS, Path::new("cam.yaml")).expect("valid");
        assert_eq!((k.width_px, k.height_px), (640, 480));
        assert_eq!((k.fx, k.fy, k.cx, k.cy), (600.0, 601.0, 320.5, 240.5));
        assert_eq!(k.distortion.len(), 5);
    }

    #[test]
    fn round_trips_through_opencv_yaml() {
        let k = CameraIntrinsics::pinhole(1280, 720, 730.0);
        let again =
            CameraIntrinsics::parse(&k.to_opencv_yaml(), Path::new("x.yaml")).expect("valid");
        assert_eq!(k, again);
    }

    fn field_of(text: &str) -> String {
        match CameraIntrinsics::parse(text, Path::new("bad.yaml")) {
            Err(IntrinsicsError::Field { field, .. }) => field,
            other => panic!("expected a field error, got {other:?}"),
        }
    }

    #[test]
    fn bad_files_name_the_field() {
        assert_eq!(
            field_of(&OPENCV.replace("cols: 4", "cols: 3")),
            "distortion_coefficients"
        );
        assert_eq!(
            field_of(&OPENCV.replace("9.1e+02", "-9.1e+02")),
            "camera_matrix"
        );
        assert_eq!(
            field_of(&OPENCV.replace("image_width: 1280\n", "")),
            "image_width"
        );
        assert_eq!(
            field_of(&ROS.replace("plumb_bob", "equidistant")),
            "distortion_model"
        );
        assert_eq!(
            field_of(&ROS.replace(
                "rows: 3\n  cols: 3\n  data: [600.0",
                "rows: 2\n  cols: 3\n  data: [600.0"
            )),
            "camera_matrix"
        );
        assert!(matches!(
            CameraIntrinsics::parse("a: [1, 2", Path::new("bad.yaml")),
            Err(IntrinsicsError::Yaml { .. })
        ));
    }

    #[test]
    fn size_mismatch_is_refused() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("cam.yaml");
        std::fs::write(&path, OPENCV).expect("write");
        assert!(CameraIntrinsics::load_for(&path, 1280, 720).is_ok());
        let err = CameraIntrinsics::load_for(&path, 640, 480).expect_err("mismatch");
        assert!(err.to_string().contains("1280x720"), "{err}");
        let err = CameraIntrinsics::load(&dir.path().join("missing.yaml")).expect_err("missing");
        assert!(err.to_string().contains("missing.yaml"), "{err}");
    }
}
