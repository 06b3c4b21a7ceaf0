//! The plant on the wall clock.
//!
//! Wall time is seconds since the robot was spawned; plant time is seconds since the release.
//! Every access first brings the plant up to the wall clock ([`RealTimePlant::catch_up`]): whole
//! substeps with the torques held, until the plant time is at or just past (less than one
//! substep) the wall time since the release. So a command takes effect from the next substep
//! boundary, at most `h` after it arrives, and a reply reports the state at most `h` ahead.
//!
//! A stall longer than [`MAX_BACKLOG`] (the process stopped, a debugger) is not run back in one
//! burst: the plant skips the excess — its clock slips behind the wall clock — and the slip is
//! counted.

use super::plant::Plant;

/// The most plant time one catch-up integrates, s.
pub const MAX_BACKLOG: f64 = 0.05;

/// A [`Plant`] with the wall time of its release.
#[derive(Debug, Clone)]
pub struct RealTimePlant {
    plant: Plant,
    /// Wall time of plant time 0, s (moved forward by slips).
    epoch: f64,
    slips: u32,
    slipped: f64,
    /// The last slip: the wall time it was noticed and how long the plant had not been
    /// advanced then (s) — how long the robot's own threads did not run.
    last_slip: Option<(f64, f64)>,
}

impl RealTimePlant {
    /// A held plant.
    pub fn new(plant: Plant) -> Self {
        Self {
            plant,
            epoch: 0.0,
            slips: 0,
            slipped: 0.0,
            last_slip: None,
        }
    }

    /// The plant.
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The plant, mutably (for its laws).
    pub fn plant_mut(&mut self) -> &mut Plant {
        &mut self.plant
    }

    /// Releases the plant at wall time `now` (no-op once released).
    pub fn release(&mut self, now: f64) {
        if !self.plant.is_released() {
            self.epoch = now;
            self.plant.release();
        }
    }

    /// Integrates the plant up to wall time `now` (module docs). Returns the substeps taken.
    pub fn catch_up(&mut self, now: f64) -> u64 {
        if !self.plant.is_released() {
            return 0;
        }
        let backlog = now - self.epoch - self.plant.t();
        if backlog > MAX_BACKLOG && self.plant.outcome().is_none() {
            let skip = backlog - MAX_BACKLOG;
            self.epoch += skip;
            self.slipped += skip;
            self.slips += 1;
            self.last_slip = Some((now, backlog));
        }
        self.plant.advance_to(now - self.epoch)
    }

    /// Wall time of the release (plus the slips), s.
    pub fn epoch(&self) -> f64 {
        self.epoch
    }

    /// How many times the plant's clock slipped, and by how much in all (s).
    pub fn slips(&self) -> (u32, f64) {
        (self.slips, self.slipped)
    }

    /// The last slip: `(wall time it was noticed, how long the plant had waited)`, s.
    pub fn last_slip(&self) -> Option<(f64, f64)> {
        self.last_slip
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::virtual_robot::VirtualRobotConfig;

    fn plant() -> RealTimePlant {
        let cfg = VirtualRobotConfig {
            h: 1e-3,
            ..Default::default()
        };
        RealTimePlant::new(Plant::new(&cfg.plant_config()).unwrap())
    }

    #[test]
    fn follows_the_wall_clock_from_the_release() {
        let mut rt = plant();
        assert_eq!(rt.catch_up(5.0), 0);
        rt.release(5.0);
        assert_eq!(rt.catch_up(5.0), 0);
        assert_eq!(rt.catch_up(5.0101), 11);
        assert!((rt.plant().t() - 0.011).abs() < 1e-12);
        assert_eq!(rt.catch_up(5.0105), 0, "already ahead of the wall clock");
        rt.release(7.0);
        assert_eq!(rt.epoch(), 5.0, "a second release changes nothing");
    }

    #[test]
    fn a_stall_slips_instead_of_bursting() {
        let mut rt = plant();
        rt.release(0.0);
        rt.catch_up(0.04);
        assert_eq!(rt.slips().0, 0);
        let taken = rt.catch_up(3.0);
        assert!(taken <= (MAX_BACKLOG / 1e-3).ceil() as u64 + 1, "{taken}");
        let (n, dt) = rt.slips();
        assert_eq!(n, 1);
        let (at, stalled) = rt.last_slip().unwrap();
        assert_eq!(at, 3.0);
        assert!((stalled - 2.96).abs() < 2e-3, "{stalled}");
        assert!((dt - (2.96 - MAX_BACKLOG)).abs() < 2e-3, "{dt}");
        assert!((rt.plant().t() + rt.epoch() - 3.0).abs() < 2e-3);
    }
}
