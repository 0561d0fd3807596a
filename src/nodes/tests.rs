//! In-process tests of the node loops: the real loops over iceoryx2's process-local
//! service, one thread per node, with a test's own service root and iceoryx2 prefix.
//! They cover lossless credit, bounded waits, end of stream, restarts and late joiners
//! without starting a process.

#![allow(clippy::unwrap_used)]

use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use fitroom_processor::{FrameProcessor, ProcessorConfig};
use fitroom_producer::source::{FrameSource, SourceError};
use fitroom_shared_types::services::IpcConfig;
use fitroom_shared_types::{CameraIntrinsics, FrameHeader, FrameMeasurement};
use fitroom_transport::stats::Counts;
use fitroom_transport::{
    FRAMES, HopHeader, HopPayload, HopReader, Local, MEASUREMENTS, ReaderRole, Transport,
};
use fitroom_world::{Rate, SourceConfig};

use super::producer::{ProducerSettings, ProducerStats};

/// A lossless `[ipc]` of the test's own.
fn lossless_ipc(frame_queue: usize, timeout_ms: u64) -> IpcConfig {
    static NEXT: AtomicU32 = AtomicU32::new(0);
    let id = format!(
        "{}n{}",
        std::process::id(),
        NEXT.fetch_add(1, Ordering::Relaxed)
    );
    IpcConfig {
        service_root: format!("fitroom-nodetest-{id}"),
        iceoryx2_prefix: format!("fitroomnt{id}_"),
        lossless: true,
        frame_queue,
        measurement_queue: 4,
        lossless_timeout_ms: timeout_ms,
        silence_warning_ms: 60_000,
        stats_interval_ms: 60_000,
        ..IpcConfig::default()
    }
}

/// Blank 16×12 frames (no subject): the loops, not the method, are under test.
struct TestSource {
    frames: u64,
    made: u64,
    /// After `frames`, wait for this gate and then fail (a producer that dies mid-stream)
    /// instead of ending the stream.
    fail_after: Option<Receiver<()>>,
}

impl TestSource {
    fn new(frames: u64) -> Self {
        Self {
            frames,
            made: 0,
            fail_after: None,
        }
    }
}

impl FrameSource for TestSource {
    fn intrinsics(&self) -> CameraIntrinsics {
        CameraIntrinsics {
            width: 16,
            height: 12,
            fx: 14.0,
            fy: 14.0,
            cx: 7.5,
            cy: 5.5,
        }
    }

    fn frame_period_us(&self) -> u64 {
        1_000
    }

    fn next_frame(
        &mut self,
        header: &mut FrameHeader,
        depth: &mut [u16],
        labels: &mut [u8],
    ) -> Result<bool, SourceError> {
        if self.made == self.frames {
            if let Some(gate) = self.fail_after.take() {
                let _ = gate.recv();
                return Err(SourceError::other(std::io::Error::other(
                    "sensor unplugged",
                )));
            }
            return Ok(false);
        }
        header.timestamp_us = self.made * 33_333;
        header.intrinsics = self.intrinsics();
        header.depth_unit_mm = 1.0;
        depth.fill(0);
        labels.fill(0);
        self.made += 1;
        Ok(true)
    }
}

fn spawn_producer(
    ipc: &IpcConfig,
    source: TestSource,
) -> JoinHandle<anyhow::Result<ProducerStats>> {
    let settings = ProducerSettings {
        ipc: ipc.clone(),
        source: SourceConfig {
            rate: Rate::Max,
            ..SourceConfig::default()
        },
        max_frames: 0,
        source_id: 0,
    };
    std::thread::spawn(move || {
        let transport = Transport::<Local>::open(&settings.ipc, "fitroom-producer")?;
        super::producer::run(&transport, &settings, Box::new(source))
    })
}

fn spawn_processor(ipc: &IpcConfig) -> JoinHandle<anyhow::Result<Counts>> {
    let ipc = ipc.clone();
    std::thread::spawn(move || {
        let transport = Transport::<Local>::open(&ipc, "fitroom-processor")?;
        let processor = FrameProcessor::new(ProcessorConfig::default())?;
        super::processor::run(&transport, true, processor)
    })
}

/// A processor thread and a reader of its measurements (the consumer's place).
#[allow(clippy::type_complexity)]
fn processor_and_its_reader(
    ipc: &IpcConfig,
) -> (
    Transport<Local>,
    HopReader<Local, FrameMeasurement, ()>,
    JoinHandle<anyhow::Result<Counts>>,
) {
    let transport = Transport::<Local>::open(ipc, "fitroom-test").unwrap();
    let measurements = transport
        .reader(MEASUREMENTS, ReaderRole::Pipeline)
        .unwrap();
    (transport, measurements, spawn_processor(ipc))
}

