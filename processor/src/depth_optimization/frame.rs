//! The types the filter's parts share: the input frame, the subject's box, and what
//! passes 2 and 3 read (one frame and what pass 1 found) and write (the box's rows).
//! They live here, below the passes, so that the passes and the dispatcher depend on
//! this module and on the kernels, and on nothing else of the filter.

use super::kernels::KernelSet;
use super::settings::{FilterMode, FilterSettings};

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

/// What passes 2 and 3 need of one frame: the frame, what pass 1 found in it, the kernel
/// and the settings.
pub(super) struct FilterFrame<'a, 'b> {
    pub input: &'a DepthInput<'b>,
    /// The subject's label box: the passes cover it alone.
    pub roi: PixelRect,
    /// The kernel's radius (`taps.len() = 2r + 1`).
    pub r: usize,
    /// The subject's mean depth: the paper mode's background.
    pub mean_mm: f32,
    pub normalized: bool,
    pub taps: &'a [f32],
    pub set: KernelSet,
    pub settings: &'a FilterSettings,
    /// Per image row: the first and last column with the subject's label, if any.
    pub label_extent: &'a [Option<(usize, usize)>],
}

impl<'a, 'b> FilterFrame<'a, 'b> {
    pub(super) fn new(
        input: &'a DepthInput<'b>,
        roi: PixelRect,
        mean_mm: f32,
        taps: &'a [f32],
        set: KernelSet,
        settings: &'a FilterSettings,
        label_extent: &'a [Option<(usize, usize)>],
    ) -> Self {
        Self {
            input,
            roi,
            r: taps.len() / 2,
            mean_mm,
            normalized: settings.mode == FilterMode::Normalized,
            taps,
            set,
            settings,
            label_extent,
        }
    }

    /// Background value of the first plane: the mean (paper) or no weight (normalised).
    /// The second plane's background (normalised mode only) is 0.
    pub(super) fn background_a(&self) -> f32 {
        if self.normalized { 0.0 } else { self.mean_mm }
    }

    /// Rows the vertical pass reads: the box's and `r` either side.
    pub(super) fn tmp_rows(&self) -> usize {
        self.roi.height + 2 * self.r
    }

    /// The label extents of the box's rows, in image columns.
    pub(super) fn roi_extents(&self) -> &'a [Option<(usize, usize)>] {
        &self.label_extent[self.roi.v0..self.roi.v0 + self.roi.height]
    }
}

/// Where passes 2 and 3 write one frame's result, for the box's rows.
pub(super) struct OutputRows<'a> {
    /// ROI-local, row-major, mm; 0 = not a subject pixel.
    pub depth_mm: &'a mut [f32],
    /// Per ROI row: first and last subject column (image coordinates); `first > last`
    /// when the row has none.
    pub first_u: &'a mut [u32],
    pub last_u: &'a mut [u32],
}

/// Grows or shrinks a scratch buffer; once it has reached a frame's size this never
/// allocates again.
pub(super) fn resize<T: Copy + Default>(buf: &mut Vec<T>, len: usize) {
    buf.resize(len, T::default());
}
