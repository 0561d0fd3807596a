//! When to poll for the next frame instead of sleeping on its wake-up event
//! (`[scheduling] spin-before-frame-us`): pure logic over the frames' publish stamps and
//! a caller-supplied clock, unit-tested without processes.
//!
//! A live sensor's frames come at a steady period. From the publish stamps of the last
//! frames the pacer predicts when the next one is due and offers one poll window around
//! that time, from `lead` before to `lead` after; the event loop sleeps on its events
//! until the window opens and then polls the reader until the frame is there or the
//! window closes, and sleeps on the events again (a late frame wakes it as before). One
//! window per expected frame: a process polls at most `2 × lead` per frame period.

/// How many publish stamps the pacer keeps (their gaps give the period, their
/// projections the next frame's due time).
const STAMPS: usize = 9;
/// Fewer gaps than this: no prediction yet (the first frames, after a restart).
const MIN_GAPS: usize = 3;

/// One poll window, monotonic ns: poll from `start_ns` until `end_ns`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PollWindow {
    pub start_ns: u64,
    pub end_ns: u64,
}

/// The pacer of one reader (see the module's text).
#[derive(Clone, Debug)]
pub struct FramePacer {
    lead_ns: u64,
    /// The last publish stamps, oldest first.
    stamps: Vec<u64>,
    /// The publish stamp of the frame after which the caller polled already.
    offered_after: Option<u64>,
}

impl FramePacer {
    /// A pacer that polls from `lead_us` before each predicted frame to `lead_us` after.
    #[must_use]
    pub fn new(lead_us: u32) -> Self {
        Self {
            lead_ns: u64::from(lead_us) * 1_000,
            stamps: Vec::with_capacity(STAMPS),
            offered_after: None,
        }
    }

    /// A frame published at `publish_ns` was taken. Stamps that do not move forward (a
    /// writer that restarted, a clock that is not the sender's) start the estimate anew.
    pub fn on_frame(&mut self, publish_ns: u64) {
        match self.stamps.last() {
            Some(&last) if publish_ns == last => return,
            Some(&last) if publish_ns < last => self.stamps.clear(),
            _ => {}
        }
        if self.stamps.len() == STAMPS {
            self.stamps.remove(0);
        }
        self.stamps.push(publish_ns);
    }

    /// The frame period: the median of the last gaps (robust to a dropped or late
    /// frame), once there are enough of them.
    #[must_use]
    pub fn period_ns(&self) -> Option<u64> {
        if self.stamps.len() < MIN_GAPS + 1 {
            return None;
        }
        let mut gaps: Vec<u64> = self.stamps.windows(2).map(|w| w[1] - w[0]).collect();
        gaps.sort_unstable();
        Some(gaps[gaps.len() / 2]).filter(|&p| p > 0)
    }

    /// When the next frame is due: the median of every kept frame's stamp carried
    /// forward by whole periods. A sensor's frames come on a steady clock and each is
    /// late by its own write time; one late frame does not move the median, as it would
    /// move "the last frame + one period".
    #[must_use]
    pub fn due_ns(&self) -> Option<u64> {
        let period = self.period_ns()?;
        let &last = self.stamps.last()?;
        let mut projected: Vec<u64> = self
            .stamps
            .iter()
            .map(|&p| {
                let periods = (last - p + period / 2) / period + 1;
                p.saturating_add(periods.saturating_mul(period))
            })
            .collect();
        projected.sort_unstable();
        Some(projected[projected.len() / 2])
    }

    /// The window to poll in for the next frame: `None` without a prediction, when the
    /// caller polled for this frame already ([`Self::polled`]), or when the window closed
    /// before `now_ns` (the frame is late: the caller sleeps on the event).
    #[must_use]
    pub fn window(&self, now_ns: u64) -> Option<PollWindow> {
        if self.lead_ns == 0 {
            return None;
        }
        let &last = self.stamps.last()?;
        if self.offered_after == Some(last) {
            return None;
        }
        let period = self.period_ns()?;
        // A lead of half the period or more would poll all the time.
        let lead = self.lead_ns.min(period / 4);
        let due = self.due_ns()?;
        let window = PollWindow {
            start_ns: due.saturating_sub(lead),
            end_ns: due.saturating_add(lead),
        };
        (window.end_ns > now_ns).then_some(window)
    }

    /// The caller polled in the window of the frame after the last one taken: no more
    /// window until the next frame is taken (one poll per frame period, at most).
    pub fn polled(&mut self) {
        self.offered_after = self.stamps.last().copied();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn no_window_until_the_period_is_known_then_one_per_frame_around_the_due_time() {
        let mut p = FramePacer::new(300);
        p.on_frame(100 * MS);
        p.on_frame(133 * MS);
        assert_eq!(p.window(134 * MS), None, "one gap is no period");
        p.on_frame(166 * MS);
        p.on_frame(199 * MS);
        assert_eq!(p.period_ns(), Some(33 * MS));
        let w = p.window(200 * MS).unwrap();
        assert_eq!(
            w,
            PollWindow {
                start_ns: 232 * MS - 300_000,
                end_ns: 232 * MS + 300_000
            }
        );
        assert_eq!(p.window(201 * MS), Some(w), "offered until polled in");
        p.polled();
        assert_eq!(p.window(201 * MS), None, "one poll per expected frame");
        p.on_frame(232 * MS + 50_000);
        assert!(
            p.window(233 * MS).is_some(),
            "the next frame gets its window"
        );
    }

    #[test]
    fn one_late_frame_does_not_move_the_next_due_time() {
        let mut p = FramePacer::new(300);
        for t in [0, 33, 66, 99] {
            p.on_frame(1_000 * MS + t * MS);
        }
        // Frame 4 is 400 µs late (a slow write); frame 5 is still due at 1165 ms.
        p.on_frame(1_132 * MS + 400_000);
        assert_eq!(p.due_ns(), Some(1_165 * MS));
    }

    #[test]
    fn the_period_is_the_median_gap_so_a_dropped_frame_does_not_move_it() {
        let mut p = FramePacer::new(300);
        for t in [0, 33, 66, 132, 165, 198] {
            p.on_frame(1_000 * MS + t * MS);
        }
        assert_eq!(p.period_ns(), Some(33 * MS));
    }

    #[test]
    fn a_late_frame_gets_no_window_and_a_restarted_writer_starts_the_estimate_anew() {
        let mut p = FramePacer::new(300);
        for t in [0, 33, 66, 99] {
            p.on_frame(1_000 * MS + t * MS);
        }
        // The window for the frame due at 1132 ms closed at 1132.3 ms.
        assert_eq!(p.window(1_140 * MS), None);
        // A writer that restarted stamps earlier frames: no prediction until new gaps.
        p.on_frame(5 * MS);
        assert_eq!(p.period_ns(), None);
        assert_eq!(p.window(6 * MS), None);
    }

    #[test]
    fn off_at_zero_and_the_lead_is_bounded_by_a_quarter_of_the_period() {
        let mut off = FramePacer::new(0);
        let mut short = FramePacer::new(2_000);
        for t in [0, 4, 8, 12] {
            off.on_frame(t * MS);
            short.on_frame(t * MS);
        }
        assert_eq!(off.window(12 * MS), None);
        let w = short.window(12 * MS).unwrap();
        assert_eq!((w.start_ns, w.end_ns), (15 * MS, 17 * MS));
    }
}
