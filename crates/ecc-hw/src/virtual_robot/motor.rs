//! One emulated MIT-mode driver (Ben Katz's Mini Cheetah firmware, CubeMars AK in MIT mode).
//!
//! What it does with a payload addressed to its CAN id, as the firmware's `onMsgReceived`:
//! - the special frames: *enter motor mode* enables it with a zero command, *exit motor mode*
//!   disables it (limp: zero torque), *set zero* makes the present encoder reading the zero,
//!   in either mode;
//! - a command is taken only while enabled, and then runs the full MIT law
//!   `tau = Kp (p_des - p) + Kd (v_des - v) + t_ff` (torque mode is `Kp = Kd = 0`), saturated at
//!   the torque limit;
//! - every 8-byte payload, command or special, is answered with a reply (the device builds it);
//! - with `motors.timeout_ms` set (the firmware's `CAN_TIMEOUT`), a motor that has received no
//!   frame for that long drops its command (`Kp = Kd = t_ff = 0`) and stays in motor mode; the
//!   next command is taken as usual.
//!
//! Motor frame and joint frame: the encoder reads `raw = direction * q + offset` for the joint
//! coordinate `q` of [`crate::robot`], quantised to whole counts, and reports `raw - zero`; a motor
//! torque `tau_m` is the joint torque `direction * tau_m`. A host driver configured with the same
//! direction and zero recovers `q` and commands joint torques, which is what the conventions in
//! `robot.rs` assume. The law itself runs on the true (unquantised) state: a real driver closes it
//! at ~20 kHz on a filtered estimate, and the reported values are where quantisation and noise
//! belong.

use core::f64::consts::TAU;

use crate::protocol::mit::{MitCommand, SpecialCommand};

use super::plant::JointLaw;

/// One driver's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VirtualMotor {
    id: u16,
    direction: f64,
    offset: f64,
    /// Raw reading taken by the last set-zero, rad.
    zero: f64,
    enabled: bool,
    command: MitCommand,
    /// Wall time of the last frame received (a command taken, or a special frame), s: the
    /// timeout's clock.
    last_command: f64,
    timed_out: bool,
    limit: f64,
    /// Encoder step, rad (0: exact).
    step: f64,
}

impl VirtualMotor {
    /// A disabled motor. `direction` is `1` or `-1` (anything else reads as `1`); `limit > 0`;
    /// `counts_per_rev = 0` reports exact positions.
    pub fn new(id: u16, direction: i8, offset: f64, limit: f64, counts_per_rev: u32) -> Self {
        Self {
            id,
            direction: if direction < 0 { -1.0 } else { 1.0 },
            offset,
            zero: 0.0,
            enabled: false,
            command: MitCommand::default(),
            last_command: 0.0,
            timed_out: false,
            limit,
            step: if counts_per_rev == 0 {
                0.0
            } else {
                TAU / f64::from(counts_per_rev)
            },
        }
    }

    /// CAN id.
    pub fn id(&self) -> u16 {
        self.id
    }

    /// Whether in motor mode.
    pub fn is_enabled(&self) -> bool {
        self.enabled
    }

    /// The command in force (zero while disabled or after a timeout).
    pub fn command(&self) -> &MitCommand {
        &self.command
    }

    /// The raw reading of the last set-zero, rad.
    pub fn zero(&self) -> f64 {
        self.zero
    }

    /// Acts on a special frame received at wall time `now`; `q` is the joint position now. Every
    /// frame the motor receives restarts its timeout, as the firmware's receive handler does.
    pub fn special(&mut self, s: SpecialCommand, q: f64, now: f64) {
        self.last_command = now;
        self.timed_out = false;
        match s {
            SpecialCommand::EnterMotorMode => {
                self.enabled = true;
                self.command = MitCommand::default();
            }
            SpecialCommand::ExitMotorMode => {
                self.enabled = false;
                self.command = MitCommand::default();
            }
            SpecialCommand::SetZero => self.zero = self.raw(q),
        }
    }

    /// Takes a command at wall time `now` (s) if enabled; returns whether it was taken.
    pub fn take(&mut self, c: MitCommand, now: f64) -> bool {
        if self.enabled {
            self.command = c;
            self.last_command = now;
            self.timed_out = false;
        }
        self.enabled
    }

    /// Drops the command if none came for `timeout` s (`0` never); returns true when it does so
    /// (once per silence).
    pub fn check_timeout(&mut self, now: f64, timeout: f64) -> bool {
        if timeout > 0.0 && self.enabled && !self.timed_out && now - self.last_command > timeout {
            self.command = MitCommand::default();
            self.timed_out = true;
            return true;
        }
        false
    }

