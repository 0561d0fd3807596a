//! fitroom's producer: where depth frames come from. A real sensor, the synthetic
//! sensor (bodies of real ANSUR II people rendered by a pinhole camera with a real
//! sensor's faults, with ground truth), or a contract-2 recording replayed.

#![cfg_attr(test, allow(clippy::unwrap_used))]

pub mod anthropometry;
pub mod body;
pub mod faults;
pub mod geometry;
pub mod ipc;
pub mod preview;
pub mod record;
pub mod recording;
pub mod render;
pub mod source;
pub mod synthetic;
pub mod truth;
