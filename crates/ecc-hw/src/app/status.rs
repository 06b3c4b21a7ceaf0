//! The live status line: on a terminal, `ecc-controller` redraws one line on stderr a few times
//! per second — time, steps, speed, energy, the ZMP's margin to the sole's edges, the wake-up
//! latency's p99 so far, faults — so that the person running it sees the walk while it walks.
//!
//! The loop thread only hands each tick's record to a bounded channel with `try_send` (as it
//! does for the log): a status thread that falls behind — a terminal held by flow control
//! (Ctrl-S) blocks its writes — makes the channel fill, and the loop drops the records (counted)
//! instead of waiting. Everything else (the ZMP, the energy, the latency histogram, the
//! formatting) happens on the status thread, at normal priority.

use std::io::Write;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use ecc_core::contact::contact;
use ecc_core::model::compass::CompassModel;

use crate::rt::Histogram;
use crate::runner::TickRecord;
use crate::walker::SoleConfig;

/// Records waiting for the status thread: a quarter of a second of ticks at 1 kHz. A full
/// channel drops records (counted), never blocks the loop.
const CAPACITY: usize = 256;
/// Redraws per second.
const REDRAW: Duration = Duration::from_millis(250);
/// Erase the line the cursor is on and return to its start (VT100: CR, `ESC [ 2 K`).
const CLEAR: &str = "\r\x1b[2K";

/// What the status line knows of the run besides the ticks.
#[derive(Debug, Clone, Copy)]
pub struct StatusContext {
    /// The walker's nominal model (energy, ZMP).
    pub model: CompassModel,
    /// The sole the walker counts on (the ZMP margin is to its edges).
    pub sole: SoleConfig,
    /// The run's duration, s.
    pub duration: f64,
}

/// The running status line (module docs).
pub struct StatusLine {
    tx: Option<SyncSender<TickRecord>>,
    dropped: Arc<AtomicU64>,
    handle: Option<JoinHandle<()>>,
}

impl StatusLine {
    /// Starts the status thread, drawing on `out` (stderr when it is a terminal).
    ///
    /// # Errors
    /// The thread could not be started (the run goes on without a status line).
    pub fn spawn(ctx: StatusContext, out: Box<dyn Write + Send>) -> std::io::Result<Self> {
        let (tx, rx) = sync_channel(CAPACITY);
        let dropped = Arc::new(AtomicU64::new(0));
        let d = Arc::clone(&dropped);
        let handle = std::thread::Builder::new()
            .name("ecc-status".into())
            .spawn(move || draw(&ctx, &rx, &d, out))?;
        Ok(Self {
            tx: Some(tx),
            dropped,
            handle: Some(handle),
        })
    }

    /// Hands a record to the status thread without blocking (dropped and counted when it is
    /// behind).
    pub fn send(&self, r: &TickRecord) {
        if let Some(tx) = &self.tx {
            if let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) = tx.try_send(*r) {
                self.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// Erases the line and stops the thread (before the summary is printed); returns how many
    /// records the thread did not take in time.
    pub fn finish(mut self) -> u64 {
        self.stop();
        self.dropped.load(Ordering::Relaxed)
    }

    fn stop(&mut self) {
        self.tx = None;
        if let Some(h) = self.handle.take() {
            // The thread ends at once unless a write to the terminal blocks (output held by
            // Ctrl-S): then it is left to the process's exit rather than waited for.
            let give_up = Instant::now() + Duration::from_millis(500);
            while !h.is_finished() && Instant::now() < give_up {
                std::thread::sleep(Duration::from_millis(2));
            }
            if h.is_finished() {
                let _ = h.join();
            }
        }
    }
}

impl Drop for StatusLine {
    fn drop(&mut self) {
        self.stop();
    }
}

/// What the status thread accumulates between redraws and over the run.
struct Tally {
    last: Option<TickRecord>,
    wake: Histogram,
    /// Smallest ZMP margin to the sole's edges since the last redraw, m (`+inf`: no tick; `NaN`:
    /// the ZMP was undefined at some tick, `R_n <= 0`; negative: outside the sole).
    margin: f64,
    fault_ticks: u64,
}

impl Tally {
    fn add(&mut self, ctx: &StatusContext, r: &TickRecord) {
        self.wake.record(r.wake_ns);
        if !r.faults.is_empty() {
            self.fault_ticks += 1;
        }
        let s = &r.sample;
        let m = match contact(&ctx.model, &s.x, &s.u).zmp {
            Some(z) => (z + ctx.sole.heel).min(ctx.sole.toe - z),
            None => f64::NAN,
        };
        // NaN (no ZMP: the stance foot unloaded) wins over any number: it is the worse news.
        if m.is_nan() || self.margin.is_nan() {
            self.margin = f64::NAN;
        } else {
            self.margin = self.margin.min(m);
        }
        self.last = Some(*r);
    }
}

fn draw(ctx: &StatusContext, rx: &Receiver<TickRecord>, dropped: &AtomicU64, mut out: Box<dyn Write + Send>) {
    let mut tally = Tally {
        last: None,
        wake: Histogram::new(),
        margin: f64::INFINITY,
        fault_ticks: 0,
    };
    let mut next = Instant::now() + REDRAW;
    loop {
        match rx.recv_timeout(next.saturating_duration_since(Instant::now())) {
            Ok(r) => {
                tally.add(ctx, &r);
                // Whatever else is already waiting, without a redraw per record.
                while let Ok(r) = rx.try_recv() {
                    tally.add(ctx, &r);
                }
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        if Instant::now() >= next {
            if let Some(line) = line(ctx, &tally, dropped.load(Ordering::Relaxed)) {
                // A terminal that refuses the write loses one redraw, nothing else.
                let _ = write!(out, "{CLEAR}{line}").and_then(|()| out.flush());
            }
            tally.margin = f64::INFINITY;
            next = Instant::now() + REDRAW;
        }
    }
    let _ = write!(out, "{CLEAR}").and_then(|()| out.flush());
}

/// The status line of the ticks so far (`None` before the first).
fn line(ctx: &StatusContext, t: &Tally, dropped: u64) -> Option<String> {
    let r = t.last.as_ref()?;
    let s = &r.sample;
    let speed = if s.t > 0.0 { r.distance / s.t } else { 0.0 };
    let margin = if t.margin.is_nan() {
        "ZMP undefined (R_n <= 0)".to_string()
    } else if t.margin.is_finite() {
        format!("ZMP margin {:+.1} mm", t.margin * 1e3)
    } else {
        "ZMP margin -".to_string()
    };
    let mut l = format!(
        "t {:.1}/{:.0} s | {} steps | {:.3} m/s | E {:.3} J | {margin} | wake p99 {:.0} µs | fault ticks {}",
        s.t,
        ctx.duration,
        s.steps,
        speed,
        ctx.model.energy(&s.x),
        t.wake.quantile_us(0.99),
        t.fault_ticks,
    );
    if dropped > 0 {
        l.push_str(&format!(" | status dropped {dropped}"));
    }
    Some(l)
}
