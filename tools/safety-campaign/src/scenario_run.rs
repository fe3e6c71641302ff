//! `--scenario FILE`: a scenario of the simulated workcell — a `[wearer]` who works beside the
//! robot and reacts to the wearable's motors (`glide_sim_workcell::wearer`), or a keyframe
//! path — in lock-step for `--duration`, over `--seeds K` seeds (the wearer's seed plus 0 to
//! K − 1, and a measurement-noise stream of each seed's own), each judged by the truth like a
//! campaign path and measured against the same task without the person: the task-time
//! penalty, the avoidance path a cycle, the separations, the FDCM entries and the time per mode.
//! The real processes play the same file with `services/start.sh --sim --scenario FILE`.

use nalgebra::{UnitQuaternion, Vector3};
use serde::Serialize;

use glide_separation::{ArmBody, PersonParams};
use glide_sim_workcell::scenario::Scenario;
use glide_sim_workcell::wearer::Wearer;

use crate::ideal_stop::{IdealStop, ideal_stop};
use crate::judge::PathVerdict;
use crate::lockstep::{
    HandMotion, MeasurementModel, NO_PERSON_INDEX, PathRun, World, no_person, run_motion, run_path,
};
use crate::paths::{MarkerTruth, PathKind, PathSpec};
use crate::task_progress::{Baseline, apply_baseline};

/// A scenario's hand, cycle by cycle: its wearer (feeling the motors the supervisor drives and
/// seeing the arm at its joints) or its keyframes.
pub struct ScenarioMotion {
    scenario: Scenario,
    wearer: Option<Wearer>,
    body: ArmBody,
    person: PersonParams,
    camera_rotation_base: UnitQuaternion<f64>,
}

impl ScenarioMotion {
    /// The hand of `scenario` in `world`, its wearer's seed moved on by `seed_offset`.
    pub fn new(world: &World, scenario: &Scenario, seed_offset: u64) -> Self {
        let wearer = scenario.wearer.as_ref().map(|w| {
            let mut params = w.clone();
            params.seed = params.seed.wrapping_add(seed_offset);
            Wearer::new(&params)
        });
        Self {
            scenario: scenario.clone(),
            wearer,
            body: world.body,
            person: world.person,
            camera_rotation_base: world.camera.rotation_base,
        }
    }

    /// The wearer's reactions so far (the motor changes they noticed), if it has one.
    pub fn reactions(&self) -> usize {
        self.wearer.as_ref().map_or(0, |w| w.reactions().len())
    }
}

impl HandMotion for ScenarioMotion {
    fn marker_at(&mut self, t_s: f64, motors_on: [bool; 2], q_rad: &[f64; 6]) -> MarkerTruth {
        let state = match self.wearer.as_mut() {
            Some(wearer) => {
                let arm = self.body.capsules(q_rad);
                let mut state = wearer.step_with_body(
                    t_s,
                    motors_on,
                    Some(&arm),
                    &self.person,
                    &self.camera_rotation_base,
                );
                state.occluded = self.scenario.occluded_at(t_s);
                state
            }
            None => self.scenario.at(t_s),
        };
        MarkerTruth {
            position_base_m: Vector3::from(state.marker_in_base_m),
            inclinations: (
                state.inclination_x_rad,
                state.inclination_y_rad,
                state.roll_rad,
            ),
            occluded: state.occluded,
        }
    }
}

/// One seed of a scenario, judged and measured.
#[derive(Debug, Clone, Serialize)]
pub struct ScenarioRun {
    /// The seed's offset (0 to K − 1).
    pub seed: u64,
    /// The truth's verdict, with the task's progress against the baseline.
    pub verdict: PathVerdict,
    /// The task-time penalty: the baseline's progress over this run's in the same time, less
    /// one (None: no progress).
    pub cycle_time_penalty: Option<f64>,
    /// The TCP's path a cycle beyond the baseline's a cycle, m (None: no progress).
    pub avoidance_path_m: Option<f64>,
    /// The mean true separation over the run, m (the person's and the arm's true capsules).
    pub mean_separation_m: f64,
    /// Time in modes 1–4, s.
    pub mode_time_s: [f64; 4],
    /// Motor changes the wearer noticed.
    pub reactions: usize,
    /// What an ideal stop-and-go arm did beside the same hand ([`crate::ideal_stop`]; None for
    /// a wearer, who reacts to the arm it sees).
    pub ideal_stop: Option<IdealStop>,
}

