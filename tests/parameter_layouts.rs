//! An upgrade never breaks a binary simulator (docs/contracts.md, "Layouts of the
//! parameters sample"). A simulator built against the release that froze the layouts
//! declares layout 1 of the contract-3 sample, 936 bytes under the type name
//! `fitroom::SimulationParameters::v1` on `<root>/simulation-parameters`, and iceoryx2
//! opens a service only for exactly that name and size. Here that simulator is a frozen
//! copy of that struct, written out field by field as a simulator's author would (not
//! fitroom's type), and it must keep receiving windows:
//!
//! - from a later build whose sample has grown (a test-only layout 3, appended to this
//!   release's layout 2 as the contract's rule says), published through the consumer's
//!   own publishing path ([`ParametersWriter`]): layout 1 on the old service, layout 2
//!   (this release's simulators) and layout 3 beside it;
//! - from the real kiosk of this release (which publishes layouts 1 and 2).

#![allow(clippy::unwrap_used)]

use std::process::Stdio;
use std::time::Duration;

use bytemuck::{Pod, Zeroable};
use fitroom_shared_types::parameters::PARAMETERS_LAYOUTS;
use fitroom_shared_types::{Measure, SimulationParameters, SimulationParametersV2};
use fitroom_transport::{
    Ipc, ParametersWriter, SIMULATION_PARAMETERS, SIMULATION_PARAMETERS_V2, Transport,
    parameters_hop,
};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

mod support;

use support::*;

// ---- the frozen copy: layout 1 as a simulator built against this release declares it --

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable, ZeroCopySend)]
struct FrozenSphere {
    center_mm: [f32; 3],
    radius_mm: f32,
    radius_stddev_mm: f32,
    frames_used: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable, ZeroCopySend)]
struct FrozenCapsule {
    start_mm: [f32; 3],
    start_radius_mm: f32,
    end_mm: [f32; 3],
    end_radius_mm: f32,
}

/// docs/contracts.md's `SimulationParameters` table as of layout 1, frozen.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable, ZeroCopySend)]
#[type_name("fitroom::SimulationParameters::v1")]
struct FrozenLayout1 {
    session: u64,
    first_timestamp_us: u64,
    last_timestamp_us: u64,
    last_capture_monotonic_ns: u64,
    emitted_monotonic_ns: u64,
    version: u32,
    subject: u32,
    source_id: u32,
    frames_used: u32,
    frames_rejected: u32,
    window: u32,
    body_mm: [f32; 11],
    body_stddev_mm: [f32; 11],
    spheres: [FrozenSphere; 15],
    avatar_scale: [f32; 3],
    garment_scale: [f32; 3],
    garment_id: [u8; 32],
    capsules: [FrozenCapsule; 10],
    garment_size: [u8; 8],
    garment_cut: u32,
    garment_size_margin: f32,
    floor_point_mm: [f32; 3],
    floor_normal: [f32; 3],
    floor_source: u32,
    _pad_floor: u32,
}

const _: () = assert!(size_of::<FrozenLayout1>() == 936 && align_of::<FrozenLayout1>() == 8);

// ---- a later release's grown sample (test-only) -----------------------------------------

/// A layout 3 as the contract's rule makes it: this release's layout 2 (itself layout 1
/// and the girths) unchanged, then the new fields.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable, ZeroCopySend)]
#[type_name("fitroom::SimulationParameters::v3")]
struct GrownLayout3 {
    layout2: SimulationParametersV2,
    /// Some measure a later release adds.
    neck_girth_mm: f32,
    _reserved: [u32; 15],
}

const LAYOUT_3: fitroom_transport::Hop<GrownLayout3, ()> = parameters_hop(
    "simulation-parameters/v3",
    |names| names.simulation_parameters_layout(3),
    |names| names.simulation_parameters_layout_event(3),
);

