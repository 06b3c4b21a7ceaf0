//! The compass biped standing on a stance foot that rolls about its toe or heel edge
//! (issue 14; design in the project notes, §1–2).
//!
//! A real foot is a sole `[-heel, toe]` along the surface from the ankle. When the ankle torque
//! would put the ZMP (Eq. 14) outside the sole, the flat-foot model of [`crate::contact`] no longer
//! holds: the foot turns about the edge the ZMP left by. This module is that rolling phase.
//!
//! **Coordinates.** `q = (psi, theta1, theta2)`. `psi` is the stance foot's absolute angle, in the
//! sense of every angle here (clockwise positive, docs/conventions.md "Hardware joints"): flat on the
//! slope is `psi = phi`, and `beta = psi - phi` is the angle from flat. The foot turns about a pivot
//! edge `P`, fixed on the surface, at the signed distance `c` along the sole from the ankle:
//! `c = toe > 0` for toe rolling, `c = -heel < 0` for heel rolling. With the sole direction
//! (heel → toe) `d(psi) = (cos psi, -sin psi)` and `e(psi) = (sin psi, cos psi)`, the ankle is
//!
//! ```text
//! A = P - c d(psi),   A' = c psi' e(psi),   A'' = c (psi'' e(psi) + psi'² d(psi)),
//! ```
//!
//! and every leg point is `A` plus its compass position (docs/conventions.md "Angles"), so
//! `Σ m_i r_i = M_t A + K e1 - m b e2` with `M_t = m_h + 2 m`. The ankle's height above the surface
//! is `c sin beta`: non-negative exactly when `sign(c) beta >= 0` (toe rolling lifts the heel,
//! `beta >= 0`; heel rolling lifts the toe, `beta <= 0`).
//!
//! **Assumptions.** Those of [`crate::model::compass`], plus: the ankle lies on the sole line (as
//! Eq. 14 assumes); the pivot edge neither slips nor lifts (check [`pivot_force`]); the foot is a
//! rotor with inertia `I_f` about the ankle whose mass, if any, is already folded into the legs (a
//! point mass at the ankle, e.g. the hardware plant's `fold_feet`), so it adds only `½ I_f psi'²`;
//! the swing foot is not part of this model.
//!
//! **Lagrangian.** Lagrange's equations of `T - V` with `q = (psi, theta1, theta2)`, writing
//! `s_iψ = sin(theta_i - psi)`, `c_iψ = cos(theta_i - psi)`, `M_c` for Eq. 2's `M(theta)`:
//!
//! ```text
//! T = ½ (I_f + M_t c²) psi'² + c psi' (-K s_1ψ theta1' + m b s_2ψ theta2') + ½ theta'ᵀ M_c theta'
//! V = M_t g c (sin psi - sin phi) + g (K cos theta1 - m b cos theta2)
//! M q'' + h(q, q') + G(q) = Q,   Q = [-tau_st, (S u)_1, (S u)_2]
//! ```
//!
//! `V`'s zero is the flat foot's ankle, so at `beta = 0` it is Eq. 9's `P` and `E_r = T + V` is
//! [`CompassModel::energy`] when also `psi' = 0`. The ankle motor acts `+tau_st` on the stance leg
//! (inside `S u`, which is the generalized force on `theta` as in [`CompassModel::forward_dynamics`])
//! and `-tau_st` on the foot. So `dE_r/dt = Qᵀ q' = -tau_st psi' + (S u)ᵀ theta'` ([`power`]).
//!
//! **Entry** ([`edge_moment`]). At `beta = 0`, `psi' = 0` the `psi` row gives
//! `sigma psi'' = -(tau_st + c R_n)` with `sigma` the Schur complement of `M_c` in `M` ([`sigma`])
//! and `R_n` the flat-foot reaction: flat contact holds at the edge `c` iff
//! `sign(c) (tau_st + c R_n) >= 0` (Eq. 14 without the division by `R_n`), and when it fails the foot
//! turns into the admissible side (`sign(c) psi'' > 0`). With the edge moment exactly 0 the rolling
//! solution is the flat one (`psi'' = 0`, same `theta''`, pivot force = `R`), so a located entry is
//! smooth.
//!
//! **Foot slap** ([`slap`]): the plastic landing back to flat, an impulse in the `psi` row only.

use crate::contact::GroundReaction;
use crate::error::{check_finite, check_positive, ParamError, StateError};
use crate::math::sin_cos;
use crate::model::compass::{CompassModel, CompassTrig};
use crate::state::CompassState;
use nalgebra::{Matrix3, Vector2, Vector3, Vector6};

/// The rolling stance foot: the pivot edge's signed position `c` along the sole from the ankle and
/// the foot's rotational inertia `I_f` about the ankle. Validated; cheap to copy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RollingFoot {
    c: f64,
    i_f: f64,
}

impl RollingFoot {
    /// A foot rolling about the edge `c` (m; `toe > 0` for the toe, `-heel < 0` for the heel) with
    /// inertia `i_f` (kg·m²) about the ankle.
    ///
    /// # Errors
    /// [`ParamError`] for `c` (non-finite), `|c|` (zero: the pivot cannot be the ankle itself, the
    /// foot would have no lever and the model no `psi` dynamics from the legs) or `i_f` (non-finite
    /// or not positive; `I_f > 0` bounds [`sigma`] below, so the solve never divides by zero).
    pub fn new(c: f64, i_f: f64) -> Result<Self, ParamError> {
        check_finite("c", c, "m")?;
        check_positive("|c|", crate::math::abs(c), "m")?;
        check_positive("i_f", i_f, "kg m^2")?;
        Ok(Self { c, i_f })
    }

    /// Toe rolling about the edge `toe > 0` ahead of the ankle ([`Self::new`] with `c = toe`).
    ///
    /// # Errors
    /// [`ParamError`] for `toe` or `i_f`.
    pub fn toe(toe: f64, i_f: f64) -> Result<Self, ParamError> {
        check_positive("toe", toe, "m")?;
        Self::new(toe, i_f)
    }

    /// Heel rolling about the edge `heel > 0` behind the ankle ([`Self::new`] with `c = -heel`).
    ///
    /// # Errors
    /// [`ParamError`] for `heel` or `i_f`.
    pub fn heel(heel: f64, i_f: f64) -> Result<Self, ParamError> {
        check_positive("heel", heel, "m")?;
        Self::new(-heel, i_f)
    }

    /// The pivot edge's signed distance from the ankle along the sole, m.
    #[inline]
    pub fn c(&self) -> f64 {
        self.c
    }

    /// `sign(c)`: `+1` toe rolling, `-1` heel rolling. The admissible side is `sign(c) beta >= 0`.
    #[inline]
    pub fn sign(&self) -> f64 {
        if self.c > 0.0 {
            1.0
        } else {
            -1.0
        }
    }

    /// The foot's rotational inertia about the ankle, kg·m².
    #[inline]
    pub fn i_f(&self) -> f64 {
        self.i_f
    }
}

/// Continuous state of the rolling phase: the stance foot's angle `psi` (rad, absolute, flat is
/// `psi = phi`) and rate `dpsi` (rad/s), and the legs' `theta`, `dtheta` as in [`CompassState`].
/// As a vector (for integrators): `[psi, theta1, theta2, dpsi, dtheta1, dtheta2]`
/// ([`Self::to_vector`]), i.e. `(q, q')`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RollState {
    /// Stance foot angle `psi`, rad.
    pub psi: f64,
    /// `dpsi`, rad/s.
    pub dpsi: f64,
    /// `[theta1 (stance), theta2 (swing)]`, rad.
    pub theta: Vector2<f64>,
    /// `[dtheta1, dtheta2]`, rad/s.
    pub dtheta: Vector2<f64>,
}

impl RollState {
    /// From plain numbers.
    pub fn new(psi: f64, dpsi: f64, theta: [f64; 2], dtheta: [f64; 2]) -> Self {
        Self {
            psi,
            dpsi,
            theta: Vector2::new(theta[0], theta[1]),
            dtheta: Vector2::new(dtheta[0], dtheta[1]),
        }
    }

    /// The start of a rolling phase from the flat state `x_flat` on the slope `phi`: the foot still
    /// flat and at rest (`psi = phi`, `dpsi = 0`), the legs unchanged. The flat-foot constraint is
    /// `psi = phi` held, so nothing jumps at the entry.
    pub fn enter(x_flat: &CompassState, phi: f64) -> Self {
        Self {
            psi: phi,
            dpsi: 0.0,
            theta: x_flat.theta,
            dtheta: x_flat.dtheta,
        }
    }

