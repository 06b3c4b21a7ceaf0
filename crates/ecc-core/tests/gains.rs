//! The gain tables: every controller's gains by name, set with their bounds checked, and built
//! from the table as the constructors build them.

use ecc_core::control::{
    AnkleRule, AnyController, EccRatio, EccZmp, EnergyFeedback, EnergyTracking, Limits, Passive,
    VirtualGravity,
};
use ecc_core::gains::{Bounds, GainError, GainSpec, GainTable};
use ecc_core::kneed::KneedEcc;
use ecc_core::model::kneed::KneedParams;
use ecc_core::params::CompassParams;

/// One controller of every law (ecc_zmp with both rules) and the kneed ECC, with limits that
/// differ from the defaults.
fn every_controller() -> Vec<AnyController> {
    let l = Limits::new(5.0, 6.0, 1e-3).unwrap();
    vec![
        AnyController::Passive(Passive),
        AnyController::VirtualGravity(VirtualGravity::new(0.05).unwrap().with_limits(l)),
        AnyController::EccRatio(EccRatio::new(0.34, 10.0).unwrap().with_limits(l)),
        AnyController::EnergyTracking(EnergyTracking::new(10.0, 10.0, 22.0).unwrap().with_limits(l)),
        AnyController::EnergyFeedback(
            EnergyFeedback::new(0.34, 10.0, 1.0, 21.8575)
                .unwrap()
                .with_limits(l),
        ),
        AnyController::EccZmp(EccZmp::fig5().with_limits(l)),
        AnyController::EccZmp(
            EccZmp::new(0.07, 0.15, -0.05, 0.05, AnkleRule::VirtualTime { t_switch: 0.1 })
                .unwrap()
                .with_limits(l),
        ),
    ]
}

/// A value the spec accepts that differs from `v`.
fn other_valid(s: &GainSpec, v: f64) -> f64 {
    match s.bounds {
        Bounds::Negative => v * 2.0,
        Bounds::Range { min, max } => 0.5 * (min + max) + 0.25 * (max - v).min(v - min),
        _ => v * 2.0 + 1.0,
    }
}

