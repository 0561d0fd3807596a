//! The Python side of the contracts, tested: a kiosk with `source.kind = "external"` is
//! fed by `examples/python/capture.py` from a contract-2 recording made by
//! `fitroom record`, `examples/python/simulator.py` reads the parameters, and the windows
//! it prints equal `fitroom replay` of the same recording.
//!
//! The Python programs run in a venv with the pinned bindings
//! (`examples/python/requirements.txt`); `.ci/run` makes it and exports its directory as
//! `FITROOM_PYTHON_VENV`. Without it the test fails in CI (`CI=true`) and is skipped,
//! saying so, elsewhere.

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use fitroom_shared_types::parameters::SimulationParametersJson;

mod support;

use support::*;

const VENV: &str = "FITROOM_PYTHON_VENV";

/// The venv's Python, or `None` (skip) outside CI when the venv is not there.
fn venv_python() -> Option<PathBuf> {
    let in_ci = std::env::var("CI").is_ok_and(|v| v == "true");
    let Some(venv) = std::env::var_os(VENV) else {
        assert!(
            !in_ci,
            "{VENV} is not set: .ci/run makes the Python venv with the pinned iceoryx2 \
             bindings and exports it; run the tests through .ci/run"
        );
        eprintln!(
            "skipped: {VENV} is not set (a venv with `pip install -r examples/python/requirements.txt`; .ci/run makes one)"
        );
        return None;
    };
    let python = Path::new(&venv).join("bin/python");
    assert!(
        python.is_file(),
        "{VENV}={} has no bin/python",
        python.display()
    );
    Some(python)
}

fn examples() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/python")
}

/// A Python program of the examples, killed when the guard drops; its stderr is kept in
/// a file and shown only when the test fails.
struct Script {
    child: Child,
    _show: ShowOnFailure,
}

impl Script {
    fn start(python: &Path, script: &str, args: &[String], stderr: &Path, stdout: Stdio) -> Self {
        let child = Command::new(python)
            .arg(examples().join(script))
            .args(args)
            .current_dir(examples())
            .stdin(Stdio::null())
            .stdout(stdout)
            .stderr(std::fs::File::create(stderr).unwrap())
            .spawn()
            .unwrap();
        Self {
            child,
            _show: ShowOnFailure(stderr.to_owned()),
        }
    }

    fn wait(&mut self, what: &str, timeout: Duration) -> std::process::ExitStatus {
        let mut status = None;
        eventually(what, timeout, || {
            status = self.child.try_wait().unwrap();
            status.is_some()
        });
        status.unwrap()
    }
}

impl Drop for Script {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn fitroom(args: &[String]) {
    let output = Command::new(env!("CARGO_BIN_EXE_fitroom"))
        .args(args)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "fitroom {args:?}: {}\n{}",
        output.status,
        String::from_utf8_lossy(&output.stderr)
    );
}