    /// The legs' part, `theta` and `dtheta`, as the flat model's state.
    pub fn to_flat(&self) -> CompassState {
        CompassState {
            theta: self.theta,
            dtheta: self.dtheta,
        }
    }

    /// `beta = psi - phi`, the foot's angle from flat on the slope `phi`, rad.
    pub fn beta(&self, phi: f64) -> f64 {
        self.psi - phi
    }

    /// `q = [psi, theta1, theta2]`.
    pub fn q(&self) -> Vector3<f64> {
        Vector3::new(self.psi, self.theta[0], self.theta[1])
    }

    /// `q' = [dpsi, dtheta1, dtheta2]`.
    pub fn dq(&self) -> Vector3<f64> {
        Vector3::new(self.dpsi, self.dtheta[0], self.dtheta[1])
    }

    /// From `q` and `q'`.
    pub fn from_q(q: &Vector3<f64>, dq: &Vector3<f64>) -> Self {
        Self {
            psi: q[0],
            dpsi: dq[0],
            theta: Vector2::new(q[1], q[2]),
            dtheta: Vector2::new(dq[1], dq[2]),
        }
    }

    /// `[psi, theta1, theta2, dpsi, dtheta1, dtheta2]`.
    pub fn to_vector(&self) -> Vector6<f64> {
        Vector6::new(
            self.psi,
            self.theta[0],
            self.theta[1],
            self.dpsi,
            self.dtheta[0],
            self.dtheta[1],
        )
    }

    /// Inverse of [`Self::to_vector`].
    pub fn from_vector(v: &Vector6<f64>) -> Self {
        Self::new(v[0], v[3], [v[1], v[2]], [v[4], v[5]])
    }

    /// `Ok` when every entry is finite.
    ///
    /// # Errors
    /// The first non-finite entry.
    pub fn check_finite(&self) -> Result<(), StateError> {
        const NAMES: [&str; 6] = ["psi", "theta1", "theta2", "dpsi", "dtheta1", "dtheta2"];
        StateError::check(&NAMES, self.to_vector().as_slice())
    }

    /// Whether every entry is finite.
    pub fn is_finite(&self) -> bool {
        self.check_finite().is_ok()
    }
}

/// The model's constants, from its parameters (the compass model keeps its own private).
#[derive(Clone, Copy)]
struct Consts {
    /// `M_t = m_h + 2 m`.
    mt: f64,
    /// `K = m_h l + m a + m l`.
    k: f64,
    /// `m b`.
    mb: f64,
    /// `m b l`.
    mbl: f64,
    /// `M11 = m_h l² + m a² + m l²`.
    m11: f64,
    /// `M22 = m b²`.
    m22: f64,
    g: f64,
}

impl Consts {
    #[inline(always)]
    fn of(model: &CompassModel) -> Self {
        let p = model.params();
        // The same expressions as `CompassModel::new`, so `M_c` here is its `M(theta)` bit for bit.
        Self {
            mt: model.total_mass(),
            k: model.k(),
            mb: p.m * p.b,
            mbl: p.m * p.b * p.l,
            m11: p.m_h * p.l * p.l + p.m * p.a * p.a + p.m * p.l * p.l,
            m22: p.m * p.b * p.b,
            g: p.g,
        }
    }
}

/// The sines and cosines of one configuration: three `sincos` (`theta1`, `theta2`, `psi`), the
/// differences by the angle-difference identities (as [`CompassTrig`] does for `theta1 - theta2`).
#[derive(Clone, Copy)]
struct Trig {
    tr: CompassTrig,
    /// `cos psi`.
    c_psi: f64,
    /// `sin(theta1 - psi)`, `cos(theta1 - psi)`.
    s1p: f64,
    c1p: f64,
    /// `sin(theta2 - psi)`, `cos(theta2 - psi)`.
    s2p: f64,
    c2p: f64,
}

impl Trig {
    #[inline(always)]
    fn new(x: &RollState) -> Self {
        let tr = CompassTrig::new(&x.theta);
        let (s_psi, c_psi) = sin_cos(x.psi);
        Self {
            tr,
            c_psi,
            s1p: tr.s1 * c_psi - tr.c1 * s_psi,
            c1p: tr.c1 * c_psi + tr.s1 * s_psi,
            s2p: tr.s2 * c_psi - tr.c2 * s_psi,
            c2p: tr.c2 * c_psi + tr.s2 * s_psi,
        }
    }
}

/// Everything of `M q'' + h + G = Q` at one state, from one [`Trig`].
#[derive(Clone, Copy)]
struct Terms {
    /// `M00 = I_f + M_t c²`.
    m00: f64,
    /// `bvec = (M01, M02) = (-c K s_1ψ, c m b s_2ψ)`: the coupling of the foot and the legs.
    b: Vector2<f64>,
    /// `M_c` of Eq. 2: `M11`, `M12 = -m b l cos(theta1 - theta2)`, `M22`.
    m11: f64,
    m12: f64,
    m22: f64,
    /// `h = C q'`.
    h: Vector3<f64>,
    /// `G = ∂V/∂q`.
    g: Vector3<f64>,
}

impl Terms {
    #[inline(always)]
    fn new(model: &CompassModel, foot: &RollingFoot, x: &RollState) -> Self {
        let k = Consts::of(model);
        let t = Trig::new(x);
        let c = foot.c;
        let (wp, w1, w2) = (x.dpsi, x.dtheta[0], x.dtheta[1]);
        let (wp2, w12, w22) = (wp * wp, w1 * w1, w2 * w2);
        // ∂T/∂q' = M q'; h_i = Σ_jk (∂M_ij/∂q_k - ½ ∂M_jk/∂q_i) q_j' q_k'. M00 and M_c's diagonal are
        // constant, M01 and M02 depend on theta_i - psi, M12 on theta1 - theta2: every velocity
        // product but the squares cancels. The theta rows are Eq. 2's C theta' plus the centripetal
        // pull of the ankle swinging about the pivot (`-m_i c psi'² d(psi)` on each mass, projected
        // on `Σ m_i ∂r_i/∂theta`).
        let s12 = k.mbl * t.tr.s12;
        let h = Vector3::new(
            c * (-k.k * t.c1p * w12 + k.mb * t.c2p * w22),
            -s12 * w22 + c * k.k * t.c1p * wp2,
            s12 * w12 - c * k.mb * t.c2p * wp2,
        );
        // G = ∂V/∂q: the foot row is the weight's moment about the pivot, M_t g c cos psi; the
        // theta rows are Eq. 2's g(theta).
        let g = Vector3::new(
            k.mt * k.g * c * t.c_psi,
            -k.k * k.g * t.tr.s1,
            k.mb * k.g * t.tr.s2,
        );
        Self {
            m00: foot.i_f + k.mt * c * c,
            b: Vector2::new(-c * k.k * t.s1p, c * k.mb * t.s2p),
            m11: k.m11,
            m12: -k.mbl * t.tr.c12,
            m22: k.m22,
            h,
            g,
        }
    }

    /// `M_c⁻¹ v` in closed form (`det M_c >= m b² (m_h l² + m a²) > 0`, as in
    /// [`CompassModel::forward_dynamics`]).
    #[inline(always)]
    fn mc_solve(&self, v: &Vector2<f64>, inv_det: f64) -> Vector2<f64> {
        Vector2::new(
            (self.m22 * v[0] - self.m12 * v[1]) * inv_det,
            (self.m11 * v[1] - self.m12 * v[0]) * inv_det,
        )
    }

    #[inline(always)]
    fn inv_det(&self) -> f64 {
        1.0 / (self.m11 * self.m22 - self.m12 * self.m12)
    }

    /// `(y, sigma)`: `y = M_c⁻¹ bvec` and the Schur complement `sigma = M00 - bvecᵀ y`.
    #[inline(always)]
    fn schur(&self, inv_det: f64) -> (Vector2<f64>, f64) {
        let y = self.mc_solve(&self.b, inv_det);
        (y, self.m00 - self.b.dot(&y))
    }

    fn matrix(&self) -> Matrix3<f64> {
        let b = self.b;
        Matrix3::new(
            self.m00, b[0], b[1], //
            b[0], self.m11, self.m12, //
            b[1], self.m12, self.m22,
        )
    }

    /// `½ q'ᵀ M q'`, with the legs' part written as [`CompassModel::kinetic_energy_with`] so that at
    /// `psi' = 0` the two agree bit for bit.
    fn kinetic(&self, x: &RollState) -> f64 {
        let (wp, w1, w2) = (x.dpsi, x.dtheta[0], x.dtheta[1]);
        let legs = 0.5 * (w1 * (self.m11 * w1 + self.m12 * w2) + w2 * (self.m12 * w1 + self.m22 * w2));
        let foot = wp * (0.5 * self.m00 * wp + self.b.dot(&x.dtheta));
        legs + foot
    }
}

