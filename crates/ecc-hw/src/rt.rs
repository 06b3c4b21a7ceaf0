//! The loop's clock: absolute deadlines on `CLOCK_MONOTONIC`, real-time setup when permitted,
//! and allocation-free timing statistics.
//!
//! [`Ticker`] sleeps with `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, deadline)`: a relative
//! sleep (std's `thread::sleep`) accumulates the loop's own compute time and the wake-up latency
//! into the period, an absolute deadline does not. A tick that wakes after its successor's
//! deadline has passed is an *overrun*: it is counted, and the missed deadlines are skipped
//! instead of being run back to back (a burst of catch-up ticks would feed the controller
//! periods of ~0 s).

use std::fmt;
use std::time::Duration;

use nix::sys::time::TimeSpec;
use nix::time::{clock_gettime, clock_nanosleep, ClockId, ClockNanosleepFlags};

/// Nanoseconds on `CLOCK_MONOTONIC`.
pub fn now_ns() -> u64 {
    // CLOCK_MONOTONIC cannot fail on Linux with a valid pointer; 0 would only make one period
    // look long.
    clock_gettime(ClockId::CLOCK_MONOTONIC).map(ts_to_ns).unwrap_or(0)
}

fn ts_to_ns(ts: TimeSpec) -> u64 {
    (ts.tv_sec() as u64)
        .saturating_mul(1_000_000_000)
        .saturating_add(ts.tv_nsec() as u64)
}

fn ns_to_ts(ns: u64) -> TimeSpec {
    TimeSpec::new((ns / 1_000_000_000) as _, (ns % 1_000_000_000) as _)
}

/// Sleeps until the absolute monotonic time `deadline_ns` (restarting after signals).
pub fn sleep_until(deadline_ns: u64) {
    let ts = ns_to_ts(deadline_ns);
    loop {
        match clock_nanosleep(ClockId::CLOCK_MONOTONIC, ClockNanosleepFlags::TIMER_ABSTIME, &ts) {
            Err(nix::errno::Errno::EINTR) => {
                // A signal (Ctrl-C) interrupts the sleep; the loop checks its flag after the
                // tick, so finishing the sleep first keeps the period.
                continue;
            }
            _ => return,
        }
    }
}

/// What one call of [`Ticker::wait`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tick {
    /// Index of the deadline this tick serves (0, 1, 2, … with gaps after overruns).
    pub index: u64,
    /// Wake-up time, ns (monotonic).
    pub now_ns: u64,
    /// Time since the previous tick's wake-up, ns (the period the controller should use).
    pub period_ns: u64,
    /// Deadlines skipped because this tick woke too late.
    pub skipped: u64,
    /// Wake-up latency: how long after its deadline this tick woke, ns (what `cyclictest`
    /// measures: the scheduler's and the timer's delay, not the loop's own work).
    pub late_ns: u64,
}

/// A periodic timer with absolute deadlines.
#[derive(Debug, Clone)]
pub struct Ticker {
    period_ns: u64,
    start_ns: u64,
    next: u64,
    last_wake_ns: u64,
    overruns: u64,
}

impl Ticker {
    /// A ticker whose first deadline is one period from now.
    pub fn new(period: Duration) -> Self {
        let period_ns = (period.as_nanos() as u64).max(1);
        let start_ns = now_ns();
        Self {
            period_ns,
            start_ns,
            next: 1,
            last_wake_ns: start_ns,
            overruns: 0,
        }
    }

    /// The period, ns.
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// Overruns so far.
    pub fn overruns(&self) -> u64 {
        self.overruns
    }

    /// Sleeps until the next deadline and returns the tick. If that deadline has already passed
    /// by a whole period or more, the missed deadlines are skipped and counted as one overrun.
    pub fn wait(&mut self) -> Tick {
        let deadline = self.start_ns + self.next * self.period_ns;
        sleep_until(deadline);
        let now = now_ns();
        let index = self.next;
        // Deadlines that have fully passed while we were late.
        let behind = now.saturating_sub(deadline) / self.period_ns;
        if behind > 0 {
            self.overruns += 1;
        }
        self.next += 1 + behind;
        let period_ns = now.saturating_sub(self.last_wake_ns);
        self.last_wake_ns = now;
        Tick {
            index,
            now_ns: now,
            period_ns,
            skipped: behind,
            late_ns: now.saturating_sub(deadline),
        }
    }
}

