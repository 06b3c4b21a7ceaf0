//! Energy Constraint Control with a constant torque ratio (Eq. 28): `dE/dt = lambda` (Eq. 11),
//! i.e. the output `H(tau) = dthetaᵀ tau - lambda` of Eq. 12 held at zero, solved with `u1 = mu u2`.

use super::{check_state, torque_ratio_solution, ControlOutput, Controller, Limits};
use crate::error::{check_finite, check_non_negative, ParamError};
use crate::model::compass::CompassModel;
use crate::state::CompassState;

/// ECC, Eq. 28: `S u = lambda / ((mu + 1) dtheta1 - dtheta2) [mu + 1, -1]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EccRatio {
    lambda: f64,
    mu: f64,
    limits: Limits,
}

impl EccRatio {
    /// `lambda` (J/s, the energy rate) and `mu >= 0` (ankle-to-hip torque ratio).
    ///
    /// # Errors
    /// [`ParamError`] naming `lambda` or `mu`.
    pub fn new(lambda: f64, mu: f64) -> Result<Self, ParamError> {
        Ok(Self {
            lambda: check_finite("lambda", lambda, "J/s")?,
            mu: check_non_negative("mu", mu, "")?,
            limits: Limits::default(),
        })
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
