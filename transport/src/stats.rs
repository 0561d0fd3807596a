//! Per-hop statistics: what a reader took, the frame-id gaps (samples the writer sent but
//! this reader never saw, i.e. live-mode overflow upstream), rejections, what it wrote
//! on, and a latency histogram, per interval and in total.

use hdrhistogram::Histogram;

/// Counters of one interval or of the whole run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counts {
    pub taken: u64,
    pub dropped: u64,
    pub rejected: u64,
    pub written: u64,
}

/// One interval's report.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Report {
    pub interval: Counts,
    pub total: Counts,
    pub p50_us: u64,
    pub p99_us: u64,
    /// The interval's largest latency (0 when it had none).
    pub max_us: u64,
}

/// Latency percentiles of a run (µs; all 0 without samples).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct Percentiles {
    pub samples: u64,
    pub p50_us: u64,
    pub p99_us: u64,
    pub max_us: u64,
}

fn percentiles(h: &Histogram<u64>) -> Percentiles {
    if h.is_empty() {
        return Percentiles::default();
    }
    Percentiles {
        samples: h.len(),
        p50_us: h.value_at_quantile(0.5),
        p99_us: h.value_at_quantile(0.99),
        max_us: h.max(),
    }
}

/// What a node calls its counters in its statistics line.
#[derive(Clone, Copy, Debug)]
pub struct FieldNames {
    pub taken: &'static str,
    pub written: &'static str,
    /// The total of `written`, where the node reports it.
    pub total_written: Option<&'static str>,
}

impl Report {
    /// The statistics line's `key=value` fields, in the names the node gives them:
    /// taken, written, dropped, rejected, p50_us, p99_us, total_in, total_dropped and
    /// the total written.
    #[must_use]
    pub fn fields(&self, names: &FieldNames) -> String {
        let mut line = format!(
            "{}={} {}={} dropped={} rejected={} p50_us={} p99_us={} total_in={} total_dropped={}",
            names.taken,
            self.interval.taken,
            names.written,
            self.interval.written,
            self.interval.dropped,
            self.interval.rejected,
            self.p50_us,
            self.p99_us,
            self.total.taken,
            self.total.dropped
        );
        if let Some(total) = names.total_written {
            line.push_str(&format!(" {total}={}", self.total.written));
        }
        line
    }
}

/// A reader's statistics.
#[derive(Debug)]
pub struct HopStats {
    interval: Counts,
    total: Counts,
    expected_id: Option<u64>,
    latency_us: Histogram<u64>,
    /// The whole run's latencies (the counters' document).
    run_latency_us: Histogram<u64>,
}

impl HopStats {
    /// Latencies from 1 µs to 60 s, 3 significant digits.
    ///
    /// # Errors
    /// Only if hdrhistogram rejects these bounds.
    pub fn new() -> Result<Self, hdrhistogram::CreationError> {
        Ok(Self {
            interval: Counts::default(),
            total: Counts::default(),
            expected_id: None,
            latency_us: Histogram::new_with_bounds(1, 60_000_000, 3)?,
            run_latency_us: Histogram::new_with_bounds(1, 60_000_000, 3)?,
        })
    }

    /// A sample `id` was taken; returns the ids skipped since the previous one. A writer
    /// that restarted counts from 0 again: the count follows it.
    pub fn on_taken(&mut self, id: u64) -> u64 {
        let gap = match self.expected_id {
            Some(expected) if id > expected => id - expected,
            _ => 0,
        };
        self.expected_id = Some(id.saturating_add(1));
        self.interval.taken += 1;
        self.total.taken += 1;
        self.interval.dropped += gap;
        self.total.dropped += gap;
        gap
    }

    /// `n` samples were dropped here (not delivered on).
    pub fn on_dropped(&mut self, n: u64) {
        self.interval.dropped += n;
        self.total.dropped += n;
    }

    pub fn on_rejected(&mut self) {
        self.interval.rejected += 1;
        self.total.rejected += 1;
    }

    pub fn on_written(&mut self) {
        self.interval.written += 1;
        self.total.written += 1;
    }

    /// Records one latency (µs; 0 counts as 1).
    pub fn on_latency_us(&mut self, us: u64) {
        let _ = self.latency_us.record(us.max(1));
        let _ = self.run_latency_us.record(us.max(1));
    }

    /// The whole run's latency percentiles.
    #[must_use]
    pub fn run_latency(&self) -> Percentiles {
        percentiles(&self.run_latency_us)
    }

    #[must_use]
    pub fn total(&self) -> Counts {
        self.total
    }

    /// The interval's report; starts a new interval.
    pub fn take_report(&mut self) -> Report {
        let p = percentiles(&self.latency_us);
        let report = Report {
            interval: self.interval,
            total: self.total,
            p50_us: p.p50_us,
            p99_us: p.p99_us,
            max_us: p.max_us,
        };
        self.interval = Counts::default();
        self.latency_us.reset();
        report
    }
}

/// One stage's durations over the whole run, in µs: an entry of the counters document's
/// `stages` (docs/contracts.md, Status services).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct StageDurations {
    /// The stage's name (`loan`, `write`; `receive`, `filter`, `fit`, `measure`,
    /// `publish`).
    pub stage: String,
    pub count: u64,
    pub p50_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
    pub mean_us: f64,
}

