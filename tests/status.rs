//! `fitroom status` against a real kiosk: every process up with frames flowing and a
//! window emitted, a SIGKILLed processor restarted and counted, a stopped kiosk reported
//! as none (exit 1), and the Prometheus endpoint serving the same counters. Each test
//! runs its kiosk in its own service root and iceoryx2 prefix and stops what it started.

#![allow(clippy::unwrap_used)]

use std::io::{Read as _, Write as _};
use std::process::{Child, Command, Output, Stdio};
use std::time::Duration;

use serde_json::Value;

mod support;

use support::*;

/// `fitroom status ARGS` for this test's kiosk, its output captured.
fn status(isolation: &Isolation, extra: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fitroom"))
        .arg("status")
        .args(isolation.args())
        .args(extra)
        .stdin(Stdio::null())
        .output()
        .unwrap()
}

/// `fitroom status --json`, parsed; `None` when it did not exit 0.
fn status_json(isolation: &Isolation) -> Option<Value> {
    let out = status(isolation, &["--json"]);
    out.status
        .success()
        .then(|| serde_json::from_slice(&out.stdout).unwrap())
}

fn process<'a>(s: &'a Value, role: &str) -> &'a Value {
    s["processes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["role"] == role)
        .unwrap()
}

fn counter(s: &Value, role: &str, key: &str) -> u64 {
    process(s, role)["counters"][key].as_u64().unwrap_or(0)
}

/// Every process up, each with frames in and out, and a window emitted.
fn all_up_with_a_window(s: &Value) -> bool {
    ["producer", "processor", "consumer"].iter().all(|r| {
        process(s, r)["up"] == true
            && counter(s, r, "frames_in") > 0
            && counter(s, r, "frames_out") > 0
    }) && counter(s, "consumer", "windows_emitted") > 0
}

/// Waits until `fitroom status --json` satisfies `f`; returns that document.
fn status_until(isolation: &Isolation, what: &str, f: impl Fn(&Value) -> bool) -> Value {
    let mut found = None;
    eventually(what, Duration::from_secs(60), || {
        found = status_json(isolation).filter(|s| f(s));
        found.is_some()
    });
    found.unwrap()
}

/// A started kiosk with its log shown only on failure. Fields drop in order: the
/// launcher stops first, then its log is shown (on failure), then the directory goes.
struct Kiosk {
    launcher: Launcher,
    _show: ShowOnFailure,
    _tmp: tempfile::TempDir,
}

fn start_kiosk(isolation: &Isolation) -> Kiosk {
    let tmp = tempfile::tempdir().unwrap();
    let config = kiosk_config(tmp.path(), isolation);
    let output = tmp.path().join("parameters.jsonl");
    let log = tmp.path().join("launcher.log");
    let show = ShowOnFailure(log.clone());
    let launcher = Launcher::start_with_stderr(&run_args(&config, &output), Stdio::null(), &log);
    Kiosk {
        launcher,
        _show: show,
        _tmp: tmp,
    }
}