/// The TCP's path length over a run's joints, m.
fn tcp_path_m(body: &ArmBody, q_rad: &[[f64; 6]]) -> f64 {
    let tcp = |q: &[f64; 6]| body.arm().forward(q).translation.vector;
    q_rad
        .windows(2)
        .map(|w| (tcp(&w[1]) - tcp(&w[0])).norm())
        .sum()
}

/// The verdict's header for seed `seed` of a scenario of `duration_s`.
fn header(seed: u64, duration_s: f64) -> PathSpec {
    PathSpec {
        index: seed,
        kind: PathKind::Scenario,
        target: "scenario",
        ..no_person(duration_s, seed)
    }
}

/// The scenario over `seeds` seeds for `duration_s`, against `baseline_runs` no-person runs of
/// the same length; the runs in seed order.
pub fn run_scenario(
    world: &World,
    scenario: &Scenario,
    model: &MeasurementModel,
    campaign_seed: u64,
    seeds: u64,
    duration_s: f64,
    baseline_runs: u64,
) -> Vec<ScenarioRun> {
    let no_person_runs: Vec<PathRun> = (0..baseline_runs.max(1))
        .map(|i| {
            let spec = no_person(duration_s, NO_PERSON_INDEX - i);
            run_path(world, Some(&spec), model, campaign_seed, duration_s)
        })
        .collect();
    let timelines: Vec<_> = no_person_runs.iter().map(|r| r.progress.clone()).collect();
    let baseline = Baseline::mean_of(&timelines);
    let loop_m = crate::task_progress::loop_length_m(&world.config);
    // The baseline's TCP path a cycle: the runs' mean path over their mean cycles.
    let base_path_m = no_person_runs
        .iter()
        .map(|r| tcp_path_m(&world.body, &r.q_rad))
        .sum::<f64>()
        / no_person_runs.len() as f64;
    let base_cycles = baseline.last().map_or(0.0, |b| b.progress_m / loop_m);
    // The ideal stop-and-go arm follows a no-person run without lost frames; keyframes do not
    // depend on the arm, so it meets the same hand as the run.
    let reference = run_path(
        world,
        Some(&no_person(duration_s, NO_PERSON_INDEX)),
        &model.without_losses(),
        campaign_seed,
        duration_s,
    );
    (0..seeds)
        .map(|seed| {
            let mut motion = ScenarioMotion::new(world, scenario, seed);
            let run = run_motion(
                world,
                &header(seed, duration_s),
                &mut motion,
                model,
                campaign_seed,
                duration_s,
            );
            let ideal_stop = scenario.wearer.is_none().then(|| {
                let mut keyframes = ScenarioMotion::new(world, scenario, seed);
                let q0 = world.config.robot.initial_q_rad;
                ideal_stop(
                    world,
                    &reference,
                    run.q_rad.len(),
                    model.reaction_s(&world.config),
                    |t_s| keyframes.marker_at(t_s, [false; 2], &q0),
                )
            });
            let mut verdict = run.verdict;
            apply_baseline(&mut verdict, &baseline);
            let cycles = verdict.progress_m / loop_m;
            let path_m = tcp_path_m(&world.body, &run.q_rad);
            let avoidance_path_m = (cycles > 0.0 && base_cycles > 0.0)
                .then(|| path_m / cycles - base_path_m / base_cycles);
            ScenarioRun {
                seed,
                cycle_time_penalty: verdict
                    .progress_ratio
                    .filter(|r| *r > 0.0)
                    .map(|r| 1.0 / r - 1.0),
                avoidance_path_m,
                mean_separation_m: verdict.mean_separation_m,
                mode_time_s: run.mode_time_s,
                reactions: motion.reactions(),
                ideal_stop: ideal_stop.flatten(),
                verdict,
            }
        })
        .collect()
}
