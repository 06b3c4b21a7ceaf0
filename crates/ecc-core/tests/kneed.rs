//! The kneed biped (§6) against independent oracles: point-mass geometry from docs/conventions.md (nothing
//! here copies the crate's formulas), d'Alembert's principle, numerical differentiation, angular
//! momenta of the point masses through the impacts, and a KKT solve of the locked constraint.
//!
//! Point positions, stance foot at the origin, `e(q) = (sin q, cos q)`, `y` up:
//! hip `l1 e1`; stance shank mass `a3 e1`; stance thigh mass `(l3 + a2) e1`; swing thigh mass
//! `l1 e1 - b2 e2`; swing shank mass `l1 e1 - l2 e2 - b3 e3`; swing foot `l1 e1 - l2 e2 - l3 e3`.

mod support;

use ecc_core::control::{Limits, Passive, Status};
use ecc_core::error::ParamErrorKind;
use ecc_core::kneed::impact::{q_minus, q_plus};
use ecc_core::kneed::{
    heel_strike, heel_strike_impulse, knee_strike, knee_strike_energy_change, knee_strike_impulse,
    KneedController, KneedEcc, VirtualCompass,
};
use ecc_core::model::kneed::{KneedModel, KneedParams, KneedState, J_I, S};
use ecc_core::rk4::rk4_step;
use ecc_core::state::CompassState;
use nalgebra::{Matrix2, Matrix2x3, Matrix3, SMatrix, SVector, Vector2, Vector3};
use proptest::prelude::*;
use support::{assert_close, cfg, cross, d5};

// ---------------------------------------------------------------------------------------------
// Oracles.

fn e(q: f64) -> Vector2<f64> {
    Vector2::new(q.sin(), q.cos())
}
fn de(q: f64) -> Vector2<f64> {
    Vector2::new(q.cos(), -q.sin())
}

/// A point `c1 e1 + c2 e2 + c3 e3` with its mass.
#[derive(Clone, Copy)]
struct Pt {
    mass: f64,
    c: [f64; 3],
}

impl Pt {
    fn pos(&self, th: &Vector3<f64>) -> Vector2<f64> {
        (0..3).map(|k| e(th[k]) * self.c[k]).sum()
    }
    fn jac(&self, th: &Vector3<f64>) -> Matrix2x3<f64> {
        let mut j = Matrix2x3::zeros();
        for k in 0..3 {
            j.set_column(k, &(de(th[k]) * self.c[k]));
        }
        j
    }
    fn vel(&self, x: &KneedState) -> Vector2<f64> {
        self.jac(&x.theta) * x.dtheta
    }
    fn acc(&self, x: &KneedState, dd: &Vector3<f64>) -> Vector2<f64> {
        (0..3)
            .map(|k| (de(x.theta[k]) * dd[k] - e(x.theta[k]) * x.dtheta[k].powi(2)) * self.c[k])
            .sum()
    }
}

/// Lengths from the parameters, by hand.
fn lengths(p: &KneedParams) -> (f64, f64, f64) {
    let (l2, l3) = (p.a2 + p.b2, p.a3 + p.b3);
    (l2 + l3, l2, l3)
}

/// `[hip, stance shank, stance thigh, swing thigh, swing shank]`.
fn masses(p: &KneedParams) -> [Pt; 5] {
    let (l1, l2, l3) = lengths(p);
    [
        Pt {
            mass: p.m_h,
            c: [l1, 0.0, 0.0],
        },
        Pt {
            mass: p.m3,
            c: [p.a3, 0.0, 0.0],
        },
        Pt {
            mass: p.m2,
            c: [l3 + p.a2, 0.0, 0.0],
        },
        Pt {
            mass: p.m2,
            c: [l1, -p.b2, 0.0],
        },
        Pt {
            mass: p.m3,
            c: [l1, -l2, -p.b3],
        },
    ]
}
fn swing_foot(p: &KneedParams) -> Pt {
    let (l1, l2, l3) = lengths(p);
    Pt {
        mass: 0.0,
        c: [l1, -l2, -l3],
    }
}
fn hip(p: &KneedParams) -> Pt {
    masses(p)[0]
}

fn oracle_m(p: &KneedParams, th: &Vector3<f64>) -> Matrix3<f64> {
    masses(p)
        .iter()
        .map(|pt| pt.jac(th).transpose() * pt.jac(th) * pt.mass)
        .sum()
}
fn oracle_kinetic(p: &KneedParams, x: &KneedState) -> f64 {
    masses(p)
        .iter()
        .map(|pt| 0.5 * pt.mass * pt.vel(x).norm_squared())
        .sum()
}
fn oracle_potential(p: &KneedParams, th: &Vector3<f64>) -> f64 {
    masses(p).iter().map(|pt| p.g * pt.mass * pt.pos(th)[1]).sum()
}
fn oracle_energy(p: &KneedParams, x: &KneedState) -> f64 {
    oracle_kinetic(p, x) + oracle_potential(p, &x.theta)
}
/// Angular momentum (counter-clockwise) about `o` of the masses selected by `which`.
fn oracle_ang_mom(p: &KneedParams, x: &KneedState, o: &Vector2<f64>, which: &[usize]) -> f64 {
    let ms = masses(p);
    which
        .iter()
        .map(|&i| ms[i].mass * cross(ms[i].pos(&x.theta) - o, ms[i].vel(x)))
        .sum()
}
const ALL: [usize; 5] = [0, 1, 2, 3, 4];
const STANCE_LEG: [usize; 2] = [1, 2];
const SWING_LEG: [usize; 2] = [3, 4];

