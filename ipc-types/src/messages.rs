//! The messages. Each is `#[repr(C)]`, fixed-size and pointer-free; `u8` fields named like a
//! predicate (`visible`, `fdcm`) are booleans: 0 is false, anything else true.

use iceoryx2::prelude::ZeroCopySend;

use crate::Stamp;

// ---------------------------------------------------------------------------------------------
// Frames
// ---------------------------------------------------------------------------------------------

/// Pixel layouts a frame can have.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PixelFormat {
    /// One byte per pixel, 8-bit luminance.
    Gray8 = 1,
    /// Three bytes per pixel, blue-green-red (OpenCV's CV_8UC3).
    Bgr8 = 2,
}

impl PixelFormat {
    /// Bytes per pixel.
    pub fn bytes_per_pixel(self) -> usize {
        match self {
            PixelFormat::Gray8 => 1,
            PixelFormat::Bgr8 => 3,
        }
    }

    /// The format with this wire value, if any.
    pub fn from_u32(value: u32) -> Option<Self> {
        match value {
            1 => Some(PixelFormat::Gray8),
            2 => Some(PixelFormat::Bgr8),
            _ => None,
        }
    }
}

/// The user header of a frame sample; the pixels follow as the sample's `[u8]` payload, row
/// after row, each row `row_stride_bytes` long.
#[repr(C)]
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable,
)]
#[type_name("glide::FrameHeader/v1")]
pub struct FrameHeader {
    /// `seq` is the frame number; `origin_seq` equals `seq` and `origin_capture_ns` is the
    /// capture time (for a webcam: when `read()` returned).
    pub stamp: Stamp,
    /// Image width, pixels.
    pub width_px: u32,
    /// Image height, pixels.
    pub height_px: u32,
    /// Bytes from the start of one row to the next (≥ width × bytes per pixel).
    pub row_stride_bytes: u32,
    /// A [`PixelFormat`] wire value.
    pub pixel_format: u32,
    /// Bytes of pixel data the camera wrote (≤ the sample's payload length).
    pub payload_len_bytes: u64,
}

/// Why a frame header cannot describe the payload it came with.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameHeaderError {
    /// The pixel format value is not one this version knows.
    #[error("unknown pixel format {0}")]
    UnknownPixelFormat(u32),
    /// Width or height is zero.
    #[error("empty image {width}x{height}")]
    Empty {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
    },
    /// A row is shorter than width × bytes per pixel.
    #[error("row stride {stride} bytes is shorter than a row of {width} pixels of {bpp} bytes")]
    StrideTooShort {
        /// Stride, bytes.
        stride: u32,
        /// Width, pixels.
        width: u32,
        /// Bytes per pixel.
        bpp: usize,
    },
    /// The header claims more bytes than the payload has.
    #[error("header needs {needed} bytes of pixels but the payload has {available}")]
    PayloadTooShort {
        /// Bytes the header's geometry needs.
        needed: u64,
        /// Bytes the payload has.
        available: u64,
    },
}

impl FrameHeader {
    /// Checks the header against a payload of `payload_len` bytes and returns the pixel format.
    /// A frame that fails this is dropped and counted by its consumer.
    pub fn validate(&self, payload_len: usize) -> Result<PixelFormat, FrameHeaderError> {
        let format = PixelFormat::from_u32(self.pixel_format)
            .ok_or(FrameHeaderError::UnknownPixelFormat(self.pixel_format))?;
        if self.width_px == 0 || self.height_px == 0 {
            return Err(FrameHeaderError::Empty {
                width: self.width_px,
                height: self.height_px,
            });
        }
        let bpp = format.bytes_per_pixel();
        let row_bytes = self.width_px as u64 * bpp as u64;
        if (self.row_stride_bytes as u64) < row_bytes {
            return Err(FrameHeaderError::StrideTooShort {
                stride: self.row_stride_bytes,
                width: self.width_px,
                bpp,
            });
        }
        let needed = self.row_stride_bytes as u64 * (self.height_px as u64 - 1) + row_bytes;
        let available = (payload_len as u64).min(self.payload_len_bytes);
        if needed > available {
            return Err(FrameHeaderError::PayloadTooShort { needed, available });
        }
        Ok(format)
    }
}

// ---------------------------------------------------------------------------------------------
// Perception
// ---------------------------------------------------------------------------------------------

