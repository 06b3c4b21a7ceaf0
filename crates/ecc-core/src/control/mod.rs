//! Controllers of the paper behind one small trait.
//!
//! A controller maps `(t, state)` to the inputs `u = [u1 (ankle), u2 (hip)]`. Between events it is a
//! pure function ([`Controller::compute`] takes `&self`), so an integrator may evaluate it at any
//! stage time. Its discrete state (mode, virtual-time origin, `eta`) changes only in hooks:
//! [`Controller::begin_step`] at the start and after every heel strike, and
//! [`Controller::on_switch`] when one of its [switching surfaces](Controller::switching_surfaces)
//! is crossed. The simulator locates those crossings inside its step; the hardware loop, which
//! samples at 1 ms, calls [`Controller::poll_switches`] instead. Both run the same code.
//!
//! Guarantees of every controller here: no allocation, no panic, and a finite `u` for any input.
//! Where one of the paper's denominators nears zero, or a torque exceeds [`Limits`], the output
//! saturates and [`ControlOutput::status`] says why.
//!
//! | law | file | equations |
//! |---|---|---|
//! | passive (zero torque) | [`passive`] | — |
//! | virtual gravity | [`virtual_gravity`] | Fig. 2 |
//! | ECC, constant torque ratio | [`ecc_ratio`] | Eq. 28 |
//! | Goswami's energy tracking | [`etc`] | Eqs. 26–27 |
//! | ECC with ZMP manipulation | [`ecc_zmp`] | Eqs. 16–25 |
//! | energy feedback | [`energy_feedback`] | Eqs. 31–34 |
//! | VIM model following with PID (wraps any of the above) | [`follow`] | Eqs. 29–30 |
//! | velocity filter `70/(s+70)`, PID | [`pid`] | §5 |

pub mod ecc_ratio;
pub mod ecc_zmp;
pub mod energy_feedback;
pub mod etc;
pub mod follow;
pub mod passive;
pub mod pid;
pub mod virtual_gravity;

pub use ecc_ratio::EccRatio;
pub use ecc_zmp::{AnkleRule, EccZmp, EccZmpMode};
pub use energy_feedback::EnergyFeedback;
pub use etc::EnergyTracking;
pub use follow::{FollowOutput, ModelFollowing};
pub use passive::Passive;
pub use pid::{Pid, PidGains, VelocityFilter};
pub use virtual_gravity::VirtualGravity;

use crate::error::{check_positive, ParamError};
use crate::math::abs;
use crate::model::compass::CompassModel;
use crate::state::CompassState;
use core::fmt;
use nalgebra::Vector2;

/// Why an output is not the law's exact value. A set of flags; empty means exact.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub struct Status(u8);

impl Status {
    /// Exact output.
    pub const OK: Status = Status(0);
    /// A denominator of the law was below [`Limits::denom_min`] and was clamped to it
    /// (keeping its sign): the power constraint no longer holds exactly (`H(tau) ≠ 0`, Eq. 12).
    pub const DENOMINATOR_SATURATED: Status = Status(1);
    /// A torque exceeded [`Limits::u_max`] and was clamped.
    pub const TORQUE_LIMITED: Status = Status(2);
    /// The state had a NaN or infinite entry: the output is zero torque.
    pub const NON_FINITE_STATE: Status = Status(4);
    /// The law produced a non-finite value from a finite state (overflow): output is zero torque.
    pub const NON_FINITE_OUTPUT: Status = Status(8);
    /// The stance ankle's torque was clamped to what the sole can carry
    /// ([`crate::contact::ankle_torque_bounds`]): the ZMP would have left the sole's margin.
    pub const SOLE_LIMITED: Status = Status(16);

    /// Whether no flag is set.
    pub const fn is_ok(self) -> bool {
        self.0 == 0
    }
    /// Whether every flag of `other` is set.
    pub const fn contains(self, other: Status) -> bool {
        self.0 & other.0 == other.0
    }
    /// Union.
    pub const fn union(self, other: Status) -> Status {
        Status(self.0 | other.0)
    }
    /// The raw bits (for logs).
    pub const fn bits(self) -> u8 {
        self.0
    }
}

impl core::ops::BitOr for Status {
    type Output = Status;
    fn bitor(self, rhs: Status) -> Status {
        self.union(rhs)
    }
}
impl core::ops::BitOrAssign for Status {
    fn bitor_assign(&mut self, rhs: Status) {
        *self = self.union(rhs);
    }
}

impl fmt::Display for Status {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.is_ok() {
            return f.write_str("ok");
        }
        let names = [
            (Status::DENOMINATOR_SATURATED, "denominator saturated"),
            (Status::TORQUE_LIMITED, "torque limited"),
            (Status::NON_FINITE_STATE, "non-finite state"),
            (Status::NON_FINITE_OUTPUT, "non-finite output"),
        ];
        let mut first = true;
        for (flag, name) in names {
            if self.contains(flag) {
                if !first {
                    f.write_str(", ")?;
                }
                f.write_str(name)?;
                first = false;
            }
        }
        Ok(())
    }
}

