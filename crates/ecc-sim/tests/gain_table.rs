//! Gains by name, once: scenario files, `with_param` (the sweeps), the command line's controller
//! line and the log metadata all list exactly the gains of the controller's table
//! (`ecc_core::gains`), so that they cannot drift apart again. And kneed scenario files: the
//! Table 2 walker with overrides, its gains by the same table, the initial state, the settings.

use ecc_core::control::{
    AnkleRule, AnyController, EccRatio, EccZmp, EnergyFeedback, EnergyTracking, Limits, Passive,
    VirtualGravity,
};
use ecc_core::gains::{GainSpec, GainTable};
use ecc_core::kneed::KneedEcc;
use ecc_core::model::kneed::KneedParams;
use ecc_sim::kneed::{fig12, KneedScenario};
use ecc_sim::log::LogMeta;
use ecc_sim::scenario::{any_controller_text, AnyScenario, Scenario, ScenarioError, NAMED};
use std::collections::BTreeSet;

/// One controller of every law, ecc_zmp under both rules, some with non-default limits.
fn every_controller() -> Vec<AnyController> {
    let l = Limits::new(5.0, 6.0, 1e-3).unwrap();
    vec![
        AnyController::Passive(Passive),
        AnyController::VirtualGravity(VirtualGravity::new(0.05).unwrap()),
        AnyController::EccRatio(EccRatio::new(0.34, 10.0).unwrap().with_limits(l)),
        AnyController::EnergyTracking(EnergyTracking::new(10.0, 10.0, 22.0).unwrap()),
        AnyController::EnergyFeedback(EnergyFeedback::new(0.34, 10.0, 1.0, 21.8575).unwrap()),
        AnyController::EccZmp(EccZmp::fig5()),
        AnyController::EccZmp(
            EccZmp::new(0.07, 0.15, -0.05, 0.05, AnkleRule::VirtualTime { t_switch: 0.1 })
                .unwrap()
                .with_limits(l),
        ),
    ]
}

fn names(specs: &[GainSpec]) -> BTreeSet<String> {
    specs.iter().map(|s| s.name.to_string()).collect()
}

/// The names a controller's texts and records must show: its gains, then its limits and rule.
fn expected(c: &AnyController, with_default_limits: bool) -> BTreeSet<String> {
    let mut n = names(c.gain_specs());
    if !matches!(c, AnyController::Passive(_)) && (with_default_limits || c.limits() != Limits::default()) {
        n.extend(names(&Limits::SPECS));
    }
    if matches!(c, AnyController::EccZmp(_)) {
        n.insert("ankle_rule".into());
    }
    n
}

/// The `[controller]` section that describes `c`, every key from its table.
fn controller_toml(c: &AnyController) -> String {
    let mut s = format!("[controller]\nlaw = \"{}\"\n", c.name());
    for (spec, v) in c.gain_values() {
        s += &format!("{} = {v:?}\n", spec.name);
    }
    if let AnyController::EccZmp(z) = c {
        s += &format!("ankle_rule = \"{}\"\n", z.gains().rule.name());
    }
    if !matches!(c, AnyController::Passive(_)) {
        let l = c.limits();
        for spec in &Limits::SPECS {
            s += &format!("{} = {:?}\n", spec.name, l.get(spec.name).unwrap());
        }
    }
    s
}

const INITIAL: &str = "[initial]\ntheta = [-0.2, 0.2]\ndtheta = [0.9, 0.8]\n";

/// A scenario file names every gain by its table name, and gives back exactly the controller.
#[test]
fn scenario_files_take_every_gain_by_its_table_name() {
    for c in every_controller() {
        let text = controller_toml(&c) + INITIAL;
        let s = Scenario::from_toml(&text, "x").unwrap_or_else(|e| panic!("{text}\n{e}"));
        assert_eq!(s.controller, c, "{text}");
        // Each gain is required: leaving one out is an error that names it.
        for spec in c.gain_specs() {
            let without: String = text
                .lines()
                .filter(|l| !l.starts_with(&format!("{} =", spec.name)))
                .map(|l| format!("{l}\n"))
                .collect();
            let e = Scenario::from_toml(&without, "x").unwrap_err();
            assert!(
                matches!(&e, ScenarioError::Invalid { field, .. } if *field == format!("controller.{}", spec.name)),
                "{e}"
            );
        }
    }
}