/// Generalized torque of the inputs from the power `u1 dtheta1 + u2 (dtheta1 - dtheta2)`.
fn tau_of(u: &Vector2<f64>) -> Vector3<f64> {
    Vector3::new(u[0] + u[1], -u[1], 0.0)
}

/// d'Alembert: `Σ m Jᵀ (a + g ŷ) = tau`, `a = J ddq + a(ddq = 0)`.
fn oracle_forward(p: &KneedParams, x: &KneedState, u: &Vector2<f64>) -> Vector3<f64> {
    let mut a = Matrix3::zeros();
    let mut b = tau_of(u);
    for pt in masses(p) {
        let j = pt.jac(&x.theta);
        a += j.transpose() * j * pt.mass;
        b -= j.transpose() * (pt.acc(x, &Vector3::zeros()) + Vector2::new(0.0, p.g)) * pt.mass;
    }
    a.lu().solve(&b).unwrap()
}

fn along(x: &KneedState, dd: &Vector3<f64>, s: f64) -> KneedState {
    KneedState {
        theta: x.theta + x.dtheta * s + dd * (0.5 * s * s),
        dtheta: x.dtheta + dd * s,
    }
}
fn flow_step(x: &KneedState, dd: &Vector3<f64>) -> f64 {
    1e-3 / 1.0f64.max(x.dtheta.amax()).max(dd.amax().sqrt())
}

#[track_caller]
fn close_v<const R: usize, const C: usize>(
    a: &SMatrix<f64, R, C>,
    b: &SMatrix<f64, R, C>,
    tol: f64,
    what: &str,
) {
    assert!(
        (a - b).amax() <= tol,
        "{what}: {a:?} vs {b:?} (diff {:e} > {tol:e})",
        (a - b).amax()
    );
}

// ---------------------------------------------------------------------------------------------
// Strategies.

fn random_params() -> impl Strategy<Value = KneedParams> {
    (
        (0.3f64..20.0, 0.05f64..8.0, 0.05f64..8.0),
        (0.05f64..0.8, 0.05f64..0.8, 0.05f64..0.8, 0.05f64..0.8),
        (2.0f64..20.0, -0.3f64..0.3),
    )
        .prop_map(|((m_h, m2, m3), (a2, b2, a3, b3), (g, phi))| KneedParams {
            m_h,
            m2,
            m3,
            a2,
            b2,
            a3,
            b3,
            g,
            phi,
        })
}
fn any_params() -> impl Strategy<Value = KneedParams> {
    prop_oneof![1 => Just(KneedParams::table2()), 4 => random_params()]
}
/// Walker-sized machines for integrations.
fn walker_params() -> impl Strategy<Value = KneedParams> {
    (
        (1.0f64..20.0, 0.3f64..6.0, 0.3f64..6.0),
        (0.15f64..0.4, 0.15f64..0.4, 0.15f64..0.4, 0.15f64..0.4),
    )
        .prop_map(|((m_h, m2, m3), (a2, b2, a3, b3))| KneedParams {
            m_h,
            m2,
            m3,
            a2,
            b2,
            a3,
            b3,
            ..KneedParams::table2()
        })
}
fn state() -> impl Strategy<Value = KneedState> {
    (
        [-1.3f64..1.3, -1.3f64..1.3, -1.3f64..1.3],
        [-5.0f64..5.0, -5.0f64..5.0, -5.0f64..5.0],
    )
        .prop_map(|(t, d)| KneedState::new(t, d))
}
fn inputs() -> impl Strategy<Value = Vector2<f64>> {
    (-20.0f64..20.0, -20.0f64..20.0).prop_map(|(a, b)| Vector2::new(a, b))
}
fn model(p: KneedParams) -> KneedModel {
    KneedModel::new(p).expect("valid parameters")
}
/// Force scale for relative tolerances on generalized forces.
fn scale(p: &KneedParams, x: &KneedState) -> f64 {
    let (l1, ..) = lengths(p);
    (p.m_h + 2.0 * (p.m2 + p.m3)) * l1 * (l1 * (1.0 + x.dtheta.norm_squared()) + p.g)
}

// ---------------------------------------------------------------------------------------------
// Parameters.

#[test]
fn table2_preset_is_the_printed_table() {
    let m = model(KneedParams::table2());
    let p = m.params();
    assert_eq!((p.m_h, p.m2, p.m3), (10.0, 3.0, 2.0));
    assert_eq!((p.a2, p.b2, p.a3, p.b3), (0.20, 0.30, 0.25, 0.25));
    // The derived rows of Table 2.
    assert_close(m.m1(), 5.0, 1e-15, "m1");
    assert_close(m.inertia(), 0.243, 1e-15, "I");
    assert_close(m.a1(), 0.52, 1e-15, "a1");
    assert_close(m.b1(), 0.48, 1e-15, "b1");
    assert_close(m.l1(), 1.00, 1e-15, "l1");
    assert_close(m.l2(), 0.50, 1e-15, "l2");
    assert_close(m.l3(), 0.50, 1e-15, "l3");
    // a1 and I are the straight leg's two masses seen as one rigid body.
    let th = Vector3::new(0.3, 0.3, 0.3);
    let pts = masses(p);
    let com = (pts[1].pos(&th) * p.m3 + pts[2].pos(&th) * p.m2) / m.m1();
    assert_close(com.norm(), m.a1(), 1e-15, "stance CoM");
    let i_c = p.m3 * (pts[1].pos(&th) - com).norm_squared() + p.m2 * (pts[2].pos(&th) - com).norm_squared();
    assert_close(i_c, m.inertia(), 1e-15, "I about the CoM");
}

