//! The kneed biped's Poincaré section (Eq. 36, just after heel strike, knee released) and its
//! settings: the return map, Jacobian and fixed point are [`crate::poincare`]'s, for every walker.

use super::hybrid::{KneedOutcome, DEFAULT_MAX_STEP_TIME};
use super::scenario::KneedScenario;
use crate::hybrid::SimConfig;
use crate::poincare::{MapError, PoincareConfig, SectionPoint};
use ecc_core::model::kneed::{KneedModel, KneedState};

/// Section coordinates `[theta2⁺ - theta1⁺, dtheta1⁺, dtheta2⁺]` (Eq. 36) of a post-heel-strike
/// state (knee straight and released, so `theta3 = theta2`, `dtheta3 = dtheta2`).
pub fn section_of(x: &KneedState) -> SectionPoint {
    SectionPoint::new(x.theta[1] - x.theta[0], x.dtheta[0], x.dtheta[1])
}

/// The post-heel-strike state of a section point: on the surface `theta1 + theta2 = 2 phi`, knee
/// straight and at rest relative to the thigh.
pub fn state_from_section(model: &KneedModel, x: &SectionPoint) -> KneedState {
    let phi = model.params().phi;
    KneedState::straight([phi - 0.5 * x[0], phi + 0.5 * x[0]], [x[1], x[2]])
}

/// Why a kneed return map could not be evaluated ([`MapError`] with the kneed outcome: a fall,
/// a violation of Fig. 11's sequence or a stopped run before the next heel strike).
pub type KneedMapError = MapError<KneedOutcome>;

/// Poincaré settings for a kneed scenario: [`PoincareConfig::default`]'s Newton and
/// finite-difference settings with the scenario's integrator and falls, no recording, and a time
/// limit of one return of [`DEFAULT_MAX_STEP_TIME`].
pub fn poincare_config(sc: &KneedScenario) -> PoincareConfig {
    PoincareConfig {
        sim: SimConfig {
            duration: DEFAULT_MAX_STEP_TIME,
            record_every: 0,
            ..sc.sim
        },
        ..PoincareConfig::default()
    }
}
