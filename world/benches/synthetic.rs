//! The synthetic sensor's two speed targets at 640×480 (kinect-v1), faults on:
//!
//! - `live`: every frame ray-cast from the body geometry plus the faults. 30 frames/s at
//!   ≤ 50 % of one core needs a median ≤ 16.7 ms per frame.
//! - `cycle`: the motion cycle pre-rendered once, per frame a copy plus the faults.
//!   ≥ 1,000 frames/s needs a median ≤ 1 ms per frame.
//!
//! Run: `cargo bench -p fitroom-world --bench synthetic`.

#![allow(clippy::unwrap_used)]

use std::hint::black_box;

use bytemuck::Zeroable;
use criterion::{Criterion, criterion_group, criterion_main};
use fitroom_producer::source::FrameSource;
use fitroom_shared_types::FrameHeader;
use fitroom_world::synthetic::{RenderMode, SyntheticConfig, SyntheticSensor};

fn bench_mode(c: &mut Criterion, name: &str, mode: RenderMode) {
    let mut sensor = SyntheticSensor::new(SyntheticConfig {
        mode,
        ..SyntheticConfig::default()
    })
    .unwrap();
    let n = sensor.intrinsics().pixel_count();
    let mut header = FrameHeader::zeroed();
    let mut depth = vec![0u16; n];
    let mut labels = vec![0u8; n];
    c.bench_function(name, |b| {
        b.iter(|| {
            sensor
                .next_frame(&mut header, &mut depth, &mut labels)
                .unwrap();
            black_box((&depth, &labels));
        });
    });
}

fn synthetic(c: &mut Criterion) {
    bench_mode(c, "synthetic/live_640x480_faults_on", RenderMode::Live);
    bench_mode(c, "synthetic/cycle_640x480_faults_on", RenderMode::Cycle);
}

criterion_group!(benches, synthetic);
criterion_main!(benches);
