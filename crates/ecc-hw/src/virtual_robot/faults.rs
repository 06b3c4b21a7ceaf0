//! Fault injection: what goes wrong on a real bus, on purpose, reproducibly.
//!
//! A [`FaultInjector`] sits between a device's motors and its wire. The device asks it, for every
//! reply it is about to send, what to do with it ([`FaultInjector::on_reply`] → [`Action`]), and
//! lets it alter what the motor reports ([`FaultInjector::encoder`],
//! [`FaultInjector::error_code`]). It knows nothing about the protocol beyond whether the wire is
//! text (SLCAN lines) or binary (Dynamixel packets, [`Wire`]), so every device — the MIT motors
//! behind the SLCAN adapter today, the Dynamixel bus next — uses the same hooks and the same
//! `[faults]` configuration.
//!
//! # Kinds
//!
//! | key | effect on an affected reply | extra key |
//! |---|---|---|
//! | `drop` | not sent | |
//! | `corrupt` | sent damaged so the host's parser must reject it: text — one character replaced by `?` or the line cut short (at least 5 characters, so no shorter valid line remains); binary — one byte flipped (the CRC fails) or the packet cut short | |
//! | `late` | sent `delay_ms` later than normal | `delay_ms` (5) |
//! | `error` | carries the motor error code `code` (MIT: the 8-byte reply's last byte, sent as an 8-byte reply even if the robot normally sends 6; DYNAMIXEL: bits of the servo's Hardware Error Status (70) — 0x01, 0x04, 0x08, 0x10, 0x20 only — kept until the robot restarts, with the alert bit on every status packet; one the Shutdown item selects turns the torque off) | `code` (1) |
//! | `stuck` | reports the position of the last unaffected reply (a frozen encoder) | |
//! | `jump` | reports the position plus `offset` rad (an encoder that slipped) | `offset` (0.5) |
//! | `silent` | not sent: the motor's transmitter is dead; it still obeys what it receives (so it can still be disabled) | |
//!
//! plus `disconnect_at = t`: at `t` the whole bus disconnects (the device closes its side of the
//! pty; the client reads EOF/EIO).
//!
//! Each kind is a window `[at, at + duration)` in seconds of **plant time since the release**
//! (the moment the person lets go, so a schedule does not depend on how long the controller
//! took to set up), over a set of `motors` (robot indices; all by default), in which each reply
//! is affected with `probability` (1 by default). A schedule is `at` + `duration`; a random
//! fault is `probability = 0.01` with no duration. Nothing is injected before the release.
//! One reply suffers at most one wire fault, checked in the order silent, drop, corrupt, late.
//!
//! ```toml
//! [faults]
//! seed = 7                   # one Xoshiro256++ stream for every decision
//! disconnect_at = 12.0       # s after release (default: never)
//! [faults.drop]
//! motors = [0]
//! at = 2.0
//! duration = 0.015
//! [faults.late]
//! probability = 0.01
//! delay_ms = 3.0
//! ```
//!
//! # Reproducibility
//!
//! Every decision draws from one generator seeded with `seed`, and only for replies inside an
//! active window, so the same sequence of replies meets the same faults. (Over a real pty the
//! sequence itself depends on scheduling; the counts in [`FaultStats`] are the ground truth to
//! compare a controller's counters with.)

use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::Deserialize;

use crate::robot::JOINTS;

use super::error::ConfigError;

/// The character a text corruption writes: neither a hex digit, nor a letter that starts an
/// SLCAN line, nor a terminator.
const GARBLE: u8 = b'?';

/// Characters a text truncation removes at least: one more than an SLCAN timestamp, so the rest
/// can never read as a valid line without one.
const MIN_CUT: usize = 5;

