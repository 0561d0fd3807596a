//! Passes 2 and 3 single-threaded: the whole filter as one fused stream (see
//! `BENCHMARKS.md`), vertical pass first.
//!
//! Each ROI row is selected once (u16 depth and u8 label → f32 mm, or the background
//! value) straight into a ring of `size + 1` rows, each padded with `r` background columns
//! on both sides; as soon as the windows of two output rows are in the ring, their column
//! passes go into two padded rows in one pass over the ring rows they read, and the row
//! pass over each is computed block by block together with the write-back at subject
//! pixels, the hole count and the row's extent. Each pass covers only the blocks around
//! the rows' label extents (see the module documentation of `depth_optimization`).
//! Everything stays in L1 or L2: no frame-sized plane, no copied rows, one conversion per
//! pixel.
//!
//! The loop is written once, generic over the kernel set ([`Kernels`]); the kernel set
//! runs it inside a function compiled for its instruction set (`KernelSet::run`).

use super::frame::{FilterFrame, OutputRows, resize};
#[cfg(test)]
use super::kernels::Portable;
use super::kernels::{Kernels, LANES, MAX_KERNEL_SIZE, RowPixels, WithKernels};

/// f32 values in one 64-byte cache line.
const LINE_F32: usize = 16;

/// The filter's scratch, reused frame after frame: the ring of selected rows (this
/// module) or the frame-sized planes of the rayon variant (`planes.rs`; one process
/// rarely uses both, so they share `a` and `b`), the column-pass rows and the
/// selection's masks.
#[derive(Clone, Debug, Default)]
pub(super) struct Scratch {
    /// First plane: depth (paper: or the background) in mm; normalised: depth · mask.
    a: Vec<f32>,
    /// Second plane (normalised mode only): the mask.
    b: Vec<f32>,
    /// The column-pass rows of the two output rows of a pair, of the first plane.
    col_a: [Vec<f32>; 2],
    /// The same of the second plane.
    col_b: [Vec<f32>; 2],
    /// Per ring row and block of 16 pixels: subject with a reading, and holes (the AVX2
    /// and AVX-512 kernels).
    masks: Vec<u16>,
}

impl Scratch {
    /// Reserves the buffers for frames of up to `pixels` pixels and rows of up to
    /// `max_width`, so the first frames do not allocate either.
    pub(super) fn reserve(&mut self, max_width: usize, pixels: usize, kernel_size: usize) {
        let rows = pixels / max_width.max(1) + kernel_size;
        for buf in [&mut self.a, &mut self.b] {
            buf.reserve(rows * max_width);
        }
        for buf in self.col_a.iter_mut().chain(&mut self.col_b) {
            buf.reserve(column_row_len(max_width, kernel_size / 2));
        }
        self.masks
            .reserve((kernel_size + 1) * 2 * max_width.div_ceil(LANES));
    }

    /// The two planes, for the rayon variant.
    pub(super) fn planes(&mut self) -> (&mut Vec<f32>, &mut Vec<f32>) {
        (&mut self.a, &mut self.b)
    }

    /// Passes 2 and 3 of `frame` into `out` on the frame's kernel set. Returns the number
    /// of holes filled.
    pub(super) fn filter(&mut self, frame: &FilterFrame<'_, '_>, out: OutputRows<'_>) -> u32 {
        frame.set.run(Streaming {
            scratch: self,
            frame,
            out,
        })
    }

    /// [`Scratch::filter`] with the portable kernels using fused multiply-adds
    /// (`f32::mul_add`, whatever the CPU), whose results the AVX2 kernels reproduce bit
    /// for bit.
    #[cfg(test)]
    pub(super) fn filter_portable_fma(
        &mut self,
        frame: &FilterFrame<'_, '_>,
        out: OutputRows<'_>,
    ) -> u32 {
        Streaming {
            scratch: self,
            frame,
            out,
        }
        .run::<Portable<true>>()
    }
}

/// One frame's streamed passes, generic over the kernel set.
struct Streaming<'s, 'f, 'a, 'b, 'o> {
    scratch: &'s mut Scratch,
    frame: &'f FilterFrame<'a, 'b>,
    out: OutputRows<'o>,
}

impl WithKernels for Streaming<'_, '_, '_, '_, '_> {
    type Output = u32;

    /// The common kernel sizes with their tap count known at compile time (loops over
    /// the taps unrolled, taps in registers); any other size with a loop.
    #[inline(always)]
    fn run<R: Kernels>(mut self) -> u32 {
        let (scratch, frame, out) = (&mut *self.scratch, self.frame, &mut self.out);
        match frame.taps.len() {
            3 => scratch.stream::<R, 3>(frame, out),
            5 => scratch.stream::<R, 5>(frame, out),
            7 => scratch.stream::<R, 7>(frame, out),
            _ => scratch.stream::<R, 0>(frame, out),
        }
    }
}