#[test]
fn invalid_parameters_name_the_field() {
    for (field, v, kind) in [
        ("m_h", -1.0, ParamErrorKind::NotPositive),
        ("m2", 0.0, ParamErrorKind::NotPositive),
        ("b3", f64::NAN, ParamErrorKind::NonFinite),
        ("a2", f64::INFINITY, ParamErrorKind::NonFinite),
        ("phi", 0.5, ParamErrorKind::OutOfRange),
        ("g", 1e3, ParamErrorKind::OutOfRange),
    ] {
        let mut p = KneedParams::table2();
        assert!(p.set(field, v));
        let e = KneedModel::new(p).unwrap_err();
        assert_eq!((e.field, e.kind), (field, kind), "{field} = {v}");
        assert!(e.to_string().contains(field));
    }
    let mut p = KneedParams::table2();
    assert!(!p.set("l1", 1.0), "derived quantities are not parameters");
    assert_eq!(p.get("nope"), None);
    for s in KneedParams::SPECS {
        assert_eq!(p.get(s.name), Some(s.default), "{}", s.name);
    }
    let e = VirtualCompass::new(&model(KneedParams::table2()), f64::NAN).unwrap_err();
    assert_eq!(e.field, "knee_angle");
}

// ---------------------------------------------------------------------------------------------
// 3-link model identities.

