//! Impacts of the kneed biped: the knee strike (Eqs. 41–43), which is also the reset map of the
//! active knee lock, and the heel strike with the swing knee locked straight.
//!
//! Two implementations of each, kept side by side on purpose (they test each other):
//! - knee strike: [`knee_strike`] conserves the momenta of the locked coordinates,
//!   `Tᵀ M dtheta⁺ = Tᵀ M dtheta⁻` with `T = [[1, 0], [0, 1], [0, 1]]` (`T` spans the velocities the
//!   lock allows, `J_I T = 0`, so `Tᵀ` removes the impulse of Eq. 41), and sets `dtheta3⁺ = dtheta2⁺`
//!   exactly; [`knee_strike_impulse`] solves Eq. 41 for the impulse `lambda_I` itself;
//! - heel strike: [`heel_strike`] is the 2-link compass impact `Q⁺(alpha) dtheta⁺ = Q⁻(alpha)
//!   dtheta⁻` with the locked legs' inertia `I` (derived below); [`heel_strike_impulse`] is a
//!   floating-base impulse balance on the five point masses with the knee held by its own impulse.

use crate::kneed::locked::VirtualCompass;
use crate::math::cos;
use crate::model::kneed::{n, solve_spd3, KneedModel, KneedState, J_I};
use crate::state::CompassState;
use nalgebra::{Matrix2, SMatrix, SVector, Vector2, Vector3};

/// Result of a knee strike or of the active knee lock (the same inelastic constraint, Eq. 41).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KneeStrike {
    /// State just after: angles unchanged, `dtheta2⁺ = dtheta3⁺`.
    pub post: KneedState,
    /// The impulse `lambda_I` of Eq. 41, `M (dtheta⁺ - dtheta⁻) = -J_Iᵀ lambda_I`, N·m·s: the
    /// angular impulse of the stop on the shank (`> 0` when the knee was extending into the stop).
    pub impulse: f64,
    /// Kinetic-energy change `K⁺ - K⁻` (J, `<= 0`): the mechanical-energy change, since the
    /// configuration does not move during the impact.
    pub energy_change: f64,
}

/// `J_I M⁻¹ J_Iᵀ` (Eq. 43's denominator, 1/(kg·m²) > 0) and `M⁻¹ J_Iᵀ`.
fn knee_compliance(m: &nalgebra::Matrix3<f64>) -> (f64, Vector3<f64>) {
    let y = solve_spd3(m, &Vector3::new(J_I[0], J_I[1], J_I[2]));
    (J_I[1] * y[1] + J_I[2] * y[2], y)
}

/// Knee-strike reset map (Eq. 41) by momentum conservation in the locked coordinates:
/// `(Tᵀ M T) [dtheta1⁺, dtheta2⁺] = Tᵀ M dtheta⁻`, `dtheta3⁺ = dtheta2⁺`. Used for the passive knee
/// strike at `theta2 = theta3` and, at `dtheta2 = dtheta3`, for the active lock (then the
/// impulse and the loss vanish, Eq. 43). Defined for any state; real-time safe.
pub fn knee_strike(model: &KneedModel, pre: &KneedState) -> KneeStrike {
    let m = model.mass_matrix(&pre.theta);
    let p = m * pre.dtheta;
    // Tᵀ M T and Tᵀ p.
    let a11 = m[(0, 0)];
    let a12 = m[(0, 1)] + m[(0, 2)];
    let a22 = m[(1, 1)] + 2.0 * m[(1, 2)] + m[(2, 2)];
    let (r1, r2) = (p[0], p[1] + p[2]);
    let det = a11 * a22 - a12 * a12;
    let w1 = (a22 * r1 - a12 * r2) / det;
    let w2 = (a11 * r2 - a12 * r1) / det;
    let post = KneedState {
        theta: pre.theta,
        dtheta: Vector3::new(w1, w2, w2),
    };
    // Row 2 of Eq. 41: (M (dtheta⁻ - dtheta⁺))_2 = J_I[1] lambda_I.
    let impulse = (m * (pre.dtheta - post.dtheta))[1];
    KneeStrike {
        post,
        impulse,
        energy_change: model.kinetic_energy(&post) - model.kinetic_energy(pre),
    }
}

/// Knee strike by the impulse form of Eq. 41: `lambda_I = (J_I M⁻¹ J_Iᵀ)⁻¹ J_I dtheta⁻`,
/// `dtheta⁺ = dtheta⁻ - M⁻¹ J_Iᵀ lambda_I` (the oracle for [`knee_strike`]).
pub fn knee_strike_impulse(model: &KneedModel, pre: &KneedState) -> KneeStrike {
    let m = model.mass_matrix(&pre.theta);
    let (jmj, y) = knee_compliance(&m);
    let impulse = (pre.dtheta[1] - pre.dtheta[2]) / jmj;
    let post = KneedState {
        theta: pre.theta,
        dtheta: pre.dtheta - y * impulse,
    };
    KneeStrike {
        post,
        impulse,
        energy_change: model.kinetic_energy(&post) - model.kinetic_energy(pre),
    }
}

