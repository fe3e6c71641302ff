//! `glide-report --plots`: the paper's figures, drawn from a recording (`start.sh --record`).
//!
//! [`PlotData::from_recording`] pulls the series out of the recorded services (plain data, unit
//! tested); [`write_plots`] draws them as PNGs with `plotters`:
//!
//! - `distance.png`: `d_RO`, the FDCM threshold `max(d_ACT, S_p)` and `S_p` over time, `d_AT`
//!   and `d_ACT` as lines, the safety mode of every cycle as a band behind (the paper's distance
//!   figure);
//! - `path.png`: the TCP's path seen from above (base frame x–y) with the tracked hand's, and
//!   the no-person baseline's TCP path when given (the paper's path figure);
//! - `orientation.png`: the marker's inclinations against their targets and the ±band (the
//!   paper's orientation figure);
//! - `latency.png`: a histogram per hop of the safety chain, from the messages' stamps
//!   (`glide_record::view::Hops`, as the live view's latency plot).
//!
//! Thresholds and bands come from the workcell file the recording carries, read by the crate
//! that owns each section (`glide_supervisor::SafetyParams`, `OrientationParams`).

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use glide_record::Topic;
use glide_record::format::decode;
use glide_record::replay::Recording;
use glide_record::view::{HOP_NAMES, Hops};
use glide_supervisor::{OrientationParams, SafetyParams};
use ipc_types::{HandObservation, RobotCommand, RobotState, SafetyMode, SafetyState};
use plotters::coord::Shift;
use plotters::prelude::*;

/// The figures `--plots` writes: file name and size in pixels.
pub const FIGURES: [(&str, (u32, u32)); 4] = [
    ("distance.png", (1200, 600)),
    ("path.png", (900, 900)),
    ("orientation.png", (1200, 700)),
    ("latency.png", (1200, 800)),
];

/// Where the text's font is read from (Debian/Ubuntu's `fonts-dejavu-core`, which
/// tools/install-deps.sh installs).
pub const FONT_PATH: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

/// Why the figures could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The font for the figures' text is missing.
    #[error(
        "{FONT_PATH}: {0} (the figures' font; tools/install-deps.sh installs fonts-dejavu-core)"
    )]
    Font(String),
    /// The recording has nothing to draw a figure from.
    #[error("the recording has no {0} messages to plot")]
    NoData(&'static str),
    /// The recorded workcell file does not parse.
    #[error("the recording's workcell file, [{section}]: {why}")]
    Config { section: &'static str, why: String },
    /// Drawing or writing a PNG failed.
    #[error("{path}: {why}")]
    Draw { path: PathBuf, why: String },
}

/// One supervisor cycle as the distance figure shows it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetySample {
    /// Seconds since the recording's first message.
    pub t_s: f64,
    /// The safety mode's wire value.
    pub mode: u8,
    /// `d_RO`, metres, when the separation is known.
    pub d_ro_m: Option<f64>,
    /// `S_p`, metres (when known).
    pub protective_m: Option<f64>,
    /// `max(d_ACT, S_p)`, metres (when known).
    pub threshold_m: Option<f64>,
}

/// One hop of the safety chain and its latencies.
#[derive(Debug, Clone, PartialEq)]
pub struct Hop {
    /// What the hop is (a `glide_record::view::HOP_NAMES` entry).
    pub name: &'static str,
    /// Its latencies, milliseconds.
    pub latencies_ms: Vec<f64>,
}

/// What the figures are drawn from.
#[derive(Debug, Clone)]
pub struct PlotData {
    /// Every supervisor cycle.
    pub safety: Vec<SafetySample>,
    /// The TCP's measured path, base frame x–y, metres.
    pub tcp_xy_m: Vec<(f64, f64)>,
    /// The tracked hand's path (visible observations), base frame x–y, metres.
    pub hand_xy_m: Vec<(f64, f64)>,
    /// The marker's inclinations (time s, about x rad, about y rad), visible observations.
    pub inclinations: Vec<(f64, f64, f64)>,
    /// The hops of the safety chain.
    pub hops: Vec<Hop>,
    /// The `[safety]` thresholds the run had, when the recording carries its workcell file.
    pub safety_params: Option<SafetyParams>,
    /// The `[orientation]` targets and band the run had, likewise.
    pub orientation_params: Option<OrientationParams>,
}

