//! The compass-like biped (Fig. 1 right; Eqs. 1–3, 7–9).
//!
//! Inputs: `u = [u1 (ankle, ground → stance leg), u2 (hip)]`, generalized torque `tau = S u`.
//! Continuous state: [`CompassState`]. Outputs: the energies, kinematics and momenta below.
//! Assumptions: planar, point masses, massless flat stance foot that neither slips nor lifts
//! (check with [`crate::contact`]), gravity along the true vertical; on a slope only the
//! heel-strike surface moves (`theta1 + theta2 = 2 phi`), so Eq. 1 is the same on any slope.

use crate::contact::GroundReaction;
use crate::error::ParamError;
use crate::math::{cos, sin, sin_cos, sin_cos_near, tan, Real};
use crate::params::CompassParams;
use crate::state::CompassState;
use nalgebra::{Matrix2, Vector2};

/// The input matrix `S` of Eq. 3: `tau = S u`.
pub const S: Matrix2<f64> = Matrix2::new(1.0, 1.0, 0.0, -1.0);

/// A validated compass model with its derived constants. Cheap to copy; share it freely.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CompassModel {
    p: CompassParams,
    /// `K = m_h l + m a + m l` (kg·m): the coefficient of `cos(theta1)` in the potential.
    k: f64,
    /// `M11 = m_h l² + m a² + m l²` (kg·m²).
    m11: f64,
    /// `m b l` (kg·m²).
    mbl: f64,
    /// `M22 = m b²` (kg·m²).
    m22: f64,
    /// `m b` (kg·m).
    mb: f64,
    /// `sin(phi)`, `cos(phi)` of the slope, for the surface-frame quantities of the fused
    /// evaluations ([`Self::ground_reaction_with`], [`Self::hip_height_with`]).
    sin_phi: f64,
    cos_phi: f64,
    /// How far the next foothold lies below the stance foot's surface, measured vertically, m
    /// (`0`: the surface itself; `< 0`: a step up). Rough ground of step heights sets it anew
    /// for every step ([`Self::with_ground_drop`]).
    drop: f64,
}

/// Positions (m) of the compass biped's points, stance foot at the origin, `y` up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CompassKinematics {
    /// Hip.
    pub hip: Vector2<f64>,
    /// Stance-leg mass.
    pub stance_mass: Vector2<f64>,
    /// Swing-leg mass.
    pub swing_mass: Vector2<f64>,
    /// Swing foot.
    pub swing_foot: Vector2<f64>,
    /// Centre of mass.
    pub com: Vector2<f64>,
}

/// Sines and cosines of one configuration `theta`, computed once and shared by every term of one
/// evaluation: `M`, `C` and `g` of Eq. 2, the kinematics and the ground reaction. Two `sincos`
/// calls replace the four transcendental calls of [`CompassModel::forward_dynamics`] plus the six
/// of [`crate::contact::ground_reaction`]; the angle-difference terms come from the identities
/// `sin(theta1 - theta2) = s1 c2 - c1 s2` and `cos(theta1 - theta2) = c1 c2 + s1 s2`, which are as
/// accurate (absolute error a few 1e-16) as forming `theta1 - theta2` itself. Only `libm` and plain
/// arithmetic, so host and Cortex-M results stay bit-identical.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CompassTrig {
    /// `sin(theta1)`.
    pub s1: f64,
    /// `cos(theta1)`.
    pub c1: f64,
    /// `sin(theta2)`.
    pub s2: f64,
    /// `cos(theta2)`.
    pub c2: f64,
    /// `sin(theta1 - theta2)`.
    pub s12: f64,
    /// `cos(theta1 - theta2)`.
    pub c12: f64,
}

impl CompassTrig {
    /// The trig of `theta`: two `libm::sincos`.
    #[inline]
    pub fn new(theta: &Vector2<f64>) -> Self {
        let (s1, c1) = sin_cos(theta[0]);
        let (s2, c2) = sin_cos(theta[1]);
        Self::from_legs(s1, c1, s2, c2)
    }

