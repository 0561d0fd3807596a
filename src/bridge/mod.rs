//! `fitroom bridge`: contract 3 beyond one PC. A separate process beside the kiosk that
//! reads the kiosk's `<root>/simulation-parameters` as any simulator does (through the
//! transport, asking for nothing but the payload type) and publishes each window, as the
//! contract-3 JSON object the consumer writes as a line
//! ([`SimulationParametersV2::to_json_line`], the one owner of that serialisation), on the
//! Eclipse Zenoh key `fitroom/<kiosk-id>/simulation-parameters` (docs/contracts.md,
//! "Contract 3 over Zenoh").
//!
//! Zenoh is compiled in only with the cargo feature `bridge` (off by default: neither
//! `cargo run --release` nor `cargo test --workspace --release` builds it). Without it,
//! `fitroom bridge` exits 1 with one line saying how to build it.
//!
//! This module holds the arguments and the pure parts (the key, the bounded queue between
//! the shared-memory side and the network, the count of windows iceoryx2 dropped); the
//! two sides are in `run.rs`.
//!
//! [`SimulationParametersV2::to_json_line`]: fitroom_shared_types::SimulationParametersV2::to_json_line

// Without the feature only the arguments and the refusal are used.
#![cfg_attr(not(feature = "bridge"), allow(dead_code))]

#[cfg(feature = "bridge")]
mod run;

use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::{Condvar, Mutex};
use std::time::Duration;

use fitroom_transport::cli::IpcArgs;

/// What `fitroom bridge` says when it was built without Zenoh.
pub const WITHOUT_FEATURE: &str =
    "built without the `bridge` feature: cargo install --path . --features bridge";

/// Options of `fitroom bridge`.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct BridgeArgs {
    /// The kiosk's configuration file: only its `[ipc]` is read (service root and
    /// iceoryx2 prefix, which must be the kiosk's).
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[command(flatten)]
    pub ipc: IpcArgs,
    /// The kiosk's id in the Zenoh key `fitroom/<KIOSK_ID>/simulation-parameters`:
    /// letters, digits, `-`, `_` and `.` only (default: this machine's host name, any other character as `-`).
    #[arg(long, value_name = "KIOSK_ID")]
    pub kiosk_id: Option<String>,
    /// Zenoh's own configuration file (JSON5, Zenoh's format: mode, endpoints,
    /// scouting, TLS, access control ...). Without it Zenoh's defaults: peer mode,
    /// multicast scouting on the LAN. `--mode`, `--connect`, `--listen` and
    /// `--no-multicast-scouting` override its keys.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// Zenoh mode: `peer` (the default: talks to other peers directly, found by
    /// scouting or `--connect`) or `client` (talks only through the router(s) given by
    /// `--connect`).
    #[arg(long, value_parser = ["peer", "client"])]
    pub mode: Option<String>,
    /// A Zenoh endpoint to connect to, e.g. `tcp/192.168.1.20:7447` (a subscriber's
    /// or a router's listen endpoint); repeatable.
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// A Zenoh endpoint to listen on for subscribers to connect to, e.g.
    /// `tcp/0.0.0.0:7447`; repeatable. Only TCP is compiled in.
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Turns Zenoh's multicast scouting off (it finds peers on the LAN by UDP
    /// multicast): then only `--connect` / `--listen` link the bridge to others.
    #[arg(long)]
    pub no_multicast_scouting: bool,
    /// Windows waiting for the network at most: when Zenoh cannot send as fast as the
    /// kiosk emits, the oldest waiting window is dropped (counted and logged). The kiosk
    /// is never slowed down.
    #[arg(long, default_value_t = 16, value_parser = clap::value_parser!(u64).range(1..=4096))]
    pub queue: u64,
}

/// `fitroom bridge`: runs until SIGTERM/SIGINT (exit 0).
pub fn main(args: &BridgeArgs) -> anyhow::Result<()> {
    #[cfg(feature = "bridge")]
    {
        run::main(args)
    }
    #[cfg(not(feature = "bridge"))]
    {
        let _ = args;
        anyhow::bail!("{WITHOUT_FEATURE}")
    }
}

/// The Zenoh key of a kiosk's parameters (its form is a wire fact: shared-types').
pub fn parameters_key(kiosk_id: &str) -> Result<String, String> {
    fitroom_shared_types::services::zenoh_parameters_key(kiosk_id)
        .map_err(|e| format!("--kiosk-id: {e}"))
}

/// The default kiosk id: this machine's host name, made a valid key chunk.
pub fn host_name() -> Result<String, String> {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| kiosk_id_of_host(s.trim()))
        .map_err(|e| format!("cannot read the host name ({e}): give --kiosk-id"))
}

/// A host name as a kiosk id: Linux allows any byte in a host name, a Zenoh key chunk of
/// contract 3 only letters, digits, '-', '_' and '.', so every other character becomes
/// '-' (an empty name becomes `kiosk`).
#[must_use]
pub fn kiosk_id_of_host(host: &str) -> String {
    if host.is_empty() {
        return "kiosk".to_owned();
    }
    host.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') {
                c
            } else {
                '-'
            }
        })
        .collect()
}

/// One window on its way to the network: the JSON line and the consumer's emission stamp.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Outgoing {
    pub json: String,
    /// `CLOCK_MONOTONIC` when the consumer sent the window (the sample's
    /// `emitted_monotonic_ns`).
    pub emitted_monotonic_ns: u64,
}

/// The bounded queue between the shared-memory side and the network: pushing never
/// waits; when it is full the oldest entry goes (and is counted).
#[derive(Debug)]
pub struct DropOldest<T> {
    state: Mutex<QueueState<T>>,
    ready: Condvar,
    capacity: usize,
}

