//! Controller gains by name: one static table per controller, read by everything that names a
//! gain (scenario files, sweeps, the Python bindings, the command line, the logs).
//!
//! [`crate::params::ParamSpec`] does this for the models' parameters; [`GainSpec`] is its
//! counterpart for the controllers. Each controller has an associated `GAINS` table (in the order
//! of its constructor's arguments) and implements [`GainTable`]: read a gain by name
//! ([`GainTable::get`]), set one with its bound checked ([`GainTable::set`]), or walk all of them
//! ([`GainTable::gain_values`]). Setting a gain changes nothing else: the law computes exactly what
//! the constructor would have built with that value.
//!
//! One spelling per gain, the scenario files' (docs/scenarios.md, "Gains"): `lambda`, `mu`,
//! `zeta`, `e0`, `lambda_etc`, `e_star`, `u_plus`, `u_minus`, `psi`, `t_switch`, `phi_virtual`.
//! The virtual slope of [`crate::control::VirtualGravity`] is `phi_virtual`, not the paper's bare
//! `phi`, because `phi` already names the model's real slope ([`crate::params::CompassParams`])
//! and a sweep addresses both by name in one namespace.
//!
//! Everything here is `no_std`, allocation-free and static.

use crate::error::{
    check_finite, check_non_negative, check_positive, check_range, ParamError, ParamErrorKind,
};
use core::fmt;

/// The values a gain accepts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Bounds {
    /// Any finite number.
    Finite,
    /// Finite and `> 0`.
    Positive,
    /// Finite and `>= 0`.
    NonNegative,
    /// Finite and `< 0`.
    Negative,
    /// Finite and in `[min, max]` (inclusive).
    Range {
        /// Smallest accepted value.
        min: f64,
        /// Largest accepted value.
        max: f64,
    },
}

impl Bounds {
    /// The infimum of the accepted values (`-inf` when unbounded below).
    pub const fn min(&self) -> f64 {
        match self {
            Bounds::Finite | Bounds::Negative => f64::NEG_INFINITY,
            Bounds::Positive | Bounds::NonNegative => 0.0,
            Bounds::Range { min, .. } => *min,
        }
    }
    /// The supremum of the accepted values (`inf` when unbounded above).
    pub const fn max(&self) -> f64 {
        match self {
            Bounds::Finite | Bounds::Positive | Bounds::NonNegative => f64::INFINITY,
            Bounds::Negative => 0.0,
            Bounds::Range { max, .. } => *max,
        }
    }
    /// Whether [`Self::min`] itself is accepted (false for an infinite one).
    pub const fn min_inclusive(&self) -> bool {
        matches!(self, Bounds::NonNegative | Bounds::Range { .. })
    }
    /// Whether [`Self::max`] itself is accepted (false for an infinite one).
    pub const fn max_inclusive(&self) -> bool {
        matches!(self, Bounds::Range { .. })
    }
}

/// Name, unit, accepted values and meaning of one controller gain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GainSpec {
    /// The gain's name, as in scenario files (`lambda`, `u_plus`, `phi_virtual`, ...).
    pub name: &'static str,
    /// SI unit (`""` for a ratio).
    pub unit: &'static str,
    /// Accepted values.
    pub bounds: Bounds,
    /// What it is, with the equation that uses it.
    pub doc: &'static str,
}

impl GainSpec {
    /// `value` if the gain accepts it.
    ///
    /// # Errors
    /// [`ParamError`] naming the gain: the same error, field for field, that the controller's
    /// constructor gives for that value.
    pub fn check(&self, value: f64) -> Result<f64, ParamError> {
        let (name, unit) = (self.name, self.unit);
        match self.bounds {
            Bounds::Finite => check_finite(name, value, unit),
            Bounds::Positive => check_positive(name, value, unit),
            Bounds::NonNegative => check_non_negative(name, value, unit),
            Bounds::Negative => {
                check_finite(name, value, unit)?;
                if value < 0.0 {
                    Ok(value)
                } else {
                    Err(ParamError {
                        field: name,
                        kind: ParamErrorKind::OutOfRange,
                        value,
                        range: (f64::NEG_INFINITY, 0.0),
                        unit,
                    })
                }
            }
            Bounds::Range { min, max } => check_range(name, value, min, max, unit),
        }
    }
}

/// The spec named `name` in `table`, if there is one.
pub fn find(table: &'static [GainSpec], name: &str) -> Option<&'static GainSpec> {
    table.iter().find(|s| s.name == name)
}

/// A gain that could not be read, set or built. Allocation-free: the name the caller asked for
/// is borrowed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GainError<'a> {
    /// No controller law of that name.
    UnknownLaw(&'a str),
    /// The law has no gain of that name.
    Unknown {
        /// The law (`ecc_ratio`, ...).
        law: &'static str,
        /// The name asked for.
        name: &'a str,
        /// The law's gains.
        gains: &'static [GainSpec],
    },
    /// The law has the gain, but not in its present configuration (`t_switch` of `ecc_zmp`
    /// with the power rule).
    Inactive {
        /// The law.
        law: &'static str,
        /// The gain.
        name: &'static str,
        /// When it applies.
        why: &'static str,
    },
    /// A gain needed to build the law was not given.
    Missing {
        /// The law.
        law: &'static str,
        /// The gain.
        name: &'static str,
    },
    /// An ankle rule of `ecc_zmp` that does not exist.
    UnknownRule(&'a str),
    /// The value is outside the gain's bounds.
    Invalid(ParamError),
}

impl GainError<'_> {
    /// The gain (or `law`, `ankle_rule`) the error is about, as a scenario file names it.
    pub fn name(&self) -> &str {
        match self {
            GainError::UnknownLaw(_) => "law",
            GainError::UnknownRule(_) => "ankle_rule",
            GainError::Unknown { name, .. } => name,
            GainError::Inactive { name, .. } | GainError::Missing { name, .. } => name,
            GainError::Invalid(e) => e.field,
        }
    }
}

impl From<ParamError> for GainError<'_> {
    fn from(e: ParamError) -> Self {
        GainError::Invalid(e)
    }
}

