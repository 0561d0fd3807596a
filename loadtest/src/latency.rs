//! The latency histograms of one run, built from the `CLOCK_MONOTONIC` stamps the
//! pipeline carries (`FrameHeader::publish_monotonic_ns`, `FrameMeasurement`'s capture /
//! received / measured, `SimulationParameters`' last capture / emitted) and the times the
//! harness saw each sample. Pure: it is fed numbers, it reads no clock.

use std::collections::VecDeque;

use anyhow::anyhow;
use hdrhistogram::Histogram;
use serde::Serialize;

/// The hops that are measured, in report order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Hop {
    /// Producer publish → processor received: the zero-copy hand-off itself.
    Handoff,
    /// Capture (the frame complete in the producer's loan, as a driver hands it over)
    /// → processor received: the publish plus the hand-off. The sensor's own write of
    /// the frame before capture is the producer's `write` stage, reported apart.
    CaptureToReceived,
    /// Processor received → measured: Alg. 1–3 on one frame.
    Processing,
    /// Capture → measured: the per-frame result.
    CaptureToMeasured,
    /// Measured → the harness received the measurement (a subscriber beside the consumer).
    MeasurementHandoff,
    /// Measured (the window's last frame) → parameters emitted by the consumer.
    MeasuredToEmitted,
    /// The window's last capture → parameters emitted.
    LastCaptureToEmitted,
}

impl Hop {
    pub const ALL: [Hop; 7] = [
        Hop::Handoff,
        Hop::CaptureToReceived,
        Hop::Processing,
        Hop::CaptureToMeasured,
        Hop::MeasurementHandoff,
        Hop::MeasuredToEmitted,
        Hop::LastCaptureToEmitted,
    ];

    /// The key in the JSON report.
    #[must_use]
    pub const fn key(self) -> &'static str {
        match self {
            Hop::Handoff => "publish_to_processor_received",
            Hop::CaptureToReceived => "capture_to_processor_received",
            Hop::Processing => "processor_received_to_measured",
            Hop::CaptureToMeasured => "capture_to_measured",
            Hop::MeasurementHandoff => "measured_to_subscriber_received",
            Hop::MeasuredToEmitted => "measured_to_parameters_emitted",
            Hop::LastCaptureToEmitted => "window_last_capture_to_parameters_emitted",
        }
    }

    /// A short label for the table.
    #[must_use]
    pub const fn label(self) -> &'static str {
        match self {
            Hop::Handoff => "hand-off: publish → processor",
            Hop::CaptureToReceived => "capture → processor received",
            Hop::Processing => "processing: received → measured",
            Hop::CaptureToMeasured => "capture → per-frame result",
            Hop::MeasurementHandoff => "measured → subscriber",
            Hop::MeasuredToEmitted => "measured → parameters emitted",
            Hop::LastCaptureToEmitted => "window last capture → parameters",
        }
    }

    const fn index(self) -> usize {
        self as usize
    }
}

/// The quantiles of one hop, in µs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct LatencySummary {
    pub count: u64,
    pub p50_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
    pub mean_us: f64,
}

/// What the harness reads from one measurement.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MeasurementTimes {
    pub source_id: u32,
    pub frame_id: u64,
    pub capture_ns: u64,
    pub received_ns: u64,
    pub measured_ns: u64,
    pub rejected: bool,
}

/// What the harness reads from one parameters sample.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ParametersTimes {
    pub source_id: u32,
    pub last_capture_ns: u64,
    pub emitted_ns: u64,
    pub first_timestamp_us: u64,
    pub last_timestamp_us: u64,
}

/// Counts of what the harness itself saw.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct HarnessCounts {
    /// Frame headers read by the harness's own frames subscriber (live delivery only).
    pub frames_seen: u64,
    pub measurements_seen: u64,
    pub rejected_seen: u64,
    /// Frame ids missing between consecutive measurements the harness saw (frames lost
    /// anywhere upstream of it, including its own queue).
    pub measurement_id_gaps: u64,
    pub parameters_seen: u64,
    /// Measurements whose frame the harness had not seen published (no hand-off sample).
    pub handoff_unmatched: u64,
    /// Parameters whose window's last measurement the harness had not seen.
    pub emitted_unmatched: u64,
}

