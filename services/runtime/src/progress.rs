//! Progress of a long command — a benchmark's runs, a campaign's paths, a calibration's frames —
//! shown the same way by every tool that has one. It goes to stderr, never to stdout, so what a
//! tool prints on stdout (tables, JSON) stays exactly what it was.
//!
//! - On a terminal: a bar (indicatif) with the count, the time spent and an estimate of the time
//!   left, redrawn in place and cleared when the work is done.
//! - Otherwise (a log file, a pipe, CI): a plain line at most every [`PLAIN_LINE_INTERVAL`], e.g.
//!   `pipeline-bench: 12/40 runs, about 2 min left (720p)`, and a closing line if any was printed.
//! - [`Progress::hidden`]: nothing at all, for a tool that must keep stderr quiet.
//!
//! A reporter is `Clone`, `Send` and `Sync`: worker threads share one and each counts its own
//! units of work. While a bar is shown, a tool prints its own lines through
//! [`Progress::println`] (stderr) or inside [`Progress::suspend`] (stdout), so the bar does not
//! scribble over them.
//!
//! ```no_run
//! use glide_runtime::progress::Progress;
//!
//! let progress = Progress::new("glide-safety-campaign", "paths", 100);
//! for index in 0..100 {
//!     progress.set_message(format!("path {index}"));
//!     // ... one path ...
//!     progress.inc(1);
//! }
//! progress.finish();
//! ```
//!
//! The plain-line mode's bookkeeping takes the time as an argument ([`PlainLines`]) and its
//! wording is pure functions ([`plain_line`], [`time_left`], [`duration_words`]), so both are
//! tested without a terminal or a clock.

use std::borrow::Cow;
use std::fmt::Write as _;
use std::io::IsTerminal;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressState, ProgressStyle};

/// The shortest time between two plain lines.
pub const PLAIN_LINE_INTERVAL: Duration = Duration::from_secs(5);

/// How often a bar redraws by itself, so its clock moves while one unit of work is long.
const BAR_TICK_INTERVAL: Duration = Duration::from_secs(1);

/// The bar's layout; `what`, `spent` and `left` are this module's own keys.
const BAR_TEMPLATE: &str = "{prefix}: [{bar:30}] {pos}/{len} {what}, {spent} so far, {left}  {msg}";

/// How progress is shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShownAs {
    /// A bar redrawn in place on stderr (a terminal).
    Bar,
    /// A plain line on stderr at most every [`PLAIN_LINE_INTERVAL`].
    PlainLines,
    /// Nothing.
    Hidden,
}

impl ShownAs {
    /// [`ShownAs::Bar`] when stderr is a terminal, else [`ShownAs::PlainLines`].
    pub fn for_stderr() -> Self {
        if std::io::stderr().is_terminal() {
            ShownAs::Bar
        } else {
            ShownAs::PlainLines
        }
    }
}

/// A progress reporter for one count of units of work (see the module docs). Clones report
/// into the same count.
#[derive(Clone)]
pub struct Progress {
    shown: Shown,
}

#[derive(Clone)]
enum Shown {
    Bar(ProgressBar),
    Lines(Arc<PlainReporter>),
    Hidden,
}

/// The plain-line mode with its clock and a lock for the threads that share it.
struct PlainReporter {
    started: Instant,
    lines: Mutex<PlainLines>,
}

impl PlainReporter {
    /// Runs `change` on the bookkeeping with the time since the start and prints the line it
    /// returns, if any (after the lock is released).
    fn update(&self, change: impl FnOnce(&mut PlainLines, Duration) -> Option<String>) {
        let now = self.started.elapsed();
        let line = {
            let mut lines = self.lines.lock().unwrap_or_else(PoisonError::into_inner);
            change(&mut lines, now)
        };
        if let Some(line) = line {
            eprintln!("{line}");
        }
    }
}

impl Progress {
    /// A reporter for `total` units of `what` (a plural noun: "runs", "paths", "frames") done
    /// by `tool` (the program's name, which starts every line), shown as
    /// [`ShownAs::for_stderr`] says. Nothing is shown when `total` is 0.
    pub fn new(tool: &str, what: &str, total: u64) -> Self {
        Self::shown_as(tool, what, total, ShownAs::for_stderr())
    }

    /// A reporter that shows nothing; every call on it is free.
    pub fn hidden() -> Self {
        Self {
            shown: Shown::Hidden,
        }
    }

