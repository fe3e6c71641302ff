//! The UR10's body as capsules placed by forward kinematics from the measured joints: base,
//! shoulder, upper arm, elbow, forearm, the three wrist links and the tool.
//!
//! Each capsule runs along a stretch of the DH chain (`glide_ur10::Ur10::joint_frames`) with
//! the side steps of [`glide_ur10::LinkOffsets`]; the radii come from `[separation.arm]`. A
//! capsule is rigid with the link that the first `moved_by` joints carry, which is what
//! [`ArmBody::point_jacobian`] uses.

use nalgebra::{Matrix3x6, Vector3};
use serde::Deserialize;

use glide_ur10::{LinkOffsets, Ur10};

use crate::geometry::Capsule;
use crate::params::{ParamError, check_range};

/// One capsule of the arm. The wire value travels in `SafetyState::arm_link`.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ArmLink {
    /// From the floor to the shoulder joint.
    Base = 1,
    /// Along the shoulder axis to the upper arm.
    Shoulder = 2,
    /// The long upper-arm tube.
    UpperArm = 3,
    /// Along the elbow axis from the upper arm to the forearm.
    Elbow = 4,
    /// The long forearm tube.
    Forearm = 5,
    /// From the forearm along the wrist-1 axis.
    Wrist1 = 6,
    /// Wrist 2.
    Wrist2 = 7,
    /// Wrist 3, up to the flange.
    Wrist3 = 8,
    /// The tool on the flange (gripper), to the TCP and beyond to `tool_length_m`.
    Tool = 9,
}

impl ArmLink {
    /// Every link, base first.
    pub const ALL: [ArmLink; 9] = [
        ArmLink::Base,
        ArmLink::Shoulder,
        ArmLink::UpperArm,
        ArmLink::Elbow,
        ArmLink::Forearm,
        ArmLink::Wrist1,
        ArmLink::Wrist2,
        ArmLink::Wrist3,
        ArmLink::Tool,
    ];

    /// The link with this wire value, if any.
    pub fn from_u8(value: u8) -> Option<Self> {
        Self::ALL.into_iter().find(|l| *l as u8 == value)
    }

    /// A short name for logs and journals.
    pub fn as_str(self) -> &'static str {
        match self {
            ArmLink::Base => "base",
            ArmLink::Shoulder => "shoulder",
            ArmLink::UpperArm => "upper_arm",
            ArmLink::Elbow => "elbow",
            ArmLink::Forearm => "forearm",
            ArmLink::Wrist1 => "wrist1",
            ArmLink::Wrist2 => "wrist2",
            ArmLink::Wrist3 => "wrist3",
            ArmLink::Tool => "tool",
        }
    }

    /// How many joints (from joint 1) move this link.
    pub fn moved_by(self) -> usize {
        match self {
            ArmLink::Base => 0,
            ArmLink::Shoulder => 1,
            ArmLink::UpperArm => 2,
            ArmLink::Elbow | ArmLink::Forearm => 3,
            ArmLink::Wrist1 => 4,
            ArmLink::Wrist2 => 5,
            ArmLink::Wrist3 | ArmLink::Tool => 6,
        }
    }
}

/// `[separation.arm]`: the capsule radii, metres. Defaults in the shipped config come from
/// a published UR10 capsule set and NVIDIA cuRobo's UR10e sphere model (see the config's
/// comments); `buffer_m` is added to every radius.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmBodyParams {
    /// Base, metres.
    pub base_radius_m: f64,
    /// Shoulder, metres.
    pub shoulder_radius_m: f64,
    /// Upper arm, metres.
    pub upper_arm_radius_m: f64,
    /// Elbow, metres.
    pub elbow_radius_m: f64,
    /// Forearm, metres.
    pub forearm_radius_m: f64,
    /// Each wrist link, metres.
    pub wrist_radius_m: f64,
    /// The tool (gripper) around its axis, metres.
    pub tool_radius_m: f64,
    /// The tool's length from the flange along the flange's z axis, metres; the tool capsule
    /// reaches the TCP in any case.
    pub tool_length_m: f64,
    /// Added to every radius: the model's error and the arm's cables, metres.
    pub buffer_m: f64,
}

impl ArmBodyParams {
    /// Every radius and length finite and within `(0, 0.3]` m (the tool's length within
    /// `[0, 0.6]`, the buffer within `[0, 0.1]`).
    pub fn validate(&self, section: &str) -> Result<(), ParamError> {
        for (field, value) in [
            ("base_radius_m", self.base_radius_m),
            ("shoulder_radius_m", self.shoulder_radius_m),
            ("upper_arm_radius_m", self.upper_arm_radius_m),
            ("elbow_radius_m", self.elbow_radius_m),
            ("forearm_radius_m", self.forearm_radius_m),
            ("wrist_radius_m", self.wrist_radius_m),
            ("tool_radius_m", self.tool_radius_m),
        ] {
            check_range(
                section,
                field,
                value,
                1e-3,
                0.3,
                "a radius in metres from 0.001 to 0.3 (a UR10 link is 0.05 to 0.09)",
            )?;
        }
        check_range(
            section,
            "tool_length_m",
            self.tool_length_m,
            0.0,
            0.6,
            "metres from 0 to 0.6",
        )?;
        check_range(
            section,
            "buffer_m",
            self.buffer_m,
            0.0,
            0.1,
            "metres from 0 to 0.1",
        )?;
        Ok(())
    }
}

