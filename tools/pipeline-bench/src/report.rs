//! What pipeline-bench prints and writes: a table per run and a comparison on stdout, the
//! whole [`Report`] as JSON (`--json`), and BENCHMARKS.md-ready tables (`--markdown`).

use serde::Serialize;

use crate::machine::Machine;
use crate::pipeline::RunResult;
use crate::rate::RateStep;
use latency_probe::MeasureReport;

/// Everything one invocation measured.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// `resolutions`, `max-rate` or `soak`.
    pub mode: String,
    /// Where it ran.
    pub machine: Machine,
    /// The folder holding every run's config, start.sh output and run folder.
    pub out_dir: std::path::PathBuf,
    /// Seconds the whole invocation took.
    pub wall_s: f64,
    /// Each run, in order.
    pub runs: Vec<RunResult>,
    /// `--max-rate`: each step.
    pub rate_steps: Vec<RateStep>,
    /// `--max-rate`: the highest sustained rate, Hz.
    pub highest_sustained_hz: Option<f64>,
    /// `--max-rate`: a rate below the highest sustained one was not sustained.
    pub lower_rate_failed: bool,
}

/// A latency in ms at about three significant digits, as BENCHMARKS.md writes them.
pub fn ms(v: Option<f64>) -> String {
    match v {
        None => "–".into(),
        Some(v) if v.abs() >= 100.0 => format!("{v:.0}"),
        Some(v) if v.abs() >= 10.0 => format!("{v:.1}"),
        Some(v) if v.abs() >= 0.1 => format!("{v:.2}"),
        Some(v) => format!("{v:.3}"),
    }
}

fn pct(v: Option<f64>) -> String {
    v.map_or("–".into(), |v| format!("{v:.1}"))
}

/// `1280×720` (markdown) or `1280x720`.
fn size(r: &RunResult, times: &str) -> String {
    format!("{}{times}{}", r.spec.width_px, r.spec.height_px)
}

/// The column name of a run in comparisons.
fn column(r: &RunResult, times: &str, by_rate: bool) -> String {
    if by_rate {
        format!("{} Hz", r.spec.fps_hz)
    } else {
        size(r, times)
    }
}

/// The rows of the latency breakdown: name and measure.
fn breakdown(r: &RunResult) -> Vec<(&'static str, &MeasureReport)> {
    let f = &r.figures;
    vec![
        (
            "end to end: frame published → command left device-io",
            &f.end_to_end,
        ),
        (
            "pipeline overhead: end to end − detection, per frame",
            &f.overhead,
        ),
        ("transport camera → detector", &f.transport_camera_detector),
        ("detection (detector processing)", &f.detection),
        ("hop frame published → detector out", &f.hop_frame_detector),
        ("hop detector → supervisor out", &f.hop_detector_supervisor),
        ("hop supervisor → control out", &f.hop_supervisor_control),
        ("hop control → device-io out", &f.hop_control_device_io),
        ("control period", &f.control_period),
    ]
}

fn cpu_line(r: &RunResult) -> String {
    let parts: Vec<String> = r
        .cpu
        .iter()
        .filter(|c| !c.pids.is_empty())
        .map(|c| {
            format!(
                "{} {}{}",
                c.process,
                pct(c.percent_of_one_core),
                if c.pids.len() > 1 { " (restarted)" } else { "" }
            )
        })
        .collect();
    format!(
        "CPU, % of one core: {}; pipeline total {}",
        parts.join(", "),
        pct(r.cpu_pipeline_total)
    )
}

