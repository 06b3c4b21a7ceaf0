//! Scenarios: the paper's cases by name, and user scenarios from TOML files.
//!
//! ```toml
//! name = "my-walker"          # optional; names the log file
//! description = "ECC on the Table 1 machine"
//!
//! [model]
//! preset = "table1"           # or "goswami"; every field below overrides the preset
//! m_h = 3.0                   # kg
//! phi = 0.0                   # slope, rad
//!
//! [controller]
//! law = "ecc_ratio"           # passive | virtual_gravity | ecc_ratio | energy_tracking
//!                             # | energy_feedback | ecc_zmp
//! lambda = 0.34               # the law's gains, named by its gain table
//! mu = 10.0
//!
//! [initial]
//! theta = [-0.2, 0.2]         # rad
//! dtheta = [0.9, 0.8]         # rad/s
//!
//! [sim]
//! duration = 10.0             # s
//! h = 0.001                   # s
//! max_steps = 20              # optional
//! record_every = 1
//! ```
//!
//! The keys of `[controller]` are the law's gain table ([`ecc_core::gains`]: each controller's
//! `GAINS`) and the output limits ([`Limits::SPECS`]); `ecc_zmp` also takes `ankle_rule`. A kneed
//! walker's file (`preset = "table2"`, [`KneedScenario`], docs/scenarios.md) has the same sections;
//! [`AnyScenario`] loads either kind.
//!
//! Unknown keys, wrong types, out-of-range and unphysical values are errors that name the field.

use crate::hybrid::{FallConfig, SimConfig};
use crate::kneed::KneedScenario;
use ecc_core::control::{AnyController, EccRatio, EccZmp, EnergyFeedback, EnergyTracking, Limits, Passive};
use ecc_core::error::ParamError;
use ecc_core::gains::{GainError, GainSpec, GainTable};
use ecc_core::model::compass::CompassModel;
use ecc_core::params::CompassParams;
use ecc_core::state::CompassState;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;

mod kneed;

/// A complete, validated simulation case.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Name (log files are named after it).
    pub name: String,
    /// One line on what it shows.
    pub description: String,
    /// The walker.
    pub model: CompassModel,
    /// The controller, with its gains.
    pub controller: AnyController,
    /// Initial (post-impact) state.
    pub x0: CompassState,
    /// Integrator settings.
    pub sim: SimConfig,
}

/// Names of the built-in scenarios.
pub const NAMED: [&str; 5] = ["fig3", "fig5", "fig6", "fig7", "fig9"];

/// The paper's `E0` (J): the energy just after impact on the fig7 limit cycle, used by fig9.
pub const E0_FIG9: f64 = 21.8575;

/// A scenario that could not be loaded.
#[derive(Debug, Clone, PartialEq)]
pub enum ScenarioError {
    /// No built-in scenario of that name, and no such file.
    Unknown(String),
    /// The file could not be read.
    Io {
        /// Path.
        path: String,
        /// The OS error.
        message: String,
    },
    /// TOML syntax, an unknown key or a wrong type.
    Parse(String),
    /// A value out of range or unphysical; `field` is the dotted key.
    Invalid {
        /// `section.key`.
        field: String,
        /// What is wrong.
        message: String,
    },
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ScenarioError::Unknown(n) => {
                write!(
                    f,
                    "unknown scenario `{n}`: not one of {} (kneed: {}) and not a readable .toml file",
                    NAMED.join(", "),
                    crate::kneed::NAMED.join(", ")
                )
            }
            ScenarioError::Io { path, message } => write!(f, "cannot read `{path}`: {message}"),
            ScenarioError::Parse(m) => write!(f, "invalid scenario file: {m}"),
            ScenarioError::Invalid { field, message } => write!(f, "invalid scenario: `{field}`: {message}"),
        }
    }
}
impl std::error::Error for ScenarioError {}