    /// As [`Progress::new`], shown as `shown_as` says (a tool's own choice, or a test's).
    pub fn shown_as(tool: &str, what: &str, total: u64, shown_as: ShownAs) -> Self {
        let shown = match shown_as {
            _ if total == 0 => Shown::Hidden,
            ShownAs::Hidden => Shown::Hidden,
            ShownAs::PlainLines => Shown::Lines(Arc::new(PlainReporter {
                started: Instant::now(),
                lines: Mutex::new(PlainLines::new(tool, what, total, PLAIN_LINE_INTERVAL)),
            })),
            ShownAs::Bar => {
                let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr())
                    .with_style(bar_style(what))
                    .with_prefix(tool.to_owned());
                bar.enable_steady_tick(BAR_TICK_INTERVAL);
                Shown::Bar(bar)
            }
        };
        Self { shown }
    }

    /// `units` more units done.
    pub fn inc(&self, units: u64) {
        match &self.shown {
            Shown::Bar(bar) => bar.inc(units),
            Shown::Lines(reporter) => reporter.update(|lines, now| lines.advance(units, now)),
            Shown::Hidden => {}
        }
    }

    /// `done` units done in all (at most the total).
    pub fn set_position(&self, done: u64) {
        match &self.shown {
            Shown::Bar(bar) => bar.set_position(done),
            Shown::Lines(reporter) => reporter.update(|lines, now| lines.set_position(done, now)),
            Shown::Hidden => {}
        }
    }

    /// What is being done now ("path 12", "720p: measuring"); shown after the count.
    pub fn set_message(&self, message: impl Into<String>) {
        match &self.shown {
            Shown::Bar(bar) => bar.set_message(message.into()),
            Shown::Lines(reporter) => {
                let message = message.into();
                reporter.update(|lines, _| {
                    lines.set_message(message);
                    None
                });
            }
            Shown::Hidden => {}
        }
    }

    /// Prints `line` on stderr without breaking the bar.
    pub fn println(&self, line: impl AsRef<str>) {
        let line = line.as_ref();
        self.suspend(|| eprintln!("{line}"));
    }

    /// Runs `print` with the bar taken off the terminal (and drawn again after), for output on
    /// stdout while a bar is shown on the same terminal.
    pub fn suspend<R>(&self, print: impl FnOnce() -> R) -> R {
        match &self.shown {
            Shown::Bar(bar) => bar.suspend(print),
            Shown::Lines(_) | Shown::Hidden => print(),
        }
    }

    /// The work is over: the bar is cleared; in plain lines, a closing line is printed if any
    /// line was. Later calls show nothing. (Dropping the last clone of a bar clears it too, so
    /// an error printed after it starts on a clean line.)
    pub fn finish(&self) {
        match &self.shown {
            Shown::Bar(bar) => bar.finish_and_clear(),
            Shown::Lines(reporter) => reporter.update(|lines, now| lines.finish(now)),
            Shown::Hidden => {}
        }
    }
}

/// The bar's style; falls back to indicatif's default if the template were ever refused.
fn bar_style(what: &str) -> ProgressStyle {
    let what = what.to_owned();
    ProgressStyle::with_template(BAR_TEMPLATE)
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ")
        .with_key(
            "what",
            move |_: &ProgressState, out: &mut dyn std::fmt::Write| {
                let _ = out.write_str(&what);
            },
        )
        .with_key(
            "spent",
            |state: &ProgressState, out: &mut dyn std::fmt::Write| {
                let _ = out.write_str(&duration_words(state.elapsed()));
            },
        )
        .with_key(
            "left",
            |state: &ProgressState, out: &mut dyn std::fmt::Write| {
                // indicatif's own estimate: it follows the recent rate, not only the average.
                let _ = match (state.pos(), state.len()) {
                    (0, _) => out.write_str("estimating the time left"),
                    (done, Some(total)) if done >= total => out.write_str("done"),
                    _ => write!(out, "about {} left", duration_words(state.eta())),
                };
            },
        )
}

/// The plain-line mode's bookkeeping: the count, the message, and when the last line was
/// printed. It reads no clock: every call is given `now`, the time since the work began.
#[derive(Debug, Clone)]
pub struct PlainLines {
    tool: String,
    what: String,
    total: u64,
    done: u64,
    message: String,
    interval: Duration,
    last_line_at: Option<Duration>,
    finished: bool,
}

impl PlainLines {
    /// No unit done yet, of `total`; a line at most every `interval`.
    pub fn new(tool: &str, what: &str, total: u64, interval: Duration) -> Self {
        Self {
            tool: tool.to_owned(),
            what: what.to_owned(),
            total,
            done: 0,
            message: String::new(),
            interval,
            last_line_at: None,
            finished: false,
        }
    }

    /// Units done so far.
    pub fn done(&self) -> u64 {
        self.done
    }

    /// `units` more done at `now`; the line to print, if one is due.
    pub fn advance(&mut self, units: u64, now: Duration) -> Option<String> {
        self.set_position(self.done.saturating_add(units), now)
    }

