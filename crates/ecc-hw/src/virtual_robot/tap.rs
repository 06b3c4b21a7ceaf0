//! The truth tap: the plant's feet, sampled on the robot's own thread for the controller's log.
//!
//! The controller cannot see a rolling stance foot (its encoders measure the ankles' relative
//! angles only), so what a log must show of the feet is the robot's ground truth. The plant
//! thread samples a [`FootSample`] every [`TRUTH_EVERY`] of plant time (from the release on; a
//! fallen plant's time stands still, and so does the tap) into a bounded channel of
//! [`TAP_CAPACITY`] with `try_send`: the robot never blocks on its reader and never allocates
//! per sample (`sync_channel` preallocates its buffer); a full channel drops the sample and
//! counts it ([`FootSample::dropped`], [`super::VirtualRobotHandle::truth_tap_stats`]).
//! Nothing is sampled until the receiver is taken ([`super::VirtualRobotHandle::take_truth_tap`]),
//! so a robot nobody taps (the standalone `ecc-virtual-robot`) fills no channel.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};

use ecc_core::nalgebra::Vector2;

use super::plant::Plant;
use crate::robot::Leg;

/// Plant time between two samples of the tap, s (100 Hz).
pub const TRUTH_EVERY: f64 = 0.01;
/// Samples the tap's channel holds before the robot drops them (5.12 s at 100 Hz).
pub const TAP_CAPACITY: usize = 512;
/// How far from `phi` a stance foot's angle may be and still count as flat, rad.
const FLAT_TOLERANCE: f64 = 1e-9;

/// The plant's feet and legs at one instant, as the robot knows them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FootSample {
    /// Index of this sample (0, 1, 2, … with gaps where samples were dropped).
    pub seq: u64,
    /// Plant time, s since the release.
    pub t: f64,
    /// `CLOCK_MONOTONIC` of this plant state, ns ([`crate::rt::now_ns`]'s clock): the robot's
    /// wall time of the release plus `t`.
    pub mono_ns: u64,
    /// The leg that stands.
    pub stance: Leg,
    /// Absolute foot angles `[psi_A, psi_B]`, rad (flat on the slope: `phi`).
    pub psi: [f64; 2],
    /// Whether the stance foot lies flat (`psi_stance = phi`).
    pub stance_flat: bool,
    /// The ZMP along the stance sole, m from its ankle (`None` when undefined); while the stance
    /// foot rolls, the edge it rolls about.
    pub zmp: Option<f64>,
    /// Leg angles `[stance, swing]` (compass coordinates), rad.
    pub theta: [f64; 2],
    /// World position of the stance ankle `(x, y_up)`, m (the plant's frame: the first stance
    /// ankle at the origin, downhill toward +x).
    pub stance_foot: [f64; 2],
    /// World position of the hip, m.
    pub hip: [f64; 2],
    /// Heel strikes so far.
    pub steps: u32,
    /// Samples the tap dropped before this one (its channel was full).
    pub dropped: u64,
}

impl FootSample {
    /// The plant's state now; `mono_ns` is the monotonic time of this state.
    pub fn capture(plant: &Plant, mono_ns: u64) -> Self {
        let x = plant.state();
        let stance = plant.stance();
        let (psi, _) = plant.foot_angles();
        let phi = plant.model().params().phi;
        // The ankle: where the flat foot stands, or, while the foot rolls about the edge `c` of
        // its sole (the ZMP then), `P - c d(psi)` from the pivot `P = foot + c d(phi)`, with
        // `d(a) = (cos a, -sin a)` along the sole toward the toe.
        let mut foot = plant.hybrid().stance_foot();
        let rolling = plant.rolling().is_some();
        if let (true, Some(c)) = (rolling, plant.zmp()) {
            let psi_st = psi[leg_index(stance)];
            let d = |a: f64| Vector2::new(a.cos(), -a.sin());
            foot += c * (d(phi) - d(psi_st));
        }
        let hip = plant
            .model()
            .kinematics(&Vector2::new(x.theta[0], x.theta[1]))
            .hip;
        let s = Self {
            seq: 0,
            t: plant.t(),
            mono_ns,
            stance,
            psi,
            stance_flat: true,
            zmp: plant.zmp(),
            theta: [x.theta[0], x.theta[1]],
            stance_foot: [foot[0], foot[1]],
            hip: [foot[0] + hip[0], foot[1] + hip[1]],
            steps: plant.steps(),
            dropped: 0,
        };
        Self {
            stance_flat: !rolling && (s.stance_psi() - phi).abs() <= FLAT_TOLERANCE,
            ..s
        }
    }

