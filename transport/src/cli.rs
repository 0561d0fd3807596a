//! What every fitroom process shares on its command line, its logging and its exit code.

use std::io::IsTerminal as _;
use std::path::PathBuf;
use std::process::ExitCode;

use fitroom_shared_types::config_file::read_section;
use fitroom_shared_types::services::IpcConfig;

/// Where a pipeline's services live: overrides of `[ipc]` (every command that starts or
/// joins a pipeline takes them).
#[derive(Clone, Debug, Default, clap::Args)]
pub struct IpcArgs {
    /// Overrides `ipc.service-root`.
    #[arg(long)]
    pub service_root: Option<String>,
    /// Overrides `ipc.iceoryx2-prefix`.
    #[arg(long)]
    pub iceoryx2_prefix: Option<String>,
}

impl IpcArgs {
    /// `ipc` with these overrides applied, validated.
    pub fn apply(&self, mut ipc: IpcConfig) -> anyhow::Result<IpcConfig> {
        if let Some(root) = &self.service_root {
            ipc.service_root.clone_from(root);
        }
        if let Some(prefix) = &self.iceoryx2_prefix {
            ipc.iceoryx2_prefix.clone_from(prefix);
        }
        crate::validate_ipc(&ipc)?;
        Ok(ipc)
    }
}

/// The arguments every process takes (flattened into each process's own).
#[derive(Clone, Debug, clap::Args)]
pub struct CommonArgs {
    /// Configuration file (TOML, see config/fitroom.example.toml); every key has a default.
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[command(flatten)]
    pub ipc: IpcArgs,
    /// Lossless mode (replay): overrides `ipc.lossless`.
    #[arg(long)]
    pub lossless: bool,
    /// The log level when `RUST_LOG` is not set: error, warn, info (the default), debug
    /// or trace.
    #[arg(long, default_value = "info", value_parser = ["error", "warn", "info", "debug", "trace"])]
    pub log_level: String,
    /// Writes this process's counters (frames, drops by cause, rejects by reason,
    /// windows, latency percentiles) as one JSON document to PATH, atomically, once a
    /// second and at exit (docs/contracts.md, Status services).
    #[arg(long, value_name = "PATH")]
    pub stats_json: Option<PathBuf>,
}

impl Default for CommonArgs {
    fn default() -> Self {
        Self {
            config: None,
            ipc: IpcArgs::default(),
            lossless: false,
            log_level: "info".to_owned(),
            stats_json: None,
        }
    }
}

impl CommonArgs {
    /// The configuration file's `[ipc]` with the command line applied, validated.
    pub fn ipc(&self) -> anyhow::Result<IpcConfig> {
        let mut ipc: IpcConfig = read_section(self.config.as_deref(), "ipc")?;
        ipc.lossless |= self.lossless;
        let ipc = self.ipc.apply(ipc)?;
        Ok(ipc)
    }

    /// The configuration file's section `name` (defaults where it is absent).
    pub fn section<T: serde::de::DeserializeOwned + Default>(
        &self,
        name: &'static str,
    ) -> anyhow::Result<T> {
        Ok(read_section(self.config.as_deref(), name)?)
    }
}

/// Makes SIGTERM and SIGINT requests to stop from this moment on: iceoryx2's signal
/// handling, which every node's event loop reads. Until it is installed they end the
/// process at once — also in the middle of creating a service, which leaves the service
/// half-created for every later start. Each pipeline process calls this first thing.
pub fn defer_termination() {
    use iceoryx2_bb_posix::signal::SignalHandler;
    // Reading the last signal installs the handler; a request that arrived in between is
    // raised again so that the event loop still sees it.
    if SignalHandler::termination_requested() {
        // SAFETY: raise(3) only sends a signal to this process, whose handler is installed.
        unsafe {
            libc::raise(libc::SIGTERM);
        }
    }
}

/// Logs with `tracing` to stderr, filtered by `RUST_LOG`, or at `default_level` (`info`,
/// `warn`, ...) when `RUST_LOG` is unset or invalid; colour only when stderr is a
/// terminal; iceoryx2's own log limited to warnings.
pub fn init_logging(default_level: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default_level));
    // A second initialisation (tests, the launcher) keeps the first subscriber.
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .try_init();
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Warn);
}

/// Turns the result into the process exit code; a failure is logged once, by `report`
/// (each process's own, so the log line carries that process's target).
pub fn exit_code(result: anyhow::Result<()>, report: fn(&anyhow::Error)) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            report(&e);
            ExitCode::FAILURE
        }
    }
}

/// The `main` of a process binary: parses `A` from the command line (as the program
/// `name`), sets up logging, runs `run` and turns its result into the exit code.
pub fn process_main<A: clap::Args + clap::FromArgMatches + LogLevel>(
    name: &'static str,
    run: impl FnOnce(&A) -> anyhow::Result<()>,
    report: fn(&anyhow::Error),
) -> ExitCode {
    defer_termination();
    let role = name.trim_start_matches("fitroom-");
    let command = A::augment_args(clap::Command::new(name)).about(format!(
        "fitroom's {role} process (the same as `fitroom {role}`)"
    ));
    let args = match A::from_arg_matches(&command.get_matches()) {
        Ok(args) => args,
        Err(e) => e.exit(),
    };
    init_logging(A::log_level(&args));
    exit_code(run(&args), report)
}

/// The arguments of a process that carry its default log level (`--log-level`).
pub trait LogLevel {
    /// The level to log at when `RUST_LOG` is unset.
    fn log_level(&self) -> &str;
}

impl LogLevel for CommonArgs {
    fn log_level(&self) -> &str {
        &self.log_level
    }
}
