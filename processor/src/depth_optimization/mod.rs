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
//! Single-threaded, the whole filter is one fused stream (see `BENCHMARKS.md`): each ROI
//! row is selected once (u16 depth and u8 label → f32 mm or the background) straight into
//! a padded ring of rows; as soon as the windows of two output rows are in the ring,
//! their vertical passes go into two padded rows in one pass over the ring rows they
//! read, and the horizontal pass over each is computed together with the write-back,
//! the hole count and the row's extent. The kernel is symmetric, so every pass takes each
//! pair of equal taps once (`v + w`, then one multiply-add). The instruction set is
//! chosen at run time ([`InstructionSet`]): AVX-512 or AVX2 kernels written with
//! intrinsics, or the portable kernels (the baseline). Every path is tested against the
//! same f64 reference, and the AVX2 kernels also against the portable ones with fused
//! multiply-adds, bit for bit. The rayon variant keeps two frame-sized planes.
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

/// Instruction set the filter's kernels run on, detected once per kernel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Simd {
    Baseline,
    #[cfg(target_arch = "x86_64")]
    Avx2Fma,
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

/// The instruction sets Alg. 1's kernels are compiled for (chosen at run time; every one
/// computes the same filter, tested against the same f64 reference).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InstructionSet {
    /// Portable code (SSE2 on x86-64): the reference path.
    Baseline,
    /// AVX2 + FMA (and the POPCNT/LZCNT/BMI1 every AVX2 CPU has).
    Avx2,
    /// AVX-512 F/BW/VL + FMA (and the POPCNT/LZCNT/BMI1 every AVX-512 CPU has).
    Avx512,
}

impl InstructionSet {
    /// The sets this CPU can run, baseline first.
    #[must_use]
    pub fn available() -> Vec<InstructionSet> {
        [Self::Baseline, Self::Avx2, Self::Avx512]
            .into_iter()
            .filter(|&set| Simd::from_set(set).is_some())
            .collect()
    }
}

impl Simd {
    fn detect() -> Self {
        Self::from_set(InstructionSet::Avx512)
            .or_else(|| Self::from_set(InstructionSet::Avx2))
            .unwrap_or(Simd::Baseline)
    }

    /// `set`, when this CPU has it.
    fn from_set(set: InstructionSet) -> Option<Self> {
        match set {
            InstructionSet::Baseline => Some(Simd::Baseline),
            #[cfg(target_arch = "x86_64")]
            InstructionSet::Avx2 => (std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
                && std::arch::is_x86_feature_detected!("popcnt")
                && std::arch::is_x86_feature_detected!("lzcnt")
                && std::arch::is_x86_feature_detected!("bmi1"))
            .then_some(Simd::Avx2Fma),
            #[cfg(target_arch = "x86_64")]
            InstructionSet::Avx512 => (std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx512bw")
                && std::arch::is_x86_feature_detected!("avx512vl")
                && std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
                && std::arch::is_x86_feature_detected!("popcnt")
                && std::arch::is_x86_feature_detected!("lzcnt")
                && std::arch::is_x86_feature_detected!("bmi1"))
            .then_some(Simd::Avx512),
            #[cfg(not(target_arch = "x86_64"))]
            _ => None,
        }
    }

    fn set(self) -> InstructionSet {
        match self {
            Simd::Baseline => InstructionSet::Baseline,
            #[cfg(target_arch = "x86_64")]
            Simd::Avx2Fma => InstructionSet::Avx2,
            #[cfg(target_arch = "x86_64")]
            Simd::Avx512 => InstructionSet::Avx512,
        }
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

    /// The kernel on instruction set `set`, or `None` when this CPU lacks it (for tests
    /// and benchmarks of every path; [`GaussianKernel::new`] picks the widest).
    #[must_use]
    pub fn with_instruction_set(mut self, set: InstructionSet) -> Option<Self> {
        self.simd = Simd::from_set(set)?;
        Some(self)
    }

    /// The instruction set this kernel's filter runs on.
    #[must_use]
    pub fn instruction_set(&self) -> InstructionSet {
        self.simd.set()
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
            Simd::Avx2Fma | Simd::Avx512 => unsafe { convolve_row_avx2(src, &self.taps, dst) },
        }
    }