#[test]
fn a_gain_of_another_law_is_refused_by_name() {
    let text = format!("[controller]\nlaw = \"ecc_ratio\"\nlambda = 0.34\nmu = 10.0\nzeta = 1.0\n{INITIAL}");
    let e = Scenario::from_toml(&text, "x").unwrap_err();
    match &e {
        ScenarioError::Invalid { field, message } => {
            assert_eq!(field, "controller.zeta");
            assert!(
                message.contains("`ecc_ratio`") && message.contains("lambda, mu"),
                "{message}"
            );
        }
        other => panic!("{other}"),
    }
    // An ankle rule for a law without one, t_switch under the power rule: named.
    let text = format!(
        "[controller]\nlaw = \"ecc_ratio\"\nlambda = 0.34\nmu = 10.0\nankle_rule = \"power\"\n{INITIAL}"
    );
    let e = Scenario::from_toml(&text, "x").unwrap_err();
    assert!(
        matches!(&e, ScenarioError::Invalid { field, .. } if field == "controller.ankle_rule"),
        "{e}"
    );
    let zmp = controller_toml(&AnyController::EccZmp(EccZmp::fig5())) + "t_switch = 0.1\n" + INITIAL;
    let e = Scenario::from_toml(&zmp, "x").unwrap_err();
    assert!(
        matches!(&e, ScenarioError::Invalid { field, .. } if field == "controller.t_switch"),
        "{e}"
    );
    // The old spelling of the virtual slope is not a gain: a typo, with its line.
    let text = format!("[controller]\nlaw = \"virtual_gravity\"\nphi = 0.05\n{INITIAL}");
    let e = Scenario::from_toml(&text, "x").unwrap_err();
    assert!(
        matches!(&e, ScenarioError::Parse(m) if m.contains("unknown field `phi`") && m.contains("line 3")),
        "{e}"
    );
    let text = format!("[controller]\nlaw = \"ecc_ratio\"\nlambda = \"fast\"\nmu = 10.0\n{INITIAL}");
    let e = Scenario::from_toml(&text, "x").unwrap_err();
    assert!(
        matches!(&e, ScenarioError::Parse(m) if m.contains("`controller.lambda`")),
        "{e}"
    );
    let text = format!("[controller]\nlambda = 0.3\n{INITIAL}");
    let e = Scenario::from_toml(&text, "x").unwrap_err();
    assert!(
        matches!(&e, ScenarioError::Parse(m) if m.contains("`law`")),
        "{e}"
    );
}

/// `with_param` (the sweeps' setter) takes exactly the table's names, and changes only that gain.
#[test]
fn with_param_takes_every_gain_of_the_table() {
    for name in NAMED {
        let s = Scenario::named(name).unwrap();
        for (spec, v) in s.controller.gain_values() {
            let t = s.with_param(spec.name, v).unwrap();
            assert_eq!(t, s, "{name}: {} = {v} is the same scenario", spec.name);
            let other = if v == 0.0 { 0.01 } else { v * 0.5 };
            let t = s.with_param(spec.name, other).unwrap();
            assert_eq!(t.controller.get(spec.name), Some(other));
        }
        let e = s.with_param("bogus", 1.0).unwrap_err();
        assert!(e.to_string().contains("bogus"), "{e}");
    }
    let fig7 = Scenario::named("fig7").unwrap();
    let e = fig7.with_param("mu", -1.0).unwrap_err();
    assert!(
        matches!(&e, ScenarioError::Invalid { field, .. } if field == "controller.mu"),
        "{e}"
    );
    // `phi` is the slope, `phi_virtual` the virtual one: both addressable in one namespace.
    let vg = Scenario {
        controller: AnyController::VirtualGravity(VirtualGravity::new(0.05).unwrap()),
        ..fig7.clone()
    };
    let t = vg.with_param("phi", 0.01).unwrap();
    assert_eq!(
        (t.model.params().phi, t.controller.get("phi_virtual")),
        (0.01, Some(0.05))
    );
    let t = vg.with_param("phi_virtual", 0.02).unwrap();
    assert_eq!(
        (t.model.params().phi, t.controller.get("phi_virtual")),
        (0.0, Some(0.02))
    );
}

