//! The consumer process: wakes on the measurements hop, feeds every measurement to the
//! [`SessionTracker`] (Alg. 4 and the session rules are the library's), and for every
//! completed window publishes the `#[repr(C)]` contract-3 sample on the
//! simulation-parameters hop of each layout of the sample ([`ParametersWriter`]; history
//! 1, so a simulator that joins late gets the latest)
//! and then writes it as a JSON line (stdout or `--output FILE`; [`super::output`]: whole
//! lines only, and a failing output is logged and counted, never fatal).
//!
//! Every measurement taken is acknowledged (the processor's lossless credit). With
//! `--exit-on-end-of-stream` (replay) it exits after the end of stream, once the output
//! is flushed. Once a second it logs measurements in/dropped/rejected, windows out and
//! the p50/p99 latency from capture to arrival.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use fitroom_consumer::{
    ConsumerConfig, Garment, Rejection, SessionEvent, SessionTracker, size_words,
};
use fitroom_shared_types::frame::monotonic_now_ns;
use fitroom_shared_types::{FrameMeasurement, Measure};
use fitroom_transport::cli::{CommonArgs, RunOptions};
use fitroom_transport::sched::open_then_apply;
use fitroom_transport::stats::{FieldNames, HopStats, Report};
use fitroom_transport::status::{Counters, HopLatency, LastWindow, unix_ms_now};
use fitroom_transport::{
    Flow, Ipc, MEASUREMENTS, NodeService, ParametersWriter, ReaderRole, Transport, Wakers,
};

use super::gltf::GltfOutput;
use super::output::ParametersOutput;
use super::output_thread::QueuedOutput;

/// Command-line arguments of `fitroom consumer`.
#[derive(Clone, Debug, Default, clap::Args)]
pub struct ConsumerArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Appends the contract-3 JSON lines to this file instead of stdout.
    #[arg(long)]
    pub output: Option<PathBuf>,
    /// Exits 0 at the first end of stream, after flushing the output.
    #[arg(long)]
    pub exit_on_end_of_stream: bool,
    /// Also writes every window as a binary glTF scene, DIR/<session>-<window>.glb
    /// (spheres, capsules and the scaled avatar; docs/contracts.md).
    #[arg(long, value_name = "DIR")]
    pub gltf: Option<PathBuf>,
}

impl fitroom_transport::cli::LogLevel for ConsumerArgs {
    fn log_level(&self) -> &str {
        &self.common.log_level
    }
}

/// `fitroom consumer`: runs until SIGTERM/SIGINT (or the end of stream with
/// `--exit-on-end-of-stream`).
pub fn main(args: &ConsumerArgs) -> anyhow::Result<()> {
    let options = args.common.run_options()?;
    let config: ConsumerConfig = args.common.section("consumer")?;
    let avatar = config.avatar.reference();
    let mut tracker = SessionTracker::new(config).context("in [consumer]")?;
    let ipc = args.common.ipc()?;
    let output = match &args.output {
        Some(path) => {
            // A restarted consumer continues the kiosk's session numbers.
            if let Some(last) = super::output::last_session_in(path) {
                tracker.continue_after_session(last);
            }
            let path = path.clone();
            Output::new(path.display().to_string(), move || {
                ParametersOutput::file(path)
            })
        }
        None => Output::new("stdout".to_owned(), ParametersOutput::stdout),
    };
    let gltf = match &args.gltf {
        Some(dir) => Some(GltfOutput::start(
            dir,
            avatar.height_mm,
            avatar.shoulder_width_mm,
            ipc.lossless,
        )?),
        None => None,
    };
    let transport = Transport::<Ipc>::open(&ipc, "fitroom-consumer")?;
    run_with_counters(
        &transport,
        args.exit_on_end_of_stream,
        tracker,
        output,
        gltf,
        &options,
    )
}

/// Where the consumer's JSON lines go: `open` makes the output, on the writer thread
/// ([`QueuedOutput`]), so that not even its opening (a FIFO) holds the consumer up.
pub struct Output {
    name: String,
    open: Box<dyn FnOnce() -> ParametersOutput + Send>,
}

impl std::fmt::Debug for Output {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Output")
            .field("name", &self.name)
            .finish_non_exhaustive()
    }
}

impl Output {
    pub fn new(name: String, open: impl FnOnce() -> ParametersOutput + Send + 'static) -> Self {
        Self {
            name,
            open: Box::new(open),
        }
    }
}

