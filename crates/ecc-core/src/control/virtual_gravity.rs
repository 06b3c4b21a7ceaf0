//! Virtual gravity (Asano & Yamakita 2001; Fig. 2): on level ground, apply the torques of a
//! horizontal gravity component so that the walker moves exactly as the passive walker on a slope
//! `phi` (with gravity `g / cos(phi)`). See [`CompassModel::virtual_gravity_torques`].

use super::{check_state, ControlOutput, Controller, Limits, Status};
use crate::error::ParamError;
use crate::gains::{unknown, Bounds, GainError, GainSpec, GainTable};
use crate::model::compass::CompassModel;
use crate::params::MAX_SLOPE;
use crate::state::CompassState;

/// Virtual passive dynamic walking on a virtual slope `phi`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VirtualGravity {
    phi: f64,
    limits: Limits,
}

/// The gains of [`VirtualGravity`] by field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VirtualGravityGains {
    /// The virtual slope, rad.
    pub phi_virtual: f64,
}

impl VirtualGravity {
    /// The gain table. The paper calls the virtual slope `phi`; its name here is `phi_virtual`
    /// because `phi` is the model's real slope ([`crate::params::CompassParams`]) and both are
    /// addressed by name in one namespace (scenario sweeps).
    pub const GAINS: [GainSpec; 1] = [GainSpec {
        name: "phi_virtual",
        unit: "rad",
        bounds: Bounds::Range {
            min: -MAX_SLOPE,
            max: MAX_SLOPE,
        },
        doc: "virtual slope of the virtual gravity field (Fig. 2)",
    }];

    /// The virtual slope `phi_virtual` (rad, `|phi_virtual| <= 0.35`).
    ///
    /// # Errors
    /// [`ParamError`] for `phi_virtual`.
    pub fn new(phi_virtual: f64) -> Result<Self, ParamError> {
        Ok(Self {
            phi: Self::GAINS[0].check(phi_virtual)?,
            limits: Limits::default(),
        })
    }
    /// The gains by field.
    pub fn gains(&self) -> VirtualGravityGains {
        VirtualGravityGains {
            phi_virtual: self.phi,
        }
    }
    /// With output limits.
    pub fn with_limits(mut self, limits: Limits) -> Self {
        self.limits = limits;
        self
    }
    /// The output limits.
    pub fn limits(&self) -> Limits {
        self.limits
    }
    /// The virtual slope `phi_virtual`, rad.
    pub fn phi_virtual(&self) -> f64 {
        self.phi
    }
    /// The virtual slope, rad.
    #[deprecated(note = "renamed `phi_virtual`, the gain's one name (docs/scenarios.md, Gains)")]
    pub fn phi(&self) -> f64 {
        self.phi
    }
}

impl GainTable for VirtualGravity {
    fn law(&self) -> &'static str {
        "virtual_gravity"
    }
    fn gain_specs(&self) -> &'static [GainSpec] {
        &Self::GAINS
    }
    fn get(&self, name: &str) -> Option<f64> {
        (name == Self::GAINS[0].name).then_some(self.phi)
    }
    fn set<'a>(&mut self, name: &'a str, value: f64) -> Result<(), GainError<'a>> {
        let [p] = &Self::GAINS;
        if name != p.name {
            return Err(unknown(self.law(), self.gain_specs(), name));
        }
        self.phi = p.check(value)?;
        Ok(())
    }
}

impl Controller for VirtualGravity {
    fn begin_step(&mut self, _: &CompassModel, _: f64, _: &CompassState) {}
    #[inline]
    fn compute(&self, model: &CompassModel, t: f64, x: &CompassState) -> ControlOutput {
        if let Err(out) = check_state(x, t) {
            return out;
        }
        self.limits
            .finish(model.virtual_gravity_torques(&x.theta, self.phi), Status::OK)
    }
}