/// One fault kind's window (module docs).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FaultSpec {
    /// Affected motors by robot index (0 hip, 1 ankle A, 2 ankle B); empty means all.
    pub motors: Vec<usize>,
    /// Start, s after the release.
    pub at: f64,
    /// Length, s; `None`: until the end.
    pub duration: Option<f64>,
    /// Chance that a reply inside the window is affected.
    pub probability: f64,
    /// `late` only: extra delay, ms.
    pub delay_ms: Option<f64>,
    /// `error` only: the error code reported (non-zero).
    pub code: Option<u8>,
    /// `jump` only: the position offset, rad.
    pub offset: Option<f64>,
}

impl Default for FaultSpec {
    fn default() -> Self {
        Self {
            motors: Vec::new(),
            at: 0.0,
            duration: None,
            probability: 1.0,
            delay_ms: None,
            code: None,
            offset: None,
        }
    }
}

/// `[faults]`: every kind off by default (module docs).
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct FaultsConfig {
    /// Seed of the decisions.
    pub seed: u64,
    /// Replies not sent.
    pub drop: Option<FaultSpec>,
    /// Replies damaged on the wire.
    pub corrupt: Option<FaultSpec>,
    /// Replies sent late.
    pub late: Option<FaultSpec>,
    /// Replies reporting a motor error.
    pub error: Option<FaultSpec>,
    /// A frozen encoder.
    pub stuck: Option<FaultSpec>,
    /// An encoder jump.
    pub jump: Option<FaultSpec>,
    /// A motor that stops answering.
    pub silent: Option<FaultSpec>,
    /// The bus disconnects at this time, s after the release.
    pub disconnect_at: Option<f64>,
}

/// Which extra key a kind takes.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Extra {
    None,
    Delay,
    Code,
    Offset,
}

impl FaultsConfig {
    /// Checks every window; the error names the key (`faults.late.delay_ms`).
    ///
    /// # Errors
    /// [`ConfigError::Invalid`].
    pub fn validate(&self) -> Result<(), ConfigError> {
        let kinds = [
            ("drop", &self.drop, Extra::None),
            ("corrupt", &self.corrupt, Extra::None),
            ("late", &self.late, Extra::Delay),
            ("error", &self.error, Extra::Code),
            ("stuck", &self.stuck, Extra::None),
            ("jump", &self.jump, Extra::Offset),
            ("silent", &self.silent, Extra::None),
        ];
        for (name, spec, extra) in kinds {
            if let Some(s) = spec {
                s.validate(name, extra)?;
            }
        }
        if let Some(t) = self.disconnect_at {
            if !(t.is_finite() && t >= 0.0) {
                return Err(invalid(
                    "faults.disconnect_at",
                    format!("{t} s must be finite and >= 0"),
                ));
            }
        }
        Ok(())
    }
}

fn invalid(field: impl Into<String>, message: impl Into<String>) -> ConfigError {
    ConfigError::invalid(field, message)
}

impl FaultSpec {
    fn validate(&self, kind: &str, extra: Extra) -> Result<(), ConfigError> {
        let key = |k: &str| format!("faults.{kind}.{k}");
        if let Some(&m) = self.motors.iter().find(|&&m| m >= JOINTS) {
            return Err(invalid(
                key("motors"),
                format!("motor {m} does not exist (0..{JOINTS})"),
            ));
        }
        if !(self.at.is_finite() && self.at >= 0.0) {
            return Err(invalid(
                key("at"),
                format!("{} s must be finite and >= 0", self.at),
            ));
        }
        if let Some(d) = self.duration {
            if !(d.is_finite() && d > 0.0) {
                return Err(invalid(key("duration"), format!("{d} s must be finite and > 0")));
            }
        }
        if !(0.0..=1.0).contains(&self.probability) {
            return Err(invalid(
                key("probability"),
                format!("{} is not in [0, 1]", self.probability),
            ));
        }
        let stray = match extra {
            _ if self.delay_ms.is_some() && extra != Extra::Delay => Some("delay_ms"),
            _ if self.code.is_some() && extra != Extra::Code => Some("code"),
            _ if self.offset.is_some() && extra != Extra::Offset => Some("offset"),
            _ => None,
        };
        if let Some(k) = stray {
            return Err(invalid(
                key(k),
                format!("`{k}` does not apply to `{kind}` faults"),
            ));
        }
        if let Some(d) = self.delay_ms {
            if !(d.is_finite() && d > 0.0 && d <= 1000.0) {
                return Err(invalid(key("delay_ms"), format!("{d} ms is not in (0, 1000]")));
            }
        }
        if self.code == Some(0) {
            return Err(invalid(key("code"), "0 means no error"));
        }
        if let Some(o) = self.offset {
            if !(o.is_finite() && o.abs() <= 10.0) {
                return Err(invalid(key("offset"), format!("{o} rad is not in [-10, 10]")));
            }
        }
        Ok(())
    }
}

