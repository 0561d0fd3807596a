//! The consumer process: the only module of this crate that touches iceoryx2.
//!
//! It sleeps in a WaitSet on the measurements listener, feeds every measurement to the
//! [`SessionTracker`] (Alg. 4 and the session rules are the library's), and for every
//! completed window writes contract 3 as a JSON line (stdout or `--output FILE`, flushed
//! per line) and publishes the `#[repr(C)]` sample on `simulation-parameters` (history 1,
//! so a simulator that joins late gets the latest) with a notification.
//!
//! Every measurement taken is acknowledged on `measurements/consumed` (the processor's
//! lossless credit). With `--exit-on-end-of-stream` (replay) it exits after the
//! end-of-stream, once the output is flushed. Once a second it logs measurements
//! in/dropped/rejected, windows out and the p50/p99 latency from capture to arrival.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, anyhow, bail};
use fitroom_shared_types::config_file::read_section;
use fitroom_shared_types::frame::monotonic_now_ns;
use fitroom_shared_types::services::{IpcConfig, ServiceNames, remove_dead_nodes};
use fitroom_shared_types::{FrameMeasurement, SimulationParameters};
use iceoryx2::port::update_connections::UpdateConnections as _;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;

use crate::{ConsumerConfig, SessionEvent, SessionTracker};

/// Command-line arguments of `fitroom consumer` / `fitroom-consumer`.
#[derive(Clone, Debug, Default, clap::Args)]
pub struct ConsumerArgs {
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
    /// Appends the contract-3 JSON lines to this file instead of stdout.
    #[arg(long)]
    pub output: Option<PathBuf>,
    /// Exits 0 at the first end-of-stream, after flushing the output.
    #[arg(long)]
    pub exit_on_end_of_stream: bool,
}

/// Everything the consumer process needs, after the command line was applied.
#[derive(Clone, Debug)]
pub struct ConsumerSettings {
    pub ipc: IpcConfig,
    pub consumer: ConsumerConfig,
    pub output: Option<PathBuf>,
    pub exit_on_end_of_stream: bool,
}

impl ConsumerSettings {
    /// The configuration file's `[ipc]` and `[consumer]` with the command line applied.
    pub fn from_args(args: &ConsumerArgs) -> anyhow::Result<Self> {
        let mut ipc: IpcConfig = read_section(args.config.as_deref(), "ipc")?;
        let consumer: ConsumerConfig = read_section(args.config.as_deref(), "consumer")?;
        if let Some(root) = &args.service_root {
            ipc.service_root.clone_from(root);
        }
        if let Some(prefix) = &args.iceoryx2_prefix {
            ipc.iceoryx2_prefix.clone_from(prefix);
        }
        ipc.lossless |= args.lossless;
        ipc.validate()?;
        consumer.validate().context("in [consumer]")?;
        Ok(Self {
            ipc,
            consumer,
            output: args.output.clone(),
            exit_on_end_of_stream: args.exit_on_end_of_stream,
        })
    }
}

/// `fitroom-consumer`: parse the command line, log to stderr, run.
pub fn main() -> ExitCode {
    #[derive(clap::Parser)]
    #[command(
        name = "fitroom-consumer",
        about = "fitroom's session and parameters process"
    )]
    struct Cli {
        #[command(flatten)]
        args: ConsumerArgs,
    }
    let cli = <Cli as clap::Parser>::parse();
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
    set_log_level_from_env_or(LogLevel::Warn);
    match run(&cli.args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e:#}");
            ExitCode::FAILURE
        }
    }
}

fn iox<T, E: std::fmt::Debug>(result: Result<T, E>, what: &str) -> anyhow::Result<T> {
    result.map_err(|e| anyhow!("{what}: {e:?}"))
}

fn service_name(name: &str) -> anyhow::Result<ServiceName> {
    iox(ServiceName::new(name), "invalid service name")
}

