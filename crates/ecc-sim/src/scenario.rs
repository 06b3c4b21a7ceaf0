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
//! lambda = 0.34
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
//! Unknown keys, wrong types, out-of-range and unphysical values are errors that name the field.

use crate::hybrid::{FallConfig, SimConfig};
use ecc_core::control::{
    AnkleRule, AnyController, EccRatio, EccZmp, EnergyFeedback, EnergyTracking, Limits, Passive,
    VirtualGravity,
};
use ecc_core::error::ParamError;
use ecc_core::model::compass::CompassModel;
use ecc_core::params::CompassParams;
use ecc_core::state::CompassState;
use serde::Deserialize;
use std::fmt;
use std::path::Path;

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
                    "unknown scenario `{n}`: not one of {} and not a readable .toml file",
                    NAMED.join(", ")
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
    /// [`ScenarioError`] saying what is wrong.
    pub fn load(name_or_path: &str) -> Result<Scenario, ScenarioError> {
        if let Some(s) = Scenario::named(name_or_path) {
            return Ok(s);
        }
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
            return Scenario::from_toml(&text, &default_name);
        }
        Err(ScenarioError::Unknown(name_or_path.into()))
    }

    /// Parses and validates a TOML scenario.
    ///
    /// # Errors
    /// [`ScenarioError::Parse`] for syntax, unknown keys and wrong types (with the key and line);
    /// [`ScenarioError::Invalid`] for out-of-range and unphysical values.
    pub fn from_toml(text: &str, default_name: &str) -> Result<Scenario, ScenarioError> {
        let f: File = toml::from_str(text).map_err(|e| ScenarioError::Parse(e.to_string()))?;
        f.into_scenario(default_name)
    }

    /// The same scenario with one controller gain changed (for sweeps): `lambda`, `mu`, `zeta`,
    /// `e0`, `lambda_etc`, `e_star`, `u_plus`, `u_minus`, `psi`, `phi_virtual`; or a model
    /// parameter by its name (`m_h`, `m`, `a`, `b`, `l`, `g`, `phi`).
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
        let mut spec = ControllerSpec::from_controller(&s.controller);
        if !spec.set(name, value) {
            return Err(ScenarioError::Invalid {
                field: format!("controller.{name}"),
                message: format!(
                    "the `{}` controller has no parameter `{name}`",
                    s.controller.name()
                ),
            });
        }
        s.controller = spec.build()?;
        Ok(s)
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
    controller: ControllerSpec,
    initial: InitialSpec,
    sim: Option<SimSpec>,
}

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

