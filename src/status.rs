//! `fitroom status`: a one-screen view of a running kiosk, read over the pipeline's own
//! shared memory — the launcher's supervision facts and each process's counters, from
//! their status services (`<root>/status/<role>`, docs/contracts.md). `--json` prints the
//! same as one document for scripts, `--watch` refreshes once a second, and
//! `--prometheus ADDR` serves the counters as Prometheus text on `GET /metrics`.
//!
//! A status service keeps its last document (history 1); a reader that joins gets it
//! with the writer's next document, so a read waits at most a little over a second.

use std::collections::BTreeMap;
use std::io::{IsTerminal as _, Read as _, Write as _};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context;
use fitroom_shared_types::status::{STATUS_ROLES, StatusSample};
use fitroom_transport::cli::IpcArgs;
use fitroom_transport::status::{ProcessCounters, Supervision, unix_ms_now};
use fitroom_transport::{HopReader, Ipc, ReaderRole, Transport, status_hop_of};
use serde::Serialize;

use crate::config::FitroomConfig;
use crate::ipc::effective_ipc;

/// Options of `fitroom status`.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct StatusArgs {
    /// Configuration file whose `[ipc]` names the kiosk (as given to `fitroom run`).
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[command(flatten)]
    pub ipc: IpcArgs,
    /// Prints one JSON document (format `fitroom-status`, README "Kiosk status").
    #[arg(long)]
    pub json: bool,
    /// Refreshes once a second until Ctrl-C.
    #[arg(long)]
    pub watch: bool,
    /// Serves the counters as Prometheus text on `GET /metrics` at this address (e.g.
    /// 127.0.0.1:9464) until SIGTERM/SIGINT; off by default.
    #[arg(long, value_name = "ADDR")]
    pub prometheus: Option<SocketAddr>,
}

/// The document of `fitroom status --json`.
pub const STATUS_FORMAT: &str = "fitroom-status";

/// A document older than this is stale: its writer stopped publishing.
const STALE_AFTER_MS: u64 = 3000;

/// How long a one-shot read waits for the documents (they come once a second).
const READ_WAIT: Duration = Duration::from_millis(2500);

/// One process as `fitroom status` sees it.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ProcessStatus {
    pub role: String,
    pub up: bool,
    pub pid: Option<u32>,
    pub restarts: u32,
    pub last_exit: Option<String>,
    /// Its last counters document (`restarts` filled from the launcher), if any.
    pub counters: Option<ProcessCounters>,
}

/// The kiosk as `fitroom status` sees it (`format` = [`STATUS_FORMAT`]).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct KioskStatus {
    pub format: String,
    pub version: u32,
    pub service_root: String,
    pub iceoryx2_prefix: String,
    pub read_unix_ms: u64,
    /// A launcher or a process publishes fresh documents under this root.
    pub running: bool,
    /// The launcher's last supervision facts, while it publishes them.
    pub launcher: Option<Supervision>,
    pub processes: Vec<ProcessStatus>,
}

fn fresh(updated_unix_ms: u64, now_ms: u64) -> bool {
    now_ms.saturating_sub(updated_unix_ms) <= STALE_AFTER_MS
}

