//! `glide-safety-campaign`: randomised, seeded hand paths judged against the truth (issue 12),
//! and what each cost the task against the same time without the person.
//!
//! - [`paths`]: the paths (approaches toward the tool, wrist, forearm and elbow at 0.2–1.6 m/s,
//!   lingering, reaching over the arm, occlusions, orientation drift, image noise);
//! - [`lockstep`]: the stages' own logic (the supervisor's mode machine and separation monitor,
//!   control's controller, the arm's motion model as the robot program drives it) in lock-step
//!   at the controller's rate with a measurement model of camera and detector;
//! - [`sensor`]: the camera and detector as the simulated webcam makes them, fitted from the
//!   pipeline's tracker on it (`--sensor-model FILE`);
//! - [`real`]: the same paths through `services/start.sh --sim` on the real processes;
//! - [`scenario_run`]: a scenario of the simulated workcell (its reacting wearer, or keyframes)
//!   in lock-step over several seeds (`--scenario FILE`);
//! - [`judge`]: every cycle judged against the truth (the lock-step and the real runs alike);
//! - [`task_progress`]: the task's progress on a path against the no-person baseline;
//! - [`ideal_stop`]: beside it, what the person leaves of the task to an ideal stop-and-go arm
//!   (the truth known, stopped only where the onset limit must);
//! - [`report`]: the verdicts' table, the progress summary, and the JSON;
//! - [`bench`]: the monitoring's cost per cycle (`--bench-monitor N`).

pub mod bench;
pub mod ideal_stop;
pub mod judge;
pub mod lockstep;
pub mod paths;
pub mod real;
pub mod report;
pub mod scenario_run;
pub mod sensor;
pub mod task_progress;
