//! The processes' own counters, read from the `tracing` lines they write to stderr
//! (`producer stopped sent=.. dropped=..`, the processor's and consumer's once-a-second
//! `processor ...` / `consumer ...` lines and their final ones at exit), and the stage
//! durations the producer and processor log at exit (`<stage>_p50_ns=..`). The harness
//! starts the processes with `RUST_LOG=info` and `NO_COLOR=1` so these lines are there
//! and plain; ANSI escapes are stripped anyway.

use serde::Serialize;

/// Removes ANSI escape sequences (`ESC [ ... letter`).
fn strip_ansi(line: &str) -> String {
    let mut out = String::with_capacity(line.len());
    let mut chars = line.chars();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            for d in chars.by_ref() {
                if d.is_ascii_alphabetic() {
                    break;
                }
            }
        } else {
            out.push(c);
        }
    }
    out
}

/// The numeric fields of every line whose message is exactly `message`, in order.
/// A line is `<time> <LEVEL> <target>: <message> key=value ...`.
#[must_use]
pub fn numeric_fields(log: &str, message: &str) -> Vec<Vec<(String, u64)>> {
    let mut found = Vec::new();
    for raw in log.lines() {
        let line = strip_ansi(raw);
        let Some(colon) = line.find(": ") else {
            continue;
        };
        let rest = &line[colon + 2..];
        let tokens: Vec<&str> = rest.split_whitespace().collect();
        let message_end = tokens
            .iter()
            .position(|t| t.contains('='))
            .unwrap_or(tokens.len());
        if tokens[..message_end].join(" ") != message {
            continue;
        }
        let fields = tokens[message_end..]
            .iter()
            .filter_map(|t| {
                let (key, value) = t.split_once('=')?;
                Some((key.to_owned(), value.parse::<u64>().ok()?))
            })
            .collect();
        found.push(fields);
    }
    found
}

fn field(fields: &[(String, u64)], key: &str) -> Option<u64> {
    fields.iter().find(|(k, _)| k == key).map(|(_, v)| *v)
}

/// The producer's counters.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct ProducerCounts {
    pub sent: u64,
    /// Produced but not sent: the lossless reader made no room in time.
    pub dropped_stalled: u64,
}

/// The processor's counters.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct ProcessorCounts {
    /// Frames taken from its queue.
    pub frames_in: u64,
    /// Measurements sent.
    pub measurements_out: u64,
    /// Frame-id gaps it saw (frames the producer never sent or its queue overflowed).
    pub frames_missed: u64,
    /// Measurements not sent because the lossless consumer made no room in time.
    pub measurements_dropped_no_room: u64,
    pub rejected: u64,
}

/// The consumer's counters.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct ConsumerCounts {
    pub measurements_in: u64,
    /// Frame-id gaps it saw between measurements.
    pub measurements_missed: u64,
    pub windows_emitted: u64,
}

/// `producer stopped sent=.. dropped=..`; `None` when the producer never logged it.
#[must_use]
pub fn producer_counts(log: &str) -> Option<ProducerCounts> {
    let lines = numeric_fields(log, "producer stopped");
    let last = lines.last()?;
    Some(ProducerCounts {
        sent: field(last, "sent")?,
        dropped_stalled: field(last, "dropped")?,
    })
}

/// The sums of the processor's interval lines (`processor frames_in=.. out=.. dropped=..
/// rejected=..`), and its count of `measurement dropped` warnings.
#[must_use]
pub fn processor_counts(log: &str) -> Option<ProcessorCounts> {
    let lines = numeric_fields(log, "processor");
    if lines.is_empty() {
        return None;
    }
    let mut counts = ProcessorCounts::default();
    let mut dropped = 0;
    for fields in &lines {
        counts.frames_in += field(fields, "frames_in").unwrap_or(0);
        counts.measurements_out += field(fields, "out").unwrap_or(0);
        counts.rejected += field(fields, "rejected").unwrap_or(0);
        dropped += field(fields, "dropped").unwrap_or(0);
    }
    counts.measurements_dropped_no_room = log
        .lines()
        .filter(|l| l.contains("the consumer made no room in time: measurement dropped"))
        .count() as u64;
    counts.frames_missed = dropped.saturating_sub(counts.measurements_dropped_no_room);
    Some(counts)
}

/// The sums of the consumer's interval lines (`consumer measurements_in=.. dropped=..
/// windows_out=..`).
#[must_use]
pub fn consumer_counts(log: &str) -> Option<ConsumerCounts> {
    let lines = numeric_fields(log, "consumer");
    if lines.is_empty() {
        return None;
    }
    let mut counts = ConsumerCounts::default();
    for fields in &lines {
        counts.measurements_in += field(fields, "measurements_in").unwrap_or(0);
        counts.measurements_missed += field(fields, "dropped").unwrap_or(0);
        counts.windows_emitted += field(fields, "windows_out").unwrap_or(0);
    }
    Some(counts)
}

/// The durations of one stage of a process, over its whole run (warm-up included), as it
/// logged them at exit.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StageLatency {
    /// `producer` or `processor`.
    pub process: &'static str,
    /// The stage's name in the process's line (`write`, `filter`, ...).
    pub stage: String,
    #[serde(flatten)]
    pub summary: crate::latency::LatencySummary,
}

