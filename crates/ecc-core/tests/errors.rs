//! Invalid parameters give a typed error naming the field, with the field in its message.

mod support;

use ecc_core::prelude::*;
use proptest::prelude::*;
use support::*;

#[track_caller]
fn expect_err(r: Result<impl std::fmt::Debug, ParamError>, field: &str, kind: ParamErrorKind) -> ParamError {
    let e = r.expect_err(&format!("`{field}` should be rejected"));
    assert_eq!(e.field, field, "field of {e:?}");
    assert_eq!(e.kind, kind, "kind of {e:?}");
    assert_eq!(e.kind(), kind);
    let msg = e.to_string();
    // The field is quoted in the message (a bare substring test would be vacuous for `m`).
    assert!(
        msg.contains(&format!("`{field}`")),
        "message {msg:?} does not name `{field}`"
    );
    // std::error::Error is implemented.
    let _: &dyn std::error::Error = &e;
    e
}

const FIELDS: [&str; 7] = ["m_h", "m", "a", "b", "l", "g", "phi"];

#[test]
fn every_field_rejects_nan_and_infinity() {
    for f in FIELDS {
        for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut p = CompassParams::table1();
            assert!(p.set(f, v));
            let e = expect_err(CompassModel::new(p), f, ParamErrorKind::NonFinite);
            assert!(e.value.is_nan() == v.is_nan());
            assert!(
                expect_err(p.validate().map(|_| ()), f, ParamErrorKind::NonFinite)
                    .value
                    .is_nan()
                    == v.is_nan()
            );
        }
    }
}

#[test]
fn masses_lengths_gravity_must_be_positive() {
    for f in ["m_h", "m", "a", "b", "l", "g"] {
        for v in [0.0, -0.0, -1e-300, -1.0] {
            let mut p = CompassParams::table1();
            p.set(f, v);
            let e = expect_err(CompassModel::new(p), f, ParamErrorKind::NotPositive);
            assert!(e.to_string().contains("greater than zero"), "{e}");
        }
    }
}

#[test]
fn fields_above_their_bounds_are_out_of_range() {
    for spec in CompassParams::SPECS {
        let mut p = CompassParams::table1();
        p.set(spec.name, spec.max * 1.5 + 1.0);
        let e = expect_err(CompassModel::new(p), spec.name, ParamErrorKind::OutOfRange);
        assert_eq!(e.unit, spec.unit);
        assert_eq!(e.range.1, spec.max);
    }
}

#[test]
fn slope_out_of_range() {
    for phi in [0.351, -0.351, 0.5, -1.0, 3.0] {
        let e = expect_err(
            CompassModel::new(CompassParams::table1().with_slope(phi)),
            "phi",
            ParamErrorKind::OutOfRange,
        );
        assert!(e.to_string().contains("must lie in"), "{e}");
    }
    for phi in [0.35, -0.35, 0.0, 0.2] {
        assert!(
            CompassModel::new(CompassParams::table1().with_slope(phi)).is_ok(),
            "phi = {phi}"
        );
    }
}

proptest! {
    #![proptest_config(cfg(256))]

    #[test]
    fn leg_length_must_be_a_plus_b(p in params_strategy(), rel in prop_oneof![1e-7f64..0.5, -0.5f64..-1e-7]) {
        let bad = CompassParams { l: (p.a + p.b) * (1.0 + rel), ..p };
        let e = expect_err(CompassModel::new(bad), "l", ParamErrorKind::LengthMismatch);
        prop_assert!(e.to_string().contains("a + b"), "{}", e);
        prop_assert_eq!(e.range.0, p.a + p.b);
        // Within rounding it is accepted.
        let ok = CompassParams { l: (p.a + p.b) * (1.0 + 1e-12), ..p };
        prop_assert!(CompassModel::new(ok).is_ok());
    }

    #[test]
    fn valid_params_are_accepted(p in params_strategy()) {
        let m = CompassModel::new(p);
        prop_assert!(m.is_ok());
        prop_assert_eq!(*m.unwrap().params(), p);
    }
}

#[test]
fn get_set_by_name() {
    let mut p = CompassParams::table1();
    for (i, s) in CompassParams::SPECS.iter().enumerate() {
        assert_eq!(s.name, FIELDS[i]);
        assert_eq!(p.get(s.name), Some(s.default));
        assert!(p.set(s.name, 0.123));
        assert_eq!(p.get(s.name), Some(0.123));
    }
    assert_eq!(p.get("nope"), None);
    assert!(!p.set("nope", 1.0));
}

#[test]
fn with_gravity_validates_g() {
    let m = table1();
    for g in [0.0, -9.81, f64::NAN, f64::INFINITY, 1e6] {
        let e = m.with_gravity(g).expect_err("bad g");
        assert_eq!(e.field, "g");
        assert!(e.to_string().contains("`g`"));
    }
    assert_eq!(
        m.with_gravity(9.81 * 0.1f64.cos()).unwrap().params().g,
        9.81 * 0.1f64.cos()
    );
}

