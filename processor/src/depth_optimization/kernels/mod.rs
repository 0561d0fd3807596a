//! The filter's kernels, one file per instruction set, and the one place that knows which
//! sets this CPU can run.
//!
//! [`Kernels`] is what the fused filter and the subject statistics call per row: the
//! selection of a row (u16 depth and u8 label → f32 mm or the background), the column
//! pass, the row pass with the write-back, and the label scan and the count and sum of
//! pass 1. Three sets implement it:
//!
//! - [`Portable`] (`portable.rs`): plain loops over fixed blocks that the compiler
//!   vectorises for the instruction set of the function they are inlined into; the
//!   baseline, and, with fused multiply-adds, the reference the AVX2 kernels reproduce
//!   bit for bit.
//! - AVX2 + FMA (`avx2.rs`) and AVX-512 (`avx512.rs`), written with intrinsics.
//!
//! The forwarding from the trait to an intrinsic set's functions is written once, by
//! `intrinsic_kernels!`: both files export the same functions with the same
//! signatures. Every `unsafe` of the filter is under this folder: the intrinsics' loads
//! and stores in the two files, and here the calls into `#[target_feature]` code, whose
//! safety argument is [`KernelSet`]: a value that names an intrinsic set exists only after
//! `is_x86_feature_detected!` confirmed its features, and the intrinsic kernel types are
//! private to this module, so other code reaches them only through [`KernelSet::run`].
//!
//! Which set a new kernel gets is decided above this module (`dispatch.rs`); this module
//! only says what the CPU can run.

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod avx512;
mod portable;

pub(super) use portable::Portable;

/// Largest supported kernel size (the kernels keep their taps and the column pass's row
/// pointers in arrays of this size).
pub const MAX_KERNEL_SIZE: usize = 63;

/// Pixels the fused row pass processes together; their accumulators stay in registers
/// across all taps (one AVX-512 register, two AVX2 registers). The selection's masks hold
/// one `u16` per block of this many pixels.
pub(super) const LANES: usize = 16;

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
            .filter(|&set| KernelSet::from_set(set).is_some())
            .collect()
    }
}

/// An instruction set this CPU has been found to run.
///
/// The field is private, so outside this module the only ways to get one are
/// [`KernelSet::BASELINE`] and [`KernelSet::from_set`], which asks the CPU first: holding
/// a `KernelSet` that names AVX2 or AVX-512 proves the features are there. That is the
/// safety argument of every call into `#[target_feature]` code below.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct KernelSet(Set);

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Set {
    Baseline,
    #[cfg(target_arch = "x86_64")]
    Avx2Fma,
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

impl KernelSet {
    /// The portable kernels, which every CPU runs.
    pub(super) const BASELINE: Self = Self(Set::Baseline);

    /// `set`, when this CPU has it.
    pub(super) fn from_set(set: InstructionSet) -> Option<Self> {
        match set {
            InstructionSet::Baseline => Some(Self::BASELINE),
            #[cfg(target_arch = "x86_64")]
            InstructionSet::Avx2 => (std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
                && std::arch::is_x86_feature_detected!("popcnt")
                && std::arch::is_x86_feature_detected!("lzcnt")
                && std::arch::is_x86_feature_detected!("bmi1"))
            .then_some(Self(Set::Avx2Fma)),
            #[cfg(target_arch = "x86_64")]
            InstructionSet::Avx512 => (std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx512bw")
                && std::arch::is_x86_feature_detected!("avx512vl")
                && std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
                && std::arch::is_x86_feature_detected!("popcnt")
                && std::arch::is_x86_feature_detected!("lzcnt")
                && std::arch::is_x86_feature_detected!("bmi1"))
            .then_some(Self(Set::Avx512)),
            #[cfg(not(target_arch = "x86_64"))]
            _ => None,
        }
    }

    /// The public name of this set.
    pub(super) fn set(self) -> InstructionSet {
        match self.0 {
            Set::Baseline => InstructionSet::Baseline,
            #[cfg(target_arch = "x86_64")]
            Set::Avx2Fma => InstructionSet::Avx2,
            #[cfg(target_arch = "x86_64")]
            Set::Avx512 => InstructionSet::Avx512,
        }
    }

    /// Runs `work` on this set's kernels. For an intrinsic set, `work` runs inside a
    /// function compiled for the set's features, so the loops around the kernels
    /// ([`WithKernels::run`], inlined there) are compiled for them too, and the kernels
    /// inline into them.
    #[inline]
    pub(super) fn run<W: WithKernels>(self, work: W) -> W::Output {
        match self.0 {
            Set::Baseline => work.run::<Portable<false>>(),
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Set::Avx2Fma` is only made by `from_set` after
            // `is_x86_feature_detected!` confirmed AVX2, FMA, POPCNT, LZCNT and BMI1.
            Set::Avx2Fma => unsafe { Avx2Kernels::run(work) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Set::Avx512` is only made by `from_set` after
            // `is_x86_feature_detected!` confirmed AVX-512 F/BW/VL, AVX2, FMA, POPCNT,
            // LZCNT and BMI1.
            Set::Avx512 => unsafe { Avx512Kernels::run(work) },
        }
    }

    /// `dst[x] = Σ_t taps[t] · src[x + t]`; `src` must hold `dst.len() + taps.len() - 1`
    /// values (the 1-D pass of the rayon variant and of `GaussianKernel::convolve_row`).
    pub(super) fn convolve_row(self, src: &[f32], taps: &[f32], dst: &mut [f32]) {
        match self.0 {
            Set::Baseline => portable::convolve_row::<false>(src, taps, dst),
            #[cfg(target_arch = "x86_64")]
            // SAFETY: both sets are only made after `is_x86_feature_detected!` confirmed
            // AVX2 and FMA (among others) on this CPU. AVX-512 CPUs run the AVX2 code here.
            Set::Avx2Fma | Set::Avx512 => unsafe { avx2::convolve_row(src, taps, dst) },
        }
    }

    /// `dst[x] = Σ_t taps[t] · rows[t][x]`: the vertical pass over `taps.len()`
    /// consecutive rows of a plane with row stride `stride`, starting at `plane[0]`.
    pub(super) fn convolve_column(
        self,
        plane: &[f32],
        stride: usize,
        taps: &[f32],
        dst: &mut [f32],
    ) {
        match self.0 {
            Set::Baseline => portable::convolve_column::<false>(plane, stride, taps, dst),
            #[cfg(target_arch = "x86_64")]
            // SAFETY: as in `convolve_row`, the features were detected at run time.
            Set::Avx2Fma | Set::Avx512 => unsafe {
                avx2::convolve_column(plane, stride, taps, dst)
            },
        }
    }
}

/// Work to run on one kernel set, generic over it: the streaming filter and the subject
/// statistics implement it, [`KernelSet::run`] picks the type.
pub(super) trait WithKernels {
    type Output;
    /// Mark the implementation `#[inline(always)]`: it is meant to be compiled inside
    /// the set's `#[target_feature]` function.
    fn run<R: Kernels>(self) -> Self::Output;
}

/// The raw pixels of one output row and the write-back rules.
pub(super) struct RowPixels<'a> {
    /// What the selection found per block of 16 (subject with a reading, holes), where
    /// the kernels record it (AVX2, AVX-512).
    pub masks: &'a [u16],
    pub labels: &'a [u8],
    pub depth: &'a [u16],
    pub subject: u8,
    pub fill: bool,
    pub min_weight: f32,
}