    /// The trig of `theta` from `self`, the trig of a nearby `theta0`, by the angle-addition
    /// formulas ([`crate::math::sin_cos_near`]: within about an ulp of [`Self::new`], at a fraction
    /// of its cost), or `None` when an angle moved by more than [`crate::math::NEAR_MAX`]. Take
    /// `self` from [`Self::new`] (not from an earlier `try_near`) and the error cannot accumulate.
    #[inline]
    pub fn try_near(&self, theta0: &Vector2<f64>, theta: &Vector2<f64>) -> Option<Self> {
        let (s1, c1) = sin_cos_near(self.s1, self.c1, theta[0] - theta0[0])?;
        let (s2, c2) = sin_cos_near(self.s2, self.c2, theta[1] - theta0[1])?;
        Some(Self::from_legs(s1, c1, s2, c2))
    }

    /// [`Self::try_near`], or [`Self::new`] when `theta` is too far from `theta0`.
    #[inline]
    pub fn near(&self, theta0: &Vector2<f64>, theta: &Vector2<f64>) -> Self {
        self.try_near(theta0, theta).unwrap_or_else(|| Self::new(theta))
    }

    /// The trig from the legs' sines and cosines ([`difference_trig`] for the rest).
    #[inline(always)]
    pub fn from_legs(s1: f64, c1: f64, s2: f64, c2: f64) -> Self {
        let (s12, c12) = difference_trig(s1, c1, s2, c2);
        Self {
            s1,
            c1,
            s2,
            c2,
            s12,
            c12,
        }
    }
}

/// `(sin(theta1 - theta2), cos(theta1 - theta2))` from the legs' sines and cosines, for any
/// [`Real`] (the scalar [`CompassTrig`] and the batch path's lanes share this code).
#[inline(always)]
pub fn difference_trig<T: Real>(s1: T, c1: T, s2: T, c2: T) -> (T, T) {
    (s1 * c2 - c1 * s2, c1 * c2 + s1 * s2)
}

/// The constants of Eq. 1 for the closed-form solve ([`accelerations`]): the model's derived
/// constants, one walker's (`f64`) or one per lane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Eq1Coeffs<T> {
    /// `M11 = m_h l² + m a² + m l²`.
    pub m11: T,
    /// `M22 = m b²`.
    pub m22: T,
    /// `m b l`.
    pub mbl: T,
    /// `K = m_h l + m a + m l`.
    pub k: T,
    /// `m b`.
    pub mb: T,
    /// Gravity, m/s².
    pub g: T,
}

/// The constants of the ground reaction ([`reaction`]), one walker's or one per lane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReactionCoeffs<T> {
    /// `K = m_h l + m a + m l`.
    pub k: T,
    /// `m b`.
    pub mb: T,
    /// `(m_h + 2 m) g`, N.
    pub weight: T,
    /// `sin(phi)` of the surface.
    pub sin_phi: T,
    /// `cos(phi)` of the surface.
    pub cos_phi: T,
}

/// The ground reaction `R = Σ m_i a_i + (m_h + 2m) g ŷ` ([`CompassModel::ground_reaction_with`])
/// for any [`Real`]: `(R_x, R_y, R_t, R_n)` from the legs' trig, rates and accelerations.
#[inline(always)]
pub fn reaction<T: Real>(
    c: &ReactionCoeffs<T>,
    (s1, c1, s2, c2): (T, T, T, T),
    (w1, w2): (T, T),
    (dd1, dd2): (T, T),
) -> (T, T, T, T) {
    // `a_i = n(theta_i) ddtheta_i - e(theta_i) dtheta_i²`, the acceleration of leg i's unit vector.
    let (q1, q2) = (w1 * w1, w2 * w2);
    let (a1x, a1y) = (c1 * dd1 - s1 * q1, -s1 * dd1 - c1 * q1);
    let (a2x, a2y) = (c2 * dd2 - s2 * q2, -s2 * dd2 - c2 * q2);
    // `K a1 - m b a2 + (0, weight)`, the x component plus an exact 0 as the vector sum has it.
    let wx = a1x * c.k - a2x * c.mb + T::splat(0.0);
    let wy = a1y * c.k - a2y * c.mb + c.weight;
    // Surface tangent (cos phi, -sin phi), normal (sin phi, cos phi), as in `ground_reaction`.
    let (s, co) = (c.sin_phi, c.cos_phi);
    (wx, wy, wx * co - wy * s, wx * s + wy * co)
}

