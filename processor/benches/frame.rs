//! Per-stage and whole-frame cost of the processor at the four contract-1 sensor sizes,
//! single-threaded and with rayon, plus (with the feature `bench-libblur`) the Gaussian
//! pass against libblur's `gaussian_blur_f32` (about OpenCV's f32 GaussianBlur) on the
//! same frame and kernel. `opencv_gaussian.py` next to this file times OpenCV itself on
//! the same frames, kernel and σ, for the side-by-side table in `BENCHMARKS.md`.
//!
//! `cargo bench -p fitroom-processor --bench frame` (`--features bench-libblur` for the
//! libblur rows: libblur is a dependency of this benchmark only, so it is not compiled
//! for `cargo test`).

#![allow(clippy::unwrap_used)]

#[path = "../tests/support/mod.rs"]
mod support;

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use fitroom_processor::body_dimensions::{BodyInput, RawFrame, measure_body};
use fitroom_processor::depth_optimization::{
    DepthInput, FilterSettings, GaussianKernel, InstructionSet, OptimizedDepth,
};
use fitroom_processor::floor::{FloorEstimator, FloorInput};
use fitroom_processor::sphere_fitting::fit_spheres;
use fitroom_processor::{FilterMode, FrameProcessor, ProcessorConfig, ProportionTable};
use fitroom_shared_types::{
    FrameMeasurement, JOINT_COUNT, Measure, SensorPreset, SphereMeasurement,
};
#[cfg(feature = "bench-libblur")]
use libblur::{
    BlurImage, BlurImageMut, ConvolutionMode, EdgeMode, EdgeMode2D, FastBlurChannels,
    GaussianBlurParams, IeeeBinaryConvolutionMode, ThreadingPolicy,
};

const PRESETS: [SensorPreset; 4] = [
    SensorPreset::KinectV1,
    SensorPreset::AzureNfov,
    SensorPreset::AzureWfov,
    SensorPreset::Realsense720p,
];

fn settings(mode: FilterMode) -> FilterSettings {
    FilterSettings {
        mode,
        fill_holes: true,
        hole_min_weight: 0.3,
    }
}

fn gaussian(c: &mut Criterion) {
    let mut group = c.benchmark_group("gaussian-full-frame-5x5");
    let kernel = GaussianKernel::new(5, 1.1).unwrap();
    for preset in PRESETS {
        let k = preset.intrinsics();
        let (w, h) = (k.width as usize, k.height as usize);
        // Every pixel is subject: the filter covers the whole frame, like OpenCV's.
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
        let mut out = OptimizedDepth::new();
        for mode in [FilterMode::Paper, FilterMode::Normalized] {
            group.bench_function(format!("fitroom-{mode:?}/{preset}"), |b| {
                b.iter(|| {
                    out.optimize(black_box(&input), &kernel, &settings(mode))
                        .unwrap()
                })
            });
            // The same filter on each instruction set the CPU has (the default above is
            // the one `GaussianKernel::new` measured fastest), at the kinect-v1 size only
            // to keep the run short.
            if preset != SensorPreset::KinectV1 {
                continue;
            }
            for set in InstructionSet::available() {
                let kernel = kernel.clone().with_instruction_set(set).unwrap();
                group.bench_function(format!("fitroom-{mode:?}-{set:?}/{preset}"), |b| {
                    b.iter(|| {
                        out.optimize(black_box(&input), &kernel, &settings(mode))
                            .unwrap()
                    })
                });
            }
        }
        #[cfg(feature = "bench-libblur")]
        libblur_rows(&mut group, &depth, w, h, preset);
    }
    group.finish();
}