/// The kiosk's status from the documents read (`texts`: role → JSON), at `now_ms`.
#[must_use]
pub fn assemble(
    root: &str,
    prefix: &str,
    texts: &BTreeMap<String, String>,
    now_ms: u64,
) -> KioskStatus {
    let launcher = texts
        .get("launcher")
        .and_then(|t| serde_json::from_str::<Supervision>(t).ok())
        .filter(|s| fresh(s.updated_unix_ms, now_ms));
    let mut processes = Vec::new();
    for role in STATUS_ROLES.iter().filter(|r| **r != "launcher") {
        let mut counters = texts
            .get(*role)
            .and_then(|t| serde_json::from_str::<ProcessCounters>(t).ok());
        let child = launcher
            .as_ref()
            .and_then(|l| l.children.iter().find(|c| c.role == *role));
        let counters_live = counters
            .as_ref()
            .is_some_and(|c| !c.exited && fresh(c.updated_unix_ms, now_ms));
        let mut p = ProcessStatus {
            role: (*role).to_owned(),
            ..ProcessStatus::default()
        };
        match child {
            Some(child) => {
                p.up = child.up;
                p.pid = child.pid;
                p.restarts = child.restarts;
                p.last_exit.clone_from(&child.last_exit);
            }
            // Not supervised (started by hand, or the external source's capture program).
            None => {
                p.up = counters_live;
                p.pid = counters.as_ref().filter(|_| counters_live).map(|c| c.pid);
            }
        }
        // Counters of a process that is gone or was replaced are not shown as its.
        if let Some(c) = &mut counters {
            if p.pid.is_some() && p.pid != Some(c.pid) {
                counters = None;
            } else {
                c.restarts = child.map(|ch| ch.restarts);
            }
        }
        p.counters = counters;
        processes.push(p);
    }
    let running = launcher.is_some() || processes.iter().any(|p| p.up);
    KioskStatus {
        format: STATUS_FORMAT.to_owned(),
        version: 1,
        service_root: root.to_owned(),
        iceoryx2_prefix: prefix.to_owned(),
        read_unix_ms: now_ms,
        running,
        launcher,
        processes,
    }
}

fn map_text(map: &BTreeMap<String, u64>) -> String {
    let parts: Vec<String> = map
        .iter()
        .filter(|(_, n)| **n > 0)
        .map(|(k, n)| format!("{k}={n}"))
        .collect();
    if parts.is_empty() {
        "-".to_owned()
    } else {
        parts.join(" ")
    }
}

fn mm(v: Option<f32>) -> String {
    v.map_or_else(|| "?".to_owned(), |v| format!("{v:.0} mm"))
}

/// The one-screen text view.
pub fn write_text(out: &mut impl std::io::Write, s: &KioskStatus) -> std::io::Result<()> {
    let prefix = if s.iceoryx2_prefix.is_empty() {
        "iceoryx2's default".to_owned()
    } else {
        s.iceoryx2_prefix.clone()
    };
    match &s.launcher {
        Some(l) => writeln!(
            out,
            "kiosk `{}` (iceoryx2 prefix {prefix}): launcher pid {}, up {} s",
            s.service_root,
            l.launcher_pid,
            s.read_unix_ms.saturating_sub(l.started_unix_ms) / 1000
        )?,
        None => writeln!(
            out,
            "pipeline `{}` (iceoryx2 prefix {prefix}): no launcher publishes its facts",
            s.service_root
        )?,
    }
    writeln!(
        out,
        "{:<10} {:<5} {:>8} {:>8} {:>7} {:>7} {:>9} {:>9}  drops / rejects",
        "process", "state", "pid", "restarts", "in/s", "out/s", "in", "out"
    )?;
    for p in &s.processes {
        let pid = p.pid.map_or_else(|| "-".to_owned(), |p| p.to_string());
        let state = if p.up { "up" } else { "down" };
        match &p.counters {
            Some(c) => writeln!(
                out,
                "{:<10} {:<5} {:>8} {:>8} {:>7.1} {:>7.1} {:>9} {:>9}  drops: {}; rejects: {}",
                p.role,
                state,
                pid,
                p.restarts,
                c.frames_in_per_s,
                c.frames_out_per_s,
                c.frames_in,
                c.frames_out,
                map_text(&c.drops),
                map_text(&c.rejects)
            )?,
            None => writeln!(
                out,
                "{:<10} {:<5} {:>8} {:>8} {:>7} {:>7} {:>9} {:>9}  (no counters yet)",
                p.role, state, pid, p.restarts, "-", "-", "-", "-"
            )?,
        }
        if !p.up
            && let Some(exit) = &p.last_exit
        {
            writeln!(out, "{:<10} last ended: {exit}", "")?;
        }
    }
    if let Some(c) = s
        .processes
        .iter()
        .find(|p| p.role == "consumer")
        .and_then(|p| p.counters.as_ref())
    {
        let session = c
            .session
            .map_or_else(|| "none open".to_owned(), |n| format!("{n} open"));
        writeln!(
            out,
            "session: {session}; windows emitted: {}",
            c.windows_emitted
        )?;
        match &c.last_window {
            Some(w) => {
                let size = if !w.size_words.is_empty() {
                    w.size_words.clone()
                } else if w.garment_size.is_empty() {
                    format!("{} no size", w.garment_id)
                } else {
                    format!("{} size {}", w.garment_id, w.garment_size)
                };
                writeln!(
                    out,
                    "last window: session {} window {}, {} s ago: height {}, shoulder width {}, \
                     chest {}, waist {}, hip {}",
                    w.session,
                    w.window,
                    s.read_unix_ms.saturating_sub(w.emitted_unix_ms) / 1000,
                    mm(w.height_mm),
                    mm(w.shoulder_width_mm),
                    mm(w.chest_girth_mm),
                    mm(w.waist_girth_mm),
                    mm(w.hip_girth_mm),
                )?;
                if !w.from_turn.is_empty() {
                    let names: Vec<&str> = w
                        .from_turn
                        .iter()
                        .map(|k| k.trim_end_matches("_mm").trim_end_matches("_girth"))
                        .collect();
                    writeln!(
                        out,
                        "seen all round in the shopper's turn: {}",
                        names.join(", ").replace('_', " ")
                    )?;
                }
                writeln!(out, "size to try: {size}")?;
            }
            None => writeln!(out, "last window: none yet")?,
        }
    }
    Ok(())
}

