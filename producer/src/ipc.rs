//! The producer process: the only module of this crate that touches iceoryx2.
//!
//! Each frame is written once, by the [`FrameSource`], straight into a loaned iceoryx2
//! sample (`[u16]` payload + [`FrameHeader`] user header, the layout of
//! `fitroom_shared_types::frame`), sent, and announced on the frames event service. The
//! processor reads that same memory.
//!
//! - **Live** (`ipc.lossless = false`): paced by a WaitSet interval of the sensor's frame
//!   period; the frames service overflows safely, so a reader that falls behind loses its
//!   oldest frames and the producer never blocks.
//! - **Lossless** (replay): the processor acknowledges every frame it takes from its queue
//!   (`frames/consumed`), and the producer sends only while that queue has room, sleeping
//!   in the WaitSet otherwise. A reader that does not acknowledge within
//!   `ipc.lossless-timeout-ms` has the frame dropped (counted), so a stuck or killed reader
//!   slows the writer but never freezes it (the lossless-mode trap of upstream #314). The
//!   publisher's backpressure handler applies the same bound to any other subscriber.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, anyhow, bail};
use bytemuck::Zeroable as _;
use fitroom_shared_types::config_file::read_section;
use fitroom_shared_types::frame::monotonic_now_ns;
use fitroom_shared_types::services::{IpcConfig, ServiceNames, remove_dead_nodes};
use fitroom_shared_types::{
    FRAME_FLAG_END_OF_STREAM, FrameHeader, frame_payload_len, split_frame_mut,
};
use iceoryx2::port::{BackpressureAction, BackpressureInfo};
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use serde::{Deserialize, Serialize};

use crate::source::FrameSource;
use crate::synthetic::{SyntheticConfig, SyntheticSensor};

/// Command-line arguments of `fitroom producer` / `fitroom-producer`.
#[derive(Clone, Debug, Default, clap::Args)]
pub struct ProducerArgs {
    /// Configuration file (TOML, see config/fitroom.example.toml); every key has a default.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Overrides `ipc.service-root`.
    #[arg(long)]
    pub service_root: Option<String>,
    /// Overrides `ipc.iceoryx2-prefix`.
    #[arg(long)]
    pub iceoryx2_prefix: Option<String>,
    /// Lossless mode (replay): overrides `ipc.lossless`.
    #[arg(long)]
    pub lossless: bool,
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

/// How fast frames are produced.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Rate {
    /// At the source's frame period (a sensor's 30 fps).
    #[default]
    Live,
    /// As fast as the reader acknowledges frames (lossless mode only).
    Max,
}

/// Which source feeds the pipeline.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SourceKind {
    /// The synthetic sensor: real ANSUR II bodies stepping in and out (`[source.synthetic]`).
    #[default]
    Synthetic,
    /// A contract-2 recording (`source.recording`).
    Recording,
}

/// The `[source]` section of the configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct SourceConfig {
    pub kind: SourceKind,
    /// Directory of the recording when `kind = "recording"`.
    pub recording: Option<PathBuf>,
    pub rate: Rate,
    /// The synthetic sensor's settings (`[source.synthetic]`). Without the section: the
    /// demo's three shoppers, repeating, so a kiosk without a sensor keeps running.
    pub synthetic: SyntheticConfig,
}

impl Default for SourceConfig {
    fn default() -> Self {
        Self {
            kind: SourceKind::Synthetic,
            recording: None,
            rate: Rate::Live,
            synthetic: SyntheticConfig {
                repeat: true,
                ..SyntheticConfig::three_shoppers()
            },
        }
    }
}

/// Everything the producer process needs, after the command line was applied.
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
        let mut ipc: IpcConfig = read_section(args.config.as_deref(), "ipc")?;
        let mut source: SourceConfig = read_section(args.config.as_deref(), "source")?;
        if let Some(root) = &args.service_root {
            ipc.service_root.clone_from(root);
        }
        if let Some(prefix) = &args.iceoryx2_prefix {
            ipc.iceoryx2_prefix.clone_from(prefix);
        }
        ipc.lossless |= args.lossless;
        if let Some(dir) = &args.recording {
            source.kind = SourceKind::Recording;
            source.recording = Some(dir.clone());
        }
        if let Some(rate) = args.rate {
            source.rate = rate;
        }
        ipc.validate()?;
        if source.rate == Rate::Max && !ipc.lossless {
            bail!("source.rate = \"max\" needs ipc.lossless = true (live frames are paced)");
        }
        if source.kind == SourceKind::Recording && source.recording.is_none() {
            bail!("source.recording: a directory is required when source.kind = \"recording\"");
        }
        Ok(Self {
            ipc,
            source,
            max_frames: args.max_frames,
            source_id: args.source_id,
        })
    }
}

