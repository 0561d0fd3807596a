//! What is validated is what runs: `fitroom config` and every command's pre-flight refuse
//! what the processes could not run (instead of a producer restarted forever), and a
//! replay that produces no parameters says why and exits non-zero.
//!
//! Every test that starts processes has its own iceoryx2 prefix and service root
//! (`Isolation`) and a deadline on every wait.

#![allow(clippy::unwrap_used)]

use std::os::unix::process::CommandExt as _;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus, Stdio};
use std::time::Duration;

use fitroom_shared_types::FrameHeader;
use fitroom_world::synthetic::SyntheticConfig;

mod support;

use support::*;

/// `fitroom ARGS` with no process of its own expected: its exit status and stderr.
fn fitroom(args: &[&str]) -> (ExitStatus, String) {
    let output = Command::new(env!("CARGO_BIN_EXE_fitroom"))
        .args(args)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    (
        output.status,
        String::from_utf8_lossy(&output.stderr).into_owned(),
    )
}

/// Runs the launcher with `args`, stdout and stderr to files in `dir`, and waits at most
/// `deadline` (the guard kills it and its children otherwise): its exit status (`None`
/// when it did not finish), stdout and stderr.
fn run_launcher(
    dir: &Path,
    args: &[String],
    deadline: Duration,
) -> (Option<ExitStatus>, String, String) {
    let out_path = dir.join("launcher.stdout");
    let err_path = dir.join("launcher.stderr");
    let child = Command::new(env!("CARGO_BIN_EXE_fitroom"))
        .args(args)
        .env("RUST_LOG", "info")
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&out_path).unwrap())
        .stderr(std::fs::File::create(&err_path).unwrap())
        .process_group(0)
        .spawn()
        .unwrap();
    let mut launcher = Launcher {
        child,
        captured: None,
    };
    let status = launcher.wait(deadline);
    drop(launcher);
    (
        status,
        std::fs::read_to_string(&out_path).unwrap_or_default(),
        std::fs::read_to_string(&err_path).unwrap_or_default(),
    )
}

/// A recording of `frames` frames of the synthetic sensor's default subject (always in
/// view), each header passed through `edit` before it is written.
fn synthetic_recording(dir: &Path, frames: u64, edit: impl FnMut(&mut FrameHeader)) {
    let script = SyntheticConfig {
        frame_limit: Some(frames),
        ..SyntheticConfig::default()
    };
    assert_eq!(write_synthetic_recording(dir, script, edit), frames);
}

fn replay_args(recording: &Path, output: Option<&Path>, isolation: &Isolation) -> Vec<String> {
    let mut args = vec![
        "replay".to_owned(),
        recording.display().to_string(),
        "--timeout-s".to_owned(),
        "90".to_owned(),
    ];
    if let Some(output) = output {
        args.extend(["--output".to_owned(), output.display().to_string()]);
    }
    args.extend(isolation.args());
    args
}

// ---- `fitroom config` and the pre-flight ----------------------------------------------

#[test]
fn config_refuses_a_source_the_producer_could_not_run_naming_the_key() {
    let tmp = tempfile::tempdir().unwrap();
    let cases = [
        ("[source.synthetic]\nfps = 0\n", "source.synthetic.fps"),
        (
            "[source.synthetic]\nfps = 1000000000\n",
            "source.synthetic.fps",
        ),
        (
            "[source]\nkind = \"recording\"\n",
            "source.recording is not set",
        ),
        (
            "[source]\nkind = \"recording\"\nrecording = \"/nonexistent/recording\"\n",
            "does not exist",
        ),
        ("[consumer.window]\nframes = 0\n", "window.frames"),
    ];
    for (i, (text, expected)) in cases.iter().enumerate() {
        let path = tmp.path().join(format!("case{i}.toml"));
        std::fs::write(&path, text).unwrap();
        let (status, stderr) = fitroom(&["config", path.to_str().unwrap()]);
        assert!(!status.success(), "{text:?} was accepted");
        assert!(
            stderr.contains(expected) && stderr.contains(&path.display().to_string()),
            "{text:?}: {stderr}"
        );
    }
    let (status, stderr) = fitroom(&["config", "/dev/zero"]);
    assert!(!status.success());
    assert!(
        stderr.contains("/dev/zero") && stderr.contains("not a regular file"),
        "{stderr}"
    );
}

#[test]
fn config_accepts_a_recording_source_that_opens() {
    let tmp = tempfile::tempdir().unwrap();
    let recording = tmp.path().join("recording");
    synthetic_recording(&recording, 2, |_| {});
    let path = tmp.path().join("kiosk.toml");
    std::fs::write(
        &path,
        format!(
            "[source]\nkind = \"recording\"\nrecording = \"{}\"\n",
            recording.display()
        ),
    )
    .unwrap();
    let (status, stderr) = fitroom(&["config", path.to_str().unwrap()]);
    assert!(status.success(), "{stderr}");

    // The same directory with an image replaced by a FIFO is refused, without hanging.
    mkfifo(&recording.join("depth/000001.png"));
    let (status, stderr) = fitroom(&["config", path.to_str().unwrap()]);
    assert!(!status.success());
    assert!(stderr.contains("not a regular file (a FIFO)"), "{stderr}");
}

