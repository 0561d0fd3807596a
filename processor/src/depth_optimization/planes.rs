//! Passes 2 and 3 over whole-frame planes, each row pass spread over rayon's pool: the
//! horizontal pass of every box row into one (paper) or two (normalised) planes, then the
//! vertical pass of every output row with the write-back. It keeps two frame-sized planes
//! where the streaming filter keeps a ring, and runs the 1-D kernels
//! (`KernelSet::convolve_row` and `convolve_column`) on the frame's kernel set.

use super::frame::{FilterFrame, OutputRows, resize};

/// Passes 2 and 3 of `frame` into `out`, with `tmp_a` and `tmp_b` as the planes. Returns
/// the number of holes filled.
pub(super) fn filter(
    frame: &FilterFrame<'_, '_>,
    (tmp_a, tmp_b): (&mut Vec<f32>, &mut Vec<f32>),
    out: OutputRows<'_>,
) -> u32 {
    use rayon::prelude::*;
    let (roi, r) = (frame.roi, frame.r);
    let normalized = frame.normalized;
    let background_a = frame.background_a();
    let tmp_rows = frame.tmp_rows();
    resize(tmp_a, tmp_rows * roi.width);
    resize(tmp_b, if normalized { tmp_rows * roi.width } else { 0 });
    // Rows above and below the box are all background: their horizontal pass is the
    // background value times the kernel sum (1).
    let pad = r * roi.width;
    let last = tmp_rows * roi.width;
    tmp_a[..pad].fill(background_a);
    tmp_a[last - pad..last].fill(background_a);
    if normalized {
        tmp_b[..pad].fill(0.0);
        tmp_b[last - pad..last].fill(0.0);
    }

    // Pass 2: horizontal convolution of the box rows.
    let body_a = &mut tmp_a[pad..last - pad];
    if normalized {
        let body_b = &mut tmp_b[pad..last - pad];
        body_a
            .par_chunks_mut(roi.width)
            .zip(body_b.par_chunks_mut(roi.width))
            .enumerate()
            .for_each_init(
                || (vec![0.0; roi.width + 2 * r], vec![0.0; roi.width + 2 * r]),
                |(ra, rb), (i, (a, b))| horizontal(frame, i, ra, Some(rb), a, Some(b)),
            );
    } else {
        body_a.par_chunks_mut(roi.width).enumerate().for_each_init(
            || vec![0.0; roi.width + 2 * r],
            |ra, (i, a)| horizontal(frame, i, ra, None, a, None),
        );
    }

    // Pass 3: vertical convolution, write-back at subject pixels, row extents.
    let stride = roi.width;
    let (tmp_a, tmp_b) = (&*tmp_a, &*tmp_b);
    out.depth_mm
        .par_chunks_mut(roi.width)
        .zip(out.first_u.par_chunks_mut(1))
        .zip(out.last_u.par_chunks_mut(1))
        .enumerate()
        .map_init(
            || (vec![0.0; roi.width], vec![0.0; roi.width]),
            |(ca, cb), (i, ((out, first), last))| {
                // tmp row i is image row roi.v0 + i - r: output row i's window.
                let window_a = tmp_a.get(i * stride..).unwrap_or(&[]);
                let window_b = tmp_b.get(i * stride..).unwrap_or(&[]);
                let row = OutputRow {
                    out,
                    first_u: &mut first[0],
                    last_u: &mut last[0],
                };
                vertical(frame, (window_a, window_b), (ca, cb), i, row)
            },
        )
        .sum::<u32>()
}

/// Horizontal pass of ROI row `i`: builds the padded input row (subject depth or the
/// background value) and convolves it.
#[inline(always)]
fn horizontal(
    frame: &FilterFrame<'_, '_>,
    i: usize,
    row_a: &mut [f32],
    row_b: Option<&mut [f32]>,
    out_a: &mut [f32],
    out_b: Option<&mut [f32]>,
) {
    let (w, roi, r) = (frame.input.width, frame.roi, frame.r);
    let v = roi.v0 + i;
    let start = v * w + roi.u0;
    let labels = &frame.input.labels[start..start + roi.width];
    let depth = &frame.input.depth[start..start + roi.width];
    let unit = frame.input.depth_unit_mm;
    let s = frame.input.subject;
    let n = roi.width + 2 * r;
    let row_a = &mut row_a[..n];
    let (set, taps) = (frame.set, frame.taps);
    if let (true, Some(row_b), Some(out_b)) = (frame.normalized, row_b, out_b) {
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
        set.convolve_row(row_a, taps, out_a);
        set.convolve_row(row_b, taps, out_b);
    } else {
        let mean = frame.mean_mm;
        row_a[..r].fill(mean);
        row_a[n - r..].fill(mean);
        for ((a, &l), &d) in row_a[r..n - r].iter_mut().zip(labels).zip(depth) {
            *a = if (l == s) & (d != 0) {
                f32::from(d) * unit
            } else {
                mean
            };
        }
        set.convolve_row(row_a, taps, out_a);
    }
}

/// One output row of the vertical pass and where its extent goes.
struct OutputRow<'a> {
    out: &'a mut [f32],
    first_u: &'a mut u32,
    last_u: &'a mut u32,
}

/// Vertical pass of ROI row `i` from its window of rows, then the write-back at subject
/// pixels (and filled holes); records the row's extent. Returns the number of holes
/// filled.
#[inline(always)]
fn vertical(
    frame: &FilterFrame<'_, '_>,
    (window_a, window_b): (&[f32], &[f32]),
    (col_a, col_b): (&mut [f32], &mut [f32]),
    i: usize,
    row: OutputRow<'_>,
) -> u32 {
    let (w, roi) = (frame.input.width, frame.roi);
    let stride = roi.width;
    let (set, taps) = (frame.set, frame.taps);
    // `window_*` start at the first of the `size` horizontally filtered rows around
    // output row i (image rows roi.v0 + i - r ..= roi.v0 + i + r), row stride `stride`.
    set.convolve_column(window_a, stride, taps, col_a);
    if frame.normalized {
        set.convolve_column(window_b, stride, taps, col_b);
    }
    let v = roi.v0 + i;
    let start = v * w + roi.u0;
    let labels = &frame.input.labels[start..start + roi.width];
    let depth = &frame.input.depth[start..start + roi.width];
    let s = frame.input.subject;
    let fill = frame.settings.fill_holes;
    let min_weight = frame.settings.hole_min_weight;
    let out = row.out;
    // Branch-free so that it vectorises: a division where b = 0 is selected away.
    if frame.normalized {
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
    (*row.first_u, *row.last_u) = match (first, last) {
        (Some(f), Some(l)) => ((roi.u0 + f) as u32, (roi.u0 + l) as u32),
        _ => (1, 0),
    };
    filled
}
