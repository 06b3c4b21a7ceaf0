//! The threads: the robot in real time behind a pseudo-terminal.
//!
//! - **device** reads the host's bytes from the pty master (poll with a short timeout, so it sees
//!   the stop flag), and under the lock brings the plant up to the wall clock and feeds the
//!   [`Device`], which queues the lines to answer with their due times;
//! - **writer** writes each queued line when it is due (the reply latency), in due order, without
//!   ever blocking: when the host does not read and the pty buffer fills, everything unread is
//!   flushed and counted, so a stalled or absent client can neither hang the robot nor make it
//!   hoard memory, and a client that reopens the port starts from a short backlog. The lines
//!   wait in one bounded [`Outbox`] (`output_queue` answers; when full the oldest is dropped and
//!   counted), so a host that sends faster than the robot answers costs dropped answers, never
//!   memory, and a stop never waits for a backlog;
//! - **plant** integrates the plant up to the wall clock every millisecond (absolute deadlines)
//!   and applies the motors' command timeouts, so the plant runs smoothly between commands.
//!
//! An injected bus disconnect ([`super::faults`], checked by the plant thread) unplugs the adapter:
//! see `Shared::unplug`.
//!
//! The pty keeps a slave handle open ([`Pty`]), so a client closing the port is not a hang-up:
//! the robot goes on walking (or standing held) and the next client finds it as it is.

use std::fs::{File, OpenOptions};
use std::io::{self, Read, Write};
use std::os::fd::{AsFd, AsRawFd, RawFd};
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::Receiver;
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant};

use nix::fcntl::{fcntl, FcntlArg, OFlag};
use nix::poll::{poll, PollFd, PollFlags, PollTimeout};
use nix::sys::termios::{tcflush, FlushArg};

use crate::pty::Pty;

use super::clock::RealTimePlant;
use super::config::{VirtualBus, VirtualRobotConfig};
use super::device::{Device, Output};
use super::dxl_device::{DxlDevice, DxlOutput};
use super::error::ConfigError;
pub use super::error::VirtualRobotError;
use super::outbox::{Due, Outbox};
use super::plant::Plant;
use super::tap::{FootSample, TapClock, TapSender};
use super::truth::{IoCounters, Truth};

/// How long a thread waits before looking at the stop flag again, ms.
const POLL_MS: u16 = 20;
/// The plant thread's period.
const PLANT_PERIOD: Duration = Duration::from_millis(1);

fn io_err(what: &'static str) -> impl FnOnce(io::Error) -> VirtualRobotError {
    move |source| VirtualRobotError::Io { what, source }
}

/// The plant and the device, under one lock: every command sees the plant at its arrival.
struct Core {
    rt: RealTimePlant,
    device: Device,
    /// `bus = "dynamixel"`: the servos own the pty and `device` stays idle.
    dxl: Option<DxlDevice>,
}

#[derive(Default)]
struct AtomicIo {
    read_bytes: AtomicU64,
    written_bytes: AtomicU64,
    dropped_bytes: AtomicU64,
    overflows: AtomicU64,
    errors: AtomicU64,
    /// When the host's bytes last arrived, µs since spawn (0: never).
    last_read_us: AtomicU64,
    /// The last gap in the host's bytes longer than [`LONG_INPUT_GAP_US`]: when it ended and
    /// how long it was, µs.
    long_gap_end_us: AtomicU64,
    long_gap_us: AtomicU64,
}

/// A gap in the host's bytes worth recording: a host on a 1 ms loop that writes nothing the
/// robot hears for this long was either stopped itself, or its bytes were held up on the robot's
/// side of the wire (the pty's kernel path, the device thread not running).
const LONG_INPUT_GAP_US: u64 = 20_000;

impl AtomicIo {
    fn snapshot(&self) -> IoCounters {
        let get = |a: &AtomicU64| a.load(Ordering::Relaxed);
        IoCounters {
            read_bytes: get(&self.read_bytes),
            written_bytes: get(&self.written_bytes),
            dropped_bytes: get(&self.dropped_bytes),
            overflows: get(&self.overflows),
            errors: get(&self.errors),
            last_long_input_gap: match get(&self.long_gap_us) {
                0 => None,
                gap => Some((get(&self.long_gap_end_us) as f64 * 1e-6, gap as f64 * 1e-6)),
            },
            ..IoCounters::default()
        }
    }

