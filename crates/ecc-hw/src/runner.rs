//! The 1 ms loop: read → update → write on absolute deadlines, over any [`Actuators`].
//!
//! [`run`] owns the sequence a real machine needs:
//! 0. the real-time requests of [`LoopOptions::rt`] for the calling thread (SCHED_FIFO 80 and
//!    mlockall by default; each refusal is told to [`LoopOptions::warn`] once and reported);
//! 1. `enable()` the motors (on failure: `disable()` everything, nothing ran);
//! 2. every tick: [`Ticker::wait`], `read()` what arrived, [`Walker::tick`] with the measured
//!    period and the replies' age ([`reply_age`]), `command_torque()`, hand a [`TickRecord`] to
//!    the sink (the log thread);
//! 3. stop on the duration, a stop request (Ctrl-C), a walker [`Fault`], or a bus failure
//!    (a disconnect at once, other bus errors after `max_bus_errors` in a row — single lost
//!    frames are the watchdog's business);
//! 4. the safe stop: zero torque to every motor, then `disable()`, whatever stopped the loop;
//!    after a motor fault the motor is asked what it was ([`Actuators::fault_detail`]), and the
//!    thread returns to SCHED_OTHER.
//!
//! Nothing in the tick allocates; the sink must not block (the log thread's channel is bounded
//! and `try_send`s, counting what it drops).

use core::fmt;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use ecc_core::contact::contact;
use ecc_core::control::Status;

use crate::motor::{Actuators, Error as _, ErrorKind, Fresh, JointReading, Torque};
use crate::robot::JOINTS;
use crate::rt::{
    leave_realtime, now_ns, setup_realtime, thread_switches, ContextSwitches, Histogram, LatencySummary,
    RtOptions, RtReport, Ticker,
};
use crate::walker::{Fault, Walker, WalkerSample};

/// Loop settings.
#[derive(Debug, Clone, Copy)]
pub struct LoopOptions {
    /// The period (1 ms in the paper).
    pub period: Duration,
    /// How long to walk.
    pub duration: Duration,
    /// Real-time requests (each degrades to a warning when refused).
    pub rt: RtOptions,
    /// Consecutive failed bus reads or writes tolerated before the loop stops.
    pub max_bus_errors: u32,
    /// Told each line of a refused real-time request, once, before the first tick
    /// ([`warn_on_stderr`] by default).
    pub warn: fn(&str),
}

/// Prints a warning on stderr (the default [`LoopOptions::warn`]).
pub fn warn_on_stderr(w: &str) {
    eprintln!("warning: {w}");
}

impl Default for LoopOptions {
    fn default() -> Self {
        Self {
            period: Duration::from_millis(1),
            duration: Duration::from_secs(20),
            rt: RtOptions::default(),
            max_bus_errors: 20,
            warn: warn_on_stderr,
        }
    }
}

/// One tick as the log sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickRecord {
    /// What the walker computed.
    pub sample: WalkerSample,
    /// Joint positions as read, rad.
    pub q: [f64; JOINTS],
    /// Which joints had a fresh reading.
    pub fresh: Fresh,
    /// The measured period that ended at this tick, µs.
    pub period_us: f64,
    /// Read + update + write time of this tick, µs.
    pub compute_us: f64,
    /// This tick's wake-up latency (wake-up − deadline, cyclictest's measure), ns.
    pub wake_ns: u64,
    /// Deadlines skipped before this tick.
    pub skipped: u64,
    /// Distance walked so far (sum of detected step lengths), m.
    pub distance: f64,
    /// What went wrong at this tick (all empty on a healthy tick).
    pub faults: TickFaults,
    /// This tick's wake-up on `CLOCK_MONOTONIC`, ns ([`crate::rt::Tick::now_ns`]): the walker's
    /// `t` advances by the differences of these (after the first tick's nominal period), so
    /// `t + (m - mono_ns) * 1e-9` places any monotonic time `m` on the log's time base.
    pub mono_ns: u64,
}

/// The faults of one tick, for the log's `/faults` channel.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TickFaults {
    /// Joints without a fresh reading (bit `i` for joint `i`).
    pub stale: Fresh,
    /// The kind of a failed read or write at this tick.
    pub bus_error: Option<ErrorKind>,
    /// Frames the link could not read since the previous tick (see [`run_with_link`]).
    pub corrupt_frames: u32,
    /// Joints whose fresh reading carried a motor fault code.
    pub motor_fault: Fresh,
    /// The walker's safety stop, at the tick it fired.
    pub walker: Option<Fault>,
}

