//! The `fitroom` command line: the launcher of the three-process pipeline.
//!
//! - no arguments: the demo (three synthetic shoppers, their parameters beside the truth);
//! - `run`: the kiosk, supervised until SIGTERM/SIGINT;
//! - `replay DIR`: a contract-2 recording through the three processes, contract 3 out;
//! - `record ...`: a contract-2 recording of the synthetic sensor;
//! - `experiment ...`: the accuracy experiments against ground truth;
//! - `loadtest ...`: the whole pipeline under synthetic load;
//! - `status`: a running kiosk's counters, read over its shared memory;
//! - `bridge`: contract 3 on Eclipse Zenoh, for other machines (feature `bridge`);
//! - `producer` / `processor` / `consumer`: one process, as the launcher starts it (or by
//!   hand in a terminal).

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::{Parser, Subcommand};
use fitroom_transport::cli::IpcArgs;

use crate::config::FitroomConfig;
use crate::demo;
use crate::ipc::{SHUTDOWN_GRACE, effective_ipc};
use crate::supervisor::{ChildSpec, Event, Role, Supervisor, check_success, child_args};

#[derive(Parser, Debug)]
#[command(
    name = "fitroom",
    version,
    about = "Depth-sensor virtual fitting room preprocessing: sensor → processor → consumer over iceoryx2"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// The demo: its processes' logs too (it logs only warnings and errors by default;
    /// `RUST_LOG=info` does the same for any command).
    #[arg(short, long, global = true)]
    verbose: bool,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// The demo (the default): three synthetic shoppers step in and out one after another;
    /// prints each one's parameters beside the ground truth.
    Demo(demo::DemoArgs),
    /// The kiosk: runs the three processes until SIGTERM/SIGINT, restarting any that dies.
    Run(crate::kiosk::RunArgs),
    /// Plays a contract-2 recording through the three processes (lossless) and writes the
    /// contract-3 lines.
    Replay {
        /// The recording directory.
        dir: PathBuf,
        /// Writes the contract-3 JSON lines to this file (default: stdout).
        #[arg(long)]
        output: Option<PathBuf>,
        /// Configuration file (its `[source]` is ignored).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Gives up (non-zero exit) after this many seconds.
        #[arg(long, default_value_t = 600)]
        timeout_s: u64,
        #[command(flatten)]
        ipc: IpcArgs,
    },
    /// Records a contract-2 recording.
    Record(crate::record::RecordArgs),
    /// Runs ANSUR II people through the synthetic sensor and the processing library under
    /// one-factor-at-a-time conditions and writes an accuracy report (CSV, Markdown, PNG).
    Experiment(fitroom_experiment::ExperimentArgs),
    /// Drives the three real processes with the synthetic sensor's fast mode for a set
    /// duration and rate, and reports throughput, per-hop latency, CPU, RSS and shared memory.
    Loadtest(fitroom_loadtest::LoadtestArgs),
    /// A running kiosk at a glance, read over its shared memory: each process up or not,
    /// its pid and restarts, frames in/out per second, drops and rejects, the session and
    /// the last window (`--json` for scripts, `--watch`, `--prometheus ADDR`). Exits 1
    /// when no kiosk runs under the service root.
    Status(crate::status::StatusArgs),
    /// Prints the configuration as TOML: the defaults, or FILE's values once validated.
    Config {
        /// Configuration file to validate and print.
        file: Option<PathBuf>,
    },
    /// Publishes each contract-3 window of a kiosk on Eclipse Zenoh, on the key
    /// `fitroom/<kiosk-id>/simulation-parameters`, for a simulator or analytics on
    /// another machine; runs beside the kiosk until SIGTERM/SIGINT. Needs the cargo
    /// feature `bridge` (`cargo install --path . --features bridge`).
    Bridge(crate::bridge::BridgeArgs),
    /// One process of the pipeline by hand: the producer (the sensor, the synthetic
    /// sensor or a recording → frames).
    Producer(crate::nodes::producer::ProducerArgs),
    /// One process of the pipeline by hand: the processor (frames → per-frame
    /// measurements: Alg. 1, Alg. 2, Table 1).
    Processor(crate::nodes::processor::ProcessorArgs),
    /// One process of the pipeline by hand: the consumer (measurements → one-second
    /// windows → contract-3 parameters for the simulator).
    Consumer(crate::nodes::consumer::ConsumerArgs),
}

