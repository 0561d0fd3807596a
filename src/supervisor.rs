//! Supervision of the three processes: spawn each as a child of `fitroom` (the same
//! binary, hidden subcommands), each in its own process group so a terminal's Ctrl-C
//! reaches only the launcher; wake on SIGCHLD / SIGTERM / SIGINT and the children's stdout
//! lines (one channel, no polling); restart a child that died, with exponential back-off;
//! on shutdown SIGTERM every child, SIGKILL what is left after the grace period, and
//! remove the iceoryx2 resources of every dead node.

use std::collections::VecDeque;
use std::ffi::OsString;
use std::io::BufRead;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, channel};
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow};
use fitroom_shared_types::services::IpcConfig;

use crate::instance_lock::InstanceLock;
use signal_hook::consts::{SIGCHLD, SIGINT, SIGKILL, SIGTERM};

/// One of the three pipeline processes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Role {
    Producer,
    Processor,
    Consumer,
}

impl Role {
    /// The hidden subcommand that runs this process.
    #[must_use]
    pub const fn subcommand(self) -> &'static str {
        match self {
            Role::Producer => "producer",
            Role::Processor => "processor",
            Role::Consumer => "consumer",
        }
    }
}

impl std::fmt::Display for Role {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.subcommand())
    }
}

/// How to start one child.
#[derive(Clone, Debug)]
pub struct ChildSpec {
    pub role: Role,
    /// Arguments after the subcommand.
    pub args: Vec<OsString>,
    /// Pipe the child's stdout to the launcher as [`Event::Line`]s.
    pub capture_stdout: bool,
}

impl ChildSpec {
    /// A child whose stdout is the launcher's own (the kiosk's and the replay's children,
    /// and the demo's but the consumer).
    #[must_use]
    pub fn new(role: Role, args: Vec<OsString>) -> Self {
        Self {
            role,
            args,
            capture_stdout: false,
        }
    }
}

/// What woke the launcher.
#[derive(Debug)]
pub enum Event {
    /// SIGTERM or SIGINT.
    Terminate,
    /// A child exited (or was killed).
    Exited { role: Role, status: ExitStatus },
    /// A line of a captured child's stdout.
    Line { role: Role, line: String },
    /// The deadline passed.
    Timeout,
}

enum Raw {
    Signal(i32),
    Line(Role, String),
}

struct Slot {
    spec: ChildSpec,
    child: Option<Child>,
    started: Instant,
    backoff: Duration,
    restart_at: Option<Instant>,
    restarts: u32,
    /// When this child was restarted lately (within [`RESTART_WINDOW`]).
    recent_restarts: VecDeque<Instant>,
}

/// The first restart waits this long; each further one twice as long, up to
/// [`MAX_BACKOFF`]; a child that ran for [`STABLE_AFTER`] starts again from here.
pub const MIN_BACKOFF: Duration = Duration::from_millis(100);

pub const MAX_BACKOFF: Duration = Duration::from_secs(5);
pub const STABLE_AFTER: Duration = Duration::from_secs(10);

/// A child restarted more than [`RESTART_STORM`] times within this window is in a
/// restart storm: said loudly, and with `run --max-restarts` the launcher gives up.
pub const RESTART_WINDOW: Duration = Duration::from_secs(60);
pub const RESTART_STORM: usize = 5;

/// How many of `restarts` (oldest first) fall within [`RESTART_WINDOW`] of `now`, after
/// dropping the older ones.
pub fn restarts_within_window(restarts: &mut VecDeque<Instant>, now: Instant) -> usize {
    while restarts
        .front()
        .is_some_and(|&t| now.saturating_duration_since(t) > RESTART_WINDOW)
    {
        restarts.pop_front();
    }
    restarts.len()
}

/// The launcher's children and its event channel.
pub struct Supervisor {
    exe: PathBuf,
    /// Arguments every child gets (config file, service root, iceoryx2 prefix).
    common_args: Vec<OsString>,
    ipc: IpcConfig,
    /// One launcher per service root and prefix.
    _lock: InstanceLock,
    tx: Sender<Raw>,
    rx: Receiver<Raw>,
    pending: VecDeque<Event>,
    slots: Vec<Slot>,
    signals: signal_hook::iterator::Handle,
}

