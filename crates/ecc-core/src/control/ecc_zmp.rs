//! ECC with ZMP manipulation (§4.3–4.5): principal ankle-joint torque control, then principal
//! hip-joint torque control, switched at `theta1 = psi`.
//!
//! Each step runs through the modes
//! [`AnkleNegative`](EccZmpMode::AnkleNegative) → [`AnklePositive`](EccZmpMode::AnklePositive) →
//! [`Hip`](EccZmpMode::Hip):
//! - ankle modes (Eqs. 16–20): `u1 = u⁻ < 0` first, which puts the ZMP ahead of the ankle to cancel
//!   the floor's reaction moment just after impact, then `u1 = u⁺ > 0`; the hip torque keeps
//!   `dE/dt = lambda`: `u2 = (lambda - dtheta1 u1) / (dtheta1 - dtheta2)` (Eq. 17). The switch
//!   `u⁻ → u⁺` follows an [`AnkleRule`];
//! - hip mode (Eqs. 21–23), from `theta1 = psi` on, away from the singularity
//!   `dtheta1 - dtheta2 = 0` of Eq. 17 (CH3): `u2 = eta (dtheta1 - dtheta2)`,
//!   `u1 = (lambda - (dtheta1 - dtheta2) u2) / dtheta1` (uses CH2, `dtheta1 > 0`), with `eta`
//!   reset at the switch so that `u2`, hence `u1`, is continuous (Eqs. 24–25).
//!
//! If `theta1 = psi` comes while still in `AnkleNegative`, the hip switch uses the `u1` in force
//! (`u⁻`) in Eq. 25 instead of `u⁺`, which keeps `u2` continuous as Eq. 24 intends.

use super::{check_state, ControlOutput, Controller, Limits, Status, Surfaces};
use crate::error::{check_finite, check_positive, ParamError, ParamErrorKind};
use crate::model::compass::CompassModel;
use crate::state::CompassState;
use nalgebra::Vector2;

/// When the ankle torque switches from `u⁻` to `u⁺`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AnkleRule {
    /// Eq. 16: `u⁻` while the virtual time `s <= T` (s).
    VirtualTime {
        /// `T`, s.
        t_switch: f64,
    },
    /// Eq. 20: `u⁻` while `lambda <= dtheta1 u⁺` — the switch at Eq. 19 keeps `u2 > 0`.
    Power,
}

/// The controller's discrete mode within a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EccZmpMode {
    /// `u1 = u⁻`.
    AnkleNegative = 0,
    /// `u1 = u⁺`.
    AnklePositive,
    /// `u2 = eta (dtheta1 - dtheta2)`.
    Hip,
}

/// Surface index of the `u⁻ → u⁺` switch.
pub const SURFACE_ANKLE: usize = 0;
/// Surface index of the ankle → hip switch at `theta1 = psi`.
pub const SURFACE_HIP: usize = 1;

/// ECC with ZMP manipulation and switching.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EccZmp {
    lambda: f64,
    u_plus: f64,
    u_minus: f64,
    psi: f64,
    rule: AnkleRule,
    limits: Limits,
    // Discrete state.
    mode: EccZmpMode,
    eta: f64,
    t_step: f64,
}

impl EccZmp {
    /// `lambda` (J/s), `u_plus > 0`, `u_minus < 0` (N·m), switching angle `psi` (rad), and the
    /// ankle rule.
    ///
    /// # Errors
    /// [`ParamError`] naming the field.
    pub fn new(
        lambda: f64,
        u_plus: f64,
        u_minus: f64,
        psi: f64,
        rule: AnkleRule,
    ) -> Result<Self, ParamError> {
        check_finite("lambda", lambda, "J/s")?;
        check_positive("u_plus", u_plus, "N*m")?;
        check_finite("u_minus", u_minus, "N*m")?;
        if u_minus >= 0.0 {
            return Err(ParamError {
                field: "u_minus",
                kind: ParamErrorKind::OutOfRange,
                value: u_minus,
                range: (f64::NEG_INFINITY, 0.0),
                unit: "N*m",
            });
        }
        check_finite("psi", psi, "rad")?;
        if let AnkleRule::VirtualTime { t_switch } = rule {
            check_positive("t_switch", t_switch, "s")?;
        }
        Ok(Self {
            lambda,
            u_plus,
            u_minus,
            psi,
            rule,
            limits: Limits::default(),
            mode: EccZmpMode::AnkleNegative,
            eta: 0.0,
            t_step: 0.0,
        })
    }

    /// The paper's Fig. 5 gains: `lambda = 0.07`, `u⁺ = 0.15`, `u⁻ = -0.05`, `psi = 0.05`, with
    /// the power rule (Eq. 20).
    pub fn fig5() -> Self {
        // Constant, valid arguments.
        match Self::new(0.07, 0.15, -0.05, 0.05, AnkleRule::Power) {
            Ok(c) => c,
            Err(_) => unreachable!(),
        }
    }