/// Why a hand observation has no usable marker.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObservationStatus {
    /// The marker was found and its pose estimated.
    Visible = 0,
    /// No marker with the hand's id in this frame.
    NotDetected = 1,
    /// The frame's header disagreed with its payload; it was dropped.
    FrameRejected = 2,
    /// The marker was found but no pose passed the quality checks (reprojection error, size).
    PoseRejected = 3,
    /// Two or more markers with the hand's id in the frame: which one is the hand is unknown
    /// (a spare marker on the table, a printout, a reflection), so none is trusted.
    Duplicated = 4,
    /// The reference marker is no longer where the calibration puts it: the camera has moved
    /// (knocked, its mount loosened) and `T_B^C` no longer maps the hand into the base frame.
    /// Held until the detector is restarted with a calibration that agrees.
    CameraMoved = 5,
}

impl ObservationStatus {
    /// The status with this wire value, if any.
    pub fn from_u32(value: u32) -> Option<Self> {
        match value {
            0 => Some(Self::Visible),
            1 => Some(Self::NotDetected),
            2 => Some(Self::FrameRejected),
            3 => Some(Self::PoseRejected),
            4 => Some(Self::Duplicated),
            5 => Some(Self::CameraMoved),
            _ => None,
        }
    }
}

/// How the detector searched a frame for the hand marker.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SearchKind {
    /// The whole frame at full resolution (no track yet, or the marker lost).
    WholeFrame = 0,
    /// Only a region around the marker's predicted position.
    Region = 1,
    /// The region held no marker; the whole frame was searched next.
    WholeAfterRegion = 2,
    /// The region for the hand, and the whole frame at half resolution for any other marker
    /// (the periodic sweep while tracking).
    RegionAndSweep = 3,
    /// The region restored from the motion blur the track predicts (a fast hand), searched
    /// before the blurred one (and the sweep as in `RegionAndSweep` when one was due).
    RestoredRegion = 4,
}

impl SearchKind {
    /// The kind with this wire value, if any.
    pub fn from_u8(value: u8) -> Option<Self> {
        match value {
            0 => Some(Self::WholeFrame),
            1 => Some(Self::Region),
            2 => Some(Self::WholeAfterRegion),
            3 => Some(Self::RegionAndSweep),
            4 => Some(Self::RestoredRegion),
            _ => None,
        }
    }
}

/// What the detector knows of the camera's pose from the reference marker.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CameraCheck {
    /// The reference marker has not been seen since the detector started.
    NotYetChecked = 0,
    /// Last seen where the calibration puts it.
    AsCalibrated = 1,
    /// Seen elsewhere: the camera moved (status [`ObservationStatus::CameraMoved`]).
    Moved = 2,
}

/// The wearable's marker as seen in one frame. Published for every frame, visible or not.
///
/// When `visible` is 0 every spatial and quality field is 0 and carries no meaning.
#[repr(C)]
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable,
)]
#[type_name("glide::HandObservation/v2")]
pub struct HandObservation {
    /// `origin_*` name the frame this observation was made from.
    pub stamp: Stamp,
    /// An [`ObservationStatus`] wire value.
    pub status: u32,
    /// The hand marker's ArUco id.
    pub marker_id: u32,
    /// 1 when the marker was found and its pose passed the quality checks.
    pub visible: u8,
    /// 1 when the two IPPE pose solutions explained the corners almost equally well
    /// (`ambiguity_ratio` above the configured threshold): the orientation was chosen by
    /// continuity with the previous pose, or is uncertain when there was none.
    pub ambiguous: u8,
    /// 1 when the chosen orientation differs from the previous frame's by more than the
    /// configured rate allows (the pose solutions flipped and nothing could hold them).
    pub orientation_jump: u8,
    /// 1 when the marker's position moved further since the previous frame than a hand at
    /// the configured top speed can (a different marker, or a wrong pose); not visible then.
    pub position_jump: u8,
    /// A [`SearchKind`] wire value: how this frame was searched (in every observation).
    pub search: u8,
    /// A [`CameraCheck`] wire value (in every observation).
    pub camera_check: u8,
    /// Padding, always 0.
    pub reserved: [u8; 2],
    /// Origin of the marker (its centre) in the camera frame, metres.
    pub marker_in_cam_m: [f64; 3],
    /// Rotation marker → camera, Rodrigues vector, radians.
    pub marker_rotation_cam: [f64; 3],
    /// The tracked hand point (the marker origin plus the configured hand offset) in the robot
    /// base frame, metres, through the extrinsic calibration `T_B^C`.
    pub hand_in_base_m: [f64; 3],
    /// Rotation marker → base, Rodrigues vector, radians.
    pub marker_rotation_base: [f64; 3],
    /// Inclination of the marker's face about the camera x axis, radians: `asin(n_y)` with `n`
    /// the marker's z axis in the camera frame; 0 when the face looks straight at the camera.
    pub inclination_x_rad: f64,
    /// Inclination of the marker's face about the camera y axis, radians:
    /// `atan2(-n_x, -n_z)`.
    pub inclination_y_rad: f64,
    /// RMS distance between the detected corners and the chosen pose's reprojection, pixels.
    pub reprojection_error_px: f64,
    /// The same for the other IPPE solution, pixels.
    pub alternate_reprojection_error_px: f64,
    /// `reprojection_error_px / alternate_reprojection_error_px`, in [0, 1]; near 1 the two
    /// orientations are indistinguishable from this frame alone.
    pub ambiguity_ratio: f64,
    /// Mean side length of the detected marker, pixels.
    pub marker_size_px: f64,
    /// How much to believe this observation, in [0, 1] (reprojection error, size, ambiguity and
    /// orientation continuity combined; see the detector's docs).
    pub confidence: f64,
    /// Standard deviation of `marker_in_cam_m` along the camera's x, y and z axes, metres:
    /// the pose's covariance from the corners' reprojection residual (first order), the
    /// uncertainty a safety margin can use. Depth (z) is usually the largest.
    pub position_std_cam_m: [f64; 3],
    /// How far the reference marker was, at its last check, from where the calibration puts
    /// it in the camera frame, metres (0 before the first check; in every observation).
    pub camera_shift_m: f64,
}

