//! The scenarios of either walker as the commands see them: `fixed-point` and `sweep` are
//! written once over [`CliScenario`], so that the kneed biped's `fig12` (or a kneed scenario
//! file) goes through the same code, options and report as the compass scenarios.

use super::run::controller_text;
use ecc_core::state::CompassState;
pub(super) use ecc_sim::analysis::Study;
use ecc_sim::kneed::KneedScenario;
use ecc_sim::scenario::Scenario;
use ecc_sim::walker::WalkerModel;

/// State of a scenario's walker.
pub(super) type StateOf<S> = <<S as Study>::Model as WalkerModel>::State;

/// A scenario of one walker, for the Poincaré and analysis commands: the analyses' [`Study`]
/// and what the reports say of it.
pub(super) trait CliScenario: Study {
    /// Name.
    fn name(&self) -> &str;
    /// One line on what it shows (may be empty).
    fn description(&self) -> &str;
    /// The controller and its gains in words.
    fn controller_line(&self) -> String;
    /// Total mechanical energy of a state, J.
    fn energy(&self, x: &StateOf<Self>) -> f64;
    /// A post-impact state in words (the fixed-point report's `theta+` line), with `alpha`, the
    /// half inter-leg angle `x[0] / 2` of its section point.
    fn state_line(&self, x: &StateOf<Self>, alpha: f64) -> String;
    /// What the section is, after `x = [theta2+ - theta1+, dtheta1+, dtheta2+] just after heel
    /// strike (Eq. 36)`.
    fn section_note(&self) -> &'static str;
}

impl CliScenario for Scenario {
    fn name(&self) -> &str {
        &self.name
    }
    fn description(&self) -> &str {
        &self.description
    }
    fn controller_line(&self) -> String {
        controller_text(&self.controller)
    }
    fn energy(&self, x: &CompassState) -> f64 {
        self.model.energy(x)
    }
    fn state_line(&self, x: &CompassState, alpha: f64) -> String {
        format!(
            "theta+    = [{:.6}, {:.6}] rad, dtheta+ = [{:.6}, {:.6}] rad/s, alpha = {:.6} rad",
            x.theta[0], x.theta[1], x.dtheta[0], x.dtheta[1], alpha
        )
    }
    fn section_note(&self) -> &'static str {
        ""
    }
}

impl CliScenario for KneedScenario {
    fn name(&self) -> &str {
        &self.name
    }
    fn description(&self) -> &str {
        &self.description
    }
    fn controller_line(&self) -> String {
        ecc_sim::kneed::controller_text(&self.controller)
    }
    fn energy(&self, x: &ecc_core::model::kneed::KneedState) -> f64 {
        self.model.energy(x)
    }
    fn state_line(&self, x: &ecc_core::model::kneed::KneedState, alpha: f64) -> String {
        ecc_sim::kneed::output::post_impact_line(x, alpha)
    }
    fn section_note(&self) -> &'static str {
        ", the new swing knee straight and released"
    }
}
