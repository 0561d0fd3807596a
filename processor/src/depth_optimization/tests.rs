//! The filter's tests: every instruction set against an f64 reference, the AVX2 kernels
//! against the portable ones bit for bit, and the filter's behaviour on small frames.
//! `TestFrame` is shared with the other stages' tests.

use super::kernels::KernelSet;
use super::stats::SubjectStats;
use super::*;
use proptest::prelude::*;

/// A frame owned by a test.
#[derive(Clone, Debug)]
pub(crate) struct TestFrame {
    pub width: usize,
    pub height: usize,
    pub depth: Vec<u16>,
    pub labels: Vec<u8>,
    pub depth_unit_mm: f32,
}

impl TestFrame {
    pub(crate) fn new(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            depth: vec![0; width * height],
            labels: vec![0; width * height],
            depth_unit_mm: 1.0,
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
            depth_unit_mm: self.depth_unit_mm,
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
                    let k = f64::from(taps[(dv + r) as usize]) * f64::from(taps[(du + r) as usize]);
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
        // The row's extent, where no pixel of the row sits on the hole threshold.
        let row = &expected[v * frame.width..(v + 1) * frame.width];
        if row.iter().all(|e| !e.is_nan()) {
            let first = row.iter().position(|&e| e > 0.0);
            let last = row.iter().rposition(|&e| e > 0.0);
            let extent = first.zip(last);
            assert_eq!(out.row_extent(v), extent, "row {v}, {s:?}");
            assert_eq!(par.row_extent(v), extent, "row {v}, {s:?}");
        }
    }
    assert_eq!(out.filled_holes(), par.filled_holes(), "{s:?}");
    let with_reading = (input.labels.iter().zip(input.depth))
        .filter(|&(&l, &d)| l == input.subject && d != 0)
        .count();
    assert_eq!(out.subject_pixels() as usize, with_reading);
    assert_eq!(par.subject_pixels() as usize, with_reading);
}

