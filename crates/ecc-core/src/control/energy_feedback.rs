//! Energy feedback control (Eqs. 31–34): track the reference energy `E_d(s) = E0 + lambda s`
//! (Eq. 33), `s` the virtual time reset at every heel strike, with
//! `dE/dt = lambda - zeta (E - E_d)` (Eq. 31), solved with the constant torque ratio `mu` (Eq. 34).
//! `zeta = 0` is ECC with torque ratio (Eq. 28).

use super::{check_state, torque_ratio_solution, ControlOutput, Controller, Limits};
use crate::error::ParamError;
use crate::gains::{unknown, Bounds, GainError, GainSpec, GainTable, LAMBDA, MU};
use crate::model::compass::CompassModel;
use crate::state::CompassState;

/// The gains of [`EnergyFeedback`] by field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnergyFeedbackGains {
    /// `lambda`, J/s.
    pub lambda: f64,
    /// `mu`, the ankle-to-hip torque ratio.
    pub mu: f64,
    /// `zeta`, 1/s.
    pub zeta: f64,
    /// `E_d(0)`, J.
    pub e0: f64,
}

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
    /// The gain table, in the order of [`Self::new`]'s arguments.
    pub const GAINS: [GainSpec; 4] = [
        LAMBDA,
        MU,
        GainSpec {
            name: "zeta",
            unit: "1/s",
            bounds: Bounds::NonNegative,
            doc: "energy feedback gain dE/dt = lambda - zeta (E - E_d) (Eq. 31)",
        },
        GainSpec {
            name: "e0",
            unit: "J",
            bounds: Bounds::Finite,
            doc: "reference energy at the start of a step, E_d(0) (Eq. 33)",
        },
    ];

    /// `lambda` (J/s), ratio `mu >= 0`, feedback gain `zeta >= 0` (1/s), `e0` = `E_d(0)` (J).
    ///
    /// # Errors
    /// [`ParamError`] naming the field.
    pub fn new(lambda: f64, mu: f64, zeta: f64, e0: f64) -> Result<Self, ParamError> {
        let [l, m, z, e] = &Self::GAINS;
        Ok(Self {
            lambda: l.check(lambda)?,
            mu: m.check(mu)?,
            zeta: z.check(zeta)?,
            e0: e.check(e0)?,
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
    /// The gains by field.
    pub fn gains(&self) -> EnergyFeedbackGains {
        EnergyFeedbackGains {
            lambda: self.lambda,
            mu: self.mu,
            zeta: self.zeta,
            e0: self.e0,
        }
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

impl GainTable for EnergyFeedback {
    fn law(&self) -> &'static str {
        "energy_feedback"
    }
    fn gain_specs(&self) -> &'static [GainSpec] {
        &Self::GAINS
    }
    fn get(&self, name: &str) -> Option<f64> {
        let [l, m, z, e] = &Self::GAINS;
        match name {
            n if n == l.name => Some(self.lambda),
            n if n == m.name => Some(self.mu),
            n if n == z.name => Some(self.zeta),
            n if n == e.name => Some(self.e0),
            _ => None,
        }
    }
    fn set<'a>(&mut self, name: &'a str, value: f64) -> Result<(), GainError<'a>> {
        let [l, m, z, e] = &Self::GAINS;
        match name {
            n if n == l.name => self.lambda = l.check(value)?,
            n if n == m.name => self.mu = m.check(value)?,
            n if n == z.name => self.zeta = z.check(value)?,
            n if n == e.name => self.e0 = e.check(value)?,
            _ => return Err(unknown(self.law(), self.gain_specs(), name)),
        }
        Ok(())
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
