//! The pipeline's hops, each declared ONCE: both ends open a hop from this declaration,
//! so a writer and its reader cannot ask for different settings.
//!
//! | hop | payload + user header | queue | overflow | history | acknowledged |
//! |---|---|---|---|---|---|
//! | frames | `[u16]` + [`FrameHeader`] | `ipc.frame-queue` | safe (live) / lossless | 0 | in lossless mode |
//! | measurements | [`FrameMeasurement`] | `ipc.measurement-queue` | safe (live) / lossless | 0 | in lossless mode |
//! | simulation-parameters | [`SimulationParameters`] | 4 | always safe | 1 (late joiners) | never |
//! | status/`<role>` | [`StatusSample`] (JSON) | 1 | always safe | 1 (late joiners) | never |
//!
//! Every hop is paired with an event service (`<name>/ready`) that wakes its readers; an
//! acknowledged hop also has `<name>/consumed` (`u64`: the last id its reader took) and
//! `<name>/consumed/ready`, the writer's credit in lossless mode.

use std::marker::PhantomData;

use fitroom_shared_types::services::{IpcConfig, ServiceNames};
use fitroom_shared_types::status::StatusSample;
use fitroom_shared_types::{
    FrameHeader, FrameMeasurement, SimulationParameters, SimulationParametersV2,
};

/// How deep a hop's subscriber queue is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum QueueDepth {
    /// `ipc.frame-queue`.
    FrameQueue,
    /// `ipc.measurement-queue`.
    MeasurementQueue,
    /// A fixed depth.
    Fixed(usize),
}

/// What a hop does when a reader's queue is full.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Overflow {
    /// Live mode: the oldest sample is dropped (counted by the reader as a gap); lossless
    /// mode (`ipc.lossless`): the writer waits, bounded by `ipc.lossless-timeout-ms`.
    FollowsMode,
    /// Always drop the oldest (the latest value is all a reader wants).
    AlwaysSafe,
}

/// How a service's name is formed from the pipeline's [`ServiceNames`].
pub type NameOf = fn(&ServiceNames) -> String;

/// The settings of one hop, as data.
#[derive(Clone, Copy, Debug)]
pub struct HopDecl {
    /// Short name for messages ("frames").
    pub label: &'static str,
    /// The data service's name under the service root.
    pub service: NameOf,
    /// The event service that wakes the readers.
    pub ready: NameOf,
    /// The acknowledgement services (data, event) of lossless mode; `None`: never
    /// acknowledged.
    pub consumed: Option<(NameOf, NameOf)>,
    pub queue: QueueDepth,
    pub overflow: Overflow,
    /// Samples a late subscriber receives on joining.
    pub history: usize,
    /// Samples a reader may hold at once.
    pub borrowed: usize,
    /// A slice payload whose length is chosen by the writer (frames).
    pub dynamic_slice: bool,
}

/// The settings of one hop resolved against the `[ipc]` section.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct HopSettings {
    pub queue: usize,
    pub safe_overflow: bool,
    pub history: usize,
    pub borrowed: usize,
    /// `ipc.max-publishers`: the pipeline's one writer per hop.
    pub max_publishers: usize,
    pub max_subscribers: usize,
    /// Lossless and acknowledged: the writer sends only on credit.
    pub acknowledged: bool,
}

impl HopDecl {
    /// This hop's settings under `ipc`.
    #[must_use]
    pub fn settings(&self, ipc: &IpcConfig) -> HopSettings {
        let queue = match self.queue {
            QueueDepth::FrameQueue => ipc.frame_queue,
            QueueDepth::MeasurementQueue => ipc.measurement_queue,
            QueueDepth::Fixed(n) => n,
        };
        let safe_overflow = match self.overflow {
            Overflow::FollowsMode => !ipc.lossless,
            Overflow::AlwaysSafe => true,
        };
        HopSettings {
            queue,
            safe_overflow,
            history: self.history,
            borrowed: self.borrowed,
            max_publishers: ipc.max_publishers,
            max_subscribers: ipc.max_subscribers,
            acknowledged: ipc.lossless && self.consumed.is_some(),
        }
    }
}

