//! The compass biped's continuous state.

use crate::error::StateError;
use nalgebra::{Vector2, Vector4};

/// Continuous state of the compass biped: angles `theta = [theta1, theta2]` (rad) and rates
/// `dtheta` (rad/s). Which physical leg is the stance leg, and where its foot is, are bookkeeping
/// kept by the caller (the simulator), outside this minimal dynamic state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CompassState {
    /// `[theta1 (stance), theta2 (swing)]`, rad, from the true vertical, positive toward +x.
    pub theta: Vector2<f64>,
    /// `[dtheta1, dtheta2]`, rad/s.
    pub dtheta: Vector2<f64>,
}

impl CompassState {
    /// From plain arrays.
    pub fn new(theta: [f64; 2], dtheta: [f64; 2]) -> Self {
        Self {
            theta: Vector2::new(theta[0], theta[1]),
            dtheta: Vector2::new(dtheta[0], dtheta[1]),
        }
    }

    /// `[theta1, theta2, dtheta1, dtheta2]`.
    pub fn to_vector(&self) -> Vector4<f64> {
        Vector4::new(self.theta[0], self.theta[1], self.dtheta[0], self.dtheta[1])
    }

    /// Inverse of [`to_vector`](Self::to_vector).
    pub fn from_vector(v: &Vector4<f64>) -> Self {
        Self {
            theta: Vector2::new(v[0], v[1]),
            dtheta: Vector2::new(v[2], v[3]),
        }
    }

    /// Half inter-leg angle `alpha = (theta1 - theta2)/2` (Eq. 6, from angles — docs/errata.md).
    pub fn alpha(&self) -> f64 {
        0.5 * (self.theta[0] - self.theta[1])
    }

    /// `Ok` when every entry is finite.
    ///
    /// # Errors
    /// The first non-finite entry.
    pub fn check_finite(&self) -> Result<(), StateError> {
        const NAMES: [&str; 4] = ["theta1", "theta2", "dtheta1", "dtheta2"];
        StateError::check(&NAMES, self.to_vector().as_slice())
    }

    /// Whether every entry is finite.
    pub fn is_finite(&self) -> bool {
        self.check_finite().is_ok()
    }
}
