//! The controllers against the energy laws they must realise (Eqs. 11, 13, 17, 21–28, 31–34),
//! their mode logic, robustness on singular / extreme / non-finite states, and closed-loop energy
//! histories integrated in the test (RK4 on the exact dynamics).

mod support;

use ecc_core::control::ecc_zmp::{SURFACE_ANKLE, SURFACE_HIP};
use ecc_core::control::torque_ratio_solution;
use ecc_core::prelude::*;
use nalgebra::Vector2;
use proptest::prelude::*;
use support::*;

/// Limits wide enough that the energy laws are never clamped on the test's states.
fn wide() -> Limits {
    Limits::new(1e12, 1e12, 1e-9).unwrap()
}

/// Power `dtheta1 u1 + (dtheta1 - dtheta2) u2`, computed here (docs/conventions.md, Eq. 13), and the
/// magnitude of its terms for round-off tolerances.
fn power(x: &CompassState, u: &Vector2<f64>) -> (f64, f64) {
    let (d1, d2) = (x.dtheta[0], x.dtheta[1]);
    let p = d1 * u[0] + (d1 - d2) * u[1];
    let mag = (d1 * u[0]).abs() + (d1 * u[1]).abs() + (d2 * u[1]).abs();
    (p, mag)
}

/// `power == target` to 1e-12 relative to the larger of the target and the terms of the sum.
#[track_caller]
fn assert_power(x: &CompassState, u: &Vector2<f64>, target: f64, what: &str) {
    let (p, mag) = power(x, u);
    assert_close(p, target, 1e-12 * mag.max(target.abs()), what);
}

fn zmp_state() -> impl Strategy<Value = CompassState> {
    (-0.6f64..0.6, -0.6f64..0.6, -3.0f64..3.0, -3.0f64..3.0)
        .prop_map(|(a, b, c, d)| CompassState::new([a, b], [c, d]))
}

