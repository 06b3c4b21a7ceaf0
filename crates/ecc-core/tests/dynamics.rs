//! Single-support dynamics of the compass model against independent oracles:
//! point-mass kinematics from docs/conventions.md, d'Alembert's principle, a purely numerical Euler–Lagrange
//! derivation from `model.kinematics`, the passivity structure (`dM/dt - 2C` skew), the power
//! identity `dE/dt = dthetaᵀ S u`, the virtual-gravity equivalence and energy conservation in a
//! passive swing integrated by a test-local RK4.

mod support;

use ecc_core::control::{Controller, VirtualGravity};
use ecc_core::model::compass::S;
use ecc_core::prelude::*;
use nalgebra::{Matrix2, Vector2};
use proptest::prelude::*;
use support::*;

fn wide() -> Limits {
    Limits::new(1e9, 1e9, 1e-6).unwrap()
}

/// Scale of the generalized forces at a state (for relative tolerances on accelerations).
fn force_scale(p: &CompassParams, x: &CompassState, u: &Vector2<f64>) -> f64 {
    let mass = p.m_h + 2.0 * p.m;
    let len = p.l;
    mass * len * (len * x.dtheta.norm_squared() + p.g) + u.amax()
}

// ---------------------------------------------------------------------------------------------
// Kinematics and energy against the geometry of docs/conventions.md.

