//! fitroom's producer library: where depth frames come from, apart from the simulator.
//!
//! - [`source`]: the [`FrameSource`](source::FrameSource) trait every source implements
//!   (a real sensor, the synthetic sensor of `fitroom-world`, a recording) and its
//!   [`SourceError`](source::SourceError);
//! - [`recording`]: contract 2, the on-disk recording: its validating reader (a
//!   `FrameSource` that replays it) and its writer;
//! - [`truth`]: contract 2's `truth.json`, the ground truth a recording may carry, as
//!   data (computing it from a body is `fitroom-world`'s job).
//!
//! The layering is `fitroom-shared-types` ← `fitroom-producer` ← `fitroom-world`; the IPC
//! process that publishes a source's frames lives in the launcher.

#![cfg_attr(test, allow(clippy::unwrap_used))]

pub mod recording;
pub mod source;
pub mod truth;
