//! fitroom's transport: the ONE place that opens iceoryx2 nodes, services and ports.
//!
//! The three processes (and the load test's taps) see only what this crate offers:
//!
//! - [`hops`]: each hop of the pipeline (frames, measurements, simulation parameters)
//!   declared once, as data — payload and user header types, queue depth, overflow,
//!   history, publisher and subscriber limits, the acknowledgement channel of lossless
//!   mode. Both ends open a hop from the same declaration, so they cannot disagree.
//! - [`Transport`]: a process's node (prefix, dead-node cleanup) and the writers and
//!   readers it opens from those declarations.
//! - [`ParametersWriter`]: the consumer's contract-3 writers, one per layout of the
//!   sample, each layout on its own service for ever (an upgrade never breaks a binary
//!   simulator).
//! - [`HopWriter`] / [`HopReader`]: the data service bundled with its wake-up event and,
//!   in lossless mode, the acknowledgement channel (iceoryx2's `CustomPublisher` pattern).
//! - [`credit`]: lossless credit, bounded waits and the final acknowledgement, as pure
//!   logic over a caller-supplied clock (unit-tested without processes).
//! - [`sched`]: scheduling for the sensor path (`[scheduling]`: real-time policy or
//!   nice, CPU affinity, `mlockall`, pre-faulted shared memory), never fatal.
//! - [`pacing`]: when the processor polls for its next frame instead of sleeping on the
//!   frame's event (`[scheduling] spin-before-frame-us`), as pure logic.
//! - [`stats`]: per-hop counters, frame-id gaps and the latency histogram.
//! - [`status`]: a process's counters as one JSON document, published once a second on
//!   its status service and written with `--stats-json`.
//! - [`event_loop`]: the WaitSet loop every node runs: listeners, deadlines, intervals;
//!   only SIGTERM/SIGINT end it, any other interrupting signal is waited through.
//! - [`cli`]: the arguments every process shares, logging set-up and exit codes.
//!
//! Everything is generic over the iceoryx2 service type: processes use [`Ipc`], the
//! in-process tests of the node loops use [`Local`].

#![cfg_attr(test, allow(clippy::unwrap_used))]

pub mod cli;
pub mod credit;
mod error;
pub mod event_loop;
mod holders;
pub mod hops;
mod node;
pub mod pacing;
mod parameters;
mod ports;
pub mod sched;
pub mod stats;
pub mod status;
mod unsized_segments;

pub use error::TransportError;
pub use event_loop::{Ended, Flow, Pacing, Wake, WakeKey, Wakers};
pub use holders::{PortHolder, PortKind};
pub use hops::{
    FRAMES, Hop, HopDecl, MEASUREMENTS, PARAMETERS_LAYOUT_HOPS, SIMULATION_PARAMETERS,
    SIMULATION_PARAMETERS_V2, STATUS_CONSUMER, STATUS_LAUNCHER, STATUS_PROCESSOR, STATUS_PRODUCER,
    parameters_hop, status_hop_of,
};
pub use node::{
    DeadNodeCleanup, Transport, check_prefix_files, clean_up_dead_nodes, iceoryx2_config,
    remove_broken_services, remove_dead_nodes, remove_prefix_management_file,
    remove_unsized_segments, validate_ipc,
};
pub use parameters::ParametersWriter;
pub use ports::{
    Attachable, HopHeader, HopPayload, HopPorts, HopReader, HopWriter, KnownReaders, Publish,
    ReaderRole,
};

/// The iceoryx2 service types a node can run on.
pub use iceoryx2::service::Service;

/// A service type whose listeners a WaitSet can wait on (both of fitroom's are).
pub trait NodeService: Service + 'static {
    #[doc(hidden)]
    fn multiplexed(listener: &iceoryx2::port::listener::Listener<Self>) -> &(dyn Multiplexed + '_);
}

#[doc(hidden)]
pub trait Multiplexed: iceoryx2::prelude::SynchronousMultiplexing + std::fmt::Debug {}
impl<T: iceoryx2::prelude::SynchronousMultiplexing + std::fmt::Debug> Multiplexed for T {}

impl NodeService for Ipc {
    fn multiplexed(listener: &iceoryx2::port::listener::Listener<Self>) -> &(dyn Multiplexed + '_) {
        listener
    }
}

impl NodeService for Local {
    fn multiplexed(listener: &iceoryx2::port::listener::Listener<Self>) -> &(dyn Multiplexed + '_) {
        listener
    }
}

/// Inter-process shared memory: what the kiosk's processes use.
pub type Ipc = iceoryx2::service::ipc::Service;

/// Process-local memory: the in-process tests of the node loops.
pub type Local = iceoryx2::service::local::Service;
