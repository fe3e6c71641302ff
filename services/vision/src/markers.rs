//! `[markers]` and `[calibration]`: the ArUco dictionary, the wearable's marker and the
//! reference marker on the table (`T_B^M` of the paper's eq. (1)), and where the extrinsic
//! calibration is kept. Owned here, by the vision library every user of the markers shares
//! (the camera's renderer, the detector, `glide-calibrate`); the workcell config composes them.

use std::path::PathBuf;

use serde::Deserialize;

use glide_separation::{ParamError, check_finite, check_positive};

/// The predefined ArUco dictionaries (OpenCV's names).
#[allow(non_camel_case_types, missing_docs)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
pub enum ArucoDictionary {
    DICT_4X4_50,
    DICT_4X4_100,
    DICT_4X4_250,
    DICT_4X4_1000,
    DICT_5X5_50,
    DICT_5X5_100,
    DICT_5X5_250,
    DICT_5X5_1000,
    DICT_6X6_50,
    DICT_6X6_100,
    DICT_6X6_250,
    DICT_6X6_1000,
    DICT_7X7_50,
    DICT_7X7_100,
    DICT_7X7_250,
    DICT_7X7_1000,
    DICT_ARUCO_ORIGINAL,
}

impl ArucoDictionary {
    /// Every dictionary, in OpenCV's enum order (`PREDEFINED_DICTIONARY_NAME`).
    pub const ALL: [ArucoDictionary; 17] = [
        Self::DICT_4X4_50,
        Self::DICT_4X4_100,
        Self::DICT_4X4_250,
        Self::DICT_4X4_1000,
        Self::DICT_5X5_50,
        Self::DICT_5X5_100,
        Self::DICT_5X5_250,
        Self::DICT_5X5_1000,
        Self::DICT_6X6_50,
        Self::DICT_6X6_100,
        Self::DICT_6X6_250,
        Self::DICT_6X6_1000,
        Self::DICT_7X7_50,
        Self::DICT_7X7_100,
        Self::DICT_7X7_250,
        Self::DICT_7X7_1000,
        Self::DICT_ARUCO_ORIGINAL,
    ];

    /// Parses OpenCV's name, e.g. `DICT_4X4_50`.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|d| d.name() == name)
    }

    /// OpenCV's name.
    pub fn name(self) -> &'static str {
        const NAMES: [&str; 17] = [
            "DICT_4X4_50",
            "DICT_4X4_100",
            "DICT_4X4_250",
            "DICT_4X4_1000",
            "DICT_5X5_50",
            "DICT_5X5_100",
            "DICT_5X5_250",
            "DICT_5X5_1000",
            "DICT_6X6_50",
            "DICT_6X6_100",
            "DICT_6X6_250",
            "DICT_6X6_1000",
            "DICT_7X7_50",
            "DICT_7X7_100",
            "DICT_7X7_250",
            "DICT_7X7_1000",
            "DICT_ARUCO_ORIGINAL",
        ];
        NAMES[self as usize]
    }

    /// How many markers the dictionary holds.
    pub fn size(self) -> u32 {
        match self {
            Self::DICT_ARUCO_ORIGINAL => 1024,
            other => [50, 100, 250, 1000][other as usize % 4],
        }
    }

    /// Bits per marker side (without the border).
    pub fn bits(self) -> u32 {
        match self {
            Self::DICT_ARUCO_ORIGINAL => 5,
            other => 4 + other as u32 / 4,
        }
    }
}

/// `[markers]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MarkersConfig {
    /// The predefined dictionary both markers come from.
    pub dictionary: ArucoDictionary,
    /// `[markers.hand]`: the wearable's marker.
    pub hand: HandMarkerConfig,
    /// `[markers.reference]`: the calibration marker on the table.
    pub reference: ReferenceMarkerConfig,
}

/// `[markers.hand]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HandMarkerConfig {
    /// Marker id.
    pub id: u32,
    /// Side of the black square, metres.
    pub side_m: f64,
    /// The tracked hand point in the marker's frame, metres.
    #[serde(default)]
    pub hand_offset_marker_m: [f64; 3],
}

