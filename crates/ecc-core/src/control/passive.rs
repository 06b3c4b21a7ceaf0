//! Passive walking: zero torque. On a slope this is McGeer's passive dynamic walking (Fig. 3).

use super::{ControlOutput, Controller, Status};
use crate::model::compass::CompassModel;
use crate::state::CompassState;

/// Zero torque.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Passive;

impl Controller for Passive {
    fn begin_step(&mut self, _: &CompassModel, _: f64, _: &CompassState) {}
    fn input_is_zero(&self) -> bool {
        true
    }
    #[inline]
    fn compute(&self, _: &CompassModel, t: f64, x: &CompassState) -> ControlOutput {
        // Zero either way, but a non-finite state is still reported.
        if let Err(out) = super::check_state(x, t) {
            return out;
        }
        ControlOutput::zero(Status::OK)
    }
}
