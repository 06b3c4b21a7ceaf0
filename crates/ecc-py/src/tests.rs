//! Unit tests of the bindings that need no interpreter: the Python signatures' defaults against
//! the Rust defaults they restate, and the names the bindings give to Rust values.

use crate::analysis::scenario_config;
use crate::control::{controller_repr, gains_of};
use crate::convert::broadcast;
use crate::errors::param_kind_name;
use crate::sim::outcome_reason;
use ecc_core::control::{AnkleRule, AnyController, EccRatio, EccZmp, EnergyFeedback, Limits, Passive};
use ecc_core::error::ParamErrorKind;
use ecc_core::params::CompassParams;
use ecc_sim::hybrid::{FallConfig, SimConfig};
use ecc_sim::poincare::PoincareConfig;
use ecc_sim::record::{FallReason, Outcome, SimErrorKind};
use ecc_sim::scenario::Scenario;

/// `SimConfig(...)`, `Limits(...)`, `PoincareConfig(...)` and `CompassParams(...)` restate the
/// Rust defaults as literals in their `#[pyo3(signature)]` (so that Python shows them).
#[test]
fn signature_defaults_are_the_rust_defaults() {
    let c = SimConfig::default();
    assert_eq!(
        (c.h, c.duration, c.max_steps, c.record_every),
        (1e-3, 10.0, None, 1)
    );
    assert_eq!((c.event_tol, c.max_events_per_step), (1e-13, 8));
    let f = FallConfig::default();
    assert_eq!(
        (
            f.hip_height_min,
            f.backward,
            f.lift_off,
            f.friction,
            f.impact_lift_off
        ),
        (0.5, true, true, None, true)
    );
    let l = Limits::default();
    assert_eq!((l.u_max[0], l.u_max[1], l.denom_min), (100.0, 100.0, 1e-6));
    let p = PoincareConfig::default();
    assert_eq!((p.fd_step, p.tol, p.max_iter), (1e-6, 1e-11, 30));
    let t = CompassParams::table1();
    assert_eq!(
        (t.m_h, t.m, t.a, t.b, t.g, t.phi),
        (3.0, 0.4, 0.215, 0.465, 9.81, 0.0)
    );
    assert_eq!(t.l, t.a + t.b);
}

#[test]
fn scenario_poincare_settings_are_the_cli_ones() {
    let sc = Scenario::named("fig7").unwrap_or_else(|| unreachable!());
    let c = scenario_config(&sc);
    assert_eq!(
        (c.sim.duration, c.sim.max_steps, c.sim.record_every),
        (5.0, None, 0)
    );
    assert_eq!(c.sim.h, sc.sim.h);
    assert_eq!(c.fd_step, PoincareConfig::default().fd_step);
}

#[test]
fn names() {
    let kinds = [
        ParamErrorKind::NonFinite,
        ParamErrorKind::NotPositive,
        ParamErrorKind::Negative,
        ParamErrorKind::OutOfRange,
        ParamErrorKind::LengthMismatch,
    ];
    let names: Vec<_> = kinds.iter().map(|k| param_kind_name(*k)).collect();
    assert_eq!(
        names,
        [
            "non_finite",
            "not_positive",
            "negative",
            "out_of_range",
            "length_mismatch"
        ]
    );

    assert_eq!(outcome_reason(&Outcome::Walking { steps: 3 }), None);
    let fell = |reason| Outcome::Fell { t: 1.0, reason };
    assert_eq!(outcome_reason(&fell(FallReason::HipTooLow)), Some("hip_too_low"));
    assert_eq!(
        outcome_reason(&fell(FallReason::NoLiftOffAtImpact)),
        Some("no_lift_off_at_impact")
    );
    assert_eq!(outcome_reason(&fell(FallReason::FootTipped)), Some("foot_tipped"));
    assert_eq!(
        outcome_reason(&fell(FallReason::StrikeWhileRolling)),
        Some("strike_while_rolling")
    );
    let err = Outcome::Error {
        t: 1.0,
        reason: SimErrorKind::TooManyEvents,
    };
    assert_eq!(outcome_reason(&err), Some("too_many_events"));
}

#[test]
fn controller_text() -> Result<(), ecc_core::error::ParamError> {
    let c = AnyController::EccRatio(EccRatio::new(0.34, 10.0)?);
    assert_eq!(controller_repr(&c), "EccRatio(lambda_=0.34, mu=10.0)");
    assert_eq!(gains_of(&c), vec![("lambda", 0.34), ("mu", 10.0)]);
    assert_eq!(controller_repr(&AnyController::Passive(Passive)), "Passive()");
    let z = EccZmp::new(0.07, 0.15, -0.05, 0.05, AnkleRule::VirtualTime { t_switch: 0.1 })?;
    assert_eq!(
        controller_repr(&AnyController::EccZmp(z)),
        "EccZmp(lambda_=0.07, u_plus=0.15, u_minus=-0.05, psi=0.05, t_switch=0.1, ankle_rule='virtual_time')"
    );
    let f = EnergyFeedback::new(0.34, 10.0, 1.0, 21.8575)?.with_limits(Limits::new(5.0, 6.0, 1e-3)?);
    let g = gains_of(&AnyController::EnergyFeedback(f));
    assert_eq!(g.len(), 7);
    assert!(controller_repr(&AnyController::EnergyFeedback(f))
        .ends_with("limits=Limits(u1_max=5.0, u2_max=6.0, denom_min=0.001))"));
    Ok(())
}