/// `[markers.reference]`: `T_B^M` of the paper's eq. (1).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceMarkerConfig {
    /// Marker id.
    pub id: u32,
    /// Side of the black square, metres.
    pub side_m: f64,
    /// Marker origin in the base frame, metres.
    pub position_base_m: [f64; 3],
    /// Marker orientation in the base frame as roll, pitch, yaw (radians; `R = Rz(yaw)
    /// Ry(pitch) Rx(roll)`). All zeros: the marker lies flat, its x along base x, face up.
    pub rpy_base_rad: [f64; 3],
}

/// `[calibration]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationConfig {
    /// The extrinsic calibration `T_B^C` written by `glide-calibrate`.
    pub extrinsics_file: PathBuf,
}

const S: &str = "markers";

impl MarkersConfig {
    /// The section's own rules: ids within the dictionary and distinct, sides positive, poses
    /// finite.
    pub fn validate(&self) -> Result<(), ParamError> {
        let size = self.dictionary.size();
        for (field, id) in [
            ("hand.id", self.hand.id),
            ("reference.id", self.reference.id),
        ] {
            if id >= size {
                return Err(ParamError::new(
                    S,
                    field,
                    id,
                    format!("an id below {size}, the size of {}", self.dictionary.name()),
                ));
            }
        }
        if self.hand.id == self.reference.id {
            return Err(ParamError::new(
                S,
                "hand.id",
                self.hand.id,
                "an id other than markers.reference.id",
            ));
        }
        check_positive(S, "hand.side_m", self.hand.side_m)?;
        check_positive(S, "reference.side_m", self.reference.side_m)?;
        check_finite(
            S,
            "hand.hand_offset_marker_m",
            &self.hand.hand_offset_marker_m,
        )?;
        check_finite(
            S,
            "reference.position_base_m",
            &self.reference.position_base_m,
        )?;
        check_finite(S, "reference.rpy_base_rad", &self.reference.rpy_base_rad)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_sizes_and_bits_follow_opencv() {
        for d in ArucoDictionary::ALL {
            assert_eq!(ArucoDictionary::from_name(d.name()), Some(d));
        }
        assert_eq!(
            (
                ArucoDictionary::DICT_4X4_50.size(),
                ArucoDictionary::DICT_4X4_50.bits()
            ),
            (50, 4)
        );
        assert_eq!(
            (
                ArucoDictionary::DICT_6X6_1000.size(),
                ArucoDictionary::DICT_6X6_1000.bits()
            ),
            (1000, 6)
        );
        assert_eq!(
            (
                ArucoDictionary::DICT_ARUCO_ORIGINAL.size(),
                ArucoDictionary::DICT_ARUCO_ORIGINAL.bits()
            ),
            (1024, 5)
        );
    }

    #[test]
    fn each_rule_names_its_field() {
        let good = MarkersConfig {
            dictionary: ArucoDictionary::DICT_4X4_50,
            hand: HandMarkerConfig {
                id: 7,
                side_m: 0.08,
                hand_offset_marker_m: [0.0; 3],
            },
            reference: ReferenceMarkerConfig {
                id: 0,
                side_m: 0.1,
                position_base_m: [0.5, 0.0, 0.0],
                rpy_base_rad: [0.0; 3],
            },
        };
        good.validate().expect("valid");
        let mut bad = good.clone();
        bad.hand.id = 50;
        assert_eq!(bad.validate().expect_err("id").field, "markers.hand.id");
        let mut bad = good.clone();
        bad.reference.id = 7;
        assert_eq!(
            bad.validate().expect_err("same id").field,
            "markers.hand.id"
        );
        let mut bad = good.clone();
        bad.reference.side_m = -0.1;
        assert_eq!(
            bad.validate().expect_err("side").field,
            "markers.reference.side_m"
        );
        let mut bad = good;
        bad.reference.rpy_base_rad[1] = f64::NAN;
        assert_eq!(
            bad.validate().expect_err("nan").field,
            "markers.reference.rpy_base_rad"
        );
    }
}