/// How the device's wire frames its messages, which decides how a corruption is made.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wire {
    /// ASCII lines ending in CR (SLCAN).
    Text,
    /// Binary packets with a checksum (Dynamixel).
    Binary,
}

/// What to do with one reply.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action {
    /// Send it as it is.
    Send,
    /// Do not send it.
    Drop,
    /// The bytes were damaged in place; send the first `len` of them.
    Corrupt {
        /// The new length (never more than the old one).
        len: usize,
    },
    /// Send it this many seconds later than usual.
    Delay(f64),
}

/// What was injected, per motor (ground truth to compare a controller's counters with), plus the
/// device's audit of the commands it decoded.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FaultStats {
    /// Replies dropped.
    pub dropped: [u64; JOINTS],
    /// Replies corrupted.
    pub corrupted: [u64; JOINTS],
    /// Replies delayed.
    pub delayed: [u64; JOINTS],
    /// Replies that carried an injected error code.
    pub errors: [u64; JOINTS],
    /// Replies that reported a frozen position.
    pub stuck: [u64; JOINTS],
    /// Replies that reported a jumped position.
    pub jumped: [u64; JOINTS],
    /// Replies a silent motor did not send.
    pub silenced: [u64; JOINTS],
    /// Plant time since the release at which the bus was disconnected.
    pub disconnected_at: Option<f64>,
    /// Torque commands decoded.
    pub commands: u64,
    /// Largest `|t_ff|` of any command decoded, N·m.
    pub max_abs_t_ff: f64,
    /// Commands with a non-finite field (the MIT decoder cannot produce one; counted to prove it).
    pub non_finite_commands: u64,
}

impl FaultStats {
    /// Wire faults (dropped, corrupted, delayed, silenced) over all motors.
    pub fn wire_total(&self) -> u64 {
        (0..JOINTS)
            .map(|i| self.dropped[i] + self.corrupted[i] + self.delayed[i] + self.silenced[i])
            .sum()
    }
}

/// A window, compiled: motor mask and end time.
#[derive(Debug, Clone, Copy)]
struct Window {
    mask: u32,
    at: f64,
    end: f64,
    probability: f64,
}

impl Window {
    fn new(s: &FaultSpec) -> Self {
        let mask = if s.motors.is_empty() {
            u32::MAX
        } else {
            s.motors.iter().filter(|&&m| m < 32).fold(0, |m, &i| m | 1 << i)
        };
        Self {
            mask,
            at: s.at,
            end: s.duration.map_or(f64::INFINITY, |d| s.at + d),
            probability: s.probability,
        }
    }

    fn covers(&self, motor: usize, t: f64) -> bool {
        motor < 32 && self.mask & (1 << motor) != 0 && t >= self.at && t < self.end
    }
}

/// The injector (module docs). Allocation-free after construction; every hook is O(1).
#[derive(Debug, Clone)]
pub struct FaultInjector {
    wire: Wire,
    rng: Xoshiro256PlusPlus,
    drop: Option<Window>,
    corrupt: Option<Window>,
    late: Option<(Window, f64)>,
    error: Option<(Window, u8)>,
    stuck: Option<Window>,
    jump: Option<(Window, f64)>,
    silent: Option<Window>,
    disconnect_at: Option<f64>,
    /// The last position reported without an encoder fault, per motor: what a stuck encoder
    /// keeps reporting.
    last_good: [Option<f64>; JOINTS],
    stats: FaultStats,
}

