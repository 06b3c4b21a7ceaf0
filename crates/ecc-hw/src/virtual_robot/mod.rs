//! The virtual robot: the paper's compass-gait machine, run in real time, answering as three
//! MIT-mode motors (hip, ankle A, ankle B) behind an SLCAN adapter on a real pseudo-terminal —
//! so the 1 ms controller runs unchanged against it, without hardware.
//!
//! ```no_run
//! use ecc_hw::virtual_robot::{VirtualRobot, VirtualRobotConfig};
//!
//! let cfg = VirtualRobotConfig { mismatch: 0.1, ..Default::default() };
//! let robot = VirtualRobot::spawn(cfg)?;
//! println!("SLCAN adapter at {}", robot.path().display());
//! // ... a controller opens robot.path() as a serial port, sends O, enables the motors ...
//! std::thread::sleep(std::time::Duration::from_secs(10));
//! let truth = robot.stop();
//! println!("{truth}");
//! # Ok::<(), ecc_hw::virtual_robot::VirtualRobotError>(())
//! ```
//!
//! # Layers
//!
//! | file | what |
//! |---|---|
//! | [`plant`] | the compass biped with light feet on ecc-sim's [`ecc_sim::Hybrid`], driven by held motor torques; the model is documented there |
//! | [`motor`] | one MIT-mode driver: motor mode, set zero, the MIT law, encoder and sense |
//! | [`device`] | the SLCAN adapter and its bus of three motors: host bytes in, timed lines out |
//! | [`dxl_device`] | with `bus = "dynamixel"`: three X-series servos on a DYNAMIXEL Protocol 2.0 bus instead |
//! | [`clock`] | the plant on the wall clock |
//! | [`outbox`] | the bounded queue of answers waiting for their due time |
//! | [`config`] | [`VirtualRobotConfig`], from TOML, validated; model mismatch |
//! | [`error`] | [`ConfigError`], the one error every section's check returns (a leaf: no module imports its container) |
//! | [`faults`] | seeded fault injection (`[faults]`): dropped, corrupt, late replies, motor errors, stuck or jumping encoders, silent motors, a bus disconnect |
//! | [`truth`] | [`Truth`], the ground-truth snapshot |
//! | [`tap`] | the truth tap: [`FootSample`]s of the feet every 10 ms of plant time for the controller's log, through a bounded channel |
//! | `runtime` | [`VirtualRobot::spawn`], the threads and the pty |
//!
//! # Behaviour a controller sees
//!
//! - The robot is **held** in its initial pose (by default the experiment's, `theta =
//!   [-0.14, 0.14]`, leg A standing) until all three motors are in motor mode and the first
//!   command frame arrives; then it is let go with the initial velocity (`dtheta = [0.68, 0.62]`
//!   by default), as a person launching it. While held, replies report that pose at rest.
//! - Each command frame to a motor is answered after the reply latency with that motor's
//!   position (quantised to the encoder's counts, relative to its set zero), velocity (with
//!   optional Gaussian noise) and applied torque.
//! - Torques are held over plant substeps of `h` (0.5 ms by default); a command takes effect at
//!   the next substep boundary.
//! - After a fall the plant freezes at the fall; the motors still answer.
//! - Closing and reopening the port does not disturb the robot.
//!
//! # Real time, and the clock rule
//!
//! The robot stands in for hardware, and hardware is never late: its threads (plant, device,
//! writer) ask for SCHED_FIFO at `fifo_priority` (default 90, above the controller loop's 80;
//! `0` keeps them on SCHED_OTHER). In `ecc-controller` a loop priority at or above the robot's
//! raises the robot's to one more; a refusal is a warning ([`VirtualRobotHandle::realtime`]), and
//! the robot then runs on SCHED_OTHER, where a busy machine can starve it like any program.
//!
//! **What the plant does when it is itself late.** The plant's time is the wall clock since the
//! release; it is never integrated ahead of it, and nothing it reports is older than one substep.
//! Every access — a command arriving, a reply being built, the plant thread's 1 ms tick — first
//! brings it up to the wall clock ([`clock::RealTimePlant::catch_up`]) in whole substeps with
//! the torques that were held meanwhile, exactly what a real machine does between two commands.
//! So a starved plant thread changes nothing the controller can see: the next access integrates
//! the missed interval, and its reply reports the state *now*. A backlog beyond
//! [`clock::MAX_BACKLOG`] (50 ms: the process was stopped, a debugger, a starved robot without
//! real time) is not run in one burst: the excess is skipped — the plant's clock slips behind the
//! wall clock and the robot stands still in time for that long — and each slip is counted in
//! [`Truth`] ("clock slips"), so a test can tell that the stand-in itself was late. Replies are
//! written when due (the reply latency after the command that asked for them); a writer thread
//! that wakes late writes every overdue reply at once, in due order.

pub mod clock;
pub mod config;
pub mod device;
pub mod dxl_device;
pub mod error;
pub mod faults;
pub mod motor;
pub mod outbox;
pub mod plant;
mod runtime;
pub mod tap;
pub mod truth;

pub use config::{ConfigError, VirtualBus, VirtualRobotConfig};
pub use device::{Device, DeviceCounters};
pub use error::VirtualRobotError;
pub use faults::{Action, FaultInjector, FaultStats, FaultsConfig, Wire};
pub use outbox::OutboxStats;
pub use plant::{HeldTorques, JointLaw, Plant, PlantStats};
pub use runtime::{VirtualRobot, VirtualRobotHandle};
pub use tap::{FootSample, TAP_CAPACITY, TRUTH_EVERY};
pub use truth::{IoCounters, Truth};