impl TickFaults {
    /// Whether nothing went wrong.
    pub fn is_empty(&self) -> bool {
        *self == Self::default()
    }
}

/// Failed reads and writes by [`ErrorKind`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct BusErrorCounts {
    /// [`ErrorKind::Timeout`].
    pub timeout: u64,
    /// [`ErrorKind::Disconnected`].
    pub disconnected: u64,
    /// [`ErrorKind::Corrupt`].
    pub corrupt: u64,
    /// [`ErrorKind::MotorFault`].
    pub motor_fault: u64,
    /// [`ErrorKind::InvalidCommand`].
    pub invalid_command: u64,
    /// [`ErrorKind::Config`].
    pub config: u64,
    /// [`ErrorKind::Other`].
    pub other: u64,
}

impl BusErrorCounts {
    fn add(&mut self, kind: ErrorKind) {
        let n = match kind {
            ErrorKind::Timeout => &mut self.timeout,
            ErrorKind::Disconnected => &mut self.disconnected,
            ErrorKind::Corrupt => &mut self.corrupt,
            ErrorKind::MotorFault => &mut self.motor_fault,
            ErrorKind::InvalidCommand => &mut self.invalid_command,
            ErrorKind::Config => &mut self.config,
            ErrorKind::Other => &mut self.other,
        };
        *n += 1;
    }
}

/// Every fault the loop met, by kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct FaultCounters {
    /// Ticks each joint went without a fresh reading (the last one held).
    pub stale: [u64; JOINTS],
    /// Longest run of consecutive stale ticks per joint.
    pub max_stale_run: [u32; JOINTS],
    /// Failed reads and writes by kind.
    pub bus: BusErrorCounts,
    /// Frames the link could not read (the driver's and transport's counters, when the caller
    /// supplies them: [`run_with_link`]).
    pub corrupt_frames: u64,
    /// Frames the link could not read during the safe stop, after the last tick (the replies to
    /// the last commands, the zero torque and the disable): not in any tick's record, so not in
    /// `corrupt_frames`.
    pub corrupt_frames_after_stop: u64,
    /// Fresh readings carrying a motor fault code, per joint.
    pub motor_faults: [u64; JOINTS],
}

/// Why the loop ended.
#[derive(Debug, Clone, PartialEq)]
pub enum StopReason {
    /// The configured duration elapsed.
    Duration,
    /// A stop was requested (the stop flag: Ctrl-C, SIGTERM, or a caller's own; which signal it
    /// was is [`LoopReport::stop_signal`]).
    Interrupted,
    /// The walker's safety checks fired.
    Fault(Fault),
    /// The bus failed.
    Bus {
        /// Its kind.
        kind: ErrorKind,
        /// The driver's message.
        message: String,
    },
    /// The motors could not be enabled; the loop never ran.
    EnableFailed(String),
}

impl StopReason {
    /// Whether this is a normal end (duration or a requested stop).
    pub fn is_normal(&self) -> bool {
        matches!(self, Self::Duration | Self::Interrupted)
    }
}

impl fmt::Display for StopReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Duration => f.write_str("duration reached"),
            Self::Interrupted => f.write_str("stopped by request"),
            Self::Fault(x) => write!(f, "safety stop: {x}"),
            Self::Bus { kind, message } => write!(f, "bus failure ({kind}): {message}"),
            Self::EnableFailed(m) => write!(f, "could not enable the motors: {m}"),
        }
    }
}

/// Ranges seen over the run, from the nominal model at the measured states.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Ranges {
    /// Smallest and largest total energy `E`, J.
    pub energy: [f64; 2],
    /// Smallest and largest ZMP, m from the stance ankle.
    pub zmp: [f64; 2],
    /// Largest `|tau|` per motor, N·m.
    pub max_torque: [f64; JOINTS],
    /// The smallest distance of that ZMP from the edges of the walker's sole
    /// ([`crate::walker::SoleConfig`]) after the first heel strike, m (`inf` before it).
    pub zmp_margin: f64,
    /// Ticks whose stance-ankle torque the sole bound clamped.
    pub sole_limited: u64,
    /// `|u1|`, the stance ankle's commanded torque, at the 99th percentile of the ticks after
    /// the first heel strike, N·m (resolution 0.1 mN·m; NaN before any).
    pub stance_torque_p99: f64,
}

impl Default for Ranges {
    fn default() -> Self {
        Self {
            energy: [f64::INFINITY, f64::NEG_INFINITY],
            zmp: [f64::INFINITY, f64::NEG_INFINITY],
            max_torque: [0.0; JOINTS],
            zmp_margin: f64::INFINITY,
            sole_limited: 0,
            stance_torque_p99: f64::NAN,
        }
    }
}