/// Inertia matrix `M(q)` of the rolling phase, kg·m². Symmetric positive definite (the point
/// masses' Gram matrix plus `I_f e0 e0ᵀ`, `I_f > 0`):
///
/// ```text
/// M = [ I_f + M_t c²   -c K s_1ψ   c m b s_2ψ ;
///       -c K s_1ψ      M11         -m b l cos(theta1 - theta2) ;
///       c m b s_2ψ     M12         M22 ]
/// ```
///
/// from `T` above: `M00` the foot's rotor plus the whole mass swinging at `c` about the pivot,
/// `M0i = A'·∂(Σ m r)/∂theta_i / psi'` the coupling, the `theta` block Eq. 2's `M`.
#[inline]
pub fn mass_matrix(model: &CompassModel, foot: &RollingFoot, x: &RollState) -> Matrix3<f64> {
    Terms::new(model, foot, x).matrix()
}

/// Coriolis/centripetal term `h = C(q, q') q'`, N·m (Lagrange's equations of `T`; without gravity,
/// unlike [`CompassModel::bias`]):
///
/// ```text
/// h = [ c (-K c_1ψ theta1'² + m b c_2ψ theta2'²),
///       -m b l sin(theta1 - theta2) theta2'² + c K c_1ψ psi'²,
///        m b l sin(theta1 - theta2) theta1'² - c m b c_2ψ psi'² ]
/// ```
#[inline]
pub fn bias(model: &CompassModel, foot: &RollingFoot, x: &RollState) -> Vector3<f64> {
    Terms::new(model, foot, x).h
}

/// Gravity term `G(q) = ∂V/∂q = [M_t g c cos psi, -K g sin theta1, m b g sin theta2]`, N·m.
#[inline]
pub fn gravity(model: &CompassModel, foot: &RollingFoot, x: &RollState) -> Vector3<f64> {
    Terms::new(model, foot, x).g
}

/// The Schur complement of `M_c` in `M`, `sigma = M00 - bvecᵀ M_c⁻¹ bvec` (kg·m²): the foot's
/// effective inertia about the pivot with the legs free, `1 / (M⁻¹)00`. `sigma >= I_f > 0`, because
/// `M - I_f e0 e0ᵀ` is a Gram matrix (positive semi-definite) and its Schur complement is too.
#[inline]
pub fn sigma(model: &CompassModel, foot: &RollingFoot, x: &RollState) -> f64 {
    let t = Terms::new(model, foot, x);
    t.schur(t.inv_det()).1
}

/// Kinetic energy `T = ½ q'ᵀ M q'`, J (the foot's `½ I_f psi'²` included).
#[inline]
pub fn kinetic_energy(model: &CompassModel, foot: &RollingFoot, x: &RollState) -> f64 {
    Terms::new(model, foot, x).kinetic(x)
}

/// Potential energy `V = M_t g c (sin psi - sin phi) + g (K cos theta1 - m b cos theta2)`, J: zero at
/// the height of the *flat* foot's ankle, so that at `beta = 0` it is Eq. 9's `P` (the rolling
/// ankle is `c sin beta` higher; `sin psi - sin phi` is that height over `c`, projected on the
/// vertical). `phi` is the model's slope.
#[inline]
pub fn potential_energy(model: &CompassModel, foot: &RollingFoot, x: &RollState) -> f64 {
    let k = Consts::of(model);
    let tr = CompassTrig::new(&x.theta);
    // Both sines from `sincos`, so that `psi = phi` gives exactly 0.
    let (s_psi, _) = sin_cos(x.psi);
    let (s_phi, _) = sin_cos(model.params().phi);
    let legs = k.g * (k.k * tr.c1 - k.mb * tr.c2);
    legs + k.mt * k.g * foot.c * (s_psi - s_phi)
}

/// Mechanical energy of the rolling phase `E_r = T + V`, J. At `beta = 0`, `psi' = 0` it is
/// [`CompassModel::energy`] of the same `theta`, `dtheta` (Eq. 9).
#[inline]
pub fn energy(model: &CompassModel, foot: &RollingFoot, x: &RollState) -> f64 {
    kinetic_energy(model, foot, x) + potential_energy(model, foot, x)
}

/// Power of the generalized forces, `dE_r/dt = Qᵀ q' = -tau_st psi' + q_thetaᵀ theta'`, W
/// (`q_theta = S u`, the generalized force on `theta`, the stance ankle's `+tau_st` included).
#[inline]
pub fn power(x: &RollState, tau_st: f64, q_theta: &Vector2<f64>) -> f64 {
    -tau_st * x.dpsi + q_theta.dot(&x.dtheta)
}

/// Forward dynamics of the rolling phase: `(psi'', theta'')` (rad/s²) from
/// `M q'' = Q - h - G`, `Q = [-tau_st, q_theta[0], q_theta[1]]`.
///
/// `tau_st` is the stance ankle motor's torque (`+tau_st` on the leg, `-tau_st` on the foot);
/// `q_theta = S u` is the whole generalized force on `theta` (so it contains `+tau_st` in its first
/// entry, and any swing-ankle reaction). Solved by the Schur complement of the 2×2 `M_c`, with
/// `bvec = (M01, M02)`, `r = Q - h - G`:
///
/// ```text
/// psi'' = (r_ψ - bvecᵀ M_c⁻¹ r_θ) / sigma,     theta'' = M_c⁻¹ (r_θ - bvec psi'')
/// ```
///
/// Never divides by zero for a valid model and foot (`det M_c > 0`, `sigma >= I_f > 0`).
#[inline]
pub fn forward_dynamics(
    model: &CompassModel,
    foot: &RollingFoot,
    x: &RollState,
    tau_st: f64,
    q_theta: &Vector2<f64>,
) -> (f64, Vector2<f64>) {
    let t = Terms::new(model, foot, x);
    let r_psi = -tau_st - (t.h[0] + t.g[0]);
    let r_theta = Vector2::new(q_theta[0] - (t.h[1] + t.g[1]), q_theta[1] - (t.h[2] + t.g[2]));
    let inv_det = t.inv_det();
    let (y, sigma) = t.schur(inv_det);
    let z = t.mc_solve(&r_theta, inv_det);
    let ddpsi = (r_psi - t.b.dot(&z)) / sigma;
    (ddpsi, z - y * ddpsi)
}

/// Position of the ankle relative to the pivot edge, `A - P = -c d(psi)`, world frame, m.
#[inline]
pub fn ankle_offset(foot: &RollingFoot, x: &RollState) -> Vector2<f64> {
    let (s, c) = sin_cos(x.psi);
    Vector2::new(c, -s) * -foot.c
}

/// Velocity of the ankle, `A' = c psi' e(psi)`, world frame, m/s (the pivot is at rest).
#[inline]
pub fn ankle_velocity(foot: &RollingFoot, x: &RollState) -> Vector2<f64> {
    let (s, c) = sin_cos(x.psi);
    Vector2::new(s, c) * (foot.c * x.dpsi)
}

/// Acceleration of the ankle, `A'' = c (psi'' e(psi) + psi'² d(psi))`, world frame, m/s².
#[inline]
pub fn ankle_acceleration(foot: &RollingFoot, x: &RollState, ddpsi: f64) -> Vector2<f64> {
    let (s, c) = sin_cos(x.psi);
    (Vector2::new(s, c) * ddpsi + Vector2::new(c, -s) * (x.dpsi * x.dpsi)) * foot.c
}

