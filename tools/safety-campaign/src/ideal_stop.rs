//! What the person leaves of the task to an ideal stop-and-go arm: the yardstick beside every
//! path's progress ratio, so a low ratio can be read as the controller's waste or as what the
//! safety rules demand.
//!
//! The ideal arm knows where the person truly is (no camera, no lost frame, no latency beyond
//! the reaction time `T_r`, never in FDCM) and follows the no-person run's own path (the
//! *reference*, a run without lost frames), at every cycle as far along it as the controller's
//! onset limit ([`glide_separation::OnsetLimit`]: no joint faster than the arm can stop at
//! before a hand that sets off at ISO/TS 15066's 1.6 m/s reaches it) allows at its true
//! separation there, and not at all where the limit allows nothing. It never brakes, never
//! accelerates and takes no detour, so it is optimistic about stopping and pessimistic about
//! going round; what it cannot do, no controller that keeps the onset limit on the task's own
//! path can.

use serde::Serialize;

use glide_separation::truth::true_separation;

use crate::lockstep::{PathRun, World};
use crate::paths::{MarkerTruth, person_axis};

/// The ideal arm's progress against the reference's over the same time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct IdealStop {
    /// The distance along the task's path the ideal arm completed, m.
    pub progress_m: f64,
    /// The reference's (no person) in the same time, m.
    pub reference_progress_m: f64,
    /// The waypoints the ideal arm reached.
    pub waypoints_reached: u64,
    /// The waypoints the reference reached in the same time.
    pub reference_waypoints_reached: u64,
    /// How far along the reference the ideal arm came, in the reference's time, s.
    pub reference_time_s: f64,
}

impl IdealStop {
    /// `progress_m / reference_progress_m` (None: the reference made no progress).
    pub fn ratio(&self) -> Option<f64> {
        (self.reference_progress_m > 1e-6).then(|| self.progress_m / self.reference_progress_m)
    }
}

/// The joints `tau` cycles along the reference (fractional: between two cycles' joints).
fn joints_at(q_rad: &[[f64; 6]], tau: f64) -> [f64; 6] {
    let last = q_rad.len() - 1;
    let i = (tau.floor() as usize).min(last);
    let j = (i + 1).min(last);
    let f = (tau - i as f64).clamp(0.0, 1.0);
    std::array::from_fn(|k| q_rad[i][k] + f * (q_rad[j][k] - q_rad[i][k]))
}