/// `a, b, c` (or `none`) for a message.
pub struct NameList(pub &'static [GainSpec]);

impl fmt::Display for NameList {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.0.is_empty() {
            return f.write_str("none");
        }
        for (i, s) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_str(", ")?;
            }
            f.write_str(s.name)?;
        }
        Ok(())
    }
}

impl fmt::Display for GainError<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            GainError::UnknownLaw(law) => write!(
                f,
                "unknown law `{law}`: one of passive, virtual_gravity, ecc_ratio, energy_tracking, energy_feedback, ecc_zmp"
            ),
            GainError::Unknown { law, name, gains } => write!(
                f,
                "the `{law}` controller has no gain `{name}` (its gains: {})",
                NameList(gains)
            ),
            GainError::Inactive { law, name, why } => {
                write!(f, "the `{law}` controller's gain `{name}` {why}")
            }
            GainError::Missing { law, name } => write!(f, "the `{law}` controller needs `{name}`"),
            GainError::UnknownRule(r) => write!(f, "`{r}` is not `power` or `virtual_time`"),
            GainError::Invalid(e) => e.fmt(f),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for GainError<'_> {}

/// A controller's gains by name.
///
/// Implementations keep [`Self::gain_specs`] and [`Self::get`] in step: every spec listed has a
/// value, and [`Self::set`] accepts exactly the names listed, with the spec's bounds.
pub trait GainTable {
    /// The law's name as in scenario files (`ecc_ratio`, ...).
    fn law(&self) -> &'static str;

    /// The gains the controller has in its present configuration, in constructor order.
    fn gain_specs(&self) -> &'static [GainSpec];

    /// A gain by name; `None` when [`Self::gain_specs`] does not list it.
    fn get(&self, name: &str) -> Option<f64>;

    /// Sets a gain by name, its bound checked; nothing changes on an error.
    ///
    /// # Errors
    /// [`GainError::Unknown`] or [`GainError::Inactive`] for a name the controller does not
    /// have now, [`GainError::Invalid`] for a value outside the gain's bounds.
    fn set<'a>(&mut self, name: &'a str, value: f64) -> Result<(), GainError<'a>>;

    /// Every gain with its value, in table order.
    fn gain_values(&self) -> GainValues<'_, Self>
    where
        Self: Sized,
    {
        GainValues { ctrl: self, i: 0 }
    }
}

/// Iterator of [`GainTable::gain_values`].
#[derive(Debug, Clone)]
pub struct GainValues<'c, C: GainTable> {
    ctrl: &'c C,
    i: usize,
}

impl<C: GainTable> Iterator for GainValues<'_, C> {
    type Item = (&'static GainSpec, f64);
    fn next(&mut self) -> Option<Self::Item> {
        let specs = self.ctrl.gain_specs();
        while let Some(s) = specs.get(self.i) {
            self.i += 1;
            if let Some(v) = self.ctrl.get(s.name) {
                return Some((s, v));
            }
        }
        None
    }
}

/// The shared error of a `set` for a name not in `table`.
pub(crate) fn unknown<'a>(law: &'static str, table: &'static [GainSpec], name: &'a str) -> GainError<'a> {
    GainError::Unknown {
        law,
        name,
        gains: table,
    }
}

// Gains shared by several laws: one definition each, so that `lambda` means the same everywhere.

/// `lambda`: the energy rate `dE/dt = lambda` of ECC (Eqs. 11–13, 28, 33, 40), J/s.
pub const LAMBDA: GainSpec = GainSpec {
    name: "lambda",
    unit: "J/s",
    bounds: Bounds::Finite,
    doc: "energy rate dE/dt = lambda (Eqs. 11-13)",
};

/// `mu`: the ankle-to-hip torque ratio `u1 = mu u2` (Eqs. 27, 28, 34, 40).
pub const MU: GainSpec = GainSpec {
    name: "mu",
    unit: "",
    bounds: Bounds::NonNegative,
    doc: "ankle-to-hip torque ratio u1 = mu u2 (Eq. 28)",
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds_are_described_by_their_ends() {
        let r = Bounds::Range { min: -1.0, max: 2.0 };
        assert_eq!(
            (r.min(), r.max(), r.min_inclusive(), r.max_inclusive()),
            (-1.0, 2.0, true, true)
        );
        let n = Bounds::Negative;
        assert_eq!(
            (n.min(), n.max(), n.max_inclusive()),
            (f64::NEG_INFINITY, 0.0, false)
        );
        let p = Bounds::Positive;
        assert_eq!((p.min(), p.min_inclusive()), (0.0, false));
        assert!(Bounds::NonNegative.min_inclusive());
    }

    #[test]
    fn check_names_the_gain() {
        let e = MU.check(-1.0).unwrap_err();
        assert_eq!((e.field, e.kind), ("mu", ParamErrorKind::Negative));
        assert_eq!(
            LAMBDA.check(f64::NAN).unwrap_err().kind,
            ParamErrorKind::NonFinite
        );
        assert_eq!(LAMBDA.check(-3.0), Ok(-3.0));
    }
}