fn section<T: serde::de::DeserializeOwned>(
    table: &toml::Table,
    name: &'static str,
) -> Result<Option<T>, PlotError> {
    let Some(value) = table.get(name) else {
        return Ok(None);
    };
    value
        .clone()
        .try_into()
        .map(Some)
        .map_err(|e: toml::de::Error| PlotError::Config {
            section: name,
            why: e.to_string(),
        })
}

impl PlotData {
    /// The series of `recording`.
    pub fn from_recording(recording: &Recording) -> Result<Self, PlotError> {
        let start_ns = recording.start_ns();
        let t_s = |ns: u64| ns.saturating_sub(start_ns) as f64 * 1e-9;
        let mut data = PlotData {
            safety: Vec::new(),
            tcp_xy_m: Vec::new(),
            hand_xy_m: Vec::new(),
            inclinations: Vec::new(),
            hops: HOP_NAMES
                .iter()
                .map(|&name| Hop {
                    name,
                    latencies_ms: Vec::new(),
                })
                .collect(),
            safety_params: None,
            orientation_params: None,
        };
        let mut hops = Hops::default();
        if let Some(text) = &recording.config {
            let table: toml::Table =
                text.parse()
                    .map_err(|e: toml::de::Error| PlotError::Config {
                        section: "(file)",
                        why: e.to_string(),
                    })?;
            data.safety_params = section(&table, "safety")?;
            data.orientation_params = section(&table, "orientation")?;
        }
        for m in &recording.messages {
            // A message's size was checked when the recording was read; one that still does not
            // decode is skipped rather than drawn.
            match m.topic {
                Topic::Safety => {
                    let Ok(s) = decode::<SafetyState>(m.topic, &m.bytes) else {
                        continue;
                    };
                    let known = s.separation_known == 1;
                    let when = |v: f64| (known && v.is_finite()).then_some(v);
                    data.safety.push(SafetySample {
                        t_s: t_s(m.log_time_ns),
                        mode: s.mode,
                        d_ro_m: when(s.d_ro_m),
                        protective_m: when(s.protective_distance_m),
                        threshold_m: when(s.fdcm_threshold_m),
                    });
                    for (i, ms) in hops.safety(&s) {
                        data.hops[i].latencies_ms.push(ms);
                    }
                }
                Topic::RobotState => {
                    let Ok(s) = decode::<RobotState>(m.topic, &m.bytes) else {
                        continue;
                    };
                    let [x, y, _] = s.tcp_in_base_m;
                    if x.is_finite() && y.is_finite() && s.stamp.seq % 10 == 0 {
                        data.tcp_xy_m.push((x, y));
                    }
                }
                Topic::Hand => {
                    let Ok(h) = decode::<HandObservation>(m.topic, &m.bytes) else {
                        continue;
                    };
                    for (i, ms) in hops.hand(&h) {
                        data.hops[i].latencies_ms.push(ms);
                    }
                    if h.visible == 1 {
                        let [x, y, _] = h.hand_in_base_m;
                        if x.is_finite() && y.is_finite() {
                            data.hand_xy_m.push((x, y));
                        }
                        if h.inclination_x_rad.is_finite() && h.inclination_y_rad.is_finite() {
                            data.inclinations.push((
                                t_s(m.log_time_ns),
                                h.inclination_x_rad,
                                h.inclination_y_rad,
                            ));
                        }
                    }
                }
                Topic::RobotCommand => {
                    let Ok(c) = decode::<RobotCommand>(m.topic, &m.bytes) else {
                        continue;
                    };
                    for (i, ms) in hops.command(&c) {
                        data.hops[i].latencies_ms.push(ms);
                    }
                }
                _ => {}
            }
        }
        if data.safety.is_empty() {
            return Err(PlotError::NoData("safety-state"));
        }
        if data.tcp_xy_m.is_empty() {
            return Err(PlotError::NoData("robot-state"));
        }
        Ok(data)
    }
}

/// Registers the font once; plotters draws all text with it.
fn font() -> Result<(), PlotError> {
    static FONT: OnceLock<Result<(), String>> = OnceLock::new();
    FONT.get_or_init(|| {
        let bytes = std::fs::read(FONT_PATH).map_err(|e| e.to_string())?;
        // plotters keeps the font for the process's life.
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
            .map_err(|_| "not a TrueType font".to_owned())
    })
    .clone()
    .map_err(PlotError::Font)
}

