//! `fitroom run`: the kiosk. Starts the three processes (the processor and consumer only
//! with `source.kind = "external"`, where a capture program publishes the frames), waits (bounded) until each has
//! opened its hops, then supervises them until SIGTERM/SIGINT: a child that dies is
//! restarted with back-off, a child that keeps dying is reported as a restart storm (and
//! with `--max-restarts` the launcher gives up, so systemd can take over).

use std::collections::HashMap;
use std::ffi::OsString;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use fitroom_shared_types::services::IpcConfig;
use fitroom_transport::cli::{IpcArgs, SchedArgs};
use fitroom_transport::status::{ChildState, StatusWriter, Supervision, unix_ms_now};
use fitroom_transport::{
    FRAMES, Ipc, MEASUREMENTS, PortHolder, PortKind, SIMULATION_PARAMETERS, Transport,
    TransportError,
};

use crate::config::FitroomConfig;
use crate::ipc::{SHUTDOWN_GRACE, effective_ipc};
use crate::supervisor::{ChildSpec, Event, Role, Supervisor, describe};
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
    /// Also writes every window as a binary glTF scene, DIR/<session>-<window>.glb (about
    /// 0.53 MB a window: 1.9 GB an hour while a shopper stands in front of the kiosk).
    #[arg(long, value_name = "DIR")]
    pub gltf: Option<PathBuf>,
    /// Gives up (exit 1) when one process was restarted more than this many times within
    /// 60 s, so a service manager (systemd's Restart=) takes over. Without it the kiosk
    /// keeps restarting and reports the restart storm loudly.
    #[arg(long)]
    pub max_restarts: Option<usize>,
    /// Writes each process's counters to DIR/<role>.json (producer, processor,
    /// consumer: `--stats-json` of each) and the launcher's supervision facts to
    /// DIR/launcher.json, atomically, once a second and at exit.
    #[arg(long, value_name = "DIR")]
    pub stats_json: Option<PathBuf>,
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
    let mut supervisor = Supervisor::for_pipeline(
        args.config.as_deref(),
        &ipc,
        args.sched.to_args(scheduling.is_some()),
    )?;
    let mut consumer_args: Vec<OsString> = Vec::new();
    if let Some(path) = &args.output {
        consumer_args.push("--output".into());
        consumer_args.push(path.into());
    }
    if let Some(dir) = &args.gltf {
        consumer_args.push("--gltf".into());
        consumer_args.push(dir.into());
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
    if let Some(dir) = &args.stats_json {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create --stats-json {}", dir.display()))?;
        for (role, args) in &mut roles {
            args.push("--stats-json".into());
            args.push(dir.join(format!("{role}.json")).into());
        }
    }
    supervisor.spawn_all(
        roles
            .into_iter()
            .map(|(role, args)| ChildSpec::new(role, args)),
    )?;
    if external {
        tracing::info!(
            frames = ipc.service_names().frames(),
            "source.kind = \"external\": waiting for another program to publish frames"
        );
    }
    let launcher_json = args.stats_json.as_ref().map(|d| d.join("launcher.json"));
    let outcome = supervise(
        &mut supervisor,
        &ipc,
        args.max_restarts,
        external,
        launcher_json,
    );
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
    launcher_json: Option<PathBuf>,
) -> anyhow::Result<()> {
    let transport = Transport::<Ipc>::open(ipc, "fitroom-launcher")?;
    let mut facts = SupervisionFacts::open(&transport, launcher_json);
    let mut foreign = ForeignWriters::default();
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
        let wake = wake.map_or(facts.next, |w| w.min(facts.next));
        match supervisor.next_event(Some(wake)) {
            Event::Terminate => return Ok(()),
            Event::Exited { role, status } => {
                facts.exited(role, describe(status));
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
        if facts.publish_when_due(supervisor) {
            foreign.check(&transport, supervisor, external);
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

/// How often the launcher publishes its supervision facts.
const FACTS_PERIOD: Duration = Duration::from_secs(1);

/// The launcher's supervision facts on `<root>/status/launcher` (and `--stats-json`):
/// each child's pid, whether it runs, its restarts and how it last ended.
struct SupervisionFacts {
    out: StatusWriter<Ipc>,
    doc: Supervision,
    last_exit: HashMap<Role, (String, u64)>,
    /// When they are published next.
    next: Instant,
}

impl SupervisionFacts {
    fn open(transport: &Transport<Ipc>, json: Option<PathBuf>) -> Self {
        Self {
            out: StatusWriter::open(transport, "launcher", json),
            doc: Supervision::new(),
            last_exit: HashMap::new(),
            next: Instant::now(),
        }
    }

    /// A child ended: said at once.
    fn exited(&mut self, role: Role, how: String) {
        self.last_exit.insert(role, (how, unix_ms_now()));
        self.next = Instant::now();
    }

    /// Publishes the facts when they are due; whether it did.
    fn publish_when_due(&mut self, supervisor: &Supervisor) -> bool {
        let now = Instant::now();
        if now < self.next {
            return false;
        }
        self.next = now + FACTS_PERIOD;
        let restarts: HashMap<Role, u32> = supervisor.restart_counts().into_iter().collect();
        self.doc.children = supervisor
            .pids()
            .into_iter()
            .map(|(role, pid)| {
                let exit = self.last_exit.get(&role);
                ChildState {
                    role: role.to_string(),
                    pid,
                    up: pid.is_some(),
                    restarts: restarts.get(&role).copied().unwrap_or(0),
                    last_exit: exit.map(|(how, _)| how.clone()),
                    last_exit_unix_ms: exit.map(|(_, at)| *at),
                }
            })
            .collect();
        self.doc.updated_unix_ms = unix_ms_now();
        self.out.publish(&self.doc);
        true
    }
}

/// Writers on the pipeline's data services that are not the launcher's children: another
/// program of the kiosk's user that took a writer's slot (while the child was down)
/// would otherwise feed the processor, the consumer or every simulator unseen. Each one
/// is logged at ERROR with its pid, node and executable and the service, once per
/// episode (again if it goes and comes back).
#[derive(Debug, Default)]
struct ForeignWriters {
    reported: Vec<(String, i32)>,
}

impl ForeignWriters {
    fn check(&mut self, transport: &Transport<Ipc>, supervisor: &Supervisor, external: bool) {
        let ours: Vec<i32> = supervisor
            .pids()
            .into_iter()
            .filter_map(|(_, pid)| pid.and_then(|p| i32::try_from(p).ok()))
            .chain([std::process::id().try_into().unwrap_or(i32::MAX)])
            .collect();
        let names = transport.names();
        let writers: [(String, Option<Holders>); 3] = [
            // With an external source the frames' writer is the capture program.
            (
                names.frames(),
                (!external).then(|| transport.holders_of(FRAMES, PortKind::Publishers)),
            ),
            (
                names.measurements(),
                Some(transport.holders_of(MEASUREMENTS, PortKind::Publishers)),
            ),
            // Layout 1; a later layout's hop joins here with its type.
            (
                names.simulation_parameters(),
                Some(transport.holders_of(SIMULATION_PARAMETERS, PortKind::Publishers)),
            ),
        ];
        let mut now = Vec::new();
        for (service, holders) in writers {
            let Some(Ok(Some(holders))) = holders else {
                continue;
            };
            for holder in holders {
                // A dead child's port stays until its node is cleaned up.
                let Some(pid) = holder.pid.filter(|p| !ours.contains(p) && alive(*p)) else {
                    continue;
                };
                let key = (service.clone(), pid);
                if !self.reported.contains(&key) {
                    tracing::error!(
                        "a program that is not one of the kiosk's processes writes on `{service}`: \
                         {holder}; its readers take what it sends for the kiosk's: stop it"
                    );
                }
                now.push(key);
            }
        }
        self.reported = now;
    }
}

/// A service's writers as [`Transport::holders_of`] reports them.
type Holders = Result<Option<Vec<PortHolder>>, TransportError>;

/// Whether process `pid` exists.
fn alive(pid: i32) -> bool {
    // SAFETY: signal 0 only checks that the process exists and may be signalled.
    let r = unsafe { libc::kill(pid, 0) };
    r == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
}
