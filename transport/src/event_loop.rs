//! The loop every node runs: sleep in an iceoryx2 WaitSet until a hop's wake-up event,
//! a missed deadline (a silent writer or reader) or an interval fires, drain the wake-up
//! notifications, and hand what fired to the node's step function.
//!
//! With a [`Pacing`] ([`Wakers::run_paced`]) the loop sleeps only until a poll window
//! before the next expected frame opens and then polls the reader for it, at most until
//! the window closes (see [`crate::pacing`]), instead of being woken by the frame's event:
//! on a VM the wake-up of a sleeping process is most of the hand-off.
//!
//! Intervals fire on their grid: the WaitSet's epoll counts whole milliseconds and rounds
//! a wait up, so the loop waits on it only to the last whole millisecond before an
//! interval's next grid point and sleeps the rest in ppoll(2) (still woken by any event).
//! A live producer's frames therefore come on a 33.3 ms grid, not 0–1 ms after it.
//!
//! Only SIGTERM and SIGINT end the loop ([`Ended::Terminated`]). Any other signal that
//! interrupts the wait (SIGCONT after SIGSTOP, SIGWINCH, …) is waited through.

use std::cell::{Cell, RefCell};
use std::time::Duration;

use fitroom_shared_types::frame::monotonic_now_ns;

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
    woke_ns: u64,
    polled: bool,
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

    /// When the wait ended (monotonic ns; 0 for the step before the first wait).
    #[must_use]
    pub fn woke_ns(&self) -> u64 {
        self.woke_ns
    }

    /// The loop found the frame by polling in a [`Pacing`] window, not by its event.
    #[must_use]
    pub fn polled(&self) -> bool {
        self.polled
    }
}

/// A loop's poll before each expected frame ([`Wakers::run_paced`]): the pacer that
/// predicts the frames (the step function feeds it the frames it takes) and the test
/// whether the reader has one queued.
pub struct Pacing<'p> {
    pub pacer: &'p RefCell<crate::pacing::FramePacer>,
    pub ready: &'p dyn Fn() -> bool,
    /// Called with each window's poll: (start, end) monotonic ns, and whether the frame
    /// came in it.
    pub on_poll: &'p dyn Fn(u64, u64, bool),
}

impl std::fmt::Debug for Pacing<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Pacing").finish_non_exhaustive()
    }
}

/// Waits until one of `fds` is readable (an event came) or `until_ns` (monotonic) passes,
/// with ppoll(2)'s nanosecond timeout (the WaitSet's epoll counts whole milliseconds).
/// Returns whether an event came; a signal or an error ends the wait early as if the time
/// had passed (the loop's WaitSet sees the signal next).
fn wait_readable(fds: &mut [libc::pollfd], until_ns: u64) -> bool {
    let left = until_ns.saturating_sub(monotonic_now_ns());
    if left == 0 {
        return false;
    }
    let ts = libc::timespec {
        tv_sec: libc::time_t::try_from(left / 1_000_000_000).unwrap_or(libc::time_t::MAX),
        tv_nsec: libc::c_long::try_from(left % 1_000_000_000).unwrap_or(0),
    };
    for fd in fds.iter_mut() {
        fd.revents = 0;
    }
    // SAFETY: `fds` is a valid array of `fds.len()` pollfd that ppoll may write the
    // `revents` of; `ts` is a valid timespec; no signal mask is changed (null).
    let rc = unsafe {
        libc::ppoll(
            fds.as_mut_ptr(),
            fds.len() as libc::nfds_t,
            &raw const ts,
            std::ptr::null(),
        )
    };
    rc > 0
}