/// The ideal arm on `reference` for `cycles` cycles beside the person `truth` gives at each
/// cycle's time (s), with reaction time `reaction_s`. None when the reference is shorter than
/// `cycles` or has no progress samples.
pub fn ideal_stop(
    world: &World,
    reference: &PathRun,
    cycles: usize,
    reaction_s: f64,
    mut truth: impl FnMut(f64) -> MarkerTruth,
) -> Option<IdealStop> {
    let q = &reference.q_rad;
    if q.len() < cycles.max(2) {
        return None;
    }
    let onset = world.config.monitor_model().onset_limit();
    let dt = world.dt_s;
    // How far along the reference, in its cycles.
    let mut tau = 0.0_f64;
    for k in 0..cycles {
        let axis = person_axis(
            &world.person,
            &world.camera.rotation_base,
            &truth(k as f64 * dt),
        );
        let here = joints_at(q, tau);
        let next = joints_at(q, tau + 1.0);
        let speed_rad_s = here
            .iter()
            .zip(&next)
            .map(|(a, b)| (b - a).abs() / dt)
            .fold(0.0, f64::max);
        let separation_m = true_separation(&world.body, &world.person, &here, &axis).separation_m;
        let allowed_rad_s = onset.max_joint_speed_rad_s(separation_m, reaction_s, 0.0, 0.0);
        // A still reference (waiting at start-up) moves on in time at once.
        tau += if speed_rad_s <= allowed_rad_s {
            1.0
        } else {
            allowed_rad_s / speed_rad_s
        };
    }
    let at = |cycle: f64| reference.progress.at(cycle.floor() * dt);
    let (ideal, end) = (at(tau)?, at(cycles as f64)?);
    Some(IdealStop {
        progress_m: ideal.progress_m,
        reference_progress_m: end.progress_m,
        waypoints_reached: ideal.waypoints_reached,
        reference_waypoints_reached: end.waypoints_reached,
        reference_time_s: tau * dt,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lockstep::{
        MeasurementModel, NO_PERSON_INDEX, no_person, run_path, shipped_world as world,
    };
    use nalgebra::Vector3;

    /// A 10 s no-person run without lost frames: the ideal arm's path.
    fn reference(world: &World) -> PathRun {
        let model = MeasurementModel::default().without_losses();
        run_path(
            world,
            Some(&no_person(10.0, NO_PERSON_INDEX)),
            &model,
            1,
            10.0,
        )
    }

    /// The marker that puts the hand's centre at `hand_base_m`.
    fn marker_for_hand(world: &World, hand_base_m: Vector3<f64>) -> MarkerTruth {
        let inclinations = (0.349, 0.698, 0.0);
        let probe = MarkerTruth {
            position_base_m: Vector3::zeros(),
            inclinations,
            occluded: false,
        };
        let axis = person_axis(&world.person, &world.camera.rotation_base, &probe);
        MarkerTruth {
            position_base_m: hand_base_m - (axis.wrist_base_m + axis.fingertips_base_m) / 2.0,
            inclinations,
            occluded: false,
        }
    }

    #[test]
    fn a_person_out_of_reach_costs_the_ideal_arm_nothing() {
        let world = world();
        let model = MeasurementModel::default();
        let reference = reference(&world);
        let parked = no_person(10.0, 7);
        let cycles = reference.q_rad.len();
        let ideal = ideal_stop(
            &world,
            &reference,
            cycles,
            model.reaction_s(&world.config),
            |t| parked.marker_at(t),
        )
        .expect("the reference covers the run");
        assert!(ideal.reference_progress_m > 1.0, "{ideal:?}");
        assert_eq!(ideal.ratio(), Some(1.0), "{ideal:?}");
        assert_eq!(ideal.waypoints_reached, ideal.reference_waypoints_reached);
        // A reference shorter than the run asked for: no figure.
        assert_eq!(
            ideal_stop(&world, &reference, cycles + 1, 0.05, |t| parked
                .marker_at(t)),
            None
        );
    }

    #[test]
    fn a_hand_on_the_arms_way_halts_it_where_the_onset_limit_allows_nothing() {
        let world = world();
        let model = MeasurementModel::default();
        let reference = reference(&world);
        // A still hand where the reference's tool is 3 s in, from the start.
        let at = (3.0 / world.dt_s) as usize;
        let tcp = world
            .body
            .arm()
            .forward(&reference.q_rad[at])
            .translation
            .vector;
        let hand = marker_for_hand(&world, tcp);
        let reaction_s = model.reaction_s(&world.config);
        let ideal = ideal_stop(
            &world,
            &reference,
            reference.q_rad.len(),
            reaction_s,
            |_| hand,
        )
        .expect("the reference covers the run");
        let ratio = ideal.ratio().expect("the reference moved");
        assert!(ratio < 0.5, "{ideal:?}");
        assert!(ideal.reference_time_s < 3.0, "{ideal:?}");
        // Halted just outside the distance the onset limit needs to move at all: never on the
        // hand, never further back than that distance and a little creep.
        let halted = joints_at(&reference.q_rad, ideal.reference_time_s / world.dt_s);
        let axis = person_axis(&world.person, &world.camera.rotation_base, &hand);
        let separation_m = true_separation(&world.body, &world.person, &halted, &axis).separation_m;
        let onset = world.config.monitor_model().onset_limit();
        let reach_m =
            onset.robot_uncertainty_m + onset.hand_speed_m_s * (reaction_s + onset.brake_latency_s);
        assert!(
            separation_m > reach_m - 1e-3 && separation_m < reach_m + 0.01,
            "halted at {separation_m:.4} m, the onset limit's reach {reach_m:.4} m"
        );
    }
}