    /// The stance foot's absolute angle, rad.
    pub fn stance_psi(&self) -> f64 {
        self.psi[leg_index(self.stance)]
    }

    /// The swing foot's absolute angle, rad.
    pub fn swing_psi(&self) -> f64 {
        self.psi[leg_index(self.stance.other())]
    }
}

fn leg_index(l: Leg) -> usize {
    match l {
        Leg::A => 0,
        Leg::B => 1,
    }
}

/// The robot's end of the tap (in the threads' shared state).
#[derive(Debug)]
pub(crate) struct TapSender {
    tx: SyncSender<FootSample>,
    /// Set when the receiver is taken.
    on: AtomicBool,
    sent: AtomicU64,
    dropped: AtomicU64,
}

impl TapSender {
    /// A tap and its receiver (kept by the handle until taken).
    pub(crate) fn new() -> (Self, Receiver<FootSample>) {
        let (tx, rx) = sync_channel(TAP_CAPACITY);
        let tap = Self {
            tx,
            on: AtomicBool::new(false),
            sent: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
        };
        (tap, rx)
    }

    /// Whether someone listens.
    pub(crate) fn is_on(&self) -> bool {
        self.on.load(Ordering::Relaxed)
    }

    pub(crate) fn turn_on(&self) {
        self.on.store(true, Ordering::Relaxed);
    }

    /// Sends without blocking; counts a full channel as a drop, and stops the tap when the
    /// receiver is gone.
    pub(crate) fn send(&self, mut s: FootSample) {
        let sent = self.sent.load(Ordering::Relaxed);
        let dropped = self.dropped.load(Ordering::Relaxed);
        s.seq = sent + dropped;
        s.dropped = dropped;
        match self.tx.try_send(s) {
            Ok(()) => {
                self.sent.fetch_add(1, Ordering::Relaxed);
            }
            Err(TrySendError::Full(_)) => {
                self.dropped.fetch_add(1, Ordering::Relaxed);
            }
            Err(TrySendError::Disconnected(_)) => self.on.store(false, Ordering::Relaxed),
        }
    }

    /// `(sent, dropped)` so far.
    pub(crate) fn stats(&self) -> (u64, u64) {
        (
            self.sent.load(Ordering::Relaxed),
            self.dropped.load(Ordering::Relaxed),
        )
    }
}

/// When the tap samples next: every [`TRUTH_EVERY`] of plant time, on that grid (a late look
/// skips the missed points instead of bunching samples).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct TapClock {
    next: f64,
}

impl TapClock {
    /// Whether a sample is due at plant time `t`; if so, moves on to the next grid point.
    pub(crate) fn due(&mut self, t: f64) -> bool {
        if t + 1e-12 < self.next {
            return false;
        }
        self.next = ((t / TRUTH_EVERY + 1e-9).floor() + 1.0) * TRUTH_EVERY;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_clock_samples_on_its_grid_and_skips_missed_points() {
        let mut c = TapClock::default();
        assert!(c.due(0.0));
        assert!(!c.due(0.005));
        assert!(c.due(0.0101));
        assert!(!c.due(0.0199));
        assert!(c.due(0.0551));
        assert!(!c.due(0.0599));
        assert!(c.due(0.06));
    }

    #[test]
    fn a_full_tap_drops_and_counts() {
        let (tap, rx) = TapSender::new();
        let cfg = super::super::VirtualRobotConfig::default();
        let plant = Plant::new(&cfg.plant_config()).unwrap();
        let s = FootSample::capture(&plant, 7);
        assert!(s.stance_flat, "{s:?}");
        assert_eq!(s.stance_psi(), plant.model().params().phi);
        for _ in 0..TAP_CAPACITY + 3 {
            tap.send(s);
        }
        assert_eq!(tap.stats(), (TAP_CAPACITY as u64, 3));
        let got: Vec<_> = rx.try_iter().collect();
        assert_eq!(got.len(), TAP_CAPACITY);
        assert_eq!(got[5].seq, 5);
        tap.send(s);
        let last = rx.try_recv().unwrap();
        assert_eq!((last.seq, last.dropped), (TAP_CAPACITY as u64 + 3, 3));
        drop(rx);
        tap.turn_on();
        tap.send(s);
        assert!(!tap.is_on(), "a gone receiver stops the tap");
    }
}