impl std::fmt::Debug for Supervisor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Supervisor")
            .field("children", &self.slots.len())
            .finish_non_exhaustive()
    }
}

/// The next back-off after `current`.
#[must_use]
pub fn next_backoff(current: Duration) -> Duration {
    (current * 2).clamp(MIN_BACKOFF, MAX_BACKOFF)
}

impl Supervisor {
    /// Installs the signal handlers (SIGTERM, SIGINT, SIGCHLD) and cleans up the resources
    /// of dead nodes a previous run left (a kiosk that lost power starts clean).
    pub fn new(common_args: Vec<OsString>, ipc: IpcConfig) -> anyhow::Result<Self> {
        // Before anything of iceoryx2's: a squatted or truncated management file makes
        // iceoryx2 wait forever in the launcher's own clean-up below.
        fitroom_transport::check_prefix_files(&ipc)?;
        let exe = std::env::current_exe().context("cannot find the fitroom executable")?;
        let (tx, rx) = channel();
        let mut signals = signal_hook::iterator::Signals::new([SIGTERM, SIGINT, SIGCHLD])
            .context("cannot install the signal handlers")?;
        let handle = signals.handle();
        let signal_tx = tx.clone();
        std::thread::Builder::new()
            .name("signals".to_owned())
            .spawn(move || {
                for signal in signals.forever() {
                    if signal_tx.send(Raw::Signal(signal)).is_err() {
                        break;
                    }
                }
            })
            .context("cannot start the signal thread")?;
        let lock = InstanceLock::acquire(&ipc)?;
        let supervisor = Self {
            exe,
            common_args,
            _lock: lock,
            ipc,
            tx,
            rx,
            pending: VecDeque::new(),
            slots: Vec::new(),
            signals: handle,
        };
        // Removes, first, the zero-byte segments a process killed while creating them
        // left (every open of one, this cleanup's own included, would wait forever).
        supervisor.cleanup_dead_nodes();
        // A start interrupted by a power cut or an early SIGTERM can leave a service
        // half-created; every later start would fail on it.
        supervisor
            .remove_broken_services("an interrupted start")
            .map_err(|e| anyhow!(e).context("cannot clear the pipeline's broken services"))?;
        Ok(supervisor)
    }

    /// The supervisor of the pipeline at `ipc`, as every launcher command sets it up: each
    /// child gets [`child_args`] (the configuration file and the `[ipc]` location, so the
    /// three meet), then `extra_common` (the demo's log level, the kiosk's scheduling).
    /// Written once so the demo, the kiosk and the replay cannot start their children
    /// differently by accident.
    pub fn for_pipeline(
        config: Option<&Path>,
        ipc: &IpcConfig,
        extra_common: impl IntoIterator<Item = OsString>,
    ) -> anyhow::Result<Self> {
        let mut common = child_args(config, ipc);
        common.extend(extra_common);
        Self::new(common, ipc.clone())
    }

    /// Removes the pipeline's half-created services
    /// ([`fitroom_transport::remove_broken_services`]), saying which and after what.
    fn remove_broken_services(&self, after: &str) -> Result<(), fitroom_transport::TransportError> {
        let removed = fitroom_transport::remove_broken_services(&self.ipc)?;
        if !removed.is_empty() {
            tracing::warn!(?removed, "removed half-created services of {after}");
        }
        Ok(())
    }

    /// Removes the iceoryx2 resources of every dead fitroom node (iceoryx2's dead-node
    /// cleanup), and first the zero-byte segments that no process holds open
    /// ([`fitroom_transport::remove_unsized_segments`]); returns how many nodes were
    /// removed.
    pub fn cleanup_dead_nodes(&self) -> usize {
        fitroom_transport::clean_up_dead_nodes(&self.ipc)
    }

    /// Starts a child and keeps it supervised.
    pub fn spawn(&mut self, spec: ChildSpec) -> anyhow::Result<()> {
        let child = self.start(&spec)?;
        self.slots.push(Slot {
            spec,
            child: Some(child),
            started: Instant::now(),
            backoff: MIN_BACKOFF,
            restart_at: None,
            restarts: 0,
            recent_restarts: VecDeque::new(),
        });
        Ok(())
    }

