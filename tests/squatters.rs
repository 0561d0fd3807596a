//! Another program of the kiosk's user taking the pipeline's own places (issue 26, case
//! 3). iceoryx2 admits any program of the user to a service's free slots; what the kiosk
//! can do is name the holder wherever a slot it needs is taken, spot a writer that is not
//! one of its processes, and never show a status it could not read as "no counters yet".
//!
//! The squatter is played by this test process (a node named `squatter`), so the pid the
//! kiosk must name is this process's. To take a slot the kiosk's child just lost before
//! the launcher restarts the child (which a looping squatter wins sooner or later), the
//! launcher is stopped (SIGSTOP) for that moment and the dead child's node cleaned up here.

#![allow(clippy::unwrap_used)]

use std::process::{Command, Stdio};
use std::time::Duration;

use fitroom_shared_types::services::ServiceNames;
use fitroom_shared_types::{FrameHeader, SimulationParameters};
use iceoryx2::prelude::*;

mod support;

use support::*;

fn squatter_node(isolation: &Isolation) -> Node<ipc::Service> {
    NodeBuilder::new()
        .name(&NodeName::new("squatter").unwrap())
        .config(&isolation.iceoryx2_config())
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .unwrap()
}

fn log_has(log: &std::path::Path, all: &[&str]) -> bool {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    text.lines()
        .any(|line| all.iter().all(|s| line.contains(s)))
}

/// Kills `role`'s process while the launcher is stopped, removes its dead node here, lets
/// `take` grab what it held, and lets the launcher go on.
fn kill_and_take<T>(
    isolation: &Isolation,
    launcher: &Launcher,
    role: &str,
    take: impl FnOnce() -> T,
) -> T {
    let pid = isolation.pids(role)[0];
    signal(launcher.pid(), libc::SIGSTOP);
    signal(pid, libc::SIGKILL);
    eventually("the killed process gone", Duration::from_secs(10), || {
        has_ended(pid)
    });
    eventually("its node cleaned up", Duration::from_secs(10), || {
        fitroom_transport::clean_up_dead_nodes(&isolation.ipc());
        isolation.dead_nodes() == 0
    });
    let taken = take();
    signal(launcher.pid(), libc::SIGCONT);
    taken
}

#[test]
fn a_program_holding_the_kiosks_reader_slots_is_named_and_status_does_not_pretend() {
    let _slot = PipelineSlot::take();
    let tmp = tempfile::tempdir().unwrap();
    let isolation = Isolation::new("sqread");
    let config = kiosk_config(tmp.path(), &isolation);
    let output = tmp.path().join("parameters.jsonl");
    let log = tmp.path().join("kiosk.log");
    let _show = ShowOnFailure(log.clone());
    let launcher = Launcher::start_with_stderr(&run_args(&config, &output), Stdio::null(), &log);
    eventually("windows flowing", Duration::from_secs(60), || {
        !read_lines(&output).is_empty()
    });
    let names = ServiceNames::new(&isolation.root);
    let node = squatter_node(&isolation);
    let me = format!("pid {}", std::process::id());

    // The consumer's status service: every free subscriber slot taken.
    let status = node
        .service_builder(&ServiceName::new(&names.status_consumer()).unwrap())
        .publish_subscribe::<fitroom_shared_types::status::StatusSample>()
        .open()
        .unwrap();
    let mut held_status = Vec::new();
    while let Ok(s) = status.subscriber_builder().create() {
        held_status.push(s);
    }
    assert!(!held_status.is_empty());
    let said = Command::new(env!("CARGO_BIN_EXE_fitroom"))
        .arg("status")
        .args(isolation.args())
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&said.stderr);
    assert!(
        !said.status.success(),
        "exit 0 with an unreadable status: {stderr}"
    );
    assert!(
        stderr.contains(&names.status_consumer())
            && stderr.contains(&me)
            && stderr.contains("`squatter`"),
        "{stderr}"
    );
    drop(held_status);

    // The frames: the squatter holds the free slots, then takes the killed processor's.
    let frames = node
        .service_builder(&ServiceName::new(&names.frames()).unwrap())
        .publish_subscribe::<[u16]>()
        .user_header::<FrameHeader>()
        .open()
        .unwrap();
    let mut held = Vec::new();
    while let Ok(s) = frames.subscriber_builder().create() {
        held.push(s);
    }
    kill_and_take(&isolation, &launcher, "processor", || {
        while let Ok(s) = frames.subscriber_builder().create() {
            held.push(s);
        }
    });
    let frames_name = format!("`{}`", names.frames());
    eventually(
        "the restarted processor naming the squatter",
        Duration::from_secs(30),
        || {
            log_has(
                &log,
                &[
                    &frames_name,
                    "ExceedsMaxSupportedSubscribers",
                    &me,
                    "`squatter`",
                ],
            )
        },
    );
    // Once the squatter is gone, the processor gets its place back and windows flow.
    drop(held);
    let before = read_lines(&output).len();
    eventually("windows again", Duration::from_secs(60), || {
        read_lines(&output).len() > before + 1
    });
}

#[test]
fn a_program_that_takes_the_parameters_writers_slot_is_named_by_the_launcher_and_the_consumer() {
    let _slot = PipelineSlot::take();
    let tmp = tempfile::tempdir().unwrap();
    let isolation = Isolation::new("sqwrite");
    let config = kiosk_config(tmp.path(), &isolation);
    let output = tmp.path().join("parameters.jsonl");
    let log = tmp.path().join("kiosk.log");
    let _show = ShowOnFailure(log.clone());
    let launcher = Launcher::start_with_stderr(&run_args(&config, &output), Stdio::null(), &log);
    eventually("windows flowing", Duration::from_secs(60), || {
        !read_lines(&output).is_empty()
    });
    let names = ServiceNames::new(&isolation.root);
    let node = squatter_node(&isolation);
    let me = format!("pid {}", std::process::id());
    let service = node
        .service_builder(&ServiceName::new(&names.simulation_parameters()).unwrap())
        .publish_subscribe::<SimulationParameters>()
        .open()
        .unwrap();
    let forger = kill_and_take(&isolation, &launcher, "consumer", || {
        service.publisher_builder().create().unwrap()
    });
    let parameters_name = format!("`{}`", names.simulation_parameters());
    // The launcher names the foreign writer and the service.
    eventually(
        "the launcher naming the writer",
        Duration::from_secs(30),
        || {
            log_has(
                &log,
                &[
                    "not one of the kiosk's processes",
                    &parameters_name,
                    &me,
                    "`squatter`",
                ],
            )
        },
    );
    // The restarted consumer, refused the slot, names who holds it.
    eventually(
        "the consumer naming the squatter",
        Duration::from_secs(30),
        || {
            log_has(
                &log,
                &[&parameters_name, "ExceedsMaxSupportedPublishers", &me],
            )
        },
    );
    drop(forger);
    let before = read_lines(&output).len();
    eventually("windows again", Duration::from_secs(60), || {
        read_lines(&output).len() > before + 1
    });
}
