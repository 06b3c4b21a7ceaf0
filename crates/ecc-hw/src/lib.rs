//! # ecc-hw — the 1 ms controller loop, motor drivers and a virtual robot
//!
//! - [`app`]: the `ecc-controller` program (configuration, wiring, summary).
//! - [`protocol`]: wire codecs (MIT-mode CAN payloads, SLCAN lines), pure and allocation-free.
//! - [`motor`]: the small actuator traits the loop talks to.
//! - [`transport`]: CAN buses — SLCAN over a serial port, SocketCAN (feature `socketcan`).
//! - [`driver`]: actuator drivers over a transport (MIT-mode motors over CAN).
//! - [`robot`]: the joints of the paper's machine and their sign conventions.
//! - [`rt`]: the loop's clock (absolute deadlines), real-time setup, latency statistics.
//! - [`runner`]: the 1 ms read → update → write loop over any actuators, with the safe stop.
//! - [`hwlog`]: the loop's MCAP log, written by its own thread (the simulator's schemas + timing).
//! - [`walker`]: the machine's controller per 1 ms sample: VIM model following of ECC with ZMP.
//! - [`pty`]: pseudo-terminals, the virtual robot's serial device.
//! - [`virtual_robot`]: the compass-gait plant with light feet, answering as MIT motors behind an
//!   SLCAN adapter.
#![warn(missing_docs)]

pub mod app;
pub mod driver;
pub mod hwlog;
pub mod motor;
pub mod protocol;
pub mod pty;
pub mod robot;
pub mod rt;
pub mod runner;
mod serde_exact;
pub mod transport;
pub mod virtual_robot;
pub mod walker;