impl FaultInjector {
    /// From a validated configuration.
    pub fn new(cfg: &FaultsConfig, wire: Wire) -> Self {
        let w = |s: &Option<FaultSpec>| s.as_ref().map(Window::new);
        Self {
            wire,
            rng: Xoshiro256PlusPlus::seed_from_u64(cfg.seed),
            drop: w(&cfg.drop),
            corrupt: w(&cfg.corrupt),
            late: cfg
                .late
                .as_ref()
                .map(|s| (Window::new(s), s.delay_ms.unwrap_or(5.0) * 1e-3)),
            error: cfg.error.as_ref().map(|s| (Window::new(s), s.code.unwrap_or(1))),
            stuck: w(&cfg.stuck),
            jump: cfg
                .jump
                .as_ref()
                .map(|s| (Window::new(s), s.offset.unwrap_or(0.5))),
            silent: w(&cfg.silent),
            disconnect_at: cfg.disconnect_at,
            last_good: [None; JOINTS],
            stats: FaultStats::default(),
        }
    }

    /// What was injected so far.
    pub fn stats(&self) -> &FaultStats {
        &self.stats
    }

    /// Whether a reply of `motor` at `t` falls in `w` and the dice say it is affected.
    fn hit(&mut self, w: Option<Window>, motor: usize, t: Option<f64>) -> bool {
        match (w, t) {
            (Some(w), Some(t)) if w.covers(motor, t) => {
                w.probability >= 1.0 || (w.probability > 0.0 && self.rng.random::<f64>() < w.probability)
            }
            _ => false,
        }
    }

    /// The wire hook: decides the fate of the reply `bytes` of `motor` at plant time `t`
    /// (`None` before the release), damaging `bytes` in place for [`Action::Corrupt`]. For
    /// [`Wire::Text`], `bytes` is one line with its terminator.
    pub fn on_reply(&mut self, motor: usize, t: Option<f64>, bytes: &mut [u8]) -> Action {
        if motor >= JOINTS {
            return Action::Send;
        }
        if self.hit(self.silent, motor, t) {
            self.stats.silenced[motor] += 1;
            return Action::Drop;
        }
        if self.hit(self.drop, motor, t) {
            self.stats.dropped[motor] += 1;
            return Action::Drop;
        }
        if !bytes.is_empty() && self.hit(self.corrupt, motor, t) {
            self.stats.corrupted[motor] += 1;
            return Action::Corrupt {
                len: self.damage(bytes),
            };
        }
        if let Some((w, delay)) = self.late {
            if self.hit(Some(w), motor, t) {
                self.stats.delayed[motor] += 1;
                return Action::Delay(delay);
            }
        }
        Action::Send
    }

    /// Damages `bytes` so that the host must reject them; returns the length to send.
    fn damage(&mut self, bytes: &mut [u8]) -> usize {
        let n = bytes.len();
        let cut = self.rng.random::<bool>();
        match self.wire {
            Wire::Text => {
                // The terminator stays, so exactly one line is spoiled and the next is intact.
                let body = n.saturating_sub(1);
                if cut && body > MIN_CUT {
                    let keep = self.rng.random_range(1..=body - MIN_CUT);
                    bytes[keep] = bytes[n - 1];
                    keep + 1
                } else {
                    let at = self.rng.random_range(0..body.max(1));
                    bytes[at] = GARBLE;
                    n
                }
            }
            Wire::Binary => {
                if cut && n > 1 {
                    self.rng.random_range(1..n)
                } else {
                    // A one-byte error: any CRC-16 detects it.
                    let at = self.rng.random_range(0..n);
                    bytes[at] ^= self.rng.random_range(1..=u8::MAX);
                    n
                }
            }
        }
    }