fn health_line(r: &RunResult) -> String {
    let f = &r.figures;
    format!(
        "camera {} Hz in the window (asked {}; its log: {} Hz over the run), detector skipped {} frames (probe: origin_frames_skipped {}, of them {} observations the probe missed); deadline misses {} in the window, {} over the run; stage restarts {} / {}; FDCM forced {} / {}; released before the window: {}; start.sh exit {}, stages killed at its stop {}",
        pct(f.camera_rate_hz),
        r.spec.fps_hz,
        pct(r.camera_summary.rate_hz),
        f.detector_frames_skipped,
        f.origin_frames_skipped,
        f.hand_probe_gaps,
        r.journal_window.deadline_misses,
        r.journal_run.deadline_misses,
        r.journal_window.restarts,
        r.journal_run.restarts,
        r.journal_window.fdcm_forced,
        r.journal_run.fdcm_forced,
        if r.released_before_window {
            "yes"
        } else {
            "NO"
        },
        r.start_sh_exit_code
            .map_or("signal".into(), |c| c.to_string()),
        r.stages_killed_at_stop
            .map_or("?".into(), |k| k.to_string()),
    )
}

/// One run's figures for the terminal.
pub fn human_run(r: &RunResult) -> String {
    let mut out = format!(
        "== {}: {} at {} Hz, scenario {}, window {:.1} s, run folder {}\n{:<56} {:>7} {:>8} {:>8} {:>8} {:>8} {:>8}\n",
        r.spec.label,
        size(r, "x"),
        r.spec.fps_hz,
        r.spec.scenario,
        r.figures.elapsed_s,
        r.run_dir.display(),
        "measure (ms)",
        "count",
        "p50",
        "p90",
        "p99",
        "p99.9",
        "max"
    );
    for (name, m) in breakdown(r) {
        out.push_str(&format!(
            "{:<56} {:>7} {:>8} {:>8} {:>8} {:>8} {:>8}\n",
            name,
            m.count,
            ms(m.p50_ms),
            ms(m.p90_ms),
            ms(m.p99_ms),
            ms(m.p999_ms),
            ms(m.max_ms)
        ));
    }
    out.push_str(&format!(
        "end to end − detection as the difference of the two histograms' p50s / p99s: {} / {} ms\n",
        ms(r.figures.overhead_p50_diff_ms),
        ms(r.figures.overhead_p99_diff_ms)
    ));
    out.push_str(&cpu_line(r));
    out.push('\n');
    out.push_str(&health_line(r));
    out.push('\n');
    out
}

/// The comparison of several runs for the terminal (p50 / p99 per run).
pub fn human_compare(runs: &[RunResult], by_rate: bool) -> String {
    if runs.len() < 2 {
        return String::new();
    }
    let mut out = format!("{:<56}", "p50 / p99 (ms)");
    for r in runs {
        out.push_str(&format!(" {:>17}", column(r, "x", by_rate)));
    }
    out.push('\n');
    let rows = breakdown(&runs[0]).len();
    for i in 0..rows {
        out.push_str(&format!("{:<56}", breakdown(&runs[0])[i].0));
        for r in runs {
            let m = breakdown(r)[i].1;
            out.push_str(&format!(
                " {:>17}",
                format!("{} / {}", ms(m.p50_ms), ms(m.p99_ms))
            ));
        }
        out.push('\n');
    }
    out.push_str(&format!(
        "{:<56}",
        "e2e − detection (diff. of the p50s / of the p99s)"
    ));
    for r in runs {
        out.push_str(&format!(
            " {:>17}",
            format!(
                "{} / {}",
                ms(r.figures.overhead_p50_diff_ms),
                ms(r.figures.overhead_p99_diff_ms)
            )
        ));
    }
    out.push('\n');
    out
}

/// The `--max-rate` steps for the terminal.
pub fn human_rates(report: &Report) -> String {
    let mut out = format!(
        "{:>8} {:>12} {:>10} {:>10} {:>9}  {}\n",
        "asked Hz", "achieved Hz", "skipped", "misses", "restarts", "sustained"
    );
    for (s, r) in report.rate_steps.iter().zip(&report.runs) {
        let why = s.shortfalls();
        out.push_str(&format!(
            "{:>8} {:>12} {:>10} {:>10} {:>9}  {}\n",
            s.asked_hz,
            pct(s.achieved_hz),
            s.detector_frames_skipped,
            s.deadline_misses,
            r.journal_window.restarts,
            if why.is_empty() {
                "yes".to_owned()
            } else {
                format!("no: {}", why.join(", "))
            }
        ));
    }
    out.push_str(&match report.highest_sustained_hz {
        Some(h) => format!(
            "highest sustained camera rate: {h} Hz{}\n",
            if report.lower_rate_failed {
                " (but a lower rate was not sustained: see above)"
            } else {
                ""
            }
        ),
        None => "highest sustained camera rate: none of the rates tried\n".to_owned(),
    });
    out
}

