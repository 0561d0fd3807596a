//! The loop every node runs: sleep in an iceoryx2 WaitSet until a hop's wake-up event,
//! a missed deadline (a silent writer or reader) or an interval fires, drain the wake-up
//! notifications, and hand what fired to the node's step function.
//!
//! Only SIGTERM and SIGINT end the loop ([`Ended::Terminated`]). Any other signal that
//! interrupts the wait (SIGCONT after SIGSTOP, SIGWINCH, …) is waited through.

use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::{CallbackProgression, WaitSetBuilder, WaitSetGuard};
use iceoryx2::waitset::WaitSetRunResult;

use crate::NodeService as Service;
use crate::error::TransportError;
use crate::ports::{Attachable, drain_notifications};

/// Names one thing a loop waits on (see [`Wakers`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WakeKey(usize);

/// What fired in one wake-up.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Wake {
    fired: u64,
    missed: u64,
}

impl Wake {
    /// The listener's event arrived, or the interval elapsed.
    #[must_use]
    pub fn fired(&self, key: WakeKey) -> bool {
        self.fired & (1 << key.0) != 0
    }

    /// Nothing arrived on the listener within its deadline.
    #[must_use]
    pub fn missed(&self, key: WakeKey) -> bool {
        self.missed & (1 << key.0) != 0
    }
}

/// What the step function asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Flow {
    Continue,
    Stop,
}

/// How a loop ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ended {
    /// The step function returned [`Flow::Stop`].
    Stopped,
    /// SIGTERM or SIGINT.
    Terminated,
}

enum Entry<'a, S: Service> {
    Listener(&'a Listener<S>, Option<Duration>),
    Interval(Duration),
}

/// What a loop waits on: the wake-up listeners of readers and writers (with an optional
/// deadline) and intervals. At most 64.
pub struct Wakers<'a, S: Service> {
    entries: Vec<Entry<'a, S>>,
}

impl<S: Service> std::fmt::Debug for Wakers<'_, S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Wakers")
            .field("entries", &self.entries.len())
            .finish()
    }
}

impl<S: Service> Default for Wakers<'_, S> {
    fn default() -> Self {
        Self {
            entries: Vec::new(),
        }
    }
}

impl<'a, S: Service> Wakers<'a, S> {
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    fn push(&mut self, entry: Entry<'a, S>) -> WakeKey {
        let key = WakeKey(self.entries.len().min(63));
        self.entries.push(entry);
        key
    }

    /// Wakes when `port` (a reader's data, a writer's acknowledgements) has news; with a
    /// `deadline`, also when nothing came for that long ([`Wake::missed`]). `None` when
    /// the port has nothing to wait on (a live writer has no acknowledgements).
    pub fn listen(
        &mut self,
        port: &'a impl Attachable<S>,
        deadline: Option<Duration>,
    ) -> Option<WakeKey> {
        let listener = port.wake_listener()?;
        Some(self.push(Entry::Listener(listener, deadline)))
    }

    /// Wakes every `period`.
    pub fn every(&mut self, period: Duration) -> WakeKey {
        self.push(Entry::Interval(period))
    }

    /// Runs the loop: calls `step` once with nothing fired, then waits and calls `step`
    /// with what fired, until `step` returns
    /// [`Flow::Stop`], SIGTERM/SIGINT arrives, or `step` fails.
    pub fn run<E: From<TransportError>>(
        &self,
        mut step: impl FnMut(Wake) -> Result<Flow, E>,
    ) -> Result<Ended, E> {
        let waitset = WaitSetBuilder::new()
            .create::<S>()
            .map_err(|e| TransportError::node("cannot create the WaitSet", e))?;
        // Interval guards borrow nothing ('static attachment) and listener guards borrow
        // the listeners: two lists, since a guard's attachment lifetime is invariant.
        let mut listener_guards: Vec<(usize, WaitSetGuard<'_, '_, S>)> = Vec::new();
        let mut interval_guards: Vec<(usize, WaitSetGuard<'_, 'static, S>)> = Vec::new();
        for (i, entry) in self.entries.iter().enumerate() {
            let attach_error = |e| TransportError::node("cannot attach to the WaitSet", e);
            match entry {
                Entry::Listener(listener, Some(deadline)) => listener_guards.push((
                    i,
                    waitset
                        .attach_deadline(S::multiplexed(listener), *deadline)
                        .map_err(attach_error)?,
                )),
                Entry::Listener(listener, None) => listener_guards.push((
                    i,
                    waitset
                        .attach_notification(S::multiplexed(listener))
                        .map_err(attach_error)?,
                )),
                Entry::Interval(period) => interval_guards
                    .push((i, waitset.attach_interval(*period).map_err(attach_error)?)),
            }
        }
        // One step before the first wait: what is already there (a reader that opened
        // before this writer, samples queued before this reader attached) is handled now,
        // not at the first deadline.
        if step(Wake::default())? == Flow::Stop {
            return Ok(Ended::Stopped);
        }
        loop {
            let mut wake = Wake::default();
            let result = waitset.wait_and_process_once(|id| {
                for (i, guard) in &listener_guards {
                    if id.has_event_from(guard) {
                        wake.fired |= 1 << i;
                    }
                    if id.has_missed_deadline(guard) {
                        wake.missed |= 1 << i;
                    }
                }
                for (i, guard) in &interval_guards {
                    if id.has_event_from(guard) {
                        wake.fired |= 1 << i;
                    }
                }
                CallbackProgression::Continue
            });
            match result {
                Ok(WaitSetRunResult::TerminationRequest) => {
                    tracing::info!("termination requested");
                    return Ok(Ended::Terminated);
                }
                // A signal other than SIGTERM/SIGINT woke the wait: not a request to stop.
                Ok(WaitSetRunResult::Interrupt) => continue,
                Ok(_) => {}
                Err(e) => return Err(TransportError::node("the WaitSet failed", e).into()),
            }
            for entry in &self.entries {
                if let Entry::Listener(listener, _) = entry {
                    drain_notifications(*listener);
                }
            }
            if step(wake)? == Flow::Stop {
                return Ok(Ended::Stopped);
            }
        }
    }
}
