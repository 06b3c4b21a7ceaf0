//! Ground truth: a snapshot of everything the virtual robot knows and a controller does not.

use core::fmt;

use ecc_sim::Outcome;

use crate::robot::{Leg, JOINTS, JOINT_NAMES};

use super::clock::RealTimePlant;
use super::device::{Device, DeviceCounters};
use super::faults::FaultStats;
use super::plant::PlantStats;

/// Counters of the pty I/O threads.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct IoCounters {
    /// Bytes read from the host.
    pub read_bytes: u64,
    /// Bytes written to the host.
    pub written_bytes: u64,
    /// Bytes of lines dropped because the host was not reading (the pty buffer was full).
    pub dropped_bytes: u64,
    /// Times the unread output was flushed because the pty buffer filled.
    pub overflows: u64,
    /// Other OS errors on the pty.
    pub errors: u64,
    /// The bound of the queue of answers waiting for their due time (`output_queue`).
    pub queue_capacity: u64,
    /// The most answers that ever waited at once (at most `queue_capacity`).
    pub queue_peak: u64,
    /// Answers dropped, oldest first, because the queue was full (a host sending faster than
    /// the robot answers).
    pub queue_dropped: u64,
    /// The last time the host's bytes stopped arriving for more than 20 ms: when the gap ended
    /// (s since spawn) and how long it was (s). A host whose 1 ms loop ran on time meanwhile
    /// wrote them; they were held up on the robot's side (the pty's kernel path, or the robot's
    /// device thread not running), where real hardware has no such hop.
    pub last_long_input_gap: Option<(f64, f64)>,
}

/// A snapshot of the robot. Angles in rad, rates in rad/s, torques in N·m (joint coordinates of
/// [`crate::robot`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Truth {
    /// Seconds since the robot was spawned.
    pub wall_time: f64,
    /// Whether the person has let go (see [`super::plant`]).
    pub released: bool,
    /// Plant time since the release, s.
    pub t: f64,
    /// The leg that stands.
    pub stance: Leg,
    /// `[theta1 (stance), theta2 (swing)]`.
    pub theta: [f64; 2],
    /// `[dtheta1, dtheta2]` (zero while held).
    pub dtheta: [f64; 2],
    /// `[theta_A, theta_B]`, the physical legs.
    pub legs: [f64; 2],
    /// `[psi_A, psi_B]`, the feet from the horizontal.
    pub feet: [f64; 2],
    /// Joint positions ([`crate::robot::joints_from_angles`]).
    pub joints: [f64; JOINTS],
    /// Joint velocities.
    pub joint_velocities: [f64; JOINTS],
    /// The torque each motor applies now.
    pub torques: [f64; JOINTS],
    /// Mechanical energy of the legs, J (Eq. 9).
    pub energy: f64,
    /// Heel strikes.
    pub steps: u32,
    /// Hip travel along +x since the start, m.
    pub distance: f64,
    /// `None` while walking; the fall (or integration error) once it ended.
    pub outcome: Option<Outcome>,
    /// ZMP from the stance ankle, m.
    pub zmp: Option<f64>,
    /// The plant's counters: landings, ZMP excursions.
    pub plant: PlantStats,
    /// The device's counters: commands, replies, bad frames.
    pub device: DeviceCounters,
    /// Which motors are in motor mode.
    pub enabled: [bool; JOINTS],
    /// Whether the CAN channel is open (always true on a DYNAMIXEL bus).
    pub channel_open: bool,
    /// Whether the robot speaks DYNAMIXEL Protocol 2.0 (else MIT motors over SLCAN): which
    /// protocol's words [`Self::device`]'s counters are reported in.
    pub dynamixel: bool,
    /// The I/O threads' counters.
    pub io: IoCounters,
    /// How many times the plant's clock slipped behind a stalled process.
    pub time_slips: u32,
    /// The last slip: the robot's wall time when it was noticed, and how long its threads had
    /// not run (s). A stand-in that stalls is silent for that long, which hardware never is.
    pub last_slip: Option<(f64, f64)>,
    /// The faults injected, and the audit of the commands decoded (largest `|t_ff|`).
    pub faults: FaultStats,
}

impl Truth {
    /// Reads the plant and the device.
    pub fn capture(wall_time: f64, rt: &RealTimePlant, device: &Device, io: IoCounters) -> Self {
        let p = rt.plant();
        let x = p.state();
        let (legs, _) = p.leg_angles();
        let (feet, _) = p.foot_angles();
        Self {
            wall_time,
            released: p.is_released(),
            t: p.t(),
            stance: p.stance(),
            theta: [x.theta[0], x.theta[1]],
            dtheta: [x.dtheta[0], x.dtheta[1]],
            legs,
            feet,
            joints: p.joints(),
            joint_velocities: p.joint_velocities(),
            torques: p.law_torques(),
            energy: p.energy(),
            steps: p.steps(),
            distance: p.distance(),
            outcome: p.outcome(),
            zmp: p.zmp(),
            plant: *p.stats(),
            device: *device.counters(),
            enabled: device.enabled(),
            channel_open: device.is_open(),
            dynamixel: false,
            io,
            time_slips: rt.slips().0,
            last_slip: rt.last_slip(),
            faults: *device.fault_stats(),
        }
    }