/// Eq. 1, `ddtheta = M⁻¹ (S u - C dtheta - g)`, with `M`, `C dtheta` and `g` of Eq. 2 written out
/// from the trig of the configuration, for any [`Real`]: [`CompassModel::forward_dynamics_with`]
/// for one walker, the batch path for several in lanes, the same operations in the same order.
#[inline(always)]
pub fn accelerations<T: Real>(
    c: &Eq1Coeffs<T>,
    (s1, s2, s12, c12): (T, T, T, T),
    (w1, w2): (T, T),
    (u1, u2): (T, T),
) -> (T, T) {
    // Eq. 2: M12 = M21 = -m b l cos(theta1 - theta2); C dtheta = m b l sin(theta1 - theta2)
    // [-dtheta2², dtheta1²]; g(theta) = [-K g sin(theta1), m b g sin(theta2)].
    let m12 = -c.mbl * c12;
    let s = c.mbl * s12;
    let bias1 = -s * w2 * w2 + -c.k * c.g * s1;
    let bias2 = s * w1 * w1 + c.mb * c.g * s2;
    // Eq. 1 with S u = [u1 + u2, -u2] (Eq. 3). `1 / det M` depends on the angles only, so it
    // is ready before the inputs are: the divide is off the stage's critical path.
    let r1 = (u1 + u2) - bias1;
    let r2 = -u2 - bias2;
    let inv_det = T::splat(1.0) / (c.m11 * c.m22 - m12 * m12);
    (
        (c.m22 * r1 - m12 * r2) * inv_det,
        (c.m11 * r2 - m12 * r1) * inv_det,
    )
}

/// One fused evaluation of Eq. 1 ([`CompassModel::dynamics`]): the trig it used and the
/// accelerations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dynamics {
    /// The shared trig of the configuration.
    pub trig: CompassTrig,
    /// `ddtheta`, rad/s².
    pub ddtheta: Vector2<f64>,
}

/// Unit vector foot → hip of a leg at angle `q`: `e(q) = (sin q, cos q)`.
#[inline(always)]
fn e(q: f64) -> Vector2<f64> {
    let (s, c) = sin_cos(q);
    Vector2::new(s, c)
}
/// `de/dq = (cos q, -sin q)`.
#[inline(always)]
fn n(q: f64) -> Vector2<f64> {
    let (s, c) = sin_cos(q);
    Vector2::new(c, -s)
}

impl CompassModel {
    /// Validates the parameters and precomputes the model's constants.
    ///
    /// # Errors
    /// [`ParamError`] naming the first invalid field.
    pub fn new(p: CompassParams) -> Result<Self, ParamError> {
        p.validate()?;
        Ok(Self::new_unchecked(p))
    }

    fn new_unchecked(p: CompassParams) -> Self {
        let CompassParams { m_h, m, a, b, l, .. } = p;
        let (sin_phi, cos_phi) = sin_cos(p.phi);
        Self {
            p,
            k: m_h * l + m * a + m * l,
            m11: m_h * l * l + m * a * a + m * l * l,
            mbl: m * b * l,
            m22: m * b * b,
            mb: m * b,
            sin_phi,
            cos_phi,
            drop: 0.0,
        }
    }

    /// The same walker with the next foothold `drop` m below the stance foot's surface
    /// (vertically; negative: a step up): the ground the swing foot strikes is the line of
    /// slope `phi` through `(0, -drop)`. Only the heel-strike guard changes; the dynamics, the
    /// impact map (angles from the vertical) and every other guard stay those of the stance
    /// foot's surface.
    ///
    /// # Errors
    /// [`ParamError`] for a drop that is not finite or larger than half the leg in size.
    pub fn with_ground_drop(self, drop: f64) -> Result<Self, ParamError> {
        let half = 0.5 * self.p.l;
        let drop = crate::error::check_range("drop", drop, -half, half, "m")?;
        Ok(Self { drop, ..self })
    }