fn mode_colour(mode: u8) -> RGBColor {
    match SafetyMode::from_u8(mode) {
        Some(SafetyMode::Free) => RGBColor(220, 240, 220),
        Some(SafetyMode::Avoid) => RGBColor(255, 236, 190),
        Some(SafetyMode::Critical) => RGBColor(250, 200, 200),
        Some(SafetyMode::Lost) | None => RGBColor(215, 215, 215),
    }
}

/// Splits `samples` into runs where `value` is known, for lines with gaps.
fn known_runs(
    samples: &[SafetySample],
    value: impl Fn(&SafetySample) -> Option<f64>,
) -> Vec<Vec<(f64, f64)>> {
    let mut runs = vec![Vec::new()];
    for s in samples {
        match value(s) {
            Some(v) => runs.last_mut().map_or((), |r| r.push((s.t_s, v))),
            None if runs.last().is_some_and(|r| !r.is_empty()) => runs.push(Vec::new()),
            None => {}
        }
    }
    runs.retain(|r| !r.is_empty());
    runs
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

fn draw_distance(area: &Area, data: &PlotData) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<_>| e.to_string();
    let t_end = data.safety.last().map_or(1.0, |s| s.t_s).max(1e-3);
    let d_at = data.safety_params.map(|p| p.d_at_m);
    let d_max = data
        .safety
        .iter()
        .filter_map(|s| s.d_ro_m)
        .fold(d_at.unwrap_or(0.3) * 1.5, f64::max)
        .min(2.0);
    let mut chart = ChartBuilder::on(area)
        .caption("Separation d_RO and thresholds; background: safety mode (green free, amber avoid, red critical, grey lost)", ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_end, 0.0..d_max)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("time since the recording began, s")
        .y_desc("metres")
        .draw()
        .map_err(e)?;
    let bands = data.safety.windows(2).map(|w| {
        Rectangle::new(
            [(w[0].t_s, 0.0), (w[1].t_s, d_max)],
            mode_colour(w[0].mode).filled(),
        )
    });
    chart.draw_series(bands).map_err(e)?;
    type Series<'a> = (
        &'a str,
        RGBColor,
        Box<dyn Fn(&SafetySample) -> Option<f64> + 'a>,
    );
    let lines: [Series; 3] = [
        ("d_RO", BLUE, Box::new(|s| s.d_ro_m.map(|d| d.min(d_max)))),
        (
            "FDCM threshold max(d_ACT, S_p)",
            RED,
            Box::new(|s| s.threshold_m),
        ),
        ("S_p (ISO/TS 15066)", MAGENTA, Box::new(|s| s.protective_m)),
    ];
    for (label, colour, value) in lines {
        let mut labelled = false;
        for run in known_runs(&data.safety, value) {
            let series = chart
                .draw_series(LineSeries::new(run, colour.stroke_width(2)))
                .map_err(e)?;
            if !labelled {
                series.label(label).legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 20, y)], colour.stroke_width(2))
                });
                labelled = true;
            }
        }
    }
    if let Some(p) = data.safety_params {
        for (label, d, colour) in [
            ("d_AT", p.d_at_m, RGBColor(200, 120, 0)),
            ("d_ACT", p.d_act_m, RGBColor(150, 0, 0)),
        ] {
            chart
                .draw_series(LineSeries::new(
                    [(0.0, d), (t_end, d)],
                    colour.stroke_width(1),
                ))
                .map_err(e)?
                .label(format!("{label} = {d:.2} m"))
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], colour));
        }
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(e)?;
    Ok(())
}