/// Parses the command line and runs the chosen command.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    if matches!(
        cli.command,
        Some(
            Command::Producer(_)
                | Command::Processor(_)
                | Command::Consumer(_)
                | Command::Bridge(_)
        )
    ) {
        fitroom_transport::cli::defer_termination();
    }
    // The demo is for a person reading its table: warnings and errors only, unless asked.
    let level = match &cli.command {
        None | Some(Command::Demo(_)) => {
            if cli.verbose {
                "info"
            } else {
                "warn"
            }
        }
        Some(Command::Producer(a)) => a.common.log_level.as_str(),
        Some(Command::Processor(a)) => a.common.log_level.as_str(),
        Some(Command::Consumer(a)) => a.common.log_level.as_str(),
        // Its output is the view; the transport's own notices only when they matter.
        Some(Command::Status(_)) if !cli.verbose => "warn",
        _ if cli.verbose => "debug",
        _ => "info",
    };
    fitroom_transport::cli::init_logging(level);
    // Each process logs its own failure under its own target.
    let report: fn(&anyhow::Error) = match &cli.command {
        Some(Command::Producer(_)) => crate::nodes::producer::report,
        Some(Command::Processor(_)) => crate::nodes::processor::report,
        Some(Command::Consumer(_)) => crate::nodes::consumer::report,
        _ => report_launcher,
    };
    let result = match cli.command {
        None => demo::run(&demo::DemoArgs::default(), cli.verbose),
        Some(Command::Demo(args)) => demo::run(&args, cli.verbose),
        Some(Command::Run(args)) => crate::kiosk::run(&args),
        Some(Command::Replay {
            dir,
            output,
            config,
            timeout_s,
            ipc,
        }) => replay(
            &dir,
            output.as_deref(),
            config.as_deref(),
            Duration::from_secs(timeout_s),
            &ipc,
        ),
        Some(Command::Record(args)) => crate::record::run(&args),
        Some(Command::Experiment(args)) => fitroom_experiment::run(&args),
        Some(Command::Loadtest(args)) => std::env::current_exe()
            .context("cannot find the fitroom executable to start the processes")
            .and_then(|exe| fitroom_loadtest::run(&args, &exe)),
        // Prints its own one-line message and exit code (1: no kiosk).
        Some(Command::Status(args)) => return crate::status::main(&args),
        Some(Command::Config { file }) => FitroomConfig::load(file.as_deref()).and_then(|c| {
            let text = toml::to_string_pretty(&c).context("cannot print the configuration")?;
            print!("{text}");
            Ok(())
        }),
        Some(Command::Bridge(args)) => crate::bridge::main(&args),
        Some(Command::Producer(args)) => crate::nodes::producer::main(&args),
        Some(Command::Processor(args)) => crate::nodes::processor::main(&args),
        Some(Command::Consumer(args)) => crate::nodes::consumer::main(&args),
    };
    fitroom_transport::cli::exit_code(result, report)
}

/// Logs a failure of the launcher's own commands, under the launcher's target.
fn report_launcher(error: &anyhow::Error) {
    tracing::error!("{error:#}");
}

