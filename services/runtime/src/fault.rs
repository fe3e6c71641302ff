//! Fault injection, for the fault-injection test suite and for drills on a real workcell.
//!
//! A stage reads `GLIDE_FAULT_<STAGE>` at start (`<STAGE>` is its name in capitals with `-` as
//! `_`, e.g. `GLIDE_FAULT_DEVICE_IO`), a comma-separated list of:
//! - `exit-while=PATH`: the stage exits with an error at start while `PATH` exists (a stage
//!   that crashes at once on every start);
//! - `stall-while=PATH` with `stall-s=S`: every heartbeat first sleeps `S` seconds while `PATH`
//!   exists (a stage that is slow, its loop late by `S` each cycle);
//! - `delay-s=S`: every input the stage processes takes `S` seconds longer (a known delay
//!   for the latency probe to find; detector, supervisor and control).
//!
//! Files rather than signals, so a test can switch a fault on and off from outside while the
//! watchdog restarts the stage. Without the variable nothing changes.

use std::path::PathBuf;
use std::time::Duration;

use ipc_types::StageId;

/// A malformed `GLIDE_FAULT_<STAGE>`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "environment variable {variable}='{value}': {problem}; expected a comma-separated list of exit-while=PATH, stall-while=PATH, stall-s=SECONDS, delay-s=SECONDS"
)]
pub struct FaultSpecError {
    /// The variable's name.
    pub variable: String,
    /// Its value.
    pub value: String,
    /// What is wrong.
    pub problem: String,
}

/// The faults injected into one stage.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FaultPlan {
    /// Exit at start while this file exists.
    pub exit_while: Option<PathBuf>,
    /// Stall each heartbeat while this file exists...
    pub stall_while: Option<PathBuf>,
    /// ... by this long.
    pub stall: Duration,
    /// Added to the processing of every input.
    pub delay: Duration,
}

impl FaultPlan {
    /// The environment variable a stage reads.
    pub fn variable(stage: StageId) -> String {
        format!(
            "GLIDE_FAULT_{}",
            stage.as_str().to_ascii_uppercase().replace('-', "_")
        )
    }

    /// Reads the plan of `stage` from its environment variable (none: no faults).
    pub fn from_env(stage: StageId) -> Result<Self, FaultSpecError> {
        let variable = Self::variable(stage);
        match std::env::var(&variable) {
            Ok(value) => Self::parse(&variable, &value),
            Err(_) => Ok(Self::default()),
        }
    }

    /// Parses `value` of `variable`.
    pub fn parse(variable: &str, value: &str) -> Result<Self, FaultSpecError> {
        let fail = |problem: String| FaultSpecError {
            variable: variable.to_owned(),
            value: value.to_owned(),
            problem,
        };
        let mut plan = Self::default();
        let mut stall_s = None;
        for item in value.split(',').map(str::trim).filter(|i| !i.is_empty()) {
            let (key, arg) = item
                .split_once('=')
                .ok_or_else(|| fail(format!("'{item}' has no '='")))?;
            match key {
                "exit-while" if !arg.is_empty() => plan.exit_while = Some(PathBuf::from(arg)),
                "stall-while" if !arg.is_empty() => plan.stall_while = Some(PathBuf::from(arg)),
                "delay-s" => {
                    let s: f64 = arg
                        .parse()
                        .map_err(|_| fail(format!("delay-s '{arg}' is not a number")))?;
                    if !(s.is_finite() && s > 0.0 && s <= 10.0) {
                        return Err(fail(format!("delay-s {arg} is outside 0 to 10 s")));
                    }
                    plan.delay = Duration::from_secs_f64(s);
                }
                "stall-s" => {
                    let s: f64 = arg
                        .parse()
                        .map_err(|_| fail(format!("stall-s '{arg}' is not a number")))?;
                    if !(s.is_finite() && s > 0.0 && s <= 60.0) {
                        return Err(fail(format!("stall-s {arg} is outside 0 to 60 s")));
                    }
                    stall_s = Some(s);
                }
                _ => return Err(fail(format!("unknown or empty item '{item}'"))),
            }
        }
        match (plan.stall_while.is_some(), stall_s) {
            (true, Some(s)) => plan.stall = Duration::from_secs_f64(s),
            (false, None) => {}
            _ => return Err(fail("stall-while and stall-s go together".to_owned())),
        }
        Ok(plan)
    }

    /// True when the stage must exit at start now.
    pub fn exit_now(&self) -> bool {
        self.exit_while.as_ref().is_some_and(|p| p.exists())
    }

    /// How long the stage must stall before this heartbeat (zero: none).
    pub fn stall_now(&self) -> Duration {
        match &self.stall_while {
            Some(p) if p.exists() => self.stall,
            _ => Duration::ZERO,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_follow_the_stage() {
        assert_eq!(
            FaultPlan::variable(StageId::DeviceIo),
            "GLIDE_FAULT_DEVICE_IO"
        );
        assert_eq!(FaultPlan::variable(StageId::Camera), "GLIDE_FAULT_CAMERA");
    }

    #[test]
    fn plans_parse_and_act_on_their_files() {
        let dir = std::env::temp_dir().join(format!("glide-fault-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let flag = dir.join("flag");
        let text = format!(
            "exit-while={0}, stall-while={0},stall-s=0.5",
            flag.display()
        );
        let plan = FaultPlan::parse("V", &text).expect("valid");
        assert!(!plan.exit_now());
        assert_eq!(plan.stall_now(), Duration::ZERO);
        std::fs::write(&flag, b"").expect("flag");
        assert!(plan.exit_now());
        assert_eq!(plan.stall_now(), Duration::from_millis(500));
        let _ = std::fs::remove_dir_all(&dir);
        assert_eq!(
            FaultPlan::parse("V", "").expect("empty"),
            FaultPlan::default()
        );
        assert_eq!(
            FaultPlan::parse("V", "delay-s=0.015").expect("delay").delay,
            Duration::from_millis(15)
        );
    }

    #[test]
    fn malformed_plans_name_the_variable_and_the_item() {
        for (value, needle) in [
            ("crash", "'crash' has no '='"),
            ("stall-s=abc,stall-while=/x", "not a number"),
            ("stall-while=/x", "go together"),
            ("jump=1", "unknown"),
            ("stall-s=-1,stall-while=/x", "outside"),
        ] {
            let err = FaultPlan::parse("GLIDE_FAULT_CAMERA", value)
                .expect_err(value)
                .to_string();
            assert!(
                err.contains("GLIDE_FAULT_CAMERA") && err.contains(needle),
                "{err}"
            );
        }
    }
}
