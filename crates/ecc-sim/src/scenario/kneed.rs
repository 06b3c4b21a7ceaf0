//! Kneed scenario files: the Table 2 walker of §6 with overrides by `ParamSpec` name, ECC with a
//! torque ratio (Eq. 40) with its gains by name, the initial state and the integrator settings.
//!
//! ```toml
//! name = "my-kneed"           # optional; names the log file
//! description = "..."
//!
//! [model]
//! preset = "table2"           # the kneed walker (Table 2); every field below overrides it
//! m_h = 10.0                  # kg; also m2, m3, a2, b2, a3, b3, g, phi (KneedParams::SPECS)
//!
//! [controller]
//! law = "ecc_ratio"           # the one kneed law: ECC with a torque ratio (Eq. 40)
//! lambda = 5.0                # J/s (KneedEcc::GAINS)
//! mu = 4.0
//!
//! [initial]                   # a post-heel-strike state, knee not hyper-extended:
//! theta = [-0.25, 0.25, 0.25] # rad: [theta1, theta2, theta3]
//! dtheta = [1.0, 0.5, 0.5]    # rad/s
//! # or, on the section of Eq. 36 (knee straight): section = [0.5, 1.0, 0.5]
//!
//! [sim]                       # as for the compass; duration defaults to 10 s as in fig12
//! ```

use super::{
    compass_tables, fixed, gain_invalid, invalid, sim_config, ControllerKeys, ScenarioError, Section, SimSpec,
};
use crate::hybrid::SimConfig;
use crate::kneed::{state_from_section, KneedScenario};
use crate::poincare::SectionPoint;
use ecc_core::gains::{GainTable, NameList};
use ecc_core::kneed::KneedEcc;
use ecc_core::model::kneed::{KneedModel, KneedParams, KneedState};
use ecc_core::params::ParamSpec;
use serde::Deserialize;

