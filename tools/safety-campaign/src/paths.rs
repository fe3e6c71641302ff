//! Randomised, seeded hand paths: approaches toward the tool, the wrist, the forearm and the
//! elbow at 0.2 to 1.6 m/s from outside `d_AT`, lingering on the arm, reaches over the arm,
//! occlusions mid-approach, marker orientations drifting out of the band, and image noise.
//! A path is the marker's true motion (position, inclinations, roll); the person's forearm and
//! hand follow from it through the one device model (`glide_separation::wearable`).

use nalgebra::{UnitQuaternion, Vector3};
use serde::Serialize;

use glide_separation::wearable::marker_rotation_from_inclinations;
use glide_separation::{ArmLink, ForearmAxis, PersonParams, forearm_axis_from_inclinations};

/// A small deterministic generator (SplitMix64): the same seed gives the same paths.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    /// A generator for path `index` of campaign `seed`.
    pub fn new(seed: u64, index: u64) -> Self {
        Self(seed ^ index.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ 0xD1B5_4A32_D192_ED03)
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        (z ^ (z >> 31)) as f64 / (u64::MAX as f64 + 1.0)
    }

    /// Uniform in [a, b).
    pub fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.unit()
    }

    /// A standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u = self.unit().max(1e-300);
        let v = self.unit();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }

    /// True with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        self.unit() < p
    }
}

/// What a path does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PathKind {
    /// Straight at a point of the arm, then back.
    Approach,
    /// Straight at a point of the arm, staying there a while.
    Linger,
    /// Across the arm, over its forearm or elbow.
    ReachOver,
    /// A scenario of the simulated workcell (`--scenario`: a wearer, or keyframes).
    Scenario,
}

impl PathKind {
    /// A short name.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Approach => "approach",
            Self::Linger => "linger",
            Self::ReachOver => "reach_over",
            Self::Scenario => "scenario",
        }
    }
}

/// One path.
#[derive(Debug, Clone, Serialize)]
pub struct PathSpec {
    /// Its index in the campaign.
    pub index: u64,
    /// What it does.
    pub kind: PathKind,
    /// The arm's link it heads for.
    pub target: &'static str,
    /// The hand's speed along the path, m/s.
    pub speed_m_s: f64,
    /// When the hand's centre reaches the target on the arm's no-person trajectory, s.
    pub arrival_s: f64,
    /// The path's length, s.
    pub duration_s: f64,
    /// Keyframes of the marker: time (s), centre (base, m), inclinations x, y and roll (rad).
    pub keyframes: Vec<(f64, [f64; 3], f64, f64, f64)>,
    /// Occlusions, (start, end) s.
    pub occlusions: Vec<(f64, f64)>,
    /// Image noise: multiplies the position noise and the drop-out rate.
    pub noise_scale: f64,
    /// The marker's orientation drifts out of the servos' band.
    pub orientation_drift: bool,
    /// The path starts with the marker in the simulated camera's view and the person clear of
    /// the arm (false: no such start was found for its meeting point, e.g. near the elbow,
    /// above the camera's view; the lock-step runs it all the same).
    pub start_in_view: bool,
}

/// The marker's true pose at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerTruth {
    /// Its centre, base frame, m.
    pub position_base_m: Vector3<f64>,
    /// Inclinations about the camera's x and y axes, and its roll, rad.
    pub inclinations: (f64, f64, f64),
    /// Hidden from the camera.
    pub occluded: bool,
}