    /// Notes that host bytes arrived at `now_us`.
    fn input_at(&self, now_us: u64) {
        let last = self.last_read_us.swap(now_us, Ordering::Relaxed);
        if last > 0 && now_us - last > LONG_INPUT_GAP_US {
            self.long_gap_end_us.store(now_us, Ordering::Relaxed);
            self.long_gap_us.store(now_us - last, Ordering::Relaxed);
        }
    }

    fn add(a: &AtomicU64, n: usize) {
        a.fetch_add(n as u64, Ordering::Relaxed);
    }
}

struct Shared {
    core: Mutex<Core>,
    /// The answers waiting to be written (taken after `core` when both are held).
    outbox: Mutex<Outbox<Line>>,
    /// Wakes the writer when an answer is queued, or at the stop.
    queued: Condvar,
    stop: AtomicBool,
    start: Instant,
    /// `CLOCK_MONOTONIC` at `start`, ns ([`crate::rt::now_ns`]).
    start_ns: u64,
    io: AtomicIo,
    /// The truth tap's sending end ([`super::tap`]).
    tap: TapSender,
    /// Every descriptor of the pty master (the handle's and the two threads'), for
    /// [`Shared::unplug`].
    masters: [RawFd; 3],
}

impl Shared {
    /// Wall time, s since spawn.
    fn now(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    fn now_us(&self) -> u64 {
        self.start.elapsed().as_micros() as u64
    }

    fn lock(&self) -> MutexGuard<'_, Core> {
        // No code under the lock panics; if some did, the data is still consistent enough to
        // report and stop.
        self.core.lock().unwrap_or_else(PoisonError::into_inner)
    }

    fn outbox(&self) -> MutexGuard<'_, Outbox<Line>> {
        self.outbox.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// The pty counters with the outbox's.
    fn io(&self) -> IoCounters {
        let mut io = self.io.snapshot();
        let q = self.outbox().stats();
        io.queue_capacity = q.capacity;
        io.queue_peak = q.peak;
        io.queue_dropped = q.dropped;
        io
    }

    fn stopping(&self) -> bool {
        self.stop.load(Ordering::Acquire)
    }

    /// Unplugs the adapter (an injected bus disconnect, [`super::faults`]): every descriptor of
    /// the pty master is replaced by one of `/dev/null` with `dup2`, so the master closes and the
    /// client's port hangs up (EOF/EIO), while the threads keep valid descriptors — reading EOF,
    /// writing into nothing. Closing the numbers instead could let an unrelated `open` reuse one
    /// under a running thread.
    #[allow(unsafe_code)]
    fn unplug(&self) {
        let Ok(null) = OpenOptions::new().read(true).write(true).open("/dev/null") else {
            AtomicIo::add(&self.io.errors, 1);
            return;
        };
        for &fd in &self.masters {
            // SAFETY: `fd` stays open while the threads run (the handle closes the pty only
            // after joining them), and dup2 onto an open descriptor replaces it atomically.
            if unsafe { libc::dup2(null.as_raw_fd(), fd) } < 0 {
                AtomicIo::add(&self.io.errors, 1);
            }
        }
    }
}

/// The virtual robot: see the [module docs](super).
#[derive(Debug, Clone, Copy)]
pub struct VirtualRobot;

