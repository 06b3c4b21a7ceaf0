//! The kneed biped's walking cycle (§6, Fig. 11) as an explicit hybrid automaton, the `fig12`
//! scenario, and the kneed biped as a [`crate::walker::Walker`]: the run driver, the records, the
//! return map and the fixed point are the compass's ([`crate::run`], [`crate::record`],
//! [`crate::poincare`]), re-exported here.
//!
//! The files mirror the compass's: [`hybrid`] (the automaton, as [`crate::hybrid`]), [`record`]
//! (its samples and step detail, as [`crate::record`]), [`scenario`] (`fig12`, as
//! [`crate::scenario`]), [`poincare`] (its section, as [`crate::poincare`]), [`output`] (reports
//! and CSV) and [`log`] (MCAP with the kneed stick figure).
//!
//! # The automaton
//!
//! Fig. 11's nine phases are four continuous modes (2, 4, 6, 8) joined by four transitions
//! (3, 5, 7, 9); "1. Start" is [`KneedHybrid::new`]:
//!
//! | mode | DoF | model | leaves by | guard (fires rising through 0) | to |
//! |---|---|---|---|---|---|
//! | 2. 3-link phase I | 3 | [`KneedModel`] | 3. active knee lock-on | `dtheta2 - dtheta3` (the knee turns from flexing to extending) | 4 |
//! | 4. virtual compass | 2 | [`VirtualCompass`] at the lock angle | 5. active lock-off | `X_g` (CoM passes the stance foot) | 6 |
//! | 6. 3-link phase II | 3 | [`KneedModel`] | 7. passive knee strike | `theta2 - theta3` (the knee reaches full extension) | 8 |
//! | 8. compass phase | 2 | straight [`VirtualCompass`] | 9. heel strike | `theta1 + theta2 - 2 phi`, legs crossed | 2 |
//!
//! Reset maps: 3 is the knee-strike map of Eq. 41 applied where `J_I dtheta = 0` (no loss to
//! round-off, Eq. 43); 5 is the identity (the constraint is released; the knee moves on with zero
//! relative velocity); 7 is Eq. 41 with the loss of Eq. 43; 9 is the 2-link heel strike with the
//! legs' inertia, the relabelling, and the release of the new swing knee (straight, no relative
//! velocity: lossless). Every transition is a [`KneedEvent`] with its energy change.
//!
//! The heel-strike surface is watched in every mode: in the compass phase as for the compass walker
//! (the rising crossing of `theta1 + theta2 - 2 phi` once the legs have crossed), in the others as the
//! swing foot's depth below the surface, counted only when the foot is ahead of the stance foot —
//! touching the ground behind or under the stance foot is the mid-stance scuff, not an impact.
//!
//! Out-of-sequence behaviour ends the run with [`KneedOutcome::OutOfSequence`], never a hang:
//! - the knee does not flex when released after a heel strike (it would hyper-extend into the stop);
//! - the knee reaches full extension in phase I (impossible before the lock condition, kept as a
//!   guard for safety);
//! - the swing foot reaches the ground ahead of the stance foot with the knee free or bent (a heel
//!   strike outside the compass phase);
//! - a step lasts longer than [`KneedHybrid::max_step_time`] (e.g. the knee never reaches a lock
//!   condition, or the CoM never passes the stance foot).
//!
//! Sampled rule: if the knee locks when the CoM has already passed the stance foot (`X_g >= 0`), the
//! lock-off fires at once (a virtual compass phase of zero length), as controller switches do.
//! Falls (hip too low, `dtheta1 <= 0`, `R_n <= 0`, optional slip, no lift-off at impact) are those
//! of the compass simulator ([`crate::hybrid`]).
//!
//! # Integration
//!
//! Fixed-step RK4 ([`ecc_core::rk4`], default `h = 1 ms`) on `[theta, dtheta, W, W_abs]` with `W =
//! ∫ dthetaᵀ S u dt` and `W_abs = ∫ |u1 dtheta1| + |u2 (dtheta1 - dtheta2)| dt`: 8 entries in the
//! 3-link modes, 6 in the locked modes (the locked phases integrate the 2-DoF model, not a stiff
//! 3-link one). Events are located inside the step by [`crate::event::isolate`] on the half-open
//! interval `(t0, t1]` to the configured tolerance (default `1e-13 s`), so a state that starts on a
//! surface (a post-impact state) never fires at its own start.
//!
//! ```
//! use ecc_sim::kneed::{fig12, fixed_point, poincare_config, section_of, Transition};
//!
//! let sc = fig12(); // Table 2, ECC lambda = 5.0 J/s, mu = 4.0
//! let r = sc.simulate()?;
//! assert!(r.outcome.is_walking());
//! assert_eq!(r.events[0].transition, Transition::LockOn);
//! let guess = section_of(&r.steps.last().unwrap().post_impact);
//! let fp = fixed_point(&sc.model, &sc.controller, &poincare_config(&sc), &guess)?;
//! assert!(fp.is_stable()); // every multiplier inside the unit circle
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod hybrid;
pub mod log;
pub mod output;
pub mod poincare;
pub mod record;
pub mod scenario;

pub use hybrid::{
    KneedAdvance, KneedEvent, KneedHybrid, KneedOutcome, KneedPoint, Phase, SequenceViolation, Transition,
    DEFAULT_MAX_STEP_TIME, X6, X8,
};
pub use log::{log_meta, write_mcap, KneedLog, WALKER_TOPIC};
pub use output::{
    controller_text, write_csv, write_csv_row, write_fixed_point_report, write_fixed_point_report_with,
    write_run_end, write_run_header, write_run_report, write_run_step, CSV_HEADER,
};
pub use poincare::{poincare_config, section_of, state_from_section, KneedMapError};
pub use record::{
    KneeCycle, KneedRecorder, KneedRunEnd, KneedSample, KneedSimResult, KneedStepSummary, KneedTimeSeries,
};
pub use scenario::{fig12, KneedScenario, FIG12_X0, NAMED};

// The walker-generic run driver and Poincaré analysis, for the kneed biped as for the compass.
pub use crate::poincare::{
    continued_fixed_point, continued_fixed_point_interruptible, fixed_point, fixed_point_interruptible,
    jacobian, jacobian_interruptible, return_map, return_map_interruptible, warmup, warmup_interruptible,
};
pub use crate::run::{run_observed, simulate, simulate_interruptible, simulate_with_progress};
