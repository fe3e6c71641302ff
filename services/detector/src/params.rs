//! `[detector]`: how the detector finds, refines and trusts the markers. Owned here, validated
//! here; the workcell config only composes it (`glide_config::WorkcellConfig`). The
//! defaults are the shipped file's values (a unit test holds them equal), so a workcell file
//! without a `[detector]` section behaves like the shipped one.

use serde::Deserialize;

use glide_separation::{ParamError, check_positive};

/// How the detector refines the marker corners.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CornerRefinement {
    /// Fit a line to each edge of the marker's black square (from many sub-pixel edge
    /// crossings) and intersect them: unbiased under blur, on the marker region only.
    EdgeLines,
    /// OpenCV's `cornerSubPix` (biased inward under blur: the marker looks smaller and further).
    Subpix,
    /// The contour corners as detected.
    None,
}

impl CornerRefinement {
    /// Every choice with the name the file and `glide-detector track` use.
    pub const NAMES: [(&'static str, CornerRefinement); 3] = [
        ("edge-lines", Self::EdgeLines),
        ("subpix", Self::Subpix),
        ("none", Self::None),
    ];

    /// Parses the file's name (`edge-lines`, `subpix`, `none`).
    pub fn from_name(name: &str) -> Result<Self, String> {
        Self::NAMES
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, r)| *r)
            .ok_or_else(|| {
                format!("unknown corner refinement '{name}'; expected edge-lines, subpix or none")
            })
    }
}

fn default_refinement() -> CornerRefinement {
    CornerRefinement::EdgeLines
}
fn default_max_reprojection_error_px() -> f64 {
    2.0
}
fn default_min_marker_size_px() -> f64 {
    12.0
}
fn default_ambiguity_ratio() -> f64 {
    0.6
}
fn default_max_orientation_rate_rad_s() -> f64 {
    6.0
}
fn default_continuity_window_s() -> f64 {
    0.5
}
fn default_whole_frame_period() -> u32 {
    10
}
fn default_search_margin_sides() -> f64 {
    1.0
}
fn default_max_hand_speed_m_s() -> f64 {
    2.0
}
fn default_max_camera_shift_m() -> f64 {
    0.01
}
fn default_deblur_min_smear_px() -> f64 {
    6.0
}
fn default_deblur_noise_to_signal() -> f64 {
    0.03
}

/// `[detector]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DetectorConfig {
    /// `edge-lines` (default), `subpix` or `none`.
    #[serde(default = "default_refinement")]
    pub corner_refinement: CornerRefinement,
    /// A pose whose RMS reprojection error exceeds this is rejected, pixels.
    #[serde(default = "default_max_reprojection_error_px")]
    pub max_reprojection_error_px: f64,
    /// A marker smaller than this (mean side) is rejected, pixels.
    #[serde(default = "default_min_marker_size_px")]
    pub min_marker_size_px: f64,
    /// Error ratio (best / other IPPE solution) above which the pose is ambiguous.
    #[serde(default = "default_ambiguity_ratio")]
    pub ambiguity_ratio: f64,
    /// Fastest plausible turn of the marker, rad/s; a faster change is an orientation jump.
    #[serde(default = "default_max_orientation_rate_rad_s")]
    pub max_orientation_rate_rad_s: f64,
    /// How long a previous pose is trusted to resolve an ambiguous one, seconds.
    #[serde(default = "default_continuity_window_s")]
    pub continuity_window_s: f64,
    /// While tracking, every this many frames the whole frame is swept at half resolution
    /// beside the region around the marker's predicted position (the only area searched
    /// otherwise).
    #[serde(default = "default_whole_frame_period")]
    pub whole_frame_period: u32,
    /// Room around the predicted marker on each side of the search region, marker sides.
    #[serde(default = "default_search_margin_sides")]
    pub search_margin_sides: f64,
    /// The fastest a hand moves, m/s: the search region's growth with time, and the position
    /// jump limit.
    #[serde(default = "default_max_hand_speed_m_s")]
    pub max_hand_speed_m_s: f64,
    /// The reference marker further than this from where the calibration puts it (camera
    /// frame) on three checks in a row that agree means the camera moved, metres.
    #[serde(default = "default_max_camera_shift_m")]
    pub max_camera_shift_m: f64,
    /// A tracked marker whose image moves at least this far during the camera's exposure is
    /// looked for first in its region restored from that motion blur, pixels (about half a cell
    /// of an 8 cm marker at 1 m: below it OpenCV finds the blurred marker as it is).
    #[serde(default = "default_deblur_min_smear_px")]
    pub deblur_min_smear_px: f64,
    /// The restoration's noise-to-signal ratio (Wiener's K): larger keeps noise down and leaves
    /// more blur.
    #[serde(default = "default_deblur_noise_to_signal")]
    pub deblur_noise_to_signal: f64,
}

impl Default for DetectorConfig {
    /// The shipped file's `[detector]` (see the module docs).
    fn default() -> Self {
        Self {
            corner_refinement: default_refinement(),
            max_reprojection_error_px: default_max_reprojection_error_px(),
            min_marker_size_px: default_min_marker_size_px(),
            ambiguity_ratio: default_ambiguity_ratio(),
            max_orientation_rate_rad_s: default_max_orientation_rate_rad_s(),
            continuity_window_s: default_continuity_window_s(),
            whole_frame_period: default_whole_frame_period(),
            search_margin_sides: default_search_margin_sides(),
            max_hand_speed_m_s: default_max_hand_speed_m_s(),
            max_camera_shift_m: default_max_camera_shift_m(),
            deblur_min_smear_px: default_deblur_min_smear_px(),
            deblur_noise_to_signal: default_deblur_noise_to_signal(),
        }
    }
}