/// The energy dissipated by a knee strike, Eq. 43 (its `ΔE_ls` is `ΔE_ks`, docs/errata.md):
/// `ΔE_ks = -(dtheta2⁻ - dtheta3⁻)² / (2 J_I M⁻¹ J_Iᵀ) <= 0`, J. Zero exactly when
/// `dtheta2⁻ = dtheta3⁻`: the condition of the lossless active lock.
pub fn knee_strike_energy_change(model: &KneedModel, pre: &KneedState) -> f64 {
    let (jmj, _) = knee_compliance(&model.mass_matrix(&pre.theta));
    let v = pre.dtheta[1] - pre.dtheta[2];
    -v * v / (2.0 * jmj)
}

/// Result of a heel strike of the kneed biped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KneedHeelStrike {
    /// State just after, legs relabelled and the new swing knee released (straight, at rest
    /// relative to the thigh): `theta⁺ = [theta2⁻, theta1⁻, theta1⁻]`, `dtheta3⁺ = dtheta2⁺`.
    pub post: KneedState,
    /// The same in the locked (virtual compass) coordinates `[theta1⁺, theta2⁺]`.
    pub post_locked: CompassState,
    /// Impulse of the ground on the walker at the new stance foot, world frame `(x, y)`, N·s.
    pub impulse: Vector2<f64>,
    /// Kinetic-energy change `K⁺ - K⁻` (J, `<= 0`).
    pub energy_change: f64,
    /// Velocity of the trailing (old stance) foot just after impact, world frame, m/s.
    pub trailing_foot_velocity: Vector2<f64>,
}

impl KneedHeelStrike {
    /// Whether the trailing foot leaves the ground (moves up) and the ground pushes, not pulls, at
    /// the new stance foot. When false the single-impact model does not hold for this state.
    pub fn trailing_foot_lifts_off(&self) -> bool {
        self.trailing_foot_velocity[1] > 0.0 && self.impulse[1] > 0.0
    }
}

/// `Q⁺(alpha)` of the locked kneed walker (Eq. 5 with the legs' inertia `I`): the rows are the
/// angular momentum of the whole walker about the new stance foot (`1ᵀ M(theta⁺)`, a rigid rotation
/// of all absolute angles) and of the new swing leg about the hip (row 2 of `M(theta⁺)`):
/// `[[I + m1 a1² + (mH + m1) l1² - m1 l1 b1 c, I + m1 b1² - m1 l1 b1 c], [-m1 l1 b1 c, I + m1 b1²]]`
/// with `c = cos(2 alpha)`. With `I = 0` this is the printed Eq. 5.
pub fn q_plus(model: &KneedModel, alpha: f64) -> Matrix2<f64> {
    let (mh, m1, a1, b1, l1, i) = consts(model);
    let c = cos(2.0 * alpha);
    Matrix2::new(
        i + m1 * a1 * a1 + (mh + m1) * l1 * l1 - m1 * l1 * b1 * c,
        i + m1 * b1 * b1 - m1 * l1 * b1 * c,
        -m1 * l1 * b1 * c,
        i + m1 * b1 * b1,
    )
}

/// `Q⁻(alpha)` of the locked kneed walker: the same two momenta before impact,
/// `[[(mH l1² + 2 m1 a1 l1) c + I - m1 a1 b1, I - m1 a1 b1], [I - m1 a1 b1, 0]]`. Derived from
/// `L = I omega + m1 (r_c - p) × v_c` per rigid leg: the trailing leg about the hip gives
/// `(I - m1 a1 b1) dtheta1⁻`; about the new stance foot the hip gives `mH l1² c dtheta1⁻`, the
/// old stance leg `(I + m1 a1 (l1 c - b1)) dtheta1⁻`, the old swing leg
/// `I dtheta2⁻ + m1 a1 (l1 c dtheta1⁻ - b1 dtheta2⁻)`. With `I = 0` this is the printed Eq. 5.
pub fn q_minus(model: &KneedModel, alpha: f64) -> Matrix2<f64> {
    let (mh, m1, a1, b1, l1, i) = consts(model);
    let c = cos(2.0 * alpha);
    let q = i - m1 * a1 * b1;
    Matrix2::new((mh * l1 * l1 + 2.0 * m1 * a1 * l1) * c + q, q, q, 0.0)
}

fn consts(model: &KneedModel) -> (f64, f64, f64, f64, f64, f64) {
    (
        model.params().m_h,
        model.m1(),
        model.a1(),
        model.b1(),
        model.l1(),
        model.inertia(),
    )
}