proptest! {
    #![proptest_config(cfg(1024))]

    // -------------------------------------------------------------------------------------
    // ECC with constant torque ratio, Eq. 28.

    #[test]
    fn ecc_ratio_power_is_lambda(lambda in -2.0f64..2.0, mu in 0.0f64..30.0, x in state(), t in -10.0f64..10.0) {
        let m = table1();
        for c in [EccRatio::new(lambda, mu).unwrap(), EccRatio::new(lambda, mu).unwrap().with_limits(wide())] {
            let out = c.compute(&m, t, &x);
            prop_assert!(out.u.iter().all(|v| v.is_finite()));
            let d = (mu + 1.0) * x.dtheta[0] - x.dtheta[1];
            if d.abs() < 0.5 * 1e-9 {
                prop_assert!(out.status.contains(Status::DENOMINATOR_SATURATED));
            }
            if out.status.is_ok() {
                assert_power(&x, &out.u, lambda, "ECC: dE/dt = lambda");
                prop_assert_eq!(out.u[0], mu * out.u[1], "u1 = mu u2");
                assert_close(m.power(&x, &out.u), lambda, 1e-12 * power(&x, &out.u).1.max(lambda.abs()), "model.power");
            }
        }
        // With wide limits only a tiny denominator can make it inexact.
        let out = EccRatio::new(lambda, mu).unwrap().with_limits(wide()).compute(&m, t, &x);
        let d = (mu + 1.0) * x.dtheta[0] - x.dtheta[1];
        if d.abs() > 2e-9 && (lambda / d).abs() * (mu + 1.0) < 1e11 {
            prop_assert!(out.status.is_ok(), "status {} at D = {}", out.status, d);
        }
    }

    // -------------------------------------------------------------------------------------
    // Goswami's energy tracking, Eqs. 26–27.

    #[test]
    fn etc_power_is_proportional_to_energy_error(
        p in any_params(), x in state(), lambda_etc in 0.01f64..50.0, mu in 0.0f64..30.0, e_star in -50.0f64..50.0,
    ) {
        let m = model(p);
        let c = EnergyTracking::new(lambda_etc, mu, e_star).unwrap().with_limits(wide());
        let out = c.compute(&m, 0.0, &x);
        let e = oracle_energy(&p, &x);
        let target = -lambda_etc * (e - e_star);
        if out.status.is_ok() {
            let tol_e = 1e-13 * lambda_etc * (e.abs() + oracle_kinetic(&p, &x) + (p.m_h + 2.0 * p.m) * p.g * p.l * 2.0);
            let (pw, mag) = power(&x, &out.u);
            assert_close(pw, target, 1e-12 * mag.max(target.abs()) + tol_e, "ETC: dE/dt = -λ(E - E*)");
            prop_assert_eq!(out.u[0], mu * out.u[1]);
        } else {
            prop_assert!(out.status.contains(Status::DENOMINATOR_SATURATED), "{}", out.status);
        }
        prop_assert_eq!(c.e_star(), e_star);
    }

    // -------------------------------------------------------------------------------------
    // Energy feedback, Eqs. 31–34.

    #[test]
    fn energy_feedback_power_tracks_reference(
        p in any_params(), x in state(), lambda in -1.0f64..1.0, mu in 0.0f64..30.0, zeta in 0.0f64..10.0,
        e0 in 0.0f64..50.0, t_step in -5.0f64..5.0, s in 0.0f64..2.0,
    ) {
        let m = model(p);
        let mut c = EnergyFeedback::new(lambda, mu, zeta, e0).unwrap().with_limits(wide());
        c.begin_step(&m, t_step, &x);
        let t = t_step + s;
        let e_d = e0 + lambda * s;
        assert_close(c.reference_energy(t), e_d, 1e-13 * (e0.abs() + 1.0), "E_d(s) = E0 + lambda s");
        let out = c.compute(&m, t, &x);
        let e = oracle_energy(&p, &x);
        let target = lambda - zeta * (e - e_d);
        if out.status.is_ok() {
            let tol_e = 1e-13 * zeta * (e.abs() + e_d.abs() + oracle_kinetic(&p, &x) + (p.m_h + 2.0 * p.m) * p.g * p.l * 2.0);
            let (pw, mag) = power(&x, &out.u);
            assert_close(pw, target, 1e-12 * mag.max(target.abs()) + tol_e, "EF: dE/dt = λ - ζ(E - E_d)");
            prop_assert_eq!(out.u[0], mu * out.u[1]);
        }
        // A non-finite begin_step time leaves the virtual-time origin alone.
        c.begin_step(&m, f64::NAN, &x);
        assert_close(c.reference_energy(t), e_d, 1e-13 * (e0.abs() + 1.0), "NaN t ignored");
        // zeta = 0 is ECC with torque ratio.
        let ef0 = EnergyFeedback::new(lambda, mu, 0.0, e0).unwrap().compute(&m, t, &x);
        let ecc = EccRatio::new(lambda, mu).unwrap().compute(&m, t, &x);
        prop_assert_eq!(ef0, ecc);
    }

    // -------------------------------------------------------------------------------------
    // ECC with ZMP manipulation, Eqs. 16–25.

    #[test]
    fn ecc_zmp_modes(
        lambda in 0.01f64..1.0, u_plus in 0.01f64..1.0, u_minus in -1.0f64..-0.001, psi in -0.2f64..0.3,
        x0 in zmp_state(), x in zmp_state(), xs in zmp_state(),
    ) {
        let m = table1();
        let mut c = EccZmp::new(lambda, u_plus, u_minus, psi, AnkleRule::Power).unwrap().with_limits(wide());
        c.begin_step(&m, 0.0, &x0);
        // The initial mode follows Eq. 20 and theta1 vs psi.
        let expect = if x0.theta[0] >= psi {
            EccZmpMode::Hip
        } else if lambda - x0.dtheta[0] * u_plus > 0.0 {
            EccZmpMode::AnklePositive
        } else {
            EccZmpMode::AnkleNegative
        };
        prop_assert_eq!(c.mode(), expect);
        let w = x.dtheta[0] - x.dtheta[1];
        // Ankle modes.
        if c.mode() != EccZmpMode::Hip {
            let out = c.compute(&m, 0.1, &x);
            let u1 = if c.mode() == EccZmpMode::AnkleNegative { u_minus } else { u_plus };
            prop_assert_eq!(out.u[0], u1);
            if w.abs() >= 1e-9 {
                prop_assert!(out.status.is_ok(), "{}", out.status);
                assert_power(&x, &out.u, lambda, "ankle mode: dE/dt = lambda");
            } else {
                prop_assert!(out.status.contains(Status::DENOMINATOR_SATURATED));
            }
            let surf = c.switching_surfaces(&m, 0.1, &x);
            prop_assert_eq!(surf[SURFACE_HIP], Some(x.theta[0] - psi));
            if c.mode() == EccZmpMode::AnkleNegative {
                prop_assert_eq!(surf[SURFACE_ANKLE], Some(lambda - x.dtheta[0] * u_plus), "Eq. 19");
                c.on_switch(&m, 0.1, &x, SURFACE_ANKLE);
                prop_assert_eq!(c.mode(), EccZmpMode::AnklePositive);
                prop_assert_eq!(c.compute(&m, 0.1, &x).u[0], u_plus);
            } else {
                prop_assert_eq!(surf[SURFACE_ANKLE], None);
            }
            // The hip switch at xs: u (both components) continuous.
            let before = c.compute(&m, 0.2, &xs);
            c.on_switch(&m, 0.2, &xs, SURFACE_HIP);
            prop_assert_eq!(c.mode(), EccZmpMode::Hip);
            let after = c.compute(&m, 0.2, &xs);
            let ws = xs.dtheta[0] - xs.dtheta[1];
            if ws.abs() >= 1e-9 && xs.dtheta[0].abs() >= 1e-9 && before.status.is_ok() {
                assert_close(after.u[1], before.u[1], 1e-12 * before.u[1].abs().max(1e-300) + 1e-15, "u2 continuous at the hip switch");
                // u1 follows; its round-off is amplified by |w u2 / dtheta1|.
                let amp = (ws * after.u[1] / xs.dtheta[0]).abs() + (lambda / xs.dtheta[0]).abs();
                assert_close(after.u[0], before.u[0], 1e-12 * (amp + before.u[0].abs()), "u1 continuous at the hip switch");
                // Eq. 25.
                assert_close(c.eta(), (lambda - xs.dtheta[0] * u_plus) / (ws * ws), 1e-12 * c.eta().abs(), "eta");
            }
        }
        // Hip mode at an arbitrary state: u2 = eta w (Eq. 22), power = lambda (Eq. 21).
        prop_assert_eq!(c.mode(), EccZmpMode::Hip);
        prop_assert_eq!(c.switching_surfaces(&m, 0.3, &x), [None, None]);
        let out = c.compute(&m, 0.3, &x);
        // (eta is huge when the switch came near dθ1 = dθ2; then the limits may clamp.)
        let u2 = c.eta() * w;
        let u1 = (lambda - w * u2) / x.dtheta[0];
        let limited = !(u2.abs() <= 1e12 && u1.abs() <= 1e12);
        if x.dtheta[0].abs() < 1e-9 {
            prop_assert!(out.status.contains(Status::DENOMINATOR_SATURATED));
        } else if limited {
            prop_assert!(
                out.status.contains(Status::TORQUE_LIMITED) || out.status.contains(Status::NON_FINITE_OUTPUT),
                "{}", out.status
            );
        } else {
            prop_assert!(out.status.is_ok(), "{}", out.status);
            prop_assert_eq!(out.u[1], u2, "Eq. 22");
            assert_power(&x, &out.u, lambda, "hip mode: dE/dt = lambda");
        }
        // Further switches in Hip mode do nothing.
        let eta = c.eta();
        c.on_switch(&m, 0.3, &x, SURFACE_HIP);
        c.on_switch(&m, 0.3, &x, SURFACE_ANKLE);
        prop_assert_eq!((c.mode(), c.eta()), (EccZmpMode::Hip, eta));
        // begin_step re-arms the step.
        let mut x_new = x0;
        x_new.theta[0] = psi - 0.1;
        c.begin_step(&m, 1.0, &x_new);
        prop_assert!(c.mode() != EccZmpMode::Hip);
    }

    /// Reaching `theta1 = psi` while still in AnkleNegative: the hip switch uses u⁻ (continuity).
    #[test]
    fn ecc_zmp_hip_switch_from_ankle_negative_is_continuous(
        lambda in 0.01f64..0.5, u_plus in 0.2f64..1.0, u_minus in -1.0f64..-0.001, xs in zmp_state(),
    ) {
        let m = table1();
        let mut c = EccZmp::new(lambda, u_plus, u_minus, 0.05, AnkleRule::Power).unwrap().with_limits(wide());
        c.begin_step(&m, 0.0, &CompassState::new([-0.2, 0.2], [5.0, 0.0]));
        prop_assert_eq!(c.mode(), EccZmpMode::AnkleNegative);
        let before = c.compute(&m, 0.1, &xs);
        prop_assert_eq!(before.u[0], u_minus);
        c.on_switch(&m, 0.1, &xs, SURFACE_HIP);
        prop_assert_eq!(c.mode(), EccZmpMode::Hip);
        let after = c.compute(&m, 0.1, &xs);
        let ws = xs.dtheta[0] - xs.dtheta[1];
        if ws.abs() >= 1e-9 && xs.dtheta[0].abs() >= 1e-9 {
            assert_close(after.u[1], before.u[1], 1e-12 * before.u[1].abs(), "u2 continuous");
            let amp = (ws * after.u[1] / xs.dtheta[0]).abs() + (lambda / xs.dtheta[0]).abs();
            assert_close(after.u[0], u_minus, 1e-12 * (amp + u_minus.abs()), "u1 continuous (= u⁻)");
        }
    }

    #[test]
    fn virtual_gravity_torques_are_the_equivalent_torques(p in any_params(), x in state(), phi in -0.35f64..0.35) {
        let m = model(CompassParams { phi: 0.0, ..p });
        let out = VirtualGravity::new(phi).unwrap().with_limits(wide()).compute(&m, 0.0, &x);
        prop_assert!(out.status.is_ok());
        // Generalized force of a horizontal field g tan(phi) on every mass, by virtual work
        // (x_hip = l sin θ1, x_st = a sin θ1, x_sw = l sin θ1 - b sin θ2), mapped by S⁻¹.
        let gx = p.g * phi.tan();
        let pts = points(&p);
        let tau: Vector2<f64> = pts.iter().map(|pt| pt.jac(&x.theta).transpose() * Vector2::new(gx * pt.mass, 0.0)).sum();
        let u = Vector2::new(tau[0] + tau[1], -tau[1]);
        assert_close_v(&out.u, &u, 1e-13 * (gx.abs() * (p.m_h + 2.0 * p.m) * p.l + 1e-300), "VG torques");
    }
}

