//! `glide-safety-campaign --paths N`: N randomised, seeded hand paths through the stages' own
//! logic in lock-step, judged against the truth, each with the task's progress against the same
//! time without the person; prints a table and the progress summary, writes `--json`, exits 1
//! if any path had a contact under motion (2 for bad arguments or config).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use clap::Parser;

use glide_config::WorkcellConfig;
use glide_runtime::progress::Progress;
use glide_safety_campaign::ideal_stop::ideal_stop;
use glide_safety_campaign::lockstep::{
    MAX_PATH_S, MeasurementModel, NO_PERSON_CHECK_INDEX, NO_PERSON_INDEX, PathVerdict, World,
    no_person, no_person_progress, run_path,
};
use glide_safety_campaign::paths::{PathSpec, generate};
use glide_safety_campaign::report::{
    format_progress_summary, format_table, progress_summary, table,
};
use glide_safety_campaign::task_progress::{Baseline, Timeline, apply_baseline};

/// One run of the lock-step campaign.
enum Job<'a> {
    /// A path.
    Path(&'a PathSpec),
    /// The no-person baseline's run `i`.
    Baseline(u64),
    /// The baseline's check `j`: a no-person run of its own noise, this long, s.
    Check(u64, f64),
}

/// A job's result.
enum Done {
    Path(PathVerdict),
    Baseline(Timeline),
    Check(PathVerdict),
}

/// The mean, p10, p50 and p90 of `verdicts`' progress ratios.
fn ratio_stats(verdicts: &[PathVerdict]) -> Option<[f64; 4]> {
    let mut r: Vec<f64> = verdicts.iter().filter_map(|v| v.progress_ratio).collect();
    r.sort_by(f64::total_cmp);
    let q = |p: f64| glide_report::stats::nearest_rank(&r, p);
    let mean = r.iter().sum::<f64>() / r.len() as f64;
    Some([mean, q(0.1)?, q(0.5)?, q(0.9)?])
}

/// The real baseline runs this much longer than the longest real path, s: its arm may start
/// later after the stages' start-up, and its timeline must still cover every path's time.
const REAL_BASELINE_MARGIN_S: f64 = 2.0;

#[derive(Parser, Debug)]
#[command(
    name = "glide-safety-campaign",
    about = "Randomised hand paths judged against the truth"
)]
struct Args {
    /// The workcell config.
    #[arg(long, default_value = "config/workcell.toml")]
    config: PathBuf,
    /// Paths to run in lock-step.
    #[arg(long, default_value_t = 100)]
    paths: u64,
    /// Of those, run this many (spread over the kinds of path) through the real processes
    /// (`services/start.sh --sim`, release binaries in target/release), one at a time, after
    /// one real no-person run, their baseline of task progress.
    #[arg(long, default_value_t = 0)]
    real: u64,
    /// The campaign's seed: the same seed gives the same paths and verdicts.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Worker threads.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// No-person runs (each with measurement noise of its own) whose mean is every path's
    /// baseline of task progress; as many again check it.
    #[arg(long, default_value_t = 32)]
    baseline_runs: u64,
    /// Shortest capture → observation latency of the measurement model, s.
    #[arg(long)]
    latency_min_s: Option<f64>,
    /// Longest capture → observation latency, s.
    #[arg(long)]
    latency_max_s: Option<f64>,
    /// Position noise per axis, m.
    #[arg(long)]
    position_noise_m: Option<f64>,
    /// Frames without the marker, fraction.
    #[arg(long)]
    dropout: Option<f64>,
    /// The camera as the simulated webcam makes it: the model `perception-bench webcam
    /// --sensor-model FILE` fitted (stamps at the start of exposure, the camera's latency,
    /// losses and errors by the hand's speed and distance) in place of `--position-noise-m`
    /// and `--dropout`; the real paths then run with that webcam (`[camera.sim.webcam]` of its
    /// timing, the intrinsics with its lens).
    #[arg(long)]
    sensor_model: Option<PathBuf>,
    /// Write every path's verdict and the table here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Instead of a campaign: time the supervisor's update and the separation over N cycles
    /// and print the percentiles.
    #[arg(long)]
    bench_monitor: Option<usize>,
    /// Write every path as a scenario file into this folder (to play one by hand with
    /// `services/start.sh --sim --scenario FILE`).
    #[arg(long)]
    write_scenarios: Option<PathBuf>,
    /// Instead of a campaign: this scenario of the simulated workcell (a `[wearer]` who reacts
    /// to the motors, or keyframes) in lock-step over `--seeds` seeds, judged by the truth and
    /// measured against the task without the person.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// `--scenario`: seeds to run (the wearer's seed plus 0 to N − 1).
    #[arg(long, default_value_t = 3)]
    seeds: u64,
    /// `--scenario`: how long each run lasts, s.
    #[arg(long, default_value_t = 62.0)]
    duration: f64,
}