/// Escapes a Prometheus label value.
fn label(v: &str) -> String {
    v.replace('\\', "\\\\")
        .replace('"', "\\\"")
        .replace('\n', "\\n")
}

/// The Prometheus text exposition of `s` (metric names `fitroom_…`, README).
#[must_use]
pub fn prometheus_text(s: &KioskStatus) -> String {
    use std::fmt::Write as _;
    let mut out = String::new();
    family(
        &mut out,
        "fitroom_kiosk_running",
        "gauge",
        "1 while a launcher or a process publishes fresh status under this service root.",
    );
    let _ = writeln!(out, "fitroom_kiosk_running {}", u8::from(s.running));
    family(&mut out, "fitroom_up", "gauge", "1 while the process runs.");
    for p in &s.processes {
        let _ = writeln!(out, "fitroom_up{{role=\"{}\"}} {}", p.role, u8::from(p.up));
    }
    family(
        &mut out,
        "fitroom_restarts_total",
        "counter",
        "Restarts of the process by the launcher.",
    );
    for p in &s.processes {
        let _ = writeln!(
            out,
            "fitroom_restarts_total{{role=\"{}\"}} {}",
            p.role, p.restarts
        );
    }
    let with_counters: Vec<(&str, &ProcessCounters)> = s
        .processes
        .iter()
        .filter_map(|p| Some((p.role.as_str(), p.counters.as_ref()?)))
        .collect();
    /// A metric family of one value per process: name, type, help, the value.
    type Simple = (
        &'static str,
        &'static str,
        &'static str,
        fn(&ProcessCounters) -> f64,
    );
    let simple: [Simple; 5] = [
        (
            "fitroom_frames_in_total",
            "counter",
            "Frames in (producer: produced; processor: frames; consumer: measurements).",
            |c| c.frames_in as f64,
        ),
        (
            "fitroom_frames_out_total",
            "counter",
            "Frames out (producer: sent; processor: measurements; consumer: windows).",
            |c| c.frames_out as f64,
        ),
        (
            "fitroom_frames_in_per_second",
            "gauge",
            "Frames in per second over the last interval.",
            |c| c.frames_in_per_s,
        ),
        (
            "fitroom_frames_out_per_second",
            "gauge",
            "Frames out per second over the last interval.",
            |c| c.frames_out_per_s,
        ),
        (
            "fitroom_windows_emitted_total",
            "counter",
            "Contract-3 windows emitted.",
            |c| c.windows_emitted as f64,
        ),
    ];
    for (name, kind, help, value) in simple {
        family(&mut out, name, kind, help);
        for (role, c) in &with_counters {
            let _ = writeln!(out, "{name}{{role=\"{role}\"}} {}", value(c));
        }
    }
    write_labelled_counts(&mut out, &with_counters);
    if let Some((role, c)) = with_counters.iter().find(|(r, _)| *r == "consumer") {
        write_consumer_session(&mut out, role, c);
    }
    out
}