/// Joins `thread`, failing the test (instead of hanging) after 60 s.
fn join<T: Send + 'static>(thread: JoinHandle<anyhow::Result<T>>, what: &str) -> T {
    let (tx, rx) = channel();
    std::thread::spawn(move || {
        let _ = tx.send(thread.join());
    });
    match rx.recv_timeout(Duration::from_secs(60)) {
        Ok(Ok(result)) => result.unwrap(),
        Ok(Err(_)) => panic!("the {what} panicked"),
        Err(RecvTimeoutError::Timeout | RecvTimeoutError::Disconnected) => {
            panic!("the {what} did not finish")
        }
    }
}

/// Takes the next sample's id, waiting up to 20 s; acknowledges it when `ack`.
fn next_id<P: HopPayload + ?Sized, H: HopHeader>(
    reader: &HopReader<Local, P, H>,
    id_of: impl Fn(&H, &P) -> (u64, bool),
    ack: bool,
) -> (u64, bool) {
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        if let Some((id, end)) = reader.take(&id_of).unwrap() {
            if ack {
                reader.acknowledge(id);
            }
            return (id, end);
        }
        assert!(Instant::now() < deadline, "nothing arrived");
        std::thread::sleep(Duration::from_millis(1));
    }
}

fn frame_id(h: &FrameHeader, _: &[u16]) -> (u64, bool) {
    (h.frame_id, h.is_end_of_stream())
}

fn measurement_id(_: &(), m: &FrameMeasurement) -> (u64, bool) {
    (m.frame_id, m.is_end_of_stream())
}

/// Takes samples (acknowledging each) until the end of stream; returns the ids before it.
fn ids_until_end<P: HopPayload + ?Sized, H: HopHeader>(
    reader: &HopReader<Local, P, H>,
    id_of: impl Fn(&H, &P) -> (u64, bool) + Copy,
) -> Vec<u64> {
    let mut ids = Vec::new();
    loop {
        let (id, end) = next_id(reader, id_of, true);
        if end {
            return ids;
        }
        ids.push(id);
    }
}

#[test]
fn lossless_credit_runs_out_at_the_queue_depth_and_acknowledgements_restore_it() {
    // A bound far beyond the join guard: the writer, started after its reader, must not
    // wait out its first deadline before it sees the reader (it did, once).
    let ipc = lossless_ipc(2, 120_000);
    let transport = Transport::<Local>::open(&ipc, "fitroom-test").unwrap();
    let frames = transport.reader(FRAMES, ReaderRole::Pipeline).unwrap();
    let producer = spawn_producer(&ipc, TestSource::new(6));

    // Two frames (the queue depth) arrive; taken but not acknowledged, they use up the
    // credit, so no third one comes although the queue is empty again.
    assert_eq!(next_id(&frames, frame_id, false), (0, false));
    assert_eq!(next_id(&frames, frame_id, false), (1, false));
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(frames.take(frame_id).unwrap(), None);

    // Acknowledging restores it: the rest of the stream follows, in order.
    frames.acknowledge(1);
    assert_eq!(ids_until_end(&frames, frame_id), vec![2, 3, 4, 5]);
    let stats = join(producer, "producer");
    assert_eq!(
        (stats.sent, stats.dropped_stalled, stats.ended),
        (6, 0, true)
    );
}

#[test]
fn a_reader_that_never_acknowledges_slows_the_writer_but_never_freezes_it() {
    let ipc = lossless_ipc(1, 20);
    let transport = Transport::<Local>::open(&ipc, "fitroom-test").unwrap();
    let _stuck = transport.reader(FRAMES, ReaderRole::Pipeline).unwrap();
    let stats = join(spawn_producer(&ipc, TestSource::new(5)), "producer");
    assert!(stats.ended, "{stats:?}");
    assert_eq!(stats.sent, 1, "one frame fills the queue: {stats:?}");
    assert_eq!(stats.dropped_stalled, 4, "the rest waited and were dropped");
}

#[test]
fn the_end_of_stream_passes_the_processor_after_every_frame_and_ends_it() {
    let ipc = lossless_ipc(2, 10_000);
    let (_node, measurements, processor) = processor_and_its_reader(&ipc);
    let producer = spawn_producer(&ipc, TestSource::new(4));
    assert_eq!(
        ids_until_end(&measurements, measurement_id),
        vec![0, 1, 2, 3]
    );
    let totals = join(processor, "processor");
    assert_eq!(totals.taken, 5, "four frames and the end of stream");
    assert_eq!(totals.dropped, 0);
    assert_eq!(totals.rejected, 4, "blank frames have no subject");
    assert!(join(producer, "producer").ended);
}