/// A hop declaration with its payload type `P` and user header `H`.
#[derive(Debug)]
pub struct Hop<P: ?Sized, H> {
    pub decl: HopDecl,
    types: PhantomData<fn(&P, &H)>,
}

impl<P: ?Sized, H> Clone for Hop<P, H> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<P: ?Sized, H> Copy for Hop<P, H> {}

/// Depth frames, producer → processor: `[u16]` (depth then packed labels) with a
/// [`FrameHeader`]; the writer loans and fills the slice in place.
pub const FRAMES: Hop<[u16], FrameHeader> = Hop {
    decl: HopDecl {
        label: "frames",
        service: ServiceNames::frames,
        ready: ServiceNames::frames_event,
        consumed: Some((
            ServiceNames::frames_consumed,
            ServiceNames::frames_consumed_event,
        )),
        queue: QueueDepth::FrameQueue,
        overflow: Overflow::FollowsMode,
        history: 0,
        borrowed: 2,
        dynamic_slice: true,
    },
    types: PhantomData,
};

/// Per-frame measurements, processor → consumer.
pub const MEASUREMENTS: Hop<FrameMeasurement, ()> = Hop {
    decl: HopDecl {
        label: "measurements",
        service: ServiceNames::measurements,
        ready: ServiceNames::measurements_event,
        consumed: Some((
            ServiceNames::measurements_consumed,
            ServiceNames::measurements_consumed_event,
        )),
        queue: QueueDepth::MeasurementQueue,
        overflow: Overflow::FollowsMode,
        history: 0,
        borrowed: 2,
        dynamic_slice: false,
    },
    types: PhantomData,
};

/// A layout `L` of contract 3, consumer → simulators, on the service `service` names:
/// the latest window is kept for a simulator that joins late. Every layout's service has
/// these same settings (docs/contracts.md, "Layouts of the parameters sample").
#[must_use]
pub const fn parameters_hop<L>(label: &'static str, service: NameOf, ready: NameOf) -> Hop<L, ()> {
    Hop {
        decl: HopDecl {
            label,
            service,
            ready,
            consumed: None,
            queue: QueueDepth::Fixed(4),
            overflow: Overflow::AlwaysSafe,
            history: 1,
            borrowed: 2,
            dynamic_slice: false,
        },
        types: PhantomData,
    }
}

/// Contract 3 in the sample's layout 1 ([`SimulationParameters`], frozen), on
/// `<root>/simulation-parameters`: what every simulator built since that layout reads.
pub const SIMULATION_PARAMETERS: Hop<SimulationParameters, ()> = parameters_hop(
    "simulation-parameters",
    ServiceNames::simulation_parameters,
    ServiceNames::simulation_parameters_event,
);

/// Every layout's parameters hop this release publishes, oldest first (one per entry of
/// [`fitroom_shared_types::parameters::PARAMETERS_LAYOUTS`]; the consumer's
/// [`crate::ParametersWriter::open`] opens these, the dead-node repair covers them).
pub const PARAMETERS_LAYOUT_HOPS: [HopDecl; 2] =
    [SIMULATION_PARAMETERS.decl, SIMULATION_PARAMETERS_V2.decl];

/// Contract 3 in the sample's layout 2 ([`SimulationParametersV2`]: layout 1, then the
/// girths), on `<root>/simulation-parameters/v2`: the newest layout, the one fitroom's own
/// readers open.
pub const SIMULATION_PARAMETERS_V2: Hop<SimulationParametersV2, ()> = parameters_hop(
    "simulation-parameters/v2",
    |names| names.simulation_parameters_layout(2),
    |names| names.simulation_parameters_layout_event(2),
);

/// A status hop: one role's counters as a JSON document, written once a second (see
/// [`crate::status`]); the reader keeps only the latest and one that joins late gets it.
const fn status_hop(label: &'static str, service: NameOf, ready: NameOf) -> Hop<StatusSample, ()> {
    Hop {
        decl: HopDecl {
            label,
            service,
            ready,
            consumed: None,
            queue: QueueDepth::Fixed(1),
            overflow: Overflow::AlwaysSafe,
            history: 1,
            borrowed: 1,
            dynamic_slice: false,
        },
        types: PhantomData,
    }
}

