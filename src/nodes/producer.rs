//! The producer process: its source writes each frame once, straight into a loaned
//! frames sample (`[u16]` payload + `FrameHeader`), which is sent and announced.
//!
//! - **Live**: paced by an interval of the source's frame period; the frames hop
//!   overflows safely, so the producer never blocks on a slow reader.
//! - **Lossless** (replay): it sends only on the processor's credit (see
//!   `fitroom_transport::credit`), waits for credit at most `ipc.lossless-timeout-ms`
//!   (dropping and counting the frame after that), and keeps the end of stream in shared
//!   memory until the processor took it.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, bail};
use bytemuck::Zeroable as _;
use fitroom_producer::source::FrameSource;
use fitroom_shared_types::frame::monotonic_now_ns;
use fitroom_shared_types::services::IpcConfig;
use fitroom_shared_types::{
    FRAME_FLAG_END_OF_STREAM, FrameHeader, frame_payload_len, split_frame_mut,
};
use fitroom_transport::cli::{CommonArgs, RunOptions};
use fitroom_transport::credit::{Admit, Credit};
use fitroom_transport::sched::open_then_apply;
use fitroom_transport::stats::StageTimes;
use fitroom_transport::status::Counters;
use fitroom_transport::{
    FRAMES, Flow, HopWriter, Ipc, NodeService, Publish, Transport, Wake, WakeKey, Wakers,
};
use fitroom_world::{Rate, SourceConfig, SourceKind, open_source};

/// Command-line arguments of `fitroom producer`.
#[derive(Clone, Debug, Default, clap::Args)]
pub struct ProducerArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Replays this contract-2 recording instead of `[source]`.
    #[arg(long)]
    pub recording: Option<PathBuf>,
    /// Overrides `source.rate`.
    #[arg(long, value_enum)]
    pub rate: Option<Rate>,
    /// Stops after this many frames (0: when the source ends).
    #[arg(long, default_value_t = 0)]
    pub max_frames: u64,
    /// The header's `source_id` (0 for a single-sensor kiosk).
    #[arg(long, default_value_t = 0)]
    pub source_id: u32,
}

impl fitroom_transport::cli::LogLevel for ProducerArgs {
    fn log_level(&self) -> &str {
        &self.common.log_level
    }
}

/// Everything the producer needs, after the command line was applied.
#[derive(Clone, Debug)]
pub struct ProducerSettings {
    pub ipc: IpcConfig,
    pub source: SourceConfig,
    pub max_frames: u64,
    pub source_id: u32,
}

impl ProducerSettings {
    /// The configuration file's `[ipc]` and `[source]` with the command line applied.
    pub fn from_args(args: &ProducerArgs) -> anyhow::Result<Self> {
        let ipc = args.common.ipc()?;
        let mut source: SourceConfig = args.common.section("source")?;
        if let Some(dir) = &args.recording {
            source.kind = SourceKind::Recording;
            source.recording = Some(dir.clone());
        }
        if let Some(rate) = args.rate {
            source.rate = rate;
        }
        if source.rate == Rate::Max && !ipc.lossless {
            bail!("source.rate = \"max\" needs ipc.lossless = true (live frames are paced)");
        }
        Ok(Self {
            ipc,
            source,
            max_frames: args.max_frames,
            source_id: args.source_id,
        })
    }
}

/// `fitroom producer`: runs until the source ends, `--max-frames` were sent, or
/// SIGTERM/SIGINT.
pub fn main(args: &ProducerArgs) -> anyhow::Result<()> {
    let options = args.common.run_options()?;
    let settings = ProducerSettings::from_args(args)?;
    let source = open_source(&settings.source).context("cannot open the [source]")?;
    let transport = Transport::<Ipc>::open(&settings.ipc, "fitroom-producer")?;
    run_with_counters(&transport, &settings, source, &options).map(|_| ())
}

/// Counters of a producer run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ProducerStats {
    /// Frames sent.
    pub sent: u64,
    /// Frames produced but not sent because the reader made no room in time.
    pub dropped_stalled: u64,
    /// The end of stream was sent.
    pub ended: bool,
}

/// Before its first acknowledgement a lossless reader may wait this many times
/// `ipc.lossless-timeout-ms` (it may itself still wait for the consumer to start).
const FIRST_WAIT_FACTOR: u64 = 10;

/// The stages the producer times, logged at exit as `loan_*`, `write_*` and `send_*`:
/// the loan of a sample (iceoryx2 hands it over default-initialised), the source's write
/// of the frame into it (render, copy or read into shared memory) until the frame is
/// complete, and the send from the frame's publish stamp until the send and the readers'
/// wake-up event returned (the producer's part of the hand-off).
const STAGES: [&str; 3] = ["loan", "write", "send"];

/// Runs the producer loop over `source` on `transport`'s node.
pub fn run<S: NodeService>(
    transport: &Transport<S>,
    settings: &ProducerSettings,
    source: Box<dyn FrameSource>,
) -> anyhow::Result<ProducerStats> {
    run_with_counters(transport, settings, source, &RunOptions::default())
}

