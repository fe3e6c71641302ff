//! Service names, rooted at an instance name so that two pipelines (or two tests) on one
//! machine never see each other, and the stage identities used in node names and heartbeats.

use std::fmt;

/// The longest instance name accepted; keeps every service name well inside iceoryx2's limit.
pub const MAX_INSTANCE_NAME_LEN: usize = 48;

/// An instance name that cannot root service names.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum InstanceNameError {
    /// The name is empty.
    #[error(
        "the instance name is empty; expected 1 to {MAX_INSTANCE_NAME_LEN} characters of [A-Za-z0-9_-]"
    )]
    Empty,
    /// The name is longer than [`MAX_INSTANCE_NAME_LEN`].
    #[error("the instance name '{0}' is longer than {MAX_INSTANCE_NAME_LEN} characters")]
    TooLong(String),
    /// The name has a character outside `[A-Za-z0-9_-]`.
    #[error("the instance name '{0}' has the character '{1}'; expected only [A-Za-z0-9_-]")]
    BadCharacter(String, char),
}

/// Checks that `name` can root service names: 1 to 48 characters of `[A-Za-z0-9_-]`.
pub fn validate_instance_name(name: &str) -> Result<(), InstanceNameError> {
    if name.is_empty() {
        return Err(InstanceNameError::Empty);
    }
    if name.len() > MAX_INSTANCE_NAME_LEN {
        return Err(InstanceNameError::TooLong(name.to_owned()));
    }
    if let Some(bad) = name
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || *c == '_' || *c == '-'))
    {
        return Err(InstanceNameError::BadCharacter(name.to_owned(), bad));
    }
    Ok(())
}

/// The six stages of the pipeline. The discriminant travels in [`crate::Heartbeat::stage`] and
/// [`crate::Override::stage`].
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum StageId {
    /// Frame capture (webcam, video file or the simulated workcell).
    Camera = 1,
    /// ArUco detection and pose estimation.
    Detector = 2,
    /// Safety modes, haptics and marker-orientation control.
    Supervisor = 3,
    /// The APF controller.
    Control = 4,
    /// The only stage that touches hardware (UR10, wearable).
    DeviceIo = 5,
    /// Deadlines, forced FDCM and restarts.
    Watchdog = 6,
}

impl StageId {
    /// Every stage, in pipeline order.
    pub const ALL: [StageId; 6] = [
        StageId::Camera,
        StageId::Detector,
        StageId::Supervisor,
        StageId::Control,
        StageId::DeviceIo,
        StageId::Watchdog,
    ];

    /// The stage's short name, as used in service names, node names and logs.
    pub fn as_str(self) -> &'static str {
        match self {
            StageId::Camera => "camera",
            StageId::Detector => "detector",
            StageId::Supervisor => "supervisor",
            StageId::Control => "control",
            StageId::DeviceIo => "device-io",
            StageId::Watchdog => "watchdog",
        }
    }

    /// The stage with this wire value, if any.
    pub fn from_u32(value: u32) -> Option<StageId> {
        StageId::ALL.into_iter().find(|s| *s as u32 == value)
    }
}

impl fmt::Display for StageId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// All service names of one pipeline instance: `glide/<instance>/<service>`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceNames {
    root: String,
    instance: String,
}

impl ServiceNames {
    /// Names rooted at `instance`, which must pass [`validate_instance_name`].
    pub fn new(instance: &str) -> Result<Self, InstanceNameError> {
        validate_instance_name(instance)?;
        Ok(Self {
            root: format!("glide/{instance}"),
            instance: instance.to_owned(),
        })
    }

    /// The instance name these services are rooted at.
    pub fn instance(&self) -> &str {
        &self.instance
    }

    fn join(&self, leaf: &str) -> String {
        format!("{}/{leaf}", self.root)
    }

    /// Camera frames: `[u8]` pixels with a [`crate::FrameHeader`] user header.
    pub fn frames(&self) -> String {
        self.join("frames")
    }
    /// Ground truth of the simulated workcell, one [`crate::GroundTruth`] per rendered frame.
    pub fn ground_truth(&self) -> String {
        self.join("ground_truth")
    }
    /// Hand observations, one [`crate::HandObservation`] per frame.
    pub fn hand(&self) -> String {
        self.join("hand")
    }
    /// Safety state, [`crate::SafetyState`].
    pub fn safety(&self) -> String {
        self.join("safety")
    }
    /// Wearable commands, [`crate::WearableCommand`].
    pub fn wearable_cmd(&self) -> String {
        self.join("wearable_cmd")
    }
    /// Wearable state, [`crate::WearableState`].
    pub fn wearable_state(&self) -> String {
        self.join("wearable_state")
    }
    /// Robot commands, [`crate::RobotCommand`].
    pub fn robot_cmd(&self) -> String {
        self.join("robot_cmd")
    }
    /// Robot state, [`crate::RobotState`].
    pub fn robot_state(&self) -> String {
        self.join("robot_state")
    }
    /// The robot link as device-io sees it, [`crate::RobotLink`].
    pub fn robot_link(&self) -> String {
        self.join("robot_link")
    }
    /// The watchdog's override, [`crate::Override`].
    pub fn override_(&self) -> String {
        self.join("override")
    }
    /// Wake-up event that a publisher of `data_service` notifies after each send, so its
    /// consumers block instead of polling.
    pub fn wakeup(&self, data_service: &str) -> String {
        format!("{data_service}/wakeup")
    }
    /// The heartbeat event of `stage` (an iceoryx2 event service with a deadline).
    pub fn heartbeat(&self, stage: StageId) -> String {
        self.join(&format!("heartbeat/{}", stage.as_str()))
    }
    /// The watchdog's view of the pipeline, [`crate::PipelineStatus`].
    pub fn status(&self) -> String {
        self.join("status")
    }
    /// The health report of `stage`, [`crate::Heartbeat`], published with every heartbeat.
    pub fn health(&self, stage: StageId) -> String {
        self.join(&format!("health/{}", stage.as_str()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_rooted_at_the_instance() {
        let names = ServiceNames::new("cell-1").expect("valid name");
        assert_eq!(names.frames(), "glide/cell-1/frames");
        assert_eq!(names.wakeup(&names.hand()), "glide/cell-1/hand/wakeup");
        assert_eq!(
            names.heartbeat(StageId::DeviceIo),
            "glide/cell-1/heartbeat/device-io"
        );
        let other = ServiceNames::new("cell-2").expect("valid name");
        assert_ne!(names.frames(), other.frames());
    }

    #[test]
    fn bad_instance_names_are_refused() {
        assert_eq!(validate_instance_name(""), Err(InstanceNameError::Empty));
        assert!(matches!(
            validate_instance_name("a/b"),
            Err(InstanceNameError::BadCharacter(_, '/'))
        ));
        assert!(matches!(
            validate_instance_name(&"x".repeat(49)),
            Err(InstanceNameError::TooLong(_))
        ));
        assert!(validate_instance_name("Test_run-42").is_ok());
    }

    #[test]
    fn stage_ids_round_trip() {
        for stage in StageId::ALL {
            assert_eq!(StageId::from_u32(stage as u32), Some(stage));
        }
        assert_eq!(StageId::from_u32(0), None);
        assert_eq!(StageId::from_u32(99), None);
    }
}