/// What a run did.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopReport {
    /// Why it ended.
    pub stop: StopReason,
    /// Ticks run.
    pub ticks: u64,
    /// Wall time from the first tick to the last, s.
    pub elapsed: f64,
    /// Heel strikes detected.
    pub steps: u32,
    /// Distance walked, m.
    pub distance: f64,
    /// Measured periods.
    pub period: LatencySummary,
    /// Wake-up latency: actual wake-up − deadline (cyclictest's measure).
    pub wake: LatencySummary,
    /// The wake-up latencies' histogram: (µs, ticks) for every 1 µs bin that has any, the last
    /// bin holding everything from [`Histogram::MAX_US`] µs on — so that several runs can be
    /// pooled into one distribution (`scripts/rt-check.sh`), as cyclictest's histograms are.
    pub wake_histogram: Vec<(u32, u32)>,
    /// Per-tick read + update + write time.
    pub compute: LatencySummary,
    /// Ticks that woke a whole period or more late.
    pub overruns: u64,
    /// Deadlines skipped by those overruns.
    pub skipped: u64,
    /// The loop thread's context switches from the first tick to the last (`None` where the
    /// kernel does not count them): at most one voluntary switch per tick, its sleep, when no
    /// tick waits on anything.
    pub switches: Option<ContextSwitches>,
    /// Ticks on which some joint had no fresh reading.
    pub stale_ticks: u64,
    /// Failed reads or writes.
    pub bus_errors: u64,
    /// Ticks with a torque clamped by the safety limits.
    pub clamped_ticks: u64,
    /// Faults by kind.
    pub faults: FaultCounters,
    /// Energy, ZMP and torque ranges.
    pub ranges: Ranges,
    /// What the real-time setup got.
    pub rt: RtReport,
    /// The error of the final `disable()`, if any (the motors may still be enabled!).
    pub disable_error: Option<String>,
    /// What the motor said its fault was, after a [`Fault::Motor`] stop
    /// ([`Actuators::fault_detail`]).
    pub fault_detail: Option<String>,
    /// The signal that set the stop flag, when the program knows it (`SIGINT` for Ctrl-C,
    /// `SIGTERM`), named in [`Self::stop_message`].
    pub stop_signal: Option<&'static str>,
}

impl LoopReport {
    /// Why the loop ended, for people: [`StopReason`]'s text, with a motor fault named as the
    /// motor named it (a DYNAMIXEL servo's hardware error instead of its status byte).
    pub fn stop_message(&self) -> String {
        match (&self.stop, &self.fault_detail) {
            (StopReason::Fault(Fault::Motor { joint, .. }), Some(d)) => {
                format!("safety stop: {} reported {d}", crate::robot::JOINT_NAMES[*joint])
            }
            (StopReason::Interrupted, _) => match self.stop_signal {
                Some("SIGINT") => "stopped by Ctrl-C (SIGINT)".into(),
                Some(sig) => format!("stopped by {sig}"),
                None => StopReason::Interrupted.to_string(),
            },
            (s, _) => s.to_string(),
        }
    }

    /// Mean walking speed, m/s.
    pub fn speed(&self) -> f64 {
        if self.elapsed > 0.0 {
            self.distance / self.elapsed
        } else {
            0.0
        }
    }
}

/// Runs the loop (module docs). `sink` receives every tick's record; `stop` is polled once per
/// tick.
pub fn run<A: Actuators>(
    act: &mut A,
    walker: &mut Walker,
    opts: &LoopOptions,
    stop: &AtomicBool,
    sink: &mut dyn FnMut(&TickRecord),
) -> LoopReport {
    run_with_link(act, walker, opts, stop, sink, &mut |_| 0)
}

