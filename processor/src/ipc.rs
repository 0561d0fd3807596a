//! The processor process: the only module of this crate that touches iceoryx2.
//!
//! It sleeps in a WaitSet on the frames listener (with a deadline that reports a silent
//! producer), drains the notifications, and takes every queued frame. Each frame is read
//! in place in shared memory ([`FrameView::new`] over the sample's payload, no copy), and
//! [`FrameProcessor::process`] writes its result straight into a loaned
//! [`FrameMeasurement`] sample, which is stamped, sent and announced to the consumer.
//!
//! Every frame taken from the queue is acknowledged on `frames/consumed`, which the
//! producer's lossless mode uses as credit. In lossless mode the processor itself takes a
//! frame only while the consumer has room for its measurement (the consumer acknowledges
//! measurements the same way), waiting at most `ipc.lossless-timeout-ms` for a stalled
//! consumer. Frame-id gaps are counted as frames dropped upstream (live mode overflow).
//! Once a second it logs frames in/out/dropped/rejected and the p50/p99 latency from
//! capture to measurement.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, anyhow, bail};
use fitroom_shared_types::config_file::read_section;
use fitroom_shared_types::frame::monotonic_now_ns;
use fitroom_shared_types::services::{IpcConfig, ServiceNames, remove_dead_nodes};
use fitroom_shared_types::{
    FrameHeader, FrameMeasurement, FrameView, MEASUREMENT_FLAG_END_OF_STREAM, RejectReason,
};
use iceoryx2::port::{BackpressureAction, BackpressureInfo};
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;

use crate::{FrameProcessor, ProcessorConfig};

/// Command-line arguments of `fitroom processor` / `fitroom-processor`.
#[derive(Clone, Debug, Default, clap::Args)]
pub struct ProcessorArgs {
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
    /// Exits (after forwarding it) at the first end-of-stream.
    #[arg(long)]
    pub exit_on_end_of_stream: bool,
}

/// Everything the processor process needs, after the command line was applied.
#[derive(Clone, Debug)]
pub struct ProcessorSettings {
    pub ipc: IpcConfig,
    pub processor: ProcessorConfig,
    pub exit_on_end_of_stream: bool,
}

impl ProcessorSettings {
    /// The configuration file's `[ipc]` and `[processor]` with the command line applied.
    pub fn from_args(args: &ProcessorArgs) -> anyhow::Result<Self> {
        let mut ipc: IpcConfig = read_section(args.config.as_deref(), "ipc")?;
        let processor: ProcessorConfig = read_section(args.config.as_deref(), "processor")?;
        if let Some(root) = &args.service_root {
            ipc.service_root.clone_from(root);
        }
        if let Some(prefix) = &args.iceoryx2_prefix {
            ipc.iceoryx2_prefix.clone_from(prefix);
        }
        ipc.lossless |= args.lossless;
        ipc.validate()?;
        processor.validate().context("in [processor]")?;
        Ok(Self {
            ipc,
            processor,
            exit_on_end_of_stream: args.exit_on_end_of_stream,
        })
    }
}

/// `fitroom-processor`: parse the command line, log to stderr, run.
pub fn main() -> ExitCode {
    #[derive(clap::Parser)]
    #[command(
        name = "fitroom-processor",
        about = "fitroom's frame processor process"
    )]
    struct Cli {
        #[command(flatten)]
        args: ProcessorArgs,
    }
    let cli = <Cli as clap::Parser>::parse();
    init_tracing();
    match run(&cli.args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e:#}");
            ExitCode::FAILURE
        }
    }
}

/// Logs with `tracing` to stderr, `RUST_LOG` filtering (default `info`).
fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
    set_log_level_from_env_or(LogLevel::Warn);
}

fn iox<T, E: std::fmt::Debug>(result: Result<T, E>, what: &str) -> anyhow::Result<T> {
    result.map_err(|e| anyhow!("{what}: {e:?}"))
}

fn service_name(name: &str) -> anyhow::Result<ServiceName> {
    iox(ServiceName::new(name), "invalid service name")
}

