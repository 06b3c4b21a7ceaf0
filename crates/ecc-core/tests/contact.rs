//! Ground reaction, ZMP and angular momentum against Newton's and Euler's laws written in the test:
//! `R = d(Σ m v)/dt + W ŷ`, `dH_o/dt = Σ r × m g + r_foot × R + (ankle moment)`.

mod support;

use ecc_core::contact::{
    ankle_torque_bounds, contact, ground_reaction, zmp, zmp_with_reaction_moment, SoleBound,
};
use ecc_core::prelude::*;
use nalgebra::Vector2;
use proptest::prelude::*;
use support::*;

/// Our own gravity compensation: `tau = dV/dtheta` with `V = g Σ m y`:
/// `y_hip = l cos θ1`, `y_st = a cos θ1`, `y_sw = l cos θ1 - b cos θ2` ⇒
/// `tau = [-g K sin θ1, g m b sin θ2]`, and `u = S⁻¹ tau = [tau1 + tau2, -tau2]`.
fn holding_inputs(p: &CompassParams, th: &Vector2<f64>) -> Vector2<f64> {
    let k = p.m_h * p.l + p.m * p.a + p.m * p.l;
    let tau = Vector2::new(-p.g * k * th[0].sin(), p.g * p.m * p.b * th[1].sin());
    Vector2::new(tau[0] + tau[1], -tau[1])
}

fn weight(p: &CompassParams) -> f64 {
    (p.m_h + 2.0 * p.m) * p.g
}