    /// The law this motor applies, in joint coordinates.
    pub fn law(&self) -> JointLaw {
        if !self.enabled {
            return JointLaw::ZERO;
        }
        let MitCommand {
            p_des,
            v_des,
            kp,
            kd,
            t_ff,
        } = self.command;
        // tau_m = kp (p_des - (d q + offset - zero)) + kd (v_des - d dq) + t_ff and tau = d tau_m,
        // with d^2 = 1.
        JointLaw {
            c: self.direction * (kp * (p_des - self.offset + self.zero) + kd * v_des + t_ff),
            kp,
            kd,
            limit: self.limit,
        }
    }

    /// The encoder's raw reading for joint position `q`, in whole counts.
    fn raw(&self, q: f64) -> f64 {
        let raw = self.direction * q + self.offset;
        if self.step > 0.0 {
            (raw / self.step).round() * self.step
        } else {
            raw
        }
    }

    /// The position this motor reports for joint position `q`, rad.
    pub fn position(&self, q: f64) -> f64 {
        self.raw(q) - self.zero
    }

    /// The velocity it reports for joint velocity `dq` (before noise), rad/s.
    pub fn velocity(&self, dq: f64) -> f64 {
        self.direction * dq
    }

    /// A joint torque in the motor's frame, N·m.
    pub fn motor_torque(&self, tau_joint: f64) -> f64 {
        self.direction * tau_joint
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mit_law_in_joint_coordinates() {
        for d in [1, -1] {
            let mut m = VirtualMotor::new(1, d, 0.3, 5.0, 0);
            m.special(SpecialCommand::SetZero, 0.1, 0.0);
            let c = MitCommand {
                p_des: 0.2,
                v_des: -0.5,
                kp: 4.0,
                kd: 0.3,
                t_ff: 0.25,
            };
            assert!(!m.take(c, 0.0), "disabled motors ignore commands");
            assert_eq!(m.law(), JointLaw::ZERO);
            m.special(SpecialCommand::EnterMotorMode, 0.1, 0.0);
            assert!(m.take(c, 0.0));
            let (q, dq) = (-0.05, 0.7);
            let (p, v) = (m.position(q), m.velocity(dq));
            let tau_m = c.kp * (c.p_des - p) + c.kd * (c.v_des - v) + c.t_ff;
            let tau = m.law().torque(q, dq);
            assert!((tau - m.motor_torque(tau_m)).abs() < 1e-12, "d = {d}");
            // Saturation.
            assert_eq!(m.law().torque(-10.0 * f64::from(d), 0.0).abs(), 5.0);
            m.special(SpecialCommand::ExitMotorMode, q, 0.0);
            assert_eq!(m.law().torque(q, dq), 0.0);
        }
    }

    #[test]
    fn zero_and_quantisation() {
        let counts = 4096;
        let step = TAU / 4096.0;
        let mut m = VirtualMotor::new(2, 1, 0.0, 1.0, counts);
        for q in [0.0, 0.1234, -0.777, 3.0] {
            assert!((m.position(q) - q).abs() <= 0.5 * step + 1e-15);
            assert!((m.position(q) / step - (m.position(q) / step).round()).abs() < 1e-9);
        }
        m.special(SpecialCommand::SetZero, 0.4, 0.0);
        assert_eq!(m.position(0.4), 0.0);
        assert!((m.position(0.5) - 0.1).abs() <= step);
    }

    #[test]
    fn timeout_drops_the_command_once() {
        let mut m = VirtualMotor::new(3, 1, 0.0, 1.0, 0);
        m.special(SpecialCommand::EnterMotorMode, 0.0, 0.0);
        m.take(MitCommand::torque(0.5), 1.0);
        assert!(!m.check_timeout(1.05, 0.1));
        assert!(!m.check_timeout(5.0, 0.0), "0 disables the timeout");
        assert!(m.check_timeout(1.2, 0.1));
        assert!(!m.check_timeout(1.3, 0.1));
        assert_eq!(m.law().torque(0.0, 0.0), 0.0);
        m.take(MitCommand::torque(0.5), 1.4);
        assert_eq!(m.law().torque(0.0, 0.0), 0.5);
        // Any frame restarts the clock, as the firmware's receive handler does: the motor
        // enabled at 2.0 and commanded nothing has not timed out at 2.05.
        m.special(SpecialCommand::EnterMotorMode, 0.0, 2.0);
        assert!(!m.check_timeout(2.05, 0.1));
        assert!(m.check_timeout(2.15, 0.1));
    }
}