/// The arm's capsules at one configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmCapsules {
    /// One capsule per [`ArmLink::ALL`] entry, in that order.
    pub capsules: [Capsule; 9],
}

/// The arm's body model: kinematics, side offsets and radii.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmBody {
    arm: Ur10,
    offsets: LinkOffsets,
    params: ArmBodyParams,
}

impl ArmBody {
    /// The body of `arm` (with its tool offset) with `offsets` and `params`.
    pub fn new(arm: Ur10, offsets: LinkOffsets, params: ArmBodyParams) -> Self {
        Self {
            arm,
            offsets,
            params,
        }
    }

    /// The kinematics.
    pub fn arm(&self) -> &Ur10 {
        &self.arm
    }

    /// The capsules at `q_rad`.
    pub fn capsules(&self, q_rad: &[f64; 6]) -> ArmCapsules {
        let f = self.arm.joint_frames(q_rad);
        let o = |i: usize| f[i].translation.vector;
        let z = |i: usize| f[i].rotation * Vector3::z();
        let p = &self.params;
        let r = |radius: f64| radius + p.buffer_m;
        let (upper, fore) = (self.offsets.upper_arm_m, self.offsets.forearm_m);
        let flange = f[6];
        let tcp = (flange * self.arm.tool_in_flange()).translation.vector;
        let tool_axis_end =
            flange.translation.vector + flange.rotation * Vector3::z() * p.tool_length_m;
        // The tool reaches whichever is further from the flange: the TCP or the tool's length.
        let tool_end = if (tcp - o(6)).norm() >= p.tool_length_m {
            tcp
        } else {
            tool_axis_end
        };
        ArmCapsules {
            capsules: [
                Capsule::new(o(0), o(1), r(p.base_radius_m)),
                Capsule::new(o(1), o(1) + z(1) * upper, r(p.shoulder_radius_m)),
                Capsule::new(
                    o(1) + z(1) * upper,
                    o(2) + z(2) * upper,
                    r(p.upper_arm_radius_m),
                ),
                Capsule::new(o(2) + z(2) * upper, o(2) + z(2) * fore, r(p.elbow_radius_m)),
                Capsule::new(
                    o(2) + z(2) * fore,
                    o(3) + z(3) * fore,
                    r(p.forearm_radius_m),
                ),
                Capsule::new(o(3) + z(3) * fore, o(4), r(p.wrist_radius_m)),
                Capsule::new(o(4), o(5), r(p.wrist_radius_m)),
                Capsule::new(o(5), o(6), r(p.wrist_radius_m)),
                Capsule::new(o(6), tool_end, r(p.tool_radius_m)),
            ],
        }
    }