/// A controller's output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    /// `[u1 (ankle), u2 (hip)]`, N·m. Always finite.
    pub u: Vector2<f64>,
    /// Why `u` differs from the exact law, if it does.
    pub status: Status,
}

impl ControlOutput {
    /// Zero torque with a status.
    pub const fn zero(status: Status) -> Self {
        Self {
            u: Vector2::new(0.0, 0.0),
            status,
        }
    }
}

/// Output saturation shared by every controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// `|u1| <= u_max[0]`, `|u2| <= u_max[1]`, N·m.
    pub u_max: Vector2<f64>,
    /// Smallest magnitude a denominator of a law may take (rad/s).
    pub denom_min: f64,
}

impl Default for Limits {
    /// `|u| <= 100 N·m` (an order above anything the paper's machines need) and `1e-6 rad/s`.
    fn default() -> Self {
        Self {
            u_max: Vector2::new(100.0, 100.0),
            denom_min: 1e-6,
        }
    }
}

impl Limits {
    /// Validated limits.
    ///
    /// # Errors
    /// [`ParamError`] for a non-positive or non-finite field.
    pub fn new(u1_max: f64, u2_max: f64, denom_min: f64) -> Result<Self, ParamError> {
        Ok(Self {
            u_max: Vector2::new(
                check_positive("u1_max", u1_max, "N*m")?,
                check_positive("u2_max", u2_max, "N*m")?,
            ),
            denom_min: check_positive("denom_min", denom_min, "rad/s")?,
        })
    }

    /// `d` if `denom_min <= |d| <= f64::MAX`, else clamped into that range (sign of `d`, `+` at
    /// zero) with [`Status::DENOMINATOR_SATURATED`]. An overflowed (infinite) denominator would
    /// silently zero the torque and break the power constraint, so it is flagged too.
    #[inline]
    pub fn denominator(&self, d: f64, status: &mut Status) -> f64 {
        // The common case first, in two comparisons (NaN fails both, infinity the second); this
        // runs in every RK4 stage of the simulator.
        let a = abs(d);
        if a >= self.denom_min && a <= f64::MAX {
            return d;
        }
        if !d.is_finite() {
            *status |= Status::DENOMINATOR_SATURATED;
            return if d < 0.0 { -f64::MAX } else { f64::MAX };
        }
        if abs(d) >= self.denom_min {
            d
        } else {
            *status |= Status::DENOMINATOR_SATURATED;
            if d < 0.0 {
                -self.denom_min
            } else {
                self.denom_min
            }
        }
    }

    /// Clamps `u` to `u_max` and replaces a non-finite result by zero torque, with flags.
    #[inline]
    pub fn finish(&self, u: Vector2<f64>, mut status: Status) -> ControlOutput {
        // The common case first: both finite and within the limits (NaN fails every comparison,
        // the sum rules out infinity even for infinite limits).
        let (a0, a1) = (abs(u[0]), abs(u[1]));
        if a0 <= self.u_max[0] && a1 <= self.u_max[1] && a0 + a1 <= f64::MAX {
            return ControlOutput { u, status };
        }
        if !(u[0].is_finite() && u[1].is_finite()) {
            return ControlOutput::zero(status | Status::NON_FINITE_OUTPUT);
        }
        let mut out = u;
        for i in 0..2 {
            if abs(out[i]) > self.u_max[i] {
                out[i] = if out[i] > 0.0 {
                    self.u_max[i]
                } else {
                    -self.u_max[i]
                };
                status |= Status::TORQUE_LIMITED;
            }
        }
        ControlOutput { u: out, status }
    }
}

/// The most switching surfaces one controller exposes at a time.
pub const MAX_SURFACES: usize = 2;

/// Values of a controller's switching surfaces; `None` for a surface that is not armed.
/// A surface fires when its value crosses zero **rising** (from `< 0` to `>= 0`).
pub type Surfaces = [Option<f64>; MAX_SURFACES];

/// A feedback law `u = k(t, x)` with discrete state changed only at events.
///
/// Real-time safety: every method of every implementation in this crate is allocation-free,
/// panic-free and bounded in time.
pub trait Controller {
    /// Called at the start of a run and just after every heel strike with the post-impact
    /// (relabelled) state: resets the virtual time `s = t - t_step` and the mode.
    fn begin_step(&mut self, model: &CompassModel, t: f64, x: &CompassState);

    /// The inputs at `(t, x)`. Pure: does not change the controller.
    fn compute(&self, model: &CompassModel, t: f64, x: &CompassState) -> ControlOutput;

    /// Values of the armed switching surfaces at `(t, x)`; default none.
    fn switching_surfaces(&self, _model: &CompassModel, _t: f64, _x: &CompassState) -> Surfaces {
        [None; MAX_SURFACES]
    }

    /// Called when surface `which` fires, at the crossing `(t, x)`.
    fn on_switch(&mut self, _model: &CompassModel, _t: f64, _x: &CompassState, _which: usize) {}

    /// A small number naming the controller's current discrete mode, for logs (`0` when it has
    /// a single mode). [`EccZmp`]: 0 = `u⁻`, 1 = `u⁺`, 2 = hip.
    fn mode_index(&self) -> u8 {
        0
    }