fn replay(
    dir: &Path,
    output: Option<&Path>,
    config_path: Option<&Path>,
    timeout: Duration,
    overrides: &IpcArgs,
) -> anyhow::Result<()> {
    use std::io::{BufRead as _, Write as _};

    use fitroom_producer::recording::{RecordingReader, RecordingSurvey};

    /// A file of the launcher's that the consumer writes the lines to when they cannot
    /// be counted where they go (stdout, a FIFO); removed when dropped.
    struct Relay(PathBuf);
    impl Drop for Relay {
        fn drop(&mut self) {
            let _ = std::fs::remove_file(&self.0);
        }
    }

    /// Non-empty lines of the regular file `path`.
    fn count_lines(path: &Path) -> anyhow::Result<u64> {
        let file = std::fs::File::open(path)
            .with_context(|| format!("cannot read the output {}", path.display()))?;
        let mut reader = std::io::BufReader::new(file);
        let (mut lines, mut buf) = (0, Vec::new());
        loop {
            buf.clear();
            let n = reader
                .read_until(b'\n', &mut buf)
                .with_context(|| format!("cannot read the output {}", path.display()))?;
            if n == 0 {
                return Ok(lines);
            }
            if buf.iter().any(|b| !b.is_ascii_whitespace()) {
                lines += 1;
            }
        }
    }

    /// Why a replay of this recording produced nothing, from what the launcher knows.
    fn no_parameters(dir: &Path, config: &FitroomConfig) -> anyhow::Error {
        let survey = RecordingReader::open(dir).and_then(|mut r| r.survey());
        let s: RecordingSurvey = match survey {
            Ok(s) => s,
            Err(e) => {
                return anyhow::anyhow!(
                    "replay produced no parameters, and {} no longer opens: {e}",
                    dir.display()
                );
            }
        };
        let window = config.consumer.window.frames;
        let max_gap_ms = config.consumer.session.max_gap_ms;
        let mut causes = Vec::new();
        if s.frames >= 2 && s.repeated_timestamps == s.frames - 1 {
            causes.push(format!(
                "all {} frames have the same timestamp_us ({}): every frame after the first \
                 is rejected as out of order",
                s.frames, s.first_timestamp_us
            ));
        } else if s.repeated_timestamps > 0 {
            causes.push(format!(
                "{} frames repeat the previous frame's timestamp_us (rejected as out of order)",
                s.repeated_timestamps
            ));
        }
        if s.frames_with_subject == 0 {
            causes.push("no frame tracks a subject (`subject` is 0 in every frame)".to_owned());
        } else if s.frames_with_subject_pixels == 0 {
            causes.push(
                "no frame has a pixel of its subject in its label image (labels/*.png)".to_owned(),
            );
        } else if s.frames_with_subject_pixels < window as usize {
            causes.push(format!(
                "a window needs {window} used frames (consumer.window.frames), and only {} \
                 frames have their subject's pixels",
                s.frames_with_subject_pixels
            ));
        }
        if s.largest_step_us > max_gap_ms.saturating_mul(1000) {
            causes.push(format!(
                "timestamps jump by up to {} ms, more than session.max-gap-ms = {max_gap_ms} \
                 (each jump ends the sessions)",
                s.largest_step_us / 1000
            ));
        }
        if causes.is_empty() {
            causes.push(
                "the frames look usable: the processor's and consumer's logs give the reasons \
                 frames were rejected"
                    .to_owned(),
            );
        }
        anyhow::anyhow!(
            "replay produced no parameters: {} frames in the recording {} (timestamps {}–{} µs), \
             {} tracking a subject, {} with their subject's pixels; {}",
            s.frames,
            dir.display(),
            s.first_timestamp_us,
            s.last_timestamp_us,
            s.frames_with_subject,
            s.frames_with_subject_pixels,
            causes.join("; ")
        )
    }

    // Pre-flight: the configuration as the three processes will use it, with `[source]`
    // replaced by the recording as the producer's `--recording DIR --rate max --lossless`
    // replaces it. The recording is validated completely here, before any process runs.
    let mut config = FitroomConfig::read(config_path)?;
    config.source.kind = fitroom_world::SourceKind::Recording;
    config.source.recording = Some(dir.to_owned());
    config.source.rate = fitroom_world::Rate::Max;
    config.ipc.lossless = true;
    let origin = config_path.map_or_else(
        || "the default configuration".to_owned(),
        |p| p.display().to_string(),
    );
    let facts = config.source.validate().map_err(|e| match &e {
        // Names the recording and the file and line at fault.
        fitroom_world::OpenSourceError::Recording { .. } => anyhow::Error::new(e),
        fitroom_world::OpenSourceError::Invalid { key, .. } if key == "source.recording" => {
            anyhow::Error::new(e).context(format!("cannot replay {}", dir.display()))
        }
        _ => anyhow::Error::new(e).context(format!("{origin}: invalid: in [source]")),
    })?;
    config
        .validate_pipeline()
        .and_then(|()| config.validate_for_source(&facts))
        .with_context(|| format!("{origin}: invalid for replaying {}", dir.display()))?;
    let mut ipc = effective_ipc(&config, overrides)?;
    if overrides.service_root.is_none() {
        // A replay never meets a kiosk running on the same machine.
        ipc.service_root = format!("{}-replay-{}", ipc.service_root, std::process::id());
    }
    ipc.lossless = true;
    fitroom_transport::validate_ipc(&ipc)?;
    // The consumer writes to `--output` when it is (or becomes) a regular file, whose lines
    // are counted afterwards; otherwise (stdout, a FIFO, a device) to a file of the
    // launcher's, copied there once the consumer is done.
    if let Some(path) = output
        && path.is_dir()
    {
        anyhow::bail!("--output {} is a directory", path.display());
    }
    let regular_output = output.filter(|p| std::fs::metadata(p).map_or(true, |m| m.is_file()));
    let (written, relay) = match regular_output {
        Some(path) => {
            std::fs::File::create(path)
                .with_context(|| format!("cannot create --output {}", path.display()))?;
            (path.to_owned(), None)
        }
        None => {
            let nanos = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.subsec_nanos());
            let path = std::env::temp_dir().join(format!(
                "fitroom-replay-{}-{nanos}.jsonl",
                std::process::id()
            ));
            std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
                .with_context(|| format!("cannot create {}", path.display()))?;
            (path.clone(), Some(Relay(path)))
        }
    };
    let mut supervisor = Supervisor::new(child_args(config_path, &ipc), ipc.clone())?;
    let consumer_args: Vec<OsString> = vec![
        "--lossless".into(),
        "--exit-on-end-of-stream".into(),
        "--output".into(),
        written.clone().into(),
    ];
    let processor_args: Vec<OsString> = vec!["--lossless".into(), "--exit-on-end-of-stream".into()];
    let producer_args: Vec<OsString> = vec![
        "--lossless".into(),
        "--rate".into(),
        "max".into(),
        "--recording".into(),
        dir.into(),
    ];
    for (role, args) in [
        (Role::Consumer, consumer_args),
        (Role::Processor, processor_args),
        (Role::Producer, producer_args),
    ] {
        supervisor.spawn(ChildSpec {
            role,
            args,
            capture_stdout: false,
        })?;
    }
    let deadline = Instant::now() + timeout;
    let outcome = loop {
        match supervisor.next_event(Some(deadline)) {
            Event::Terminate => break Err(anyhow::anyhow!("interrupted")),
            Event::Timeout => {
                break Err(anyhow::anyhow!("the replay did not finish in {timeout:?}"));
            }
            Event::Exited { role, status } => {
                if let Err(e) = check_success(role, status) {
                    break Err(e);
                }
                if role == Role::Consumer {
                    break Ok(());
                }
            }
            Event::Line { .. } => {}
        }
    };
    // The producer and processor exit on their own after the end of stream; anything
    // still running is stopped.
    let statuses = supervisor.shutdown(SHUTDOWN_GRACE);
    if let Some(relay) = &relay {
        // Whatever the consumer wrote reaches its destination, also after a failure.
        let copied = (|| -> anyhow::Result<()> {
            let mut from = std::fs::File::open(&relay.0)
                .with_context(|| format!("cannot read {}", relay.0.display()))?;
            match output {
                Some(path) => {
                    let mut to = std::fs::OpenOptions::new()
                        .write(true)
                        .open(path)
                        .with_context(|| format!("cannot open --output {}", path.display()))?;
                    std::io::copy(&mut from, &mut to)
                        .with_context(|| format!("cannot write --output {}", path.display()))?;
                }
                None => {
                    let mut stdout = std::io::stdout().lock();
                    std::io::copy(&mut from, &mut stdout).context("cannot write stdout")?;
                    stdout.flush().context("cannot write stdout")?;
                }
            }
            Ok(())
        })();
        outcome?;
        copied?;
    } else {
        outcome?;
    }
    for (role, status) in statuses {
        if role != Role::Consumer && !status.success() && status.code().is_some() {
            check_success(role, status)?;
        }
    }
    let lines = count_lines(&written)?;
    if lines == 0 {
        return Err(no_parameters(dir, &config));
    }
    tracing::info!(lines, "replay done");
    // With ground truth, the comparison the demo prints: on stdout when the lines went to
    // a file, on stderr when stdout carries them.
    let truth = RecordingReader::open(dir)
        .and_then(|r| r.truth())
        .with_context(|| format!("cannot read the truth.json of {}", dir.display()))?;
    if let Some(truth) = truth {
        let text = std::fs::read_to_string(&written)
            .with_context(|| format!("cannot read the output {}", written.display()))?;
        let mut report = Vec::new();
        write_truth_comparison(&mut report, &text, &truth)?;
        if output.is_some() {
            std::io::stdout()
                .write_all(&report)
                .context("cannot write stdout")?;
        } else {
            std::io::stderr()
                .write_all(&report)
                .context("cannot write stderr")?;
        }
    }
    Ok(())
}

/// The last window of each subject in the contract-3 lines `text`, beside `truth` (a
/// recording has one subject, so one truth).
fn write_truth_comparison(
    out: &mut impl std::io::Write,
    text: &str,
    truth: &fitroom_producer::truth::Truth,
) -> anyhow::Result<()> {
    use fitroom_shared_types::parameters::SimulationParametersJson;
    let mut last: std::collections::BTreeMap<u32, (usize, SimulationParametersJson)> =
        std::collections::BTreeMap::new();
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        let p: SimulationParametersJson = serde_json::from_str(line)
            .context("the consumer wrote a line that is not contract 3")?;
        let entry = last.entry(p.subject).or_insert((0, p.clone()));
        entry.0 += 1;
        entry.1 = p;
    }
    for (subject, (windows, p)) in &last {
        writeln!(
            out,
            "subject {subject}: {windows} windows; the last beside the recording's truth.json:"
        )?;
        crate::demo::write_comparison(out, truth, p)?;
    }
    Ok(())
}
