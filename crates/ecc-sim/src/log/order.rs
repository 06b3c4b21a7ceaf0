//! The time order of a streamed log, for every walker: a run hands out each event and each step
//! summary before the samples around it ([`crate::run::RunObserver`]'s order), while a log lists
//! its messages by time. The writer holds the events and steps here until the first sample not
//! earlier than them; a handful at most, so memory is bounded whatever the run's length.

use crate::record::StepSummary;
use crate::walker::WalkEvent;
use std::collections::VecDeque;

/// A held event or step summary that is due.
pub(crate) enum Due<E, S> {
    /// An event.
    Event(E),
    /// A step summary.
    Step(S),
}

/// The events and step summaries not yet due.
#[derive(Debug)]
pub(crate) struct TimeOrder<E, S> {
    events: VecDeque<E>,
    steps: VecDeque<S>,
}

impl<E, S> Default for TimeOrder<E, S> {
    fn default() -> Self {
        Self {
            events: VecDeque::new(),
            steps: VecDeque::new(),
        }
    }
}

impl<E: WalkEvent, X: Copy, D: Copy> TimeOrder<E, StepSummary<X, D>> {
    /// Holds an event until the first sample not earlier than it.
    pub(crate) fn push_event(&mut self, e: E) {
        self.events.push_back(e);
    }

    /// Holds a step summary until the first sample not earlier than its end.
    pub(crate) fn push_step(&mut self, s: StepSummary<X, D>) {
        self.steps.push_back(s);
    }

    /// The next held item not later than `t`: the events first, then the steps, each in the
    /// order received. A NaN time counts as not later, so it is written now rather than never.
    pub(crate) fn pop_due(&mut self, t: f64) -> Option<Due<E, StepSummary<X, D>>> {
        let not_later = |x: f64| x.partial_cmp(&t) != Some(core::cmp::Ordering::Greater);
        if self.events.front().is_some_and(|e| not_later(e.t())) {
            return self.events.pop_front().map(Due::Event);
        }
        if self
            .steps
            .front()
            .is_some_and(|s| not_later(s.t_start + s.period))
        {
            return self.steps.pop_front().map(Due::Step);
        }
        None
    }

    /// The next held item whatever its time (at the run's end): the events, then the steps.
    pub(crate) fn pop_any(&mut self) -> Option<Due<E, StepSummary<X, D>>> {
        match self.events.pop_front() {
            Some(e) => Some(Due::Event(e)),
            None => self.steps.pop_front().map(Due::Step),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::{EventKind, StepEvent};
    use ecc_core::state::CompassState;

    fn event(t: f64) -> StepEvent {
        let x = CompassState::new([0.0, 0.0], [0.0, 0.0]);
        StepEvent {
            t,
            kind: EventKind::HeelStrike,
            step: 1,
            pre: x,
            post: x,
            energy_change: 0.0,
            impulse: [0.0; 2],
        }
    }

    fn step(t_start: f64, period: f64) -> StepSummary {
        StepSummary {
            index: 0,
            t_start,
            period,
            length: 0.0,
            speed: 0.0,
            energy_input: 0.0,
            actuator_work: 0.0,
            cost_of_transport: 0.0,
            max_abs_u1: 0.0,
            max_abs_u2: 0.0,
            zmp_range: [0.0; 2],
            detail: (),
            post_impact: CompassState::new([0.0, 0.0], [0.0, 0.0]),
        }
    }

    fn times(d: Option<Due<StepEvent, StepSummary>>) -> Option<(char, f64)> {
        d.map(|d| match d {
            Due::Event(e) => ('e', e.t),
            Due::Step(s) => ('s', s.t_start + s.period),
        })
    }

    /// Due items come events first, each kind in its order, only up to the sample's time (a NaN
    /// time is due at once); the end takes the rest in the same order.
    #[test]
    fn items_are_due_by_time_events_first() {
        let mut o = TimeOrder::default();
        o.push_event(event(0.5));
        o.push_step(step(0.0, 0.5));
        o.push_event(event(1.0));
        o.push_step(step(0.5, f64::NAN));
        assert_eq!(times(o.pop_due(0.4)), None);
        assert_eq!(times(o.pop_due(0.5)), Some(('e', 0.5)));
        assert_eq!(times(o.pop_due(0.5)), Some(('s', 0.5)));
        // The NaN step is due whatever the time; the event of t = 1 is not due yet.
        assert!(matches!(o.pop_due(0.6), Some(Due::Step(s)) if s.period.is_nan()));
        assert_eq!(times(o.pop_due(0.6)), None);
        assert_eq!(times(o.pop_any()), Some(('e', 1.0)));
        assert_eq!(times(o.pop_any()), None);
    }
}
