//! MCAP logs of runs — simulated or on the hardware — that open and animate in Foxglove.
//!
//! One wire format ([`schema`]) for the simulator and the 1 ms hardware loop; one incremental
//! writer ([`McapLogger`]) that takes plain values ([`SampleRecord`]); and
//! [`write_result`], which writes a whole [`crate::SimResult`] to a file by the rule of
//! [`crate::output`] (atomically, or through to a device or FIFO, never over a directory).
//!
//! | topic | schema | when |
//! |---|---|---|
//! | `/joint_state` | `ecc.JointState`: `t`, `theta[2]`, `dtheta[2]`, `step`, `mode` | every sample |
//! | `/torque` | `ecc.Torque`: `t`, `u[2]`, `status` (bits), `status_text` | every sample |
//! | `/energy` | `ecc.Energy`: `t`, `E`, `E_phi` | every sample |
//! | `/contact` | `ecc.Contact`: `t`, `zmp` (`null` when undefined), `r_n`, `r_t`, `stance_foot[2]` | every sample |
//! | `/events` | `ecc.StepEvent`: `t`, `kind`, `surface`, `step`, `pre`, `post`, `energy_change`, `impulse[2]` | each event |
//! | `/steps` | `ecc.StepSummary`: every [`crate::StepSummary`] field, stamped at the step's end | each step |
//! | `/outcome` | `ecc.Outcome`: `t`, `kind`, `walking`, `steps`, `reason`, `description` | once, at the end |
//! | `/walker` | `foxglove.SceneUpdate`: entity `walker` (legs, hip and leg masses, ZMP; with [`SampleRecord::feet`] also each foot from heel to toe rotated by its angle and the stance sole's extent on the ground), entity `ground` (tilted by `phi`); a second figure (e.g. `robot_truth`, muted) through [`McapLogger::log_figure`] | every `scene_every`-th sample |
//! | `/tf` | `foxglove.FrameTransform`: `world → stance_foot → hip` | with `/walker` |
//!
//! All channels are JSON (`message_encoding = "json"`, schema encoding `jsonschema`); a
//! non-finite number is written as `null`. Message log and publish times are
//! `start_time_ns + round(t * 1e9)` ([`LogOptions`]). Metadata records `ecc.run`, `ecc.params`
//! and `ecc.model` describe the run ([`LogMeta`]).
//!
//! In Foxglove: open the file, add a 3D panel (display frame `world`, or `hip` to follow the
//! walker; the walker's plane is `x`–`z`, so look along `+y`) and Plot panels on e.g.
//! `/energy.E` or `/contact.zmp`.
//!
//! ```no_run
//! use ecc_core::{control::EccZmp, model::compass::CompassModel, params::CompassParams,
//!                state::CompassState};
//! use ecc_sim::{log::{write_result, LogMeta}, simulate, SimConfig};
//!
//! let model = CompassModel::new(CompassParams::table1())?;
//! let x0 = CompassState::new([-0.14, 0.14], [0.68, 0.62]);
//! let cfg = SimConfig { duration: 3.0, ..Default::default() };
//! let result = simulate(&model, &cfg, EccZmp::fig5(), &x0)?;
//! let meta = LogMeta::new("fig5", "ECC + ZMP (lambda = 0.07)").with_param("duration", 3.0);
//! write_result("fig5.mcap".as_ref(), &meta, &model, &result)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod error;
mod figure;
mod file;
#[cfg(feature = "live")]
pub mod live;
mod logger;
mod observer;
pub(crate) mod order;
pub mod schema;

pub use error::LogError;
pub use figure::{foot_direction, FigureStyle, HIP_FRAME, STANCE_FOOT_FRAME, WORLD_FRAME};
pub use file::{write_log, write_result, write_result_with};
pub use logger::{ChannelSpec, Feet, LogMeta, LogOptions, McapLogger, SampleRecord, Tee};
pub use observer::LogObserver;
pub use schema::Topic;
