//! End-to-end tests of the three real processes, started through the `fitroom` launcher.
//!
//! Every test gets its own iceoryx2 prefix (`global.prefix`) and service root, so tests run
//! in parallel and never see each other or a kiosk on the same machine. Every process a
//! test starts is stopped by a Drop guard (the launcher, then any child of that prefix),
//! and every wait has a deadline, so a failing test never hangs CI.

#![allow(clippy::unwrap_used)]

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use fitroom_consumer::{ConsumerConfig, SessionTracker};
use fitroom_processor::{FrameProcessor, ProcessorConfig};
use fitroom_producer::recording::RecordingReader;
use fitroom_producer::source::FrameSource;
use fitroom_shared_types::services::{IpcConfig, ServiceNames};
use fitroom_shared_types::{FrameHeader, FrameMeasurement, frame_payload_len};
use fitroom_transport::{FRAMES, Ipc, ReaderRole, Transport};
use fitroom_world::synthetic::{Shopper, SyntheticConfig};
use iceoryx2::prelude::*;

mod support;

use support::*;

// ---- the tests --------------------------------------------------------------------------

fn short_script() -> SyntheticConfig {
    SyntheticConfig {
        shoppers: vec![
            Shopper {
                frames: 40,
                label: 1,
                ..Shopper::default()
            },
            Shopper {
                sex: fitroom_world::anthropometry::Sex::Female,
                row: 2,
                frames: 40,
                label: 2,
                ..Shopper::default()
            },
        ],
        gap_frames: 10,
        ..SyntheticConfig::default()
    }
}

#[test]
fn replay_gives_the_contract_3_lines_the_libraries_compute_in_process() {
    let tmp = tempfile::tempdir().unwrap();
    let recording = tmp.path().join("recording");
    assert_eq!(
        write_synthetic_recording(&recording, short_script(), |_| {}),
        100
    );

    // In process: the same frames through the same libraries.
    let mut expected = Vec::new();
    {
        let mut reader = RecordingReader::open(&recording).unwrap();
        let k = reader.intrinsics();
        let mut processor = FrameProcessor::new(ProcessorConfig::default()).unwrap();
        let mut tracker = SessionTracker::new(ConsumerConfig::default()).unwrap();
        let mut payload = vec![0u16; frame_payload_len(k.width, k.height)];
        let mut header = FrameHeader::default();
        let mut frame_id = 0;
        loop {
            let (depth, labels) =
                fitroom_shared_types::split_frame_mut(&mut payload, k.width, k.height).unwrap();
            if !reader.next_frame(&mut header, depth, labels).unwrap() {
                break;
            }
            header.frame_id = frame_id;
            frame_id += 1;
            let mut m =
                FrameMeasurement::empty(header.frame_id, header.timestamp_us, header.subject);
            processor.process_frame(&header, &payload, &mut m);
            for p in tracker.push(&m) {
                expected.push(p.to_json_line());
            }
        }
        let mut end = FrameMeasurement::empty(frame_id, 0, 0);
        end.flags = fitroom_shared_types::MEASUREMENT_FLAG_END_OF_STREAM;
        for p in tracker.push(&end) {
            expected.push(p.to_json_line());
        }
    }
    assert!(
        expected.len() >= 2,
        "the script should give each shopper a window: {expected:?}"
    );

    let _slot = PipelineSlot::take();
    let isolation = Isolation::new("replay");
    let output = tmp.path().join("parameters.jsonl");
    let mut args = vec![
        "replay".to_owned(),
        recording.display().to_string(),
        "--output".to_owned(),
        output.display().to_string(),
        "--timeout-s".to_owned(),
        "90".to_owned(),
    ];
    args.extend(isolation.args());
    let mut launcher = Launcher::start(&args, Stdio::null());
    let status = launcher
        .wait(Duration::from_secs(120))
        .expect("replay did not finish");
    assert!(status.success(), "replay failed: {status}");
    // Quiet like the demo: its processes' INFO lines only with `-v`.
    let stderr = std::fs::read_to_string(launcher.captured.as_ref().unwrap().path()).unwrap();
    assert!(
        !stderr.contains(" INFO "),
        "INFO lines on stderr:\n{stderr}"
    );
    let actual: Vec<String> = std::fs::read_to_string(&output)
        .unwrap()
        .lines()
        .map(str::to_owned)
        .collect();
    assert_eq!(actual, expected);
    assert!(isolation.all_pids().is_empty());
    assert_eq!(isolation.resources(), Vec::<PathBuf>::new());
}

