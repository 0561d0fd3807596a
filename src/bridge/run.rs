//! The two sides of `fitroom bridge` (feature `bridge`): the shared-memory side reads
//! contract 3 on the main thread, in the transport's WaitSet loop (so SIGTERM/SIGINT end
//! it, and only they), and hands each window to a bounded [`DropOldest`] queue; the
//! network side, on its own thread, takes them from the queue and puts them on Zenoh.
//! Zenoh's tokio runtime is Zenoh's own, behind its blocking `.wait()` API: nothing of
//! it leaks out of this file.
//!
//! The kiosk is never slowed down: the consumer's writer drops the oldest sample for a
//! full reader (the service's safe overflow) and the shared-memory side never waits for
//! the network. What is lost on the way is counted: windows iceoryx2 dropped (gaps in
//! the windows' numbers) and windows the network was too slow for (the queue's drops).

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context;
use fitroom_shared_types::SimulationParametersV2;
use fitroom_shared_types::services::IpcConfig;
use fitroom_transport::{
    Ended, Flow, HopReader, Ipc, ReaderRole, SIMULATION_PARAMETERS_V2, Transport, Wakers,
};
use zenoh::Wait as _;

use super::{BridgeArgs, DropOldest, Outgoing, WindowGaps, host_name, parameters_key};

/// How often a bridge without the service looks for it again.
const RETRY: Duration = Duration::from_millis(250);
/// How long the service may have no writer before the bridge lets it go and opens it
/// anew (the kiosk stopped; its next start creates the service afresh, with its own
/// settings).
const NO_WRITER_REOPEN: Duration = Duration::from_secs(2);
/// At most one warning about drops per this period.
const DROP_WARNING_PERIOD: Duration = Duration::from_secs(5);

/// What the two sides count.
#[derive(Debug, Default)]
struct Counters {
    windows_in: AtomicU64,
    published: AtomicU64,
    put_failures: AtomicU64,
}

pub(super) fn main(args: &BridgeArgs) -> anyhow::Result<()> {
    let ipc = ipc_of(args)?;
    let kiosk_id = match &args.kiosk_id {
        Some(id) => id.clone(),
        None => host_name().map_err(anyhow::Error::msg)?,
    };
    let key = parameters_key(&kiosk_id).map_err(anyhow::Error::msg)?;
    let config = zenoh_config(args)?;
    let session = zenoh::open(config)
        .wait()
        .map_err(|e| anyhow::anyhow!("cannot open the Zenoh session: {e}"))?;
    let publisher = session
        .declare_publisher(key.clone())
        .encoding(zenoh::bytes::Encoding::APPLICATION_JSON)
        // Zenoh waits when its own send queue is full; the wait is this thread's alone,
        // and the bounded queue in front of it drops (and counts) the oldest windows.
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .wait()
        .map_err(|e| anyhow::anyhow!("cannot declare the Zenoh publisher on {key}: {e}"))?;
    let capacity = usize::try_from(args.queue).unwrap_or(usize::MAX);
    let queue = Arc::new(DropOldest::<Outgoing>::new(capacity));
    let counters = Arc::new(Counters::default());
    tracing::info!(
        key,
        zenoh_id = %session.zid(),
        service = ipc.service_names().simulation_parameters(),
        "bridge started"
    );
    let network = {
        let queue = queue.clone();
        let counters = counters.clone();
        std::thread::Builder::new()
            .name("zenoh-publisher".to_owned())
            .spawn(move || publish_all(&publisher, &queue, &counters))
            .context("cannot start the bridge's network thread")?
    };
    let transport = Transport::<Ipc>::open(&ipc, "fitroom-bridge")?;
    let mut gaps = WindowGaps::default();
    let result = follow_the_kiosk(&transport, &queue, &counters, &mut gaps);
    // SIGTERM/SIGINT (or a failure): what is queued still goes out, for a bounded time.
    queue.close();
    let deadline = Instant::now() + Duration::from_secs(1);
    while !network.is_finished() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(10));
    }
    if network.is_finished() {
        let _ = network.join();
    }
    if let Err(e) = session.close().wait() {
        tracing::warn!("cannot close the Zenoh session: {e}");
    }
    tracing::info!(
        windows_in = counters.windows_in.load(Ordering::Relaxed),
        published = counters.published.load(Ordering::Relaxed),
        dropped_slow_network = queue.dropped(),
        missed_in_shared_memory = gaps.missed,
        put_failures = counters.put_failures.load(Ordering::Relaxed),
        "bridge stopped"
    );
    result
}