/// Runs the consumer loop, writing JSON lines to `output`.
pub fn run<S: NodeService>(
    transport: &Transport<S>,
    exit_on_end_of_stream: bool,
    tracker: SessionTracker,
    output: Output,
) -> anyhow::Result<()> {
    run_with_counters(
        transport,
        exit_on_end_of_stream,
        tracker,
        output,
        None,
        &RunOptions::default(),
    )
}

/// [`run`], with the counters also written to `--stats-json`, `[scheduling]` applied
/// once the ports are open, and with `--gltf` a glTF file per window.
pub fn run_with_counters<S: NodeService>(
    transport: &Transport<S>,
    exit_on_end_of_stream: bool,
    mut tracker: SessionTracker,
    output: Output,
    mut gltf: Option<GltfOutput>,
    options: &RunOptions,
) -> anyhow::Result<()> {
    let ipc = transport.ipc();
    // Replay (lossless) must write every line; the kiosk must never wait on its output.
    let mut output = QueuedOutput::start(output.name, ipc.lossless, output.open)
        .context("cannot start the output's writer thread")?;
    let ((measurements, mut parameters, mut counters), scheduling) = open_then_apply(
        options.scheduling.as_ref(),
        "consumer",
        &ipc.iceoryx2_prefix,
        || {
            let measurements = transport.reader(MEASUREMENTS, ReaderRole::Pipeline)?;
            // Every layout of the sample, each on its own service (docs/contracts.md).
            let parameters = ParametersWriter::open(transport)?;
            let counters = Counters::open(transport, "consumer", options.stats_json.clone());
            Ok::<_, anyhow::Error>((measurements, parameters, counters))
        },
    )?;
    counters.doc().scheduling = scheduling;
    let mut wakers = Wakers::new();
    let input = wakers.listen(
        &measurements,
        Some(Duration::from_millis(ipc.silence_warning_ms)),
    );
    let stats_key = wakers.every(Duration::from_millis(ipc.stats_interval_ms));
    tracing::info!(
        service = measurements.service_name(),
        parameters = parameters.service_names().join(", "),
        mode = if ipc.lossless { "lossless" } else { "live" },
        "consumer started"
    );
    let mut stats = HopStats::new().context("cannot create the latency histogram")?;
    let mut events: Vec<SessionEvent> = Vec::new();
    let mut silent_logged = false;
    let mut end_of_stream = false;
    let mut seen = SessionsSeen::default();
    wakers.run(|wake| {
        if input.is_some_and(|k| wake.missed(k)) && !silent_logged {
            tracing::warn!(
                after_ms = ipc.silence_warning_ms,
                "no measurements: the processor is silent"
            );
            silent_logged = true;
        }
        while !(end_of_stream && exit_on_end_of_stream) {
            events.clear();
            let taken = measurements.take(|(), m: &FrameMeasurement| {
                let arrived_ns = monotonic_now_ns();
                measurements.acknowledge(m.frame_id);
                tracker.push_events(m, &mut events);
                (
                    m.frame_id,
                    m.is_end_of_stream(),
                    m.rejected != 0,
                    arrived_ns,
                    m.capture_monotonic_ns,
                )
            });
            let (frame_id, eos, rejected, arrived_ns, capture_ns) = match taken {
                Ok(Some(t)) => t,
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!("{e}");
                    break;
                }
            };
            silent_logged = false;
            stats.on_taken(frame_id);
            if stats.total().taken == 1 {
                // The processor's segment is mapped now that its first measurement came.
                fitroom_transport::sched::prefault(&ipc.iceoryx2_prefix);
            }
            if eos {
                end_of_stream = true;
            } else {
                if rejected {
                    stats.on_rejected();
                }
                stats.on_latency_us(arrived_ns.saturating_sub(capture_ns) / 1000);
            }
            for event in &events {
                seen.observe(event, tracker.garment());
                handle_event(event, &parameters, &mut output, &mut stats)?;
                // After shared memory and the JSON line: a scene file never delays them.
                if let (Some(gltf), SessionEvent::Window { parameters, .. }) = (&mut gltf, event) {
                    gltf.send(parameters);
                }
            }
        }
        if wake.fired(stats_key) {
            let report = log_stats(&mut stats, &tracker);
            counters.doc().output = Some(output.counts());
            publish_counters(&mut counters, &report, &stats, &tracker, &seen);
            parameters.welcome_late_readers();
        }
        if end_of_stream && exit_on_end_of_stream {
            tracing::info!("end of stream: exiting");
            return Ok::<_, anyhow::Error>(Flow::Stop);
        }
        Ok(Flow::Continue)
    })?;
    output.finish();
    if let Some(gltf) = gltf {
        gltf.finish();
    }
    let report = log_stats(&mut stats, &tracker);
    counters.doc().exited = true;
    counters.doc().output = Some(output.counts());
    publish_counters(&mut counters, &report, &stats, &tracker, &seen);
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