    /// For sampled-data loops: fires every armed surface whose value is already `>= 0`, in index
    /// order, until none is (at most `MAX_SURFACES + 1` rounds). Returns how many fired.
    fn poll_switches(&mut self, model: &CompassModel, t: f64, x: &CompassState) -> usize {
        let mut fired = 0;
        for _ in 0..=MAX_SURFACES {
            let s = self.switching_surfaces(model, t, x);
            match s.iter().position(|v| matches!(v, Some(v) if *v >= 0.0)) {
                Some(i) => {
                    self.on_switch(model, t, x, i);
                    fired += 1;
                }
                None => break,
            }
        }
        fired
    }
}

/// The constant-torque-ratio solution `u1 = mu u2` of `dthetaᵀ S u = power` — for ECC the output
/// `H(tau)` of Eq. 12 held at zero — (Eqs. 27, 28, 34):
/// `S u = power / ((mu + 1) dtheta1 - dtheta2) [mu + 1, -1]`, i.e. `u2 = power / D`, `u1 = mu u2`.
#[inline]
pub fn torque_ratio_solution(power: f64, mu: f64, dtheta: &Vector2<f64>, limits: &Limits) -> ControlOutput {
    let mut status = Status::OK;
    let d = limits.denominator((mu + 1.0) * dtheta[0] - dtheta[1], &mut status);
    let u2 = power / d;
    limits.finish(Vector2::new(mu * u2, u2), status)
}

/// Shared guard for every `compute`: zero torque for a non-finite state.
#[inline]
pub(crate) fn check_state(x: &CompassState, t: f64) -> Result<(), ControlOutput> {
    if x.is_finite() && t.is_finite() {
        Ok(())
    } else {
        Err(ControlOutput::zero(Status::NON_FINITE_STATE))
    }
}

/// Any controller of this crate, chosen at run time (scenario files, Python, the hardware
/// binary). Dispatch is a `match`; no allocation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AnyController {
    /// [`Passive`].
    Passive(Passive),
    /// [`VirtualGravity`].
    VirtualGravity(VirtualGravity),
    /// [`EccRatio`].
    EccRatio(EccRatio),
    /// [`EnergyTracking`].
    EnergyTracking(EnergyTracking),
    /// [`EnergyFeedback`].
    EnergyFeedback(EnergyFeedback),
    /// [`EccZmp`].
    EccZmp(EccZmp),
}

macro_rules! dispatch {
    ($self:expr, $c:ident => $e:expr) => {
        match $self {
            AnyController::Passive($c) => $e,
            AnyController::VirtualGravity($c) => $e,
            AnyController::EccRatio($c) => $e,
            AnyController::EnergyTracking($c) => $e,
            AnyController::EnergyFeedback($c) => $e,
            AnyController::EccZmp($c) => $e,
        }
    };
}

impl AnyController {
    /// The law's name as used in scenario files: `passive`, `virtual_gravity`, `ecc_ratio`,
    /// `energy_tracking`, `energy_feedback`, `ecc_zmp`.
    pub fn name(&self) -> &'static str {
        match self {
            AnyController::Passive(_) => "passive",
            AnyController::VirtualGravity(_) => "virtual_gravity",
            AnyController::EccRatio(_) => "ecc_ratio",
            AnyController::EnergyTracking(_) => "energy_tracking",
            AnyController::EnergyFeedback(_) => "energy_feedback",
            AnyController::EccZmp(_) => "ecc_zmp",
        }
    }
}

impl AnyController {
    /// The controller's output limits (the defaults for [`Passive`]).
    pub fn limits(&self) -> Limits {
        match self {
            AnyController::Passive(_) => Limits::default(),
            AnyController::VirtualGravity(c) => c.limits(),
            AnyController::EccRatio(c) => c.limits(),
            AnyController::EnergyTracking(c) => c.limits(),
            AnyController::EnergyFeedback(c) => c.limits(),
            AnyController::EccZmp(c) => c.limits(),
        }
    }
}

impl Controller for AnyController {
    fn begin_step(&mut self, model: &CompassModel, t: f64, x: &CompassState) {
        dispatch!(self, c => c.begin_step(model, t, x))
    }
    // Inlined into the caller so that the simulator's stage evaluation sees through the dispatch
    // into the law: an out-of-line call here costs more than EccRatio's law itself (the caller
    // spills its live floating-point registers around it).
    #[inline(always)]
    fn compute(&self, model: &CompassModel, t: f64, x: &CompassState) -> ControlOutput {
        dispatch!(self, c => c.compute(model, t, x))
    }
    #[inline]
    fn switching_surfaces(&self, model: &CompassModel, t: f64, x: &CompassState) -> Surfaces {
        dispatch!(self, c => c.switching_surfaces(model, t, x))
    }
    fn on_switch(&mut self, model: &CompassModel, t: f64, x: &CompassState, which: usize) {
        dispatch!(self, c => c.on_switch(model, t, x, which))
    }
    #[inline]
    fn mode_index(&self) -> u8 {
        dispatch!(self, c => c.mode_index())
    }
}