proptest! {
    #![proptest_config(cfg(256))]

    #[test]
    fn kinematics_match_point_geometry(p in any_params(), x in state()) {
        let m = model(p);
        let k = m.kinematics(&x.theta);
        let v = m.velocities(&x);
        let pts = masses(&p);
        let tol = 1e-14 * 4.0;
        close_v(&k.hip, &pts[0].pos(&x.theta), tol, "hip");
        close_v(&k.stance_shank_mass, &pts[1].pos(&x.theta), tol, "stance shank");
        close_v(&k.stance_thigh_mass, &pts[2].pos(&x.theta), tol, "stance thigh");
        close_v(&k.swing_thigh_mass, &pts[3].pos(&x.theta), tol, "swing thigh");
        close_v(&k.swing_shank_mass, &pts[4].pos(&x.theta), tol, "swing shank");
        close_v(&k.swing_foot, &swing_foot(&p).pos(&x.theta), tol, "swing foot");
        let (l1, l2, _) = lengths(&p);
        close_v(&k.swing_knee, &(e(x.theta[0]) * l1 - e(x.theta[1]) * l2), tol, "swing knee");
        let mt: f64 = pts.iter().map(|q| q.mass).sum();
        let com: Vector2<f64> = pts.iter().map(|q| q.pos(&x.theta) * q.mass).sum::<Vector2<f64>>() / mt;
        close_v(&k.com, &com, tol, "com");
        assert_close(m.x_g(&x.theta), com[0], tol, "X_g");
        let vt = tol * x.dtheta.amax().max(1.0);
        close_v(&v.swing_foot, &swing_foot(&p).vel(&x), vt, "swing foot velocity");
        close_v(&v.swing_shank_mass, &pts[4].vel(&x), vt, "swing shank velocity");
        close_v(&v.com, &(pts.iter().map(|q| q.vel(&x) * q.mass).sum::<Vector2<f64>>() / mt), vt, "com velocity");
        let dd = m.forward_dynamics(&x, &Vector2::new(0.3, -0.2));
        let a = m.accelerations(&x, &dd);
        let at = 1e-13 * (x.dtheta.norm_squared() + dd.amax() + 1.0);
        close_v(&a.swing_foot, &swing_foot(&p).acc(&x, &dd), at, "swing foot acceleration");
        close_v(&a.hip, &pts[0].acc(&x, &dd), at, "hip acceleration");
    }

    #[test]
    fn mass_matrix_is_the_point_mass_gram_matrix_and_spd(p in any_params(), x in state()) {
        let m = model(p);
        let mm = m.mass_matrix(&x.theta);
        prop_assert_eq!(mm, mm.transpose());
        let sc = oracle_m(&p, &Vector3::zeros()).amax();
        close_v(&mm, &oracle_m(&p, &x.theta), 1e-14 * sc, "M");
        let ev = mm.symmetric_eigenvalues();
        prop_assert!(ev.min() > 0.0, "M not positive definite: {:?}", ev);
        prop_assert!(mm.cholesky().is_some());
    }

    #[test]
    fn energies_are_point_mass_energies(p in any_params(), x in state()) {
        let m = model(p);
        let sc = scale(&p, &x);
        assert_close(m.kinetic_energy(&x), oracle_kinetic(&p, &x), 1e-14 * sc, "kinetic");
        assert_close(m.potential_energy(&x.theta), oracle_potential(&p, &x.theta), 1e-14 * sc, "potential");
        assert_close(m.energy(&x), oracle_energy(&p, &x), 1e-14 * sc, "energy");
        // Momenta too.
        let o = Vector2::new(0.1, -0.2);
        assert_close(m.angular_momentum_about(&x, &o), oracle_ang_mom(&p, &x, &o, &ALL), 1e-13 * sc, "L");
    }

    #[test]
    fn dm_dt_minus_2c_is_skew(p in any_params(), x in state()) {
        let m = model(p);
        let h = 1e-3 / x.dtheta.amax().max(1.0);
        let mut dm = Matrix3::zeros();
        for i in 0..3 {
            for j in 0..3 {
                dm[(i, j)] = d5(|s| m.mass_matrix(&(x.theta + x.dtheta * s))[(i, j)], h);
            }
        }
        let n = dm - m.coriolis(&x.theta, &x.dtheta) * 2.0;
        let sc = oracle_m(&p, &Vector3::zeros()).amax() * x.dtheta.amax().max(1.0);
        close_v(&(n + n.transpose()), &Matrix3::zeros(), 1e-8 * sc, "dM/dt - 2C + its transpose");
        // And C dtheta is the Christoffel form: dM/dt dtheta - ½ ∂(dthetaᵀ M dtheta)/∂theta.
        let grad = Vector3::from_fn(|k, _| {
            d5(|s| {
                let mut th = x.theta;
                th[k] += s;
                0.5 * x.dtheta.dot(&(m.mass_matrix(&th) * x.dtheta))
            }, 1e-3)
        });
        let cw = dm * x.dtheta - grad;
        close_v(&(m.coriolis(&x.theta, &x.dtheta) * x.dtheta), &cw, 1e-8 * sc * x.dtheta.amax().max(1.0), "C dtheta");
    }

    #[test]
    fn gravity_is_the_gradient_of_the_potential(p in any_params(), x in state()) {
        let m = model(p);
        let g = m.gravity(&x.theta);
        let fd = Vector3::from_fn(|k, _| d5(|s| {
            let mut th = x.theta;
            th[k] += s;
            oracle_potential(&p, &th)
        }, 1e-3));
        close_v(&g, &fd, 1e-9 * scale(&p, &x), "g(theta)");
    }

    #[test]
    fn forward_dynamics_is_dalembert(p in any_params(), x in state(), u in inputs()) {
        let m = model(p);
        let dd = m.forward_dynamics(&x, &u);
        let oracle = oracle_forward(&p, &x, &u);
        let sc = 1.0 + oracle.amax();
        close_v(&dd, &oracle, 1e-9 * sc, "ddtheta");
        // Inverse dynamics inverts it, and the knee gets no torque (passive knee, Eq. 39).
        let tau = m.inverse_dynamics(&x, &dd);
        close_v(&tau, &(S * u), 1e-10 * (scale(&p, &x) + u.amax()), "tau = S u");
        close_v(&(S * u), &KneedModel::torque_of_inputs(&u), 0.0, "S");
    }

    #[test]
    fn power_identity_de_dt_is_dthetat_s_u(p in any_params(), x in state(), u in inputs()) {
        let m = model(p);
        let dd = m.forward_dynamics(&x, &u);
        let h = flow_step(&x, &dd);
        let de_dt = d5(|s| oracle_energy(&p, &along(&x, &dd, s)), h);
        let power = x.dtheta.dot(&(S * u));
        let sc = scale(&p, &x) * (1.0 + x.dtheta.amax()) + u.amax() * x.dtheta.amax();
        assert_close(de_dt, power, 1e-7 * sc, "dE/dt vs dthetaᵀ S u");
        assert_close(m.power(&x, &u), power, 1e-12 * (1.0 + power.abs()), "Eq. 40");
    }

    #[test]
    fn ground_reaction_is_momentum_rate_plus_weight(p in any_params(), x in state(), u in inputs()) {
        let m = model(p);
        let dd = m.forward_dynamics(&x, &u);
        let r = m.ground_reaction(&x, &dd);
        let acc: Vector2<f64> = masses(&p).iter().map(|q| q.acc(&x, &dd) * q.mass).sum();
        let w = acc + Vector2::new(0.0, m.total_mass() * p.g);
        close_v(&r.world, &w, 1e-10 * (1.0 + w.amax()), "R");
        let (s, c) = p.phi.sin_cos();
        assert_close(r.r_n, w[0] * s + w[1] * c, 1e-10 * (1.0 + w.amax()), "R_n");
    }
}

// ---------------------------------------------------------------------------------------------
// Passive swing conserves energy (3-link and locked).

fn integrate<const N: usize>(
    f: impl Fn(&SVector<f64, N>) -> SVector<f64, N>,
    x: SVector<f64, N>,
    h: f64,
    n: usize,
) -> Vec<SVector<f64, N>> {
    let mut out = vec![x];
    let mut g = |_t: f64, y: &SVector<f64, N>| f(y);
    let mut y = x;
    for i in 0..n {
        y = rk4_step(&mut g, i as f64 * h, &y, h);
        out.push(y);
    }
    out
}