impl HandObservation {
    /// The [`ObservationStatus`], or `None` for an unknown wire value.
    pub fn status(&self) -> Option<ObservationStatus> {
        ObservationStatus::from_u32(self.status)
    }

    /// True when visible and every number is finite: the only observations a consumer may act
    /// on.
    pub fn is_usable(&self) -> bool {
        self.visible != 0
            && self.status() == Some(ObservationStatus::Visible)
            && self
                .hand_in_base_m
                .iter()
                .chain(self.marker_in_cam_m.iter())
                .chain([self.inclination_x_rad, self.inclination_y_rad].iter())
                .all(|v| v.is_finite())
    }
}

/// What the simulated workcell really rendered in one frame, for tests and accuracy tools.
/// Published on its own service, stamped with the frame it describes; never read by the
/// control path.
#[repr(C)]
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable,
)]
#[type_name("glide::GroundTruth/v3")]
pub struct GroundTruth {
    /// Same `seq` / `origin_seq` / `origin_capture_ns` as the frame it describes.
    pub stamp: Stamp,
    /// 1 when the hand marker was drawn whole inside the image (not occluded, in view, facing
    /// the camera).
    pub hand_marker_visible: u8,
    /// Padding, always 0.
    pub reserved: [u8; 7],
    /// Hand marker origin in the camera frame, metres.
    pub hand_marker_in_cam_m: [f64; 3],
    /// Rotation hand marker → camera, Rodrigues vector, radians.
    pub hand_marker_rotation_cam: [f64; 3],
    /// The hand point in the base frame, metres.
    pub hand_in_base_m: [f64; 3],
    /// True inclination of the hand marker about the camera x axis, radians.
    pub inclination_x_rad: f64,
    /// True inclination of the hand marker about the camera y axis, radians.
    pub inclination_y_rad: f64,
    /// Camera origin in the base frame, metres (the true `T_B^C` translation).
    pub camera_in_base_m: [f64; 3],
    /// Rotation camera → base, Rodrigues vector, radians.
    pub camera_rotation_base: [f64; 3],
    /// The person's true elbow, base frame, metres (the forearm's axis from the true marker
    /// pose with the servos centred, through the wearable's device model).
    pub elbow_in_base_m: [f64; 3],
    /// The true wrist, base frame, metres.
    pub wrist_in_base_m: [f64; 3],
    /// The true fingertips, base frame, metres.
    pub fingertips_in_base_m: [f64; 3],
    /// How long after the frame's capture stamp (`stamp.origin_capture_ns`) this truth holds,
    /// ns: 0 for the ideal camera (one instant a frame); for a simulated webcam, whose rows
    /// are exposed one after another, the middle of the exposure of the row the hand marker's
    /// centre is on.
    pub truth_after_capture_ns: u64,
}