    /// The linear Jacobian of a point rigid with `link` at `point_base_m` (base frame), at
    /// `q_rad`: column i is `z_i × (p − o_i)` for the joints that move the link, 0 after.
    pub fn point_jacobian(
        &self,
        q_rad: &[f64; 6],
        link: ArmLink,
        point_base_m: &Vector3<f64>,
    ) -> Matrix3x6<f64> {
        let f = self.arm.joint_frames(q_rad);
        let mut j = Matrix3x6::zeros();
        for (i, frame) in f.iter().take(link.moved_by()).enumerate() {
            let z = frame.rotation * Vector3::z();
            j.set_column(i, &z.cross(&(point_base_m - frame.translation.vector)));
        }
        j
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use glide_ur10::home_q;

    pub(crate) fn params() -> ArmBodyParams {
        ArmBodyParams {
            base_radius_m: 0.09,
            shoulder_radius_m: 0.09,
            upper_arm_radius_m: 0.065,
            elbow_radius_m: 0.065,
            forearm_radius_m: 0.06,
            wrist_radius_m: 0.05,
            tool_radius_m: 0.05,
            tool_length_m: 0.0,
            buffer_m: 0.0,
        }
    }

    fn body() -> ArmBody {
        ArmBody::new(Ur10::cb3(), LinkOffsets::ur10_cb3(), params())
    }

    #[test]
    fn capsules_follow_the_chain_at_home() {
        // At home (CB3): shoulder at (0, 0, d1); z1 = −y_base, so the upper arm runs at
        // y = −0.220941 from z = d1 up to z = d1 + 0.612; the forearm at y = −0.049041 out
        // to x = −0.5723; the wrist-1 link from there to y = −d4; the chain ends at the flange.
        let c = body().capsules(&home_q()).capsules;
        let d1 = 0.1273;
        assert!(
            (c[0].a - Vector3::zeros()).norm() < 1e-12
                && (c[0].b - Vector3::new(0.0, 0.0, d1)).norm() < 1e-12
        );
        assert!(
            (c[2].a - Vector3::new(0.0, -0.220941, d1)).norm() < 1e-9,
            "{:?}",
            c[2]
        );
        assert!(
            (c[2].b - Vector3::new(0.0, -0.220941, d1 + 0.612)).norm() < 1e-9,
            "{:?}",
            c[2]
        );
        assert!(
            (c[4].a - Vector3::new(0.0, -0.049041, d1 + 0.612)).norm() < 1e-9,
            "{:?}",
            c[4]
        );
        assert!(
            (c[4].b - Vector3::new(-0.5723, -0.049041, d1 + 0.612)).norm() < 1e-9,
            "{:?}",
            c[4]
        );
        assert!(
            (c[5].b - Vector3::new(-0.5723, -0.163941, d1 + 0.612)).norm() < 1e-9,
            "{:?}",
            c[5]
        );
        let flange = Ur10::cb3().flange(&home_q()).translation.vector;
        assert!((c[7].b - flange).norm() < 1e-12 && (c[8].a - flange).norm() < 1e-12);
        // Consecutive capsules join end to start.
        for k in 0..8 {
            assert!(
                (c[k].b - c[k + 1].a).norm() < 1e-12,
                "link {k} does not join {}",
                k + 1
            );
        }
    }

    #[test]
    fn the_tool_reaches_the_tcp_or_its_length() {
        let tool = [0.0, 0.0, 0.15, 0.0, 0.0, 0.0];
        let b = ArmBody::new(
            Ur10::cb3().with_tcp_offset(&tool),
            LinkOffsets::ur10_cb3(),
            params(),
        );
        let c = b.capsules(&home_q()).capsules;
        assert!((c[8].b - b.arm().forward(&home_q()).translation.vector).norm() < 1e-12);
        assert!(((c[8].b - c[8].a).norm() - 0.15).abs() < 1e-12);
        let b = ArmBody::new(
            Ur10::cb3(),
            LinkOffsets::ur10_cb3(),
            ArmBodyParams {
                tool_length_m: 0.2,
                buffer_m: 0.02,
                ..params()
            },
        );
        let c = b.capsules(&home_q()).capsules;
        assert!(((c[8].b - c[8].a).norm() - 0.2).abs() < 1e-12);
        // At home the tool points down (−z): the tool's end is 0.2 below the flange.
        assert!((c[8].b.z - (c[8].a.z - 0.2)).abs() < 1e-12);
        assert!((c[8].radius_m - 0.07).abs() < 1e-12 && (c[0].radius_m - 0.11).abs() < 1e-12);
    }

    #[test]
    fn point_jacobian_matches_finite_differences() {
        // A point fixed on each link (in the link's own frame) moves with q as the Jacobian
        // says: compare J q̇ against (p(q + h q̇) − p(q − h q̇)) / 2h.
        let b = body();
        let mut seed = 11u64;
        let mut r = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for _ in 0..20 {
            let q: [f64; 6] = std::array::from_fn(|_| r() * 3.0);
            let qd: [f64; 6] = std::array::from_fn(|_| r());
            for (k, link) in ArmLink::ALL.into_iter().enumerate() {
                let s = 0.5 * (r() + 1.0);
                let at = |q: &[f64; 6]| {
                    let c = b.capsules(q).capsules[k];
                    c.a + (c.b - c.a) * s
                };
                let p = at(&q);
                let h = 1e-6;
                let plus: [f64; 6] = std::array::from_fn(|i| q[i] + h * qd[i]);
                let minus: [f64; 6] = std::array::from_fn(|i| q[i] - h * qd[i]);
                let numeric = (at(&plus) - at(&minus)) / (2.0 * h);
                let analytic = b.point_jacobian(&q, link, &p) * nalgebra::Vector6::from(qd);
                assert!(
                    (numeric - analytic).norm() < 1e-6,
                    "{link:?}: {numeric:?} vs {analytic:?}"
                );
            }
        }
    }

    #[test]
    fn link_wire_values_round_trip() {
        for l in ArmLink::ALL {
            assert_eq!(ArmLink::from_u8(l as u8), Some(l));
        }
        assert_eq!(ArmLink::from_u8(0), None);
        assert_eq!(ArmLink::from_u8(10), None);
    }

    #[test]
    fn bad_radii_are_refused_by_name() {
        let e = ArmBodyParams {
            forearm_radius_m: -0.01,
            ..params()
        }
        .validate("separation.arm")
        .err();
        assert!(e.is_some_and(|e| e.field == "separation.arm.forearm_radius_m"));
        let e = ArmBodyParams {
            wrist_radius_m: f64::NAN,
            ..params()
        }
        .validate("separation.arm")
        .err();
        assert!(e.is_some_and(|e| e.field == "separation.arm.wrist_radius_m"));
        let e = ArmBodyParams {
            tool_length_m: 2.0,
            ..params()
        }
        .validate("separation.arm")
        .err();
        assert!(e.is_some_and(|e| e.field == "separation.arm.tool_length_m"));
        assert_eq!(params().validate("separation.arm"), Ok(()));
    }
}
