//! The separation barrier: how the arm avoids a person in the avoidance region
//! (`d_ACT < d_RO ≤ d_AT`) when `[control] avoidance = "barrier"` (the shipped choice; issue 26,
//! beyond the paper).
//!
//! **Why.** With the paper's eqs. (3)–(4) the repulsion `v_rep e^{−τ d_RO}` starts at full
//! strength at `d_AT`, while near a waypoint the position controller of eq. (2) is linear (2 /s
//! times the error): a waypoint within `d_AT` of a still hand is never reached and the arm parks
//! where the two cancel. Measured on the collaborative task: `d_RO` held at 0.30 m for most of a
//! run while `S_p` was 3–7 cm. Safety needs only that the separation stay above the supervisor's
//! FDCM threshold `T = max(d_ACT, S_p)`, which ISO/TS 15066's speed and separation monitoring
//! allows the arm to approach at any speed that keeps `S_p` (the supervisor's speed scale already
//! slows it over `slow_band_m` above `T`).
//!
//! **The rule.** A control barrier function (A. D. Ames et al., "Control Barrier Functions:
//! Theory and Applications", European Control Conference 2019) on the margin
//! `h = d_RO − d_standoff`, with `d_standoff = max(d_DCT, T + (d_DCT − d_ACT))` — the
//! supervisor's release distance, so an arm that keeps it never holds a person's FDCM longer
//! than needed: the arm's closest point may approach the person at most at
//!
//! `−n · v_point ≤ α h − max(0, n · v_person)`  (`n` from the person toward the arm's point)
//!
//! The task (eq. 2, scaled by the supervisor's speed scale) and type 1's way around the hand
//! (the `t` and `n × t` terms of our `v_rep1`, [`crate::apf`]) run unchanged; where they would
//! break the bound, the smallest correction that meets it — along `n` at the closest point, the
//! solution of the one-constraint barrier QP in the point's velocity — is added through that
//! point's Jacobian. So nothing pushes the arm back while it is apart and not approaching; a still
//! person is approached no closer than the standoff, and a waypoint beyond it is reached; a person
//! coming at the arm makes it give way; at or below `d_ACT` the paper's case 3 still stops it.
//! The modes, FDCM, the release and the haptics are the supervisor's and do not change.

use glide_supervisor::SafetyParams;
use nalgebra::Vector3;
use serde::Deserialize;

/// `[control] avoidance`: the behaviour in the avoidance region.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Avoidance {
    /// This module's separation barrier.
    Barrier,
    /// The paper's eqs. (3)–(4) as written (the arm waits at about `d_AT` beside a still hand
    /// near its waypoint).
    Paper,
}

/// The standoff the barrier keeps from the person, metres: the supervisor's release distance
/// `max(d_DCT, T + (d_DCT − d_ACT))` for the FDCM threshold `T = threshold_m` in force.
pub fn standoff_m(safety: &SafetyParams, threshold_m: f64) -> f64 {
    safety
        .d_dct_m
        .max(threshold_m + (safety.d_dct_m - safety.d_act_m))
}

/// The person and the arm's closest point as the barrier sees them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BarrierInputs {
    /// `d_RO`, metres.
    pub distance_m: f64,
    /// The standoff ([`standoff_m`]), metres.
    pub standoff_m: f64,
    /// `n`, the unit vector from the person toward the arm's closest point.
    pub normal_base: Vector3<f64>,
    /// The person's velocity (the hand's filtered velocity), base frame, m/s.
    pub person_velocity_base_m_s: Vector3<f64>,
}