/// Runs the processor until SIGINT/SIGTERM (or the end of stream with
/// `--exit-on-end-of-stream`).
pub fn run(args: &ProcessorArgs) -> anyhow::Result<()> {
    let settings = ProcessorSettings::from_args(args)?;
    let processor = FrameProcessor::new(settings.processor.clone())
        .context("cannot build the frame processor from [processor]")?;
    run_with_processor(&settings, processor)
}

type Ports = ProcessorPorts;

struct ProcessorPorts {
    frames: iceoryx2::port::subscriber::Subscriber<ipc::Service, [u16], FrameHeader>,
    frames_listener: iceoryx2::port::listener::Listener<ipc::Service>,
    frame_acks: iceoryx2::port::publisher::Publisher<ipc::Service, u64, ()>,
    frame_ack_notifier: iceoryx2::port::notifier::Notifier<ipc::Service>,
    measurements_service: iceoryx2::service::port_factory::publish_subscribe::PortFactory<
        ipc::Service,
        FrameMeasurement,
        (),
    >,
    measurements: iceoryx2::port::publisher::Publisher<ipc::Service, FrameMeasurement, ()>,
    measurements_notifier: iceoryx2::port::notifier::Notifier<ipc::Service>,
    /// Lossless mode only: the consumer's acknowledgements.
    measurement_acks: Option<(
        iceoryx2::port::subscriber::Subscriber<ipc::Service, u64, ()>,
        iceoryx2::port::listener::Listener<ipc::Service>,
    )>,
}

impl ProcessorPorts {
    fn open(
        node: &Node<ipc::Service>,
        names: &ServiceNames,
        ipc: &IpcConfig,
    ) -> anyhow::Result<Self> {
        let frames_service = iox(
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
        let frames = iox(
            frames_service
                .subscriber_builder()
                .buffer_size(ipc.frame_queue)
                .create(),
            "cannot subscribe to frames",
        )?;
        let frames_event = iox(
            node.service_builder(&service_name(&names.frames_event())?)
                .event()
                .open_or_create(),
            "cannot open the frames event service",
        )?;
        let frames_listener = iox(
            frames_event.listener_builder().create(),
            "cannot listen to frames",
        )?;
        let ack_service = iox(
            node.service_builder(&service_name(&names.frames_consumed())?)
                .publish_subscribe::<u64>()
                .enable_safe_overflow(true)
                .subscriber_max_buffer_size(1)
                .history_size(0)
                .open_or_create(),
            "cannot open the frame acknowledgement service",
        )?;
        let frame_acks = iox(
            ack_service.publisher_builder().create(),
            "cannot create the frame acknowledgement publisher",
        )?;
        let ack_event = iox(
            node.service_builder(&service_name(&names.frames_consumed_event())?)
                .event()
                .open_or_create(),
            "cannot open the frame acknowledgement event service",
        )?;
        let frame_ack_notifier = iox(
            ack_event.notifier_builder().create(),
            "cannot create the frame acknowledgement notifier",
        )?;

        let measurements_service = iox(
            node.service_builder(&service_name(&names.measurements())?)
                .publish_subscribe::<FrameMeasurement>()
                .enable_safe_overflow(!ipc.lossless)
                .subscriber_max_buffer_size(ipc.measurement_queue)
                .history_size(0)
                .max_subscribers(ipc.max_subscribers)
                .max_publishers(2)
                .open_or_create(),
            "cannot open the measurements service (do all processes agree on ipc.lossless?)",
        )?;
        let timeout = ipc.lossless_timeout();
        let measurements = iox(
            measurements_service
                .publisher_builder()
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
            "cannot create the measurements publisher",
        )?;
        let measurements_event = iox(
            node.service_builder(&service_name(&names.measurements_event())?)
                .event()
                .open_or_create(),
            "cannot open the measurements event service",
        )?;
        let measurements_notifier = iox(
            measurements_event.notifier_builder().create(),
            "cannot create the measurements notifier",
        )?;
        let measurement_acks = if ipc.lossless {
            let service = iox(
                node.service_builder(&service_name(&names.measurements_consumed())?)
                    .publish_subscribe::<u64>()
                    .enable_safe_overflow(true)
                    .subscriber_max_buffer_size(1)
                    .history_size(0)
                    .open_or_create(),
                "cannot open the measurement acknowledgement service",
            )?;
            let subscriber = iox(
                service.subscriber_builder().buffer_size(1).create(),
                "cannot subscribe to measurement acknowledgements",
            )?;
            let event = iox(
                node.service_builder(&service_name(&names.measurements_consumed_event())?)
                    .event()
                    .open_or_create(),
                "cannot open the measurement acknowledgement event service",
            )?;
            let listener = iox(
                event.listener_builder().create(),
                "cannot listen to measurement acknowledgements",
            )?;
            Some((subscriber, listener))
        } else {
            None
        };
        Ok(Self {
            frames,
            frames_listener,
            frame_acks,
            frame_ack_notifier,
            measurements_service,
            measurements,
            measurements_notifier,
            measurement_acks,
        })
    }

    fn acknowledge_frame(&self, frame_id: u64) {
        if let Err(e) = self.frame_acks.send_copy(frame_id) {
            tracing::warn!("cannot acknowledge frame {frame_id}: {e:?}");
        }
        if let Err(e) = self.frame_ack_notifier.notify() {
            tracing::warn!("cannot notify the frame acknowledgement: {e:?}");
        }
    }
}

/// Counters and the latency histogram of one statistics interval, and the totals.
struct Stats {
    frames_in: u64,
    measurements_out: u64,
    dropped: u64,
    rejected: u64,
    total_in: u64,
    total_dropped: u64,
    /// Capture → measured, µs.
    latency_us: hdrhistogram::Histogram<u64>,
}

impl Stats {
    fn new() -> anyhow::Result<Self> {
        Ok(Self {
            frames_in: 0,
            measurements_out: 0,
            dropped: 0,
            rejected: 0,
            total_in: 0,
            total_dropped: 0,
            latency_us: hdrhistogram::Histogram::new_with_bounds(1, 60_000_000, 3)
                .map_err(|e| anyhow!("cannot create the latency histogram: {e}"))?,
        })
    }

