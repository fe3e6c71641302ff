//! What a person looks at: the workcell as a 3D scene and the safety chain's numbers as plots,
//! made from the pipeline's messages in Foxglove's well-known schemas. No IPC here:
//! `glide-record` feeds [`View`] what it reads off the services and writes what comes out
//! into the recording and to the live view (`--live-port`), the same channels in both.
//!
//! - [`SCENE_TOPIC`] (`foxglove.SceneUpdate`): the arm's link capsules at the measured joint
//!   positions, coloured by the safety mode; the tracked hand point; the true forearm and hand
//!   (the simulated workcell's ground truth, where there is one); the closest points of arm and
//!   person and the line between them; the TCP's recent path; the reference marker; the
//!   camera's frustum from the extrinsics and intrinsics.
//! - [`TF_TOPIC`] (`foxglove.FrameTransforms`): `base` → each joint, the flange and the camera.
//! - [`PLOT_SAFETY_TOPIC`], [`PLOT_HAND_TOPIC`], [`PLOT_LATENCY_TOPIC`] (JSON): the separation,
//!   the thresholds in force, the mode and FDCM reasons; the inclinations against their band;
//!   every hop's latency ([`Hops`], which `glide-report --plots` uses too).

use std::collections::VecDeque;

use foxglove::Encode;
use foxglove::messages::{
    Color, CompressedImage, CubePrimitive, CylinderPrimitive, FrameTransform, FrameTransforms,
    LinePrimitive, Point3, Pose, Quaternion, SceneEntity, SceneUpdate, SpherePrimitive, Timestamp,
    Vector3 as FgVector3,
};
use glide_separation::ArmBody;

use crate::format::{Topic, decode};
use ipc_types::{
    GroundTruth, HandObservation, RobotCommand, RobotState, SafetyMode, SafetyState, fdcm_reason,
};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use serde_json::json;

/// The 3D scene's channel.
pub const SCENE_TOPIC: &str = "/view/scene";
/// The frames' channel.
pub const TF_TOPIC: &str = "/view/tf";
/// Separation, thresholds, mode and FDCM reasons, each safety state (JSON).
pub const PLOT_SAFETY_TOPIC: &str = "/plot/safety";
/// The marker's inclinations against targets and band, each visible observation (JSON).
pub const PLOT_HAND_TOPIC: &str = "/plot/hand";
/// Each hop's latency, as each new camera frame passes it (JSON).
pub const PLOT_LATENCY_TOPIC: &str = "/plot/latency";
/// The plot channels and the JSON schema of each.
pub const PLOT_TOPICS: [(&str, &str); 3] = [
    (
        PLOT_SAFETY_TOPIC,
        r#"{"type":"object","properties":{"d_ro_m":{"type":"number"},"fdcm_threshold_m":{"type":"number"},"protective_distance_m":{"type":"number"},"d_at_m":{"type":"number"},"d_act_m":{"type":"number"},"mode":{"type":"integer"},"fdcm":{"type":"integer"},"fdcm_reason":{"type":"integer"},"fdcm_reasons":{"type":"string"},"speed_scale":{"type":"number"}}}"#,
    ),
    (
        PLOT_HAND_TOPIC,
        r#"{"type":"object","properties":{"inclination_x_deg":{"type":"number"},"inclination_y_deg":{"type":"number"},"target_x_deg":{"type":"number"},"target_y_deg":{"type":"number"},"band_deg":{"type":"number"},"reprojection_error_px":{"type":"number"}}}"#,
    ),
    (
        PLOT_LATENCY_TOPIC,
        r#"{"type":"object","properties":{"hop":{"type":"string"},"latency_ms":{"type":"number"}}}"#,
    ),
];
/// The scene is redrawn at most this often (the robot states come at 500 Hz; a person sees 30).
pub const SCENE_PERIOD_NS: u64 = 33_000_000;
/// How much of the TCP's path the scene shows, scene updates.
const TCP_PATH_POINTS: usize = 300;