fn window(session: u64, index: u32) -> GrownLayout3 {
    let mut p = SimulationParameters::zeroed();
    p.version = 1;
    p.session = session;
    p.window = index;
    p.subject = 3;
    p.frames_used = 30;
    p.first_timestamp_us = 1_000 * u64::from(index);
    p.last_timestamp_us = 1_000 * u64::from(index) + 966_666;
    p.body_mm = [f32::NAN; 11];
    p.body_mm[Measure::Height.index()] = 1774.0687 + index as f32;
    p.body_mm[Measure::ShoulderWidth.index()] = 401.5;
    p.spheres[4].center_mm = [-180.0, 1400.0, 2900.0];
    p.spheres[4].radius_mm = 61.25;
    p.capsules[9].end_radius_mm = 88.0;
    p.set_garment_id("tshirt");
    p.set_garment_size("L");
    p.garment_cut = 2;
    p.garment_size_margin = 0.031;
    p.floor_normal = [0.0, 1.0, 0.0];
    p.floor_source = 3;
    let mut layout2 = SimulationParametersV2::from_layout1(p);
    layout2.set_body(Measure::ChestGirth, 990.0 + index as f32, 4.0);
    layout2.set_body(Measure::WaistGirth, 820.0, 3.0);
    layout2.garment_size_margin_mm = 12.5;
    layout2.garment_size_dimension = Measure::ChestGirth.index() as u32 + 1;
    GrownLayout3 {
        layout2,
        neck_girth_mm: 380.0,
        _reserved: [0; 15],
    }
}

fn simulator_node(isolation: &Isolation) -> Node<ipc::Service> {
    NodeBuilder::new()
        .config(&isolation.iceoryx2_config())
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .unwrap()
}

/// What a simulator built against this release opens: the literal name, its layout, no
/// settings (as `shared-types/examples/simulator.rs` does).
fn frozen_subscriber(
    node: &Node<ipc::Service>,
    root: &str,
) -> Subscriber<ipc::Service, FrozenLayout1, ()> {
    node.service_builder(&ServiceName::new(&format!("{root}/simulation-parameters")).unwrap())
        .publish_subscribe::<FrozenLayout1>()
        .open_or_create()
        .unwrap()
        .subscriber_builder()
        .create()
        .unwrap()
}

fn receive_all<T: std::fmt::Debug + Copy + ZeroCopySend>(
    subscriber: &Subscriber<ipc::Service, T, ()>,
    count: usize,
) -> Vec<T> {
    let mut received = Vec::new();
    eventually("the windows", Duration::from_secs(30), || {
        while let Some(sample) = subscriber.receive().unwrap() {
            received.push(*sample.payload());
        }
        received.len() >= count
    });
    received
}

#[test]
fn the_table_of_layouts_names_the_frozen_copys_type_and_size() {
    // SAFETY: `type_name` only returns the derive's string.
    let frozen_name = unsafe { <FrozenLayout1 as ZeroCopySend>::type_name() };
    let layout1 = PARAMETERS_LAYOUTS[0];
    assert_eq!(layout1.layout, 1);
    assert_eq!(layout1.type_name, frozen_name);
    assert_eq!(layout1.size, size_of::<FrozenLayout1>());
    // SAFETY: as above.
    let live_name = unsafe { <SimulationParameters as ZeroCopySend>::type_name() };
    assert_eq!(live_name, frozen_name, "layout 1's type name changed");
}