    /// Starts `children` in the order given (the launcher's commands start the readers
    /// first: consumer, processor, then the producer) and keeps them supervised; stops at
    /// the first that cannot be started.
    pub fn spawn_all(
        &mut self,
        children: impl IntoIterator<Item = ChildSpec>,
    ) -> anyhow::Result<()> {
        for spec in children {
            self.spawn(spec)?;
        }
        Ok(())
    }

    fn start(&self, spec: &ChildSpec) -> anyhow::Result<Child> {
        let mut command = Command::new(&self.exe);
        command
            .arg(spec.role.subcommand())
            .args(&self.common_args)
            .args(&spec.args)
            .stdin(Stdio::null())
            .stdout(if spec.capture_stdout {
                Stdio::piped()
            } else {
                Stdio::inherit()
            })
            .stderr(Stdio::inherit())
            .process_group(0);
        // Only the launcher talks to systemd.
        for var in crate::sd_notify::ENV_VARS {
            command.env_remove(var);
        }
        let launcher = std::process::id();
        // SAFETY: the closure runs in the child between fork and exec and calls only
        // async-signal-safe functions (prctl, getppid); it touches no memory of the parent.
        unsafe {
            command.pre_exec(move || {
                // The child dies with the launcher, even when the launcher is SIGKILLed.
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                // The launcher died before the prctl took effect: do not run orphaned.
                if u32::try_from(libc::getppid()).ok() != Some(launcher) {
                    return Err(std::io::Error::other("the launcher is gone"));
                }
                Ok(())
            });
        }
        let mut child = command
            .spawn()
            .with_context(|| format!("cannot start the {}", spec.role))?;
        tracing::info!(role = %spec.role, pid = child.id(), "started");
        if let Some(stdout) = child.stdout.take() {
            let tx = self.tx.clone();
            let role = spec.role;
            std::thread::Builder::new()
                .name(format!("{role}-stdout"))
                .spawn(move || {
                    for line in std::io::BufReader::new(stdout).lines() {
                        let Ok(line) = line else { break };
                        if tx.send(Raw::Line(role, line)).is_err() {
                            break;
                        }
                    }
                })
                .context("cannot start a stdout reader")?;
        }
        Ok(child)
    }

    /// True while every child runs (none is waiting for its restart).
    #[must_use]
    pub fn all_running(&self) -> bool {
        self.slots.iter().all(|s| s.child.is_some())
    }

    /// True while any child runs.
    #[must_use]
    pub fn any_running(&self) -> bool {
        self.slots.iter().any(|s| s.child.is_some())
    }

    /// Waits for the next event, at most until `deadline`. Scheduled restarts
    /// ([`Self::schedule_restart`]) happen here when due.
    pub fn next_event(&mut self, deadline: Option<Instant>) -> Event {
        loop {
            if let Some(event) = self.pending.pop_front() {
                return event;
            }
            self.restart_due();
            let now = Instant::now();
            let wake = [deadline, self.next_restart()].into_iter().flatten().min();
            let raw = match wake {
                Some(at) if at <= now => {
                    if deadline.is_some_and(|d| d <= now) {
                        return Event::Timeout;
                    }
                    continue;
                }
                Some(at) => match self.rx.recv_timeout(at - now) {
                    Ok(raw) => raw,
                    Err(RecvTimeoutError::Timeout) => continue,
                    Err(RecvTimeoutError::Disconnected) => return Event::Terminate,
                },
                None => match self.rx.recv() {
                    Ok(raw) => raw,
                    Err(_) => return Event::Terminate,
                },
            };
            match raw {
                Raw::Signal(SIGCHLD) => self.reap(),
                Raw::Signal(_) => return Event::Terminate,
                Raw::Line(role, line) => return Event::Line { role, line },
            }
        }
    }