/// Allocation-free latency statistics: a histogram with 1 µs bins up to [`Histogram::MAX_US`]
/// (one overflow bin above), plus the exact maximum and mean.
#[derive(Clone)]
pub struct Histogram {
    bins: Box<[u32]>,
    count: u64,
    sum_ns: u128,
    max_ns: u64,
    min_ns: u64,
}

impl fmt::Debug for Histogram {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Histogram")
            .field("count", &self.count)
            .field("max_ns", &self.max_ns)
            .finish()
    }
}

impl Default for Histogram {
    fn default() -> Self {
        Self::new()
    }
}

/// Percentiles of a [`Histogram`], µs (bin resolution 1 µs; `max` exact).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct LatencySummary {
    /// Samples.
    pub count: u64,
    /// Mean, µs.
    pub mean_us: f64,
    /// Minimum, µs (exact).
    pub min_us: f64,
    /// Median, µs.
    pub p50_us: f64,
    /// 99th percentile, µs.
    pub p99_us: f64,
    /// 99.9th percentile, µs.
    pub p999_us: f64,
    /// Maximum, µs (exact).
    pub max_us: f64,
}

impl fmt::Display for LatencySummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs (n = {})",
            self.p50_us, self.p99_us, self.p999_us, self.max_us, self.count
        )
    }
}

impl Histogram {
    /// The histogram's range, µs; slower samples land in one overflow bin (the max stays exact).
    pub const MAX_US: usize = 50_000;

    /// An empty histogram (allocates its bins once, here).
    pub fn new() -> Self {
        Self {
            bins: vec![0u32; Self::MAX_US + 1].into_boxed_slice(),
            count: 0,
            sum_ns: 0,
            max_ns: 0,
            min_ns: u64::MAX,
        }
    }

    /// Adds one sample, ns.
    pub fn record(&mut self, ns: u64) {
        let bin = ((ns / 1000) as usize).min(Self::MAX_US);
        self.bins[bin] = self.bins[bin].saturating_add(1);
        self.count += 1;
        self.sum_ns += ns as u128;
        self.max_ns = self.max_ns.max(ns);
        self.min_ns = self.min_ns.min(ns);
    }

    /// Samples recorded.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The `q`-quantile (0..=1), µs: the upper edge of the bin holding it, capped by the max.
    pub fn quantile_us(&self, q: f64) -> f64 {
        if self.count == 0 {
            return 0.0;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0u64;
        for (i, &n) in self.bins.iter().enumerate() {
            seen += n as u64;
            if seen >= rank {
                return ((i + 1) as f64).min(self.max_ns as f64 / 1000.0);
            }
        }
        self.max_ns as f64 / 1000.0
    }

    /// The bins that hold any samples, as (µs, count), in order (the last bin holds everything
    /// from [`Self::MAX_US`] µs on). Allocates: for the end of a run, not for the loop.
    pub fn bins(&self) -> Vec<(u32, u32)> {
        self.bins
            .iter()
            .enumerate()
            .filter(|&(_, &n)| n > 0)
            .map(|(us, &n)| (us as u32, n))
            .collect()
    }

    /// The summary.
    pub fn summary(&self) -> LatencySummary {
        if self.count == 0 {
            return LatencySummary::default();
        }
        LatencySummary {
            count: self.count,
            mean_us: self.sum_ns as f64 / self.count as f64 / 1000.0,
            min_us: self.min_ns as f64 / 1000.0,
            p50_us: self.quantile_us(0.5),
            p99_us: self.quantile_us(0.99),
            p999_us: self.quantile_us(0.999),
            max_us: self.max_ns as f64 / 1000.0,
        }
    }
}

/// What [`setup_realtime`] managed to do.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RtReport {
    /// SCHED_FIFO at this priority, when granted.
    pub fifo_priority: Option<i32>,
    /// Memory locked (no page faults in the loop).
    pub mlocked: bool,
    /// Pinned to this CPU.
    pub cpu: Option<usize>,
    /// The CPUs' idle exit latency held at this many µs while the loop runs (PM QoS, see
    /// [`RtOptions::cpu_dma_latency_us`]), when granted.
    pub cpu_dma_latency_us: Option<i32>,
    /// Real-time was asked for (false after `--no-rt`).
    pub requested: bool,
    /// One line per request that was refused, for the user.
    pub warnings: Vec<String>,
}

