//! `fitroom bridge` on loopback (feature `bridge`): a real kiosk, the bridge listening on
//! `tcp/127.0.0.1:<free port>` with multicast scouting off, and a Zenoh subscriber in
//! this test connected to it. Every window the consumer writes as a line arrives on
//! `fitroom/<kiosk-id>/simulation-parameters` as exactly that line's bytes, in order,
//! none missing — also across a restart of the kiosk — and the bridge exits 0 on SIGTERM.
//!
//! ```text
//! cargo test --workspace --release --features fitroom/bridge --test zenoh_bridge
//! cargo test --workspace --release --features fitroom/bridge --test zenoh_bridge -- --ignored --nocapture   # latency
//! ```

#![cfg(feature = "bridge")]
#![allow(clippy::unwrap_used)]

use std::os::unix::process::CommandExt as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use fitroom_shared_types::frame::monotonic_now_ns;
use fitroom_shared_types::services::zenoh_parameters_key;
use zenoh::Wait as _;

mod support;

use support::*;

const KIOSK_ID: &str = "loopback-kiosk";

/// A kiosk script that emits windows quickly: one shopper who stays for 20 s at 60 fps
/// (a window of 30 frames every half second), then steps out for 10 frames, repeating.
fn fast_kiosk_config(dir: &Path, isolation: &Isolation, fps: u32) -> PathBuf {
    let path = dir.join("fitroom.toml");
    let text = format!(
        r#"
[source.synthetic]
fps = {fps}
mode = "cycle"
gap-frames = 10
repeat = true
[[source.synthetic.shoppers]]
sex = "female"
row = 3
frames = 1200
label = 1

[ipc]
service-root = "{}"
iceoryx2-prefix = "{}"
"#,
        isolation.root, isolation.prefix
    );
    std::fs::write(&path, text).unwrap();
    path
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// `fitroom bridge`, its stderr in a file (shown when the test fails); SIGKILLed when
/// dropped while still running.
struct Bridge {
    child: Child,
    log: PathBuf,
}

impl Bridge {
    fn start(isolation: &Isolation, port: u16, log: &Path) -> Self {
        let child = Command::new(env!("CARGO_BIN_EXE_fitroom"))
            .arg("bridge")
            .args(isolation.args())
            .args([
                "--kiosk-id",
                KIOSK_ID,
                "--no-multicast-scouting",
                "--listen",
            ])
            .arg(format!("tcp/127.0.0.1:{port}"))
            .env("RUST_LOG", "info")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(log).unwrap())
            .process_group(0)
            .spawn()
            .unwrap();
        Self {
            child,
            log: log.to_owned(),
        }
    }

    fn said(&self, what: &str) -> usize {
        std::fs::read_to_string(&self.log)
            .unwrap_or_default()
            .matches(what)
            .count()
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        if self.child.try_wait().ok().flatten().is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// What the test's subscriber received: the payload as text, the consumer's emission
/// stamp from the attachment and this process's `CLOCK_MONOTONIC` on arrival.
#[derive(Clone, Debug)]
struct Received {
    json: String,
    encoding: String,
    emitted_ns: u64,
    arrived_ns: u64,
}

/// A Zenoh peer connected to the bridge's endpoint only, subscribed to the kiosk's key.
fn subscribe(
    port: u16,
) -> (
    zenoh::Session,
    zenoh::pubsub::Subscriber<()>,
    Arc<Mutex<Vec<Received>>>,
) {
    let mut config = zenoh::Config::default();
    config.insert_json5("mode", r#""peer""#).unwrap();
    config
        .insert_json5("connect/endpoints", &format!(r#"["tcp/127.0.0.1:{port}"]"#))
        .unwrap();
    config.insert_json5("listen/endpoints", "[]").unwrap();
    config
        .insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    let session = zenoh::open(config).wait().unwrap();
    let received = Arc::new(Mutex::new(Vec::new()));
    let sink = received.clone();
    let subscriber = session
        .declare_subscriber(zenoh_parameters_key(KIOSK_ID).unwrap())
        .callback(move |sample| {
            let arrived_ns = monotonic_now_ns();
            let emitted_ns = sample
                .attachment()
                .and_then(|a| <[u8; 8]>::try_from(a.to_bytes().as_ref()).ok())
                .map_or(0, u64::from_le_bytes);
            sink.lock().unwrap().push(Received {
                json: sample.payload().try_to_string().unwrap().into_owned(),
                encoding: sample.encoding().to_string(),
                emitted_ns,
                arrived_ns,
            });
        })
        .wait()
        .unwrap();
    (session, subscriber, received)
}

/// The consumer's output file, line by line, as written.
fn raw_lines(path: &Path) -> Vec<String> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(str::to_owned)
        .collect()
}

fn stop(launcher: &mut Launcher) {
    signal(launcher.pid(), libc::SIGTERM);
    let status = launcher.wait(Duration::from_secs(20)).unwrap();
    assert!(status.success(), "the kiosk exited with {status}");
}

#[test]
fn every_window_of_the_consumer_arrives_on_zenoh_as_its_line_across_a_kiosk_restart() {
    let _slot = PipelineSlot::take();
    let tmp = tempfile::tempdir().unwrap();
    let isolation = Isolation::new("zenoh");
    let config = fast_kiosk_config(tmp.path(), &isolation, 60);
    let port = free_port();

    // The bridge first: it waits for the kiosk's service, which does not exist yet.
    let bridge_log = tmp.path().join("bridge.log");
    let _show_bridge = ShowOnFailure(bridge_log.clone());
    let mut bridge = Bridge::start(&isolation, port, &bridge_log);
    eventually(
        "the bridge waits for the kiosk",
        Duration::from_secs(60),
        || bridge.said("waiting for the kiosk") >= 1,
    );
    let (session, _subscriber, received) = subscribe(port);

    // Kiosk A, then kiosk B on the same service root and prefix (a kiosk restart).
    let mut expected = Vec::new();
    for (run, name) in ["a", "b"].iter().enumerate() {
        let output = tmp.path().join(format!("params-{name}.jsonl"));
        let log = tmp.path().join(format!("kiosk-{name}.log"));
        let _show = ShowOnFailure(log.clone());
        let mut kiosk =
            Launcher::start_with_stderr(&run_args(&config, &output), Stdio::null(), &log);
        eventually(
            "4 windows in the kiosk's output",
            Duration::from_secs(120),
            || raw_lines(&output).len() >= 4,
        );
        stop(&mut kiosk);
        expected.extend(raw_lines(&output));
        if run == 0 {
            // The bridge lets the service go once it has had no writer for a while, and
            // waits for the next kiosk to create it.
            eventually(
                "the bridge lets the old service go",
                Duration::from_secs(30),
                || bridge.said("waiting for the kiosk") >= 2,
            );
        }
    }
    eventually(
        "every window of both kiosks on the Zenoh subscriber",
        Duration::from_secs(30),
        || received.lock().unwrap().len() >= expected.len(),
    );
    let got = received.lock().unwrap().clone();
    let got_json: Vec<&str> = got.iter().map(|r| r.json.as_str()).collect();
    let want: Vec<&str> = expected.iter().map(String::as_str).collect();
    assert_eq!(
        got_json, want,
        "Zenoh payloads differ from the consumer's lines"
    );
    for r in &got {
        assert_eq!(r.encoding, "application/json");
        assert!(r.emitted_ns > 0, "no emission stamp in the attachment");
        // Each payload is a contract-3 object.
        let _: fitroom_shared_types::parameters::SimulationParametersJson =
            serde_json::from_str(&r.json).unwrap();
    }

    // SIGTERM: the bridge exits 0.
    signal(i32::try_from(bridge.child.id()).unwrap(), libc::SIGTERM);
    let deadline = std::time::Instant::now() + Duration::from_secs(20);
    let status = loop {
        if let Some(status) = bridge.child.try_wait().unwrap() {
            break status;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "the bridge ignored SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_eq!(status.code(), Some(0), "the bridge exited with {status}");
    assert!(bridge.said("bridge stopped") == 1);
    drop(session);
}

/// Loopback latency, consumer emits → Zenoh subscriber receives, over at least 60
/// windows (the attachment carries the consumer's `CLOCK_MONOTONIC` emission stamp; the
/// subscriber is on the same machine, so the clocks are one). Prints, asserts nothing
/// about time.
#[test]
#[ignore = "a measurement: run with --ignored --nocapture"]
fn loopback_latency_from_the_consumer_to_a_zenoh_subscriber() {
    const WINDOWS: usize = 60;
    let _slot = PipelineSlot::take();
    let tmp = tempfile::tempdir().unwrap();
    let isolation = Isolation::new("zlat");
    let config = fast_kiosk_config(tmp.path(), &isolation, 90);
    let port = free_port();
    let bridge_log = tmp.path().join("bridge.log");
    let _show_bridge = ShowOnFailure(bridge_log.clone());
    let bridge = Bridge::start(&isolation, port, &bridge_log);
    eventually(
        "the bridge waits for the kiosk",
        Duration::from_secs(60),
        || bridge.said("waiting for the kiosk") >= 1,
    );
    let (_session, _subscriber, received) = subscribe(port);
    let output = tmp.path().join("params.jsonl");
    let log = tmp.path().join("kiosk.log");
    let _show = ShowOnFailure(log.clone());
    let mut kiosk = Launcher::start_with_stderr(&run_args(&config, &output), Stdio::null(), &log);
    eventually("60 windows on Zenoh", Duration::from_secs(300), || {
        received.lock().unwrap().len() >= WINDOWS
    });
    stop(&mut kiosk);
    let got = received.lock().unwrap().clone();
    let lines = raw_lines(&output);
    assert!(got.len() <= lines.len());
    for (r, line) in got.iter().zip(&lines) {
        assert_eq!(&r.json, line);
    }
    let mut us: Vec<f64> = got
        .iter()
        .map(|r| r.arrived_ns.saturating_sub(r.emitted_ns) as f64 / 1000.0)
        .collect();
    us.sort_by(f64::total_cmp);
    let median = if us.len() % 2 == 1 {
        us[us.len() / 2]
    } else {
        f64::midpoint(us[us.len() / 2 - 1], us[us.len() / 2])
    };
    println!(
        "consumer emits -> Zenoh subscriber receives, loopback, {} windows: median {median:.0} µs, \
         min {:.0} µs, max {:.0} µs",
        us.len(),
        us[0],
        us[us.len() - 1]
    );
}

#[test]
fn a_kiosk_id_that_cannot_be_part_of_the_key_is_refused_with_a_clear_error() {
    let out = Command::new(env!("CARGO_BIN_EXE_fitroom"))
        .args(["bridge", "--kiosk-id", "store/7", "--no-multicast-scouting"])
        .env("NO_COLOR", "1")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(r#"--kiosk-id: kiosk id "store/7": '/' cannot be part of the Zenoh key"#),
        "{stderr}"
    );
}
