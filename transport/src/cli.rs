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

/// On or off (`--scheduling`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Switch {
    On,
    Off,
}

/// `[scheduling]` (see [`crate::sched`]) and its command-line overrides. A pipeline
/// process applies it only with `--scheduling on`, which `fitroom run` passes by
/// default; `fitroom run --scheduling off` (or `scheduling.policy = "off"` and the other
/// options off) runs without.
#[derive(Clone, Debug, Default, clap::Args)]
pub struct SchedArgs {
    /// Applies `[scheduling]` to this process (processes: off unless given; `fitroom
    /// run`: on unless `off`).
    #[arg(long, value_enum)]
    pub scheduling: Option<Switch>,
    /// Overrides `scheduling.policy`.
    #[arg(long, value_enum)]
    pub sched_policy: Option<crate::sched::Policy>,
    /// Overrides `scheduling.priority` (fifo/rr: 1..=49).
    #[arg(long)]
    pub sched_priority: Option<u32>,
    /// Overrides `scheduling.nice` (-20..=19).
    #[arg(long, allow_hyphen_values = true)]
    pub sched_nice: Option<i32>,
    /// Overrides `scheduling.cpus`: a comma-separated CPU list ("" for all).
    #[arg(long)]
    pub sched_cpus: Option<String>,
    /// Overrides `scheduling.mlockall`.
    #[arg(long)]
    pub sched_mlockall: Option<bool>,
    /// Overrides `scheduling.prefault`.
    #[arg(long)]
    pub sched_prefault: Option<bool>,
    /// Overrides `scheduling.spin-before-frame-us` (0..=2000; 0: off): the processor
    /// sleeps until this long before its next frame is due, then polls for it until this
    /// long after, instead of being woken by the frame's event.
    #[arg(long, value_name = "US")]
    pub sched_spin_before_frame_us: Option<u32>,
}

impl SchedArgs {
    /// `config` with these overrides, validated; `None` when scheduling is off
    /// (`--scheduling` absent counts as `default_on`).
    pub fn resolve(
        &self,
        mut config: crate::sched::SchedulingConfig,
        default_on: bool,
    ) -> anyhow::Result<Option<crate::sched::SchedulingConfig>> {
        if let Some(policy) = self.sched_policy {
            config.policy = policy;
        }
        if let Some(priority) = self.sched_priority {
            config.priority = priority;
        }
        if let Some(nice) = self.sched_nice {
            config.nice = nice;
        }
        if let Some(list) = &self.sched_cpus {
            config.cpus = list
                .split(',')
                .map(str::trim)
                .filter(|c| !c.is_empty())
                .map(|c| {
                    c.parse::<usize>()
                        .map_err(|_| anyhow::anyhow!("--sched-cpus: {c:?} is not a CPU number"))
                })
                .collect::<anyhow::Result<_>>()?;
        }
        if let Some(on) = self.sched_mlockall {
            config.mlockall = on;
        }
        if let Some(on) = self.sched_prefault {
            config.prefault = on;
        }
        if let Some(us) = self.sched_spin_before_frame_us {
            config.spin_before_frame_us = us;
        }
        config.validate()?;
        let on = self.scheduling.map_or(default_on, |s| s == Switch::On);
        Ok(on.then_some(config))
    }

    /// These arguments again, for a child process (with `--scheduling` as `on`).
    #[must_use]
    pub fn to_args(&self, on: bool) -> Vec<std::ffi::OsString> {
        let mut args: Vec<std::ffi::OsString> =
            vec!["--scheduling".into(), if on { "on" } else { "off" }.into()];
        let mut push = |flag: &str, value: Option<String>| {
            if let Some(value) = value {
                args.push(flag.into());
                args.push(value.into());
            }
        };
        push(
            "--sched-policy",
            self.sched_policy.map(|p| {
                clap::ValueEnum::to_possible_value(&p)
                    .map(|v| v.get_name().to_owned())
                    .unwrap_or_default()
            }),
        );
        push(
            "--sched-priority",
            self.sched_priority.map(|p| p.to_string()),
        );
        push("--sched-nice", self.sched_nice.map(|n| n.to_string()));
        push("--sched-cpus", self.sched_cpus.clone());
        push(
            "--sched-mlockall",
            self.sched_mlockall.map(|b| b.to_string()),
        );
        push(
            "--sched-prefault",
            self.sched_prefault.map(|b| b.to_string()),
        );
        push(
            "--sched-spin-before-frame-us",
            self.sched_spin_before_frame_us.map(|us| us.to_string()),
        );
        args
    }
}

/// What a process's run function takes besides its transport (see
/// [`CommonArgs::run_options`]); the default is what the in-process tests use: no
/// counters file, no scheduling.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// `--stats-json`.
    pub stats_json: Option<PathBuf>,
    /// `[scheduling]` when `--scheduling on`.
    pub scheduling: Option<crate::sched::SchedulingConfig>,
}

impl RunOptions {
    /// `[scheduling] spin-before-frame-us` when scheduling is on (0 otherwise).
    #[must_use]
    pub fn spin_before_frame_us(&self) -> u32 {
        self.scheduling
            .as_ref()
            .map_or(0, |s| s.spin_before_frame_us)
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
    #[command(flatten)]
    pub sched: SchedArgs,
}

impl Default for CommonArgs {
    fn default() -> Self {
        Self {
            config: None,
            ipc: IpcArgs::default(),
            lossless: false,
            log_level: "info".to_owned(),
            stats_json: None,
            sched: SchedArgs::default(),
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

    /// `[scheduling]` with the command line applied, validated; `None` unless
    /// `--scheduling on`.
    pub fn scheduling(&self) -> anyhow::Result<Option<crate::sched::SchedulingConfig>> {
        let config = self.section("scheduling")?;
        self.sched.resolve(config, false)
    }

    /// What the process's run function takes besides its transport: `--stats-json` and
    /// [`scheduling`](Self::scheduling), validated now (before anything is opened), to
    /// be applied once every port is open ([`crate::sched::open_then_apply`]).
    pub fn run_options(&self) -> anyhow::Result<RunOptions> {
        Ok(RunOptions {
            stats_json: self.stats_json.clone(),
            scheduling: self.scheduling()?,
        })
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

/// The signals a kiosk process ignores: those whose default action ends a process and
/// that nothing but a stray `kill` (or a terminal hang-up, a timer nobody set) sends it.
/// Only SIGTERM and SIGINT are requests to stop (README, Kiosk). SIGPIPE is Rust's
/// already; SIGXFSZ ignored makes a write beyond the file-size limit fail (EFBIG), which
/// the output handles like a full disk.
pub const STRAY_SIGNALS: [libc::c_int; 12] = [
    libc::SIGHUP,
    libc::SIGUSR1,
    libc::SIGUSR2,
    libc::SIGALRM,
    libc::SIGVTALRM,
    libc::SIGPROF,
    libc::SIGIO,
    libc::SIGPWR,
    libc::SIGSTKFLT,
    libc::SIGXCPU,
    libc::SIGXFSZ,
    libc::SIGPIPE,
];

/// Ignores [`STRAY_SIGNALS`] from now on (and in the processes this one starts, which
/// inherit it). The kiosk's launcher and each pipeline process call it first thing.
pub fn ignore_stray_signals() {
    for signal in STRAY_SIGNALS {
        // SAFETY: signal(2) with SIG_IGN installs no handler code; the numbers are valid.
        unsafe {
            libc::signal(signal, libc::SIG_IGN);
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
    ignore_stray_signals();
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