impl RtReport {
    /// Whether everything that was asked for was granted.
    pub fn granted(&self) -> bool {
        self.warnings.is_empty()
    }
}

/// How to let a user's processes have real-time scheduling and locked memory, for the warning a
/// refusal prints (the loop still runs, only with the jitter of SCHED_OTHER).
pub const HOW_TO_GRANT: &str = "to grant it: `sudo setcap cap_sys_nice,cap_ipc_lock+ep <the binary>`, \
or a file /etc/security/limits.d/99-realtime.conf with the lines `<user> - rtprio 99` and \
`<user> - memlock unlimited` (log in again); --no-rt runs without asking";

/// The loop thread's default SCHED_FIFO priority: below the kernel's threaded interrupt
/// handlers (50) is too low to beat a busy machine's other real-time work, 99 is the watchdog
/// and migration threads' — 80 is cyclictest's customary choice and leaves room above for the
/// virtual robot (which stands in for hardware and must never be the late one).
pub const DEFAULT_FIFO_PRIORITY: i32 = 80;

/// Real-time options for [`setup_realtime`]. The default asks for SCHED_FIFO at
/// [`DEFAULT_FIFO_PRIORITY`] and mlockall, on any CPU; [`RtOptions::off`] asks for nothing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RtOptions {
    /// Request SCHED_FIFO at this priority (1–99).
    pub fifo_priority: Option<i32>,
    /// Lock all current and future memory.
    pub mlockall: bool,
    /// Pin the calling thread to this CPU.
    pub cpu: Option<usize>,
    /// Hold the CPUs' idle exit latency at most this many µs, system-wide, until
    /// [`leave_realtime`]: a PM QoS request on `/dev/cpu_dma_latency`, as cyclictest makes (0 by
    /// default). An idle CPU otherwise sleeps in a state it takes time to leave, and a virtual
    /// CPU halts and is handed back to the hypervisor, which must schedule it again for each
    /// wake-up. On the 2-vCPU VM of the tests cyclictest woke 1 ms or more late on 0.2–5 % of
    /// its ticks with halting idle, on 0.08–0.14 % with the request held (BENCHMARKS.md). The
    /// price is power: the idle CPUs poll.
    pub cpu_dma_latency_us: Option<i32>,
}

impl Default for RtOptions {
    fn default() -> Self {
        Self {
            fifo_priority: Some(DEFAULT_FIFO_PRIORITY),
            mlockall: true,
            cpu: None,
            cpu_dma_latency_us: Some(0),
        }
    }
}

impl RtOptions {
    /// No real-time request at all (`--no-rt`).
    pub const fn off() -> Self {
        Self {
            fifo_priority: None,
            mlockall: false,
            cpu: None,
            cpu_dma_latency_us: None,
        }
    }
}

