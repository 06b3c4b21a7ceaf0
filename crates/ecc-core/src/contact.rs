//! Ground reaction at the stance foot, the zero moment point (Eqs. 14–15), and contact queries.
//!
//! The foot is massless and flat, so the ground's force on the walker equals the rate of change of
//! the walker's linear momentum plus its weight: `R = Σ m_i a_i + (m_h + 2m) g ŷ`. It is resolved
//! along the walking surface (tangential `R_t`, toward +x down the slope) and normal to it (`R_n`).

use crate::model::compass::CompassModel;
use crate::state::CompassState;
use nalgebra::Vector2;

/// Ground reaction on the stance foot, N.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundReaction {
    /// World frame `(x, y)`.
    pub world: Vector2<f64>,
    /// Along the surface, positive toward +x (`R_t`).
    pub r_t: f64,
    /// Normal to the surface, positive pushing up (`R_n`, Eq. 14's denominator).
    pub r_n: f64,
}

impl GroundReaction {
    /// Unilateral contact holds: the ground pushes (`R_n > 0`). When false the stance foot lifts.
    pub fn is_unilateral(&self) -> bool {
        self.r_n > 0.0
    }

    /// The reaction lies in the friction cone `|R_t| <= mu_f R_n` (Coulomb, coefficient `mu_f`).
    pub fn in_friction_cone(&self, mu_f: f64) -> bool {
        self.r_n > 0.0 && crate::math::abs(self.r_t) <= mu_f * self.r_n
    }

    /// The friction coefficient this contact needs, `|R_t| / R_n` (`inf` when `R_n <= 0`).
    pub fn required_friction(&self) -> f64 {
        if self.r_n > 0.0 {
            crate::math::abs(self.r_t) / self.r_n
        } else {
            f64::INFINITY
        }
    }
}

/// Everything about the stance contact at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// Accelerations the inputs produce, rad/s².
    pub ddtheta: Vector2<f64>,
    /// The ground reaction.
    pub reaction: GroundReaction,
    /// ZMP along the surface from the ankle (m, `> 0` ahead), Eq. 14; `None` when `R_n <= 0`.
    pub zmp: Option<f64>,
}

/// Ground reaction for a known `ddtheta`.
pub fn ground_reaction(model: &CompassModel, x: &CompassState, ddtheta: &Vector2<f64>) -> GroundReaction {
    let acc = model.accelerations(x, ddtheta);
    let world = acc.com * model.total_mass() + Vector2::new(0.0, model.total_mass() * model.params().g);
    let (s, c) = crate::math::sin_cos(model.params().phi);
    // Surface tangent (cos phi, -sin phi) points down the slope toward +x; normal (sin phi, cos phi).
    GroundReaction {
        world,
        r_t: world[0] * c - world[1] * s,
        r_n: world[0] * s + world[1] * c,
    }
}

/// ZMP of Eq. 14: `-u1 / R_n` (m from the ankle, along the surface). `None` when `R_n <= 0`.
pub fn zmp(u1: f64, r_n: f64) -> Option<f64> {
    zmp_with_reaction_moment(u1, 0.0, r_n)
}

/// ZMP of Eq. 15 with the equivalent torque `u_rm` of the floor's reaction moment:
/// `-(u1 + u_rm) / R_n` (the printed denominator `R_rm` is `R_n`). `None` when `R_n <= 0`.
pub fn zmp_with_reaction_moment(u1: f64, u_rm: f64, r_n: f64) -> Option<f64> {
    if r_n > 0.0 && (u1 + u_rm).is_finite() {
        Some(-(u1 + u_rm) / r_n)
    } else {
        None
    }
}

/// Forward dynamics, ground reaction and ZMP under inputs `u` in one call.
pub fn contact(model: &CompassModel, x: &CompassState, u: &Vector2<f64>) -> Contact {
    let ddtheta = model.forward_dynamics(x, u);
    let reaction = ground_reaction(model, x, &ddtheta);
    Contact {
        ddtheta,
        reaction,
        zmp: zmp(u[0], reaction.r_n),
    }
}

