//! Counts in the watchdog's journal (`<run-dir>/watchdog.journal.jsonl`, one JSON object per
//! line, `t_ns` on CLOCK_MONOTONIC): missed deadlines (`missed_deadline`), stage restarts
//! (`stage_launched` with `restarts` ≥ 1), exits and kills, FDCM forced and released, and the
//! watchdog's own lateness — over a window or the whole run, read as the typed
//! [`glide_runtime::journal::Event`]s the watchdog writes.

use std::collections::BTreeMap;

use glide_runtime::journal::{Entry, Event};

use serde::Serialize;

/// What the watchdog saw in a span of time.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct JournalCounts {
    /// `missed_deadline` events.
    pub deadline_misses: u64,
    /// ... per stage.
    pub deadline_misses_by_stage: BTreeMap<String, u64>,
    /// Stage restarts (`stage_launched` with `restarts` ≥ 1).
    pub restarts: u64,
    /// ... per stage.
    pub restarts_by_stage: BTreeMap<String, u64>,
    /// `stage_exited` and `stage_killed` events.
    pub exits_and_kills: u64,
    /// `override_raised` (FDCM forced by the watchdog).
    pub fdcm_forced: u64,
    /// `watchdog_late`.
    pub watchdog_late: u64,
    /// When the override was first lifted (the pipeline released), ns; the whole journal.
    pub first_release_ns: Option<u64>,
    /// Lines that were not a journal entry.
    pub unreadable_lines: u64,
}

/// Counts the events of `text` with `from_ns <= t_ns < to_ns` (either bound open when `None`).
pub fn count(text: &str, from_ns: Option<u64>, to_ns: Option<u64>) -> JournalCounts {
    let mut c = JournalCounts::default();
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        let Ok(entry) = Entry::parse(line) else {
            c.unreadable_lines += 1;
            continue;
        };
        let t = entry.t_ns;
        if matches!(entry.event, Event::OverrideLifted { .. }) && c.first_release_ns.is_none() {
            c.first_release_ns = Some(t);
        }
        if from_ns.is_some_and(|f| t < f) || to_ns.is_some_and(|e| t >= e) {
            continue;
        }
        match entry.event {
            Event::MissedDeadline { subject, .. } => {
                c.deadline_misses += 1;
                *c.deadline_misses_by_stage.entry(subject).or_default() += 1;
            }
            Event::StageLaunched {
                subject, restarts, ..
            } if restarts >= 1 => {
                c.restarts += 1;
                *c.restarts_by_stage.entry(subject).or_default() += 1;
            }
            Event::StageExited { .. } | Event::StageKilled { .. } => c.exits_and_kills += 1,
            Event::OverrideRaised { .. } => c.fdcm_forced += 1,
            Event::WatchdogLate { .. } => c.watchdog_late += 1,
            _ => {}
        }
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn events_are_counted_inside_the_window_only() {
        let text = r#"{"t_ns":100,"stage":"watchdog","event":"stage_launched","subject":"camera","pid":1,"restarts":0}
{"t_ns":150,"stage":"watchdog","event":"override_lifted","forced_ms":1200.0}
{"t_ns":200,"stage":"watchdog","event":"missed_deadline","subject":"detector","silent_ms":210.0}
{"t_ns":300,"stage":"watchdog","event":"override_raised","subject":"detector","cause":"Late"}
{"t_ns":310,"stage":"watchdog","event":"stage_launched","subject":"detector","pid":9,"restarts":1}
not json
{"t_ns":400,"stage":"watchdog","event":"missed_deadline","subject":"camera","silent_ms":250.0}
"#;
        let w = count(text, Some(200), Some(400));
        assert_eq!(
            (
                w.deadline_misses,
                w.restarts,
                w.fdcm_forced,
                w.unreadable_lines
            ),
            (1, 1, 1, 1)
        );
        assert_eq!(w.deadline_misses_by_stage.get("detector"), Some(&1));
        assert_eq!(w.first_release_ns, Some(150));
        let all = count(text, None, None);
        assert_eq!(
            (all.deadline_misses, all.restarts),
            (2, 1),
            "the first launch is no restart"
        );
    }
}