#[test]
fn run_with_an_unusable_source_fails_before_any_process_starts() {
    let tmp = tempfile::tempdir().unwrap();
    let isolation = Isolation::new("runfps");
    let config = kiosk_config(tmp.path(), &isolation);
    let text = std::fs::read_to_string(&config).unwrap();
    std::fs::write(
        &config,
        text.replace("[source.synthetic]\n", "[source.synthetic]\nfps = 0\n"),
    )
    .unwrap();
    let args = vec![
        "run".to_owned(),
        "--config".to_owned(),
        config.display().to_string(),
    ];
    let (status, _, stderr) = run_launcher(tmp.path(), &args, Duration::from_secs(30));
    let status = status.expect("run with fps = 0 kept running");
    assert!(!status.success());
    assert!(stderr.contains("source.synthetic.fps"), "{stderr}");
    assert!(
        !stderr.contains("started"),
        "a process was started: {stderr}"
    );
    assert!(isolation.all_pids().is_empty());
}

// ---- replay ---------------------------------------------------------------------------

fn mkfifo(path: &Path) {
    let _ = std::fs::remove_file(path);
    let status = Command::new("mkfifo").arg(path).status().unwrap();
    assert!(status.success(), "mkfifo {}", path.display());
}

#[test]
fn replay_of_a_recording_whose_png_is_a_fifo_fails_without_hanging() {
    let tmp = tempfile::tempdir().unwrap();
    let recording = tmp.path().join("recording");
    synthetic_recording(&recording, 2, |_| {});
    mkfifo(&recording.join("labels/000001.png"));
    let isolation = Isolation::new("fifo");
    let args = replay_args(&recording, None, &isolation);
    // A generous guard, not a speed requirement: the old reader blocked here forever.
    let (status, _, stderr) = run_launcher(tmp.path(), &args, Duration::from_secs(30));
    let status = status.expect("replay of a recording with a FIFO did not end");
    assert!(!status.success());
    assert!(
        stderr.contains("labels/000001.png")
            && stderr.contains("frames.jsonl:2")
            && stderr.contains("not a regular file (a FIFO)"),
        "{stderr}"
    );
    assert!(
        !stderr.contains("started"),
        "a process was started: {stderr}"
    );
    assert!(isolation.resources().is_empty());
}

#[test]
fn replay_of_frames_that_all_share_one_timestamp_fails_with_a_summary() {
    let tmp = tempfile::tempdir().unwrap();
    let recording = tmp.path().join("recording");
    synthetic_recording(&recording, 40, |h| h.timestamp_us = 500_000);
    let _slot = PipelineSlot::take();
    let isolation = Isolation::new("samets");
    let output = tmp.path().join("parameters.jsonl");
    let args = replay_args(&recording, Some(&output), &isolation);
    let (status, _, stderr) = run_launcher(tmp.path(), &args, Duration::from_secs(120));
    let status = status.expect("replay did not finish");
    assert!(!status.success(), "a replay with no parameters exited 0");
    assert!(
        stderr.contains("replay produced no parameters: 40 frames in the recording")
            && stderr.contains("all 40 frames have the same timestamp_us (500000)"),
        "{stderr}"
    );
    assert!(read_lines(&output).is_empty());
    assert!(isolation.all_pids().is_empty());
    assert_eq!(isolation.resources(), Vec::<PathBuf>::new());
}

#[test]
fn replay_of_frames_without_a_subject_fails_with_a_summary() {
    let tmp = tempfile::tempdir().unwrap();
    let recording = tmp.path().join("recording");
    synthetic_recording(&recording, 35, |h| h.subject = 0);
    let _slot = PipelineSlot::take();
    let isolation = Isolation::new("nosubj");
    let args = replay_args(&recording, None, &isolation);
    let (status, stdout, stderr) = run_launcher(tmp.path(), &args, Duration::from_secs(120));
    let status = status.expect("replay did not finish");
    assert!(!status.success(), "a replay with no parameters exited 0");
    assert!(
        stderr.contains("replay produced no parameters: 35 frames")
            && stderr.contains("no frame tracks a subject"),
        "{stderr}"
    );
    assert!(stdout.trim().is_empty(), "{stdout}");
    assert!(isolation.all_pids().is_empty());
}

#[test]
fn replay_to_stdout_still_prints_the_parameters_and_exits_0() {
    let tmp = tempfile::tempdir().unwrap();
    let recording = tmp.path().join("recording");
    synthetic_recording(&recording, 70, |_| {});
    let _slot = PipelineSlot::take();
    let isolation = Isolation::new("stdout");
    let args = replay_args(&recording, None, &isolation);
    let (status, stdout, stderr) = run_launcher(tmp.path(), &args, Duration::from_secs(120));
    let status = status.expect("replay did not finish");
    assert!(status.success(), "{stderr}");
    let lines: Vec<&str> = stdout.lines().filter(|l| !l.trim().is_empty()).collect();
    assert!(!lines.is_empty(), "no parameters on stdout: {stderr}");
    for line in lines {
        let p: fitroom_shared_types::SimulationParametersJson = serde_json::from_str(line).unwrap();
        assert_eq!(p.subject, 1);
    }
    assert!(isolation.all_pids().is_empty());
}
