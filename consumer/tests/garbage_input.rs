//! Nothing panics on any input, and every frame stays accounted for: arbitrary
//! `FrameMeasurement` bytes (NaN, huge codes, unknown flags, timestamps in any order)
//! mixed with plausible frames that complete windows.

#![allow(clippy::unwrap_used)]

use fitroom_consumer::{Averaging, ConsumerConfig, SessionEvent, SessionTracker, WindowConfig};
use fitroom_shared_types::{
    FrameMeasurement, Joint, Measure, PARAMETERS_VERSION, RadiusBound, Sphere, SphereMeasurement,
};
use proptest::prelude::*;

const SIZE: usize = std::mem::size_of::<FrameMeasurement>();

/// A frame of one of three subjects on one of two sources, measured or rejected.
fn plausible(subject: u32, source_id: u32, height_mm: f32, rejected: u32) -> FrameMeasurement {
    let mut m = FrameMeasurement::empty(0, 0, subject);
    m.source_id = source_id;
    m.rejected = rejected;
    m.set_measure(Measure::Height, Ok(height_mm));
    m.set_measure(Measure::ShoulderWidth, Ok(height_mm / 4.2));
    m.spheres[Joint::Torso.index()] = SphereMeasurement::fitted(Sphere {
        center_mm: [0.0, 100.0, 2500.0],
        radius_mm: height_mm / 12.0,
        bound: RadiusBound::Depth,
    });
    m
}

#[derive(Clone, Debug)]
enum Input {
    /// Any bytes at all.
    Bytes(Vec<u8>),
    /// A plausible frame, `u64` µs after the previous plausible one.
    Plausible(Box<FrameMeasurement>, u64),
}

fn input() -> impl Strategy<Value = Input> {
    prop_oneof![
        1 => proptest::collection::vec(any::<u8>(), SIZE).prop_map(Input::Bytes),
        4 => (0u32..3, 0u32..2, 0u64..80_000, prop_oneof![1500.0f32..2000.0, Just(f32::NAN), Just(-1.0)],
              prop_oneof![8 => Just(0u32), 1 => 1u32..9, 1 => any::<u32>()])
            .prop_map(|(subject, source, step, h, rej)| {
                Input::Plausible(Box::new(plausible(subject, source, h, rej)), step)
            }),
    ]
}

fn config() -> impl Strategy<Value = ConsumerConfig> {
    (
        1u32..8,
        prop_oneof![Just(0u64), 50u64..500],
        0usize..3,
        1u32..5,
        1u64..300,
        1u32..4,
    )
        .prop_map(
            |(frames, max_span_ms, estimator, leave, gap, max_sessions)| {
                let mut c = ConsumerConfig {
                    window: WindowConfig {
                        frames,
                        max_span_ms,
                    },
                    averaging: [
                        Averaging::Mean,
                        Averaging::Median,
                        Averaging::TrimmedMean { trim_fraction: 0.2 },
                    ][estimator],
                    ..ConsumerConfig::default()
                };
                c.session.leave_after_frames = leave;
                c.session.max_gap_ms = gap;
                c.session.max_open_sessions = max_sessions;
                c
            },
        )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_measurements_never_panic_and_stay_accounted_for(
        config in config(),
        inputs in proptest::collection::vec(input(), 0..300),
    ) {
        let frames = config.window.frames;
        let max_sessions = config.session.max_open_sessions as usize;
        let mut t = SessionTracker::new(config).unwrap();
        let mut events = Vec::new();
        let mut clock_us = 0u64;
        let mut last_session = 0;
        for (i, input) in inputs.into_iter().enumerate() {
            let m = match input {
                Input::Bytes(bytes) => bytemuck::pod_read_unaligned::<FrameMeasurement>(&bytes),
                Input::Plausible(m, step_us) => {
                    clock_us += step_us;
                    FrameMeasurement { frame_id: i as u64, timestamp_us: clock_us, ..*m }
                }
            };
            events.clear();
            t.push_events(&m, &mut events);
            for e in &events {
                match e {
                    SessionEvent::Started { session, .. } => {
                        prop_assert!(*session > last_session, "session numbers increase");
                        last_session = *session;
                    }
                    SessionEvent::Window { window, parameters: p } => {
                        prop_assert!(*window >= 1);
                        prop_assert_eq!(p.version, PARAMETERS_VERSION);
                        prop_assert_eq!(p.frames_used, frames, "only complete windows");
                        prop_assert!(p.first_timestamp_us <= p.last_timestamp_us);
                        prop_assert!(p.session >= 1 && p.session <= last_session);
                        for v in p.body_mm.iter().chain(&p.body_stddev_mm) {
                            prop_assert!(v.is_nan() || (v.is_finite() && *v >= 0.0));
                        }
                        for s in &p.spheres {
                            prop_assert!(s.frames_used <= frames);
                            prop_assert_eq!(s.frames_used == 0, s.radius_mm.is_nan());
                        }
                        // The JSON form never fails, whatever the values.
                        prop_assert!(!p.to_json_line().is_empty());
                    }
                    SessionEvent::Ended { .. } => {}
                }
            }
            let s = t.stats();
            prop_assert_eq!(s.frames_in, (i + 1) as u64);
            prop_assert_eq!(s.frames_in, s.end_of_stream + s.frames_used + s.frames_rejected);
            prop_assert_eq!(s.frames_rejected, s.rejected.iter().sum::<u64>());
            prop_assert_eq!(s.frames_used, s.frames_emitted + s.frames_discarded + t.frames_pending());
            prop_assert_eq!(s.sessions_started, s.sessions_ended_total() + t.open_sessions() as u64);
            prop_assert!(t.open_sessions() <= max_sessions);
        }
        events.clear();
        t.end_all(&mut events);
        prop_assert_eq!(t.open_sessions(), 0);
        prop_assert_eq!(t.frames_pending(), 0);
    }

    #[test]
    fn push_returns_exactly_the_windows_push_events_reports(
        inputs in proptest::collection::vec(input(), 0..200),
    ) {
        let config = ConsumerConfig {
            window: WindowConfig { frames: 3, max_span_ms: 0 },
            ..ConsumerConfig::default()
        };
        let mut a = SessionTracker::new(config.clone()).unwrap();
        let mut b = SessionTracker::new(config).unwrap();
        let mut clock_us = 0u64;
        let mut events = Vec::new();
        for input in inputs {
            let m = match input {
                Input::Bytes(bytes) => bytemuck::pod_read_unaligned::<FrameMeasurement>(&bytes),
                Input::Plausible(m, step_us) => {
                    clock_us += step_us;
                    FrameMeasurement { timestamp_us: clock_us, ..*m }
                }
            };
            events.clear();
            b.push_events(&m, &mut events);
            let from_events: Vec<_> = events.iter().filter_map(|e| match e {
                SessionEvent::Window { parameters, .. } => Some(parameters.to_json_line()),
                _ => None,
            }).collect();
            let from_push: Vec<_> = a.push(&m).iter().map(|p| p.to_json_line()).collect();
            prop_assert_eq!(from_push, from_events);
        }
        prop_assert_eq!(a.stats(), b.stats());
    }
}
