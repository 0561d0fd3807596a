//! Portable kernels: plain loops over fixed blocks that the compiler vectorises for the
//! instruction set of the function they are inlined into. `FMA`: fused multiply-adds
//! (`f32::mul_add`), the order of operations the AVX2 kernels reproduce bit for bit;
//! without it, the baseline path (SSE2 on x86-64).

use super::{Kernels, LANES, RowPixels, RowResult, column_pass_fits, mirrored_sum};

/// The portable kernel set; `FMA`: fused multiply-adds.
#[derive(Debug)]
pub(in super::super) struct Portable<const FMA: bool>;

#[inline(always)]
fn madd<const FMA: bool>(acc: f32, k: f32, s: f32) -> f32 {
    if FMA { s.mul_add(k, acc) } else { acc + k * s }
}

/// Outputs computed together, their accumulators held in registers across all taps.
const BLOCK: usize = 16;

/// `dst[x] = Σ_t taps[t] · src[x + t]`; `src` must hold `dst.len() + taps.len() - 1`
/// values.
#[inline(always)]
pub(super) fn convolve_row<const FMA: bool>(src: &[f32], taps: &[f32], dst: &mut [f32]) {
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

/// `dst[x] = Σ_t taps[t] · rows[t][x]`: the vertical pass over `taps.len()` consecutive
/// rows of a plane with row stride `stride`, starting at `plane[0]`.
#[inline(always)]
pub(super) fn convolve_column<const FMA: bool>(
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

impl<const FMA: bool> Kernels for Portable<FMA> {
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
        for ((a, &l), &d) in a.iter_mut().zip(labels).zip(depth) {
            *a = if (l == s) & (d != 0) {
                f32::from(d) * unit
            } else {
                background
            };
        }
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
        for (((a, b), &l), &d) in a.iter_mut().zip(b.iter_mut()).zip(labels).zip(depth) {
            let on = (l == s) & (d != 0);
            *b = if on { 1.0 } else { 0.0 };
            *a = if on { f32::from(d) * unit } else { 0.0 };
        }
    }

    #[inline(always)]
    fn column_pass<const K: usize>(ring: &[f32], offsets: &[usize], taps: &[f32], dst: &mut [f32]) {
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

    #[inline(always)]
    fn row_pass_paper<const K: usize>(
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

    #[inline(always)]
    fn row_pass_normalized<const K: usize>(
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

    /// A scan for the first and one for the last label `s`, 32 bytes at a time.
    #[inline(always)]
    fn label_extent(labels: &[u8], s: u8) -> Option<(usize, usize)> {
        let first = find_first(labels, s)?;
        Some((first, find_last(labels, s).unwrap_or(first)))
    }

    /// In u32 lanes, which vectorise; a row of ≤ 65 536 pixels of u16 cannot overflow
    /// them.
    #[inline(always)]
    fn count_and_sum(labels: &[u8], depth: &[u16], s: u8) -> (u64, u64) {
        let (mut count, mut sum) = (0u32, 0u32);
        for (&l, &d) in labels.iter().zip(depth) {
            let on = u32::from((l == s) & (d != 0));
            count += on;
            sum = sum.wrapping_add(u32::from(d) * on);
        }
        (u64::from(count), u64::from(sum))
    }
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