fn draw_path(area: &Area, data: &PlotData, baseline: Option<&PlotData>) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<_>| e.to_string();
    let points = data
        .tcp_xy_m
        .iter()
        .chain(&data.hand_xy_m)
        .chain(baseline.map_or(&[][..], |b| &b.tcp_xy_m[..]));
    let (mut lo_x, mut hi_x, mut lo_y, mut hi_y) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in points {
        (lo_x, hi_x, lo_y, hi_y) = (lo_x.min(x), hi_x.max(x), lo_y.min(y), hi_y.max(y));
    }
    // Equal scales on both axes: a square view around the paths' middle.
    let half = ((hi_x - lo_x).max(hi_y - lo_y) * 0.55).max(0.05);
    let (cx, cy) = ((lo_x + hi_x) / 2.0, (lo_y + hi_y) / 2.0);
    let mut chart = ChartBuilder::on(area)
        .caption("TCP path seen from above, base frame", ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(cx - half..cx + half, cy - half..cy + half)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("x_base, m")
        .y_desc("y_base, m")
        .draw()
        .map_err(e)?;
    if let Some(b) = baseline {
        let grey = RGBColor(150, 150, 150);
        chart
            .draw_series(LineSeries::new(
                b.tcp_xy_m.iter().copied(),
                grey.stroke_width(3),
            ))
            .map_err(e)?
            .label("TCP, no-person baseline")
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], grey.stroke_width(3)));
    }
    chart
        .draw_series(LineSeries::new(
            data.tcp_xy_m.iter().copied(),
            BLUE.stroke_width(2),
        ))
        .map_err(e)?
        .label("TCP, this run")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLUE.stroke_width(2)));
    let green = RGBColor(0, 150, 0);
    chart
        .draw_series(
            data.hand_xy_m
                .iter()
                .map(|&p| Circle::new(p, 2, green.filled())),
        )
        .map_err(e)?
        .label("hand, as tracked")
        .legend(move |(x, y)| Circle::new((x + 10, y), 3, green.filled()));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(e)?;
    Ok(())
}

fn draw_orientation(area: &Area, data: &PlotData) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<_>| e.to_string();
    let deg = f64::to_degrees;
    let panels = area.split_evenly((2, 1));
    let t_end = data.safety.last().map_or(1.0, |s| s.t_s).max(1e-3);
    // A panel's title, the inclination it reads from a sample, and its target.
    type Axis<'a> = (&'a str, fn(&(f64, f64, f64)) -> f64, Option<f64>);
    let axes: [Axis; 2] = [
        (
            "about the camera x axis",
            |i| i.1,
            data.orientation_params.map(|p| p.target_x_rad),
        ),
        (
            "about the camera y axis",
            |i| i.2,
            data.orientation_params.map(|p| p.target_y_rad),
        ),
    ];
    for (panel, (name, value, target)) in panels.iter().zip(axes) {
        let values: Vec<(f64, f64)> = data
            .inclinations
            .iter()
            .map(|i| (i.0, deg(value(i))))
            .collect();
        let band = data.orientation_params.map(|p| deg(p.band_rad));
        let centre = target.map(deg).unwrap_or_else(|| {
            values.iter().map(|v| v.1).sum::<f64>() / values.len().max(1) as f64
        });
        let spread = values
            .iter()
            .map(|v| (v.1 - centre).abs())
            .fold(band.unwrap_or(5.0) * 2.0, f64::max)
            .min(90.0);
        let mut chart = ChartBuilder::on(panel)
            .caption(
                format!(
                    "Marker inclination {name}{}",
                    band.map_or(String::new(), |b| format!(
                        ": target and the +-{b:.1} deg band"
                    ))
                ),
                ("sans-serif", 18),
            )
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..t_end, centre - spread..centre + spread)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("time since the recording began, s")
            .y_desc("deg")
            .draw()
            .map_err(e)?;
        if let (Some(t), Some(b)) = (target, band) {
            let t = deg(t);
            chart
                .draw_series([Rectangle::new(
                    [(0.0, t - b), (t_end, t + b)],
                    RGBColor(220, 235, 250).filled(),
                )])
                .map_err(e)?;
            chart
                .draw_series(LineSeries::new(
                    [(0.0, t), (t_end, t)],
                    BLACK.stroke_width(1),
                ))
                .map_err(e)?;
        }
        chart
            .draw_series(LineSeries::new(values, BLUE.stroke_width(2)))
            .map_err(e)?;
    }
    Ok(())
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    crate::stats::nearest_rank(sorted, q).unwrap_or(f64::NAN)
}