/// The velocity to add at the arm's closest point so that its velocity `point_velocity` meets
/// the barrier at rate `rate_per_s` (zero when it already does). Non-finite inputs give the
/// largest retreat the bound can ask for, `rate · standoff` away from the person, so a bad
/// number never lets the arm approach.
pub fn correction(
    rate_per_s: f64,
    b: &BarrierInputs,
    point_velocity_base_m_s: Vector3<f64>,
) -> Vector3<f64> {
    let n = b.normal_base;
    let finite = [rate_per_s, b.distance_m, b.standoff_m]
        .iter()
        .all(|v| v.is_finite())
        && n.iter()
            .chain(b.person_velocity_base_m_s.iter())
            .chain(point_velocity_base_m_s.iter())
            .all(|v| v.is_finite())
        && n.norm() > 0.5;
    if !finite {
        let away = if n.iter().all(|v| v.is_finite()) && n.norm() > 0.5 {
            n.normalize()
        } else {
            Vector3::zeros()
        };
        return away * (rate_per_s.abs().min(10.0) * b.standoff_m.abs().min(1.0));
    }
    let n = n.normalize();
    let person_toward = n.dot(&b.person_velocity_base_m_s).max(0.0);
    let allowed = rate_per_s * (b.distance_m - b.standoff_m) - person_toward;
    let approach = -n.dot(&point_velocity_base_m_s);
    if approach > allowed {
        n * (approach - allowed)
    } else {
        Vector3::zeros()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inputs(distance_m: f64, person_velocity: Vector3<f64>) -> BarrierInputs {
        BarrierInputs {
            distance_m,
            standoff_m: 0.15,
            normal_base: Vector3::x(),
            person_velocity_base_m_s: person_velocity,
        }
    }

    #[test]
    fn the_standoff_is_the_release_distance() {
        let safety = SafetyParams {
            d_act_m: 0.10,
            d_at_m: 0.30,
            d_dct_m: 0.15,
            max_hand_age_s: 0.2,
            max_robot_state_age_s: 0.05,
            min_confidence: 0.1,
            marker_lost_grace_s: 0.0,
        };
        assert!((standoff_m(&safety, 0.10) - 0.15).abs() < 1e-12);
        assert!((standoff_m(&safety, 0.04) - 0.15).abs() < 1e-12);
        // A fast hand's S_p of 0.2 m: the standoff keeps the band above it.
        assert!((standoff_m(&safety, 0.20) - 0.25).abs() < 1e-12);
    }

    #[test]
    fn motion_away_or_along_the_person_is_left_alone() {
        let still = Vector3::zeros();
        // The arm at 0.2 m moving away, or sideways: nothing to correct.
        for v in [Vector3::new(0.2, 0.0, 0.0), Vector3::new(0.0, 0.2, 0.0)] {
            assert_eq!(correction(2.0, &inputs(0.2, still), v), Vector3::zeros());
        }
        // Approaching at 0.05 m/s where 2 × (0.2 − 0.15) = 0.1 m/s is allowed: left alone.
        let v = Vector3::new(-0.05, 0.1, 0.0);
        assert_eq!(correction(2.0, &inputs(0.2, still), v), Vector3::zeros());
    }

    #[test]
    fn a_fast_approach_is_cut_to_the_bound_and_the_standoff_is_kept() {
        let still = Vector3::zeros();
        let v = Vector3::new(-0.2, 0.1, 0.0);
        let fix = correction(2.0, &inputs(0.2, still), v);
        // Allowed 0.1 m/s toward the person: 0.1 m/s is taken off along n, the slide stays.
        assert!((fix - Vector3::new(0.1, 0.0, 0.0)).norm() < 1e-12, "{fix}");
        // Inside the standoff the arm must move away, at 2 × 0.05 m/s.
        let fix = correction(2.0, &inputs(0.1, still), Vector3::zeros());
        assert!((fix - Vector3::new(0.1, 0.0, 0.0)).norm() < 1e-12, "{fix}");
    }

    #[test]
    fn a_person_coming_at_the_arm_makes_it_give_way_one_leaving_does_not_pull_it() {
        // The person comes at 0.3 m/s: at 0.25 m the arm may approach 2 × 0.1 − 0.3 < 0.
        let coming = Vector3::new(0.3, 0.0, 0.0);
        let fix = correction(2.0, &inputs(0.25, coming), Vector3::zeros());
        assert!((fix - Vector3::new(0.1, 0.0, 0.0)).norm() < 1e-12, "{fix}");
        // A person walking away allows no more than a still one.
        let leaving = Vector3::new(-0.5, 0.0, 0.0);
        let v = Vector3::new(-0.2, 0.0, 0.0);
        assert_eq!(
            correction(2.0, &inputs(0.2, leaving), v),
            correction(2.0, &inputs(0.2, Vector3::zeros()), v)
        );
    }

    #[test]
    fn bad_numbers_never_let_the_arm_approach() {
        let mut b = inputs(f64::NAN, Vector3::zeros());
        let fix = correction(2.0, &b, Vector3::new(-0.2, 0.0, 0.0));
        assert!(fix.x > 0.0, "{fix}");
        b.distance_m = 0.2;
        b.person_velocity_base_m_s.y = f64::INFINITY;
        assert!(correction(2.0, &b, Vector3::zeros()).x > 0.0);
    }
}