// ---------------------------------------------------------------------------------------------
// Safety and control (refined by later stages)
// ---------------------------------------------------------------------------------------------

/// The paper's safety modes (§II-C).
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SafetyMode {
    /// `d_RO > d_AT`: position controller, no vibration.
    Free = 1,
    /// `d_ACT < d_RO ≤ d_AT`: avoidance, one motor.
    Avoid = 2,
    /// `d_RO ≤ d_ACT`: FDCM, both motors.
    Critical = 3,
    /// Marker not visible or stale: FDCM, both motors.
    Lost = 4,
}

impl SafetyMode {
    /// The mode with this wire value, if any.
    pub fn from_u8(value: u8) -> Option<Self> {
        match value {
            1 => Some(Self::Free),
            2 => Some(Self::Avoid),
            3 => Some(Self::Critical),
            4 => Some(Self::Lost),
            _ => None,
        }
    }
}

/// Why the robot is (or must be) in Free Drive Control Mode. A bit set: several can hold.
pub mod fdcm_reason {
    /// The person is inside the FDCM threshold `max(d_ACT, S_p)` of the arm, or not yet
    /// released (beyond `d_DCT` and `S_p`'s band, the arm still, the dwell time passed).
    pub const HAND_TOO_CLOSE: u32 = 1 << 0;
    /// The marker is not visible.
    pub const MARKER_LOST: u32 = 1 << 1;
    /// The latest hand observation is older than its allowed age.
    pub const HAND_STALE: u32 = 1 << 2;
    /// The robot state is missing or stale.
    pub const ROBOT_STATE_STALE: u32 = 1 << 3;
    /// A message held NaN, infinity or an unknown enum value.
    pub const BAD_DATA: u32 = 1 << 4;
    /// The watchdog's override is active.
    pub const OVERRIDE: u32 = 1 << 5;
    /// The safety state itself is missing or stale (seen by control / device-io).
    pub const SAFETY_STALE: u32 = 1 << 6;
    /// The robot command is missing or stale (seen by device-io).
    pub const COMMAND_STALE: u32 = 1 << 7;
    /// The stage is starting up and has not yet seen every input.
    pub const STARTING: u32 = 1 << 8;
    /// The watchdog's override is missing or stale: the watchdog is dead or hung (seen by
    /// device-io, which then holds the arm in FDCM by itself).
    pub const WATCHDOG_STALE: u32 = 1 << 9;
    /// The link to the wearable is down and `wearable.on_link_loss` is `fdcm`: the wearer can
    /// no longer be warned (seen by device-io).
    pub const WEARABLE_LINK_LOST: u32 = 1 << 10;
    /// The wearable's servo angles are missing, stale or malformed: the forearm cannot be
    /// placed from the marker (seen by the supervisor).
    pub const SERVO_ANGLES_UNKNOWN: u32 = 1 << 11;
    /// The pipeline's measured reaction (a frame's capture to its command leaving device-io)
    /// is longer than `separation.ssm.max_reaction_s`: the protective distance no longer
    /// holds (seen by the supervisor).
    pub const PIPELINE_LATE: u32 = 1 << 12;
    /// Every cause of an FDCM episode has cleared, but its deliberate release has not yet
    /// happened: the separation beyond `d_DCT` (and `S_p`'s band), the arm still, and the
    /// dwell time (seen by the supervisor); or device-io's own reasons cleared less than the
    /// watchdog's hold time ago (seen by device-io, beside the reasons it holds).
    pub const RELEASE_PENDING: u32 = 1 << 13;
    /// The controller streams its state more than 20 % below `robot.rate_hz`, or its clock
    /// (the `timestamp` output) stands still or runs backwards (seen by device-io).
    pub const ROBOT_LINK_SLOW: u32 = 1 << 14;
    /// The camera has moved since its calibration: the reference marker is not where `T_B^C`
    /// puts it (seen by the detector, raised by the supervisor until recalibrated).
    pub const CAMERA_MOVED: u32 = 1 << 15;

