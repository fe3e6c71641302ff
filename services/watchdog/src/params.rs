//! `[watchdog]`: how the watchdog judges, restarts and releases. Deserialised and validated
//! here, the crate whose policy uses it; the workcell config checks what spans sections (the
//! hold and restart times against the stages' deadlines, the override period against
//! `robot.override_deadline_s`, the priority against the stages').

use glide_separation::{ParamError, check_seconds};
use serde::Deserialize;

use crate::policy::{Limits, secs_ns};

/// `[watchdog]`: how the watchdog judges, restarts and releases.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WatchdogConfig {
    /// Every stage must have been healthy this long before the override is lifted, seconds.
    pub hold_s: f64,
    /// A stage alive but silent this long is killed and restarted, seconds (longer than every
    /// stage's deadline: a short stall only forces FDCM).
    pub restart_after_s: f64,
    /// A launched stage must send its first heartbeat within this, seconds.
    pub startup_timeout_s: f64,
    /// The first restart waits this long; each further restart without a healthy hold time
    /// in between waits twice as long, seconds.
    pub backoff_initial_s: f64,
    /// The longest back-off, seconds.
    pub backoff_max_s: f64,
    /// The override is published at least this often, seconds (well inside
    /// `robot.override_deadline_s`).
    pub override_period_s: f64,
    /// A stage asked to stop gets this long before it is killed, seconds.
    pub stop_timeout_s: f64,
    /// The watchdog's own real-time priority (SCHED_FIFO, 1–99; 0: the normal scheduler),
    /// above every stage's, so no real-time stage gone wild can starve the one process that
    /// would stop it. Its children start on the normal scheduler (SCHED_RESET_ON_FORK).
    #[serde(default)]
    pub realtime_priority: u8,
}

impl WatchdogConfig {
    /// The section's own rules: the start-up timeout from `restart_after_s` to 120 s (a stage
    /// is not killed for a slow start before it could even be hung), the first back-off from
    /// 10 ms to 10 s, the longest from the first to 300 s, the stop timeout from 0.1 to 60 s.
    pub fn validate(&self) -> Result<(), ParamError> {
        const S: &str = "watchdog";
        check_seconds(
            S,
            "startup_timeout_s",
            self.startup_timeout_s,
            self.restart_after_s,
            120.0,
            "watchdog.restart_after_s",
        )?;
        check_seconds(
            S,
            "backoff_initial_s",
            self.backoff_initial_s,
            0.01,
            10.0,
            "10 ms",
        )?;
        check_seconds(
            S,
            "backoff_max_s",
            self.backoff_max_s,
            self.backoff_initial_s,
            300.0,
            "watchdog.backoff_initial_s",
        )?;
        check_seconds(S, "stop_timeout_s", self.stop_timeout_s, 0.1, 60.0, "0.1 s")
    }

    /// The policy's limits, ns.
    pub fn limits(&self) -> Limits {
        Limits {
            hold_ns: secs_ns(self.hold_s),
            restart_after_ns: secs_ns(self.restart_after_s),
            startup_timeout_ns: secs_ns(self.startup_timeout_s),
            backoff_initial_ns: secs_ns(self.backoff_initial_s),
            backoff_max_ns: secs_ns(self.backoff_max_s),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `[watchdog]` of the shipped workcell file, as this crate reads it.
    fn shipped() -> WatchdogConfig {
        let text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/workcell.toml"
        ))
        .expect("the shipped config");
        let table: toml::Table = toml::from_str(&text).expect("TOML");
        table["watchdog"]
            .clone()
            .try_into()
            .unwrap_or_else(|e| panic!("[watchdog]: {e}"))
    }

    #[test]
    fn the_shipped_section_is_valid_and_each_rule_names_its_field() {
        let w = shipped();
        assert_eq!(w.validate(), Ok(()));
        assert_eq!(
            w.limits().backoff_initial_ns,
            (w.backoff_initial_s * 1e9) as u64
        );
        let cases: [(WatchdogConfig, &str); 4] = [
            (
                WatchdogConfig {
                    startup_timeout_s: w.restart_after_s / 2.0,
                    ..w.clone()
                },
                "watchdog.startup_timeout_s",
            ),
            (
                WatchdogConfig {
                    backoff_initial_s: 0.001,
                    ..w.clone()
                },
                "watchdog.backoff_initial_s",
            ),
            (
                WatchdogConfig {
                    backoff_max_s: w.backoff_initial_s / 2.0,
                    ..w.clone()
                },
                "watchdog.backoff_max_s",
            ),
            (
                WatchdogConfig {
                    stop_timeout_s: f64::NAN,
                    ..w.clone()
                },
                "watchdog.stop_timeout_s",
            ),
        ];
        for (bad, field) in cases {
            let message = bad.validate().expect_err(field).to_string();
            assert!(message.starts_with(&format!("{field} = ")), "{message}");
        }
    }
}