/// Every stage (`<stage>_count=.. <stage>_p50_ns=.. _p99_ns _p999_ns _max_ns _mean_ns`) of
/// the last line whose message is `message`, in the order logged.
fn stages(log: &str, process: &'static str, message: &str) -> Vec<StageLatency> {
    let Some(last) = numeric_fields(log, message).pop() else {
        return Vec::new();
    };
    let us = |stage: &str, key: &str| {
        field(&last, &format!("{stage}_{key}_ns")).map(|ns| ns as f64 / 1e3)
    };
    last.iter()
        .filter_map(|(key, count)| {
            let stage = key.strip_suffix("_count")?;
            Some(StageLatency {
                process,
                stage: stage.to_owned(),
                summary: crate::latency::LatencySummary {
                    count: *count,
                    p50_us: us(stage, "p50")?,
                    p99_us: us(stage, "p99")?,
                    p999_us: us(stage, "p999")?,
                    max_us: us(stage, "max")?,
                    mean_us: us(stage, "mean")?,
                },
            })
        })
        .collect()
}

/// The producer's stages (`loan`, `write`: its source's write of each frame into the
/// loan) from `producer stopped ...`.
#[must_use]
pub fn producer_stages(log: &str) -> Vec<StageLatency> {
    stages(log, "producer", "producer stopped")
}

/// The processor's stages (receive, filter, fit, measure, publish) from its
/// `processor stages ...` line at exit.
#[must_use]
pub fn processor_stages(log: &str) -> Vec<StageLatency> {
    stages(log, "processor", "processor stages")
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    const PRODUCER: &str = "\
2026-12-14T23:41:00.000001Z  INFO fitroom::nodes::producer: producer started service=\"t/frames\" mode=\"live\" width=640 height=480
2026-12-14T23:41:05.000001Z  INFO fitroom::nodes::producer: producer sent=150 dropped=0 readers=2
2026-12-14T23:41:09.000001Z  INFO fitroom::nodes::producer: termination requested
\u{1b}[2m2026-12-14T23:41:09.000002Z\u{1b}[0m \u{1b}[32m INFO\u{1b}[0m \u{1b}[2mfitroom::nodes::producer\u{1b}[0m\u{1b}[2m:\u{1b}[0m producer stopped \u{1b}[3msent\u{1b}[0m\u{1b}[2m=\u{1b}[0m270 dropped=3
";

    #[test]
    fn producer_totals_come_from_its_last_line_even_with_colours() {
        let lines = numeric_fields(&strip_ansi(PRODUCER), "producer stopped");
        assert_eq!(lines.len(), 1);
        assert_eq!(
            producer_counts(PRODUCER).unwrap(),
            ProducerCounts {
                sent: 270,
                dropped_stalled: 3
            }
        );
        assert_eq!(producer_counts("nothing here\n"), None);
    }

    #[test]
    fn processor_intervals_are_summed_and_no_room_drops_separated() {
        let log = "\
t  INFO fitroom::nodes::processor: processor started service=\"x\"
t  INFO fitroom::nodes::processor: processor frames_in=30 out=30 dropped=2 rejected=1 p50_us=900 p99_us=1500 total_in=30 total_dropped=2 waiting_for_consumer=false
t  WARN fitroom::nodes::processor: the consumer made no room in time: measurement dropped frame_id=40
t  INFO fitroom::nodes::processor: processor frames_in=12 out=11 dropped=1 rejected=0 p50_us=900 p99_us=1500 total_in=42 total_dropped=3 waiting_for_consumer=false
t  INFO fitroom::nodes::processor: processor stopped
";
        let c = processor_counts(log).unwrap();
        assert_eq!(
            c,
            ProcessorCounts {
                frames_in: 42,
                measurements_out: 41,
                frames_missed: 2,
                measurements_dropped_no_room: 1,
                rejected: 1,
            }
        );
    }

    #[test]
    fn consumer_intervals_are_summed() {
        let log = "\
t  INFO fitroom::nodes::consumer: consumer started service=\"x\"
t  INFO fitroom::nodes::consumer: consumer measurements_in=30 dropped=0 rejected=0 windows_out=1 p50_us=1 p99_us=2 total_in=30 total_dropped=0 total_windows=1 open_sessions=1
t  INFO fitroom::nodes::consumer: consumer measurements_in=5 dropped=1 rejected=0 windows_out=0 p50_us=1 p99_us=2 total_in=35 total_dropped=1 total_windows=1 open_sessions=1
t  INFO fitroom::nodes::consumer: consumer stopped frames_in=35 frames_used=35
";
        assert_eq!(
            consumer_counts(log).unwrap(),
            ConsumerCounts {
                measurements_in: 35,
                measurements_missed: 1,
                windows_emitted: 1
            }
        );
    }

    #[test]
    fn stage_durations_come_from_the_exit_line_in_us() {
        let log = "\
t  INFO fitroom::nodes::producer: producer stopped sent=270 dropped=0 loan_count=270 loan_p50_ns=20000 loan_p99_ns=40000 loan_p999_ns=50000 loan_max_ns=60000 loan_mean_ns=21000 write_count=270 write_p50_ns=500000 write_p99_ns=900000 write_p999_ns=950000 write_max_ns=1000000 write_mean_ns=510000
";
        let s = producer_stages(log);
        assert_eq!(s.len(), 2);
        assert_eq!((s[0].process, s[0].stage.as_str()), ("producer", "loan"));
        assert_eq!(s[1].stage, "write");
        assert_eq!(s[1].summary.count, 270);
        assert_eq!(s[1].summary.p50_us, 500.0);
        assert_eq!(s[1].summary.max_us, 1000.0);
        assert_eq!(producer_counts(log).unwrap().sent, 270);
        assert!(processor_stages(log).is_empty());
        assert!(producer_stages("t  INFO x: producer stopped sent=1 dropped=0\n").is_empty());
    }
}
