//! A steady stream allocates nothing: pushing measurements, completing windows, a shopper
//! leaving and the next one arriving all reuse the tracker's buffers (dhat in testing
//! mode; one test in this binary so no other test's allocations are counted).

use fitroom_consumer::{ConsumerConfig, SessionEvent, SessionTracker};
use fitroom_shared_types::{
    FrameMeasurement, Joint, Measure, RadiusBound, RejectReason, Sphere, SphereMeasurement,
};

#[global_allocator]
static ALLOCATOR: dhat::Alloc = dhat::Alloc;

fn frame(i: u64, subject: u32) -> FrameMeasurement {
    let mut m = FrameMeasurement::empty(i, i * 1_000_000 / 30, subject);
    if subject == 0 {
        m.reject(RejectReason::NoTrackedSubject);
        return m;
    }
    for measure in Measure::ALL {
        m.set_measure(measure, Ok(400.0 + (i % 5) as f32));
    }
    for joint in Joint::ALL {
        m.spheres[joint.index()] = SphereMeasurement::fitted(Sphere {
            center_mm: [0.0, 0.0, 3000.0],
            radius_mm: 70.0 + (i % 3) as f32,
            bound: RadiusBound::Depth,
        });
    }
    m
}

/// Shopper 1 for 100 frames, nobody for 20, shopper 2 for 100, nobody for 20.
fn stream(from: u64) -> impl Iterator<Item = FrameMeasurement> {
    (from..from + 240).map(move |i| {
        let subject = match (i - from) / 20 {
            0..5 => 1,
            5 => 0,
            6..11 => 2,
            _ => 0,
        };
        frame(i, subject)
    })
}

#[test]
fn a_steady_stream_with_sessions_coming_and_going_does_not_allocate() {
    let _profiler = dhat::Profiler::builder().testing().build();
    for config in [
        ConsumerConfig::default(),
        ConsumerConfig::from_toml_str("[averaging]\nestimator = \"median\"\n")
            .unwrap_or_else(|e| panic!("{e}")),
    ] {
        let mut tracker = SessionTracker::new(config).unwrap_or_else(|e| panic!("{e}"));
        let mut events: Vec<SessionEvent> = Vec::with_capacity(16);
        // Warm up: both sessions' windows and the source are created once.
        for m in stream(0) {
            events.clear();
            tracker.push_events(&m, &mut events);
        }
        let before = dhat::HeapStats::get();
        let mut windows = 0;
        for m in stream(240) {
            events.clear();
            tracker.push_events(&m, &mut events);
            windows += events
                .iter()
                .filter(|e| matches!(e, SessionEvent::Window { .. }))
                .count();
        }
        let after = dhat::HeapStats::get();
        assert_eq!(windows, 6, "three windows per shopper");
        assert_eq!(tracker.stats().sessions_started, 4);
        dhat::assert_eq!(after.total_blocks, before.total_blocks);
    }
}
