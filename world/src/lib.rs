//! fitroom's synthetic world: the sensor that stands in for a camera and its ground truth.
//!
//! Real ANSUR II people ([`anthropometry`]) built as posed bodies ([`body`], over the
//! primitives of [`geometry`]), rendered by a pinhole depth camera ([`render`]) with a
//! real sensor's faults ([`faults`]), streamed by the [`synthetic`] sensor (a
//! `fitroom_producer::source::FrameSource`), with the contract-2 ground truth of each
//! subject ([`truth`], its tape girths from [`girths`]) and a false-colour [`preview`]
//! of a frame. [`source_config`] is the configuration file's `[source]` section and
//! opens the source it names (the synthetic sensor or a recording).
//!
//! The layering is `fitroom-shared-types` ← `fitroom-producer` (the `FrameSource` trait,
//! recordings, `truth.json`) ← `fitroom-world`.

#![cfg_attr(test, allow(clippy::unwrap_used))]

pub mod anthropometry;
pub mod body;
pub mod faults;
pub mod geometry;
pub mod girths;
pub mod landmarks;
pub mod mesh;
pub mod mesh_body;
pub mod preview;
pub mod render;
pub mod source_config;
pub mod synthetic;
pub mod tracker_model;
pub mod truth;

pub use source_config::{OpenSourceError, Rate, SourceConfig, SourceKind, open_source};