    /// Whether the robot fell (an integration error is not a fall).
    pub fn fallen(&self) -> bool {
        matches!(self.outcome, Some(Outcome::Fell { .. }))
    }
}

impl fmt::Display for Truth {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let status = match (self.released, self.outcome) {
            (false, _) => "held (waiting for motors and a first command)".to_string(),
            (true, None) => "walking".to_string(),
            (true, Some(o)) => o.to_string(),
        };
        writeln!(f, "status: {status}")?;
        writeln!(
            f,
            "time: wall {:.3} s, plant {:.3} s; steps {}, distance {:.3} m, stance leg {}",
            self.wall_time,
            self.t,
            self.steps,
            self.distance,
            self.stance.name()
        )?;
        writeln!(
            f,
            "theta [{:+.4}, {:+.4}] rad, dtheta [{:+.4}, {:+.4}] rad/s, energy {:.4} J",
            self.theta[0], self.theta[1], self.dtheta[0], self.dtheta[1], self.energy
        )?;
        for (i, name) in JOINT_NAMES.iter().enumerate() {
            writeln!(
                f,
                "  {:<8} q {:+.4} rad  dq {:+.4} rad/s  tau {:+.4} N m  {}",
                name,
                self.joints[i],
                self.joint_velocities[i],
                self.torques[i],
                if self.enabled[i] { "enabled" } else { "disabled" }
            )?;
        }
        let p = &self.plant;
        writeln!(
            f,
            "feet: {} landings, {} bad, max |psi - phi| at landing {:.4} rad; ZMP outside the sole in {} \
             substeps ({} excursions)",
            p.landings, p.bad_landings, p.max_landing_error, p.zmp_violations, p.zmp_excursions
        )?;
        writeln!(
            f,
            "stance foot: ZMP at least {} inside the sole after the first step; left flat {} times, \
             rolled {:.3} s (at most {:.4} rad), {} slaps",
            if p.zmp_margin.is_finite() {
                format!("{:.1} mm", p.zmp_margin * 1e3)
            } else if p.zmp_margin > 0.0 {
                "— (no step yet) —".to_string()
            } else {
                "— (R_n <= 0 once) —".to_string()
            },
            p.departures,
            p.roll_time,
            p.max_roll_angle,
            p.slaps
        )?;
        let d = &self.device;
        if self.dynamixel {
            writeln!(
                f,
                "dynamixel: {} packets, {} goal-current writes ({} ignored), {} setup, {} status packets, \
                 {} bad packets (CRC or framing), {} error replies, {} unknown ids, {} Bus Watchdog stops",
                d.lines,
                d.commands,
                d.ignored_commands,
                d.special,
                d.replies,
                d.bad_lines,
                d.bad_frames,
                d.unknown_id,
                d.timeouts
            )?;
        } else {
            writeln!(
                f,
                "can: channel {}, {} commands ({} ignored), {} special, {} replies, {} bad lines, {} bad frames, \
                 {} unknown ids, {} refused while closed, {} timeouts",
                if self.channel_open { "open" } else { "closed" },
                d.commands,
                d.ignored_commands,
                d.special,
                d.replies,
                d.bad_lines,
                d.bad_frames,
                d.unknown_id,
                d.closed_frames,
                d.timeouts
            )?;
        }
        let x = &self.faults;
        if x.wire_total() > 0
            || x.disconnected_at.is_some()
            || x.errors.iter().chain(&x.stuck).chain(&x.jumped).any(|&n| n > 0)
        {
            writeln!(
                f,
                "faults injected: dropped {:?}, corrupted {:?}, late {:?}, silenced {:?}, errors {:?}, stuck {:?}, \
                 jumped {:?}, disconnected at {:?}",
                x.dropped, x.corrupted, x.delayed, x.silenced, x.errors, x.stuck, x.jumped, x.disconnected_at
            )?;
        }
        writeln!(
            f,
            "commands: {} decoded, max |{}| {:.3} N m",
            x.commands,
            if self.dynamixel { "torque" } else { "t_ff" },
            x.max_abs_t_ff
        )?;
        write!(
            f,
            "io: {} bytes in, {} out, {} dropped ({} overflows), {} errors; queue peak {} of {}, {} answers dropped; {} clock slips",
            self.io.read_bytes,
            self.io.written_bytes,
            self.io.dropped_bytes,
            self.io.overflows,
            self.io.errors,
            self.io.queue_peak,
            self.io.queue_capacity,
            self.io.queue_dropped,
            self.time_slips
        )?;
        if let Some((at, gap)) = self.io.last_long_input_gap {
            write!(
                f,
                "; the host's bytes last stopped for {:.0} ms, until {at:.3} s",
                gap * 1e3
            )?;
        }
        if let Some((at, stalled)) = self.last_slip {
            write!(
                f,
                " (the last at {at:.3} s: the robot's threads had not run for {:.0} ms)",
                stalled * 1e3
            )?;
        }
        Ok(())
    }
}