proptest! {
    #![proptest_config(cfg(24))]

    #[test]
    fn energy_is_conserved_in_an_unactuated_3_link_swing(
        p in walker_params(),
        th in [-0.4f64..0.4, -0.4f64..0.4, -0.4f64..0.4],
        w in [-1.5f64..1.5, -1.5f64..1.5, -1.5f64..1.5],
    ) {
        let m = model(p);
        let x0 = KneedState::new(th, w);
        let f = |v: &SVector<f64, 6>| {
            let s = KneedState::from_vector(v);
            let dd = m.forward_dynamics(&s, &Vector2::zeros());
            SVector::<f64, 6>::new(v[3], v[4], v[5], dd[0], dd[1], dd[2])
        };
        let e0 = oracle_energy(&p, &x0);
        let drift = |h: f64, n: usize| {
            integrate(f, x0.to_vector(), h, n)
                .iter()
                .map(|v| (oracle_energy(&p, &KneedState::from_vector(v)) - e0).abs())
                .fold(0.0, f64::max)
        };
        let (d, tol) = (drift(2e-4, 1500), 1e-9 * scale(&p, &x0));
        // Short, light-thighed legs whip the shank fast enough that RK4's own error passes the
        // tolerance (1.7e-7 J against 2.9e-8 once, legs of 0.15 m, m2 = 0.3, m3 = 4): then the
        // drift must be the integrator's, falling at its fourth order with the step (1/16 when
        // halved; 1/8 allows for the chaotic swing's own change), not the model's.
        if d >= tol {
            let half = drift(1e-4, 3000);
            prop_assert!(half < d / 8.0, "3-link passive swing drift {:e} J, {:e} J at half the step", d, half);
        }
    }

    #[test]
    fn energy_is_conserved_in_an_unactuated_locked_swing(
        p in walker_params(),
        delta in 0.0f64..1.2,
        th in [-0.4f64..0.4, -0.4f64..0.4],
        w in [-1.5f64..1.5, -1.5f64..1.5],
    ) {
        let m = model(p);
        let vc = VirtualCompass::new(&m, delta).unwrap();
        let x0 = CompassState::new(th, w);
        let traj = integrate(|v| {
            let s = CompassState::from_vector(v);
            let dd = vc.forward_dynamics(&s, &Vector2::zeros());
            SVector::<f64, 4>::new(v[2], v[3], dd[0], dd[1])
        }, x0.to_vector(), 2e-4, 1500);
        let e0 = oracle_energy(&p, &vc.embed(&x0));
        let drift = traj.iter().map(|v| (oracle_energy(&p, &vc.embed(&CompassState::from_vector(v))) - e0).abs()).fold(0.0, f64::max);
        prop_assert!(drift < 1e-9 * scale(&p, &vc.embed(&x0)), "locked passive swing drift {:e} J", drift);
    }
}

// ---------------------------------------------------------------------------------------------
// The locked model is the 3-link model under the lock.

/// `T`: the velocities the lock allows, `dtheta = T [dtheta1, dtheta2]`.
fn t_lock() -> SMatrix<f64, 3, 2> {
    SMatrix::<f64, 3, 2>::new(1.0, 0.0, 0.0, 1.0, 0.0, 1.0)
}

proptest! {
    #![proptest_config(cfg(256))]

    #[test]
    fn straight_locked_model_is_the_virtual_compass_of_table_2(p in any_params(), th in [-1.3f64..1.3, -1.3f64..1.3], w in [-5.0f64..5.0, -5.0f64..5.0]) {
        let m = model(p);
        let vc = VirtualCompass::straight(&m);
        let x2 = CompassState::new(th, w);
        let x3 = vc.embed(&x2);
        prop_assert_eq!(x3.theta[2], x3.theta[1]);
        // Against the 3-link model with theta2 = theta3...
        let t = t_lock();
        let sc = oracle_m(&p, &Vector3::zeros()).amax();
        close_v(&vc.mass_matrix(&x2.theta), &(t.transpose() * m.mass_matrix(&x3.theta) * t), 1e-14 * sc, "M");
        close_v(&vc.gravity(&x2.theta), &(t.transpose() * m.gravity(&x3.theta)), 1e-13 * sc * p.g, "g");
        let es = scale(&p, &x3);
        assert_close(vc.energy(&x2), m.energy(&x3), 1e-14 * es, "E");
        assert_close(vc.kinetic_energy(&x2), oracle_kinetic(&p, &x3), 1e-14 * es, "K");
        assert_close(vc.potential_energy(&x2.theta), oracle_potential(&p, &x3.theta), 1e-14 * es, "P");
        // ...and against the rigid-leg compass written with Table 2's a1, b1, I.
        let (m1, a1, b1, i, l1) = (p.m2 + p.m3, m.a1(), m.b1(), m.inertia(), lengths(&p).0);
        let c = (th[0] - th[1]).cos();
        let mm = Matrix2::new(i + m1 * a1 * a1 + (p.m_h + m1) * l1 * l1, -m1 * l1 * b1 * c, -m1 * l1 * b1 * c, i + m1 * b1 * b1);
        close_v(&vc.mass_matrix(&x2.theta), &mm, 1e-14 * sc, "M (rigid legs)");
        let pe = p.g * ((m1 * a1 + (p.m_h + m1) * l1) * th[0].cos() - m1 * b1 * th[1].cos());
        assert_close(vc.potential_energy(&x2.theta), pe, 1e-14 * es, "P (rigid legs)");
    }

    #[test]
    fn locked_model_is_the_constrained_3_link_model(p in any_params(), delta in -3.0f64..3.0, th in [-1.3f64..1.3, -1.3f64..1.3], w in [-5.0f64..5.0, -5.0f64..5.0], u in inputs()) {
        let m = model(p);
        let vc = VirtualCompass::new(&m, delta).unwrap();
        let x2 = CompassState::new(th, w);
        let x3 = vc.embed(&x2);
        assert_close(x3.knee_angle(), delta, 1e-15 * 4.0, "knee angle");
        let t = t_lock();
        let sc = oracle_m(&p, &Vector3::zeros()).amax();
        let m3 = m.mass_matrix(&x3.theta);
        close_v(&vc.mass_matrix(&x2.theta), &(t.transpose() * m3 * t), 1e-13 * sc, "M = Tᵀ M T");
        close_v(&vc.gravity(&x2.theta), &(t.transpose() * m.gravity(&x3.theta)), 1e-13 * sc * p.g, "g = Tᵀ g");
        let cw = t.transpose() * m.coriolis(&x3.theta, &x3.dtheta) * x3.dtheta;
        close_v(&(vc.coriolis(&x2.theta, &x2.dtheta) * x2.dtheta), &cw, 1e-12 * sc * (1.0 + w[0].abs() + w[1].abs()).powi(2), "C dtheta");
        let es = scale(&p, &x3);
        assert_close(vc.energy(&x2), oracle_energy(&p, &x3), 1e-13 * es, "E");
        assert_close(vc.power(&x2, &u), m.power(&x3, &u), 1e-12 * (1.0 + u.amax() * 5.0), "power");
        // Forward dynamics = the 3-link dynamics with the knee held by a constraint torque:
        // [[M, J_Iᵀ], [J_I, 0]] [ddtheta; lambda] = [S u - h; 0].
        let mut kkt = SMatrix::<f64, 4, 4>::zeros();
        kkt.fixed_view_mut::<3, 3>(0, 0).copy_from(&m3);
        for k in 0..3 {
            kkt[(k, 3)] = J_I[k];
            kkt[(3, k)] = J_I[k];
        }
        let rhs3 = S * u - m.bias(&x3);
        let rhs = SVector::<f64, 4>::new(rhs3[0], rhs3[1], rhs3[2], 0.0);
        let sol = kkt.lu().solve(&rhs).unwrap();
        let dd = vc.forward_dynamics(&x2, &u);
        close_v(&dd, &Vector2::new(sol[0], sol[1]), 1e-9 * (1.0 + dd.amax()), "ddtheta (locked)");
        assert_close(sol[1], sol[2], 1e-9 * (1.0 + dd.amax()), "ddtheta2 = ddtheta3");
        // The locked power identity.
        let h = 1e-3 / (1.0 + x2.dtheta.amax() + dd.amax().sqrt());
        let de_dt = d5(|s| {
            let xs = CompassState { theta: x2.theta + x2.dtheta * s + dd * (0.5 * s * s), dtheta: x2.dtheta + dd * s };
            oracle_energy(&p, &vc.embed(&xs))
        }, h);
        assert_close(de_dt, vc.power(&x2, &u), 1e-7 * (es * (1.0 + x2.dtheta.amax()) + u.amax() * 5.0), "locked dE/dt");
    }
}

