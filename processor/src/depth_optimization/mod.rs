//! Depth map optimisation: Algorithm 1 and equations 1–2 of the paper (section 3.1).
//!
//! The tracked subject's pixels (label = subject, depth ≠ 0) are selected from the label
//! map, every other pixel is given the subject's mean depth, the map is Gaussian-filtered
//! and the result is written back at the subject's pixels. Two variants:
//!
//! - [`FilterMode::Paper`]: exactly that (Alg. 1). Holes (subject label, no reading) take
//!   the mean like the background, so they are never averaged in as zeros.
//! - [`FilterMode::Normalized`] (default): normalised convolution,
//!   `blur(depth · mask) / blur(mask)`, so the silhouette edge is not pulled toward the
//!   mean and holes are filled from their neighbours alone.
//!
//! Outside the image every pixel counts as background (mean depth in the paper variant,
//! weight 0 in the normalised one). Because background is constant (paper) or weightless
//! (normalised), the filter is computed only over the bounding box of the subject's labels
//! — exactly equal to filtering the whole frame, at a fraction of the cost.
//!
//! Within the box, an output pixel outside its row's label extent is 0, so each row is
//! filtered only over the blocks of 16 pixels around its extent: the row pass over the
//! extent, the vertical pass over it widened by the kernel's radius, and the selection
//! of an input row over what the vertical passes of the rows within the radius read.
//! The first pass, which finds the box and the subject's mean, records each row's extent.
//!
//! Single-threaded, the whole filter is one fused stream (`streaming.rs`, see
//! `BENCHMARKS.md`): each ROI row is selected once straight into a padded ring of rows,
//! the vertical passes of two output rows go into two padded rows in one pass over the
//! ring rows they read, and the horizontal pass over each is computed together with the
//! write-back, the hole count and the row's extent. The kernel is symmetric, so every
//! pass takes each pair of equal taps once (`v + w`, then one multiply-add). The rayon
//! variant (`planes.rs`) keeps two frame-sized planes.
//!
//! The kernels (`kernels/`) exist for several instruction sets ([`InstructionSet`]):
//! AVX-512 or AVX2 kernels written with intrinsics, or the portable kernels (the
//! baseline). A new [`GaussianKernel`] runs on the fastest set this CPU has, measured once
//! per process (`dispatch.rs`). Every path is tested against the same f64 reference, and
//! the AVX2 kernels also against the portable ones with fused multiply-adds, bit for bit.
//!
//! The result lives in reused buffers of [`OptimizedDepth`]: after the first frame of a
//! size, optimising a frame allocates nothing.
//!
//! The parts, each depending only on those listed before it: `kernels` (the per-set
//! code, all of the filter's `unsafe`), `settings`, `frame` (the types the passes share),
//! `stats` (pass 1), `streaming` and `planes` (passes 2 and 3), `dispatch` (the measured
//! choice of kernel set), `gaussian` ([`GaussianKernel`]), and this file, the API.

mod dispatch;
mod frame;
mod gaussian;
mod kernels;
mod planes;
mod settings;
mod stats;
mod streaming;

pub use frame::{DepthInput, PixelRect};
pub use gaussian::{GaussianKernel, KernelError};
pub use kernels::{InstructionSet, MAX_KERNEL_SIZE};
pub use settings::{FilterConfig, FilterMode, FilterSettings};

use frame::{FilterFrame, OutputRows, resize};
use stats::{subject_stats, subject_stats_parallel};
use streaming::Scratch;

/// Why a frame could not be optimised.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum OptimizeError {
    #[error(
        "depth has {depth} and labels {labels} pixels, a {width}×{height} frame needs {expected}"
    )]
    Size {
        width: usize,
        height: usize,
        expected: usize,
        depth: usize,
        labels: usize,
    },
    #[error("no pixel carries the subject's label with a depth reading")]
    NoSubjectPixels,
}