/// A metric family's `# HELP` and `# TYPE` lines.
fn family(out: &mut String, name: &str, kind: &str, help: &str) {
    use std::fmt::Write as _;
    let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} {kind}");
}

/// The families labelled by cause, reason or hop: drops, rejects, latency quantiles.
fn write_labelled_counts(out: &mut String, with_counters: &[(&str, &ProcessCounters)]) {
    use std::fmt::Write as _;
    family(
        out,
        "fitroom_drops_total",
        "counter",
        "Frames dropped, by cause.",
    );
    for (role, c) in with_counters {
        for (cause, n) in &c.drops {
            let _ = writeln!(
                out,
                "fitroom_drops_total{{role=\"{role}\",cause=\"{}\"}} {n}",
                label(cause)
            );
        }
    }
    family(
        out,
        "fitroom_rejects_total",
        "counter",
        "Frames rejected, by reason.",
    );
    for (role, c) in with_counters {
        for (reason, n) in &c.rejects {
            let _ = writeln!(
                out,
                "fitroom_rejects_total{{role=\"{role}\",reason=\"{}\"}} {n}",
                label(reason)
            );
        }
    }
    family(
        out,
        "fitroom_latency_microseconds",
        "gauge",
        "Latency of a hop over the run: quantile 0.5, 0.99 and 1 (the maximum).",
    );
    for (role, c) in with_counters {
        for (hop, l) in &c.latency {
            for (q, v) in [
                ("0.5", l.run.p50_us),
                ("0.99", l.run.p99_us),
                ("1", l.run.max_us),
            ] {
                let _ = writeln!(
                    out,
                    "fitroom_latency_microseconds{{role=\"{role}\",hop=\"{}\",quantile=\"{q}\"}} {v}",
                    label(hop)
                );
            }
        }
    }
}

/// The consumer's open session and its last window.
fn write_consumer_session(out: &mut String, role: &str, c: &ProcessCounters) {
    use std::fmt::Write as _;
    if let Some(session) = c.session {
        family(
            out,
            "fitroom_session",
            "gauge",
            "The open session's number.",
        );
        let _ = writeln!(out, "fitroom_session{{role=\"{role}\"}} {session}");
    }
    if let Some(w) = &c.last_window {
        family(
            out,
            "fitroom_last_window_timestamp_seconds",
            "gauge",
            "When the last window was emitted (Unix time).",
        );
        let _ = writeln!(
            out,
            "fitroom_last_window_timestamp_seconds{{role=\"{role}\"}} {}",
            w.emitted_unix_ms as f64 / 1000.0
        );
        for (name, help, v) in [
            (
                "fitroom_last_window_height_mm",
                "The last window's body height.",
                w.height_mm,
            ),
            (
                "fitroom_last_window_shoulder_width_mm",
                "The last window's shoulder width.",
                w.shoulder_width_mm,
            ),
            (
                "fitroom_last_window_chest_girth_mm",
                "The last window's chest (bust) girth.",
                w.chest_girth_mm,
            ),
            (
                "fitroom_last_window_waist_girth_mm",
                "The last window's waist girth.",
                w.waist_girth_mm,
            ),
            (
                "fitroom_last_window_hip_girth_mm",
                "The last window's hip girth.",
                w.hip_girth_mm,
            ),
        ] {
            if let Some(v) = v {
                family(out, name, "gauge", help);
                let _ = writeln!(out, "{name}{{role=\"{role}\"}} {v}");
            }
        }
    }
}