    fn reap(&mut self) {
        for slot in &mut self.slots {
            let Some(child) = slot.child.as_mut() else {
                continue;
            };
            match child.try_wait() {
                Ok(Some(status)) => {
                    slot.child = None;
                    tracing::info!(role = %slot.spec.role, %status, "exited");
                    self.pending.push_back(Event::Exited {
                        role: slot.spec.role,
                        status,
                    });
                }
                Ok(None) => {}
                Err(e) => tracing::warn!(role = %slot.spec.role, "cannot wait for a child: {e}"),
            }
        }
    }

    /// Schedules the restart of the exited child `role` after its back-off (logged), and
    /// returns how often it was restarted within [`RESTART_WINDOW`], this one included.
    pub fn schedule_restart(&mut self, role: Role) -> usize {
        let Some(slot) = self.slots.iter_mut().find(|s| s.spec.role == role) else {
            return 0;
        };
        if slot.started.elapsed() >= STABLE_AFTER {
            slot.backoff = MIN_BACKOFF;
        }
        let delay = slot.backoff;
        slot.backoff = next_backoff(slot.backoff);
        let now = Instant::now();
        slot.restart_at = Some(now + delay);
        slot.recent_restarts.push_back(now);
        let recent = restarts_within_window(&mut slot.recent_restarts, now);
        tracing::warn!(
            %role,
            delay_ms = u64::try_from(delay.as_millis()).unwrap_or(u64::MAX),
            restarts = slot.restarts,
            "restarting after back-off"
        );
        if recent == RESTART_STORM + 1 {
            tracing::error!(
                %role,
                restarts = recent,
                window_s = RESTART_WINDOW.as_secs(),
                "RESTART STORM: the {role} keeps dying; look at its log above"
            );
        }
        recent
    }

    /// How often each child was restarted, in start order.
    #[must_use]
    pub fn restart_counts(&self) -> Vec<(Role, u32)> {
        self.slots
            .iter()
            .map(|s| (s.spec.role, s.restarts))
            .collect()
    }

    /// The running children's pids, in start order.
    #[must_use]
    pub fn pids(&self) -> Vec<(Role, Option<u32>)> {
        self.slots
            .iter()
            .map(|s| (s.spec.role, s.child.as_ref().map(Child::id)))
            .collect()
    }

    fn next_restart(&self) -> Option<Instant> {
        self.slots.iter().filter_map(|s| s.restart_at).min()
    }

    fn restart_due(&mut self) {
        let now = Instant::now();
        let due: Vec<usize> = self
            .slots
            .iter()
            .enumerate()
            .filter(|(_, s)| s.restart_at.is_some_and(|at| at <= now))
            .map(|(i, _)| i)
            .collect();
        if due.is_empty() {
            return;
        }
        // The dead child's shared memory and files go before its successor starts; a
        // segment that a live child is creating right now is open in that child, and
        // stays.
        self.cleanup_dead_nodes();
        // A child killed while it created a service only it uses (an OOM kill during its
        // start-up) left it half-created: its successor could not open it (its status
        // service: `fitroom status` would not see it) until the launcher's next start.
        if let Err(e) = self.remove_broken_services("a child killed during its start-up") {
            tracing::error!("cannot clear the pipeline's broken services: {e}");
        }
        for i in due {
            let spec = self.slots[i].spec.clone();
            match self.start(&spec) {
                Ok(child) => {
                    let slot = &mut self.slots[i];
                    slot.child = Some(child);
                    slot.started = Instant::now();
                    slot.restart_at = None;
                    slot.restarts += 1;
                }
                Err(e) => {
                    tracing::error!("{e:#}");
                    self.schedule_restart(spec.role);
                }
            }
        }
    }

    /// Sends `signal` to the process group of every running child.
    fn signal_all(&self, signal: i32) {
        for slot in &self.slots {
            if let Some(child) = &slot.child {
                send_signal_to_group(child.id(), signal);
            }
        }
    }

