//! The kneed scenarios: `fig12` (the Table 2 machine under the kneed ECC, Fig. 12).

use super::poincare::state_from_section;
use super::record::KneedSimResult;
use crate::hybrid::SimConfig;
use crate::poincare::SectionPoint;
use ecc_core::error::ParamError;
use ecc_core::kneed::KneedEcc;
use ecc_core::model::kneed::{KneedModel, KneedParams, KneedState};

/// A complete kneed-walker case.
#[derive(Debug, Clone, PartialEq)]
pub struct KneedScenario {
    /// Name (log files are named after it).
    pub name: String,
    /// One line on what it shows.
    pub description: String,
    /// The walker.
    pub model: KneedModel,
    /// The controller.
    pub controller: KneedEcc,
    /// Initial state (post heel strike, knee straight and released).
    pub x0: KneedState,
    /// Integrator settings.
    pub sim: SimConfig,
}

/// Names of the built-in kneed scenarios.
pub const NAMED: [&str; 1] = ["fig12"];

/// The initial state of `fig12`, on the post-heel-strike section (Eq. 36): `x0 = [theta2⁺ -
/// theta1⁺, dtheta1⁺, dtheta2⁺] = [0.5, 1.0, 0.5]`, i.e. `theta = [-0.25, 0.25, 0.25]` rad,
/// `dtheta = [1.0, 0.5, 0.5]` rad/s (`alpha = 0.25`). The paper gives none; this one lies in the
/// gait's basin, away from the cycle (`alpha* ≈ 0.2526`, `dtheta* ≈ [1.012, 0.614]`), and every
/// step from it follows Fig. 11's sequence.
pub const FIG12_X0: [f64; 3] = [0.5, 1.0, 0.5];

/// `fig12`: the Table 2 machine on level ground under ECC with a torque ratio (Eq. 40, `lambda =
/// 5.0` J/s, `mu = 4.0`) and the active knee lock (Fig. 11), from [`FIG12_X0`], 10 s at 1 ms.
pub fn fig12() -> KneedScenario {
    let model = match KneedModel::new(KneedParams::table2()) {
        Ok(m) => m,
        Err(e) => panic!("Table 2 is invalid: {e}"),
    };
    KneedScenario {
        name: "fig12".into(),
        description: "kneed biped, ECC with torque ratio and active knee lock: lambda = 5.0 J/s, mu = 4.0 \
                      (Table 2)"
            .into(),
        x0: state_from_section(&model, &SectionPoint::from(FIG12_X0)),
        model,
        controller: KneedEcc::fig12(),
        sim: SimConfig {
            duration: 10.0,
            ..SimConfig::default()
        },
    }
}

impl KneedScenario {
    /// A built-in kneed scenario by name (`fig12`).
    pub fn named(name: &str) -> Option<KneedScenario> {
        match name {
            "fig12" => Some(fig12()),
            _ => None,
        }
    }
    /// Runs it.
    ///
    /// # Errors
    /// [`ParamError`] for an invalid configuration or initial state.
    pub fn simulate(&self) -> Result<KneedSimResult, ParamError> {
        crate::run::simulate(&self.model, &self.sim, self.controller, &self.x0)
    }
}