/// As [`run`], with `link(act)` returning how many frames the driver has so far failed to read
/// (malformed replies, unparsable lines, bad checksums — which a driver only counts, since one
/// bad frame must not stop the loop). It is asked once per tick; the growth is logged as
/// corrupt frames. [`Actuators`] has no such counter, so the caller, who knows the driver,
/// supplies it.
pub fn run_with_link<A: Actuators>(
    act: &mut A,
    walker: &mut Walker,
    opts: &LoopOptions,
    stop: &AtomicBool,
    sink: &mut dyn FnMut(&TickRecord),
    link: &mut dyn FnMut(&A) -> u64,
) -> LoopReport {
    let rt = setup_realtime(opts.rt);
    for w in &rt.warnings {
        (opts.warn)(w);
    }
    let mut report = LoopReport {
        stop: StopReason::Duration,
        ticks: 0,
        elapsed: 0.0,
        steps: 0,
        distance: 0.0,
        period: LatencySummary::default(),
        wake: LatencySummary::default(),
        wake_histogram: Vec::new(),
        compute: LatencySummary::default(),
        overruns: 0,
        skipped: 0,
        switches: None,
        stale_ticks: 0,
        bus_errors: 0,
        clamped_ticks: 0,
        faults: FaultCounters::default(),
        ranges: Ranges::default(),
        rt,
        disable_error: None,
        fault_detail: None,
        stop_signal: None,
    };
    if let Err(e) = act.enable() {
        report.stop = StopReason::EnableFailed(e.to_string());
        report.disable_error = act.disable().err().map(|e| e.to_string());
        leave_realtime(&report.rt);
        return report;
    }

    let mut period_h = Histogram::new();
    let mut wake_h = Histogram::new();
    // |stance-ankle torque| over the walking ticks, in a latency histogram's 1 µs bins read as
    // 0.1 mN·m (up to 5 N·m, past any torque limit): allocation-free, as the loop must be.
    let mut stance_h = Histogram::new();
    let mut compute_h = Histogram::new();
    let mut readings = [JointReading::default(); JOINTS];
    let mut bus_streak = 0u32;
    let mut ticker = Ticker::new(opts.period);
    let period_s = opts.period.as_secs_f64();
    let t_start = now_ns();
    let t_end = t_start.saturating_add(opts.duration.as_nanos() as u64);
    let mut first = true;
    let mut stale_run = [0u32; JOINTS];
    let mut corrupt_seen = link(act);
    // When the previous tick's commands (and with them the requests the replies answer) went out.
    let mut t_written = t_start;
    let switches_start = thread_switches();

    let stop_reason = loop {
        let tick = ticker.wait();
        let t0 = now_ns();
        // The first tick's "period" is the time since the ticker started, not a real period.
        let dt = if first {
            period_s
        } else {
            tick.period_ns as f64 * 1e-9
        };

        let mut tf = TickFaults::default();
        let fresh = match act.read(&mut readings) {
            Ok(f) => {
                bus_streak = 0;
                f
            }
            Err(e) => {
                report.bus_errors += 1;
                report.faults.bus.add(e.kind());
                tf.bus_error = Some(e.kind());
                bus_streak += 1;
                if e.kind() == ErrorKind::Disconnected || bus_streak > opts.max_bus_errors {
                    break StopReason::Bus {
                        kind: e.kind(),
                        message: e.to_string(),
                    };
                }
                Fresh(0)
            }
        };
        if !fresh.all(JOINTS) {
            report.stale_ticks += 1;
        }
        let fc = &mut report.faults;
        for i in 0..JOINTS {
            if fresh.contains(i) {
                stale_run[i] = 0;
                if readings[i].fault.is_some() {
                    fc.motor_faults[i] += 1;
                    tf.motor_fault.insert(i);
                }
            } else {
                stale_run[i] += 1;
                fc.stale[i] += 1;
                fc.max_stale_run[i] = fc.max_stale_run[i].max(stale_run[i]);
                tf.stale.insert(i);
            }
        }
        let corrupt = link(act);
        let new_corrupt = corrupt.saturating_sub(corrupt_seen);
        corrupt_seen = corrupt;
        fc.corrupt_frames += new_corrupt;
        tf.corrupt_frames = u32::try_from(new_corrupt).unwrap_or(u32::MAX);
        let age = if first {
            period_s
        } else {
            reply_age(t0, t_written, dt)
        };
        // The watchdog's clock: periods and deadlines, not wake-ups (SafetyLimits::watchdog_ms).
        walker.set_loop_timing(period_s, (1 + tick.skipped) as f64 * period_s);
        let out = walker.tick(&readings, fresh, dt, age);
        let write = act.command_torque(&out.torques);
        let t1 = now_ns();
        t_written = t1;
        compute_h.record(t1.saturating_sub(t0));
        if !first {
            period_h.record(tick.period_ns);
        }
        wake_h.record(tick.late_ns);
        first = false;
        report.ticks += 1;
        report.overruns = ticker.overruns();
        report.skipped += tick.skipped;

        // A write error belongs to this tick's record too.
        if let Err(e) = &write {
            tf.bus_error = tf.bus_error.or(Some(e.kind()));
        }
        tf.walker = out.fault;
        let s = &out.sample;
        if s.steps > 0 && out.fault.is_none() {
            stance_h.record((s.u[0].abs() * 1e7).min(6e11) as u64);
        }
        if s.clamped {
            report.clamped_ticks += 1;
        }
        accumulate(&mut report.ranges, walker, s);
        sink(&TickRecord {
            sample: *s,
            q: readings.map(|r| r.position),
            fresh,
            period_us: tick.period_ns as f64 * 1e-3,
            compute_us: (t1 - t0) as f64 * 1e-3,
            wake_ns: tick.late_ns,
            skipped: tick.skipped,
            distance: walker.distance(),
            faults: tf,
            mono_ns: tick.now_ns,
        });

        if let Some(f) = out.fault {
            break StopReason::Fault(f);
        }
        match write {
            Ok(()) => {}
            Err(e) => {
                report.bus_errors += 1;
                report.faults.bus.add(e.kind());
                bus_streak += 1;
                if e.kind() == ErrorKind::Disconnected || bus_streak > opts.max_bus_errors {
                    break StopReason::Bus {
                        kind: e.kind(),
                        message: e.to_string(),
                    };
                }
            }
        }
        if stop.load(Ordering::Relaxed) {
            break StopReason::Interrupted;
        }
        if t1 >= t_end {
            break StopReason::Duration;
        }
    };

    // The ticks' switches, not the safe stop's (which waits for the motors' answers).
    report.switches = thread_switches()
        .zip(switches_start)
        .map(|(end, start)| end.since(start));
    // The safe stop: zero torque first (a motor that misses the disable frame at least holds
    // no torque), then disable every motor.
    let _ = act.command_torque(&[Torque::ZERO; JOINTS]);
    report.disable_error = act.disable().err().map(|e| e.to_string());
    report.faults.corrupt_frames_after_stop = link(act).saturating_sub(corrupt_seen);
    if let StopReason::Fault(Fault::Motor { joint, code }) = stop_reason {
        report.fault_detail = act.fault_detail(joint, code);
    }
    report.stop = stop_reason;
    report.elapsed = now_ns().saturating_sub(t_start) as f64 * 1e-9;
    report.steps = walker.steps();
    report.distance = walker.distance();
    leave_realtime(&report.rt);
    report.period = period_h.summary();
    report.wake = wake_h.summary();
    if stance_h.count() > 0 {
        report.ranges.stance_torque_p99 = stance_h.quantile_us(0.99) * 1e-4;
    }
    report.wake_histogram = wake_h.bins();
    report.compute = compute_h.summary();
    report
}