    /// Every bit with its name, in bit order.
    pub const NAMES: [(u32, &str); 16] = [
        (HAND_TOO_CLOSE, "HAND_TOO_CLOSE"),
        (MARKER_LOST, "MARKER_LOST"),
        (HAND_STALE, "HAND_STALE"),
        (ROBOT_STATE_STALE, "ROBOT_STATE_STALE"),
        (BAD_DATA, "BAD_DATA"),
        (OVERRIDE, "OVERRIDE"),
        (SAFETY_STALE, "SAFETY_STALE"),
        (COMMAND_STALE, "COMMAND_STALE"),
        (STARTING, "STARTING"),
        (WATCHDOG_STALE, "WATCHDOG_STALE"),
        (WEARABLE_LINK_LOST, "WEARABLE_LINK_LOST"),
        (SERVO_ANGLES_UNKNOWN, "SERVO_ANGLES_UNKNOWN"),
        (PIPELINE_LATE, "PIPELINE_LATE"),
        (RELEASE_PENDING, "RELEASE_PENDING"),
        (ROBOT_LINK_SLOW, "ROBOT_LINK_SLOW"),
        (CAMERA_MOVED, "CAMERA_MOVED"),
    ];

    /// The names of the bits set in `reason`, joined by `|` ("none" for 0; unknown bits as
    /// hex).
    pub fn describe(reason: u32) -> String {
        if reason == 0 {
            return "none".to_owned();
        }
        let mut names: Vec<String> = NAMES
            .iter()
            .filter(|(bit, _)| reason & bit != 0)
            .map(|(_, name)| (*name).to_owned())
            .collect();
        let known = NAMES.iter().fold(0, |acc, (bit, _)| acc | bit);
        if reason & !known != 0 {
            names.push(format!("{:#x}", reason & !known));
        }
        names.join("|")
    }
}

/// The supervisor's verdict, published on every hand and robot-state update.
///
/// `d_RO` is the paper's robot–obstacle distance made whole-body (issue 12): the smallest
/// surface distance between the arm's link capsules (at the measured joints) and the person's
/// forearm and hand capsules (placed from the marker and the wearable's servo angles, inflated
/// by the observation's margin). The fields from `d_ro_m` on carry meaning only while
/// `separation_known` is 1; otherwise they are 0.
#[repr(C)]
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable,
)]
#[type_name("glide::SafetyState/v2")]
pub struct SafetyState {
    /// Origin: the frame of the hand observation used.
    pub stamp: Stamp,
    /// A [`SafetyMode`] wire value.
    pub mode: u8,
    /// 1 when the robot must be in FDCM.
    pub fdcm: u8,
    /// 1 when the separation and the closest points below are from a trusted hand, robot
    /// state and wearable state.
    pub separation_known: u8,
    /// The arm's closest capsule (`glide_separation::ArmLink` wire value; 0: unknown).
    pub arm_link: u8,
    /// The [`fdcm_reason`] bits that hold (0 when `fdcm` is 0).
    pub fdcm_reason: u32,
    /// When the current FDCM episode began, ns (0 when not in FDCM).
    pub fdcm_since_ns: u64,
    /// `d_RO`: the arm–person separation, surface to surface, metres (≤ 0: touching).
    pub d_ro_m: f64,
    /// The tracked hand point used, base frame, metres.
    pub hand_in_base_m: [f64; 3],
    /// The TCP position used, base frame, metres.
    pub tcp_in_base_m: [f64; 3],
    /// The arm's closest point, base frame, metres.
    pub arm_point_base_m: [f64; 3],
    /// The person's closest point, base frame, metres.
    pub person_point_base_m: [f64; 3],
    /// The person's closest capsule (`glide_separation::PersonPart` wire value; 0: unknown).
    pub person_part: u8,
    /// Padding, always 0.
    pub reserved: [u8; 7],
    /// ISO/TS 15066's protective separation distance `S_p` this cycle, metres.
    pub protective_distance_m: f64,
    /// The FDCM threshold in force, `max(d_ACT, S_p)`, metres.
    pub fdcm_threshold_m: f64,
    /// The arm's speed scale in [0, 1]: 0 at the threshold, 1 from
    /// `separation.ssm.slow_band_m` above it (1 with no person known, where FDCM holds anyway).
    pub speed_scale: f64,
    /// The hand's filtered velocity, base frame, m/s.
    pub hand_velocity_base_m_s: [f64; 3],
    /// `T_r`, the reaction time behind `S_p`, seconds.
    pub reaction_time_s: f64,
}

/// What device-io must make the robot do.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RobotCommandKind {
    /// Follow `joint_speed_rad_s` (URScript `speedj`).
    JointSpeed = 1,
    /// Free Drive Control Mode (URScript `freedrive_mode`).
    Freedrive = 2,
    /// Decelerate to standstill (URScript `stopj`).
    Stop = 3,
}