    /// With output limits.
    pub fn with_limits(mut self, limits: Limits) -> Self {
        self.limits = limits;
        self
    }
    /// `(lambda, u_plus, u_minus, psi, rule)`.
    pub fn gains(&self) -> (f64, f64, f64, f64, AnkleRule) {
        (self.lambda, self.u_plus, self.u_minus, self.psi, self.rule)
    }
    /// The output limits.
    pub fn limits(&self) -> Limits {
        self.limits
    }
    /// The current mode.
    pub fn mode(&self) -> EccZmpMode {
        self.mode
    }
    /// The current `eta` (Eq. 25), N·m·s/rad; meaningful in [`EccZmpMode::Hip`].
    pub fn eta(&self) -> f64 {
        self.eta
    }
    /// `lambda`, J/s.
    pub fn lambda(&self) -> f64 {
        self.lambda
    }

    fn ankle_u1(&self) -> f64 {
        match self.mode {
            EccZmpMode::AnkleNegative => self.u_minus,
            _ => self.u_plus,
        }
    }

    /// Value of the ankle-rule surface, rising through zero at the `u⁻ → u⁺` switch.
    fn ankle_surface(&self, t: f64, x: &CompassState) -> f64 {
        match self.rule {
            AnkleRule::VirtualTime { t_switch } => (t - self.t_step) - t_switch,
            AnkleRule::Power => self.lambda - x.dtheta[0] * self.u_plus, // Eq. 19
        }
    }

    fn switch_to_hip(&mut self, x: &CompassState) {
        // Eq. 25, with the u1 in force (u⁺ in the paper's sequence).
        let mut status = Status::OK;
        let w = x.dtheta[0] - x.dtheta[1];
        let d = self.limits.denominator(w, &mut status);
        let eta = (self.lambda - x.dtheta[0] * self.ankle_u1()) / (d * d);
        self.eta = if eta.is_finite() { eta } else { 0.0 };
        self.mode = EccZmpMode::Hip;
    }
}

impl Controller for EccZmp {
    fn begin_step(&mut self, _: &CompassModel, t: f64, x: &CompassState) {
        self.t_step = if t.is_finite() { t } else { 0.0 };
        self.eta = 0.0;
        self.mode = EccZmpMode::AnkleNegative;
        if x.is_finite() && self.ankle_surface(t, x) > 0.0 {
            // Eq. 20: lambda > dtheta1 u⁺ already, so u⁻ is never applied this step.
            self.mode = EccZmpMode::AnklePositive;
        }
        if x.is_finite() && x.theta[0] >= self.psi {
            self.switch_to_hip(x);
        }
    }

    #[inline]
    fn compute(&self, _: &CompassModel, t: f64, x: &CompassState) -> ControlOutput {
        if let Err(out) = check_state(x, t) {
            return out;
        }
        let mut status = Status::OK;
        let w = x.dtheta[0] - x.dtheta[1];
        let u = match self.mode {
            EccZmpMode::AnkleNegative | EccZmpMode::AnklePositive => {
                let u1 = self.ankle_u1();
                let u2 = (self.lambda - x.dtheta[0] * u1) / self.limits.denominator(w, &mut status); // Eq. 17
                Vector2::new(u1, u2)
            }
            EccZmpMode::Hip => {
                let u2 = self.eta * w; // Eq. 22
                let u1 = (self.lambda - w * u2) / self.limits.denominator(x.dtheta[0], &mut status); // Eq. 21
                Vector2::new(u1, u2)
            }
        };
        self.limits.finish(u, status)
    }

    #[inline]
    fn mode_index(&self) -> u8 {
        self.mode as u8
    }

    #[inline]
    fn switching_surfaces(&self, _: &CompassModel, t: f64, x: &CompassState) -> Surfaces {
        let mut s = [None; super::MAX_SURFACES];
        if self.mode == EccZmpMode::AnkleNegative {
            s[SURFACE_ANKLE] = Some(self.ankle_surface(t, x));
        }
        if self.mode != EccZmpMode::Hip {
            s[SURFACE_HIP] = Some(x.theta[0] - self.psi);
        }
        s
    }

    fn on_switch(&mut self, _: &CompassModel, _t: f64, x: &CompassState, which: usize) {
        match which {
            SURFACE_ANKLE if self.mode == EccZmpMode::AnkleNegative => self.mode = EccZmpMode::AnklePositive,
            SURFACE_HIP if self.mode != EccZmpMode::Hip && x.is_finite() => self.switch_to_hip(x),
            _ => {}
        }
    }
}