/// The launcher's supervision facts (`<root>/status/launcher`).
pub const STATUS_LAUNCHER: Hop<StatusSample, ()> = status_hop(
    "status/launcher",
    ServiceNames::status_launcher,
    ServiceNames::status_launcher_event,
);
/// The producer's counters (`<root>/status/producer`).
pub const STATUS_PRODUCER: Hop<StatusSample, ()> = status_hop(
    "status/producer",
    ServiceNames::status_producer,
    ServiceNames::status_producer_event,
);
/// The processor's counters (`<root>/status/processor`).
pub const STATUS_PROCESSOR: Hop<StatusSample, ()> = status_hop(
    "status/processor",
    ServiceNames::status_processor,
    ServiceNames::status_processor_event,
);
/// The consumer's counters (`<root>/status/consumer`).
pub const STATUS_CONSUMER: Hop<StatusSample, ()> = status_hop(
    "status/consumer",
    ServiceNames::status_consumer,
    ServiceNames::status_consumer_event,
);

/// The status hop of `role` (one of [`fitroom_shared_types::status::STATUS_ROLES`]).
#[must_use]
pub fn status_hop_of(role: &str) -> Option<Hop<StatusSample, ()>> {
    match role {
        "launcher" => Some(STATUS_LAUNCHER),
        "producer" => Some(STATUS_PRODUCER),
        "processor" => Some(STATUS_PROCESSOR),
        "consumer" => Some(STATUS_CONSUMER),
        _ => None,
    }
}

/// The acknowledgement channel's own settings (one `u64`, the latest id, always safe).
pub(crate) const ACK_QUEUE: usize = 1;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn live_hops_overflow_safely_and_lossless_ones_are_acknowledged() {
        let live = IpcConfig::default();
        let lossless = IpcConfig {
            lossless: true,
            ..IpcConfig::default()
        };
        assert!(FRAMES.decl.settings(&live).safe_overflow);
        assert!(!FRAMES.decl.settings(&live).acknowledged);
        assert!(!FRAMES.decl.settings(&lossless).safe_overflow);
        assert!(FRAMES.decl.settings(&lossless).acknowledged);
        assert_eq!(FRAMES.decl.settings(&live).queue, live.frame_queue);
        assert_eq!(
            MEASUREMENTS.decl.settings(&live).queue,
            live.measurement_queue
        );
        // The simulators' hop never waits for a simulator.
        let p = SIMULATION_PARAMETERS.decl.settings(&lossless);
        assert!(p.safe_overflow && !p.acknowledged && p.history == 1);
    }

    #[test]
    fn hop_names_hang_off_the_service_root() {
        let names = ServiceNames::new("kiosk-7");
        assert_eq!((FRAMES.decl.service)(&names), "kiosk-7/frames");
        assert_eq!((FRAMES.decl.ready)(&names), "kiosk-7/frames/ready");
        assert_eq!(
            (SIMULATION_PARAMETERS.decl.service)(&names),
            "kiosk-7/simulation-parameters"
        );
    }

    #[test]
    fn one_parameters_hop_per_layout_on_the_layouts_service() {
        use fitroom_shared_types::parameters::PARAMETERS_LAYOUTS;
        let names = ServiceNames::new("kiosk-7");
        assert_eq!(PARAMETERS_LAYOUT_HOPS.len(), PARAMETERS_LAYOUTS.len());
        for (decl, layout) in PARAMETERS_LAYOUT_HOPS.iter().zip(PARAMETERS_LAYOUTS) {
            assert_eq!(
                (decl.service)(&names),
                names.simulation_parameters_layout(layout.layout)
            );
            assert_eq!(
                (decl.ready)(&names),
                names.simulation_parameters_layout_event(layout.layout)
            );
        }
    }
}