impl VirtualRobot {
    /// Validates `cfg`, opens a pty and starts the threads. The robot is held in its initial
    /// pose until its motors are enabled and commanded.
    ///
    /// # Errors
    /// [`VirtualRobotError::Config`] for a refused configuration, [`VirtualRobotError::Io`]
    /// when no pty or thread can be had.
    pub fn spawn(cfg: VirtualRobotConfig) -> Result<VirtualRobotHandle, VirtualRobotError> {
        cfg.validate()?;
        let plant = Plant::new(&cfg.plant_config()).map_err(ConfigError::plant)?;
        let pty = Pty::open().map_err(io_err("opening a pty"))?;
        let reader = pty
            .try_clone_master()
            .map_err(io_err("duplicating the pty master"))?;
        let writer = pty
            .try_clone_master()
            .map_err(io_err("duplicating the pty master"))?;
        // One open file description: non-blocking for both threads.
        let flags =
            fcntl(reader.as_fd(), FcntlArg::F_GETFL).map_err(|e| io_err("reading pty flags")(e.into()))?;
        let flags = OFlag::from_bits_truncate(flags) | OFlag::O_NONBLOCK;
        fcntl(reader.as_fd(), FcntlArg::F_SETFL(flags))
            .map_err(|e| io_err("setting O_NONBLOCK")(e.into()))?;
        // A slave handle of our own, only to discard output the client never read (tcflush on
        // the master alone leaves the slave's line buffer full).
        let flusher = OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(libc::O_NOCTTY | libc::O_NONBLOCK)
            .open(pty.path())
            .map_err(io_err("opening the pty slave"))?;

        let (tap, truth_rx) = TapSender::new();
        let shared = Arc::new(Shared {
            core: Mutex::new(Core {
                rt: RealTimePlant::new(plant),
                device: Device::new(&cfg),
                dxl: (cfg.bus == VirtualBus::Dynamixel).then(|| DxlDevice::new(&cfg)),
            }),
            outbox: Mutex::new(Outbox::new(cfg.output_queue)),
            queued: Condvar::new(),
            stop: AtomicBool::new(false),
            start: Instant::now(),
            start_ns: crate::rt::now_ns(),
            io: AtomicIo::default(),
            tap,
            masters: [pty.master().as_raw_fd(), reader.as_raw_fd(), writer.as_raw_fd()],
        });
        let mut handle = VirtualRobotHandle {
            shared: Arc::clone(&shared),
            threads: Vec::with_capacity(3),
            path: pty.path().to_path_buf(),
            pty: Some(pty),
            config: cfg,
            rt: Ok(None),
            truth_rx: Some(truth_rx),
        };
        // On an error the handle's Drop stops and joins the threads already started.
        let s = Arc::clone(&shared);
        handle.spawn_thread("vr-device", move || device_loop(&s, &reader))?;
        let s = Arc::clone(&shared);
        handle.spawn_thread("vr-writer", move || writer_loop(&s, &writer, &flusher))?;
        let s = shared;
        handle.spawn_thread("vr-plant", move || plant_loop(&s))?;
        handle.rt = handle.raise_priority();
        Ok(handle)
    }
}

/// A running virtual robot. Dropping it stops and joins its threads, as [`Self::stop`] does.
#[derive(Debug)]
pub struct VirtualRobotHandle {
    shared: Arc<Shared>,
    threads: Vec<JoinHandle<()>>,
    path: PathBuf,
    /// Closed only after the threads are joined.
    pty: Option<Pty>,
    config: VirtualRobotConfig,
    /// The threads' SCHED_FIFO priority, or why it was refused.
    rt: Result<Option<i32>, String>,
    /// The truth tap's receiver until [`Self::take_truth_tap`].
    truth_rx: Option<Receiver<FootSample>>,
}

impl std::fmt::Debug for Shared {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Shared")
            .field("start", &self.start)
            .finish_non_exhaustive()
    }
}

impl VirtualRobotHandle {
    fn spawn_thread(
        &mut self,
        name: &str,
        body: impl FnOnce() + Send + 'static,
    ) -> Result<(), VirtualRobotError> {
        let t = thread::Builder::new()
            .name(name.to_string())
            .spawn(body)
            .map_err(io_err("starting a thread"))?;
        self.threads.push(t);
        Ok(())
    }

    /// Puts every thread on SCHED_FIFO at the configured priority (module docs of
    /// [`super`]), stopping at the first refusal (the permission is the same for every thread).
    fn raise_priority(&self) -> Result<Option<i32>, String> {
        use std::os::unix::thread::JoinHandleExt as _;
        let prio = self.config.fifo_priority;
        if prio == 0 {
            return Ok(None);
        }
        for t in &self.threads {
            crate::rt::set_thread_fifo(t.as_pthread_t(), prio).map_err(|e| {
                format!(
                    "SCHED_FIFO priority {prio} for its threads not granted ({e}); they run on \
                     SCHED_OTHER and a busy machine can starve them; {}",
                    crate::rt::HOW_TO_GRANT
                )
            })?;
        }
        Ok(Some(prio))
    }

