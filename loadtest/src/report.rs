//! The load-test report: what was run, where every frame went, the latency of each hop,
//! and the processes' resources; as JSON (serde) and as a readable table.

use std::fmt::Write as _;

use serde::Serialize;

use crate::counters::{ConsumerCounts, ProcessorCounts, ProducerCounts, StageLatency};
use crate::latency::{HarnessCounts, Hop, LatencySummary};
use crate::procfs::{ProcResources, ShmFootprint};

/// The run's settings.
#[derive(Clone, Debug, Serialize)]
pub struct RunSettings {
    pub preset: String,
    pub width: u32,
    pub height: u32,
    /// Payload bytes of one frame (depth + labels).
    pub frame_bytes: u64,
    /// `30`, `60`, ... or `max`.
    pub target_rate: String,
    pub delivery: String,
    pub duration_s: f64,
    pub warmup_s: f64,
    pub machine: String,
    /// `/proc/loadavg`'s 1, 5 and 15-minute load averages when the run started and when
    /// it ended (the contention from outside the run).
    pub load_average_start: String,
    pub load_average_end: String,
    /// The neighbour the harness ran beside the pipeline (`--background-load`).
    pub background: crate::background::BackgroundReport,
    /// The processes' `[scheduling]` (`--scheduling on` and the `--sched-*` options), or
    /// `off`.
    pub scheduling: String,
    /// The run's own iceoryx2 service root and file prefix (removed at the end).
    pub service_root: String,
    pub iceoryx2_prefix: String,
}

/// Where every frame went. `offered` = `delivered` + the drops, stage by stage.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct FrameAccounting {
    /// Frames the producer produced (sent or not).
    pub offered: u64,
    /// Measurements the consumer received.
    pub delivered: u64,
    /// Produced, not sent: the lossless processor made no room in time.
    pub dropped_at_producer: u64,
    /// Sent, never taken by the processor (live: its queue overflowed, oldest first).
    pub dropped_in_frame_queue: u64,
    /// Measured, not sent: the lossless consumer made no room in time.
    pub dropped_at_processor: u64,
    /// Sent, never taken by the consumer (live: its queue overflowed).
    pub dropped_in_measurement_queue: u64,
    /// Frames the processor measured as rejected (no subject, ...): delivered, counted.
    pub rejected: u64,
    /// The processor's own count of missing frame ids equals the producer's and frame
    /// queue's drops, and the consumer's equals every drop before it.
    pub counts_agree: bool,
}

impl FrameAccounting {
    /// From the three processes' counters.
    #[must_use]
    pub fn new(
        producer: ProducerCounts,
        processor: ProcessorCounts,
        consumer: ConsumerCounts,
    ) -> Self {
        let offered = producer.sent + producer.dropped_stalled;
        let dropped_in_frame_queue = producer.sent.saturating_sub(processor.frames_in);
        let dropped_in_measurement_queue = processor
            .measurements_out
            .saturating_sub(consumer.measurements_in);
        let before_processor = producer.dropped_stalled + dropped_in_frame_queue;
        let before_consumer = before_processor
            + processor.measurements_dropped_no_room
            + dropped_in_measurement_queue;
        let counts_agree = producer.sent >= processor.frames_in
            && processor.measurements_out >= consumer.measurements_in
            && processor.frames_in
                == processor.measurements_out + processor.measurements_dropped_no_room
            && processor.frames_missed == before_processor
            && consumer.measurements_missed == before_consumer;
        Self {
            offered,
            delivered: consumer.measurements_in,
            dropped_at_producer: producer.dropped_stalled,
            dropped_in_frame_queue,
            dropped_at_processor: processor.measurements_dropped_no_room,
            dropped_in_measurement_queue,
            rejected: processor.rejected,
            counts_agree,
        }
    }

    /// Every drop.
    #[must_use]
    pub fn dropped(&self) -> u64 {
        self.dropped_at_producer
            + self.dropped_in_frame_queue
            + self.dropped_at_processor
            + self.dropped_in_measurement_queue
    }
}

/// One hop's latency.
#[derive(Clone, Debug, Serialize)]
pub struct HopLatency {
    pub hop: &'static str,
    pub description: &'static str,
    #[serde(flatten)]
    pub summary: LatencySummary,
}

/// The resources of the three processes (and of the harness, which shares the cores).
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Resources {
    pub producer: ProcResources,
    pub processor: ProcResources,
    pub consumer: ProcResources,
    pub harness: ProcResources,
    /// Processor + consumer CPU after the warm-up, % of one core.
    pub processor_plus_consumer_cpu_percent: f64,
    /// The largest `/dev/shm` footprint of the run's prefix while it ran.
    pub shared_memory: ShmFootprint,
}