#[derive(Debug)]
struct QueueState<T> {
    items: VecDeque<T>,
    closed: bool,
    dropped: u64,
}

impl<T> DropOldest<T> {
    #[must_use]
    pub fn new(capacity: usize) -> Self {
        Self {
            state: Mutex::new(QueueState {
                items: VecDeque::with_capacity(capacity.max(1)),
                closed: false,
                dropped: 0,
            }),
            ready: Condvar::new(),
            capacity: capacity.max(1),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, QueueState<T>> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Queues `item`; returns whether an older one was dropped to make room.
    pub fn push(&self, item: T) -> bool {
        let mut state = self.lock();
        let dropped = state.items.len() >= self.capacity;
        if dropped {
            state.items.pop_front();
            state.dropped += 1;
        }
        state.items.push_back(item);
        drop(state);
        self.ready.notify_one();
        dropped
    }

    /// The oldest entry, waiting at most `timeout` for one; `None` when there was none
    /// in time, or the queue is closed and empty.
    pub fn pop(&self, timeout: Duration) -> Option<T> {
        let state = self.lock();
        let (mut state, _) = self
            .ready
            .wait_timeout_while(state, timeout, |s| s.items.is_empty() && !s.closed)
            .unwrap_or_else(|e| e.into_inner());
        state.items.pop_front()
    }

    /// No more pushes: `pop` returns what is left, then `None` at once.
    pub fn close(&self) {
        self.lock().closed = true;
        self.ready.notify_all();
    }

    #[must_use]
    pub fn is_closed(&self) -> bool {
        self.lock().closed
    }

    /// Entries dropped so far because the queue was full.
    #[must_use]
    pub fn dropped(&self) -> u64 {
        self.lock().dropped
    }
}

/// Counts the windows that never reached this reader (iceoryx2 dropped them for a full
/// queue, or they were sent while it was re-opening the service), from the windows'
/// numbers: within a session `window.index` counts 1, 2, 3, ...
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct WindowGaps {
    last: Option<(u64, u32)>,
    pub missed: u64,
}

impl WindowGaps {
    /// Notes the window `(session, index)`; returns how many windows were missed before
    /// it. The first window seen, and the first of a session numbered below the last
    /// (a restarted consumer without an output file counts sessions from 1 again), count
    /// nothing: what came before them is unknown.
    pub fn observe(&mut self, session: u64, index: u32) -> u64 {
        let missed = match self.last {
            Some((s, i)) if s == session => u64::from(index.saturating_sub(i).saturating_sub(1)),
            Some((s, _)) if session > s => u64::from(index.saturating_sub(1)),
            _ => 0,
        };
        self.last = Some((session, index));
        self.missed += missed;
        missed
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn a_bad_kiosk_id_is_named_as_the_option() {
        assert_eq!(
            parameters_key("k1").unwrap(),
            "fitroom/k1/simulation-parameters"
        );
        let said = parameters_key("a/b").unwrap_err();
        assert!(
            said.starts_with("--kiosk-id: kiosk id \"a/b\": '/'"),
            "{said}"
        );
    }

    #[test]
    fn any_host_name_gives_a_valid_kiosk_id() {
        for (host, id) in [
            ("kiosk-7.shop", "kiosk-7.shop"),
            ("Kasse 3/Süd", "Kasse-3-S-d"),
            ("a*b>c", "a-b-c"),
            ("", "kiosk"),
        ] {
            assert_eq!(kiosk_id_of_host(host), id);
            assert!(parameters_key(id).is_ok(), "{id:?}");
        }
        let here = host_name().unwrap();
        assert!(parameters_key(&here).is_ok(), "{here:?}");
    }

    #[test]
    fn a_full_queue_drops_the_oldest_and_counts_it() {
        let q = DropOldest::new(2);
        assert!(!q.push(1));
        assert!(!q.push(2));
        assert!(q.push(3), "the third push must drop one");
        assert_eq!(q.dropped(), 1);
        assert_eq!(q.pop(Duration::ZERO), Some(2));
        assert_eq!(q.pop(Duration::ZERO), Some(3));
        assert_eq!(q.pop(Duration::ZERO), None);
        q.push(4);
        q.close();
        assert!(q.is_closed());
        assert_eq!(
            q.pop(Duration::from_secs(60)),
            Some(4),
            "what is left comes out"
        );
        // Closed and empty: returns at once (a hang here would hang the test).
        assert_eq!(q.pop(Duration::from_secs(3600)), None);
    }

    #[test]
    fn a_pop_waits_for_a_push_from_another_thread() {
        let q = std::sync::Arc::new(DropOldest::new(4));
        let writer = {
            let q = q.clone();
            std::thread::spawn(move || q.push(7))
        };
        assert_eq!(q.pop(Duration::from_secs(3600)), Some(7));
        writer.join().unwrap();
    }

    #[test]
    fn gaps_in_the_window_numbers_are_counted() {
        let mut g = WindowGaps::default();
        assert_eq!(g.observe(3, 5), 0, "the first window seen counts nothing");
        assert_eq!(g.observe(3, 6), 0);
        assert_eq!(g.observe(3, 9), 2);
        assert_eq!(g.observe(4, 1), 0, "a new session from its first window");
        assert_eq!(
            g.observe(5, 3),
            2,
            "a new session seen from its third window"
        );
        assert_eq!(g.observe(1, 4), 0, "a restarted consumer numbering from 1");
        assert_eq!(
            g.observe(1, 4),
            0,
            "the same window again (history) is no gap"
        );
        assert_eq!(g.missed, 4);
    }
}