/// The command line's `controller:` line: `law (name = value unit, ...)` with exactly the
/// table's names.
#[test]
fn the_controller_line_lists_the_table() {
    for c in every_controller() {
        let text = any_controller_text(&c);
        assert!(text.starts_with(c.name()), "{text}");
        let inner = text
            .split_once(" (")
            .and_then(|(_, r)| r.strip_suffix(')'))
            .unwrap_or_else(|| panic!("{text}"));
        let shown: BTreeSet<String> = if matches!(c, AnyController::Passive(_)) {
            assert_eq!(inner, "zero torque");
            BTreeSet::new()
        } else {
            inner
                .split(", ")
                .map(|p| {
                    p.split_once(" = ")
                        .unwrap_or_else(|| panic!("{text}"))
                        .0
                        .to_string()
                })
                .collect()
        };
        assert_eq!(shown, expected(&c, false), "{text}");
        for (spec, v) in c.gain_values() {
            assert!(text.contains(&format!("{} = {v}", spec.name)), "{text}");
        }
    }
    assert_eq!(
        any_controller_text(&AnyController::EccRatio(EccRatio::new(0.34, 10.0).unwrap())),
        "ecc_ratio (lambda = 0.34 J/s, mu = 10)"
    );
}

/// The log metadata records every gain under its table name, with its value.
#[test]
fn the_log_metadata_lists_the_table() {
    for c in every_controller() {
        let meta = LogMeta::new("x", "y").with_controller(&c);
        let keys: BTreeSet<String> = meta.params.iter().map(|(k, _)| k.clone()).collect();
        assert_eq!(keys, expected(&c, true), "{}", c.name());
        for (spec, v) in c.gain_values() {
            assert!(
                meta.params.contains(&(spec.name.to_string(), v.to_string())),
                "{}",
                spec.name
            );
        }
    }
    let k = LogMeta::new("x", "y").with_gains(&KneedEcc::fig12());
    assert_eq!(
        k.params,
        [
            ("lambda".to_string(), "5".to_string()),
            ("mu".to_string(), "4".to_string())
        ]
    );
}

// ---------------------------------------------------------------------------------------------
// Kneed scenario files.

const FIG12_DESCRIPTION: &str =
    "kneed biped, ECC with torque ratio and active knee lock: lambda = 5.0 J/s, mu = 4.0 (Table 2)";

fn fig12_toml(initial: &str) -> String {
    format!(
        "name = \"fig12\"\ndescription = \"{FIG12_DESCRIPTION}\"\n\n[model]\npreset = \"table2\"\n\n\
         [controller]\nlaw = \"ecc_ratio\"\nlambda = 5.0\nmu = 4\n\n[initial]\n{initial}\n[sim]\nduration = 10.0\n"
    )
}

fn kneed(text: &str) -> Result<KneedScenario, ScenarioError> {
    match AnyScenario::from_toml(text, "k")? {
        AnyScenario::Kneed(k) => Ok(k),
        AnyScenario::Compass(c) => panic!("a compass scenario: {}", c.name),
    }
}

/// A file that describes fig12 is fig12, and walks as fig12 does, bit for bit.
#[test]
fn a_kneed_file_describing_fig12_is_fig12() {
    let by_state = kneed(&fig12_toml(
        "theta = [-0.25, 0.25, 0.25]\ndtheta = [1.0, 0.5, 0.5]\n",
    ))
    .unwrap();
    let by_section = kneed(&fig12_toml("section = [0.5, 1.0, 0.5]\n")).unwrap();
    let f = fig12();
    assert_eq!(
        f.description, FIG12_DESCRIPTION,
        "fig12's description changed: update the test"
    );
    assert_eq!(by_state, f);
    assert_eq!(by_section, f);
    let mut short = f.clone();
    short.sim.duration = 3.0;
    let mut file = by_state.clone();
    file.sim.duration = 3.0;
    let (a, b) = (short.simulate().unwrap(), file.simulate().unwrap());
    assert!(!a.steps.is_empty());
    assert_eq!(a, b);
    assert_eq!(format!("{a:?}"), format!("{b:?}"));
}

#[test]
fn kneed_files_take_overrides_gains_limits_and_settings_by_name() {
    let text = "[model]\npreset = \"table2\"\nm_h = 9.5\nb3 = 0.2\nphi = 0.01\n\
                [controller]\nlaw = \"ecc_ratio\"\nlambda = 4.0\nmu = 3.5\nu2_max = 50.0\n\
                [initial]\ntheta = [-0.2, 0.25, 0.3]\ndtheta = [1.0, 0.5, 0.4]\n\
                [sim]\nduration = 2.5\nh = 0.0005\nmax_steps = 3\n";
    let k = kneed(text).unwrap();
    let mut p = KneedParams::table2();
    p.m_h = 9.5;
    p.b3 = 0.2;
    p.phi = 0.01;
    assert_eq!(*k.model.params(), p);
    assert_eq!(k.controller.gains().lambda, 4.0);
    assert_eq!(k.controller.get("mu"), Some(3.5));
    assert_eq!(k.controller.limits().u_max[1], 50.0);
    assert_eq!(k.x0.theta.as_slice(), [-0.2, 0.25, 0.3]);
    assert_eq!(k.x0.dtheta.as_slice(), [1.0, 0.5, 0.4]);
    assert_eq!((k.sim.duration, k.sim.h, k.sim.max_steps), (2.5, 0.0005, Some(3)));
    assert_eq!(k.name, "k", "the default name");
    // The kneed defaults are fig12's settings.
    let k =
        kneed(&fig12_toml("section = [0.5, 1.0, 0.5]\n").replace("[sim]\nduration = 10.0\n", "")).unwrap();
    assert_eq!(k.sim, fig12().sim);
}