#[test]
fn replay_of_a_malformed_recording_fails_before_any_process_starts() {
    let tmp = tempfile::tempdir().unwrap();
    let recording = tmp.path().join("broken");
    std::fs::create_dir_all(&recording).unwrap();
    std::fs::write(
        recording.join("camera.json"),
        "{\"format\": \"fitroom-recording\"}",
    )
    .unwrap();
    std::fs::write(recording.join("frames.jsonl"), "").unwrap();
    let isolation = Isolation::new("broken");
    let mut args = vec!["replay".to_owned(), recording.display().to_string()];
    args.extend(isolation.args());
    let output = Command::new(env!("CARGO_BIN_EXE_fitroom"))
        .args(&args)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("camera.json"), "{stderr}");
    assert!(
        !stderr.contains("started"),
        "a process was started: {stderr}"
    );
    assert!(isolation.resources().is_empty());
}

#[test]
fn demo_exits_0_with_three_sessions_of_parameters() {
    let _slot = PipelineSlot::take();
    let isolation = Isolation::new("demo");
    let tmp = tempfile::tempdir().unwrap();
    let lines_path = tmp.path().join("demo.jsonl");
    let mut args = vec![
        "demo".to_owned(),
        "--output".to_owned(),
        lines_path.display().to_string(),
    ];
    args.extend(isolation.args());
    let (status, text) = Launcher::run_to_end(&args, Duration::from_secs(90));
    assert!(status.success(), "demo failed: {status}\n{text}");
    for label in 1..=3 {
        assert!(text.contains(&format!("Shopper {label} ")), "{text}");
        assert!(
            text.contains(&format!("shopper {label} steps in")),
            "{text}"
        );
    }
    assert_eq!(text.matches("body height").count(), 3, "{text}");
    // The demo's stdout is for a person: the intro, a line per shopper, the table; no
    // log line (the processes log warnings only, to stderr).
    for level in ["TRACE", "DEBUG", "INFO", "WARN", "ERROR", "\u{1b}["] {
        assert!(!text.contains(level), "a log line on stdout: {text}");
    }
    // Where the parameters went: the file holds every window the table summarised.
    let windows = read_lines(&lines_path);
    assert!(
        text.contains(&format!("{} contract-3 parameter sets", windows.len())),
        "{text}"
    );
    for label in 1..=3 {
        assert!(windows.iter().any(|p| p.subject == label), "{windows:?}");
    }
    assert!(text.contains(&lines_path.display().to_string()), "{text}");
    assert!(isolation.all_pids().is_empty());
}

#[test]
fn killed_processor_is_restarted_and_the_next_session_still_arrives() {
    let _slot = PipelineSlot::take();
    let tmp = tempfile::tempdir().unwrap();
    let isolation = Isolation::new("kill9");
    let config = kiosk_config(tmp.path(), &isolation);
    let output = tmp.path().join("parameters.jsonl");
    let args = run_args(&config, &output);
    let mut launcher = Launcher::start(&args, Stdio::null());
    eventually(
        "a first session's parameters",
        Duration::from_secs(40),
        || !read_lines(&output).is_empty(),
    );
    let killed = isolation.pids("processor");
    assert_eq!(killed.len(), 1);
    let last_session_before = read_lines(&output).iter().map(|p| p.session).max().unwrap();
    signal(killed[0], libc::SIGKILL);

    eventually("a restarted processor", Duration::from_secs(10), || {
        let now = isolation.pids("processor");
        now.len() == 1 && now[0] != killed[0]
    });
    eventually(
        "the killed node's resources removed",
        Duration::from_secs(10),
        || isolation.dead_nodes() == 0,
    );
    eventually(
        "a later session's parameters",
        Duration::from_secs(40),
        || {
            read_lines(&output)
                .iter()
                .any(|p| p.session > last_session_before)
        },
    );
    signal(launcher.pid(), libc::SIGTERM);
    let status = launcher.wait(Duration::from_secs(5)).expect("no shutdown");
    assert!(status.success(), "{status}");
    assert!(isolation.all_pids().is_empty());
    assert_eq!(isolation.resources(), Vec::<PathBuf>::new());
}