/// The output of Alg. 1 and the scratch it is computed in, reused frame after frame.
///
/// The optimised depth is stored for the subject's bounding box only; every pixel outside
/// it is background. A pixel is a subject pixel exactly when its optimised depth is > 0.
#[derive(Clone, Debug, Default)]
pub struct OptimizedDepth {
    image_width: usize,
    image_height: usize,
    roi: PixelRect,
    /// ROI-local, row-major, mm; 0 = not a subject pixel.
    depth_mm: Vec<f32>,
    /// Per ROI row: first and last subject column (image coordinates); `first > last`
    /// when the row has none.
    row_first_u: Vec<u32>,
    row_last_u: Vec<u32>,
    subject_pixels: u32,
    filled_holes: u32,
    mean_depth_mm: f32,
    /// The passes' planes or ring, column-pass rows and masks.
    scratch: Scratch,
    /// Per image row: the first and last column with the subject's label, if any.
    label_extent: Vec<Option<(usize, usize)>>,
}

impl OptimizedDepth {
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Reserves the buffers for frames of up to `pixels` pixels and rows of up to
    /// `max_width`, so the first frames do not allocate either.
    pub fn reserve(&mut self, max_width: usize, pixels: usize, kernel_size: usize) {
        self.scratch.reserve(max_width, pixels, kernel_size);
        self.depth_mm.reserve(pixels);
        let h = pixels / max_width.max(1);
        self.row_first_u.reserve(h);
        self.row_last_u.reserve(h);
        self.label_extent.reserve(h);
    }

    #[must_use]
    pub fn image_width(&self) -> usize {
        self.image_width
    }

    #[must_use]
    pub fn image_height(&self) -> usize {
        self.image_height
    }

    /// Bounding box of the subject's labels (every subject pixel lies inside).
    #[must_use]
    pub fn roi(&self) -> PixelRect {
        self.roi
    }

    /// Subject pixels with a depth reading in the raw frame.
    #[must_use]
    pub fn subject_pixels(&self) -> u32 {
        self.subject_pixels
    }

    /// Holes that were given a depth.
    #[must_use]
    pub fn filled_holes(&self) -> u32 {
        self.filled_holes
    }

    /// Mean raw depth of the subject pixels, mm.
    #[must_use]
    pub fn mean_depth_mm(&self) -> f32 {
        self.mean_depth_mm
    }

    /// Optimised depth at pixel `(u, v)` in mm; 0 when it is not a subject pixel or lies
    /// outside the image.
    #[must_use]
    #[inline]
    pub fn depth_mm_at(&self, u: isize, v: isize) -> f32 {
        let (Ok(u), Ok(v)) = (usize::try_from(u), usize::try_from(v)) else {
            return 0.0;
        };
        if !self.roi.contains(u, v) {
            return 0.0;
        }
        let i = (v - self.roi.v0) * self.roi.width + (u - self.roi.u0);
        self.depth_mm.get(i).copied().unwrap_or(0.0)
    }

    /// Row `v` of the optimised depth inside the box: the depth of pixels
    /// `roi().u0..roi().u0 + roi().width`, in mm (every other pixel of the row is 0);
    /// empty when the row lies outside the box.
    #[must_use]
    pub fn roi_row_mm(&self, v: usize) -> &[f32] {
        let w = self.roi.width;
        v.checked_sub(self.roi.v0)
            .filter(|&i| i < self.roi.height)
            .and_then(|i| self.depth_mm.get(i * w..(i + 1) * w))
            .unwrap_or(&[])
    }

    /// True when `(u, v)` is a subject pixel after optimisation.
    #[must_use]
    #[inline]
    pub fn is_subject(&self, u: isize, v: isize) -> bool {
        self.depth_mm_at(u, v) > 0.0
    }

    /// First and last subject column of row `v`, if it has subject pixels.
    #[must_use]
    pub fn row_extent(&self, v: usize) -> Option<(usize, usize)> {
        if v < self.roi.v0 {
            return None;
        }
        let i = v - self.roi.v0;
        let (first, last) = (*self.row_first_u.get(i)?, *self.row_last_u.get(i)?);
        (first <= last).then_some((first as usize, last as usize))
    }

