//! The answers waiting for their due time: one bounded queue between the thread that reads the
//! host's bytes (and produces SLCAN lines or DYNAMIXEL status packets, each due at a wall time)
//! and the thread that writes them.
//!
//! A host can send faster than the robot can answer — a flood of valid frames, or a client that
//! stopped reading — and every answer it provokes must go somewhere. Here it goes into a heap
//! of fixed capacity (`output_queue` in the configuration, allocated once): when it is full,
//! the waiting answer due first (the most overdue) is dropped to make room for the new one, and
//! counted. Dropping old answers rather than refusing the new one keeps what a host wants — the
//! answer to what it just sent, the freshest state — as a real adapter whose transmit FIFO
//! overflows loses stale frames.
//! Memory is therefore fixed whatever the host does, and a stop never waits for a backlog.

use std::cmp::{Ordering, Reverse};
use std::collections::BinaryHeap;

/// Something to write at a wall time, µs since spawn.
pub trait Due {
    /// When it is due.
    fn due_us(&self) -> u64;
}

/// Counters of an [`Outbox`], since it was made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct OutboxStats {
    /// The bound: at most this many answers wait at once.
    pub capacity: u64,
    /// Answers taken.
    pub queued: u64,
    /// Answers dropped, oldest first, because the queue was full.
    pub dropped: u64,
    /// The most answers that ever waited at once (never above `capacity`).
    pub peak: u64,
}

/// An answer in the heap, ordered by due time, then by arrival.
struct Entry<T> {
    key: Reverse<(u64, u64)>,
    item: T,
}

impl<T> PartialEq for Entry<T> {
    fn eq(&self, other: &Self) -> bool {
        self.key == other.key
    }
}

impl<T> Eq for Entry<T> {}

impl<T> PartialOrd for Entry<T> {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl<T> Ord for Entry<T> {
    // BinaryHeap is a max-heap; `Reverse` puts the earliest (due, seq) on top.
    fn cmp(&self, other: &Self) -> Ordering {
        self.key.cmp(&other.key)
    }
}

/// A bounded queue of answers, handed out in due order (module docs).
pub struct Outbox<T> {
    heap: BinaryHeap<Entry<T>>,
    capacity: usize,
    seq: u64,
    stats: OutboxStats,
}

impl<T> std::fmt::Debug for Outbox<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Outbox")
            .field("len", &self.heap.len())
            .field("stats", &self.stats)
            .finish()
    }
}

impl<T: Due> Outbox<T> {
    /// An empty queue for at most `capacity` answers (at least one), allocated now.
    pub fn new(capacity: usize) -> Self {
        let capacity = capacity.max(1);
        Self {
            heap: BinaryHeap::with_capacity(capacity),
            capacity,
            seq: 0,
            stats: OutboxStats {
                capacity: capacity as u64,
                ..OutboxStats::default()
            },
        }
    }

    /// Queues `item`; when the queue is full, the waiting answer due first (the most overdue)
    /// is dropped to make room, and counted: the newest answer always gets in.
    /// Never allocates.
    pub fn push(&mut self, item: T) {
        if self.heap.len() >= self.capacity {
            self.heap.pop();
            self.stats.dropped += 1;
        }
        self.heap.push(Entry {
            key: Reverse((item.due_us(), self.seq)),
            item,
        });
        self.seq += 1;
        self.stats.queued += 1;
        self.stats.peak = self.stats.peak.max(self.heap.len() as u64);
    }

    /// The earliest answer if it is due at `now_us`.
    pub fn pop_due(&mut self, now_us: u64) -> Option<T> {
        if self.next_due()? <= now_us {
            self.heap.pop().map(|e| e.item)
        } else {
            None
        }
    }

    /// When the earliest answer is due.
    pub fn next_due(&self) -> Option<u64> {
        self.heap.peek().map(|e| e.key.0 .0)
    }

    /// Answers waiting.
    pub fn len(&self) -> usize {
        self.heap.len()
    }

    /// Whether none is waiting.
    pub fn is_empty(&self) -> bool {
        self.heap.is_empty()
    }

    /// The counters.
    pub fn stats(&self) -> OutboxStats {
        self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq)]
    struct A(u64, u32);

    impl Due for A {
        fn due_us(&self) -> u64 {
            self.0
        }
    }

    #[test]
    fn due_order_then_arrival_order() {
        let mut q = Outbox::new(8);
        for (due, tag) in [(30, 0), (10, 1), (20, 2), (10, 3)] {
            q.push(A(due, tag));
        }
        assert_eq!(q.next_due(), Some(10));
        assert_eq!(q.pop_due(9), None, "nothing is due yet");
        let order: Vec<_> = std::iter::from_fn(|| q.pop_due(100)).map(|a| a.1).collect();
        assert_eq!(order, [1, 3, 2, 0]);
        assert!(q.is_empty());
    }

    #[test]
    fn full_drops_the_oldest_and_counts_it() {
        let mut q = Outbox::new(3);
        for due in 0..10u64 {
            q.push(A(100 - due, due as u32));
            assert!(q.len() <= 3);
        }
        // Each push made room by dropping the waiting answer due first; the newest (due 91,
        // the earliest of all) got in all the same.
        let left: Vec<_> = std::iter::from_fn(|| q.pop_due(u64::MAX)).map(|a| a.0).collect();
        assert_eq!(left, [91, 99, 100]);
        let s = q.stats();
        assert_eq!((s.capacity, s.queued, s.dropped, s.peak), (3, 10, 7, 3));
        // Queued = written + dropped + waiting, whatever the pattern.
        assert_eq!(s.queued, 3 + s.dropped);
    }

    #[test]
    fn never_reallocates() {
        let mut q = Outbox::new(64);
        let cap = q.heap.capacity();
        for i in 0..10_000u64 {
            q.push(A(i % 97, 0));
        }
        assert_eq!(q.heap.capacity(), cap);
        assert_eq!(q.stats().peak, 64);
    }
}
