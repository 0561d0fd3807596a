//! Alg. 1 over the full frame (every pixel subject, like OpenCV's `GaussianBlur` over the
//! whole image) on every instruction set this CPU has, timed interleaved: each round runs
//! every variant once, so a busy machine slows all of them alike. Prints the median, the
//! 10th percentile and the minimum per variant, in µs. Same frames, kernel and σ as
//! `processor/benches/opencv_gaussian.py` (depth = 1000 + (i · 7919 mod 3000) mm, 5×5,
//! σ 1.1 px); run the two in one shell line to compare them:
//!
//! ```sh
//! python3 processor/benches/opencv_gaussian.py --runs 2000 \
//!   && cargo run --release -p fitroom-processor --example alg1_speed -- 2000
//! ```
//!
//! `alg1_speed -- ROUNDS paper` (or `normalized`) times that mode alone, on the widest
//! instruction set, at 640×480: the loop to profile
//! (`perf record -e cpu-clock -F 10000 -g target/release/examples/alg1_speed 20000 paper`).

use std::hint::black_box;
use std::time::Instant;

use fitroom_processor::FilterMode;
use fitroom_processor::depth_optimization::{
    DepthInput, FilterSettings, GaussianKernel, InstructionSet, OptimizedDepth,
};

const SIZES: [(&str, usize, usize); 4] = [
    ("kinect-v1", 640, 480),
    ("azure-nfov", 640, 576),
    ("azure-wfov", 1024, 1024),
    ("realsense-720p", 1280, 720),
];

fn main() -> anyhow::Result<()> {
    let rounds: usize = match std::env::args().nth(1) {
        Some(n) => n.parse()?,
        None => 2000,
    };
    // An optional second argument keeps one mode and the widest instruction set, at
    // 640×480 only: what a profiler should see (`perf record ... -- 20000 paper`).
    let only: Option<FilterMode> = match std::env::args().nth(2).as_deref() {
        None => None,
        Some("paper") => Some(FilterMode::Paper),
        Some("normalized") => Some(FilterMode::Normalized),
        Some(other) => anyhow::bail!("mode `{other}`: `paper` or `normalized`"),
    };
    let mut sets = InstructionSet::available();
    if only.is_some() {
        // Baseline first: the last is the widest.
        sets.drain(..sets.len() - 1);
    }
    let sizes = if only.is_some() {
        &SIZES[..1]
    } else {
        &SIZES[..]
    };
    println!("Alg. 1 full frame, 5x5, sigma 1.1 px, {rounds} interleaved rounds, sets {sets:?}");
    println!("| frame | variant | median | p10 | min |");
    println!("|---|---|---|---|---|");
    for &(name, w, h) in sizes {
        let depth: Vec<u16> = (0..w * h)
            .map(|i| 1000 + (i * 7919 % 3000) as u16)
            .collect();
        let labels = vec![1u8; w * h];
        let input = DepthInput {
            width: w,
            height: h,
            depth: &depth,
            labels: &labels,
            subject: 1,
            depth_unit_mm: 1.0,
        };
        let mut variants = Vec::new();
        for mode in [FilterMode::Paper, FilterMode::Normalized] {
            if only.is_some_and(|m| m != mode) {
                continue;
            }
            for &set in &sets {
                let kernel = GaussianKernel::new(5, 1.1)?
                    .with_instruction_set(set)
                    .ok_or_else(|| anyhow::anyhow!("{set:?} vanished"))?;
                variants.push((format!("{mode:?} {set:?}"), mode, kernel, Vec::new()));
            }
        }
        let mut out = OptimizedDepth::new();
        for round in 0..rounds + 50 {
            for (_, mode, kernel, samples) in &mut variants {
                let settings = FilterSettings {
                    mode: *mode,
                    fill_holes: true,
                    hole_min_weight: 0.3,
                };
                let t0 = Instant::now();
                out.optimize(black_box(&input), kernel, &settings)?;
                let dt = t0.elapsed();
                if round >= 50 {
                    samples.push(dt.as_secs_f64() * 1e6);
                }
            }
        }
        for (label, _, _, samples) in &mut variants {
            samples.sort_by(f64::total_cmp);
            let median = samples[samples.len() / 2];
            let p10 = samples[samples.len() / 10];
            println!(
                "| {name} {w}×{h} | {label} | {median:.0} µs | {p10:.0} µs | {:.0} µs |",
                samples[0]
            );
        }
    }
    Ok(())
}