    fn log_and_reset(&mut self, queue_waiting: bool) {
        let (p50, p99) = if self.latency_us.is_empty() {
            (0, 0)
        } else {
            (
                self.latency_us.value_at_quantile(0.5),
                self.latency_us.value_at_quantile(0.99),
            )
        };
        tracing::info!(
            frames_in = self.frames_in,
            out = self.measurements_out,
            dropped = self.dropped,
            rejected = self.rejected,
            p50_us = p50,
            p99_us = p99,
            total_in = self.total_in,
            total_dropped = self.total_dropped,
            waiting_for_consumer = queue_waiting,
            "processor"
        );
        self.frames_in = 0;
        self.measurements_out = 0;
        self.dropped = 0;
        self.rejected = 0;
        self.latency_us.reset();
    }
}

/// Runs the processor loop with `processor` (tests inject their own configuration).
pub fn run_with_processor(
    settings: &ProcessorSettings,
    mut processor: FrameProcessor,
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
            .name(&iox(NodeName::new("fitroom-processor"), "node name")?)
            .config(&iceoryx2_config)
            .create::<ipc::Service>(),
        "cannot create the processor's iceoryx2 node",
    )?;
    let names = ipc.service_names();
    let ports: Ports = ProcessorPorts::open(&node, &names, ipc)?;
    // Tell a waiting lossless producer that a reader is here.
    if let Err(e) = ports.frame_ack_notifier.notify() {
        tracing::warn!("cannot notify the producer: {e:?}");
    }

    let waitset = iox(
        WaitSetBuilder::new().create::<ipc::Service>(),
        "cannot create the processor's WaitSet",
    )?;
    let silence = Duration::from_millis(ipc.silence_warning_ms);
    let frames_guard = iox(
        waitset.attach_deadline(&ports.frames_listener, silence),
        "attach the frames listener",
    )?;
    let stats_guard = iox(
        waitset.attach_interval(Duration::from_millis(ipc.stats_interval_ms)),
        "attach the statistics interval",
    )?;
    let ack_guard = match &ports.measurement_acks {
        Some((_, listener)) => Some(iox(
            waitset.attach_deadline(listener, ipc.lossless_timeout()),
            "attach the measurement acknowledgement listener",
        )?),
        None => None,
    };
    tracing::info!(
        service = names.frames(),
        mode = if ipc.lossless { "lossless" } else { "live" },
        "processor started"
    );

