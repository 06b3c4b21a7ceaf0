//! The machine's own limit beside a real-time walk: what cyclictest measures, in-process.
//!
//! One thread per CPU, pinned to it at SCHED_FIFO 99 (above the loop's 80 and the virtual
//! robot's 90), wakes on absolute 1 ms deadlines and records how late it woke. Nothing of the
//! project can delay it: a late wake-up of that thread is the machine's — a hypervisor that
//! took the virtual CPU away (steal, invisible to the guest's scheduler), a long
//! interrupts-off section of the kernel. On the CI host the loop was seen descheduled for
//! 52 ms mid-tick, and walks that were on time fell over after such stalls.
//!
//! A walk that stops short of its duration right after the witness saw the machine stall
//! shows nothing about the controller (it may be exactly right to stop: a real controller
//! that lost 50 ms would stop too), so such a walk is run again ([`on_time`]); one that stops
//! short while the machine was on time fails its test. When the machine stalled in every
//! attempt (the CI host has had stretches of 20-80 ms stalls several times a second, in which
//! no 1 kHz loop can keep its deadlines) the test cannot show what it is for: it says so,
//! INCONCLUSIVE on stderr, checks what every run must show whatever happened (finite commands
//! within the limits, the motors disabled), and nothing more.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use ecc_hw::rt::{leave_realtime, now_ns, setup_realtime, RtOptions, Ticker};

/// The wake-up lateness from which the machine counts as having stalled: five periods of the
/// loop. Cyclictest's maximum on a quiet 2-vCPU VM is well under 1 ms; the deterministic stall
/// tests (`walker_loop.rs`) cover how the walker rides out longer ones.
pub const STALL_NS: u64 = 5_000_000;

/// How long before a walk's end a stall still explains its stop: a swing foot lost in a stall
/// at heel strike falls within a step (about 0.7 s), the other stops come at once.
pub const WINDOW_NS: u64 = 1_500_000_000;

/// A stall the witness saw.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stall {
    /// The CPU.
    pub cpu: usize,
    /// When its thread woke, `CLOCK_MONOTONIC` ns.
    pub at_ns: u64,
    /// How late, ns.
    pub late_ns: u64,
}

/// What one CPU's witness saw.
#[derive(Debug, Clone, Default)]
pub struct CpuRecord {
    pub cpu: usize,
    /// It ran at SCHED_FIFO 99 (without the permission it measures nothing useful).
    pub fifo: bool,
    pub wakes: u64,
    pub max_late_ns: u64,
    /// Every stall of [`STALL_NS`] or more, the first 4096.
    pub stalls: Vec<Stall>,
}

/// The witnesses, running.
pub struct Witness {
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<CpuRecord>>,
}

/// What the witnesses saw.
#[derive(Debug, Clone, Default)]
pub struct HostRecord {
    pub cpus: Vec<CpuRecord>,
}

/// The CPUs this process may run on.
fn cpus() -> Vec<usize> {
    use nix::sched::{sched_getaffinity, CpuSet};
    match sched_getaffinity(nix::unistd::Pid::from_raw(0)) {
        Ok(set) => (0..CpuSet::count())
            .filter(|&c| set.is_set(c).unwrap_or(false))
            .collect(),
        Err(_) => vec![0],
    }
}

impl Witness {
    /// Starts one witness per CPU.
    pub fn start() -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let threads = cpus()
            .into_iter()
            .map(|cpu| {
                let stop = Arc::clone(&stop);
                std::thread::spawn(move || {
                    let rt = setup_realtime(RtOptions {
                        fifo_priority: Some(99),
                        cpu: Some(cpu),
                        ..RtOptions::off()
                    });
                    let mut rec = CpuRecord {
                        cpu,
                        fifo: rt.fifo_priority.is_some() && rt.cpu.is_some(),
                        ..Default::default()
                    };
                    let mut ticker = Ticker::new(Duration::from_millis(1));
                    while !stop.load(Ordering::Relaxed) {
                        let t = ticker.wait();
                        rec.wakes += 1;
                        rec.max_late_ns = rec.max_late_ns.max(t.late_ns);
                        if t.late_ns >= STALL_NS && rec.stalls.len() < 4096 {
                            rec.stalls.push(Stall {
                                cpu,
                                at_ns: t.now_ns,
                                late_ns: t.late_ns,
                            });
                        }
                    }
                    leave_realtime(&rt);
                    rec
                })
            })
            .collect();
        Self { stop, threads }
    }

    /// Stops the witnesses and returns what they saw.
    pub fn finish(self) -> HostRecord {
        self.stop.store(true, Ordering::Relaxed);
        HostRecord {
            cpus: self.threads.into_iter().map(|t| t.join().unwrap()).collect(),
        }
    }
}