/// Whole-run durations of a node's stages (e.g. the sensor's write of a frame into its
/// loan, or the processor's filter, fit and measure), one histogram per stage in ns, for
/// the node's line at exit: `<stage>_count=.. <stage>_p50_ns=.. <stage>_p99_ns=..
/// <stage>_p999_ns=.. <stage>_max_ns=.. <stage>_mean_ns=..` per stage.
#[derive(Debug)]
pub struct StageTimes {
    stages: Vec<(&'static str, Histogram<u64>)>,
}

impl StageTimes {
    /// Durations from 1 ns to 60 s, 3 significant digits, for each of `names`.
    ///
    /// # Errors
    /// Only if hdrhistogram rejects these bounds.
    pub fn new(names: &[&'static str]) -> Result<Self, hdrhistogram::CreationError> {
        let stages = names
            .iter()
            .map(|&name| Ok((name, Histogram::new_with_bounds(1, 60_000_000_000, 3)?)))
            .collect::<Result<_, hdrhistogram::CreationError>>()?;
        Ok(Self { stages })
    }

    /// Records stage `index` (of the names given to [`new`](Self::new)) as lasting from
    /// `from_ns` to `to_ns` (clock stamps); an unknown index or a stamp that runs
    /// backwards is ignored, 0 ns counts as 1.
    pub fn record(&mut self, index: usize, from_ns: u64, to_ns: u64) {
        if let (Some((_, h)), Some(ns)) = (self.stages.get_mut(index), to_ns.checked_sub(from_ns)) {
            let _ = h.record(ns.max(1));
        }
    }

    /// Every stage that has samples, in the order of [`new`](Self::new)'s names, in µs
    /// (the counters document's `stages`).
    #[must_use]
    pub fn summaries(&self) -> Vec<StageDurations> {
        let us = |ns: u64| ns as f64 / 1e3;
        self.stages
            .iter()
            .filter(|(_, h)| !h.is_empty())
            .map(|(name, h)| StageDurations {
                stage: (*name).to_owned(),
                count: h.len(),
                p50_us: us(h.value_at_quantile(0.5)),
                p99_us: us(h.value_at_quantile(0.99)),
                p999_us: us(h.value_at_quantile(0.999)),
                max_us: us(h.max()),
                mean_us: h.mean() / 1e3,
            })
            .collect()
    }

    /// The `key=value` fields of every stage that has samples (see the type's docs).
    #[must_use]
    pub fn fields(&self) -> String {
        let mut line = String::new();
        for (name, h) in self.stages.iter().filter(|(_, h)| !h.is_empty()) {
            if !line.is_empty() {
                line.push(' ');
            }
            line.push_str(&format!(
                "{name}_count={} {name}_p50_ns={} {name}_p99_ns={} {name}_p999_ns={} \
                 {name}_max_ns={} {name}_mean_ns={}",
                h.len(),
                h.value_at_quantile(0.5),
                h.value_at_quantile(0.99),
                h.value_at_quantile(0.999),
                h.max(),
                h.mean().round() as u64
            ));
        }
        line
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_count_as_drops_and_a_restarted_writer_is_followed() {
        let mut s = HopStats::new().unwrap();
        assert_eq!(s.on_taken(0), 0);
        assert_eq!(s.on_taken(3), 2);
        assert_eq!(s.on_taken(0), 0); // restarted writer
        assert_eq!(s.on_taken(1), 0);
        s.on_latency_us(0);
        s.on_latency_us(100);
        let r = s.take_report();
        assert_eq!(r.interval.taken, 4);
        assert_eq!(r.interval.dropped, 2);
        assert_eq!(r.p50_us, 1);
        assert!(r.p99_us >= 100);
        assert!(r.max_us >= 100 && r.max_us < 101);
        let run = s.run_latency();
        assert_eq!((run.samples, run.p50_us), (2, 1));
        assert_eq!(s.take_report().interval, Counts::default());
        assert_eq!(s.total().dropped, 2);
        let names = FieldNames {
            taken: "frames_in",
            written: "out",
            total_written: Some("total_out"),
        };
        assert_eq!(
            r.fields(&names),
            "frames_in=4 out=0 dropped=2 rejected=0 p50_us=1 p99_us=100 total_in=4 \
             total_dropped=2 total_out=0"
        );
    }

    #[test]
    fn stage_times_report_each_stage_with_samples_by_name() {
        let mut t = StageTimes::new(&["write", "filter"]).unwrap();
        assert_eq!(t.fields(), "");
        t.record(0, 1_000, 1_500);
        t.record(0, 2_000, 2_000);
        t.record(0, 5_000, 4_000); // backwards: ignored
        t.record(7, 0, 10); // no such stage: ignored
        assert_eq!(
            t.fields(),
            "write_count=2 write_p50_ns=1 write_p99_ns=500 write_p999_ns=500 write_max_ns=500 \
             write_mean_ns=251"
        );
        t.record(1, 0, 2_000_000);
        assert!(t.fields().contains(" filter_count=1 "), "{}", t.fields());
        let summaries = t.summaries();
        assert_eq!(
            summaries
                .iter()
                .map(|s| (s.stage.as_str(), s.count))
                .collect::<Vec<_>>(),
            [("write", 2), ("filter", 1)]
        );
        assert_eq!(summaries[0].max_us, 0.5);
        assert!((summaries[1].p50_us - 2_000.0).abs() < 2.0, "{summaries:?}");
    }
}
