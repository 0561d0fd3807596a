//! `fitroom loadtest` (issue 5): the three real processes (`fitroom producer`,
//! `processor`, `consumer`) driven by the synthetic sensor in its fast `cycle` mode for a
//! set duration, at a target rate and sensor preset, with live or lossless delivery,
//! measured from outside:
//!
//! - the harness subscribes over iceoryx2 (an extra subscriber beside the consumer) to the
//!   measurements and simulation-parameters services — and, in live delivery, to the
//!   frames' headers — and builds hdrhistogram latency histograms of every hop from the
//!   `CLOCK_MONOTONIC` stamps they carry ([`latency`]);
//! - it samples each process's CPU time and RSS from `/proc` while they run, and the
//!   `/dev/shm` footprint of the run's iceoryx2 prefix ([`procfs`]);
//! - it reads the processes' own counters from the documents they write with
//!   `--stats-json` ([`counters`]) and accounts for
//!   every frame: offered = delivered + the drops of each stage ([`report`]).
//!
//! - with `--background-load N` it runs N threads that behave like a cloth simulator
//!   and its renderer beside the pipeline, for a known, repeatable contention
//!   ([`background`]).
//!
//! - with `--repeat N` it runs the same configuration N times and reports the median of
//!   each figure ([`repeat`]).
//!
//! Each run has its own service root and iceoryx2 prefix, stops the processes in pipeline
//! order (SIGTERM, SIGKILL after a grace period) and removes what iceoryx2 left.

pub mod args;
pub mod background;
pub mod counters;
pub mod latency;
pub mod plot;
pub mod procfs;
pub mod repeat;
pub mod report;
mod run;

pub use args::{Delivery, LoadtestArgs, TargetRate};
pub use report::Report;
pub use run::{run, run_report};