// -----------------------------------------------------------------------------------------
// Mode logic, by hand.

#[test]
fn ecc_zmp_fig5_sequence_and_poll() {
    let m = table1();
    let mut c = EccZmp::fig5();
    assert_eq!(c.lambda(), 0.07);
    // Just after impact: theta1 < psi, lambda <= dtheta1 u⁺ (0.07 <= 0.15): u⁻ (ZMP forward).
    let x0 = CompassState::new([-0.2, 0.2], [1.0, 0.4]);
    c.begin_step(&m, 0.0, &x0);
    assert_eq!(c.mode(), EccZmpMode::AnkleNegative);
    assert_eq!(c.poll_switches(&m, 0.0, &x0), 0);
    assert_eq!(c.compute(&m, 0.0, &x0).u[0], -0.05);
    // dtheta1 fell to 0.4: lambda > dtheta1 u⁺ (0.07 > 0.06): switch to u⁺.
    let x1 = CompassState::new([-0.05, 0.1], [0.4, -0.3]);
    assert_eq!(c.poll_switches(&m, 0.2, &x1), 1);
    assert_eq!(c.mode(), EccZmpMode::AnklePositive);
    assert_eq!(c.compute(&m, 0.2, &x1).u[0], 0.15);
    // theta1 passes psi: hip mode; both surfaces fired at once also works.
    let x2 = CompassState::new([0.06, -0.1], [0.4, -1.0]);
    let before = c.compute(&m, 0.3, &x2);
    assert_eq!(c.poll_switches(&m, 0.3, &x2), 1);
    assert_eq!(c.mode(), EccZmpMode::Hip);
    let after = c.compute(&m, 0.3, &x2);
    assert_close(after.u[1], before.u[1], 1e-14, "u2 continuous");
    assert_close(after.u[0], before.u[0], 1e-14, "u1 continuous");
    assert!(c.eta() > 0.0, "Eq. 23: eta > 0 when lambda > dθ1 u⁺ and w ≠ 0");
    assert_eq!(c.poll_switches(&m, 0.3, &x2), 0);

    let mut c = EccZmp::fig5();
    c.begin_step(&m, 0.0, &x0);
    assert_eq!(c.poll_switches(&m, 0.3, &x2), 2, "ankle then hip in one poll");
    assert_eq!(c.mode(), EccZmpMode::Hip);
}

