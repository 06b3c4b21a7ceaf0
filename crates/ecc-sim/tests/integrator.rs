//! Exactness of the hybrid integrator: convergence order, events, determinism, fixed points.

use ecc_core::prelude::*;
use ecc_sim::poincare::{fixed_point, section_of, PoincareConfig};
use ecc_sim::scenario::Scenario;
use ecc_sim::{simulate, Advance, EventKind, Hybrid, SimConfig};

/// State at `t_end` (no event before it) for step `h`.
fn state_at(s: &Scenario, h: f64, t_end: f64) -> CompassState {
    let cfg = SimConfig {
        h,
        duration: t_end,
        record_every: 0,
        ..s.sim
    };
    let r = simulate(&s.model, &cfg, s.controller, &s.x0).unwrap();
    assert!(r.events.is_empty());
    r.x_final
}

#[test]
fn rk4_is_fourth_order_on_the_walker() {
    let s = Scenario::named("fig7").unwrap();
    let t = 0.256; // before the first event, a multiple of every h below
    let (a, b, c) = (
        state_at(&s, 4e-3, t),
        state_at(&s, 2e-3, t),
        state_at(&s, 1e-3, t),
    );
    let e1 = (a.to_vector() - b.to_vector()).norm();
    let e2 = (b.to_vector() - c.to_vector()).norm();
    let order = (e1 / e2).log2();
    assert!((order - 4.0).abs() < 0.15, "observed order {order}");
}

/// The first heel strike's time for step `h`.
fn first_strike(s: &Scenario, h: f64) -> (f64, CompassState) {
    let cfg = SimConfig {
        h,
        duration: 2.0,
        record_every: 0,
        ..s.sim
    };
    let mut sim = Hybrid::new(s.model, cfg, s.controller, 0.0, s.x0).unwrap();
    loop {
        match sim.advance() {
            Advance::Event(e) if e.kind == EventKind::HeelStrike => return (e.t, e.pre),
            Advance::Ended(o) => panic!("{o}"),
            _ => {}
        }
    }
}

#[test]
fn event_times_agree_with_a_much_finer_step() {
    for name in ["fig3", "fig6", "fig7", "fig9"] {
        let s = Scenario::named(name).unwrap();
        let (t1, x1) = first_strike(&s, 1e-3);
        let (t2, x2) = first_strike(&s, 1e-5);
        assert!((t1 - t2).abs() <= 1e-10, "{name}: {t1} vs {t2}");
        assert!((x1.to_vector() - x2.to_vector()).norm() < 1e-9, "{name}");
        // The located state is on the guard to round-off.
        assert!(s.model.heel_strike_guard(&x1.theta).abs() < 1e-12);
    }
}

/// fig5's hip torque of Eq. 17 is `(lambda - dtheta1 u⁻) / (dtheta1 - dtheta2)` with
/// `dtheta1 - dtheta2 ≈ 0.06 rad/s` just after impact: a stiff stretch where RK4's own error at
/// 1 ms (≈1e-7 s on the strike time) dominates, not the event isolation. The strike time still
/// converges at 4th order, and meets 1e-10 s from h = 0.1 ms.
#[test]
fn fig5_event_time_converges_at_fourth_order() {
    let s = Scenario::named("fig5").unwrap();
    let t_ref = first_strike(&s, 1e-5).0;
    let e1 = (first_strike(&s, 1e-3).0 - t_ref).abs();
    let e2 = (first_strike(&s, 5e-4).0 - t_ref).abs();
    assert!(e1 / e2 > 12.0, "error ratio {} for h halved", e1 / e2);
    let e = (first_strike(&s, 1e-4).0 - t_ref).abs();
    assert!(e <= 1e-10, "{e:e}");
}

#[test]
fn controller_switches_are_located_inside_the_step() {
    let s = Scenario::named("fig5").unwrap();
    let cfg = SimConfig {
        duration: 2.0,
        record_every: 0,
        ..s.sim
    };
    let r = simulate(&s.model, &cfg, s.controller, &s.x0).unwrap();
    let psi = 0.05;
    let mut hip = 0;
    for e in r
        .events
        .iter()
        .filter(|e| e.kind == EventKind::ControllerSwitch(1))
    {
        assert!(
            (e.pre.theta[0] - psi).abs() < 1e-12,
            "theta1 at the switch {}",
            e.pre.theta[0]
        );
        hip += 1;
    }
    assert!(hip >= 2);
    for e in r
        .events
        .iter()
        .filter(|e| e.kind == EventKind::ControllerSwitch(0))
    {
        // Eq. 19: lambda = dtheta1 u⁺.
        assert!((0.07 - e.pre.dtheta[0] * 0.15).abs() < 1e-12);
    }
}