// ---------------------------------------------------------------------------------------------
// Knee strike (Eqs. 41–43) and the active lock.

proptest! {
    #![proptest_config(cfg(256))]

    #[test]
    fn knee_strike_conserves_the_right_momenta_and_dissipates(p in any_params(), x in state()) {
        let m = model(p);
        let ks = knee_strike(&m, &x);
        let sc = scale(&p, &x);
        // The lock holds exactly; the angles do not move.
        prop_assert_eq!(ks.post.dtheta[1], ks.post.dtheta[2]);
        prop_assert_eq!(ks.post.theta, x.theta);
        // Oracles: the whole walker about the stance foot (the only external impulse is there) and
        // the swing leg about the hip (the knee impulse is internal to it).
        let o = Vector2::zeros();
        assert_close(oracle_ang_mom(&p, &ks.post, &o, &ALL), oracle_ang_mom(&p, &x, &o, &ALL), 1e-13 * sc, "L about the stance foot");
        let h = hip(&p).pos(&x.theta);
        assert_close(oracle_ang_mom(&p, &ks.post, &h, &SWING_LEG), oracle_ang_mom(&p, &x, &h, &SWING_LEG), 1e-13 * sc, "swing leg L about the hip");
        // The stance leg alone is not an invariant (the hip transmits an impulse), but the rest is.
        // Never adds energy; Eq. 43 is the energy change of the impulse form.
        prop_assert!(ks.energy_change <= 1e-14 * sc, "knee strike added {:e} J", ks.energy_change);
        let imp = knee_strike_impulse(&m, &x);
        close_v(&imp.post.dtheta, &ks.post.dtheta, 1e-11 * (1.0 + x.dtheta.amax()), "dtheta⁺ (impulse form)");
        assert_close(imp.impulse, ks.impulse, 1e-11 * sc, "lambda_I");
        let eq43 = knee_strike_energy_change(&m, &x);
        assert_close(imp.energy_change, eq43, 1e-11 * sc, "Eq. 43 vs the impulse form");
        assert_close(ks.energy_change, eq43, 1e-11 * sc, "Eq. 43 vs the momentum form");
        assert_close(oracle_kinetic(&p, &imp.post) - oracle_kinetic(&p, &x), eq43, 1e-11 * sc, "Eq. 43 vs point-mass K");
        // Eq. 41 itself: M (dtheta⁺ - dtheta⁻) = -J_Iᵀ lambda_I.
        let jump = m.mass_matrix(&x.theta) * (ks.post.dtheta - x.dtheta);
        close_v(&jump, &(-Vector3::from(J_I) * ks.impulse), 1e-11 * sc, "Eq. 41");
        // Extending into the stop (J_I dtheta > 0) gives a positive stop impulse.
        if x.dtheta[1] - x.dtheta[2] > 1e-9 {
            prop_assert!(ks.impulse > 0.0);
        }
    }

    #[test]
    fn active_lock_at_equal_knee_rates_is_lossless(p in any_params(), x in state(), eps in -1e-3f64..1e-3) {
        let m = model(p);
        let mut pre = x;
        pre.dtheta[2] = pre.dtheta[1]; // dtheta2 = dtheta3: the lock condition
        let ks = knee_strike(&m, &pre);
        prop_assert!(ks.energy_change.abs() <= 1e-9, "lock changed E by {:e} J", ks.energy_change);
        close_v(&ks.post.dtheta, &pre.dtheta, 1e-12 * (1.0 + pre.dtheta.amax()), "lock moved dtheta");
        prop_assert!(ks.impulse.abs() < 1e-12 * scale(&p, &pre));
        prop_assert!(knee_strike_energy_change(&m, &pre) == 0.0);
        if eps.abs() > 1e-6 {
            quadratic_loss_off_the_lock(&m, &pre, eps);
        }
    }
}

