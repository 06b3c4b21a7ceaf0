//! Goswami et al.'s energy tracking control (Eqs. 26–27): `dE/dt = -lambda_etc (E - E*)`, solved
//! with the constant torque ratio `u1 = mu u2`.

use super::{check_state, torque_ratio_solution, ControlOutput, Controller, Limits};
use crate::error::ParamError;
use crate::gains::{unknown, Bounds, GainError, GainSpec, GainTable, MU};
use crate::model::compass::CompassModel;
use crate::state::CompassState;

/// The gains of [`EnergyTracking`] by field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnergyTrackingGains {
    /// `lambda_etc`, 1/s.
    pub lambda_etc: f64,
    /// `mu`, the ankle-to-hip torque ratio.
    pub mu: f64,
    /// `E*`, J.
    pub e_star: f64,
}

/// Energy tracking control, Eq. 27.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnergyTracking {
    lambda_etc: f64,
    mu: f64,
    e_star: f64,
    limits: Limits,
}

impl EnergyTracking {
    /// The gain table, in the order of [`Self::new`]'s arguments.
    pub const GAINS: [GainSpec; 3] = [
        GainSpec {
            name: "lambda_etc",
            unit: "1/s",
            bounds: Bounds::Positive,
            doc: "energy tracking rate dE/dt = -lambda_etc (E - E*) (Eq. 26)",
        },
        MU,
        GainSpec {
            name: "e_star",
            unit: "J",
            bounds: Bounds::Finite,
            doc: "reference energy E* (Eq. 26)",
        },
    ];

    /// Gain `lambda_etc > 0` (1/s), ratio `mu >= 0`, reference energy `e_star` (J).
    ///
    /// # Errors
    /// [`ParamError`] naming the field.
    pub fn new(lambda_etc: f64, mu: f64, e_star: f64) -> Result<Self, ParamError> {
        let [l, m, e] = &Self::GAINS;
        Ok(Self {
            lambda_etc: l.check(lambda_etc)?,
            mu: m.check(mu)?,
            e_star: e.check(e_star)?,
            limits: Limits::default(),
        })
    }
    /// With output limits.
    pub fn with_limits(mut self, limits: Limits) -> Self {
        self.limits = limits;
        self
    }
    /// The gains by field.
    pub fn gains(&self) -> EnergyTrackingGains {
        EnergyTrackingGains {
            lambda_etc: self.lambda_etc,
            mu: self.mu,
            e_star: self.e_star,
        }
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

impl GainTable for EnergyTracking {
    fn law(&self) -> &'static str {
        "energy_tracking"
    }
    fn gain_specs(&self) -> &'static [GainSpec] {
        &Self::GAINS
    }
    fn get(&self, name: &str) -> Option<f64> {
        let [l, m, e] = &Self::GAINS;
        match name {
            n if n == l.name => Some(self.lambda_etc),
            n if n == m.name => Some(self.mu),
            n if n == e.name => Some(self.e_star),
            _ => None,
        }
    }
    fn set<'a>(&mut self, name: &'a str, value: f64) -> Result<(), GainError<'a>> {
        let [l, m, e] = &Self::GAINS;
        match name {
            n if n == l.name => self.lambda_etc = l.check(value)?,
            n if n == m.name => self.mu = m.check(value)?,
            n if n == e.name => self.e_star = e.check(value)?,
            _ => return Err(unknown(self.law(), self.gain_specs(), name)),
        }
        Ok(())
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