    /// Topmost and bottommost rows that hold subject pixels.
    #[must_use]
    pub fn row_range(&self) -> Option<(usize, usize)> {
        let top = (0..self.roi.height).find(|&i| self.row_first_u[i] <= self.row_last_u[i])?;
        let bottom = (0..self.roi.height)
            .rev()
            .find(|&i| self.row_first_u[i] <= self.row_last_u[i])?;
        Some((self.roi.v0 + top, self.roi.v0 + bottom))
    }

    /// Runs Alg. 1 on `input` into `self`, single-threaded.
    pub fn optimize(
        &mut self,
        input: &DepthInput<'_>,
        kernel: &GaussianKernel,
        settings: &FilterSettings,
    ) -> Result<(), OptimizeError> {
        self.optimize_with(input, kernel, settings, Passes::Streaming)
    }

    /// Runs Alg. 1 with the row passes spread over rayon's pool.
    pub fn optimize_parallel(
        &mut self,
        input: &DepthInput<'_>,
        kernel: &GaussianKernel,
        settings: &FilterSettings,
    ) -> Result<(), OptimizeError> {
        self.optimize_with(input, kernel, settings, Passes::Planes)
    }

    fn optimize_with(
        &mut self,
        input: &DepthInput<'_>,
        kernel: &GaussianKernel,
        settings: &FilterSettings,
        passes: Passes,
    ) -> Result<(), OptimizeError> {
        let (w, h) = (input.width, input.height);
        let expected = w.saturating_mul(h);
        if input.depth.len() != expected || input.labels.len() != expected || expected == 0 {
            return Err(OptimizeError::Size {
                width: w,
                height: h,
                expected,
                depth: input.depth.len(),
                labels: input.labels.len(),
            });
        }
        self.image_width = w;
        self.image_height = h;
        self.subject_pixels = 0;
        self.filled_holes = 0;
        self.roi = PixelRect::default();

        // Pass 1: the subject's label bounding box, pixel count and depth sum, and each
        // row's label extent.
        let set = kernel.kernel_set();
        resize(&mut self.label_extent, h);
        let stats = if passes == Passes::Planes {
            subject_stats_parallel(input, set, &mut self.label_extent)
        } else {
            subject_stats(input, 0, h, set, &mut self.label_extent)
        };
        if stats.count == 0 {
            return Err(OptimizeError::NoSubjectPixels);
        }
        let mean_mm = stats.mean_mm(input.depth_unit_mm);
        self.subject_pixels = u32::try_from(stats.count).unwrap_or(u32::MAX);
        self.mean_depth_mm = mean_mm;
        let roi = stats.roi();
        self.roi = roi;

        // Passes 2 and 3: the filter over the box, written back at the subject's pixels.
        resize(&mut self.depth_mm, roi.width * roi.height);
        resize(&mut self.row_first_u, roi.height);
        resize(&mut self.row_last_u, roi.height);
        let frame = FilterFrame::new(
            input,
            roi,
            mean_mm,
            kernel.taps(),
            set,
            settings,
            &self.label_extent,
        );
        let out = OutputRows {
            depth_mm: &mut self.depth_mm,
            first_u: &mut self.row_first_u,
            last_u: &mut self.row_last_u,
        };
        self.filled_holes = match passes {
            Passes::Streaming => self.scratch.filter(&frame, out),
            Passes::Planes => planes::filter(&frame, self.scratch.planes(), out),
            #[cfg(test)]
            Passes::StreamingPortableFma => self.scratch.filter_portable_fma(&frame, out),
        };
        Ok(())
    }
}

/// How [`OptimizedDepth::optimize_with`] runs passes 2 and 3.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Passes {
    /// Fused and streamed, single-threaded, on the kernel's instruction set.
    Streaming,
    /// Over whole-frame planes with rayon.
    Planes,
    /// Streamed with the portable kernels using fused multiply-adds (`f32::mul_add`,
    /// whatever the CPU), whose results the AVX2 kernels reproduce bit for bit.
    #[cfg(test)]
    StreamingPortableFma,
}

#[cfg(test)]
pub(crate) mod tests;