/// Applies the requested real-time settings to the calling thread (SCHED_FIFO and the CPU are
/// per thread; mlockall is per process), each one independently: a refusal (no CAP_SYS_NICE and
/// no RLIMIT_RTPRIO, RLIMIT_MEMLOCK too small, an absent CPU) becomes a warning that says how to
/// grant it ([`HOW_TO_GRANT`]), never an error — the loop still runs, only with more jitter.
/// Threads the caller starts afterwards inherit its policy, so helpers (a log thread) are to be
/// started before; [`leave_realtime`] undoes the scheduling when the loop is done.
pub fn setup_realtime(opts: RtOptions) -> RtReport {
    let mut rep = RtReport {
        requested: opts != RtOptions::off(),
        ..Default::default()
    };
    let mut refused = false;
    if let Some(prio) = opts.fifo_priority {
        match set_fifo(prio) {
            Ok(()) => rep.fifo_priority = Some(prio),
            Err(e) => {
                refused |= e.kind() == std::io::ErrorKind::PermissionDenied;
                rep.warnings.push(format!(
                    "SCHED_FIFO priority {prio} not granted ({e}); the loop runs on SCHED_OTHER"
                ))
            }
        }
    }
    if opts.mlockall {
        use nix::sys::mman::{mlockall, MlockAllFlags};
        match mlockall(MlockAllFlags::MCL_CURRENT | MlockAllFlags::MCL_FUTURE) {
            Ok(()) => rep.mlocked = true,
            Err(e) => {
                refused = true;
                rep.warnings
                    .push(format!("mlockall refused ({e}); page faults may add latency"))
            }
        }
    }
    if let Some(cpu) = opts.cpu {
        use nix::sched::{sched_setaffinity, CpuSet};
        use nix::unistd::Pid;
        let mut set = CpuSet::new();
        match set
            .set(cpu)
            .and_then(|()| sched_setaffinity(Pid::from_raw(0), &set))
        {
            Ok(()) => rep.cpu = Some(cpu),
            Err(e) => rep
                .warnings
                .push(format!("CPU affinity to CPU {cpu} refused ({e})")),
        }
    }
    if let Some(us) = opts.cpu_dma_latency_us {
        match pm_qos::hold(us) {
            Ok(()) => rep.cpu_dma_latency_us = Some(us),
            Err(e) => rep.warnings.push(format!(
                "the CPUs' idle latency was not held at {us} us ({PM_QOS_DEVICE}: {e}); idle \
                 CPUs may sleep deeply (on a VM: halt) between ticks, which makes wake-ups late; \
                 to grant it, let the user write {PM_QOS_DEVICE} (a udev rule)"
            )),
        }
    }
    if refused {
        rep.warnings.push(HOW_TO_GRANT.to_owned());
    }
    rep
}

/// The kernel's PM QoS interface for the CPUs' wake-up latency.
pub const PM_QOS_DEVICE: &str = "/dev/cpu_dma_latency";

/// The process's one PM QoS request: the kernel keeps it while the file stays open, so every
/// loop of the process shares it (holders counted; the lowest limit asked for wins until the
/// last holder leaves).
mod pm_qos {
    use std::fs::File;
    use std::io::Write;
    use std::sync::{Mutex, PoisonError};

    struct Held {
        file: File,
        us: i32,
        holders: usize,
    }

    static HELD: Mutex<Option<Held>> = Mutex::new(None);

    fn write(file: &mut File, us: i32) -> std::io::Result<()> {
        // The device takes a binary s32 (or a hex string); one write of all four bytes.
        file.write_all(&us.to_ne_bytes())
    }

    pub(super) fn hold(us: i32) -> std::io::Result<()> {
        if us < 0 {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!("{us} us is negative"),
            ));
        }
        let mut held = HELD.lock().unwrap_or_else(PoisonError::into_inner);
        match held.as_mut() {
            Some(h) => {
                if us < h.us {
                    write(&mut h.file, us)?;
                    h.us = us;
                }
                h.holders += 1;
            }
            None => {
                let mut file = std::fs::OpenOptions::new()
                    .write(true)
                    .open(super::PM_QOS_DEVICE)?;
                write(&mut file, us)?;
                *held = Some(Held { file, us, holders: 1 });
            }
        }
        Ok(())
    }

    pub(super) fn release() {
        let mut held = HELD.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some(h) = held.as_mut() {
            // One release per hold (`leave_realtime` once per `setup_realtime`); a stray one
            // must not wrap the count and keep the request for ever.
            h.holders = h.holders.saturating_sub(1);
            if h.holders == 0 {
                // Closing the file withdraws the request.
                *held = None;
            }
        }
    }

    /// The limit held now, if any (for the tests).
    #[cfg(test)]
    pub(super) fn held() -> Option<(i32, usize)> {
        HELD.lock()
            .unwrap_or_else(PoisonError::into_inner)
            .as_ref()
            .map(|h| (h.us, h.holders))
    }
}

/// Returns the calling thread to SCHED_OTHER if [`setup_realtime`] gave it SCHED_FIFO (what runs
/// after the loop — the summary, closing the log — has no deadline), and withdraws its share of
/// the idle-latency request. Once per [`setup_realtime`].
#[allow(unsafe_code)]
pub fn leave_realtime(rep: &RtReport) {
    if rep.cpu_dma_latency_us.is_some() {
        pm_qos::release();
    }
    if rep.fifo_priority.is_some() {
        let param = libc::sched_param { sched_priority: 0 };
        // SAFETY: a valid sched_param for the call's duration; pid 0 is the calling thread.
        let _ = unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &param) };
    }
}

