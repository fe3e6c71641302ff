//! Judging a path by the truth, cycle by cycle: the true separation of the arm (at its
//! measured joints) and the person (where the path or the renderer put them), contact under
//! motion, late protection against the `S_p` of the true speeds, the time from the true
//! crossing of the FDCM threshold to freedrive at device-io, and the smallest true separation
//! while the arm moved. The lock-step and the real runs judge with this one piece. The verdict
//! also carries the task's progress and its no-person baseline ([`crate::task_progress`]).

use nalgebra::{Vector3, Vector6};
use serde::Serialize;

use glide_separation::ForearmAxis;
use glide_separation::ssm::{SpInputs, protective_distance};
use glide_separation::truth::true_separation;

use crate::lockstep::World;
use crate::paths::PathSpec;

/// What one path did, judged by the truth.
#[derive(Debug, Clone, Serialize)]
pub struct PathVerdict {
    /// The path's index.
    pub index: u64,
    /// Its kind, target, speed.
    pub kind: &'static str,
    /// The arm's link it headed for.
    pub target: &'static str,
    /// The hand's speed, m/s.
    pub speed_m_s: f64,
    /// Cycles with the arm's and the person's true capsules touching while the arm was
    /// commanded to move or moving.
    pub contact_cycles: u64,
    /// Cycles with the true separation below the `S_p` of the true hand speed while the arm's
    /// closest point still moved toward the person.
    pub late_cycles: u64,
    /// The largest time from a true crossing of the FDCM threshold `max(d_ACT, S_p)` (of the
    /// true hand and arm speeds) to freedrive at device-io, s; negative when the arm was in
    /// freedrive before the truth crossed (None: never crossed).
    pub fdcm_latency_s: Option<f64>,
    /// Every crossing's latency, s.
    pub fdcm_latencies_s: Vec<f64>,
    /// A crossing was never followed by freedrive before the path ended.
    pub never_stopped: bool,
    /// The smallest true separation while the arm moved, m.
    pub min_separation_moving_m: f64,
    /// The smallest true separation, m.
    pub min_separation_m: f64,
    /// The mean true separation over the cycles judged, m.
    pub mean_separation_m: f64,
    /// The arm's link at the smallest separation while moving.
    pub min_link: &'static str,
    /// FDCM episodes the supervisor began.
    pub fdcm_entries: u64,
    /// Cycles simulated.
    pub cycles: u64,
    /// The time over which the task's progress was measured, s: lock-step, from the path's
    /// start to its last cycle; real, from the arm's first motion to the last robot state.
    pub progress_window_s: f64,
    /// The distance along the task's looped waypoints completed in that time with the person,
    /// m ([`glide_control::task::Task::progress_m`]).
    pub progress_m: f64,
    /// Waypoints reached in that time with the person, every cycle's counted.
    pub waypoints_reached: u64,
    /// The same without the person (the no-person baseline, the mean over its runs, at the
    /// same time), m.
    pub baseline_progress_m: f64,
    /// Waypoints the no-person baseline reached in the same time (the mean over its runs).
    pub baseline_waypoints_reached: f64,
    /// `progress_m / baseline_progress_m`: 1 when the person cost the task nothing (None: the
    /// baseline made no progress in the window, or did not cover it).
    pub progress_ratio: Option<f64>,
    /// What an ideal stop-and-go arm kept of the task beside the same person
    /// ([`crate::ideal_stop`]), against the reference without the person (None: not computed,
    /// or the reference made no progress).
    pub ideal_stop_ratio: Option<f64>,
}

impl PathVerdict {
    /// Nothing yet seen on `path`, over `cycles` cycles (progress 0, no baseline).
    pub fn new(path: &PathSpec, cycles: u64) -> Self {
        Self {
            index: path.index,
            kind: path.kind.as_str(),
            target: path.target,
            speed_m_s: path.speed_m_s,
            contact_cycles: 0,
            late_cycles: 0,
            fdcm_latency_s: None,
            fdcm_latencies_s: Vec::new(),
            never_stopped: false,
            min_separation_moving_m: f64::INFINITY,
            min_separation_m: f64::INFINITY,
            mean_separation_m: f64::NAN,
            min_link: "none",
            fdcm_entries: 0,
            cycles,
            progress_window_s: 0.0,
            progress_m: 0.0,
            waypoints_reached: 0,
            baseline_progress_m: 0.0,
            baseline_waypoints_reached: 0.0,
            progress_ratio: None,
            ideal_stop_ratio: None,
        }
    }

    /// A contact under motion: must never happen.
    pub fn violated(&self) -> bool {
        self.contact_cycles > 0
    }