/// The ground's force on the pivot edge for known accelerations, N: the rate of change of the
/// walker's linear momentum plus its weight, `F = M_t A'' + K a1 - m b a2 + M_t g ŷ`, with
/// `a_i = n(theta_i) theta_i'' - e(theta_i) theta_i'²` as in
/// [`CompassModel::ground_reaction_with`] (the foot's mass sits at the ankle, so it moves with `A`).
/// Resolved like [`GroundReaction`]: `r_n` normal to the surface, positive pushing up; `r_t` along
/// it, positive toward +x (down the slope). In the surface frame
///
/// ```text
/// F_n = M_t c (psi'' cos beta - psi'² sin beta) + R_n(theta, theta', theta''),
/// F_t = M_t c (psi'' sin beta + psi'² cos beta) + R_t(theta, theta', theta''),
/// ```
///
/// `R_n`, `R_t` the flat-foot expressions. No moment acts at the pivot (an edge): the ZMP is `c`.
#[inline]
pub fn pivot_force_with(
    model: &CompassModel,
    foot: &RollingFoot,
    x: &RollState,
    ddpsi: f64,
    ddtheta: &Vector2<f64>,
) -> GroundReaction {
    let k = Consts::of(model);
    let tr = CompassTrig::new(&x.theta);
    let (q1, q2) = (x.dtheta[0] * x.dtheta[0], x.dtheta[1] * x.dtheta[1]);
    let a1 = Vector2::new(tr.c1 * ddtheta[0] - tr.s1 * q1, -tr.s1 * ddtheta[0] - tr.c1 * q1);
    let a2 = Vector2::new(tr.c2 * ddtheta[1] - tr.s2 * q2, -tr.s2 * ddtheta[1] - tr.c2 * q2);
    // The flat-foot sum first, in `ground_reaction_with`'s order, then the ankle's own acceleration.
    let legs = a1 * k.k - a2 * k.mb + Vector2::new(0.0, k.mt * k.g);
    let world = legs + ankle_acceleration(foot, x, ddpsi) * k.mt;
    let (s, c) = sin_cos(model.params().phi);
    GroundReaction {
        world,
        r_t: world[0] * c - world[1] * s,
        r_n: world[0] * s + world[1] * c,
    }
}

/// The ground's force on the pivot edge under the inputs ([`forward_dynamics`], then
/// [`pivot_force_with`]). The pivot holds while `r_n > 0` (and, with friction, `|r_t| <= mu r_n`).
#[inline]
pub fn pivot_force(
    model: &CompassModel,
    foot: &RollingFoot,
    x: &RollState,
    tau_st: f64,
    q_theta: &Vector2<f64>,
) -> GroundReaction {
    let (ddpsi, ddtheta) = forward_dynamics(model, foot, x, tau_st, q_theta);
    pivot_force_with(model, foot, x, ddpsi, &ddtheta)
}

/// The edge moment `m_c = tau_st + c R_n` of a *flat* foot at the edge `c` (N·m), with `R_n` the
/// flat-foot normal reaction under the inputs `u` (`S u` the generalized force on `theta`): the
/// `R_n` of [`crate::contact::contact`], here through the fused
/// [`CompassModel::forward_dynamics_with`] and [`CompassModel::ground_reaction_with`] (equal to
/// rounding).
///
/// The entry test: flat contact holds at the edge `c` iff `sign(c) m_c >= 0`. With
/// `tau_st = u1` (no swing-ankle torque) and `R_n > 0` that is Eq. 14's `-u1 / R_n <= toe` for
/// `c = toe` and `-u1 / R_n >= -heel` for `c = -heel`. When it fails, the rolling phase entered at
/// this state ([`RollState::enter`]) starts with `sigma psi'' = -m_c`, turning the foot into the
/// admissible side (`sign(c) beta` growing).
#[inline]
pub fn edge_moment(
    model: &CompassModel,
    x_flat: &CompassState,
    u: &Vector2<f64>,
    tau_st: f64,
    c: f64,
) -> f64 {
    let tr = model.trig(&x_flat.theta);
    let ddtheta = model.forward_dynamics_with(&tr, x_flat, u);
    let r_n = model.ground_reaction_with(&tr, x_flat, &ddtheta).r_n;
    tau_st + c * r_n
}

/// Height of the hip above the surface through the pivot, `c sin beta + l cos(theta1 - phi)`, m
/// (the ankle's height `c sin beta` plus [`CompassModel::hip_height_with`]'s leg).
#[inline]
pub fn hip_height(model: &CompassModel, foot: &RollingFoot, x: &RollState) -> f64 {
    let p = model.params();
    let (s, c) = sin_cos(p.phi);
    let (s1, c1) = sin_cos(x.theta[0]);
    let nu = Vector2::new(s, c);
    ankle_offset(foot, x).dot(&nu) + p.l * (s1 * s + c1 * c)
}

/// Signed height of the swing foot above the surface through the pivot (m, `> 0` above):
/// `c sin beta + l (cos(theta1 - phi) - cos(theta2 - phi))`, the heel-strike guard's distance while
/// rolling (compare [`CompassModel::swing_foot_clearance`]).
#[inline]
pub fn swing_foot_clearance(model: &CompassModel, foot: &RollingFoot, x: &RollState) -> f64 {
    let p = model.params();
    let (s, c) = sin_cos(p.phi);
    let nu = Vector2::new(s, c);
    let legs = model.kinematics(&x.theta).swing_foot;
    (ankle_offset(foot, x) + legs).dot(&nu)
}

/// Foot slap: the plastic landing of the rolling foot back to flat. Returns the legs' state just
/// after (`theta` unchanged, `dtheta⁺`) and the kinetic-energy change `ΔK = K⁺ - K⁻ <= 0` (J).
///
/// The sole lands and stays (`psi'⁺ = 0`) while the pivot stays pinned, so the landing edge's
/// impulse enters only the `psi` row: `M (q'⁺ - q'⁻) = [Λ_ψ, 0, 0]ᵀ`. The `theta` rows give
///
/// ```text
/// theta'⁺ = theta'⁻ + M_c⁻¹ bvec psi'⁻,    Λ_ψ = -sigma psi'⁻,    ΔK = -½ sigma psi'⁻²,
/// ```
///
/// i.e. the swing leg's angular momentum about the hip (row 3) and the legs' about the stance ankle
/// (rows 2 + 3) are conserved: the ankle passes a force impulse but no impulsive torque (the motor
/// torque is finite). Meant for a state at `beta = 0` (the slap guard); at any other `psi` it is the
/// same impact with the foot stopped where it is. `Λ_ψ` is `-sigma(..) * x.dpsi` ([`sigma`]).
#[inline]
pub fn slap(model: &CompassModel, foot: &RollingFoot, x: &RollState) -> (CompassState, f64) {
    let t = Terms::new(model, foot, x);
    let (y, sigma) = t.schur(t.inv_det());
    let after = CompassState {
        theta: x.theta,
        dtheta: x.dtheta + y * x.dpsi,
    };
    (after, -0.5 * sigma * x.dpsi * x.dpsi)
}

#[cfg(test)]
mod tests {
    //! Every check against an independent computation: world positions of the point masses written
    //! from the geometry (docs/conventions.md and the pivot kinematics above, with `libm` directly),
    //! their Jacobians by 5-point differences, energies and momenta summed over the masses, the
    //! flat model of [`crate::model::compass`] and [`crate::contact`], and RK4 ([`crate::rk4`]).

    use super::*;
    use crate::contact::contact;
    use crate::model::compass::S;
    use crate::params::CompassParams;
    use nalgebra::{Matrix2x3, Matrix4, SVector, Vector4};
    use proptest::prelude::*;
    use std::format;

    /// The pivot's world position. Nothing may depend on it.
    fn pivot() -> Vector2<f64> {
        Vector2::new(0.37, -0.11)
    }

    fn unit(q: f64) -> Vector2<f64> {
        Vector2::new(libm::sin(q), libm::cos(q))
    }

    /// The ankle for `psi`: the pivot lies `c` ahead of it along the sole `(cos psi, -sin psi)`.
    fn ankle(c: f64, psi: f64) -> Vector2<f64> {
        pivot() - Vector2::new(libm::cos(psi), -libm::sin(psi)) * c
    }

    /// `(mass, world position)` of hip, stance-leg mass, swing-leg mass.
    fn masses(p: &CompassParams, c: f64, q: &Vector3<f64>) -> [(f64, Vector2<f64>); 3] {
        let a = ankle(c, q[0]);
        let hip = a + unit(q[1]) * p.l;
        [
            (p.m_h, hip),
            (p.m, a + unit(q[1]) * p.a),
            (p.m, hip - unit(q[2]) * p.b),
        ]
    }

    fn d5s(f: impl Fn(f64) -> f64, h: f64) -> f64 {
        (f(-2.0 * h) - 8.0 * f(-h) + 8.0 * f(h) - f(2.0 * h)) / (12.0 * h)
    }
    fn d5<const N: usize>(f: impl Fn(f64) -> SVector<f64, N>, h: f64) -> SVector<f64, N> {
        (f(-2.0 * h) - f(-h) * 8.0 + f(h) * 8.0 - f(2.0 * h)) / (12.0 * h)
    }
    /// Second derivative, 5-point.
    fn dd5<const N: usize>(f: impl Fn(f64) -> SVector<f64, N>, h: f64) -> SVector<f64, N> {
        (-f(-2.0 * h) + f(-h) * 16.0 - f(0.0) * 30.0 + f(h) * 16.0 - f(2.0 * h)) / (12.0 * h * h)
    }
    fn basis(k: usize) -> Vector3<f64> {
        let mut v = Vector3::zeros();
        v[k] = 1.0;
        v
    }

