//! Cost of Alg. 4's averaging: one measurement pushed into a session's window, and the
//! push that completes a 30-frame window (estimate of 11 measures and 15 spheres plus
//! contract 3), for each estimator.

use std::hint::black_box;

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use fitroom_consumer::{Averaging, ConsumerConfig, SessionTracker};
use fitroom_shared_types::{
    FrameMeasurement, JOINT_COUNT, Joint, Measure, RadiusBound, Sphere, SphereMeasurement,
};

const FRAMES: u64 = 30;

fn measured(i: u64) -> FrameMeasurement {
    let mut m = FrameMeasurement::empty(i, i * 1_000_000 / 30, 1);
    for (k, measure) in Measure::ALL.into_iter().enumerate() {
        m.set_measure(measure, Ok(300.0 + k as f32 * 100.0 + (i % 7) as f32));
    }
    for joint in Joint::ALL {
        m.spheres[joint.index()] = SphereMeasurement::fitted(Sphere {
            center_mm: [joint.index() as f32 * 10.0, 500.0, 3000.0 + (i % 5) as f32],
            radius_mm: 60.0 + (i % 3) as f32,
            bound: RadiusBound::Depth,
        });
    }
    m
}

fn tracker(averaging: Averaging) -> SessionTracker {
    let tracker = SessionTracker::new(ConsumerConfig {
        averaging,
        ..ConsumerConfig::default()
    });
    match tracker {
        Ok(t) => t,
        Err(e) => panic!("default config with {averaging:?} is invalid: {e}"),
    }
}

fn bench_averaging(c: &mut Criterion) {
    let frames: Vec<FrameMeasurement> = (0..FRAMES).map(measured).collect();
    assert_eq!(frames[0].spheres.len(), JOINT_COUNT);
    for averaging in [
        Averaging::Mean,
        Averaging::Median,
        Averaging::TrimmedMean { trim_fraction: 0.1 },
    ] {
        let name = averaging.name();
        // A steady stream: 29 of 30 pushes only join the window, 1 completes it.
        c.bench_function(&format!("push_stream_{name}"), |b| {
            let mut t = tracker(averaging);
            let mut events = Vec::with_capacity(4);
            let mut i = 0u64;
            b.iter(|| {
                // Only the timestamp must move on; the values cycle.
                let mut m = frames[(i % FRAMES) as usize];
                m.timestamp_us = i * 1_000_000 / 30;
                i += 1;
                events.clear();
                t.push_events(black_box(&m), &mut events);
                black_box(events.len())
            });
            assert_eq!(t.stats().frames_used, i);
        });
        // The push that completes a window, from a window holding 29 frames.
        c.bench_function(&format!("complete_window_{name}"), |b| {
            b.iter_batched_ref(
                || {
                    let mut t = tracker(averaging);
                    let mut events = Vec::with_capacity(4);
                    for m in &frames[..FRAMES as usize - 1] {
                        t.push_events(m, &mut events);
                    }
                    events.clear();
                    (t, events)
                },
                |(t, events)| {
                    t.push_events(black_box(&frames[FRAMES as usize - 1]), events);
                    black_box(events.len())
                },
                BatchSize::SmallInput,
            );
        });
    }
}

criterion_group!(benches, bench_averaging);
criterion_main!(benches);