/// The status services' readers; a reader keeps the last document it received.
pub(crate) struct StatusReader {
    transport: Transport<Ipc>,
    readers: BTreeMap<&'static str, HopReader<Ipc, StatusSample, ()>>,
    pub(crate) texts: BTreeMap<String, String>,
    /// The status services that exist but cannot be read, and why (e.g. another program
    /// holds every subscriber slot): `fitroom status` says so and exits 1 instead of
    /// showing the role as "no counters yet".
    refused: BTreeMap<&'static str, String>,
    last_open_attempt: Option<Instant>,
}

impl StatusReader {
    pub(crate) fn open(ipc: &fitroom_shared_types::services::IpcConfig) -> anyhow::Result<Self> {
        let transport = Transport::<Ipc>::open_observer(ipc, "fitroom-status")?;
        Ok(Self {
            transport,
            readers: BTreeMap::new(),
            texts: BTreeMap::new(),
            refused: BTreeMap::new(),
            last_open_attempt: None,
        })
    }

    /// The observer's node, for a command that reads other services too (`fitroom view`).
    pub(crate) fn transport(&self) -> &Transport<Ipc> {
        &self.transport
    }

    /// Subscribes to the status services not subscribed yet (at most once a second),
    /// then takes what arrived.
    pub(crate) fn poll(&mut self) {
        let due = self
            .last_open_attempt
            .is_none_or(|t| t.elapsed() >= Duration::from_secs(1));
        if due && self.readers.len() < STATUS_ROLES.len() {
            self.last_open_attempt = Some(Instant::now());
            for role in STATUS_ROLES {
                if self.readers.contains_key(role) {
                    continue;
                }
                let Some(hop) = status_hop_of(role) else {
                    continue;
                };
                match self.transport.reader(hop, ReaderRole::Tap) {
                    Ok(reader) => {
                        self.readers.insert(role, reader);
                        self.refused.remove(role);
                    }
                    // Not there: that role does not publish (yet).
                    Err(e) if e.is_missing_service() => {}
                    Err(e) => {
                        self.refused.insert(role, format!("{e}"));
                    }
                }
            }
        }
        for (role, reader) in &self.readers {
            while let Ok(Some(text)) = reader.take(|(), s| s.text().map(str::to_owned)) {
                if let Some(text) = text {
                    self.texts.insert((*role).to_owned(), text);
                }
            }
        }
    }

    /// True when every subscribed service delivered a document.
    fn complete(&self) -> bool {
        self.readers.keys().all(|r| self.texts.contains_key(*r))
    }
}

