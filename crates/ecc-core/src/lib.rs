//! # ecc-core — biped dynamics and Energy Constraint Control, `no_std` and allocation-free
//!
//! The models and controllers of Asano, Yamakita, Kamamichi & Luo, *Biped Gait Generation and
//! Control Based on Mechanical Energy Constraint* (2007), as plain functions over small fixed-size
//! [`nalgebra`] types. Nothing here allocates, panics on bad numbers, or depends on `std`: the same
//! code runs in the simulator (`ecc-sim`), in Python (`ecc-py`) and in the 1 ms hardware loop
//! (`ecc-hw`), and builds for `thumbv7em-none-eabihf`.
//!
//! Conventions (see `docs/conventions.md`): `theta = [theta1 (stance), theta2 (swing)]`, each the direction
//! foot → hip of its leg measured from the true vertical, positive toward +x (the walking
//! direction). The stance foot is the origin. Inputs are `tau = S u` with `u1` the ankle torque and
//! `u2` the hip torque (Eq. 3).
//!
//! ```
//! use ecc_core::prelude::*;
//!
//! // The paper's experimental machine (Table 1) on level ground.
//! let model = CompassModel::new(CompassParams::table1()).unwrap();
//! let x = CompassState::new([-0.14, 0.14], [0.68, 0.62]);
//!
//! // Energy Constraint Control with a constant torque ratio (Eq. 28).
//! let mut ctrl = EccRatio::new(0.34, 10.0).unwrap();
//! ctrl.begin_step(&model, 0.0, &x);
//! let out = ctrl.compute(&model, 0.0, &x);
//! // The power input equals lambda (Eq. 13).
//! assert!((model.power(&x, &out.u) - 0.34).abs() < 1e-12);
//! ```
#![no_std]
#![warn(missing_docs)]
#![deny(unsafe_code)]
#![allow(non_snake_case)] // `M`, `C`, `S`, `R_n`: the paper's names.

#[cfg(feature = "std")]
extern crate std;

pub mod contact;
pub mod control;
pub mod error;
pub mod gains;
pub mod impact;
pub mod kneed;
pub mod math;
pub mod model;
pub mod params;
pub mod rk4;
pub mod state;

pub use nalgebra;

/// The types most programs need.
pub mod prelude {
    pub use crate::contact::{Contact, GroundReaction};
    pub use crate::control::{
        AnkleRule, AnyController, ControlOutput, Controller, EccRatio, EccZmp, EccZmpMode, EnergyFeedback,
        EnergyTracking, FollowOutput, Limits, ModelFollowing, Passive, Pid, PidGains, Status, VelocityFilter,
        VirtualGravity,
    };
    pub use crate::error::{ParamError, ParamErrorKind, StateError};
    pub use crate::gains::{Bounds, GainError, GainSpec, GainTable};
    pub use crate::impact::{heel_strike, heel_strike_impulse, HeelStrike};
    pub use crate::model::compass::CompassModel;
    pub use crate::params::CompassParams;
    pub use crate::state::CompassState;
    pub use nalgebra::{Matrix2, Vector2};
}
