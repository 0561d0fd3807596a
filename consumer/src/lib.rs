//! The consumer's pure core: Alg. 4's one-second temporal averaging of the processor's
//! per-frame measurements, the per-shopper sessions that decide when a window is complete,
//! and Alg. 3's scale factors of the avatar and the garment (lines 13 and 22), which fill
//! contract 3's [`SimulationParameters`](fitroom_shared_types::SimulationParameters).
//!
//! Nothing here reads a clock, a file or the environment: the IPC loop feeds
//! [`SessionTracker::push`] one [`FrameMeasurement`](fitroom_shared_types::FrameMeasurement)
//! at a time and publishes what it returns.

#![cfg_attr(test, allow(clippy::unwrap_used))]

pub mod config;
pub mod garments;
pub mod scale;
pub mod sessions;
pub mod temporal_averaging;

pub use config::{ConfigError, ConsumerConfig, SessionConfig, WindowConfig};
pub use garments::{
    AvatarReference, BodyDimension, Cut, Garment, GarmentCatalogue, GarmentError, GarmentSize,
    ReferenceBody, SizeChoice,
};
pub use scale::{ScaleFactors, ZScale, scale_factors};
pub use sessions::{
    EndReason, Rejection, SessionEvent, SessionTracker, TrackerStats, measure_of, size_words,
    size_words_of_json,
};
pub use temporal_averaging::{
    Averaging, FrameSample, PushOutcome, SphereEstimate, ValueEstimate, WindowAverager,
    WindowEstimate,
};