/// Where one frame's rows sit in the scratch buffers.
struct Layout {
    /// Ring rows: one more than the kernel's size.
    slots: usize,
    /// Ring row stride: the padded row, in whole cache lines.
    pw: usize,
    /// The first interior value of ring slot 0 of each plane.
    ring_a: usize,
    ring_b: usize,
    /// The first interior value of each column-pass row.
    col_a: [usize; 2],
    col_b: [usize; 2],
    /// Masks per ring row.
    mask_stride: usize,
}

impl Layout {
    /// Ring slot `slot + 1`, kept by counting rather than dividing.
    #[inline(always)]
    fn next(&self, slot: usize) -> usize {
        if slot + 1 == self.slots { 0 } else { slot + 1 }
    }
}

/// The output rows whose windows are complete: `count` (1 or 2) rows from `first`, the
/// first's window starting at ring slot `window`.
struct Pair {
    first: usize,
    count: usize,
    window: usize,
}

impl Scratch {
    /// `K` is the tap count, or 0 for "as many as the kernel has".
    ///
    /// The ring holds one row more than a window (`size + 1` slots), so that the output
    /// rows are filtered two at a time: once ring row `i + 1 + 2r` is selected, the
    /// windows of output rows `i` and `i + 1` are both in the ring, and one column pass
    /// over their `size + 1` rows gives both ([`Kernels::column_pass2`]: the rows they
    /// share are read once, and the loop runs once for the two).
    #[inline(always)]
    fn stream<R: Kernels, const K: usize>(
        &mut self,
        frame: &FilterFrame<'_, '_>,
        out: &mut OutputRows<'_>,
    ) -> u32 {
        let size = 2 * frame.r + 1;
        let layout = self.layout(frame);
        let mut filled = 0;
        // Ring row j's slot (j mod slots).
        let mut ring_slot = 0;
        for j in 0..frame.tmp_rows() {
            // Ring row j is image row roi.v0 + j - r; rows outside the box are background.
            let slot = ring_slot;
            ring_slot = layout.next(ring_slot);
            self.select_ring_row::<R>(frame, &layout, j, slot);
            // Output row i's window is ring rows i..=i + 2r: it is complete now.
            let Some(i) = (j + 1).checked_sub(size) else {
                continue;
            };
            // The pair (i − 1, i) once i is odd; the last row alone when it is even.
            let pair = if i % 2 == 1 {
                // Ring row i − 1 = j − size sits in the slot after j's.
                Pair {
                    first: i - 1,
                    count: 2,
                    window: ring_slot,
                }
            } else if i + 1 == frame.roi.height {
                // Ring row i = j + 1 − size, two slots after j's.
                Pair {
                    first: i,
                    count: 1,
                    window: layout.next(ring_slot),
                }
            } else {
                continue;
            };
            self.column_passes::<R, K>(frame, &layout, &pair);
            for q in 0..pair.count {
                filled += self.row_pass::<R, K>(frame, &layout, &pair, q, out);
            }
        }
        filled
    }

    /// Sizes the buffers for `frame` and pads every ring row and column-pass row with the
    /// background. Each ring row's interior starts on a 64-byte line (a row stride of
    /// whole lines, the first interior placed by the buffer's address), so the vertical
    /// pass's loads and stores never split across two cache lines.
    #[inline(always)]
    fn layout(&mut self, frame: &FilterFrame<'_, '_>) -> Layout {
        let (w, r, normalized) = (frame.roi.width, frame.r, frame.normalized);
        let slots = 2 * r + 2;
        let pw = (w + 2 * r).next_multiple_of(LINE_F32);
        let ring_len = slots * pw + r + LINE_F32;
        let col_len = column_row_len(w, r);
        resize(&mut self.a, ring_len);
        resize(&mut self.b, if normalized { ring_len } else { 0 });
        // The column-pass rows: the first and the second output row of a pair.
        let col_b_len = if normalized { col_len } else { 0 };
        for buf in &mut self.col_a {
            resize(buf, col_len);
        }
        for buf in &mut self.col_b {
            resize(buf, col_b_len);
        }
        // The selection's masks, one row of them per ring row.
        let mask_stride = 2 * w.div_ceil(LANES);
        resize(&mut self.masks, slots * mask_stride);
        let start = |buf: &Vec<f32>| aligned_start(buf, r);
        let layout = Layout {
            slots,
            pw,
            ring_a: start(&self.a),
            ring_b: start(&self.b),
            col_a: [start(&self.col_a[0]), start(&self.col_a[1])],
            col_b: [start(&self.col_b[0]), start(&self.col_b[1])],
            mask_stride,
        };
        // The padding columns of every ring row and of the column-pass rows: background.
        let background_a = frame.background_a();
        for k in 0..slots {
            pad(&mut self.a, layout.ring_a + k * pw, w, r, background_a);
        }
        for (buf, &start) in self.col_a.iter_mut().zip(&layout.col_a) {
            pad(buf, start, w, r, background_a);
        }
        if normalized {
            for k in 0..slots {
                pad(&mut self.b, layout.ring_b + k * pw, w, r, 0.0);
            }
            for (buf, &start) in self.col_b.iter_mut().zip(&layout.col_b) {
                pad(buf, start, w, r, 0.0);
            }
        }
        layout
    }