    /// The encoder hook: the position `motor` reports at `t`, given the true one (rad, motor
    /// frame).
    pub fn encoder(&mut self, motor: usize, t: Option<f64>, position: f64) -> f64 {
        if motor >= JOINTS {
            return position;
        }
        if self.hit(self.stuck, motor, t) {
            self.stats.stuck[motor] += 1;
            return self.last_good[motor].unwrap_or(position);
        }
        if let Some((w, offset)) = self.jump {
            if self.hit(Some(w), motor, t) {
                self.stats.jumped[motor] += 1;
                return position + offset;
            }
        }
        self.last_good[motor] = Some(position);
        position
    }

    /// The status hook: the error code `motor` reports at `t`, if one is injected.
    pub fn error_code(&mut self, motor: usize, t: Option<f64>) -> Option<u8> {
        let (w, code) = self.error?;
        if motor < JOINTS && self.hit(Some(w), motor, t) {
            self.stats.errors[motor] += 1;
            Some(code)
        } else {
            None
        }
    }

    /// Whether the bus disconnects now (true once, at the first call at or after
    /// `disconnect_at`).
    pub fn disconnect_due(&mut self, t: Option<f64>) -> bool {
        match (self.disconnect_at, t) {
            (Some(at), Some(t)) if t >= at && self.stats.disconnected_at.is_none() => {
                self.stats.disconnected_at = Some(t);
                true
            }
            _ => false,
        }
    }

    /// Whether the bus has been disconnected.
    pub fn is_disconnected(&self) -> bool {
        self.stats.disconnected_at.is_some()
    }