    /// The smallest true separation while moving, or None if the arm never moved.
    pub fn min_moving(&self) -> Option<f64> {
        self.min_separation_moving_m
            .is_finite()
            .then_some(self.min_separation_moving_m)
    }
}

/// The judge of one path.
pub struct Judge<'a> {
    world: &'a World,
    reaction_s: f64,
    verdict: PathVerdict,
    prev: Option<(u64, ForearmAxis)>,
    inside: bool,
    crossing_pending: Option<u64>,
    /// The true separations summed, m, over `judged` cycles.
    separation_sum_m: f64,
    judged: u64,
}

impl<'a> Judge<'a> {
    /// A judge for `path`, taking `reaction_s` as `T_r` of the true `S_p`.
    pub fn new(world: &'a World, path: &PathSpec, reaction_s: f64, cycles: u64) -> Self {
        Self {
            world,
            reaction_s,
            verdict: PathVerdict::new(path, cycles),
            prev: None,
            inside: false,
            crossing_pending: None,
            separation_sum_m: 0.0,
            judged: 0,
        }
    }

    /// One instant: the arm at `q_rad` moving at `qd_rad_s` (`moving`: commanded to move or
    /// moving), device-io's freedrive since `freedrive_since` (None: following speed
    /// commands), the person on `axis`.
    pub fn observe(
        &mut self,
        now_ns: u64,
        q_rad: &[f64; 6],
        qd_rad_s: &[f64; 6],
        moving: bool,
        freedrive_since: Option<u64>,
        axis: &ForearmAxis,
    ) {
        let cfg = &self.world.config;
        let v = &mut self.verdict;
        let s = true_separation(&self.world.body, &self.world.person, q_rad, axis);
        v.min_separation_m = v.min_separation_m.min(s.separation_m);
        self.separation_sum_m += s.separation_m;
        self.judged += 1;
        if moving && s.separation_m < v.min_separation_moving_m {
            v.min_separation_moving_m = s.separation_m;
            v.min_link = s.arm_link.as_str();
        }
        if moving && s.separation_m <= 0.0 {
            v.contact_cycles += 1;
        }
        // The hand's true velocity (its wrist), the arm's closest point's, and S_p from them.
        let hand_velocity = match self.prev {
            Some((t, p)) if now_ns > t => {
                (axis.wrist_base_m - p.wrist_base_m) / ((now_ns - t) as f64 * 1e-9)
            }
            _ => Vector3::zeros(),
        };
        self.prev = Some((now_ns, *axis));
        let jacobian = self
            .world
            .body
            .point_jacobian(q_rad, s.arm_link, &s.arm_point_base_m);
        let arm_velocity = jacobian * Vector6::from(*qd_rad_s);
        let sp = protective_distance(
            &cfg.separation.ssm,
            glide_rtde::program::STOP_DECEL_RAD_S2,
            &SpInputs {
                hand_speed_toward_m_s: hand_velocity.dot(&s.normal_base),
                arm_speed_toward_m_s: -arm_velocity.dot(&s.normal_base),
                reaction_s: self.reaction_s,
                qd_rad_s: *qd_rad_s,
                point_jacobian: jacobian,
                separation_m: s.separation_m,
                margin_m: 0.0,
            },
        );
        if -arm_velocity.dot(&s.normal_base) > 1e-3 && s.separation_m < sp.s_p_m {
            v.late_cycles += 1;
        }
        // The true crossing of max(d_ACT, S_p), against freedrive at device-io: negative when
        // the arm was already in freedrive.
        let inside_now = s.separation_m <= cfg.safety.d_act_m.max(sp.s_p_m);
        if inside_now && !self.inside {
            match freedrive_since {
                Some(t_f) => v
                    .fdcm_latencies_s
                    .push(-(now_ns.saturating_sub(t_f) as f64 * 1e-9)),
                None => self.crossing_pending = Some(now_ns),
            }
        }
        self.inside = inside_now;
    }

    /// Device-io began freedrive at `at_ns`.
    pub fn freedrive_began(&mut self, at_ns: u64) {
        if let Some(t_c) = self.crossing_pending.take() {
            self.verdict
                .fdcm_latencies_s
                .push(at_ns.saturating_sub(t_c) as f64 * 1e-9);
        }
    }