    let mut state = LoopState {
        stats: Stats::new()?,
        expected_frame_id: None,
        in_flight: std::collections::VecDeque::new(),
        credit_wait_since: None,
        end_of_stream: false,
        silent_logged: false,
    };
    loop {
        let mut stats_due = false;
        let mut silent = false;
        let result = waitset.wait_and_process_once(|id| {
            if id.has_event_from(&stats_guard) {
                stats_due = true;
            }
            if id.has_missed_deadline(&frames_guard) {
                silent = true;
            }
            CallbackProgression::Continue
        });
        match result {
            Ok(WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt) => {
                tracing::info!("termination requested");
                break;
            }
            Ok(_) => {}
            Err(e) => bail!("WaitSet failed: {e:?}"),
        }
        let _ = ports.frames_listener.try_wait(|_| {});
        if let Some((subscriber, listener)) = &ports.measurement_acks {
            let _ = listener.try_wait(|_| {});
            state.drain_measurement_acks(subscriber);
        }
        if silent && !state.silent_logged {
            tracing::warn!(
                after_ms = ipc.silence_warning_ms,
                "no frames: the producer is silent"
            );
            state.silent_logged = true;
        }
        state.process_available(&ports, &mut processor, ipc)?;
        if stats_due {
            let waiting = ipc.lossless && !state.has_measurement_credit(ipc, &ports);
            state.stats.log_and_reset(waiting);
        }
        if state.end_of_stream && settings.exit_on_end_of_stream {
            state.wait_for_final_ack(&waitset, ack_guard.as_ref(), &ports);
            break;
        }
    }
    state.stats.log_and_reset(false);
    tracing::info!("processor stopped");
    Ok(())
}

struct LoopState {
    stats: Stats,
    expected_frame_id: Option<u64>,
    /// Lossless: frame ids of the measurements sent and not yet acknowledged, oldest first.
    in_flight: std::collections::VecDeque<u64>,
    credit_wait_since: Option<u64>,
    end_of_stream: bool,
    silent_logged: bool,
}