/// Off the lock condition the loss grows as the square of the relative knee rate (Eq. 43). The
/// law is exact in the rates the loss sees, `dtheta2 - (dtheta3 + eps)` after rounding; the
/// rounding of `dtheta3 + eps` alone (an ulp of a rate of ~5 rad/s is ~3e-10 of an eps of
/// 3e-6) moves their ratio off 2 by more than 1e-9, so the ratio 4 is checked to 1e-7 and the law
/// itself to 1e-12.
fn quadratic_loss_off_the_lock(m: &KneedModel, pre: &KneedState, eps: f64) {
    let shifted = |by: f64| {
        let mut s = *pre;
        s.dtheta[2] += by;
        s
    };
    let (off, o2) = (shifted(eps), shifted(2.0 * eps));
    let (l1, l2) = (
        knee_strike_energy_change(m, &off),
        knee_strike_energy_change(m, &o2),
    );
    let v = |s: &KneedState| s.dtheta[1] - s.dtheta[2];
    let ratio = (v(&o2) / v(&off)).powi(2);
    assert_close(
        l2 / l1,
        ratio,
        1e-12 * ratio,
        "quadratic loss in the rates as rounded",
    );
    assert_close(l2 / l1, 4.0, 1e-7, "quadratic loss");
}

/// The case proptest found where rounding `dtheta3 + eps` alone put the ratio 1.07e-9 off 4.
#[test]
fn quadratic_loss_with_a_rounded_relative_rate() {
    let m = model(KneedParams::table2());
    let pre = KneedState::new([0.0; 3], [0.0, 4.802825508367862, 4.802825508367862]);
    quadratic_loss_off_the_lock(&m, &pre, -3.3237876453941975e-6);
}

// ---------------------------------------------------------------------------------------------
// Heel strike with the knees locked straight.

fn pre_heel_strike() -> impl Strategy<Value = CompassState> {
    (0.05f64..0.6, -0.2f64..0.2, 0.1f64..3.0, -3.0f64..3.0)
        .prop_map(|(alpha, mid, w1, w2)| CompassState::new([mid + alpha, mid - alpha], [w1, w2]))
}

proptest! {
    #![proptest_config(cfg(256))]

    #[test]
    fn heel_strike_conserves_the_right_momenta_and_matches_the_impulse_balance(p in any_params(), pre in pre_heel_strike()) {
        let m = model(p);
        let vc = VirtualCompass::straight(&m);
        let pre3 = vc.embed(&pre);
        let hs = heel_strike(&m, &pre);
        let sc = scale(&p, &pre3);
        // Relabelled, the new swing knee released straight and at rest relative to its thigh.
        prop_assert_eq!(hs.post.theta, Vector3::new(pre.theta[1], pre.theta[0], pre.theta[0]));
        prop_assert_eq!(hs.post.dtheta[1], hs.post.dtheta[2]);
        prop_assert_eq!(VirtualCompass::reduce(&hs.post), hs.post_locked);
        // Oracles from the point masses: the whole walker about the impact point, and the trailing
        // (old stance) leg about the hip. Before: old frame (pivot at the old stance foot); after:
        // new frame (pivot at the new stance foot, the same physical point).
        let foot = swing_foot(&p).pos(&pre3.theta);
        assert_close(oracle_ang_mom(&p, &hs.post, &Vector2::zeros(), &ALL), oracle_ang_mom(&p, &pre3, &foot, &ALL), 1e-12 * sc, "L about the impact point");
        let h_pre = hip(&p).pos(&pre3.theta);
        let h_post = hip(&p).pos(&hs.post.theta);
        assert_close(
            oracle_ang_mom(&p, &hs.post, &h_post, &SWING_LEG),
            oracle_ang_mom(&p, &pre3, &h_pre, &STANCE_LEG),
            1e-12 * sc,
            "trailing leg L about the hip",
        );
        // Never adds energy.
        prop_assert!(hs.energy_change <= 1e-12 * sc, "heel strike added {:e} J", hs.energy_change);
        assert_close(hs.energy_change, oracle_kinetic(&p, &hs.post) - oracle_kinetic(&p, &pre3), 1e-12 * sc, "ΔK");
        // The floating-base KKT solve (an independent derivation).
        let kkt = heel_strike_impulse(&m, &pre3).unwrap();
        close_v(&kkt.post.dtheta, &hs.post.dtheta, 1e-10 * (1.0 + pre.dtheta.amax()), "dtheta⁺ (KKT)");
        close_v(&kkt.impulse, &hs.impulse, 1e-10 * sc, "impulse (KKT)");
        close_v(&kkt.trailing_foot_velocity, &hs.trailing_foot_velocity, 1e-10 * (1.0 + pre.dtheta.amax()), "trailing foot (KKT)");
        assert_close(kkt.energy_change, hs.energy_change, 1e-10 * sc, "ΔE (KKT)");
        // Q⁺ dtheta⁺ = Q⁻ dtheta⁻, and Q⁺ is invertible by the determinant in the docs.
        let a = pre.alpha();
        close_v(&(q_plus(&m, a) * hs.post_locked.dtheta), &(q_minus(&m, a) * pre.dtheta), 1e-11 * sc, "Eq. 4");
        let (m1, a1, b1, i, l1) = (p.m2 + p.m3, m.a1(), m.b1(), m.inertia(), lengths(&p).0);
        let det = (i + m1 * b1 * b1) * (i + m1 * a1 * a1 + p.m_h * l1 * l1)
            + i * m1 * l1 * l1
            + (m1 * l1 * b1 * (2.0 * a).sin()).powi(2);
        assert_close(q_plus(&m, a).determinant(), det, 1e-12 * det, "det Q⁺");
    }
}