fn main() -> ExitCode {
    let args = Args::parse();
    match run(&args) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        Err(e) => {
            eprintln!("glide-safety-campaign: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn run(args: &Args) -> anyhow::Result<bool> {
    let config = WorkcellConfig::load(&args.config)?;
    let mut model = MeasurementModel::default();
    for (value, field, name) in [
        (
            args.latency_min_s,
            &mut model.latency_min_s,
            "--latency-min-s",
        ),
        (
            args.latency_max_s,
            &mut model.latency_max_s,
            "--latency-max-s",
        ),
        (
            args.position_noise_m,
            &mut model.position_noise_m,
            "--position-noise-m",
        ),
        (args.dropout, &mut model.dropout, "--dropout"),
    ] {
        if let Some(v) = value {
            anyhow::ensure!(
                v.is_finite() && (0.0..=1.0).contains(&v),
                "{name} {v}: expected a number from 0 to 1"
            );
            *field = v;
        }
    }
    let sensor = match &args.sensor_model {
        Some(file) => {
            let sensor = glide_safety_campaign::sensor::SensorModelFile::load(file)
                .map_err(|e| anyhow::anyhow!(e))?;
            println!(
                "sensor model {}: the simulated webcam ({}), fitted from {}",
                file.display(),
                sensor.intrinsics_file.display(),
                sensor.measured_by
            );
            model.webcam = Some(sensor.model);
            Some(sensor)
        }
        None => None,
    };
    anyhow::ensure!(
        model.latency_min_s <= model.latency_max_s,
        "--latency-min-s {} is above --latency-max-s {}",
        model.latency_min_s,
        model.latency_max_s
    );
    anyhow::ensure!(
        args.threads >= 1,
        "--threads 0: expected at least one worker"
    );
    anyhow::ensure!(
        (1..=1000).contains(&args.baseline_runs),
        "--baseline-runs {}: expected 1 to 1000 runs",
        args.baseline_runs
    );
    let world = World::new(config.clone(), &model, args.seed)?;
    if let Some(cycles) = args.bench_monitor {
        anyhow::ensure!(
            cycles >= 1000,
            "--bench-monitor {cycles}: expected at least 1000 cycles"
        );
        for t in glide_safety_campaign::bench::bench_monitor(&world, cycles)? {
            println!(
                "{}: {} calls, p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs",
                t.what, t.calls, t.p50_us, t.p99_us, t.p999_us, t.max_us
            );
        }
        return Ok(true);
    }
    if let Some(file) = &args.scenario {
        return run_scenario_file(args, &world, &model, file);
    }
    let started = Instant::now();
    let specs: Vec<_> = (0..args.paths)
        .map(|i| generate(args.seed, i, &world.person, &world.camera, &world))
        .collect();
    if let Some(dir) = &args.write_scenarios {
        std::fs::create_dir_all(dir)
            .map_err(|e| anyhow::anyhow!("cannot create {}: {e}", dir.display()))?;
        for p in &specs {
            let file = dir.join(format!("campaign-path-{}.toml", p.index));
            std::fs::write(
                &file,
                glide_safety_campaign::real::scenario_toml(
                    p,
                    glide_safety_campaign::real::STARTUP_S,
                ),
            )
            .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", file.display()))?;
        }
    }
    // The no-person baseline: `--baseline-runs` runs as long as the longest path, each with
    // measurement noise of its own, averaged cycle by cycle; every path's baseline is that
    // mean at the path's own length (a no-person run is the same cycle by cycle whatever its
    // length). Lost frames stop the arm with nobody near, so one run alone would be a noisy
    // yardstick. As many runs again, each as long as one of the paths, check it: their
    // ratios must come out about 1. One run without lost frames shows what those cost, and is
    // the path the ideal stop-and-go arm follows beside each path's person.
    let longest_s = specs
        .iter()
        .map(|p| p.duration_s.min(MAX_PATH_S))
        .fold(0.0, f64::max);
    let runs = args.baseline_runs;
    let reference = run_path(
        &world,
        Some(&no_person(longest_s, NO_PERSON_INDEX)),
        &model.without_losses(),
        args.seed,
        longest_s,
    );
    let reaction_s = model.reaction_s(&config);
    let mut jobs: Vec<Job> = (0..runs).map(Job::Baseline).collect();
    if !specs.is_empty() {
        jobs.extend((0..runs).map(|j| {
            let duration_s = specs[(j % specs.len() as u64) as usize].duration_s;
            Job::Check(j, duration_s.min(MAX_PATH_S))
        }));
    }
    jobs.extend(specs.iter().map(Job::Path));
    // Progress on stderr: every worker counts the runs it has done into the one reporter.
    let progress = Progress::new(
        "glide-safety-campaign",
        "runs (paths and no-person)",
        jobs.len() as u64,
    );
    let done: Vec<Done> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..args.threads)
            .map(|w| {
                let (world, jobs, model, progress, reference) =
                    (&world, &jobs, &model, &progress, &reference);
                scope.spawn(move || {
                    jobs.iter()
                        .skip(w)
                        .step_by(args.threads)
                        .map(|job| {
                            let done = match *job {
                                Job::Path(p) => {
                                    let run =
                                        run_path(world, Some(p), model, args.seed, MAX_PATH_S);
                                    let mut verdict = run.verdict;
                                    verdict.ideal_stop_ratio = ideal_stop(
                                        world,
                                        reference,
                                        run.q_rad.len(),
                                        reaction_s,
                                        |t_s| p.marker_at(t_s),
                                    )
                                    .and_then(|i| i.ratio());
                                    Done::Path(verdict)
                                }
                                Job::Baseline(i) => Done::Baseline(no_person_progress(
                                    world,
                                    model,
                                    args.seed,
                                    NO_PERSON_INDEX - i,
                                    longest_s,
                                )),
                                Job::Check(j, duration_s) => Done::Check(
                                    run_path(
                                        world,
                                        Some(&no_person(duration_s, NO_PERSON_CHECK_INDEX - j)),
                                        model,
                                        args.seed,
                                        MAX_PATH_S,
                                    )
                                    .verdict,
                                ),
                            };
                            progress.inc(1);
                            done
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|h| h.join().unwrap_or_default())
            .collect()
    });
    progress.finish();
    anyhow::ensure!(
        done.len() == jobs.len(),
        "a worker failed: {} of {} runs done",
        done.len(),
        jobs.len()
    );
    let (mut verdicts, mut checks, mut baseline_runs) = (Vec::new(), Vec::new(), Vec::new());
    for d in done {
        match d {
            Done::Path(v) => verdicts.push(v),
            Done::Check(v) => checks.push(v),
            Done::Baseline(t) => baseline_runs.push(t),
        }
    }
    verdicts.sort_by_key(|v| v.index);
    // Check j has index NO_PERSON_CHECK_INDEX - j: in the order of j.
    checks.sort_by_key(|v| std::cmp::Reverse(v.index));
    let no_person_baseline = Baseline::mean_of(&baseline_runs);
    for v in verdicts.iter_mut().chain(checks.iter_mut()) {
        apply_baseline(v, &no_person_baseline);
    }
    let elapsed = started.elapsed().as_secs_f64();
    let rows = table(&verdicts);
    let progress_groups = progress_summary(&verdicts);
    println!(
        "glide-safety-campaign: {} paths in lock-step (seed {}), {elapsed:.1} s on {} threads",
        args.paths, args.seed, args.threads
    );
    println!("{}", format_table(&rows));
    let baseline_end = no_person_baseline.last();
    let no_frame_lost_end = reference.progress.last();
    let lost_frames_cost = match (baseline_end, no_frame_lost_end) {
        (Some(b), Some(p)) if p.progress_m > 0.0 => Some(1.0 - b.progress_m / p.progress_m),
        _ => None,
    };
    println!(
        "no-person baseline: the mean of {runs} runs with measurement noise of their own, {:.2} m of the task's path ({:.1} waypoints) in {longest_s:.1} s; with no frame lost {:.2} m: lost frames alone cost {} of the task with nobody near",
        baseline_end.map_or(0.0, |b| b.progress_m),
        baseline_end.map_or(0.0, |b| b.waypoints_reached),
        no_frame_lost_end.map_or(0.0, |p| p.progress_m),
        // `+ 0.0` turns a -0 into 0 for the print.
        lost_frames_cost.map_or("-".to_owned(), |c| format!(
            "{:.0} %",
            (c * 1e2).round() + 0.0
        )),
    );
    let check_ratios = ratio_stats(&checks);
    println!(
        "no-person check: {} more no-person runs, each as long as a path, against the baseline: progress ratio mean {}, p50 {}, p10-p90 {} (the spread a path's ratio has from its measurement noise alone)",
        checks.len(),
        check_ratios.map_or("-".to_owned(), |q| format!("{:.2}", q[0])),
        check_ratios.map_or("-".to_owned(), |q| format!("{:.2}", q[2])),
        check_ratios.map_or("-".to_owned(), |q| format!("{:.2}-{:.2}", q[1], q[3])),
    );
    println!("{}", format_progress_summary(&progress_groups));
    let violations: Vec<&PathVerdict> = verdicts.iter().filter(|v| v.violated()).collect();
    for v in &violations {
        println!(
            "VIOLATION: path {} ({} {} at {:.2} m/s): contact under motion for {} cycles, min true separation while moving {:.3} m at the {}",
            v.index,
            v.kind,
            v.target,
            v.speed_m_s,
            v.contact_cycles,
            v.min_separation_moving_m,
            v.min_link
        );
    }
    let mut real = Vec::new();
    let mut real_baseline: Option<PathVerdict> = None;
    if args.real > 0 {
        anyhow::ensure!(
            args.real <= args.paths,
            "--real {} is more than --paths {}",
            args.real,
            args.paths
        );
        let scratch = tempfile::tempdir()?;
        // With the webcam's model the real pipeline renders that webcam.
        let webcam_config = match &sensor {
            Some(s) => Some(glide_safety_campaign::real::webcam_config(
                &args.config,
                &s.intrinsics_file,
                &s.model,
            )?),
            None => None,
        };
        let real_config = webcam_config.as_ref().map(|c| c.path.as_path());
        // Every kind of path in turn (the first of each kind and target, then the next), those
        // that start in the camera's view first within each kind.
        let mut order: Vec<&glide_safety_campaign::paths::PathSpec> = specs.iter().collect();
        let rank = |p: &glide_safety_campaign::paths::PathSpec| {
            specs
                .iter()
                .filter(|q| {
                    (q.kind, q.target) == (p.kind, p.target)
                        && (!q.start_in_view, q.index) < (!p.start_in_view, p.index)
                })
                .count()
        };
        order.sort_by_key(|p| (rank(p), p.index));
        order.truncate(args.real as usize);
        // One real no-person baseline, longer than the longest real path; each path's
        // baseline is its timeline at the path's own time since the arm first moved.
        let baseline_s =
            order.iter().map(|p| p.duration_s).fold(0.0, f64::max) + REAL_BASELINE_MARGIN_S;
        let progress = Progress::new("glide-safety-campaign", "real paths", args.real + 1);
        progress.set_message(format!("the no-person baseline ({baseline_s:.1} s)"));
        let started = Instant::now();
        let base = glide_safety_campaign::real::run_real(
            &world,
            &glide_safety_campaign::real::no_person_real(baseline_s),
            scratch.path(),
            reaction_s,
            real_config,
        )?;
        let base_end = base.progress.last();
        progress.suspend(|| println!(
            "real no-person baseline: {:.2} m of the task's path, {} waypoints (control's journal: {}) in {:.1} s since the arm first moved; {} contact cycles, {} FDCM entries ({}), {:.0} s",
            base_end.map_or(0.0, |b| b.progress_m),
            base_end.map_or(0, |b| b.waypoints_reached),
            base.journal_waypoints,
            base_end.map_or(0.0, |b| b.t_s),
            base.verdict.contact_cycles,
            base.verdict.fdcm_entries,
            base.fdcm_reasons.join("; "),
            started.elapsed().as_secs_f64()
        ));
        progress.inc(1);
        real_baseline = Some(base.verdict.clone());
        // One real run: its own timeline is the baseline.
        let base_progress = Baseline::mean_of(std::slice::from_ref(&base.progress));
        for p in order {
            progress.set_message(format!(
                "path {} ({} {})",
                p.index,
                p.kind.as_str(),
                p.target
            ));
            let started = Instant::now();
            let run = glide_safety_campaign::real::run_real(
                &world,
                p,
                scratch.path(),
                reaction_s,
                real_config,
            )?;
            let mut v = run.verdict;
            apply_baseline(&mut v, &base_progress);
            progress.suspend(|| println!(
                "real path {} ({} {} at {:.2} m/s): {} contact cycles, {} late, min true separation moving {} m, task progress {:.2} m against {:.2} m without the person in {:.1} s (ratio {}), {} waypoints (control's journal: {}), {:.0} s",
                p.index,
                v.kind,
                v.target,
                v.speed_m_s,
                v.contact_cycles,
                v.late_cycles,
                v.min_moving().map_or("-".to_owned(), |m| format!("{m:.3}")),
                v.progress_m,
                v.baseline_progress_m,
                v.progress_window_s,
                v.progress_ratio.map_or("-".to_owned(), |r| format!("{r:.2}")),
                v.waypoints_reached,
                run.journal_waypoints,
                started.elapsed().as_secs_f64()
            ));
            progress.inc(1);
            real.push(v);
        }
        progress.finish();
        println!(
            "\nthrough the real processes ({} paths):\n{}",
            real.len(),
            format_table(&table(&real))
        );
        println!("{}", format_progress_summary(&progress_summary(&real)));
        for v in real.iter().filter(|v| v.violated()) {
            println!(
                "VIOLATION (real): path {} ({} {} at {:.2} m/s): contact under motion for {} states",
                v.index, v.kind, v.target, v.speed_m_s, v.contact_cycles
            );
        }
    }
    let violations = violations.len() + real.iter().filter(|v| v.violated()).count();
    if let Some(path) = &args.json {
        let doc = serde_json::json!({
            "seed": args.seed,
            "paths": args.paths,
            "elapsed_s": elapsed,
            "measurement_model": model,
            "table": rows,
            "progress_summary": progress_groups,
            "baseline": {
                "runs": runs,
                "duration_s": longest_s,
                "progress_m": baseline_end.map(|b| b.progress_m),
                "waypoints_reached": baseline_end.map(|b| b.waypoints_reached),
                "no_frame_lost_progress_m": no_frame_lost_end.map(|p| p.progress_m),
                "lost_frames_cost": lost_frames_cost,
            },
            "no_person_check": {
                "progress_ratio_mean_p10_p50_p90": check_ratios,
                "verdicts": checks,
            },
            "verdicts": verdicts,
            "specs": specs,
            "real_table": table(&real),
            "real_progress_summary": progress_summary(&real),
            "real_baseline": real_baseline,
            "real_verdicts": real,
        });
        std::fs::write(path, serde_json::to_string_pretty(&doc)?)
            .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
    }
    Ok(violations == 0)
}

/// `--scenario FILE`: the scenario's seeds in lock-step, one line each and the medians; false
/// when the moving arm touched the person in any.
fn run_scenario_file(
    args: &Args,
    world: &World,
    model: &MeasurementModel,
    file: &std::path::Path,
) -> anyhow::Result<bool> {
    use glide_safety_campaign::scenario_run::run_scenario;
    anyhow::ensure!(
        (1..=100).contains(&args.seeds),
        "--seeds {}: expected 1 to 100",
        args.seeds
    );
    anyhow::ensure!(
        args.duration.is_finite() && (1.0..=3600.0).contains(&args.duration),
        "--duration {}: expected 1 to 3600 s",
        args.duration
    );
    let scenario = glide_sim_workcell::scenario::Scenario::load(file)?;
    let runs = run_scenario(
        world,
        &scenario,
        model,
        args.seed,
        args.seeds,
        args.duration,
        args.baseline_runs,
    );
    println!(
        "{}: {} seeds of {:.0} s in lock-step, against {} no-person runs",
        file.display(),
        args.seeds,
        args.duration,
        args.baseline_runs
    );
    println!(
        "| seed | waypoints (no person) | task-time penalty | avoidance path a cycle | min / mean separation | min moving | FDCM entries | mode 1/2/3/4 s | reactions | contacts | ideal stop-and-go arm: waypoints (no person, no frame lost) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    let percent = |v: Option<f64>| v.map_or("-".to_owned(), |v| format!("{:+.1} %", 100.0 * v));
    let cm = |v: Option<f64>| v.map_or("-".to_owned(), |v| format!("{:.1} cm", 100.0 * v));
    for r in &runs {
        let v = &r.verdict;
        println!(
            "| {} | {} ({:.1}) | {} | {} | {:.3} / {:.3} m | {:.3} m | {} | {:.1}/{:.1}/{:.1}/{:.1} | {} | {} | {} |",
            r.seed,
            v.waypoints_reached,
            v.baseline_waypoints_reached,
            percent(r.cycle_time_penalty),
            cm(r.avoidance_path_m),
            v.min_separation_m,
            v.mean_separation_m,
            v.min_separation_moving_m,
            v.fdcm_entries,
            r.mode_time_s[0],
            r.mode_time_s[1],
            r.mode_time_s[2],
            r.mode_time_s[3],
            r.reactions,
            v.contact_cycles,
            r.ideal_stop.map_or("-".to_owned(), |i| format!(
                "{} ({})",
                i.waypoints_reached, i.reference_waypoints_reached
            ))
        );
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        glide_report::stats::nearest_rank(&v, 0.5)
    };
    println!(
        "median: task-time penalty {}, avoidance path a cycle {}",
        percent(median(
            runs.iter().filter_map(|r| r.cycle_time_penalty).collect()
        )),
        cm(median(
            runs.iter().filter_map(|r| r.avoidance_path_m).collect()
        ))
    );
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&runs)?)
            .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
    }
    Ok(runs.iter().all(|r| !r.verdict.violated()))
}