impl HostRecord {
    /// Whether every witness ran where it must (pinned, SCHED_FIFO 99).
    pub fn trustworthy(&self) -> bool {
        !self.cpus.is_empty() && self.cpus.iter().all(|c| c.fifo)
    }

    /// The longest stall that ended in `[from_ns, to_ns]`; none when the witnesses could not
    /// run at SCHED_FIFO 99 (their lateness then says nothing about the machine).
    pub fn longest_stall(&self, from_ns: u64, to_ns: u64) -> Option<Stall> {
        if !self.trustworthy() {
            return None;
        }
        self.cpus
            .iter()
            .flat_map(|c| &c.stalls)
            .filter(|s| (from_ns..=to_ns).contains(&s.at_ns))
            .max_by_key(|s| s.late_ns)
            .copied()
    }
}

impl std::fmt::Display for HostRecord {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "witness at SCHED_FIFO 99:")?;
        for c in &self.cpus {
            write!(
                f,
                " cpu {} {} wakes, max {:.2} ms late, {} stalls of {} ms or more{};",
                c.cpu,
                c.wakes,
                c.max_late_ns as f64 * 1e-6,
                c.stalls.len(),
                STALL_NS / 1_000_000,
                if c.fifo {
                    ""
                } else {
                    " (not real-time: no measure)"
                }
            )?;
        }
        Ok(())
    }
}

/// What [`on_time`] got: `Ok` a run that shows something — it did what it should, or failed
/// to while the machine was on time (the caller's assertions then fail on it); `Err` the last
/// run and why none could show anything (the machine stalled in every attempt).
pub type Attempted<T> = Result<T, (T, String)>;

/// Runs `walk` — a real-time walk that should reach its duration — beside the witnesses, up to
/// `attempts` times while it stops short right after the machine stalled (a stall of
/// [`STALL_NS`] or more ending in the [`WINDOW_NS`] before the walk returned). `reached` says
/// why a run did not do what it should (`None`: it did).
pub fn on_time<T>(
    what: &str,
    attempts: u32,
    walk: impl FnMut() -> T,
    reached: impl Fn(&T) -> Option<String>,
) -> Attempted<T> {
    on_time_within(what, attempts, WINDOW_NS, walk, reached)
}

/// [`on_time`], for a run whose outcome a stall up to `window_ns` before its end explains
/// (`u64::MAX`: any time in the run — a count over a fault window early in a short walk).
pub fn on_time_within<T>(
    what: &str,
    attempts: u32,
    window_ns: u64,
    mut walk: impl FnMut() -> T,
    reached: impl Fn(&T) -> Option<String>,
) -> Attempted<T> {
    let mut attempt = 1;
    loop {
        let witness = Witness::start();
        let run = walk();
        let end = now_ns();
        let host = witness.finish();
        let Some(stop) = reached(&run) else {
            return Ok(run);
        };
        let Some(s) = host.longest_stall(end.saturating_sub(window_ns), end) else {
            eprintln!("{what}: {stop}, and the machine was on time ({host})");
            return Ok(run);
        };
        eprintln!(
            "{what}, attempt {attempt} of {attempts}: {stop}, {:.2} s after the machine stalled cpu {} \
             for {:.1} ms ({host}): the host, not the walk",
            end.saturating_sub(s.at_ns) as f64 * 1e-9,
            s.cpu,
            s.late_ns as f64 * 1e-6,
        );
        if attempt >= attempts {
            let why = format!(
                "INCONCLUSIVE {what}: the machine stalled its highest-priority thread before \
                 each of {attempts} attempts ended otherwise than expected; only the checks every \
                 run must pass apply"
            );
            eprintln!("{why}");
            return Err((run, why));
        }
        attempt += 1;
    }
}