    /// The command audit: records one decoded torque command's feed-forward torque.
    pub fn on_command(&mut self, t_ff: f64, all_finite: bool) {
        self.stats.commands += 1;
        if !all_finite || !t_ff.is_finite() {
            self.stats.non_finite_commands += 1;
        } else {
            self.stats.max_abs_t_ff = self.stats.max_abs_t_ff.max(t_ff.abs());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::slcan::{Event, SlcanParser};

    fn spec(p: f64) -> Option<FaultSpec> {
        Some(FaultSpec {
            probability: p,
            ..Default::default()
        })
    }

    #[test]
    fn nothing_before_release_or_outside_the_window() {
        let cfg = FaultsConfig {
            drop: Some(FaultSpec {
                motors: vec![1],
                at: 1.0,
                duration: Some(0.5),
                ..Default::default()
            }),
            ..Default::default()
        };
        let mut f = FaultInjector::new(&cfg, Wire::Text);
        let mut b = *b"t0006000000000000\r";
        assert_eq!(f.on_reply(1, None, &mut b), Action::Send);
        assert_eq!(f.on_reply(1, Some(0.99), &mut b), Action::Send);
        assert_eq!(f.on_reply(0, Some(1.2), &mut b), Action::Send);
        assert_eq!(f.on_reply(1, Some(1.0), &mut b), Action::Drop);
        assert_eq!(f.on_reply(1, Some(1.5), &mut b), Action::Send);
        assert_eq!(
            f.on_reply(7, Some(1.2), &mut b),
            Action::Send,
            "no such motor: no panic"
        );
        assert_eq!(f.stats().dropped, [0, 1, 0]);
    }

    #[test]
    fn text_corruption_is_always_rejected_and_spoils_one_line() {
        let cfg = FaultsConfig {
            corrupt: spec(1.0),
            seed: 3,
            ..Default::default()
        };
        let mut f = FaultInjector::new(&cfg, Wire::Text);
        let lines: [&[u8]; 3] = [
            b"t00060102030405AB\r",
            b"t000801020304050607AA\r",
            b"t0006010203040506A1B2\r",
        ];
        for k in 0..3000 {
            let mut b = lines[k % 3].to_vec();
            let Action::Corrupt { len } = f.on_reply(k % 3, Some(0.0), &mut b) else {
                panic!("not corrupted");
            };
            b.truncate(len);
            b.extend_from_slice(b"t0001FF\r");
            let mut p = SlcanParser::new();
            let mut events = Vec::new();
            p.feed(&b, |e| events.push(e.map(|e| matches!(e, Event::Frame { .. }))));
            assert_eq!(events.len(), 2, "{:?}", String::from_utf8_lossy(&b));
            assert!(events[0].is_err(), "{:?} parsed", String::from_utf8_lossy(&b));
            assert_eq!(events[1], Ok(true), "the next line survives");
        }
        assert_eq!(f.stats().corrupted.iter().sum::<u64>(), 3000);
    }

    #[test]
    fn random_rate_is_reproducible_and_near_the_probability() {
        let cfg = FaultsConfig {
            drop: spec(0.01),
            late: spec(0.01),
            seed: 11,
            ..Default::default()
        };
        let run = || {
            let mut f = FaultInjector::new(&cfg, Wire::Binary);
            let actions: Vec<Action> = (0..30_000)
                .map(|k| f.on_reply(k % 3, Some(k as f64 * 1e-3), &mut [1, 2, 3]))
                .collect();
            (actions, *f.stats())
        };
        let (a, s) = run();
        assert_eq!(run().0, a, "same seed, same faults");
        let dropped: u64 = s.dropped.iter().sum();
        let delayed: u64 = s.delayed.iter().sum();
        // Binomial(30000, 0.01): sd ≈ 17.
        assert!((230..=370).contains(&dropped), "{dropped}");
        assert!((220..=370).contains(&delayed), "{delayed}");
        assert!(a.contains(&Action::Delay(5e-3)));
    }

    #[test]
    fn encoder_stuck_and_jump() {
        let cfg = FaultsConfig {
            stuck: Some(FaultSpec {
                motors: vec![0],
                at: 1.0,
                ..Default::default()
            }),
            jump: Some(FaultSpec {
                motors: vec![2],
                at: 1.0,
                offset: Some(0.3),
                ..Default::default()
            }),
            ..Default::default()
        };
        let mut f = FaultInjector::new(&cfg, Wire::Text);
        assert_eq!(f.encoder(0, Some(0.9), 0.25), 0.25);
        assert_eq!(
            f.encoder(0, Some(1.1), 0.5),
            0.25,
            "frozen at the last good reading"
        );
        assert_eq!(f.encoder(2, Some(1.1), 0.5), 0.8);
        assert_eq!(f.encoder(1, Some(1.1), 0.5), 0.5);
        assert_eq!((f.stats().stuck, f.stats().jumped), ([1, 0, 0], [0, 0, 1]));
    }

    #[test]
    fn disconnect_fires_once_and_config_is_checked() {
        let cfg = FaultsConfig {
            disconnect_at: Some(2.0),
            ..Default::default()
        };
        let mut f = FaultInjector::new(&cfg, Wire::Text);
        assert!(!f.disconnect_due(None) && !f.disconnect_due(Some(1.9)));
        assert!(f.disconnect_due(Some(2.01)) && !f.disconnect_due(Some(2.02)));
        assert_eq!(f.stats().disconnected_at, Some(2.01));

        let bad = |t: &str| {
            let c: FaultsConfig = toml::from_str(t).unwrap();
            c.validate().unwrap_err().field().unwrap().to_string()
        };
        assert_eq!(bad("[drop]\nmotors = [3]"), "faults.drop.motors");
        assert_eq!(bad("[late]\ndelay_ms = 0.0"), "faults.late.delay_ms");
        assert_eq!(bad("[drop]\ndelay_ms = 3.0"), "faults.drop.delay_ms");
        assert_eq!(bad("[error]\ncode = 0"), "faults.error.code");
        assert_eq!(bad("[corrupt]\nprobability = 1.5"), "faults.corrupt.probability");
        assert_eq!(bad("disconnect_at = -1.0"), "faults.disconnect_at");
        assert!(
            toml::from_str::<FaultsConfig>("[dorp]").is_err(),
            "typos are refused"
        );
    }
}