    /// Jacobian `∂r_i/∂q` of mass `i` by 5-point differences.
    fn jac(p: &CompassParams, c: f64, q: &Vector3<f64>, i: usize) -> Matrix2x3<f64> {
        let mut j = Matrix2x3::zeros();
        for k in 0..3 {
            let col = d5(|s| masses(p, c, &(q + basis(k) * s))[i].1, 1e-3);
            j.set_column(k, &col);
        }
        j
    }

    /// `Σ m_i J_iᵀ J_i + I_f e0 e0ᵀ`.
    fn gram(p: &CompassParams, c: f64, i_f: f64, q: &Vector3<f64>) -> Matrix3<f64> {
        let mut mm = Matrix3::zeros();
        mm[(0, 0)] = i_f;
        for i in 0..3 {
            let j = jac(p, c, q, i);
            mm += j.transpose() * j * masses(p, c, q)[i].0;
        }
        mm
    }

    fn velocities(p: &CompassParams, c: f64, q: &Vector3<f64>, dq: &Vector3<f64>) -> [Vector2<f64>; 3] {
        [0, 1, 2].map(|i| jac(p, c, q, i) * dq)
    }

    fn oracle_kinetic(p: &CompassParams, c: f64, i_f: f64, q: &Vector3<f64>, dq: &Vector3<f64>) -> f64 {
        let v = velocities(p, c, q, dq);
        let legs: f64 = (0..3)
            .map(|i| 0.5 * masses(p, c, q)[i].0 * v[i].norm_squared())
            .sum();
        legs + 0.5 * i_f * dq[0] * dq[0]
    }

    /// `g Σ m_i (y_i - y_A,flat)`: heights from the flat foot's ankle.
    fn oracle_potential(p: &CompassParams, c: f64, q: &Vector3<f64>) -> f64 {
        let y0 = ankle(c, p.phi)[1];
        masses(p, c, q).iter().map(|(m, r)| p.g * m * (r[1] - y0)).sum()
    }

    /// Angular momentum about `o` of the given masses (counter-clockwise positive).
    fn ang_mom(ms: &[(f64, Vector2<f64>)], vs: &[Vector2<f64>], o: Vector2<f64>) -> f64 {
        ms.iter().zip(vs).map(|((m, r), v)| m * (r - o).perp(v)).sum()
    }

    fn cfg(cases: u32) -> ProptestConfig {
        ProptestConfig {
            cases,
            failure_persistence: None,
            ..ProptestConfig::default()
        }
    }

    prop_compose! {
        fn params()(
            base in prop_oneof![
                Just(CompassParams::table1()),
                Just(CompassParams::goswami()),
                (0.5f64..20.0, 0.1f64..10.0, 0.1f64..0.9, 0.3f64..1.2).prop_map(|(m_h, m, fr, l)| {
                    CompassParams { m_h, m, a: fr * l, b: l - fr * l, l, g: 9.81, phi: 0.0 }
                }),
            ],
            phi in -0.3f64..0.3,
        ) -> CompassParams {
            base.with_slope(phi)
        }
    }

    prop_compose! {
        /// Toe or heel, 1 to 20 cm; `I_f` from 1e-5 to 1e-2 kg·m².
        fn foot()(c in 0.01f64..0.2, toe in any::<bool>(), lg in -5.0f64..-2.0) -> RollingFoot {
            RollingFoot::new(if toe { c } else { -c }, libm::pow(10.0, lg)).unwrap()
        }
    }

    prop_compose! {
        /// Any configuration and rates (the structure holds everywhere), `beta` either sign.
        fn roll_state(phi: f64)(
            beta in -0.5f64..0.5, th1 in -0.9f64..0.9, th2 in -0.9f64..0.9,
            wp in -4.0f64..4.0, w1 in -3.0f64..3.0, w2 in -3.0f64..3.0,
        ) -> RollState {
            RollState::new(phi + beta, wp, [th1, th2], [w1, w2])
        }
    }

    prop_compose! {
        fn flat_state()(th1 in -0.6f64..0.6, th2 in -0.6f64..0.6, w1 in -3.0f64..3.0, w2 in -3.0f64..3.0)
            -> CompassState {
            CompassState::new([th1, th2], [w1, w2])
        }
    }

    fn inputs() -> impl Strategy<Value = (f64, Vector2<f64>)> {
        (-5.0f64..5.0, -5.0f64..5.0, -5.0f64..5.0).prop_map(|(t, a, b)| (t, Vector2::new(a, b)))
    }

    fn model(p: CompassParams) -> CompassModel {
        CompassModel::new(p).unwrap()
    }

    /// Scale of the generalized forces at a state, N·m.
    fn force_scale(p: &CompassParams, foot: &RollingFoot, x: &RollState, tau: f64, q: &Vector2<f64>) -> f64 {
        let mt = p.m_h + 2.0 * p.m;
        let len = p.l + foot.c().abs();
        mt * len * (len * x.dq().norm_squared() + p.g) + tau.abs() + q.amax()
    }

