//! Heel strike (Eqs. 4–6) against impulse–momentum laws computed in the test from the point
//! masses: angular momentum about the impact point and of the trailing leg about the hip,
//! linear momentum jump = impulse, Carnot's energy loss, relabelling and lift-off.

mod support;

use ecc_core::impact::{heel_strike, heel_strike_impulse, q_minus, q_plus};
use ecc_core::prelude::*;
use nalgebra::Vector2;
use proptest::prelude::*;
use support::*;

/// A pre-impact state exactly on the guard `theta1 + theta2 = 2 phi` with `theta1 - theta2 = 2 alpha`.
fn on_guard(phi: f64, alpha: f64, d: Vector2<f64>) -> CompassState {
    CompassState {
        theta: Vector2::new(phi + alpha, phi - alpha),
        dtheta: d,
    }
}

/// Momentum scale for tolerances.
fn mom_scale(p: &CompassParams, x: &CompassState) -> f64 {
    (p.m_h + 2.0 * p.m) * p.l * (p.l + 1.0) * x.dtheta.amax().max(1e-3)
}

struct Laws {
    /// Angular momentum about the impact point, before and after.
    h_impact: (f64, f64),
    /// Angular momentum of the trailing leg about the hip, before and after.
    h_trailing: (f64, f64),
    /// Linear momentum, before and after.
    p: (Vector2<f64>, Vector2<f64>),
    /// Kinetic energies before and after, and Carnot's loss `sum ½ m |Δv|²`.
    k: (f64, f64, f64),
}

/// Evaluates the conservation laws for a pre-impact state and a post-impact (relabelled) state
/// from the point-mass geometry alone. Pre-impact frame: old stance foot at the origin. Post: new
/// stance foot (= old swing foot `f`) at the origin, so world = `f + post position`.
fn laws(p: &CompassParams, pre: &CompassState, post: &CompassState) -> Laws {
    let pts = points(p);
    let f = swing_foot_point(p).pos(&pre.theta);
    // Pre: [hip, old stance mass (trailing leg), old swing mass (leading leg)].
    let pre_pos = [
        pts[0].pos(&pre.theta),
        pts[1].pos(&pre.theta),
        pts[2].pos(&pre.theta),
    ];
    let pre_vel = [pts[0].vel(pre), pts[1].vel(pre), pts[2].vel(pre)];
    // Post, in the same order of physical masses: hip, trailing leg's mass = new swing mass,
    // leading leg's mass = new stance mass; world positions.
    let post_pos = [
        f + pts[0].pos(&post.theta),
        f + pts[2].pos(&post.theta),
        f + pts[1].pos(&post.theta),
    ];
    let post_vel = [pts[0].vel(post), pts[2].vel(post), pts[1].vel(post)];
    let mass = [p.m_h, p.m, p.m];
    for i in 0..3 {
        let d = (pre_pos[i] - post_pos[i]).amax();
        assert!(
            d <= 1e-13 * p.l.max(1.0),
            "relabelled geometry: point {i} moved by {d:e}"
        );
    }
    let h_about = |pos: &[Vector2<f64>; 3], vel: &[Vector2<f64>; 3], o: Vector2<f64>| -> f64 {
        (0..3).map(|i| mass[i] * cross(pos[i] - o, vel[i])).sum()
    };
    let lin = |vel: &[Vector2<f64>; 3]| -> Vector2<f64> { (0..3).map(|i| vel[i] * mass[i]).sum() };
    let ke = |vel: &[Vector2<f64>; 3]| -> f64 { (0..3).map(|i| 0.5 * mass[i] * vel[i].norm_squared()).sum() };
    let carnot: f64 = (0..3)
        .map(|i| 0.5 * mass[i] * (post_vel[i] - pre_vel[i]).norm_squared())
        .sum();
    let hip = pre_pos[0];
    Laws {
        h_impact: (h_about(&pre_pos, &pre_vel, f), h_about(&post_pos, &post_vel, f)),
        h_trailing: (
            mass[1] * cross(pre_pos[1] - hip, pre_vel[1]),
            mass[1] * cross(post_pos[1] - hip, post_vel[1]),
        ),
        p: (lin(&pre_vel), lin(&post_vel)),
        k: (ke(&pre_vel), ke(&post_vel), carnot),
    }
}