proptest! {
    #![proptest_config(cfg(512))]

    #[test]
    fn static_hold_reaction_is_the_weight(p in any_params(), th in angles()) {
        let m = model(p);
        let x = CompassState { theta: th, dtheta: Vector2::zeros() };
        let u = holding_inputs(&p, &th);
        let c = contact(&m, &x, &u);
        let w = weight(&p);
        let acc_sc = 1e-13 * w * p.l / oracle_mass_matrix(&p, &th).symmetric_eigenvalues().min();
        prop_assert!(c.ddtheta.amax() <= acc_sc, "held still: ddθ = {}", c.ddtheta);
        assert_close_v(&c.reaction.world, &Vector2::new(0.0, w), 1e-12 * w, "world reaction");
        assert_close(c.reaction.r_n, w * p.phi.cos(), 1e-12 * w, "R_n");
        assert_close(c.reaction.r_t, -w * p.phi.sin(), 1e-12 * w, "R_t (friction holds it up the slope)");
        if p.phi == 0.0 {
            assert_close(c.reaction.r_n, w, 1e-12 * w, "R_n = weight on level ground");
            assert_close(c.reaction.r_t, 0.0, 1e-12 * w, "R_t = 0 on level ground");
            // Statics: the ZMP is under the centre of mass.
            let com_x = {
                let pts = points(&p);
                (pts[0].pos(&th)[0] * p.m_h + (pts[1].pos(&th)[0] + pts[2].pos(&th)[0]) * p.m) / (p.m_h + 2.0 * p.m)
            };
            assert_close(c.zmp.unwrap(), com_x, 1e-12 * p.l, "static ZMP = CoM x");
        }
        assert_close(c.zmp.unwrap(), -u[0] / c.reaction.r_n, 1e-15 * p.l, "ZMP = -u1/R_n");
        prop_assert!(c.reaction.is_unilateral());
        prop_assert!(c.reaction.in_friction_cone(p.phi.abs().tan() * (1.0 + 1e-9) + 1e-12));
        assert_close(c.reaction.required_friction(), p.phi.abs().tan(), 1e-12, "required friction = tan phi");
    }

    #[test]
    fn reaction_is_momentum_rate_plus_weight(p in any_params(), x in state(), u in inputs()) {
        let m = model(p);
        let c = contact(&m, &x, &u);
        let dd = oracle_forward_dynamics(&p, &x, &u);
        let w = weight(&p);
        // Newton with our own point accelerations.
        let pts = points(&p);
        let r_newton: Vector2<f64> = pts.iter().map(|pt| pt.acc(&x, &dd) * pt.mass).sum::<Vector2<f64>>() + Vector2::new(0.0, w);
        let sc = (p.m_h + 2.0 * p.m) * p.l * (x.dtheta.norm_squared() + dd.amax() + p.g / p.l);
        assert_close_v(&c.reaction.world, &r_newton, 1e-11 * sc, "R = Σ m a + W");
        // Newton with d(Σ m v)/dt by finite differences along the model's own flow.
        let ddm = m.forward_dynamics(&x, &u);
        let h = flow_step(&x, &ddm, 1e-3);
        let pdot = d5v(|s| oracle_momentum(&p, &along(&x, &ddm, s)), h);
        assert_close_v(&c.reaction.world, &(pdot + Vector2::new(0.0, w)), 1e-8 * sc, "R = dp/dt + W (FD)");
        assert_close_v(&m.linear_momentum(&x), &oracle_momentum(&p, &x), 1e-14 * sc, "linear momentum");
        // ground_reaction with the same ddθ gives the same answer.
        let gr = ground_reaction(&m, &x, &c.ddtheta);
        prop_assert_eq!(gr, c.reaction);
        // Resolution along the surface: tangent (cos φ, -sin φ) downhill, normal (sin φ, cos φ).
        let (s, co) = (p.phi.sin(), p.phi.cos());
        let rw = c.reaction.world;
        assert_close(c.reaction.r_t, rw[0] * co - rw[1] * s, 1e-14 * sc, "R_t");
        assert_close(c.reaction.r_n, rw[0] * s + rw[1] * co, 1e-14 * sc, "R_n");
        // ZMP of Eq. 14.
        if c.reaction.r_n > 0.0 {
            let z = c.zmp.expect("ZMP defined when R_n > 0");
            assert_close(z, -u[0] / c.reaction.r_n, 1e-15 * z.abs().max(1e-300), "ZMP = -u1/R_n");
        } else {
            prop_assert!(c.zmp.is_none());
            prop_assert!(!c.reaction.is_unilateral());
            prop_assert_eq!(c.reaction.required_friction(), f64::INFINITY);
        }
    }

    /// Euler's law about the (fixed) stance foot: `dH_o/dt = Σ r_i × (-m_i g ŷ) - u1`, CCW positive.
    /// `theta` is clockwise positive and `u1` is the ground's torque on the stance leg in the
    /// direction of `theta1`, so its CCW moment is `-u1`; the hip torque is internal.
    #[test]
    fn angular_momentum_rate_about_stance_foot(p in any_params(), x in state(), u in inputs()) {
        let m = model(p);
        let dd = m.forward_dynamics(&x, &u);
        let o = Vector2::zeros();
        let h = flow_step(&x, &dd, 1e-3);
        let hdot = d5(|s| oracle_ang_mom(&p, &along(&x, &dd, s), &o), h);
        let hdot_model = d5(|s| m.angular_momentum_about(&along(&x, &dd, s), &o), h);
        let pts = points(&p);
        let grav: f64 = pts.iter().map(|pt| cross(pt.pos(&x.theta), Vector2::new(0.0, -pt.mass * p.g))).sum();
        let sc = (p.m_h + 2.0 * p.m) * p.l * (p.l * (x.dtheta.norm_squared() + dd.amax()) + p.g) * p.l + u.amax();
        assert_close(hdot, grav - u[0], 1e-8 * sc, "dH_o/dt = gravity moment - u1");
        assert_close(hdot_model, grav - u[0], 1e-8 * sc, "model's H: dH_o/dt = gravity moment - u1");
        // Sign convention: forward rotation (θ increasing, clockwise) has negative H.
        let hs = m.angular_momentum_about(&CompassState { theta: x.theta, dtheta: Vector2::new(1.0, 1.0) }, &o);
        let inertia: f64 = pts.iter().map(|pt| pt.mass * pt.pos(&x.theta).norm_squared()).sum();
        // dθ1 = dθ2 is a rigid rotation about the stance foot: H = -I ω with ω = 1.
        assert_close(hs, -inertia, 1e-13 * inertia, "rigid rotation: H = -I ω");
    }

    /// About any fixed point `p0`: `dH/dt = Σ (r_i - p0) × m_i g + (0 - p0) × R - u1`.
    #[test]
    fn angular_momentum_rate_about_any_point(p in any_params(), x in state(), u in inputs(),
                                             px in -2.0f64..2.0, py in -2.0f64..2.0) {
        let m = model(p);
        let p0 = Vector2::new(px, py);
        let c = contact(&m, &x, &u);
        let dd = c.ddtheta;
        assert_close(m.angular_momentum_about(&x, &p0), oracle_ang_mom(&p, &x, &p0),
                     1e-13 * (p.m_h + 2.0 * p.m) * (p.l + 2.0) * (p.l + 2.0) * x.dtheta.amax().max(1.0), "H about p0");
        let h = flow_step(&x, &dd, 1e-3);
        let hdot = d5(|s| oracle_ang_mom(&p, &along(&x, &dd, s), &p0), h);
        let pts = points(&p);
        let grav: f64 = pts.iter().map(|pt| cross(pt.pos(&x.theta) - p0, Vector2::new(0.0, -pt.mass * p.g))).sum();
        let expect = grav + cross(-p0, c.reaction.world) - u[0];
        let sc = (p.m_h + 2.0 * p.m) * (p.l + 2.0) * (p.l * (x.dtheta.norm_squared() + dd.amax()) + p.g) * (p.l + 2.0) + u.amax();
        assert_close(hdot, expect, 1e-8 * sc, "dH_p0/dt");
    }

    #[test]
    fn zmp_helpers(u1 in -50.0f64..50.0, urm in -5.0f64..5.0, rn in -100.0f64..100.0) {
        match zmp(u1, rn) {
            Some(z) => { prop_assert!(rn > 0.0); prop_assert_eq!(z, -u1 / rn); }
            None => prop_assert!(rn <= 0.0),
        }
        match zmp_with_reaction_moment(u1, urm, rn) {
            Some(z) => { prop_assert!(rn > 0.0); assert_close(z, -(u1 + urm) / rn, 1e-15 * z.abs(), "Eq. 15"); }
            None => prop_assert!(rn <= 0.0),
        }
    }
}

