//! Controllers of the kneed biped behind their own small trait, and ECC with a torque ratio for
//! the free knee (Eq. 40).
//!
//! The kneed walker's inputs are those of the compass (`u = [u1 (ankle), u2 (hip)]`, the knee is
//! passive), so the output type, the saturation [`Limits`] and the [`Status`] flags are shared with
//! [`crate::control`]. The controller always sees the 3-link state: in the locked phases the
//! simulator passes the embedded state (`theta3 = theta2 + delta`, `dtheta3 = dtheta2`), so one law
//! serves every phase of Fig. 11.
//!
//! Guarantees, as for the compass controllers: no allocation, no panic, a finite `u` for any input;
//! a near-zero denominator or a torque beyond the limits saturates and sets a [`Status`] flag.

use crate::control::{torque_ratio_solution, ControlOutput, Limits, Passive, Status};
use crate::error::ParamError;
use crate::gains::{unknown, GainError, GainSpec, GainTable, LAMBDA, MU};
use crate::model::kneed::{KneedModel, KneedState};
use nalgebra::Vector2;

/// A feedback law `u = k(t, x)` for the kneed biped, with discrete state changed only at events.
///
/// Real-time safety: every method of every implementation in this crate is allocation-free,
/// panic-free and bounded in time.
pub trait KneedController {
    /// Called at the start of a run and just after every heel strike with the post-impact
    /// (relabelled, knee released) state.
    fn begin_step(&mut self, model: &KneedModel, t: f64, x: &KneedState);

    /// The inputs at `(t, x)`. Pure: does not change the controller.
    fn compute(&self, model: &KneedModel, t: f64, x: &KneedState) -> ControlOutput;

    /// A small number naming the controller's current discrete mode, for logs (`0` when it has a
    /// single mode).
    fn mode_index(&self) -> u8 {
        0
    }
}

/// Zero torque for a non-finite state or time.
#[inline]
fn check_state(x: &KneedState, t: f64) -> Result<(), ControlOutput> {
    if x.is_finite() && t.is_finite() {
        Ok(())
    } else {
        Err(ControlOutput::zero(Status::NON_FINITE_STATE))
    }
}

/// The gains of [`KneedEcc`] by field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KneedEccGains {
    /// `lambda`, J/s.
    pub lambda: f64,
    /// `mu`, the ankle-to-hip torque ratio.
    pub mu: f64,
}

/// ECC for the kneed walker with a constant torque ratio `u1 = mu u2` (Eq. 40, second form — the
/// kneed version of Eq. 28): `S u = lambda / ((mu + 1) dtheta1 - dtheta2) [mu + 1, -1, 0]ᵀ`, so
/// that `dE/dt = dtheta1 u1 + (dtheta1 - dtheta2) u2 = lambda` in every phase, knee free or locked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KneedEcc {
    lambda: f64,
    mu: f64,
    limits: Limits,
}

impl KneedEcc {
    /// The gain table, in the order of [`Self::new`]'s arguments: the compass ECC's `lambda` and
    /// `mu` (Eq. 40 is Eq. 28 for the kneed walker).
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
    pub fn gains(&self) -> KneedEccGains {
        KneedEccGains {
            lambda: self.lambda,
            mu: self.mu,
        }
    }
    /// The paper's Fig. 12 gains: `lambda = 5.0` J/s, `mu = 4.0`.
    pub fn fig12() -> Self {
        Self {
            lambda: 5.0,
            mu: 4.0,
            limits: Limits::default(),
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
    /// `mu`.
    pub fn mu(&self) -> f64 {
        self.mu
    }
    /// The output limits.
    pub fn limits(&self) -> Limits {
        self.limits
    }
}

/// The law is `ecc_ratio`, as for the compass: a kneed scenario file says `law = "ecc_ratio"`.
impl GainTable for KneedEcc {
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

impl KneedController for KneedEcc {
    fn begin_step(&mut self, _: &KneedModel, _: f64, _: &KneedState) {}
    fn compute(&self, _: &KneedModel, t: f64, x: &KneedState) -> ControlOutput {
        if let Err(out) = check_state(x, t) {
            return out;
        }
        let w = Vector2::new(x.dtheta[0], x.dtheta[1]);
        torque_ratio_solution(self.lambda, self.mu, &w, &self.limits)
    }
}

/// Zero torque: the unactuated kneed walker (passive swing).
impl KneedController for Passive {
    fn begin_step(&mut self, _: &KneedModel, _: f64, _: &KneedState) {}
    fn compute(&self, _: &KneedModel, t: f64, x: &KneedState) -> ControlOutput {
        // Zero either way, but a non-finite state is still reported.
        if let Err(out) = check_state(x, t) {
            return out;
        }
        ControlOutput::zero(Status::OK)
    }
}

impl<C: KneedController + ?Sized> KneedController for &mut C {
    fn begin_step(&mut self, model: &KneedModel, t: f64, x: &KneedState) {
        (**self).begin_step(model, t, x)
    }
    fn compute(&self, model: &KneedModel, t: f64, x: &KneedState) -> ControlOutput {
        (**self).compute(model, t, x)
    }
    fn mode_index(&self) -> u8 {
        (**self).mode_index()
    }
}
