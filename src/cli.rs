//! The `fitroom` command line: the launcher of the three-process pipeline.
//!
//! - no arguments: the demo (three synthetic shoppers, their parameters beside the truth);
//! - `run`: the kiosk, supervised until SIGTERM/SIGINT;
//! - `replay DIR`: a contract-2 recording through the three processes, contract 3 out;
//! - `record ...`: a contract-2 recording of the synthetic sensor;
//! - `experiment ...`: the accuracy experiments against ground truth;
//! - `loadtest ...`: the whole pipeline under synthetic load;
//! - `producer` / `processor` / `consumer`: one process, as the launcher starts it (or by
//!   hand in a terminal).

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use clap::{Parser, Subcommand};
use fitroom_shared_types::services::IpcConfig;
use fitroom_transport::cli::IpcArgs;

use crate::config::FitroomConfig;
use crate::demo;
use crate::supervisor::{ChildSpec, Event, Role, Supervisor, check_success, child_args, describe};

#[derive(Parser, Debug)]
#[command(
    name = "fitroom",
    version,
    about = "Depth-sensor virtual fitting room preprocessing: sensor → processor → consumer over iceoryx2"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// The demo (the default): three synthetic shoppers step in and out one after another;
    /// prints each one's parameters beside the ground truth.
    Demo(demo::DemoArgs),
    /// The kiosk: runs the three processes until SIGTERM/SIGINT, restarting any that dies.
    Run {
        /// Configuration file (see config/fitroom.example.toml).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Appends the contract-3 JSON lines to this file (default: stdout).
        #[arg(long)]
        output: Option<PathBuf>,
        #[command(flatten)]
        ipc: IpcArgs,
    },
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
    /// Prints the configuration as TOML: the defaults, or FILE's values once validated.
    Config {
        /// Configuration file to validate and print.
        file: Option<PathBuf>,
    },
    /// The producer process.
    #[command(hide = true)]
    Producer(crate::nodes::producer::ProducerArgs),
    /// The processor process.
    #[command(hide = true)]
    Processor(crate::nodes::processor::ProcessorArgs),
    /// The consumer process.
    #[command(hide = true)]
    Consumer(crate::nodes::consumer::ConsumerArgs),
}

/// Parses the command line and runs the chosen command.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    fitroom_transport::cli::init_logging();
    let result = match cli.command {
        None => demo::run(&demo::DemoArgs::default()),
        Some(Command::Demo(args)) => demo::run(&args),
        Some(Command::Run {
            config,
            output,
            ipc,
        }) => run_kiosk(config.as_deref(), output.as_deref(), &ipc),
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
        Some(Command::Config { file }) => FitroomConfig::load(file.as_deref()).and_then(|c| {
            let text = toml::to_string_pretty(&c).context("cannot print the configuration")?;
            print!("{text}");
            Ok(())
        }),
        Some(Command::Producer(args)) => crate::nodes::producer::main(&args),
        Some(Command::Processor(args)) => crate::nodes::processor::main(&args),
        Some(Command::Consumer(args)) => crate::nodes::consumer::main(&args),
    };
    fitroom_transport::cli::exit_code(result)
}

/// The effective `[ipc]` of a configuration with the command line applied.
fn effective_ipc(config: &FitroomConfig, overrides: &IpcArgs) -> anyhow::Result<IpcConfig> {
    overrides.apply(config.ipc.clone())
}

/// How long the children get to stop after SIGTERM before SIGKILL.
const SHUTDOWN_GRACE: Duration = Duration::from_millis(900);

fn run_kiosk(
    config_path: Option<&Path>,
    output: Option<&Path>,
    overrides: &IpcArgs,
) -> anyhow::Result<()> {
    let config = FitroomConfig::load(config_path)?;
    let ipc = effective_ipc(&config, overrides)?;
    if ipc.lossless {
        bail!("ipc.lossless = true is for replay; the kiosk runs live");
    }
    let mut supervisor = Supervisor::new(child_args(config_path, &ipc), ipc.clone())?;
    let mut consumer_args: Vec<OsString> = Vec::new();
    if let Some(path) = output {
        consumer_args.push("--output".into());
        consumer_args.push(path.into());
    }
    for (role, args) in [
        (Role::Consumer, consumer_args),
        (Role::Processor, Vec::new()),
        (Role::Producer, Vec::new()),
    ] {
        supervisor.spawn(ChildSpec {
            role,
            args,
            capture_stdout: false,
        })?;
    }
    tracing::info!(service_root = ipc.service_root, "kiosk running");
    loop {
        match supervisor.next_event(None) {
            Event::Terminate => break,
            Event::Exited { role, status } => {
                tracing::warn!(%role, status = describe(status), "a process died");
                supervisor.schedule_restart(role);
            }
            Event::Line { .. } | Event::Timeout => {}
        }
    }
    tracing::info!("shutting down");
    supervisor.shutdown(SHUTDOWN_GRACE);
    Ok(())
}

fn replay(
    dir: &Path,
    output: Option<&Path>,
    config_path: Option<&Path>,
    timeout: Duration,
    overrides: &IpcArgs,
) -> anyhow::Result<()> {
    // A malformed recording fails here, with the reader's error, before any process runs.
    let reader = fitroom_producer::recording::RecordingReader::open(dir)
        .with_context(|| format!("cannot replay {}", dir.display()))?;
    drop(reader);
    let config = FitroomConfig::load(config_path)?;
    let mut ipc = effective_ipc(&config, overrides)?;
    if overrides.service_root.is_none() {
        // A replay never meets a kiosk running on the same machine.
        ipc.service_root = format!("{}-replay-{}", ipc.service_root, std::process::id());
    }
    ipc.lossless = true;
    fitroom_transport::validate_ipc(&ipc)?;
    if let Some(path) = output {
        std::fs::File::create(path)
            .with_context(|| format!("cannot create --output {}", path.display()))?;
    }
    let mut supervisor = Supervisor::new(child_args(config_path, &ipc), ipc.clone())?;
    let mut consumer_args: Vec<OsString> =
        vec!["--lossless".into(), "--exit-on-end-of-stream".into()];
    if let Some(path) = output {
        consumer_args.push("--output".into());
        consumer_args.push(path.into());
    }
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
    outcome?;
    for (role, status) in statuses {
        if role != Role::Consumer && !status.success() && status.code().is_some() {
            check_success(role, status)?;
        }
    }
    Ok(())
}