/// [`run`], with the counters also written to `--stats-json` and `[scheduling]` applied
/// once the ports are open.
pub fn run_with_counters<S: NodeService>(
    transport: &Transport<S>,
    settings: &ProducerSettings,
    mut source: Box<dyn FrameSource>,
    options: &RunOptions,
) -> anyhow::Result<ProducerStats> {
    let ipc = transport.ipc();
    let intrinsics = source.intrinsics();
    let payload_len = frame_payload_len(intrinsics.width, intrinsics.height);
    let ((writer, mut counters), scheduling) = open_then_apply(
        options.scheduling.as_ref(),
        "producer",
        &ipc.iceoryx2_prefix,
        || {
            let writer = transport.writer(FRAMES, payload_len)?;
            let counters = Counters::open(transport, "producer", options.stats_json.clone());
            Ok::<_, anyhow::Error>((writer, counters))
        },
    )?;
    counters.doc().scheduling = scheduling;
    let timeout = ipc.lossless_timeout();
    let period = Duration::from_micros(source.frame_period_us().max(1));
    let mut wakers = Wakers::new();
    let tick = (settings.source.rate == Rate::Live).then(|| wakers.every(period));
    let acks = wakers.listen(&writer, Some(timeout));
    tracing::info!(
        service = writer.service_name(),
        mode = if ipc.lossless { "lossless" } else { "live" },
        rate = ?settings.source.rate,
        width = intrinsics.width,
        height = intrinsics.height,
        "producer started"
    );
    let timeout_ns = u64::try_from(timeout.as_nanos()).unwrap_or(u64::MAX);
    let mut node = ProducerNode {
        transport,
        writer: &writer,
        source: source.as_mut(),
        settings,
        payload_len,
        credit: Credit::new(ipc.frame_queue, timeout_ns, FIRST_WAIT_FACTOR),
        stats: ProducerStats::default(),
        next_frame_id: 0,
        // Lossless: nothing is sent before a reader is there to take it.
        ready: !writer.is_acknowledged(),
        due: tick.is_none(),
        last_log_ns: monotonic_now_ns(),
        counters,
        last_counters_ns: monotonic_now_ns(),
        write_times: StageTimes::new(&STAGES).context("cannot create the write-time histograms")?,
    };
    wakers.run(|wake| node.step(wake, tick, acks))?;
    if node.stats.ended && writer.is_acknowledged() {
        node.wait_for_final_ack(timeout)?;
    }
    // loan_* / write_*: the loan and the source's write of each frame (whole run, ns).
    tracing::info!(
        sent = node.stats.sent,
        dropped = node.stats.dropped_stalled,
        "producer stopped {}",
        node.write_times.fields()
    );
    node.publish_counters(true);
    Ok(node.stats)
}

struct ProducerNode<'a, S: NodeService> {
    transport: &'a Transport<S>,
    writer: &'a HopWriter<S, [u16], FrameHeader>,
    source: &'a mut dyn FrameSource,
    settings: &'a ProducerSettings,
    payload_len: usize,
    credit: Credit,
    stats: ProducerStats,
    next_frame_id: u64,
    ready: bool,
    /// A frame is due (live: the interval fired and it was not sent yet).
    due: bool,
    last_log_ns: u64,
    /// The counters' document, published once a second.
    counters: Counters<S>,
    last_counters_ns: u64,
    /// The loan of each frame's sample and the source's write into it ([`STAGES`]).
    write_times: StageTimes,
}