#[test]
fn zmp_none_for_bad_inputs() {
    assert_eq!(zmp(1.0, 0.0), None);
    assert_eq!(zmp(1.0, -1.0), None);
    assert_eq!(zmp(f64::NAN, 10.0), None);
    assert_eq!(zmp(f64::INFINITY, 10.0), None);
    assert_eq!(zmp(1.0, f64::NAN), None);
}

#[test]
fn negative_ankle_torque_puts_zmp_ahead_of_ankle() {
    // §4.2: u1 < 0 shifts the ZMP forward of the ankle, u1 > 0 behind it.
    let m = table1();
    let x = CompassState::new([-0.2, 0.2], [1.0, 0.3]);
    let ahead = contact(&m, &x, &Vector2::new(-0.05, 0.5));
    let behind = contact(&m, &x, &Vector2::new(0.15, 0.5));
    assert!(ahead.zmp.unwrap() > 0.0 && behind.zmp.unwrap() < 0.0);
}

fn sole_bound() -> impl Strategy<Value = SoleBound> {
    (0.01..0.1f64, 0.01..0.1f64, 0.0..0.9f64, 0.5..1.0f64)
        .prop_map(|(heel, toe, f, s)| SoleBound::new(heel, toe, f * heel.min(toe), s).unwrap())
}

proptest! {
    #![proptest_config(cfg(512))]

    /// At either end of the bound the ZMP of the machine, computed with the full dynamics (not
    /// the bound's affine model), lies exactly on its edge less the margin, with the counted
    /// fraction of `R_n`; inside the bound it lies between them.
    #[test]
    fn ankle_torque_bounds_put_the_zmp_on_the_margin(
        p in any_params(), x in state(), u in inputs(), sole in sole_bound(), f in 0.0..1.0f64,
    ) {
        let m = model(p);
        let Some([lo, hi]) = ankle_torque_bounds(&m, &x, &u, &sole) else {
            // Only when the ground cannot push at all without the ankle.
            prop_assert!(contact(&m, &x, &u).reaction.r_n <= 0.0);
            return Ok(());
        };
        prop_assert!(lo <= 0.0 && 0.0 <= hi, "[{lo}, {hi}]");
        let s = sole.normal_force_scale;
        // The ZMP as the sole sees it when only `s R_n` of the reaction is there.
        let zmp_scaled = |u_st: f64| {
            let r_n = contact(&m, &x, &(u + Vector2::new(u_st, 0.0))).reaction.r_n;
            -u_st / (s * r_n)
        };
        let scale = p.l * (1.0 + u.amax());
        assert_close(zmp_scaled(hi), -(sole.heel - sole.margin), 1e-10 * scale, "ZMP at the upper bound");
        assert_close(zmp_scaled(lo), sole.toe - sole.margin, 1e-10 * scale, "ZMP at the lower bound");
        let z = zmp_scaled(lo + f * (hi - lo));
        prop_assert!(-(sole.heel - sole.margin) - 1e-10 * scale <= z && z <= sole.toe - sole.margin + 1e-10 * scale);
    }
}

#[test]
fn ankle_torque_bounds_refuse_what_no_sole_carries() {
    let m = model(CompassParams::table1());
    let x = CompassState::new([-0.14, 0.14], [0.68, 0.62]);
    let sole = SoleBound::new(0.03, 0.06, 0.005, 0.88).unwrap();
    // A foot the ground does not push (the hip torque throws the swing leg up hard enough to
    // lift the walker): nothing to carry a torque.
    let lift = [1e4, -1e4].map(|u2| Vector2::new(0.0, u2));
    let lift = lift
        .iter()
        .find(|u| contact(&m, &x, u).reaction.r_n <= 0.0)
        .expect("a hip torque that lifts");
    assert_eq!(ankle_torque_bounds(&m, &x, lift, &sole), None);
    assert!(ankle_torque_bounds(&m, &x, &Vector2::new(f64::NAN, 0.0), &sole).is_none());
    // Table 1 standing on a 30/60 mm sole: the numbers the docs quote (about -1.7 ... +0.8 N·m).
    let [lo, hi] = ankle_torque_bounds(&m, &x, &Vector2::zeros(), &sole).unwrap();
    assert!(
        (-1.8..-1.5).contains(&lo) && (0.7..0.9).contains(&hi),
        "[{lo}, {hi}]"
    );
    for (h, t, mg, s) in [
        (0.0, 0.06, 0.0, 1.0),
        (0.03, 0.06, 0.031, 1.0),
        (0.03, 0.06, 0.0, 0.0),
        (0.03, f64::NAN, 0.0, 1.0),
    ] {
        assert!(SoleBound::new(h, t, mg, s).is_err(), "{h} {t} {mg} {s}");
    }
}