/// Runs the consumer until SIGINT/SIGTERM (or the end of stream with
/// `--exit-on-end-of-stream`).
pub fn run(args: &ConsumerArgs) -> anyhow::Result<()> {
    let settings = ConsumerSettings::from_args(args)?;
    let tracker = SessionTracker::new(settings.consumer.clone())
        .context("cannot build the session tracker from [consumer]")?;
    let output: Box<dyn Write> = match &settings.output {
        Some(path) => Box::new(
            std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(path)
                .with_context(|| format!("cannot open --output {}", path.display()))?,
        ),
        None => Box::new(std::io::stdout()),
    };
    run_with_tracker(&settings, tracker, output)
}

struct ConsumerPorts {
    measurements: iceoryx2::port::subscriber::Subscriber<ipc::Service, FrameMeasurement, ()>,
    listener: iceoryx2::port::listener::Listener<ipc::Service>,
    acks: iceoryx2::port::publisher::Publisher<ipc::Service, u64, ()>,
    ack_notifier: iceoryx2::port::notifier::Notifier<ipc::Service>,
    parameters_service: iceoryx2::service::port_factory::publish_subscribe::PortFactory<
        ipc::Service,
        SimulationParameters,
        (),
    >,
    parameters: iceoryx2::port::publisher::Publisher<ipc::Service, SimulationParameters, ()>,
    parameters_notifier: iceoryx2::port::notifier::Notifier<ipc::Service>,
}