fn invalid(section: &str, e: ParamError) -> ScenarioError {
    ScenarioError::Invalid {
        field: format!("{section}.{}", e.field),
        message: e.to_string(),
    }
}

fn must<T>(r: Result<T, ParamError>) -> T {
    match r {
        Ok(v) => v,
        Err(e) => panic!("built-in scenario has invalid constants: {e}"),
    }
}

fn table1(phi: f64) -> CompassModel {
    must(CompassModel::new(CompassParams::table1().with_slope(phi)))
}

impl Scenario {
    /// A built-in scenario of the paper (docs/scenarios.md): `fig3`, `fig5`, `fig6`, `fig7`, `fig9`.
    ///
    /// Initial states (the paper gives none but for the experiment): fig5 starts from the
    /// experiment's VIM state `theta = [-0.14, 0.14]`, `dtheta = [0.68, 0.62]`; the others from the
    /// post-impact state `alpha = 0.2`, `dtheta = [0.9, 0.8]` (on fig3's slope
    /// `theta = [phi - 0.2, phi + 0.2]`), inside each gait's basin: all converge to their cycle.
    pub fn named(name: &str) -> Option<Scenario> {
        let x_std = CompassState::new([-0.2, 0.2], [0.9, 0.8]);
        let sim = SimConfig {
            duration: 10.0,
            ..SimConfig::default()
        };
        let s = match name {
            "fig3" => {
                let phi = 0.01;
                Scenario {
                    name: name.into(),
                    description: "passive dynamic walking on a slope, phi = 0.01 rad".into(),
                    model: table1(phi),
                    controller: AnyController::Passive(Passive),
                    x0: CompassState::new([phi - 0.2, phi + 0.2], [0.9, 0.8]),
                    sim,
                }
            }
            "fig5" => Scenario {
                name: name.into(),
                description: "ECC with ZMP manipulation and switching, lambda = 0.07 J/s, u+ = 0.15, u- = -0.05 Nm, psi = 0.05 rad".into(),
                model: table1(0.0),
                controller: AnyController::EccZmp(EccZmp::fig5()),
                x0: CompassState::new([-0.14, 0.14], [0.68, 0.62]),
                sim,
            },
            "fig6" => Scenario {
                name: name.into(),
                description: "Goswami's energy tracking, constant torque ratio: lambda_etc = 10, mu = 10, E* = 22.0 J".into(),
                model: table1(0.0),
                controller: AnyController::EnergyTracking(must(EnergyTracking::new(10.0, 10.0, 22.0))),
                x0: x_std,
                sim,
            },
            "fig7" => Scenario {
                name: name.into(),
                description: "ECC with constant torque ratio: lambda = 0.34 J/s, mu = 10".into(),
                model: table1(0.0),
                controller: AnyController::EccRatio(must(EccRatio::new(0.34, 10.0))),
                x0: x_std,
                sim,
            },
            "fig9" => Scenario {
                name: name.into(),
                description: "energy feedback on the fig7 case: E0 = 21.8575 J, zeta = 1 (sweep zeta in [0, 10])".into(),
                model: table1(0.0),
                controller: AnyController::EnergyFeedback(must(EnergyFeedback::new(0.34, 10.0, 1.0, E0_FIG9))),
                x0: x_std,
                sim,
            },
            _ => return None,
        };
        Some(s)
    }

    /// A built-in name, or a path to a TOML file.
    ///
    /// # Errors
    /// [`ScenarioError`] saying what is wrong; a kneed file ([`AnyScenario::load`] takes those)
    /// is refused with [`ScenarioError::Invalid`] on `model.preset`.
    pub fn load(name_or_path: &str) -> Result<Scenario, ScenarioError> {
        if let Some(s) = Scenario::named(name_or_path) {
            return Ok(s);
        }
        let (text, default_name) = read_file(name_or_path)?;
        Scenario::from_toml(&text, &default_name)
    }

