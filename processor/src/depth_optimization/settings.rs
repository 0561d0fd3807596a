//! Alg. 1's settings: the configuration file's `[filter]` table and the per-frame part of
//! it that [`OptimizedDepth::optimize`](super::OptimizedDepth::optimize) takes.
//!
//! The stage's own settings live here, beside the algorithm they select, so that this
//! module depends on nothing above it; `config` only composes them into the processor's
//! configuration.

use serde::{Deserialize, Serialize};

/// How Alg. 1 filters the subject's depth.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FilterMode {
    /// Alg. 1 as written: background and holes take the subject's mean depth, then a
    /// Gaussian filter, written back at subject pixels.
    Paper,
    /// Normalised convolution `blur(depth · mask) / blur(mask)`: the silhouette edge is
    /// not pulled toward the mean and holes are filled from their neighbours.
    #[default]
    Normalized,
}

/// Alg. 1 settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct FilterConfig {
    pub mode: FilterMode,
    /// Gaussian kernel size in pixels (odd, 1..=63); 1 disables smoothing.
    pub kernel_size: usize,
    /// Gaussian σ in pixels.
    pub sigma_px: f32,
    /// Give holes (subject label, depth 0) a filtered depth.
    pub fill_holes: bool,
    /// Normalised mode: fill a hole only where at least this fraction of the kernel's
    /// weight falls on subject pixels with a reading.
    pub hole_min_weight: f32,
}

impl FilterConfig {
    /// The default kernel size, which the dispatcher also times the kernel sets with.
    pub(super) const DEFAULT_KERNEL_SIZE: usize = 5;
}

impl Default for FilterConfig {
    fn default() -> Self {
        Self {
            mode: FilterMode::Normalized,
            kernel_size: Self::DEFAULT_KERNEL_SIZE,
            // OpenCV's σ for a 5-tap kernel (0.3·((5−1)/2 − 1) + 0.8).
            sigma_px: 1.1,
            fill_holes: true,
            hole_min_weight: 0.3,
        }
    }
}

/// How Alg. 1 treats the frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FilterSettings {
    pub mode: FilterMode,
    /// Give holes (subject label, no reading) a filtered depth and count them as subject.
    pub fill_holes: bool,
    /// Normalised mode: a hole is filled only where the subject's kernel weight around it
    /// is at least this (0..1); elsewhere it stays a hole.
    pub hole_min_weight: f32,
}

impl FilterConfig {
    /// The per-frame part of these settings, as
    /// [`OptimizedDepth::optimize`](super::OptimizedDepth::optimize) takes it (the kernel
    /// is built once from `kernel_size` and `sigma_px`, see `ProcessorConfig::kernel`).
    #[must_use]
    pub fn settings(&self) -> FilterSettings {
        FilterSettings {
            mode: self.mode,
            fill_holes: self.fill_holes,
            hole_min_weight: self.hole_min_weight,
        }
    }
}