#[test]
fn kneed_with_param_sets_model_parameters_and_gains_by_name() {
    let f = fig12();
    for s in KneedParams::SPECS {
        let v = f.model.params().get(s.name).unwrap();
        assert_eq!(f.with_param(s.name, v).unwrap(), f, "{}", s.name);
    }
    for (spec, v) in f.controller.gain_values() {
        assert_eq!(f.with_param(spec.name, v).unwrap(), f, "{}", spec.name);
    }
    let k = f.with_param("m3", 2.5).unwrap();
    assert_eq!(k.model.params().m3, 2.5);
    let k = f.with_param("lambda", 4.5).unwrap();
    assert_eq!(k.controller.gains().lambda, 4.5);
    let k = AnyScenario::Kneed(f.clone()).with_param("mu", 3.0).unwrap();
    assert!(matches!(k, AnyScenario::Kneed(k) if k.controller.gains().mu == 3.0));
    for (name, value, field) in [
        ("mu", -1.0, "controller.mu"),
        ("m2", -1.0, "model.m2"),
        ("zeta", 1.0, "controller.zeta"),
        ("bogus", 1.0, "controller.bogus"),
    ] {
        let e = f.with_param(name, value).unwrap_err();
        assert!(
            matches!(&e, ScenarioError::Invalid { field: fl, .. } if fl == field),
            "{name}: {e}"
        );
        assert!(e.to_string().contains(name), "{e}");
    }
}

