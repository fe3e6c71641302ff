//! `glide-safety-campaign --paths N`: N randomised, seeded hand paths through the stages' own
//! logic in lock-step, judged against the truth; prints a table, writes `--json`, exits 1 if
//! any path had a contact under motion (2 for bad arguments or config).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use clap::Parser;

use glide_config::WorkcellConfig;
use glide_runtime::progress::Progress;
use glide_safety_campaign::lockstep::{MeasurementModel, PathVerdict, World, run_path};
use glide_safety_campaign::paths::generate;
use glide_safety_campaign::report::{format_table, table};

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
    /// (`services/start.sh --sim`, release binaries in target/release), one at a time.
    #[arg(long, default_value_t = 0)]
    real: u64,
    /// The campaign's seed: the same seed gives the same paths and verdicts.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Worker threads.
    #[arg(long, default_value_t = 2)]
    threads: usize,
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
    // Progress on stderr: every worker counts the paths it has judged into the one reporter.
    let progress = Progress::new("glide-safety-campaign", "paths", args.paths);
    let mut verdicts: Vec<PathVerdict> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..args.threads)
            .map(|w| {
                let (world, specs, model, progress) = (&world, &specs, &model, &progress);
                scope.spawn(move || {
                    specs
                        .iter()
                        .skip(w)
                        .step_by(args.threads)
                        .map(|p| {
                            let verdict = run_path(world, Some(p), model, args.seed, 30.0).0;
                            progress.inc(1);
                            verdict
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
    verdicts.sort_by_key(|v| v.index);
    anyhow::ensure!(
        verdicts.len() as u64 == args.paths,
        "a worker failed: {} of {} paths judged",
        verdicts.len(),
        args.paths
    );
    let elapsed = started.elapsed().as_secs_f64();
    let rows = table(&verdicts);
    println!(
        "glide-safety-campaign: {} paths in lock-step (seed {}), {elapsed:.1} s on {} threads",
        args.paths, args.seed, args.threads
    );
    println!("{}", format_table(&rows));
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
    if args.real > 0 {
        anyhow::ensure!(
            args.real <= args.paths,
            "--real {} is more than --paths {}",
            args.real,
            args.paths
        );
        let scratch = tempfile::tempdir()?;
        let reaction_s = model.reaction_s(&config);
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
        let progress = Progress::new("glide-safety-campaign", "real paths", args.real);
        for p in order.into_iter().take(args.real as usize) {
            progress.set_message(format!(
                "path {} ({} {})",
                p.index,
                p.kind.as_str(),
                p.target
            ));
            let started = Instant::now();
            let v = glide_safety_campaign::real::run_real(&world, p, scratch.path(), reaction_s)?;
            progress.suspend(|| println!(
                "real path {} ({} {} at {:.2} m/s): {} contact cycles, {} late, min true separation moving {} m, {:.0} s",
                p.index,
                v.kind,
                v.target,
                v.speed_m_s,
                v.contact_cycles,
                v.late_cycles,
                v.min_moving().map_or("-".to_owned(), |m| format!("{m:.3}")),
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
            "verdicts": verdicts,
            "specs": specs,
            "real_table": table(&real),
            "real_verdicts": real,
        });
        std::fs::write(path, serde_json::to_string_pretty(&doc)?)
            .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
    }
    Ok(violations == 0)
}