    /// Selects ring row `j` (image row `roi.v0 + j - r`) into ring slot `slot`: over the
    /// columns the column passes of the output rows within `r` of it read (the blocks of
    /// 16 around their label extents widened by `r`), or all background outside the box.
    #[inline(always)]
    fn select_ring_row<R: Kernels>(
        &mut self,
        frame: &FilterFrame<'_, '_>,
        layout: &Layout,
        j: usize,
        slot: usize,
    ) {
        let (roi, r, w) = (frame.roi, frame.r, frame.roi.width);
        let (slot_a, slot_b) = (
            slot * layout.pw + layout.ring_a,
            slot * layout.pw + layout.ring_b,
        );
        if !(j >= r && j < r + roi.height) {
            self.a[slot_a..slot_a + w].fill(frame.background_a());
            if frame.normalized {
                self.b[slot_b..slot_b + w].fill(0.0);
            }
            return;
        }
        // The columns the output rows within r of this row read from it.
        let rows = &frame.roi_extents()[(j - r).saturating_sub(r)..(j + 1).min(roi.height)];
        let (lo, hi) = rows.iter().fold((usize::MAX, 0), |(lo, hi), e| match e {
            Some((f, l)) => (lo.min(*f), hi.max(*l)),
            None => (lo, hi),
        });
        if lo > hi {
            return;
        }
        let (lo, hi) = (lo - roi.u0, hi - roi.u0);
        let (c0, c1) = block_span(lo.saturating_sub(r), (hi + r).min(w - 1), w);
        let input = frame.input;
        let (s, unit) = (input.subject, input.depth_unit_mm);
        let start = (roi.v0 + j - r) * input.width + roi.u0;
        let labels = &input.labels[start + c0..start + c1];
        let depth = &input.depth[start + c0..start + c1];
        let stride = layout.mask_stride;
        let masks = &mut self.masks[slot * stride..][..stride][2 * (c0 / LANES)..];
        let a = &mut self.a[slot_a + c0..slot_a + c1];
        if frame.normalized {
            let b = &mut self.b[slot_b + c0..slot_b + c1];
            R::select_normalized(labels, depth, s, unit, a, b, masks);
        } else {
            R::select_paper(labels, depth, s, unit, frame.background_a(), a, masks);
        }
    }

    /// The column passes of `pair` into the column-pass rows, over the column span both
    /// rows need (a row without subject needs none).
    #[inline(always)]
    fn column_passes<R: Kernels, const K: usize>(
        &mut self,
        frame: &FilterFrame<'_, '_>,
        layout: &Layout,
        pair: &Pair,
    ) {
        let (w, size, taps) = (frame.roi.width, 2 * frame.r + 1, frame.taps);
        let spans = [
            column_span(frame, pair.first),
            if pair.count == 2 {
                column_span(frame, pair.first + 1)
            } else {
                None
            },
        ];
        let (c0, c1) = spans
            .iter()
            .flatten()
            .fold((w, 0), |(c0, c1), &(a, b)| (c0.min(a), c1.max(b)));
        if c0 >= c1 {
            return;
        }
        // Where each row of the pair's windows starts in the rings.
        let mut offsets_a = [0usize; MAX_KERNEL_SIZE + 1];
        let mut offsets_b = [0usize; MAX_KERNEL_SIZE + 1];
        let mut slot = pair.window;
        for (a, b) in offsets_a[..size + 1]
            .iter_mut()
            .zip(&mut offsets_b[..size + 1])
        {
            *a = slot * layout.pw + layout.ring_a + c0;
            *b = slot * layout.pw + layout.ring_b + c0;
            slot = layout.next(slot);
        }
        let ([col_a0, col_a1], [col_b0, col_b1]) = (&mut self.col_a, &mut self.col_b);
        let (a0, b0) = (layout.col_a[0], layout.col_b[0]);
        let (a1, b1) = (layout.col_a[1], layout.col_b[1]);
        if pair.count == 2 {
            R::column_pass2::<K>(
                &self.a,
                &offsets_a[..size + 1],
                taps,
                &mut col_a0[a0 + c0..a0 + c1],
                &mut col_a1[a1 + c0..a1 + c1],
            );
            if frame.normalized {
                R::column_pass2::<K>(
                    &self.b,
                    &offsets_b[..size + 1],
                    taps,
                    &mut col_b0[b0 + c0..b0 + c1],
                    &mut col_b1[b1 + c0..b1 + c1],
                );
            }
        } else {
            R::column_pass::<K>(
                &self.a,
                &offsets_a[..size],
                taps,
                &mut col_a0[a0 + c0..a0 + c1],
            );
            if frame.normalized {
                R::column_pass::<K>(
                    &self.b,
                    &offsets_b[..size],
                    taps,
                    &mut col_b0[b0 + c0..b0 + c1],
                );
            }
        }
    }