    /// The next foothold's drop below the stance foot's surface, m ([`Self::with_ground_drop`]).
    pub fn ground_drop(&self) -> f64 {
        self.drop
    }

    /// The parameters.
    pub fn params(&self) -> &CompassParams {
        &self.p
    }

    /// `K = m_h l + m a + m l`, kg·m.
    pub fn k(&self) -> f64 {
        self.k
    }

    /// Total mass `m_h + 2 m`, kg.
    pub fn total_mass(&self) -> f64 {
        self.p.m_h + 2.0 * self.p.m
    }

    /// The same machine with gravity `g` replaced (the virtual-gravity equivalence uses
    /// `g cos(phi)`). The new gravity must be positive and finite.
    ///
    /// # Errors
    /// [`ParamError`] for `g`.
    pub fn with_gravity(&self, g: f64) -> Result<Self, ParamError> {
        let mut p = self.p;
        p.g = g;
        Self::new(p)
    }

    /// Inertia matrix `M(theta)` (Eq. 2), kg·m². Symmetric positive definite.
    pub fn mass_matrix(&self, theta: &Vector2<f64>) -> Matrix2<f64> {
        let c12 = -self.mbl * cos(theta[0] - theta[1]);
        Matrix2::new(self.m11, c12, c12, self.m22)
    }

    /// Coriolis/centrifugal matrix `C(theta, dtheta)` (Eq. 2, corrected: `C21 = m b l sin(theta1 -
    /// theta2) dtheta1` — the printed text drops the `l`). Built from the Christoffel symbols, so
    /// `dM/dt - 2C` is skew-symmetric.
    pub fn coriolis(&self, theta: &Vector2<f64>, dtheta: &Vector2<f64>) -> Matrix2<f64> {
        let s = self.mbl * sin(theta[0] - theta[1]);
        Matrix2::new(0.0, -s * dtheta[1], s * dtheta[0], 0.0)
    }

    /// Gravity vector `g(theta) = dP/dtheta` (Eq. 2), N·m.
    pub fn gravity(&self, theta: &Vector2<f64>) -> Vector2<f64> {
        let g = self.p.g;
        Vector2::new(-self.k * g * sin(theta[0]), self.mb * g * sin(theta[1]))
    }

    /// Bias term `h = C(theta, dtheta) dtheta + g(theta)`, N·m.
    pub fn bias(&self, x: &CompassState) -> Vector2<f64> {
        self.coriolis(&x.theta, &x.dtheta) * x.dtheta + self.gravity(&x.theta)
    }