#[test]
fn fixed_point_is_step_size_independent() {
    let s = Scenario::named("fig7").unwrap();
    let r = simulate(
        &s.model,
        &SimConfig {
            duration: 15.0,
            record_every: 0,
            ..s.sim
        },
        s.controller,
        &s.x0,
    )
    .unwrap();
    let guess = section_of(&r.steps.last().unwrap().post_impact);
    let coarse = fixed_point(&s.model, &s.controller, &PoincareConfig::default(), &guess).unwrap();
    let mut fine_cfg = PoincareConfig::default();
    fine_cfg.sim.h = 1e-4;
    let fine = fixed_point(&s.model, &s.controller, &fine_cfg, &coarse.x).unwrap();
    let d = (coarse.x - fine.x).norm();
    assert!(d <= 1e-8, "fixed point moves by {d:e} from h = 1 ms to 0.1 ms");
}

#[test]
fn passive_swing_energy_drift_per_step() {
    let s = Scenario::named("fig3").unwrap();
    let r = simulate(
        &s.model,
        &SimConfig {
            duration: 10.0,
            record_every: 0,
            ..s.sim
        },
        s.controller,
        &s.x0,
    )
    .unwrap();
    let strikes: Vec<_> = r
        .events
        .iter()
        .filter(|e| e.kind == EventKind::HeelStrike)
        .collect();
    assert!(strikes.len() > 5);
    for w in strikes.windows(2) {
        let drift = (s.model.energy(&w[1].pre) - s.model.energy(&w[0].post)).abs();
        assert!(drift <= 1e-9, "energy drift {drift:e} J over a passive step");
    }
}

#[test]
fn simulation_is_deterministic() {
    for name in ecc_sim::scenario::NAMED {
        let s = Scenario::named(name).unwrap();
        let cfg = SimConfig {
            duration: 3.0,
            ..s.sim
        };
        let a = simulate(&s.model, &cfg, s.controller, &s.x0).unwrap();
        let b = simulate(&s.model, &cfg, s.controller, &s.x0).unwrap();
        assert_eq!(a, b, "{name}");
    }
}

#[test]
fn never_fires_at_a_post_impact_start() {
    // A post-impact state sits exactly on the heel-strike surface; it must not strike at t = 0.
    let s = Scenario::named("fig7").unwrap();
    let cfg = SimConfig {
        duration: 0.05,
        record_every: 0,
        ..s.sim
    };
    let r = simulate(&s.model, &cfg, s.controller, &s.x0).unwrap();
    assert!(r.events.is_empty());
}

#[test]
fn falls_are_reported_with_a_reason() {
    let s = Scenario::named("fig7").unwrap();
    // Far outside the basin: too slow to get over mid-stance.
    let x0 = CompassState::new([-0.3, 0.3], [0.2, 0.0]);
    let r = simulate(
        &s.model,
        &SimConfig {
            duration: 5.0,
            ..s.sim
        },
        s.controller,
        &x0,
    )
    .unwrap();
    assert!(
        matches!(r.outcome, ecc_sim::Outcome::Fell { .. }),
        "{}",
        r.outcome
    );
    // Non-finite initial states are rejected up front.
    let bad = CompassState::new([f64::NAN, 0.2], [0.9, 0.8]);
    let e = simulate(&s.model, &s.sim, s.controller, &bad).unwrap_err();
    assert_eq!(e.field, "theta1");
}

#[test]
fn bad_scenario_files_name_the_problem() {
    let ok = "[controller]\nlaw = \"ecc_ratio\"\nlambda = 0.34\nmu = 10.0\n[initial]\ntheta = [-0.2, 0.2]\ndtheta = [0.9, 0.8]\n";
    assert!(Scenario::from_toml(ok, "x").is_ok());
    let cases = [
        (ok.replace("mu = 10.0", "mu = 10.0\nnu = 1.0"), "nu"),
        (ok.replace("mu = 10.0", "mu = \"ten\""), "mu"),
        (ok.replace("mu = 10.0", "mu = -1.0"), "controller.mu"),
        (format!("{ok}[model]\nm_h = -3.0\n"), "model.m_h"),
        (format!("{ok}[model]\nl = 0.9\n"), "model.l"),
        (format!("{ok}[sim]\nh = 0.0\n"), "sim.h"),
        (ok.replace("ecc_ratio", "ecc_magic"), "ecc_magic"),
        (ok.replace("lambda = 0.34\n", ""), "controller.lambda"),
        (
            ok.replace("theta = [-0.2, 0.2]", "theta = [-0.2, nan]"),
            "initial.theta2",
        ),
    ];
    for (text, needle) in cases {
        let e = Scenario::from_toml(&text, "x").unwrap_err().to_string();
        assert!(e.contains(needle), "`{e}` does not name `{needle}`");
    }
}