/// Opens the configured source (a recording is validated up front).
pub fn open_source(source: &SourceConfig) -> anyhow::Result<Box<dyn FrameSource>> {
    match source.kind {
        SourceKind::Recording => {
            let dir = source
                .recording
                .as_deref()
                .ok_or_else(|| anyhow!("source.recording is not set"))?;
            let reader = crate::recording::RecordingReader::open(dir)
                .with_context(|| format!("cannot replay {}", dir.display()))?;
            Ok(Box::new(reader))
        }
        SourceKind::Synthetic => {
            let sensor =
                SyntheticSensor::new(source.synthetic.clone()).context("in [source.synthetic]")?;
            Ok(Box::new(sensor))
        }
    }
}

/// `fitroom-producer`: parse the command line, log to stderr, run.
pub fn main() -> ExitCode {
    #[derive(clap::Parser)]
    #[command(name = "fitroom-producer", about = "fitroom's sensor producer process")]
    struct Cli {
        #[command(flatten)]
        args: ProducerArgs,
    }
    let cli = <Cli as clap::Parser>::parse();
    init_tracing();
    exit_code(run(&cli.args))
}

/// Logs with `tracing` to stderr, `RUST_LOG` filtering (default `info`); iceoryx2's own
/// log is limited to warnings.
pub fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    // A second initialisation (tests, the launcher) keeps the first subscriber.
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
    iceoryx2::prelude::set_log_level_from_env_or(LogLevel::Warn);
}

/// Logs the error chain and turns it into the process exit code.
pub fn exit_code(result: anyhow::Result<()>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e:#}");
            ExitCode::FAILURE
        }
    }
}

/// Converts an iceoryx2 error (which implements `Debug`) into an `anyhow` error.
fn iox<T, E: std::fmt::Debug>(result: Result<T, E>, what: &str) -> anyhow::Result<T> {
    result.map_err(|e| anyhow!("{what}: {e:?}"))
}

fn service_name(name: &str) -> anyhow::Result<ServiceName> {
    iox(ServiceName::new(name), "invalid service name")
}

/// Runs the producer until the source ends, `max_frames` were sent, or SIGINT/SIGTERM.
pub fn run(args: &ProducerArgs) -> anyhow::Result<()> {
    let settings = ProducerSettings::from_args(args)?;
    let source = open_source(&settings.source)?;
    run_with_source(&settings, source)
}

/// Counters of a producer run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ProducerStats {
    /// Frames sent.
    pub sent: u64,
    /// Frames produced but not sent because the reader did not make room in time.
    pub dropped_stalled: u64,
}

/// Runs the producer loop over `source` (tests inject their own).
pub fn run_with_source(
    settings: &ProducerSettings,
    source: Box<dyn FrameSource>,
) -> anyhow::Result<()> {
    let ipc = &settings.ipc;
    let iceoryx2_config = ipc.iceoryx2_config()?;
    match remove_dead_nodes(&iceoryx2_config, "fitroom") {
        Ok(r) if r.removed + r.failed > 0 => tracing::info!(
            removed = r.removed,
            failed = r.failed,
            "removed the stale resources of dead nodes"
        ),
        Ok(_) => {}
        Err(e) => tracing::warn!("cannot list iceoryx2 nodes: {e:?}"),
    }
    let node = iox(
        NodeBuilder::new()
            .name(&iox(NodeName::new("fitroom-producer"), "node name")?)
            .config(&iceoryx2_config)
            .create::<ipc::Service>(),
        "cannot create the producer's iceoryx2 node",
    )?;
    let names = ipc.service_names();
    let ports = ProducerPorts::open(&node, &names, ipc, &*source)?;
    let mut producer = Producer {
        settings,
        source,
        ports: &ports,
        stats: ProducerStats::default(),
        next_frame_id: 0,
        acked: None,
        ended: false,
    };
    producer.run()
}

/// The iceoryx2 ports of the producer.
struct ProducerPorts {
    publisher: iceoryx2::port::publisher::Publisher<ipc::Service, [u16], FrameHeader>,
    notifier: iceoryx2::port::notifier::Notifier<ipc::Service>,
    frames: iceoryx2::service::port_factory::publish_subscribe::PortFactory<
        ipc::Service,
        [u16],
        FrameHeader,
    >,
    /// Lossless mode only: the processor's acknowledgements.
    acks: Option<AckPorts>,
    payload_len: usize,
}

