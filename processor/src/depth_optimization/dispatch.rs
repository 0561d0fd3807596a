//! Which kernel set a new [`GaussianKernel`](super::GaussianKernel) runs on: the fastest
//! this CPU has, measured once per process.
//!
//! Width is not speed. Where AVX-512 is executed as two 256-bit halves, or lowers the
//! core's clock while it runs, the AVX2 kernels can match or beat the AVX-512 ones; only a
//! measurement on the CPU at hand says which is faster, and every set computes the same
//! filter (each is tested against the same f64 reference), so the choice costs nothing
//! in correctness. The first kernel built times each candidate on a small synthetic frame
//! (pass 1 and the streamed passes 2 and 3, both modes, the best of a few rounds: well
//! under a millisecond per set on an AVX2 desktop) and caches the winner in a
//! [`OnceLock`]; later kernels take it. `GaussianKernel::with_instruction_set` and
//! `GaussianKernel::baseline` still choose a set explicitly.
//!
//! The candidates are the intrinsic sets the CPU has; the portable baseline runs only
//! where there is none. It is the reference path compiled for SSE2, 3–4× slower than the
//! AVX2 kernels (`alg1_speed`, 640×480, on an AVX2 + FMA host), so timing it would only
//! give a noisy measurement on a loaded machine the chance to pick it. With a single
//! candidate (an AVX2 CPU without AVX-512) nothing is timed.
//!
//! This module runs the passes directly (`stats.rs`, `streaming.rs`) rather than through
//! `OptimizedDepth`, so that `GaussianKernel::new` can call it without a dependency
//! circle.

use std::sync::OnceLock;
use std::time::{Duration, Instant};

use super::frame::{DepthInput, FilterFrame, OutputRows};
use super::kernels::{InstructionSet, KernelSet};
use super::settings::{FilterConfig, FilterMode, FilterSettings};
use super::stats::subject_stats;
use super::streaming::Scratch;

/// The kernel set new kernels get: measured on the first call, then cached.
pub(super) fn kernel_set() -> KernelSet {
    static FASTEST: OnceLock<KernelSet> = OnceLock::new();
    *FASTEST.get_or_init(|| fastest_of(&candidates()).0)
}

/// The intrinsic sets this CPU has, or the baseline alone when it has none.
fn candidates() -> Vec<KernelSet> {
    let intrinsic: Vec<KernelSet> = InstructionSet::available()
        .into_iter()
        .filter(|&set| set != InstructionSet::Baseline)
        .filter_map(KernelSet::from_set)
        .collect();
    if intrinsic.is_empty() {
        vec![KernelSet::BASELINE]
    } else {
        intrinsic
    }
}

/// Rounds of the timing: each candidate's best round counts, so one interrupted round
/// does not decide.
const ROUNDS: usize = 7;

/// The fastest of `candidates` and each candidate's best time (none when there was only
/// one to choose from, or none at all: then the baseline).
fn fastest_of(candidates: &[KernelSet]) -> (KernelSet, Vec<Duration>) {
    match candidates {
        [] => (KernelSet::BASELINE, Vec::new()),
        [only] => (*only, Vec::new()),
        _ => race(candidates),
    }
}

/// Times `candidates` (at least one) interleaved on the synthetic frame and returns the
/// fastest with every candidate's best round.
fn race(candidates: &[KernelSet]) -> (KernelSet, Vec<Duration>) {
    let frame = SyntheticFrame::new();
    let mut bench = Bench::default();
    let mut best = vec![Duration::MAX; candidates.len()];
    // A first, untimed round sizes the buffers and warms the caches.
    for round in 0..=ROUNDS {
        for (&set, best) in candidates.iter().zip(&mut best) {
            let t0 = Instant::now();
            for mode in [FilterMode::Paper, FilterMode::Normalized] {
                bench.run(&frame, set, mode);
            }
            if round > 0 {
                *best = (*best).min(t0.elapsed());
            }
        }
    }
    let winner = (candidates.iter().zip(&best))
        .min_by_key(|&(_, &t)| t)
        .map_or(KernelSet::BASELINE, |(&set, _)| set);
    (winner, best)
}

/// A 128×96 frame with a person-like subject: an ellipse with a ragged edge, holes and
/// another person's label beside it, so every kernel (selection, both passes, the
/// write-back, the hole test) does its usual work.
struct SyntheticFrame {
    width: usize,
    height: usize,
    depth: Vec<u16>,
    labels: Vec<u8>,
}