    /// Forward dynamics (Eq. 1): `ddtheta = M⁻¹ (S u - C dtheta - g)`, rad/s².
    /// `M` is inverted in closed form; its determinant is bounded below by
    /// `m b² (m_h l² + m a²) > 0`, so this never divides by zero for a valid model.
    pub fn forward_dynamics(&self, x: &CompassState, u: &Vector2<f64>) -> Vector2<f64> {
        let m = self.mass_matrix(&x.theta);
        let rhs = S * u - self.bias(x);
        let det = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)];
        Vector2::new(
            (m[(1, 1)] * rhs[0] - m[(0, 1)] * rhs[1]) / det,
            (m[(0, 0)] * rhs[1] - m[(1, 0)] * rhs[0]) / det,
        )
    }

    /// Inverse dynamics: the generalized torque `tau = M ddtheta + C dtheta + g` (Eq. 1).
    pub fn inverse_dynamics(&self, x: &CompassState, ddtheta: &Vector2<f64>) -> Vector2<f64> {
        self.mass_matrix(&x.theta) * ddtheta + self.bias(x)
    }

    /// Inputs `u` that produce the generalized torque `tau`: `u = S⁻¹ tau` (`u2 = -tau2`,
    /// `u1 = tau1 + tau2`). `S` is invertible: the compass biped is fully actuated (ankle + hip).
    pub fn inputs_for_torque(tau: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(tau[0] + tau[1], -tau[1])
    }

    /// Kinetic energy `½ dthetaᵀ M dtheta`, J.
    pub fn kinetic_energy(&self, x: &CompassState) -> f64 {
        0.5 * x.dtheta.dot(&(self.mass_matrix(&x.theta) * x.dtheta))
    }

    /// Potential energy with zero at the stance-foot height, `P = g (K cos theta1 - m b cos
    /// theta2)`, J (docs/conventions.md, "Energy"; Eq. 9's `P`).
    pub fn potential_energy(&self, theta: &Vector2<f64>) -> f64 {
        self.p.g * (self.k * cos(theta[0]) - self.mb * cos(theta[1]))
    }

    /// Total mechanical energy `E` (Eq. 9), J.
    pub fn energy(&self, x: &CompassState) -> f64 {
        self.kinetic_energy(x) + self.potential_energy(&x.theta)
    }

    /// Virtual potential energy of Eq. 8, J: the potential in slope-normal angles under the
    /// gravity `g cos(phi)`, with `phi` the model's slope.
    pub fn virtual_potential_energy(&self, theta: &Vector2<f64>) -> f64 {
        let phi = self.p.phi;
        self.p.g * cos(phi) * (self.k * cos(theta[0] - phi) - self.mb * cos(theta[1] - phi))
    }

    /// Virtual total energy `E_phi` of Eq. 7, J. On a slope it rises during a passive swing
    /// (CH1) and drops at each heel strike.
    pub fn virtual_energy(&self, x: &CompassState) -> f64 {
        self.kinetic_energy(x) + self.virtual_potential_energy(&x.theta)
    }

    /// Power input `dE/dt = dthetaᵀ S u = dtheta1 u1 + (dtheta1 - dtheta2) u2` (Eqs. 10, 13), W.
    pub fn power(&self, x: &CompassState, u: &Vector2<f64>) -> f64 {
        x.dtheta[0] * u[0] + (x.dtheta[0] - x.dtheta[1]) * u[1]
    }

    /// Equivalent torques of a horizontal gravity component `g_x` (m/s², `> 0` toward +x) acting on
    /// every mass: `u2 = g_x m b cos(theta2)`, `u1 = g_x (K cos(theta1) - m b cos(theta2))`
    /// (Fig. 2; the generalized force of `g_x` is `[g_x K cos theta1, -g_x m b cos theta2]`).
    pub fn horizontal_gravity_torques(&self, theta: &Vector2<f64>, g_x: f64) -> Vector2<f64> {
        let u2 = g_x * self.mb * cos(theta[1]);
        let u1 = g_x * self.k * cos(theta[0]) - u2;
        Vector2::new(u1, u2)
    }

    /// The virtual-gravity equivalent torques of a slope `phi` for a walker on level ground under
    /// this model's gravity `g`: the horizontal component `g tan(phi)`, which with `g` makes a
    /// field of `g / cos(phi)` tilted by `phi` — the slope walker exactly (Asano & Yamakita 2001).
    /// With `g` set to `g₀ cos(phi)` this is the `g₀ sin(phi)` form of docs/conventions.md.
    pub fn virtual_gravity_torques(&self, theta: &Vector2<f64>, phi: f64) -> Vector2<f64> {
        self.horizontal_gravity_torques(theta, self.p.g * tan(phi))
    }

    /// Every point is linear in the two legs' unit vectors (positions), or in their first or second
    /// time derivatives (velocities, accelerations): `hip = l w1`, `stance mass = a w1`,
    /// `swing mass = hip - b w2`, `swing foot = hip - l w2`.
    fn points(&self, w1: Vector2<f64>, w2: Vector2<f64>) -> CompassKinematics {
        let CompassParams { m_h, m, a, b, l, .. } = self.p;
        let hip = w1 * l;
        let stance_mass = w1 * a;
        let swing_mass = hip - w2 * b;
        let swing_foot = hip - w2 * l;
        let com = (hip * m_h + (stance_mass + swing_mass) * m) / (m_h + 2.0 * m);
        CompassKinematics {
            hip,
            stance_mass,
            swing_mass,
            swing_foot,
            com,
        }
    }

    /// Positions of every point, stance foot at the origin.
    pub fn kinematics(&self, theta: &Vector2<f64>) -> CompassKinematics {
        self.points(e(theta[0]), e(theta[1]))
    }

    /// Velocities of every point (same fields as [`kinematics`](Self::kinematics)), m/s.
    pub fn velocities(&self, x: &CompassState) -> CompassKinematics {
        self.points(n(x.theta[0]) * x.dtheta[0], n(x.theta[1]) * x.dtheta[1])
    }

    /// Accelerations of every point given `ddtheta` (same fields), m/s².
    pub fn accelerations(&self, x: &CompassState, ddtheta: &Vector2<f64>) -> CompassKinematics {
        // d²/dt² e(q) = n(q) ddq - e(q) dq².
        let acc = |q: f64, dq: f64, ddq: f64| n(q) * ddq - e(q) * (dq * dq);
        self.points(
            acc(x.theta[0], x.dtheta[0], ddtheta[0]),
            acc(x.theta[1], x.dtheta[1], ddtheta[1]),
        )
    }

    /// Linear momentum `Σ m_i v_i`, kg·m/s.
    pub fn linear_momentum(&self, x: &CompassState) -> Vector2<f64> {
        self.velocities(x).com * self.total_mass()
    }

    /// Angular momentum about the point `p` (stance-foot frame), kg·m²/s, counter-clockwise
    /// positive (`z = x × y`). Forward walking (`theta` increasing, clockwise) gives negative values.
    pub fn angular_momentum_about(&self, x: &CompassState, p: &Vector2<f64>) -> f64 {
        let CompassParams { m_h, m, .. } = self.p;
        let k = self.kinematics(&x.theta);
        let v = self.velocities(x);
        let cross = |r: Vector2<f64>, v: Vector2<f64>| (r - p).perp(&v);
        m_h * cross(k.hip, v.hip)
            + m * cross(k.stance_mass, v.stance_mass)
            + m * cross(k.swing_mass, v.swing_mass)
    }

    /// Signed height of the swing foot above the walking surface (m, `> 0` above). The surface
    /// passes through the stance foot with slope `phi` (downhill toward +x).
    pub fn swing_foot_clearance(&self, theta: &Vector2<f64>) -> f64 {
        let f = self.kinematics(theta).swing_foot;
        let (s, c) = sin_cos(self.p.phi);
        // Distance along the surface normal (sin phi, cos phi).
        f[0] * s + f[1] * c
    }

    /// The heel-strike guard `theta1 + theta2 - 2 phi` (rad): zero exactly when the swing foot is
    /// on the surface or the legs coincide. A heel strike is its zero crossing **rising** while the
    /// legs have crossed (`theta1 - theta2 > 0`); the same crossing before the legs cross is the
    /// mid-stance scuff and is not an impact (docs/conventions.md, "Heel strike"). See [`Self::is_heel_strike`].
    ///
    /// With a ground drop `d` ([`Self::with_ground_drop`]) the guard is the swing foot's depth
    /// below the next ground, `-(clearance + d cos phi)` (m): zero when the foot is on the line
    /// through `(0, -d)`. With the legs crossed it has the sign of the angle form at `d = 0`
    /// (`-clearance = 2 l sin((theta1 + theta2 - 2 phi) / 2) sin((theta1 - theta2) / 2)`), which
    /// stays the guard there, bit for bit.
    pub fn heel_strike_guard(&self, theta: &Vector2<f64>) -> f64 {
        if self.drop == 0.0 {
            theta[0] + theta[1] - 2.0 * self.p.phi
        } else {
            -(self.swing_foot_clearance(theta) + self.drop * self.cos_phi)
        }
    }

    /// Whether a state on the guard surface is a heel strike: legs crossed (`theta1 - theta2 > 0`)
    /// and the guard rising (the swing foot moving into the ground: `dtheta1 + dtheta2 > 0` when
    /// there is no drop).
    pub fn is_heel_strike(&self, x: &CompassState) -> bool {
        x.theta[0] - x.theta[1] > 0.0 && self.heel_strike_guard_rate(x) > 0.0
    }

    /// Derivative of the guard along the motion: `dtheta1 + dtheta2` without a drop, else
    /// `l (sin(theta1 - phi) dtheta1 - sin(theta2 - phi) dtheta2)` (the clearance is
    /// `l (cos(theta1 - phi) - cos(theta2 - phi))`).
    pub fn heel_strike_guard_rate(&self, x: &CompassState) -> f64 {
        if self.drop == 0.0 {
            x.dtheta[0] + x.dtheta[1]
        } else {
            let phi = self.p.phi;
            self.p.l * (sin(x.theta[0] - phi) * x.dtheta[0] - sin(x.theta[1] - phi) * x.dtheta[1])
        }
    }
}