/// The hops of the safety chain whose latency the stamps give: for the stages that run at the
/// robot's rate (and reuse a frame's hand many cycles), the first message made from each new
/// camera frame.
#[derive(Debug, Default)]
pub struct Hops {
    safety_frame: u64,
    command_frame: u64,
}

/// What each hop is called, in chain order ([`Hops`] returns them by index).
pub const HOP_NAMES: [&str; 4] = [
    "frame -> hand (detector)",
    "hand -> safety (supervisor)",
    "safety -> command (control)",
    "capture -> command (end to end)",
];

fn ms_between(input_ns: u64, publish_ns: u64) -> Option<f64> {
    (input_ns != 0 && publish_ns >= input_ns).then(|| (publish_ns - input_ns) as f64 * 1e-6)
}

impl Hops {
    /// The detector's hop (index 0), ms.
    pub fn hand(&mut self, h: &HandObservation) -> Vec<(usize, f64)> {
        ms_between(h.stamp.input_publish_ns, h.stamp.publish_ns)
            .map(|ms| (0, ms))
            .into_iter()
            .collect()
    }

    /// The supervisor's hop (index 1) when `s` is the first of its frame, ms.
    pub fn safety(&mut self, s: &SafetyState) -> Vec<(usize, f64)> {
        if s.stamp.origin_seq == self.safety_frame {
            return Vec::new();
        }
        self.safety_frame = s.stamp.origin_seq;
        ms_between(s.stamp.input_publish_ns, s.stamp.publish_ns)
            .map(|ms| (1, ms))
            .into_iter()
            .collect()
    }

    /// Control's hop (index 2) and capture → command (3) when `c` is the first of its frame, ms.
    pub fn command(&mut self, c: &RobotCommand) -> Vec<(usize, f64)> {
        if c.stamp.origin_seq == self.command_frame {
            return Vec::new();
        }
        self.command_frame = c.stamp.origin_seq;
        [
            (2, ms_between(c.stamp.input_publish_ns, c.stamp.publish_ns)),
            (3, ms_between(c.stamp.origin_capture_ns, c.stamp.publish_ns)),
        ]
        .into_iter()
        .filter_map(|(i, ms)| ms.map(|ms| (i, ms)))
        .collect()
    }
}

/// The workcell's fixed parts as the view draws them (from the workcell file).
#[derive(Debug, Clone)]
pub struct Workcell {
    /// The arm's body model.
    pub arm: ArmBody,
    /// `T_B^C`, when the extrinsics could be read.
    pub camera_in_base: Option<Isometry3<f64>>,
    /// The camera's field of view as the half-extents of the image at 1 m depth (x, y), from
    /// the intrinsics.
    pub frustum_half_at_1m: Option<(f64, f64)>,
    /// The reference marker's pose in the base frame and its side, metres.
    pub reference_marker: Option<(Isometry3<f64>, f64)>,
    /// The person model's forearm and hand radii, metres.
    pub person_radii_m: (f64, f64),
    /// `d_AT` and `d_ACT`, metres.
    pub d_at_m: f64,
    pub d_act_m: f64,
    /// The inclination targets (x, y) and band, radians.
    pub inclination_target_rad: (f64, f64),
    pub inclination_band_rad: f64,
}

