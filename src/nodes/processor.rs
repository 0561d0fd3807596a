//! The processor process: wakes on the frames hop, reads each frame in place in shared
//! memory, and lets [`FrameProcessor::process_frame`] write its measurement straight
//! into a loaned measurements sample; the shell stamps only the receive and measure
//! times.
//!
//! Every frame taken is acknowledged (the producer's lossless credit). In lossless mode
//! the processor takes a frame only while the consumer has room for its measurement,
//! waiting at most `ipc.lossless-timeout-ms`. Frame-id gaps are counted as frames dropped
//! upstream. Once a second it logs frames in/out/dropped/rejected and the p50/p99 latency
//! from capture to measurement.

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::time::Duration;

use anyhow::Context;
use bytemuck::Zeroable as _;
use fitroom_processor::{FrameProcessor, ProcessorConfig, Stage};
use fitroom_shared_types::frame::monotonic_now_ns;
use fitroom_shared_types::services::IpcConfig;
use fitroom_shared_types::{FrameHeader, FrameMeasurement};
use fitroom_transport::cli::{CommonArgs, RunOptions};
use fitroom_transport::credit::{Admit, Credit};
use fitroom_transport::pacing::FramePacer;
use fitroom_transport::sched::open_then_apply;
use fitroom_transport::stats::{FieldNames, HopStats, Report, StageTimes};
use fitroom_transport::status::{Counters, HopLatency};
use fitroom_transport::{
    FRAMES, Flow, HopReader, HopWriter, Ipc, MEASUREMENTS, NodeService, Pacing, Publish,
    ReaderRole, Transport, Wake, WakeKey, Wakers,
};

/// Command-line arguments of `fitroom processor`.
#[derive(Clone, Debug, Default, clap::Args)]
pub struct ProcessorArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Exits (after forwarding it) at the first end of stream.
    #[arg(long)]
    pub exit_on_end_of_stream: bool,
}

impl fitroom_transport::cli::LogLevel for ProcessorArgs {
    fn log_level(&self) -> &str {
        &self.common.log_level
    }
}

/// `fitroom processor`: runs until SIGTERM/SIGINT (or the end of stream with
/// `--exit-on-end-of-stream`).
pub fn main(args: &ProcessorArgs) -> anyhow::Result<()> {
    let options = args.common.run_options()?;
    let config: ProcessorConfig = args.common.section("processor")?;
    let processor = FrameProcessor::new(config).context("in [processor]")?;
    let transport = Transport::<Ipc>::open(&args.common.ipc()?, "fitroom-processor")?;
    run_with_counters(&transport, args.exit_on_end_of_stream, processor, &options).map(|_| ())
}

/// Runs the processor loop; returns the run's totals.
pub fn run<S: NodeService>(
    transport: &Transport<S>,
    exit_on_end_of_stream: bool,
    processor: FrameProcessor,
) -> anyhow::Result<fitroom_transport::stats::Counts> {
    run_with_counters(
        transport,
        exit_on_end_of_stream,
        processor,
        &RunOptions::default(),
    )
}