impl RobotCommandKind {
    /// The kind with this wire value, if any.
    pub fn from_u32(value: u32) -> Option<Self> {
        match value {
            1 => Some(Self::JointSpeed),
            2 => Some(Self::Freedrive),
            3 => Some(Self::Stop),
            _ => None,
        }
    }
}

/// The controller's command, at the robot's rate.
#[repr(C)]
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable,
)]
#[type_name("glide::RobotCommand/v1")]
pub struct RobotCommand {
    /// Origin: the frame behind the safety state used.
    pub stamp: Stamp,
    /// A [`RobotCommandKind`] wire value.
    pub kind: u32,
    /// The [`fdcm_reason`] bits behind a Freedrive or Stop command.
    pub reason: u32,
    /// Joint speed targets, joints 1–6, rad/s.
    pub joint_speed_rad_s: [f64; 6],
    /// Joint acceleration bound to reach them (or to stop), rad/s².
    pub joint_accel_rad_s2: f64,
    /// Monotonic time after which device-io must not act on this command, ns.
    pub valid_until_ns: u64,
}

/// The robot's own mode as reported by its driver.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RobotMode {
    /// Following joint speed commands.
    Running = 1,
    /// In freedrive.
    Freedrive = 2,
    /// Standing still under a stop, or braking to one.
    Stopped = 3,
    /// Protective stop or other fault: needs the operator.
    Fault = 4,
    /// Braking on the way into freedrive: no longer following speed commands, not yet free
    /// to be pushed (the joint speeds say how far the braking is).
    Braking = 5,
}

impl RobotMode {
    /// The mode with this wire value, if any.
    pub fn from_u32(value: u32) -> Option<Self> {
        match value {
            1 => Some(Self::Running),
            2 => Some(Self::Freedrive),
            3 => Some(Self::Stopped),
            4 => Some(Self::Fault),
            5 => Some(Self::Braking),
            _ => None,
        }
    }
}

/// The measured robot state, at the controller's rate.
#[repr(C)]
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable,
)]
#[type_name("glide::RobotState/v2")]
pub struct RobotState {
    /// Origin: the frame behind the newest command device-io acted on this cycle;
    /// `input_received_ns` is when it took that command, `publish_ns` when this state went out.
    pub stamp: Stamp,
    /// A [`RobotMode`] wire value.
    pub mode: u32,
    /// The controller's safety mode, as the driver reports it (UR's numbering).
    pub safety_mode: u32,
    /// The controller's own clock, seconds.
    pub controller_time_s: f64,
    /// Measured joint positions, joints 1–6, radians.
    pub q_rad: [f64; 6],
    /// Measured joint speeds, joints 1–6, rad/s.
    pub qd_rad_s: [f64; 6],
    /// TCP position in the base frame, metres.
    pub tcp_in_base_m: [f64; 3],
    /// TCP rotation → base, Rodrigues vector, radians.
    pub tcp_rotation_base: [f64; 3],
    /// TCP linear velocity in the base frame, m/s.
    pub tcp_velocity_base_m_s: [f64; 3],
    /// Monotonic time the first command derived from frame `stamp.origin_seq` left device-io
    /// for the controller, ns (0: none has). Commands go out the moment they arrive, between
    /// controller cycles, so this is earlier than `stamp.publish_ns`.
    pub origin_command_sent_ns: u64,
}

/// The supervisor's command to the wearable.
#[repr(C)]
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable,
)]
#[type_name("glide::WearableCommand/v2")]
pub struct WearableCommand {
    /// Origin: the frame of the hand observation used.
    pub stamp: Stamp,
    /// Servo angle targets (lower, upper), radians, within the servos' range.
    pub servo_angle_rad: [f64; 2],
    /// Vibration motors (left, right): 1 on, 0 off.
    pub motor_on: [u8; 2],
    /// The [`SafetyMode`] wire value the motors express.
    pub mode: u8,
    /// 1 while the supervisor holds FDCM (both motors then run, whatever the mode).
    pub fdcm: u8,
    /// Padding, always 0.
    pub reserved: [u8; 4],
}

