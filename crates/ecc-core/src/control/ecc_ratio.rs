//! Energy Constraint Control with a constant torque ratio (Eq. 28): `dE/dt = lambda` (Eq. 11),
//! i.e. the output `H(tau) = dthetaᵀ tau - lambda` of Eq. 12 held at zero, solved with `u1 = mu u2`.

use super::{check_state, torque_ratio_solution, ControlOutput, Controller, Limits};
use crate::error::ParamError;
use crate::gains::{unknown, GainError, GainSpec, GainTable, LAMBDA, MU};
use crate::model::compass::CompassModel;
use crate::state::CompassState;

/// The gains of [`EccRatio`] by field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EccRatioGains {
    /// `lambda`, J/s.
    pub lambda: f64,
    /// `mu`, the ankle-to-hip torque ratio.
    pub mu: f64,
}

/// ECC, Eq. 28: `S u = lambda / ((mu + 1) dtheta1 - dtheta2) [mu + 1, -1]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EccRatio {
    lambda: f64,
    mu: f64,
    limits: Limits,
}

impl EccRatio {
    /// The gain table, in the order of [`Self::new`]'s arguments.
    pub const GAINS: [GainSpec; 2] = [LAMBDA, MU];

    /// `lambda` (J/s, the energy rate) and `mu >= 0` (ankle-to-hip torque ratio).
    ///
    /// # Errors
    /// [`ParamError`] naming `lambda` or `mu`.
    pub fn new(lambda: f64, mu: f64) -> Result<Self, ParamError> {
        let [l, m] = &Self::GAINS;
        Ok(Self {
            lambda: l.check(lambda)?,
            mu: m.check(mu)?,
            limits: Limits::default(),
        })
    }
    /// The gains by field.
    pub fn gains(&self) -> EccRatioGains {
        EccRatioGains {
            lambda: self.lambda,
            mu: self.mu,
        }
    }
    /// With output limits.
    pub fn with_limits(mut self, limits: Limits) -> Self {
        self.limits = limits;
        self
    }
    /// `lambda`, J/s.
    pub fn lambda(&self) -> f64 {
        self.lambda
    }
    /// The output limits.
    pub fn limits(&self) -> Limits {
        self.limits
    }
    /// `mu`.
    pub fn mu(&self) -> f64 {
        self.mu
    }
}

impl GainTable for EccRatio {
    fn law(&self) -> &'static str {
        "ecc_ratio"
    }
    fn gain_specs(&self) -> &'static [GainSpec] {
        &Self::GAINS
    }
    fn get(&self, name: &str) -> Option<f64> {
        let [l, m] = &Self::GAINS;
        match name {
            n if n == l.name => Some(self.lambda),
            n if n == m.name => Some(self.mu),
            _ => None,
        }
    }
    fn set<'a>(&mut self, name: &'a str, value: f64) -> Result<(), GainError<'a>> {
        let [l, m] = &Self::GAINS;
        match name {
            n if n == l.name => self.lambda = l.check(value)?,
            n if n == m.name => self.mu = m.check(value)?,
            _ => return Err(unknown(self.law(), self.gain_specs(), name)),
        }
        Ok(())
    }
}

impl Controller for EccRatio {
    fn begin_step(&mut self, _: &CompassModel, _: f64, _: &CompassState) {}
    #[inline]
    fn compute(&self, _: &CompassModel, t: f64, x: &CompassState) -> ControlOutput {
        if let Err(out) = check_state(x, t) {
            return out;
        }
        torque_ratio_solution(self.lambda, self.mu, &x.dtheta, &self.limits)
    }
}