#[cfg(feature = "bench-libblur")]
fn libblur_rows(
    group: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    depth: &[u16],
    w: usize,
    h: usize,
    preset: SensorPreset,
) {
    {
        let src_f32: Vec<f32> = depth.iter().map(|&d| f32::from(d)).collect();
        let src = BlurImage::borrow(&src_f32, w as u32, h as u32, FastBlurChannels::Plane);
        let mut dst_buf = vec![0f32; w * h];
        group.bench_function(format!("libblur-f32/{preset}"), |b| {
            b.iter(|| {
                let mut dst =
                    BlurImageMut::borrow(&mut dst_buf, w as u32, h as u32, FastBlurChannels::Plane);
                libblur::gaussian_blur_f32(
                    black_box(&src),
                    &mut dst,
                    GaussianBlurParams::new(5, 1.1),
                    EdgeMode2D::new(EdgeMode::Reflect101),
                    ThreadingPolicy::Single,
                    IeeeBinaryConvolutionMode::Normal,
                )
                .unwrap()
            })
        });
        let _ = ConvolutionMode::Exact;
    }
}

fn stages(c: &mut Criterion) {
    let mut group = c.benchmark_group("stages");
    let config = ProcessorConfig::default();
    let kernel = config.kernel().unwrap();
    let table = ProportionTable::ansur2_fitted().unwrap();
    for preset in PRESETS {
        let frame = support::typical(preset);
        let view = frame.view();
        let k = frame.intrinsics();
        let input = DepthInput {
            width: k.width as usize,
            height: k.height as usize,
            depth: view.depth,
            labels: view.labels,
            subject: 1,
            depth_unit_mm: 1.0,
        };
        let mut depth = OptimizedDepth::new();
        for mode in [FilterMode::Normalized, FilterMode::Paper] {
            group.bench_function(format!("alg1-{mode:?}/{preset}"), |b| {
                b.iter(|| {
                    depth
                        .optimize(black_box(&input), &kernel, &settings(mode))
                        .unwrap()
                })
            });
        }
        group.bench_function(format!("alg1-Normalized-rayon/{preset}"), |b| {
            b.iter(|| {
                depth
                    .optimize_parallel(
                        black_box(&input),
                        &kernel,
                        &settings(FilterMode::Normalized),
                    )
                    .unwrap()
            })
        });
        depth
            .optimize(&input, &kernel, &settings(FilterMode::Normalized))
            .unwrap();
        let mut spheres = [SphereMeasurement::default(); JOINT_COUNT];
        group.bench_function(format!("alg2-spheres/{preset}"), |b| {
            b.iter(|| {
                fit_spheres(
                    black_box(&depth),
                    &k,
                    &frame.header.joints,
                    config.spheres,
                    &mut spheres,
                )
            })
        });
        let floor_input = FloorInput {
            intrinsics: &k,
            depth: view.depth,
            labels: view.labels,
            depth_unit_mm: 1.0,
            joints: &frame.header.joints,
            reported: None,
            reported_up: None,
            installed: None,
        };
        let mut floor = FloorEstimator::new();
        let plane = floor.update(&floor_input).map(|(plane, _)| plane);
        // Steady state: the session's plane refined by one more frame.
        group.bench_function(format!("floor-refine/{preset}"), |b| {
            b.iter(|| floor.update(black_box(&floor_input)))
        });
        let body = BodyInput {
            depth: &depth,
            intrinsics: &k,
            joints: &frame.header.joints,
            floor: plane,
            raw: Some(RawFrame {
                depth: view.depth,
                labels: view.labels,
                subject: 1,
                depth_unit_mm: 1.0,
            }),
        };
        group.bench_function(format!("table1-body/{preset}"), |b| {
            b.iter(|| measure_body(black_box(&body), &config.body, &table))
        });
        // The girths alone (issue 25: at most 0.5 ms a frame at 640×480), on the stature
        // the frame measures.
        let stature = measure_body(&body, &config.body, &table)[Measure::Height.index()];
        let model = config.body.girth_model();
        group.bench_function(format!("girths/{preset}"), |b| {
            b.iter(|| fitroom_processor::girths::measure_girths(black_box(&body), stature, &model))
        });
        // The girths with a shopper's turn (issue 25): the frame's widths added to the
        // turn's table and the turn's girths fused again, as the processor does per frame.
        let mut fusion = fitroom_processor::turn::TurnFusion::new();
        let yaw = fitroom_processor::turn::body_yaw_deg(&frame.header.joints, plane.as_ref());
        group.bench_function(format!("girths-and-turn/{preset}"), |b| {
            b.iter(|| {
                let g =
                    fitroom_processor::girths::measure_girths(black_box(&body), stature, &model);
                fusion.follow(1, 0);
                fusion.add(yaw.unwrap_or(0.0), &g.sections);
                fusion.girths(stature.unwrap_or(f32::NAN))
            })
        });
        // The same with the shoulders' earlier method (the deltoids' circles), side by
        // side with the default surface outline.
        let contour = fitroom_processor::body_dimensions::BodyConfig {
            shoulder_width: fitroom_processor::body_dimensions::ShoulderWidthMethod::Contour,
            ..config.body.clone()
        };
        group.bench_function(format!("table1-body-contour/{preset}"), |b| {
            b.iter(|| measure_body(black_box(&body), &contour, &table))
        });
        for parallel in [false, true] {
            let mut processor = FrameProcessor::new(ProcessorConfig {
                parallel,
                ..ProcessorConfig::default()
            })
            .unwrap();
            let mut out = FrameMeasurement::empty(0, 0, 0);
            let name = if parallel { "frame-rayon" } else { "frame" };
            group.bench_function(format!("{name}/{preset}"), |b| {
                b.iter(|| processor.process(black_box(view), &mut out))
            });
            assert_eq!(out.status(), Ok(()));
        }
        // The same frame as a pipeline sees it: each call reads a copy no earlier call
        // touched since, one of enough copies to overflow the last-level cache (64 MiB),
        // as a new frame in shared memory is. `frame` re-reads one frame from a warm
        // cache; the difference is what the cold read costs.
        let frame_bytes = view.depth.len() * 2 + view.labels.len();
        let copies: Vec<(Vec<u16>, Vec<u8>)> = (0..(64 << 20) / frame_bytes.max(1) + 1)
            .map(|_| (view.depth.to_vec(), view.labels.to_vec()))
            .collect();
        let mut processor = FrameProcessor::new(ProcessorConfig::default()).unwrap();
        let mut out = FrameMeasurement::empty(0, 0, 0);
        let mut next = 0usize;
        group.bench_function(format!("frame-cold/{preset}"), |b| {
            b.iter(|| {
                let (depth, labels) = &copies[next];
                next = (next + 1) % copies.len();
                let cold = fitroom_shared_types::FrameView {
                    header: view.header,
                    depth,
                    labels,
                };
                processor.process(black_box(cold), &mut out)
            })
        });
        assert_eq!(out.status(), Ok(()));
    }
    group.finish();
}