/// The robot link as device-io sees it, published every cycle and, while the link is down,
/// every controller period: what the health view shows of the robot side. A new message type
/// (no existing layout changed).
#[repr(C)]
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable,
)]
#[type_name("glide::RobotLink/v1")]
pub struct RobotLink {
    /// `seq` counts publications; no origin frame.
    pub stamp: Stamp,
    /// 1 while the controller's states arrive, 0 while the link is down (reconnecting).
    pub connected: u8,
    /// Padding.
    pub reserved: [u8; 3],
    /// device-io's own [`fdcm_reason`] bits about the link: `ROBOT_LINK_SLOW` for a slow
    /// stream or a wrong clock, `STARTING` while a new connection's stream is being watched.
    pub link_fault: u32,
    /// When `connected` last changed (or device-io started), `CLOCK_MONOTONIC` ns.
    pub since_ns: u64,
    /// The controller's software version (major, minor, bugfix, build); all 0 when not known
    /// (not yet connected, or the arm simulated inside device-io).
    pub controller_version: [u32; 4],
    /// The controller's state rate measured over the last second, Hz.
    pub state_rate_hz: f64,
}

/// What the wearable reports back.
#[repr(C)]
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable,
)]
#[type_name("glide::WearableState/v1")]
pub struct WearableState {
    /// `publish_ns` is when device-io received it.
    pub stamp: Stamp,
    /// Servo angles reached (lower, upper), radians; a measurement only while `link_up` is 1
    /// (0 otherwise).
    pub servo_angle_rad: [f64; 2],
    /// Vibration motors (left, right) as the device drives them.
    pub motor_on: [u8; 2],
    /// 1 while the link to the device is up.
    pub link_up: u8,
    /// Padding, always 0.
    pub reserved: [u8; 1],
    /// The device's firmware version.
    pub firmware_version: u32,
    /// Fault bits reported by the device.
    pub faults: u32,
    /// Padding, always 0.
    pub reserved2: u32,
}

/// Why the watchdog forces FDCM.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OverrideCause {
    /// Nothing: the override is released.
    None = 0,
    /// A stage missed its heartbeat deadline.
    MissedDeadline = 1,
    /// A stage's node was reported dead.
    Dead = 2,
    /// A stage's process exited.
    Exited = 3,
    /// Stages are starting and not all have been healthy for the hold time.
    Starting = 4,
    /// The pipeline is shutting down.
    ShuttingDown = 5,
}

/// The watchdog's override, published on every change and periodically.
#[repr(C)]
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable,
)]
#[type_name("glide::Override/v1")]
pub struct Override {
    /// No origin frame.
    pub stamp: Stamp,
    /// 1 while FDCM is forced.
    pub force_fdcm: u8,
    /// Padding, always 0.
    pub reserved: [u8; 3],
    /// The [`crate::StageId`] wire value of the stage that caused it (0: none).
    pub stage: u32,
    /// An [`OverrideCause`] wire value.
    pub cause: u32,
    /// Padding, always 0.
    pub reserved2: u32,
    /// When the override was raised, ns (0 when released).
    pub since_ns: u64,
}

/// A stage's health report, published with each heartbeat notification.
#[repr(C)]
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable,
)]
#[type_name("glide::Heartbeat/v3")]
pub struct Heartbeat {
    /// `seq` counts heartbeats; no origin frame.
    pub stamp: Stamp,
    /// The [`crate::StageId`] wire value.
    pub stage: u32,
    /// The stage's process id.
    pub pid: u32,
    /// Inputs processed since start (frames for the camera and detector).
    pub processed: u64,
    /// Inputs dropped since start (malformed, late or failed).
    pub dropped: u64,
    /// Outputs that met the stage's success criterion (e.g. frames with the marker found).
    pub succeeded: u64,
    /// Heap allocations since start (0 when the stage does not count them).
    pub allocations: u64,
    /// Samples loaned from iceoryx2 since start; iceoryx2 0.10 allocates once per loan, so
    /// `allocations - loans` is what the stage's own code allocated.
    pub loans: u64,
    /// Journal writes that failed since start (a full disk): the stage's record of what it did
    /// is at risk, said here because the log beside the journal may not take it either.
    pub journal_failed_writes: u64,
    /// Journal lines held in memory now, not yet written.
    pub journal_pending: u32,
    /// Journal lines lost for want of room in memory since start.
    pub journal_lost: u32,
}

/// A stage's state as the watchdog sees it.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StageState {
    /// Launched (or about to be); no heartbeat yet.
    Starting = 1,
    /// Heartbeats within the deadline.
    Healthy = 2,
    /// Alive but its heartbeat is overdue (missed deadline): hung, stopped or slow.
    Late = 3,
    /// Exited or killed; waiting out its back-off before the next start.
    BackingOff = 4,
    /// Exited with success on its own (e.g. its source ended); not restarted.
    Finished = 5,
    /// Being stopped by the watchdog.
    Stopping = 6,
}