fn log_stats(stats: &mut HopStats, tracker: &SessionTracker) -> Report {
    const NAMES: FieldNames = FieldNames {
        taken: "measurements_in",
        written: "windows_out",
        total_written: Some("total_windows"),
    };
    let report = stats.take_report();
    let fields = report.fields(&NAMES);
    let open_sessions = tracker.open_sessions();
    // p50_us / p99_us: capture of the frame → its measurement taken by the consumer.
    tracing::info!("consumer {fields} latency=capture_to_consumer open_sessions={open_sessions}");
    report
}

/// The session the consumer is in and its last window, for the counters.
#[derive(Debug, Default)]
struct SessionsSeen {
    current: Option<u64>,
    last_window: Option<LastWindow>,
}

impl SessionsSeen {
    fn observe(&mut self, event: &SessionEvent, garment: &Garment) {
        match event {
            SessionEvent::Started { session, .. } => self.current = Some(*session),
            SessionEvent::Ended { session, .. } => {
                if self.current == Some(*session) {
                    self.current = None;
                }
            }
            SessionEvent::Window { window, parameters } => {
                let measure = |m: Measure| parameters.body(m);
                let text = |bytes: &[u8]| {
                    let end = bytes.iter().position(|b| *b == 0).unwrap_or(bytes.len());
                    String::from_utf8_lossy(&bytes[..end]).into_owned()
                };
                let margin = parameters.garment_size_margin;
                self.last_window = Some(LastWindow {
                    session: parameters.session,
                    window: *window,
                    subject: parameters.subject,
                    emitted_unix_ms: unix_ms_now(),
                    first_timestamp_us: parameters.first_timestamp_us,
                    last_timestamp_us: parameters.last_timestamp_us,
                    height_mm: measure(Measure::Height),
                    shoulder_width_mm: measure(Measure::ShoulderWidth),
                    garment_id: text(&parameters.garment_id),
                    garment_size: text(&parameters.garment_size),
                    garment_size_margin: margin.is_finite().then_some(margin),
                    chest_girth_mm: measure(Measure::ChestGirth),
                    waist_girth_mm: measure(Measure::WaistGirth),
                    hip_girth_mm: measure(Measure::HipGirth),
                    size_words: size_words(garment, parameters),
                    from_turn: Measure::ALL
                        .iter()
                        .filter(|&&m| parameters.is_from_turn(m) && measure(m).is_some())
                        .map(|m| m.key().to_owned())
                        .collect(),
                });
            }
        }
    }
}

/// The counters' document from the interval's `report`, published.
fn publish_counters<S: NodeService>(
    counters: &mut Counters<S>,
    report: &Report,
    stats: &HopStats,
    tracker: &SessionTracker,
    seen: &SessionsSeen,
) {
    let total = stats.total();
    let t = tracker.stats();
    let doc = counters.doc();
    doc.frames_in = total.taken;
    doc.frames_out = total.written;
    doc.windows_emitted = t.windows_emitted;
    doc.drops = BTreeMap::from([("frame_id_gap".to_owned(), total.dropped)]);
    doc.rejects = t
        .rejected
        .iter()
        .enumerate()
        .filter(|(_, n)| **n > 0)
        .filter_map(|(i, n)| Some((Rejection::from_index(i)?.label().to_owned(), *n)))
        .collect();
    doc.session = seen.current;
    doc.last_window.clone_from(&seen.last_window);
    doc.latency = BTreeMap::from([(
        "capture_to_consumer".to_owned(),
        HopLatency::of(report, stats.run_latency()),
    )]);
    counters.publish();
}

fn handle_event<S: NodeService>(
    event: &SessionEvent,
    parameters_hop: &ParametersWriter<S>,
    output: &mut QueuedOutput,
    stats: &mut HopStats,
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
            // The simulator first: a failing output file must not keep it waiting.
            parameters_hop
                .publish(&parameters)
                .context("cannot publish the parameters")?;
            output.write_line(parameters.to_json_line());
            stats.on_written();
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

/// Logs a failure of the consumer once, under the consumer's own log target.
pub fn report(error: &anyhow::Error) {
    tracing::error!("{error:#}");
}
