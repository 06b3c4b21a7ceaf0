//! Energy feedback control (Eqs. 31–34): track the reference energy `E_d(s) = E0 + lambda s`
//! (Eq. 33), `s` the virtual time reset at every heel strike, with
//! `dE/dt = lambda - zeta (E - E_d)` (Eq. 31), solved with the constant torque ratio `mu` (Eq. 34).
//! `zeta = 0` is ECC with torque ratio (Eq. 28).

use super::{check_state, torque_ratio_solution, ControlOutput, Controller, Limits};
use crate::error::{check_finite, check_non_negative, ParamError};
use crate::model::compass::CompassModel;
use crate::state::CompassState;

/// Energy feedback, Eq. 34.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnergyFeedback {
    lambda: f64,
    mu: f64,
    zeta: f64,
    e0: f64,
    /// Time of the last heel strike (virtual time origin), s.
    t_step: f64,
    limits: Limits,
}

impl EnergyFeedback {
    /// `lambda` (J/s), ratio `mu >= 0`, feedback gain `zeta >= 0` (1/s), `e0` = `E_d(0)` (J).
    ///
    /// # Errors
    /// [`ParamError`] naming the field.
    pub fn new(lambda: f64, mu: f64, zeta: f64, e0: f64) -> Result<Self, ParamError> {
        Ok(Self {
            lambda: check_finite("lambda", lambda, "J/s")?,
            mu: check_non_negative("mu", mu, "")?,
            zeta: check_non_negative("zeta", zeta, "1/s")?,
            e0: check_finite("e0", e0, "J")?,
            t_step: 0.0,
            limits: Limits::default(),
        })
    }
    /// With output limits.
    pub fn with_limits(mut self, limits: Limits) -> Self {
        self.limits = limits;
        self
    }
    /// Reference energy `E_d(s)` at time `t` (Eq. 33), J.
    pub fn reference_energy(&self, t: f64) -> f64 {
        self.e0 + self.lambda * (t - self.t_step)
    }
    /// `(lambda, mu, zeta, e0)`.
    pub fn gains(&self) -> (f64, f64, f64, f64) {
        (self.lambda, self.mu, self.zeta, self.e0)
    }
    /// The output limits.
    pub fn limits(&self) -> Limits {
        self.limits
    }
    /// The gain `zeta`.
    pub fn zeta(&self) -> f64 {
        self.zeta
    }
}

impl Controller for EnergyFeedback {
    fn begin_step(&mut self, _: &CompassModel, t: f64, _: &CompassState) {
        if t.is_finite() {
            self.t_step = t;
        }
    }
    #[inline]
    fn compute(&self, model: &CompassModel, t: f64, x: &CompassState) -> ControlOutput {
        if let Err(out) = check_state(x, t) {
            return out;
        }
        let power = self.lambda - self.zeta * (model.energy(x) - self.reference_energy(t)); // Eq. 31
        torque_ratio_solution(power, self.mu, &x.dtheta, &self.limits)
    }
}