#[derive(Debug, Deserialize, Clone, Default)]
#[serde(deny_unknown_fields)]
struct ControllerSpec {
    law: String,
    lambda: Option<f64>,
    mu: Option<f64>,
    zeta: Option<f64>,
    e0: Option<f64>,
    lambda_etc: Option<f64>,
    e_star: Option<f64>,
    u_plus: Option<f64>,
    u_minus: Option<f64>,
    psi: Option<f64>,
    /// `"power"` (Eq. 20) or `"virtual_time"` (Eq. 16, with `t_switch`).
    ankle_rule: Option<String>,
    t_switch: Option<f64>,
    /// Virtual slope of `virtual_gravity`, rad.
    phi_virtual: Option<f64>,
    u1_max: Option<f64>,
    u2_max: Option<f64>,
    denom_min: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct InitialSpec {
    // Read as any array and checked by `pair`: serde's fixed-size arrays ignore extra items in
    // TOML, so `[-0.2, 0.2, "x"]` would be taken as `[-0.2, 0.2]`.
    theta: Vec<toml::Value>,
    dtheta: Vec<toml::Value>,
}

/// Exactly two numbers (TOML floats or integers) from the array at `field`.
fn pair(field: &str, what: &str, v: &[toml::Value]) -> Result<[f64; 2], ScenarioError> {
    let invalid = |message: String| ScenarioError::Invalid {
        field: field.to_owned(),
        message,
    };
    if v.len() != 2 {
        return Err(invalid(format!(
            "must be an array of exactly 2 numbers {what}, not {} item{}",
            v.len(),
            if v.len() == 1 { "" } else { "s" }
        )));
    }
    let mut out = [0.0; 2];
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
struct SimSpec {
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

fn required(law: &str, key: &str, v: Option<f64>) -> Result<f64, ScenarioError> {
    v.ok_or_else(|| ScenarioError::Invalid {
        field: format!("controller.{key}"),
        message: format!("the `{law}` controller needs `{key}`"),
    })
}

impl ControllerSpec {
    fn from_controller(c: &AnyController) -> ControllerSpec {
        let mut s = ControllerSpec {
            law: c.name().into(),
            ..Default::default()
        };
        match c {
            AnyController::Passive(_) => {}
            AnyController::VirtualGravity(v) => s.phi_virtual = Some(v.phi()),
            AnyController::EccRatio(e) => {
                s.lambda = Some(e.lambda());
                s.mu = Some(e.mu());
            }
            AnyController::EnergyTracking(e) => {
                let (l, mu, es) = e.gains();
                s.lambda_etc = Some(l);
                s.mu = Some(mu);
                s.e_star = Some(es);
            }
            AnyController::EnergyFeedback(e) => {
                let (l, mu, z, e0) = e.gains();
                s.lambda = Some(l);
                s.mu = Some(mu);
                s.zeta = Some(z);
                s.e0 = Some(e0);
            }
            AnyController::EccZmp(e) => {
                let (l, up, um, psi, rule) = e.gains();
                s.lambda = Some(l);
                s.u_plus = Some(up);
                s.u_minus = Some(um);
                s.psi = Some(psi);
                match rule {
                    AnkleRule::Power => s.ankle_rule = Some("power".into()),
                    AnkleRule::VirtualTime { t_switch } => {
                        s.ankle_rule = Some("virtual_time".into());
                        s.t_switch = Some(t_switch);
                    }
                }
            }
        }
        let l = c.limits();
        s.u1_max = Some(l.u_max[0]);
        s.u2_max = Some(l.u_max[1]);
        s.denom_min = Some(l.denom_min);
        s
    }

    fn set(&mut self, name: &str, v: f64) -> bool {
        let slot = match name {
            "lambda" => &mut self.lambda,
            "mu" => &mut self.mu,
            "zeta" => &mut self.zeta,
            "e0" => &mut self.e0,
            "lambda_etc" => &mut self.lambda_etc,
            "e_star" => &mut self.e_star,
            "u_plus" => &mut self.u_plus,
            "u_minus" => &mut self.u_minus,
            "psi" => &mut self.psi,
            "t_switch" => &mut self.t_switch,
            "phi_virtual" => &mut self.phi_virtual,
            _ => return false,
        };
        if slot.is_none() {
            return false;
        }
        *slot = Some(v);
        true
    }

    fn build(&self) -> Result<AnyController, ScenarioError> {
        let law = self.law.as_str();
        let c = |r: Result<AnyController, ParamError>| r.map_err(|e| invalid("controller", e));
        let d = Limits::default();
        let limits = Limits::new(
            self.u1_max.unwrap_or(d.u_max[0]),
            self.u2_max.unwrap_or(d.u_max[1]),
            self.denom_min.unwrap_or(d.denom_min),
        )
        .map_err(|e| invalid("controller", e))?;
        let ctrl = match law {
            "passive" => AnyController::Passive(Passive),
            "virtual_gravity" => c(VirtualGravity::new(required(law, "phi_virtual", self.phi_virtual)?)
                .map(|v| AnyController::VirtualGravity(v.with_limits(limits))))?,
            "ecc_ratio" => c(EccRatio::new(required(law, "lambda", self.lambda)?, required(law, "mu", self.mu)?)
                .map(|v| AnyController::EccRatio(v.with_limits(limits))))?,
            "energy_tracking" => c(EnergyTracking::new(
                required(law, "lambda_etc", self.lambda_etc)?,
                required(law, "mu", self.mu)?,
                required(law, "e_star", self.e_star)?,
            )
            .map(|v| AnyController::EnergyTracking(v.with_limits(limits))))?,
            "energy_feedback" => c(EnergyFeedback::new(
                required(law, "lambda", self.lambda)?,
                required(law, "mu", self.mu)?,
                required(law, "zeta", self.zeta)?,
                required(law, "e0", self.e0)?,
            )
            .map(|v| AnyController::EnergyFeedback(v.with_limits(limits))))?,
            "ecc_zmp" => {
                let rule = match self.ankle_rule.as_deref().unwrap_or("power") {
                    "power" => AnkleRule::Power,
                    "virtual_time" => AnkleRule::VirtualTime { t_switch: required(law, "t_switch", self.t_switch)? },
                    other => {
                        return Err(ScenarioError::Invalid {
                            field: "controller.ankle_rule".into(),
                            message: format!("`{other}` is not `power` or `virtual_time`"),
                        })
                    }
                };
                c(EccZmp::new(
                    required(law, "lambda", self.lambda)?,
                    required(law, "u_plus", self.u_plus)?,
                    required(law, "u_minus", self.u_minus)?,
                    required(law, "psi", self.psi)?,
                    rule,
                )
                .map(|v| AnyController::EccZmp(v.with_limits(limits))))?
            }
            other => {
                return Err(ScenarioError::Invalid {
                    field: "controller.law".into(),
                    message: format!(
                        "unknown law `{other}`: one of passive, virtual_gravity, ecc_ratio, energy_tracking, energy_feedback, ecc_zmp"
                    ),
                })
            }
        };
        Ok(ctrl)
    }
}

impl File {
    fn into_scenario(self, default_name: &str) -> Result<Scenario, ScenarioError> {
        let ms = self.model.unwrap_or(ModelSpec {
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
                    message: format!("unknown preset `{other}`: `table1` or `goswami`"),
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
        let model = CompassModel::new(p).map_err(|e| invalid("model", e))?;
        let controller = self.controller.build()?;
        let theta = pair("initial.theta", "[theta1, theta2] (rad)", &self.initial.theta)?;
        let dtheta = pair(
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
        let mut sim = SimConfig::default();
        if let Some(s) = self.sim {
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