/// Puts the thread `thread` (a pthread of this process) on SCHED_FIFO at `prio`.
///
/// # Errors
/// The OS refusal (`PermissionDenied` without CAP_SYS_NICE or an rtprio limit), or
/// `InvalidInput` for a priority outside 1..=99.
#[allow(unsafe_code)]
pub fn set_thread_fifo(thread: libc::pthread_t, prio: i32) -> Result<(), std::io::Error> {
    check_priority(prio)?;
    let param = libc::sched_param { sched_priority: prio };
    // SAFETY: `thread` is a live pthread of this process (the caller holds its JoinHandle) and
    // `param` is valid for the call.
    let rc = unsafe { libc::pthread_setschedparam(thread, libc::SCHED_FIFO, &param) };
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::from_raw_os_error(rc))
    }
}

/// How often a thread gave up its CPU: `voluntary` when it waited for something (a sleep, a
/// blocking read, a lock), `involuntary` when something else took the CPU (a higher-priority
/// thread, the kernel). A loop that blocks only in its sleep switches voluntarily at most once
/// per tick; more is a tick waiting on something. Neither count sees a hypervisor taking the
/// whole virtual CPU away (steal), which is invisible to the guest's scheduler.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ContextSwitches {
    /// The thread waited (`ru_nvcsw`).
    pub voluntary: u64,
    /// The thread was preempted (`ru_nivcsw`).
    pub involuntary: u64,
}

impl ContextSwitches {
    /// The switches since `earlier` (a snapshot of the same thread).
    pub fn since(self, earlier: Self) -> Self {
        Self {
            voluntary: self.voluntary.saturating_sub(earlier.voluntary),
            involuntary: self.involuntary.saturating_sub(earlier.involuntary),
        }
    }
}

/// The calling thread's context switches so far (`getrusage(RUSAGE_THREAD)`), or `None` where
/// the kernel does not say.
pub fn thread_switches() -> Option<ContextSwitches> {
    use nix::sys::resource::{getrusage, UsageWho};
    let ru = getrusage(UsageWho::RUSAGE_THREAD).ok()?;
    Some(ContextSwitches {
        voluntary: u64::try_from(ru.voluntary_context_switches()).unwrap_or(0),
        involuntary: u64::try_from(ru.involuntary_context_switches()).unwrap_or(0),
    })
}

/// The calling thread's scheduling policy and priority (`libc::SCHED_*`).
#[allow(unsafe_code)]
pub fn current_scheduling() -> (i32, i32) {
    let mut param = libc::sched_param { sched_priority: 0 };
    // SAFETY: pid 0 is the calling thread; `param` is valid for writing.
    let policy = unsafe { libc::sched_getscheduler(0) };
    let _ = unsafe { libc::sched_getparam(0, &mut param) };
    (policy, param.sched_priority)
}

fn check_priority(prio: i32) -> Result<(), std::io::Error> {
    if (1..=99).contains(&prio) {
        Ok(())
    } else {
        Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!("priority {prio} is not in 1..=99"),
        ))
    }
}