impl LoopState {
    fn drain_measurement_acks(
        &mut self,
        subscriber: &iceoryx2::port::subscriber::Subscriber<ipc::Service, u64, ()>,
    ) {
        loop {
            match subscriber.receive() {
                Ok(Some(sample)) => {
                    let acked = *sample.payload();
                    while self.in_flight.front().is_some_and(|&id| id <= acked) {
                        self.in_flight.pop_front();
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!("cannot receive measurement acknowledgements: {e:?}");
                    break;
                }
            }
        }
    }

    fn consumer_connected(&self, ports: &Ports) -> bool {
        ports
            .measurements_service
            .dynamic_config()
            .number_of_subscribers()
            > 0
    }

    /// Lossless: a consumer is subscribed and its queue has room.
    fn has_measurement_credit(&self, ipc: &IpcConfig, ports: &Ports) -> bool {
        if !self.consumer_connected(ports) {
            return false;
        }
        self.in_flight.len() < ipc.measurement_queue
    }

    /// Takes every queued frame (lossless: while the consumer has room).
    fn process_available(
        &mut self,
        ports: &Ports,
        processor: &mut FrameProcessor,
        ipc: &IpcConfig,
    ) -> anyhow::Result<()> {
        let timeout_ns = u64::try_from(ipc.lossless_timeout().as_nanos()).unwrap_or(u64::MAX);
        loop {
            let mut deliver = true;
            if ipc.lossless && !self.consumer_connected(ports) {
                // Lossless: nothing is measured before a consumer is there to take it.
                return Ok(());
            }
            if ipc.lossless && !self.has_measurement_credit(ipc, ports) {
                let now = monotonic_now_ns();
                let since = *self.credit_wait_since.get_or_insert(now);
                if now.saturating_sub(since) < timeout_ns {
                    return Ok(());
                }
                // The consumer did not make room in time: this frame's result is dropped.
                deliver = false;
                self.credit_wait_since = Some(now);
            } else {
                self.credit_wait_since = None;
            }
            let sample = match ports.frames.receive() {
                Ok(Some(sample)) => sample,
                Ok(None) => return Ok(()),
                Err(e) => {
                    tracing::warn!("cannot receive a frame: {e:?}");
                    return Ok(());
                }
            };
            let received_ns = monotonic_now_ns();
            let header = *sample.user_header();
            ports.acknowledge_frame(header.frame_id);
            self.silent_logged = false;
            self.count_gap(&header);
            self.stats.frames_in += 1;
            self.stats.total_in += 1;

            let mut out = iox(
                ports.measurements.loan_uninit(),
                "cannot loan a measurement sample",
            )?
            .write_payload(FrameMeasurement::empty(
                header.frame_id,
                header.timestamp_us,
                header.subject,
            ));
            let m = out.payload_mut();
            m.capture_monotonic_ns = header.capture_monotonic_ns;
            m.received_monotonic_ns = received_ns;
            m.source_id = header.source_id;
            if header.is_end_of_stream() {
                m.flags = MEASUREMENT_FLAG_END_OF_STREAM;
                self.end_of_stream = true;
                tracing::info!(frame_id = header.frame_id, "end of stream");
            } else {
                match FrameView::new(sample.user_header(), sample.payload()) {
                    Ok(view) => processor.process(view, m),
                    Err(_) => m.reject(RejectReason::PayloadSize),
                }
            }
            m.measured_monotonic_ns = monotonic_now_ns();
            // The frame's memory goes back to the producer as soon as it is measured.
            drop(sample);
            let rejected = m.rejected != 0 && !m.is_end_of_stream();
            let latency_us = m
                .measured_monotonic_ns
                .saturating_sub(m.capture_monotonic_ns)
                / 1000;
            if !deliver && !m.is_end_of_stream() {
                self.stats.dropped += 1;
                self.stats.total_dropped += 1;
                tracing::warn!(
                    frame_id = header.frame_id,
                    "the consumer made no room in time: measurement dropped"
                );
                continue;
            }
            iox(out.send(), "cannot send a measurement")?;
            if ipc.lossless {
                if self
                    .in_flight
                    .back()
                    .is_some_and(|&id| id >= header.frame_id)
                {
                    // A restarted producer counts from 0 again.
                    self.in_flight.clear();
                }
                self.in_flight.push_back(header.frame_id);
            }
            if let Err(e) = ports.measurements_notifier.notify() {
                tracing::warn!("cannot notify the consumer: {e:?}");
            }
            if !header.is_end_of_stream() {
                self.stats.measurements_out += 1;
                if rejected {
                    self.stats.rejected += 1;
                }
                let _ = self.stats.latency_us.record(latency_us.max(1));
            }
        }
    }

    /// Counts frames the producer sent but this subscriber never saw (overflow).
    fn count_gap(&mut self, header: &FrameHeader) {
        if let Some(expected) = self.expected_frame_id
            && header.frame_id > expected
        {
            let gap = header.frame_id - expected;
            self.stats.dropped += gap;
            self.stats.total_dropped += gap;
        }
        // A restarted producer counts from 0 again: follow it.
        self.expected_frame_id = Some(header.frame_id + 1);
    }

    /// Waits (bounded) until the consumer took the end-of-stream, so exiting cannot take
    /// it out of shared memory first.
    fn wait_for_final_ack(
        &mut self,
        waitset: &WaitSet<ipc::Service>,
        guard: Option<&WaitSetGuard<'_, '_, ipc::Service>>,
        ports: &Ports,
    ) {
        let (Some(guard), Some((subscriber, listener))) = (guard, &ports.measurement_acks) else {
            return;
        };
        loop {
            if self.in_flight.is_empty() {
                return;
            }
            let mut missed = false;
            let r = waitset.wait_and_process_once(|id| {
                if id.has_missed_deadline(guard) {
                    missed = true;
                }
                CallbackProgression::Continue
            });
            let _ = listener.try_wait(|_| {});
            self.drain_measurement_acks(subscriber);
            match r {
                Ok(WaitSetRunResult::AllEventsHandled) if !missed => {}
                _ => return,
            }
        }
    }
}