impl StageState {
    /// The state with this wire value, if any.
    pub fn from_u32(value: u32) -> Option<Self> {
        [
            Self::Starting,
            Self::Healthy,
            Self::Late,
            Self::BackingOff,
            Self::Finished,
            Self::Stopping,
        ]
        .into_iter()
        .find(|s| *s as u32 == value)
    }

    /// A short name for logs and the health view.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Starting => "starting",
            Self::Healthy => "healthy",
            Self::Late => "late",
            Self::BackingOff => "backing-off",
            Self::Finished => "finished",
            Self::Stopping => "stopping",
        }
    }
}

/// One supervised stage in [`PipelineStatus`].
#[repr(C)]
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable,
)]
#[type_name("glide::StageStatus/v1")]
pub struct StageStatus {
    /// The [`crate::StageId`] wire value (0: unused slot).
    pub stage: u32,
    /// A [`StageState`] wire value.
    pub state: u32,
    /// The stage's process id (0 while not running).
    pub pid: u32,
    /// Restarts since the watchdog started.
    pub restarts: u32,
    /// Deadline misses since the watchdog started (one per overdue episode).
    pub deadline_misses: u64,
    /// Age of the newest heartbeat when the status was published, ns (`u64::MAX`: none yet).
    pub last_heartbeat_age_ns: u64,
    /// Back-off before the next start, ns (0 when none is pending).
    pub backoff_ns: u64,
    /// Heap allocations the stage reported in its newest heartbeat.
    pub allocations: u64,
}

/// The number of supervised stages a [`PipelineStatus`] carries (every stage but the watchdog).
pub const SUPERVISED_STAGES: usize = 5;

/// The watchdog's view of the pipeline, published a few times a second for the health view.
#[repr(C)]
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable,
)]
#[type_name("glide::PipelineStatus/v1")]
pub struct PipelineStatus {
    /// `publish_ns` is when the ages below were taken; no origin frame.
    pub stamp: Stamp,
    /// The watchdog's process id.
    pub watchdog_pid: u32,
    /// Padding, always 0.
    pub reserved: u32,
    /// The override the watchdog publishes.
    pub override_: Override,
    /// The supervised stages, in pipeline order.
    pub stages: [StageStatus; SUPERVISED_STAGES],
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gray_header(w: u32, h: u32, stride: u32, len: u64) -> FrameHeader {
        FrameHeader {
            width_px: w,
            height_px: h,
            row_stride_bytes: stride,
            pixel_format: PixelFormat::Gray8 as u32,
            payload_len_bytes: len,
            ..FrameHeader::default()
        }
    }

    #[test]
    fn frame_header_validation() {
        assert_eq!(
            gray_header(640, 480, 640, 640 * 480).validate(640 * 480),
            Ok(PixelFormat::Gray8)
        );
        // The last row needs no padding after it.
        assert!(gray_header(4, 2, 8, 12).validate(12).is_ok());
        assert!(matches!(
            gray_header(640, 480, 640, 640 * 480).validate(1000),
            Err(FrameHeaderError::PayloadTooShort { .. })
        ));
        assert!(matches!(
            gray_header(640, 480, 320, 640 * 480).validate(640 * 480),
            Err(FrameHeaderError::StrideTooShort { .. })
        ));
        assert!(matches!(
            gray_header(0, 480, 640, 0).validate(0),
            Err(FrameHeaderError::Empty { .. })
        ));
        let mut bad = gray_header(4, 4, 4, 16);
        bad.pixel_format = 77;
        assert_eq!(
            bad.validate(16),
            Err(FrameHeaderError::UnknownPixelFormat(77))
        );
        let mut bgr = gray_header(4, 4, 12, 48);
        bgr.pixel_format = PixelFormat::Bgr8 as u32;
        assert_eq!(bgr.validate(48), Ok(PixelFormat::Bgr8));
        assert!(bgr.validate(47).is_err());
    }

    #[test]
    fn usable_needs_visible_and_finite() {
        let mut obs = HandObservation {
            visible: 1,
            status: ObservationStatus::Visible as u32,
            ..HandObservation::default()
        };
        assert!(obs.is_usable());
        obs.hand_in_base_m[1] = f64::NAN;
        assert!(!obs.is_usable());
        obs.hand_in_base_m[1] = 0.0;
        obs.status = 42;
        assert!(!obs.is_usable());
        obs.status = 0;
        obs.visible = 0;
        assert!(!obs.is_usable());
    }
}