/// [`run`], with the counters also written to `--stats-json` and `[scheduling]` applied
/// once the ports are open.
pub fn run_with_counters<S: NodeService>(
    transport: &Transport<S>,
    exit_on_end_of_stream: bool,
    mut processor: FrameProcessor,
    options: &RunOptions,
) -> anyhow::Result<fitroom_transport::stats::Counts> {
    let ipc = transport.ipc();
    let ((frames, measurements, mut counters), scheduling) = open_then_apply(
        options.scheduling.as_ref(),
        "processor",
        &ipc.iceoryx2_prefix,
        || {
            let frames = transport.reader(FRAMES, ReaderRole::Pipeline)?;
            let measurements = transport.writer(MEASUREMENTS, 0)?;
            let counters = Counters::open(transport, "processor", options.stats_json.clone());
            Ok::<_, anyhow::Error>((frames, measurements, counters))
        },
    )?;
    counters.doc().scheduling = scheduling;
    let mut wakers = Wakers::new();
    let frames_key = wakers.listen(&frames, Some(Duration::from_millis(ipc.silence_warning_ms)));
    let stats_key = wakers.every(Duration::from_millis(ipc.stats_interval_ms));
    let _acks = wakers.listen(&measurements, Some(ipc.lossless_timeout()));
    tracing::info!(
        service = frames.service_name(),
        mode = if ipc.lossless { "lossless" } else { "live" },
        "processor started"
    );
    let timeout_ns = u64::try_from(ipc.lossless_timeout().as_nanos()).unwrap_or(u64::MAX);
    let mut node = ProcessorNode {
        ipc,
        frames: &frames,
        measurements: &measurements,
        processor: &mut processor,
        credit: Credit::new(ipc.measurement_queue, timeout_ns, 1),
        stats: HopStats::new().context("cannot create the latency histogram")?,
        stage_times: StageTimes::new(&STAGES).context("cannot create the stage histograms")?,
        end_of_stream: false,
        silent_logged: false,
        counters,
        dropped_no_room: 0,
        rejects: BTreeMap::new(),
        woke_ns: 0,
    };
    // `[scheduling] spin-before-frame-us`: poll for each expected frame, timed as the
    // stage `poll` (each window's poll, whether the frame came or not).
    let pacer = RefCell::new(FramePacer::new(options.spin_before_frame_us()));
    let polls = RefCell::new(Vec::<(u64, u64, bool)>::new());
    let ready = || frames.has_samples();
    let on_poll = |start: u64, end: u64, came: bool| polls.borrow_mut().push((start, end, came));
    let pacing = (options.spin_before_frame_us() > 0).then_some(Pacing {
        pacer: &pacer,
        ready: &ready,
        on_poll: &on_poll,
    });
    wakers.run_paced(pacing, |wake| {
        for (start, end, came) in polls.borrow_mut().drain(..) {
            node.on_poll(start, end, came);
        }
        node.step(wake, frames_key, stats_key, &pacer)?;
        Ok::<_, anyhow::Error>(if node.end_of_stream && exit_on_end_of_stream {
            Flow::Stop
        } else {
            Flow::Continue
        })
    })?;
    if node.end_of_stream && exit_on_end_of_stream {
        node.wait_for_final_ack()?;
    }
    node.counters.doc().exited = true;
    node.log_stats(false);
    tracing::info!("processor stages {}", node.stage_times.fields());
    tracing::info!("processor stopped");
    Ok(node.stats.total())
}

/// The stages the processor times, logged at exit as `processor stages <stage>_p50_ns=..`:
/// per measured frame that was queued when the wait ended, `wake` (the producer's
/// publish stamp → the processor's wait ended: the send, the event and the wake-up of a
/// sleeping process, or the poll that found the frame) and `dispatch` (→ received); per
/// measured frame, received → the measurement's sample loaned (`receive`: the frame's
/// acknowledgement and the loan), Alg. 1, Alg. 2, the floor and Table 1, and the
/// measurement's send and wake-up (`publish`); and with `spin-before-frame-us` each poll
/// window's busy time, `poll` where the frame came in the window and `poll_missed` where
/// it did not (the two counts × means are the CPU the polls cost).
const STAGES: [&str; 9] = [
    "wake",
    "dispatch",
    "receive",
    "filter",
    "fit",
    "measure",
    "publish",
    "poll",
    "poll_missed",
];
/// The index of `poll` in [`STAGES`] (`poll_missed` follows it).
const POLL_STAGE: usize = 7;

/// The clock at each end of [`STAGES`] of one frame (0: not reached).
#[derive(Clone, Copy, Debug, Default)]
struct StageStamps {
    /// The frame's publish stamp and the end of the wait that found it (both 0 when the
    /// frame came while the previous one was processed: no wake-up of its own).
    published_ns: u64,
    woke_ns: u64,
    received_ns: u64,
    loaned_ns: u64,
    filtered_ns: u64,
    fitted_ns: u64,
    measured_ns: u64,
    sent_ns: u64,
}

impl StageStamps {
    /// Records a frame that went through every stage (a rejected one does not).
    fn record(&self, times: &mut StageTimes) {
        if self.measured_ns == 0 || self.sent_ns == 0 {
            return;
        }
        if self.woke_ns != 0 && self.published_ns != 0 && self.published_ns <= self.woke_ns {
            times.record(0, self.published_ns, self.woke_ns);
            times.record(1, self.woke_ns, self.received_ns);
        }
        let ends = [
            self.received_ns,
            self.loaned_ns,
            self.filtered_ns,
            self.fitted_ns,
            self.measured_ns,
            self.sent_ns,
        ];
        for (index, pair) in ends.windows(2).enumerate() {
            times.record(index + 2, pair[0], pair[1]);
        }
    }
}

