//! `[separation]` of the workcell config: the arm's and the person's bodies and speed and
//! separation monitoring. Deserialised and validated here, the crate that uses them; the
//! workcell config composes them and checks what spans sections.

use serde::Deserialize;

use crate::arm::ArmBodyParams;
use crate::person::PersonParams;
use crate::ssm::SsmParams;

/// A parameter that breaks its rule: the field (with its section), the value, the rule.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field} = {found}: expected {expected}")]
pub struct ParamError {
    /// `section.field`.
    pub field: String,
    /// The value as written.
    pub found: String,
    /// The rule.
    pub expected: String,
}

impl ParamError {
    /// The error for `section.field`.
    pub fn new(section: &str, field: &str, found: impl ToString, expected: impl ToString) -> Self {
        Self {
            field: format!("{section}.{field}"),
            found: found.to_string(),
            expected: expected.to_string(),
        }
    }
}

/// `value` a finite number above 0; the refusal every section gives.
pub fn check_positive(section: &str, field: &str, value: f64) -> Result<(), ParamError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ParamError::new(
            section,
            field,
            value,
            "a finite number greater than 0",
        ))
    }
}

/// Every value finite, else the first that is not.
pub fn check_finite(section: &str, field: &str, values: &[f64]) -> Result<(), ParamError> {
    match values.iter().find(|v| !v.is_finite()) {
        None => Ok(()),
        Some(v) => Err(ParamError::new(section, field, v, "finite numbers")),
    }
}

/// A time, finite within `[min, max]` seconds, else the refusal naming what `min` stands for
/// (`"two controller cycles"`, `"one camera frame"`).
pub fn check_seconds(
    section: &str,
    field: &str,
    value: f64,
    min: f64,
    max: f64,
    min_meaning: &str,
) -> Result<(), ParamError> {
    if value.is_finite() && value >= min && value <= max {
        Ok(())
    } else {
        Err(ParamError::new(
            section,
            field,
            value,
            format!("{min:.4} s ({min_meaning}) to {max} s"),
        ))
    }
}

/// `value` finite and within `[min, max]`.
pub(crate) fn check_range(
    section: &str,
    field: &str,
    value: f64,
    min: f64,
    max: f64,
    expected: &str,
) -> Result<(), ParamError> {
    if value.is_finite() && (min..=max).contains(&value) {
        Ok(())
    } else {
        Err(ParamError::new(section, field, value, expected))
    }
}

/// `[separation]`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SeparationParams {
    /// `[separation.arm]`.
    pub arm: ArmBodyParams,
    /// `[separation.person]`.
    pub person: PersonParams,
    /// `[separation.ssm]`.
    pub ssm: SsmParams,
}

impl SeparationParams {
    /// Every section's rules.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.arm.validate("separation.arm")?;
        self.person.validate("separation.person")?;
        self.ssm.validate("separation.ssm")
    }
}