/// The kiosk's `[ipc]` from `--config` with `--service-root` / `--iceoryx2-prefix`.
fn ipc_of(args: &BridgeArgs) -> anyhow::Result<IpcConfig> {
    let ipc: IpcConfig =
        fitroom_shared_types::config_file::read_section(args.config.as_deref(), "ipc")?;
    args.ipc.apply(ipc)
}

/// Zenoh's configuration: `--zenoh-config` or Zenoh's defaults, with the command line's
/// keys put over it.
fn zenoh_config(args: &BridgeArgs) -> anyhow::Result<zenoh::Config> {
    let mut config = match &args.zenoh_config {
        Some(path) => zenoh::Config::from_file(path).map_err(|e| {
            anyhow::anyhow!(
                "--zenoh-config {}: not a Zenoh configuration: {e}",
                path.display()
            )
        })?,
        None => zenoh::Config::default(),
    };
    let mut set = |key: &str, value: String, what: &str| {
        config
            .insert_json5(key, &value)
            .map_err(|e| anyhow::anyhow!("{what} {value}: {e}"))
    };
    if let Some(mode) = &args.mode {
        set("mode", json_string(mode), "--mode")?;
    }
    if !args.connect.is_empty() {
        set(
            "connect/endpoints",
            json_strings(&args.connect),
            "--connect",
        )?;
    }
    if !args.listen.is_empty() {
        set("listen/endpoints", json_strings(&args.listen), "--listen")?;
    }
    if args.no_multicast_scouting {
        set(
            "scouting/multicast/enabled",
            "false".to_owned(),
            "--no-multicast-scouting",
        )?;
    }
    Ok(config)
}

fn json_string(s: &str) -> String {
    serde_json::Value::String(s.to_owned()).to_string()
}

fn json_strings(items: &[String]) -> String {
    serde_json::Value::from(items.to_vec()).to_string()
}

/// The network side: every queued window, in order, as one Zenoh sample; its attachment
/// is the consumer's emission stamp (8 bytes, little-endian `u64`).
fn publish_all(
    publisher: &zenoh::pubsub::Publisher<'static>,
    queue: &DropOldest<Outgoing>,
    counters: &Counters,
) {
    let mut last_failure_logged: Option<Instant> = None;
    loop {
        let Some(window) = queue.pop(Duration::from_millis(500)) else {
            if queue.is_closed() {
                return;
            }
            continue;
        };
        let put = publisher
            .put(window.json)
            .attachment(window.emitted_monotonic_ns.to_le_bytes().to_vec())
            .wait();
        match put {
            Ok(()) => {
                counters.published.fetch_add(1, Ordering::Relaxed);
            }
            Err(e) => {
                let failures = counters.put_failures.fetch_add(1, Ordering::Relaxed) + 1;
                if last_failure_logged.is_none_or(|t| t.elapsed() >= DROP_WARNING_PERIOD) {
                    tracing::warn!(failures, "cannot publish a window on Zenoh: {e}");
                    last_failure_logged = Some(Instant::now());
                }
            }
        }
    }
}