    /// Stops every child: SIGTERM, up to `grace` for them to exit, then SIGKILL; then
    /// removes the iceoryx2 resources of every dead node. Returns the exit statuses seen.
    pub fn shutdown(&mut self, grace: Duration) -> Vec<(Role, ExitStatus)> {
        for slot in &mut self.slots {
            slot.restart_at = None;
        }
        let mut statuses = Vec::new();
        for event in self.pending.drain(..) {
            if let Event::Exited { role, status } = event {
                statuses.push((role, status));
            }
        }
        self.signal_all(SIGTERM);
        let deadline = Instant::now() + grace;
        while self.any_running() {
            let now = Instant::now();
            if now >= deadline {
                break;
            }
            match self.rx.recv_timeout(deadline - now) {
                Ok(Raw::Signal(SIGCHLD)) => self.reap(),
                Ok(_) => {}
                Err(RecvTimeoutError::Timeout) => break,
                Err(RecvTimeoutError::Disconnected) => break,
            }
        }
        self.reap();
        for slot in &mut self.slots {
            if let Some(mut child) = slot.child.take() {
                tracing::warn!(role = %slot.spec.role, "did not stop in time: SIGKILL");
                send_signal_to_group(child.id(), SIGKILL);
                match child.wait() {
                    Ok(status) => statuses.push((slot.spec.role, status)),
                    Err(e) => tracing::warn!("cannot wait for the {}: {e}", slot.spec.role),
                }
            }
        }
        for event in self.pending.drain(..) {
            if let Event::Exited { role, status } = event {
                statuses.push((role, status));
            }
        }
        self.cleanup_dead_nodes();
        statuses
    }
}

impl Drop for Supervisor {
    fn drop(&mut self) {
        // Never leave a child behind, whatever path led here.
        for slot in &mut self.slots {
            if let Some(mut child) = slot.child.take() {
                send_signal_to_group(child.id(), SIGKILL);
                let _ = child.wait();
            }
        }
        self.signals.close();
    }
}

/// Sends `signal` to the process group `pid` leads (each child leads its own).
fn send_signal_to_group(pid: u32, signal: i32) {
    let Ok(pid) = libc::pid_t::try_from(pid) else {
        return;
    };
    // SAFETY: kill(2) has no memory effects; a negative pid names the child's process
    // group, which the launcher created (`process_group(0)`) and has not yet reaped.
    let rc = unsafe { libc::kill(-pid, signal) };
    if rc != 0 {
        tracing::debug!(
            pid,
            signal,
            "kill failed: {}",
            std::io::Error::last_os_error()
        );
    }
}

/// The arguments every child gets: the configuration file and the resolved `[ipc]`
/// location, so the three always meet.
pub fn child_args(config: Option<&Path>, ipc: &IpcConfig) -> Vec<OsString> {
    let mut args: Vec<OsString> = Vec::new();
    if let Some(path) = config {
        args.push("--config".into());
        args.push(path.into());
    }
    args.push("--service-root".into());
    args.push(ipc.service_root.clone().into());
    if !ipc.iceoryx2_prefix.is_empty() {
        args.push("--iceoryx2-prefix".into());
        args.push(ipc.iceoryx2_prefix.clone().into());
    }
    args
}

/// A readable description of how a child ended.
#[must_use]
pub fn describe(status: ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (Some(code), _) => format!("exit code {code}"),
        (None, Some(signal)) => format!("signal {signal}"),
        _ => status.to_string(),
    }
}

/// Fails with the role and status of a child that did not exit 0.
pub fn check_success(role: Role, status: ExitStatus) -> anyhow::Result<()> {
    if status.success() {
        Ok(())
    } else {
        Err(anyhow!("the {role} failed ({})", describe(status)))
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn restarts_older_than_the_window_do_not_count() {
        let now = Instant::now();
        let mut restarts: VecDeque<Instant> = VecDeque::new();
        for ago_s in [120, 90, 30, 5, 0] {
            restarts.push_back(now - Duration::from_secs(ago_s));
        }
        assert_eq!(restarts_within_window(&mut restarts, now), 3);
        assert_eq!(restarts.len(), 3);
    }

    #[test]
    fn backoff_doubles_from_100_ms_and_stops_at_5_s() {
        let mut d = MIN_BACKOFF;
        let mut seen = vec![d];
        for _ in 0..8 {
            d = next_backoff(d);
            seen.push(d);
        }
        assert_eq!(seen[1], Duration::from_millis(200));
        assert_eq!(seen[5], Duration::from_millis(3200));
        assert_eq!(*seen.last().unwrap_or(&Duration::ZERO), MAX_BACKOFF);
    }
}
