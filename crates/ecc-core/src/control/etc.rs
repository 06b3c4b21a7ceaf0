//! Goswami et al.'s energy tracking control (Eqs. 26–27): `dE/dt = -lambda_etc (E - E*)`, solved
//! with the constant torque ratio `u1 = mu u2`.

use super::{check_state, torque_ratio_solution, ControlOutput, Controller, Limits};
use crate::error::{check_finite, check_non_negative, check_positive, ParamError};
use crate::model::compass::CompassModel;
use crate::state::CompassState;

/// Energy tracking control, Eq. 27.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnergyTracking {
    lambda_etc: f64,
    mu: f64,
    e_star: f64,
    limits: Limits,
}

impl EnergyTracking {
    /// Gain `lambda_etc > 0` (1/s), ratio `mu >= 0`, reference energy `e_star` (J).
    ///
    /// # Errors
    /// [`ParamError`] naming the field.
    pub fn new(lambda_etc: f64, mu: f64, e_star: f64) -> Result<Self, ParamError> {
        Ok(Self {
            lambda_etc: check_positive("lambda_etc", lambda_etc, "1/s")?,
            mu: check_non_negative("mu", mu, "")?,
            e_star: check_finite("e_star", e_star, "J")?,
            limits: Limits::default(),
        })
    }
    /// With output limits.
    pub fn with_limits(mut self, limits: Limits) -> Self {
        self.limits = limits;
        self
    }
    /// `(lambda_etc, mu, e_star)`.
    pub fn gains(&self) -> (f64, f64, f64) {
        (self.lambda_etc, self.mu, self.e_star)
    }
    /// The output limits.
    pub fn limits(&self) -> Limits {
        self.limits
    }
    /// The reference energy `E*`, J.
    pub fn e_star(&self) -> f64 {
        self.e_star
    }
}

impl Controller for EnergyTracking {
    fn begin_step(&mut self, _: &CompassModel, _: f64, _: &CompassState) {}
    #[inline]
    fn compute(&self, model: &CompassModel, t: f64, x: &CompassState) -> ControlOutput {
        if let Err(out) = check_state(x, t) {
            return out;
        }
        let power = -self.lambda_etc * (model.energy(x) - self.e_star); // Eq. 26
        torque_ratio_solution(power, self.mu, &x.dtheta, &self.limits)
    }
}