struct AckPorts {
    subscriber: iceoryx2::port::subscriber::Subscriber<ipc::Service, u64, ()>,
    listener: iceoryx2::port::listener::Listener<ipc::Service>,
}

impl ProducerPorts {
    fn open(
        node: &Node<ipc::Service>,
        names: &ServiceNames,
        ipc: &IpcConfig,
        source: &dyn FrameSource,
    ) -> anyhow::Result<Self> {
        let intrinsics = source.intrinsics();
        let payload_len = frame_payload_len(intrinsics.width, intrinsics.height);
        let frames = iox(
            node.service_builder(&service_name(&names.frames())?)
                .publish_subscribe::<[u16]>()
                .user_header::<FrameHeader>()
                .enable_safe_overflow(!ipc.lossless)
                .subscriber_max_buffer_size(ipc.frame_queue)
                .subscriber_max_borrowed_samples(2)
                .history_size(0)
                .max_subscribers(ipc.max_subscribers)
                .max_publishers(2)
                .open_or_create(),
            "cannot open the frames service (do all processes agree on ipc.lossless?)",
        )?;
        let timeout = ipc.lossless_timeout();
        let publisher = iox(
            frames
                .publisher_builder()
                .initial_max_slice_len(payload_len)
                .allocation_strategy(AllocationStrategy::PowerOfTwo)
                .max_loaned_samples(1)
                .backpressure_strategy(BackpressureStrategy::DiscardData)
                .set_backpressure_handler(move |info: &BackpressureInfo| {
                    if info.elapsed_time < timeout {
                        BackpressureAction::Retry
                    } else {
                        BackpressureAction::DiscardData
                    }
                })
                .create(),
            "cannot create the frames publisher",
        )?;
        let event = iox(
            node.service_builder(&service_name(&names.frames_event())?)
                .event()
                .open_or_create(),
            "cannot open the frames event service",
        )?;
        let notifier = iox(
            event.notifier_builder().create(),
            "cannot create the frames notifier",
        )?;
        let acks = if ipc.lossless {
            let service = iox(
                node.service_builder(&service_name(&names.frames_consumed())?)
                    .publish_subscribe::<u64>()
                    .enable_safe_overflow(true)
                    .subscriber_max_buffer_size(1)
                    .history_size(0)
                    .open_or_create(),
                "cannot open the frame acknowledgement service",
            )?;
            let subscriber = iox(
                service.subscriber_builder().buffer_size(1).create(),
                "cannot subscribe to frame acknowledgements",
            )?;
            let event = iox(
                node.service_builder(&service_name(&names.frames_consumed_event())?)
                    .event()
                    .open_or_create(),
                "cannot open the frame acknowledgement event service",
            )?;
            let listener = iox(
                event.listener_builder().create(),
                "cannot listen to frame acknowledgements",
            )?;
            Some(AckPorts {
                subscriber,
                listener,
            })
        } else {
            None
        };
        Ok(Self {
            publisher,
            notifier,
            frames,
            acks,
            payload_len,
        })
    }

    fn subscriber_count(&self) -> usize {
        self.frames.dynamic_config().number_of_subscribers()
    }
}

struct Producer<'a> {
    settings: &'a ProducerSettings,
    source: Box<dyn FrameSource>,
    ports: &'a ProducerPorts,
    stats: ProducerStats,
    next_frame_id: u64,
    /// The frame id the processor last acknowledged.
    acked: Option<u64>,
    ended: bool,
}

/// Lossless mode: the first wait for a reader that has not acknowledged anything yet is
/// this many times `ipc.lossless-timeout-ms` (a pipeline starting under load).
const STARTUP_TIMEOUT_FACTOR: u64 = 10;

/// What the loop should do after one step.
#[derive(Debug, PartialEq, Eq)]
enum Step {
    Continue,
    Done,
}