#[test]
fn ecc_zmp_virtual_time_rule() {
    let m = table1();
    let mut c = EccZmp::new(0.07, 0.15, -0.05, 0.05, AnkleRule::VirtualTime { t_switch: 0.1 }).unwrap();
    let x = CompassState::new([-0.2, 0.2], [0.1, 0.4]); // lambda > dθ1 u⁺: irrelevant for this rule
    c.begin_step(&m, 2.0, &x);
    assert_eq!(c.mode(), EccZmpMode::AnkleNegative);
    let s = c.switching_surfaces(&m, 2.05, &x);
    assert_close(s[SURFACE_ANKLE].unwrap(), -0.05, 1e-15, "s - T");
    assert_eq!(c.poll_switches(&m, 2.05, &x), 0);
    assert_eq!(c.poll_switches(&m, 2.1 + 1e-12, &x), 1);
    assert_eq!(c.mode(), EccZmpMode::AnklePositive);
    // The virtual time restarts at every begin_step.
    c.begin_step(&m, 5.0, &x);
    assert_eq!(c.mode(), EccZmpMode::AnkleNegative);
    assert_eq!(c.poll_switches(&m, 5.05, &x), 0);
}

#[test]
fn torque_ratio_solution_is_the_minimum_structure() {
    let lim = Limits::default();
    let dth = Vector2::new(0.8, 0.3);
    let out = torque_ratio_solution(0.34, 10.0, &dth, &lim);
    let x = CompassState {
        theta: Vector2::zeros(),
        dtheta: dth,
    };
    assert_power(&x, &out.u, 0.34, "Eq. 28");
    assert_eq!(out.u[0], 10.0 * out.u[1]);
    // Limits: clamping keeps the sign and flags.
    let big = torque_ratio_solution(1e6, 10.0, &dth, &lim);
    assert_eq!(big.u, Vector2::new(100.0, 100.0));
    assert!(big.status.contains(Status::TORQUE_LIMITED));
    let neg = torque_ratio_solution(-1e6, 10.0, &dth, &lim);
    assert_eq!(neg.u, Vector2::new(-100.0, -100.0));
    // Denominator clamped with its sign.
    let sat = torque_ratio_solution(1e-9, 1.0, &Vector2::new(1.0, 2.0 - 1e-9), &lim);
    assert!(sat.status.contains(Status::DENOMINATOR_SATURATED));
    assert!(sat.u[1] > 0.0);
    let sat = torque_ratio_solution(1e-9, 1.0, &Vector2::new(1.0, 2.0 + 1e-9), &lim);
    assert!(sat.u[1] < 0.0);
    assert_close(sat.u[1], -1e-9 / 1e-6, 1e-15, "clamped to -denom_min");
}