impl ConsumerPorts {
    fn open(
        node: &Node<ipc::Service>,
        names: &ServiceNames,
        ipc: &IpcConfig,
    ) -> anyhow::Result<Self> {
        let service = iox(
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
        let measurements = iox(
            service
                .subscriber_builder()
                .buffer_size(ipc.measurement_queue)
                .create(),
            "cannot subscribe to measurements",
        )?;
        let event = iox(
            node.service_builder(&service_name(&names.measurements_event())?)
                .event()
                .open_or_create(),
            "cannot open the measurements event service",
        )?;
        let listener = iox(
            event.listener_builder().create(),
            "cannot listen to measurements",
        )?;
        let ack_service = iox(
            node.service_builder(&service_name(&names.measurements_consumed())?)
                .publish_subscribe::<u64>()
                .enable_safe_overflow(true)
                .subscriber_max_buffer_size(1)
                .history_size(0)
                .open_or_create(),
            "cannot open the measurement acknowledgement service",
        )?;
        let acks = iox(
            ack_service.publisher_builder().create(),
            "cannot create the measurement acknowledgement publisher",
        )?;
        let ack_event = iox(
            node.service_builder(&service_name(&names.measurements_consumed_event())?)
                .event()
                .open_or_create(),
            "cannot open the measurement acknowledgement event service",
        )?;
        let ack_notifier = iox(
            ack_event.notifier_builder().create(),
            "cannot create the measurement acknowledgement notifier",
        )?;
        let parameters_service = iox(
            node.service_builder(&service_name(&names.simulation_parameters())?)
                .publish_subscribe::<SimulationParameters>()
                .enable_safe_overflow(true)
                .history_size(1)
                .subscriber_max_buffer_size(4)
                .max_subscribers(ipc.max_subscribers)
                .max_publishers(2)
                .open_or_create(),
            "cannot open the simulation-parameters service",
        )?;
        let parameters = iox(
            parameters_service.publisher_builder().create(),
            "cannot create the simulation-parameters publisher",
        )?;
        let parameters_event = iox(
            node.service_builder(&service_name(&names.simulation_parameters_event())?)
                .event()
                .open_or_create(),
            "cannot open the simulation-parameters event service",
        )?;
        let parameters_notifier = iox(
            parameters_event.notifier_builder().create(),
            "cannot create the simulation-parameters notifier",
        )?;
        Ok(Self {
            measurements,
            listener,
            acks,
            ack_notifier,
            parameters_service,
            parameters,
            parameters_notifier,
        })
    }
}

impl ConsumerPorts {
    /// A simulator that subscribed since the last call gets the latest parameters (the
    /// history is delivered when the publisher updates its connections) and a
    /// notification to read them. Returns the number of subscribers now.
    fn welcome_late_simulators(&self, known: usize) -> usize {
        if let Err(e) = self.parameters.update_connections() {
            tracing::warn!("cannot update the simulators' connections: {e:?}");
        }
        let now = self
            .parameters_service
            .dynamic_config()
            .number_of_subscribers();
        if now > known
            && let Err(e) = self.parameters_notifier.notify()
        {
            tracing::warn!("cannot notify the simulators: {e:?}");
        }
        now
    }
}

struct Stats {
    measurements_in: u64,
    dropped: u64,
    rejected: u64,
    windows_out: u64,
    total_in: u64,
    total_dropped: u64,
    total_windows: u64,
    /// Capture → arrival at the consumer, µs.
    latency_us: hdrhistogram::Histogram<u64>,
}

impl Stats {
    fn log_and_reset(&mut self, tracker: &SessionTracker) {
        let (p50, p99) = if self.latency_us.is_empty() {
            (0, 0)
        } else {
            (
                self.latency_us.value_at_quantile(0.5),
                self.latency_us.value_at_quantile(0.99),
            )
        };
        tracing::info!(
            measurements_in = self.measurements_in,
            dropped = self.dropped,
            rejected = self.rejected,
            windows_out = self.windows_out,
            p50_us = p50,
            p99_us = p99,
            total_in = self.total_in,
            total_dropped = self.total_dropped,
            total_windows = self.total_windows,
            open_sessions = tracker.open_sessions(),
            "consumer"
        );
        self.measurements_in = 0;
        self.dropped = 0;
        self.rejected = 0;
        self.windows_out = 0;
        self.latency_us.reset();
    }
}

/// Runs the consumer loop, writing JSON lines to `output` (tests inject their own).
pub fn run_with_tracker(
    settings: &ConsumerSettings,
    mut tracker: SessionTracker,
    mut output: Box<dyn Write>,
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
            .name(&iox(NodeName::new("fitroom-consumer"), "node name")?)
            .config(&iceoryx2_config)
            .create::<ipc::Service>(),
        "cannot create the consumer's iceoryx2 node",
    )?;
    let names = ipc.service_names();
    let ports = ConsumerPorts::open(&node, &names, ipc)?;
    // Tell a waiting lossless processor that a consumer is here.
    if let Err(e) = ports.ack_notifier.notify() {
        tracing::warn!("cannot notify the processor: {e:?}");
    }
    let waitset = iox(
        WaitSetBuilder::new().create::<ipc::Service>(),
        "cannot create the consumer's WaitSet",
    )?;
    let listener_guard = iox(
        waitset.attach_deadline(
            &ports.listener,
            Duration::from_millis(ipc.silence_warning_ms),
        ),
        "attach the measurements listener",
    )?;
    let stats_guard = iox(
        waitset.attach_interval(Duration::from_millis(ipc.stats_interval_ms)),
        "attach the statistics interval",
    )?;
    tracing::info!(
        service = names.measurements(),
        parameters = names.simulation_parameters(),
        mode = if ipc.lossless { "lossless" } else { "live" },
        "consumer started"
    );

