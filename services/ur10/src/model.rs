//! The UR10 models this workcell drives: one definition of what differs between a CB3 and an
//! e-Series arm (kinematics, the side steps of its links, the controller's RTDE rate and
//! software version), used by the config (`robot.model`), control, device-io's drivers and the
//! controller simulator.

use serde::Deserialize;

use crate::{LinkOffsets, Ur10};

/// Which UR10 (`robot.model` in the workcell file: `"cb3"` or `"e-series"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Model {
    /// UR10 on a CB3 controller: RTDE at 125 Hz, software 3.x.
    Cb3,
    /// UR10e on an e-Series controller: RTDE at 500 Hz, software 5.x.
    ESeries,
}

impl Model {
    /// Every model, for the tests and the tools that offer a choice.
    pub const ALL: [Model; 2] = [Model::Cb3, Model::ESeries];

    /// The name the workcell file and the tools' `--model` use.
    pub fn as_str(self) -> &'static str {
        match self {
            Model::Cb3 => "cb3",
            Model::ESeries => "e-series",
        }
    }

    /// The arm's kinematics (without a tool), `reference.md` "UR10 kinematics".
    pub fn kinematics(self) -> Ur10 {
        match self {
            Model::Cb3 => Ur10::cb3(),
            Model::ESeries => Ur10::e_series(),
        }
    }

    /// The side steps of its upper arm and forearm beside the DH chain.
    pub fn link_offsets(self) -> LinkOffsets {
        match self {
            Model::Cb3 => LinkOffsets::ur10_cb3(),
            Model::ESeries => LinkOffsets::ur10e(),
        }
    }

    /// The controller's RTDE output rate, Hz: the only rate its robot state comes at.
    pub fn rtde_rate_hz(self) -> f64 {
        match self {
            Model::Cb3 => 125.0,
            Model::ESeries => 500.0,
        }
    }

    /// The controller software (major, minor) our URScript program and limits were checked
    /// against: a real controller must have the same major version; the simulator reports
    /// exactly this.
    pub fn controller_version(self) -> (u32, u32) {
        match self {
            Model::Cb3 => (3, 15),
            Model::ESeries => (5, 11),
        }
    }
}

impl std::fmt::Display for Model {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for Model {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        Model::ALL
            .into_iter()
            .find(|m| m.as_str() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = Model::ALL.iter().map(|m| m.as_str()).collect();
                format!(
                    "unknown robot model '{s}': expected one of {}",
                    names.join(", ")
                )
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Deserialize)]
    struct Section {
        model: Model,
    }

    #[test]
    fn the_file_and_the_tools_spell_a_model_the_same_way() {
        for m in Model::ALL {
            let parsed: Section =
                toml::from_str(&format!("model = \"{m}\"")).expect("the file's spelling");
            assert_eq!(parsed.model, m);
            assert_eq!(m.as_str().parse::<Model>(), Ok(m));
        }
        assert!(
            "e_series"
                .parse::<Model>()
                .expect_err("refused")
                .contains("cb3, e-series")
        );
    }

    #[test]
    fn the_rate_and_the_version_go_together() {
        assert_eq!(Model::Cb3.rtde_rate_hz(), 125.0);
        assert_eq!(Model::ESeries.controller_version().0, 5);
    }
}

/// The arm as installed, what a simulated one starts as: its model, the controller's cycle rate,
/// its joints at start, the payload and the tool (TCP offset) its controller reports. Built
/// from `[robot]` by `glide_device_io::params::RobotConfig::arm_setup`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmSetup {
    /// Controller generation (kinematics, default rate).
    pub model: Model,
    /// The controller's cycle rate, Hz.
    pub rate_hz: f64,
    /// Joint angles at start, rad.
    pub initial_q_rad: [f64; 6],
    /// The payload the controller reports, kg.
    pub payload_kg: f64,
    /// The TCP offset the controller reports (x, y, z m; rx, ry, rz rad).
    pub tcp_offset: [f64; 6],
}