// -----------------------------------------------------------------------------------------
// Robustness: every controller, every state.

const LIMITS_MAX: f64 = 100.0;

/// Every controller of the crate, EccZmp in each of its modes.
fn all_controllers(m: &CompassModel) -> Vec<(&'static str, Box<dyn Controller>)> {
    let mut v: Vec<(&'static str, Box<dyn Controller>)> = vec![
        ("Passive", Box::new(Passive)),
        ("VirtualGravity", Box::new(VirtualGravity::new(0.05).unwrap())),
        ("EccRatio", Box::new(EccRatio::new(0.34, 10.0).unwrap())),
        (
            "EnergyTracking",
            Box::new(EnergyTracking::new(10.0, 10.0, 22.0).unwrap()),
        ),
        (
            "EnergyFeedback",
            Box::new(EnergyFeedback::new(0.34, 10.0, 5.0, 21.8575).unwrap()),
        ),
    ];
    let x0 = CompassState::new([-0.2, 0.2], [1.0, 0.4]);
    let xs = CompassState::new([0.05, -0.05], [0.8, -0.5]);
    let mut neg = EccZmp::fig5();
    neg.begin_step(m, 0.0, &x0);
    assert_eq!(neg.mode(), EccZmpMode::AnkleNegative);
    let mut pos = neg;
    pos.on_switch(m, 0.1, &x0, SURFACE_ANKLE);
    assert_eq!(pos.mode(), EccZmpMode::AnklePositive);
    let mut hip = pos;
    hip.on_switch(m, 0.2, &xs, SURFACE_HIP);
    assert_eq!(hip.mode(), EccZmpMode::Hip);
    v.push(("EccZmp/AnkleNegative", Box::new(neg)));
    v.push(("EccZmp/AnklePositive", Box::new(pos)));
    v.push(("EccZmp/Hip", Box::new(hip)));
    v
}

const EXTREMES: [f64; 21] = [
    0.0,
    -0.0,
    5e-324,
    -5e-324,
    1e-300,
    -1e-300,
    1e-7,
    -1e-7,
    0.5,
    -0.5,
    1.0,
    -1.0,
    1e3,
    -1e3,
    1e150,
    -1e150,
    1e300,
    -1e300,
    f64::MAX,
    f64::MIN,
    f64::MIN_POSITIVE,
];