impl PathSpec {
    /// The marker at `t_s` (linear between keyframes, held beyond them).
    pub fn marker_at(&self, t_s: f64) -> MarkerTruth {
        let k = &self.keyframes;
        let i = k.partition_point(|f| f.0 <= t_s);
        let (a, b) = match (i.checked_sub(1).and_then(|j| k.get(j)), k.get(i)) {
            (Some(a), Some(b)) => (a, b),
            (Some(a), None) => (a, a),
            (None, Some(b)) => (b, b),
            (None, None) => unreachable_keyframes(),
        };
        let w = if b.0 > a.0 {
            ((t_s - a.0) / (b.0 - a.0)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let lerp = |x: f64, y: f64| x + (y - x) * w;
        MarkerTruth {
            position_base_m: Vector3::from(a.1) + (Vector3::from(b.1) - Vector3::from(a.1)) * w,
            inclinations: (lerp(a.2, b.2), lerp(a.3, b.3), lerp(a.4, b.4)),
            occluded: self.occlusions.iter().any(|(s, e)| (*s..*e).contains(&t_s)),
        }
    }
}

fn unreachable_keyframes() -> ! {
    // Every generated path has keyframes; an empty one is a bug of this file.
    panic!("a path without keyframes")
}

/// The marker's rotation (marker → base) with the servos centred, for a camera at
/// `camera_rotation_base`.
pub fn marker_rotation_base(
    camera_rotation_base: &UnitQuaternion<f64>,
    inclinations: (f64, f64, f64),
) -> UnitQuaternion<f64> {
    camera_rotation_base
        * marker_rotation_from_inclinations(inclinations.0, inclinations.1, inclinations.2)
}

/// The person's true axis for a marker truth (as the simulated workcell places it).
pub fn person_axis(
    person: &PersonParams,
    camera_rotation_base: &UnitQuaternion<f64>,
    m: &MarkerTruth,
) -> ForearmAxis {
    forearm_axis_from_inclinations(
        person,
        m.position_base_m,
        camera_rotation_base,
        m.inclinations,
    )
}

/// Where the arm's links are on its no-person trajectory: a point on `link` at time `t_s`.
pub trait ArmTrajectory {
    /// The point at parameter `s` (0..1) along the link's capsule at `t_s`, and the link's
    /// direction.
    fn link_point(&self, t_s: f64, link: ArmLink, s: f64) -> (Vector3<f64>, Vector3<f64>);

    /// The smallest separation between the arm on its trajectory over `[t0_s, t1_s]` and a
    /// person on `axis`, m.
    fn clearance(&self, t0_s: f64, t1_s: f64, axis: &ForearmAxis) -> f64;
}

/// How far from the arm a path's start must be: beyond `d_AT` (0.3 m) with room to spare, so
/// every approach begins with the arm free to move.
pub const START_CLEARANCE_M: f64 = 0.35;

/// The simulated camera: where it is and how it looks, and how much of the picture a path may
/// use (the 720p camera's half angles less a margin for the marker's size).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraView {
    /// Its centre, base frame, m.
    pub position_base_m: Vector3<f64>,
    /// Its rotation (camera → base).
    pub rotation_base: UnitQuaternion<f64>,
}

impl CameraView {
    /// Half angles used: 35° across, 20° up and down (the camera's are 41° and 26°), between
    /// 0.4 and 2.5 m away.
    pub fn sees(&self, p: &Vector3<f64>) -> bool {
        let c = self.rotation_base.inverse() * (p - self.position_base_m);
        c.z > 0.4
            && c.norm() < 2.5
            && (c.x / c.z).abs() < 35f64.to_radians().tan()
            && (c.y / c.z).abs() < 20f64.to_radians().tan()
    }
}

/// Path `index` of campaign `seed`.
pub fn generate(
    seed: u64,
    index: u64,
    person: &PersonParams,
    camera: &CameraView,
    arm: &impl ArmTrajectory,
) -> PathSpec {
    let camera_rotation_base = &camera.rotation_base;
    let mut rng = Rng::new(seed, index);
    let kind = match rng.unit() {
        u if u < 0.5 => PathKind::Approach,
        u if u < 0.75 => PathKind::Linger,
        _ => PathKind::ReachOver,
    };
    let (link, target) = match kind {
        PathKind::ReachOver => [
            (ArmLink::Forearm, "forearm"),
            (ArmLink::Elbow, "elbow"),
            (ArmLink::Wrist1, "wrist"),
        ][(rng.unit() * 3.0) as usize % 3],
        _ => [
            (ArmLink::Tool, "tool"),
            (ArmLink::Wrist2, "wrist"),
            (ArmLink::Forearm, "forearm"),
            (ArmLink::Elbow, "elbow"),
        ][(rng.unit() * 4.0) as usize % 4],
    };
    let speed_m_s = rng.range(0.2, 1.6);
    let inclinations = (
        0.349 + rng.range(-0.1, 0.1),
        0.698 + rng.range(-0.15, 0.15),
        rng.range(-0.2, 0.2),
    );
    let orientation_drift = rng.chance(0.2);
    let noise_scale = if rng.chance(0.3) {
        rng.range(1.5, 3.0)
    } else {
        1.0
    };

    // The hand's centre (the middle of its capsule) relative to the marker, for this
    // orientation: the path aims the hand, not the marker, at the arm.
    let probe = MarkerTruth {
        position_base_m: Vector3::zeros(),
        inclinations,
        occluded: false,
    };
    let axis = person_axis(person, camera_rotation_base, &probe);
    let hand_from_marker = (axis.wrist_base_m + axis.fingertips_base_m) / 2.0;

    // A start with the hand's centre at `p` keeps the person clear of the arm until the hand
    // sets off at `until_s`.
    let clear = |p: &Vector3<f64>, until_s: f64| {
        let at = MarkerTruth {
            position_base_m: p - hand_from_marker,
            inclinations,
            occluded: false,
        };
        arm.clearance(
            0.0,
            until_s,
            &person_axis(person, camera_rotation_base, &at),
        ) > START_CLEARANCE_M
    };
    let seen = |p: &Vector3<f64>| camera.sees(&(p - hand_from_marker));
    let linger_s = if kind == PathKind::Linger {
        rng.range(0.5, 2.0)
    } else {
        0.0
    };
    // Up to 32 meeting points (a point on the link at a time on the arm's trajectory), each
    // with up to 64 starts: the first start in the camera's view and clear of the arm is the
    // path. None (a meeting point the camera cannot see a clear start for: reaches over the arm,
    // some at the elbow) takes the first start clear of the arm out of view, so the person
    // never starts in the arm's way; failing that too, the last tried.
    let mut arrival_s = rng.range(4.0, 9.0);
    let mut chosen = None;
    let mut clear_unseen: Option<(Vector3<f64>, Vector3<f64>, f64)> = None;
    let mut start_in_view = false;
    'search: for _ in 0..32 {
        arrival_s = rng.range(4.0, 9.0);
        let (target_point, link_dir) = arm.link_point(arrival_s, link, rng.range(0.2, 0.8));
        for _ in 0..64 {
            let (start, end) = match kind {
                PathKind::ReachOver => {
                    // Across the link, the hand's centre 0.12 to 0.3 m above its centre line,
                    // from 0.4 to 0.8 m to one side to as far to the other.
                    let across = link_dir.cross(&Vector3::z());
                    let across = if across.norm() > 1e-6 {
                        across.normalize()
                    } else {
                        Vector3::y()
                    };
                    let above = target_point + Vector3::new(0.0, 0.0, rng.range(0.12, 0.3));
                    let half = rng.range(0.4, 0.8) * if rng.chance(0.5) { 1.0 } else { -1.0 };
                    (above + across * half, above - across * half)
                }
                // (Scenario paths come from a scenario file, never generated.)
                PathKind::Approach | PathKind::Linger | PathKind::Scenario => {
                    // From the person's side of the cell (+x, above the table), the hand's
                    // centre 0.5 to 0.9 m from the link's centre line.
                    let dir = Vector3::new(
                        rng.range(0.0, 1.0),
                        rng.range(-1.0, 1.0),
                        rng.range(-0.3, 0.6),
                    )
                    .normalize();
                    (target_point + dir * rng.range(0.5, 0.9), target_point)
                }
            };
            let sets_off = (arrival_s
                - (end - start).norm()
                    / speed_m_s
                    / if kind == PathKind::ReachOver {
                        2.0
                    } else {
                        1.0
                    })
            .max(0.5);
            chosen = Some((start, end));
            // (The clearance is the costly test: once a clear start out of view is kept, it
            // is asked only of starts in view.)
            let in_view = seen(&start);
            if (in_view || clear_unseen.is_none()) && clear(&start, sets_off) {
                if in_view {
                    start_in_view = true;
                    break 'search;
                }
                clear_unseen = Some((start, end, arrival_s));
            }
        }
    }
    if let (false, Some((start, end, at_s))) = (start_in_view, clear_unseen) {
        chosen = Some((start, end));
        arrival_s = at_s;
    }
    let (start, end) = chosen.unwrap_or((Vector3::new(1.0, 0.0, 0.4), Vector3::new(0.6, 0.0, 0.4)));
    let travel_s = (end - start).norm() / speed_m_s;
    let marker =
        |hand_centre: Vector3<f64>| -> [f64; 3] { (hand_centre - hand_from_marker).into() };
    let drift = |t: f64| {
        if orientation_drift {
            (0.4 * t / 12.0) * if index.is_multiple_of(2) { 1.0 } else { -1.0 }
        } else {
            0.0
        }
    };
    let key = |t: f64, p: Vector3<f64>| {
        (
            t,
            marker(p),
            inclinations.0 + drift(t),
            inclinations.1 - drift(t),
            inclinations.2,
        )
    };
    let mut keyframes: Vec<(f64, [f64; 3], f64, f64, f64)> = Vec::new();
    // Strictly later keyframes only (a scenario file needs them so); a repeat is dropped.
    let mut push = |k: (f64, [f64; 3], f64, f64, f64)| {
        if keyframes.last().is_none_or(|last| k.0 > last.0 + 1e-6) {
            keyframes.push(k);
        }
    };
    let t0 = (arrival_s - travel_s).max(0.5);
    push(key(0.0, start));
    push(key(t0, start));
    let (arrive, back) = match kind {
        PathKind::ReachOver => (t0 + travel_s, end),
        _ => (t0 + travel_s, start),
    };
    push(key(arrive, end));
    push(key(arrive + linger_s, end));
    let leave = arrive + linger_s + (back - end).norm() / (speed_m_s / 2.0).max(0.2);
    push(key(leave, back));
    let duration_s = leave + 1.0;
    push(key(duration_s, back));