struct ProcessorNode<'a, S: NodeService> {
    ipc: &'a IpcConfig,
    frames: &'a HopReader<S, [u16], FrameHeader>,
    measurements: &'a HopWriter<S, FrameMeasurement, ()>,
    processor: &'a mut FrameProcessor,
    /// Lossless: the consumer's room for measurements.
    credit: Credit,
    stats: HopStats,
    stage_times: StageTimes,
    end_of_stream: bool,
    silent_logged: bool,
    /// The counters' document, published at the statistics point.
    counters: Counters<S>,
    /// Measurements not sent: the consumer made no room in time.
    dropped_no_room: u64,
    rejects: BTreeMap<&'static str, u64>,
    /// The end of the last wait, until a frame that was queued then is taken.
    woke_ns: u64,
}

impl<S: NodeService> ProcessorNode<'_, S> {
    /// One poll window's poll ([`STAGES`]' `poll`).
    fn on_poll(&mut self, start_ns: u64, end_ns: u64, came: bool) {
        let stage = if came { POLL_STAGE } else { POLL_STAGE + 1 };
        self.stage_times.record(stage, start_ns, end_ns);
    }

    fn step(
        &mut self,
        wake: Wake,
        frames_key: Option<WakeKey>,
        stats_key: WakeKey,
        pacer: &RefCell<FramePacer>,
    ) -> anyhow::Result<()> {
        self.woke_ns = wake.woke_ns();
        self.measurements.drain_acks(|id| self.credit.on_ack(id));
        if frames_key.is_some_and(|k| wake.missed(k)) && !self.silent_logged {
            tracing::warn!(
                after_ms = self.ipc.silence_warning_ms,
                "no frames: the producer is silent"
            );
            self.silent_logged = true;
        }
        self.process_available(pacer)?;
        if wake.fired(stats_key) {
            let waiting = self.measurements.is_acknowledged()
                && (self.measurements.readers() == 0 || !self.credit.has_room());
            self.log_stats(waiting);
        }
        Ok(())
    }

    /// Takes every queued frame (lossless: while the consumer has room).
    fn process_available(&mut self, pacer: &RefCell<FramePacer>) -> anyhow::Result<()> {
        let lossless = self.measurements.is_acknowledged();
        loop {
            let mut deliver = true;
            if lossless {
                // Nothing is measured before a consumer is there to take it.
                if self.measurements.readers() == 0 {
                    return Ok(());
                }
                match self.credit.admit(monotonic_now_ns()) {
                    Admit::Send => {}
                    Admit::Wait => return Ok(()),
                    // The consumer made no room in time: this frame's result is dropped.
                    Admit::Expired => deliver = false,
                }
            }
            let frames = self.frames;
            let measurements = self.measurements;
            let processor = &mut *self.processor;
            let mut t = StageStamps::default();
            let woke_ns = std::mem::take(&mut self.woke_ns);
            let taken = frames.take(|header, payload| {
                t.received_ns = monotonic_now_ns();
                if !header.is_end_of_stream() {
                    pacer.borrow_mut().on_frame(header.publish_monotonic_ns);
                }
                if header.publish_monotonic_ns <= woke_ns {
                    t.published_ns = header.publish_monotonic_ns;
                    t.woke_ns = woke_ns;
                }
                frames.acknowledge(header.frame_id);
                let mut measured = FrameMeasurement::zeroed();
                let publish = measurements.write(FrameMeasurement::zeroed(), |m| {
                    t.loaned_ns = monotonic_now_ns();
                    m.received_monotonic_ns = t.received_ns;
                    processor.process_frame_observed(header, payload, m, &mut |stage| {
                        let now = monotonic_now_ns();
                        match stage {
                            Stage::Filtered => t.filtered_ns = now,
                            Stage::Fitted => t.fitted_ns = now,
                            Stage::Measured => t.measured_ns = now,
                        }
                    });
                    m.measured_monotonic_ns = monotonic_now_ns();
                    measured = *m;
                    Ok(if deliver || m.is_end_of_stream() {
                        Publish::Send
                    } else {
                        Publish::Discard
                    })
                });
                if matches!(publish, Ok(Publish::Send)) {
                    t.sent_ns = monotonic_now_ns();
                }
                publish.map(|p| (p, measured))
            });
            t.record(&mut self.stage_times);
            let (publish, m) = match taken {
                Ok(Some(result)) => result?,
                Ok(None) => return Ok(()),
                Err(e) => {
                    tracing::warn!("{e}");
                    return Ok(());
                }
            };
            self.account(publish, &m);
        }
    }

    fn account(&mut self, publish: Publish, m: &FrameMeasurement) {
        self.silent_logged = false;
        self.stats.on_taken(m.frame_id);
        if self.stats.total().taken == 1 {
            // The producer's segment is mapped now that its first frame came.
            fitroom_transport::sched::prefault(&self.ipc.iceoryx2_prefix);
        }
        if m.is_end_of_stream() {
            self.end_of_stream = true;
            tracing::info!(frame_id = m.frame_id, "end of stream");
        }
        match publish {
            Publish::Discard => {
                self.stats.on_dropped(1);
                self.dropped_no_room += 1;
                tracing::warn!(
                    frame_id = m.frame_id,
                    "the consumer made no room in time: measurement dropped"
                );
            }
            Publish::Send => {
                if self.measurements.is_acknowledged() {
                    self.credit.on_sent(m.frame_id);
                }
                if !m.is_end_of_stream() {
                    self.stats.on_written();
                    if m.rejected != 0 {
                        self.stats.on_rejected();
                    }
                    if let Err(reason) = m.status() {
                        *self.rejects.entry(reason.label()).or_default() += 1;
                    }
                    self.stats.on_latency_us(
                        m.measured_monotonic_ns
                            .saturating_sub(m.capture_monotonic_ns)
                            / 1000,
                    );
                }
            }
        }
    }

    /// Waits (bounded) until the consumer took the end of stream, so exiting cannot take
    /// it out of shared memory first.
    fn wait_for_final_ack(&mut self) -> anyhow::Result<()> {
        if self.credit.all_acknowledged() {
            return Ok(());
        }
        let mut wakers = Wakers::new();
        let Some(acks) = wakers.listen(self.measurements, Some(self.ipc.lossless_timeout())) else {
            return Ok(());
        };
        wakers.run(|wake| {
            self.measurements.drain_acks(|id| self.credit.on_ack(id));
            let done = self.credit.all_acknowledged() || wake.missed(acks);
            Ok::<_, anyhow::Error>(if done { Flow::Stop } else { Flow::Continue })
        })?;
        Ok(())
    }

    fn log_stats(&mut self, waiting_for_consumer: bool) {
        const NAMES: FieldNames = FieldNames {
            taken: "frames_in",
            written: "out",
            total_written: None,
        };
        let report = self.stats.take_report();
        self.publish_counters(&report);
        let fields = report.fields(&NAMES);
        // p50_us / p99_us: capture of the frame → its measurement published, per second.
        tracing::info!(
            "processor {fields} latency=capture_to_measurement \
             waiting_for_consumer={waiting_for_consumer}"
        );
    }

    /// The counters' document from the interval's `report`, published.
    fn publish_counters(&mut self, report: &Report) {
        let total = self.stats.total();
        let run_latency = self.stats.run_latency();
        let stages = self.stage_times.summaries();
        let doc = self.counters.doc();
        doc.stages = stages;
        doc.frames_in = total.taken;
        doc.frames_out = total.written;
        doc.drops = BTreeMap::from([
            (
                "frame_id_gap".to_owned(),
                total.dropped.saturating_sub(self.dropped_no_room),
            ),
            ("no_room".to_owned(), self.dropped_no_room),
        ]);
        doc.rejects = self
            .rejects
            .iter()
            .map(|(k, v)| ((*k).to_owned(), *v))
            .collect();
        doc.latency = BTreeMap::from([(
            "capture_to_measurement".to_owned(),
            HopLatency::of(report, run_latency),
        )]);
        self.counters.publish();
    }
}

/// Logs a failure of the processor once, under the processor's own log target.
pub fn report(error: &anyhow::Error) {
    tracing::error!("{error:#}");
}
