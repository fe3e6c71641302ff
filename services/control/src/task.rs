//! The robot's task: a loop of TCP waypoints in the base frame, each reached within a tolerance.

use nalgebra::Vector3;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TaskError {
    #[error("a task needs at least one waypoint")]
    Empty,
    #[error("waypoint {index} is not finite: {waypoint_base_m:?}")]
    NonFinite {
        index: usize,
        waypoint_base_m: [f64; 3],
    },
    #[error("tolerance_m must be finite and > 0, got {0}")]
    Tolerance(f64),
    #[error(
        "waypoint {index} is {distance_m:.3} m from the base origin, beyond the {within_m} m reach"
    )]
    OutOfReach {
        index: usize,
        distance_m: f64,
        within_m: f64,
    },
}

/// Follows the waypoints in order and starts over after the last one.
#[derive(Debug, Clone, PartialEq)]
pub struct Task {
    waypoints_base_m: Vec<Vector3<f64>>,
    tolerance_m: f64,
    next: usize,
    cycles: u32,
}

impl Task {
    pub fn new(waypoints: Vec<Vector3<f64>>, tolerance_m: f64) -> Result<Self, TaskError> {
        if waypoints.is_empty() {
            return Err(TaskError::Empty);
        }
        if let Some(index) = waypoints
            .iter()
            .position(|w| !w.iter().all(|x| x.is_finite()))
        {
            return Err(TaskError::NonFinite {
                index,
                waypoint_base_m: waypoints[index].into(),
            });
        }
        if !(tolerance_m.is_finite() && tolerance_m > 0.0) {
            return Err(TaskError::Tolerance(tolerance_m));
        }
        Ok(Self {
            waypoints_base_m: waypoints,
            tolerance_m,
            next: 0,
            cycles: 0,
        })
    }

    /// The waypoint being approached.
    pub fn goal(&self) -> Vector3<f64> {
        self.waypoints_base_m[self.next]
    }

    /// Index of the waypoint just reached (the TCP within the tolerance of the goal), after which
    /// the goal advances to the next waypoint, looping to the first after the last.
    /// With a single waypoint, every call within the tolerance completes a cycle.
    pub fn update(&mut self, tcp_base_m: Vector3<f64>) -> Option<usize> {
        // A NaN TCP gives a NaN distance, which is never within.
        let within = (tcp_base_m - self.goal()).norm() <= self.tolerance_m;
        if !within {
            return None;
        }
        let reached = self.next;
        self.next = (self.next + 1) % self.waypoints_base_m.len();
        if self.next == 0 {
            self.cycles = self.cycles.saturating_add(1);
        }
        Some(reached)
    }

    /// How many times the last waypoint has been reached.
    pub fn cycles_completed(&self) -> u32 {
        self.cycles
    }

    /// Every waypoint within `within_m` of the base origin (the UR10 reaches 1.3 m); the error
    /// names the first one that is not (all of them fail a NaN `within_m`).
    pub fn reach_check(&self, within_m: f64) -> Result<(), TaskError> {
        match self
            .waypoints_base_m
            .iter()
            .position(|w| within_m.is_nan() || w.norm() > within_m)
        {
            Some(index) => Err(TaskError::OutOfReach {
                index,
                distance_m: self.waypoints_base_m[index].norm(),
                within_m,
            }),
            None => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> Vec<Vector3<f64>> {
        vec![
            Vector3::new(-0.6, -0.2, 0.4),
            Vector3::new(-0.6, 0.2, 0.4),
            Vector3::new(-0.8, 0.2, 0.4),
        ]
    }

    #[test]
    fn loops_and_counts_cycles() {
        let waypoints = square();
        let mut task = Task::new(waypoints.clone(), 0.01).expect("valid task");
        assert_eq!(task.goal(), waypoints[0]);
        // Far from the goal: nothing reached.
        assert_eq!(task.update(waypoints[1]), None);
        // 5 mm off (< 10 mm tolerance) counts.
        assert_eq!(
            task.update(waypoints[0] + Vector3::new(0.005, 0.0, 0.0)),
            Some(0)
        );
        assert_eq!(task.goal(), waypoints[1]);
        assert_eq!(task.update(waypoints[1]), Some(1));
        assert_eq!(task.cycles_completed(), 0);
        assert_eq!(task.update(waypoints[2]), Some(2));
        assert_eq!(task.cycles_completed(), 1);
        assert_eq!(task.goal(), waypoints[0]);
        for _ in 0..3 {
            for (i, w) in waypoints.iter().enumerate() {
                assert_eq!(task.update(*w), Some(i));
            }
        }
        assert_eq!(task.cycles_completed(), 4);
    }

    #[test]
    fn nan_tcp_reaches_nothing() {
        let mut task = Task::new(square(), 0.01).expect("valid task");
        assert_eq!(task.update(Vector3::new(f64::NAN, -0.2, 0.4)), None);
        assert_eq!(task.goal(), square()[0]);
    }

    #[test]
    fn bad_input_is_rejected() {
        assert_eq!(Task::new(vec![], 0.01), Err(TaskError::Empty));
        let mut waypoints = square();
        waypoints[1].y = f64::NAN;
        let err = Task::new(waypoints, 0.01).expect_err("NaN waypoint");
        assert!(matches!(err, TaskError::NonFinite { index: 1, .. }));
        assert!(err.to_string().contains("waypoint 1"));
        for tolerance in [0.0, -0.01, f64::INFINITY] {
            assert!(matches!(
                Task::new(square(), tolerance),
                Err(TaskError::Tolerance(_))
            ));
        }
    }

    #[test]
    fn reach_check_names_the_waypoint() {
        let mut waypoints = square();
        let task = Task::new(waypoints.clone(), 0.01).expect("valid task");
        assert_eq!(task.reach_check(1.3), Ok(()));
        // (1.2, 0.6, 0) is √(1.44 + 0.36) = 1.342 m out.
        waypoints.push(Vector3::new(1.2, 0.6, 0.0));
        let task = Task::new(waypoints, 0.01).expect("valid task");
        let err = task.reach_check(1.3).expect_err("out of reach");
        assert!(matches!(err, TaskError::OutOfReach { index: 3, .. }));
        assert!(err.to_string().contains("waypoint 3 is 1.342 m"), "{err}");
    }
}
