//! Lossless credit: a writer sends only while its reader's queue has room, learns of room
//! from the reader's acknowledgements, and waits for them at most a bounded time — a
//! reader that stopped reading slows the writer but never freezes it. Pure logic over a
//! caller-supplied monotonic clock (ns), so every case is a unit test.

use std::collections::VecDeque;

/// What the writer may do with its next item.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Admit {
    /// The reader has room: send.
    Send,
    /// The reader is full and the bounded wait has not passed: wait for an
    /// acknowledgement.
    Wait,
    /// The reader made no room within the bounded wait: drop this item (count it) and
    /// carry on; the next item gets a fresh wait.
    Expired,
}

/// The credit a writer has with its one reader.
#[derive(Clone, Debug)]
pub struct Credit {
    /// Ids sent and not yet acknowledged, oldest first.
    in_flight: VecDeque<u64>,
    capacity: usize,
    timeout_ns: u64,
    /// The first wait, before the reader acknowledged anything, may be this many times
    /// longer (a reader that itself still waits for its own reader to start).
    first_wait_factor: u64,
    acknowledged_any: bool,
    waiting_since_ns: Option<u64>,
    /// The first expiry used up the start-up grace.
    grace_used: bool,
}

impl Credit {
    /// Credit for a reader queue of `capacity` items and a bounded wait of `timeout_ns`.
    #[must_use]
    pub fn new(capacity: usize, timeout_ns: u64, first_wait_factor: u64) -> Self {
        Self {
            in_flight: VecDeque::with_capacity(capacity.saturating_add(1)),
            capacity: capacity.max(1),
            timeout_ns,
            first_wait_factor: first_wait_factor.max(1),
            acknowledged_any: false,
            waiting_since_ns: None,
            grace_used: false,
        }
    }

    /// The reader has room now.
    #[must_use]
    pub fn has_room(&self) -> bool {
        self.in_flight.len() < self.capacity
    }

    /// Items sent and not acknowledged.
    #[must_use]
    pub fn in_flight(&self) -> usize {
        self.in_flight.len()
    }

    /// Decides about the next item at time `now_ns`.
    pub fn admit(&mut self, now_ns: u64) -> Admit {
        if self.has_room() {
            self.waiting_since_ns = None;
            return Admit::Send;
        }
        let since = *self.waiting_since_ns.get_or_insert(now_ns);
        let limit = if !self.acknowledged_any && !self.grace_used {
            self.timeout_ns.saturating_mul(self.first_wait_factor)
        } else {
            self.timeout_ns
        };
        if now_ns.saturating_sub(since) < limit {
            return Admit::Wait;
        }
        self.waiting_since_ns = Some(now_ns);
        self.grace_used = true;
        Admit::Expired
    }

    /// When the writer waiting now gives up ([`Admit::Expired`]), in ns; `None` while
    /// it has room.
    #[must_use]
    pub fn wait_ends_at(&self) -> Option<u64> {
        self.waiting_since_ns
            .map(|s| s.saturating_add(self.timeout_ns))
    }

    /// `id` was sent. A writer that restarted counts from 0 again: an id not above the
    /// newest in flight starts the count anew.
    pub fn on_sent(&mut self, id: u64) {
        if self.in_flight.back().is_some_and(|&last| last >= id) {
            self.in_flight.clear();
        }
        self.in_flight.push_back(id);
    }

    /// The reader took everything up to `id`. An acknowledgement of an id this writer
    /// never sent (a previous run's) is ignored.
    pub fn on_ack(&mut self, id: u64) {
        if self.in_flight.back().is_none_or(|&last| id > last) {
            return;
        }
        self.acknowledged_any = true;
        while self.in_flight.front().is_some_and(|&f| f <= id) {
            self.in_flight.pop_front();
        }
    }

    /// Everything sent was acknowledged (the final acknowledgement arrived).
    #[must_use]
    pub fn all_acknowledged(&self) -> bool {
        self.in_flight.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn credit_runs_out_at_the_queue_depth_and_comes_back_with_acks() {
        let mut c = Credit::new(3, 100 * MS, 1);
        for id in 0..3 {
            assert_eq!(c.admit(0), Admit::Send);
            c.on_sent(id);
        }
        assert_eq!(c.admit(0), Admit::Wait);
        c.on_ack(0);
        assert_eq!(c.admit(MS), Admit::Send);
        c.on_sent(3);
        assert_eq!(c.admit(MS), Admit::Wait);
        c.on_ack(3);
        assert!(c.all_acknowledged());
    }

    #[test]
    fn a_reader_that_never_acknowledges_costs_one_bounded_wait_per_item() {
        let mut c = Credit::new(1, 100 * MS, 10);
        c.on_sent(0);
        // Before any acknowledgement the first wait is ten times longer.
        assert_eq!(c.admit(0), Admit::Wait);
        assert_eq!(c.admit(999 * MS), Admit::Wait);
        assert_eq!(c.admit(1000 * MS), Admit::Expired);
        // Then each item waits the plain bound.
        assert_eq!(c.admit(1050 * MS), Admit::Wait);
        assert_eq!(c.admit(1100 * MS), Admit::Expired);
        assert_eq!(c.wait_ends_at(), Some(1200 * MS));
    }

    #[test]
    fn stale_acknowledgements_and_writer_restarts() {
        let mut c = Credit::new(2, MS, 1);
        // An acknowledgement from a previous run (id never sent here) gives no credit.
        c.on_sent(0);
        c.on_sent(1);
        c.on_ack(57);
        assert!(!c.has_room());
        // A restarted writer counts from 0 again.
        c.on_sent(0);
        assert_eq!(c.in_flight(), 1);
        c.on_ack(0);
        assert!(c.all_acknowledged());
    }
}