fn draw_latency(area: &Area, data: &PlotData) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<_>| e.to_string();
    const BINS: usize = 40;
    for (panel, hop) in area.split_evenly((2, 2)).iter().zip(&data.hops) {
        let mut sorted = hop.latencies_ms.clone();
        sorted.sort_by(f64::total_cmp);
        let (p50, p99) = (percentile(&sorted, 0.5), percentile(&sorted, 0.99));
        // Up to the 99.9th percentile, so one outlier does not squeeze the rest into a bar.
        let x_max = (percentile(&sorted, 0.999) * 1.1).max(0.01);
        let width = x_max / BINS as f64;
        let mut counts = [0u32; BINS];
        for v in &sorted {
            counts[((v / width) as usize).min(BINS - 1)] += 1;
        }
        let y_max = counts.iter().copied().max().unwrap_or(0).max(1);
        let mut chart = ChartBuilder::on(panel)
            .caption(
                format!(
                    "{}: n {}, p50 {p50:.2} ms, p99 {p99:.2} ms",
                    hop.name,
                    sorted.len()
                ),
                ("sans-serif", 16),
            )
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..x_max, 0u32..y_max + y_max / 10 + 1)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("ms")
            .y_desc("messages")
            .draw()
            .map_err(e)?;
        let bars = counts.iter().enumerate().map(|(i, &c)| {
            Rectangle::new(
                [(i as f64 * width, 0), ((i + 1) as f64 * width, c)],
                BLUE.mix(0.7).filled(),
            )
        });
        chart.draw_series(bars).map_err(e)?;
    }
    Ok(())
}

/// Draws the [`FIGURES`] of `data` (with `baseline`'s TCP path in the path figure) into
/// `dir`, created if missing; returns the files written.
pub fn write_plots(
    data: &PlotData,
    baseline: Option<&PlotData>,
    dir: &Path,
) -> Result<Vec<PathBuf>, PlotError> {
    font()?;
    std::fs::create_dir_all(dir).map_err(|e| PlotError::Draw {
        path: dir.to_owned(),
        why: e.to_string(),
    })?;
    let mut written = Vec::new();
    for (name, size) in FIGURES {
        let path = dir.join(name);
        let draw = || -> Result<(), String> {
            let area = BitMapBackend::new(&path, size).into_drawing_area();
            area.fill(&WHITE).map_err(|e| e.to_string())?;
            match name {
                "distance.png" => draw_distance(&area, data)?,
                "path.png" => draw_path(&area, data, baseline)?,
                "orientation.png" => draw_orientation(&area, data)?,
                _ => draw_latency(&area, data)?,
            }
            area.present().map_err(|e| e.to_string())
        };
        draw().map_err(|why| PlotError::Draw {
            path: path.clone(),
            why,
        })?;
        written.push(path);
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(t_s: f64, mode: u8, d: Option<f64>) -> SafetySample {
        SafetySample {
            t_s,
            mode,
            d_ro_m: d,
            protective_m: d.map(|_| 0.05),
            threshold_m: d.map(|_| 0.1),
        }
    }

    #[test]
    fn lines_break_where_the_separation_is_unknown() {
        let s = [
            sample(0.0, 1, Some(0.5)),
            sample(0.1, 1, Some(0.4)),
            sample(0.2, 4, None),
            sample(0.3, 2, Some(0.2)),
        ];
        let runs = known_runs(&s, |s| s.d_ro_m);
        assert_eq!(runs, vec![vec![(0.0, 0.5), (0.1, 0.4)], vec![(0.3, 0.2)]]);
        assert!(known_runs(&[sample(0.0, 4, None)], |s| s.d_ro_m).is_empty());
    }

    #[test]
    fn draws_every_figure_with_more_than_a_blank_canvas() {
        let safety: Vec<SafetySample> = (0..200)
            .map(|i| {
                sample(
                    i as f64 * 0.05,
                    if i < 100 { 1 } else { 2 },
                    Some(0.6 - i as f64 * 0.002),
                )
            })
            .collect();
        let data = PlotData {
            safety,
            tcp_xy_m: (0..100).map(|i| (0.5 + 0.003 * i as f64, 0.2)).collect(),
            hand_xy_m: vec![(0.6, 0.4), (0.62, 0.38)],
            inclinations: (0..100)
                .map(|i| (i as f64 * 0.1, 0.35 + 0.001 * i as f64, 0.7))
                .collect(),
            hops: vec![
                Hop {
                    name: "a",
                    latencies_ms: vec![1.0, 2.0, 2.5]
                };
                4
            ],
            safety_params: None,
            orientation_params: None,
        };
        let dir = tempfile::tempdir().expect("tempdir");
        let files = match write_plots(&data, Some(&data), dir.path()) {
            Err(PlotError::Font(why)) if !Path::new(FONT_PATH).exists() => {
                panic!("install fonts-dejavu-core: {why}")
            }
            other => other.expect("plots"),
        };
        assert_eq!(files.len(), FIGURES.len());
        for f in &files {
            let bytes = std::fs::read(f).expect("png");
            assert_eq!(&bytes[1..4], b"PNG", "{}", f.display());
        }
    }
}
