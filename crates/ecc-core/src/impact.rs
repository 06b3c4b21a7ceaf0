//! Heel strike: the inelastic, non-slipping impact of the swing foot with the ground
//! (Eqs. 4–6), with the relabelling of the legs.
//!
//! Two implementations with the same result, kept side by side on purpose (they test each other):
//! - [`heel_strike`]: the paper's closed form `Q⁺(alpha) dtheta⁺ = Q⁻(alpha) dtheta⁻` — angular
//!   momentum of the whole walker about the impact point and of the trailing leg about the hip are
//!   conserved;
//! - [`heel_strike_impulse`]: a floating-base impulse balance `Me (dq⁺ - dq⁻) = Jᵀ F`, `J dq⁺ = 0`,
//!   which also yields the trailing foot's velocity without assuming that it lifts off.

use crate::math::cos;
use crate::model::compass::CompassModel;
use crate::state::CompassState;
use nalgebra::{Matrix2, Matrix2x4, Matrix4, Matrix6, Vector2, Vector4, Vector6};

/// Result of a heel strike.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeelStrike {
    /// State just after impact, legs relabelled: `theta⁺ = [theta2⁻, theta1⁻]`.
    pub post: CompassState,
    /// Impulse of the ground on the walker at the new stance foot, world frame `(x, y)`, N·s.
    pub impulse: Vector2<f64>,
    /// Kinetic-energy change `K⁺ - K⁻` (J, `<= 0`). The configuration does not move during the
    /// impact, so this is the mechanical-energy loss; on a slope the potential referred to the
    /// stance foot also shifts by the height difference of the two feet (a change of reference,
    /// not a loss).
    pub energy_change: f64,
    /// Velocity of the trailing (old stance) foot just after impact, world frame, m/s.
    pub trailing_foot_velocity: Vector2<f64>,
}

impl HeelStrike {
    /// Whether the trailing foot leaves the ground: it moves up (`vy > 0`) and the ground pushes,
    /// not pulls, at the new stance foot (`impulse.y > 0`). When false, the single-impact model
    /// (no double support) does not hold for this state.
    pub fn trailing_foot_lifts_off(&self) -> bool {
        self.trailing_foot_velocity[1] > 0.0 && self.impulse[1] > 0.0
    }
}

/// `Q⁺(alpha)` of Eq. 5.
pub fn q_plus(model: &CompassModel, alpha: f64) -> Matrix2<f64> {
    let p = model.params();
    let (m_h, m, a, b, l) = (p.m_h, p.m, p.a, p.b, p.l);
    let c = cos(2.0 * alpha);
    Matrix2::new(
        m_h * l * l + m * a * a + m * l * (l - b * c),
        m * b * (b - l * c),
        -m * b * l * c,
        m * b * b,
    )
}

/// `Q⁻(alpha)` of Eq. 5.
pub fn q_minus(model: &CompassModel, alpha: f64) -> Matrix2<f64> {
    let p = model.params();
    let (m_h, m, a, b, l) = (p.m_h, p.m, p.a, p.b, p.l);
    let c = cos(2.0 * alpha);
    Matrix2::new(
        (m_h * l * l + 2.0 * m * a * l) * c - m * a * b,
        -m * a * b,
        -m * a * b,
        0.0,
    )
}