    /// `done` units done in all at `now` (at most the total); the line to print, if one is due.
    pub fn set_position(&mut self, done: u64, now: Duration) -> Option<String> {
        self.done = done.min(self.total);
        self.line_if_due(now)
    }

    /// What is being done now.
    pub fn set_message(&mut self, message: String) {
        self.message = message;
    }

    /// The line for `now` if the last one (or, before the first, the start) is at least the
    /// interval ago; nothing once finished.
    pub fn line_if_due(&mut self, now: Duration) -> Option<String> {
        let since = now.saturating_sub(self.last_line_at.unwrap_or(Duration::ZERO));
        if self.finished || since < self.interval {
            return None;
        }
        self.last_line_at = Some(now);
        Some(plain_line(
            &self.tool,
            &self.what,
            self.done,
            self.total,
            now,
            &self.message,
        ))
    }

    /// The closing line at `now` — `tool: 40/40 runs in 3 min` — if any line was printed
    /// before (a short piece of work stays quiet); nothing after that.
    pub fn finish(&mut self, now: Duration) -> Option<String> {
        if self.finished {
            return None;
        }
        self.finished = true;
        self.last_line_at.map(|_| {
            format!(
                "{}: {}/{} {} in {}",
                self.tool,
                self.done,
                self.total,
                self.what,
                duration_words(now)
            )
        })
    }
}

/// One plain line: `tool: done/total what, about T left (message)`. The estimate is left out
/// before the first unit is done and once all are; the message when it is empty.
pub fn plain_line(
    tool: &str,
    what: &str,
    done: u64,
    total: u64,
    elapsed: Duration,
    message: &str,
) -> String {
    let mut line = format!("{tool}: {done}/{total} {what}");
    match time_left(done, total, elapsed) {
        Some(left) if done < total => {
            let _ = write!(line, ", about {} left", duration_words(left));
        }
        Some(_) => {}
        None => line.push_str(", estimating the time left"),
    }
    if !message.is_empty() {
        let _ = write!(line, " ({message})");
    }
    line
}

/// The time left if the units still to do go at the average rate so far: `None` before the
/// first unit, zero once all are done.
pub fn time_left(done: u64, total: u64, elapsed: Duration) -> Option<Duration> {
    if done == 0 {
        return None;
    }
    let to_do = total.saturating_sub(done);
    Some(Duration::from_secs_f64(
        elapsed.as_secs_f64() * to_do as f64 / done as f64,
    ))
}

