//! Error type: every invalid configuration or input becomes a value naming the offending
//! parameter and what is allowed. Nothing in this crate panics on bad input.

/// An invalid parameter, configuration or input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid `{name}`: {message}")]
pub struct Error {
    /// Name of the parameter (as the user spells it, e.g. `speed_kmh`).
    pub name: String,
    /// What is wrong and what is allowed.
    pub message: String,
}

impl Error {
    /// Build an error for parameter `name`.
    pub fn invalid(name: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            message: message.into(),
        }
    }
}

/// Result alias used across the crate.
pub type Result<T> = std::result::Result<T, Error>;

/// Require `value` to be finite and strictly positive.
pub fn require_positive(name: &str, value: f64) -> Result<f64> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(Error::invalid(
            name,
            format!("must be a finite number > 0, got {value}"),
        ))
    }
}

/// Require `value` to be finite and >= 0.
pub fn require_non_negative(name: &str, value: f64) -> Result<f64> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(Error::invalid(
            name,
            format!("must be a finite number >= 0, got {value}"),
        ))
    }
}

/// Require `value` to be finite and inside the closed interval [lo, hi].
pub fn require_in_range(name: &str, value: f64, lo: f64, hi: f64) -> Result<f64> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(value)
    } else {
        Err(Error::invalid(
            name,
            format!("must be a finite number in [{lo}, {hi}], got {value}"),
        ))
    }
}