#[test]
fn a_simulator_of_layout_1_receives_every_window_from_a_build_whose_sample_grew() {
    let isolation = Isolation::new("grown");
    let ipc = isolation.ipc();
    // The later build: its consumer's publishing path with a grown newest layout.
    let transport = Transport::<Ipc>::open(&ipc, "fitroom-consumer").unwrap();
    let mut writer = ParametersWriter::<Ipc, GrownLayout3>::without_layouts()
        .with_layout(&transport, SIMULATION_PARAMETERS)
        .unwrap()
        .with_layout(&transport, SIMULATION_PARAMETERS_V2)
        .unwrap()
        .with_layout(&transport, LAYOUT_3)
        .unwrap();
    assert_eq!(
        writer.service_names(),
        [
            format!("{}/simulation-parameters", isolation.root),
            format!("{}/simulation-parameters/v2", isolation.root),
            format!("{}/simulation-parameters/v3", isolation.root)
        ]
    );

    // A simulator built against this release, and one built against the later one.
    let node = simulator_node(&isolation);
    let old = frozen_subscriber(&node, &isolation.root);
    let wake = node
        .service_builder(
            &ServiceName::new(&format!("{}/simulation-parameters/ready", isolation.root)).unwrap(),
        )
        .event()
        .open_or_create()
        .unwrap()
        .listener_builder()
        .create()
        .unwrap();
    let subscribe = |layout: u32| {
        node.service_builder(
            &ServiceName::new(&format!(
                "{}/simulation-parameters/v{layout}",
                isolation.root
            ))
            .unwrap(),
        )
    };
    let this = subscribe(2)
        .publish_subscribe::<SimulationParametersV2>()
        .open()
        .unwrap()
        .subscriber_builder()
        .create()
        .unwrap();
    let new = subscribe(3)
        .publish_subscribe::<GrownLayout3>()
        .open()
        .unwrap()
        .subscriber_builder()
        .create()
        .unwrap();
    writer.welcome_late_readers();

    let sent: Vec<GrownLayout3> = (1..=3).map(|i| window(41, i)).collect();
    for w in &sent {
        writer.publish(w).unwrap();
    }
    assert!(
        wake.try_wait(|_| {}).unwrap() > 0,
        "the layout-1 simulator was not woken"
    );
    let got_old = receive_all(&old, sent.len());
    let got_new = receive_all(&new, sent.len());
    assert_eq!(got_old.len(), sent.len());
    for (old, sent) in got_old.iter().zip(&sent) {
        // Every byte of layout 1, NaNs included, as the later build filled it.
        assert_eq!(
            bytemuck::bytes_of(old),
            bytemuck::bytes_of(&sent.layout2.layout1)
        );
        assert_eq!(old.session, 41);
        assert_eq!(old.window, sent.layout2.window);
        assert_eq!(old.body_mm[0], sent.layout2.body_mm[0]);
        assert_eq!(&old.garment_id[..6], b"tshirt");
        assert_eq!(old.floor_source, 3);
        assert_eq!(old.spheres[4].radius_mm, 61.25);
    }
    // This release's simulators (layout 2) get their prefix, girths included.
    let got_this = receive_all(&this, sent.len());
    assert_eq!(got_this.len(), sent.len());
    for (this, sent) in got_this.iter().zip(&sent) {
        assert_eq!(bytemuck::bytes_of(this), bytemuck::bytes_of(&sent.layout2));
        assert_eq!(
            this.body(Measure::ChestGirth),
            sent.layout2.body(Measure::ChestGirth)
        );
    }
    for (new, sent) in got_new.iter().zip(&sent) {
        assert_eq!(bytemuck::bytes_of(new), bytemuck::bytes_of(sent));
    }
}

#[test]
fn iceoryx2_refuses_a_grown_sample_under_layout_1s_name() {
    // Why each layout needs its own service: a build that grew the sample in place, under
    // the same name (what 568 → 936 bytes did), shuts layout 1's simulators out.
    let isolation = Isolation::new("inplace");
    let node = simulator_node(&isolation);
    #[repr(C)]
    #[derive(Clone, Copy, Debug, ZeroCopySend)]
    #[type_name("fitroom::SimulationParameters::v1")]
    struct GrownInPlace {
        layout1: FrozenLayout1,
        more: [f32; 16],
    }
    let name = ServiceName::new(&format!("{}/simulation-parameters", isolation.root)).unwrap();
    let _grown = node
        .service_builder(&name)
        .publish_subscribe::<GrownInPlace>()
        .create()
        .unwrap();
    let refused = node
        .service_builder(&name)
        .publish_subscribe::<FrozenLayout1>()
        .open();
    assert!(
        matches!(
            refused,
            Err(iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError::IncompatibleTypes)
        ),
        "{:?}",
        refused.err()
    );
}

#[test]
fn a_simulator_declared_from_the_frozen_copy_receives_the_kiosks_windows() {
    let _slot = PipelineSlot::take();
    let tmp = tempfile::tempdir().unwrap();
    let isolation = Isolation::new("frozen");
    let config = kiosk_config(tmp.path(), &isolation);
    let output = tmp.path().join("parameters.jsonl");
    let node = simulator_node(&isolation);
    let subscriber = frozen_subscriber(&node, &isolation.root);
    let log = tmp.path().join("kiosk.log");
    let _show = ShowOnFailure(log.clone());
    let _launcher = Launcher::start_with_stderr(&run_args(&config, &output), Stdio::null(), &log);
    let received: Vec<SimulationParameters> = receive_all(&subscriber, 2)
        .into_iter()
        .map(bytemuck::cast)
        .collect();
    // The consumer writes the line after it published the sample.
    let line_of = |p: &SimulationParameters| {
        read_lines(&output)
            .into_iter()
            .find(|l| l.session == p.session && l.window.index == p.window)
    };
    eventually(
        "the windows in the output file",
        Duration::from_secs(10),
        || received.iter().all(|p| line_of(p).is_some()),
    );
    for p in &received {
        // Layout 1 carries the line less layout 2's additions (the girths).
        assert_eq!(
            line_of(p).map(|l| l.as_layout1()),
            Some(p.to_json()),
            "not the kiosk's line"
        );
    }
}
