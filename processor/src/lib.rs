//! fitroom's processor library: the paper's per-frame method (Gultepe & Gudukbay,
//! sections 3.1–3.2) as pure code over slices — no IPC, no clock, no file per frame.
//!
//! - [`depth_optimization`]: Algorithm 1, eq. 1–2 (subject depth, mean fill, Gaussian);
//! - [`sphere_fitting`]: Algorithm 2, eq. 3–5 (one collision sphere per joint);
//! - [`body_dimensions`]: Table 1, Algorithm 3's measurements, eq. 6–7;
//! - [`floor`]: the floor as a plane (reported by the source, or fitted to the
//!   background), so heights are measured along its normal;
//! - [`proportions`]: Table 1's ratios as data (the paper's canon, an ANSUR II fit);
//! - [`frame_processor`]: the orchestration into a `FrameMeasurement`;
//! - [`config`]: the paper's readings and the improvements, selectable: composes each
//!   stage's settings (which live beside their algorithm) and resolves the kernel and
//!   the proportion table.

#![cfg_attr(test, allow(clippy::unwrap_used))]

pub mod body_dimensions;
pub mod config;
mod crown;
pub mod depth_optimization;
pub mod floor;
pub mod frame_processor;
pub mod girths;
pub mod proportions;
mod shoulder_contour;
pub mod shoulders;
pub mod sphere_fitting;
pub mod turn;

// Each stage's settings from their home beside the algorithm; the composition from
// `config`.
pub use body_dimensions::{
    BodyConfig, Combine, DirectDepth, FloorMethod, HeightFrom, ShoulderWidthMethod, TermUse,
};
pub use config::{ConfigError, ProcessorConfig};
pub use depth_optimization::{FilterConfig, FilterMode};
pub use frame_processor::{FrameProcessor, Stage};
pub use proportions::{ProportionTable, ProportionsError};
pub use sphere_fitting::SphereMethod;