/// The whole report.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    pub format: &'static str,
    pub version: u32,
    pub settings: RunSettings,
    pub frames: FrameAccounting,
    pub producer: ProducerCounts,
    pub processor: ProcessorCounts,
    pub consumer: ConsumerCounts,
    pub harness: HarnessCounts,
    /// Measurements per second that reached the harness after the warm-up.
    pub achieved_fps: Option<f64>,
    /// Measurements the consumer received per second of the whole run.
    pub delivered_fps: f64,
    pub latency: Vec<HopLatency>,
    /// The stages the producer and the processor timed themselves over their whole run
    /// (warm-up included), from their lines at exit: the producer's loan and its source's
    /// write of each frame into the loan (the sensor's own write time, before capture),
    /// the processor's receive, filter, fit, measure and publish.
    pub stages: Vec<StageLatency>,
    /// The span of each emitted window (first → last frame's sensor timestamp).
    pub window_span: Option<LatencySummary>,
    pub resources: Resources,
}

/// The report's `format` key.
pub const REPORT_FORMAT: &str = "fitroom-loadtest-report";

/// Builds the latency list from a summary function.
pub fn hop_latencies(summary: impl Fn(Hop) -> Option<LatencySummary>) -> Vec<HopLatency> {
    Hop::ALL
        .iter()
        .filter_map(|&hop| {
            summary(hop).map(|s| HopLatency {
                hop: hop.key(),
                description: hop.label(),
                summary: s,
            })
        })
        .collect()
}

/// The key of the sensor's write in the latency list.
pub const SENSOR_WRITE_HOP: &str = "sensor_write_into_loan";

/// `latency` with the sensor's own write of each frame (the producer's `write` stage:
/// loan → frame complete, the time before capture) as its first hop, when the producer
/// logged it.
#[must_use]
pub fn with_sensor_write(latency: Vec<HopLatency>, stages: &[StageLatency]) -> Vec<HopLatency> {
    let write = stages
        .iter()
        .find(|s| s.process == "producer" && s.stage == "write")
        .map(|s| HopLatency {
            hop: SENSOR_WRITE_HOP,
            description: "sensor write (before capture)*",
            summary: s.summary,
        });
    write.into_iter().chain(latency).collect()
}

fn ms(us: f64) -> String {
    if us >= 10_000.0 {
        format!("{:.1} ms", us / 1000.0)
    } else {
        format!("{:.3} ms", us / 1000.0)
    }
}

impl Report {
    /// The human-readable table.
    #[must_use]
    pub fn table(&self) -> String {
        let mut t = String::new();
        self.settings_lines(&mut t);
        self.frame_lines(&mut t);
        self.latency_lines(&mut t);
        self.resource_lines(&mut t);
        t
    }

    /// The table's head: what was offered, on what machine, under what load.
    fn settings_lines(&self, t: &mut String) {
        let s = &self.settings;
        let _ = writeln!(
            t,
            "fitroom load test: {} ({}×{}, {} KiB/frame), {}, {} delivery, {:.0} s ({:.0} s warm-up)",
            s.preset,
            s.width,
            s.height,
            s.frame_bytes / 1024,
            if s.target_rate == "max" {
                "as many frames per second as the pipeline takes".to_owned()
            } else {
                format!("{} fps offered", s.target_rate)
            },
            s.delivery,
            s.duration_s,
            s.warmup_s
        );
        let _ = writeln!(t, "machine: {}", s.machine);
        let b = &s.background;
        let _ = writeln!(
            t,
            "background load: {} threads × {} MiB ({} passes, {:.1} GiB/s swept); load average {} at start, {} at end",
            b.threads,
            b.mib_per_thread,
            b.passes,
            b.swept_gib_per_s,
            s.load_average_start,
            s.load_average_end
        );
        let _ = writeln!(t, "scheduling of the three processes: {}", s.scheduling);
        let _ = writeln!(t);
    }

    /// The frames' fate, process by process.
    fn frame_lines(&self, t: &mut String) {
        let f = &self.frames;
        let _ = writeln!(t, "frames");
        let rows = [
            ("offered (produced)", f.offered),
            ("delivered (consumer received)", f.delivered),
            ("dropped, total", f.dropped()),
            ("  at producer (lossless, no room)", f.dropped_at_producer),
            ("  in frame queue (live overflow)", f.dropped_in_frame_queue),
            ("  at processor (lossless, no room)", f.dropped_at_processor),
            (
                "  in measurement queue (overflow)",
                f.dropped_in_measurement_queue,
            ),
            ("rejected by the processor", f.rejected),
            (
                "windows emitted (parameters)",
                self.consumer.windows_emitted,
            ),
        ];
        for (label, value) in rows {
            let _ = writeln!(t, "  {label:<36} {value:>10}");
        }
        let _ = writeln!(
            t,
            "  {:<36} {:>10}",
            "counts agree across processes",
            if f.counts_agree { "yes" } else { "NO" }
        );
        let _ = writeln!(
            t,
            "  {:<36} {:>10}",
            "achieved fps (after warm-up)",
            self.achieved_fps
                .map_or_else(|| "-".to_owned(), |v| format!("{v:.1}"))
        );
        let _ = writeln!(t);
    }