#[test]
fn status_shows_a_running_kiosk_a_killed_processor_coming_back_and_no_kiosk_after_it_stops() {
    let _slot = PipelineSlot::take();
    let isolation = Isolation::new("status");
    let mut kiosk = start_kiosk(&isolation);

    let first = status_until(
        &isolation,
        "all three processes up with frames and a window",
        all_up_with_a_window,
    );
    assert_eq!(first["format"], "fitroom-status");
    assert_eq!(first["running"], true);
    assert_eq!(first["service_root"], isolation.root.as_str());
    let frames = counter(&first, "processor", "frames_in");
    status_until(&isolation, "the processor's frames increasing", |s| {
        counter(s, "processor", "frames_in") > frames
    });
    // The one-screen view names every process.
    let text = String::from_utf8(status(&isolation, &[]).stdout).unwrap();
    for role in ["producer", "processor", "consumer", "last window"] {
        assert!(text.contains(role), "{text}");
    }
    // The size in a shop assistant's words, the girths beside the height (issue 25).
    assert!(text.contains("size to try: t-shirt, "), "{text}");
    assert!(text.contains(", chest "), "{text}");

    let old = process(&first, "processor");
    let pid = i32::try_from(old["pid"].as_u64().unwrap()).unwrap();
    assert_eq!(isolation.pids("processor"), vec![pid]);
    signal(pid, libc::SIGKILL);
    let back = status_until(&isolation, "the processor restarted and counting", |s| {
        let p = process(s, "processor");
        p["up"] == true
            && p["restarts"].as_u64() >= Some(1)
            && p["pid"].as_i64() != Some(i64::from(pid))
            && counter(s, "processor", "frames_in") > 0
    });
    assert_eq!(process(&back, "processor")["last_exit"], "signal 9");
    assert_eq!(
        process(&back, "processor")["counters"]["restarts"].as_u64(),
        process(&back, "processor")["restarts"].as_u64()
    );

    signal(kiosk.launcher.pid(), libc::SIGTERM);
    assert!(
        kiosk.launcher.wait(Duration::from_secs(10)).is_some(),
        "the kiosk did not stop"
    );
    let out = status(&isolation, &[]);
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert!(stderr.contains("no kiosk runs"), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
}

#[test]
fn status_json_without_a_kiosk_prints_a_document_that_says_so() {
    // Scripts parse stdout: before, it was empty.
    let isolation = Isolation::new("nokiosk");
    let out = status(&isolation, &["--json"]);
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    let doc: Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{e}: {:?}", String::from_utf8_lossy(&out.stdout)));
    assert_eq!(doc["running"], Value::Bool(false), "{doc}");
    assert_eq!(doc["format"], "fitroom-status", "{doc}");
    assert_eq!(doc["service_root"], isolation.root.as_str(), "{doc}");
    assert!(doc["launcher"].is_null(), "{doc}");
}

/// `fitroom status --prometheus ADDR`, stopped (SIGTERM, then SIGKILL) when dropped; its
/// stderr shown only on failure.
struct Exporter {
    child: Child,
    stderr: tempfile::NamedTempFile,
}

impl Drop for Exporter {
    fn drop(&mut self) {
        if let Ok(pid) = i32::try_from(self.child.id()) {
            signal(pid, libc::SIGTERM);
        }
        let deadline = std::time::Instant::now() + Duration::from_secs(3);
        while self.child.try_wait().ok().flatten().is_none() {
            if std::time::Instant::now() >= deadline {
                let _ = self.child.kill();
                let _ = self.child.wait();
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        if std::thread::panicking() {
            let text = std::fs::read_to_string(self.stderr.path()).unwrap_or_default();
            eprintln!("---- fitroom status --prometheus ----\n{text}---- end ----");
        }
    }
}

/// The body of `GET path` at `addr` (HTTP/1.1, connection closed by the server), or
/// `None` while nothing listens there.
fn get(addr: &str, path: &str) -> Option<(String, String)> {
    let mut stream = std::net::TcpStream::connect(addr).ok()?;
    stream
        .set_read_timeout(Some(Duration::from_secs(5)))
        .unwrap();
    write!(stream, "GET {path} HTTP/1.1\r\nHost: {addr}\r\n\r\n").ok()?;
    let mut response = String::new();
    stream.read_to_string(&mut response).ok()?;
    let (head, body) = response.split_once("\r\n\r\n")?;
    Some((head.lines().next()?.to_owned(), body.to_owned()))
}

/// The value of the sample `name` (with its labels, as written) in a Prometheus text.
fn sample(metrics: &str, name: &str) -> Option<f64> {
    metrics
        .lines()
        .find_map(|l| l.strip_prefix(name)?.strip_prefix(' ')?.parse().ok())
}

#[test]
fn the_prometheus_endpoint_serves_the_same_counters() {
    let _slot = PipelineSlot::take();
    let isolation = Isolation::new("promet");
    let _kiosk = start_kiosk(&isolation);
    let before = status_until(
        &isolation,
        "all three processes up with frames and a window",
        all_up_with_a_window,
    );
    // A free port: the OS picks one, released for the exporter.
    let addr = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        l.local_addr().unwrap().to_string()
    };
    let stderr = tempfile::NamedTempFile::new().unwrap();
    let _exporter = Exporter {
        child: Command::new(env!("CARGO_BIN_EXE_fitroom"))
            .arg("status")
            .args(isolation.args())
            .args(["--prometheus", &addr])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(stderr.reopen().unwrap())
            .spawn()
            .unwrap(),
        stderr,
    };
    let mut metrics = String::new();
    eventually(
        "the endpoint serving every process's counters",
        Duration::from_secs(30),
        || match get(&addr, "/metrics") {
            Some((status, body)) if status.contains("200") => {
                metrics = body;
                ["producer", "processor", "consumer"].iter().all(|role| {
                    let name = format!("fitroom_frames_in_total{{role=\"{role}\"}}");
                    sample(&metrics, &name).is_some()
                })
            }
            _ => false,
        },
    );
    let after = status_json(&isolation).unwrap();
    assert_eq!(sample(&metrics, "fitroom_kiosk_running"), Some(1.0));
    for role in ["producer", "processor", "consumer"] {
        let up = format!("fitroom_up{{role=\"{role}\"}}");
        assert_eq!(sample(&metrics, &up), Some(1.0), "{metrics}");
        // The counters between two `--json` reads taken before and after.
        let name = format!("fitroom_frames_in_total{{role=\"{role}\"}}");
        let served = sample(&metrics, &name).unwrap();
        let (low, high) = (
            counter(&before, role, "frames_in") as f64,
            counter(&after, role, "frames_in") as f64,
        );
        assert!(
            low <= served && served <= high,
            "{name} {served} not in {low}..={high}"
        );
        let restarts = format!("fitroom_restarts_total{{role=\"{role}\"}}");
        assert_eq!(
            sample(&metrics, &restarts),
            process(&after, role)["restarts"].as_f64(),
            "{metrics}"
        );
    }
    let windows = sample(&metrics, "fitroom_windows_emitted_total{role=\"consumer\"}").unwrap();
    assert!(windows >= counter(&before, "consumer", "windows_emitted") as f64);
    assert!(metrics.contains("fitroom_latency_microseconds{role=\"processor\",hop=\"capture_to_measurement\",quantile=\"0.99\"}"), "{metrics}");
    let (status, _) = get(&addr, "/other").unwrap();
    assert!(status.contains("404"), "{status}");
}