/// The frames `fitroom loadtest` sends ([`support::sensor_cycle`]), measured as the
/// processor's hop inside the pipeline measures them, so the hop can be compared with its
/// benchmark for the same frames. `frame-sensor` processes the 90 frames in turn, each
/// call a frame no call touched for 89 calls (83 MB apart: read from memory, as a new
/// frame in shared memory is at best from the last-level cache); `frame-sensor-warm`
/// times only a second call on the same frame, everything in cache.
fn sensor_frames(c: &mut Criterion) {
    let frames = support::sensor_cycle();
    let mut group = c.benchmark_group("stages");
    let preset = fitroom_world::synthetic::SyntheticConfig::default().preset;
    let mut processor = FrameProcessor::new(ProcessorConfig::default()).unwrap();
    let mut out = FrameMeasurement::empty(0, 0, 0);
    let mut next = 0usize;
    group.bench_function(format!("frame-sensor/{preset}"), |b| {
        b.iter(|| {
            let (header, payload) = &frames[next];
            next = (next + 1) % frames.len();
            processor.process_frame(black_box(header), payload, &mut out);
        })
    });
    assert_eq!(out.status(), Ok(()));
    group.bench_function(format!("frame-sensor-warm/{preset}"), |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                let (header, payload) = &frames[next];
                next = (next + 1) % frames.len();
                processor.process_frame(header, payload, &mut out);
                let start = std::time::Instant::now();
                processor.process_frame(black_box(header), payload, &mut out);
                total += start.elapsed();
            }
            total
        })
    });
    assert_eq!(out.status(), Ok(()));
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2))
        .sample_size(40);
    targets = gaussian, stages, sensor_frames
}
criterion_main!(benches);