    /// Parses and validates a TOML scenario of the compass walker.
    ///
    /// # Errors
    /// [`ScenarioError::Parse`] for syntax, unknown keys and wrong types (with the key and line);
    /// [`ScenarioError::Invalid`] for out-of-range and unphysical values, and for a kneed file.
    pub fn from_toml(text: &str, default_name: &str) -> Result<Scenario, ScenarioError> {
        match AnyScenario::from_toml(text, default_name)? {
            AnyScenario::Compass(s) => Ok(s),
            AnyScenario::Kneed(_) => Err(ScenarioError::Invalid {
                field: "model.preset".into(),
                message:
                    "`table2` is the kneed walker: this takes compass scenarios only (`table1`, `goswami`)"
                        .into(),
            }),
        }
    }

    /// The same scenario with one controller gain changed (for sweeps), by the name of the
    /// controller's gain table (`lambda`, `mu`, `zeta`, `e0`, `lambda_etc`, `e_star`, `u_plus`,
    /// `u_minus`, `psi`, `t_switch`, `phi_virtual`); or a model parameter by its name (`m_h`,
    /// `m`, `a`, `b`, `l`, `g`, `phi`).
    ///
    /// # Errors
    /// [`ScenarioError::Invalid`] for an unknown or inapplicable name or an invalid value.
    pub fn with_param(&self, name: &str, value: f64) -> Result<Scenario, ScenarioError> {
        let mut s = self.clone();
        let mut p = *s.model.params();
        if p.set(name, value) {
            s.model = CompassModel::new(p).map_err(|e| invalid("model", e))?;
            return Ok(s);
        }
        s.controller.set(name, value).map_err(gain_invalid)?;
        Ok(s)
    }
}

/// A scenario of either walker: what a file or a built-in name describes.
#[derive(Debug, Clone, PartialEq)]
#[allow(clippy::large_enum_variant)] // One per run; boxing would only add an indirection.
pub enum AnyScenario {
    /// The compass-like biped (Table 1 or Goswami's).
    Compass(Scenario),
    /// The kneed biped (Table 2).
    Kneed(KneedScenario),
}

impl AnyScenario {
    /// A built-in scenario of either walker: [`NAMED`] and [`crate::kneed::NAMED`] (`fig12`).
    pub fn named(name: &str) -> Option<AnyScenario> {
        Scenario::named(name)
            .map(AnyScenario::Compass)
            .or_else(|| KneedScenario::named(name).map(AnyScenario::Kneed))
    }

    /// A built-in name (`fig3` … `fig9`, `fig12`), or a path to a TOML file of either walker
    /// (a kneed one has `preset = "table2"` in `[model]`).
    ///
    /// # Errors
    /// [`ScenarioError`] saying what is wrong.
    pub fn load(name_or_path: &str) -> Result<AnyScenario, ScenarioError> {
        if let Some(s) = AnyScenario::named(name_or_path) {
            return Ok(s);
        }
        let (text, default_name) = read_file(name_or_path)?;
        AnyScenario::from_toml(&text, &default_name)
    }

    /// Parses and validates a TOML scenario; `[model] preset` says which walker it is
    /// (`table1`, `goswami`: compass, the default; `table2`: kneed).
    ///
    /// # Errors
    /// [`ScenarioError::Parse`] for syntax, unknown keys and wrong types (with the key and line);
    /// [`ScenarioError::Invalid`] for out-of-range and unphysical values.
    pub fn from_toml(text: &str, default_name: &str) -> Result<AnyScenario, ScenarioError> {
        // One parse to learn the walker, then the typed parse of that walker's format (whose
        // errors name the key and the line).
        let doc: toml::Table = toml::from_str(text).map_err(|e| ScenarioError::Parse(e.to_string()))?;
        let preset = doc
            .get("model")
            .and_then(|m| m.get("preset"))
            .and_then(|p| p.as_str());
        if preset.is_some_and(|p| kneed::PRESETS.contains(&p)) {
            return kneed::from_toml(text, default_name).map(AnyScenario::Kneed);
        }
        let f: File = toml::from_str(text).map_err(|e| ScenarioError::Parse(e.to_string()))?;
        f.into_scenario(text, default_name).map(AnyScenario::Compass)
    }

