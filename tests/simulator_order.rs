//! Opening order never matters (docs/contracts.md, "Settings each side may ask for"): a
//! simulator that starts before the kiosk and creates the parameters service with its own
//! settings, and one that starts after the kiosk, both receive the kiosk's windows. The
//! simulator here is played in this process, opening the services the way
//! `shared-types/examples/simulator.rs` does (or, for the early one, the way a careless
//! simulator would: with settings the kiosk does not ask for).

#![allow(clippy::unwrap_used)]

use std::path::Path;
use std::process::Stdio;
use std::time::Duration;

use fitroom_shared_types::services::ServiceNames;
use fitroom_shared_types::{Measure, PARAMETERS_VERSION, SimulationParameters};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

mod support;

use support::*;

fn simulator_node(isolation: &Isolation) -> Node<ipc::Service> {
    NodeBuilder::new()
        .config(&isolation.iceoryx2_config())
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .unwrap()
}

/// Receives until `count` parameter sets arrived (or fails after `timeout`).
fn receive(
    subscriber: &Subscriber<ipc::Service, SimulationParameters, ()>,
    count: usize,
    timeout: Duration,
) -> Vec<SimulationParameters> {
    let mut received = Vec::new();
    eventually("parameters on the simulator's subscriber", timeout, || {
        while let Some(sample) = subscriber.receive().unwrap() {
            received.push(*sample.payload());
        }
        received.len() >= count
    });
    received
}

fn check_against_the_output(received: &[SimulationParameters], output: &Path) {
    // The consumer writes its file from a queue of its own, so a window may reach a
    // simulator before its line reaches the file: wait for every line first.
    let in_file = |lines: &[fitroom_shared_types::SimulationParametersJson]| {
        received.iter().all(|p| {
            lines
                .iter()
                .any(|l| l.session == p.session && l.window.index == p.window)
        })
    };
    eventually(
        "the windows' lines in the output file",
        Duration::from_secs(10),
        || in_file(&read_lines(output)),
    );
    let lines = read_lines(output);
    for p in received {
        assert_eq!(p.version, PARAMETERS_VERSION);
        assert!(p.body(Measure::Height).is_some());
        let line = lines
            .iter()
            .find(|l| l.session == p.session && l.window.index == p.window);
        // A layout-1 reader sees the line less layout 2's additions (the girths).
        assert_eq!(
            line.map(|l| l.as_layout1()),
            Some(p.to_json()),
            "not in the kiosk's output file"
        );
    }
}

#[test]
fn a_simulator_that_created_the_services_before_the_kiosk_receives_its_windows() {
    let _slot = PipelineSlot::take();
    let tmp = tempfile::tempdir().unwrap();
    let isolation = Isolation::new("early");
    let config = kiosk_config(tmp.path(), &isolation);
    // A kiosk configured for 8 subscribers; the simulator creates the service for 4,
    // with iceoryx2's default queue (2) and no history: each of these made the kiosk's
    // consumer exit 1 before.
    let mut text = std::fs::read_to_string(&config).unwrap();
    text.push_str("max-subscribers = 8\n");
    std::fs::write(&config, text).unwrap();

    let node = simulator_node(&isolation);
    let names = ServiceNames::new(&isolation.root);
    let service = node
        .service_builder(&ServiceName::new(&names.simulation_parameters()).unwrap())
        .publish_subscribe::<SimulationParameters>()
        .max_subscribers(4)
        .create()
        .unwrap();
    assert_eq!(service.static_config().history_size(), 0);
    let _event = node
        .service_builder(&ServiceName::new(&names.simulation_parameters_event()).unwrap())
        .event()
        .create()
        .unwrap();
    let subscriber = service.subscriber_builder().create().unwrap();

    let output = tmp.path().join("parameters.jsonl");
    let log = tmp.path().join("kiosk.log");
    let _show = ShowOnFailure(log.clone());
    let _launcher = Launcher::start_with_stderr(&run_args(&config, &output), Stdio::null(), &log);
    let received = receive(&subscriber, 2, Duration::from_secs(60));
    check_against_the_output(&received, &output);
    // The consumer said what differed and what the simulator should ask for instead.
    let said = std::fs::read_to_string(&log).unwrap();
    assert!(
        said.contains("created by another program") && said.contains("history_size is 0"),
        "{said}"
    );
}

#[test]
fn a_simulator_that_starts_after_the_kiosk_receives_the_latest_window_and_the_next() {
    let _slot = PipelineSlot::take();
    let tmp = tempfile::tempdir().unwrap();
    let isolation = Isolation::new("latesim");
    let config = kiosk_config(tmp.path(), &isolation);
    let output = tmp.path().join("parameters.jsonl");
    let _launcher = Launcher::start(&run_args(&config, &output), Stdio::null());
    eventually("parameters flowing", Duration::from_secs(40), || {
        !read_lines(&output).is_empty()
    });

    // As shared-types/examples/simulator.rs opens it: no settings asked for.
    let node = simulator_node(&isolation);
    let names = ServiceNames::new(&isolation.root);
    let service = node
        .service_builder(&ServiceName::new(&names.simulation_parameters()).unwrap())
        .publish_subscribe::<SimulationParameters>()
        .open_or_create()
        .unwrap();
    let subscriber = service.subscriber_builder().create().unwrap();
    // The latest window at once (history), then at least one more.
    let received = receive(&subscriber, 2, Duration::from_secs(30));
    check_against_the_output(&received, &output);
}