/// What the row pass found in one output row.
pub(super) struct RowResult {
    pub filled: u32,
    /// First and last ROI column with a positive output.
    pub extent: Option<(usize, usize)>,
}

/// The per-row kernels of the fused filter and of the subject statistics, on one
/// instruction set. `K` is the tap count, or 0 for "as many as `taps` has".
pub(super) trait Kernels {
    /// Paper mode, selection: `a = depth · unit` at subject pixels with a reading, else
    /// the background (the subject's mean). `masks`: where the kernels record per block
    /// what [`RowPixels::masks`] holds.
    fn select_paper(
        labels: &[u8],
        depth: &[u16],
        s: u8,
        unit: f32,
        background: f32,
        a: &mut [f32],
        masks: &mut [u16],
    );
    /// Normalised mode, selection: `a = depth · unit · mask`, `b = mask`.
    fn select_normalized(
        labels: &[u8],
        depth: &[u16],
        s: u8,
        unit: f32,
        a: &mut [f32],
        b: &mut [f32],
        masks: &mut [u16],
    );
    /// `dst[x] = Σ_t taps[t] · ring[offsets[t] + x]`: the vertical pass over the rows of a
    /// ring that start at `offsets` (one per tap).
    fn column_pass<const K: usize>(ring: &[f32], offsets: &[usize], taps: &[f32], dst: &mut [f32]);
    /// The column passes of two output rows whose windows are `offsets[..k]` and
    /// `offsets[1..]` (`k + 1` ring rows), into `dst0` and `dst1`: the same values as
    /// two [`Kernels::column_pass`] calls, bit for bit (a kernel set may read the rows
    /// the two share once).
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
    /// Paper mode: the row pass over the column-pass row `padded` (`r` background
    /// columns each side), written back at subject pixels (and holes when filling).
    fn row_pass_paper<const K: usize>(
        padded: &[f32],
        taps: &[f32],
        px: &RowPixels<'_>,
        out: &mut [f32],
    ) -> RowResult;
    /// Normalised mode: `a / b` of the two column-pass rows' row passes, written back at
    /// subject pixels, and at holes where `b` reaches the minimum weight.
    fn row_pass_normalized<const K: usize>(
        padded_a: &[f32],
        padded_b: &[f32],
        taps: &[f32],
        px: &RowPixels<'_>,
        out: &mut [f32],
    ) -> RowResult;
    /// First and last index of the label `s` in `labels`.
    fn label_extent(labels: &[u8], s: u8) -> Option<(usize, usize)>;
    /// Count and sum of the depths with label `s` and a reading.
    fn count_and_sum(labels: &[u8], depth: &[u16], s: u8) -> (u64, u64);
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

/// Defines the kernel type `$name` of an intrinsic set: its [`Kernels`] implementation,
/// forwarding each method to the function of the same name in module `$isa`, and its
/// `run`, the `#[target_feature]` function (features `$features`) that
/// [`KernelSet::run`] enters. Both intrinsic modules export `select`, `column_pass`,
/// `column_pass2`, `row_pass` (`NORMALIZED`, `K`), `label_extent` and `count_and_sum`
/// with the same signatures, so this is the only copy of the forwarding.
///
/// The `unsafe` calls below all rest on one argument: `$name` is private to this module
/// and is used only as the kernel type inside `$name::run`, which [`KernelSet::run`] calls
/// only for a `KernelSet` made after `is_x86_feature_detected!` confirmed `$features`.
/// The functions of `$isa` check their slices' bounds themselves.
macro_rules! intrinsic_kernels {
    ($(#[$doc:meta])* $name:ident, $isa:ident, $features:literal) => {
        $(#[$doc])*
        #[cfg(target_arch = "x86_64")]
        struct $name;

        #[cfg(target_arch = "x86_64")]
        impl $name {
            /// `work` on these kernels, compiled for their features.
            #[target_feature(enable = $features)]
            fn run<W: WithKernels>(work: W) -> W::Output {
                work.run::<Self>()
            }
        }

        #[cfg(target_arch = "x86_64")]
        impl Kernels for $name {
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
                // SAFETY: the CPU has the features (see `intrinsic_kernels!`).
                unsafe { $isa::select(labels, depth, s, unit, background, a, None, masks) }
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
                // SAFETY: the CPU has the features (see `intrinsic_kernels!`).
                unsafe { $isa::select(labels, depth, s, unit, 0.0, a, Some(b), masks) }
            }

            #[inline(always)]
            fn column_pass<const K: usize>(
                ring: &[f32],
                offsets: &[usize],
                taps: &[f32],
                dst: &mut [f32],
            ) {
                // SAFETY: the CPU has the features (see `intrinsic_kernels!`).
                unsafe { $isa::column_pass::<K>(ring, offsets, taps, dst) }
            }

            #[inline(always)]
            fn column_pass2<const K: usize>(
                ring: &[f32],
                offsets: &[usize],
                taps: &[f32],
                dst0: &mut [f32],
                dst1: &mut [f32],
            ) {
                // SAFETY: the CPU has the features (see `intrinsic_kernels!`).
                unsafe { $isa::column_pass2::<K>(ring, offsets, taps, dst0, dst1) }
            }

            #[inline(always)]
            fn row_pass_paper<const K: usize>(
                padded: &[f32],
                taps: &[f32],
                px: &RowPixels<'_>,
                out: &mut [f32],
            ) -> RowResult {
                // SAFETY: the CPU has the features (see `intrinsic_kernels!`).
                unsafe { $isa::row_pass::<false, K>(padded, padded, taps, px, out) }
            }

            #[inline(always)]
            fn row_pass_normalized<const K: usize>(
                padded_a: &[f32],
                padded_b: &[f32],
                taps: &[f32],
                px: &RowPixels<'_>,
                out: &mut [f32],
            ) -> RowResult {
                // SAFETY: the CPU has the features (see `intrinsic_kernels!`).
                unsafe { $isa::row_pass::<true, K>(padded_a, padded_b, taps, px, out) }
            }

            #[inline(always)]
            fn label_extent(labels: &[u8], s: u8) -> Option<(usize, usize)> {
                // SAFETY: the CPU has the features (see `intrinsic_kernels!`).
                unsafe { $isa::label_extent(labels, s) }
            }

            #[inline(always)]
            fn count_and_sum(labels: &[u8], depth: &[u16], s: u8) -> (u64, u64) {
                // SAFETY: the CPU has the features (see `intrinsic_kernels!`).
                unsafe { $isa::count_and_sum(labels, depth, s) }
            }
        }
    };
}

intrinsic_kernels!(
    /// AVX2 + FMA kernels written with intrinsics: blocks of 16 pixels in two registers of
    /// eight f32, the selection's per-block masks as bits (as the AVX-512 kernels keep
    /// them), a row-pass block that holds no subject pixel skipped, and the end of a row
    /// by masked loads (no scalar tail, no out-of-line `fmaf`). Every value is the same
    /// sequence of fused multiply-adds as the portable kernels compiled for FMA.
    Avx2Kernels,
    avx2,
    "avx2,fma,popcnt,lzcnt,bmi1"
);

intrinsic_kernels!(
    /// AVX-512 kernels written with intrinsics: 16 lanes per register, the selections in
    /// mask registers, the end of every row by masked loads and stores (no scalar tail).
    Avx512Kernels,
    avx512,
    "avx2,fma,avx512f,avx512bw,avx512vl,popcnt,lzcnt,bmi1"
);
