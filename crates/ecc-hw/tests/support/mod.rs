//! A minimal simulated machine for the loop tests: an ecc-sim plant whose torques are held
//! between ticks, with a light swing foot of inertia `I_F` on the ankle axis.
#![allow(dead_code)]

pub mod witness;

use ecc_core::control::{ControlOutput, Controller, Status};
use ecc_core::model::compass::CompassModel;
use ecc_core::nalgebra::Vector2;
use ecc_core::params::CompassParams;
use ecc_core::state::CompassState;
use ecc_hw::motor::JointReading;
use ecc_hw::robot::{compass_inputs, joints_from_angles, Leg, JOINTS};
use ecc_sim::{Advance, Hybrid, SimConfig};

#[derive(Debug, Clone, Copy, Default)]
pub struct Held(Vector2<f64>);

impl Controller for Held {
    fn begin_step(&mut self, _: &CompassModel, _: f64, _: &CompassState) {}
    fn compute(&self, _: &CompassModel, _: f64, _: &CompassState) -> ControlOutput {
        ControlOutput {
            u: self.0,
            status: Status::OK,
        }
    }
}

/// The virtual robot's default foot inertia.
pub const I_F: f64 = 5e-4;
/// The MIT protocol's position resolution: 16 bits over ±12.5 rad.
pub const LSB: f64 = 25.0 / 65535.0;

pub struct Machine {
    pub sim: Hybrid<Held>,
    pub stance: Leg,
    pub psi_swing: f64,
    pub dpsi_swing: f64,
    /// The motors' command timeout, s: a motor that has had no command for longer stops
    /// applying torque until the next one (the MIT firmware's CAN timeout, DYNAMIXEL's Bus
    /// Watchdog). Infinite: the last command is held for ever.
    pub command_timeout: f64,
}

impl Machine {
    pub fn new(p: CompassParams, x0: CompassState) -> Self {
        let cfg = SimConfig {
            h: 2.5e-4,
            duration: 1e5,
            record_every: 0,
            ..Default::default()
        };
        let sim = Hybrid::new(CompassModel::new(p).unwrap(), cfg, Held::default(), 0.0, x0).unwrap();
        Self {
            sim,
            stance: Leg::A,
            psi_swing: 0.0,
            dpsi_swing: 0.0,
            command_timeout: f64::INFINITY,
        }
    }

    pub fn readings(&self) -> [JointReading; JOINTS] {
        self.readings_with_lsb(LSB)
    }

    /// The readings of encoders with a resolution of `lsb` rad.
    pub fn readings_with_lsb(&self, lsb: f64) -> [JointReading; JOINTS] {
        let x = self.sim.point().state();
        let (ta, tb, pa, pb) = match self.stance {
            Leg::A => (x.theta[0], x.theta[1], 0.0, self.psi_swing),
            Leg::B => (x.theta[1], x.theta[0], self.psi_swing, 0.0),
        };
        let q = joints_from_angles(ta, tb, pa, pb);
        let mut r = [JointReading::default(); JOINTS];
        for i in 0..JOINTS {
            r[i].position = (q[i] / lsb).round() * lsb;
        }
        r
    }

    /// Holds the torques of a write for `dt` (up to the command timeout, zero after it); false
    /// once the plant has fallen. A heel strike inside the hold swaps the legs under the held
    /// motor torques: the old stance ankle's torque then turns the new swing foot.
    pub fn run(&mut self, tau: &[f64; JOINTS], dt: f64) -> bool {
        let t_write = self.sim.t();
        let t_end = t_write + dt;
        let mut applied = None;
        while self.sim.t() < t_end - 1e-12 {
            let held = self.sim.t() - t_write < self.command_timeout - 1e-12;
            let now = if held { *tau } else { [0.0; JOINTS] };
            let (u, foot) = compass_inputs(&now, self.stance);
            if applied != Some((held, self.stance)) {
                self.sim.update_controller(|c| c.0 = u);
                applied = Some((held, self.stance));
            }
            let t0 = self.sim.t();
            match self.sim.advance() {
                Advance::Grid => {}
                Advance::Event(e) if e.kind == ecc_sim::EventKind::HeelStrike => {
                    self.stance = self.stance.other();
                    self.psi_swing = 0.0;
                    self.dpsi_swing = 0.0;
                    continue;
                }
                Advance::Event(_) => {}
                Advance::Ended(_) => return false,
            }
            let h = self.sim.t() - t0;
            self.dpsi_swing += foot / I_F * h;
            self.psi_swing += self.dpsi_swing * h;
        }
        true
    }
}

/// Masses +p, lengths -p (a and b scaled alike so l = a + b holds).
pub fn mismatched(p: f64) -> CompassParams {
    let mut q = CompassParams::table1();
    q.m_h *= 1.0 + p;
    q.m *= 1.0 + p;
    q.a *= 1.0 - p;
    q.b *= 1.0 - p;
    q.l = q.a + q.b;
    q
}

/// Runs `script` with `python3 -c`, the log at `path` as its argument (the official `mcap`
/// reader checks it), and returns what it printed; a failing script fails the test with its
/// stderr.
pub fn python_on_log(script: &str, path: &std::path::Path) -> Vec<u8> {
    let out = std::process::Command::new("python3")
        .arg("-c")
        .arg(script)
        .arg(path)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    out.stdout
}

/// Holds the real-time slot of this test binary: its real-time walks run one at a time. Each
/// brings up a 1 kHz loop (SCHED_FIFO 80) and, most of them, a virtual robot whose threads run
/// before any loop (SCHED_FIFO 90). Two such walks side by side on a 2-core host delay each
/// other's deadlines, and when the hypervisor takes a core away (steal of 9 % was measured
/// here during the fault soaks) all of their threads crowd onto the other one: the Dynamixel
/// soak then lost its swing foot, where it walks its minute alone. A test that loads the host
/// on purpose (CPU hogs) does so inside its slot.
pub fn realtime_slot() -> std::sync::MutexGuard<'static, ()> {
    static SLOT: std::sync::Mutex<()> = std::sync::Mutex::new(());
    // A test that failed while holding it says nothing about the next one.
    SLOT.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}