const FRAME_RING: usize = 4096;
const RECENT_MEASUREMENTS: usize = 512;
const MAX_SERIES_POINTS: usize = 100_000;

/// The histograms and counters of a run (see the module docs).
#[derive(Debug)]
pub struct LatencyCollector {
    histograms: Vec<Histogram<u64>>,
    /// Samples captured before this are counted, not recorded (warm-up).
    record_from_ns: u64,
    /// The run's time origin for the series.
    origin_ns: u64,
    published: Vec<Option<(u32, u64, u64)>>,
    recent: VecDeque<(u32, u64, u64)>,
    last_frame_id: Vec<(u32, u64)>,
    counts: HarnessCounts,
    /// (seconds since origin, capture → measured µs) of every frame, warm-up included,
    /// thinned to a bounded size.
    series: Vec<(f32, f32)>,
    series_stride: u64,
    series_skipped: u64,
    /// Window spans (first → last frame timestamp), µs.
    window_span_us: Histogram<u64>,
    first_measured_ns: Option<u64>,
    last_measured_ns: u64,
    recorded_measurements: u64,
}

fn histogram() -> anyhow::Result<Histogram<u64>> {
    // 1 ns .. 1 h at 3 significant digits.
    Histogram::new_with_bounds(1, 3_600_000_000_000, 3)
        .map_err(|e| anyhow!("cannot create a latency histogram: {e}"))
}

impl LatencyCollector {
    /// A collector whose histograms take samples captured from `record_from_ns` on;
    /// `origin_ns` is time 0 of the plotted series.
    pub fn new(origin_ns: u64, record_from_ns: u64) -> anyhow::Result<Self> {
        Ok(Self {
            histograms: Hop::ALL
                .iter()
                .map(|_| histogram())
                .collect::<Result<_, _>>()?,
            record_from_ns,
            origin_ns,
            published: vec![None; FRAME_RING],
            recent: VecDeque::with_capacity(RECENT_MEASUREMENTS),
            last_frame_id: Vec::new(),
            counts: HarnessCounts::default(),
            series: Vec::new(),
            series_stride: 1,
            series_skipped: 0,
            window_span_us: histogram()?,
            first_measured_ns: None,
            last_measured_ns: 0,
            recorded_measurements: 0,
        })
    }

    fn record(&mut self, hop: Hop, from_ns: u64, to_ns: u64) {
        if from_ns == 0 || to_ns < from_ns {
            return;
        }
        let _ = self.histograms[hop.index()].record((to_ns - from_ns).max(1));
    }

    /// A frame header the harness read: `publish_ns` from the header.
    pub fn on_frame(&mut self, source_id: u32, frame_id: u64, publish_ns: u64) {
        self.counts.frames_seen += 1;
        let slot = usize::try_from(frame_id % FRAME_RING as u64).unwrap_or(0);
        self.published[slot] = Some((source_id, frame_id, publish_ns));
    }

    /// A measurement the harness read at `seen_ns`.
    pub fn on_measurement(&mut self, m: &MeasurementTimes, seen_ns: u64) {
        self.counts.measurements_seen += 1;
        if m.rejected {
            self.counts.rejected_seen += 1;
        }
        match self
            .last_frame_id
            .iter_mut()
            .find(|(s, _)| *s == m.source_id)
        {
            Some((_, last)) => {
                if m.frame_id > *last + 1 {
                    self.counts.measurement_id_gaps += m.frame_id - *last - 1;
                }
                *last = m.frame_id;
            }
            None => self.last_frame_id.push((m.source_id, m.frame_id)),
        }
        if self.recent.len() == RECENT_MEASUREMENTS {
            self.recent.pop_front();
        }
        self.recent
            .push_back((m.source_id, m.capture_ns, m.measured_ns));

        let slot = usize::try_from(m.frame_id % FRAME_RING as u64).unwrap_or(0);
        let publish_ns = match self.published[slot] {
            Some((s, id, publish)) if s == m.source_id && id == m.frame_id => Some(publish),
            _ => None,
        };
        self.push_series(m.capture_ns, m.measured_ns);
        if m.capture_ns < self.record_from_ns {
            return;
        }
        self.recorded_measurements += 1;
        self.first_measured_ns.get_or_insert(m.measured_ns);
        self.last_measured_ns = self.last_measured_ns.max(m.measured_ns);
        match publish_ns {
            Some(publish) => self.record(Hop::Handoff, publish, m.received_ns),
            None => self.counts.handoff_unmatched += 1,
        }
        self.record(Hop::CaptureToReceived, m.capture_ns, m.received_ns);
        self.record(Hop::Processing, m.received_ns, m.measured_ns);
        self.record(Hop::CaptureToMeasured, m.capture_ns, m.measured_ns);
        self.record(Hop::MeasurementHandoff, m.measured_ns, seen_ns);
    }