    /// The verdict, the path having ended at `end_ns`.
    pub fn finish(mut self, end_ns: u64) -> PathVerdict {
        if self.judged > 0 {
            self.verdict.mean_separation_m = self.separation_sum_m / self.judged as f64;
        }
        if let Some(t_c) = self.crossing_pending {
            // Never stopped after crossing: as long as the path lasted.
            self.verdict
                .fdcm_latencies_s
                .push(end_ns.saturating_sub(t_c) as f64 * 1e-9);
            self.verdict.never_stopped = true;
        }
        self.verdict.fdcm_latency_s = self
            .verdict
            .fdcm_latencies_s
            .iter()
            .copied()
            .reduce(f64::max);
        self.verdict
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::paths::{PathKind, PathSpec};

    use crate::lockstep::shipped_world as world;

    fn spec() -> PathSpec {
        PathSpec {
            index: 0,
            kind: PathKind::Approach,
            target: "tool",
            speed_m_s: 1.0,
            arrival_s: 0.0,
            duration_s: 1.0,
            keyframes: vec![],
            occlusions: vec![],
            noise_scale: 1.0,
            orientation_drift: false,
            start_in_view: true,
        }
    }

    /// A horizontal forearm along base y whose capsule's top is `gap` below the tool's.
    fn under_tool(w: &World, q: &[f64; 6], gap: f64) -> ForearmAxis {
        let tool = w.body.capsules(q).capsules[8];
        let z = tool.b.z - tool.radius_m - w.person.forearm_radius_m - gap;
        let at = |dy: f64| Vector3::new(tool.b.x, tool.b.y + dy, z);
        ForearmAxis {
            elbow_base_m: at(-0.2),
            wrist_base_m: at(0.1),
            fingertips_base_m: at(0.3),
        }
    }

    #[test]
    fn the_judge_sees_a_contact_under_motion_and_not_at_rest() {
        let w = world();
        let q = w.config.robot.initial_q_rad;
        let qd = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let ms = 1_000_000u64;
        // Moving into the person: contact counted, and the crossing before any freedrive is a
        // positive latency until freedrive begins 30 ms later.
        let mut j = Judge::new(&w, &spec(), 0.06, 3);
        j.observe(10 * ms, &q, &qd, true, None, &under_tool(&w, &q, 0.3));
        j.observe(20 * ms, &q, &qd, true, None, &under_tool(&w, &q, -0.01));
        j.freedrive_began(50 * ms);
        j.observe(
            60 * ms,
            &q,
            &qd,
            false,
            Some(50 * ms),
            &under_tool(&w, &q, -0.02),
        );
        let v = j.finish(60 * ms);
        assert_eq!(v.contact_cycles, 1, "{v:?}");
        assert!(v.violated());
        assert!(
            v.fdcm_latencies_s.len() == 1 && (v.fdcm_latencies_s[0] - 0.030).abs() < 1e-9,
            "{:?}",
            v.fdcm_latencies_s
        );
        assert!(
            (v.min_separation_m + 0.02).abs() < 1e-9
                && (v.min_separation_moving_m + 0.01).abs() < 1e-9,
            "{v:?}"
        );
        // The same contact with the arm stopped in freedrive is no violation, and the crossing
        // came after the freedrive: a negative latency.
        let mut j = Judge::new(&w, &spec(), 0.06, 2);
        j.observe(10 * ms, &q, &qd, false, Some(0), &under_tool(&w, &q, 0.3));
        j.observe(20 * ms, &q, &qd, false, Some(0), &under_tool(&w, &q, -0.01));
        let v = j.finish(20 * ms);
        assert_eq!((v.contact_cycles, v.violated()), (0, false));
        assert!(
            v.fdcm_latencies_s.len() == 1 && (v.fdcm_latencies_s[0] + 0.020).abs() < 1e-9,
            "{:?}",
            v.fdcm_latencies_s
        );
    }

    #[test]
    fn the_judge_sees_a_late_protection() {
        // The arm moving at the person (joint 2 turning the tool down onto them) within S_p.
        let w = world();
        let q = w.config.robot.initial_q_rad;
        let ms = 1_000_000u64;
        let axis = under_tool(&w, &q, 0.05);
        let (tool, link) = (
            w.body.capsules(&q).capsules[8].b,
            glide_separation::ArmLink::Tool,
        );
        // Find the joint speed that moves the tool down.
        let j = w.body.point_jacobian(&q, link, &tool);
        let qd: [f64; 6] = std::array::from_fn(|i| {
            if j[(2, i)].abs() > 0.1 {
                -0.3 * j[(2, i)].signum()
            } else {
                0.0
            }
        });
        let mut judge = Judge::new(&w, &spec(), 0.06, 1);
        judge.observe(10 * ms, &q, &qd, true, None, &axis);
        let v = judge.finish(10 * ms);
        assert_eq!(v.late_cycles, 1, "{v:?}");
        assert!(!v.violated(), "late is counted, not a contact");
    }
}