    /// Latency percentiles, end to end and per stage.
    fn latency_lines(&self, t: &mut String) {
        let _ = writeln!(
            t,
            "latency (after warm-up)               count        p50        p99      p99.9        max"
        );
        for h in &self.latency {
            let l = &h.summary;
            let _ = writeln!(
                t,
                "  {:<34} {:>8} {:>10} {:>10} {:>10} {:>10}",
                h.description,
                l.count,
                ms(l.p50_us),
                ms(l.p99_us),
                ms(l.p999_us),
                ms(l.max_us)
            );
        }
        if let Some(w) = &self.window_span {
            let _ = writeln!(
                t,
                "  {:<34} {:>8} {:>10} {:>10} {:>10} {:>10}",
                "window span (first → last frame)",
                w.count,
                ms(w.p50_us),
                ms(w.p99_us),
                ms(w.p999_us),
                ms(w.max_us)
            );
        }
        if !self.stages.is_empty() {
            let _ = writeln!(
                t,
                "  * the producer's own timer over the whole run (warm-up included)"
            );
            let _ = writeln!(t);
            let _ = writeln!(
                t,
                "stages (whole run, own timers)        count        p50        p99      p99.9        max"
            );
            for st in &self.stages {
                let l = &st.summary;
                let _ = writeln!(
                    t,
                    "  {:<34} {:>8} {:>10} {:>10} {:>10} {:>10}",
                    format!("{} {}", st.process, st.stage),
                    l.count,
                    ms(l.p50_us),
                    ms(l.p99_us),
                    ms(l.p999_us),
                    ms(l.max_us)
                );
            }
        }
        let _ = writeln!(t);
    }

    /// CPU, memory and shared memory per process.
    fn resource_lines(&self, t: &mut String) {
        let _ = writeln!(
            t,
            "resources          CPU s  % core (steady)  peak RSS  RSS after warm-up → last (growth)  private RSS (growth)"
        );
        let r = &self.resources;
        for (name, p) in [
            ("producer", &r.producer),
            ("processor", &r.processor),
            ("consumer", &r.consumer),
            ("harness", &r.harness),
        ] {
            let _ = writeln!(
                t,
                "  {name:<12} {:>8.2} {:>16.1} {:>5.1} MiB {:>7.1} → {:>5.1} MiB ({:>5.0} KiB/min) {:>6.1} → {:>5.1} MiB ({:>4.0} KiB/min)",
                p.cpu_s,
                p.cpu_percent_of_core,
                p.peak_rss_mib,
                p.rss_after_warmup_mib,
                p.rss_last_mib,
                p.rss_growth_kib_per_min,
                p.anon_rss_after_warmup_mib,
                p.anon_rss_last_mib,
                p.anon_rss_growth_kib_per_min
            );
        }
        let _ = writeln!(
            t,
            "  processor + consumer: {:.1} % of one core",
            r.processor_plus_consumer_cpu_percent
        );
        let _ = writeln!(
            t,
            "  shared memory: {} files in /dev/shm, {:.1} MiB reserved, {:.1} MiB allocated",
            r.shared_memory.files, r.shared_memory.size_mib, r.shared_memory.allocated_mib
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accounting_adds_up_and_checks_the_processes_gap_counts() {
        let producer = ProducerCounts {
            sent: 100,
            dropped_stalled: 2,
        };
        let processor = ProcessorCounts {
            frames_in: 95,
            measurements_out: 94,
            frames_missed: 7,
            measurements_dropped_no_room: 1,
            rejected: 4,
        };
        let consumer = ConsumerCounts {
            measurements_in: 90,
            measurements_missed: 12,
            windows_emitted: 3,
        };
        let a = FrameAccounting::new(producer, processor, consumer);
        assert_eq!(a.offered, 102);
        assert_eq!(a.delivered, 90);
        assert_eq!(a.dropped_in_frame_queue, 5);
        assert_eq!(a.dropped_in_measurement_queue, 4);
        assert_eq!(a.offered, a.delivered + a.dropped());
        assert!(a.counts_agree);

        let disagreeing = ConsumerCounts {
            measurements_missed: 0,
            ..consumer
        };
        assert!(!FrameAccounting::new(producer, processor, disagreeing).counts_agree);
    }
}