const S: &str = "detector";

impl DetectorConfig {
    /// The section's own rules.
    pub fn validate(&self) -> Result<(), ParamError> {
        for (field, value) in [
            ("max_reprojection_error_px", self.max_reprojection_error_px),
            ("min_marker_size_px", self.min_marker_size_px),
            (
                "max_orientation_rate_rad_s",
                self.max_orientation_rate_rad_s,
            ),
            ("continuity_window_s", self.continuity_window_s),
        ] {
            check_positive(S, field, value)?;
        }
        if !(1..=1000).contains(&self.whole_frame_period) {
            return Err(ParamError::new(
                S,
                "whole_frame_period",
                self.whole_frame_period,
                "a whole number of frames from 1 (every frame searched whole) to 1000",
            ));
        }
        if !(self.search_margin_sides.is_finite()
            && (0.0..=10.0).contains(&self.search_margin_sides))
        {
            return Err(ParamError::new(
                S,
                "search_margin_sides",
                self.search_margin_sides,
                "marker sides from 0 to 10",
            ));
        }
        if !(self.max_hand_speed_m_s.is_finite()
            && self.max_hand_speed_m_s >= 0.5
            && self.max_hand_speed_m_s <= 10.0)
        {
            return Err(ParamError::new(
                S,
                "max_hand_speed_m_s",
                self.max_hand_speed_m_s,
                "a speed from 0.5 to 10 m/s (ISO 13855's hand: 2.0)",
            ));
        }
        if !(self.max_camera_shift_m.is_finite()
            && self.max_camera_shift_m > 0.0
            && self.max_camera_shift_m <= 0.2)
        {
            return Err(ParamError::new(
                S,
                "max_camera_shift_m",
                self.max_camera_shift_m,
                "a distance above 0 and at most 0.2 m",
            ));
        }
        if !(self.deblur_min_smear_px.is_finite()
            && (1.0..=200.0).contains(&self.deblur_min_smear_px))
        {
            return Err(ParamError::new(
                S,
                "deblur_min_smear_px",
                self.deblur_min_smear_px,
                "pixels from 1 to 200",
            ));
        }
        if !(self.deblur_noise_to_signal.is_finite()
            && self.deblur_noise_to_signal > 0.0
            && self.deblur_noise_to_signal <= 1.0)
        {
            return Err(ParamError::new(
                S,
                "deblur_noise_to_signal",
                self.deblur_noise_to_signal,
                "a ratio above 0 and at most 1",
            ));
        }
        if !(self.ambiguity_ratio > 0.0 && self.ambiguity_ratio < 1.0) {
            return Err(ParamError::new(
                S,
                "ambiguity_ratio",
                self.ambiguity_ratio,
                "a number between 0 and 1",
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Deserialize)]
    struct File {
        detector: DetectorConfig,
    }

    /// The shipped file's `[detector]`, read as this crate reads it (the other sections are
    /// ignored here: the workcell config composes them).
    fn shipped() -> DetectorConfig {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/workcell.toml");
        let text = std::fs::read_to_string(path).expect("the shipped workcell file");
        let table: toml::Table = toml::from_str(&text).expect("TOML");
        let section = toml::Table::from_iter([("detector".to_owned(), table["detector"].clone())]);
        section.try_into::<File>().expect("[detector]").detector
    }

    #[test]
    fn the_defaults_are_the_shipped_files_values() {
        assert_eq!(DetectorConfig::default(), shipped());
        shipped()
            .validate()
            .expect("the shipped [detector] is valid");
    }

    #[test]
    fn each_rule_names_its_field() {
        let bad = [
            DetectorConfig {
                min_marker_size_px: 0.0,
                ..shipped()
            },
            DetectorConfig {
                whole_frame_period: 0,
                ..shipped()
            },
            DetectorConfig {
                search_margin_sides: f64::NAN,
                ..shipped()
            },
            DetectorConfig {
                max_hand_speed_m_s: 0.1,
                ..shipped()
            },
            DetectorConfig {
                max_camera_shift_m: 0.5,
                ..shipped()
            },
            DetectorConfig {
                ambiguity_ratio: 1.0,
                ..shipped()
            },
        ];
        let fields = [
            "detector.min_marker_size_px",
            "detector.whole_frame_period",
            "detector.search_margin_sides",
            "detector.max_hand_speed_m_s",
            "detector.max_camera_shift_m",
            "detector.ambiguity_ratio",
        ];
        for (config, field) in bad.iter().zip(fields) {
            assert_eq!(config.validate().expect_err(field).field, field);
        }
        assert!(CornerRefinement::from_name("edges").is_err());
        // The names `track --corner-refinement` takes are the file's.
        #[derive(Deserialize)]
        struct One {
            r: CornerRefinement,
        }
        for (name, refinement) in CornerRefinement::NAMES {
            assert_eq!(CornerRefinement::from_name(name), Ok(refinement));
            let parsed: One =
                toml::from_str(&format!("r = \"{name}\"")).expect("the file's spelling");
            assert_eq!(parsed.r, refinement);
        }
    }
}
