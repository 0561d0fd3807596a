//! AVX-512 kernels written with intrinsics: 16 lanes per register, the selections in mask
//! registers, the end of every row by masked loads and stores (no scalar tail).
//!
//! Every function is compiled for AVX-512 F/BW/VL, AVX2, FMA, POPCNT, LZCNT and BMI1; the
//! module's parent calls them only with a `KernelSet` that proves the CPU has them.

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
        let m = unsafe { select_block::<true>(u16::MAX, labels, depth, x, &c, a.as_mut_ptr(), b) };
        masks[2 * (x / L)..2 * (x / L) + 2].copy_from_slice(&m);
        x += L;
    }
    if x < n {
        // SAFETY: the mask admits lanes below n only.
        let m =
            unsafe { select_block::<false>(lanes(n - x), labels, depth, x, &c, a.as_mut_ptr(), b) };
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

/// The column passes of two output rows whose windows are `offsets[..k]` and
/// `offsets[1..]`: two [`column_pass`] calls (these kernels read the shared rows twice).
#[target_feature(enable = "avx2,fma,avx512f,avx512bw,avx512vl,popcnt,lzcnt,bmi1")]
pub(super) fn column_pass2<const K: usize>(
    ring: &[f32],
    offsets: &[usize],
    taps: &[f32],
    dst0: &mut [f32],
    dst1: &mut [f32],
) {
    let k = taps.len();
    if offsets.len() == k + 1 {
        column_pass::<K>(ring, &offsets[..k], taps, dst0);
        column_pass::<K>(ring, &offsets[1..], taps, dst1);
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
/// paper mode (`NORMALIZED` false: the filtered `padded_a`, `padded_b` unused) or
/// normalised (`a / b`). The signature is the AVX2 kernels' (one forwarding for both).
#[target_feature(enable = "avx2,fma,avx512f,avx512bw,avx512vl,popcnt,lzcnt,bmi1")]
pub(super) fn row_pass<const NORMALIZED: bool, const K: usize>(
    padded_a: &[f32],
    padded_b: &[f32],
    taps: &[f32],
    px: &RowPixels<'_>,
    out: &mut [f32],
) -> RowResult {
    let padded_b = NORMALIZED.then_some(padded_b);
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
                    row_block::<true, true, K>(u16::MAX, padded_a, padded_b, taps, px, &c, x, out)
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
                    row_block::<true, false, K>(u16::MAX, padded_a, padded_a, taps, px, &c, x, out)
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