#[test]
fn controller_gains_are_validated() {
    use ParamErrorKind::*;
    let nan = f64::NAN;
    // ECC, torque ratio.
    expect_err(EccRatio::new(nan, 10.0), "lambda", NonFinite);
    expect_err(EccRatio::new(f64::INFINITY, 10.0), "lambda", NonFinite);
    expect_err(EccRatio::new(0.34, -1.0), "mu", Negative);
    expect_err(EccRatio::new(0.34, nan), "mu", NonFinite);
    assert!(EccRatio::new(0.34, 0.0).is_ok());
    let c = EccRatio::new(-0.2, 3.0).unwrap();
    assert_eq!((c.lambda(), c.mu()), (-0.2, 3.0));
    // Energy tracking.
    expect_err(EnergyTracking::new(0.0, 10.0, 22.0), "lambda_etc", NotPositive);
    expect_err(EnergyTracking::new(-1.0, 10.0, 22.0), "lambda_etc", NotPositive);
    expect_err(EnergyTracking::new(nan, 10.0, 22.0), "lambda_etc", NonFinite);
    expect_err(EnergyTracking::new(10.0, -0.5, 22.0), "mu", Negative);
    expect_err(EnergyTracking::new(10.0, 10.0, nan), "e_star", NonFinite);
    // Energy feedback.
    expect_err(EnergyFeedback::new(nan, 10.0, 1.0, 21.0), "lambda", NonFinite);
    expect_err(EnergyFeedback::new(0.34, -1.0, 1.0, 21.0), "mu", Negative);
    expect_err(EnergyFeedback::new(0.34, 10.0, -1.0, 21.0), "zeta", Negative);
    expect_err(EnergyFeedback::new(0.34, 10.0, nan, 21.0), "zeta", NonFinite);
    expect_err(
        EnergyFeedback::new(0.34, 10.0, 1.0, f64::INFINITY),
        "e0",
        NonFinite,
    );
    assert_eq!(EnergyFeedback::new(0.34, 10.0, 0.0, 21.0).unwrap().zeta(), 0.0);
    // ECC + ZMP.
    let pw = AnkleRule::Power;
    expect_err(EccZmp::new(nan, 0.15, -0.05, 0.05, pw), "lambda", NonFinite);
    expect_err(EccZmp::new(0.07, 0.0, -0.05, 0.05, pw), "u_plus", NotPositive);
    expect_err(EccZmp::new(0.07, -0.15, -0.05, 0.05, pw), "u_plus", NotPositive);
    expect_err(EccZmp::new(0.07, nan, -0.05, 0.05, pw), "u_plus", NonFinite);
    expect_err(EccZmp::new(0.07, 0.15, 0.0, 0.05, pw), "u_minus", OutOfRange);
    expect_err(EccZmp::new(0.07, 0.15, 0.05, 0.05, pw), "u_minus", OutOfRange);
    expect_err(EccZmp::new(0.07, 0.15, nan, 0.05, pw), "u_minus", NonFinite);
    expect_err(EccZmp::new(0.07, 0.15, -0.05, nan, pw), "psi", NonFinite);
    expect_err(
        EccZmp::new(0.07, 0.15, -0.05, 0.05, AnkleRule::VirtualTime { t_switch: 0.0 }),
        "t_switch",
        NotPositive,
    );
    expect_err(
        EccZmp::new(0.07, 0.15, -0.05, 0.05, AnkleRule::VirtualTime { t_switch: nan }),
        "t_switch",
        NonFinite,
    );
    assert!(EccZmp::new(0.07, 0.15, -0.05, 0.05, AnkleRule::VirtualTime { t_switch: 0.1 }).is_ok());
    // Virtual gravity: the gain is `phi_virtual` (its table name, as in scenario files; `phi`
    // is the model's real slope).
    expect_err(VirtualGravity::new(0.4), "phi_virtual", OutOfRange);
    expect_err(VirtualGravity::new(-0.4), "phi_virtual", OutOfRange);
    expect_err(VirtualGravity::new(nan), "phi_virtual", NonFinite);
    assert_eq!(VirtualGravity::new(0.35).unwrap().phi_virtual(), 0.35);
    // Limits.
    expect_err(Limits::new(0.0, 1.0, 1e-6), "u1_max", NotPositive);
    expect_err(Limits::new(1.0, -1.0, 1e-6), "u2_max", NotPositive);
    expect_err(Limits::new(1.0, 1.0, 0.0), "denom_min", NotPositive);
    expect_err(Limits::new(1.0, 1.0, nan), "denom_min", NonFinite);
}

#[test]
fn state_errors_name_the_entry() {
    let names = ["theta1", "theta2", "dtheta1", "dtheta2"];
    for (i, n) in names.iter().enumerate() {
        let mut v = CompassState::new([0.1, 0.2], [0.3, 0.4]).to_vector();
        v[i] = f64::NAN;
        let x = CompassState::from_vector(&v);
        let e = x.check_finite().unwrap_err();
        assert_eq!(e.field, *n);
        assert!(e.to_string().contains(&format!("`{n}`")), "{e}");
        assert!(!x.is_finite());
    }
    assert!(CompassState::new([0.1, 0.2], [0.3, 0.4]).is_finite());
}