#[test]
fn any_scenario_loads_both_walkers_by_name_and_by_file() {
    assert!(matches!(AnyScenario::load("fig12"), Ok(AnyScenario::Kneed(k)) if k == fig12()));
    for n in NAMED {
        assert!(matches!(AnyScenario::load(n), Ok(AnyScenario::Compass(s)) if s.name == n));
    }
    let dir = std::env::temp_dir().join(format!("ecc-gain-table-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let kf = dir.join("walker.toml");
    std::fs::write(
        &kf,
        fig12_toml("section = [0.5, 1.0, 0.5]\n").replace("name = \"fig12\"\n", ""),
    )
    .unwrap();
    let k = AnyScenario::load(kf.to_str().unwrap()).unwrap();
    assert_eq!(k.name(), "walker");
    assert!(matches!(&k, AnyScenario::Kneed(_)));
    // The compass loader refuses a kneed file by name, with what to do.
    let e = Scenario::load(kf.to_str().unwrap()).unwrap_err();
    assert!(
        matches!(&e, ScenarioError::Invalid { field, .. } if field == "model.preset"),
        "{e}"
    );
    let cf = dir.join("c.toml");
    std::fs::write(
        &cf,
        format!("[controller]\nlaw = \"ecc_ratio\"\nlambda = 0.34\nmu = 10.0\n{INITIAL}"),
    )
    .unwrap();
    assert!(matches!(
        AnyScenario::load(cf.to_str().unwrap()),
        Ok(AnyScenario::Compass(_))
    ));
    let e = KneedScenario::from_toml(&std::fs::read_to_string(&cf).unwrap(), "c").unwrap_err();
    assert!(
        matches!(&e, ScenarioError::Invalid { field, .. } if field == "model.preset"),
        "{e}"
    );
    assert!(matches!(
        AnyScenario::load("fig99"),
        Err(ScenarioError::Unknown(_))
    ));
    let e = AnyScenario::load("fig99").unwrap_err().to_string();
    assert!(e.contains("fig12"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Bad kneed files: a clear error naming the problem, never a panic.
#[test]
fn bad_kneed_files_name_the_problem() {
    let ok = fig12_toml("theta = [-0.25, 0.25, 0.25]\ndtheta = [1.0, 0.5, 0.5]\n");
    assert!(kneed(&ok).is_ok());
    let cases: Vec<(String, &str)> = vec![
        (ok.replace("\nmu = 4\n", "\nmu = -4\n"), "controller.mu"),
        (ok.replace("\nmu = 4\n", "\nmu = \"four\"\n"), "controller.mu"),
        (ok.replace("lambda = 5.0\n", ""), "controller.lambda"),
        (
            ok.replace("\nmu = 4\n", "\nmu = 4\nzeta = 1.0\n"),
            "controller.zeta",
        ),
        (
            ok.replace("\nmu = 4\n", "\nmu = 4\nbogus = 1.0\n"),
            "unknown field `bogus`",
        ),
        (
            ok.replace("\nmu = 4\n", "\nmu = 4\nankle_rule = \"power\"\n"),
            "controller.ankle_rule",
        ),
        (
            ok.replace("law = \"ecc_ratio\"", "law = \"ecc_zmp\""),
            "controller.law",
        ),
        (ok.replace("law = \"ecc_ratio\"\n", ""), "`law`"),
        (
            ok.replace("preset = \"table2\"", "preset = \"table2\"\nm2 = -3.0"),
            "model.m2",
        ),
        (
            ok.replace("preset = \"table2\"", "preset = \"table2\"\nm = 0.4"),
            "unknown field `m`",
        ),
        (
            ok.replace("preset = \"table2\"", "preset = \"table2\"\nphi = 1.0"),
            "model.phi",
        ),
        (
            ok.replace("preset = \"table2\"", "preset = \"table2\"\ng = \"earth\""),
            "model.g",
        ),
        (
            ok.replace("[-0.25, 0.25, 0.25]", "[-0.25, 0.25]"),
            "initial.theta",
        ),
        (
            ok.replace("[-0.25, 0.25, 0.25]", "[-0.25, 0.25, nan]"),
            "initial.theta3",
        ),
        (
            ok.replace("[-0.25, 0.25, 0.25]", "[-0.25, 0.25, 0.1]"),
            "hyper-extended",
        ),
        (
            ok.replace("[1.0, 0.5, 0.5]", "[1.0, 0.5, \"x\"]"),
            "initial.dtheta",
        ),
        (ok.replace("dtheta = [1.0, 0.5, 0.5]\n", ""), "initial.dtheta"),
        (
            ok.replace("dtheta = [1.0, 0.5, 0.5]", "section = [0.5, 1.0, 0.5]"),
            "initial.section",
        ),
        (fig12_toml("section = [0.5, inf, 0.5]\n"), "initial.section"),
        (fig12_toml("section = [0.5, 1.0]\n"), "initial.section"),
        (ok.replace("duration = 10.0", "duration = -1.0"), "sim.duration"),
        (ok.replace("duration = 10.0", "duration = 1.0\nh = 0.0"), "sim.h"),
        (ok.replace("[sim]", "[simulation]"), "simulation"),
        (ok.replace("[initial]", "[start]"), "start"),
        (
            ok.replace("name = \"fig12\"", "name = \"fig12\"\ncolour = 1"),
            "colour",
        ),
        (ok.replace("\nmu = 4\n", "\nmu = 4\nmu = 5\n"), "mu"),
    ];
    for (text, needle) in cases {
        let e = match kneed(&text) {
            Ok(k) => panic!("accepted:\n{text}\n{k:?}"),
            Err(e) => e.to_string(),
        };
        assert!(e.contains(needle), "`{e}` does not name `{needle}`\n{text}");
    }
}

/// The files of docs/scenarios.md load, and say what the text says they are.
#[test]
fn the_documented_scenario_files_load() {
    let doc =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/scenarios.md")).unwrap();
    let blocks: Vec<&str> = doc
        .split("```toml\n")
        .skip(1)
        .filter_map(|b| b.split("```").next())
        .collect();
    assert_eq!(blocks.len(), 2, "the compass and the kneed example");
    match AnyScenario::from_toml(blocks[0], "doc").unwrap() {
        AnyScenario::Compass(s) => {
            let fig7 = Scenario::named("fig7").unwrap();
            assert_eq!(
                (s.model, s.controller, s.x0, s.sim),
                (fig7.model, fig7.controller, fig7.x0, fig7.sim)
            );
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(
        AnyScenario::from_toml(blocks[1], "doc").unwrap(),
        AnyScenario::Kneed(fig12())
    );
    // The table of gains in the text lists every law's table.
    for law in AnyController::LAWS {
        let row = doc
            .lines()
            .find(|l| l.starts_with(&format!("| `{law}` |")))
            .unwrap_or_else(|| panic!("no row for {law}"));
        for s in AnyController::law_gains(law).unwrap() {
            assert!(row.contains(&format!("`{}`", s.name)), "{row} lacks {}", s.name);
        }
    }
}