proptest! {
    #![proptest_config(cfg(256))]

    #[test]
    fn kinematics_match_spec_geometry(p in any_params(), x in state()) {
        let m = model(p);
        let k = m.kinematics(&x.theta);
        let v = m.velocities(&x);
        let pts = points(&p);
        let tol = 1e-14 * p.l.max(1.0);
        assert_close_v(&k.hip, &pts[0].pos(&x.theta), tol, "hip");
        assert_close_v(&k.stance_mass, &pts[1].pos(&x.theta), tol, "stance mass");
        assert_close_v(&k.swing_mass, &pts[2].pos(&x.theta), tol, "swing mass");
        assert_close_v(&k.swing_foot, &swing_foot_point(&p).pos(&x.theta), tol, "swing foot");
        let mt = p.m_h + 2.0 * p.m;
        let com = (pts[0].pos(&x.theta) * p.m_h + (pts[1].pos(&x.theta) + pts[2].pos(&x.theta)) * p.m) / mt;
        assert_close_v(&k.com, &com, tol, "com");
        let vt = tol * x.dtheta.amax().max(1.0);
        assert_close_v(&v.hip, &pts[0].vel(&x), vt, "hip velocity");
        assert_close_v(&v.stance_mass, &pts[1].vel(&x), vt, "stance mass velocity");
        assert_close_v(&v.swing_mass, &pts[2].vel(&x), vt, "swing mass velocity");
        assert_close_v(&v.swing_foot, &swing_foot_point(&p).vel(&x), vt, "swing foot velocity");
        // Velocities are the time derivatives of the positions (5-point stencil along dtheta).
        let h = 1e-3 / x.dtheta.amax().max(1.0);
        let fd = d5v(|s| m.kinematics(&(x.theta + x.dtheta * s)).swing_mass, h);
        assert_close_v(&v.swing_mass, &fd, 1e-9 * p.l * x.dtheta.amax().max(1.0), "swing mass velocity (FD)");
    }

    #[test]
    fn accelerations_are_derivatives_of_velocities(p in any_params(), x in state(), u in inputs()) {
        let m = model(p);
        let dd = m.forward_dynamics(&x, &u);
        let a = m.accelerations(&x, &dd);
        let pts = points(&p);
        let sc = p.l * (x.dtheta.norm_squared() + dd.amax() + 1.0);
        assert_close_v(&a.hip, &pts[0].acc(&x, &dd), 1e-13 * sc, "hip acc");
        assert_close_v(&a.stance_mass, &pts[1].acc(&x, &dd), 1e-13 * sc, "stance acc");
        assert_close_v(&a.swing_mass, &pts[2].acc(&x, &dd), 1e-13 * sc, "swing acc");
        assert_close_v(&a.swing_foot, &swing_foot_point(&p).acc(&x, &dd), 1e-13 * sc, "foot acc");
        let h = flow_step(&x, &dd, 1e-3);
        let fd = d5v(|s| m.velocities(&along(&x, &dd, s)).com, h);
        assert_close_v(&a.com, &fd, 1e-8 * sc, "com acc (FD)");
    }

    #[test]
    fn energy_is_point_mass_energy(p in any_params(), x in state()) {
        let m = model(p);
        let sc = (p.m_h + 2.0 * p.m) * p.l * (p.l * x.dtheta.norm_squared() + p.g);
        assert_close(m.kinetic_energy(&x), oracle_kinetic(&p, &x), 1e-14 * sc, "kinetic");
        assert_close(m.potential_energy(&x.theta), oracle_potential(&p, &x.theta), 1e-14 * sc, "potential");
        assert_close(m.energy(&x), oracle_energy(&p, &x), 1e-14 * sc, "energy");
        assert!(m.kinetic_energy(&x) >= 0.0);
        assert_close(m.total_mass(), p.m_h + 2.0 * p.m, 1e-15 * m.total_mass(), "total mass");
    }

    // -----------------------------------------------------------------------------------------
    // Structure of M and C.

    #[test]
    fn mass_matrix_is_spd_and_matches_point_masses(p in any_params(), th in angles()) {
        let m = model(p);
        let mm = m.mass_matrix(&th);
        prop_assert_eq!(mm[(0, 1)], mm[(1, 0)], "M symmetric");
        let o = oracle_mass_matrix(&p, &th);
        let sc = o.amax();
        prop_assert!((mm - o).amax() <= 1e-14 * sc, "M = sum m JᵀJ: {} vs {}", mm, o);
        // Positive definite: both eigenvalues > 0, with the determinant bounded below by the
        // value at cos(theta1 - theta2) = ±1: m b² (m_h l² + m a²).
        let det = mm[(0, 0)] * mm[(1, 1)] - mm[(0, 1)] * mm[(1, 0)];
        let det_min = p.m * p.b * p.b * (p.m_h * p.l * p.l + p.m * p.a * p.a);
        prop_assert!(mm[(0, 0)] > 0.0 && mm[(1, 1)] > 0.0);
        prop_assert!(det >= det_min * (1.0 - 1e-12), "det {} < bound {}", det, det_min);
        let eig = mm.symmetric_eigenvalues();
        prop_assert!(eig.min() > 0.0, "eigenvalues {}", eig);
        // xᵀ M x = 2 T for any x.
        let xs = CompassState { theta: th, dtheta: Vector2::new(0.3, -1.7) };
        prop_assert!((0.5 * xs.dtheta.dot(&(mm * xs.dtheta)) - oracle_kinetic(&p, &xs)).abs() <= 1e-14 * sc * 3.0);
    }

    #[test]
    fn mdot_minus_2c_is_skew(p in any_params(), x in state()) {
        let m = model(p);
        let c = m.coriolis(&x.theta, &x.dtheta);
        // dM/dt analytically from M12 = -m b l cos(theta1 - theta2) (derived from the point masses)...
        let s = p.m * p.b * p.l * (x.theta[0] - x.theta[1]).sin() * (x.dtheta[0] - x.dtheta[1]);
        let mdot = Matrix2::new(0.0, s, s, 0.0);
        // ...and numerically from the crate's own M along the motion.
        let h = 1e-3 / x.dtheta.amax().max(1.0);
        let mdot_fd = d5m(|t| m.mass_matrix(&(x.theta + x.dtheta * t)), h);
        let sc = p.m * p.b * p.l * x.dtheta.amax().max(1e-3) * 2.0;
        prop_assert!((mdot - mdot_fd).amax() <= 1e-9 * sc, "dM/dt {} vs FD {}", mdot, mdot_fd);
        let n = mdot - c * 2.0;
        prop_assert!((n + n.transpose()).amax() <= 1e-14 * sc, "N + Nᵀ = {}", n + n.transpose());
        let n_fd = mdot_fd - c * 2.0;
        prop_assert!((n_fd + n_fd.transpose()).amax() <= 1e-9 * sc);
        // The passivity property itself: dthetaᵀ (dM/dt - 2C) dtheta = 0.
        prop_assert!(x.dtheta.dot(&(n * x.dtheta)).abs() <= 1e-13 * sc * x.dtheta.norm_squared().max(1.0));
    }

    #[test]
    fn gravity_is_gradient_of_potential(p in any_params(), th in angles()) {
        let m = model(p);
        let g = m.gravity(&th);
        let v = |t: Vector2<f64>| oracle_potential(&p, &t);
        let h = 1e-3;
        let fd = Vector2::new(
            d5(|s| v(th + Vector2::new(s, 0.0)), h),
            d5(|s| v(th + Vector2::new(0.0, s)), h),
        );
        let sc = (p.m_h + 2.0 * p.m) * p.l * p.g;
        assert_close_v(&g, &fd, 1e-10 * sc, "g(theta) = dV/dtheta");
        // The bias term is C dtheta + g.
        let x = CompassState { theta: th, dtheta: Vector2::new(1.1, -0.4) };
        let b = m.bias(&x);
        assert_close_v(&b, &(m.coriolis(&x.theta, &x.dtheta) * x.dtheta + g), 1e-14 * sc, "bias");
    }

    // -----------------------------------------------------------------------------------------
    // Forward dynamics.

    #[test]
    fn forward_dynamics_matches_dalembert(p in any_params(), x in state(), u in inputs()) {
        let m = model(p);
        let dd = m.forward_dynamics(&x, &u);
        let o = oracle_forward_dynamics(&p, &x, &u);
        // Relative to the accelerations the forces can produce: |f| / smallest eigenvalue of M.
        let mm = oracle_mass_matrix(&p, &x.theta);
        let sc = force_scale(&p, &x, &u) / mm.symmetric_eigenvalues().min();
        assert_close_v(&dd, &o, 1e-14 * sc, "ddtheta vs d'Alembert");
        // Inverse dynamics inverts it; inputs_for_torque inverts S.
        let tau = m.inverse_dynamics(&x, &dd);
        assert_close_v(&tau, &(S * u), 1e-11 * force_scale(&p, &x, &u), "inverse dynamics");
        assert_close_v(&tau_of(&u), &(S * u), 1e-15 * u.amax(), "S");
        let back = CompassModel::inputs_for_torque(&tau_of(&u));
        assert_close_v(&back, &u, 1e-14 * u.amax().max(1.0), "S⁻¹");
    }

    /// The Lagrangian oracle: nothing but `model.kinematics` (positions) and the masses.
    /// `M_num = sum m J_numᵀ J_num` with `J_num` from 5-point differences of the positions,
    /// `L = ½ dqᵀ M_num dq - g sum m y`, and the Euler–Lagrange equations
    /// `M_num ddq = S u - (dM_num/dt) dq + ∂T/∂q - ∂V/∂q` solved for `ddq`.
    #[test]
    fn forward_dynamics_matches_numerical_euler_lagrange(p in any_params(), x in state(), u in inputs()) {
        let m = model(p);
        let kin = |q: Vector2<f64>| {
            let k = m.kinematics(&q);
            [(p.m_h, k.hip), (p.m, k.stance_mass), (p.m, k.swing_mass)]
        };
        let m_num = |q: Vector2<f64>| -> Matrix2<f64> {
            let h = 1e-3;
            let mut mm = Matrix2::zeros();
            for i in 0..3 {
                let j0 = d5v(|s| kin(q + Vector2::new(s, 0.0))[i].1, h);
                let j1 = d5v(|s| kin(q + Vector2::new(0.0, s))[i].1, h);
                let j = Matrix2::new(j0[0], j1[0], j0[1], j1[1]);
                mm += j.transpose() * j * kin(q)[i].0;
            }
            mm
        };
        let t_of = |q: Vector2<f64>, dq: Vector2<f64>| 0.5 * dq.dot(&(m_num(q) * dq));
        let v_of = |q: Vector2<f64>| kin(q).iter().map(|(mi, r)| p.g * mi * r[1]).sum::<f64>();
        let (q, dq) = (x.theta, x.dtheta);
        let h = 1e-2 / dq.amax().max(1.0);
        let mdot = d5m(|s| m_num(q + dq * s), h);
        let hq = 1e-2;
        let dtdq = Vector2::new(
            d5(|s| t_of(q + Vector2::new(s, 0.0), dq), hq),
            d5(|s| t_of(q + Vector2::new(0.0, s), dq), hq),
        );
        let dvdq = Vector2::new(
            d5(|s| v_of(q + Vector2::new(s, 0.0)), 1e-3),
            d5(|s| v_of(q + Vector2::new(0.0, s)), 1e-3),
        );
        let rhs = S * u - mdot * dq + dtdq - dvdq;
        let el = m_num(q).lu().solve(&rhs).unwrap();
        let dd = m.forward_dynamics(&x, &u);
        let mm = oracle_mass_matrix(&p, &x.theta);
        let sc = force_scale(&p, &x, &u) / mm.symmetric_eigenvalues().min();
        assert_close_v(&dd, &el, 1e-7 * sc, "ddtheta vs numerical Euler-Lagrange");
    }

    /// `dE/dt = dthetaᵀ S u` along the exact dynamics, two ways: the analytic chain rule
    /// `dthetaᵀ M ddtheta + ½ dthetaᵀ (dM/dt) dtheta + dthetaᵀ g` (dM/dt derived in the test from the
    /// point masses) and a 5-point difference of `model.energy` along the flow.
    #[test]
    fn power_identity(p in any_params(), x in state(), u in inputs()) {
        let m = model(p);
        let dd = m.forward_dynamics(&x, &u);
        let mm = oracle_mass_matrix(&p, &x.theta);
        let s = p.m * p.b * p.l * (x.theta[0] - x.theta[1]).sin() * (x.dtheta[0] - x.dtheta[1]);
        let mdot = Matrix2::new(0.0, s, s, 0.0);
        let gv = Vector2::new(
            d5(|h| oracle_potential(&p, &(x.theta + Vector2::new(h, 0.0))), 1e-3),
            d5(|h| oracle_potential(&p, &(x.theta + Vector2::new(0.0, h))), 1e-3),
        );
        let de_dt = x.dtheta.dot(&(mm * dd)) + 0.5 * x.dtheta.dot(&(mdot * x.dtheta)) + x.dtheta.dot(&gv);
        let pw = x.dtheta.dot(&(S * u));
        let sc = x.dtheta.amax().max(1e-2) * force_scale(&p, &x, &u)
            * (1.0 + mm.amax() / mm.symmetric_eigenvalues().min());
        assert_close(de_dt, pw, 1e-10 * sc, "dE/dt (chain rule) vs dthetaᵀ S u");
        assert_close(m.power(&x, &u), pw, 1e-14 * sc, "model.power");
        let h = flow_step(&x, &dd, 1e-3);
        let fd = d5(|t| m.energy(&along(&x, &dd, t)), h);
        assert_close(fd, pw, 1e-8 * sc, "dE/dt (FD of model.energy) vs dthetaᵀ S u");
    }

    // -----------------------------------------------------------------------------------------
    // Virtual gravity (Fig. 2).

    /// The slope walker (true-vertical angles `theta`, gravity `g`, no torque) moves exactly as the
    /// level walker in slope-normal angles `q = theta - phi` under gravity `g cos(phi)` plus the
    /// torques of the tangential component `g sin(phi)`.
    ///
    /// Derivation: `V = g (K cos theta1 - m b cos theta2)`; with `theta = q + phi`,
    /// `V = g cos(phi) (K cos q1 - m b cos q2) - g sin(phi) (K sin q1 - m b sin q2)`, and `M`, `C`
    /// depend on `q1 - q2 = theta1 - theta2` only. The second term's gradient moved to the right
    /// is `tau = g sin(phi) [K cos q1, -m b cos q2]`, i.e. `u = S⁻¹ tau =
    /// [g sin(phi) (K cos q1 - m b cos q2), g sin(phi) m b cos q2]`.
    #[test]
    fn virtual_gravity_reproduces_slope_dynamics(p0 in any_params(), x in state(), phi in -0.35f64..0.35) {
        let p_level = CompassParams { phi: 0.0, ..p0 };
        let slope = model(p_level.with_slope(phi));
        let level_gc = model(p_level).with_gravity(p_level.g * phi.cos()).unwrap();
        let q = CompassState { theta: x.theta - Vector2::new(phi, phi), dtheta: x.dtheta };
        let u = level_gc.virtual_gravity_torques(&q.theta, phi);
        // Our own torques from the derivation above.
        let k = p0.m_h * p0.l + p0.m * p0.a + p0.m * p0.l;
        let gs = p0.g * phi.sin();
        let mine = Vector2::new(gs * (k * q.theta[0].cos() - p0.m * p0.b * q.theta[1].cos()), gs * p0.m * p0.b * q.theta[1].cos());
        let usc = gs.abs() * k + 1e-300;
        assert_close_v(&u, &mine, 1e-14 * usc, "virtual gravity torques (g cos phi model)");
        let dd_slope = slope.forward_dynamics(&x, &Vector2::zeros());
        let dd_level = level_gc.forward_dynamics(&q, &u);
        let sc = force_scale(&p0, &x, &Vector2::zeros()) / oracle_mass_matrix(&p0, &x.theta).symmetric_eigenvalues().min();
        assert_close_v(&dd_slope, &dd_level, 1e-14 * sc, "slope dynamics vs level + virtual gravity");
        // The controller gives the same torques.
        // (Wide limits: heavy random machines on steep slopes exceed the default 100 N·m.)
        let vg = VirtualGravity::new(phi).unwrap().with_limits(wide());
        let out = vg.compute(&level_gc, 0.0, &q);
        prop_assert!(out.status.is_ok());
        assert_close_v(&out.u, &u, 0.0, "VirtualGravity::compute");
        // The slope model's dynamics do not depend on its phi (only the guard does).
        let dd_flat = model(p_level).forward_dynamics(&x, &Vector2::zeros());
        assert_close_v(&dd_slope, &dd_flat, 0.0, "phi only moves the guard");
        // Virtual energy (Eq. 7-8) of the slope walker = energy of the level walker under g cos(phi).
        let esc = (p0.m_h + 2.0 * p0.m) * p0.l * (p0.l * x.dtheta.norm_squared() + p0.g);
        assert_close(slope.virtual_energy(&x), level_gc.energy(&q), 1e-14 * esc, "E_phi");
    }

    /// The other reading of the same equivalence (the crate's doc): on level ground under the
    /// model's own `g`, the horizontal component `g tan(phi)` makes the walker of a slope `phi`
    /// under gravity `g / cos(phi)`.
    #[test]
    fn virtual_gravity_under_full_gravity_is_slope_with_g_over_cos(p0 in any_params(), x in state(), phi in -0.35f64..0.35) {
        let p_level = CompassParams { phi: 0.0, ..p0 };
        let level = model(p_level);
        let slope = model(CompassParams { g: p0.g / phi.cos(), ..p_level.with_slope(phi) });
        let q = CompassState { theta: x.theta - Vector2::new(phi, phi), dtheta: x.dtheta };
        let out = VirtualGravity::new(phi).unwrap().with_limits(wide()).compute(&level, 0.0, &q);
        prop_assert!(out.status.is_ok());
        let u = out.u;
        let dd_slope = slope.forward_dynamics(&x, &Vector2::zeros());
        let dd_level = level.forward_dynamics(&q, &u);
        let sc = force_scale(&p0, &x, &Vector2::zeros()) * 1.1 / oracle_mass_matrix(&p0, &x.theta).symmetric_eigenvalues().min();
        assert_close_v(&dd_slope, &dd_level, 1e-14 * sc, "g tan(phi) reading");
    }

    /// Along a passive swing on the slope, `dE_phi/dt` is the power of the virtual-gravity torques
    /// (E is conserved, so `dE_phi/dt = d(P_phi - P)/dt`).
    #[test]
    fn virtual_energy_rate_is_virtual_gravity_power(p0 in any_params(), x in state(), phi in -0.3f64..0.3) {
        let slope = model(CompassParams { ..p0 }.with_slope(phi));
        let dd = slope.forward_dynamics(&x, &Vector2::zeros());
        let h = flow_step(&x, &dd, 1e-3);
        let rate = d5(|t| slope.virtual_energy(&along(&x, &dd, t)), h);
        let level_gc = model(CompassParams { phi: 0.0, ..p0 }).with_gravity(p0.g * phi.cos()).unwrap();
        let q = x.theta - Vector2::new(phi, phi);
        let u = level_gc.virtual_gravity_torques(&q, phi);
        let pw = slope.power(&x, &u);
        let sc = x.dtheta.amax().max(1e-2) * force_scale(&p0, &x, &Vector2::zeros()) * 10.0;
        assert_close(rate, pw, 1e-8 * sc, "dE_phi/dt");
    }
}