    fn push_series(&mut self, capture_ns: u64, measured_ns: u64) {
        self.series_skipped += 1;
        if self.series_skipped < self.series_stride {
            return;
        }
        self.series_skipped = 0;
        if self.series.len() >= MAX_SERIES_POINTS {
            // Keep every other point and take half as many from now on.
            let mut keep = false;
            self.series.retain(|_| {
                keep = !keep;
                keep
            });
            self.series_stride *= 2;
        }
        let t_s = capture_ns.saturating_sub(self.origin_ns) as f64 / 1e9;
        let latency_us = measured_ns.saturating_sub(capture_ns) as f64 / 1e3;
        self.series.push((t_s as f32, latency_us as f32));
    }

    /// A parameters sample the harness read.
    pub fn on_parameters(&mut self, p: &ParametersTimes) {
        self.counts.parameters_seen += 1;
        if p.last_capture_ns < self.record_from_ns {
            return;
        }
        self.record(Hop::LastCaptureToEmitted, p.last_capture_ns, p.emitted_ns);
        let _ = self.window_span_us.record(
            p.last_timestamp_us
                .saturating_sub(p.first_timestamp_us)
                .max(1),
        );
        let measured = self
            .recent
            .iter()
            .rev()
            .find(|(s, capture, _)| *s == p.source_id && *capture == p.last_capture_ns)
            .map(|(_, _, measured)| *measured);
        match measured {
            Some(measured) => self.record(Hop::MeasuredToEmitted, measured, p.emitted_ns),
            None => self.counts.emitted_unmatched += 1,
        }
    }

    /// The summary of one hop (`None` when it has no sample).
    #[must_use]
    pub fn summary(&self, hop: Hop) -> Option<LatencySummary> {
        summarise(&self.histograms[hop.index()], 1e3)
    }

    /// The spans of the emitted windows (first → last frame's sensor timestamp), in µs.
    #[must_use]
    pub fn window_span(&self) -> Option<LatencySummary> {
        summarise(&self.window_span_us, 1.0)
    }

    #[must_use]
    pub fn counts(&self) -> HarnessCounts {
        self.counts
    }

    /// (seconds since the run's origin, capture → measured µs) of a subset of frames.
    #[must_use]
    pub fn series(&self) -> &[(f32, f32)] {
        &self.series
    }

    /// The capture → measured histogram (for the distribution plot), in ns.
    #[must_use]
    pub fn capture_to_measured_ns(&self) -> &Histogram<u64> {
        &self.histograms[Hop::CaptureToMeasured.index()]
    }

    /// Measurements recorded after the warm-up, per second of their measured span.
    #[must_use]
    pub fn measured_fps(&self) -> Option<f64> {
        let first = self.first_measured_ns?;
        let span_s = self.last_measured_ns.saturating_sub(first) as f64 / 1e9;
        if span_s <= 0.0 || self.recorded_measurements < 2 {
            return None;
        }
        Some((self.recorded_measurements - 1) as f64 / span_s)
    }
}