/// The shared-memory side, until SIGTERM/SIGINT: opens the kiosk's parameters service
/// (waiting while it does not exist), follows it, and opens it anew when the kiosk went
/// away and came back.
fn follow_the_kiosk(
    transport: &Transport<Ipc>,
    queue: &DropOldest<Outgoing>,
    counters: &Counters,
    gaps: &mut WindowGaps,
) -> anyhow::Result<()> {
    let mut waiting_said = false;
    let mut last_error: Option<String> = None;
    let mut last_forwarded: Option<(u64, u64, u32)> = None;
    loop {
        match transport.reader(SIMULATION_PARAMETERS_V2, ReaderRole::Simulator) {
            Ok(reader) => {
                tracing::info!(service = reader.service_name(), "following the kiosk");
                waiting_said = false;
                last_error = None;
                let ended = follow(
                    transport,
                    &reader,
                    queue,
                    counters,
                    gaps,
                    &mut last_forwarded,
                )?;
                if ended == Ended::Terminated {
                    return Ok(());
                }
                tracing::info!(
                    service = reader.service_name(),
                    "the kiosk's parameters have had no writer for {NO_WRITER_REOPEN:?}: \
                     letting the service go and waiting for the kiosk to create it again"
                );
            }
            Err(e) if e.is_missing_service() => {
                if !waiting_said {
                    tracing::info!(
                        service = transport.names().simulation_parameters(),
                        "waiting for the kiosk (the service does not exist yet)"
                    );
                    waiting_said = true;
                }
            }
            Err(e) => {
                // A service of another type, or a half-created one: said once per cause,
                // and tried again (the kiosk's own repair or restart may fix it).
                let said = e.to_string();
                if last_error.as_deref() != Some(said.as_str()) {
                    tracing::warn!("{said}; trying again every {RETRY:?}");
                    last_error = Some(said);
                }
            }
        }
        if pause(RETRY)? == Ended::Terminated {
            return Ok(());
        }
    }
}

/// Waits `period`, unless SIGTERM/SIGINT comes first.
fn pause(period: Duration) -> anyhow::Result<Ended> {
    let mut wakers = Wakers::<Ipc>::new();
    let tick = wakers.every(period);
    wakers.run(|wake| {
        Ok::<_, anyhow::Error>(if wake.fired(tick) {
            Flow::Stop
        } else {
            Flow::Continue
        })
    })
}

/// Follows one opening of the service: every window received goes to the queue.
/// Returns [`Ended::Stopped`] when the service has had no writer for
/// [`NO_WRITER_REOPEN`].
fn follow(
    transport: &Transport<Ipc>,
    reader: &HopReader<Ipc, SimulationParametersV2, ()>,
    queue: &DropOldest<Outgoing>,
    counters: &Counters,
    gaps: &mut WindowGaps,
    last_forwarded: &mut Option<(u64, u64, u32)>,
) -> anyhow::Result<Ended> {
    let mut wakers = Wakers::<Ipc>::new();
    wakers.listen(reader, None);
    let check = wakers.every(Duration::from_secs(1));
    let mut without_writer_since: Option<Instant> = None;
    let mut drops_said = (0u64, None::<Instant>);
    let ended = wakers.run(|wake| {
        loop {
            let taken = reader.take(|(), p: &SimulationParametersV2| {
                let key = (p.emitted_monotonic_ns, p.session, p.window);
                (key, p.to_json_line())
            });
            let ((emitted, session, window), json) = match taken {
                Ok(Some(t)) => t,
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!("{e}");
                    break;
                }
            };
            // The history of a service opened anew may repeat the last window forwarded.
            if *last_forwarded == Some((emitted, session, window)) {
                continue;
            }
            *last_forwarded = Some((emitted, session, window));
            counters.windows_in.fetch_add(1, Ordering::Relaxed);
            let missed = gaps.observe(session, window);
            if missed > 0 {
                tracing::warn!(
                    session,
                    window,
                    missed,
                    total_missed = gaps.missed,
                    "windows never reached the bridge (dropped in shared memory)"
                );
            }
            queue.push(Outgoing {
                json,
                emitted_monotonic_ns: emitted,
            });
        }
        let dropped = queue.dropped();
        if dropped > drops_said.0
            && drops_said
                .1
                .is_none_or(|t| t.elapsed() >= DROP_WARNING_PERIOD)
        {
            tracing::warn!(
                dropped = dropped - drops_said.0,
                total_dropped = dropped,
                "the network is slower than the kiosk: the oldest waiting windows were dropped"
            );
            drops_said = (dropped, Some(Instant::now()));
        }
        if wake.fired(check) {
            let writers = transport
                .ports_of(SIMULATION_PARAMETERS_V2)
                .ok()
                .flatten()
                .map_or(0, |p| p.writers);
            if writers > 0 {
                without_writer_since = None;
            } else {
                let since = *without_writer_since.get_or_insert_with(Instant::now);
                if since.elapsed() >= NO_WRITER_REOPEN {
                    return Ok::<_, anyhow::Error>(Flow::Stop);
                }
            }
        }
        Ok(Flow::Continue)
    })?;
    Ok(ended)
}