impl SyntheticFrame {
    fn new() -> Self {
        let (width, height) = (128, 96);
        let mut depth = vec![0u16; width * height];
        let mut labels = vec![0u8; width * height];
        let mut seed = 17u32;
        for v in 0..height {
            for u in 0..width {
                seed = seed.wrapping_mul(1_103_515_245).wrapping_add(12345);
                let (du, dv) = (u as f32 - 60.0, v as f32 - 48.0);
                let inside =
                    (du / 30.0).powi(2) + (dv / 44.0).powi(2) <= 1.0 + (seed >> 29) as f32 * 0.02;
                let i = v * width + u;
                if inside {
                    labels[i] = 1;
                    depth[i] = if (seed >> 24).is_multiple_of(19) {
                        0
                    } else {
                        1800 + (seed >> 16) as u16 % 600
                    };
                } else if u > 100 {
                    labels[i] = 2;
                    depth[i] = 2600;
                }
            }
        }
        Self {
            width,
            height,
            depth,
            labels,
        }
    }

    fn input(&self) -> DepthInput<'_> {
        DepthInput {
            width: self.width,
            height: self.height,
            depth: &self.depth,
            labels: &self.labels,
            subject: 1,
            depth_unit_mm: 1.0,
        }
    }
}

/// The buffers of the timed filter.
#[derive(Default)]
struct Bench {
    scratch: Scratch,
    label_extent: Vec<Option<(usize, usize)>>,
    depth_mm: Vec<f32>,
    first_u: Vec<u32>,
    last_u: Vec<u32>,
}

impl Bench {
    /// Passes 1–3 of `OptimizedDepth::optimize` on `frame`, with the default kernel size
    /// (the taps' values do not change the kernels' speed, only their count does).
    fn run(&mut self, frame: &SyntheticFrame, set: KernelSet, mode: FilterMode) {
        const TAPS: usize = FilterConfig::DEFAULT_KERNEL_SIZE;
        let taps = [1.0 / TAPS as f32; TAPS];
        let settings = FilterSettings {
            mode,
            ..FilterConfig::default().settings()
        };
        let input = frame.input();
        self.label_extent.resize(input.height, None);
        let stats = subject_stats(&input, 0, input.height, set, &mut self.label_extent);
        let roi = stats.roi();
        let n = roi.width * roi.height;
        self.depth_mm.resize(n, 0.0);
        self.first_u.resize(roi.height, 0);
        self.last_u.resize(roi.height, 0);
        let mean_mm = stats.mean_mm(input.depth_unit_mm);
        let filter = FilterFrame::new(
            &input,
            roi,
            mean_mm,
            &taps,
            set,
            &settings,
            &self.label_extent,
        );
        let out = OutputRows {
            depth_mm: &mut self.depth_mm,
            first_u: &mut self.first_u,
            last_u: &mut self.last_u,
        };
        std::hint::black_box(self.scratch.filter(&filter, out));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_choice_is_an_available_set_and_stays_the_same() {
        let first = kernel_set();
        assert!(InstructionSet::available().contains(&first.set()));
        assert_eq!(kernel_set(), first);
        let kernel = super::super::GaussianKernel::new(5, 1.1).unwrap();
        assert_eq!(kernel.instruction_set(), first.set());
        // One intrinsic set (or none): it is taken without timing.
        if candidates().len() == 1 {
            assert_eq!(first, candidates()[0]);
        }
        println!("kernel set chosen: {:?}", first.set());
    }

    #[test]
    fn the_race_times_every_candidate_and_picks_the_fastest() {
        // Every set this CPU has, the baseline included, so that the timing runs here
        // even on a CPU with a single intrinsic set.
        let all: Vec<KernelSet> = InstructionSet::available()
            .into_iter()
            .filter_map(KernelSet::from_set)
            .collect();
        let t0 = Instant::now();
        let (winner, times) = race(&all);
        let elapsed = t0.elapsed();
        assert_eq!(times.len(), all.len());
        let best = times.iter().min().copied().unwrap();
        let i = all.iter().position(|&s| s == winner).unwrap();
        assert_eq!(times[i], best);
        assert!(
            times
                .iter()
                .all(|&t| t > Duration::ZERO && t < Duration::MAX)
        );
        for (set, t) in all.iter().zip(&times) {
            println!("{:?}: best round {t:?}", set.set());
        }
        println!(
            "race of {} sets: {elapsed:?}, winner {:?}",
            all.len(),
            winner.set()
        );
    }

    #[test]
    fn a_single_candidate_is_not_timed() {
        let (set, times) = fastest_of(&[KernelSet::BASELINE]);
        assert_eq!(set, KernelSet::BASELINE);
        assert!(times.is_empty());
        assert_eq!(fastest_of(&[]).0, KernelSet::BASELINE);
    }
}
