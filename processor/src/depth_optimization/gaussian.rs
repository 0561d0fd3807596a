//! The Gaussian kernel of eq. 2 and the kernel set its filter runs on.

use super::dispatch;
use super::kernels::{InstructionSet, KernelSet, MAX_KERNEL_SIZE};

/// A normalised, odd-sized 1-D Gaussian kernel (the 2-D filter is its outer product).
#[derive(Clone, Debug, PartialEq)]
pub struct GaussianKernel {
    taps: Vec<f32>,
    simd: KernelSet,
}

/// The kernel size or σ is unusable.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum KernelError {
    #[error("kernel size {0} must be odd and between 1 and 63")]
    Size(usize),
    #[error("sigma {0} px must be finite and positive")]
    Sigma(f32),
}

impl GaussianKernel {
    /// Taps `exp(-i² / 2σ²)` for `i` in `-r..=r` (`size = 2r + 1`), normalised to sum 1.
    ///
    /// The kernel runs on the fastest instruction set this CPU has, measured once per
    /// process when the first kernel is built (well under a millisecond per candidate,
    /// see `dispatch.rs`); [`GaussianKernel::with_instruction_set`] overrides the choice.
    pub fn new(size: usize, sigma_px: f32) -> Result<Self, KernelError> {
        if size.is_multiple_of(2) || size > MAX_KERNEL_SIZE {
            return Err(KernelError::Size(size));
        }
        if !(sigma_px.is_finite() && sigma_px > 0.0) {
            return Err(KernelError::Sigma(sigma_px));
        }
        let r = (size / 2) as f64;
        let s = f64::from(sigma_px);
        let raw: Vec<f64> = (0..size)
            .map(|i| {
                let x = i as f64 - r;
                (-x * x / (2.0 * s * s)).exp()
            })
            .collect();
        let sum: f64 = raw.iter().sum();
        Ok(Self {
            taps: raw.iter().map(|w| (w / sum) as f32).collect(),
            simd: dispatch::kernel_set(),
        })
    }

    /// The kernel without SIMD dispatch (the baseline code path), for testing both.
    #[must_use]
    pub fn baseline(mut self) -> Self {
        self.simd = KernelSet::BASELINE;
        self
    }

    /// The kernel on instruction set `set`, or `None` when this CPU lacks it (for tests
    /// and benchmarks of every path; [`GaussianKernel::new`] picks the fastest).
    #[must_use]
    pub fn with_instruction_set(mut self, set: InstructionSet) -> Option<Self> {
        self.simd = KernelSet::from_set(set)?;
        Some(self)
    }

    /// The instruction set this kernel's filter runs on.
    #[must_use]
    pub fn instruction_set(&self) -> InstructionSet {
        self.simd.set()
    }

    /// The kernel set behind [`GaussianKernel::instruction_set`], for the passes.
    pub(super) fn kernel_set(&self) -> KernelSet {
        self.simd
    }

    #[must_use]
    pub fn taps(&self) -> &[f32] {
        &self.taps
    }

    /// Half-width `r` of the kernel (size = 2r + 1).
    #[must_use]
    pub fn radius(&self) -> usize {
        self.taps.len() / 2
    }

    /// `dst[x] = Σ_t taps[t] · src[x + t]`; `src` must hold `dst.len() + size - 1` values.
    pub fn convolve_row(&self, src: &[f32], dst: &mut [f32]) {
        self.simd.convolve_row(src, &self.taps, dst);
    }

    /// `dst[x] = Σ_t taps[t] · rows[t][x]`: the vertical pass over `size` consecutive rows
    /// of a plane with row stride `stride`, starting at `plane[0]`.
    pub fn convolve_column(&self, plane: &[f32], stride: usize, dst: &mut [f32]) {
        self.simd.convolve_column(plane, stride, &self.taps, dst);
    }
}