/// Quantiles of `h`, whose unit is `per_us` of a µs.
fn summarise(h: &Histogram<u64>, per_us: f64) -> Option<LatencySummary> {
    if h.is_empty() {
        return None;
    }
    let us = |v: u64| v as f64 / per_us;
    Some(LatencySummary {
        count: h.len(),
        p50_us: us(h.value_at_quantile(0.5)),
        p99_us: us(h.value_at_quantile(0.99)),
        p999_us: us(h.value_at_quantile(0.999)),
        max_us: us(h.max()),
        mean_us: h.mean() / per_us,
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn measurement(frame_id: u64, capture_ns: u64) -> MeasurementTimes {
        MeasurementTimes {
            source_id: 0,
            frame_id,
            capture_ns,
            received_ns: capture_ns + 300_000,
            measured_ns: capture_ns + 1_300_000,
            rejected: false,
        }
    }

    #[test]
    fn each_hop_is_the_difference_of_its_two_stamps() {
        let mut c = LatencyCollector::new(0, 0).unwrap();
        c.on_frame(0, 7, 1_000_000 + 250_000);
        c.on_measurement(&measurement(7, 1_000_000), 1_000_000 + 1_400_000);
        let within = |s: Option<LatencySummary>, us: f64| {
            let s = s.unwrap();
            assert!((s.p50_us - us).abs() <= us * 0.002 + 0.01, "{s:?} vs {us}");
        };
        within(c.summary(Hop::Handoff), 50.0);
        within(c.summary(Hop::CaptureToReceived), 300.0);
        within(c.summary(Hop::Processing), 1000.0);
        within(c.summary(Hop::CaptureToMeasured), 1300.0);
        within(c.summary(Hop::MeasurementHandoff), 100.0);
        assert_eq!(c.summary(Hop::MeasuredToEmitted), None);

        c.on_parameters(&ParametersTimes {
            source_id: 0,
            last_capture_ns: 1_000_000,
            emitted_ns: 1_000_000 + 1_300_000 + 2_000_000,
            first_timestamp_us: 0,
            last_timestamp_us: 966_666,
        });
        within(c.summary(Hop::MeasuredToEmitted), 2000.0);
        within(c.summary(Hop::LastCaptureToEmitted), 3300.0);
        within(c.window_span(), 966_666.0);
        assert_eq!(c.counts().emitted_unmatched, 0);
    }

    #[test]
    fn warm_up_samples_are_counted_but_not_recorded() {
        let mut c = LatencyCollector::new(0, 10_000_000).unwrap();
        c.on_measurement(&measurement(0, 5_000_000), 7_000_000);
        c.on_measurement(&measurement(1, 15_000_000), 17_000_000);
        assert_eq!(c.counts().measurements_seen, 2);
        assert_eq!(c.summary(Hop::CaptureToMeasured).unwrap().count, 1);
    }

    #[test]
    fn gaps_in_frame_ids_are_counted_per_source() {
        let mut c = LatencyCollector::new(0, 0).unwrap();
        for (source, id) in [(0, 0), (1, 0), (0, 1), (0, 4), (1, 1)] {
            let m = MeasurementTimes {
                source_id: source,
                ..measurement(id, 1_000 + id)
            };
            c.on_measurement(&m, 2_000_000);
        }
        assert_eq!(c.counts().measurement_id_gaps, 2);
        assert_eq!(c.counts().handoff_unmatched, 5);
    }

    #[test]
    fn the_series_stays_bounded_and_spans_the_run() {
        let mut c = LatencyCollector::new(0, 0).unwrap();
        let n = 3 * MAX_SERIES_POINTS as u64;
        for id in 0..n {
            c.on_measurement(&measurement(id, id * 1_000_000), 0);
        }
        assert!(c.series().len() <= MAX_SERIES_POINTS);
        assert!(c.series().len() >= MAX_SERIES_POINTS / 4);
        let last_t = c.series().last().unwrap().0;
        assert!(last_t > (n as f32 / 1000.0) * 0.9, "{last_t}");
        let fps = c.measured_fps().unwrap();
        assert!((fps - 1000.0).abs() < 1.0, "{fps}");
    }
}
