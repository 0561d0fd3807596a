//! A kiosk left unattended: signals, a second start, a killed launcher, a foreign
//! writer, a broken iceoryx2 prefix file, a half-created service, restart storms and a
//! start-up that cannot complete. Each test runs real processes in its own service root
//! and iceoryx2 prefix, and stops what it started.

#![allow(clippy::unwrap_used)]

use std::path::Path;
use std::process::Stdio;
use std::time::Duration;

use fitroom_transport::{
    FRAMES, Ipc, ReaderRole, SIMULATION_PARAMETERS, STATUS_PROCESSOR, Transport,
};

mod support;

use support::*;

/// Sessions seen on the simulation-parameters hop within `window` (a tap's view).
fn windows_during(isolation: &Isolation, window: Duration) -> usize {
    let transport = Transport::<Ipc>::open(&isolation.ipc(), "fitroom-test-tap").unwrap();
    let parameters = transport
        .reader(SIMULATION_PARAMETERS, ReaderRole::Tap)
        .unwrap();
    let deadline = std::time::Instant::now() + window;
    let mut seen = 0;
    while std::time::Instant::now() < deadline {
        while parameters.take(|(), p| p.session).unwrap().is_some() {
            seen += 1;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    seen
}

#[test]
fn sigstop_and_sigcont_end_no_process() {
    let _slot = PipelineSlot::take();
    let tmp = tempfile::tempdir().unwrap();
    let isolation = Isolation::new("sigcont");
    let config = kiosk_config(tmp.path(), &isolation);
    let output = tmp.path().join("parameters.jsonl");
    let log = tmp.path().join("launcher.log");
    let _show = ShowOnFailure(log.clone());
    let _launcher =
        Launcher::start_with_stderr(&scheduled_run_args(&config, &output), Stdio::null(), &log);
    eventually("parameters flowing", Duration::from_secs(40), || {
        !read_lines(&output).is_empty()
    });
    let before: Vec<Vec<i32>> = ["producer", "processor", "consumer"]
        .iter()
        .map(|r| isolation.pids(r))
        .collect();
    for pids in &before {
        assert_eq!(pids.len(), 1, "{before:?}");
    }
    // Stop and continue each process in turn (SIGCONT wakes its WaitSet with an
    // interrupt, which the old loops took for a termination request).
    for pids in &before {
        signal(pids[0], libc::SIGSTOP);
        std::thread::sleep(Duration::from_millis(200));
        signal(pids[0], libc::SIGCONT);
    }
    std::thread::sleep(Duration::from_millis(500));
    let after: Vec<Vec<i32>> = ["producer", "processor", "consumer"]
        .iter()
        .map(|r| isolation.pids(r))
        .collect();
    assert_eq!(before, after, "a process ended or was restarted");
    assert!(
        windows_during(&isolation, Duration::from_secs(3)) > 0,
        "no window after SIGCONT"
    );
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(!text.contains("a process died"), "{text}");
}

#[test]
fn a_second_kiosk_on_the_same_pipeline_fails_at_once_naming_the_first() {
    let _slot = PipelineSlot::take();
    let tmp = tempfile::tempdir().unwrap();
    let isolation = Isolation::new("twice");
    let config = kiosk_config(tmp.path(), &isolation);
    let first = Launcher::start(
        &scheduled_run_args(&config, &tmp.path().join("a.jsonl")),
        Stdio::null(),
    );
    eventually(
        "the first kiosk's processes",
        Duration::from_secs(20),
        || isolation.pids("consumer").len() == 1,
    );
    let log = tmp.path().join("second.log");
    let mut second = Launcher::start_with_stderr(
        &scheduled_run_args(&config, &tmp.path().join("b.jsonl")),
        Stdio::null(),
        &log,
    );
    let status = second
        .wait(Duration::from_secs(10))
        .expect("the second kiosk kept running");
    assert!(!status.success());
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(
        text.contains(&format!("pid {}", first.pid())),
        "the error does not name the running launcher:\n{text}"
    );
    // The first one is untouched.
    assert_eq!(isolation.pids("consumer").len(), 1);
    assert_eq!(isolation.pids("producer").len(), 1);
}

#[test]
fn sigkill_of_the_launcher_takes_its_children_along() {
    let _slot = PipelineSlot::take();
    let tmp = tempfile::tempdir().unwrap();
    let isolation = Isolation::new("orphan");
    let config = kiosk_config(tmp.path(), &isolation);
    let mut launcher = Launcher::start(
        &scheduled_run_args(&config, &tmp.path().join("p.jsonl")),
        Stdio::null(),
    );
    eventually("all three processes", Duration::from_secs(20), || {
        isolation.all_pids().len() == 3
    });
    signal(launcher.pid(), libc::SIGKILL);
    let _ = launcher.wait(Duration::from_secs(5));
    eventually("the children gone", Duration::from_secs(10), || {
        isolation.all_pids().is_empty()
    });
    // And the next start works (the lock went with the launcher).
    let log = tmp.path().join("next.log");
    let _show = ShowOnFailure(log.clone());
    let output = tmp.path().join("next.jsonl");
    let _next =
        Launcher::start_with_stderr(&scheduled_run_args(&config, &output), Stdio::null(), &log);
    eventually(
        "parameters after the restart",
        Duration::from_secs(40),
        || !read_lines(&output).is_empty(),
    );
}

#[test]
fn a_second_writer_cannot_publish_frames_into_a_running_kiosk() {
    let _slot = PipelineSlot::take();
    let tmp = tempfile::tempdir().unwrap();
    let isolation = Isolation::new("inject");
    let config = kiosk_config(tmp.path(), &isolation);
    let _launcher = Launcher::start(
        &scheduled_run_args(&config, &tmp.path().join("p.jsonl")),
        Stdio::null(),
    );
    eventually("the kiosk's producer", Duration::from_secs(20), || {
        let transport = Transport::<Ipc>::open(&isolation.ipc(), "fitroom-test-probe").unwrap();
        transport
            .ports_of(FRAMES)
            .ok()
            .flatten()
            .is_some_and(|p| p.writers == 1)
    });
    // A producer started by hand on the kiosk's root: refused, with the reason.
    let mut args = vec!["producer".to_owned()];
    args.extend(isolation.args());
    let log = tmp.path().join("intruder.log");
    let mut intruder = Launcher::start_with_stderr(&args, Stdio::null(), &log);
    let status = intruder
        .wait(Duration::from_secs(20))
        .expect("the second producer kept running");
    assert!(!status.success());
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(text.contains("ExceedsMaxSupportedPublishers"), "{text}");
    // The refusal names who holds the slot (issue 26, case 3): the kiosk's own producer.
    assert!(text.contains("held by pid"), "{text}");
    assert!(text.contains("fitroom-producer"), "{text}");
    // Said once, under the producer's own log target, without colour codes in a file.
    assert!(text.contains("ERROR fitroom::nodes::producer:"), "{text}");
    assert!(
        !text.contains('\u{1b}'),
        "colour codes in a log file:\n{text}"
    );
}

#[test]
fn a_truncated_prefix_management_file_is_reported_by_path() {
    let tmp = tempfile::tempdir().unwrap();
    let isolation = Isolation::new("mgmt");
    // iceoryx2 0.10's per-prefix management file, truncated (as after a full disk).
    let path = format!(
        "/dev/shm/{}9204dd183d1c4d8e1ff592a30766ffa6765aa8b5_node.0_10_0.global_mgmt",
        isolation.prefix
    );
    std::fs::write(&path, b"").unwrap();
    let mut args = vec!["producer".to_owned()];
    args.extend(isolation.args());
    let log = tmp.path().join("producer.log");
    let mut producer = Launcher::start_with_stderr(&args, Stdio::null(), &log);
    let status = producer
        .wait(Duration::from_secs(20))
        .expect("the producer hung on the broken prefix file");
    assert!(!status.success());
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(text.contains(&path) && text.contains("0 bytes"), "{text}");

    // The same file of the right size, but another user's (it is mode 0666 and anyone
    // on the machine can create it first).
    std::fs::write(&path, [0u8; 16]).unwrap();
    std::os::unix::fs::chown(&path, Some(65534), Some(65534)).unwrap();
    let log = tmp.path().join("producer-2.log");
    let mut producer = Launcher::start_with_stderr(&args, Stdio::null(), &log);
    let status = producer
        .wait(Duration::from_secs(20))
        .expect("the producer hung on another user's prefix file");
    let _ = std::fs::remove_file(&path);
    assert!(!status.success());
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(
        text.contains(&path) && text.contains("belongs to user 65534"),
        "{text}"
    );
}

/// Runs a kiosk until parameters flow (so every service exists), then SIGKILLs it and its
/// children at once, leaving everything they had open behind.
fn kill_a_running_kiosk(config: &Path, isolation: &Isolation, dir: &Path) {
    let first_output = dir.join("a.jsonl");
    let mut launcher = Launcher::start(&scheduled_run_args(config, &first_output), Stdio::null());
    eventually("parameters flowing", Duration::from_secs(40), || {
        !read_lines(&first_output).is_empty()
    });
    for pid in isolation.all_pids() {
        signal(pid, libc::SIGKILL);
    }
    signal(launcher.pid(), libc::SIGKILL);
    let _ = launcher.wait(Duration::from_secs(5));
    eventually("everything killed", Duration::from_secs(10), || {
        isolation.all_pids().is_empty()
    });
}

#[test]
fn a_service_left_half_created_by_an_interrupted_start_is_removed_at_the_next() {
    let _slot = PipelineSlot::take();
    let tmp = tempfile::tempdir().unwrap();
    let isolation = Isolation::new("halfmade");
    let config = kiosk_config(tmp.path(), &isolation);
    // A kiosk killed outright leaves its services; one of them is then made to look as
    // if its creation was interrupted (iceoryx2 marks a static config that is still
    // being written by its initial permissions, 0600).
    kill_a_running_kiosk(&config, &isolation, tmp.path());
    let mut services = Vec::new();
    collect_files(
        Path::new("/tmp/iceoryx2/services"),
        &isolation.prefix,
        &mut services,
    );
    assert!(!services.is_empty(), "the killed kiosk left no service");
    for service in &services {
        use std::os::unix::fs::PermissionsExt as _;
        std::fs::set_permissions(service, std::fs::Permissions::from_mode(0o600)).unwrap();
    }
    let log = tmp.path().join("next.log");
    let _show = ShowOnFailure(log.clone());
    let output = tmp.path().join("b.jsonl");
    let _next =
        Launcher::start_with_stderr(&scheduled_run_args(&config, &output), Stdio::null(), &log);
    eventually(
        "parameters after the repair",
        Duration::from_secs(60),
        || !read_lines(&output).is_empty(),
    );
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(text.contains("half-created"), "{text}");
}

#[test]
fn a_segment_left_unsized_by_a_kill_never_hangs_the_next_start_or_its_shutdown() {
    let _slot = PipelineSlot::take();
    let tmp = tempfile::tempdir().unwrap();
    let isolation = Isolation::new("unsized");
    let config = kiosk_config(tmp.path(), &isolation);
    // iceoryx2 creates a service's dynamic segment before it sizes it; a process killed
    // in between leaves it at zero bytes (and write-only), and every later open of the
    // service — dead-node cleanup included — waited for it forever: the next start hung
    // without a word, and so did the shutdown of a run that met one.
    kill_a_running_kiosk(&config, &isolation, tmp.path());
    let mut segments = Vec::new();
    collect_files(Path::new("/dev/shm"), &isolation.prefix, &mut segments);
    segments.retain(|p| p.to_string_lossy().ends_with(".dynamic"));
    assert!(
        !segments.is_empty(),
        "the killed kiosk left no dynamic segment"
    );
    for segment in &segments {
        use std::os::unix::fs::PermissionsExt as _;
        std::fs::OpenOptions::new()
            .write(true)
            .open(segment)
            .unwrap()
            .set_len(0)
            .unwrap();
        std::fs::set_permissions(segment, std::fs::Permissions::from_mode(0o200)).unwrap();
    }
    let log = tmp.path().join("next.log");
    let _show = ShowOnFailure(log.clone());
    let output = tmp.path().join("b.jsonl");
    let mut next =
        Launcher::start_with_stderr(&scheduled_run_args(&config, &output), Stdio::null(), &log);
    eventually(
        "parameters after the repair",
        Duration::from_secs(60),
        || !read_lines(&output).is_empty(),
    );
    signal(next.pid(), libc::SIGTERM);
    assert!(
        next.wait(Duration::from_secs(20)).is_some(),
        "the launcher did not stop after SIGTERM"
    );
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(text.contains("unsized segment"), "{text}");
}

#[test]
fn run_with_max_restarts_gives_up_on_a_process_that_keeps_dying() {
    let _slot = PipelineSlot::take();
    let tmp = tempfile::tempdir().unwrap();
    let isolation = Isolation::new("storm");
    let config = kiosk_config(tmp.path(), &isolation);
    let mut args = scheduled_run_args(&config, &tmp.path().join("p.jsonl"));
    args.extend(["--max-restarts".to_owned(), "2".to_owned()]);
    let log = tmp.path().join("launcher.log");
    let _show = ShowOnFailure(log.clone());
    let mut launcher = Launcher::start_with_stderr(&args, Stdio::null(), &log);
    for _ in 0..3 {
        eventually("a processor", Duration::from_secs(20), || {
            isolation.pids("processor").len() == 1
        });
        let pid = isolation.pids("processor")[0];
        signal(pid, libc::SIGKILL);
        eventually("the processor gone", Duration::from_secs(10), || {
            !isolation.pids("processor").contains(&pid)
        });
    }
    let status = launcher
        .wait(Duration::from_secs(20))
        .expect("the launcher did not give up");
    assert!(!status.success());
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(text.contains("--max-restarts 2"), "{text}");
    eventually("the children gone", Duration::from_secs(10), || {
        isolation.all_pids().is_empty()
    });
}

#[test]
fn a_start_that_cannot_complete_ends_at_the_deadline_saying_what_it_waited_for() {
    let _slot = PipelineSlot::take();
    let tmp = tempfile::tempdir().unwrap();
    let isolation = Isolation::new("deadline");
    let config = kiosk_config(tmp.path(), &isolation);
    let mut text = std::fs::read_to_string(&config).unwrap();
    text.push_str("startup-deadline-ms = 3000\n");
    std::fs::write(&config, text).unwrap();
    // Another program created the frames service first for another payload type: the
    // kiosk's producer and processor cannot open it (other settings they would adapt to;
    // another type they cannot use) and keep failing.
    let squatter = iceoryx2::prelude::NodeBuilder::new()
        .config(&isolation.iceoryx2_config())
        .signal_handling_mode(iceoryx2::prelude::SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .unwrap();
    let frames_name = isolation.ipc().service_names().frames();
    let _frames = squatter
        .service_builder(&iceoryx2::prelude::ServiceName::new(&frames_name).unwrap())
        .publish_subscribe::<u64>()
        .create()
        .unwrap();
    let log = tmp.path().join("launcher.log");
    let mut launcher = Launcher::start_with_stderr(
        &scheduled_run_args(&config, &tmp.path().join("p.jsonl")),
        Stdio::null(),
        &log,
    );
    let status = launcher
        .wait(Duration::from_secs(30))
        .expect("the launcher waited past its start-up deadline");
    assert!(!status.success());
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(
        text.contains("ipc.startup-deadline-ms = 3000") && text.contains("the producer"),
        "{text}"
    );
}

#[test]
fn sigterm_early_in_the_start_never_bricks_the_next_start() {
    let _slot = PipelineSlot::take();
    let tmp = tempfile::tempdir().unwrap();
    let isolation = Isolation::new("early");
    let config = kiosk_config(tmp.path(), &isolation);
    // The reported case: SIGTERM 20–80 ms after start, while the children are still
    // creating their services, left a half-created service in 2 of 7 tries. Two causes:
    // a child ended by SIGTERM before iceoryx2's signal handling was installed (so in
    // the middle of a creation), and a segment left unsized that every later open —
    // the next start's dead-node cleanup first — waited for forever.
    for (attempt, delay_ms) in [20u64, 30, 40, 50, 60, 70, 80].into_iter().enumerate() {
        let mut launcher = Launcher::start(
            &scheduled_run_args(&config, &tmp.path().join(format!("early-{attempt}.jsonl"))),
            Stdio::null(),
        );
        std::thread::sleep(Duration::from_millis(delay_ms));
        signal(launcher.pid(), libc::SIGTERM);
        let _ = launcher.wait(Duration::from_secs(10));
        eventually("the children gone", Duration::from_secs(10), || {
            isolation.all_pids().is_empty()
        });
    }
    let log = tmp.path().join("after.log");
    let _show = ShowOnFailure(log.clone());
    let output = tmp.path().join("after.jsonl");
    let _after =
        Launcher::start_with_stderr(&scheduled_run_args(&config, &output), Stdio::null(), &log);
    eventually(
        "parameters after seven interrupted starts",
        Duration::from_secs(60),
        || !read_lines(&output).is_empty(),
    );
}

/// A child killed while it re-created, on a restart, a service only it uses (an OOM kill
/// during its start-up) leaves that service half-created: iceoryx2 reports it as hanging
/// in creation to every later open, so the restarted child failed at each restart, and
/// the kiosk made no parameters until the launcher itself was restarted.
///
/// The state is made by the launcher's own steps, stopped in between: with the launcher
/// stopped (SIGSTOP), the processor is killed; iceoryx2's dead-node cleanup removes the
/// services only it used; those are put back as a kill right after their static config
/// was written leaves them (that config at its initial permissions, 0600, and nothing
/// else); then the launcher continues and restarts the processor.
#[test]
fn a_service_left_half_created_by_a_killed_restart_is_removed_at_the_next_restart() {
    use std::os::unix::fs::PermissionsExt as _;
    let _slot = PipelineSlot::take();
    let tmp = tempfile::tempdir().unwrap();
    let isolation = Isolation::new("halfrestart");
    let config = kiosk_config(tmp.path(), &isolation);
    let output = tmp.path().join("parameters.jsonl");
    let log = tmp.path().join("launcher.log");
    let _show = ShowOnFailure(log.clone());
    let launcher =
        Launcher::start_with_stderr(&scheduled_run_args(&config, &output), Stdio::null(), &log);
    eventually("parameters flowing", Duration::from_secs(40), || {
        !read_lines(&output).is_empty()
    });
    let static_configs = || {
        let mut files = Vec::new();
        collect_files(
            Path::new("/tmp/iceoryx2/services"),
            &isolation.prefix,
            &mut files,
        );
        files.retain(|f| f.extension().is_some_and(|e| e == "service"));
        files
    };
    let saved: Vec<(std::path::PathBuf, Vec<u8>)> = static_configs()
        .into_iter()
        .map(|f| {
            let bytes = std::fs::read(&f).unwrap();
            (f, bytes)
        })
        .collect();
    let processor = isolation.pids("processor");
    assert_eq!(processor.len(), 1, "{processor:?}");
    signal(launcher.pid(), libc::SIGSTOP);
    signal(processor[0], libc::SIGKILL);
    // Until the processor has ended its node is alive, and the cleanup keeps its
    // services (the test once raced the kill here and found none removed).
    eventually(
        "the killed processor ended",
        Duration::from_secs(10),
        || has_ended(processor[0]),
    );
    let _ = fitroom_transport::remove_dead_nodes(&isolation.ipc(), "fitroom");
    let left = static_configs();
    let mut half_created = Vec::new();
    for (file, bytes) in &saved {
        if !left.contains(file) {
            std::fs::write(file, bytes).unwrap();
            std::fs::set_permissions(file, std::fs::Permissions::from_mode(0o600)).unwrap();
            half_created.push(file.clone());
        }
    }
    signal(launcher.pid(), libc::SIGCONT);
    assert!(
        !half_created.is_empty(),
        "no service was the processor's alone: {saved:?}"
    );
    let lines_before = read_lines(&output).len();
    eventually(
        "parameters after the processor's restart",
        Duration::from_secs(40),
        || read_lines(&output).len() > lines_before + 1,
    );
    // The restarted processor publishes its status again (`fitroom status` sees it):
    // before, it went on without its status service, `HangsInCreation`.
    let transport = Transport::<Ipc>::open(&isolation.ipc(), "fitroom-test-probe").unwrap();
    let status = transport.ports_of(STATUS_PROCESSOR);
    assert!(
        matches!(&status, Ok(Some(p)) if p.writers == 1),
        "the processor's status service: {status:?}"
    );
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(text.contains("half-created"), "{text}");
    assert!(!text.contains("no status service"), "{text}");
}