    let mut stats = Stats {
        measurements_in: 0,
        dropped: 0,
        rejected: 0,
        windows_out: 0,
        total_in: 0,
        total_dropped: 0,
        total_windows: 0,
        latency_us: hdrhistogram::Histogram::new_with_bounds(1, 60_000_000, 3)
            .map_err(|e| anyhow!("cannot create the latency histogram: {e}"))?,
    };
    let mut events: Vec<SessionEvent> = Vec::new();
    let mut expected_frame_id: Option<u64> = None;
    let mut silent_logged = false;
    let mut end_of_stream = false;
    let mut simulators = 0;
    loop {
        let mut stats_due = false;
        let mut silent = false;
        let result = waitset.wait_and_process_once(|id| {
            if id.has_event_from(&stats_guard) {
                stats_due = true;
            }
            if id.has_missed_deadline(&listener_guard) {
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
        let _ = ports.listener.try_wait(|_| {});
        if silent && !silent_logged {
            tracing::warn!(
                after_ms = ipc.silence_warning_ms,
                "no measurements: the processor is silent"
            );
            silent_logged = true;
        }
        loop {
            let sample = match ports.measurements.receive() {
                Ok(Some(sample)) => sample,
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!("cannot receive a measurement: {e:?}");
                    break;
                }
            };
            let arrived_ns = monotonic_now_ns();
            let m: &FrameMeasurement = sample.payload();
            if let Err(e) = ports.acks.send_copy(m.frame_id) {
                tracing::warn!("cannot acknowledge a measurement: {e:?}");
            }
            if let Err(e) = ports.ack_notifier.notify() {
                tracing::warn!("cannot notify the acknowledgement: {e:?}");
            }
            silent_logged = false;
            if let Some(expected) = expected_frame_id
                && m.frame_id > expected
            {
                stats.dropped += m.frame_id - expected;
                stats.total_dropped += m.frame_id - expected;
            }
            expected_frame_id = Some(m.frame_id + 1);
            stats.measurements_in += 1;
            stats.total_in += 1;
            if m.is_end_of_stream() {
                end_of_stream = true;
            } else {
                if m.rejected != 0 {
                    stats.rejected += 1;
                }
                let latency_us = arrived_ns.saturating_sub(m.capture_monotonic_ns) / 1000;
                let _ = stats.latency_us.record(latency_us.max(1));
            }
            events.clear();
            tracker.push_events(m, &mut events);
            drop(sample);
            for event in &events {
                handle_event(event, &ports, &mut output, &mut stats)?;
            }
            if end_of_stream && settings.exit_on_end_of_stream {
                break;
            }
        }
        if stats_due {
            stats.log_and_reset(&tracker);
            simulators = ports.welcome_late_simulators(simulators);
        }
        if end_of_stream && settings.exit_on_end_of_stream {
            tracing::info!("end of stream: exiting");
            break;
        }
    }
    output.flush().context("cannot flush the output")?;
    stats.log_and_reset(&tracker);
    let s = tracker.stats();
    tracing::info!(
        frames_in = s.frames_in,
        frames_used = s.frames_used,
        frames_rejected = s.frames_rejected,
        sessions_started = s.sessions_started,
        windows_emitted = s.windows_emitted,
        "consumer stopped"
    );
    Ok(())
}

fn handle_event(
    event: &SessionEvent,
    ports: &ConsumerPorts,
    output: &mut Box<dyn Write>,
    stats: &mut Stats,
) -> anyhow::Result<()> {
    match *event {
        SessionEvent::Started {
            session,
            source_id,
            subject,
            timestamp_us,
        } => {
            tracing::info!(session, source_id, subject, timestamp_us, "session started");
        }
        SessionEvent::Ended {
            session,
            subject,
            reason,
            windows_emitted,
            frames_discarded,
            ..
        } => {
            tracing::info!(
                session,
                subject,
                reason = reason.label(),
                windows_emitted,
                frames_discarded,
                "session ended"
            );
        }
        SessionEvent::Window {
            window,
            mut parameters,
        } => {
            parameters.emitted_monotonic_ns = monotonic_now_ns();
            let line = parameters.to_json_line();
            writeln!(output, "{line}").context("cannot write a parameters line")?;
            output.flush().context("cannot flush a parameters line")?;
            let sample = iox(
                ports.parameters.loan_uninit(),
                "cannot loan a parameters sample",
            )?
            .write_payload(parameters);
            iox(sample.send(), "cannot send the parameters")?;
            if let Err(e) = ports.parameters_notifier.notify() {
                tracing::warn!("cannot notify the simulators: {e:?}");
            }
            stats.windows_out += 1;
            stats.total_windows += 1;
            tracing::info!(
                session = parameters.session,
                window,
                subject = parameters.subject,
                frames_used = parameters.frames_used,
                latency_ms = parameters
                    .emitted_monotonic_ns
                    .saturating_sub(parameters.last_capture_monotonic_ns)
                    / 1_000_000,
                "parameters emitted"
            );
        }
    }
    Ok(())
}