/// One message for the view's channels.
#[derive(Debug, Clone)]
pub enum ViewMessage {
    /// On [`SCENE_TOPIC`].
    Scene(SceneUpdate),
    /// On [`TF_TOPIC`].
    Transforms(FrameTransforms),
    /// On the plot channel named.
    Plot(&'static str, serde_json::Value),
    /// A camera frame on [`crate::frames::CAMERA_TOPIC`].
    Image(CompressedImage),
}

/// One of the view's channels: its topic, schema and encoding.
#[derive(Debug, Clone)]
pub struct ViewChannel {
    /// The topic.
    pub topic: &'static str,
    /// The schema's name, encoding and data (Foxglove's protobuf descriptors, or a JSON schema).
    pub schema: foxglove::Schema,
    /// The messages' encoding ("protobuf" or "json").
    pub message_encoding: &'static str,
}

/// Every channel of the view.
pub fn view_channels() -> Vec<ViewChannel> {
    let protobuf = |topic, schema: Option<foxglove::Schema>| {
        schema.map(|schema| ViewChannel {
            topic,
            schema,
            message_encoding: "protobuf",
        })
    };
    let mut all: Vec<ViewChannel> = [
        protobuf(SCENE_TOPIC, SceneUpdate::get_schema()),
        protobuf(TF_TOPIC, FrameTransforms::get_schema()),
        protobuf(crate::frames::CAMERA_TOPIC, CompressedImage::get_schema()),
    ]
    .into_iter()
    .flatten()
    .collect();
    for (topic, schema) in PLOT_TOPICS {
        all.push(ViewChannel {
            topic,
            schema: foxglove::Schema::new(
                format!("glide{}", topic.replace('/', ".")),
                "jsonschema",
                schema.as_bytes(),
            ),
            message_encoding: "json",
        });
    }
    all
}

impl ViewMessage {
    /// The channel it goes on.
    pub fn topic(&self) -> &'static str {
        match self {
            ViewMessage::Scene(_) => SCENE_TOPIC,
            ViewMessage::Transforms(_) => TF_TOPIC,
            ViewMessage::Plot(topic, _) => topic,
            ViewMessage::Image(_) => crate::frames::CAMERA_TOPIC,
        }
    }

    /// Its bytes in its channel's encoding.
    pub fn encode(&self) -> Vec<u8> {
        let mut buf = Vec::new();
        // Encoding into a Vec cannot run out of room, the only way prost's encoding fails.
        let _ = match self {
            ViewMessage::Scene(m) => m.encode(&mut buf),
            ViewMessage::Transforms(m) => m.encode(&mut buf),
            ViewMessage::Image(m) => m.encode(&mut buf),
            ViewMessage::Plot(_, v) => {
                buf = v.to_string().into_bytes();
                Ok(())
            }
        };
        buf
    }
}

/// Turns the pipeline's messages into the view's.
#[derive(Debug)]
pub struct View {
    cell: Workcell,
    hops: Hops,
    safety: Option<SafetyState>,
    truth: Option<GroundTruth>,
    tcp_path: VecDeque<Vector3<f64>>,
    last_scene_ns: u64,
}

fn timestamp(t_ns: u64) -> Option<Timestamp> {
    Some(Timestamp::new(
        (t_ns / 1_000_000_000) as u32,
        (t_ns % 1_000_000_000) as u32,
    ))
}

