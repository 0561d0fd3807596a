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
//! — exactly equal to filtering the whole frame, at a fraction of the cost. The separable
//! kernel runs tap-major over rows so it vectorises (AVX2 + FMA when the CPU has them).
//! Single-threaded, the two passes are streamed: each horizontally filtered row goes into
//! a small ring of rows that stays in cache, and the per-pixel selection and write-back
//! loops are compiled for AVX2 too (see `BENCHMARKS.md`).
//!
//! The result lives in reused buffers of [`OptimizedDepth`]: after the first frame of a
//! size, optimising a frame allocates nothing.

use serde::{Deserialize, Serialize};

// The stage's own settings live here, beside the algorithm they select, so that this
// module depends on nothing above it; `config` only composes them into the processor's
// configuration.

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

impl Default for FilterConfig {
    fn default() -> Self {
        Self {
            mode: FilterMode::Normalized,
            kernel_size: 5,
            // OpenCV's σ for a 5-tap kernel (0.3·((5−1)/2 − 1) + 0.8).
            sigma_px: 1.1,
            fill_holes: true,
            hole_min_weight: 0.3,
        }
    }
}

/// A normalised, odd-sized 1-D Gaussian kernel (the 2-D filter is its outer product).
#[derive(Clone, Debug, PartialEq)]
pub struct GaussianKernel {
    taps: Vec<f32>,
    simd: Simd,
}

/// Instruction set the convolution uses, detected once.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Simd {
    Baseline,
    #[cfg(target_arch = "x86_64")]
    Avx2Fma,
}

impl Simd {
    fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                return Simd::Avx2Fma;
            }
        }
        Simd::Baseline
    }
}

/// The kernel size or σ is unusable.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum KernelError {
    #[error("kernel size {0} must be odd and between 1 and 63")]
    Size(usize),
    #[error("sigma {0} px must be finite and positive")]
    Sigma(f32),
}

/// Largest supported kernel size.
pub const MAX_KERNEL_SIZE: usize = 63;