    /// The row pass of output row `pair.first + q` from its column-pass row, with the
    /// write-back, over the blocks around its label extent; records the row's extent.
    /// Returns the holes filled.
    #[inline(always)]
    fn row_pass<R: Kernels, const K: usize>(
        &self,
        frame: &FilterFrame<'_, '_>,
        layout: &Layout,
        pair: &Pair,
        q: usize,
        out: &mut OutputRows<'_>,
    ) -> u32 {
        let (roi, r, w) = (frame.roi, frame.r, frame.roi.width);
        let i = pair.first + q;
        let row_out = &mut out.depth_mm[i * w..(i + 1) * w];
        let Some((f, l)) = local_extent(frame, i) else {
            row_out.fill(0.0);
            (out.first_u[i], out.last_u[i]) = (1, 0);
            return 0;
        };
        // Row i's selection masks: those of ring row i + r, q + r slots on.
        let row_masks = match pair.window + q + r {
            t if t >= layout.slots => t - layout.slots,
            t => t,
        };
        let (b0, b1) = block_span(f, l, w);
        if b0 > 0 {
            row_out[..b0].fill(0.0);
        }
        if b1 < w {
            row_out[b1..].fill(0.0);
        }
        let input = frame.input;
        let start = (roi.v0 + i) * input.width + roi.u0;
        let stride = layout.mask_stride;
        let px = RowPixels {
            masks: &self.masks[row_masks * stride..][..stride][2 * (b0 / LANES)..],
            labels: &input.labels[start + b0..start + b1],
            depth: &input.depth[start + b0..start + b1],
            subject: input.subject,
            fill: frame.settings.fill_holes,
            min_weight: frame.settings.hole_min_weight,
        };
        let row_out = &mut row_out[b0..b1];
        let padded_a = &self.col_a[q][layout.col_a[q] - r + b0..];
        let row = if frame.normalized {
            let padded_b = &self.col_b[q][layout.col_b[q] - r + b0..];
            R::row_pass_normalized::<K>(padded_a, padded_b, frame.taps, &px, row_out)
        } else {
            R::row_pass_paper::<K>(padded_a, frame.taps, &px, row_out)
        };
        (out.first_u[i], out.last_u[i]) = match row.extent {
            Some((f, l)) => ((roi.u0 + b0 + f) as u32, (roi.u0 + b0 + l) as u32),
            None => (1, 0),
        };
        row.filled
    }
}

/// Output row `i`'s label extent in ROI columns: outside it the output is 0, so the row
/// pass covers only the blocks of 16 around it, the column pass only the blocks around
/// it widened by r, and the selection of a row only what the column passes of the
/// output rows within r of it read.
#[inline(always)]
fn local_extent(frame: &FilterFrame<'_, '_>, i: usize) -> Option<(usize, usize)> {
    let u0 = frame.roi.u0;
    frame.roi_extents()[i].map(|(f, l)| (f - u0, l - u0))
}

/// The column-pass span of output row `i`: its label extent widened by r, in blocks.
#[inline(always)]
fn column_span(frame: &FilterFrame<'_, '_>, i: usize) -> Option<(usize, usize)> {
    let (r, w) = (frame.r, frame.roi.width);
    local_extent(frame, i).map(|(f, l)| block_span(f.saturating_sub(r), (l + r).min(w - 1), w))
}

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