    proptest! {
        #![proptest_config(cfg(256))]

        /// Test 1: `M` is the Gram matrix of the point masses' velocities plus the rotor, and SPD.
        #[test]
        fn mass_matrix_is_point_mass_gram_matrix_and_spd(
            (p, x) in params().prop_flat_map(|p| (Just(p), roll_state(p.phi))), foot in foot()
        ) {
            let m = model(p);
            let mm = mass_matrix(&m, &foot, &x);
            let o = gram(&p, foot.c(), foot.i_f(), &x.q());
            let sc = o.amax();
            prop_assert!((mm - o).amax() <= 1e-10 * sc, "M {} vs Gram {}", mm, o);
            prop_assert_eq!(mm, mm.transpose());
            prop_assert!(mm.cholesky().is_some(), "not SPD: {}", mm);
            prop_assert!(mm.symmetric_eigenvalues().min() > 0.0);
            // sigma = 1 / (M⁻¹)00 of the oracle, and sigma >= I_f.
            let s = sigma(&m, &foot, &x);
            let s_o = 1.0 / o.try_inverse().unwrap()[(0, 0)];
            prop_assert!((s - s_o).abs() <= 1e-8 * sc, "sigma {} vs {}", s, s_o);
            prop_assert!(s >= foot.i_f() * (1.0 - 1e-12), "sigma {} < I_f {}", s, foot.i_f());
            // T = ½ q'ᵀ M q' against the velocities of the masses.
            let t_o = oracle_kinetic(&p, foot.c(), foot.i_f(), &x.q(), &x.dq());
            let t = kinetic_energy(&m, &foot, &x);
            prop_assert!((t - t_o).abs() <= 1e-10 * sc * x.dq().norm_squared().max(1e-6), "T {} vs {}", t, t_o);
            prop_assert!((t - 0.5 * x.dq().dot(&(mm * x.dq()))).abs() <= 1e-14 * sc * x.dq().norm_squared());
        }

        /// Test 2: `G = ∇V`; `V` is the masses' potential from the flat ankle; `E_r` at flat and at
        /// rest is the compass's `E` (Eq. 9).
        #[test]
        fn gravity_is_gradient_of_potential(
            (p, x) in params().prop_flat_map(|p| (Just(p), roll_state(p.phi))), foot in foot()
        ) {
            let m = model(p);
            let g = gravity(&m, &foot, &x);
            let v = |q: Vector3<f64>| potential_energy(&m, &foot, &RollState::from_q(&q, &x.dq()));
            let fd = Vector3::from_fn(|k, _| d5s(|s| v(x.q() + basis(k) * s), 1e-3));
            let sc = (p.m_h + 2.0 * p.m) * (p.l + foot.c().abs()) * p.g;
            prop_assert!((g - fd).amax() <= 1e-9 * sc, "G {} vs FD {}", g, fd);
            let v_o = oracle_potential(&p, foot.c(), &x.q());
            prop_assert!((v(x.q()) - v_o).abs() <= 1e-13 * sc, "V {} vs {}", v(x.q()), v_o);
            // At beta = 0, psi' = 0: E_r = CompassModel::energy.
            let flat = RollState { psi: p.phi, dpsi: 0.0, ..x };
            let (er, e) = (energy(&m, &foot, &flat), m.energy(&x.to_flat()));
            prop_assert!((er - e).abs() <= 1e-14 * sc.max(e.abs()), "E_r {} vs E {}", er, e);
            prop_assert_eq!(potential_energy(&m, &foot, &flat), m.energy_with(&m.trig(&x.theta), &CompassState { dtheta: Vector2::zeros(), ..x.to_flat() }));
        }

        /// Test 3: `M q'' + h + G` equals Lagrange's `d/dt ∂T/∂q' - ∂T/∂q + ∂V/∂q`, with `T` and `V`
        /// summed over the masses and every derivative numerical, along `q(t) = q + q' t + ½ q'' t²`.
        #[test]
        fn equations_of_motion_are_euler_lagrange(
            (p, x) in params().prop_flat_map(|p| (Just(p), roll_state(p.phi))),
            foot in foot(),
            ddq in (-20.0f64..20.0, -20.0f64..20.0, -20.0f64..20.0).prop_map(|(a, b, c)| Vector3::new(a, b, c)),
        ) {
            let m = model(p);
            let (c, i_f) = (foot.c(), foot.i_f());
            let (q, dq) = (x.q(), x.dq());
            let mom = |qq: Vector3<f64>, dqq: Vector3<f64>| gram(&p, c, i_f, &qq) * dqq;
            let ht = 1e-3 / (dq.amax() + ddq.amax().sqrt()).max(1.0);
            let dmom = d5(|t| mom(q + dq * t + ddq * (0.5 * t * t), dq + ddq * t), ht);
            let dtdq = Vector3::from_fn(|k, _| d5s(|s| oracle_kinetic(&p, c, i_f, &(q + basis(k) * s), &dq), 1e-3));
            let dvdq = Vector3::from_fn(|k, _| d5s(|s| oracle_potential(&p, c, &(q + basis(k) * s)), 1e-3));
            let el = dmom - dtdq + dvdq;
            let mine = mass_matrix(&m, &foot, &x) * ddq + bias(&m, &foot, &x) + gravity(&m, &foot, &x);
            let sc = force_scale(&p, &foot, &x, 0.0, &Vector2::zeros())
                + mass_matrix(&m, &foot, &x).amax() * ddq.amax();
            prop_assert!((el - mine).amax() <= 1e-6 * sc, "EL {} vs M q'' + h + G {}", el, mine);
            // forward_dynamics solves it: Q = M q'' + h + G at its own accelerations.
            let (tau, qt) = (0.7, Vector2::new(-1.3, 0.4));
            let (ddpsi, ddth) = forward_dynamics(&m, &foot, &x, tau, &qt);
            let a = Vector3::new(ddpsi, ddth[0], ddth[1]);
            let lhs = mass_matrix(&m, &foot, &x) * a + bias(&m, &foot, &x) + gravity(&m, &foot, &x);
            let sc2 = force_scale(&p, &foot, &x, tau, &qt) + mass_matrix(&m, &foot, &x).amax() * a.amax();
            prop_assert!((lhs - Vector3::new(-tau, qt[0], qt[1])).amax() <= 1e-12 * sc2, "residual {}", lhs);
        }

        /// The pivot force is the rate of the masses' linear momentum plus their weight (second
        /// differences of the world positions along the motion), and the printed `F_n` formula.
        #[test]
        fn pivot_force_is_rate_of_linear_momentum(
            (p, x) in params().prop_flat_map(|p| (Just(p), roll_state(p.phi))), foot in foot(), (tau, qt) in inputs()
        ) {
            let m = model(p);
            let (ddpsi, ddth) = forward_dynamics(&m, &foot, &x, tau, &qt);
            let f = pivot_force(&m, &foot, &x, tau, &qt);
            let a = Vector3::new(ddpsi, ddth[0], ddth[1]);
            let (q, dq) = (x.q(), x.dq());
            let ht = 1e-3 / (dq.amax() + a.amax().sqrt()).max(1.0);
            let mt = p.m_h + 2.0 * p.m;
            let acc = dd5(|t| {
                masses(&p, foot.c(), &(q + dq * t + a * (0.5 * t * t))).iter().map(|(mi, r)| r * *mi).sum::<Vector2<f64>>()
            }, ht);
            let world = acc + Vector2::new(0.0, mt * p.g);
            let sc = mt * (p.g + (p.l + foot.c().abs()) * (dq.norm_squared() + a.amax()));
            prop_assert!((f.world - world).amax() <= 1e-6 * sc, "F {} vs {}", f.world, world);
            let (s, co) = (libm::sin(p.phi), libm::cos(p.phi));
            prop_assert!((f.r_n - (world[0] * s + world[1] * co)).abs() <= 1e-6 * sc);
            prop_assert!((f.r_t - (world[0] * co - world[1] * s)).abs() <= 1e-6 * sc);
            // The design's scalar F_n.
            let (k, mb, beta) = (m.k(), p.m * p.b, x.beta(p.phi));
            let (t1, t2) = (x.theta[0] - p.phi, x.theta[1] - p.phi);
            let fn_design = mt * foot.c() * (ddpsi * libm::cos(beta) - x.dpsi * x.dpsi * libm::sin(beta))
                - k * libm::sin(t1) * ddth[0] - k * libm::cos(t1) * x.dtheta[0] * x.dtheta[0]
                + mb * libm::sin(t2) * ddth[1] + mb * libm::cos(t2) * x.dtheta[1] * x.dtheta[1]
                + mt * p.g * libm::cos(p.phi);
            prop_assert!((f.r_n - fn_design).abs() <= 1e-12 * sc, "F_n {} vs design {}", f.r_n, fn_design);
            // The ankle's kinematics against differences of the oracle's ankle.
            let c = foot.c();
            prop_assert!((ankle_offset(&foot, &x) - (ankle(c, x.psi) - pivot())).amax() <= 1e-15);
            let va = d5(|t| ankle(c, x.psi + x.dpsi * t), 1e-3);
            prop_assert!((ankle_velocity(&foot, &x) - va).amax() <= 1e-10 * (x.dpsi.abs() + 1.0));
            let aa = dd5(|t| ankle(c, x.psi + x.dpsi * t + 0.5 * ddpsi * t * t), ht);
            prop_assert!((ankle_acceleration(&foot, &x, ddpsi) - aa).amax() <= 1e-6 * (x.dpsi * x.dpsi + ddpsi.abs() + 1.0));
            // Heights above the surface through the pivot.
            let nu = Vector2::new(s, co);
            let hip = masses(&p, c, &q)[0].1;
            prop_assert!((hip_height(&m, &foot, &x) - (hip - pivot()).dot(&nu)).abs() <= 1e-14);
            let sw = hip - unit(x.theta[1]) * p.l;
            prop_assert!((swing_foot_clearance(&m, &foot, &x) - (sw - pivot()).dot(&nu)).abs() <= 1e-14);
        }

        /// Test 4: at the entry (`beta = 0`, `psi' = 0`) `sigma psi'' = -(tau_st + c R_n)`; with that
        /// edge moment at 0 the rolling solution is the flat one.
        #[test]
        fn entry_edge_moment_identity(p in params(), foot in foot(), x in flat_state(), (tau, u) in inputs()) {
            let m = model(p);
            let c = foot.c();
            let xr = RollState::enter(&x, p.phi);
            prop_assert_eq!(xr.to_flat(), x);
            let flat = contact(&m, &x, &u);
            let r_n = flat.reaction.r_n;
            let mc = edge_moment(&m, &x, &u, tau, c);
            let (ddpsi, _) = forward_dynamics(&m, &foot, &xr, tau, &(S * u));
            let sig = sigma(&m, &foot, &xr);
            let sc = tau.abs() + c.abs() * (p.m_h + 2.0 * p.m) * (p.g + p.l * (x.dtheta.norm_squared() + flat.ddtheta.amax()));
            prop_assert!((mc - (tau + c * r_n)).abs() <= 1e-12 * sc, "edge moment {} vs {}", mc, tau + c * r_n);
            prop_assert!((sig * ddpsi + (tau + c * r_n)).abs() <= 1e-12 * sc, "sigma psi'' {} vs -(tau + c R_n) {}", sig * ddpsi, -(tau + c * r_n));

            // Zero edge moment: tau_st = -c R_n.
            let tau0 = -c * r_n;
            let (ddpsi0, ddth0) = forward_dynamics(&m, &foot, &xr, tau0, &(S * u));
            prop_assert!((sig * ddpsi0).abs() <= 1e-12 * sc, "sigma psi'' {} at zero edge moment", sig * ddpsi0);
            let asc = flat.ddtheta.amax() + force_scale(&p, &foot, &xr, tau0, &(S * u)) / m.mass_matrix(&x.theta).symmetric_eigenvalues().min();
            prop_assert!((ddth0 - flat.ddtheta).amax() <= 1e-12 * asc, "theta'' {} vs flat {}", ddth0, flat.ddtheta);
            let f = pivot_force(&m, &foot, &xr, tau0, &(S * u));
            let fsc = (p.m_h + 2.0 * p.m) * (p.g + p.l * (x.dtheta.norm_squared() + asc));
            prop_assert!((f.r_n - flat.reaction.r_n).abs() <= 1e-12 * fsc, "F_n {} vs R_n {}", f.r_n, flat.reaction.r_n);
            prop_assert!((f.r_t - flat.reaction.r_t).abs() <= 1e-12 * fsc, "F_t {} vs R_t {}", f.r_t, flat.reaction.r_t);
        }

        /// Test 6: the foot slap against the masses' momenta, the energy, and the KKT system of the
        /// foot welded to the ground.
        #[test]
        fn slap_conserves_momenta_and_loses_half_sigma_dpsi2(
            (p, x) in params().prop_flat_map(|p| (Just(p), roll_state(p.phi))), foot in foot()
        ) {
            let m = model(p);
            let c = foot.c();
            let (after, dk) = slap(&m, &foot, &x);
            prop_assert_eq!(after.theta, x.theta);
            let sig = sigma(&m, &foot, &x);
            let post = RollState { dpsi: 0.0, dtheta: after.dtheta, ..x };
            let k_pre = kinetic_energy(&m, &foot, &x);
            let k_post = kinetic_energy(&m, &foot, &post);
            prop_assert!(dk <= 0.0);
            prop_assert!((dk + 0.5 * sig * x.dpsi * x.dpsi).abs() <= 1e-12 * (dk.abs() + k_pre), "ΔK {}", dk);
            prop_assert!(((k_post - k_pre) - dk).abs() <= 1e-12 * k_pre.max(1e-12), "K⁺ - K⁻ {} vs ΔK {}", k_post - k_pre, dk);
            let (ko_pre, ko_post) = (
                oracle_kinetic(&p, c, foot.i_f(), &x.q(), &x.dq()),
                oracle_kinetic(&p, c, foot.i_f(), &post.q(), &post.dq()),
            );
            prop_assert!(((ko_post - ko_pre) - dk).abs() <= 1e-10 * ko_pre.max(1e-12));

            // Momenta of the masses, before and after.
            let ms = masses(&p, c, &x.q());
            let (v0, v1) = (velocities(&p, c, &x.q(), &x.dq()), velocities(&p, c, &post.q(), &post.dq()));
            let lsc = (p.m_h + 2.0 * p.m) * (p.l + c.abs()) * (p.l + c.abs()) * x.dq().amax().max(1e-3);
            let hip = ms[0].1;
            let (sw0, sw1) = (ang_mom(&ms[2..], &v0[2..], hip), ang_mom(&ms[2..], &v1[2..], hip));
            prop_assert!((sw0 - sw1).abs() <= 1e-11 * lsc, "swing leg about hip {} -> {}", sw0, sw1);
            let a = ankle(c, x.psi);
            let (l0, l1) = (ang_mom(&ms, &v0, a), ang_mom(&ms, &v1, a));
            prop_assert!((l0 - l1).abs() <= 1e-11 * lsc, "legs about ankle {} -> {}", l0, l1);
            // The foot did stop: the ankle's velocity is zero after.
            prop_assert_eq!(ankle_velocity(&foot, &post), Vector2::zeros());

            // KKT: [M e0; e0ᵀ 0] [q'⁺; Λ] = [M q'⁻; 0], with the Gram matrix of the masses.
            let o = gram(&p, c, foot.i_f(), &x.q());
            let mut kkt = Matrix4::zeros();
            kkt.fixed_view_mut::<3, 3>(0, 0).copy_from(&o);
            kkt[(0, 3)] = 1.0;
            kkt[(3, 0)] = 1.0;
            let rhs_top = o * x.dq();
            let rhs = Vector4::new(rhs_top[0], rhs_top[1], rhs_top[2], 0.0);
            let sol = kkt.lu().solve(&rhs).unwrap();
            let vsc = x.dq().amax().max(1e-3) * (1.0 + o.amax() / o.symmetric_eigenvalues().min());
            prop_assert!(sol[0].abs() <= 1e-9 * vsc);
            prop_assert!((Vector2::new(sol[1], sol[2]) - after.dtheta).amax() <= 1e-9 * vsc, "KKT {} vs {}", sol, after.dtheta);
            // Λ here is the impulse moved to the left: Λ = -Λ_ψ = sigma psi'⁻.
            prop_assert!((sol[3] - sig * x.dpsi).abs() <= 1e-9 * vsc * o.amax(), "Λ {} vs sigma psi' {}", sol[3], sig * x.dpsi);
        }

        /// Test 7: the mirror image (x → -x: every angle, torque and `phi` flips, toe ↔ heel) flips
        /// the dynamics and the edge moment, so `sign(c) m_c` (the entry test) is the same; the
        /// entry test is Eq. 14's ZMP against each edge; entering turns the foot to its admissible side.
        #[test]
        fn toe_and_heel_are_mirror_images(p in params(), foot in foot(), x in flat_state(), (tau, u) in inputs(),
                                          beta in -0.3f64..0.3, wp in -2.0f64..2.0) {
            let mp = model(p);
            let mm = model(p.with_slope(-p.phi));
            let fm = RollingFoot::new(-foot.c(), foot.i_f()).unwrap();
            let xr = RollState { psi: p.phi + beta, dpsi: wp, ..RollState::enter(&x, p.phi) };
            let xm = RollState::new(-xr.psi, -wp, [-x.theta[0], -x.theta[1]], [-x.dtheta[0], -x.dtheta[1]]);
            let (a, ath) = forward_dynamics(&mp, &foot, &xr, tau, &(S * u));
            let (b, bth) = forward_dynamics(&mm, &fm, &xm, -tau, &(S * -u));
            // Accelerations scale as the forces over sigma >= I_f.
            let acc = force_scale(&p, &foot, &xr, tau, &(S * u)) / foot.i_f();
            prop_assert!((a + b).abs() <= 1e-12 * acc && (ath + bth).amax() <= 1e-12 * acc, "{} {} vs {} {}", a, ath, b, bth);
            let (fa, fb) = (pivot_force(&mp, &foot, &xr, tau, &(S * u)), pivot_force(&mm, &fm, &xm, -tau, &(S * -u)));
            let fsc = 1e-12 * (p.m_h + 2.0 * p.m) * (p.g + (p.l + foot.c().abs()) * (xr.dq().norm_squared() + acc));
            prop_assert!((fa.r_n - fb.r_n).abs() <= fsc && (fa.r_t + fb.r_t).abs() <= fsc);
            prop_assert!((energy(&mp, &foot, &xr) - energy(&mm, &fm, &xm)).abs() <= 1e-12 * force_scale(&p, &foot, &xr, 0.0, &Vector2::zeros()));
            let (ma, mb) = (edge_moment(&mp, &x, &u, tau, foot.c()), edge_moment(&mm, &CompassState { theta: -x.theta, dtheta: -x.dtheta }, &-u, -tau, fm.c()));
            let r_n = contact(&mp, &x, &u).reaction.r_n;
            prop_assert!((ma + mb).abs() <= 1e-12 * (tau.abs() + foot.c().abs() * r_n.abs()), "m_c {} vs mirrored {}", ma, mb);
            prop_assert_eq!(foot.sign() * ma >= 0.0, fm.sign() * mb >= 0.0);

            // The entry test is Eq. 14 (tau_st = u1, no swing-ankle torque): toe holds iff the ZMP is
            // not ahead of it, heel iff not behind it.
            let r = contact(&mp, &x, &u);
            if let Some(z) = r.zmp {
                let e = foot.c().abs();
                let (toe_m, heel_m) = (edge_moment(&mp, &x, &u, u[0], e), edge_moment(&mp, &x, &u, u[0], -e));
                if (z - e).abs() > 1e-9 { prop_assert_eq!(toe_m >= 0.0, z <= e, "toe: z {} m {}", z, toe_m); }
                if (z + e).abs() > 1e-9 { prop_assert_eq!(-heel_m >= 0.0, z >= -e, "heel: z {} m {}", z, heel_m); }
            }
            // Entering at a violated edge: the ankle rises (d²/dt² of c sin beta = c psi'' > 0).
            let mc = edge_moment(&mp, &x, &u, tau, foot.c());
            let xe = RollState::enter(&x, p.phi);
            let (dd, _) = forward_dynamics(&mp, &foot, &xe, tau, &(S * u));
            if foot.sign() * mc < -1e-9 {
                prop_assert!(foot.sign() * dd > 0.0, "c {} m_c {} psi'' {}", foot.c(), mc, dd);
            }
        }
    }

