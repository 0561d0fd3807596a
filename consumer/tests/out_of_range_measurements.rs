//! Defence in depth: a `FrameMeasurement` can be injected on the measurements hop, so the
//! session tracker refuses one that carries a value beyond any sensor's range (20 m) —
//! the numbers the processor made of a frame with a joint at 3e38 mm before it checked
//! its input — and never emits a window with a centre beyond 20 m or a radius that is
//! not finite and in range.

#![allow(clippy::unwrap_used)]

use fitroom_consumer::{ConsumerConfig, Rejection, SessionEvent, SessionTracker, WindowConfig};
use fitroom_shared_types::measurement::{MAX_RANGE_MM, point_in_range, value_in_range};
use fitroom_shared_types::{
    FrameMeasurement, JOINT_COUNT, Joint, MEASURE_COUNT, Measure, NoSphereReason, RadiusBound,
    RejectReason, SimulationParametersV2, Sphere, SphereMeasurement,
};
use proptest::prelude::*;

/// Sensor time of frame `i` at 30 fps.
fn ts(i: u64) -> u64 {
    i * 1_000_000 / 30
}

/// A plausible measured frame of subject 1: height, shoulders, every joint's sphere.
fn plausible(i: u64) -> FrameMeasurement {
    let mut m = FrameMeasurement::empty(i, ts(i), 1);
    m.set_measure(Measure::Height, Ok(1756.0));
    m.set_measure(Measure::ShoulderWidth, Ok(415.0));
    for joint in Joint::ALL {
        m.spheres[joint.index()] = SphereMeasurement::fitted(Sphere {
            center_mm: [10.0 * joint.index() as f32, 100.0, 3000.0],
            radius_mm: 60.0,
            bound: RadiusBound::PlusU,
        });
    }
    m
}

/// What the processor made of a frame whose head joint was at z = 3e38 mm before it
/// checked its input: a sphere centred there with a radius of about as much.
fn from_a_joint_at_3e38_mm(i: u64) -> FrameMeasurement {
    let mut m = plausible(i);
    m.spheres[Joint::Head.index()] = SphereMeasurement::fitted(Sphere {
        center_mm: [0.0, 700.0, 3e38],
        radius_mm: 3e38,
        bound: RadiusBound::Depth,
    });
    m
}

fn tracker(frames: u32) -> SessionTracker {
    SessionTracker::new(ConsumerConfig {
        window: WindowConfig {
            frames,
            max_span_ms: 0,
        },
        ..ConsumerConfig::default()
    })
    .unwrap()
}

fn windows(
    t: &mut SessionTracker,
    ms: impl IntoIterator<Item = FrameMeasurement>,
) -> Vec<SimulationParametersV2> {
    let mut events = Vec::new();
    for m in ms {
        t.push_events(&m, &mut events);
    }
    events
        .iter()
        .filter_map(|e| match e {
            SessionEvent::Window { parameters, .. } => Some(*parameters),
            _ => None,
        })
        .collect()
}

/// What a simulator may rely on in a window: every centre within 20 m (or NaN: joint
/// never seen), every radius and measure finite, positive and within 20 m (or NaN).
fn assert_in_range(p: &SimulationParametersV2) -> Result<(), TestCaseError> {
    for (joint, s) in Joint::ALL.iter().zip(&p.spheres) {
        prop_assert!(
            s.center_mm.iter().all(|c| c.is_nan()) || point_in_range(s.center_mm),
            "{joint} centre {:?}",
            s.center_mm
        );
        prop_assert!(
            s.radius_mm.is_nan() || (value_in_range(s.radius_mm) && s.radius_mm > 0.0),
            "{joint} radius {}",
            s.radius_mm
        );
        prop_assert!(s.radius_stddev_mm.is_nan() || value_in_range(s.radius_stddev_mm));
    }
    for measure in Measure::ALL {
        let v = p.body_mm(measure);
        prop_assert!(
            v.is_nan() || (value_in_range(v) && v > 0.0),
            "{measure} {v}"
        );
        let v = p.body_stddev_mm(measure);
        prop_assert!(v.is_nan() || value_in_range(v));
    }
    for v in p.avatar_scale.iter().chain(&p.garment_scale) {
        prop_assert!(v.is_nan() || v.is_finite());
    }
    Ok(())
}

#[test]
fn plausible_frames_make_a_window_in_range() {
    let mut t = tracker(30);
    let w = windows(&mut t, (0..30).map(plausible));
    assert_eq!(w.len(), 1);
    assert_in_range(&w[0]).unwrap();
    assert_eq!(t.stats().rejected(Rejection::OutOfRange), 0);
}

#[test]
fn measurements_of_a_joint_at_3e38_mm_are_rejected_and_never_make_a_window() {
    let mut t = tracker(30);
    let w = windows(&mut t, (0..45).map(from_a_joint_at_3e38_mm));
    assert!(w.is_empty(), "{:?}", w[0].spheres[0]);
    let s = t.stats();
    assert_eq!(s.rejected(Rejection::OutOfRange), 45);
    assert_eq!((s.frames_used, s.sessions_started), (0, 0));
    assert_eq!(Rejection::OutOfRange.label(), "value_out_of_range");
}