fn check_impact(p: &CompassParams, pre: &CompassState, hs: &HeelStrike, what: &str) {
    let m = model(*p);
    let sc = mom_scale(p, pre);
    // Relabelling.
    assert_eq!(
        hs.post.theta,
        Vector2::new(pre.theta[1], pre.theta[0]),
        "{what}: relabelling"
    );
    let l = laws(p, pre, &hs.post);
    assert_close(
        l.h_impact.0,
        l.h_impact.1,
        1e-12 * sc,
        &format!("{what}: H about impact point"),
    );
    assert_close(
        l.h_trailing.0,
        l.h_trailing.1,
        1e-12 * sc,
        &format!("{what}: trailing leg H about hip"),
    );
    // Model's own angular momentum agrees with ours (post about the new stance foot = origin).
    assert_close(
        m.angular_momentum_about(&hs.post, &Vector2::zeros()),
        l.h_impact.1,
        1e-13 * sc,
        &format!("{what}: angular_momentum_about(post)"),
    );
    let f = m.kinematics(&pre.theta).swing_foot;
    assert_close(
        m.angular_momentum_about(pre, &f),
        l.h_impact.0,
        1e-13 * sc,
        &format!("{what}: angular_momentum_about(pre)"),
    );
    // Impulse = jump of linear momentum (no impulse at the trailing foot).
    assert_close_v(
        &hs.impulse,
        &(l.p.1 - l.p.0),
        1e-12 * sc,
        &format!("{what}: impulse = Δp"),
    );
    // Angular momentum about the OLD stance foot changes by the moment of the impulse applied at f.
    let h_old_pre = oracle_ang_mom(p, pre, &Vector2::zeros());
    let h_old_post = oracle_ang_mom(p, &hs.post, &(-f));
    assert_close(
        h_old_post - h_old_pre,
        cross(f, hs.impulse),
        1e-12 * sc,
        &format!("{what}: moment of the impulse"),
    );
    // Energy: never gained; the loss is Carnot's (kinetic energy of the velocity jumps).
    let ksc = sc * pre.dtheta.amax().max(1e-3) * (p.l + 1.0);
    assert!(
        hs.energy_change <= 1e-12 * ksc,
        "{what}: energy gained {:e}",
        hs.energy_change
    );
    assert_close(
        hs.energy_change,
        l.k.1 - l.k.0,
        1e-12 * ksc,
        &format!("{what}: energy_change"),
    );
    assert_close(
        l.k.1 - l.k.0,
        -l.k.2,
        1e-12 * ksc,
        &format!("{what}: Carnot loss"),
    );
    // Trailing-foot velocity = the post-impact swing foot's velocity.
    let tf = swing_foot_point(p).vel(&hs.post);
    assert_close_v(
        &hs.trailing_foot_velocity,
        &tf,
        1e-12 * sc,
        &format!("{what}: trailing foot velocity"),
    );
}