impl<S: NodeService> ProducerNode<'_, S> {
    fn step(
        &mut self,
        wake: Wake,
        tick: Option<WakeKey>,
        acks: Option<WakeKey>,
    ) -> anyhow::Result<Flow> {
        self.writer.drain_acks(|id| self.credit.on_ack(id));
        if !self.ready {
            let readers = self.writer.readers();
            if readers == 0 {
                if acks.is_some_and(|k| wake.missed(k)) {
                    tracing::info!("lossless mode: waiting for a processor to subscribe");
                }
                return Ok(Flow::Continue);
            }
            tracing::info!(readers, "a reader is connected, sending");
            self.ready = true;
        }
        match tick {
            Some(t) if wake.fired(t) => self.due = true,
            Some(_) => {}
            None => self.due = true,
        }
        while self.due {
            let send = if self.writer.is_acknowledged() {
                match self.credit.admit(monotonic_now_ns()) {
                    Admit::Send => true,
                    Admit::Wait => break,
                    Admit::Expired => {
                        tracing::warn!(
                            timeout_ms = self.transport.ipc().lossless_timeout_ms,
                            "the processor acknowledged nothing in time: dropping a frame"
                        );
                        self.transport.clean_up_dead_nodes();
                        false
                    }
                }
            } else {
                true
            };
            if self.produce(send)? == Flow::Stop {
                return Ok(Flow::Stop);
            }
            if tick.is_some() {
                self.due = false;
            }
        }
        self.log_every_5_s();
        let now = monotonic_now_ns();
        if now.saturating_sub(self.last_counters_ns) >= 1_000_000_000 {
            self.last_counters_ns = now;
            self.publish_counters(false);
        }
        Ok(Flow::Continue)
    }

    /// Produces the next frame into a loaned sample and sends it when `send` (otherwise
    /// the frame is dropped and counted). At the source's end, sends the end of stream.
    fn produce(&mut self, send: bool) -> anyhow::Result<Flow> {
        let max = self.settings.max_frames;
        if max > 0 && self.next_frame_id >= max {
            return self.send_end_of_stream();
        }
        let intrinsics = self.source.intrinsics();
        let frame_id = self.next_frame_id;
        let source_id = self.settings.source_id;
        let source = &mut *self.source;
        let mut produced = true;
        let loan_ns = monotonic_now_ns();
        let mut loaned_ns = 0;
        let mut capture_ns = 0;
        let mut publish_ns = 0;
        let outcome = self.writer.write_slice(
            self.payload_len,
            FrameHeader::zeroed(),
            |header, payload| {
                loaned_ns = monotonic_now_ns();
                let (depth, labels) =
                    split_frame_mut(payload, intrinsics.width, intrinsics.height)?;
                if !source.next_frame(header, depth, labels)? {
                    produced = false;
                    return Ok(Publish::Discard);
                }
                // Capture is when the frame is complete in shared memory, as a sensor
                // driver hands over a finished frame (contract 1): the source's own
                // write into the loan is timed apart (`write_*`).
                capture_ns = monotonic_now_ns();
                header.frame_id = frame_id;
                header.capture_monotonic_ns = capture_ns;
                header.source_id = source_id;
                header.flags = 0;
                if !send {
                    return Ok(Publish::Discard);
                }
                publish_ns = monotonic_now_ns();
                header.publish_monotonic_ns = publish_ns;
                Ok(Publish::Send)
            },
        )?;
        let sent_ns = monotonic_now_ns();
        if !produced {
            return self.send_end_of_stream();
        }
        self.next_frame_id += 1;
        self.write_times.record(0, loan_ns, loaned_ns);
        self.write_times.record(1, loaned_ns, capture_ns);
        match outcome {
            Publish::Send => {
                self.write_times.record(2, publish_ns, sent_ns);
                self.stats.sent += 1;
                self.credit.on_sent(frame_id);
            }
            Publish::Discard => self.stats.dropped_stalled += 1,
        }
        Ok(Flow::Continue)
    }

    fn send_end_of_stream(&mut self) -> anyhow::Result<Flow> {
        let mut header = FrameHeader::zeroed();
        header.frame_id = self.next_frame_id;
        header.intrinsics = self.source.intrinsics();
        header.source_id = self.settings.source_id;
        header.flags = FRAME_FLAG_END_OF_STREAM;
        header.capture_monotonic_ns = monotonic_now_ns();
        header.publish_monotonic_ns = header.capture_monotonic_ns;
        self.writer
            .write_slice(0, header, |_, _| Ok(Publish::Send))
            .context("cannot send the end of stream")?;
        self.credit.on_sent(self.next_frame_id);
        self.next_frame_id += 1;
        tracing::info!(frames = self.stats.sent, "end of stream sent");
        self.stats.ended = true;
        Ok(Flow::Stop)
    }

    /// Lossless: the end of stream stays in shared memory until the processor took it
    /// (or the bounded wait passed), so exiting cannot take it away.
    fn wait_for_final_ack(&mut self, timeout: Duration) -> anyhow::Result<()> {
        if self.credit.all_acknowledged() {
            return Ok(());
        }
        let mut wakers = Wakers::new();
        let Some(acks) = wakers.listen(self.writer, Some(timeout)) else {
            return Ok(());
        };
        wakers.run(|wake| {
            self.writer.drain_acks(|id| self.credit.on_ack(id));
            let done =
                self.credit.all_acknowledged() || self.writer.readers() == 0 || wake.missed(acks);
            Ok::<_, anyhow::Error>(if done { Flow::Stop } else { Flow::Continue })
        })?;
        Ok(())
    }

    /// The counters' document, published (`exited`: the last one, at exit).
    fn publish_counters(&mut self, exited: bool) {
        let stages = self.write_times.summaries();
        let doc = self.counters.doc();
        doc.stages = stages;
        doc.frames_in = self.stats.sent + self.stats.dropped_stalled;
        doc.frames_out = self.stats.sent;
        doc.drops = std::collections::BTreeMap::from([(
            "stalled_reader".to_owned(),
            self.stats.dropped_stalled,
        )]);
        doc.exited = exited;
        self.counters.publish();
    }

    fn log_every_5_s(&mut self) {
        let now = monotonic_now_ns();
        if now.saturating_sub(self.last_log_ns) >= 5_000_000_000 {
            self.last_log_ns = now;
            tracing::info!(
                sent = self.stats.sent,
                dropped = self.stats.dropped_stalled,
                readers = self.writer.readers(),
                "producer"
            );
        }
    }
}

/// Logs a failure of the producer once, under the producer's own log target.
pub fn report(error: &anyhow::Error) {
    tracing::error!("{error:#}");
}