#[test]
fn broadcasting_rows() {
    assert!(matches!(
        broadcast(&[("theta", 1, false), ("dtheta", 1, false)]),
        Ok((1, false))
    ));
    assert!(matches!(
        broadcast(&[("theta", 5, true), ("dtheta", 1, false)]),
        Ok((5, true))
    ));
    assert!(matches!(
        broadcast(&[("theta", 1, true), ("dtheta", 1, false)]),
        Ok((1, true))
    ));
    assert!(broadcast(&[("theta", 5, true), ("dtheta", 4, true)]).is_err());
}

/// `KneedParams(...)` restates Table 2 as literals in its `#[pyo3(signature)]`, and its specs'
/// defaults are Table 2.
#[test]
fn kneed_signature_defaults_are_table2() {
    let t = ecc_core::model::kneed::KneedParams::table2();
    assert_eq!(
        (t.m_h, t.m2, t.m3, t.a2, t.b2, t.a3, t.b3, t.g, t.phi),
        (10.0, 3.0, 2.0, 0.2, 0.3, 0.25, 0.25, 9.81, 0.0)
    );
    for s in ecc_core::model::kneed::KneedParams::SPECS.iter() {
        assert_eq!(t.get(s.name), Some(s.default), "{}", s.name);
    }
}

#[test]
fn kneed_controller_text() -> Result<(), ecc_core::error::ParamError> {
    use crate::kneed::kneed_ecc_repr;
    use ecc_core::kneed::KneedEcc;
    assert_eq!(
        kneed_ecc_repr(&KneedEcc::fig12()),
        "KneedEcc(lambda_=5.0, mu=4.0)"
    );
    let l = KneedEcc::new(5.0, 4.0)?.with_limits(Limits::new(5.0, 6.0, 1e-3)?);
    assert_eq!(
        kneed_ecc_repr(&l),
        "KneedEcc(lambda_=5.0, mu=4.0, limits=Limits(u1_max=5.0, u2_max=6.0, denom_min=0.001))"
    );
    Ok(())
}

/// `Controller.gains` and `repr` read the gain table: the same names as scenario files, the
/// command line and the logs (`lambda_` only where Python's keyword forces it), so that the
/// bindings cannot drift from the table again.
#[test]
fn gains_and_repr_list_the_gain_table() -> Result<(), ecc_core::error::ParamError> {
    use crate::control::py_arg;
    use ecc_core::control::{EnergyTracking, VirtualGravity};
    use ecc_core::gains::GainTable;
    let l = Limits::new(5.0, 6.0, 1e-3)?;
    let all = [
        AnyController::Passive(Passive),
        AnyController::VirtualGravity(VirtualGravity::new(0.05)?),
        AnyController::EccRatio(EccRatio::new(0.34, 10.0)?.with_limits(l)),
        AnyController::EnergyTracking(EnergyTracking::new(10.0, 10.0, 22.0)?),
        AnyController::EnergyFeedback(EnergyFeedback::new(0.34, 10.0, 1.0, 21.8575)?),
        AnyController::EccZmp(EccZmp::fig5()),
        AnyController::EccZmp(EccZmp::new(
            0.07,
            0.15,
            -0.05,
            0.05,
            AnkleRule::VirtualTime { t_switch: 0.1 },
        )?),
    ];
    for c in all {
        let mut want: Vec<&str> = c.gain_specs().iter().map(|s| s.name).collect();
        let repr_want: Vec<String> = c
            .gain_values()
            .map(|(s, v)| format!("{}={v:?}", py_arg(s.name)))
            .collect();
        if c.limits() != Limits::default() && !matches!(c, AnyController::Passive(_)) {
            want.extend(Limits::SPECS.iter().map(|s| s.name));
        }
        let got: Vec<&str> = gains_of(&c).iter().map(|(k, _)| *k).collect();
        assert_eq!(got, want, "{}", c.name());
        for (k, v) in gains_of(&c) {
            assert_eq!(Some(v), c.get(k).or_else(|| c.limits().get(k)), "{k}");
        }
        let r = controller_repr(&c);
        let args = r.split_once('(').map(|(_, a)| a).unwrap_or_default();
        assert!(args.starts_with(&repr_want.join(", ")), "{r} vs {repr_want:?}");
    }
    assert_eq!(
        controller_repr(&AnyController::VirtualGravity(VirtualGravity::new(0.05)?)),
        "VirtualGravity(phi_virtual=0.05)"
    );
    assert_eq!(py_arg("lambda"), "lambda_");
    Ok(())
}
