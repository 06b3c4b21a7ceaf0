//! # ecc-sim — hybrid simulation and gait analysis for ecc
//!
//! A fixed-step RK4 integrator with events located inside the step ([`hybrid`]), the records a
//! run produces ([`record`]), the run driver ([`run`]), Poincaré analysis ([`poincare`]), and the
//! paper's figures as named scenarios ([`scenario`]).
#![warn(missing_docs)]

pub mod analysis;
pub mod event;
pub mod hybrid;
pub mod kneed;
pub mod log;
pub mod output;
pub mod poincare;
pub mod record;
pub use ecc_core::rk4;
pub mod run;
pub mod scenario;
pub mod walker;

pub use hybrid::{Advance, FallConfig, Hybrid, SimConfig};
pub use record::{EventKind, FallReason, Outcome, SimResult, StepEvent, StepSummary, TimeSeries};
pub use run::{simulate, simulate_interruptible, simulate_with_progress, Progress};
pub use walker::{Sim, Walker, WalkerModel};