    /// The priority its threads run at (`None`: SCHED_OTHER as configured), or why the
    /// configured one was refused.
    pub fn realtime(&self) -> Result<Option<i32>, String> {
        self.rt.clone()
    }

    /// The pty slave's path (`/dev/pts/N`): open it as the serial port of an SLCAN adapter.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The configuration it runs with.
    pub fn config(&self) -> &VirtualRobotConfig {
        &self.config
    }

    /// A snapshot of the ground truth, with the plant brought up to the wall clock first.
    pub fn truth(&self) -> Truth {
        let mut core = self.shared.lock();
        let now = self.shared.now();
        core.rt.catch_up(now);
        let mut truth = Truth::capture(now, &core.rt, &core.device, self.shared.io());
        if let Some(dxl) = &core.dxl {
            dxl.amend(&mut truth);
        }
        truth
    }

    /// The truth tap ([`super::tap`]): a [`FootSample`] every
    /// [`super::tap::TRUTH_EVERY`] of plant time from now on, in a bounded channel the robot
    /// never waits for. The first call turns the tap on and returns its receiver; later calls
    /// return `None`.
    pub fn take_truth_tap(&mut self) -> Option<Receiver<FootSample>> {
        let rx = self.truth_rx.take()?;
        self.shared.tap.turn_on();
        Some(rx)
    }

    /// The truth tap's `(sent, dropped)` samples so far.
    pub fn truth_tap_stats(&self) -> (u64, u64) {
        self.shared.tap.stats()
    }

    /// Whether all threads are still running (false after [`Self::stop`], or if one ended).
    pub fn is_running(&self) -> bool {
        !self.threads.is_empty() && self.threads.iter().all(|t| !t.is_finished())
    }

    /// Stops the threads, joins them, closes the pty and returns the final truth.
    pub fn stop(mut self) -> Truth {
        self.shutdown();
        self.truth()
    }

    fn shutdown(&mut self) {
        self.shared.stop.store(true, Ordering::Release);
        self.shared.queued.notify_all();
        for t in self.threads.drain(..) {
            // A thread that panicked has nothing left to clean up.
            let _ = t.join();
        }
        self.pty = None;
    }
}

impl Drop for VirtualRobotHandle {
    fn drop(&mut self) {
        self.shutdown();
    }
}

fn device_loop(shared: &Shared, master: &File) {
    let mut buf = [0u8; 1024];
    while !shared.stopping() {
        let mut fds = [PollFd::new(master.as_fd(), PollFlags::POLLIN)];
        let revents = match poll(&mut fds, PollTimeout::from(POLL_MS)) {
            Ok(n) if n > 0 => fds[0].revents().unwrap_or(PollFlags::empty()),
            _ => continue,
        };
        if !revents.contains(PollFlags::POLLIN) {
            // POLLHUP without data (no slave open; cannot happen while the pty holds one):
            // wait instead of spinning.
            thread::sleep(Duration::from_millis(u64::from(POLL_MS)));
            continue;
        }
        match (&*master).read(&mut buf) {
            Ok(0) => thread::sleep(Duration::from_millis(u64::from(POLL_MS))),
            Ok(n) => {
                AtomicIo::add(&shared.io.read_bytes, n);
                shared.io.input_at(shared.now_us().max(1));
                let mut core = shared.lock();
                let now = shared.now();
                let Core { rt, device, dxl } = &mut *core;
                // The outbox is locked per answer, not per feed, so the writer is never held
                // up behind the plant's catch-up.
                match dxl {
                    Some(dxl) => dxl.feed(&buf[..n], now, rt, &mut |o| shared.outbox().push(Line::Dxl(o))),
                    None => device.feed(&buf[..n], now, rt, &mut |o| shared.outbox().push(Line::Slcan(o))),
                }
                drop(core);
                shared.queued.notify_one();
            }
            Err(e) if matches!(e.kind(), io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted) => {}
            Err(_) => {
                AtomicIo::add(&shared.io.errors, 1);
                thread::sleep(Duration::from_millis(u64::from(POLL_MS)));
            }
        }
    }
}

