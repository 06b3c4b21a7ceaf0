//! Writing a run's MCAP log while it runs: [`LogObserver`], the log side of
//! [`crate::run::RunObserver`].

use super::error::LogError;
use super::logger::{McapLogger, SampleRecord};
use crate::record::{StepEvent, StepSummary};
use crate::run::{Flow, Progress, RunObserver, Sample};
use std::io::{Seek, Write};

impl From<&Sample> for SampleRecord {
    fn from(s: &Sample) -> Self {
        Self {
            t: s.t,
            theta: s.theta,
            dtheta: s.dtheta,
            u: s.u,
            status: s.status,
            energy: s.energy,
            virtual_energy: s.virtual_energy,
            zmp: if s.zmp.is_nan() { None } else { Some(s.zmp) },
            r_n: s.r_n,
            r_t: s.r_t,
            stance_foot: s.stance_foot,
            mode: s.mode,
            step: s.step,
            feet: None,
        }
    }
}

/// Streams a run into an [`McapLogger`] as it runs ([`McapLogger::stream_sample`], …): the
/// same bytes as [`McapLogger::log_result`] on the finished run, in bounded memory (one held
/// sample, the few events and steps not yet due, the MCAP chunk being filled). The first write
/// error stops the run ([`Flow::Stop`]) and is kept for [`take_error`](Self::take_error).
/// Progress reports are ignored: compose with the caller's own observer for those.
pub struct LogObserver<'a, W: Write + Seek> {
    log: &'a mut McapLogger<W>,
    error: Option<LogError>,
}

impl<'a, W: Write + Seek> LogObserver<'a, W> {
    /// Streams into `log`.
    pub fn new(log: &'a mut McapLogger<W>) -> Self {
        Self { log, error: None }
    }

    /// The first write error, if any.
    pub fn take_error(&mut self) -> Option<LogError> {
        self.error.take()
    }

    /// The logger.
    pub fn logger(&mut self) -> &mut McapLogger<W> {
        self.log
    }
}

impl<W: Write + Seek> RunObserver for LogObserver<'_, W> {
    fn sample(&mut self, s: &Sample) -> Flow {
        match self.log.stream_sample(&SampleRecord::from(s)) {
            Ok(()) => Flow::Continue,
            Err(e) => {
                self.error.get_or_insert(e);
                Flow::Stop
            }
        }
    }
    fn event(&mut self, e: &StepEvent) -> Flow {
        self.log.stream_event(e);
        Flow::Continue
    }
    fn step(&mut self, s: &StepSummary) -> Flow {
        self.log.stream_step(s);
        Flow::Continue
    }
    fn progress(&mut self, _p: &Progress) -> Flow {
        Flow::Continue
    }
}
