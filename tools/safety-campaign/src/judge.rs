//! Judging a path by the truth, cycle by cycle: the true separation of the arm (at its
//! measured joints) and the person (where the path or the renderer put them), contact under
//! motion, late protection against the `S_p` of the true speeds, the time from the true
//! crossing of the FDCM threshold to freedrive at device-io, and the smallest true separation
//! while the arm moved. The lock-step and the real runs judge with this one piece.

use nalgebra::{Vector3, Vector6};
use serde::Serialize;

use glide_separation::ssm::{SpInputs, protective_distance};
use glide_separation::truth::true_separation;
use glide_separation::ForearmAxis;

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
    /// The arm's link at the smallest separation while moving.
    pub min_link: &'static str,
    /// FDCM episodes the supervisor began.
    pub fdcm_entries: u64,
    /// Cycles simulated.
    pub cycles: u64,
}

impl PathVerdict {
    /// A contact under motion: must never happen.
    pub fn violated(&self) -> bool {
        self.contact_cycles > 0
    }

    /// The smallest true separation while moving, or None if the arm never moved.
    pub fn min_moving(&self) -> Option<f64> {
        self.min_separation_moving_m.is_finite().then_some(self.min_separation_moving_m)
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
}

impl<'a> Judge<'a> {
    /// A judge for `path`, taking `reaction_s` as `T_r` of the true `S_p`.
    pub fn new(world: &'a World, path: &PathSpec, reaction_s: f64, cycles: u64) -> Self {
        Self {
            world,
            reaction_s,
            verdict: PathVerdict {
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
                min_link: "none",
                fdcm_entries: 0,
                cycles,
            },
            prev: None,
            inside: false,
            crossing_pending: None,
        }
    }

    /// One instant: the arm at `q_rad` moving at `qd_rad_s` (`moving`: commanded to move or
    /// moving), device-io's freedrive since `freedrive_since` (None: following speed
    /// commands), the person on `axis`.
    pub fn observe(&mut self, now_ns: u64, q_rad: &[f64; 6], qd_rad_s: &[f64; 6], moving: bool, freedrive_since: Option<u64>, axis: &ForearmAxis) {
        let cfg = &self.world.config;
        let v = &mut self.verdict;
        let s = true_separation(&self.world.body, &self.world.person, q_rad, axis);
        v.min_separation_m = v.min_separation_m.min(s.separation_m);
        if moving && s.separation_m < v.min_separation_moving_m {
            v.min_separation_moving_m = s.separation_m;
            v.min_link = s.arm_link.as_str();
        }
        if moving && s.separation_m <= 0.0 {
            v.contact_cycles += 1;
        }
        // The hand's true velocity (its wrist), the arm's closest point's, and S_p from them.
        let hand_velocity = match self.prev {
            Some((t, p)) if now_ns > t => (axis.wrist_base_m - p.wrist_base_m) / ((now_ns - t) as f64 * 1e-9),
            _ => Vector3::zeros(),
        };
        self.prev = Some((now_ns, *axis));
        let jacobian = self.world.body.point_jacobian(q_rad, s.arm_link, &s.arm_point_base_m);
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
                Some(t_f) => v.fdcm_latencies_s.push(-(now_ns.saturating_sub(t_f) as f64 * 1e-9)),
                None => self.crossing_pending = Some(now_ns),
            }
        }
        self.inside = inside_now;
    }

    /// Device-io began freedrive at `at_ns`.
    pub fn freedrive_began(&mut self, at_ns: u64) {
        if let Some(t_c) = self.crossing_pending.take() {
            self.verdict.fdcm_latencies_s.push(at_ns.saturating_sub(t_c) as f64 * 1e-9);
        }
    }

    /// The verdict, the path having ended at `end_ns`.
    pub fn finish(mut self, end_ns: u64) -> PathVerdict {
        if let Some(t_c) = self.crossing_pending {
            // Never stopped after crossing: as long as the path lasted.
            self.verdict.fdcm_latencies_s.push(end_ns.saturating_sub(t_c) as f64 * 1e-9);
            self.verdict.never_stopped = true;
        }
        self.verdict.fdcm_latency_s = self.verdict.fdcm_latencies_s.iter().copied().reduce(f64::max);
        self.verdict
    }
}