    /// The scenario's name.
    pub fn name(&self) -> &str {
        match self {
            AnyScenario::Compass(s) => &s.name,
            AnyScenario::Kneed(s) => &s.name,
        }
    }

    /// The same scenario with one model parameter or controller gain changed, by name
    /// ([`Scenario::with_param`], [`KneedScenario::with_param`]).
    ///
    /// # Errors
    /// [`ScenarioError::Invalid`] for an unknown or inapplicable name or an invalid value.
    pub fn with_param(&self, name: &str, value: f64) -> Result<AnyScenario, ScenarioError> {
        Ok(match self {
            AnyScenario::Compass(s) => AnyScenario::Compass(s.with_param(name, value)?),
            AnyScenario::Kneed(s) => AnyScenario::Kneed(s.with_param(name, value)?),
        })
    }
}

/// The text of a scenario file and the name its stem gives, or why there is none.
fn read_file(name_or_path: &str) -> Result<(String, String), ScenarioError> {
    let p = Path::new(name_or_path);
    if p.extension().is_some_and(|e| e == "toml") || p.exists() {
        let text = std::fs::read_to_string(p).map_err(|e| ScenarioError::Io {
            path: name_or_path.into(),
            message: e.to_string(),
        })?;
        let default_name = p
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "scenario".into());
        return Ok((text, default_name));
    }
    Err(ScenarioError::Unknown(name_or_path.into()))
}

/// A controller and its gains in words, from its gain table: `ecc_ratio (lambda = 0.34 J/s,
/// mu = 10)`; non-default `limits` and an ankle `rule` are added after the gains. The command
/// line's `controller:` line and the logs' controller text.
pub fn controller_text(c: &impl GainTable, limits: Option<Limits>, rule: Option<&str>) -> String {
    let mut parts: Vec<String> = c.gain_values().map(|(s, v)| value_text(s, v)).collect();
    if let Some(l) = limits.filter(|l| *l != Limits::default()) {
        parts.extend(
            Limits::SPECS
                .iter()
                .filter_map(|s| l.get(s.name).map(|v| value_text(s, v))),
        );
    }
    if let Some(rule) = rule {
        parts.push(format!("ankle_rule = {rule}"));
    }
    if parts.is_empty() {
        return format!("{} (zero torque)", c.law());
    }
    format!("{} ({})", c.law(), parts.join(", "))
}

/// `name = value unit`.
fn value_text(s: &GainSpec, v: f64) -> String {
    if s.unit.is_empty() {
        format!("{} = {v}", s.name)
    } else {
        format!("{} = {v} {}", s.name, s.unit)
    }
}

/// [`controller_text`] of a compass controller: its limits (but for `passive`, which has none)
/// and the ankle rule of `ecc_zmp`.
pub fn any_controller_text(c: &AnyController) -> String {
    let (limits, rule) = match c {
        AnyController::Passive(_) => (None, None),
        AnyController::EccZmp(z) => (Some(c.limits()), Some(z.gains().rule.name())),
        _ => (Some(c.limits()), None),
    };
    controller_text(c, limits, rule)
}

/// A gain error as a scenario error on `controller.<gain>`.
fn gain_invalid(e: GainError<'_>) -> ScenarioError {
    ScenarioError::Invalid {
        field: format!("controller.{}", e.name()),
        message: e.to_string(),
    }
}

// ---------------------------------------------------------------------------------------------
// TOML file format.

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    name: Option<String>,
    description: Option<String>,
    model: Option<ModelSpec>,
    controller: Section,
    initial: InitialSpec,
    sim: Option<SimSpec>,
}

