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

pub use ecc_ratio::{EccRatio, EccRatioGains};
pub use ecc_zmp::{AnkleRule, EccZmp, EccZmpGains, EccZmpMode};
pub use energy_feedback::{EnergyFeedback, EnergyFeedbackGains};
pub use etc::{EnergyTracking, EnergyTrackingGains};
pub use follow::{FollowOutput, ModelFollowing};
pub use passive::Passive;
pub use pid::{Pid, PidGains, VelocityFilter};
pub use virtual_gravity::{VirtualGravity, VirtualGravityGains};

use crate::error::ParamError;
use crate::gains::{unknown, Bounds, GainError, GainSpec, GainTable};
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
    /// The limits' table, in the order of [`Self::new`]'s arguments: settings every controller
    /// but [`Passive`] shares, named as in scenario files.
    pub const SPECS: [GainSpec; 3] = [
        GainSpec {
            name: "u1_max",
            unit: "N*m",
            bounds: Bounds::Positive,
            doc: "largest |u1| (ankle), the output is clamped beyond",
        },
        GainSpec {
            name: "u2_max",
            unit: "N*m",
            bounds: Bounds::Positive,
            doc: "largest |u2| (hip), the output is clamped beyond",
        },
        GainSpec {
            name: "denom_min",
            unit: "rad/s",
            bounds: Bounds::Positive,
            doc: "smallest magnitude a denominator of a law may take",
        },
    ];

    /// Validated limits.
    ///
    /// # Errors
    /// [`ParamError`] for a non-positive or non-finite field.
    pub fn new(u1_max: f64, u2_max: f64, denom_min: f64) -> Result<Self, ParamError> {
        let [a, b, d] = &Self::SPECS;
        Ok(Self {
            u_max: Vector2::new(a.check(u1_max)?, b.check(u2_max)?),
            denom_min: d.check(denom_min)?,
        })
    }

    /// A limit by its [`Self::SPECS`] name.
    pub fn get(&self, name: &str) -> Option<f64> {
        let [a, b, d] = &Self::SPECS;
        match name {
            n if n == a.name => Some(self.u_max[0]),
            n if n == b.name => Some(self.u_max[1]),
            n if n == d.name => Some(self.denom_min),
            _ => None,
        }
    }

    /// Sets a limit by its [`Self::SPECS`] name, its bound checked.
    ///
    /// # Errors
    /// [`GainError::Unknown`] (law `limits`) or [`GainError::Invalid`].
    pub fn set<'a>(&mut self, name: &'a str, value: f64) -> Result<(), GainError<'a>> {
        let [a, b, d] = &Self::SPECS;
        match name {
            n if n == a.name => self.u_max[0] = a.check(value)?,
            n if n == b.name => self.u_max[1] = b.check(value)?,
            n if n == d.name => self.denom_min = d.check(value)?,
            _ => return Err(unknown("limits", &Self::SPECS, name)),
        }
        Ok(())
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

    /// Whether the law's inputs `u` are zero in every state (the passive walker), so that a batch
    /// of walkers can skip asking for them where only `u` is needed (the simulator's RK4 stages).
    /// Default `false`; `true` only where `compute(..).u` is zero whatever the state.
    fn input_is_zero(&self) -> bool {
        false
    }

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
    /// Every law's name as used in scenario files, in the order of the variants.
    pub const LAWS: [&'static str; 6] = [
        "passive",
        "virtual_gravity",
        "ecc_ratio",
        "energy_tracking",
        "energy_feedback",
        "ecc_zmp",
    ];

    /// The law's name as used in scenario files: `passive`, `virtual_gravity`, `ecc_ratio`,
    /// `energy_tracking`, `energy_feedback`, `ecc_zmp`.
    pub fn name(&self) -> &'static str {
        dispatch!(self, c => c.law())
    }

    /// The full gain table of a law by name (for `ecc_zmp` with `t_switch`, which only its
    /// virtual-time rule uses); `None` for an unknown law.
    pub fn law_gains(law: &str) -> Option<&'static [GainSpec]> {
        Some(match law {
            "passive" => &[],
            "virtual_gravity" => &VirtualGravity::GAINS,
            "ecc_ratio" => &EccRatio::GAINS,
            "energy_tracking" => &EnergyTracking::GAINS,
            "energy_feedback" => &EnergyFeedback::GAINS,
            "ecc_zmp" => &EccZmp::GAINS,
            _ => return None,
        })
    }

    /// The law `law` built from its gains by name: `gain(spec)` gives the value of each gain of
    /// the law's table (`None`: not given), `ankle_rule` the rule of `ecc_zmp` (`None`: `power`),
    /// and `limits` the output limits (ignored by `passive`). Every gain the law needs must be
    /// given; which ones are is the table's business, not the caller's.
    ///
    /// # Errors
    /// [`GainError::UnknownLaw`], [`GainError::UnknownRule`], [`GainError::Missing`] (the first
    /// gain of the table not given, before any value is checked), [`GainError::Invalid`].
    pub fn from_gains<'a>(
        law: &'a str,
        ankle_rule: Option<&'a str>,
        mut gain: impl FnMut(&'static GainSpec) -> Option<f64>,
        limits: Limits,
    ) -> Result<AnyController, GainError<'a>> {
        // The law's own `'static` name, for the errors.
        let (Some(&law), Some(table)) = (Self::LAWS.iter().find(|l| **l == law), Self::law_gains(law)) else {
            return Err(GainError::UnknownLaw(law));
        };
        let rule_name = ankle_rule.unwrap_or(AnkleRule::NAMES[0]);
        if law == "ecc_zmp" && !AnkleRule::NAMES.contains(&rule_name) {
            return Err(GainError::UnknownRule(rule_name));
        }
        // `t_switch`, the table's last entry, belongs to the virtual-time rule only.
        let needed = match law {
            "ecc_zmp" if rule_name == AnkleRule::NAMES[0] => &table[..table.len() - 1],
            _ => table,
        };
        let mut v = [0.0; EccZmp::GAINS.len()];
        for (slot, spec) in v.iter_mut().zip(needed) {
            *slot = gain(spec).ok_or(GainError::Missing { law, name: spec.name })?;
        }
        // The constructors take the gains in table order (each `GAINS` says so).
        Ok(match law {
            "passive" => AnyController::Passive(Passive),
            "virtual_gravity" => {
                AnyController::VirtualGravity(VirtualGravity::new(v[0])?.with_limits(limits))
            }
            "ecc_ratio" => AnyController::EccRatio(EccRatio::new(v[0], v[1])?.with_limits(limits)),
            "energy_tracking" => {
                AnyController::EnergyTracking(EnergyTracking::new(v[0], v[1], v[2])?.with_limits(limits))
            }
            "energy_feedback" => AnyController::EnergyFeedback(
                EnergyFeedback::new(v[0], v[1], v[2], v[3])?.with_limits(limits),
            ),
            _ => {
                let rule = if needed.len() == table.len() {
                    AnkleRule::VirtualTime { t_switch: v[4] }
                } else {
                    AnkleRule::Power
                };
                AnyController::EccZmp(EccZmp::new(v[0], v[1], v[2], v[3], rule)?.with_limits(limits))
            }
        })
    }
}

impl GainTable for Passive {
    fn law(&self) -> &'static str {
        "passive"
    }
    fn gain_specs(&self) -> &'static [GainSpec] {
        &[]
    }
    fn get(&self, _: &str) -> Option<f64> {
        None
    }
    fn set<'a>(&mut self, name: &'a str, _: f64) -> Result<(), GainError<'a>> {
        Err(unknown(self.law(), &[], name))
    }
}

impl GainTable for AnyController {
    fn law(&self) -> &'static str {
        dispatch!(self, c => c.law())
    }
    fn gain_specs(&self) -> &'static [GainSpec] {
        dispatch!(self, c => c.gain_specs())
    }
    fn get(&self, name: &str) -> Option<f64> {
        dispatch!(self, c => GainTable::get(c, name))
    }
    fn set<'a>(&mut self, name: &'a str, value: f64) -> Result<(), GainError<'a>> {
        dispatch!(self, c => GainTable::set(c, name, value))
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
    fn input_is_zero(&self) -> bool {
        dispatch!(self, c => c.input_is_zero())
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