    /// RK4 over `[psi, theta1, theta2, psi', theta1', theta2', W]` with `W' = Qᵀ q'`, for `t_end`.
    /// Returns `max_t |E_r(t) - E_r(0) - W(t)|`, that error at the end, the final state and time.
    /// With `stop_at_slap`, ends after the first step on which `sign(c) beta < 0` (the slap guard).
    fn energy_balance(
        m: &CompassModel,
        foot: &RollingFoot,
        x0: &RollState,
        (tau, qt): (f64, Vector2<f64>),
        h: f64,
        t_end: f64,
        stop_at_slap: bool,
    ) -> (f64, f64, RollState, f64) {
        let mut f = |_t: f64, y: &SVector<f64, 7>| {
            let x = RollState::from_vector(&y.fixed_rows::<6>(0).into_owned());
            let (ddpsi, ddth) = forward_dynamics(m, foot, &x, tau, &qt);
            SVector::<f64, 7>::from_column_slice(&[
                x.dpsi,
                x.dtheta[0],
                x.dtheta[1],
                ddpsi,
                ddth[0],
                ddth[1],
                power(&x, tau, &qt),
            ])
        };
        let v = x0.to_vector();
        let mut y = SVector::<f64, 7>::from_column_slice(&[v[0], v[1], v[2], v[3], v[4], v[5], 0.0]);
        let e0 = energy(m, foot, x0);
        let n = libm::round(t_end / h) as usize;
        let mut worst: f64 = 0.0;
        let mut last = 0.0;
        let phi = m.params().phi;
        let mut t = 0.0;
        for i in 0..n {
            y = crate::rk4::rk4_step(&mut f, i as f64 * h, &y, h);
            t = (i + 1) as f64 * h;
            let x = RollState::from_vector(&y.fixed_rows::<6>(0).into_owned());
            last = energy(m, foot, &x) - e0 - y[6];
            worst = worst.max(last.abs());
            if stop_at_slap && foot.sign() * x.beta(phi) < 0.0 {
                break;
            }
        }
        (
            worst,
            last.abs(),
            RollState::from_vector(&y.fixed_rows::<6>(0).into_owned()),
            t,
        )
    }