fn md_machine(m: &Machine, report: &Report) -> String {
    format!(
        "Machine: {} processors (`nproc`), CPU `{}`, {} GiB, {}, Linux `{}`; load at start `{}`; commit `{}` (working tree may differ); {:.0} s in all.\n\n```sh\n{}\n```\n\n",
        m.nproc,
        m.cpu_model,
        m.memory_gib.map_or("?".into(), |g| g.to_string()),
        if m.os.is_empty() { "unknown OS" } else { &m.os },
        m.kernel,
        m.load_at_start,
        m.git_head.as_deref().unwrap_or("?"),
        report.wall_s,
        m.command_line,
    )
}

fn md_header(cols: &[String], first: &str) -> String {
    let mut s = format!("| {first} |");
    for c in cols {
        s.push_str(&format!(" {c} |"));
    }
    s.push_str("\n|---|");
    for _ in cols {
        s.push_str("---|");
    }
    s.push('\n');
    s
}

/// BENCHMARKS.md-ready tables.
pub fn markdown(report: &Report) -> String {
    let runs = &report.runs;
    let by_rate = report.mode == "max-rate";
    let mut out = md_machine(&report.machine, report);
    if runs.is_empty() {
        return out;
    }
    let first = &runs[0];
    let title = match report.mode.as_str() {
        "max-rate" => format!(
            "Camera rate sweep at {}, scenario `{}`, {:.0} s measured per rate after {:.0} s warm-up",
            size(first, "×"),
            first.spec.scenario,
            first.spec.measure_s,
            first.spec.warmup_s
        ),
        "soak" => format!(
            "Soak at {} and {} Hz, scenario `{}`, {:.0} s measured after {:.0} s warm-up",
            size(first, "×"),
            first.spec.fps_hz,
            first.spec.scenario,
            first.spec.measure_s,
            first.spec.warmup_s
        ),
        _ => format!(
            "The pipeline at each resolution, {} Hz, scenario `{}`, {:.0} s measured after {:.0} s warm-up",
            first.spec.fps_hz, first.spec.scenario, first.spec.measure_s, first.spec.warmup_s
        ),
    };
    out.push_str(&format!("**{title}.**\n\n"));

    // End to end, in full.
    out.push_str(&md_header(
        &[
            "frames".into(),
            "p50".into(),
            "p90".into(),
            "p99".into(),
            "p99.9".into(),
            "max".into(),
        ],
        "end to end (ms): frame published → command left device-io",
    ));
    for r in runs {
        let e = &r.figures.end_to_end;
        out.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} |\n",
            column(r, "×", by_rate),
            e.count,
            ms(e.p50_ms),
            ms(e.p90_ms),
            ms(e.p99_ms),
            ms(e.p999_ms),
            ms(e.max_ms)
        ));
    }
    out.push('\n');

    // Where the time goes.
    let cols: Vec<String> = runs
        .iter()
        .map(|r| format!("{} p50 / p99", column(r, "×", by_rate)))
        .collect();
    out.push_str(&md_header(&cols, "where the time goes (ms)"));
    for (i, (name, _)) in breakdown(first).iter().enumerate() {
        out.push_str(&format!("| {name} |"));
        for r in runs {
            let m = breakdown(r)[i].1;
            out.push_str(&format!(" {} / {} |", ms(m.p50_ms), ms(m.p99_ms)));
        }
        out.push('\n');
    }
    out.push_str("| end to end − detection as the difference of the two histograms' p50s / p99s |");
    for r in runs {
        out.push_str(&format!(
            " {} / {} |",
            ms(r.figures.overhead_p50_diff_ms),
            ms(r.figures.overhead_p99_diff_ms)
        ));
    }
    out.push_str("\n\nThe pipeline overhead is measured per frame (its end to end minus its own detection time); the difference of the two histograms' percentiles is shown beside it for comparison with earlier figures.\n\n");

    // CPU.
    let cols: Vec<String> = runs.iter().map(|r| column(r, "×", by_rate)).collect();
    out.push_str(&md_header(
        &cols,
        "CPU, % of one core (utime + stime over the window)",
    ));
    for (i, c) in first.cpu.iter().enumerate() {
        out.push_str(&format!(
            "| {} |",
            if c.process == "start.sh" {
                "start.sh (glide-launch)"
            } else {
                &c.process
            }
        ));
        for r in runs {
            let v = r.cpu.get(i);
            let restarted = v.is_some_and(|v| v.pids.len() > 1);
            out.push_str(&format!(
                " {}{} |",
                pct(v.and_then(|v| v.percent_of_one_core)),
                if restarted { " (restarted)" } else { "" }
            ));
        }
        out.push('\n');
    }
    out.push_str("| **pipeline total** (stages, watchdog, simulators) |");
    for r in runs {
        out.push_str(&format!(" **{}** |", pct(r.cpu_pipeline_total)));
    }
    out.push_str("\n\n");

    // Health.
    out.push_str(&md_header(&cols, "health"));
    type Row = (&'static str, fn(&RunResult) -> String);
    let rows: [Row; 10] = [
        ("camera rate in the window, Hz (asked)", |r| {
            format!("{} ({})", pct(r.figures.camera_rate_hz), r.spec.fps_hz)
        }),
        ("detector observations, Hz", |r| pct(r.figures.hand_rate_hz)),
        ("frames the detector skipped (window)", |r| {
            r.figures.detector_frames_skipped.to_string()
        }),
        ("observations the probe missed / frames it left out", |r| {
            format!(
                "{} / {}",
                r.figures.hand_probe_gaps, r.figures.frames_tainted
            )
        }),
        ("deadline misses: window / whole run", |r| {
            format!(
                "{} / {}",
                r.journal_window.deadline_misses, r.journal_run.deadline_misses
            )
        }),
        ("stage restarts: window / whole run", |r| {
            format!("{} / {}", r.journal_window.restarts, r.journal_run.restarts)
        }),
        ("FDCM forced by the watchdog: window / whole run", |r| {
            format!(
                "{} / {}",
                r.journal_window.fdcm_forced, r.journal_run.fdcm_forced
            )
        }),
        ("control jitter p99 / max, ms", |r| {
            let j = &r.probe.control_jitter_ms;
            format!("{} / {}", ms(j.p99), ms(j.max))
        }),
        ("start.sh exit code", |r| {
            r.start_sh_exit_code
                .map_or("signal".into(), |c| c.to_string())
        }),
        (
            "stages killed at the stop (not stopped within watchdog.stop_timeout_s)",
            |r| {
                r.stages_killed_at_stop
                    .map_or("?".into(), |k| k.to_string())
            },
        ),
    ];
    for (name, f) in rows {
        out.push_str(&format!("| {name} |"));
        for r in runs {
            out.push_str(&format!(" {} |", f(r)));
        }
        out.push('\n');
    }
    out.push('\n');

    if by_rate {
        out.push_str("| camera.fps_hz asked | achieved (window) | frames skipped | deadline misses | sustained |\n|---|---|---|---|---|\n");
        for s in &report.rate_steps {
            let why = s.shortfalls();
            out.push_str(&format!(
                "| {} | {} | {} | {} | {} |\n",
                s.asked_hz,
                pct(s.achieved_hz),
                s.detector_frames_skipped,
                s.deadline_misses,
                if why.is_empty() {
                    "yes".to_owned()
                } else {
                    format!("no: {}", why.join(", "))
                }
            ));
        }
        out.push_str(&format!(
            "\nHighest sustained camera rate (achieved within 5 %, no deadline miss, no skipped frame): **{}**{}.\n",
            report.highest_sustained_hz.map_or("none of the rates tried".into(), |h| format!("{h} Hz")),
            if report.lower_rate_failed { " (a lower rate was not sustained)" } else { "" }
        ));
    }
    out
}