fn parse_lines(text: &str) -> Vec<SimulationParametersJson> {
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn python_capture_and_simulator_through_an_external_kiosk_equal_the_replay() {
    let Some(python) = venv_python() else {
        return;
    };
    let _slot = PipelineSlot::take();
    let tmp = tempfile::tempdir().unwrap();
    let recording = tmp.path().join("recording");
    fitroom(&[
        "record".to_owned(),
        "--out".to_owned(),
        recording.display().to_string(),
        "--frames".to_owned(),
        "60".to_owned(),
        "--noise".to_owned(),
        "off".to_owned(),
        "--seed".to_owned(),
        "7".to_owned(),
    ]);
    let replayed = tmp.path().join("replay.jsonl");
    let replay_isolation = Isolation::new("pyrepl");
    let mut args = vec![
        "replay".to_owned(),
        recording.display().to_string(),
        "--output".to_owned(),
        replayed.display().to_string(),
    ];
    args.extend(replay_isolation.args());
    fitroom(&args);
    let expected = parse_lines(&std::fs::read_to_string(&replayed).unwrap());
    assert!(expected.len() >= 2, "{expected:?}");

    // The kiosk, waiting for an external capture program. A deep frame queue, so a
    // busy machine makes the processor late, never drop a frame (live mode drops the
    // oldest when the queue is full, and the windows would then differ from the replay).
    let isolation = Isolation::new("python");
    let config = tmp.path().join("fitroom.toml");
    std::fs::write(
        &config,
        format!(
            "[source]\nkind = \"external\"\n\n[ipc]\nservice-root = \"{}\"\niceoryx2-prefix = \"{}\"\nframe-queue = 32\n",
            isolation.root, isolation.prefix
        ),
    )
    .unwrap();
    let output = tmp.path().join("parameters.jsonl");
    let log = tmp.path().join("kiosk.log");
    let _show = ShowOnFailure(log.clone());
    let _launcher = Launcher::start_with_stderr(&run_args(&config, &output), Stdio::null(), &log);

    let ipc_args = |mut args: Vec<String>| {
        args.extend([
            "--service-root".to_owned(),
            isolation.root.clone(),
            "--iceoryx2-prefix".to_owned(),
            isolation.prefix.clone(),
        ]);
        args
    };
    let simulator_err = tmp.path().join("simulator.stderr");
    let mut simulator = Script::start(
        &python,
        "simulator.py",
        &ipc_args(vec!["--count".to_owned(), expected.len().to_string()]),
        &simulator_err,
        Stdio::piped(),
    );
    let mut stdout = simulator.child.stdout.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut text = String::new();
        let _ = std::io::Read::read_to_string(&mut stdout, &mut text);
        text
    });
    eventually("the simulator subscribed", Duration::from_secs(30), || {
        std::fs::read_to_string(&simulator_err)
            .unwrap_or_default()
            .contains("waiting for parameters")
    });
    eventually("the kiosk ready", Duration::from_secs(30), || {
        std::fs::read_to_string(&log)
            .unwrap_or_default()
            .contains("kiosk ready")
    });

    let mut capture = Script::start(
        &python,
        "capture.py",
        &ipc_args(vec![recording.display().to_string()]),
        &tmp.path().join("capture.stderr"),
        Stdio::null(),
    );
    let status = capture.wait("capture.py to finish", Duration::from_secs(60));
    assert!(status.success(), "capture.py: {status}");
    let status = simulator.wait("simulator.py's windows", Duration::from_secs(30));
    assert!(status.success(), "simulator.py: {status}");
    let text = reader.join().unwrap();
    every_number_is_a_shortest_f32(&text);
    let received = parse_lines(&text);

    // Every number compared as the f32 it is (serde reads each into an f32). The Python
    // simulator reads layout 1 of the sample, which carries the line less layout 2's
    // additions (the girths).
    let layout1: Vec<_> = expected.iter().map(|l| l.as_layout1()).collect();
    assert_eq!(received, layout1);
    assert_eq!(read_lines(&output), expected);
    assert!(isolation.pids("producer").is_empty(), "a producer ran");
}

/// The simulator prints each number as contract 3 writes it: the shortest decimal that
/// reads back as the same f32 (`1774.0687`), not the f32's exact value as a double
/// (`1774.0687255859375`).
fn every_number_is_a_shortest_f32(text: &str) {
    fn walk(v: &serde_json::Value, line: &str) {
        match v {
            serde_json::Value::Number(n) => {
                let printed = n.as_f64().unwrap();
                let shortest: f64 = format!("{}", printed as f32).parse().unwrap();
                assert!(
                    printed == shortest || !printed.is_finite(),
                    "{printed} is not the shortest decimal of its f32 ({shortest}) in {line}"
                );
            }
            serde_json::Value::Array(a) => a.iter().for_each(|v| walk(v, line)),
            serde_json::Value::Object(o) => o.values().for_each(|v| walk(v, line)),
            _ => {}
        }
    }
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        walk(&serde_json::from_str(line).unwrap(), line);
    }
}