/// The `[model] preset`s that make a file a kneed scenario.
pub(crate) const PRESETS: [&str; 1] = ["table2"];

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct KneedFile {
    name: Option<String>,
    description: Option<String>,
    model: Section,
    controller: Section,
    initial: KneedInitialSpec,
    sim: Option<SimSpec>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct KneedInitialSpec {
    theta: Option<Vec<toml::Value>>,
    dtheta: Option<Vec<toml::Value>>,
    section: Option<Vec<toml::Value>>,
}

/// `fig12`'s integrator settings, the defaults of a kneed file: 10 s at 1 ms.
fn default_sim() -> SimConfig {
    SimConfig {
        duration: 10.0,
        ..SimConfig::default()
    }
}

/// The names list of a `ParamSpec` table, for messages.
fn spec_names(specs: &[ParamSpec]) -> String {
    specs.iter().map(|s| s.name).collect::<Vec<_>>().join(", ")
}

/// The kneed model of `[model]`: the preset with its fields overridden by name.
fn model_of(text: &str, section: Section) -> Result<KneedModel, ScenarioError> {
    let mut entries: Vec<(String, toml::Spanned<toml::Value>)> = section.into_iter().collect();
    entries.sort_by_key(|(_, v)| v.span().start);
    let mut p = KneedParams::table2();
    for (key, v) in entries {
        let line = super::line_of(text, v.span().start);
        let value = match (key.as_str(), v.get_ref()) {
            // The preset chose this reader; table2 is the only kneed machine.
            ("preset", _) => continue,
            (_, toml::Value::Float(f)) => *f,
            (_, toml::Value::Integer(n)) => *n as f64,
            (_, other) => {
                return Err(ScenarioError::Parse(format!(
                    "invalid type at line {line}: `model.{key}` = {other} must be a number, not a {}",
                    other.type_str()
                )))
            }
        };
        if !p.set(&key, value) {
            return Err(ScenarioError::Parse(format!(
                "unknown field `{key}` at line {line} of [model]: the kneed walker's parameters are preset, {}",
                spec_names(&KneedParams::SPECS)
            )));
        }
    }
    KneedModel::new(p).map_err(|e| invalid("model", e))
}

/// The kneed controller of `[controller]`: `law = "ecc_ratio"` with `lambda`, `mu` and the limits.
fn controller_of(keys: &ControllerKeys) -> Result<KneedEcc, ScenarioError> {
    let limits = keys.limits()?;
    let own = &KneedEcc::GAINS;
    let law = KneedEcc::fig12().law();
    if keys.law != law {
        return Err(ScenarioError::Invalid {
            field: "controller.law".into(),
            message: format!(
                "the kneed walker has one law, `{law}` (ECC with a torque ratio, Eq. 40), not `{}`",
                keys.law
            ),
        });
    }
    keys.check_applicable("kneed ", own, false)?;
    let mut v = [0.0; KneedEcc::GAINS.len()];
    for (slot, s) in v.iter_mut().zip(own) {
        *slot = keys.value(s.name).ok_or_else(|| ScenarioError::Invalid {
            field: format!("controller.{}", s.name),
            message: format!(
                "the kneed `{law}` controller needs `{}` (its gains: {})",
                s.name,
                NameList(own)
            ),
        })?;
    }
    // The constructor takes the gains in table order.
    let [lambda, mu] = v;
    Ok(KneedEcc::new(lambda, mu)
        .map_err(|e| gain_invalid(e.into()))?
        .with_limits(limits))
}

/// The initial state of `[initial]`: `theta` and `dtheta` (3 entries each), or `section`
/// (Eq. 36, the knee straight, as `fig12`'s `FIG12_X0`).
fn initial_of(model: &KneedModel, s: KneedInitialSpec) -> Result<KneedState, ScenarioError> {
    let x0 = match (s.theta, s.dtheta, s.section) {
        (None, None, Some(sec)) => {
            let x = fixed::<3>(
                "initial.section",
                "[theta2 - theta1, dtheta1, dtheta2] (rad, rad/s; Eq. 36)",
                &sec,
            )?;
            if let Some(i) = x.iter().position(|v| !v.is_finite()) {
                return Err(ScenarioError::Invalid {
                    field: "initial.section".into(),
                    message: format!("item {i} must be a finite number"),
                });
            }
            state_from_section(model, &SectionPoint::from(x))
        }
        (Some(theta), Some(dtheta), None) => {
            let theta = fixed::<3>("initial.theta", "[theta1, theta2, theta3] (rad)", &theta)?;
            let dtheta = fixed::<3>("initial.dtheta", "[dtheta1, dtheta2, dtheta3] (rad/s)", &dtheta)?;
            KneedState::new(theta, dtheta)
        }
        (_, _, Some(_)) => {
            return Err(ScenarioError::Invalid {
                field: "initial.section".into(),
                message: "give either `section` or `theta` and `dtheta`, not both".into(),
            })
        }
        (theta, _, None) => {
            let missing = if theta.is_none() { "theta" } else { "dtheta" };
            return Err(ScenarioError::Invalid {
                field: format!("initial.{missing}"),
                message: "the kneed initial state needs `theta` and `dtheta` (3 entries each), or `section`"
                    .into(),
            });
        }
    };
    if let Err(e) = x0.check_finite() {
        return Err(ScenarioError::Invalid {
            field: format!("initial.{}", e.field),
            message: "must be a finite number".into(),
        });
    }
    // The knee's stop: the simulator refuses a hyper-extended start, say so here, with the file's
    // names.
    if x0.knee_angle() < 0.0 {
        return Err(ScenarioError::Invalid {
            field: "initial.theta3".into(),
            message: format!(
                "the knee is hyper-extended: theta3 = {} < theta2 = {} rad (the knee angle theta3 - theta2 must be >= 0)",
                x0.theta[2], x0.theta[1]
            ),
        });
    }
    Ok(x0)
}

/// Parses and validates a kneed scenario file (`[model] preset = "table2"`).
pub(crate) fn from_toml(text: &str, default_name: &str) -> Result<KneedScenario, ScenarioError> {
    let f: KneedFile = toml::from_str(text).map_err(|e| ScenarioError::Parse(e.to_string()))?;
    let keys = ControllerKeys::read(text, f.controller)?;
    let mut every = compass_tables();
    every.push(&KneedEcc::GAINS);
    keys.check_known(&every)?;
    let model = model_of(text, f.model)?;
    let controller = controller_of(&keys)?;
    let x0 = initial_of(&model, f.initial)?;
    let sim = sim_config(f.sim, default_sim())?;
    Ok(KneedScenario {
        name: f.name.unwrap_or_else(|| default_name.into()),
        description: f.description.unwrap_or_default(),
        model,
        controller,
        x0,
        sim,
    })
}

impl KneedScenario {
    /// Parses and validates a kneed scenario file (docs/scenarios.md, "Kneed scenario files").
    ///
    /// # Errors
    /// [`ScenarioError::Parse`] for syntax, unknown keys and wrong types; [`ScenarioError::Invalid`]
    /// for out-of-range and unphysical values, and for a compass file.
    pub fn from_toml(text: &str, default_name: &str) -> Result<KneedScenario, ScenarioError> {
        match super::AnyScenario::from_toml(text, default_name)? {
            super::AnyScenario::Kneed(s) => Ok(s),
            super::AnyScenario::Compass(_) => Err(ScenarioError::Invalid {
                field: "model.preset".into(),
                message: "a kneed scenario needs `preset = \"table2\"` in [model]".into(),
            }),
        }
    }

    /// The same scenario with one model parameter (by its `ParamSpec` name: `m_h`, `m2`, `m3`,
    /// `a2`, `b2`, `a3`, `b3`, `g`, `phi`) or controller gain (`lambda`, `mu`) changed, for sweeps.
    /// The initial state is kept as it is.
    ///
    /// # Errors
    /// [`ScenarioError::Invalid`] for an unknown name or an invalid value.
    pub fn with_param(&self, name: &str, value: f64) -> Result<KneedScenario, ScenarioError> {
        let mut s = self.clone();
        let mut p = *s.model.params();
        if p.set(name, value) {
            s.model = KneedModel::new(p).map_err(|e| invalid("model", e))?;
            return Ok(s);
        }
        s.controller.set(name, value).map_err(|e| match e {
            ecc_core::gains::GainError::Unknown { .. } => ScenarioError::Invalid {
                field: format!("controller.{name}"),
                message: format!(
                    "the kneed scenario has no parameter `{name}`: its model's are {}, its controller's {}",
                    spec_names(&KneedParams::SPECS),
                    NameList(&KneedEcc::GAINS)
                ),
            },
            other => gain_invalid(other),
        })?;
        Ok(s)
    }
}