/// What the device thread queues for the writer: an SLCAN line or a DYNAMIXEL status packet.
enum Line {
    Slcan(Output),
    Dxl(DxlOutput),
}

impl Due for Line {
    fn due_us(&self) -> u64 {
        match self {
            Self::Slcan(o) => o.due_us,
            Self::Dxl(o) => o.due_us,
        }
    }
}

impl Line {
    fn bytes(&self) -> &[u8] {
        match self {
            Self::Slcan(o) => o.bytes(),
            Self::Dxl(o) => o.bytes(),
        }
    }
}

/// Writes each answer when it is due; looks at the stop flag between any two writes, so a stop
/// is answered within one write (or `POLL_MS`), however long the queue.
fn writer_loop(shared: &Shared, master: &File, flusher: &File) {
    let mut outbox = shared.outbox();
    while !shared.stopping() {
        let now = shared.now_us();
        if let Some(line) = outbox.pop_due(now) {
            // The device thread may queue more while this one is written.
            drop(outbox);
            write_line(shared, master, flusher, line.bytes());
            outbox = shared.outbox();
            continue;
        }
        let wait_us = outbox
            .next_due()
            .map_or(u64::MAX, |due| due.saturating_sub(now))
            .min(u64::from(POLL_MS) * 1000);
        outbox = shared
            .queued
            .wait_timeout(outbox, Duration::from_micros(wait_us))
            .unwrap_or_else(PoisonError::into_inner)
            .0;
    }
}

/// Writes one line without blocking; when the pty buffer is full, discards all output the client
/// has not read and writes the line into the emptied buffer.
fn write_line(shared: &Shared, master: &File, flusher: &File, line: &[u8]) {
    for attempt in 0..2 {
        match (&*master).write(line) {
            Ok(n) if n == line.len() => {
                AtomicIo::add(&shared.io.written_bytes, n);
                return;
            }
            Ok(_) | Err(_) if attempt == 0 => {
                // Full (or partial: the head of this line is discarded with the rest).
                AtomicIo::add(&shared.io.overflows, 1);
                let _ = tcflush(master.as_fd(), FlushArg::TCOFLUSH);
                let _ = tcflush(flusher.as_fd(), FlushArg::TCIFLUSH);
            }
            Ok(n) => {
                AtomicIo::add(&shared.io.written_bytes, n);
                AtomicIo::add(&shared.io.dropped_bytes, line.len() - n);
                return;
            }
            Err(e) => {
                if e.kind() != io::ErrorKind::WouldBlock {
                    AtomicIo::add(&shared.io.errors, 1);
                }
                AtomicIo::add(&shared.io.dropped_bytes, line.len());
                return;
            }
        }
    }
}

fn plant_loop(shared: &Shared) {
    let mut deadline = Instant::now();
    let mut tap_clock = TapClock::default();
    while !shared.stopping() {
        let (unplug, sample) = {
            let mut core = shared.lock();
            let now = shared.now();
            let Core { rt, device, dxl } = &mut *core;
            let unplug = match dxl {
                Some(dxl) => {
                    dxl.tick(now, rt);
                    dxl.disconnect_due(rt)
                }
                None => {
                    device.tick(now, rt);
                    device.disconnect_due(rt)
                }
            };
            // The truth tap, sampled under the lock (a copy of a few numbers), sent after it.
            let plant = rt.plant();
            let sample = (shared.tap.is_on() && plant.is_released() && tap_clock.due(plant.t())).then(|| {
                // The monotonic time of this plant state: its wall time since spawn is the
                // release's plus the plant time.
                let wall = (rt.epoch() + plant.t()).max(0.0);
                FootSample::capture(plant, shared.start_ns + (wall * 1e9).round() as u64)
            });
            (unplug, sample)
        };
        if let Some(s) = sample {
            shared.tap.send(s);
        }
        if unplug {
            shared.unplug();
        }
        // Absolute deadlines; after an overrun, skip to the next one instead of bunching.
        deadline += PLANT_PERIOD;
        let now = Instant::now();
        if deadline < now {
            deadline = now;
        }
        thread::sleep(deadline - now);
    }
}