/// Fused evaluations for the simulator's inner loop: the quantities above from one shared
/// [`CompassTrig`]. Each equals its separate counterpart to rounding (the trig identities, a
/// different order of a few operations); the separate functions stay the reference
/// (`ecc-sim/tests/perf_equivalence.rs` checks the two against each other to 1e-13).
impl CompassModel {
    /// The trig of `theta` ([`CompassTrig::new`]).
    #[inline]
    pub fn trig(&self, theta: &Vector2<f64>) -> CompassTrig {
        CompassTrig::new(theta)
    }

    /// Forward dynamics (Eq. 1) and its trig in one call: [`Self::forward_dynamics`] with two
    /// `sincos` instead of four transcendental calls.
    #[inline]
    pub fn dynamics(&self, x: &CompassState, u: &Vector2<f64>) -> Dynamics {
        let trig = CompassTrig::new(&x.theta);
        Dynamics {
            trig,
            ddtheta: self.forward_dynamics_with(&trig, x, u),
        }
    }

    /// [`Self::forward_dynamics`] (Eq. 1) from the trig of `x.theta`: the same closed-form 2×2
    /// solve with `M`, `C dtheta` and `g` of Eq. 2 written out, and one divide (`1 / det M`)
    /// instead of two.
    #[inline]
    pub fn forward_dynamics_with(
        &self,
        tr: &CompassTrig,
        x: &CompassState,
        u: &Vector2<f64>,
    ) -> Vector2<f64> {
        let (a1, a2) = accelerations(
            &self.eq1_coeffs(),
            (tr.s1, tr.s2, tr.s12, tr.c12),
            (x.dtheta[0], x.dtheta[1]),
            (u[0], u[1]),
        );
        Vector2::new(a1, a2)
    }