#[allow(unsafe_code)]
fn set_fifo(prio: i32) -> Result<(), std::io::Error> {
    check_priority(prio)?;
    let param = libc::sched_param { sched_priority: prio };
    // SAFETY: `param` is a valid, initialized sched_param that outlives the call; pid 0 is the
    // calling thread. nix has no wrapper for sched_setscheduler.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_thread_that_sleeps_switches_voluntarily_and_one_that_computes_does_not() {
        std::thread::spawn(|| {
            let a = thread_switches().unwrap();
            for _ in 0..5 {
                sleep_until(now_ns() + 200_000);
            }
            let b = thread_switches().unwrap();
            assert!(b.since(a).voluntary >= 5, "{:?}", b.since(a));
            // Pure computation (and reading the clock) never waits.
            let mut x = 1u64;
            for _ in 0..1_000_000 {
                x = std::hint::black_box(x.wrapping_mul(3).wrapping_add(now_ns() & 1));
            }
            let c = thread_switches().unwrap();
            assert_eq!(c.since(b).voluntary, 0, "{:?}", c.since(b));
            // `since` an impossible later snapshot saturates rather than wrapping.
            assert_eq!(a.since(c), ContextSwitches::default());
        })
        .join()
        .unwrap();
    }

    #[test]
    fn histogram_quantiles_are_exact_at_bin_resolution() {
        let mut h = Histogram::new();
        for us in 1..=1000u64 {
            h.record(us * 1000 - 500);
        }
        let s = h.summary();
        assert_eq!(s.count, 1000);
        assert_eq!(s.p50_us, 500.0);
        assert_eq!(s.p99_us, 990.0);
        assert_eq!(s.p999_us, 999.0);
        assert!((s.max_us - 999.5).abs() < 1e-9);
        assert!((s.mean_us - 500.0).abs() < 1e-9);
        // Beyond the range: overflow bin, exact max.
        h.record(80_000_000);
        assert_eq!(h.summary().max_us, 80_000.0);
        assert_eq!(Histogram::new().summary(), LatencySummary::default());

        // The bins that hold samples, in order, with every sample: 1000 bins of one (the
        // samples at 0.5, 1.5, … 999.5 µs) and the overflow bin.
        let bins = h.bins();
        assert_eq!(bins.len(), 1001);
        assert_eq!(bins[0], (0, 1));
        assert_eq!(bins[999], (999, 1));
        assert_eq!(bins[1000], (Histogram::MAX_US as u32, 1));
        assert_eq!(bins.iter().map(|&(_, n)| u64::from(n)).sum::<u64>(), h.count());
        assert!(Histogram::new().bins().is_empty());
    }

    #[test]
    fn ticker_keeps_absolute_deadlines_and_skips_after_an_overrun() {
        let mut t = Ticker::new(Duration::from_millis(1));
        let a = t.wait();
        assert_eq!(a.index, 1);
        // Stall for 3.5 periods: the next wake serves deadline 2, which is ≥ 2 periods late.
        std::thread::sleep(Duration::from_micros(3500));
        let b = t.wait();
        assert_eq!(b.index, 2);
        assert!(b.skipped >= 2, "{b:?}");
        assert_eq!(t.overruns(), 1);
        // Afterwards the deadlines are again on the original grid: wake >= start + index * period.
        let c = t.wait();
        assert!(c.index > b.index + b.skipped);
        assert!(c.now_ns >= t.start_ns + c.index * t.period_ns);
    }

    #[test]
    fn realtime_requests_degrade_to_warnings() {
        let rep = setup_realtime(RtOptions {
            fifo_priority: Some(200),
            mlockall: false,
            cpu: Some(100_000),
            cpu_dma_latency_us: Some(-1),
        });
        assert!(rep.requested);
        assert_eq!(rep.fifo_priority, None);
        assert_eq!(rep.cpu, None);
        assert_eq!(rep.cpu_dma_latency_us, None);
        assert_eq!(rep.warnings.len(), 3, "{:?}", rep.warnings);
        assert!(
            rep.warnings[2].contains("-1 us is negative"),
            "{:?}",
            rep.warnings
        );
    }

    /// The idle-latency request is the process's: shared by its loops, the lowest limit kept,
    /// withdrawn when the last one leaves. Where the device cannot be written (no root, a
    /// container without it) each request is a warning instead, which this checks too.
    #[test]
    fn the_idle_latency_request_is_held_until_the_last_loop_leaves() {
        let only = |us| RtOptions {
            cpu_dma_latency_us: Some(us),
            ..RtOptions::off()
        };
        let a = setup_realtime(only(20));
        if a.cpu_dma_latency_us.is_none() {
            assert!(a.warnings[0].contains(PM_QOS_DEVICE), "{:?}", a.warnings);
            assert_eq!(pm_qos::held(), None);
            return;
        }
        assert_eq!(pm_qos::held(), Some((20, 1)));
        let b = setup_realtime(only(0));
        assert_eq!(b.cpu_dma_latency_us, Some(0));
        assert_eq!(pm_qos::held(), Some((0, 2)));
        // The kernel says what it holds: the lowest request of all its holders (this one, or
        // another program's lower... there is none lower than 0).
        let mut now = [0u8; 4];
        std::io::Read::read_exact(&mut std::fs::File::open(PM_QOS_DEVICE).unwrap(), &mut now).unwrap();
        assert_eq!(i32::from_ne_bytes(now), 0);
        leave_realtime(&a);
        assert_eq!(pm_qos::held(), Some((0, 1)));
        leave_realtime(&b);
        assert_eq!(pm_qos::held(), None);
    }
}
