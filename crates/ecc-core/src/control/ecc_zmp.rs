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
use crate::error::ParamError;
use crate::gains::{unknown, Bounds, GainError, GainSpec, GainTable, LAMBDA};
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

impl AnkleRule {
    /// The rules' names as in scenario files, in the order of [`AnkleRule::name`].
    pub const NAMES: [&'static str; 2] = ["power", "virtual_time"];

    /// `power` or `virtual_time`.
    pub const fn name(&self) -> &'static str {
        match self {
            AnkleRule::Power => Self::NAMES[0],
            AnkleRule::VirtualTime { .. } => Self::NAMES[1],
        }
    }
}

/// The gains of [`EccZmp`] by field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EccZmpGains {
    /// `lambda`, J/s.
    pub lambda: f64,
    /// `u⁺`, N·m.
    pub u_plus: f64,
    /// `u⁻`, N·m.
    pub u_minus: f64,
    /// The switching angle `psi`, rad.
    pub psi: f64,
    /// When `u⁻` switches to `u⁺` (with `t_switch` for the virtual-time rule).
    pub rule: AnkleRule,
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
    /// The gain table, in the order of [`Self::new`]'s arguments; `t_switch` (the last) belongs to
    /// the virtual-time rule only ([`GainTable::gain_specs`] leaves it out under the power rule).
    pub const GAINS: [GainSpec; 5] = [
        LAMBDA,
        GainSpec {
            name: "u_plus",
            unit: "N*m",
            bounds: Bounds::Positive,
            doc: "ankle torque u+ > 0 after the switch (Eqs. 16-20)",
        },
        GainSpec {
            name: "u_minus",
            unit: "N*m",
            bounds: Bounds::Negative,
            doc: "ankle torque u- < 0 just after impact, ZMP ahead of the ankle (Eqs. 16-20)",
        },
        GainSpec {
            name: "psi",
            unit: "rad",
            bounds: Bounds::Finite,
            doc: "stance angle theta1 = psi of the switch to hip control (Eqs. 21-25)",
        },
        GainSpec {
            name: "t_switch",
            unit: "s",
            bounds: Bounds::Positive,
            doc: "virtual time T of the u- -> u+ switch, ankle_rule = virtual_time (Eq. 16)",
        },
    ];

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
        let [l, up, um, p, ts] = &Self::GAINS;
        l.check(lambda)?;
        up.check(u_plus)?;
        um.check(u_minus)?;
        p.check(psi)?;
        if let AnkleRule::VirtualTime { t_switch } = rule {
            ts.check(t_switch)?;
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
    /// The gains by field.
    pub fn gains(&self) -> EccZmpGains {
        EccZmpGains {
            lambda: self.lambda,
            u_plus: self.u_plus,
            u_minus: self.u_minus,
            psi: self.psi,
            rule: self.rule,
        }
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

impl GainTable for EccZmp {
    fn law(&self) -> &'static str {
        "ecc_zmp"
    }
    fn gain_specs(&self) -> &'static [GainSpec] {
        match self.rule {
            AnkleRule::Power => &Self::GAINS[..4],
            AnkleRule::VirtualTime { .. } => &Self::GAINS,
        }
    }
    fn get(&self, name: &str) -> Option<f64> {
        let [l, up, um, p, ts] = &Self::GAINS;
        match (name, self.rule) {
            (n, _) if n == l.name => Some(self.lambda),
            (n, _) if n == up.name => Some(self.u_plus),
            (n, _) if n == um.name => Some(self.u_minus),
            (n, _) if n == p.name => Some(self.psi),
            (n, AnkleRule::VirtualTime { t_switch }) if n == ts.name => Some(t_switch),
            _ => None,
        }
    }
    fn set<'a>(&mut self, name: &'a str, value: f64) -> Result<(), GainError<'a>> {
        let [l, up, um, p, ts] = &Self::GAINS;
        match name {
            n if n == l.name => self.lambda = l.check(value)?,
            n if n == up.name => self.u_plus = up.check(value)?,
            n if n == um.name => self.u_minus = um.check(value)?,
            n if n == p.name => self.psi = p.check(value)?,
            n if n == ts.name => match self.rule {
                AnkleRule::VirtualTime { .. } => {
                    self.rule = AnkleRule::VirtualTime {
                        t_switch: ts.check(value)?,
                    }
                }
                AnkleRule::Power => {
                    return Err(GainError::Inactive {
                        law: self.law(),
                        name: ts.name,
                        why: "applies only with ankle_rule = \"virtual_time\"",
                    })
                }
            },
            _ => return Err(unknown(self.law(), self.gain_specs(), name)),
        }
        Ok(())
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