    /// The constants of Eq. 1 ([`accelerations`]).
    #[inline(always)]
    pub fn eq1_coeffs(&self) -> Eq1Coeffs<f64> {
        Eq1Coeffs {
            m11: self.m11,
            m22: self.m22,
            mbl: self.mbl,
            k: self.k,
            mb: self.mb,
            g: self.p.g,
        }
    }

    /// [`crate::contact::ground_reaction`] from the trig of `x.theta`. The walker's
    /// `Σ m_i a_i = K a1 - m b a2` (hip `l e1`, stance mass `a e1`, swing mass `l e1 - b e2`), with
    /// `a_i = n(theta_i) ddtheta_i - e(theta_i) dtheta_i²` the acceleration of leg i's unit vector;
    /// `R = Σ m_i a_i + (m_h + 2m) g ŷ`, resolved along and normal to the surface.
    #[inline]
    pub fn ground_reaction_with(
        &self,
        tr: &CompassTrig,
        x: &CompassState,
        ddtheta: &Vector2<f64>,
    ) -> GroundReaction {
        let r = reaction(
            &self.reaction_coeffs(),
            (tr.s1, tr.c1, tr.s2, tr.c2),
            (x.dtheta[0], x.dtheta[1]),
            (ddtheta[0], ddtheta[1]),
        );
        GroundReaction {
            world: Vector2::new(r.0, r.1),
            r_t: r.2,
            r_n: r.3,
        }
    }