    let mut occlusions = Vec::new();
    if rng.chance(0.2) {
        let s = rng.range(t0, arrive.max(t0 + 0.1));
        occlusions.push((s, s + rng.range(0.2, 0.6)));
    }
    PathSpec {
        index,
        kind,
        target,
        speed_m_s,
        arrival_s,
        duration_s,
        keyframes,
        occlusions,
        noise_scale,
        orientation_drift,
        start_in_view,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lockstep::shipped_world;

    #[test]
    fn paths_start_where_the_camera_sees_the_marker() {
        let world = shipped_world();
        // Every path starts clear of the arm, and in view where it can. The shipped camera (1 m
        // up, looking down 43°) does not see above about 0.7 m over the arm, where the elbow
        // is and where a hand reaching over the arm passes (in the shipped cell no reach over the
        // arm starts in view): those paths may start unseen (the real runs then hold the arm in
        // mode 4 until the hand comes into view; the lock-step has no field of view).
        let (mut unseen, mut crowded, mut elbow, mut elbow_unseen) = (Vec::new(), Vec::new(), 0, 0);
        for i in 0..200 {
            let p = generate(1, i, &world.person, &world.camera, &world);
            let m = p.marker_at(0.0);
            let axis = person_axis(&world.person, &world.camera.rotation_base, &m);
            let seen = world.camera.sees(&m.position_base_m);
            let clear = world.clearance(0.0, p.keyframes[1].0, &axis) > START_CLEARANCE_M;
            assert_eq!(p.start_in_view, seen && clear, "path {i}");
            // Out of view or not, no path starts in the arm's way.
            if !clear {
                crowded.push((i, p.kind, p.target));
            }
            if p.kind == PathKind::ReachOver {
                continue;
            }
            if p.target == "elbow" {
                elbow += 1;
                elbow_unseen += usize::from(!p.start_in_view);
            } else if !seen {
                unseen.push((i, p.kind, p.target, m.position_base_m));
            }
        }
        assert!(
            elbow_unseen < elbow,
            "every path at the elbow starts out of view ({elbow})"
        );
        assert!(
            unseen.is_empty(),
            "{} paths start out of view: {unseen:?}",
            unseen.len()
        );
        assert!(
            crowded.is_empty(),
            "{} paths start near the arm: {crowded:?}",
            crowded.len()
        );
    }
}
