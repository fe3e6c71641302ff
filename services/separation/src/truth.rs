//! Judging by the truth: the true separation between the arm at its measured joints and the
//! person as the simulated workcell placed them (their forearm's axis in the ground truth),
//! with the person's real radii and no margin. Safety tests and the safety campaign judge what
//! the robot did with this, never with what the pipeline believed.

use nalgebra::Vector3;

use crate::arm::ArmBody;
use crate::monitor::{Separation, min_separation};
use crate::person::{ForearmAxis, PersonParams, person_capsules};

/// The person's true axis at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthSample {
    /// When (the rendered frame's capture time), ns.
    pub t_ns: u64,
    /// The axis.
    pub axis: ForearmAxis,
}

/// The axis at `t_ns`, linearly between the two samples around it (sorted by time); `None`
/// outside the samples' span or across a gap longer than `max_gap_ns`.
pub fn axis_at(samples: &[TruthSample], t_ns: u64, max_gap_ns: u64) -> Option<ForearmAxis> {
    let i = samples.partition_point(|s| s.t_ns <= t_ns);
    let (a, b) = (samples.get(i.checked_sub(1)?)?, samples.get(i));
    let Some(b) = b else {
        return (t_ns == a.t_ns).then_some(a.axis);
    };
    if b.t_ns - a.t_ns > max_gap_ns {
        return None;
    }
    let w = (t_ns - a.t_ns) as f64 / (b.t_ns - a.t_ns) as f64;
    let lerp = |p: Vector3<f64>, q: Vector3<f64>| p + (q - p) * w;
    Some(ForearmAxis {
        elbow_base_m: lerp(a.axis.elbow_base_m, b.axis.elbow_base_m),
        wrist_base_m: lerp(a.axis.wrist_base_m, b.axis.wrist_base_m),
        fingertips_base_m: lerp(a.axis.fingertips_base_m, b.axis.fingertips_base_m),
    })
}

/// The true separation of the arm at `q_rad` and the person on `axis` (real radii, no margin).
pub fn true_separation(
    arm: &ArmBody,
    person: &PersonParams,
    q_rad: &[f64; 6],
    axis: &ForearmAxis,
) -> Separation {
    min_separation(&arm.capsules(q_rad), &person_capsules(person, axis, 0.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn axis(x: f64) -> ForearmAxis {
        ForearmAxis {
            elbow_base_m: Vector3::new(x, 0.0, 0.0),
            wrist_base_m: Vector3::new(x, 0.3, 0.0),
            fingertips_base_m: Vector3::new(x, 0.5, 0.0),
        }
    }

    #[test]
    fn interpolates_between_frames_and_not_beyond() {
        let s = [
            TruthSample {
                t_ns: 100,
                axis: axis(0.0),
            },
            TruthSample {
                t_ns: 200,
                axis: axis(1.0),
            },
        ];
        assert!(axis_at(&s, 150, 1000).is_some_and(|a| (a.elbow_base_m.x - 0.5).abs() < 1e-12));
        assert!(axis_at(&s, 200, 1000).is_some_and(|a| a.elbow_base_m.x == 1.0));
        assert_eq!(axis_at(&s, 99, 1000), None);
        assert_eq!(axis_at(&s, 201, 1000), None);
        assert_eq!(
            axis_at(&s, 150, 50),
            None,
            "a gap longer than allowed is no truth"
        );
    }
}