/// A sole the stance ankle's torque must respect: the foot stays flat only while the ZMP lies on
/// the sole (Eq. 14, `-heel <= -u_st / R_n <= toe`, and `R_n > 0`). The bound keeps `margin`
/// inside each edge and counts only `normal_force_scale` of the modelled `R_n`, so that a machine
/// lighter than its model (a smaller true `R_n`) still keeps the ZMP inside.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SoleBound {
    /// Sole behind the ankle, m (`> 0`).
    pub heel: f64,
    /// Sole ahead of the ankle, m (`> 0`).
    pub toe: f64,
    /// Distance kept from each edge, m (`>= 0`, at most `heel` and `toe`).
    pub margin: f64,
    /// Fraction of the modelled `R_n` the bound counts on, in `(0, 1]`.
    pub normal_force_scale: f64,
}

impl SoleBound {
    /// A checked sole bound.
    ///
    /// # Errors
    /// [`crate::error::ParamError`] naming the field out of range.
    pub fn new(
        heel: f64,
        toe: f64,
        margin: f64,
        normal_force_scale: f64,
    ) -> Result<Self, crate::error::ParamError> {
        use crate::error::{check_non_negative, check_positive, check_range};
        check_positive("heel", heel, "m")?;
        check_positive("toe", toe, "m")?;
        check_non_negative("margin", margin, "m")?;
        // The margin cannot be more than the sole at either edge.
        check_range("margin", margin, 0.0, heel.min(toe), "m")?;
        check_range("normal_force_scale", normal_force_scale, 1e-3, 1.0, "")?;
        Ok(Self {
            heel,
            toe,
            margin,
            normal_force_scale,
        })
    }
}

/// The stance ankle torques the sole can carry at state `x`: the interval `[lo, hi]` of `u_st`
/// for which the ZMP of Eq. 14 stays at least `margin` inside the sole, with the other inputs
/// fixed. `u_rest` are the compass inputs of every other torque (hip, swing ankle): the machine's
/// inputs are `u_rest + (u_st, 0)`, as the stance ankle's torque enters `u1` alone (Eq. 3).
///
/// `R_n` is affine in the inputs (Eqs. 1 and 14), `R_n(u_st) = r0 + r1 u_st`, so the two
/// conditions `-(toe - margin) s R_n <= u_st <= (heel - margin) s R_n` (`s` the normal force
/// scale) solve exactly:
///
/// `hi = s e_h r0 / (1 - s e_h r1)`, `lo = -s e_t r0 / (1 + s e_t r1)`, `e_h = heel - margin`,
/// `e_t = toe - margin`.
///
/// Returns `None` when the sole can carry no torque at all (`r0 <= 0`: the ground would not push
/// even at `u_st = 0`), when a denominator is not positive (an inertia no biped has), or when
/// anything is not finite.
pub fn ankle_torque_bounds(
    model: &CompassModel,
    x: &CompassState,
    u_rest: &Vector2<f64>,
    sole: &SoleBound,
) -> Option<[f64; 2]> {
    // Both evaluations share one trig of the angles (the loop calls this every tick).
    let tr = model.trig(&x.theta);
    let r_n = |u: &Vector2<f64>| {
        let dd = model.forward_dynamics_with(&tr, x, u);
        model.ground_reaction_with(&tr, x, &dd).r_n
    };
    let r0 = r_n(u_rest);
    // The slope of R_n in u_st, from a second evaluation one unit of torque on: exact for an
    // affine function up to rounding, and it needs no copy of the dynamics.
    let r1 = r_n(&(u_rest + Vector2::new(1.0, 0.0))) - r0;
    let s = sole.normal_force_scale;
    let (e_h, e_t) = (sole.heel - sole.margin, sole.toe - sole.margin);
    let (d_hi, d_lo) = (1.0 - s * e_h * r1, 1.0 + s * e_t * r1);
    let hi = s * e_h * r0 / d_hi;
    let lo = -s * e_t * r0 / d_lo;
    (r0 > 0.0 && d_hi > 0.0 && d_lo > 0.0 && hi.is_finite() && lo.is_finite()).then_some([lo, hi])
}