// ---------------------------------------------------------------------------------------------
// Passive swing on a slope conserves E (test-local RK4, no impact).

proptest! {
    #![proptest_config(cfg(24))]

    #[test]
    fn passive_swing_conserves_energy(
        p in prop_oneof![Just(CompassParams::table1()), Just(CompassParams::goswami()), walker_params()],
        phi in 0.0f64..0.1,
        alpha in 0.1f64..0.35,
        d1 in 0.3f64..1.5,
        d2 in -1.5f64..1.5,
    ) {
        let m = model(p.with_slope(phi));
        // A post-impact-like state: stance leg behind the slope normal, swing leg ahead of it.
        let x0 = CompassState::new([phi - alpha, phi + alpha], [d1, d2]);
        let f = |_t: f64, y: &CompassState| m.forward_dynamics(y, &Vector2::zeros());
        let e0 = m.energy(&x0);
        let mut x = x0;
        let h = 1e-4;
        let mut drift: f64 = 0.0;
        for i in 0..3000 {
            x = rk4(&f, i as f64 * h, &x, h);
            drift = drift.max((m.energy(&x) - e0).abs());
        }
        prop_assert!(drift < 1e-9, "energy drift {:e} J over 0.3 s (E0 = {})", drift, e0);
    }
}

#[test]
fn passive_swing_fig3_state_conserves_energy_and_raises_virtual_energy() {
    // Fig. 3: Table 1 on phi = 0.01; a post-impact state in the passive gait's range.
    let phi = 0.01;
    let m = model(CompassParams::table1().with_slope(phi));
    let x0 = CompassState::new([phi - 0.2, phi + 0.2], [1.1, 0.6]);
    let f = |_t: f64, y: &CompassState| m.forward_dynamics(y, &Vector2::zeros());
    let (e0, mut ephi_prev) = (m.energy(&x0), m.virtual_energy(&x0));
    let mut x = x0;
    let h = 1e-4;
    for i in 0..3000 {
        x = rk4(&f, i as f64 * h, &x, h);
        assert!(
            (m.energy(&x) - e0).abs() < 1e-9,
            "step {i}: drift {:e}",
            m.energy(&x) - e0
        );
        // CH1: while the walker moves down the slope (dtheta1 > 0 here), E_phi rises.
        if x.dtheta[0] > 0.0 && x.theta[0] < 0.5 {
            let ephi = m.virtual_energy(&x);
            assert!(
                ephi >= ephi_prev - 1e-12,
                "E_phi fell at step {i}: {ephi} < {ephi_prev}"
            );
            ephi_prev = ephi;
        }
    }
}

#[test]
fn forward_dynamics_is_finite_for_extreme_finite_states() {
    let m = table1();
    for &v in &[0.0, 1e-300, 1.0, 1e3, 1e100] {
        for &w in &[0.0, -1e-300, -2.0, 1e3] {
            let x = CompassState::new([v, w], [w, v]);
            let dd = m.forward_dynamics(&x, &Vector2::new(1.0, -1.0));
            assert!(dd[0].is_finite() && dd[1].is_finite(), "{x:?} -> {dd:?}");
        }
    }
}
