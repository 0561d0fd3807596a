//! The processes' own counters, read from the documents they write with `--stats-json`
//! (`fitroom_transport::status::ProcessCounters`: written atomically once a second and at
//! exit). Their log lines are for operators; nothing here parses them.

use fitroom_transport::status::ProcessCounters;
use serde::Serialize;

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

/// The durations of one stage of a process, over its whole run (warm-up included), from
/// its document's `stages`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StageLatency {
    /// `producer` or `processor`.
    pub process: &'static str,
    /// The stage's name in the document (`write`, `filter`, ...).
    pub stage: String,
    #[serde(flatten)]
    pub summary: crate::latency::LatencySummary,
}

/// The stages `doc` (the document of `process`) reports, in its order.
#[must_use]
pub fn stages(doc: &ProcessCounters, process: &'static str) -> Vec<StageLatency> {
    doc.stages
        .iter()
        .map(|s| StageLatency {
            process,
            stage: s.stage.clone(),
            summary: crate::latency::LatencySummary {
                count: s.count,
                p50_us: s.p50_us,
                p99_us: s.p99_us,
                p999_us: s.p999_us,
                max_us: s.max_us,
                mean_us: s.mean_us,
            },
        })
        .collect()
}

fn drop_of(doc: &ProcessCounters, cause: &str) -> u64 {
    doc.drops.get(cause).copied().unwrap_or(0)
}

/// Reads the counters document `text` of `role`; `None` when it is not one.
#[must_use]
pub fn parse(text: &str, role: &str) -> Option<ProcessCounters> {
    let doc: ProcessCounters = serde_json::from_str(text).ok()?;
    (doc.format == fitroom_transport::status::COUNTERS_FORMAT && doc.role == role).then_some(doc)
}

/// The producer's counters from its document.
#[must_use]
pub fn producer_counts(doc: &ProcessCounters) -> ProducerCounts {
    ProducerCounts {
        sent: doc.frames_out,
        dropped_stalled: drop_of(doc, "stalled_reader"),
    }
}

/// The processor's counters from its document.
#[must_use]
pub fn processor_counts(doc: &ProcessCounters) -> ProcessorCounts {
    ProcessorCounts {
        frames_in: doc.frames_in,
        measurements_out: doc.frames_out,
        frames_missed: drop_of(doc, "frame_id_gap"),
        measurements_dropped_no_room: drop_of(doc, "no_room"),
        rejected: doc.rejects.values().sum(),
    }
}

/// The consumer's counters from its document.
#[must_use]
pub fn consumer_counts(doc: &ProcessCounters) -> ConsumerCounts {
    ConsumerCounts {
        measurements_in: doc.frames_in,
        measurements_missed: drop_of(doc, "frame_id_gap"),
        windows_emitted: doc.windows_emitted,
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn stage_durations_come_from_the_document_in_its_order() {
        let producer = r#"{"format":"fitroom-process-counters","role":"producer","stages":[
            {"stage":"loan","count":270,"p50_us":20.0,"p99_us":40.0,"p999_us":50.0,"max_us":60.0,"mean_us":21.0},
            {"stage":"write","count":270,"p50_us":500.0,"p99_us":900.0,"p999_us":950.0,"max_us":1000.0,"mean_us":510.0}]}"#;
        let s = stages(&parse(producer, "producer").unwrap(), "producer");
        assert_eq!(s.len(), 2);
        assert_eq!((s[0].process, s[0].stage.as_str()), ("producer", "loan"));
        assert_eq!(s[1].stage, "write");
        assert_eq!(s[1].summary.count, 270);
        assert_eq!(s[1].summary.p50_us, 500.0);
        assert_eq!(s[1].summary.max_us, 1000.0);
        let none = r#"{"format":"fitroom-process-counters","role":"processor"}"#;
        assert!(stages(&parse(none, "processor").unwrap(), "processor").is_empty());
    }

    #[test]
    fn the_counts_come_from_the_documents_of_the_right_role() {
        let producer = r#"{"format":"fitroom-process-counters","version":1,"role":"producer",
            "frames_in":273,"frames_out":270,"drops":{"stalled_reader":3},"exited":true}"#;
        let doc = parse(producer, "producer").unwrap();
        assert_eq!(
            producer_counts(&doc),
            ProducerCounts {
                sent: 270,
                dropped_stalled: 3
            }
        );
        assert!(parse(producer, "processor").is_none());
        assert!(parse("producer stopped sent=1", "producer").is_none());

        let processor = r#"{"format":"fitroom-process-counters","role":"processor",
            "frames_in":42,"frames_out":41,"drops":{"frame_id_gap":2,"no_room":1},
            "rejects":{"no_subject_pixels":1,"payload_size":0},"a_later_field":{}}"#;
        assert_eq!(
            processor_counts(&parse(processor, "processor").unwrap()),
            ProcessorCounts {
                frames_in: 42,
                measurements_out: 41,
                frames_missed: 2,
                measurements_dropped_no_room: 1,
                rejected: 1,
            }
        );
        let consumer = r#"{"format":"fitroom-process-counters","role":"consumer",
            "frames_in":35,"frames_out":1,"windows_emitted":1,"drops":{"frame_id_gap":1}}"#;
        assert_eq!(
            consumer_counts(&parse(consumer, "consumer").unwrap()),
            ConsumerCounts {
                measurements_in: 35,
                measurements_missed: 1,
                windows_emitted: 1
            }
        );
    }
}
