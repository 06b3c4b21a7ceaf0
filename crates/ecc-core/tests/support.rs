//! Shared, *independent* oracles for the `ecc-core` integration tests.
//!
//! Nothing here copies the crate's formulas: positions are derived from the geometry of docs/conventions.md
//! (`hip = l e1`, `stance mass = a e1`, `swing mass = hip - b e2`, `swing foot = hip - l e2`,
//! `e(q) = (sin q, cos q)`, `y` up) and every dynamic quantity is built from point masses by
//! Newton/d'Alembert or by numerical differentiation. `mod support;` from each test file.
#![allow(dead_code)]

use ecc_core::prelude::*;
use nalgebra::{Matrix2, Vector2};
use proptest::prelude::*;

pub const G: f64 = 9.81;

/// Proptest configuration: `cases` cases (or `$PROPTEST_CASES` when set, for deeper runs), no
/// regression files written into the source tree.
pub fn cfg(cases: u32) -> ProptestConfig {
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(cases);
    ProptestConfig {
        cases,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

/// `e(q) = (sin q, cos q)`: unit vector foot -> hip of a leg at angle `q` from the vertical.
pub fn e(q: f64) -> Vector2<f64> {
    Vector2::new(q.sin(), q.cos())
}
/// `de/dq`.
pub fn de(q: f64) -> Vector2<f64> {
    Vector2::new(q.cos(), -q.sin())
}

/// 2-D cross product `r x v` (z component, counter-clockwise positive).
pub fn cross(r: Vector2<f64>, v: Vector2<f64>) -> f64 {
    r[0] * v[1] - r[1] * v[0]
}

/// One point of the walker: its mass and its position as `c1 e(theta1) + c2 e(theta2)`.
#[derive(Clone, Copy, Debug)]
pub struct Point {
    pub mass: f64,
    pub c: [f64; 2],
}

/// The three point masses (hip, stance-leg mass, swing-leg mass), from docs/conventions.md.
pub fn points(p: &CompassParams) -> [Point; 3] {
    [
        Point {
            mass: p.m_h,
            c: [p.l, 0.0],
        },
        Point {
            mass: p.m,
            c: [p.a, 0.0],
        },
        Point {
            mass: p.m,
            c: [p.l, -p.b],
        },
    ]
}
/// The massless swing foot.
pub fn swing_foot_point(p: &CompassParams) -> Point {
    Point {
        mass: 0.0,
        c: [p.l, -p.l],
    }
}

impl Point {
    pub fn pos(&self, th: &Vector2<f64>) -> Vector2<f64> {
        e(th[0]) * self.c[0] + e(th[1]) * self.c[1]
    }
    /// Jacobian d(pos)/d(theta), columns per angle.
    pub fn jac(&self, th: &Vector2<f64>) -> Matrix2<f64> {
        let c0 = de(th[0]) * self.c[0];
        let c1 = de(th[1]) * self.c[1];
        Matrix2::new(c0[0], c1[0], c0[1], c1[1])
    }
    pub fn vel(&self, x: &CompassState) -> Vector2<f64> {
        self.jac(&x.theta) * x.dtheta
    }
    /// Acceleration: `sum_k c_k (de(q_k) ddq_k - e(q_k) dq_k^2)`.
    pub fn acc(&self, x: &CompassState, dd: &Vector2<f64>) -> Vector2<f64> {
        let mut a = Vector2::zeros();
        for k in 0..2 {
            a += (de(x.theta[k]) * dd[k] - e(x.theta[k]) * (x.dtheta[k] * x.dtheta[k])) * self.c[k];
        }
        a
    }
}

/// Mass matrix `sum m J^T J`, built from the point masses.
pub fn oracle_mass_matrix(p: &CompassParams, th: &Vector2<f64>) -> Matrix2<f64> {
    let mut mm = Matrix2::zeros();
    for pt in points(p) {
        let j = pt.jac(th);
        mm += j.transpose() * j * pt.mass;
    }
    mm
}

/// Kinetic energy `1/2 sum m |v|^2`.
pub fn oracle_kinetic(p: &CompassParams, x: &CompassState) -> f64 {
    points(p)
        .iter()
        .map(|pt| 0.5 * pt.mass * pt.vel(x).norm_squared())
        .sum()
}
/// Potential energy `g sum m y` (zero at the stance-foot height).
pub fn oracle_potential(p: &CompassParams, th: &Vector2<f64>) -> f64 {
    points(p).iter().map(|pt| p.g * pt.mass * pt.pos(th)[1]).sum()
}
pub fn oracle_energy(p: &CompassParams, x: &CompassState) -> f64 {
    oracle_kinetic(p, x) + oracle_potential(p, &x.theta)
}
/// Linear momentum `sum m v`.
pub fn oracle_momentum(p: &CompassParams, x: &CompassState) -> Vector2<f64> {
    points(p).iter().map(|pt| pt.vel(x) * pt.mass).sum()
}
/// Angular momentum about the point `o` (stance-foot frame), counter-clockwise positive.
pub fn oracle_ang_mom(p: &CompassParams, x: &CompassState, o: &Vector2<f64>) -> f64 {
    points(p)
        .iter()
        .map(|pt| pt.mass * cross(pt.pos(&x.theta) - o, pt.vel(x)))
        .sum()
}

/// Generalized torque of the inputs: the power `u1 dtheta1 + u2 (dtheta1 - dtheta2)` must equal
/// `tau . dtheta` for every `dtheta`, i.e. `tau = [u1 + u2, -u2]` (derived from the power of docs/conventions.md).
pub fn tau_of(u: &Vector2<f64>) -> Vector2<f64> {
    Vector2::new(u[0] + u[1], -u[1])
}

/// Forward dynamics by d'Alembert's principle on the point masses:
/// `sum_i m_i J_i^T (a_i + g y) = tau`, with `a_i = J_i ddq - sum_k c_k e_k dq_k^2`.
pub fn oracle_forward_dynamics(p: &CompassParams, x: &CompassState, u: &Vector2<f64>) -> Vector2<f64> {
    let mut a = Matrix2::zeros();
    let mut b = tau_of(u);
    for pt in points(p) {
        let j = pt.jac(&x.theta);
        a += j.transpose() * j * pt.mass;
        let bias_acc = pt.acc(x, &Vector2::zeros()) + Vector2::new(0.0, p.g);
        b -= j.transpose() * bias_acc * pt.mass;
    }
    a.lu().solve(&b).expect("M is invertible")
}

/// Five-point central difference of a scalar function of one variable (error `O(h^4)`).
pub fn d5<F: Fn(f64) -> f64>(f: F, h: f64) -> f64 {
    (f(-2.0 * h) - 8.0 * f(-h) + 8.0 * f(h) - f(2.0 * h)) / (12.0 * h)
}
/// Five-point central difference of a vector function.
pub fn d5v<F: Fn(f64) -> Vector2<f64>>(f: F, h: f64) -> Vector2<f64> {
    (f(-2.0 * h) - f(-h) * 8.0 + f(h) * 8.0 - f(2.0 * h)) / (12.0 * h)
}
/// Five-point central difference of a matrix function.
pub fn d5m<F: Fn(f64) -> Matrix2<f64>>(f: F, h: f64) -> Matrix2<f64> {
    (f(-2.0 * h) - f(-h) * 8.0 + f(h) * 8.0 - f(2.0 * h)) / (12.0 * h)
}

/// The state advanced by `s` along the first-order flow `(dtheta, ddtheta)`: its derivative in `s`
/// at `s = 0` is the time derivative along the motion (chain rule).
pub fn along(x: &CompassState, dd: &Vector2<f64>, s: f64) -> CompassState {
    CompassState {
        theta: x.theta + x.dtheta * s,
        dtheta: x.dtheta + dd * s,
    }
}

/// Step for differentiating along the flow: small against every rate in the state.
pub fn flow_step(x: &CompassState, dd: &Vector2<f64>, base: f64) -> f64 {
    let rate = 1.0f64.max(x.dtheta.amax()).max(dd.amax().sqrt());
    base / rate
}

/// Classical RK4 step of `dx/dt = f(t, x)`.
pub fn rk4<F: Fn(f64, &CompassState) -> Vector2<f64>>(
    f: &F,
    t: f64,
    x: &CompassState,
    h: f64,
) -> CompassState {
    let deriv = |t: f64, y: &CompassState| (y.dtheta, f(t, y));
    let shift = |y: &CompassState, k: &(Vector2<f64>, Vector2<f64>), s: f64| CompassState {
        theta: y.theta + k.0 * s,
        dtheta: y.dtheta + k.1 * s,
    };
    let k1 = deriv(t, x);
    let k2 = deriv(t + 0.5 * h, &shift(x, &k1, 0.5 * h));
    let k3 = deriv(t + 0.5 * h, &shift(x, &k2, 0.5 * h));
    let k4 = deriv(t + h, &shift(x, &k3, h));
    CompassState {
        theta: x.theta + (k1.0 + k2.0 * 2.0 + k3.0 * 2.0 + k4.0) * (h / 6.0),
        dtheta: x.dtheta + (k1.1 + k2.1 * 2.0 + k3.1 * 2.0 + k4.1) * (h / 6.0),
    }
}

/// `|a - b| <= tol`, with a message.
#[track_caller]
pub fn assert_close(a: f64, b: f64, tol: f64, what: &str) {
    assert!(
        (a - b).abs() <= tol && a.is_finite() == b.is_finite(),
        "{what}: {a:e} vs {b:e} (diff {:e} > tol {tol:e})",
        (a - b).abs()
    );
}
#[track_caller]
pub fn assert_close_v(a: &Vector2<f64>, b: &Vector2<f64>, tol: f64, what: &str) {
    assert!(
        (a - b).amax() <= tol,
        "{what}: {a:?} vs {b:?} (diff {:e} > tol {tol:e})",
        (a - b).amax()
    );
}

// ---------------------------------------------------------------------------------------------
// Strategies.

/// Random valid physical parameters (`l = a + b` exactly by construction), any slope in range.
pub fn params_strategy() -> impl Strategy<Value = CompassParams> {
    (
        0.3f64..20.0,
        0.05f64..8.0,
        0.05f64..1.2,
        0.05f64..1.2,
        2.0f64..20.0,
        -0.3f64..0.3,
    )
        .prop_map(|(m_h, m, a, b, g, phi)| CompassParams {
            m_h,
            m,
            a,
            b,
            l: a + b,
            g,
            phi,
        })
}

/// Walker-sized machines (legs 0.4–1.2 m, Earth gravity) for long integrations, where a tiny,
/// high-gravity machine would fall and spin within the test's 0.3 s and need a smaller step.
pub fn walker_params() -> impl Strategy<Value = CompassParams> {
    (0.5f64..20.0, 0.1f64..8.0, 0.2f64..0.6, 0.2f64..0.6).prop_map(|(m_h, m, a, b)| CompassParams {
        m_h,
        m,
        a,
        b,
        l: a + b,
        g: G,
        phi: 0.0,
    })
}

/// Table 1 and Goswami's machines and random ones.
pub fn any_params() -> impl Strategy<Value = CompassParams> {
    prop_oneof![
        1 => Just(CompassParams::table1()),
        1 => Just(CompassParams::goswami()),
        1 => (-0.3f64..0.3).prop_map(|phi| CompassParams::table1().with_slope(phi)),
        4 => params_strategy(),
    ]
}

pub fn angles() -> impl Strategy<Value = Vector2<f64>> {
    (-1.3f64..1.3, -1.3f64..1.3).prop_map(|(a, b)| Vector2::new(a, b))
}
pub fn rates() -> impl Strategy<Value = Vector2<f64>> {
    (-5.0f64..5.0, -5.0f64..5.0).prop_map(|(a, b)| Vector2::new(a, b))
}
pub fn state() -> impl Strategy<Value = CompassState> {
    (angles(), rates()).prop_map(|(theta, dtheta)| CompassState { theta, dtheta })
}
pub fn inputs() -> impl Strategy<Value = Vector2<f64>> {
    (-20.0f64..20.0, -20.0f64..20.0).prop_map(|(a, b)| Vector2::new(a, b))
}

pub fn model(p: CompassParams) -> CompassModel {
    CompassModel::new(p).expect("valid parameters")
}
pub fn table1() -> CompassModel {
    model(CompassParams::table1())
}