#[test]
fn frames_the_processor_rejected_as_out_of_range_make_no_window() {
    let mut t = tracker(30);
    let rejected = (0..45).map(|i| {
        let mut m = FrameMeasurement::empty(i, ts(i), 1);
        m.reject(RejectReason::JointOutOfRange);
        m
    });
    assert!(windows(&mut t, rejected).is_empty());
    let r = Rejection::Processor(RejectReason::JointOutOfRange);
    assert_eq!(t.stats().rejected(r), 45);
    assert_eq!(r.label(), "joint_out_of_range");
    assert_eq!(t.stats().sessions_started, 0);
}

#[test]
fn every_kind_of_value_beyond_20_m_rejects_the_frame() {
    type Edit = fn(&mut FrameMeasurement);
    let edits: [(&str, Edit); 6] = [
        ("measure", |m| m.set_measure(Measure::HipWidth, Ok(1e30))),
        ("negative measure", |m| {
            m.set_measure(Measure::HipWidth, Ok(-1e30))
        }),
        ("radius", |m| m.spheres[3].radius_mm = MAX_RANGE_MM + 1.0),
        ("fitted centre", |m| {
            m.spheres[4].center_mm = [15_000.0, 0.0, 15_000.0]
        }),
        ("unfitted centre", |m| {
            m.spheres[5] =
                SphereMeasurement::missing([0.0, 0.0, 3e38], NoSphereReason::JointOffSubject)
        }),
        ("unknown reason's centre", |m| {
            m.spheres[6].no_sphere = 200;
            m.spheres[6].center_mm = [-3e38, 0.0, 1.0];
        }),
    ];
    for (what, edit) in edits {
        let mut t = tracker(30);
        let frames = (0..30).map(|i| {
            let mut m = plausible(i);
            edit(&mut m);
            m
        });
        assert!(windows(&mut t, frames).is_empty(), "{what}");
        assert_eq!(t.stats().rejected(Rejection::OutOfRange), 30, "{what}");
    }
}

#[test]
fn a_lost_joints_centre_and_non_finite_values_are_ignored_not_rejected() {
    // The processor copies a lost joint's position as it came; the window never uses it.
    let mut t = tracker(30);
    let frames = (0..30).map(|i| {
        let mut m = plausible(i);
        m.spheres[7] = SphereMeasurement::missing([0.0, 0.0, 3e38], NoSphereReason::JointLost);
        // A NaN marked measured is dropped and counted, as before.
        m.set_measure(Measure::HipWidth, Ok(f32::NAN));
        m
    });
    let w = windows(&mut t, frames);
    assert_eq!(w.len(), 1);
    assert_in_range(&w[0]).unwrap();
    assert!(w[0].spheres[7].center_mm.iter().all(|c| c.is_nan()));
    assert_eq!(t.stats().values_ignored, 30);
    assert_eq!(t.stats().rejected(Rejection::OutOfRange), 0);
}

/// Values that break arithmetic, and ordinary ones.
fn wild_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        prop::sample::select(vec![
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            3e38,
            -3e38,
            1e30,
            0.0,
            MAX_RANGE_MM,
            MAX_RANGE_MM + 1.0,
            f32::MAX,
        ]),
        any::<f32>(),
        -30_000.0f32..30_000.0,
        1.0f32..3000.0,
    ]
}

fn wild_measurement() -> impl Strategy<Value = FrameMeasurement> {
    (
        proptest::array::uniform15(prop_oneof![3 => 1.0f32..2500.0, 1 => wild_f32()]),
        proptest::array::uniform15(prop_oneof![4 => Just(0u8), 1 => any::<u8>()]),
        proptest::collection::vec(
            (
                proptest::array::uniform3(prop_oneof![3 => -3000.0f32..3000.0, 1 => wild_f32()]),
                prop_oneof![3 => 1.0f32..300.0, 1 => wild_f32()],
                prop_oneof![4 => Just(0u8), 1 => 1u8..8, 1 => any::<u8>()],
            ),
            JOINT_COUNT,
        ),
    )
        .prop_map(|(values, not_measured, spheres)| {
            let mut m = FrameMeasurement::empty(0, 0, 1);
            assert_eq!(values.len(), MEASURE_COUNT);
            m.measures_mm = values;
            m.not_measured = not_measured;
            for (slot, (center_mm, radius_mm, no_sphere)) in m.spheres.iter_mut().zip(spheres) {
                slot.center_mm = center_mm;
                slot.radius_mm = radius_mm;
                slot.no_sphere = no_sphere;
            }
            m
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// Whatever values the measurements carry, every window the tracker emits is in range.
    #[test]
    fn no_window_ever_carries_a_value_beyond_20_m_or_not_finite(
        frames in 1u32..6,
        ms in proptest::collection::vec(prop_oneof![1 => wild_measurement(), 1 => Just(plausible(0))], 1..60),
    ) {
        let mut t = tracker(frames);
        let ms = ms.into_iter().enumerate().map(|(i, m)| FrameMeasurement {
            frame_id: i as u64,
            timestamp_us: ts(i as u64),
            ..m
        });
        for p in windows(&mut t, ms) {
            assert_in_range(&p)?;
        }
    }
}