#[test]
fn heel_strike_of_a_typical_gait_lifts_the_trailing_foot() {
    // Near the fig12 cycle's pre-impact state.
    let m = model(KneedParams::table2());
    let hs = heel_strike(&m, &CompassState::new([0.2526, -0.2526], [1.21, 0.3]));
    assert!(hs.trailing_foot_lifts_off(), "{hs:?}");
    assert!(hs.energy_change < 0.0 && hs.post.dtheta[0] > 0.0);
}

// ---------------------------------------------------------------------------------------------
// The controller (Eq. 40).

proptest! {
    #![proptest_config(cfg(256))]

    #[test]
    fn kneed_ecc_puts_in_lambda(p in any_params(), x in state(), lambda in -20.0f64..20.0, mu in 0.0f64..20.0) {
        let m = model(p);
        let c = KneedEcc::new(lambda, mu).unwrap().with_limits(Limits::new(1e9, 1e9, 1e-6).unwrap());
        let out = c.compute(&m, 0.3, &x);
        let d = (mu + 1.0) * x.dtheta[0] - x.dtheta[1];
        prop_assume!(d.abs() > 1e-3);
        prop_assert!(out.status.is_ok());
        assert_close(m.power(&x, &out.u), lambda, 1e-12 * (1.0 + lambda.abs()) / d.abs().min(1.0), "dE/dt");
        assert_close(out.u[0], mu * out.u[1], 1e-15 * out.u[0].abs().max(1.0), "u1 = mu u2");
        // The knee gets nothing: the third row of S u.
        prop_assert_eq!((S * out.u)[2], 0.0);
    }

    #[test]
    fn kneed_ecc_output_is_finite_for_any_input(
        th in prop::array::uniform3(prop::num::f64::ANY),
        w in prop::array::uniform3(prop::num::f64::ANY),
        t in prop::num::f64::ANY,
    ) {
        let m = model(KneedParams::table2());
        let x = KneedState::new(th, w);
        for c in [KneedEcc::fig12(), KneedEcc::new(1e300, 1e300).unwrap()] {
            let out = c.compute(&m, t, &x);
            prop_assert!(out.u.iter().all(|v| v.is_finite()), "{:?}", out);
            if !(x.is_finite() && t.is_finite()) {
                prop_assert!(out.status.contains(Status::NON_FINITE_STATE));
                prop_assert_eq!(out.u, Vector2::zeros());
            }
        }
        let out = Passive.compute(&m, t, &x);
        prop_assert_eq!(out.u, Vector2::zeros());
    }
}

#[test]
fn kneed_ecc_saturates_with_flags() {
    let m = model(KneedParams::table2());
    let c = KneedEcc::fig12();
    assert_eq!((c.lambda(), c.mu()), (5.0, 4.0));
    // (mu + 1) dtheta1 - dtheta2 = 0: the denominator saturates.
    let x = KneedState::new([0.0; 3], [1.0, 5.0, 0.0]);
    let out = c.compute(&m, 0.0, &x);
    assert!(out.status.contains(Status::DENOMINATOR_SATURATED), "{out:?}");
    assert!(out.status.contains(Status::TORQUE_LIMITED), "{out:?}");
    assert!(out.u.amax() <= Limits::default().u_max.amax());
    // A large lambda hits the torque limit only.
    let out = KneedEcc::new(1e4, 4.0)
        .unwrap()
        .compute(&m, 0.0, &KneedState::new([0.0; 3], [1.0, 0.5, 0.0]));
    assert_eq!(out.status, Status::TORQUE_LIMITED);
    // A NaN state gives zero torque.
    let out = c.compute(&m, 0.0, &KneedState::new([f64::NAN, 0.0, 0.0], [1.0, 0.5, 0.0]));
    assert_eq!((out.u, out.status), (Vector2::zeros(), Status::NON_FINITE_STATE));
    // Bad gains name the field.
    assert_eq!(KneedEcc::new(f64::NAN, 4.0).unwrap_err().field, "lambda");
    assert_eq!(KneedEcc::new(5.0, -1.0).unwrap_err().field, "mu");
}