/// Heel-strike reset map of the kneed walker with both knees locked straight: the 2-link compass
/// impact `dtheta⁺ = Q⁺(alpha)⁻¹ Q⁻(alpha) dtheta⁻` with the legs' inertia, `alpha = (theta1⁻ -
/// theta2⁻)/2`, then relabelling `theta⁺ = [theta2⁻, theta1⁻]` and the release of the new swing knee
/// (lossless: the knee is straight and at rest relative to the thigh). `pre` is the straight
/// virtual-compass state `[theta1, theta2]` (`theta3 = theta2`).
///
/// `det Q⁺ = (I + m1 b1²)(I + m1 a1² + mH l1²) + I m1 l1² + m1² l1² b1² sin²(2 alpha) > 0`, so this
/// is defined for any state. Real-time safe.
pub fn heel_strike(model: &KneedModel, pre: &CompassState) -> KneedHeelStrike {
    let alpha = pre.alpha();
    let qp = q_plus(model, alpha);
    let rhs = q_minus(model, alpha) * pre.dtheta;
    let det = qp[(0, 0)] * qp[(1, 1)] - qp[(0, 1)] * qp[(1, 0)];
    let dtheta = Vector2::new(
        (qp[(1, 1)] * rhs[0] - qp[(0, 1)] * rhs[1]) / det,
        (qp[(0, 0)] * rhs[1] - qp[(1, 0)] * rhs[0]) / det,
    );
    let post_locked = CompassState {
        theta: Vector2::new(pre.theta[1], pre.theta[0]),
        dtheta,
    };
    let vc = VirtualCompass::straight(model);
    let pre3 = vc.embed(pre);
    let post = vc.embed(&post_locked);
    // No impulse acts at the trailing foot, so the ground's impulse is the jump of linear momentum.
    let impulse = model.linear_momentum(&post) - model.linear_momentum(&pre3);
    KneedHeelStrike {
        post,
        post_locked,
        impulse,
        energy_change: model.kinetic_energy(&post) - model.kinetic_energy(&pre3),
        trailing_foot_velocity: model.velocities(&post).swing_foot,
    }
}

/// Heel-strike reset map by a floating-base impulse balance on the five point masses (the oracle
/// for [`heel_strike`]). Coordinates `q = (x0, y0, theta1, theta2, theta3)`, `(x0, y0)` the old
/// stance foot, released. The swing foot receives the impulse `F` and stops; the swing knee is
/// held by its own impulse `lambda_k`: `[[Me, -Aᵀ], [A, 0]] [dq⁺; F; lambda_k] = [Me dq⁻; 0]` with
/// `A = [d(swing foot)/dq; J_I]`. Solved by LU on the 8×8 system; `None` only if it is singular
/// (it is not for a valid model). `pre` must have its swing knee straight and rigid.
pub fn heel_strike_impulse(model: &KneedModel, pre: &KneedState) -> Option<KneedHeelStrike> {
    let p = model.params();
    let (l1, l2, l3) = (model.l1(), model.l2(), model.l3());
    let nv = [n(pre.theta[0]), n(pre.theta[1]), n(pre.theta[2])];
    // Jacobian of a point `p0 + c1 e1 + c2 e2 + c3 e3`.
    let jac = |c: [f64; 3]| -> SMatrix<f64, 2, 5> {
        let mut j = SMatrix::<f64, 2, 5>::zeros();
        j[(0, 0)] = 1.0;
        j[(1, 1)] = 1.0;
        for k in 0..3 {
            j[(0, 2 + k)] = c[k] * nv[k][0];
            j[(1, 2 + k)] = c[k] * nv[k][1];
        }
        j
    };
    let masses = [
        (p.m_h, [l1, 0.0, 0.0]),
        (p.m3, [p.a3, 0.0, 0.0]),
        (p.m2, [l3 + p.a2, 0.0, 0.0]),
        (p.m2, [l1, -p.b2, 0.0]),
        (p.m3, [l1, -l2, -p.b3]),
    ];
    let mut me = SMatrix::<f64, 5, 5>::zeros();
    for (m, c) in masses {
        let j = jac(c);
        me += j.transpose() * j * m;
    }
    let j_foot = jac([l1, -l2, -l3]);
    let mut a = SMatrix::<f64, 3, 5>::zeros();
    a.fixed_view_mut::<2, 5>(0, 0).copy_from(&j_foot);
    a[(2, 3)] = J_I[1];
    a[(2, 4)] = J_I[2];
    let dq_minus = SVector::<f64, 5>::new(0.0, 0.0, pre.dtheta[0], pre.dtheta[1], pre.dtheta[2]);
    let mut kkt = SMatrix::<f64, 8, 8>::zeros();
    kkt.fixed_view_mut::<5, 5>(0, 0).copy_from(&me);
    kkt.fixed_view_mut::<5, 3>(0, 5).copy_from(&(-a.transpose()));
    kkt.fixed_view_mut::<3, 5>(5, 0).copy_from(&a);
    let mut rhs = SVector::<f64, 8>::zeros();
    rhs.fixed_rows_mut::<5>(0).copy_from(&(me * dq_minus));
    let sol = kkt.lu().solve(&rhs)?;
    // Relabel: the old swing leg (thigh = shank, locked) is the new stance leg.
    let post = KneedState::new(
        [pre.theta[1], pre.theta[0], pre.theta[0]],
        [sol[3], sol[2], sol[2]],
    );
    Some(KneedHeelStrike {
        post,
        post_locked: VirtualCompass::reduce(&post),
        impulse: Vector2::new(sol[5], sol[6]),
        energy_change: model.kinetic_energy(&post) - model.kinetic_energy(pre),
        trailing_foot_velocity: Vector2::new(sol[0], sol[1]),
    })
}
