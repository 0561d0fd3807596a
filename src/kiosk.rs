//! `fitroom run`: the kiosk. Starts the three processes (the processor and consumer only
//! with `source.kind = "external"`, where a capture program publishes the frames), waits (bounded) until each has
//! opened its hops, then supervises them until SIGTERM/SIGINT: a child that dies is
//! restarted with back-off, a child that keeps dying is reported as a restart storm (and
//! with `--max-restarts` the launcher gives up, so systemd can take over).

use std::ffi::OsString;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::bail;
use fitroom_shared_types::services::IpcConfig;
use fitroom_transport::cli::{IpcArgs, SchedArgs};
use fitroom_transport::{FRAMES, Ipc, MEASUREMENTS, SIMULATION_PARAMETERS, Transport};

use crate::cli::{SHUTDOWN_GRACE, effective_ipc};
use crate::config::FitroomConfig;
use crate::supervisor::{ChildSpec, Event, Role, Supervisor, child_args, describe};
use fitroom_world::SourceKind;

/// Options of `fitroom run`.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct RunArgs {
    /// Configuration file (see config/fitroom.example.toml).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Appends the contract-3 JSON lines to this file (default: stdout).
    #[arg(long)]
    pub output: Option<PathBuf>,
    /// Gives up (exit 1) when one process was restarted more than this many times within
    /// 60 s, so a service manager (systemd's Restart=) takes over. Without it the kiosk
    /// keeps restarting and reports the restart storm loudly.
    #[arg(long)]
    pub max_restarts: Option<usize>,
    #[command(flatten)]
    pub ipc: IpcArgs,
    /// `[scheduling]` for the three processes: on unless `--scheduling off`, with these
    /// overrides.
    #[command(flatten)]
    pub sched: SchedArgs,
}

/// What a started pipeline still lacks: one sentence per process that has not opened
/// its hops yet. With an `external` source there is no producer to wait for: the
/// capture program may start at any time, before or after the kiosk.
fn not_ready(transport: &Transport<Ipc>, external: bool) -> Vec<String> {
    let names = transport.names();
    let mut missing = Vec::new();
    let mut probe = |who: &str, what: &str, ok: anyhow::Result<bool>| match ok {
        Ok(true) => {}
        Ok(false) => missing.push(format!("the {who} ({what})")),
        Err(e) => missing.push(format!("the {who}: {e:#}")),
    };
    let frames = transport.ports_of(FRAMES);
    let measurements = transport.ports_of(MEASUREMENTS);
    let parameters = transport.ports_of(SIMULATION_PARAMETERS);
    if !external {
        probe(
            "producer",
            &format!("no writer on {}", names.frames()),
            frames
                .as_ref()
                .map(|p| p.is_some_and(|p| p.writers > 0))
                .map_err(|e| anyhow::anyhow!("{e}")),
        );
    }
    probe(
        "processor",
        &format!(
            "not reading {} and writing {}",
            names.frames(),
            names.measurements()
        ),
        frames
            .as_ref()
            .and_then(|f| measurements.as_ref().map(|m| (f, m)))
            .map(|(f, m)| f.is_some_and(|f| f.readers > 0) && m.is_some_and(|m| m.writers > 0))
            .map_err(|e| anyhow::anyhow!("{e}")),
    );
    probe(
        "consumer",
        &format!(
            "not reading {} and writing {}",
            names.measurements(),
            names.simulation_parameters()
        ),
        measurements
            .as_ref()
            .and_then(|m| parameters.as_ref().map(|p| (m, p)))
            .map(|(m, p)| m.is_some_and(|m| m.readers > 0) && p.is_some_and(|p| p.writers > 0))
            .map_err(|e| anyhow::anyhow!("{e}")),
    );
    missing
}

/// Runs the kiosk until SIGTERM/SIGINT.
pub fn run(args: &RunArgs) -> anyhow::Result<()> {
    let config = FitroomConfig::load(args.config.as_deref())?;
    let ipc = effective_ipc(&config, &args.ipc)?;
    if ipc.lossless {
        bail!("ipc.lossless = true is for replay; the kiosk runs live");
    }
    // Checked here, so a bad override fails before any process runs.
    let scheduling = args.sched.resolve(config.scheduling.clone(), true)?;
    let mut common = child_args(args.config.as_deref(), &ipc);
    common.extend(args.sched.to_args(scheduling.is_some()));
    let mut supervisor = Supervisor::new(common, ipc.clone())?;
    let mut consumer_args: Vec<OsString> = Vec::new();
    if let Some(path) = &args.output {
        consumer_args.push("--output".into());
        consumer_args.push(path.into());
    }
    // An external source: another program publishes the frames, so no producer runs.
    let external = config.source.kind == SourceKind::External;
    let mut roles = vec![
        (Role::Consumer, consumer_args),
        (Role::Processor, Vec::new()),
    ];
    if !external {
        roles.push((Role::Producer, Vec::new()));
    }
    for (role, args) in roles {
        supervisor.spawn(ChildSpec {
            role,
            args,
            capture_stdout: false,
        })?;
    }
    if external {
        tracing::info!(
            frames = ipc.service_names().frames(),
            "source.kind = \"external\": waiting for another program to publish frames"
        );
    }
    let outcome = supervise(&mut supervisor, &ipc, args.max_restarts, external);
    tracing::info!("shutting down");
    crate::sd_notify::stopping();
    supervisor.shutdown(SHUTDOWN_GRACE);
    outcome
}

/// How often the launcher looks whether the pipeline is up, during start-up.
const READY_PROBE: Duration = Duration::from_millis(100);

fn supervise(
    supervisor: &mut Supervisor,
    ipc: &IpcConfig,
    max_restarts: Option<usize>,
    external: bool,
) -> anyhow::Result<()> {
    let transport = Transport::<Ipc>::open(ipc, "fitroom-launcher")?;
    let deadline = Duration::from_millis(ipc.startup_deadline_ms);
    let started = Instant::now();
    let mut ready = false;
    // Under systemd (Type=notify, WatchdogSec=) the watchdog is fed while every child runs.
    let watchdog = crate::sd_notify::watchdog_ping_period();
    loop {
        let wake = if ready {
            watchdog.map(|period| Instant::now() + period)
        } else {
            Some(Instant::now() + READY_PROBE)
        };
        match supervisor.next_event(wake) {
            Event::Terminate => return Ok(()),
            Event::Exited { role, status } => {
                tracing::warn!(%role, status = describe(status), "a process died");
                let recent = supervisor.schedule_restart(role);
                if let Some(max) = max_restarts
                    && recent > max
                {
                    bail!(
                        "the {role} was restarted {recent} times within {} s (--max-restarts {max}): giving up",
                        crate::supervisor::RESTART_WINDOW.as_secs()
                    );
                }
            }
            Event::Line { .. } | Event::Timeout => {}
        }
        if ready && watchdog.is_some() && supervisor.all_running() {
            crate::sd_notify::watchdog();
        }
        if !ready {
            let missing = not_ready(&transport, external);
            if missing.is_empty() {
                ready = true;
                tracing::info!(
                    service_root = ipc.service_root,
                    after_ms = u64::try_from(started.elapsed().as_millis()).unwrap_or(u64::MAX),
                    "kiosk ready"
                );
                crate::sd_notify::ready(&format!("kiosk ready on {}", ipc.service_root));
            } else if started.elapsed() >= deadline {
                bail!(
                    "the kiosk did not start within ipc.startup-deadline-ms = {}: still waiting for {}",
                    ipc.startup_deadline_ms,
                    missing.join("; ")
                );
            }
        }
    }
}