#[test]
fn sigterm_stops_every_process_within_a_second_and_leaves_no_resources() {
    let _slot = PipelineSlot::take();
    let tmp = tempfile::tempdir().unwrap();
    let isolation = Isolation::new("sigterm");
    let config = kiosk_config(tmp.path(), &isolation);
    let output = tmp.path().join("parameters.jsonl");
    let args = run_args(&config, &output);
    let mut launcher = Launcher::start(&args, Stdio::null());
    eventually("parameters flowing", Duration::from_secs(40), || {
        !read_lines(&output).is_empty()
    });
    let children = isolation.all_pids();
    assert_eq!(children.len(), 3, "{children:?}");
    assert!(
        !isolation.resources().is_empty(),
        "the pipeline holds shared memory"
    );

    let sent = Instant::now();
    signal(launcher.pid(), libc::SIGTERM);
    eventually("every child to exit", Duration::from_secs(1), || {
        isolation.all_pids().is_empty()
    });
    let status = launcher
        .wait(Duration::from_secs(2))
        .expect("the launcher did not exit");
    assert!(status.success(), "{status}");
    eprintln!("all processes stopped {:?} after SIGTERM", sent.elapsed());
    assert_eq!(isolation.resources(), Vec::<PathBuf>::new());
}

/// Frames the producer published in `window`, seen by a subscriber of our own.
fn frames_published_during(isolation: &Isolation, window: Duration) -> u64 {
    let transport = Transport::<Ipc>::open(&isolation.ipc(), "fitroom-test-tap").unwrap();
    let frames = transport.reader(FRAMES, ReaderRole::Tap).unwrap();
    let deadline = Instant::now() + window;
    let (mut first, mut last) = (None, 0);
    while Instant::now() < deadline {
        while let Some(id) = frames.take(|h, _| h.frame_id).unwrap() {
            first.get_or_insert(id);
            last = id;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    first.map_or(0, |f| last.saturating_sub(f))
}

#[test]
fn stuck_or_killed_consumer_never_stalls_the_producer_in_live_mode() {
    let _slot = PipelineSlot::take();
    let tmp = tempfile::tempdir().unwrap();
    let isolation = Isolation::new("stuck");
    let config = kiosk_config(tmp.path(), &isolation);
    let output = tmp.path().join("parameters.jsonl");
    let args = run_args(&config, &output);
    let _launcher = Launcher::start(&args, Stdio::null());
    eventually("parameters flowing", Duration::from_secs(40), || {
        !read_lines(&output).is_empty()
    });
    let consumer = isolation.pids("consumer");
    assert_eq!(consumer.len(), 1);

    // 30 fps: about 60 frames in 2 s; a stalled producer would publish none.
    signal(consumer[0], libc::SIGSTOP);
    let while_stopped = frames_published_during(&isolation, Duration::from_secs(2));
    assert!(
        while_stopped >= 30,
        "{while_stopped} frames while the consumer was stopped"
    );

    signal(consumer[0], libc::SIGKILL);
    let after_kill = frames_published_during(&isolation, Duration::from_secs(2));
    assert!(
        after_kill >= 30,
        "{after_kill} frames after the consumer was killed"
    );
}

#[test]
fn late_joining_simulator_gets_the_latest_parameters() {
    let _slot = PipelineSlot::take();
    let tmp = tempfile::tempdir().unwrap();
    let isolation = Isolation::new("late");
    let config = kiosk_config(tmp.path(), &isolation);
    let output = tmp.path().join("parameters.jsonl");
    let args = run_args(&config, &output);
    let _launcher = Launcher::start(&args, Stdio::null());
    eventually("parameters flowing", Duration::from_secs(40), || {
        !read_lines(&output).is_empty()
    });

    // Subscribes the way shared-types/examples/simulator.rs does, after the emission.
    let node = NodeBuilder::new()
        .config(&isolation.iceoryx2_config())
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .unwrap();
    let names = ServiceNames::new(&isolation.root);
    let service = node
        .service_builder(&ServiceName::new(&names.simulation_parameters()).unwrap())
        .publish_subscribe::<fitroom_shared_types::SimulationParameters>()
        .open()
        .unwrap();
    let subscriber = service
        .subscriber_builder()
        .history_request(1)
        .create()
        .unwrap();
    let mut received = None;
    eventually("the history sample", Duration::from_secs(5), || {
        if let Some(sample) = subscriber.receive().unwrap() {
            received = Some(*sample.payload());
        }
        received.is_some()
    });
    let received = received.unwrap();
    let lines = read_lines(&output);
    let latest_sessions: Vec<u64> = lines.iter().map(|p| p.session).collect();
    assert!(
        latest_sessions.contains(&received.session),
        "session {} not among {latest_sessions:?}",
        received.session
    );
    assert_eq!(received.version, fitroom_shared_types::PARAMETERS_VERSION);
    assert!(
        received
            .body(fitroom_shared_types::Measure::Height)
            .is_some()
    );
}

#[test]
fn lossless_producer_is_slowed_but_never_frozen_by_a_reader_that_stopped_reading() {
    let tmp = tempfile::tempdir().unwrap();
    let recording = tmp.path().join("recording");
    let script = SyntheticConfig {
        frame_limit: Some(20),
        ..SyntheticConfig::default()
    };
    assert_eq!(write_synthetic_recording(&recording, script, |_| {}), 20);
    let isolation = Isolation::new("frozen");
    let config = tmp.path().join("fitroom.toml");
    std::fs::write(&config, "[ipc]\nlossless-timeout-ms = 100\n").unwrap();

    // A processor's reader of the frames that never takes one (like a SIGSTOPped
    // processor), opened in lossless mode as the processor opens it.
    let ipc = IpcConfig {
        lossless: true,
        lossless_timeout_ms: 100,
        ..isolation.ipc()
    };
    let transport = Transport::<Ipc>::open(&ipc, "fitroom-test-stuck").unwrap();
    let _stuck_reader = transport.reader(FRAMES, ReaderRole::Pipeline).unwrap();

    let mut args = vec![
        "producer".to_owned(),
        "--config".to_owned(),
        config.display().to_string(),
        "--lossless".to_owned(),
        "--rate".to_owned(),
        "max".to_owned(),
        "--recording".to_owned(),
        recording.display().to_string(),
    ];
    args.extend(isolation.args());
    let mut producer = Launcher::start(&args, Stdio::null());
    // 3 frames fill the queue; the other 17 wait at most 100 ms each (1 s before the
    // reader's first acknowledgement), then the end of stream: a few seconds in all.
    let status = producer
        .wait(Duration::from_secs(30))
        .expect("the producer froze behind a reader that stopped reading");
    assert!(status.success(), "{status}");
}

#[test]
fn replay_of_a_recording_with_truth_prints_the_comparison_the_demo_prints() {
    let tmp = tempfile::tempdir().unwrap();
    let recording = tmp.path().join("recording");
    let record = Command::new(env!("CARGO_BIN_EXE_fitroom"))
        .args(["record", "--out"])
        .arg(&recording)
        .args(["--frames", "60", "--noise", "off"])
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(
        record.status.success(),
        "{}",
        String::from_utf8_lossy(&record.stderr)
    );
    assert!(recording.join("truth.json").is_file());

    let _slot = PipelineSlot::take();
    let isolation = Isolation::new("replay-truth");
    let output = tmp.path().join("parameters.jsonl");
    let mut args = vec![
        "replay".to_owned(),
        recording.display().to_string(),
        "--output".to_owned(),
        output.display().to_string(),
    ];
    args.extend(isolation.args());
    let (status, text) = Launcher::run_to_end(&args, Duration::from_secs(120));
    assert!(status.success(), "replay failed: {status}\n{text}");
    let windows = read_lines(&output);
    assert_eq!(windows.len(), 2, "{windows:?}");
    assert!(
        text.contains("subject 1: 2 windows; the last beside the recording's truth.json"),
        "{text}"
    );
    // The truth of `record`'s default subject (male row 0) stands beside the estimate.
    let truth: fitroom_producer::truth::Truth =
        serde_json::from_str(&std::fs::read_to_string(recording.join("truth.json")).unwrap())
            .unwrap();
    let height = windows[1]
        .body
        .get(fitroom_shared_types::Measure::Height)
        .unwrap();
    let row = text
        .lines()
        .find(|l| l.trim_start().starts_with("body height"))
        .unwrap_or_else(|| panic!("{text}"));
    assert!(row.contains(&format!("{height:.1}")), "{row}");
    assert!(row.contains(&format!("{:.1}", truth.stature_mm)), "{row}");
    assert!(
        row.contains(&format!("{:+.1}", height - truth.stature_mm)),
        "{row}"
    );
    assert!(isolation.all_pids().is_empty());
}