proptest! {
    #![proptest_config(cfg(512))]

    #[test]
    fn heel_strike_obeys_impulse_momentum_laws(
        p in any_params(),
        alpha in 0.02f64..0.6,
        d in (-4.0f64..4.0, -4.0f64..4.0).prop_map(|(a, b)| Vector2::new(a, b)),
    ) {
        let pre = on_guard(p.phi, alpha, d);
        let m = model(p);
        prop_assert!(m.heel_strike_guard(&pre.theta).abs() <= 1e-15);
        prop_assert!(m.swing_foot_clearance(&pre.theta).abs() <= 1e-14 * p.l);
        let q = heel_strike(&m, &pre);
        check_impact(&p, &pre, &q, "Q form");
        let i = heel_strike_impulse(&m, &pre).expect("impulse form solvable");
        check_impact(&p, &pre, &i, "impulse form");
        // The two forms agree.
        // (Relative to the larger of the pre- and post-impact rates: a light, short swing leg can
        // leave the impact ten times faster than it arrived.)
        let sc = mom_scale(&p, &pre);
        let rate = d.amax().max(q.post.dtheta.amax()).max(1e-3);
        assert_close_v(&q.post.dtheta, &i.post.dtheta, 1e-10 * rate, "forms: dtheta⁺");
        assert_close_v(&q.impulse, &i.impulse, 1e-10 * sc, "forms: impulse");
        assert_close(q.energy_change, i.energy_change, 1e-10 * sc * rate, "forms: energy change");
        assert_close_v(&q.trailing_foot_velocity, &i.trailing_foot_velocity, 1e-10 * p.l * rate, "forms: trailing foot");
        // The paper's matrices hold: Q⁺ dtheta⁺ = Q⁻ dtheta⁻.
        let r = q_plus(&m, alpha) * q.post.dtheta - q_minus(&m, alpha) * pre.dtheta;
        prop_assert!(r.amax() <= 1e-12 * sc, "Q⁺ dθ⁺ - Q⁻ dθ⁻ = {}", r);
        // A post-impact state is on the guard but has the legs uncrossed: it never re-fires.
        prop_assert!(m.heel_strike_guard(&q.post.theta).abs() <= 1e-15);
        prop_assert!(!m.is_heel_strike(&q.post));
        prop_assert!(q.post.alpha() < 0.0);
        prop_assert_eq!(q.post.alpha(), -pre.alpha());
    }

    #[test]
    fn heel_strike_is_linear_in_velocity(p in any_params(), alpha in 0.02f64..0.6, s in -3.0f64..3.0) {
        let m = model(p);
        let a = heel_strike(&m, &on_guard(p.phi, alpha, Vector2::new(1.0, 0.0))).post.dtheta;
        let b = heel_strike(&m, &on_guard(p.phi, alpha, Vector2::new(0.0, 1.0))).post.dtheta;
        let d = Vector2::new(s, 0.7 - s);
        let c = heel_strike(&m, &on_guard(p.phi, alpha, d)).post.dtheta;
        assert_close_v(&c, &(a * d[0] + b * d[1]), 1e-13 * (a.amax() + b.amax()) * 4.0, "linearity");
    }

    /// On typical gait states of the Table 1 machine the trailing foot lifts off and the ground
    /// pushes at the new stance foot: the single-impact model holds.
    #[test]
    fn trailing_foot_lifts_off_on_gait_states(
        phi in 0.0f64..0.05,
        alpha in 0.15f64..0.3,
        d1 in 0.8f64..1.3,
        d2 in -0.3f64..0.3,
    ) {
        let p = CompassParams::table1().with_slope(phi);
        let m = model(p);
        let pre = on_guard(phi, alpha, Vector2::new(d1, d2));
        prop_assert!(m.is_heel_strike(&pre));
        for hs in [heel_strike(&m, &pre), heel_strike_impulse(&m, &pre).unwrap()] {
            prop_assert!(hs.trailing_foot_velocity[1] > 0.0, "trailing foot vy {}", hs.trailing_foot_velocity[1]);
            prop_assert!(hs.impulse[1] > 0.0, "impulse y {}", hs.impulse[1]);
            prop_assert!(hs.trailing_foot_lifts_off());
            prop_assert!(hs.post.dtheta[0] > 0.0, "CH2 after impact: dθ1⁺ = {}", hs.post.dtheta[0]);
            prop_assert!(hs.energy_change < 0.0);
        }
    }

    #[test]
    fn guard_and_clearance_match_geometry(p in any_params(), x in state()) {
        let m = model(p);
        let f = swing_foot_point(&p).pos(&x.theta);
        // Clearance: height of the foot along the slope normal (sin phi, cos phi) (downhill +x).
        let clear = f[0] * p.phi.sin() + f[1] * p.phi.cos();
        assert_close(m.swing_foot_clearance(&x.theta), clear, 1e-14 * p.l * 4.0, "clearance");
        // clearance = l (cos(theta1 - phi) - cos(theta2 - phi)) = -2 l sin(guard/2) sin((θ1-θ2)/2).
        let g = m.heel_strike_guard(&x.theta);
        assert_close(g, x.theta[0] + x.theta[1] - 2.0 * p.phi, 1e-15 * 8.0, "guard");
        assert_close(clear, -2.0 * p.l * (0.5 * g).sin() * x.alpha().sin(), 1e-14 * p.l * 4.0, "clearance factorised");
        prop_assert_eq!(m.heel_strike_guard_rate(&x), x.dtheta[0] + x.dtheta[1]);
        prop_assert_eq!(m.is_heel_strike(&x), x.theta[0] > x.theta[1] && x.dtheta[0] + x.dtheta[1] > 0.0);
    }

    #[test]
    fn a_dropped_ground_moves_the_guard_to_the_foothold_below(p in any_params(), x in state(), d in -0.2f64..0.2) {
        let m = model(p);
        let drop = d * p.l;
        let md = m.with_ground_drop(drop).unwrap();
        let f = swing_foot_point(&p).pos(&x.theta);
        // The next ground: the line of slope phi through (0, -drop); the guard is the foot's
        // depth below it, along the normal (sin phi, cos phi).
        let depth = -((f[0] * p.phi.sin() + f[1] * p.phi.cos()) + drop * p.phi.cos());
        assert_close(md.heel_strike_guard(&x.theta), depth, 1e-14 * p.l * 8.0, "dropped guard");
        // Its rate is the derivative along the motion (five-point difference in time).
        let along = |t: f64| md.heel_strike_guard(&(x.theta + x.dtheta * t));
        assert_close(md.heel_strike_guard_rate(&x), d5(along, 1e-4), 1e-8 * (1.0 + x.dtheta.norm()) * p.l, "rate");
        prop_assert_eq!(md.is_heel_strike(&x), x.theta[0] > x.theta[1] && md.heel_strike_guard_rate(&x) > 0.0);
        // With the legs crossed, the depth has the sign of the angle form at no drop.
        if x.theta[0] - x.theta[1] > 1e-3 {
            let tiny = m.with_ground_drop(1e-300).unwrap();
            let g0 = m.heel_strike_guard(&x.theta);
            if g0.abs() > 1e-9 {
                prop_assert_eq!(tiny.heel_strike_guard(&x.theta) > 0.0, g0 > 0.0);
            }
        }
        // A drop of zero is the surface itself, bit for bit; a drop beyond half a leg is refused.
        prop_assert_eq!(m.with_ground_drop(0.0).unwrap(), m);
        prop_assert!(m.with_ground_drop(0.6 * p.l).is_err() && m.with_ground_drop(f64::NAN).is_err());
    }
}

#[test]
fn table1_level_heel_strike_reference_values() {
    // A symmetric level-ground strike: alpha = 0.2, dθ⁻ = [1.0, 0.2].
    let p = CompassParams::table1();
    let m = model(p);
    let pre = on_guard(0.0, 0.2, Vector2::new(1.0, 0.2));
    let hs = heel_strike(&m, &pre);
    check_impact(&p, &pre, &hs, "table1");
    assert!(hs.trailing_foot_lifts_off());
    // Energy loss is a small fraction of the kinetic energy for this heavy-hip machine.
    let k = m.kinetic_energy(&pre);
    assert!(
        -hs.energy_change > 0.0 && -hs.energy_change < 0.5 * k,
        "loss {} of {}",
        -hs.energy_change,
        k
    );
}

#[test]
fn zero_velocity_impact_is_trivial() {
    let m = table1();
    let pre = on_guard(0.0, 0.25, Vector2::zeros());
    for hs in [heel_strike(&m, &pre), heel_strike_impulse(&m, &pre).unwrap()] {
        assert_eq!(hs.post.dtheta.amax(), 0.0);
        assert_eq!(hs.impulse.amax(), 0.0);
        assert_eq!(hs.energy_change, 0.0);
    }
}