fn point(v: &Vector3<f64>) -> Point3 {
    Point3 {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

fn pose(iso: &Isometry3<f64>) -> Option<Pose> {
    let q = iso.rotation.quaternion();
    Some(Pose {
        position: Some(FgVector3 {
            x: iso.translation.x,
            y: iso.translation.y,
            z: iso.translation.z,
        }),
        orientation: Some(Quaternion {
            x: q.i,
            y: q.j,
            z: q.k,
            w: q.w,
        }),
    })
}

fn colour(r: f64, g: f64, b: f64, a: f64) -> Option<Color> {
    Some(Color { r, g, b, a })
}

/// The arm's colour in a safety mode: grey free, amber avoiding, red in FDCM.
fn mode_colour(mode: u8) -> Option<Color> {
    match SafetyMode::from_u8(mode) {
        Some(SafetyMode::Free) => colour(0.6, 0.65, 0.7, 0.9),
        Some(SafetyMode::Avoid) => colour(1.0, 0.7, 0.1, 0.9),
        _ => colour(0.9, 0.15, 0.1, 0.9),
    }
}

/// A capsule as a cylinder and two spheres.
fn capsule(
    entity: &mut SceneEntity,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    radius_m: f64,
    color: Option<Color>,
) {
    let axis = b - a;
    let length = axis.norm();
    let rotation = UnitQuaternion::rotation_between(&Vector3::z(), &axis).unwrap_or_else(|| {
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
    });
    let middle = Isometry3::from_parts(((a + b) / 2.0).into(), rotation);
    let d = 2.0 * radius_m;
    if length > 1e-6 {
        entity.cylinders.push(CylinderPrimitive {
            pose: pose(&middle),
            size: Some(FgVector3 {
                x: d,
                y: d,
                z: length,
            }),
            bottom_scale: 1.0,
            top_scale: 1.0,
            color,
        });
    }
    for end in [a, b] {
        entity.spheres.push(SpherePrimitive {
            pose: pose(&Isometry3::translation(end.x, end.y, end.z)),
            size: Some(FgVector3 { x: d, y: d, z: d }),
            color,
        });
    }
}

fn line(
    points: Vec<Point3>,
    thickness_px: f64,
    color: Option<Color>,
    strip: bool,
) -> LinePrimitive {
    LinePrimitive {
        // LINE_STRIP = 0, LINE_LIST = 2 in foxglove.LinePrimitive.Type.
        r#type: if strip { 0 } else { 2 },
        pose: pose(&Isometry3::identity()),
        thickness: thickness_px,
        scale_invariant: true,
        points,
        color,
        colors: Vec::new(),
        indices: Vec::new(),
    }
}

fn entity(id: &str, t_ns: u64) -> SceneEntity {
    SceneEntity {
        timestamp: timestamp(t_ns),
        frame_id: "base".into(),
        id: id.into(),
        frame_locked: true,
        ..SceneEntity::default()
    }
}

impl View {
    /// A view of the workcell `cell`.
    pub fn new(cell: Workcell) -> Self {
        Self {
            cell,
            hops: Hops::default(),
            safety: None,
            truth: None,
            tcp_path: VecDeque::new(),
            last_scene_ns: 0,
        }
    }

    /// A recorded or live message of `topic` published at `t_ns`: what it adds to the view.
    pub fn observe(&mut self, topic: Topic, bytes: &[u8], t_ns: u64) -> Vec<ViewMessage> {
        match topic {
            Topic::Hand => decode::<HandObservation>(topic, bytes)
                .map(|h| self.on_hand(&h))
                .unwrap_or_default(),
            Topic::Safety => decode::<SafetyState>(topic, bytes)
                .map(|s| self.on_safety(&s))
                .unwrap_or_default(),
            Topic::RobotCommand => decode::<RobotCommand>(topic, bytes)
                .map(|c| self.on_command(&c))
                .unwrap_or_default(),
            Topic::RobotState => decode::<RobotState>(topic, bytes)
                .map(|r| self.on_robot_state(&r, t_ns))
                .unwrap_or_default(),
            Topic::GroundTruth => {
                if let Ok(g) = decode::<GroundTruth>(topic, bytes) {
                    self.on_truth(&g);
                }
                Vec::new()
            }
            _ => Vec::new(),
        }
    }

    fn latency(hops: Vec<(usize, f64)>) -> Vec<ViewMessage> {
        hops.into_iter()
            .map(|(i, ms)| {
                ViewMessage::Plot(
                    PLOT_LATENCY_TOPIC,
                    json!({ "hop": HOP_NAMES[i], "latency_ms": ms }),
                )
            })
            .collect()
    }

    /// A hand observation: its hop, and its inclinations when the marker was seen.
    pub fn on_hand(&mut self, h: &HandObservation) -> Vec<ViewMessage> {
        let mut out = Self::latency(self.hops.hand(h));
        if h.visible == 1 {
            let c = &self.cell;
            out.push(ViewMessage::Plot(
                PLOT_HAND_TOPIC,
                json!({
                    "inclination_x_deg": h.inclination_x_rad.to_degrees(),
                    "inclination_y_deg": h.inclination_y_rad.to_degrees(),
                    "target_x_deg": c.inclination_target_rad.0.to_degrees(),
                    "target_y_deg": c.inclination_target_rad.1.to_degrees(),
                    "band_deg": c.inclination_band_rad.to_degrees(),
                    "reprojection_error_px": h.reprojection_error_px,
                }),
            ));
        }
        out
    }

    /// A safety state: its numbers, and it colours the next scene.
    pub fn on_safety(&mut self, s: &SafetyState) -> Vec<ViewMessage> {
        self.safety = Some(*s);
        let mut out = Self::latency(self.hops.safety(s));
        let known = s.separation_known == 1;
        let num = |v: f64| {
            if known && v.is_finite() {
                json!(v)
            } else {
                serde_json::Value::Null
            }
        };
        out.push(ViewMessage::Plot(
            PLOT_SAFETY_TOPIC,
            json!({
                "d_ro_m": num(s.d_ro_m),
                "fdcm_threshold_m": num(s.fdcm_threshold_m),
                "protective_distance_m": num(s.protective_distance_m),
                "d_at_m": self.cell.d_at_m,
                "d_act_m": self.cell.d_act_m,
                "mode": s.mode,
                "fdcm": s.fdcm,
                "fdcm_reason": s.fdcm_reason,
                "fdcm_reasons": fdcm_reason::describe(s.fdcm_reason),
                "speed_scale": num(s.speed_scale),
            }),
        ));
        out
    }

    /// A robot command: its hops.
    pub fn on_command(&mut self, c: &RobotCommand) -> Vec<ViewMessage> {
        Self::latency(self.hops.command(c))
    }

    /// The simulated workcell's truth: the true person in the next scene.
    pub fn on_truth(&mut self, g: &GroundTruth) {
        self.truth = Some(*g);
    }

    /// A robot state: at most every [`SCENE_PERIOD_NS`], the frames and the scene at its joints.
    pub fn on_robot_state(&mut self, r: &RobotState, t_ns: u64) -> Vec<ViewMessage> {
        if t_ns < self.last_scene_ns + SCENE_PERIOD_NS || !r.q_rad.iter().all(|q| q.is_finite()) {
            return Vec::new();
        }
        self.last_scene_ns = t_ns;
        let frames = self.cell.arm.arm().joint_frames(&r.q_rad);
        let mut transforms = FrameTransforms::default();
        let child_names = [
            "joint_1", "joint_2", "joint_3", "joint_4", "joint_5", "joint_6", "flange",
        ];
        for (name, frame) in child_names.iter().zip(frames.iter()) {
            transforms.transforms.push(transform(t_ns, name, frame));
        }
        if let Some(camera) = &self.cell.camera_in_base {
            transforms
                .transforms
                .push(transform(t_ns, "camera", camera));
        }

        let mode = self.safety.map_or(0, |s| s.mode);
        let mut arm = entity("arm", t_ns);
        for c in self.cell.arm.capsules(&r.q_rad).capsules {
            capsule(&mut arm, &c.a, &c.b, c.radius_m, mode_colour(mode));
        }
        let mut scene = SceneUpdate {
            deletions: Vec::new(),
            entities: vec![arm],
        };

        let tcp = Vector3::from(r.tcp_in_base_m);
        if tcp.iter().all(|v| v.is_finite()) {
            self.tcp_path.push_back(tcp);
            if self.tcp_path.len() > TCP_PATH_POINTS {
                self.tcp_path.pop_front();
            }
        }
        let mut path = entity("tcp_path", t_ns);
        path.lines.push(line(
            self.tcp_path.iter().map(point).collect(),
            2.0,
            colour(0.1, 0.3, 1.0, 1.0),
            true,
        ));
        scene.entities.push(path);

        let mut person = entity("person", t_ns);
        if let Some(s) = self.safety.filter(|s| s.separation_known == 1) {
            let (hand, arm_point, person_point) = (
                Vector3::from(s.hand_in_base_m),
                Vector3::from(s.arm_point_base_m),
                Vector3::from(s.person_point_base_m),
            );
            let dot = |p: &Vector3<f64>, c| SpherePrimitive {
                pose: pose(&Isometry3::translation(p.x, p.y, p.z)),
                size: Some(FgVector3 {
                    x: 0.03,
                    y: 0.03,
                    z: 0.03,
                }),
                color: c,
            };
            person.spheres.push(dot(&hand, colour(0.0, 0.7, 0.0, 1.0)));
            person.spheres.push(dot(&arm_point, mode_colour(mode)));
            person.spheres.push(dot(&person_point, mode_colour(mode)));
            person.lines.push(line(
                vec![point(&arm_point), point(&person_point)],
                3.0,
                mode_colour(mode),
                false,
            ));
        }
        if let Some(g) = self.truth {
            let (elbow, wrist, tips) = (
                Vector3::from(g.elbow_in_base_m),
                Vector3::from(g.wrist_in_base_m),
                Vector3::from(g.fingertips_in_base_m),
            );
            if [elbow, wrist, tips]
                .iter()
                .all(|v| v.iter().all(|x| x.is_finite()))
                && elbow != wrist
            {
                let (forearm_r, hand_r) = self.cell.person_radii_m;
                capsule(
                    &mut person,
                    &elbow,
                    &wrist,
                    forearm_r,
                    colour(0.95, 0.8, 0.65, 0.6),
                );
                capsule(
                    &mut person,
                    &wrist,
                    &tips,
                    hand_r,
                    colour(0.95, 0.8, 0.65, 0.6),
                );
            }
        }
        scene.entities.push(person);

        let mut fixed = entity("workcell", t_ns);
        if let Some((marker, side)) = &self.cell.reference_marker {
            fixed.cubes.push(CubePrimitive {
                pose: pose(marker),
                size: Some(FgVector3 {
                    x: *side,
                    y: *side,
                    z: 0.002,
                }),
                color: colour(0.1, 0.1, 0.1, 1.0),
            });
        }
        if let (Some(camera), Some((hx, hy))) =
            (&self.cell.camera_in_base, self.cell.frustum_half_at_1m)
        {
            // The image's corners at 1 m (the camera looks along its z), joined to the centre.
            let depth = 1.0;
            let corner = |sx: f64, sy: f64| {
                camera * nalgebra::Point3::new(sx * hx * depth, sy * hy * depth, depth)
            };
            let eye = camera * nalgebra::Point3::origin();
            let corners = [
                corner(-1.0, -1.0),
                corner(1.0, -1.0),
                corner(1.0, 1.0),
                corner(-1.0, 1.0),
            ];
            let mut segments = Vec::new();
            for (i, c) in corners.iter().enumerate() {
                segments.extend([
                    point(&eye.coords),
                    point(&c.coords),
                    point(&c.coords),
                    point(&corners[(i + 1) % 4].coords),
                ]);
            }
            fixed
                .lines
                .push(line(segments, 1.5, colour(0.2, 0.2, 0.2, 1.0), false));
        }
        scene.entities.push(fixed);
        vec![
            ViewMessage::Transforms(transforms),
            ViewMessage::Scene(scene),
        ]
    }
}

fn transform(t_ns: u64, child: &str, frame: &Isometry3<f64>) -> FrameTransform {
    let q = frame.rotation.quaternion();
    FrameTransform {
        timestamp: timestamp(t_ns),
        parent_frame_id: "base".into(),
        child_frame_id: child.into(),
        translation: Some(FgVector3 {
            x: frame.translation.x,
            y: frame.translation.y,
            z: frame.translation.z,
        }),
        rotation: Some(Quaternion {
            x: q.i,
            y: q.j,
            z: q.k,
            w: q.w,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glide_separation::ArmBodyParams;
    use glide_ur10::{LinkOffsets, Ur10};
    use ipc_types::Stamp;

    fn cell() -> Workcell {
        let params = ArmBodyParams {
            base_radius_m: 0.09,
            shoulder_radius_m: 0.09,
            upper_arm_radius_m: 0.06,
            elbow_radius_m: 0.07,
            forearm_radius_m: 0.05,
            wrist_radius_m: 0.05,
            tool_radius_m: 0.04,
            tool_length_m: 0.1,
            buffer_m: 0.0,
        };
        Workcell {
            arm: ArmBody::new(Ur10::cb3(), LinkOffsets::ur10_cb3(), params),
            camera_in_base: Some(Isometry3::translation(1.4, 0.0, 1.0)),
            frustum_half_at_1m: Some((0.6, 0.35)),
            reference_marker: Some((Isometry3::identity(), 0.1)),
            person_radii_m: (0.04, 0.05),
            d_at_m: 0.3,
            d_act_m: 0.1,
            inclination_target_rad: (0.35, 0.7),
            inclination_band_rad: 0.087,
        }
    }

    fn stamp(origin_seq: u64, capture: u64, input: u64, publish: u64) -> Stamp {
        Stamp {
            seq: 1,
            origin_seq,
            origin_capture_ns: capture,
            input_publish_ns: input,
            input_received_ns: input,
            publish_ns: publish,
        }
    }

    #[test]
    fn a_hop_counts_the_first_message_of_each_frame() {
        let mut hops = Hops::default();
        let s = |seq, publish| SafetyState {
            stamp: stamp(seq, 1_000_000, 2_000_000, publish),
            ..SafetyState::default()
        };
        assert_eq!(hops.safety(&s(1, 3_000_000)), vec![(1, 1.0)]);
        assert!(
            hops.safety(&s(1, 5_000_000)).is_empty(),
            "the same frame's hand again"
        );
        assert_eq!(hops.safety(&s(2, 2_500_000)), vec![(1, 0.5)]);
        let c = RobotCommand {
            stamp: stamp(2, 1_000_000, 2_500_000, 4_000_000),
            ..RobotCommand::default()
        };
        assert_eq!(hops.command(&c), vec![(2, 1.5), (3, 3.0)]);
        let no_input = HandObservation {
            stamp: stamp(3, 0, 0, 4_000_000),
            ..HandObservation::default()
        };
        assert!(hops.hand(&no_input).is_empty());
    }

    #[test]
    fn the_scene_draws_the_arm_the_person_and_the_separation_at_scene_rate() {
        let mut view = View::new(cell());
        let safety = SafetyState {
            mode: 2,
            separation_known: 1,
            d_ro_m: 0.2,
            hand_in_base_m: [0.8, 0.0, 0.3],
            arm_point_base_m: [0.6, 0.0, 0.4],
            person_point_base_m: [0.78, 0.0, 0.32],
            ..SafetyState::default()
        };
        let plots = view.on_safety(&safety);
        assert!(plots.iter().any(|m| matches!(m, ViewMessage::Plot(PLOT_SAFETY_TOPIC, v) if v["d_ro_m"] == 0.2 && v["mode"] == 2)));
        let state = RobotState {
            q_rad: [0.0, -1.57, 1.57, -1.57, -1.57, 0.0],
            tcp_in_base_m: [0.6, 0.2, 0.4],
            ..RobotState::default()
        };
        let out = view.on_robot_state(&state, 1_000_000_000);
        let Some(ViewMessage::Scene(scene)) =
            out.iter().find(|m| matches!(m, ViewMessage::Scene(_)))
        else {
            panic!("no scene: {out:?}")
        };
        let arm = scene.entities.iter().find(|e| e.id == "arm").expect("arm");
        assert_eq!(arm.cylinders.len(), 9);
        assert_eq!(arm.cylinders[0].color, mode_colour(2));
        let person = scene
            .entities
            .iter()
            .find(|e| e.id == "person")
            .expect("person");
        assert_eq!(person.lines[0].points.len(), 2, "the separation line");
        let Some(ViewMessage::Transforms(tf)) = out.first() else {
            panic!("no frames")
        };
        assert_eq!(
            tf.transforms.len(),
            8,
            "six joints, the flange and the camera"
        );
        assert!(
            view.on_robot_state(&state, 1_010_000_000).is_empty(),
            "10 ms later: not yet"
        );
        assert_eq!(view.on_robot_state(&state, 1_040_000_000).len(), 2);
        // A NaN joint draws nothing rather than a broken arm.
        let bad = RobotState {
            q_rad: [f64::NAN; 6],
            ..state
        };
        assert!(view.on_robot_state(&bad, 2_000_000_000).is_empty());
    }
}