impl GaussianKernel {
    /// Taps `exp(-i² / 2σ²)` for `i` in `-r..=r` (`size = 2r + 1`), normalised to sum 1.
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
            simd: Simd::detect(),
        })
    }

    /// The kernel without SIMD dispatch (the baseline code path), for testing both.
    #[must_use]
    pub fn baseline(mut self) -> Self {
        self.simd = Simd::Baseline;
        self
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
        match self.simd {
            Simd::Baseline => convolve_row_generic::<false>(src, &self.taps, dst),
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Simd::Avx2Fma` is only chosen after `is_x86_feature_detected!`
            // confirmed AVX2 and FMA on this CPU.
            Simd::Avx2Fma => unsafe { convolve_row_avx2(src, &self.taps, dst) },
        }
    }

    /// `dst[x] = Σ_t taps[t] · rows[t][x]`: the vertical pass over `size` consecutive rows
    /// of a plane with row stride `stride`, starting at `plane[0]`.
    pub fn convolve_column(&self, plane: &[f32], stride: usize, dst: &mut [f32]) {
        match self.simd {
            Simd::Baseline => convolve_column_generic::<false>(plane, stride, &self.taps, dst),
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as in `convolve_row`, the features were detected at run time.
            Simd::Avx2Fma => unsafe { convolve_column_avx2(plane, stride, &self.taps, dst) },
        }
    }
}

#[inline(always)]
fn madd<const FMA: bool>(acc: f32, k: f32, s: f32) -> f32 {
    if FMA { s.mul_add(k, acc) } else { acc + k * s }
}

/// Outputs computed together, their accumulators held in registers across all taps.
const BLOCK: usize = 16;

#[inline(always)]
fn convolve_row_generic<const FMA: bool>(src: &[f32], taps: &[f32], dst: &mut [f32]) {
    let n = dst.len();
    if taps.is_empty() || src.len() + 1 < n + taps.len() {
        return;
    }
    let mut x = 0;
    while x + BLOCK <= n {
        let mut acc = [0.0f32; BLOCK];
        for (t, &k) in taps.iter().enumerate() {
            let s: &[f32; BLOCK] = src[x + t..x + t + BLOCK]
                .try_into()
                .unwrap_or(&[0.0; BLOCK]);
            for (a, &v) in acc.iter_mut().zip(s) {
                *a = madd::<FMA>(*a, k, v);
            }
        }
        dst[x..x + BLOCK].copy_from_slice(&acc);
        x += BLOCK;
    }
    for (i, d) in dst.iter_mut().enumerate().skip(x) {
        *d = taps
            .iter()
            .zip(&src[i..])
            .fold(0.0, |acc, (&k, &v)| madd::<FMA>(acc, k, v));
    }
}

#[inline(always)]
fn convolve_column_generic<const FMA: bool>(
    plane: &[f32],
    stride: usize,
    taps: &[f32],
    dst: &mut [f32],
) {
    let n = dst.len();
    if taps.is_empty() || n > stride || plane.len() < (taps.len() - 1) * stride + n {
        return;
    }
    let mut x = 0;
    while x + BLOCK <= n {
        let mut acc = [0.0f32; BLOCK];
        for (t, &k) in taps.iter().enumerate() {
            let o = t * stride + x;
            let s: &[f32; BLOCK] = plane[o..o + BLOCK].try_into().unwrap_or(&[0.0; BLOCK]);
            for (a, &v) in acc.iter_mut().zip(s) {
                *a = madd::<FMA>(*a, k, v);
            }
        }
        dst[x..x + BLOCK].copy_from_slice(&acc);
        x += BLOCK;
    }
    for (i, d) in dst.iter_mut().enumerate().skip(x) {
        *d = taps.iter().enumerate().fold(0.0, |acc, (t, &k)| {
            madd::<FMA>(acc, k, plane[t * stride + i])
        });
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn convolve_row_avx2(src: &[f32], taps: &[f32], dst: &mut [f32]) {
    convolve_row_generic::<true>(src, taps, dst);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn convolve_column_avx2(plane: &[f32], stride: usize, taps: &[f32], dst: &mut [f32]) {
    convolve_column_generic::<true>(plane, stride, taps, dst);
}

/// A rectangle of pixels: columns `u0..u0 + width`, rows `v0..v0 + height`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PixelRect {
    pub u0: usize,
    pub v0: usize,
    pub width: usize,
    pub height: usize,
}

impl PixelRect {
    #[must_use]
    pub fn contains(&self, u: usize, v: usize) -> bool {
        u >= self.u0 && v >= self.v0 && u - self.u0 < self.width && v - self.v0 < self.height
    }
}

/// One depth frame as Alg. 1 reads it.
#[derive(Clone, Copy, Debug)]
pub struct DepthInput<'a> {
    pub width: usize,
    pub height: usize,
    /// Row-major depth in units of `depth_unit_mm`; 0 = no reading.
    pub depth: &'a [u16],
    /// Row-major user map.
    pub labels: &'a [u8],
    pub subject: u8,
    pub depth_unit_mm: f32,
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
    /// The per-frame part of these settings, as [`OptimizedDepth::optimize`] takes it (the
    /// kernel is built once from `kernel_size` and `sigma_px`, see
    /// `ProcessorConfig::kernel`).
    #[must_use]
    pub fn settings(&self) -> FilterSettings {
        FilterSettings {
            mode: self.mode,
            fill_holes: self.fill_holes,
            hole_min_weight: self.hole_min_weight,
        }
    }
}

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
    // Scratch: padded input rows and the horizontal pass of one or two planes.
    row_a: Vec<f32>,
    row_b: Vec<f32>,
    tmp_a: Vec<f32>,
    tmp_b: Vec<f32>,
    col_a: Vec<f32>,
    col_b: Vec<f32>,
}

impl OptimizedDepth {
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Reserves the buffers for frames of up to `pixels` pixels and rows of up to
    /// `max_width`, so the first frames do not allocate either.
    pub fn reserve(&mut self, max_width: usize, pixels: usize, kernel_size: usize) {
        let rows = pixels / max_width.max(1) + kernel_size;
        for buf in [&mut self.tmp_a, &mut self.tmp_b] {
            buf.reserve(rows * max_width);
        }
        self.depth_mm.reserve(pixels);
        for buf in [&mut self.row_a, &mut self.row_b] {
            buf.reserve(max_width + kernel_size);
        }
        for buf in [&mut self.col_a, &mut self.col_b] {
            buf.reserve(max_width);
        }
        let h = pixels / max_width.max(1);
        self.row_first_u.reserve(h);
        self.row_last_u.reserve(h);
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
        self.optimize_with(input, kernel, settings, false)
    }

    /// Runs Alg. 1 with the row passes spread over rayon's pool.
    pub fn optimize_parallel(
        &mut self,
        input: &DepthInput<'_>,
        kernel: &GaussianKernel,
        settings: &FilterSettings,
    ) -> Result<(), OptimizeError> {
        self.optimize_with(input, kernel, settings, true)
    }

    fn optimize_with(
        &mut self,
        input: &DepthInput<'_>,
        kernel: &GaussianKernel,
        settings: &FilterSettings,
        parallel: bool,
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

        // Pass 1: the subject's label bounding box, pixel count and depth sum.
        let stats = if parallel {
            subject_stats_parallel(input, kernel.simd)
        } else {
            subject_stats(input, 0, h, kernel.simd)
        };
        if stats.count == 0 {
            return Err(OptimizeError::NoSubjectPixels);
        }
        let mean_units = stats.sum as f64 / stats.count as f64;
        let mean_mm = (mean_units * f64::from(input.depth_unit_mm)) as f32;
        self.subject_pixels = u32::try_from(stats.count).unwrap_or(u32::MAX);
        self.mean_depth_mm = mean_mm;
        let roi = PixelRect {
            u0: stats.u_min,
            v0: stats.v_min,
            width: stats.u_max - stats.u_min + 1,
            height: stats.v_max - stats.v_min + 1,
        };
        self.roi = roi;

        let r = kernel.radius();
        let normalized = settings.mode == FilterMode::Normalized;
        // Background value of each plane: the mean (paper) or no weight (normalised).
        let background_a = if normalized { 0.0 } else { mean_mm };
        let tmp_rows = roi.height + 2 * r;
        resize(&mut self.depth_mm, roi.width * roi.height);
        resize(&mut self.row_first_u, roi.height);
        resize(&mut self.row_last_u, roi.height);
        resize(&mut self.row_a, roi.width + 2 * r);
        resize(&mut self.row_b, roi.width + 2 * r);
        resize(&mut self.col_a, roi.width);
        resize(&mut self.col_b, roi.width);

        let ctx = RowContext {
            input,
            roi,
            r,
            mean_mm,
            normalized,
            kernel,
            settings,
        };
        self.filled_holes = if parallel {
            self.filter_planes(&ctx, tmp_rows, background_a)
        } else {
            self.filter_streaming(&ctx, tmp_rows, background_a)
        };
        Ok(())
    }

    /// Single-threaded passes 2 and 3, fused: each horizontally filtered row goes into a
    /// ring of `size` rows that stays in L1, and every output row is produced as soon as
    /// its window is complete. The ring holds each row twice (slots `k` and `k + size`) so
    /// any window is `size` consecutive rows for [`GaussianKernel::convolve_column`].
    /// Compared with filtering into whole-frame planes this saves writing and re-reading a
    /// frame-sized plane per pass, which is what the frame's time went to (memory, not
    /// arithmetic). Returns the number of holes filled.
    fn filter_streaming(
        &mut self,
        ctx: &RowContext<'_, '_>,
        tmp_rows: usize,
        background_a: f32,
    ) -> u32 {
        match ctx.kernel.simd {
            Simd::Baseline => self.filter_streaming_generic(ctx, tmp_rows, background_a),
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Simd::Avx2Fma` is only chosen after `is_x86_feature_detected!`
            // confirmed AVX2 and FMA on this CPU.
            Simd::Avx2Fma => unsafe { self.filter_streaming_avx2(ctx, tmp_rows, background_a) },
        }
    }

    /// [`Self::filter_streaming_generic`] compiled for AVX2 + FMA, so that the per-pixel
    /// selection and write-back loops around the convolutions (u8/u16/f32 lanes) are
    /// vectorised too, not only the convolutions.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn filter_streaming_avx2(
        &mut self,
        ctx: &RowContext<'_, '_>,
        tmp_rows: usize,
        background_a: f32,
    ) -> u32 {
        self.filter_streaming_generic(ctx, tmp_rows, background_a)
    }

    #[inline(always)]
    fn filter_streaming_generic(
        &mut self,
        ctx: &RowContext<'_, '_>,
        tmp_rows: usize,
        background_a: f32,
    ) -> u32 {
        let (roi, r) = (ctx.roi, ctx.r);
        let size = 2 * r + 1;
        let stride = roi.width;
        resize(&mut self.tmp_a, 2 * size * stride);
        resize(
            &mut self.tmp_b,
            if ctx.normalized { 2 * size * stride } else { 0 },
        );
        let mut filled = 0;
        for j in 0..tmp_rows {
            // Ring row j is image row roi.v0 + j - r; rows outside the box are background,
            // their horizontal pass the background value times the kernel sum (1).
            let slot = (j % size) * stride;
            let twin = slot + size * stride;
            let inside = j >= r && j < r + roi.height;
            let a = &mut self.tmp_a[slot..slot + stride];
            if ctx.normalized {
                let b = &mut self.tmp_b[slot..slot + stride];
                if inside {
                    ctx.horizontal(j - r, &mut self.row_a, Some(&mut self.row_b), a, Some(b));
                } else {
                    a.fill(0.0);
                    b.fill(0.0);
                }
                self.tmp_b.copy_within(slot..slot + stride, twin);
            } else if inside {
                ctx.horizontal(j - r, &mut self.row_a, None, a, None);
            } else {
                a.fill(background_a);
            }
            self.tmp_a.copy_within(slot..slot + stride, twin);
            if j + 1 < size {
                continue;
            }
            // Output row i's window is ring rows i..=i + 2r, starting at slot i % size.
            let i = j + 1 - size;
            let start = (i % size) * stride;
            let window_b = self.tmp_b.get(start..).unwrap_or(&[]);
            let out = &mut self.depth_mm[i * stride..(i + 1) * stride];
            filled += ctx.vertical(
                &self.tmp_a[start..],
                window_b,
                &mut self.col_a,
                &mut self.col_b,
                i,
                out,
                &mut self.row_first_u[i],
                &mut self.row_last_u[i],
            );
        }
        filled
    }

    /// Passes 2 and 3 over whole-frame planes, each row pass spread over rayon's pool.
    /// Returns the number of holes filled.
    fn filter_planes(
        &mut self,
        ctx: &RowContext<'_, '_>,
        tmp_rows: usize,
        background_a: f32,
    ) -> u32 {
        use rayon::prelude::*;
        let (roi, r) = (ctx.roi, ctx.r);
        let normalized = ctx.normalized;
        resize(&mut self.tmp_a, tmp_rows * roi.width);
        resize(
            &mut self.tmp_b,
            if normalized { tmp_rows * roi.width } else { 0 },
        );
        // Rows above and below the box are all background: their horizontal pass is the
        // background value times the kernel sum (1).
        let pad = r * roi.width;
        let last = tmp_rows * roi.width;
        self.tmp_a[..pad].fill(background_a);
        self.tmp_a[last - pad..last].fill(background_a);
        if normalized {
            self.tmp_b[..pad].fill(0.0);
            self.tmp_b[last - pad..last].fill(0.0);
        }

        // Pass 2: horizontal convolution of the box rows.
        let body_a = &mut self.tmp_a[pad..last - pad];
        if normalized {
            let body_b = &mut self.tmp_b[pad..last - pad];
            body_a
                .par_chunks_mut(roi.width)
                .zip(body_b.par_chunks_mut(roi.width))
                .enumerate()
                .for_each_init(
                    || (vec![0.0; roi.width + 2 * r], vec![0.0; roi.width + 2 * r]),
                    |(ra, rb), (i, (a, b))| ctx.horizontal(i, ra, Some(rb), a, Some(b)),
                );
        } else {
            body_a.par_chunks_mut(roi.width).enumerate().for_each_init(
                || vec![0.0; roi.width + 2 * r],
                |ra, (i, a)| ctx.horizontal(i, ra, None, a, None),
            );
        }

        // Pass 3: vertical convolution, write-back at subject pixels, row extents.
        let stride = roi.width;
        let tmp_a = &self.tmp_a;
        let tmp_b = &self.tmp_b;
        self.depth_mm
            .par_chunks_mut(roi.width)
            .zip(self.row_first_u.par_chunks_mut(1))
            .zip(self.row_last_u.par_chunks_mut(1))
            .enumerate()
            .map_init(
                || (vec![0.0; roi.width], vec![0.0; roi.width]),
                |(ca, cb), (i, ((out, first), last))| {
                    // tmp row i is image row roi.v0 + i - r: output row i's window.
                    let window_a = tmp_a.get(i * stride..).unwrap_or(&[]);
                    let window_b = tmp_b.get(i * stride..).unwrap_or(&[]);
                    ctx.vertical(
                        window_a,
                        window_b,
                        ca,
                        cb,
                        i,
                        out,
                        &mut first[0],
                        &mut last[0],
                    )
                },
            )
            .sum::<u32>()
    }
}