/// How old the replies read at a tick that woke at `now_ns` are, s, when the previous tick's
/// write finished at `written_ns` and the period that ended now is `period` s.
///
/// Both buses are request–reply: the MIT motors answer each torque command, the DYNAMIXEL
/// servos the SYNC_READ sent with each SYNC_WRITE. A reply therefore describes the machine when
/// the previous write reached it, not one period ago. The two differ after a stall *inside* a
/// tick (the thread preempted between its read and its write): the commands left late, their
/// replies are fresh at the next wake although the period was the whole stall. Telling the
/// walker they were a period old made it carry the swing foot's angle forward over the stall
/// with its filtered velocity and feed the velocity filter the wrong interval; the swing-ankle
/// hold then drove the light foot into a spin (+49 rad/s seen in the 60 s soak, reproduced by
/// `tests/walker_loop.rs`). The age is never longer than the period (a reply cannot predate
/// the previous tick's wake-up by more than that).
pub fn reply_age(now_ns: u64, written_ns: u64, period: f64) -> f64 {
    let age = now_ns.saturating_sub(written_ns) as f64 * 1e-9;
    age.min(period)
}

fn accumulate(r: &mut Ranges, walker: &Walker, s: &WalkerSample) {
    let model = walker.model();
    let e = model.energy(&s.x);
    if e.is_finite() {
        r.energy[0] = r.energy[0].min(e);
        r.energy[1] = r.energy[1].max(e);
    }
    if let Some(z) = contact(model, &s.x, &s.u).zmp {
        if z.is_finite() {
            r.zmp[0] = r.zmp[0].min(z);
            r.zmp[1] = r.zmp[1].max(z);
            if s.steps > 0 {
                let sole = &walker.config().sole;
                r.zmp_margin = r.zmp_margin.min((sole.toe - z).min(z + sole.heel));
            }
        }
    }
    if s.status & Status::SOLE_LIMITED.bits() != 0 {
        r.sole_limited += 1;
    }
    for i in 0..JOINTS {
        r.max_torque[i] = r.max_torque[i].max(s.tau[i].abs());
    }
}
