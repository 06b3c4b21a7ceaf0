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