/// A section read key by key against a table (`[controller]`: the law's gains; a kneed
/// `[model]`: its `ParamSpec`s), with each value's place in the file for the messages.
pub(crate) type Section = BTreeMap<String, toml::Spanned<toml::Value>>;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelSpec {
    preset: Option<String>,
    m_h: Option<f64>,
    m: Option<f64>,
    a: Option<f64>,
    b: Option<f64>,
    l: Option<f64>,
    g: Option<f64>,
    phi: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct InitialSpec {
    // Read as any array and checked by `fixed`: serde's fixed-size arrays ignore extra items in
    // TOML, so `[-0.2, 0.2, "x"]` would be taken as `[-0.2, 0.2]`.
    theta: Vec<toml::Value>,
    dtheta: Vec<toml::Value>,
}

/// Exactly `N` numbers (TOML floats or integers) from the array at `field`.
pub(crate) fn fixed<const N: usize>(
    field: &str,
    what: &str,
    v: &[toml::Value],
) -> Result<[f64; N], ScenarioError> {
    let invalid = |message: String| ScenarioError::Invalid {
        field: field.to_owned(),
        message,
    };
    if v.len() != N {
        return Err(invalid(format!(
            "must be an array of exactly {N} numbers {what}, not {} item{}",
            v.len(),
            if v.len() == 1 { "" } else { "s" }
        )));
    }
    let mut out = [0.0; N];
    for (i, (x, o)) in v.iter().zip(&mut out).enumerate() {
        *o = match x {
            toml::Value::Float(f) => *f,
            toml::Value::Integer(n) => *n as f64,
            other => {
                return Err(invalid(format!(
                    "item {i} must be a number, not a {}",
                    other.type_str()
                )))
            }
        };
    }
    Ok(out)
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SimSpec {
    duration: Option<f64>,
    h: Option<f64>,
    max_steps: Option<u32>,
    record_every: Option<u32>,
    event_tol: Option<f64>,
    hip_height_min: Option<f64>,
    fall_backward: Option<bool>,
    lift_off: Option<bool>,
    friction: Option<f64>,
}

/// The `[sim]` section over the defaults, checked.
pub(crate) fn sim_config(spec: Option<SimSpec>, defaults: SimConfig) -> Result<SimConfig, ScenarioError> {
    let mut sim = defaults;
    if let Some(s) = spec {
        sim.duration = s.duration.unwrap_or(sim.duration);
        sim.h = s.h.unwrap_or(sim.h);
        sim.max_steps = s.max_steps;
        sim.record_every = s.record_every.unwrap_or(sim.record_every);
        sim.event_tol = s.event_tol.unwrap_or(sim.event_tol);
        let f = FallConfig::default();
        sim.falls = FallConfig {
            hip_height_min: s.hip_height_min.unwrap_or(f.hip_height_min),
            backward: s.fall_backward.unwrap_or(f.backward),
            lift_off: s.lift_off.unwrap_or(f.lift_off),
            friction: s.friction,
            impact_lift_off: f.impact_lift_off,
        };
    }
    sim.validate().map_err(|e| invalid("sim", e))?;
    Ok(sim)
}

/// Line `n` (1-based) of byte offset `at` in `text`.
fn line_of(text: &str, at: usize) -> usize {
    text.get(..at).map_or(0, |t| t.matches('\n').count()) + 1
}

/// The `[controller]` section of a file, its values read (types checked) but not yet matched
/// against a law's table.
pub(crate) struct ControllerKeys {
    /// `law`.
    pub(crate) law: String,
    /// `ankle_rule`, if given.
    pub(crate) ankle_rule: Option<(String, usize)>,
    /// Every other key with its number and line, in the file's order.
    pub(crate) values: Vec<(String, f64, usize)>,
}

impl ControllerKeys {
    /// Reads `[controller]`: `law` and `ankle_rule` strings, every other key a number.
    ///
    /// # Errors
    /// [`ScenarioError::Parse`] for a missing `law` or a value of the wrong type.
    pub(crate) fn read(text: &str, section: Section) -> Result<ControllerKeys, ScenarioError> {
        let mut entries: Vec<(String, toml::Spanned<toml::Value>)> = section.into_iter().collect();
        entries.sort_by_key(|(_, v)| v.span().start);
        let (mut law, mut ankle_rule, mut values) = (None, None, Vec::new());
        for (key, v) in entries {
            let line = line_of(text, v.span().start);
            let wrong = |want: &str, v: &toml::Value| {
                ScenarioError::Parse(format!(
                    "invalid type at line {line}: `controller.{key}` = {v} must be {want}, not a {}",
                    v.type_str()
                ))
            };
            match (key.as_str(), v.get_ref()) {
                ("law", toml::Value::String(s)) => law = Some(s.clone()),
                ("ankle_rule", toml::Value::String(s)) => ankle_rule = Some((s.clone(), line)),
                ("law" | "ankle_rule", other) => return Err(wrong("a string", other)),
                (_, toml::Value::Float(f)) => values.push((key.clone(), *f, line)),
                (_, toml::Value::Integer(n)) => values.push((key.clone(), *n as f64, line)),
                (_, other) => return Err(wrong("a number", other)),
            }
        }
        let law = law.ok_or_else(|| ScenarioError::Parse("missing field `law` in [controller]".into()))?;
        Ok(ControllerKeys {
            law,
            ankle_rule,
            values,
        })
    }

    /// Checks that every key is a gain of some law in `every`, a limit or `ankle_rule`:
    /// whichever the law, a key in none of them is a typo.
    ///
    /// # Errors
    /// [`ScenarioError::Parse`] naming the key and its line.
    pub(crate) fn check_known(&self, every: &[&'static [GainSpec]]) -> Result<(), ScenarioError> {
        for (key, _, line) in &self.values {
            if !every
                .iter()
                .chain([&&Limits::SPECS[..]])
                .any(|t| t.iter().any(|s| s.name == key))
            {
                return Err(ScenarioError::Parse(format!(
                    "unknown field `{key}` at line {line} of [controller]: not a gain of any law, nor one of {}, ankle_rule",
                    ecc_core::gains::NameList(&Limits::SPECS)
                )));
            }
        }
        Ok(())
    }

    /// Checks every key against what the law takes: `own` (the law's gains, all of its rules),
    /// the limits, and `ankle_rule` when `rule_ok`.
    ///
    /// # Errors
    /// [`ScenarioError::Invalid`] on the first key the law does not take.
    pub(crate) fn check_applicable(
        &self,
        walker: &str,
        own: &'static [GainSpec],
        rule_ok: bool,
    ) -> Result<(), ScenarioError> {
        for (key, _, line) in &self.values {
            if !own.iter().chain(&Limits::SPECS).any(|s| s.name == key) {
                return Err(ScenarioError::Invalid {
                    field: format!("controller.{key}"),
                    message: format!(
                        "line {line}: the {walker}`{}` controller has no gain `{key}` (its gains: {}; every law takes {})",
                        self.law,
                        ecc_core::gains::NameList(own),
                        ecc_core::gains::NameList(&Limits::SPECS)
                    ),
                });
            }
        }
        if let (Some((_, line)), false) = (&self.ankle_rule, rule_ok) {
            return Err(ScenarioError::Invalid {
                field: "controller.ankle_rule".into(),
                message: format!(
                    "line {line}: only the `ecc_zmp` controller has an ankle rule, not the {walker}`{}` one",
                    self.law
                ),
            });
        }
        Ok(())
    }

    /// A value by key.
    pub(crate) fn value(&self, name: &str) -> Option<f64> {
        self.values.iter().find(|(k, ..)| k == name).map(|(_, v, _)| *v)
    }

    /// The limits: the defaults with the given ones set (checked in table order).
    ///
    /// # Errors
    /// [`ScenarioError::Invalid`] on `controller.<limit>`.
    pub(crate) fn limits(&self) -> Result<Limits, ScenarioError> {
        let mut l = Limits::default();
        for s in &Limits::SPECS {
            if let Some(v) = self.value(s.name) {
                l.set(s.name, v).map_err(gain_invalid)?;
            }
        }
        Ok(l)
    }
}

/// Every compass law's gain table.
pub(crate) fn compass_tables() -> Vec<&'static [GainSpec]> {
    AnyController::LAWS
        .iter()
        .filter_map(|l| AnyController::law_gains(l))
        .collect()
}

impl ControllerKeys {
    /// The compass controller the keys describe.
    fn build(&self) -> Result<AnyController, ScenarioError> {
        let limits = self.limits()?;
        let own = AnyController::law_gains(&self.law)
            .ok_or_else(|| gain_invalid(GainError::UnknownLaw(&self.law)))?;
        self.check_applicable("", own, self.law == "ecc_zmp")?;
        let rule = self.ankle_rule.as_ref().map(|(r, _)| r.as_str());
        if let (Some(ts), Some(_)) = (EccZmp::GAINS.last(), self.value("t_switch")) {
            if self.law == "ecc_zmp" && rule.unwrap_or("power") == "power" {
                return Err(ScenarioError::Invalid {
                    field: format!("controller.{}", ts.name),
                    message: "`t_switch` is only used with ankle_rule = \"virtual_time\"".into(),
                });
            }
        }
        AnyController::from_gains(&self.law, rule, |s| self.value(s.name), limits).map_err(gain_invalid)
    }
}

fn model_of(ms: Option<ModelSpec>) -> Result<CompassModel, ScenarioError> {
    let ms = ms.unwrap_or(ModelSpec {
        preset: None,
        m_h: None,
        m: None,
        a: None,
        b: None,
        l: None,
        g: None,
        phi: None,
    });
    let mut p = match ms.preset.as_deref().unwrap_or("table1") {
        "table1" => CompassParams::table1(),
        "goswami" => CompassParams::goswami(),
        other => {
            return Err(ScenarioError::Invalid {
                field: "model.preset".into(),
                message: format!(
                    "unknown preset `{other}`: `table1` or `goswami` (compass), `table2` (kneed)"
                ),
            })
        }
    };
    for (k, v) in [
        ("m_h", ms.m_h),
        ("m", ms.m),
        ("a", ms.a),
        ("b", ms.b),
        ("l", ms.l),
        ("g", ms.g),
        ("phi", ms.phi),
    ] {
        if let Some(v) = v {
            p.set(k, v);
        }
    }
    // Changing a or b alone keeps l = a + b; changing l alone is checked against a + b.
    if (ms.a.is_some() || ms.b.is_some()) && ms.l.is_none() {
        p.l = p.a + p.b;
    }
    CompassModel::new(p).map_err(|e| invalid("model", e))
}

impl File {
    fn into_scenario(self, text: &str, default_name: &str) -> Result<Scenario, ScenarioError> {
        let keys = ControllerKeys::read(text, self.controller)?;
        keys.check_known(&compass_tables())?;
        let model = model_of(self.model)?;
        let controller = keys.build()?;
        let theta = fixed::<2>("initial.theta", "[theta1, theta2] (rad)", &self.initial.theta)?;
        let dtheta = fixed::<2>(
            "initial.dtheta",
            "[dtheta1, dtheta2] (rad/s)",
            &self.initial.dtheta,
        )?;
        let x0 = CompassState::new(theta, dtheta);
        if let Err(e) = x0.check_finite() {
            return Err(ScenarioError::Invalid {
                field: format!("initial.{}", e.field),
                message: "must be a finite number".into(),
            });
        }
        let sim = sim_config(self.sim, SimConfig::default())?;
        Ok(Scenario {
            name: self.name.unwrap_or_else(|| default_name.into()),
            description: self.description.unwrap_or_default(),
            model,
            controller,
            x0,
            sim,
        })
    }
}
