//! AVX2 + FMA kernels written with intrinsics: blocks of 16 pixels in two registers of
//! eight f32, the selection's per-block masks as bits (as the AVX-512 kernels keep them),
//! a row-pass block that holds no subject pixel skipped, and the end of a row by masked
//! loads (no scalar tail, no out-of-line `fmaf`). Every value is the same sequence of
//! fused multiply-adds as the portable kernels compiled for FMA, which the tests check
//! bit for bit.
//!
//! Every function is compiled for AVX2, FMA, POPCNT, LZCNT and BMI1; the module's parent
//! calls them only with a `KernelSet` that proves the CPU has them.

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
            0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23,
            24, 25, 26, 27, 28, 29, 30, 31,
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
        let on_hi = _mm256_castsi256_ps(_mm256_cvtepi8_epi32(_mm_srli_si128::<8>(with_reading)));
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
        let [a] = unsafe { filter_blocks::<false, NORMALIZED, 1>(first_lanes(n - x), tv, rows, x) };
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
                load_mirrored::<FULL>(m, row_a.wrapping_add(near), row_a.wrapping_add(far), t, k)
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
            (out[x.min(n)..].iter().enumerate()).fold(0, |m, (i, &o)| m | u16::from(o > 0.0) << i)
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

/// The portable 1-D row pass compiled for AVX2 + FMA (fused multiply-adds inline, not
/// the out-of-line `fmaf`); AVX-512 CPUs run it too.
#[target_feature(enable = "avx2,fma")]
pub(super) fn convolve_row(src: &[f32], taps: &[f32], dst: &mut [f32]) {
    super::portable::convolve_row::<true>(src, taps, dst);
}

/// The portable 1-D column pass compiled for AVX2 + FMA.
#[target_feature(enable = "avx2,fma")]
pub(super) fn convolve_column(plane: &[f32], stride: usize, taps: &[f32], dst: &mut [f32]) {
    super::portable::convolve_column::<true>(plane, stride, taps, dst);
}