#[test]
fn a_writer_restarting_mid_stream_is_followed_and_counts_no_drop() {
    let ipc = lossless_ipc(2, 10_000);
    let (_node, measurements, processor) = processor_and_its_reader(&ipc);

    // The first producer dies after three frames, without an end of stream.
    let (unplug, gate) = channel();
    let mut dying = TestSource::new(3);
    dying.fail_after = Some(gate);
    let first = spawn_producer(&ipc, dying);
    let before: Vec<u64> = (0..3)
        .map(|_| next_id(&measurements, measurement_id, true).0)
        .collect();
    assert_eq!(before, vec![0, 1, 2]);
    unplug.send(()).unwrap();
    let (tx, rx) = channel();
    std::thread::spawn(move || {
        let _ = tx.send(first.join());
    });
    let died = rx.recv_timeout(Duration::from_secs(60)).unwrap().unwrap();
    assert!(
        died.is_err(),
        "the first producer ends with its source's error"
    );

    // Its successor counts from 0 again; the processor follows it.
    let second = spawn_producer(&ipc, TestSource::new(2));
    assert_eq!(ids_until_end(&measurements, measurement_id), vec![0, 1]);
    let totals = join(processor, "processor");
    assert_eq!(totals.taken, 6, "five frames and the end of stream");
    assert_eq!(totals.dropped, 0, "a restart is not a gap");
    assert!(join(second, "producer").ended);
}

#[test]
fn a_reader_joining_late_gets_every_frame_of_a_lossless_writer() {
    let ipc = lossless_ipc(2, 10_000);
    let producer = spawn_producer(&ipc, TestSource::new(5));
    // The writer is up and has no reader: it sends nothing and waits.
    std::thread::sleep(Duration::from_millis(300));
    let transport = Transport::<Local>::open(&ipc, "fitroom-test").unwrap();
    let frames = transport.reader(FRAMES, ReaderRole::Pipeline).unwrap();
    assert_eq!(ids_until_end(&frames, frame_id), vec![0, 1, 2, 3, 4]);
    let stats = join(producer, "producer");
    assert_eq!((stats.sent, stats.dropped_stalled), (5, 0));
}

/// `--stats-json`: the processor's last document is written at exit, says so, and holds
/// the run's counters by cause and reason, and the status service carries the same.
#[test]
fn the_stats_json_document_holds_the_run_s_counters_at_exit() {
    let ipc = lossless_ipc(2, 10_000);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("processor.json");
    let transport = Transport::<Local>::open(&ipc, "fitroom-test").unwrap();
    let measurements = transport
        .reader(MEASUREMENTS, ReaderRole::Pipeline)
        .unwrap();
    let processor = {
        let (ipc, path) = (ipc.clone(), path.clone());
        std::thread::spawn(move || {
            let transport = Transport::<Local>::open(&ipc, "fitroom-processor")?;
            let processor = FrameProcessor::new(ProcessorConfig::default())?;
            super::processor::run_with_counters(
                &transport,
                true,
                processor,
                &fitroom_transport::cli::RunOptions {
                    stats_json: Some(path),
                    scheduling: None,
                },
            )
        })
    };
    let status = {
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            match transport.reader(fitroom_transport::STATUS_PROCESSOR, ReaderRole::Tap) {
                Ok(reader) => break reader,
                Err(e) => assert!(Instant::now() < deadline, "no status service: {e}"),
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    };
    let producer = spawn_producer(&ipc, TestSource::new(4));
    assert_eq!(
        ids_until_end(&measurements, measurement_id),
        vec![0, 1, 2, 3]
    );
    join(processor, "processor");
    join(producer, "producer");

    let text = std::fs::read_to_string(&path).unwrap();
    let doc: fitroom_transport::status::ProcessCounters = serde_json::from_str(&text).unwrap();
    assert_eq!(
        doc.format,
        fitroom_transport::status::COUNTERS_FORMAT,
        "{text}"
    );
    assert_eq!(
        (doc.role.as_str(), doc.exited),
        ("processor", true),
        "{text}"
    );
    assert_eq!((doc.frames_in, doc.frames_out), (5, 4), "{text}");
    assert_eq!(doc.drops.values().sum::<u64>(), 0, "{text}");
    assert_eq!(doc.rejects.get("no_tracked_subject"), Some(&4), "{text}");
    assert_eq!(
        doc.latency["capture_to_measurement"].run.samples, 4,
        "{text}"
    );
    // The status service's last document is the file's.
    let mut last = None;
    while let Some(t) = status.take(|(), s| s.text().map(str::to_owned)).unwrap() {
        last = t;
    }
    let published: fitroom_transport::status::ProcessCounters =
        serde_json::from_str(&last.unwrap()).unwrap();
    assert_eq!(published, doc);
}