/// A duration in words, rounded to what a person waits by: `40 s`, `2 min`, `1 h 5 min`.
pub fn duration_words(duration: Duration) -> Cow<'static, str> {
    let seconds = duration.as_secs_f64().round() as u64;
    match seconds {
        0 => "under 1 s".into(),
        1..60 => format!("{seconds} s").into(),
        60..3570 => format!("{} min", (seconds + 30) / 60).into(),
        _ => {
            let minutes = (seconds + 30) / 60;
            match (minutes / 60, minutes % 60) {
                (hours, 0) => format!("{hours} h").into(),
                (hours, rest) => format!("{hours} h {rest} min").into(),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seconds(s: f64) -> Duration {
        Duration::from_secs_f64(s)
    }

    #[test]
    fn a_plain_line_reads_as_the_issue_asks() {
        assert_eq!(
            plain_line("pipeline-bench", "runs", 12, 40, seconds(60.0), ""),
            "pipeline-bench: 12/40 runs, about 2 min left"
        );
        assert_eq!(
            plain_line(
                "glide-calibrate",
                "frames",
                30,
                60,
                seconds(1.0),
                "reference marker in 29"
            ),
            "glide-calibrate: 30/60 frames, about 1 s left (reference marker in 29)"
        );
        assert_eq!(
            plain_line("fault-bench", "trials", 0, 220, seconds(7.0), "camera kill"),
            "fault-bench: 0/220 trials, estimating the time left (camera kill)"
        );
        assert_eq!(
            plain_line("glide-safety-campaign", "paths", 100, 100, seconds(9.0), ""),
            "glide-safety-campaign: 100/100 paths"
        );
    }

    #[test]
    fn the_time_left_follows_the_average_rate() {
        assert_eq!(time_left(0, 10, seconds(5.0)), None);
        assert_eq!(time_left(1, 4, seconds(10.0)), Some(seconds(30.0)));
        assert_eq!(time_left(4, 4, seconds(10.0)), Some(Duration::ZERO));
        // More done than planned (a count that overran) is not negative.
        assert_eq!(time_left(5, 4, seconds(10.0)), Some(Duration::ZERO));
    }

    #[test]
    fn durations_are_rounded_to_words() {
        assert_eq!(duration_words(seconds(0.2)), "under 1 s");
        assert_eq!(duration_words(seconds(0.6)), "1 s");
        assert_eq!(duration_words(seconds(40.4)), "40 s");
        assert_eq!(duration_words(seconds(59.4)), "59 s");
        assert_eq!(duration_words(seconds(60.0)), "1 min");
        assert_eq!(duration_words(seconds(89.0)), "1 min");
        assert_eq!(duration_words(seconds(90.0)), "2 min");
        assert_eq!(duration_words(seconds(3569.0)), "59 min");
        assert_eq!(duration_words(seconds(3570.0)), "1 h");
        assert_eq!(duration_words(seconds(3900.0)), "1 h 5 min");
        assert_eq!(duration_words(seconds(7200.0)), "2 h");
    }

    #[test]
    fn plain_lines_come_at_most_once_an_interval() {
        let mut lines = PlainLines::new("pipeline-bench", "runs", 40, seconds(5.0));
        // Nothing before the first interval has passed since the start.
        assert_eq!(lines.advance(1, seconds(1.0)), None);
        assert_eq!(lines.advance(1, seconds(4.9)), None);
        assert_eq!(
            lines.advance(1, seconds(5.0)).as_deref(),
            Some("pipeline-bench: 3/40 runs, about 1 min left")
        );
        // The next one an interval after that line, however many units come between.
        for t in [5.1, 6.0, 9.9] {
            assert_eq!(lines.advance(1, seconds(t)), None, "at {t} s");
        }
        assert_eq!(lines.done(), 6);
        assert_eq!(
            lines.advance(1, seconds(10.0)).as_deref(),
            Some("pipeline-bench: 7/40 runs, about 47 s left")
        );
        lines.set_message("1080p".to_owned());
        assert_eq!(lines.advance(0, seconds(14.0)), None);
        assert_eq!(
            lines.advance(0, seconds(16.0)).as_deref(),
            Some("pipeline-bench: 7/40 runs, about 1 min left (1080p)")
        );
    }

    #[test]
    fn the_position_is_kept_within_the_total() {
        let mut lines = PlainLines::new("pipeline-bench", "s", 600, seconds(5.0));
        let _ = lines.set_position(700, seconds(1.0));
        assert_eq!(lines.done(), 600);
        let _ = lines.advance(u64::MAX, seconds(2.0));
        assert_eq!(lines.done(), 600);
        let _ = lines.set_position(120, seconds(3.0));
        assert_eq!(lines.done(), 120);
    }

    #[test]
    fn finishing_closes_only_what_was_shown_and_silences_the_rest() {
        // Short work printed nothing and closes quietly.
        let mut short = PlainLines::new("glide-calibrate", "frames", 60, seconds(5.0));
        assert_eq!(short.advance(60, seconds(2.0)), None);
        assert_eq!(short.finish(seconds(2.0)), None);

        let mut long = PlainLines::new("fault-bench", "trials", 4, seconds(5.0));
        assert!(long.advance(1, seconds(6.0)).is_some());
        let _ = long.advance(3, seconds(130.0));
        assert_eq!(
            long.finish(seconds(130.0)).as_deref(),
            Some("fault-bench: 4/4 trials in 2 min")
        );
        assert_eq!(long.finish(seconds(140.0)), None);
        assert_eq!(long.advance(1, seconds(200.0)), None);
    }

    #[test]
    fn a_reporter_is_shared_between_threads() {
        fn shareable<T: Clone + Send + Sync + 'static>() {}
        shareable::<Progress>();

        let progress =
            Progress::shown_as("glide-safety-campaign", "paths", 400, ShownAs::PlainLines);
        std::thread::scope(|scope| {
            for _ in 0..4 {
                scope.spawn(|| {
                    for _ in 0..100 {
                        progress.inc(1);
                    }
                });
            }
        });
        let Shown::Lines(reporter) = &progress.shown else {
            panic!("plain lines were asked for")
        };
        assert_eq!(
            reporter
                .lines
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .done(),
            400
        );
        progress.finish();
    }

    #[test]
    fn the_bar_template_is_accepted() {
        // The style falls back to indicatif's default on a refused template: catch that here.
        assert!(ProgressStyle::with_template(BAR_TEMPLATE).is_ok());
    }

    #[test]
    fn hidden_and_empty_reporters_show_nothing() {
        assert!(matches!(Progress::hidden().shown, Shown::Hidden));
        assert!(matches!(
            Progress::shown_as("t", "paths", 0, ShownAs::PlainLines).shown,
            Shown::Hidden
        ));
        assert!(matches!(
            Progress::shown_as("t", "paths", 5, ShownAs::Hidden).shown,
            Shown::Hidden
        ));
        let hidden = Progress::hidden();
        hidden.inc(3);
        hidden.set_message("x");
        assert_eq!(hidden.suspend(|| 7), 7);
        hidden.finish();
    }
}
