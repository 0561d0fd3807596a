//! Pass 1 of Alg. 1: the bounding box of the subject's labels, the count and sum of its
//! depth readings (hence the mean the paper mode gives the background) and each row's
//! label extent, which the later passes use to skip what lies outside the subject.

use super::frame::{DepthInput, PixelRect};
use super::kernels::{KernelSet, Kernels, WithKernels};

#[derive(Clone, Copy, Debug)]
pub(super) struct SubjectStats {
    pub count: u64,
    pub sum: u64,
    pub u_min: usize,
    pub u_max: usize,
    pub v_min: usize,
    pub v_max: usize,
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

    /// The box of the subject's labels; only meaningful when some row had the label.
    pub(super) fn roi(&self) -> PixelRect {
        PixelRect {
            u0: self.u_min,
            v0: self.v_min,
            width: self.u_max - self.u_min + 1,
            height: self.v_max - self.v_min + 1,
        }
    }

    /// The mean depth of the readings in mm (summed in f64 first: a frame's sum of u16
    /// exceeds f32's exact integers).
    pub(super) fn mean_mm(&self, depth_unit_mm: f32) -> f32 {
        let mean_units = self.sum as f64 / self.count as f64;
        (mean_units * f64::from(depth_unit_mm)) as f32
    }
}

/// Bounding box of the subject's labels (holes included, so they can be filled) and the
/// count and sum of its pixels with a reading, over rows `v_begin..v_end`. Records each
/// row's first and last column with the subject's label in `extents` (one per row).
pub(super) fn subject_stats(
    input: &DepthInput<'_>,
    v_begin: usize,
    v_end: usize,
    set: KernelSet,
    extents: &mut [Option<(usize, usize)>],
) -> SubjectStats {
    set.run(StatsRows {
        input,
        v_begin,
        v_end,
        extents,
    })
}

/// [`subject_stats`] of the top and the bottom half of the frame on two of rayon's threads.
pub(super) fn subject_stats_parallel(
    input: &DepthInput<'_>,
    set: KernelSet,
    extents: &mut [Option<(usize, usize)>],
) -> SubjectStats {
    let h = input.height;
    let mid = h / 2;
    let (top, bottom) = extents.split_at_mut(mid.min(extents.len()));
    let (a, b) = rayon::join(
        || subject_stats(input, 0, mid, set, top),
        || subject_stats(input, mid, h, set, bottom),
    );
    a.merge(b)
}

/// The rows of [`subject_stats`], written once for every kernel set.
struct StatsRows<'a, 'b, 'e> {
    input: &'a DepthInput<'b>,
    v_begin: usize,
    v_end: usize,
    extents: &'e mut [Option<(usize, usize)>],
}

impl WithKernels for StatsRows<'_, '_, '_> {
    type Output = SubjectStats;

    #[inline(always)]
    fn run<R: Kernels>(self) -> SubjectStats {
        let input = self.input;
        let w = input.width;
        let mut st = SubjectStats::EMPTY;
        for (v, extent) in (self.v_begin..self.v_end).zip(self.extents.iter_mut()) {
            *extent = None;
            let (Some(labels), Some(depth)) = (
                input.labels.get(v * w..(v + 1) * w),
                input.depth.get(v * w..(v + 1) * w),
            ) else {
                break;
            };
            let Some((first, last)) = R::label_extent(labels, input.subject) else {
                continue;
            };
            *extent = Some((first, last));
            let (count, sum) =
                R::count_and_sum(&labels[first..=last], &depth[first..=last], input.subject);
            st.add_row(v, first, last, count, sum);
        }
        st
    }
}
