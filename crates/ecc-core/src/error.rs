//! Typed errors. Every error names the offending field and says what is wrong with it.

use core::fmt;

/// What is wrong with a parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum ParamErrorKind {
    /// NaN or infinite.
    NonFinite,
    /// Must be strictly positive (masses, lengths, gravity, gains).
    NotPositive,
    /// Must be zero or positive.
    Negative,
    /// Outside the documented bounds.
    OutOfRange,
    /// `a + b` differs from `l` beyond rounding.
    LengthMismatch,
}

/// An invalid parameter, with the field's name, its value and the accepted range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamError {
    /// The field, as named in the parameter struct (`"m_h"`, `"lambda"`, ...).
    pub field: &'static str,
    /// What is wrong.
    pub kind: ParamErrorKind,
    /// The value given.
    pub value: f64,
    /// Accepted range `[lo, hi]` (inclusive) where one applies.
    pub range: (f64, f64),
    /// Unit of the field, for the message.
    pub unit: &'static str,
}

impl ParamError {
    /// The kind of error.
    pub fn kind(&self) -> ParamErrorKind {
        self.kind
    }
}

/// A number in a message: as typed for ordinary magnitudes (`0.05`, `1000000`), in exponent form
/// for huge or tiny ones (`1e308`, not a 309-digit number; `1e-7`).
#[derive(Debug, Clone, Copy)]
pub struct Num(pub f64);

impl fmt::Display for Num {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let a = self.0.abs();
        if self.0.is_finite() && self.0 != 0.0 && !(1e-4..1e15).contains(&a) {
            write!(f, "{:e}", self.0)
        } else {
            write!(f, "{}", self.0)
        }
    }
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let u = if self.unit.is_empty() { "" } else { " " };
        let (value, lo, hi) = (Num(self.value), Num(self.range.0), Num(self.range.1));
        match self.kind {
            ParamErrorKind::NonFinite => {
                write!(
                    f,
                    "parameter `{}` = {}: must be a finite number",
                    self.field, value
                )
            }
            ParamErrorKind::NotPositive => write!(
                f,
                "parameter `{}` = {}{u}{}: must be greater than zero",
                self.field, value, self.unit
            ),
            ParamErrorKind::Negative => write!(
                f,
                "parameter `{}` = {}{u}{}: must not be negative",
                self.field, value, self.unit
            ),
            ParamErrorKind::OutOfRange => write!(
                f,
                "parameter `{}` = {}{u}{}: must lie in [{}, {}]",
                self.field, value, self.unit, lo, hi
            ),
            ParamErrorKind::LengthMismatch => write!(
                f,
                "parameter `{}` = {}{u}{}: must equal a + b = {} (leg length is a + b)",
                self.field, value, self.unit, lo
            ),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for ParamError {}

/// A state that cannot be used (NaN or infinite entries).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StateError {
    /// Which entry: `"theta1"`, `"theta2"`, `"dtheta1"`, `"dtheta2"`, ...
    pub field: &'static str,
}

impl fmt::Display for StateError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "state entry `{}` is not a finite number", self.field)
    }
}

#[cfg(feature = "std")]
impl std::error::Error for StateError {}

impl StateError {
    /// `Ok` when every entry of `values` is finite, else the first one that is not, named by
    /// `names` (the state types' `check_finite`).
    ///
    /// # Errors
    /// The first non-finite entry.
    pub fn check(names: &[&'static str], values: &[f64]) -> Result<(), StateError> {
        match names.iter().zip(values).find(|(_, v)| !v.is_finite()) {
            Some((field, _)) => Err(StateError { field }),
            None => Ok(()),
        }
    }
}

/// Checks a scalar parameter against `[lo, hi]`; the building block of every validating
/// constructor (also used by the simulator and the hardware layer for their own settings).
///
/// # Errors
/// [`ParamError`] naming `field`.
pub fn check_range(
    field: &'static str,
    value: f64,
    lo: f64,
    hi: f64,
    unit: &'static str,
) -> Result<f64, ParamError> {
    let err = |kind| ParamError {
        field,
        kind,
        value,
        range: (lo, hi),
        unit,
    };
    if !value.is_finite() {
        return Err(err(ParamErrorKind::NonFinite));
    }
    if lo == 0.0 && value <= 0.0 && hi.is_infinite() {
        return Err(err(ParamErrorKind::NotPositive));
    }
    if value < lo || value > hi {
        return Err(err(ParamErrorKind::OutOfRange));
    }
    Ok(value)
}

/// Strictly positive and finite.
///
/// # Errors
/// [`ParamError`] naming `field`.
pub fn check_positive(field: &'static str, value: f64, unit: &'static str) -> Result<f64, ParamError> {
    let err = |kind| ParamError {
        field,
        kind,
        value,
        range: (0.0, f64::INFINITY),
        unit,
    };
    if !value.is_finite() {
        return Err(err(ParamErrorKind::NonFinite));
    }
    if value <= 0.0 {
        return Err(err(ParamErrorKind::NotPositive));
    }
    Ok(value)
}

/// Zero or positive and finite.
///
/// # Errors
/// [`ParamError`] naming `field`.
pub fn check_non_negative(field: &'static str, value: f64, unit: &'static str) -> Result<f64, ParamError> {
    let err = |kind| ParamError {
        field,
        kind,
        value,
        range: (0.0, f64::INFINITY),
        unit,
    };
    if !value.is_finite() {
        return Err(err(ParamErrorKind::NonFinite));
    }
    if value < 0.0 {
        return Err(err(ParamErrorKind::Negative));
    }
    Ok(value)
}

/// Finite, any sign.
///
/// # Errors
/// [`ParamError`] naming `field`.
pub fn check_finite(field: &'static str, value: f64, unit: &'static str) -> Result<f64, ParamError> {
    if !value.is_finite() {
        return Err(ParamError {
            field,
            kind: ParamErrorKind::NonFinite,
            value,
            range: (f64::NEG_INFINITY, f64::INFINITY),
            unit,
        });
    }
    Ok(value)
}