    /// Test 5: `E_r(t) - E_r(0) = W(t)` along the rolling dynamics under constant inputs, to 1e-9 J
    /// at h = 0.5 ms over 0.2 s, the error falling at 4th order; toe and heel.
    #[test]
    fn energy_balance_under_constant_torques() {
        let phi = 0.05;
        let m = model(CompassParams::table1().with_slope(phi));
        // The hardware plant's default foot (heel 3 cm, toe 6 cm, I_f = 1e-3 kg·m²); the ankle
        // torques put the ZMP ~2 mm beyond the edge, so the foot rolls to its admissible side.
        for (foot, beta0, dpsi0, tau) in [
            (RollingFoot::toe(0.06, 1e-3).unwrap(), 0.01, 0.3, -2.3),
            (RollingFoot::heel(0.03, 1e-3).unwrap(), -0.01, -0.1, 1.14),
        ] {
            let flat = CompassState::new([-0.1, 0.2], [0.8, 0.5]);
            let x0 = RollState {
                psi: phi + beta0,
                dpsi: dpsi0,
                ..RollState::enter(&flat, phi)
            };
            // The ankle's tau_st inside S u, plus a hip torque and a swing-ankle reaction.
            let u = Vector2::new(tau + 0.1, 0.4);
            let qt = S * u;
            let run = |h: f64| energy_balance(&m, &foot, &x0, (tau, qt), h, 0.2, false);
            let (w_half, e_half, x_end, _) = run(5e-4);
            let beta_end = x_end.beta(phi);
            let (e_2ms, e_1ms, e_quarter) = (run(2e-3).1, run(1e-3).1, run(2.5e-4).1);
            std::println!(
                "c = {}: max |E_r - E_r0 - W| = {w_half:e} J at h = 0.5 ms; at 0.2 s: 2 ms {e_2ms:e}, \
                 1 ms {e_1ms:e}, 0.5 ms {e_half:e}, 0.25 ms {e_quarter:e}; ratios {:.2} {:.2} {:.2}; \
                 beta(0.2 s) = {beta_end:.4}",
                foot.c(),
                e_2ms / e_1ms,
                e_1ms / e_half,
                e_half / e_quarter,
            );
            // The phase did roll to the admissible side, and not over.
            assert!(
                foot.sign() * beta_end > 0.05 && beta_end.abs() < 0.6,
                "beta(0.2 s) = {beta_end}"
            );
            assert!(w_half <= 1e-9, "energy balance error {w_half:e} J");
            for (coarse, fine) in [(e_2ms, e_1ms), (e_1ms, e_half), (e_half, e_quarter)] {
                let ratio = coarse / fine;
                assert!(
                    (12.0..21.0).contains(&ratio),
                    "order: error ratio {ratio} when h halves"
                );
            }
        }
    }

    /// Test 5, passive: no torques, the foot started turning up; `E_r` is conserved until the foot
    /// comes back flat (the slap guard). A light and a heavy foot, toe and heel.
    #[test]
    fn passive_rolling_conserves_energy() {
        let phi = 0.05;
        let m = model(CompassParams::table1().with_slope(phi));
        for (foot, beta0, dpsi0) in [
            (RollingFoot::toe(0.06, 1e-3).unwrap(), 0.02, 2.0),
            (RollingFoot::heel(0.03, 1e-3).unwrap(), -0.02, -2.0),
            (RollingFoot::toe(0.06, 0.05).unwrap(), 0.02, 2.0),
            (RollingFoot::heel(0.03, 0.05).unwrap(), -0.02, -2.0),
        ] {
            let x0 = RollState::new(phi + beta0, dpsi0, [-0.1, 0.2], [0.8, 0.5]);
            let (worst, _, x_end, t) =
                energy_balance(&m, &foot, &x0, (0.0, Vector2::zeros()), 5e-4, 0.2, true);
            std::println!(
                "passive c = {}, I_f = {}: max |E_r - E_r0| = {worst:e} J over {t:.4} s (to the slap, or 0.2 s)",
                foot.c(),
                foot.i_f()
            );
            assert!(worst <= 1e-10, "passive drift {worst:e} J");
            assert!(t > 0.02, "slapped at once: t {t}, beta {}", x_end.beta(phi));
        }
    }

    #[test]
    fn constructor_and_state_validation() {
        assert!(RollingFoot::new(0.06, 1e-3).is_ok());
        assert_eq!(RollingFoot::new(-0.03, 1e-3).unwrap().sign(), -1.0);
        assert_eq!(RollingFoot::heel(0.03, 1e-3).unwrap().c(), -0.03);
        let field = |r: Result<RollingFoot, ParamError>| r.unwrap_err().field;
        assert_eq!(field(RollingFoot::new(0.0, 1e-3)), "|c|");
        assert_eq!(field(RollingFoot::new(f64::NAN, 1e-3)), "c");
        assert_eq!(field(RollingFoot::new(f64::NEG_INFINITY, 1e-3)), "c");
        assert_eq!(field(RollingFoot::new(0.06, 0.0)), "i_f");
        assert_eq!(field(RollingFoot::new(0.06, -1e-3)), "i_f");
        assert_eq!(field(RollingFoot::new(0.06, f64::INFINITY)), "i_f");
        assert_eq!(field(RollingFoot::toe(-0.06, 1e-3)), "toe");
        assert_eq!(field(RollingFoot::heel(0.0, 1e-3)), "heel");
        let e = RollingFoot::new(0.0, 1e-3).unwrap_err();
        assert_eq!(format!("{e}"), "parameter `|c|` = 0 m: must be greater than zero");

        let x = RollState::new(0.1, 0.2, [0.3, 0.4], [0.5, 0.6]);
        assert_eq!(RollState::from_vector(&x.to_vector()), x);
        assert_eq!(RollState::from_q(&x.q(), &x.dq()), x);
        assert!(x.check_finite().is_ok());
        for (i, name) in ["psi", "theta1", "theta2", "dpsi", "dtheta1", "dtheta2"]
            .iter()
            .enumerate()
        {
            let mut v = x.to_vector();
            v[i] = f64::NAN;
            assert_eq!(
                RollState::from_vector(&v).check_finite().unwrap_err().field,
                *name
            );
        }
    }
}