impl Producer<'_> {
    fn run(&mut self) -> anyhow::Result<()> {
        let lossless = self.settings.ipc.lossless;
        let period = Duration::from_micros(self.source.frame_period_us().max(1));
        let timeout = self.settings.ipc.lossless_timeout();
        let waitset = iox(
            WaitSetBuilder::new().create::<ipc::Service>(),
            "cannot create the producer's WaitSet",
        )?;
        let tick = match self.settings.source.rate {
            Rate::Live => Some(iox(waitset.attach_interval(period), "attach interval")?),
            Rate::Max => None,
        };
        let ack_guard = match &self.ports.acks {
            Some(acks) => Some(iox(
                waitset.attach_deadline(&acks.listener, timeout),
                "attach the acknowledgement listener",
            )?),
            None => None,
        };
        tracing::info!(
            service = self.settings.ipc.service_names().frames(),
            mode = if lossless { "lossless" } else { "live" },
            rate = ?self.settings.source.rate,
            width = self.source.intrinsics().width,
            height = self.source.intrinsics().height,
            "producer started"
        );

        // Lossless: nothing is sent before a reader is there to take it.
        let mut ready = !lossless;
        let mut due = tick.is_none();
        let timeout_ns = u64::try_from(timeout.as_nanos()).unwrap_or(u64::MAX);
        let mut credit_wait_since: Option<u64> = None;
        let mut startup_grace = true;
        let mut result: anyhow::Result<()> = Ok(());
        let mut done = false;
        let mut last_log = monotonic_now_ns();

        while !done {
            let mut missed = false;
            let mut ack_event = false;
            let run_result = waitset.wait_and_process_once(|id| {
                if let Some(t) = &tick
                    && id.has_event_from(t)
                {
                    due = true;
                }
                if let Some(g) = &ack_guard {
                    if id.has_event_from(g) {
                        ack_event = true;
                    } else if id.has_missed_deadline(g) {
                        missed = true;
                    }
                }
                CallbackProgression::Continue
            });
            match run_result {
                Ok(WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt) => {
                    tracing::info!("termination requested");
                    break;
                }
                Ok(_) => {}
                Err(e) => {
                    result = Err(anyhow!("WaitSet failed: {e:?}"));
                    break;
                }
            }
            if ack_event {
                self.drain_acks();
            }
            if !ready {
                let readers = self.ports.subscriber_count();
                if readers > 0 {
                    tracing::info!(readers, "a reader is connected, sending");
                    ready = true;
                } else {
                    if missed {
                        tracing::info!("lossless mode: waiting for a processor to subscribe");
                    }
                    continue;
                }
            }
            if tick.is_none() {
                due = true;
            }
            // Send while a frame is due and (lossless) the reader has room.
            while due && !done {
                let send = if lossless && !self.has_credit() {
                    let now = monotonic_now_ns();
                    let since = *credit_wait_since.get_or_insert(now);
                    // Until its first acknowledgement the reader may still be waiting for
                    // its own reader (the consumer) to start: allow it longer.
                    let limit_ns = if self.acked.is_none() && startup_grace {
                        timeout_ns.saturating_mul(STARTUP_TIMEOUT_FACTOR)
                    } else {
                        timeout_ns
                    };
                    if now.saturating_sub(since) < limit_ns {
                        break;
                    }
                    tracing::warn!(
                        timeout_ms = self.settings.ipc.lossless_timeout_ms,
                        "the processor acknowledged nothing in time: dropping a frame"
                    );
                    self.cleanup_dead_readers();
                    credit_wait_since = Some(now);
                    startup_grace = false;
                    false
                } else {
                    credit_wait_since = None;
                    true
                };
                match self.produce(send) {
                    Ok(Step::Continue) => {}
                    Ok(Step::Done) => done = true,
                    Err(e) => {
                        result = Err(e);
                        done = true;
                    }
                }
                if !send {
                    self.stats.dropped_stalled += 1;
                }
                if tick.is_some() {
                    due = false;
                }
            }
            let now = monotonic_now_ns();
            if now.saturating_sub(last_log) >= 5_000_000_000 {
                last_log = now;
                tracing::info!(
                    sent = self.stats.sent,
                    dropped = self.stats.dropped_stalled,
                    readers = self.ports.subscriber_count(),
                    "producer"
                );
            }
        }
        if result.is_ok() && self.ended && lossless {
            self.wait_for_final_ack(&waitset, ack_guard.as_ref());
        }
        tracing::info!(
            sent = self.stats.sent,
            dropped = self.stats.dropped_stalled,
            "producer stopped"
        );
        result
    }

    /// In lossless mode the processor has room for another frame.
    fn has_credit(&self) -> bool {
        let queued = match self.acked {
            Some(acked) => self.next_frame_id.saturating_sub(acked.saturating_add(1)),
            None => self.next_frame_id,
        };
        queued < self.settings.ipc.frame_queue as u64
    }

    fn drain_acks(&mut self) {
        let Some(acks) = &self.ports.acks else {
            return;
        };
        let _ = acks.listener.try_wait(|_| {});
        loop {
            match acks.subscriber.receive() {
                Ok(Some(sample)) => {
                    let id = *sample.payload();
                    // An acknowledgement of a frame this run never sent is stale.
                    if id < self.next_frame_id {
                        self.acked = Some(self.acked.map_or(id, |a| a.max(id)));
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!("cannot receive acknowledgements: {e:?}");
                    break;
                }
            }
        }
    }

    fn cleanup_dead_readers(&self) {
        if let Ok(config) = self.settings.ipc.iceoryx2_config()
            && let Ok(r) = remove_dead_nodes(&config, "fitroom")
            && r.removed > 0
        {
            tracing::info!(removed = r.removed, "removed the resources of dead nodes");
        }
    }

    /// Produces the next frame into a loaned sample; sends it when `send` (else the frame
    /// is dropped). At the source's end, sends the end-of-stream marker.
    fn produce(&mut self, send: bool) -> anyhow::Result<Step> {
        if self.settings.max_frames > 0 && self.next_frame_id >= self.settings.max_frames {
            return self.send_end_of_stream();
        }
        let ports = self.ports;
        let mut sample = iox(
            ports.publisher.loan_slice(ports.payload_len),
            "cannot loan a frame sample",
        )?;
        let capture_ns = monotonic_now_ns();
        let intrinsics = self.source.intrinsics();
        let mut header = FrameHeader::zeroed();
        let produced = {
            let payload = sample.payload_mut();
            let (depth, labels) = split_frame_mut(payload, intrinsics.width, intrinsics.height)?;
            self.source.next_frame(&mut header, depth, labels)?
        };
        if !produced {
            drop(sample);
            return self.send_end_of_stream();
        }
        header.frame_id = self.next_frame_id;
        header.capture_monotonic_ns = capture_ns;
        header.source_id = self.settings.source_id;
        header.flags = 0;
        self.next_frame_id += 1;
        if !send {
            return Ok(Step::Continue);
        }
        header.publish_monotonic_ns = monotonic_now_ns();
        *sample.user_header_mut() = header;
        iox(sample.send(), "cannot send a frame")?;
        self.stats.sent += 1;
        if let Err(e) = ports.notifier.notify() {
            tracing::warn!("cannot notify the processor: {e:?}");
        }
        Ok(Step::Continue)
    }

    fn send_end_of_stream(&mut self) -> anyhow::Result<Step> {
        let ports = self.ports;
        let mut sample = iox(
            ports.publisher.loan_slice(0),
            "cannot loan the end-of-stream",
        )?;
        let mut header = FrameHeader::zeroed();
        header.frame_id = self.next_frame_id;
        header.intrinsics = self.source.intrinsics();
        header.source_id = self.settings.source_id;
        header.flags = FRAME_FLAG_END_OF_STREAM;
        header.capture_monotonic_ns = monotonic_now_ns();
        header.publish_monotonic_ns = header.capture_monotonic_ns;
        *sample.user_header_mut() = header;
        iox(sample.send(), "cannot send the end-of-stream")?;
        self.next_frame_id += 1;
        if let Err(e) = ports.notifier.notify() {
            tracing::warn!("cannot notify the processor: {e:?}");
        }
        tracing::info!(frames = self.stats.sent, "end of stream sent");
        self.ended = true;
        Ok(Step::Done)
    }

    /// Lossless: the end-of-stream stays in shared memory until the processor took it (or
    /// the bounded wait passed), so exiting cannot take it away.
    fn wait_for_final_ack(
        &mut self,
        waitset: &WaitSet<ipc::Service>,
        guard: Option<&WaitSetGuard<'_, '_, ipc::Service>>,
    ) {
        let Some(guard) = guard else {
            return;
        };
        let last = self.next_frame_id.saturating_sub(1);
        loop {
            if self.acked.is_some_and(|a| a >= last) || self.ports.subscriber_count() == 0 {
                return;
            }
            let mut missed = false;
            let r = waitset.wait_and_process_once(|id| {
                if id.has_missed_deadline(guard) {
                    missed = true;
                }
                CallbackProgression::Continue
            });
            self.drain_acks();
            match r {
                Ok(WaitSetRunResult::AllEventsHandled) if !missed => {}
                _ => return,
            }
        }
    }
}