    /// The constants of the ground reaction ([`reaction`]).
    #[inline(always)]
    pub fn reaction_coeffs(&self) -> ReactionCoeffs<f64> {
        ReactionCoeffs {
            k: self.k,
            mb: self.mb,
            weight: self.total_mass() * self.p.g,
            sin_phi: self.sin_phi,
            cos_phi: self.cos_phi,
        }
    }

    /// Height of the hip above the walking surface, `l e(theta1) · (sin phi, cos phi)`, m, from the
    /// trig of `theta` (the hip is [`CompassKinematics::hip`]).
    #[inline]
    pub fn hip_height_with(&self, tr: &CompassTrig) -> f64 {
        let l = self.p.l;
        tr.s1 * l * self.sin_phi + tr.c1 * l * self.cos_phi
    }

    /// [`Self::kinetic_energy`] from the trig of `x.theta`, J.
    #[inline]
    pub fn kinetic_energy_with(&self, tr: &CompassTrig, x: &CompassState) -> f64 {
        let (w1, w2) = (x.dtheta[0], x.dtheta[1]);
        let m12 = -self.mbl * tr.c12;
        0.5 * (w1 * (self.m11 * w1 + m12 * w2) + w2 * (m12 * w1 + self.m22 * w2))
    }

    /// [`Self::energy`] (Eq. 9) from the trig of `x.theta`, J.
    #[inline]
    pub fn energy_with(&self, tr: &CompassTrig, x: &CompassState) -> f64 {
        self.kinetic_energy_with(tr, x) + self.p.g * (self.k * tr.c1 - self.mb * tr.c2)
    }

    /// [`Self::virtual_energy`] (Eqs. 7–8) from the trig of `x.theta`, J:
    /// `cos(theta_i - phi) = cos(theta_i) cos(phi) + sin(theta_i) sin(phi)`.
    #[inline]
    pub fn virtual_energy_with(&self, tr: &CompassTrig, x: &CompassState) -> f64 {
        let (s, c) = (self.sin_phi, self.cos_phi);
        let c1p = tr.c1 * c + tr.s1 * s;
        let c2p = tr.c2 * c + tr.s2 * s;
        self.kinetic_energy_with(tr, x) + self.p.g * c * (self.k * c1p - self.mb * c2p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> CompassModel {
        CompassModel::new(CompassParams::table1()).unwrap()
    }

    #[test]
    fn printed_matrices() {
        // Eq. 2 entries at a generic state, by hand from the Table 1 values.
        let m = model();
        let th = Vector2::new(0.2, -0.3);
        let mm = m.mass_matrix(&th);
        let (mh, mm_, a, b, l) = (3.0, 0.4, 0.215, 0.465, 0.68);
        assert!((mm[(0, 0)] - (mh * l * l + mm_ * a * a + mm_ * l * l)).abs() < 1e-15);
        assert!((mm[(0, 1)] + mm_ * b * l * libm::cos(0.5)).abs() < 1e-15);
        assert!((mm[(1, 1)] - mm_ * b * b).abs() < 1e-15);
        let g = m.gravity(&th);
        assert!((g[0] + (mh * l + mm_ * a + mm_ * l) * 9.81 * libm::sin(0.2)).abs() < 1e-13);
        assert!((g[1] - mm_ * b * 9.81 * libm::sin(-0.3)).abs() < 1e-13);
    }

    #[test]
    fn kinematics_consistent_with_potential() {
        let m = model();
        let th = Vector2::new(0.1, -0.25);
        let k = m.kinematics(&th);
        let p = m.params();
        let pe = p.g * (p.m_h * k.hip[1] + p.m * k.stance_mass[1] + p.m * k.swing_mass[1]);
        assert!((pe - m.potential_energy(&th)).abs() < 1e-12);
    }
}