    /// `dst[x] = Σ_t taps[t] · rows[t][x]`: the vertical pass over `size` consecutive rows
    /// of a plane with row stride `stride`, starting at `plane[0]`.
    pub fn convolve_column(&self, plane: &[f32], stride: usize, dst: &mut [f32]) {
        match self.simd {
            Simd::Baseline => convolve_column_generic::<false>(plane, stride, &self.taps, dst),
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as in `convolve_row`, the features were detected at run time.
            Simd::Avx2Fma | Simd::Avx512 => unsafe {
                convolve_column_avx2(plane, stride, &self.taps, dst)
            },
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
    // Scratch of one or two planes: the ring of selected rows (single-threaded) or the
    // horizontal pass (rayon), and the column-pass rows.
    row_a: Vec<f32>,
    row_b: Vec<f32>,
    /// The column-pass rows of the second output row of a pair (single-threaded).
    row_a2: Vec<f32>,
    row_b2: Vec<f32>,
    tmp_a: Vec<f32>,
    tmp_b: Vec<f32>,
    /// Per ring row and block of 16 pixels: subject with a reading, and holes (the AVX2
    /// and AVX-512 kernels).
    masks: Vec<u16>,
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
        let rows = pixels / max_width.max(1) + kernel_size;
        for buf in [&mut self.tmp_a, &mut self.tmp_b] {
            buf.reserve(rows * max_width);
        }
        self.depth_mm.reserve(pixels);
        for buf in [
            &mut self.row_a,
            &mut self.row_b,
            &mut self.row_a2,
            &mut self.row_b2,
        ] {
            buf.reserve(column_row_len(max_width, kernel_size / 2));
        }
        let h = pixels / max_width.max(1);
        self.row_first_u.reserve(h);
        self.row_last_u.reserve(h);
        self.label_extent.reserve(h);
        self.masks
            .reserve((kernel_size + 1) * 2 * max_width.div_ceil(LANES));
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
        let parallel = passes == Passes::Planes;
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
        resize(&mut self.label_extent, h);
        let stats = if parallel {
            subject_stats_parallel(input, kernel.simd, &mut self.label_extent)
        } else {
            subject_stats(input, 0, h, kernel.simd, &mut self.label_extent)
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

        let ctx = RowContext {
            input,
            roi,
            r,
            mean_mm,
            normalized,
            kernel,
            settings,
        };
        self.filled_holes = match passes {
            Passes::Streaming => self.filter_streaming(&ctx, tmp_rows, background_a),
            Passes::Planes => self.filter_planes(&ctx, tmp_rows, background_a),
            #[cfg(test)]
            Passes::StreamingPortableFma => {
                self.filter_streaming_taps::<Portable<true>>(&ctx, tmp_rows, background_a)
            }
        };
        Ok(())
    }

    /// Single-threaded passes 2 and 3, fused and streamed, vertical pass first. Each ROI
    /// row is selected once (u16 depth and u8 label → f32 mm, or the background value)
    /// straight into a ring of `size + 1` rows, each padded with `r` background columns on
    /// both sides; as soon as the windows of `size` rows of two output rows are in the
    /// ring, their column passes go into two padded rows, and the row pass over each is computed
    /// block by block together with the write-back at subject pixels, the hole count and
    /// the row's extent. Each pass covers only the blocks around the rows' label extents
    /// (see the module documentation). Everything stays in L1 or L2: no frame-sized
    /// plane, no copied rows, one conversion per pixel. Returns the number of holes filled.
    fn filter_streaming(
        &mut self,
        ctx: &RowContext<'_, '_>,
        tmp_rows: usize,
        background_a: f32,
    ) -> u32 {
        match ctx.kernel.simd {
            Simd::Baseline => {
                self.filter_streaming_taps::<Portable<false>>(ctx, tmp_rows, background_a)
            }
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Simd::Avx2Fma` is only chosen after `is_x86_feature_detected!`
            // confirmed AVX2, FMA, POPCNT, LZCNT and BMI1 on this CPU.
            Simd::Avx2Fma => unsafe { self.filter_streaming_avx2(ctx, tmp_rows, background_a) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Simd::Avx512` is only chosen after `is_x86_feature_detected!`
            // confirmed AVX-512 F/BW/VL, AVX2, FMA, POPCNT, LZCNT and BMI1 on this CPU.
            Simd::Avx512 => unsafe { self.filter_streaming_avx512(ctx, tmp_rows, background_a) },
        }
    }

    /// [`Self::filter_streaming_generic`] with the AVX2 kernels ([`Avx2Kernels`]), the
    /// loops around them compiled for AVX2 too.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma,popcnt,lzcnt,bmi1")]
    fn filter_streaming_avx2(
        &mut self,
        ctx: &RowContext<'_, '_>,
        tmp_rows: usize,
        background_a: f32,
    ) -> u32 {
        self.filter_streaming_taps::<Avx2Kernels>(ctx, tmp_rows, background_a)
    }

    /// [`Self::filter_streaming_generic`] compiled for AVX-512 (512-bit registers, mask
    /// registers for the selections).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma,avx512f,avx512bw,avx512vl,popcnt,lzcnt,bmi1")]
    fn filter_streaming_avx512(
        &mut self,
        ctx: &RowContext<'_, '_>,
        tmp_rows: usize,
        background_a: f32,
    ) -> u32 {
        self.filter_streaming_taps::<Avx512Kernels>(ctx, tmp_rows, background_a)
    }

    /// The common kernel sizes with their tap count known at compile time (loops over the
    /// taps unrolled, taps in registers); any other size with a loop.
    #[inline(always)]
    fn filter_streaming_taps<R: RowKernels>(
        &mut self,
        ctx: &RowContext<'_, '_>,
        tmp_rows: usize,
        background_a: f32,
    ) -> u32 {
        match ctx.kernel.taps().len() {
            3 => self.filter_streaming_generic::<R, 3>(ctx, tmp_rows, background_a),
            5 => self.filter_streaming_generic::<R, 5>(ctx, tmp_rows, background_a),
            7 => self.filter_streaming_generic::<R, 7>(ctx, tmp_rows, background_a),
            _ => self.filter_streaming_generic::<R, 0>(ctx, tmp_rows, background_a),
        }
    }

    /// `K` is the tap count, or 0 for "as many as the kernel has".
    ///
    /// The ring holds one row more than a window (`size + 1` slots), so that the output
    /// rows are filtered two at a time: once ring row `i + 1 + 2r` is selected, the
    /// windows of output rows `i` and `i + 1` are both in the ring, and one column pass
    /// over their `size + 1` rows gives both ([`RowKernels::column_pass2`]: the rows they
    /// share are read once, and the loop runs once for the two).
    #[inline(always)]
    fn filter_streaming_generic<R: RowKernels, const K: usize>(
        &mut self,
        ctx: &RowContext<'_, '_>,
        tmp_rows: usize,
        background_a: f32,
    ) -> u32 {
        let (roi, r) = (ctx.roi, ctx.r);
        let size = 2 * r + 1;
        let slots = size + 1;
        let w = roi.width;
        // Each ring row's interior starts on a 64-byte line (a row stride of whole lines,
        // the first interior placed by the buffer's address), so the vertical pass's loads
        // and stores never split across two cache lines.
        let pw = (w + 2 * r).next_multiple_of(LINE_F32);
        let ring_len = slots * pw + r + LINE_F32;
        let col_len = column_row_len(w, r);
        let normalized = ctx.normalized;
        let taps = ctx.kernel.taps();
        resize(&mut self.tmp_a, ring_len);
        resize(&mut self.tmp_b, if normalized { ring_len } else { 0 });
        // The column-pass rows: the first and the second output row of a pair.
        let col_b_len = if normalized { col_len } else { 0 };
        for (buf, len) in [
            (&mut self.row_a, col_len),
            (&mut self.row_a2, col_len),
            (&mut self.row_b, col_b_len),
            (&mut self.row_b2, col_b_len),
        ] {
            resize(buf, len);
        }
        // The selection's masks, one row of them per ring row.
        let mask_stride = 2 * w.div_ceil(LANES);
        resize(&mut self.masks, slots * mask_stride);
        let (ring_a, ring_b) = (aligned_start(&self.tmp_a, r), aligned_start(&self.tmp_b, r));
        let col_a = [
            aligned_start(&self.row_a, r),
            aligned_start(&self.row_a2, r),
        ];
        let col_b = [
            aligned_start(&self.row_b, r),
            aligned_start(&self.row_b2, r),
        ];
        // The padding columns of every ring row and of the column-pass rows: background.
        for k in 0..slots {
            pad(&mut self.tmp_a, ring_a + k * pw, w, r, background_a);
        }
        pad(&mut self.row_a, col_a[0], w, r, background_a);
        pad(&mut self.row_a2, col_a[1], w, r, background_a);
        if normalized {
            for k in 0..slots {
                pad(&mut self.tmp_b, ring_b + k * pw, w, r, 0.0);
            }
            pad(&mut self.row_b, col_b[0], w, r, 0.0);
            pad(&mut self.row_b2, col_b[1], w, r, 0.0);
        }
        let input = ctx.input;
        let (iw, s, unit) = (input.width, input.subject, input.depth_unit_mm);
        // Each ROI row's label extent in ROI columns: outside it the output is 0, so the
        // row pass covers only the blocks of 16 around it, the column pass only the blocks
        // around it widened by r, and the selection of a row only what the column passes
        // of the output rows within r of it read.
        let extents = &self.label_extent[roi.v0..roi.v0 + roi.height];
        let local = |i: usize| extents[i].map(|(f, l)| (f - roi.u0, l - roi.u0));
        // The column-pass span of output row i: its label extent widened by r, in blocks.
        let span = |i: usize| {
            local(i).map(|(f, l)| block_span(f.saturating_sub(r), (l + r).min(w - 1), w))
        };
        let mut filled = 0;
        // Where each row of the current pair's windows starts in the rings.
        let mut offsets_a = [0usize; MAX_KERNEL_SIZE + 1];
        let mut offsets_b = [0usize; MAX_KERNEL_SIZE + 1];
        // Ring row j's slot (j mod slots), kept by counting rather than dividing.
        let mut ring_slot = 0;
        let next = |slot: usize| if slot + 1 == slots { 0 } else { slot + 1 };
        for j in 0..tmp_rows {
            // Ring row j is image row roi.v0 + j - r; rows outside the box are background.
            let slot = ring_slot;
            ring_slot = next(ring_slot);
            let (slot_a, slot_b) = (slot * pw + ring_a, slot * pw + ring_b);
            if j >= r && j < r + roi.height {
                // The columns the output rows within r of this row read from it.
                let rows = &extents[(j - r).saturating_sub(r)..(j + 1).min(roi.height)];
                let (lo, hi) = rows.iter().fold((usize::MAX, 0), |(lo, hi), e| match e {
                    Some((f, l)) => (lo.min(*f), hi.max(*l)),
                    None => (lo, hi),
                });
                if lo <= hi {
                    let (lo, hi) = (lo - roi.u0, hi - roi.u0);
                    let (c0, c1) = block_span(lo.saturating_sub(r), (hi + r).min(w - 1), w);
                    let start = (roi.v0 + j - r) * iw + roi.u0;
                    let labels = &input.labels[start + c0..start + c1];
                    let depth = &input.depth[start + c0..start + c1];
                    let masks =
                        &mut self.masks[slot * mask_stride..][..mask_stride][2 * (c0 / LANES)..];
                    let a = &mut self.tmp_a[slot_a + c0..slot_a + c1];
                    if normalized {
                        let b = &mut self.tmp_b[slot_b + c0..slot_b + c1];
                        R::select_normalized(labels, depth, s, unit, a, b, masks);
                    } else {
                        R::select_paper(labels, depth, s, unit, background_a, a, masks);
                    }
                }
            } else {
                self.tmp_a[slot_a..slot_a + w].fill(background_a);
                if normalized {
                    self.tmp_b[slot_b..slot_b + w].fill(0.0);
                }
            }
            // Output row i's window is ring rows i..=i + 2r: it is complete now.
            let Some(i) = (j + 1).checked_sub(size) else {
                continue;
            };
            // The pair (i − 1, i) once i is odd; the last row alone when it is even.
            let (first, count, window) = if i % 2 == 1 {
                // Ring row i − 1 = j − size sits in the slot after j's.
                (i - 1, 2, ring_slot)
            } else if i + 1 == roi.height {
                // Ring row i = j + 1 − size, two slots after j's.
                (i, 1, next(ring_slot))
            } else {
                continue;
            };
            // The column span both rows need (a row without subject needs none).
            let spans = [span(first), if count == 2 { span(first + 1) } else { None }];
            let (c0, c1) = spans
                .iter()
                .flatten()
                .fold((w, 0), |(c0, c1), &(a, b)| (c0.min(a), c1.max(b)));
            if c0 < c1 {
                let mut slot = window;
                for (a, b) in offsets_a[..size + 1]
                    .iter_mut()
                    .zip(&mut offsets_b[..size + 1])
                {
                    *a = slot * pw + ring_a + c0;
                    *b = slot * pw + ring_b + c0;
                    slot = next(slot);
                }
                if count == 2 {
                    R::column_pass2::<K>(
                        &self.tmp_a,
                        &offsets_a[..size + 1],
                        taps,
                        &mut self.row_a[col_a[0] + c0..col_a[0] + c1],
                        &mut self.row_a2[col_a[1] + c0..col_a[1] + c1],
                    );
                    if normalized {
                        R::column_pass2::<K>(
                            &self.tmp_b,
                            &offsets_b[..size + 1],
                            taps,
                            &mut self.row_b[col_b[0] + c0..col_b[0] + c1],
                            &mut self.row_b2[col_b[1] + c0..col_b[1] + c1],
                        );
                    }
                } else {
                    R::column_pass::<K>(
                        &self.tmp_a,
                        &offsets_a[..size],
                        taps,
                        &mut self.row_a[col_a[0] + c0..col_a[0] + c1],
                    );
                    if normalized {
                        R::column_pass::<K>(
                            &self.tmp_b,
                            &offsets_b[..size],
                            taps,
                            &mut self.row_b[col_b[0] + c0..col_b[0] + c1],
                        );
                    }
                }
            }
            for q in 0..count {
                let i = first + q;
                let out = &mut self.depth_mm[i * w..(i + 1) * w];
                let Some((f, l)) = local(i) else {
                    out.fill(0.0);
                    self.row_first_u[i] = 1;
                    self.row_last_u[i] = 0;
                    continue;
                };
                // Row i's selection masks: those of ring row i + r, q + r slots on.
                let row_masks = match window + q + r {
                    t if t >= slots => t - slots,
                    t => t,
                };
                let (b0, b1) = block_span(f, l, w);
                if b0 > 0 {
                    out[..b0].fill(0.0);
                }
                if b1 < w {
                    out[b1..].fill(0.0);
                }
                let start = (roi.v0 + i) * iw + roi.u0;
                let px = RowPixels {
                    masks: &self.masks[row_masks * mask_stride..][..mask_stride]
                        [2 * (b0 / LANES)..],
                    labels: &input.labels[start + b0..start + b1],
                    depth: &input.depth[start + b0..start + b1],
                    subject: s,
                    fill: ctx.settings.fill_holes,
                    min_weight: ctx.settings.hole_min_weight,
                };
                let out = &mut out[b0..b1];
                let (row_a, row_b) = if q == 0 {
                    (&self.row_a, &self.row_b)
                } else {
                    (&self.row_a2, &self.row_b2)
                };
                let padded_a = &row_a[col_a[q] - r + b0..];
                let row = if normalized {
                    let padded_b = &row_b[col_b[q] - r + b0..];
                    R::row_pass_normalized::<K>(padded_a, padded_b, taps, &px, out)
                } else {
                    R::row_pass_paper::<K>(padded_a, taps, &px, out)
                };
                filled += row.filled;
                match row.extent {
                    Some((f, l)) => {
                        self.row_first_u[i] = (roi.u0 + b0 + f) as u32;
                        self.row_last_u[i] = (roi.u0 + b0 + l) as u32;
                    }
                    None => {
                        self.row_first_u[i] = 1;
                        self.row_last_u[i] = 0;
                    }
                }
            }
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

/// f32 values in one 64-byte cache line.
const LINE_F32: usize = 16;

/// Length of the buffer of the streaming filter's column-pass row of `w` values, padded
/// by `r` and starting on a cache line.
fn column_row_len(w: usize, r: usize) -> usize {
    (w + 2 * r).next_multiple_of(LINE_F32) + r + LINE_F32
}

/// The first index `≥ r` of `buf` whose address is on a 64-byte line (or `r` when `buf`
/// is too short to hold one); `buf` must have `r + LINE_F32` values to spare after it.
fn aligned_start(buf: &[f32], r: usize) -> usize {
    let address = buf.as_ptr().wrapping_add(r) as usize;
    let skip = (64 - address % 64) % 64 / std::mem::size_of::<f32>();
    if buf.len() >= r + skip { r + skip } else { r }
}

/// The columns `lo..=hi` of a row of `w`, widened to whole blocks of [`LANES`] (the end
/// clamped to `w`): `(start, end)`, `start` a multiple of `LANES`.
fn block_span(lo: usize, hi: usize, w: usize) -> (usize, usize) {
    (lo / LANES * LANES, (hi + 1).next_multiple_of(LANES).min(w))
}

/// Fills the `r` values either side of the row `start..start + w` of `buf` with `value`.
fn pad(buf: &mut [f32], start: usize, w: usize, r: usize, value: f32) {
    if let Some(left) = buf.get_mut(start.saturating_sub(r)..start) {
        left.fill(value);
    }
    if let Some(right) = buf.get_mut(start + w..start + w + r) {
        right.fill(value);
    }
}

/// Pixels the fused row pass processes together; their accumulators stay in registers
/// across all taps (one AVX-512 register, two AVX2 registers).
const LANES: usize = 16;

/// Paper mode, selection: `a = depth · unit` at subject pixels with a reading, else the
/// background (the subject's mean).
#[inline(always)]
fn select_paper(labels: &[u8], depth: &[u16], s: u8, unit: f32, background: f32, a: &mut [f32]) {
    for ((a, &l), &d) in a.iter_mut().zip(labels).zip(depth) {
        *a = if (l == s) & (d != 0) {
            f32::from(d) * unit
        } else {
            background
        };
    }
}

/// Normalised mode, selection: `a = depth · unit · mask`, `b = mask`.
#[inline(always)]
fn select_normalized(labels: &[u8], depth: &[u16], s: u8, unit: f32, a: &mut [f32], b: &mut [f32]) {
    for (((a, b), &l), &d) in a.iter_mut().zip(b.iter_mut()).zip(labels).zip(depth) {
        let on = (l == s) & (d != 0);
        *b = if on { 1.0 } else { 0.0 };
        *a = if on { f32::from(d) * unit } else { 0.0 };
    }
}

/// `dst[x] = Σ_t taps[t] · ring[offsets[t] + x]`: the vertical pass over the rows of a
/// ring that start at `offsets` (one per tap). `K`: the tap count, or 0 for `taps.len()`.
#[inline(always)]
fn column_pass<const FMA: bool, const K: usize>(
    ring: &[f32],
    offsets: &[usize],
    taps: &[f32],
    dst: &mut [f32],
) {
    let n = dst.len();
    let k = if K > 0 { K } else { taps.len() };
    if !column_pass_fits(ring, offsets, taps, n, k) {
        return;
    }
    let mut x = 0;
    while x + LANES <= n {
        let mut acc = [0.0f32; LANES];
        for (t, &tap) in taps.iter().enumerate().take(k / 2 + 1) {
            let row = |t: usize| -> &[f32; LANES] {
                let o = offsets[t] + x;
                ring[o..o + LANES].try_into().unwrap_or(&[0.0; LANES])
            };
            let (near, far) = (row(t), row(k - 1 - t));
            for ((a, &v), &w) in acc.iter_mut().zip(near).zip(far) {
                *a = madd::<FMA>(*a, tap, mirrored_sum(t, k, v, w));
            }
        }
        dst[x..x + LANES].copy_from_slice(&acc);
        x += LANES;
    }
    for (i, d) in dst.iter_mut().enumerate().skip(x) {
        *d = (0..=k / 2).fold(0.0, |acc, t| {
            let (v, w) = (ring[offsets[t] + i], ring[offsets[k - 1 - t] + i]);
            madd::<FMA>(acc, taps[t], mirrored_sum(t, k, v, w))
        });
    }
}

/// The value tap `t` of a symmetric kernel of `k` taps multiplies: `v + w`, the samples
/// under it and under its mirror tap `k − 1 − t`, or `v` alone at the centre tap. The
/// filters take each pair of equal taps once (`t ≤ k / 2`), so a pass costs `k / 2`
/// additions and `k / 2 + 1` multiply-adds instead of `k` multiply-adds, and its chain of
/// dependent multiply-adds is half as long. Every kernel set that must give the portable
/// kernels' bits (AVX2) adds and multiplies in this order.
#[inline(always)]
fn mirrored_sum(t: usize, k: usize, v: f32, w: f32) -> f32 {
    if has_mirror_tap(t, k) { v + w } else { v }
}

/// Whether tap `t` (`t ≤ k / 2`) of a kernel of `k` taps has a mirror tap `k − 1 − t`
/// other than itself: every tap but the centre one.
#[inline(always)]
const fn has_mirror_tap(t: usize, k: usize) -> bool {
    2 * t + 1 < k
}

/// The column pass's bounds: `k` taps and offsets, each row of `n` values inside `ring`.
#[inline(always)]
fn column_pass_fits(ring: &[f32], offsets: &[usize], taps: &[f32], n: usize, k: usize) -> bool {
    offsets.len() == k
        && taps.len() == k
        && offsets
            .iter()
            .all(|&o| o.checked_add(n).is_some_and(|end| end <= ring.len()))
}

/// The raw pixels of one output row and the write-back rules.
struct RowPixels<'a> {
    /// What the selection found per block of 16 (subject with a reading, holes), where
    /// the kernels record it (AVX-512).
    masks: &'a [u16],
    labels: &'a [u8],
    depth: &'a [u16],
    subject: u8,
    fill: bool,
    min_weight: f32,
}

/// What the row pass found in one output row.
struct RowResult {
    filled: u32,
    /// First and last ROI column with a positive output.
    extent: Option<(usize, usize)>,
}

/// `Σ_t taps[t] · padded[x + t]` for the `LANES` outputs from `x` (`padded` holds at
/// least `x + LANES + taps.len() - 1` values). `K`: the tap count, or 0 for `taps.len()`.
#[inline(always)]
fn row_block<const FMA: bool, const K: usize>(
    padded: &[f32],
    taps: &[f32],
    x: usize,
) -> [f32; LANES] {
    let k = if K > 0 { K } else { taps.len() };
    let mut acc = [0.0f32; LANES];
    let (Some(window), Some(taps)) = (padded.get(x..x + LANES + k - 1), taps.get(..k)) else {
        return acc;
    };
    let at =
        |t: usize| -> &[f32; LANES] { window[t..t + LANES].try_into().unwrap_or(&[0.0; LANES]) };
    for (t, &tap) in taps.iter().enumerate().take(k / 2 + 1) {
        for ((a, &v), &w) in acc.iter_mut().zip(at(t)).zip(at(k - 1 - t)) {
            *a = madd::<FMA>(*a, tap, mirrored_sum(t, k, v, w));
        }
    }
    acc
}

#[inline(always)]
fn row_one<const FMA: bool>(padded: &[f32], taps: &[f32], x: usize) -> f32 {
    let k = taps.len();
    let window = &padded[x..x + k];
    (taps.iter().enumerate().take(k / 2 + 1)).fold(0.0, |acc, (t, &tap)| {
        madd::<FMA>(acc, tap, mirrored_sum(t, k, window[t], window[k - 1 - t]))
    })
}

/// Tracks the first and last block with a positive output, refined to pixels at the end.
#[derive(Default)]
struct Extent {
    first_block: Option<usize>,
    last_block: usize,
}

impl Extent {
    #[inline(always)]
    fn block(&mut self, x: usize, out: &[f32]) {
        if out.iter().fold(false, |any, &o| any | (o > 0.0)) {
            self.first_block.get_or_insert(x);
            self.last_block = x;
        }
    }

    /// The first and last positive output; `tail` is where the blocks ended (the pixels
    /// from there on were not tracked).
    fn finish(&self, out: &[f32], tail: usize) -> Option<(usize, usize)> {
        let positive = |o: &f32| *o > 0.0;
        let first = match self.first_block {
            Some(b) => out[b..].iter().position(positive).map(|i| b + i),
            None => out[tail..].iter().position(positive).map(|i| tail + i),
        }?;
        let last = match out[tail..].iter().rposition(positive) {
            Some(i) => tail + i,
            None => self.last_block + out[self.last_block..tail].iter().rposition(positive)?,
        };
        Some((first, last))
    }
}

/// Paper mode: the row pass over the column-pass row `padded` (`r` background columns
/// each side), written back at subject pixels (and holes when filling).
#[inline(always)]
fn row_pass_paper<const FMA: bool, const K: usize>(
    padded: &[f32],
    taps: &[f32],
    px: &RowPixels<'_>,
    out: &mut [f32],
) -> RowResult {
    let n = out.len();
    let (s, fill) = (px.subject, px.fill);
    let (labels, depth) = (&px.labels[..n], &px.depth[..n]);
    // Per-lane hole counts, summed once at the end of the row.
    let mut filled_lanes = [0u32; LANES];
    let mut extent = Extent::default();
    let write = |o: &mut f32, acc: f32, l: u8, d: u16| {
        let keep = (l == s) & ((d != 0) | fill);
        *o = if keep { acc } else { 0.0 };
        u32::from((l == s) & (d == 0) & fill & (*o > 0.0))
    };
    let mut filled = 0u32;
    let mut x = 0;
    while x + LANES <= n {
        let acc = row_block::<FMA, K>(padded, taps, x);
        let o = &mut out[x..x + LANES];
        for ((((o, &a), &l), &d), f) in o
            .iter_mut()
            .zip(&acc)
            .zip(&labels[x..])
            .zip(&depth[x..])
            .zip(&mut filled_lanes)
        {
            *f += write(o, a, l, d);
        }
        extent.block(x, o);
        x += LANES;
    }
    for i in x..n {
        filled += write(
            &mut out[i],
            row_one::<FMA>(padded, taps, i),
            labels[i],
            depth[i],
        );
    }
    RowResult {
        filled: filled + filled_lanes.iter().sum::<u32>(),
        extent: extent.finish(out, x),
    }
}

/// Normalised mode: `a / b` of the two column-pass rows' row passes, written back at
/// subject pixels, and at holes where `b` reaches the minimum weight.
#[inline(always)]
fn row_pass_normalized<const FMA: bool, const K: usize>(
    padded_a: &[f32],
    padded_b: &[f32],
    taps: &[f32],
    px: &RowPixels<'_>,
    out: &mut [f32],
) -> RowResult {
    let n = out.len();
    let (s, fill, min_weight) = (px.subject, px.fill, px.min_weight);
    let (labels, depth) = (&px.labels[..n], &px.depth[..n]);
    // Per-lane hole counts, summed once at the end of the row.
    let mut filled_lanes = [0u32; LANES];
    let mut extent = Extent::default();
    // Branch-free so that it vectorises: a division where b = 0 is selected away.
    let write = |o: &mut f32, a: f32, b: f32, l: u8, d: u16| {
        let fillable = fill & (b >= min_weight) & (b > 0.0);
        let keep = (l == s) & ((d != 0) | fillable);
        *o = if keep { a / b } else { 0.0 };
        u32::from((l == s) & (d == 0) & fill & (*o > 0.0))
    };
    let mut filled = 0u32;
    let mut x = 0;
    while x + LANES <= n {
        let acc_a = row_block::<FMA, K>(padded_a, taps, x);
        let acc_b = row_block::<FMA, K>(padded_b, taps, x);
        let o = &mut out[x..x + LANES];
        for (((((o, &a), &b), &l), &d), f) in o
            .iter_mut()
            .zip(&acc_a)
            .zip(&acc_b)
            .zip(&labels[x..])
            .zip(&depth[x..])
            .zip(&mut filled_lanes)
        {
            *f += write(o, a, b, l, d);
        }
        extent.block(x, o);
        x += LANES;
    }
    for i in x..n {
        let a = row_one::<FMA>(padded_a, taps, i);
        let b = row_one::<FMA>(padded_b, taps, i);
        filled += write(&mut out[i], a, b, labels[i], depth[i]);
    }
    RowResult {
        filled: filled + filled_lanes.iter().sum::<u32>(),
        extent: extent.finish(out, x),
    }
}

/// The three per-row kernels of the fused filter, on one instruction set.
trait RowKernels {
    /// `masks`: where the kernels record per block what [`RowPixels::masks`] holds.
    fn select_paper(
        labels: &[u8],
        depth: &[u16],
        s: u8,
        unit: f32,
        background: f32,
        a: &mut [f32],
        masks: &mut [u16],
    );
    fn select_normalized(
        labels: &[u8],
        depth: &[u16],
        s: u8,
        unit: f32,
        a: &mut [f32],
        b: &mut [f32],
        masks: &mut [u16],
    );
    fn column_pass<const K: usize>(ring: &[f32], offsets: &[usize], taps: &[f32], dst: &mut [f32]);
    /// The column passes of two output rows whose windows are `offsets[..k]` and
    /// `offsets[1..]` (`k + 1` ring rows), into `dst0` and `dst1`: the same values as
    /// two [`RowKernels::column_pass`] calls, bit for bit (a kernel set may read the
    /// rows the two share once).
    #[inline(always)]
    fn column_pass2<const K: usize>(
        ring: &[f32],
        offsets: &[usize],
        taps: &[f32],
        dst0: &mut [f32],
        dst1: &mut [f32],
    ) {
        let k = taps.len();
        if offsets.len() == k + 1 {
            Self::column_pass::<K>(ring, &offsets[..k], taps, dst0);
            Self::column_pass::<K>(ring, &offsets[1..], taps, dst1);
        }
    }
    fn row_pass_paper<const K: usize>(
        padded: &[f32],
        taps: &[f32],
        px: &RowPixels<'_>,
        out: &mut [f32],
    ) -> RowResult;
    fn row_pass_normalized<const K: usize>(
        padded_a: &[f32],
        padded_b: &[f32],
        taps: &[f32],
        px: &RowPixels<'_>,
        out: &mut [f32],
    ) -> RowResult;
}

/// Portable kernels (plain loops over fixed blocks the compiler vectorises for the
/// instruction set of the function they are inlined into). `FMA`: fused multiply-adds.
struct Portable<const FMA: bool>;

impl<const FMA: bool> RowKernels for Portable<FMA> {
    #[inline(always)]
    fn select_paper(
        labels: &[u8],
        depth: &[u16],
        s: u8,
        unit: f32,
        background: f32,
        a: &mut [f32],
        _masks: &mut [u16],
    ) {
        select_paper(labels, depth, s, unit, background, a);
    }

    #[inline(always)]
    fn select_normalized(
        labels: &[u8],
        depth: &[u16],
        s: u8,
        unit: f32,
        a: &mut [f32],
        b: &mut [f32],
        _masks: &mut [u16],
    ) {
        select_normalized(labels, depth, s, unit, a, b);
    }

    #[inline(always)]
    fn column_pass<const K: usize>(ring: &[f32], offsets: &[usize], taps: &[f32], dst: &mut [f32]) {
        column_pass::<FMA, K>(ring, offsets, taps, dst);
    }

    #[inline(always)]
    fn row_pass_paper<const K: usize>(
        padded: &[f32],
        taps: &[f32],
        px: &RowPixels<'_>,
        out: &mut [f32],
    ) -> RowResult {
        row_pass_paper::<FMA, K>(padded, taps, px, out)
    }

    #[inline(always)]
    fn row_pass_normalized<const K: usize>(
        padded_a: &[f32],
        padded_b: &[f32],
        taps: &[f32],
        px: &RowPixels<'_>,
        out: &mut [f32],
    ) -> RowResult {
        row_pass_normalized::<FMA, K>(padded_a, padded_b, taps, px, out)
    }
}

/// AVX-512 kernels written with intrinsics: 16 lanes per register, the selections in mask
/// registers, the end of every row by masked loads and stores (no scalar tail).
///
/// Only [`OptimizedDepth::filter_streaming`] uses this type, and only for
/// `Simd::Avx512`, which is chosen after `is_x86_feature_detected!` confirmed AVX-512
/// F/BW/VL, AVX2, FMA, POPCNT, LZCNT and BMI1: that is the safety argument of every `unsafe` call below.
#[cfg(target_arch = "x86_64")]
struct Avx512Kernels;

#[cfg(target_arch = "x86_64")]
impl RowKernels for Avx512Kernels {
    #[inline(always)]
    fn select_paper(
        labels: &[u8],
        depth: &[u16],
        s: u8,
        unit: f32,
        background: f32,
        a: &mut [f32],
        masks: &mut [u16],
    ) {
        // SAFETY: see the type's documentation (the CPU has the features).
        unsafe { avx512::select(labels, depth, s, unit, background, a, None, masks) }
    }

    #[inline(always)]
    fn select_normalized(
        labels: &[u8],
        depth: &[u16],
        s: u8,
        unit: f32,
        a: &mut [f32],
        b: &mut [f32],
        masks: &mut [u16],
    ) {
        // SAFETY: see the type's documentation (the CPU has the features).
        unsafe { avx512::select(labels, depth, s, unit, 0.0, a, Some(b), masks) }
    }

    #[inline(always)]
    fn column_pass<const K: usize>(ring: &[f32], offsets: &[usize], taps: &[f32], dst: &mut [f32]) {
        // SAFETY: see the type's documentation (the CPU has the features).
        unsafe { avx512::column_pass::<K>(ring, offsets, taps, dst) }
    }

    #[inline(always)]
    fn row_pass_paper<const K: usize>(
        padded: &[f32],
        taps: &[f32],
        px: &RowPixels<'_>,
        out: &mut [f32],
    ) -> RowResult {
        // SAFETY: see the type's documentation (the CPU has the features).
        unsafe { avx512::row_pass::<K>(padded, None, taps, px, out) }
    }

    #[inline(always)]
    fn row_pass_normalized<const K: usize>(
        padded_a: &[f32],
        padded_b: &[f32],
        taps: &[f32],
        px: &RowPixels<'_>,
        out: &mut [f32],
    ) -> RowResult {
        // SAFETY: see the type's documentation (the CPU has the features).
        unsafe { avx512::row_pass::<K>(padded_a, Some(padded_b), taps, px, out) }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    use super::{RowPixels, RowResult};
    use std::arch::x86_64::*;

    /// Lanes of one 512-bit register of f32.
    const L: usize = 16;

    /// Mask of the first `min(rest, 16)` lanes.
    #[inline(always)]
    fn lanes(rest: usize) -> u16 {
        if rest >= L {
            u16::MAX
        } else {
            ((1u32 << rest) - 1) as u16
        }
    }

    /// Mask of the first `min(rest, 64)` byte lanes.
    #[inline(always)]
    fn byte_lanes(rest: usize) -> u64 {
        if rest >= 64 {
            u64::MAX
        } else {
            (1u64 << rest) - 1
        }
    }

    /// Which of the (up to) 64 labels from `x` are `s`.
    #[inline]
    #[target_feature(enable = "avx2,fma,avx512f,avx512bw,avx512vl,popcnt,lzcnt,bmi1")]
    fn label_mask(labels: &[u8], x: usize, s: u8) -> u64 {
        let m = byte_lanes(labels.len().saturating_sub(x));
        // SAFETY: the mask admits lanes x + lane below labels.len() only.
        let l = unsafe { _mm512_maskz_loadu_epi8(m, labels.as_ptr().wrapping_add(x).cast()) };
        _mm512_mask_cmpeq_epi8_mask(m, l, _mm512_set1_epi8(s as i8))
    }

    /// First and last index of the label `s` in `labels`, 64 labels at a time.
    #[target_feature(enable = "avx2,fma,avx512f,avx512bw,avx512vl,popcnt,lzcnt,bmi1")]
    pub(super) fn label_extent(labels: &[u8], s: u8) -> Option<(usize, usize)> {
        let n = labels.len();
        let mut x = 0;
        let first = loop {
            if x >= n {
                return None;
            }
            let m = label_mask(labels, x, s);
            if m != 0 {
                break x + m.trailing_zeros() as usize;
            }
            x += 64;
        };
        let mut x = (n - 1) / 64 * 64;
        loop {
            let m = label_mask(labels, x, s);
            if m != 0 {
                return Some((first, x + 63 - m.leading_zeros() as usize));
            }
            if x < 64 {
                return Some((first, first));
            }
            x -= 64;
        }
    }

    /// Count and sum of the depths with label `s` and a reading, 32 pixels at a time.
    #[target_feature(enable = "avx2,fma,avx512f,avx512bw,avx512vl,popcnt,lzcnt,bmi1")]
    pub(super) fn count_and_sum(labels: &[u8], depth: &[u16], s: u8) -> (u64, u64) {
        let n = labels.len().min(depth.len());
        let subject = _mm256_set1_epi8(s as i8);
        let low_half = _mm512_set1_epi32(0xFFFF);
        let mut count = 0u64;
        // Per-lane u32 sums of the even and the odd u16 lanes: a lane adds at most one u16
        // per 32 pixels, so a row of up to 2 Mi pixels cannot overflow it.
        let (mut even, mut odd) = (_mm512_setzero_si512(), _mm512_setzero_si512());
        let mut x = 0;
        while x < n {
            let rest = n - x;
            let m: u32 = if rest >= 32 {
                u32::MAX
            } else {
                (1u32 << rest) - 1
            };
            // SAFETY: labels and depth hold at least n values; the mask admits lanes
            // below n only (a plain load when all 32 are inside).
            let (l, d) = unsafe {
                let (lp, dp) = (labels.as_ptr().add(x), depth.as_ptr().add(x));
                if rest >= 32 {
                    (_mm256_loadu_si256(lp.cast()), _mm512_loadu_si512(dp.cast()))
                } else {
                    (
                        _mm256_maskz_loadu_epi8(m, lp.cast()),
                        _mm512_maskz_loadu_epi16(m, dp.cast()),
                    )
                }
            };
            let on = _mm256_mask_cmpeq_epi8_mask(m, l, subject) & _mm512_test_epi16_mask(d, d);
            count += u64::from(on.count_ones());
            let d = _mm512_maskz_mov_epi16(on, d);
            even = _mm512_add_epi32(even, _mm512_and_si512(d, low_half));
            odd = _mm512_add_epi32(odd, _mm512_srli_epi32::<16>(d));
            x += 32;
        }
        let mut lanes_out = [0u32; 2 * L];
        // SAFETY: `lanes_out` is 32 u32 = two registers of 64 bytes.
        unsafe {
            _mm512_storeu_si512(lanes_out.as_mut_ptr().cast(), even);
            _mm512_storeu_si512(lanes_out.as_mut_ptr().add(L).cast(), odd);
        }
        (count, lanes_out.iter().map(|&v| u64::from(v)).sum())
    }

    /// Sixteen f32 from `p`: a plain load for a whole block (`FULL`; it folds into the
    /// multiply-add), a masked one for the end of a row.
    ///
    /// # Safety
    /// The lanes admitted by `m` (all 16 when `FULL`) must be readable from `p`.
    #[inline]
    #[target_feature(enable = "avx2,fma,avx512f,avx512bw,avx512vl,popcnt,lzcnt,bmi1")]
    unsafe fn load_ps<const FULL: bool>(m: u16, p: *const f32) -> __m512 {
        // SAFETY: the caller guarantees the lanes are readable.
        unsafe {
            if FULL {
                _mm512_loadu_ps(p)
            } else {
                _mm512_maskz_loadu_ps(m, p)
            }
        }
    }

    /// # Safety
    /// The lanes admitted by `m` (all 16 when `FULL`) must be writable at `p`.
    #[inline]
    #[target_feature(enable = "avx2,fma,avx512f,avx512bw,avx512vl,popcnt,lzcnt,bmi1")]
    unsafe fn store_ps<const FULL: bool>(m: u16, p: *mut f32, v: __m512) {
        // SAFETY: the caller guarantees the lanes are writable.
        unsafe {
            if FULL {
                _mm512_storeu_ps(p, v)
            } else {
                _mm512_mask_storeu_ps(p, m, v)
            }
        }
    }

    /// Sixteen labels and depths from index `x`, and which are the subject's (`on`) and
    /// which have a reading.
    ///
    /// # Safety
    /// The lanes admitted by `m` (all 16 when `FULL`) must lie inside both slices.
    #[inline]
    #[target_feature(enable = "avx2,fma,avx512f,avx512bw,avx512vl,popcnt,lzcnt,bmi1")]
    unsafe fn pixels<const FULL: bool>(
        m: u16,
        labels: &[u8],
        depth: &[u16],
        x: usize,
        subject: __m128i,
    ) -> (u16, u16, __m256i) {
        // SAFETY: the caller guarantees the lanes lie inside the slices.
        let (l, d) = unsafe {
            let (lp, dp) = (labels.as_ptr().add(x), depth.as_ptr().add(x));
            if FULL {
                (_mm_loadu_si128(lp.cast()), _mm256_loadu_si256(dp.cast()))
            } else {
                (
                    _mm_maskz_loadu_epi8(m, lp.cast()),
                    _mm256_maskz_loadu_epi16(m, dp.cast()),
                )
            }
        };
        let on = _mm_mask_cmpeq_epi8_mask(m, l, subject);
        (on, _mm256_test_epi16_mask(d, d), d)
    }

    /// Selection of one ROI row: `a = depth · unit` where the label is `s` and there is a
    /// reading, else `background`; with `b`, also `b = 1` there and 0 elsewhere. Records
    /// per block of 16 the subject pixels with a reading and the holes in `masks` (two
    /// entries per block), for the row pass.
    #[allow(clippy::too_many_arguments)]
    #[target_feature(enable = "avx2,fma,avx512f,avx512bw,avx512vl,popcnt,lzcnt,bmi1")]
    pub(super) fn select(
        labels: &[u8],
        depth: &[u16],
        s: u8,
        unit: f32,
        background: f32,
        a: &mut [f32],
        b: Option<&mut [f32]>,
        masks: &mut [u16],
    ) {
        let mut n = a.len().min(labels.len()).min(depth.len());
        if let Some(b) = b.as_deref() {
            n = n.min(b.len());
        }
        let n = n.min(masks.len() / 2 * L);
        let c = SelectConsts {
            subject: _mm_set1_epi8(s as i8),
            unit: _mm512_set1_ps(unit),
            background: _mm512_set1_ps(background),
        };
        let b = b.map(|b| b.as_mut_ptr());
        let mut x = 0;
        while x + L <= n {
            // SAFETY: lanes x..x + 16 ≤ n, and n is at most every slice's length.
            let m =
                unsafe { select_block::<true>(u16::MAX, labels, depth, x, &c, a.as_mut_ptr(), b) };
            masks[2 * (x / L)..2 * (x / L) + 2].copy_from_slice(&m);
            x += L;
        }
        if x < n {
            // SAFETY: the mask admits lanes below n only.
            let m = unsafe {
                select_block::<false>(lanes(n - x), labels, depth, x, &c, a.as_mut_ptr(), b)
            };
            masks[2 * (x / L)..2 * (x / L) + 2].copy_from_slice(&m);
        }
    }

    struct SelectConsts {
        subject: __m128i,
        unit: __m512,
        background: __m512,
    }

    /// One block of the selection; returns its masks: subject with a reading, holes.
    ///
    /// # Safety
    /// The lanes admitted by `m` from `x` must lie inside `labels`, `depth`, `a` and `b`.
    #[inline]
    #[target_feature(enable = "avx2,fma,avx512f,avx512bw,avx512vl,popcnt,lzcnt,bmi1")]
    unsafe fn select_block<const FULL: bool>(
        m: u16,
        labels: &[u8],
        depth: &[u16],
        x: usize,
        c: &SelectConsts,
        a: *mut f32,
        b: Option<*mut f32>,
    ) -> [u16; 2] {
        // SAFETY: the caller guarantees the lanes lie inside every slice.
        unsafe {
            let (on, reading, d) = pixels::<FULL>(m, labels, depth, x, c.subject);
            let with_reading = on & reading;
            let mm = _mm512_mul_ps(_mm512_cvtepi32_ps(_mm512_cvtepu16_epi32(d)), c.unit);
            store_ps::<FULL>(
                m,
                a.add(x),
                _mm512_mask_blend_ps(with_reading, c.background, mm),
            );
            if let Some(b) = b {
                store_ps::<FULL>(
                    m,
                    b.add(x),
                    _mm512_maskz_mov_ps(with_reading, _mm512_set1_ps(1.0)),
                );
            }
            [with_reading, on & !reading]
        }
    }

    /// `dst[x] = Σ_t taps[t] · ring[offsets[t] + x]`. `K`: the tap count, or 0 for
    /// `taps.len()`.
    #[target_feature(enable = "avx2,fma,avx512f,avx512bw,avx512vl,popcnt,lzcnt,bmi1")]
    pub(super) fn column_pass<const K: usize>(
        ring: &[f32],
        offsets: &[usize],
        taps: &[f32],
        dst: &mut [f32],
    ) {
        let n = dst.len();
        let k = if K > 0 { K } else { taps.len() };
        if !super::column_pass_fits(ring, offsets, taps, n, k) {
            return;
        }
        let mut x = 0;
        while x + L <= n {
            // SAFETY: every row offsets[t]..offsets[t] + n lies inside the ring (checked
            // above) and dst holds n values; lanes x..x + 16 ≤ n.
            unsafe { column_block::<true, K>(u16::MAX, ring, offsets, taps, x, dst) };
            x += L;
        }
        if x < n {
            // SAFETY: as above; the mask admits lanes below n only.
            unsafe { column_block::<false, K>(lanes(n - x), ring, offsets, taps, x, dst) };
        }
    }

    /// # Safety
    /// The lanes admitted by `m` from `x` must lie inside `dst` and every ring row.
    #[inline]
    #[target_feature(enable = "avx2,fma,avx512f,avx512bw,avx512vl,popcnt,lzcnt,bmi1")]
    unsafe fn column_block<const FULL: bool, const K: usize>(
        m: u16,
        ring: &[f32],
        offsets: &[usize],
        taps: &[f32],
        x: usize,
        dst: &mut [f32],
    ) {
        let k = if K > 0 { K } else { taps.len() };
        let mut acc = _mm512_setzero_ps();
        for t in 0..k {
            // SAFETY: the caller guarantees the lanes lie inside the ring row.
            let v = unsafe { load_ps::<FULL>(m, ring.as_ptr().add(offsets[t] + x)) };
            acc = _mm512_fmadd_ps(_mm512_set1_ps(taps[t]), v, acc);
        }
        // SAFETY: the caller guarantees the lanes lie inside dst.
        unsafe { store_ps::<FULL>(m, dst.as_mut_ptr().add(x), acc) };
    }

    /// The row pass over the column-pass row(s) and the write-back of one output row:
    /// paper mode (`padded_b` = `None`: the filtered depth) or normalised (`a / b`).
    #[target_feature(enable = "avx2,fma,avx512f,avx512bw,avx512vl,popcnt,lzcnt,bmi1")]
    pub(super) fn row_pass<const K: usize>(
        padded_a: &[f32],
        padded_b: Option<&[f32]>,
        taps: &[f32],
        px: &RowPixels<'_>,
        out: &mut [f32],
    ) -> RowResult {
        let n = out.len();
        let k = if K > 0 { K } else { taps.len() };
        let short = |row: &[f32]| row.len() + 1 < n + k;
        if taps.len() != k
            || k == 0
            || short(padded_a)
            || padded_b.is_some_and(short)
            || px.masks.len() < 2 * n.div_ceil(L)
        {
            out.fill(0.0);
            return RowResult {
                filled: 0,
                extent: None,
            };
        }
        let c = RowConsts {
            fill: if px.fill { u16::MAX } else { 0 },
            min_weight: _mm512_set1_ps(px.min_weight),
        };
        let mut filled = 0u32;
        let mut x = 0;
        // SAFETY (all four calls): the padded rows hold n + k - 1 values and out n
        // (checked above); a block reads lanes x + t .. x + t + 16 of the padded rows and
        // writes x .. x + 16 of out, all of them (whole blocks, x + 16 ≤ n) or those the
        // mask admits (lanes below n).
        match padded_b {
            Some(padded_b) => {
                while x + L <= n {
                    filled += unsafe {
                        row_block::<true, true, K>(
                            u16::MAX,
                            padded_a,
                            padded_b,
                            taps,
                            px,
                            &c,
                            x,
                            out,
                        )
                    };
                    x += L;
                }
                if x < n {
                    filled += unsafe {
                        row_block::<false, true, K>(
                            lanes(n - x),
                            padded_a,
                            padded_b,
                            taps,
                            px,
                            &c,
                            x,
                            out,
                        )
                    };
                }
            }
            None => {
                while x + L <= n {
                    filled += unsafe {
                        row_block::<true, false, K>(
                            u16::MAX,
                            padded_a,
                            padded_a,
                            taps,
                            px,
                            &c,
                            x,
                            out,
                        )
                    };
                    x += L;
                }
                if x < n {
                    filled += unsafe {
                        row_block::<false, false, K>(
                            lanes(n - x),
                            padded_a,
                            padded_a,
                            taps,
                            px,
                            &c,
                            x,
                            out,
                        )
                    };
                }
            }
        }
        RowResult {
            filled,
            extent: extent(out),
        }
    }

    struct RowConsts {
        fill: u16,
        min_weight: __m512,
    }

    /// Sixteen outputs from `x` (the write-back by the selection's masks in `px`);
    /// returns the holes filled among them. `NORMALIZED`: `a / b`
    /// of both padded rows, else the filtered `padded_a`.
    ///
    /// # Safety
    /// The lanes admitted by `m` (all when `FULL`) from `x + t` must lie inside both
    /// padded rows for every tap `t`, and from `x` inside `out`.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    #[target_feature(enable = "avx2,fma,avx512f,avx512bw,avx512vl,popcnt,lzcnt,bmi1")]
    unsafe fn row_block<const FULL: bool, const NORMALIZED: bool, const K: usize>(
        m: u16,
        padded_a: &[f32],
        padded_b: &[f32],
        taps: &[f32],
        px: &RowPixels<'_>,
        c: &RowConsts,
        x: usize,
        out: &mut [f32],
    ) -> u32 {
        let k = if K > 0 { K } else { taps.len() };
        let zero = _mm512_setzero_ps();
        let (mut acc_a, mut acc_b) = (zero, zero);
        for (t, &tap) in taps.iter().enumerate().take(k) {
            let tap = _mm512_set1_ps(tap);
            // SAFETY: the caller guarantees the lanes lie inside the padded rows.
            let v = unsafe { load_ps::<FULL>(m, padded_a.as_ptr().add(x + t)) };
            acc_a = _mm512_fmadd_ps(tap, v, acc_a);
            if NORMALIZED {
                // SAFETY: as above.
                let v = unsafe { load_ps::<FULL>(m, padded_b.as_ptr().add(x + t)) };
                acc_b = _mm512_fmadd_ps(tap, v, acc_b);
            }
        }
        // The selection's masks of this block (subject with a reading, holes).
        let (with_reading, holes) = match px.masks.get(2 * (x / L)..2 * (x / L) + 2) {
            Some(&[w, h]) => (w & m, h & m & c.fill),
            _ => (0, 0),
        };
        let o = if NORMALIZED {
            // Fill a hole only where enough of the kernel's weight is on the subject.
            let fillable = holes
                & _mm512_cmp_ps_mask::<_CMP_GE_OQ>(acc_b, c.min_weight)
                & _mm512_cmp_ps_mask::<_CMP_GT_OQ>(acc_b, zero);
            _mm512_maskz_div_ps(with_reading | fillable, acc_a, acc_b)
        } else {
            _mm512_maskz_mov_ps(with_reading | holes, acc_a)
        };
        // SAFETY: the caller guarantees the lanes lie inside out.
        unsafe { store_ps::<FULL>(m, out.as_mut_ptr().add(x), o) };
        if holes != 0 {
            (holes & _mm512_mask_cmp_ps_mask::<_CMP_GT_OQ>(m, o, zero)).count_ones()
        } else {
            0
        }
    }

    /// Which of the (up to) 16 values of `out` from `x` are positive.
    #[inline]
    #[target_feature(enable = "avx2,fma,avx512f,avx512bw,avx512vl,popcnt,lzcnt,bmi1")]
    fn positive(out: &[f32], x: usize) -> u16 {
        let m = lanes(out.len().saturating_sub(x));
        // SAFETY: the mask admits lanes x + lane below out.len() only.
        let v = unsafe { _mm512_maskz_loadu_ps(m, out.as_ptr().wrapping_add(x)) };
        _mm512_mask_cmp_ps_mask::<_CMP_GT_OQ>(m, v, _mm512_setzero_ps())
    }

    /// First and last positive value of `out`, scanning 16 at a time from either end
    /// (a subject row usually ends within the first block from each side).
    #[target_feature(enable = "avx2,fma,avx512f,avx512bw,avx512vl,popcnt,lzcnt,bmi1")]
    fn extent(out: &[f32]) -> Option<(usize, usize)> {
        let n = out.len();
        let mut x = 0;
        let first = loop {
            if x >= n {
                return None;
            }
            let p = positive(out, x);
            if p != 0 {
                break x + p.trailing_zeros() as usize;
            }
            x += L;
        };
        // The last block starts at a multiple of 16, so the masks line up with the first.
        let mut x = (n - 1) / L * L;
        loop {
            let p = positive(out, x);
            if p != 0 {
                return Some((first, x + 15 - p.leading_zeros() as usize));
            }
            if x < L {
                return Some((first, first));
            }
            x -= L;
        }
    }
}

/// AVX2 + FMA kernels written with intrinsics: blocks of 16 pixels in two registers of
/// eight f32, the selection's per-block masks as bits (as [`Avx512Kernels`] keeps
/// them), a row-pass block that holds no subject pixel skipped, and the end of a row by
/// masked loads (no scalar tail, no out-of-line `fmaf`). Every value is the same
/// sequence of fused multiply-adds as the portable kernels compiled for FMA.
///
/// Only [`OptimizedDepth::filter_streaming`] uses this type, and only for
/// `Simd::Avx2Fma`, which is chosen after `is_x86_feature_detected!` confirmed AVX2, FMA,
/// POPCNT, LZCNT and BMI1: that is the safety argument of every `unsafe` call below.
#[cfg(target_arch = "x86_64")]
struct Avx2Kernels;

#[cfg(target_arch = "x86_64")]
impl RowKernels for Avx2Kernels {
    #[inline(always)]
    fn select_paper(
        labels: &[u8],
        depth: &[u16],
        s: u8,
        unit: f32,
        background: f32,
        a: &mut [f32],
        masks: &mut [u16],
    ) {
        // SAFETY: see the type's documentation (the CPU has the features).
        unsafe { avx2::select(labels, depth, s, unit, background, a, None, masks) }
    }

    #[inline(always)]
    fn select_normalized(
        labels: &[u8],
        depth: &[u16],
        s: u8,
        unit: f32,
        a: &mut [f32],
        b: &mut [f32],
        masks: &mut [u16],
    ) {
        // SAFETY: see the type's documentation (the CPU has the features).
        unsafe { avx2::select(labels, depth, s, unit, 0.0, a, Some(b), masks) }
    }

    #[inline(always)]
    fn column_pass<const K: usize>(ring: &[f32], offsets: &[usize], taps: &[f32], dst: &mut [f32]) {
        // SAFETY: see the type's documentation (the CPU has the features).
        unsafe { avx2::column_pass::<K>(ring, offsets, taps, dst) }
    }

    #[inline(always)]
    fn column_pass2<const K: usize>(
        ring: &[f32],
        offsets: &[usize],
        taps: &[f32],
        dst0: &mut [f32],
        dst1: &mut [f32],
    ) {
        // SAFETY: see the type's documentation (the CPU has the features).
        unsafe { avx2::column_pass2::<K>(ring, offsets, taps, dst0, dst1) }
    }

    #[inline(always)]
    fn row_pass_paper<const K: usize>(
        padded: &[f32],
        taps: &[f32],
        px: &RowPixels<'_>,
        out: &mut [f32],
    ) -> RowResult {
        // SAFETY: see the type's documentation (the CPU has the features).
        unsafe { avx2::row_pass::<false, K>(padded, padded, taps, px, out) }
    }

    #[inline(always)]
    fn row_pass_normalized<const K: usize>(
        padded_a: &[f32],
        padded_b: &[f32],
        taps: &[f32],
        px: &RowPixels<'_>,
        out: &mut [f32],
    ) -> RowResult {
        // SAFETY: see the type's documentation (the CPU has the features).
        unsafe { avx2::row_pass::<true, K>(padded_a, padded_b, taps, px, out) }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{RowPixels, RowResult};
    use std::arch::x86_64::*;

    /// Pixels per block: two registers of eight f32 (the masks hold 16 bits per block).
    const L: usize = 16;
    /// f32 lanes of one register.
    const H: usize = 8;

    /// Lane masks (all ones where true) of the low and the high eight of `bits`.
    #[inline]
    #[target_feature(enable = "avx2,fma,popcnt,lzcnt,bmi1")]
    fn lane_masks(bits: u16) -> (__m256, __m256) {
        let b = _mm256_set1_epi32(i32::from(bits));
        let lo = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
        let hi = _mm256_slli_epi32::<8>(lo);
        (
            _mm256_castsi256_ps(_mm256_cmpeq_epi32(_mm256_and_si256(b, lo), lo)),
            _mm256_castsi256_ps(_mm256_cmpeq_epi32(_mm256_and_si256(b, hi), hi)),
        )
    }

    /// Integer lane masks of the first `min(rest, 8)` and the next `min(rest − 8, 8)`
    /// lanes, for `_mm256_maskload_ps`.
    #[inline]
    #[target_feature(enable = "avx2,fma,popcnt,lzcnt,bmi1")]
    fn first_lanes(rest: usize) -> (__m256i, __m256i) {
        let n = _mm256_set1_epi32(rest.min(L) as i32);
        let lo = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
        let hi = _mm256_add_epi32(lo, _mm256_set1_epi32(H as i32));
        (_mm256_cmpgt_epi32(n, lo), _mm256_cmpgt_epi32(n, hi))
    }

    /// Positive lanes of a block as bits.
    #[inline]
    #[target_feature(enable = "avx2,fma,popcnt,lzcnt,bmi1")]
    fn positive(lo: __m256, hi: __m256) -> u16 {
        let zero = _mm256_setzero_ps();
        let p_lo = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_GT_OQ>(lo, zero)) as u16;
        let p_hi = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_GT_OQ>(hi, zero)) as u16;
        p_lo | p_hi << H
    }

    /// A byte that is not `s`: the label of the pixels past a row's end.
    #[inline(always)]
    fn not_subject(s: u8) -> u8 {
        !s
    }

    /// First and last index of the label `s` in `labels`: 64 labels per step over the
    /// whole blocks from the start, then from the end, and the labels past the last
    /// whole block one by one.
    #[target_feature(enable = "avx2,fma,popcnt,lzcnt,bmi1")]
    pub(super) fn label_extent(labels: &[u8], s: u8) -> Option<(usize, usize)> {
        const STEP: usize = 64;
        let n = labels.len();
        let whole = n / STEP * STEP;
        let subject = _mm256_set1_epi8(s as i8);
        // Which of the 64 labels from x (x + 64 ≤ n) are s.
        let bits = |x: usize| -> u64 {
            // SAFETY: the callers pass x + 64 ≤ whole ≤ n.
            let (l0, l1) = unsafe {
                let p = labels.as_ptr().add(x);
                (
                    _mm256_loadu_si256(p.cast()),
                    _mm256_loadu_si256(p.add(32).cast()),
                )
            };
            let m0 = _mm256_movemask_epi8(_mm256_cmpeq_epi8(l0, subject)) as u32;
            let m1 = _mm256_movemask_epi8(_mm256_cmpeq_epi8(l1, subject)) as u32;
            u64::from(m0) | u64::from(m1) << 32
        };
        let tail = &labels[whole..];
        let mut x = 0;
        let first = loop {
            if x == whole {
                break whole + tail.iter().position(|&l| l == s)?;
            }
            let m = bits(x);
            if m != 0 {
                break x + m.trailing_zeros() as usize;
            }
            x += STEP;
        };
        if let Some(i) = tail.iter().rposition(|&l| l == s) {
            return Some((first, whole + i));
        }
        let mut x = whole;
        while x > first {
            x -= STEP;
            let m = bits(x);
            if m != 0 {
                return Some((first, x + 63 - m.leading_zeros() as usize));
            }
        }
        Some((first, first))
    }

    /// Count and sum of the depths with label `s` and a reading, 32 pixels per step, in
    /// chunks of at most 4096 steps (so that no lane can overflow).
    #[target_feature(enable = "avx2,fma,popcnt,lzcnt,bmi1")]
    pub(super) fn count_and_sum(labels: &[u8], depth: &[u16], s: u8) -> (u64, u64) {
        const CHUNK: usize = 4096 * 2 * L;
        let n = labels.len().min(depth.len());
        let (mut count, mut sum) = (0u64, 0u64);
        let mut start = 0;
        while start < n {
            let end = (start + CHUNK).min(n);
            let (c, s) = count_and_sum_chunk(&labels[start..end], &depth[start..end], s);
            count += c;
            sum += s;
            start = end;
        }
        (count, sum)
    }

    /// [`count_and_sum`] of at most 4096 steps of 32 pixels. Counts go into u16 lanes
    /// (at most 2 per lane and step). Sums: the selected depths (0 elsewhere) offset by
    /// −32768 to fit i16, pairs added by `madd` into i32 lanes (at most ±65536 per lane
    /// and step), the offset added back at the end.
    #[inline]
    #[target_feature(enable = "avx2,fma,popcnt,lzcnt,bmi1")]
    fn count_and_sum_chunk(labels: &[u8], depth: &[u16], s: u8) -> (u64, u64) {
        const STEP: usize = 2 * L;
        let n = labels.len().min(depth.len());
        let subject = _mm256_set1_epi8(s as i8);
        let zero = _mm256_setzero_si256();
        let offset = _mm256_set1_epi16(i16::MIN);
        let ones = _mm256_set1_epi16(1);
        let (mut count, mut sum) = (zero, zero);
        let mut steps = 0u64;
        let mut add = |l: __m256i, d0: __m256i, d1: __m256i, keep: __m256i| {
            let label = _mm256_and_si256(_mm256_cmpeq_epi8(l, subject), keep);
            let on = |label: __m128i, d: __m256i| {
                _mm256_andnot_si256(_mm256_cmpeq_epi16(d, zero), _mm256_cvtepi8_epi16(label))
            };
            let on0 = on(_mm256_castsi256_si128(label), d0);
            let on1 = on(_mm256_extracti128_si256::<1>(label), d1);
            // `on` is −1 in the selected u16 lanes.
            count = _mm256_sub_epi16(_mm256_sub_epi16(count, on0), on1);
            let shifted = |d: __m256i, on: __m256i| {
                _mm256_madd_epi16(_mm256_xor_si256(_mm256_and_si256(d, on), offset), ones)
            };
            sum = _mm256_add_epi32(sum, _mm256_add_epi32(shifted(d0, on0), shifted(d1, on1)));
            steps += 1;
        };
        let all = _mm256_set1_epi8(-1);
        let block = |x: usize| {
            // SAFETY: the callers pass x + 32 ≤ n: pixels x..x + 32 lie inside both slices.
            unsafe {
                let (lp, dp) = (labels.as_ptr().add(x), depth.as_ptr().add(x));
                (
                    _mm256_loadu_si256(lp.cast()),
                    _mm256_loadu_si256(dp.cast()),
                    _mm256_loadu_si256(dp.add(L).cast()),
                )
            }
        };
        let mut x = 0;
        while x + STEP <= n {
            let (l, d0, d1) = block(x);
            add(l, d0, d1, all);
            x += STEP;
        }
        if x < n && n >= STEP {
            // The end: the last 32 pixels, those before x (counted already) masked off.
            let (l, d0, d1) = block(n - STEP);
            let seen = (x + STEP - n) as i8;
            let lane = _mm256_setr_epi8(
                0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22,
                23, 24, 25, 26, 27, 28, 29, 30, 31,
            );
            add(
                l,
                d0,
                d1,
                _mm256_cmpgt_epi8(lane, _mm256_set1_epi8(seen - 1)),
            );
        } else if x < n {
            let (mut l, mut d) = ([not_subject(s); STEP], [0u16; STEP]);
            l[..n - x].copy_from_slice(&labels[x..n]);
            d[..n - x].copy_from_slice(&depth[x..n]);
            // SAFETY: the arrays hold 32 bytes and 32 u16.
            unsafe {
                add(
                    _mm256_loadu_si256(l.as_ptr().cast()),
                    _mm256_loadu_si256(d.as_ptr().cast()),
                    _mm256_loadu_si256(d.as_ptr().add(L).cast()),
                    all,
                );
            }
        }
        let (mut counts, mut sums) = ([0u16; L], [0i32; H]);
        // SAFETY: `counts` is one register of 16 u16, `sums` one of 8 i32.
        unsafe {
            _mm256_storeu_si256(counts.as_mut_ptr().cast(), count);
            _mm256_storeu_si256(sums.as_mut_ptr().cast(), sum);
        }
        let shifted_sum: i64 = sums.iter().map(|&v| i64::from(v)).sum();
        // Every one of the 32 lanes of every step carried the −32768 offset.
        let total = shifted_sum + 32768 * STEP as i64 * steps as i64;
        (
            counts.iter().map(|&c| u64::from(c)).sum(),
            u64::try_from(total).unwrap_or(0),
        )
    }

    struct SelectConsts {
        subject: __m128i,
        unit: __m256,
        background: __m256,
    }

    /// One block of the selection from 16 labels at `lp` and depths at `dp` into 16 f32
    /// at `ap` (and `bp` when `NORMALIZED`); returns its masks: subject with a reading,
    /// holes. `UNIT_ONE`: the depth unit is 1 mm (the product by it is left out; it is
    /// exact). A block whose pixels all have a reading is stored without blending.
    ///
    /// # Safety
    /// 16 values must be readable at `lp` and `dp` and writable at `ap` (and `bp`).
    #[inline]
    #[target_feature(enable = "avx2,fma,popcnt,lzcnt,bmi1")]
    unsafe fn select_block<const NORMALIZED: bool, const UNIT_ONE: bool>(
        lp: *const u8,
        dp: *const u16,
        c: &SelectConsts,
        ap: *mut f32,
        bp: *mut f32,
    ) -> [u16; 2] {
        // SAFETY: the caller guarantees the 16 values at each pointer.
        unsafe {
            let l = _mm_loadu_si128(lp.cast());
            let d = _mm256_loadu_si256(dp.cast());
            let label = _mm_cmpeq_epi8(l, c.subject);
            let no_reading16 = _mm256_cmpeq_epi16(d, _mm256_setzero_si256());
            let no_reading = _mm_packs_epi16(
                _mm256_castsi256_si128(no_reading16),
                _mm256_extracti128_si256::<1>(no_reading16),
            );
            let with_reading = _mm_andnot_si128(no_reading, label);
            let holes = _mm_and_si128(no_reading, label);
            let masks = [
                _mm_movemask_epi8(with_reading) as u16,
                _mm_movemask_epi8(holes) as u16,
            ];
            let mm = |d: __m128i| {
                let v = _mm256_cvtepi32_ps(_mm256_cvtepu16_epi32(d));
                if UNIT_ONE {
                    v
                } else {
                    _mm256_mul_ps(v, c.unit)
                }
            };
            let mm_lo = mm(_mm256_castsi256_si128(d));
            let mm_hi = mm(_mm256_extracti128_si256::<1>(d));
            let one = _mm256_set1_ps(1.0);
            if masks[0] == u16::MAX {
                _mm256_storeu_ps(ap, mm_lo);
                _mm256_storeu_ps(ap.add(H), mm_hi);
                if NORMALIZED {
                    _mm256_storeu_ps(bp, one);
                    _mm256_storeu_ps(bp.add(H), one);
                }
                return masks;
            }
            let on_lo = _mm256_castsi256_ps(_mm256_cvtepi8_epi32(with_reading));
            let on_hi =
                _mm256_castsi256_ps(_mm256_cvtepi8_epi32(_mm_srli_si128::<8>(with_reading)));
            _mm256_storeu_ps(ap, _mm256_blendv_ps(c.background, mm_lo, on_lo));
            _mm256_storeu_ps(ap.add(H), _mm256_blendv_ps(c.background, mm_hi, on_hi));
            if NORMALIZED {
                _mm256_storeu_ps(bp, _mm256_and_ps(on_lo, one));
                _mm256_storeu_ps(bp.add(H), _mm256_and_ps(on_hi, one));
            }
            masks
        }
    }

    /// Selection of one row: `a = depth · unit` where the label is `s` and there is a
    /// reading, else `background`; with `b`, also `b = 1` there and 0 elsewhere. Records
    /// per block of 16 the subject pixels with a reading and the holes in `masks` (two
    /// entries per block), for the row pass.
    #[allow(clippy::too_many_arguments)]
    #[target_feature(enable = "avx2,fma,popcnt,lzcnt,bmi1")]
    pub(super) fn select(
        labels: &[u8],
        depth: &[u16],
        s: u8,
        unit: f32,
        background: f32,
        a: &mut [f32],
        b: Option<&mut [f32]>,
        masks: &mut [u16],
    ) {
        match (b, unit == 1.0) {
            (Some(b), true) => {
                select_blocks::<true, true>(labels, depth, s, unit, background, a, b, masks)
            }
            (Some(b), false) => {
                select_blocks::<true, false>(labels, depth, s, unit, background, a, b, masks)
            }
            (None, true) => {
                select_blocks::<false, true>(labels, depth, s, unit, background, a, &mut [], masks)
            }
            (None, false) => {
                select_blocks::<false, false>(labels, depth, s, unit, background, a, &mut [], masks)
            }
        }
    }

    /// [`select`] with the plane `b` (`NORMALIZED`, else `b` is unused) and `UNIT_ONE`
    /// known.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    #[target_feature(enable = "avx2,fma,popcnt,lzcnt,bmi1")]
    fn select_blocks<const NORMALIZED: bool, const UNIT_ONE: bool>(
        labels: &[u8],
        depth: &[u16],
        s: u8,
        unit: f32,
        background: f32,
        a: &mut [f32],
        b: &mut [f32],
        masks: &mut [u16],
    ) {
        let mut n = a.len().min(labels.len()).min(depth.len());
        if NORMALIZED {
            n = n.min(b.len());
        }
        let n = n.min(masks.len() / 2 * L);
        let c = SelectConsts {
            subject: _mm_set1_epi8(s as i8),
            unit: _mm256_set1_ps(unit),
            background: _mm256_set1_ps(background),
        };
        let (ap, bp) = (a.as_mut_ptr(), b.as_mut_ptr());
        let mut x = 0;
        for block in masks.chunks_exact_mut(2).take(n / L) {
            // SAFETY: values x..x + 16 ≤ n, and n is at most every slice's length (b's
            // only when NORMALIZED, the only case in which it is written).
            let m = unsafe {
                select_block::<NORMALIZED, UNIT_ONE>(
                    labels.as_ptr().add(x),
                    depth.as_ptr().add(x),
                    &c,
                    ap.add(x),
                    bp.wrapping_add(x),
                )
            };
            block.copy_from_slice(&m);
            x += L;
        }
        if x < n {
            // The row's end, through blocks on the stack padded with pixels that are not
            // the subject's (so their mask bits are 0).
            let rest = n - x;
            let (mut l, mut d) = ([not_subject(s); L], [0u16; L]);
            l[..rest].copy_from_slice(&labels[x..n]);
            d[..rest].copy_from_slice(&depth[x..n]);
            let (mut ta, mut tb) = ([0f32; L], [0f32; L]);
            // SAFETY: each array holds 16 values.
            let m = unsafe {
                select_block::<NORMALIZED, UNIT_ONE>(
                    l.as_ptr(),
                    d.as_ptr(),
                    &c,
                    ta.as_mut_ptr(),
                    tb.as_mut_ptr(),
                )
            };
            a[x..n].copy_from_slice(&ta[..rest]);
            if NORMALIZED {
                b[x..n].copy_from_slice(&tb[..rest]);
            }
            masks[2 * (x / L)..2 * (x / L) + 2].copy_from_slice(&m);
        }
    }

    /// Sixteen f32 from `p` in two registers: plain loads for a whole block (`FULL`;
    /// they fold into the multiply-adds), masked ones for the end of a row.
    ///
    /// # Safety
    /// The lanes admitted by `m` (all 16 when `FULL`) must be readable from `p`.
    #[inline]
    #[target_feature(enable = "avx2,fma,popcnt,lzcnt,bmi1")]
    unsafe fn load<const FULL: bool>(m: (__m256i, __m256i), p: *const f32) -> (__m256, __m256) {
        // SAFETY: the caller guarantees the lanes are readable; masked-out lanes are not
        // accessed by `_mm256_maskload_ps`.
        unsafe {
            if FULL {
                (_mm256_loadu_ps(p), _mm256_loadu_ps(p.add(H)))
            } else {
                (
                    _mm256_maskload_ps(p, m.0),
                    _mm256_maskload_ps(p.wrapping_add(H), m.1),
                )
            }
        }
    }

    /// Stores a block: all 16 lanes at `out[x..]` (`FULL`), or the first `rest` through
    /// the stack.
    #[inline]
    #[target_feature(enable = "avx2,fma,popcnt,lzcnt,bmi1")]
    fn store<const FULL: bool>(out: &mut [f32], x: usize, lo: __m256, hi: __m256) {
        if FULL && let Some(dst) = out.get_mut(x..x + L) {
            // SAFETY: `dst` holds 16 f32.
            unsafe {
                _mm256_storeu_ps(dst.as_mut_ptr(), lo);
                _mm256_storeu_ps(dst.as_mut_ptr().add(H), hi);
            }
            return;
        }
        let rest = out.len().saturating_sub(x).min(L);
        let mut block = [0f32; L];
        // SAFETY: `block` holds 16 f32.
        unsafe {
            _mm256_storeu_ps(block.as_mut_ptr(), lo);
            _mm256_storeu_ps(block.as_mut_ptr().add(H), hi);
        }
        if let Some(dst) = out.get_mut(x..x + rest) {
            dst.copy_from_slice(&block[..rest]);
        }
    }

    /// `dst[x] = Σ_t taps[t] · ring[offsets[t] + x]`. `K`: the tap count, or 0 for
    /// `taps.len()`. The taps' registers and the rows' pointers are set up once per row.
    #[target_feature(enable = "avx2,fma,popcnt,lzcnt,bmi1")]
    pub(super) fn column_pass<const K: usize>(
        ring: &[f32],
        offsets: &[usize],
        taps: &[f32],
        dst: &mut [f32],
    ) {
        let n = dst.len();
        let k = if K > 0 { K } else { taps.len() };
        if !super::column_pass_fits(ring, offsets, taps, n, k) {
            return;
        }
        let row = |t: usize| ring.as_ptr().wrapping_add(offsets[t]);
        // SAFETY (both calls): every row offsets[t]..offsets[t] + n lies inside the ring
        // (checked above), and there are as many rows as taps.
        if K > 0 {
            let tv: [__m256; K] = core::array::from_fn(|t| _mm256_set1_ps(taps[t]));
            let rows: [*const f32; K] = core::array::from_fn(row);
            unsafe { column_rows::<K>(&tv, &rows, dst) }
        } else {
            let mut tv = [_mm256_setzero_ps(); super::MAX_KERNEL_SIZE];
            let mut rows = [ring.as_ptr(); super::MAX_KERNEL_SIZE];
            for t in 0..k {
                (tv[t], rows[t]) = (_mm256_set1_ps(taps[t]), row(t));
            }
            unsafe { column_rows::<0>(&tv[..k], &rows[..k], dst) }
        }
    }

    /// [`column_pass`] of two output rows at once: their windows are `offsets[..k]` and
    /// `offsets[1..]`, and each of the `k + 1` rows is loaded once for both. Each output
    /// takes the same additions and multiply-adds in the same order as [`column_pass`],
    /// so the values are its bits.
    #[target_feature(enable = "avx2,fma,popcnt,lzcnt,bmi1")]
    pub(super) fn column_pass2<const K: usize>(
        ring: &[f32],
        offsets: &[usize],
        taps: &[f32],
        dst0: &mut [f32],
        dst1: &mut [f32],
    ) {
        let n = dst0.len();
        let k = if K > 0 { K } else { taps.len() };
        let fits = dst1.len() == n
            && offsets.len() == k + 1
            && super::column_pass_fits(ring, &offsets[..k], taps, n, k)
            && super::column_pass_fits(ring, &offsets[1..], taps, n, k);
        if !fits || k > super::MAX_KERNEL_SIZE {
            return;
        }
        let mut tv = [_mm256_setzero_ps(); super::MAX_KERNEL_SIZE];
        let mut rows = [ring.as_ptr(); super::MAX_KERNEL_SIZE + 1];
        for t in 0..k {
            tv[t] = _mm256_set1_ps(taps[t]);
        }
        for (row, &o) in rows.iter_mut().zip(offsets) {
            *row = ring.as_ptr().wrapping_add(o);
        }
        let (tv, rows) = (&tv[..k], &rows[..k + 1]);
        let (p0, p1) = (dst0.as_mut_ptr(), dst1.as_mut_ptr());
        let mut x = 0;
        // SAFETY (every call below): lanes x..x + 8 (or those the mask admits, all below
        // n) of every row lie inside the ring (checked above), and of dst0 and dst1.
        unsafe {
            while x + L <= n {
                let a = column2_lanes::<true, K>(_mm256_setzero_si256(), tv, rows, x);
                let b = column2_lanes::<true, K>(_mm256_setzero_si256(), tv, rows, x + H);
                _mm256_storeu_ps(p0.add(x), a.0);
                _mm256_storeu_ps(p1.add(x), a.1);
                _mm256_storeu_ps(p0.add(x + H), b.0);
                _mm256_storeu_ps(p1.add(x + H), b.1);
                x += L;
            }
            while x < n {
                let m = first_lanes(n - x).0;
                let a = column2_lanes::<false, K>(m, tv, rows, x);
                _mm256_maskstore_ps(p0.add(x), m, a.0);
                _mm256_maskstore_ps(p1.add(x), m, a.1);
                x += H;
            }
        }
    }

    /// Eight lanes from `x` of the two column passes of [`column_pass2`]: `rows` holds
    /// `k + 1` rows, the first output's window `rows[..k]`, the second's `rows[1..]`.
    ///
    /// # Safety
    /// The lanes admitted by `m` (all 8 when `FULL`) from `x` must be readable from every
    /// one of `rows`.
    #[inline]
    #[target_feature(enable = "avx2,fma,popcnt,lzcnt,bmi1")]
    unsafe fn column2_lanes<const FULL: bool, const K: usize>(
        m: __m256i,
        tv: &[__m256],
        rows: &[*const f32],
        x: usize,
    ) -> (__m256, __m256) {
        let k = if K > 0 { K } else { tv.len() };
        // SAFETY: the caller guarantees the lanes are readable.
        let at = |t: usize| unsafe {
            if FULL {
                _mm256_loadu_ps(rows[t].wrapping_add(x))
            } else {
                _mm256_maskload_ps(rows[t].wrapping_add(x), m)
            }
        };
        let (mut a0, mut a1) = (_mm256_setzero_ps(), _mm256_setzero_ps());
        for (t, &tap) in tv.iter().enumerate().take(k / 2 + 1) {
            let (v0, v1) = if super::has_mirror_tap(t, k) {
                (
                    _mm256_add_ps(at(t), at(k - 1 - t)),
                    _mm256_add_ps(at(t + 1), at(k - t)),
                )
            } else {
                (at(t), at(t + 1))
            };
            a0 = _mm256_fmadd_ps(tap, v0, a0);
            a1 = _mm256_fmadd_ps(tap, v1, a1);
        }
        (a0, a1)
    }

    /// `B` blocks of 16 from `x`: `Σ_t tv[t] · rows[t][x + lane]`, each pair of equal taps
    /// taken once in the portable `mirrored_sum`'s order, the `2B` registers' chains
    /// interleaved (they are independent).
    ///
    /// # Safety
    /// The lanes admitted by `m` (all `16·B` when `FULL`) from `x` must be readable from
    /// every one of `rows`.
    #[inline]
    #[target_feature(enable = "avx2,fma,popcnt,lzcnt,bmi1")]
    unsafe fn column_blocks<const FULL: bool, const B: usize>(
        m: (__m256i, __m256i),
        tv: &[__m256],
        rows: &[*const f32],
        x: usize,
    ) -> [[__m256; 2]; B] {
        let mut acc = [[_mm256_setzero_ps(); 2]; B];
        let k = tv.len().min(rows.len());
        for (t, &tap) in tv.iter().enumerate().take(k / 2 + 1) {
            for (b, acc) in acc.iter_mut().enumerate() {
                let at = |t: usize| rows[t].wrapping_add(x + b * L);
                // SAFETY: the caller guarantees the lanes are readable.
                let (lo, hi) = unsafe { load_mirrored::<FULL>(m, at(t), at(k - 1 - t), t, k) };
                acc[0] = _mm256_fmadd_ps(tap, lo, acc[0]);
                acc[1] = _mm256_fmadd_ps(tap, hi, acc[1]);
            }
        }
        acc
    }

    /// [`load`] at `near` plus [`load`] at `far` for tap `t` of `k` (its mirror tap's
    /// samples), or `near` alone at the centre tap: the portable `mirrored_sum`.
    ///
    /// # Safety
    /// As for [`load`], at both pointers (`far` only read when the tap has a mirror).
    #[inline]
    #[target_feature(enable = "avx2,fma,popcnt,lzcnt,bmi1")]
    unsafe fn load_mirrored<const FULL: bool>(
        m: (__m256i, __m256i),
        near: *const f32,
        far: *const f32,
        t: usize,
        k: usize,
    ) -> (__m256, __m256) {
        // SAFETY: the caller's guarantee.
        unsafe {
            let (lo, hi) = load::<FULL>(m, near);
            if super::has_mirror_tap(t, k) {
                let (lo2, hi2) = load::<FULL>(m, far);
                (_mm256_add_ps(lo, lo2), _mm256_add_ps(hi, hi2))
            } else {
                (lo, hi)
            }
        }
    }

    /// `dst[x] = Σ_t tv[t] · rows[t][x]`, two blocks of 16 per step. `K`: the tap count,
    /// or 0 for `tv.len()`.
    ///
    /// # Safety
    /// Every pointer of `rows` must point at `dst.len()` readable f32.
    #[inline]
    #[target_feature(enable = "avx2,fma,popcnt,lzcnt,bmi1")]
    unsafe fn column_rows<const K: usize>(tv: &[__m256], rows: &[*const f32], dst: &mut [f32]) {
        let n = dst.len();
        let k = if K > 0 { K } else { tv.len() };
        let (Some(tv), Some(rows)) = (tv.get(..k), rows.get(..k)) else {
            return;
        };
        let all = first_lanes(L);
        let mut x = 0;
        while x + 2 * L <= n {
            // SAFETY: lanes x..x + 32 ≤ n of every row (the caller's guarantee).
            let [a, b] = unsafe { column_blocks::<true, 2>(all, tv, rows, x) };
            store::<true>(dst, x, a[0], a[1]);
            store::<true>(dst, x + L, b[0], b[1]);
            x += 2 * L;
        }
        if x + L <= n {
            // SAFETY: lanes x..x + 16 ≤ n of every row.
            let [a] = unsafe { column_blocks::<true, 1>(all, tv, rows, x) };
            store::<true>(dst, x, a[0], a[1]);
            x += L;
        }
        if x < n {
            // SAFETY: the masks admit lanes below n only.
            let [a] = unsafe { column_blocks::<false, 1>(first_lanes(n - x), tv, rows, x) };
            store::<false>(dst, x, a[0], a[1]);
        }
    }

    /// The row pass over the column-pass row(s) and the write-back of one output row:
    /// paper mode (`NORMALIZED` false: the filtered `padded_a`) or normalised (`a / b`).
    /// A block without a pixel to write back is 0 without being filtered.
    #[target_feature(enable = "avx2,fma,popcnt,lzcnt,bmi1")]
    pub(super) fn row_pass<const NORMALIZED: bool, const K: usize>(
        padded_a: &[f32],
        padded_b: &[f32],
        taps: &[f32],
        px: &RowPixels<'_>,
        out: &mut [f32],
    ) -> RowResult {
        let n = out.len();
        let k = if K > 0 { K } else { taps.len() };
        let short = |row: &[f32]| row.len() + 1 < n + k;
        if taps.len() != k
            || k == 0
            || short(padded_a)
            || short(padded_b)
            || px.masks.len() < 2 * n.div_ceil(L)
        {
            out.fill(0.0);
            return RowResult {
                filled: 0,
                extent: None,
            };
        }
        let c = RowConsts {
            fill: if px.fill { u16::MAX } else { 0 },
            min_weight: _mm256_set1_ps(px.min_weight),
        };
        let rows = (padded_a.as_ptr(), padded_b.as_ptr());
        // SAFETY (both calls): the padded rows hold n + k - 1 values and the masks two
        // per block of out (checked above).
        let filled = if K > 0 {
            let tv: [__m256; K] = core::array::from_fn(|t| _mm256_set1_ps(taps[t]));
            unsafe { row_blocks::<NORMALIZED, K>(&tv, rows, px.masks, &c, out) }
        } else {
            let mut tv = [_mm256_setzero_ps(); super::MAX_KERNEL_SIZE];
            for (v, &t) in tv.iter_mut().zip(taps) {
                *v = _mm256_set1_ps(t);
            }
            unsafe { row_blocks::<NORMALIZED, 0>(&tv[..k], rows, px.masks, &c, out) }
        };
        RowResult {
            filled,
            extent: extent(out),
        }
    }

    struct RowConsts {
        fill: u16,
        min_weight: __m256,
    }

    /// The blocks of [`row_pass`], two per step where both have pixels to write back;
    /// returns the holes filled. `K`: the tap count, or 0 for `tv.len()`.
    ///
    /// # Safety
    /// Both `rows` must point at `out.len() + k - 1` readable f32 (`k` taps), and
    /// `masks` must hold two entries per block of 16 of `out`.
    #[inline]
    #[target_feature(enable = "avx2,fma,popcnt,lzcnt,bmi1")]
    unsafe fn row_blocks<const NORMALIZED: bool, const K: usize>(
        tv: &[__m256],
        rows: (*const f32, *const f32),
        masks: &[u16],
        c: &RowConsts,
        out: &mut [f32],
    ) -> u32 {
        let n = out.len();
        let k = if K > 0 { K } else { tv.len() };
        let Some(tv) = tv.get(..k) else {
            return 0;
        };
        let whole = n / L;
        let Some(whole_masks) = masks.get(..2 * whole) else {
            return 0;
        };
        let all = first_lanes(L);
        let mut filled = 0u32;
        // The selection's masks of a block: subject with a reading, holes to fill.
        let block_masks = |m: &[u16]| (m[0], m[1] & c.fill);
        let base = out.as_mut_ptr();
        // One whole block from x.
        let one = |x: usize, masks: (u16, u16), filled: &mut u32| {
            let o = base.wrapping_add(x);
            let v = if masks.0 | masks.1 == 0 {
                [_mm256_setzero_ps(); 2]
            } else {
                // SAFETY: lanes x + t .. x + t + 16 ≤ n + k - 1 lie inside both rows for
                // every tap t (the caller's guarantee; a whole block, x + 16 ≤ n).
                let [a] = unsafe { filter_blocks::<true, NORMALIZED, 1>(all, tv, rows, x) };
                write_back::<NORMALIZED>(a, masks, c, filled)
            };
            // SAFETY: x + 16 ≤ n.
            unsafe {
                _mm256_storeu_ps(o, v[0]);
                _mm256_storeu_ps(o.add(H), v[1]);
            }
        };
        let mut x = 0;
        let mut pairs = whole_masks.chunks_exact(4);
        for m in pairs.by_ref() {
            let (m0, m1) = (block_masks(&m[..2]), block_masks(&m[2..]));
            if m0.0 | m0.1 != 0 && m1.0 | m1.1 != 0 {
                // SAFETY: as in `one`, for the two whole blocks from x (x + 32 ≤ n).
                let [a, b] = unsafe { filter_blocks::<true, NORMALIZED, 2>(all, tv, rows, x) };
                let (v0, v1) = (
                    write_back::<NORMALIZED>(a, m0, c, &mut filled),
                    write_back::<NORMALIZED>(b, m1, c, &mut filled),
                );
                let o = base.wrapping_add(x);
                // SAFETY: x + 32 ≤ n.
                unsafe {
                    _mm256_storeu_ps(o, v0[0]);
                    _mm256_storeu_ps(o.add(H), v0[1]);
                    _mm256_storeu_ps(o.add(L), v1[0]);
                    _mm256_storeu_ps(o.add(L + H), v1[1]);
                }
            } else {
                one(x, m0, &mut filled);
                one(x + L, m1, &mut filled);
            }
            x += 2 * L;
        }
        if let [w, h] = *pairs.remainder() {
            one(x, (w, h & c.fill), &mut filled);
            x += L;
        }
        if let (true, Some(m)) = (x < n, masks.get(2 * whole..2 * whole + 2)) {
            // SAFETY: the masks admit lanes below n only, which lie inside both rows.
            let [a] =
                unsafe { filter_blocks::<false, NORMALIZED, 1>(first_lanes(n - x), tv, rows, x) };
            let v = write_back::<NORMALIZED>(a, block_masks(m), c, &mut filled);
            store::<false>(out, x, v[0], v[1]);
        }
        filled
    }

    /// `B` blocks of 16 from `x` of the row pass: for each, `[a_lo, a_hi, b_lo, b_hi]`,
    /// `Σ_t tv[t] · rows.0[x + lane + t]` (and the same of `rows.1` when `NORMALIZED`),
    /// each pair of equal taps taken once in the portable `mirrored_sum`'s order, the
    /// chains of the blocks interleaved.
    ///
    /// # Safety
    /// The lanes admitted by `m` (all `16·B` when `FULL`) from `x + t` must be readable
    /// from both rows for every tap `t`.
    #[inline]
    #[target_feature(enable = "avx2,fma,popcnt,lzcnt,bmi1")]
    unsafe fn filter_blocks<const FULL: bool, const NORMALIZED: bool, const B: usize>(
        m: (__m256i, __m256i),
        tv: &[__m256],
        rows: (*const f32, *const f32),
        x: usize,
    ) -> [[__m256; 4]; B] {
        let mut acc = [[_mm256_setzero_ps(); 4]; B];
        let k = tv.len();
        for (t, &tap) in tv.iter().enumerate().take(k / 2 + 1) {
            for (b, acc) in acc.iter_mut().enumerate() {
                let (near, far) = (x + b * L + t, x + b * L + k - 1 - t);
                let (row_a, row_b) = rows;
                // SAFETY: the caller guarantees the lanes lie inside the rows.
                let (lo, hi) = unsafe {
                    load_mirrored::<FULL>(
                        m,
                        row_a.wrapping_add(near),
                        row_a.wrapping_add(far),
                        t,
                        k,
                    )
                };
                acc[0] = _mm256_fmadd_ps(tap, lo, acc[0]);
                acc[1] = _mm256_fmadd_ps(tap, hi, acc[1]);
                if NORMALIZED {
                    // SAFETY: as above.
                    let (lo, hi) = unsafe {
                        load_mirrored::<FULL>(
                            m,
                            row_b.wrapping_add(near),
                            row_b.wrapping_add(far),
                            t,
                            k,
                        )
                    };
                    acc[2] = _mm256_fmadd_ps(tap, lo, acc[2]);
                    acc[3] = _mm256_fmadd_ps(tap, hi, acc[3]);
                }
            }
        }
        acc
    }

    /// The write-back of one block's filtered values `[a_lo, a_hi, b_lo, b_hi]` by the
    /// selection's masks `(with_reading, holes)` (holes only when filling): the paper
    /// mode's `a`, or the normalised `a / b`, where the pixel is kept, else 0. Adds the
    /// holes given a (positive) depth to `filled`.
    #[inline]
    #[target_feature(enable = "avx2,fma,popcnt,lzcnt,bmi1")]
    fn write_back<const NORMALIZED: bool>(
        [a_lo, a_hi, b_lo, b_hi]: [__m256; 4],
        (with_reading, holes): (u16, u16),
        c: &RowConsts,
        filled: &mut u32,
    ) -> [__m256; 2] {
        let zero = _mm256_setzero_ps();
        let o = if NORMALIZED {
            let (q_lo, q_hi) = (_mm256_div_ps(a_lo, b_lo), _mm256_div_ps(a_hi, b_hi));
            if with_reading == u16::MAX {
                // Every pixel has a reading (the interior of the subject).
                [q_lo, q_hi]
            } else {
                let (mut keep_lo, mut keep_hi) = lane_masks(with_reading);
                if holes != 0 {
                    // Fill a hole only where enough of the kernel's weight is on the subject.
                    let (h_lo, h_hi) = lane_masks(holes);
                    let fillable = |h: __m256, b: __m256| {
                        _mm256_and_ps(
                            h,
                            _mm256_and_ps(
                                _mm256_cmp_ps::<_CMP_GE_OQ>(b, c.min_weight),
                                _mm256_cmp_ps::<_CMP_GT_OQ>(b, zero),
                            ),
                        )
                    };
                    keep_lo = _mm256_or_ps(keep_lo, fillable(h_lo, b_lo));
                    keep_hi = _mm256_or_ps(keep_hi, fillable(h_hi, b_hi));
                }
                [_mm256_and_ps(keep_lo, q_lo), _mm256_and_ps(keep_hi, q_hi)]
            }
        } else if with_reading | holes == u16::MAX {
            [a_lo, a_hi]
        } else {
            let (keep_lo, keep_hi) = lane_masks(with_reading | holes);
            [_mm256_and_ps(keep_lo, a_lo), _mm256_and_ps(keep_hi, a_hi)]
        };
        if holes != 0 {
            *filled += (holes & positive(o[0], o[1])).count_ones();
        }
        o
    }

    /// First and last positive value of `out`, scanning 16 at a time from either end
    /// (a row pass's span starts and ends at the subject's labels, so usually the first
    /// block from each side holds them).
    #[target_feature(enable = "avx2,fma,popcnt,lzcnt,bmi1")]
    fn extent(out: &[f32]) -> Option<(usize, usize)> {
        let n = out.len();
        // Which of the (up to) 16 values from x are positive.
        let bits = |x: usize| -> u16 {
            if x + L <= n {
                // SAFETY: out[x..x + 16] lies inside `out`.
                let (lo, hi) = unsafe {
                    let p = out.as_ptr().add(x);
                    (_mm256_loadu_ps(p), _mm256_loadu_ps(p.add(H)))
                };
                positive(lo, hi)
            } else {
                (out[x.min(n)..].iter().enumerate())
                    .fold(0, |m, (i, &o)| m | u16::from(o > 0.0) << i)
            }
        };
        let mut x = 0;
        let first = loop {
            if x >= n {
                return None;
            }
            let p = bits(x);
            if p != 0 {
                break x + p.trailing_zeros() as usize;
            }
            x += L;
        };
        // The last block starts at a multiple of 16, so the blocks line up with the first.
        let mut x = (n - 1) / L * L;
        loop {
            let p = bits(x);
            if p != 0 {
                return Some((first, x + L - 1 - p.leading_zeros() as usize));
            }
            if x < L {
                return Some((first, first));
            }
            x -= L;
        }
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
/// count and sum of its pixels with a reading, over rows `v_begin..v_end`. Records each
/// row's first and last column with the subject's label in `extents` (one per row).
fn subject_stats(
    input: &DepthInput<'_>,
    v_begin: usize,
    v_end: usize,
    simd: Simd,
    extents: &mut [Option<(usize, usize)>],
) -> SubjectStats {
    match simd {
        Simd::Baseline => subject_stats_generic(input, v_begin, v_end, extents),
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Simd::Avx2Fma` is only chosen after `is_x86_feature_detected!`
        // confirmed AVX2, FMA, POPCNT, LZCNT and BMI1 on this CPU.
        Simd::Avx2Fma => unsafe { subject_stats_avx2(input, v_begin, v_end, extents) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Simd::Avx512` is only chosen after `is_x86_feature_detected!`
        // confirmed AVX-512 F/BW/VL, AVX2, FMA, POPCNT, LZCNT and BMI1 on this CPU.
        Simd::Avx512 => unsafe { subject_stats_avx512(input, v_begin, v_end, extents) },
    }
}

impl SubjectStats {
    /// Adds row `v`, whose subject labels span `first..=last`, with `count` readings
    /// summing to `sum`.
    #[inline(always)]
    fn add_row(&mut self, v: usize, first: usize, last: usize, count: u64, sum: u64) {
        self.count += count;
        self.sum += sum;
        self.u_min = self.u_min.min(first);
        self.u_max = self.u_max.max(last);
        self.v_min = self.v_min.min(v);
        self.v_max = self.v_max.max(v);
    }
}

/// Subject statistics with intrinsics for AVX2: 32 labels per step for the extent, 16
/// pixels per step for the count and sum.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,popcnt,lzcnt,bmi1")]
fn subject_stats_avx2(
    input: &DepthInput<'_>,
    v_begin: usize,
    v_end: usize,
    extents: &mut [Option<(usize, usize)>],
) -> SubjectStats {
    let w = input.width;
    let mut st = SubjectStats::EMPTY;
    for (v, extent) in (v_begin..v_end).zip(extents.iter_mut()) {
        *extent = None;
        let (Some(labels), Some(depth)) = (
            input.labels.get(v * w..(v + 1) * w),
            input.depth.get(v * w..(v + 1) * w),
        ) else {
            break;
        };
        let Some((first, last)) = avx2::label_extent(labels, input.subject) else {
            continue;
        };
        *extent = Some((first, last));
        let (count, sum) =
            avx2::count_and_sum(&labels[first..=last], &depth[first..=last], input.subject);
        st.add_row(v, first, last, count, sum);
    }
    st
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,avx512f,avx512bw,avx512vl,popcnt,lzcnt,bmi1")]
fn subject_stats_avx512(
    input: &DepthInput<'_>,
    v_begin: usize,
    v_end: usize,
    extents: &mut [Option<(usize, usize)>],
) -> SubjectStats {
    let w = input.width;
    let mut st = SubjectStats::EMPTY;
    for (v, extent) in (v_begin..v_end).zip(extents.iter_mut()) {
        *extent = None;
        let (Some(labels), Some(depth)) = (
            input.labels.get(v * w..(v + 1) * w),
            input.depth.get(v * w..(v + 1) * w),
        ) else {
            break;
        };
        let Some((first, last)) = avx512::label_extent(labels, input.subject) else {
            continue;
        };
        *extent = Some((first, last));
        let (count, sum) =
            avx512::count_and_sum(&labels[first..=last], &depth[first..=last], input.subject);
        st.add_row(v, first, last, count, sum);
    }
    st
}

#[inline(always)]
fn subject_stats_generic(
    input: &DepthInput<'_>,
    v_begin: usize,
    v_end: usize,
    extents: &mut [Option<(usize, usize)>],
) -> SubjectStats {
    let w = input.width;
    let s = input.subject;
    let mut st = SubjectStats::EMPTY;
    for (v, extent) in (v_begin..v_end).zip(extents.iter_mut()) {
        *extent = None;
        let labels = &input.labels[v * w..(v + 1) * w];
        let Some(first) = find_first(labels, s) else {
            continue;
        };
        let last = find_last(labels, s).unwrap_or(first);
        *extent = Some((first, last));
        let depth = &input.depth[v * w + first..=v * w + last];
        // u32 lanes vectorise; a row of ≤ 65 536 pixels of u16 cannot overflow them.
        let (mut count, mut sum) = (0u32, 0u32);
        for (&l, &d) in labels[first..=last].iter().zip(depth) {
            let on = u32::from((l == s) & (d != 0));
            count += on;
            sum = sum.wrapping_add(u32::from(d) * on);
        }
        st.add_row(v, first, last, u64::from(count), u64::from(sum));
    }
    st
}

fn subject_stats_parallel(
    input: &DepthInput<'_>,
    simd: Simd,
    extents: &mut [Option<(usize, usize)>],
) -> SubjectStats {
    let h = input.height;
    let mid = h / 2;
    let (top, bottom) = extents.split_at_mut(mid.min(extents.len()));
    let (a, b) = rayon::join(
        || subject_stats(input, 0, mid, simd, top),
        || subject_stats(input, mid, h, simd, bottom),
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
pub(crate) mod tests;