fn frame_strategy() -> impl Strategy<Value = TestFrame> {
    // Widths past 2 × 16 lanes so the fused row pass runs whole blocks and a tail.
    (1usize..48, 1usize..24).prop_flat_map(|(w, h)| {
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
                depth_unit_mm: 1.0,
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
    ) {
        prop_assume!(frame.labels.iter().zip(&frame.depth).any(|(&l, &d)| l == 1 && d != 0));
        let s = FilterSettings {
            mode: if paper { FilterMode::Paper } else { FilterMode::Normalized },
            fill_holes: fill,
            hole_min_weight: min_weight,
        };
        // Every instruction set this CPU has, the baseline (portable) path included.
        for set in InstructionSet::available() {
            let kernel = GaussianKernel::new(size, sigma)
                .unwrap()
                .with_instruction_set(set)
                .unwrap();
            assert_eq!(kernel.instruction_set(), set);
            assert_matches_reference(&frame, &kernel, &s);
        }
        assert_avx2_bits_equal_portable_fma(&frame, size, &s);
    }
}

/// The AVX2 kernels reproduce the portable kernels with fused multiply-adds bit for
/// bit (the same multiply-adds in the same order): depth, row extents, holes.
fn assert_avx2_bits_equal_portable_fma(frame: &TestFrame, size: usize, s: &FilterSettings) {
    let Some(kernel) = GaussianKernel::new(size, 1.3)
        .unwrap()
        .with_instruction_set(InstructionSet::Avx2)
    else {
        return;
    };
    let input = frame.input();
    let mut simd = OptimizedDepth::new();
    simd.optimize(&input, &kernel, s).unwrap();
    let mut portable = OptimizedDepth::new();
    portable
        .optimize_with(&input, &kernel, s, Passes::StreamingPortableFma)
        .unwrap();
    let bits = |d: &OptimizedDepth| d.depth_mm.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert_eq!(simd.roi, portable.roi);
    assert_eq!(bits(&simd), bits(&portable), "size {size}, {s:?}");
    assert_eq!(simd.row_first_u, portable.row_first_u, "size {size}, {s:?}");
    assert_eq!(simd.row_last_u, portable.row_last_u, "size {size}, {s:?}");
    assert_eq!(
        simd.filled_holes, portable.filled_holes,
        "size {size}, {s:?}"
    );
    assert_eq!(simd.subject_pixels, portable.subject_pixels);
    assert_eq!(
        simd.mean_depth_mm.to_bits(),
        portable.mean_depth_mm.to_bits()
    );
}

/// A figure like the rendered person's, small: a hat above a band of rows with no
/// label inside the box, a head, a torso with holes, arms apart from it (their rows
/// hold three runs), legs with a gap, another person's label over one arm, and a
/// ragged edge. Wider than 64 labels so the label scans run whole steps.
fn silhouette_frame() -> TestFrame {
    let (w, h) = (157, 96);
    let mut frame = TestFrame::new(w, h);
    let mut seed = 7u32;
    let mut paint = |frame: &mut TestFrame, u: usize, v: usize| {
        seed = seed.wrapping_mul(1_103_515_245).wrapping_add(12345);
        let i = v * w + u;
        frame.labels[i] = 1;
        frame.depth[i] = if (seed >> 24).is_multiple_of(17) {
            0
        } else {
            1800 + (seed >> 16) as u16 % 900
        };
    };
    for v in 3..6 {
        for u in 70..84 {
            paint(&mut frame, u, v); // hat
        }
    }
    for v in 10..90 {
        let (lo, hi) = match v {
            10..=19 => (72, 82),                 // head
            20..=54 => (60 + v % 3, 95 - v % 4), // torso, ragged
            _ => (0, 0),
        };
        for u in lo..hi {
            paint(&mut frame, u, v);
        }
        if (22..60).contains(&v) {
            // Arms, 45° out from the shoulders.
            let d = v - 22;
            for u in (40usize.saturating_sub(d)..52 - d / 2).chain(103 + d / 2..115 + d) {
                paint(&mut frame, u.min(w - 1), v);
            }
        }
        if (55..90).contains(&v) {
            for u in (62..74).chain(82..94) {
                paint(&mut frame, u, v); // legs
            }
        }
    }
    // Another person's label over the left arm, and a stray subject pixel at the edge.
    for v in 30..40 {
        for u in 20..45 {
            frame.labels[v * w + u] = 2;
        }
    }
    frame.labels[60 * w + w - 1] = 1;
    frame.depth[60 * w + w - 1] = 2500;
    frame
}

#[test]
fn every_instruction_set_matches_the_reference_on_a_sparse_silhouette() {
    let frame = silhouette_frame();
    // Also in units of 1/8 mm (the selection's product by the unit is then not 1).
    let eighths = TestFrame {
        depth_unit_mm: 0.125,
        ..silhouette_frame()
    };
    for (frame, set) in [&frame, &eighths]
        .into_iter()
        .flat_map(|f| InstructionSet::available().into_iter().map(move |s| (f, s)))
    {
        for mode in [FilterMode::Paper, FilterMode::Normalized] {
            for fill_holes in [true, false] {
                let s = FilterSettings {
                    fill_holes,
                    ..settings(mode)
                };
                for size in [1, 3, 5, 7, 9, 11] {
                    let kernel = GaussianKernel::new(size, 1.3)
                        .unwrap()
                        .with_instruction_set(set)
                        .unwrap();
                    assert_matches_reference(frame, &kernel, &s);
                }
            }
        }
    }
}

#[test]
fn avx2_kernels_give_the_bits_of_the_portable_fma_kernels() {
    let mut frames = vec![
        silhouette_frame(),
        TestFrame {
            depth_unit_mm: 0.125,
            ..silhouette_frame()
        },
    ];
    // Whole frames of subject (the full-frame benchmark's case) at widths around
    // the blocks of 16 and 32.
    for (w, h) in [(16, 5), (33, 7), (64, 9), (100, 6)] {
        let mut frame = TestFrame::new(w, h);
        for i in 0..w * h {
            frame.labels[i] = 1;
            frame.depth[i] = 1000 + (i * 7919 % 3000) as u16;
        }
        frames.push(frame);
    }
    for frame in &frames {
        for mode in [FilterMode::Paper, FilterMode::Normalized] {
            for fill_holes in [true, false] {
                let s = FilterSettings {
                    fill_holes,
                    ..settings(mode)
                };
                for size in [1, 3, 5, 7, 9] {
                    assert_avx2_bits_equal_portable_fma(frame, size, &s);
                }
            }
        }
    }
}

#[test]
fn subject_stats_agree_on_every_instruction_set() {
    let mut seed = 31u32;
    let mut next = move || {
        seed = seed.wrapping_mul(1_103_515_245).wrapping_add(12345);
        seed >> 8
    };
    for w in [
        1, 15, 16, 17, 31, 32, 33, 63, 64, 65, 100, 127, 128, 129, 640,
    ] {
        for density in [0u32, 1, 8, 64, 255] {
            let h = 6;
            let mut frame = TestFrame::new(w, h);
            for i in 0..w * h {
                frame.labels[i] = match next() % 256 {
                    x if x < density => 1,
                    x if x < density + 20 => 2,
                    _ => 0,
                };
                // Every u16 value is possible, 0 (no reading) and 65535 often.
                frame.depth[i] = match next() % 8 {
                    0 => 0,
                    1 => u16::MAX,
                    _ => next() as u16,
                };
            }
            let input = frame.input();
            let mut expected_extents = vec![None; h];
            let expected = subject_stats(&input, 0, h, KernelSet::BASELINE, &mut expected_extents);
            for set in InstructionSet::available() {
                let simd = KernelSet::from_set(set).unwrap();
                let mut extents = vec![Some((7, 7)); h];
                let got = subject_stats(&input, 0, h, simd, &mut extents);
                let key = |s: SubjectStats| (s.count, s.sum, s.u_min, s.u_max, s.v_min, s.v_max);
                assert_eq!(
                    key(got),
                    key(expected),
                    "{set:?}, width {w}, density {density}"
                );
                assert_eq!(extents, expected_extents, "{set:?}, width {w}");
                let mut parallel_extents = vec![Some((7, 7)); h];
                let par = subject_stats_parallel(&input, simd, &mut parallel_extents);
                assert_eq!(key(par), key(expected), "{set:?} parallel, width {w}");
                assert_eq!(parallel_extents, expected_extents);
            }
            // The count and sum against a direct one.
            let direct = (frame.labels.iter().zip(&frame.depth))
                .filter(|&(&l, &d)| l == 1 && d != 0)
                .fold((0u64, 0u64), |(c, s), (_, &d)| (c + 1, s + u64::from(d)));
            assert_eq!((expected.count, expected.sum), direct, "width {w}");
        }
    }
}

#[test]
fn every_instruction_set_matches_the_reference_on_a_wide_frame() {
    // Wider than several blocks of lanes, with holes, other labels and a ragged edge.
    let (w, h) = (101, 23);
    let mut frame = TestFrame::new(w, h);
    let mut seed = 99u32;
    for v in 0..h {
        for u in 3..w - (v % 7) {
            seed = seed.wrapping_mul(1_103_515_245).wrapping_add(12345);
            let i = v * w + u;
            frame.labels[i] = if seed >> 28 == 0 { 2 } else { 1 };
            frame.depth[i] = if (seed >> 24).is_multiple_of(13) {
                0
            } else {
                800 + (seed >> 16) as u16 % 4000
            };
        }
    }
    assert!(InstructionSet::available().contains(&InstructionSet::Baseline));
    for set in InstructionSet::available() {
        for mode in [FilterMode::Paper, FilterMode::Normalized] {
            for size in [1, 3, 5, 7, 11] {
                let kernel = GaussianKernel::new(size, 1.3)
                    .unwrap()
                    .with_instruction_set(set)
                    .unwrap();
                assert_matches_reference(&frame, &kernel, &settings(mode));
            }
        }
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