/// Polls `ready` until it holds or `end_ns` passes; yields the CPU between polls to any
/// thread of the same real-time priority (never to a lower one). Returns whether it held.
fn poll_until(ready: &dyn Fn() -> bool, end_ns: u64) -> bool {
    loop {
        if ready() {
            return true;
        }
        if monotonic_now_ns() >= end_ns {
            return false;
        }
        std::thread::yield_now();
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
        step: impl FnMut(Wake) -> Result<Flow, E>,
    ) -> Result<Ended, E> {
        self.run_paced(None, step)
    }

    /// [`run`](Self::run), with `pacing`: before each wait the pacer may offer a poll
    /// window; the loop then waits on its events only until the window opens, polls
    /// `pacing.ready` until the window closes, and calls `step` (with nothing fired,
    /// [`Wake::polled`]) when a frame came, or waits on the events as usual when none did.
    pub fn run_paced<E: From<TransportError>>(
        &self,
        pacing: Option<Pacing<'_>>,
        mut step: impl FnMut(Wake) -> Result<Flow, E>,
    ) -> Result<Ended, E> {
        let waitset = WaitSetBuilder::new()
            .create::<S>()
            .map_err(|e| TransportError::node("cannot create the WaitSet", e))?;
        // Interval guards borrow nothing ('static attachment) and listener guards borrow
        // the listeners: two lists, since a guard's attachment lifetime is invariant.
        let mut listener_guards: Vec<(usize, WaitSetGuard<'_, '_, S>)> = Vec::new();
        let mut interval_guards: Vec<(usize, WaitSetGuard<'_, 'static, S>)> = Vec::new();
        // Each interval's grid: (origin, period) in monotonic ns.
        let mut grids: Vec<(u64, u64)> = Vec::new();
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
                Entry::Interval(period) => {
                    interval_guards
                        .push((i, waitset.attach_interval(*period).map_err(attach_error)?));
                    // The WaitSet's interval fires on a grid from its attachment; stamped
                    // after it, so this grid is never ahead of the WaitSet's.
                    let period_ns = u64::try_from(period.as_nanos()).unwrap_or(u64::MAX).max(1);
                    grids.push((monotonic_now_ns(), period_ns));
                }
            }
        }
        // The listeners' descriptors, for the wait into a poll window.
        let mut pollfds: Vec<libc::pollfd> = self
            .entries
            .iter()
            .filter_map(|entry| match entry {
                Entry::Listener(listener, _) => Some(libc::pollfd {
                    // SAFETY: the descriptor stays open as long as the listener, which
                    // outlives this loop; it is only polled, never closed here.
                    fd: unsafe { S::multiplexed(listener).file_descriptor().native_handle() },
                    events: libc::POLLIN,
                    revents: 0,
                }),
                Entry::Interval(_) => None,
            })
            .collect();
        // One step before the first wait: what is already there (a reader that opened
        // before this writer, samples queued before this reader attached) is handled now,
        // not at the first deadline.
        if step(Wake::default())? == Flow::Stop {
            return Ok(Ended::Stopped);
        }
        loop {
            let mut wake = Wake::default();
            let window = pacing.as_ref().and_then(|p| {
                let now = monotonic_now_ns();
                p.pacer.borrow().window(now).map(|w| (p, w, now))
            });
            // What the loop must be awake for: the poll window's start, or the next
            // interval's grid point. The WaitSet's epoll counts whole milliseconds and
            // rounds up, so an interval would fire up to 1 ms late (a live producer's
            // frames 0-1 ms off their grid, which no poll window can follow): the wait
            // is cut to whole milliseconds before it and the rest slept in ppoll.
            let now = monotonic_now_ns();
            let next_tick = grids
                .iter()
                .map(|&(origin, period)| {
                    let since = now.saturating_sub(origin);
                    origin.saturating_add((since / period + 1).saturating_mul(period))
                })
                .min();
            let wake_at = match (window.map(|(_, w, _)| w.start_ns), next_tick) {
                (Some(a), Some(b)) => Some(a.min(b)),
                (a, b) => a.or(b),
            };
            let timeout =
                wake_at.map(|at| Duration::from_millis(at.saturating_sub(now) / 1_000_000));
            let fired = Cell::new(0_u64);
            let missed = Cell::new(0_u64);
            let mut process = |id: iceoryx2::waitset::WaitSetAttachmentId<S>| {
                for (i, guard) in &listener_guards {
                    if id.has_event_from(guard) {
                        fired.set(fired.get() | 1 << i);
                    }
                    if id.has_missed_deadline(guard) {
                        missed.set(missed.get() | 1 << i);
                    }
                }
                for (i, guard) in &interval_guards {
                    if id.has_event_from(guard) {
                        fired.set(fired.get() | 1 << i);
                    }
                }
                CallbackProgression::Continue
            };
            let mut result = match timeout {
                Some(t) if t.is_zero() => Ok(WaitSetRunResult::AllEventsHandled),
                Some(t) => waitset.wait_and_process_once_with_timeout(&mut process, t),
                None => waitset.wait_and_process_once(&mut process),
            };
            // Nothing came before an interval's grid point that is now less than a
            // millisecond away: sleep to it precisely (an event ends the sleep), then
            // let the WaitSet report what fired without waiting.
            if let (Some(tick), Ok(WaitSetRunResult::AllEventsHandled)) = (next_tick, &result)
                && fired.get() == 0
                && missed.get() == 0
                && window.is_none_or(|(_, w, _)| tick <= w.start_ns)
            {
                wait_readable(&mut pollfds, tick);
                result = waitset.wait_and_process_once_with_timeout(&mut process, Duration::ZERO);
            }
            wake.fired = fired.get();
            wake.missed = missed.get();
            wake.woke_ns = monotonic_now_ns();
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
            if let Some((p, w, _)) = window
                && wake.fired == 0
                && wake.missed == 0
            {
                // Nothing came yet: wait for an event until the window opens, then poll.
                if wait_readable(&mut pollfds, w.start_ns) && !(p.ready)() {
                    // Another event (an acknowledgement): handled by the next wait.
                    continue;
                }
                p.pacer.borrow_mut().polled();
                let start = monotonic_now_ns();
                let came = poll_until(p.ready, w.end_ns);
                let end = monotonic_now_ns();
                (p.on_poll)(start, end, came);
                if !came {
                    continue;
                }
                wake.woke_ns = end;
                wake.polled = true;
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
