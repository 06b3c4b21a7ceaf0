//! SIGINT and SIGTERM for the commands: both only set a flag, which the long computations poll
//! at bounded intervals (every [`ecc_sim::run::PROGRESS_EVERY`] grid steps, a few milliseconds
//! of work), so that a run stops within milliseconds, removes its temporary files and says what
//! was kept. Which signal came is kept too: SIGTERM is not reported as Ctrl-C.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

/// The signals that stop a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Signal {
    /// Ctrl-C.
    Int,
    /// `kill`, a service manager.
    Term,
}

impl Signal {
    /// In words, for messages.
    pub fn describe(self) -> &'static str {
        match self {
            Signal::Int => "Ctrl-C (SIGINT)",
            Signal::Term => "SIGTERM",
        }
    }
    /// The machine-readable reason of an interrupted log's outcome.
    pub fn code(self) -> &'static str {
        match self {
            Signal::Int => "sigint",
            Signal::Term => "sigterm",
        }
    }
    /// The conventional exit status of a process stopped by the signal (128 + its number).
    pub fn exit_code(self) -> u8 {
        match self {
            Signal::Int => 130,
            Signal::Term => 143,
        }
    }
}

struct Flags {
    int: Arc<AtomicBool>,
    term: Arc<AtomicBool>,
}

static FLAGS: OnceLock<Option<Flags>> = OnceLock::new();

/// Installs the handlers (once). Without them (registration failed) the default actions stay:
/// the process dies on a signal, as any program does.
pub fn install() {
    FLAGS.get_or_init(|| {
        let int = Arc::new(AtomicBool::new(false));
        let term = Arc::new(AtomicBool::new(false));
        let ok = signal_hook::flag::register(signal_hook::consts::SIGINT, Arc::clone(&int)).is_ok()
            && signal_hook::flag::register(signal_hook::consts::SIGTERM, Arc::clone(&term)).is_ok();
        ok.then_some(Flags { int, term })
    });
}

/// The signal received, if any (SIGTERM first: it is the stronger request).
pub fn received() -> Option<Signal> {
    let f = FLAGS.get()?.as_ref()?;
    if f.term.load(Ordering::Relaxed) {
        Some(Signal::Term)
    } else if f.int.load(Ordering::Relaxed) {
        Some(Signal::Int)
    } else {
        None
    }
}

/// Whether a signal has been received (the poll of the long computations).
pub fn interrupted() -> bool {
    received().is_some()
}