/// Values the spec refuses.
fn refused(s: &GainSpec) -> Vec<f64> {
    let mut v = vec![f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
    match s.bounds {
        Bounds::Finite => {}
        Bounds::Positive => v.extend([0.0, -1.0]),
        Bounds::NonNegative => v.push(-1.0),
        Bounds::Negative => v.extend([0.0, 1.0]),
        Bounds::Range { min, max } => v.extend([min - 0.01, max + 0.01]),
    }
    v
}

/// Round trip of every gain of `c`: get, set to another value, get; the rest unchanged.
fn round_trip<C: GainTable + Clone + PartialEq + core::fmt::Debug>(c: &C) {
    let specs = c.gain_specs();
    let values: Vec<f64> = c.gain_values().map(|(_, v)| v).collect();
    assert_eq!(
        values.len(),
        specs.len(),
        "{}: every listed gain has a value",
        c.law()
    );
    for (i, s) in specs.iter().enumerate() {
        assert_eq!(c.get(s.name), Some(values[i]));
        let mut d = c.clone();
        let new = other_valid(s, values[i]);
        d.set(s.name, new).unwrap_or_else(|e| panic!("{}: {e}", s.name));
        assert_eq!(d.get(s.name), Some(new), "{}.{}", c.law(), s.name);
        for (j, t) in specs.iter().enumerate() {
            if j != i {
                assert_eq!(
                    d.get(t.name),
                    Some(values[j]),
                    "setting {} moved {}",
                    s.name,
                    t.name
                );
            }
        }
        // And back: the same controller, bit for bit.
        d.set(s.name, values[i]).unwrap();
        assert_eq!(&d, c);

        for bad in refused(s) {
            let mut d = c.clone();
            match d.set(s.name, bad) {
                Err(GainError::Invalid(e)) => {
                    assert_eq!(e.field, s.name);
                    assert!(e.to_string().contains(&format!("`{}`", s.name)), "{e}");
                }
                other => panic!("{}.{} = {bad}: {other:?}", c.law(), s.name),
            }
            assert_eq!(&d, c, "a refused value changes nothing");
        }
    }
    let mut d = c.clone();
    let e = d.set("bogus", 1.0).unwrap_err();
    assert!(matches!(e, GainError::Unknown { name: "bogus", .. }), "{e:?}");
    let msg = e.to_string();
    assert!(
        msg.contains("`bogus`") && msg.contains(&format!("`{}`", c.law())),
        "{msg}"
    );
    for s in specs {
        assert!(msg.contains(s.name), "{msg} lists {}", s.name);
    }
    assert_eq!(c.get("bogus"), None);
    assert_eq!(&d, c);
}

#[test]
fn every_gain_round_trips_and_refuses_what_its_bounds_refuse() {
    for c in every_controller() {
        round_trip(&c);
    }
    round_trip(&KneedEcc::fig12());
}

#[test]
fn the_named_gains_are_the_table() {
    let z = EccZmp::new(0.07, 0.15, -0.05, 0.05, AnkleRule::VirtualTime { t_switch: 0.1 }).unwrap();
    let g = z.gains();
    assert_eq!((g.lambda, g.u_plus, g.u_minus, g.psi), (0.07, 0.15, -0.05, 0.05));
    assert_eq!(g.rule, AnkleRule::VirtualTime { t_switch: 0.1 });
    let names: Vec<&str> = z.gain_values().map(|(s, _)| s.name).collect();
    assert_eq!(names, ["lambda", "u_plus", "u_minus", "psi", "t_switch"]);
    assert_eq!(
        EccZmp::fig5().gain_specs().len(),
        4,
        "no t_switch under the power rule"
    );

    let t = EnergyTracking::new(10.0, 2.0, 22.0).unwrap().gains();
    assert_eq!((t.lambda_etc, t.mu, t.e_star), (10.0, 2.0, 22.0));
    let f = EnergyFeedback::new(0.34, 10.0, 1.0, 21.0).unwrap().gains();
    assert_eq!((f.lambda, f.mu, f.zeta, f.e0), (0.34, 10.0, 1.0, 21.0));
    let r = EccRatio::new(0.34, 10.0).unwrap().gains();
    assert_eq!((r.lambda, r.mu), (0.34, 10.0));
    assert_eq!(VirtualGravity::new(0.05).unwrap().gains().phi_virtual, 0.05);
    let k = KneedEcc::fig12().gains();
    assert_eq!((k.lambda, k.mu), (5.0, 4.0));
}

#[test]
fn t_switch_belongs_to_the_virtual_time_rule() {
    let mut z = EccZmp::fig5();
    assert_eq!(z.get("t_switch"), None);
    let e = z.set("t_switch", 0.1).unwrap_err();
    assert!(matches!(e, GainError::Inactive { name: "t_switch", .. }), "{e:?}");
    assert!(e.to_string().contains("virtual_time"), "{e}");
    assert_eq!(z, EccZmp::fig5());
}

/// The table's check is the constructor's: the same error, field for field.
#[test]
fn the_tables_bounds_are_the_constructors() {
    let [l, m] = &EccRatio::GAINS;
    assert_eq!(
        EccRatio::new(f64::INFINITY, 1.0).unwrap_err(),
        l.check(f64::INFINITY).unwrap_err()
    );
    assert_eq!(EccRatio::new(1.0, -1.0).unwrap_err(), m.check(-1.0).unwrap_err());
    let um = &EccZmp::GAINS[2];
    assert_eq!(
        EccZmp::new(0.07, 0.15, 0.05, 0.05, AnkleRule::Power).unwrap_err(),
        um.check(0.05).unwrap_err()
    );
    let e = um.check(0.05).unwrap_err();
    assert_eq!(e.range, (f64::NEG_INFINITY, 0.0));
    let p = &VirtualGravity::GAINS[0];
    assert_eq!(VirtualGravity::new(0.4).unwrap_err(), p.check(0.4).unwrap_err());
    assert_eq!(
        Limits::new(0.0, 1.0, 1.0).unwrap_err(),
        Limits::SPECS[0].check(0.0).unwrap_err()
    );
}

#[test]
fn limits_by_name() {
    let mut l = Limits::default();
    for s in &Limits::SPECS {
        let v = l.get(s.name).unwrap();
        l.set(s.name, 2.0 * v).unwrap();
        assert_eq!(l.get(s.name), Some(2.0 * v));
        assert!(matches!(l.set(s.name, 0.0), Err(GainError::Invalid(e)) if e.field == s.name));
    }
    assert_eq!(l, Limits::new(200.0, 200.0, 2e-6).unwrap());
    assert!(matches!(
        l.set("u3_max", 1.0),
        Err(GainError::Unknown { law: "limits", .. })
    ));
}

/// `from_gains` builds exactly what the constructor builds, from the table's names.
#[test]
fn from_gains_is_the_constructor() {
    for c in every_controller() {
        let rule = match c {
            AnyController::EccZmp(z) => Some(z.gains().rule.name()),
            _ => None,
        };
        let limits = if matches!(c, AnyController::Passive(_)) {
            Limits::default()
        } else {
            c.limits()
        };
        let built = AnyController::from_gains(c.name(), rule, |s| c.get(s.name), limits).unwrap();
        assert_eq!(built, c, "{}", c.name());
        assert_eq!(
            AnyController::law_gains(c.name()).map(|t| t.len() >= c.gain_specs().len()),
            Some(true)
        );
        // The first gain missing is named.
        if let Some(first) = c.gain_specs().first() {
            let e = AnyController::from_gains(
                c.name(),
                rule,
                |s| (s.name != first.name).then(|| c.get(s.name)).flatten(),
                limits,
            )
            .unwrap_err();
            assert_eq!(
                e,
                GainError::Missing {
                    law: c.name(),
                    name: first.name
                }
            );
            assert_eq!(
                e.to_string(),
                format!("the `{}` controller needs `{}`", c.name(), first.name)
            );
        }
    }
    let e = AnyController::from_gains("ecc_magic", None, |_| Some(1.0), Limits::default()).unwrap_err();
    assert_eq!(e, GainError::UnknownLaw("ecc_magic"));
    assert!(e.to_string().contains("`ecc_magic`"));
    let e = AnyController::from_gains("ecc_zmp", Some("sometimes"), |_| Some(1.0), Limits::default())
        .unwrap_err();
    assert_eq!((e, e.name()), (GainError::UnknownRule("sometimes"), "ankle_rule"));
    // A bad value is the gain's error.
    let e = AnyController::from_gains(
        "ecc_ratio",
        None,
        |s| Some(if s.name == "mu" { -1.0 } else { 0.3 }),
        Limits::default(),
    )
    .unwrap_err();
    assert!(matches!(e, GainError::Invalid(p) if p.field == "mu"), "{e:?}");
    assert_eq!(AnyController::law_gains("nope"), None);
    assert_eq!(AnyController::LAWS.len(), 6);
    for law in AnyController::LAWS {
        assert!(AnyController::law_gains(law).is_some(), "{law}");
    }
}

/// One namespace: a sweep names a model parameter or a gain, so no gain may be spelled as a
/// model parameter of its walker (the reason for `phi_virtual`), and every name is unique in its
/// table and means one thing (unit, bounds) across tables.
#[test]
fn gain_names_are_one_namespace_with_the_models_parameters() {
    let mut all: Vec<&GainSpec> = AnyController::LAWS
        .iter()
        .flat_map(|l| AnyController::law_gains(l).unwrap().iter())
        .chain(KneedEcc::GAINS.iter())
        .chain(Limits::SPECS.iter())
        .collect();
    for s in &all {
        assert!(
            CompassParams::SPECS.iter().all(|p| p.name != s.name),
            "gain `{}` is also a compass parameter",
            s.name
        );
        assert!(
            KneedParams::SPECS.iter().all(|p| p.name != s.name),
            "gain `{}` is also a kneed parameter",
            s.name
        );
        for t in &all {
            if s.name == t.name {
                assert_eq!(s, t, "`{}` means two things", s.name);
            }
        }
    }
    for law in AnyController::LAWS {
        let t = AnyController::law_gains(law).unwrap();
        for (i, s) in t.iter().enumerate() {
            assert!(
                t[..i].iter().all(|u| u.name != s.name),
                "{law}: `{}` twice",
                s.name
            );
            assert!(!s.doc.is_empty());
        }
    }
    all.sort_by_key(|s| s.name);
    all.dedup_by_key(|s| s.name);
    let names: Vec<&str> = all.iter().map(|s| s.name).collect();
    assert_eq!(
        names,
        [
            "denom_min",
            "e0",
            "e_star",
            "lambda",
            "lambda_etc",
            "mu",
            "phi_virtual",
            "psi",
            "t_switch",
            "u1_max",
            "u2_max",
            "u_minus",
            "u_plus",
            "zeta"
        ]
    );
}