/// Heel-strike reset map by the paper's Eq. 4: `dtheta⁺ = Q⁺(alpha)⁻¹ Q⁻(alpha) dtheta⁻`,
/// `alpha = (theta1⁻ - theta2⁻)/2` (Eq. 6), then relabelling `theta⁺ = [theta2⁻, theta1⁻]`.
///
/// `det Q⁺ = m b² (m_h l² + m a²) + m² b² l² sin²(2 alpha) > 0`, so this is defined for any state.
/// Real-time safe.
pub fn heel_strike(model: &CompassModel, pre: &CompassState) -> HeelStrike {
    let alpha = pre.alpha();
    let qp = q_plus(model, alpha);
    let rhs = q_minus(model, alpha) * pre.dtheta;
    let det = qp[(0, 0)] * qp[(1, 1)] - qp[(0, 1)] * qp[(1, 0)];
    let dtheta = Vector2::new(
        (qp[(1, 1)] * rhs[0] - qp[(0, 1)] * rhs[1]) / det,
        (qp[(0, 0)] * rhs[1] - qp[(1, 0)] * rhs[0]) / det,
    );
    let post = CompassState {
        theta: Vector2::new(pre.theta[1], pre.theta[0]),
        dtheta,
    };
    // No impulse acts at the trailing foot, so the ground's impulse is the jump of linear momentum.
    let impulse = model.linear_momentum(&post) - model.linear_momentum(pre);
    HeelStrike {
        post,
        impulse,
        energy_change: model.kinetic_energy(&post) - model.kinetic_energy(pre),
        trailing_foot_velocity: model.velocities(&post).swing_foot,
    }
}

/// Heel-strike reset map by a floating-base impulse balance (the oracle for [`heel_strike`]).
///
/// Coordinates `q = (x0, y0, theta1, theta2)` with `(x0, y0)` the old stance foot. The old stance
/// foot is released, the swing foot receives the impulse `F` and stops:
/// `[[Me, -Jᵀ], [J, 0]] [dq⁺; F] = [Me dq⁻; 0]`, `J = d(swing foot)/dq`. Solved by LU on the 6×6
/// system; `None` only if the system is singular (it is not for a valid model).
pub fn heel_strike_impulse(model: &CompassModel, pre: &CompassState) -> Option<HeelStrike> {
    let p = model.params();
    let (m_h, m, a, b, l) = (p.m_h, p.m, p.a, p.b, p.l);
    let (s1, c1) = crate::math::sin_cos(pre.theta[0]);
    let (s2, c2) = crate::math::sin_cos(pre.theta[1]);
    let (n1, n2) = (Vector2::new(c1, -s1), Vector2::new(c2, -s2));
    // Point Jacobians d(point)/dq for a point `p0 + r1 e1 - r2 e2`.
    let jac = |r1: f64, r2: f64| -> Matrix2x4<f64> {
        Matrix2x4::new(
            1.0,
            0.0,
            r1 * n1[0],
            -r2 * n2[0],
            0.0,
            1.0,
            r1 * n1[1],
            -r2 * n2[1],
        )
    };
    let (j_hip, j_st, j_sw, j_foot) = (jac(l, 0.0), jac(a, 0.0), jac(l, b), jac(l, l));
    let me: Matrix4<f64> =
        j_hip.transpose() * j_hip * m_h + j_st.transpose() * j_st * m + j_sw.transpose() * j_sw * m;
    let dq_minus = Vector4::new(0.0, 0.0, pre.dtheta[0], pre.dtheta[1]);
    let mut kkt = Matrix6::zeros();
    kkt.fixed_view_mut::<4, 4>(0, 0).copy_from(&me);
    kkt.fixed_view_mut::<4, 2>(0, 4).copy_from(&(-j_foot.transpose()));
    kkt.fixed_view_mut::<2, 4>(4, 0).copy_from(&j_foot);
    let mut rhs = Vector6::zeros();
    rhs.fixed_rows_mut::<4>(0).copy_from(&(me * dq_minus));
    let sol = kkt.lu().solve(&rhs)?;
    let post = CompassState {
        theta: Vector2::new(pre.theta[1], pre.theta[0]),
        dtheta: Vector2::new(sol[3], sol[2]),
    };
    Some(HeelStrike {
        post,
        impulse: Vector2::new(sol[4], sol[5]),
        energy_change: model.kinetic_energy(&post) - model.kinetic_energy(pre),
        trailing_foot_velocity: Vector2::new(sol[0], sol[1]),
    })
}