/// Grows or shrinks a scratch buffer; once it has reached a frame's size this never
/// allocates again.
fn resize<T: Copy + Default>(buf: &mut Vec<T>, len: usize) {
    buf.resize(len, T::default());
}

#[derive(Clone, Copy, Debug)]
struct SubjectStats {
    count: u64,
    sum: u64,
    u_min: usize,
    u_max: usize,
    v_min: usize,
    v_max: usize,
}

impl SubjectStats {
    const EMPTY: Self = Self {
        count: 0,
        sum: 0,
        u_min: usize::MAX,
        u_max: 0,
        v_min: usize::MAX,
        v_max: 0,
    };

    fn merge(self, o: Self) -> Self {
        Self {
            count: self.count + o.count,
            sum: self.sum + o.sum,
            u_min: self.u_min.min(o.u_min),
            u_max: self.u_max.max(o.u_max),
            v_min: self.v_min.min(o.v_min),
            v_max: self.v_max.max(o.v_max),
        }
    }
}

/// Bounding box of the subject's labels (holes included, so they can be filled) and the
/// count and sum of its pixels with a reading, over rows `v_begin..v_end`.
fn subject_stats(input: &DepthInput<'_>, v_begin: usize, v_end: usize, simd: Simd) -> SubjectStats {
    match simd {
        Simd::Baseline => subject_stats_generic(input, v_begin, v_end),
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Simd::Avx2Fma` is only chosen after `is_x86_feature_detected!`
        // confirmed AVX2 and FMA on this CPU.
        Simd::Avx2Fma => unsafe { subject_stats_avx2(input, v_begin, v_end) },
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn subject_stats_avx2(input: &DepthInput<'_>, v_begin: usize, v_end: usize) -> SubjectStats {
    subject_stats_generic(input, v_begin, v_end)
}

#[inline(always)]
fn subject_stats_generic(input: &DepthInput<'_>, v_begin: usize, v_end: usize) -> SubjectStats {
    let w = input.width;
    let s = input.subject;
    let mut st = SubjectStats::EMPTY;
    for v in v_begin..v_end {
        let labels = &input.labels[v * w..(v + 1) * w];
        let Some(first) = find_first(labels, s) else {
            continue;
        };
        let last = find_last(labels, s).unwrap_or(first);
        let depth = &input.depth[v * w + first..=v * w + last];
        // u32 lanes vectorise; a row of ≤ 65 536 pixels of u16 cannot overflow them.
        let (mut count, mut sum) = (0u32, 0u32);
        for (&l, &d) in labels[first..=last].iter().zip(depth) {
            let on = u32::from((l == s) & (d != 0));
            count += on;
            sum = sum.wrapping_add(u32::from(d) * on);
        }
        st.count += u64::from(count);
        st.sum += u64::from(sum);
        st.u_min = st.u_min.min(first);
        st.u_max = st.u_max.max(last);
        st.v_min = st.v_min.min(v);
        st.v_max = st.v_max.max(v);
    }
    st
}

fn subject_stats_parallel(input: &DepthInput<'_>, simd: Simd) -> SubjectStats {
    let h = input.height;
    let mid = h / 2;
    let (a, b) = rayon::join(
        || subject_stats(input, 0, mid, simd),
        || subject_stats(input, mid, h, simd),
    );
    a.merge(b)
}

/// Index of the first `s` in `labels`, scanning 32 bytes at a time so the common case (a
/// row of background) vectorises.
#[inline(always)]
fn find_first(labels: &[u8], s: u8) -> Option<usize> {
    let mut chunks = labels.chunks_exact(32);
    let mut base = 0;
    for chunk in chunks.by_ref() {
        if chunk.iter().fold(false, |acc, &l| acc | (l == s)) {
            return chunk.iter().position(|&l| l == s).map(|i| base + i);
        }
        base += 32;
    }
    chunks
        .remainder()
        .iter()
        .position(|&l| l == s)
        .map(|i| base + i)
}

/// Index of the last `s` in `labels`, 32 bytes at a time from the end.
#[inline(always)]
fn find_last(labels: &[u8], s: u8) -> Option<usize> {
    let mut chunks = labels.rchunks_exact(32);
    let mut end = labels.len();
    for chunk in chunks.by_ref() {
        if chunk.iter().fold(false, |acc, &l| acc | (l == s)) {
            return chunk.iter().rposition(|&l| l == s).map(|i| end - 32 + i);
        }
        end -= 32;
    }
    chunks.remainder().iter().rposition(|&l| l == s)
}

struct RowContext<'a, 'b> {
    input: &'a DepthInput<'b>,
    roi: PixelRect,
    r: usize,
    mean_mm: f32,
    normalized: bool,
    kernel: &'a GaussianKernel,
    settings: &'a FilterSettings,
}

impl RowContext<'_, '_> {
    /// Horizontal pass of ROI row `i`: builds the padded input row (subject depth or the
    /// background value) and convolves it.
    #[inline(always)]
    fn horizontal(
        &self,
        i: usize,
        row_a: &mut [f32],
        row_b: Option<&mut [f32]>,
        out_a: &mut [f32],
        out_b: Option<&mut [f32]>,
    ) {
        let (w, roi, r) = (self.input.width, self.roi, self.r);
        let v = roi.v0 + i;
        let start = v * w + roi.u0;
        let labels = &self.input.labels[start..start + roi.width];
        let depth = &self.input.depth[start..start + roi.width];
        let unit = self.input.depth_unit_mm;
        let s = self.input.subject;
        let n = roi.width + 2 * r;
        let row_a = &mut row_a[..n];
        if let (true, Some(row_b), Some(out_b)) = (self.normalized, row_b, out_b) {
            let row_b = &mut row_b[..n];
            row_a[..r].fill(0.0);
            row_a[n - r..].fill(0.0);
            row_b[..r].fill(0.0);
            row_b[n - r..].fill(0.0);
            for (((a, b), &l), &d) in row_a[r..n - r]
                .iter_mut()
                .zip(row_b[r..n - r].iter_mut())
                .zip(labels)
                .zip(depth)
            {
                let on = (l == s) & (d != 0);
                *b = if on { 1.0 } else { 0.0 };
                *a = if on { f32::from(d) * unit } else { 0.0 };
            }
            self.kernel.convolve_row(row_a, out_a);
            self.kernel.convolve_row(row_b, out_b);
        } else {
            let mean = self.mean_mm;
            row_a[..r].fill(mean);
            row_a[n - r..].fill(mean);
            for ((a, &l), &d) in row_a[r..n - r].iter_mut().zip(labels).zip(depth) {
                *a = if (l == s) & (d != 0) {
                    f32::from(d) * unit
                } else {
                    mean
                };
            }
            self.kernel.convolve_row(row_a, out_a);
        }
    }

    /// Vertical pass of ROI row `i` from its window of rows, then the write-back at subject pixels (and filled
    /// holes); records the row's extent. Returns the number of holes filled.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn vertical(
        &self,
        window_a: &[f32],
        window_b: &[f32],
        col_a: &mut [f32],
        col_b: &mut [f32],
        i: usize,
        out: &mut [f32],
        first_u: &mut u32,
        last_u: &mut u32,
    ) -> u32 {
        let (w, roi) = (self.input.width, self.roi);
        let stride = roi.width;
        // `window_*` start at the first of the `size` horizontally filtered rows around
        // output row i (image rows roi.v0 + i - r ..= roi.v0 + i + r), row stride `stride`.
        self.kernel.convolve_column(window_a, stride, col_a);
        if self.normalized {
            self.kernel.convolve_column(window_b, stride, col_b);
        }
        let v = roi.v0 + i;
        let start = v * w + roi.u0;
        let labels = &self.input.labels[start..start + roi.width];
        let depth = &self.input.depth[start..start + roi.width];
        let s = self.input.subject;
        let fill = self.settings.fill_holes;
        let min_weight = self.settings.hole_min_weight;
        // Branch-free so that it vectorises: a division where b = 0 is selected away.
        if self.normalized {
            for (((o, &l), &d), (&a, &b)) in out
                .iter_mut()
                .zip(labels)
                .zip(depth)
                .zip(col_a.iter().zip(col_b.iter()))
            {
                let fillable = fill & (b >= min_weight) & (b > 0.0);
                let keep = (l == s) & ((d != 0) | fillable);
                *o = if keep { a / b } else { 0.0 };
            }
        } else {
            for (((o, &l), &d), &a) in out.iter_mut().zip(labels).zip(depth).zip(col_a.iter()) {
                let keep = (l == s) & ((d != 0) | fill);
                *o = if keep { a } else { 0.0 };
            }
        }
        // Holes that were given a depth (a separate, narrow pass).
        let mut filled = 0u32;
        if fill {
            for ((&o, &l), &d) in out.iter().zip(labels).zip(depth) {
                filled += u32::from((l == s) & (d == 0) & (o > 0.0));
            }
        }
        let first = out.iter().position(|&o| o > 0.0);
        let last = out.iter().rposition(|&o| o > 0.0);
        match (first, last) {
            (Some(f), Some(l)) => {
                *first_u = (roi.u0 + f) as u32;
                *last_u = (roi.u0 + l) as u32;
            }
            _ => {
                *first_u = 1;
                *last_u = 0;
            }
        }
        filled
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A frame owned by a test.
    #[derive(Clone, Debug)]
    pub(crate) struct TestFrame {
        pub width: usize,
        pub height: usize,
        pub depth: Vec<u16>,
        pub labels: Vec<u8>,
    }

    impl TestFrame {
        pub(crate) fn new(width: usize, height: usize) -> Self {
            Self {
                width,
                height,
                depth: vec![0; width * height],
                labels: vec![0; width * height],
            }
        }

        /// Paints the rectangle `u0..=u1 × v0..=v1` as subject 1 at `depth`.
        pub(crate) fn rect(&mut self, u0: usize, u1: usize, v0: usize, v1: usize, depth: u16) {
            for v in v0..=v1 {
                for u in u0..=u1 {
                    self.depth[v * self.width + u] = depth;
                    self.labels[v * self.width + u] = 1;
                }
            }
        }

        pub(crate) fn input(&self) -> DepthInput<'_> {
            DepthInput {
                width: self.width,
                height: self.height,
                depth: &self.depth,
                labels: &self.labels,
                subject: 1,
                depth_unit_mm: 1.0,
            }
        }

        /// Alg. 1 with a 1-tap kernel: the raw subject depth, as an `OptimizedDepth`.
        pub(crate) fn unfiltered(&self) -> OptimizedDepth {
            let mut out = OptimizedDepth::new();
            out.optimize(
                &self.input(),
                &GaussianKernel::new(1, 1.0).unwrap(),
                &settings(FilterMode::Normalized),
            )
            .unwrap();
            out
        }
    }

    pub(crate) fn settings(mode: FilterMode) -> FilterSettings {
        FilterSettings {
            mode,
            fill_holes: true,
            hole_min_weight: 0.3,
        }
    }

    /// A deliberately simple Alg. 1: the direct 2-D sum over the kernel window in f64,
    /// pixel by pixel, with the same rules (outside the image = background).
    fn reference(input: &DepthInput<'_>, taps: &[f32], s: &FilterSettings) -> Vec<f64> {
        let (w, h) = (input.width, input.height);
        let subject = |i: usize| input.labels[i] == input.subject && input.depth[i] != 0;
        let unit = f64::from(input.depth_unit_mm);
        let (mut sum, mut n) = (0.0, 0.0);
        for i in 0..w * h {
            if subject(i) {
                sum += f64::from(input.depth[i]) * unit;
                n += 1.0;
            }
        }
        let mean = sum / n;
        let r = (taps.len() / 2) as isize;
        let mut out = vec![0.0; w * h];
        for v in 0..h as isize {
            for u in 0..w as isize {
                let i = v as usize * w + u as usize;
                if input.labels[i] != input.subject {
                    continue;
                }
                let (mut a, mut b) = (0.0, 0.0);
                for dv in -r..=r {
                    for du in -r..=r {
                        let k =
                            f64::from(taps[(dv + r) as usize]) * f64::from(taps[(du + r) as usize]);
                        let (x, y) = (u + du, v + dv);
                        let inside = x >= 0 && y >= 0 && x < w as isize && y < h as isize;
                        let j = if inside {
                            y as usize * w + x as usize
                        } else {
                            0
                        };
                        let on = inside && subject(j);
                        match s.mode {
                            FilterMode::Paper => {
                                a += k * if on {
                                    f64::from(input.depth[j]) * unit
                                } else {
                                    mean
                                };
                            }
                            FilterMode::Normalized => {
                                if on {
                                    a += k * f64::from(input.depth[j]) * unit;
                                    b += k;
                                }
                            }
                        }
                    }
                }
                let hole = input.depth[i] == 0;
                out[i] = match (s.mode, hole) {
                    (FilterMode::Paper, false) => a,
                    (FilterMode::Normalized, false) => a / b,
                    (_, true) if !s.fill_holes => 0.0,
                    (FilterMode::Paper, true) => a,
                    (FilterMode::Normalized, true) => {
                        if b >= f64::from(s.hole_min_weight) && b > 0.0 {
                            a / b
                        } else {
                            0.0
                        }
                    }
                };
                // f32 and f64 may fall on either side of the threshold: skip those.
                if s.mode == FilterMode::Normalized
                    && hole
                    && s.fill_holes
                    && (b - f64::from(s.hole_min_weight)).abs() < 1e-4
                {
                    out[i] = f64::NAN;
                }
            }
        }
        out
    }

    fn assert_matches_reference(frame: &TestFrame, kernel: &GaussianKernel, s: &FilterSettings) {
        let input = frame.input();
        let expected = reference(&input, kernel.taps(), s);
        let mut out = OptimizedDepth::new();
        out.optimize(&input, kernel, s).unwrap();
        let mut par = OptimizedDepth::new();
        par.optimize_parallel(&input, kernel, s).unwrap();
        for v in 0..frame.height {
            for u in 0..frame.width {
                let e = expected[v * frame.width + u];
                if e.is_nan() {
                    continue;
                }
                for got in [
                    out.depth_mm_at(u as isize, v as isize),
                    par.depth_mm_at(u as isize, v as isize),
                ] {
                    let tol = 1e-4 * e.abs() + 1e-3;
                    assert!(
                        (f64::from(got) - e).abs() <= tol,
                        "({u}, {v}): fast {got}, reference {e}, {s:?}, taps {:?}",
                        kernel.taps()
                    );
                }
            }
        }
    }

    fn frame_strategy() -> impl Strategy<Value = TestFrame> {
        (1usize..24, 1usize..24).prop_flat_map(|(w, h)| {
            let n = w * h;
            (
                proptest::collection::vec(
                    prop_oneof![3 => Just(1u8), 2 => Just(0u8), 1 => Just(2u8)],
                    n,
                ),
                proptest::collection::vec(prop_oneof![1 => Just(0u16), 6 => 400u16..9000], n),
            )
                .prop_map(move |(labels, depth)| TestFrame {
                    width: w,
                    height: h,
                    depth,
                    labels,
                })
        })
    }

    proptest! {
        #[test]
        fn fast_filter_equals_the_simple_reference(
            frame in frame_strategy(),
            size in prop_oneof![Just(1usize), Just(3), Just(5), Just(7), Just(9)],
            sigma in 0.3f32..4.0,
            paper in any::<bool>(),
            fill in any::<bool>(),
            min_weight in 0.0f32..1.0,
            baseline in any::<bool>(),
        ) {
            prop_assume!(frame.labels.iter().zip(&frame.depth).any(|(&l, &d)| l == 1 && d != 0));
            let mut kernel = GaussianKernel::new(size, sigma).unwrap();
            if baseline {
                kernel = kernel.baseline();
            }
            let s = FilterSettings {
                mode: if paper { FilterMode::Paper } else { FilterMode::Normalized },
                fill_holes: fill,
                hole_min_weight: min_weight,
            };
            assert_matches_reference(&frame, &kernel, &s);
        }
    }

    #[test]
    fn filter_equals_a_textbook_gaussian_on_the_interior() {
        let (w, h) = (40, 30);
        let mut frame = TestFrame::new(w, h);
        let mut seed = 12345u32;
        for i in 0..w * h {
            seed = seed.wrapping_mul(1_103_515_245).wrapping_add(12345);
            frame.depth[i] = 1000 + (seed >> 16) as u16 % 3000;
            frame.labels[i] = 1;
        }
        let sigma = 1.1f64;
        for mode in [FilterMode::Paper, FilterMode::Normalized] {
            let mut out = OptimizedDepth::new();
            out.optimize(
                &frame.input(),
                &GaussianKernel::new(5, sigma as f32).unwrap(),
                &settings(mode),
            )
            .unwrap();
            for v in 2..h - 2 {
                for u in 2..w - 2 {
                    let (mut num, mut den) = (0.0, 0.0);
                    for dv in -2i32..=2 {
                        for du in -2i32..=2 {
                            let g = (-f64::from(du * du + dv * dv) / (2.0 * sigma * sigma)).exp();
                            let j = (v as i32 + dv) as usize * w + (u as i32 + du) as usize;
                            num += g * f64::from(frame.depth[j]);
                            den += g;
                        }
                    }
                    let expected = num / den;
                    let got = f64::from(out.depth_mm_at(u as isize, v as isize));
                    assert!(
                        (got - expected).abs() < 1e-4 * expected + 0.01,
                        "({u},{v}) {got} vs {expected}"
                    );
                }
            }
        }
    }

    #[test]
    fn flat_disc_stays_flat_in_both_modes() {
        let (w, h) = (21, 21);
        let mut frame = TestFrame::new(w, h);
        for v in 0..h {
            for u in 0..w {
                let (du, dv) = (u as f32 - 10.0, v as f32 - 10.0);
                if du * du + dv * dv <= 36.0 {
                    frame.rect(u, u, v, v, 2000);
                }
            }
        }
        for mode in [FilterMode::Paper, FilterMode::Normalized] {
            let mut out = OptimizedDepth::new();
            out.optimize(
                &frame.input(),
                &GaussianKernel::new(5, 1.1).unwrap(),
                &settings(mode),
            )
            .unwrap();
            for v in 0..h {
                for u in 0..w {
                    let d = out.depth_mm_at(u as isize, v as isize);
                    if frame.labels[v * w + u] == 1 {
                        assert!((d - 2000.0).abs() < 1e-3, "{mode:?} ({u},{v}) {d}");
                    } else {
                        assert_eq!(d, 0.0);
                    }
                }
            }
            assert_eq!(out.subject_pixels(), 113);
            assert_eq!(
                out.roi(),
                PixelRect {
                    u0: 4,
                    v0: 4,
                    width: 13,
                    height: 13
                }
            );
        }
    }

    #[test]
    fn step_is_smoothed_by_the_kernel_weights() {
        let (w, h) = (10, 5);
        let mut frame = TestFrame::new(w, h);
        frame.rect(0, 4, 0, 4, 1000);
        frame.rect(5, 9, 0, 4, 3000);
        // σ = 1, 3 taps: a = e^{-1/2} / (1 + 2 e^{-1/2}), b = 1 / (1 + 2 e^{-1/2}).
        let a = (-0.5f64).exp() / (1.0 + 2.0 * (-0.5f64).exp());
        let expected_left = (1.0 - a) * 1000.0 + a * 3000.0; // 1548.1…
        for mode in [FilterMode::Paper, FilterMode::Normalized] {
            let mut out = OptimizedDepth::new();
            out.optimize(
                &frame.input(),
                &GaussianKernel::new(3, 1.0).unwrap(),
                &settings(mode),
            )
            .unwrap();
            let at = |u| f64::from(out.depth_mm_at(u, 2));
            assert!((at(4) - expected_left).abs() < 0.01, "{mode:?} {}", at(4));
            assert!((at(5) - (4000.0 - expected_left)).abs() < 0.01);
            assert!((at(2) - 1000.0).abs() < 0.01 && (at(7) - 3000.0).abs() < 0.01);
        }
    }

    #[test]
    fn normalized_filter_keeps_the_silhouette_edge_while_paper_pulls_it_to_the_mean() {
        let mut frame = TestFrame::new(30, 12);
        frame.rect(2, 11, 2, 9, 1500);
        frame.rect(18, 27, 2, 9, 2500);
        let kernel = GaussianKernel::new(5, 1.1).unwrap();
        let mut paper = OptimizedDepth::new();
        paper
            .optimize(&frame.input(), &kernel, &settings(FilterMode::Paper))
            .unwrap();
        let mut norm = OptimizedDepth::new();
        norm.optimize(&frame.input(), &kernel, &settings(FilterMode::Normalized))
            .unwrap();
        assert!((paper.mean_depth_mm() - 2000.0).abs() < 1e-3);
        assert!((norm.depth_mm_at(2, 5) - 1500.0).abs() < 1e-3);
        assert!(
            paper.depth_mm_at(2, 5) > 1600.0,
            "{}",
            paper.depth_mm_at(2, 5)
        );
    }

    #[test]
    fn holes_are_filled_from_neighbours_not_averaged_as_zeros() {
        let mut frame = TestFrame::new(12, 12);
        frame.rect(2, 9, 2, 9, 2000);
        frame.depth[5 * 12 + 5] = 0; // a hole inside the subject
        let kernel = GaussianKernel::new(5, 1.1).unwrap();
        for mode in [FilterMode::Paper, FilterMode::Normalized] {
            let mut out = OptimizedDepth::new();
            out.optimize(&frame.input(), &kernel, &settings(mode))
                .unwrap();
            assert_eq!(out.filled_holes(), 1);
            assert_eq!(out.subject_pixels(), 63);
            let d = out.depth_mm_at(5, 5);
            assert!((d - 2000.0).abs() < 1e-3, "{mode:?}: hole became {d}");
            // Its neighbours are not dragged toward zero either.
            assert!((out.depth_mm_at(6, 5) - 2000.0).abs() < 1e-3);
        }
        let mut out = OptimizedDepth::new();
        let no_fill = FilterSettings {
            fill_holes: false,
            ..settings(FilterMode::Normalized)
        };
        out.optimize(&frame.input(), &kernel, &no_fill).unwrap();
        assert!(!out.is_subject(5, 5));
        assert_eq!(out.filled_holes(), 0);
    }

    #[test]
    fn rejects_frames_of_the_wrong_size_and_without_subject_pixels() {
        let frame = TestFrame::new(4, 4);
        let kernel = GaussianKernel::new(3, 1.0).unwrap();
        let mut out = OptimizedDepth::new();
        let mut input = frame.input();
        assert_eq!(
            out.optimize(&input, &kernel, &settings(FilterMode::Paper)),
            Err(OptimizeError::NoSubjectPixels)
        );
        input.width = 5;
        assert!(matches!(
            out.optimize(&input, &kernel, &settings(FilterMode::Paper)),
            Err(OptimizeError::Size {
                expected: 20,
                depth: 16,
                ..
            })
        ));
    }

    #[test]
    fn kernel_rejects_even_sizes_and_bad_sigma_and_sums_to_one() {
        assert_eq!(GaussianKernel::new(4, 1.0), Err(KernelError::Size(4)));
        assert_eq!(GaussianKernel::new(65, 1.0), Err(KernelError::Size(65)));
        assert!(matches!(
            GaussianKernel::new(5, 0.0),
            Err(KernelError::Sigma(_))
        ));
        let k = GaussianKernel::new(7, 1.5).unwrap();
        assert!((k.taps().iter().sum::<f32>() - 1.0).abs() < 1e-6);
        assert_eq!(k.radius(), 3);
    }
}