#[test]
fn finite_output_and_limits_for_any_finite_state() {
    let m = table1();
    for (name, c) in all_controllers(&m) {
        for &a in &EXTREMES {
            for &b in &EXTREMES {
                for &d1 in &EXTREMES {
                    for &d2 in &EXTREMES {
                        let x = CompassState::new([a, b], [d1, d2]);
                        for t in [0.0, 1e300] {
                            let out = c.compute(&m, t, &x);
                            assert!(out.u.iter().all(|v| v.is_finite()), "{name} {x:?}: {:?}", out.u);
                            assert!(out.u.amax() <= LIMITS_MAX, "{name} {x:?}: {:?}", out.u);
                            assert!(!out.status.contains(Status::NON_FINITE_STATE), "{name}: {x:?}");
                            if out.status.contains(Status::NON_FINITE_OUTPUT) {
                                assert_eq!(out.u.amax(), 0.0, "{name}: non-finite output is zero torque");
                            }
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn singular_states_saturate_and_flag() {
    let m = table1();
    let mu = 10.0;
    let cases: Vec<(&str, CompassState)> = vec![
        ("dθ1 = dθ2 (CH3)", CompassState::new([0.1, -0.1], [0.7, 0.7])),
        (
            "(mu+1)dθ1 = dθ2",
            CompassState::new([0.1, -0.1], [0.1, (mu + 1.0) * 0.1]),
        ),
        ("dθ1 = 0", CompassState::new([0.1, -0.1], [0.0, -0.8])),
        ("at rest", CompassState::new([0.0, 0.0], [0.0, 0.0])),
    ];
    for (what, x) in cases {
        let w = x.dtheta[0] - x.dtheta[1];
        let dr = (mu + 1.0) * x.dtheta[0] - x.dtheta[1];
        for (name, c) in all_controllers(&m) {
            let out = c.compute(&m, 0.0, &x);
            assert!(
                out.u.iter().all(|v| v.is_finite()) && out.u.amax() <= LIMITS_MAX,
                "{name} at {what}"
            );
            let singular = match name {
                "EccRatio" | "EnergyTracking" | "EnergyFeedback" => dr == 0.0,
                "EccZmp/AnkleNegative" | "EccZmp/AnklePositive" => w == 0.0,
                "EccZmp/Hip" => x.dtheta[0] == 0.0,
                _ => false,
            };
            if singular {
                assert!(
                    out.status.contains(Status::DENOMINATOR_SATURATED),
                    "{name} at {what}: {}",
                    out.status
                );
                assert!(!out.status.is_ok());
            } else if name.starts_with("Ecc") && out.status.is_ok() {
                assert_power(&x, &out.u, if name == "EccRatio" { 0.34 } else { 0.07 }, name);
            }
        }
    }
}

/// `Status::is_ok()` promises the exact law. Checked on every finite state whose exact output is
/// representable (|entries| <= 1e300), in a scaled form that cannot overflow.
#[test]
fn ok_status_means_exact_law_on_extreme_states() {
    let m = table1();
    let vals: Vec<f64> = EXTREMES.iter().copied().filter(|v| v.abs() <= 1e300).collect();
    for (name, c) in all_controllers(&m) {
        let target = match name {
            "EccRatio" => Some(0.34),
            n if n.starts_with("EccZmp") => Some(0.07),
            _ => None,
        };
        let Some(lambda) = target else { continue };
        for &a in &vals {
            for &b in &vals {
                for &d1 in &vals {
                    for &d2 in &vals {
                        let x = CompassState::new([a, b], [d1, d2]);
                        let out = c.compute(&m, 0.0, &x);
                        if !out.status.is_ok() {
                            continue;
                        }
                        let s = d1.abs().max(d2.abs()).max(1.0);
                        let (e1, e2) = (d1 / s, d2 / s);
                        let pw = e1 * out.u[0] + (e1 - e2) * out.u[1];
                        let mag = (e1 * out.u[0]).abs() + (e1 * out.u[1]).abs() + (e2 * out.u[1]).abs();
                        assert!(
                            (pw - lambda / s).abs() <= 1e-12 * mag.max(lambda / s),
                            "{name}: status ok but dE/dt != lambda at {x:?}: u = {:?}",
                            out.u
                        );
                    }
                }
            }
        }
    }
}

/// At |dtheta| ~ f64::MAX a law's denominator overflows to ±inf (`(mu + 1) dθ1 - dθ2` for the
/// torque-ratio laws, `dθ1 - dθ2` for the ankle modes): the division returns 0, so the output is
/// not the law (dE/dt != lambda), yet the status says `OK`. Every such case is listed.
#[test]
fn overflowing_denominator_is_flagged() {
    let m = table1();
    let big = [f64::MAX, f64::MIN, 0.9 * f64::MAX];
    let mut bad = vec![];
    for (name, c) in all_controllers(&m) {
        // The laws whose u2 is a quotient `N / D` with N != 0 here: u2 = 0 is never the law.
        // (Hip mode's u2 = eta (dθ1 - dθ2) is legitimately 0 at dθ1 = dθ2.)
        if !matches!(name, "EccRatio" | "EccZmp/AnkleNegative" | "EccZmp/AnklePositive") {
            continue;
        }
        for &d1 in &big {
            for d2 in [0.0, 1.0, -f64::MAX, f64::MAX] {
                let x = CompassState::new([0.1, -0.1], [d1, d2]);
                let out = c.compute(&m, 0.0, &x);
                if out.status.is_ok() && out.u[1] == 0.0 {
                    bad.push(format!(
                        "{name} at dθ = [{d1:e}, {d2:e}]: u = {:?}, status ok",
                        out.u.as_slice()
                    ));
                }
            }
        }
    }
    assert!(
        bad.is_empty(),
        "overflowed denominator reported as exact:\n{}",
        bad.join("\n")
    );
}

#[test]
fn non_finite_states_give_zero_torque_and_flag() {
    let m = table1();
    let good = CompassState::new([0.1, -0.1], [1.0, 0.2]);
    let mut bad = vec![];
    for (name, c) in all_controllers(&m) {
        let mut cases = vec![];
        for i in 0..4 {
            for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                let mut s = good.to_vector();
                s[i] = v;
                cases.push((format!("entry {i} = {v}"), 0.0, CompassState::from_vector(&s)));
            }
        }
        cases.push(("t = NaN".into(), f64::NAN, good));
        cases.push(("t = inf".into(), f64::INFINITY, good));
        for (what, t, x) in cases {
            let out = c.compute(&m, t, &x);
            if out.u != Vector2::zeros() || out.status != Status::NON_FINITE_STATE {
                bad.push(format!(
                    "{name}, {what}: u = {:?}, status {:?}",
                    out.u.as_slice(),
                    out.status
                ));
            }
        }
    }
    assert!(
        bad.is_empty(),
        "non-finite input not flagged NON_FINITE_STATE with zero torque:\n{}",
        bad.join("\n")
    );
}

#[test]
fn hooks_tolerate_non_finite_states() {
    let m = table1();
    let nan = CompassState::new([f64::NAN, 0.0], [1.0, f64::INFINITY]);
    for (name, mut c) in all_controllers(&m) {
        c.begin_step(&m, f64::NAN, &nan);
        let _ = c.switching_surfaces(&m, f64::NAN, &nan);
        c.on_switch(&m, 0.0, &nan, SURFACE_HIP);
        c.on_switch(&m, 0.0, &nan, SURFACE_ANKLE);
        c.on_switch(&m, 0.0, &nan, 7);
        let _ = c.poll_switches(&m, 0.0, &nan);
        let out = c.compute(&m, 0.0, &CompassState::new([0.1, -0.1], [1.0, 0.2]));
        assert!(out.u.iter().all(|v| v.is_finite()), "{name}");
    }
}

#[test]
fn status_flags_and_display() {
    assert!(Status::OK.is_ok());
    assert_eq!(Status::OK.to_string(), "ok");
    let s = Status::DENOMINATOR_SATURATED | Status::TORQUE_LIMITED;
    assert!(s.contains(Status::DENOMINATOR_SATURATED) && s.contains(Status::TORQUE_LIMITED));
    assert!(!s.contains(Status::NON_FINITE_STATE));
    assert_eq!(s.to_string(), "denominator saturated, torque limited");
    let all = [
        Status::DENOMINATOR_SATURATED,
        Status::TORQUE_LIMITED,
        Status::NON_FINITE_STATE,
        Status::NON_FINITE_OUTPUT,
    ];
    for (i, a) in all.iter().enumerate() {
        for b in &all[i + 1..] {
            assert_eq!(a.bits() & b.bits(), 0, "distinct flags");
        }
    }
}

// -----------------------------------------------------------------------------------------
// Closed loop: integrate the exact dynamics with each energy law and compare E(t) with the law's
// closed-form energy history. The controller is sampled at RK4 step boundaries for its discrete
// state (poll_switches) and evaluated continuously inside each step.

fn run<C: Controller>(
    m: &CompassModel,
    c: &mut C,
    x0: CompassState,
    t_end: f64,
    mut each: impl FnMut(f64, &CompassState, &C),
) {
    let h = 1e-4;
    let mut x = x0;
    c.begin_step(m, 0.0, &x);
    let n = (t_end / h).round() as usize;
    for i in 0..n {
        let t = i as f64 * h;
        c.poll_switches(m, t, &x);
        let out = c.compute(m, t, &x);
        assert!(out.status.is_ok(), "t = {t}: {} at {x:?}", out.status);
        each(t, &x, c);
        let f = |t: f64, y: &CompassState| m.forward_dynamics(y, &c.compute(m, t, y).u);
        x = rk4(&f, t, &x, h);
    }
    each(n as f64 * h, &x, c);
}

/// A post-impact state of the Table 1 machine: alpha = 0.2, dθ⁻ = [1.0, 0.2].
fn post_impact() -> CompassState {
    let m = table1();
    let pre = CompassState::new([0.2, -0.2], [1.0, 0.2]);
    ecc_core::impact::heel_strike(&m, &pre).post
}

#[test]
fn closed_loop_ecc_ratio_energy_is_linear_in_time() {
    let m = table1();
    let x0 = post_impact();
    let e0 = m.energy(&x0);
    let mut c = EccRatio::new(0.34, 10.0).unwrap();
    run(&m, &mut c, x0, 0.3, |t, x, _| {
        let e = oracle_energy(m.params(), x);
        assert!(
            (e - (e0 + 0.34 * t)).abs() < 1e-10,
            "t = {t}: E - (E0 + λt) = {:e}",
            e - e0 - 0.34 * t
        );
    });
}

#[test]
fn closed_loop_etc_energy_decays_exponentially() {
    let m = table1();
    let x0 = post_impact();
    let e0 = m.energy(&x0);
    let mut c = EnergyTracking::new(10.0, 10.0, 22.0).unwrap();
    run(&m, &mut c, x0, 0.3, |t, x, _| {
        let expect = 22.0 + (e0 - 22.0) * (-10.0 * t).exp();
        let e = oracle_energy(m.params(), x);
        assert!(
            (e - expect).abs() < 1e-10,
            "t = {t}: E - E_ref = {:e}",
            e - expect
        );
    });
}

#[test]
fn closed_loop_energy_feedback_converges_to_reference() {
    let m = table1();
    let x0 = post_impact();
    let e0 = m.energy(&x0);
    let (lambda, zeta, e_ref0) = (0.34, 5.0, 21.8575);
    let mut c = EnergyFeedback::new(lambda, 10.0, zeta, e_ref0).unwrap();
    run(&m, &mut c, x0, 0.3, |t, x, c| {
        let e_d = e_ref0 + lambda * t;
        assert_close(c.reference_energy(t), e_d, 1e-12, "E_d");
        let expect = e_d + (e0 - e_ref0) * (-zeta * t).exp();
        let e = oracle_energy(m.params(), x);
        assert!(
            (e - expect).abs() < 1e-10,
            "t = {t}: E - E_ref = {:e}",
            e - expect
        );
    });
}

#[test]
fn closed_loop_ecc_zmp_energy_is_linear_through_all_modes() {
    let m = table1();
    // The §5 VIM start: u⁻ (0.07 <= 0.68 u⁺), then u⁺ near mid-stance, then hip mode at psi.
    let x0 = CompassState::new([-0.14, 0.14], [0.68, 0.62]);
    let e0 = m.energy(&x0);
    let mut c = EccZmp::fig5();
    let mut modes = vec![];
    run(&m, &mut c, x0, 0.7, |t, x, c| {
        if modes.last() != Some(&c.mode()) {
            modes.push(c.mode());
        }
        let e = oracle_energy(m.params(), x);
        assert!(
            (e - (e0 + 0.07 * t)).abs() < 1e-10,
            "t = {t} ({:?}): E - (E0 + λt) = {:e}",
            c.mode(),
            e - e0 - 0.07 * t
        );
    });
    assert_eq!(
        modes,
        vec![
            EccZmpMode::AnkleNegative,
            EccZmpMode::AnklePositive,
            EccZmpMode::Hip
        ],
        "mode sequence"
    );
}

#[test]
fn any_controller_dispatches_to_the_concrete_law() {
    use ecc_core::control::AnyController;
    let m = table1();
    let x0 = CompassState::new([-0.2, 0.2], [1.0, 0.4]);
    let xs = [
        CompassState::new([-0.1, 0.1], [0.9, -0.3]),
        CompassState::new([0.1, -0.1], [0.4, 0.2]),
        CompassState::new([0.3, -0.3], [1.2, 1.0]),
    ];
    let laws = [
        AnyController::Passive(Passive),
        AnyController::VirtualGravity(VirtualGravity::new(0.05).unwrap()),
        AnyController::EccRatio(EccRatio::new(0.34, 10.0).unwrap()),
        AnyController::EnergyTracking(EnergyTracking::new(10.0, 10.0, 22.0).unwrap()),
        AnyController::EnergyFeedback(EnergyFeedback::new(0.34, 10.0, 5.0, 21.8575).unwrap()),
        AnyController::EccZmp(EccZmp::fig5()),
    ];
    let names = [
        "passive",
        "virtual_gravity",
        "ecc_ratio",
        "energy_tracking",
        "energy_feedback",
        "ecc_zmp",
    ];
    for (any, name) in laws.into_iter().zip(names) {
        assert_eq!(any.name(), name);
        let mut a = any;
        a.begin_step(&m, 0.0, &x0);
        for (i, x) in xs.iter().enumerate() {
            let t = 0.1 * (i + 1) as f64;
            a.poll_switches(&m, t, x);
            let out = a.compute(&m, t, x);
            let direct = match &a {
                AnyController::Passive(c) => c.compute(&m, t, x),
                AnyController::VirtualGravity(c) => c.compute(&m, t, x),
                AnyController::EccRatio(c) => c.compute(&m, t, x),
                AnyController::EnergyTracking(c) => c.compute(&m, t, x),
                AnyController::EnergyFeedback(c) => c.compute(&m, t, x),
                AnyController::EccZmp(c) => {
                    let expect = match c.mode() {
                        EccZmpMode::AnkleNegative => 0,
                        EccZmpMode::AnklePositive => 1,
                        EccZmpMode::Hip => 2,
                    };
                    assert_eq!(a.mode_index(), expect, "mode_index");
                    c.compute(&m, t, x)
                }
            };
            assert_eq!(out, direct, "{name}");
        }
    }
}

/// A hip switch near CH3 (dθ1 ≈ dθ2) makes `eta` of Eq. 25 enormous; the later hip-mode output
/// must then be clamped *and flagged*, never silently wrong.
#[test]
fn hip_switch_near_ch3_is_clamped_and_flagged() {
    let m = table1();
    let mut c = EccZmp::fig5();
    c.begin_step(&m, 0.0, &CompassState::new([-0.2, 0.2], [1.0, 0.4]));
    let xs = CompassState::new([0.05, -0.05], [1.0, 1.0 - 1e-10]);
    let before = c.compute(&m, 0.1, &xs);
    assert!(before.status.contains(Status::DENOMINATOR_SATURATED));
    c.on_switch(&m, 0.1, &xs, SURFACE_HIP);
    assert_eq!(c.mode(), EccZmpMode::Hip);
    assert!(c.eta().is_finite());
    let x = CompassState::new([0.1, -0.1], [1.0, -1.0]);
    let out = c.compute(&m, 0.2, &x);
    assert!(out.u.iter().all(|v| v.is_finite()) && out.u.amax() <= LIMITS_MAX);
    let exact_u2 = c.eta() * 2.0;
    if exact_u2.abs() > LIMITS_MAX {
        assert!(out.status.contains(Status::TORQUE_LIMITED), "{}", out.status);
    }
}