/// `fitroom status`.
pub fn main(args: &StatusArgs) -> ExitCode {
    match run(args) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("fitroom status: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(args: &StatusArgs) -> anyhow::Result<ExitCode> {
    let config = FitroomConfig::load(args.config.as_deref())?;
    let ipc = effective_ipc(&config, &args.ipc)?;
    let mut reader = StatusReader::open(&ipc)?;
    let snapshot = |reader: &StatusReader| {
        assemble(
            &ipc.service_root,
            &ipc.iceoryx2_prefix,
            &reader.texts,
            unix_ms_now(),
        )
    };
    let no_kiosk = || {
        eprintln!(
            "fitroom status: no kiosk runs under service root `{}` (iceoryx2 prefix {}): no status service answers",
            ipc.service_root,
            if ipc.iceoryx2_prefix.is_empty() {
                "default"
            } else {
                ipc.iceoryx2_prefix.as_str()
            }
        );
    };
    if let Some(addr) = args.prometheus {
        return serve_prometheus(addr, &mut reader, snapshot);
    }
    // The first read: every service there delivers its document within a second.
    let deadline = Instant::now() + READ_WAIT;
    loop {
        reader.poll();
        // No status service at all: nothing runs under this root.
        if reader.readers.is_empty() || reader.complete() || Instant::now() >= deadline {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let status = snapshot(&reader);
    // A status service that exists but cannot be read is not "no counters yet".
    let say_refused = |reader: &StatusReader| {
        for (role, why) in &reader.refused {
            eprintln!("fitroom status: cannot read the {role}'s status: {why}");
        }
    };
    if !status.running {
        // Scripts get a document either way: `"running": false`, no launcher, no counters.
        if args.json {
            let text = serde_json::to_string_pretty(&status).context("cannot serialise")?;
            println!("{text}");
        }
        if reader.refused.is_empty() {
            no_kiosk();
        } else {
            say_refused(&reader);
        }
        return Ok(ExitCode::FAILURE);
    }
    let stop = stop_flag()?;
    let tty = std::io::stdout().is_terminal();
    let mut status = status;
    loop {
        let mut out = std::io::stdout().lock();
        if args.json {
            let text = serde_json::to_string_pretty(&status).context("cannot serialise")?;
            writeln!(out, "{text}").context("cannot write stdout")?;
        } else {
            if args.watch && tty {
                write!(out, "\x1b[2J\x1b[H").context("cannot write stdout")?;
            }
            write_text(&mut out, &status).context("cannot write stdout")?;
            if args.watch && !tty {
                writeln!(out).context("cannot write stdout")?;
            }
        }
        out.flush().context("cannot write stdout")?;
        drop(out);
        say_refused(&reader);
        if !args.watch {
            return Ok(if reader.refused.is_empty() {
                ExitCode::SUCCESS
            } else {
                ExitCode::FAILURE
            });
        }
        let next = Instant::now() + Duration::from_secs(1);
        while Instant::now() < next {
            if stop.load(Ordering::Relaxed) {
                return Ok(ExitCode::SUCCESS);
            }
            reader.poll();
            std::thread::sleep(Duration::from_millis(50));
        }
        status = snapshot(&reader);
    }
}

/// Set by SIGTERM or SIGINT.
pub(crate) fn stop_flag() -> anyhow::Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        signal_hook::flag::register(signal, Arc::clone(&stop))
            .context("cannot install the signal handlers")?;
    }
    Ok(stop)
}

/// Serves `GET /metrics` at `addr` until SIGTERM/SIGINT, refreshing the counters from
/// the status services every 200 ms.
fn serve_prometheus(
    addr: SocketAddr,
    reader: &mut StatusReader,
    snapshot: impl Fn(&StatusReader) -> KioskStatus,
) -> anyhow::Result<ExitCode> {
    let listener =
        TcpListener::bind(addr).with_context(|| format!("cannot listen on --prometheus {addr}"))?;
    listener
        .set_nonblocking(true)
        .context("cannot make the listener non-blocking")?;
    let stop = stop_flag()?;
    let metrics = Arc::new(Mutex::new(String::new()));
    eprintln!("fitroom status: serving Prometheus metrics on http://{addr}/metrics");
    let mut last_refresh: Option<Instant> = None;
    let active = Arc::new(AtomicUsize::new(0));
    let mut accept_failing: Option<std::io::ErrorKind> = None;
    while !stop.load(Ordering::Relaxed) {
        if last_refresh.is_none_or(|t| t.elapsed() >= Duration::from_millis(200)) {
            last_refresh = Some(Instant::now());
            reader.poll();
            let text = prometheus_text(&snapshot(reader));
            *metrics.lock().unwrap_or_else(|e| e.into_inner()) = text;
        }
        match listener.accept() {
            Ok((stream, _)) => {
                accept_failing = None;
                // At the cap, the connection is closed at once: its descriptor is back
                // before the next accept, and the ones being served finish in time.
                if active.load(Ordering::Relaxed) >= MAX_CONNECTIONS {
                    drop(stream);
                    continue;
                }
                active.fetch_add(1, Ordering::Relaxed);
                let metrics = Arc::clone(&metrics);
                let served = Arc::clone(&active);
                // One short-lived thread per request: a slow client never holds the loop.
                let spawned = std::thread::Builder::new()
                    .name("metrics".to_owned())
                    .spawn(move || {
                        respond(stream, &metrics);
                        served.fetch_sub(1, Ordering::Relaxed);
                    });
                if spawned.is_err() {
                    active.fetch_sub(1, Ordering::Relaxed);
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            // Every other accept error is temporary (EMFILE/ENFILE: out of descriptors,
            // ENOBUFS/ENOMEM, ECONNABORTED, EPROTO): said once, then retried after a pause.
            Err(e) => {
                if accept_failing.is_none() {
                    eprintln!(
                        "fitroom status: cannot accept a connection on {addr}: {e}; retrying (serving {} connections)",
                        active.load(Ordering::Relaxed)
                    );
                }
                accept_failing = Some(e.kind());
                std::thread::sleep(ACCEPT_BACKOFF);
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// Connections served at once at most; more are closed as they come.
pub const MAX_CONNECTIONS: usize = 32;

/// How long one connection may take, request and response: a client that dribbles its
/// request (or reads the response slowly) is cut off then.
pub const CONNECTION_DEADLINE: Duration = Duration::from_secs(5);

/// The pause after an accept that failed (EMFILE: out of descriptors).
const ACCEPT_BACKOFF: Duration = Duration::from_millis(100);

/// Bytes of a request head read at most.
const MAX_REQUEST_HEAD: usize = 8192;

/// Answers one HTTP/1.1 request: `GET /metrics` (200), another path (404), another
/// method (405); the connection is closed after it.
fn respond(mut stream: TcpStream, metrics: &Mutex<String>) {
    let deadline = Instant::now() + CONNECTION_DEADLINE;
    // What is left of the connection's time (at least a millisecond: zero means none).
    let left = || {
        deadline
            .saturating_duration_since(Instant::now())
            .max(Duration::from_millis(1))
    };
    let _ = stream.set_nonblocking(false);
    let mut head = Vec::new();
    let mut buf = [0u8; 1024];
    while !head.windows(4).any(|w| w == b"\r\n\r\n") && head.len() < MAX_REQUEST_HEAD {
        if Instant::now() >= deadline || stream.set_read_timeout(Some(left())).is_err() {
            return;
        }
        match stream.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => head.extend_from_slice(&buf[..n]),
        }
    }
    let _ = stream.set_write_timeout(Some(left()));
    let request_line = String::from_utf8_lossy(&head)
        .lines()
        .next()
        .unwrap_or_default()
        .to_owned();
    let mut parts = request_line.split_whitespace();
    let (method, path) = (parts.next().unwrap_or(""), parts.next().unwrap_or(""));
    let (status, content_type, body) = match (method, path) {
        ("GET", "/metrics") => (
            "200 OK",
            "text/plain; version=0.0.4; charset=utf-8",
            metrics.lock().unwrap_or_else(|e| e.into_inner()).clone(),
        ),
        ("GET", _) => (
            "404 Not Found",
            "text/plain; charset=utf-8",
            "only /metrics is served\n".to_owned(),
        ),
        _ => (
            "405 Method Not Allowed",
            "text/plain; charset=utf-8",
            "only GET is served\n".to_owned(),
        ),
    };
    let response = format!(
        "HTTP/1.1 {status}\r\nContent-Type: {content_type}\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    );
    let _ = stream.write_all(response.as_bytes());
    let _ = stream.flush();
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use fitroom_transport::status::ChildState;

    fn texts(now: u64) -> BTreeMap<String, String> {
        let mut launcher = Supervision::new();
        launcher.updated_unix_ms = now;
        launcher.children = vec![
            ChildState {
                role: "processor".to_owned(),
                pid: Some(11),
                up: true,
                restarts: 2,
                last_exit: Some("signal 9".to_owned()),
                last_exit_unix_ms: Some(now - 5000),
            },
            ChildState {
                role: "consumer".to_owned(),
                pid: None,
                up: false,
                restarts: 0,
                last_exit: Some("exit code 1".to_owned()),
                last_exit_unix_ms: Some(now),
            },
        ];
        let mut processor = ProcessCounters::new("processor");
        processor.pid = 11;
        processor.updated_unix_ms = now;
        processor.frames_in = 90;
        processor.rejects.insert("no_subject_pixels".to_owned(), 4);
        let mut old_consumer = ProcessCounters::new("consumer");
        old_consumer.pid = 12;
        old_consumer.updated_unix_ms = now - 10_000;
        old_consumer.last_window = Some(fitroom_transport::status::LastWindow {
            waist_girth_mm: Some(812.0),
            from_turn: vec!["waist_girth_mm".to_owned(), "chest_depth_mm".to_owned()],
            size_words: "t-shirt, men's M (chest 100 cm)".to_owned(),
            ..Default::default()
        });
        BTreeMap::from([
            (
                "launcher".to_owned(),
                serde_json::to_string(&launcher).unwrap(),
            ),
            (
                "processor".to_owned(),
                serde_json::to_string(&processor).unwrap(),
            ),
            (
                "consumer".to_owned(),
                serde_json::to_string(&old_consumer).unwrap(),
            ),
        ])
    }

    #[test]
    fn the_launcher_says_who_is_up_and_the_counters_are_the_running_process_s() {
        let now = 1_000_000;
        let s = assemble("k", "p_", &texts(now), now);
        assert!(s.running);
        let by_role = |r: &str| s.processes.iter().find(|p| p.role == r).unwrap();
        let processor = by_role("processor");
        assert!(processor.up);
        assert_eq!((processor.pid, processor.restarts), (Some(11), 2));
        let counters = processor.counters.as_ref().unwrap();
        assert_eq!((counters.frames_in, counters.restarts), (90, Some(2)));
        let consumer = by_role("consumer");
        assert!(!consumer.up);
        assert_eq!(consumer.last_exit.as_deref(), Some("exit code 1"));
        // Not supervised and no document: down.
        assert!(!by_role("producer").up);
        let mut text = Vec::new();
        write_text(&mut text, &s).unwrap();
        let text = String::from_utf8(text).unwrap();
        assert!(text.contains("no_subject_pixels=4"), "{text}");
        assert!(text.contains("last ended: exit code 1"), "{text}");
        assert!(
            text.contains("seen all round in the shopper's turn: waist, chest depth"),
            "{text}"
        );
        assert!(text.contains("waist 812 mm"), "{text}");
        let metrics = prometheus_text(&s);
        assert!(
            metrics.contains("fitroom_up{role=\"processor\"} 1"),
            "{metrics}"
        );
        assert!(metrics.contains("fitroom_restarts_total{role=\"processor\"} 2"));
        assert!(
            metrics.contains(
                "fitroom_rejects_total{role=\"processor\",reason=\"no_subject_pixels\"} 4"
            )
        );
        // A launcher that stopped publishing: nothing runs any more.
        let later = assemble("k", "p_", &texts(now), now + STALE_AFTER_MS + 1);
        assert!(!later.running, "{later:?}");
        assert!(prometheus_text(&later).contains("fitroom_kiosk_running 0"));
    }
}
