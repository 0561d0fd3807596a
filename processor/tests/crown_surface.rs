//! The direct height reads the crown's surface, not the tracker's head joint: moving the
//! head joint 25 mm in depth or 15 mm sideways, with the images unchanged, leaves the
//! height within 1 mm on both body families (issue 24: "test that a measure of the
//! surface does not move when only the joints move"). Taking the joint for the crown's
//! centre moved it 0.2 mm per mm of joint depth (the apex ray's slope), 5 mm here.

#![allow(clippy::unwrap_used)]

mod support;

use fitroom_processor::{FrameProcessor, ProcessorConfig};
use fitroom_shared_types::{FrameHeader, FrameMeasurement, FrameView, Joint, Measure};
use fitroom_world::anthropometry::Sex;
use fitroom_world::body::BodyFamily;
use fitroom_world::faults::SensorFaults;
use fitroom_world::synthetic::SyntheticConfig;

/// One exact frame of `sex`/`row` of `body`, and the true stature.
fn frame(body: BodyFamily, sex: Sex, row: usize) -> (FrameHeader, Vec<u16>, f32) {
    let config = SyntheticConfig {
        body,
        sex,
        row,
        faults: SensorFaults::none(),
        ..SyntheticConfig::default()
    };
    let (header, payload, sensor) = support::synthetic_frame(config, 0);
    (header, payload, sensor.truth().unwrap().stature_mm)
}

/// The frame's direct height and head height with the head joint moved by `shift_mm`.
fn measure(header: &FrameHeader, payload: &[u16], shift_mm: [f32; 3]) -> (f32, f32) {
    let mut h = *header;
    let head = &mut h.joints[Joint::Head.index()].position_mm;
    for (c, d) in head.iter_mut().zip(shift_mm) {
        *c += d;
    }
    let mut processor = FrameProcessor::new(ProcessorConfig::default()).unwrap();
    let mut out = FrameMeasurement::empty(0, 0, 0);
    processor.process(FrameView::new(&h, payload).unwrap(), &mut out);
    (
        out.measure(Measure::HeightDirect).unwrap(),
        out.measure(Measure::HeadHeight).unwrap(),
    )
}

#[test]
fn the_direct_height_does_not_follow_the_head_joint() {
    for (body, sex, row) in [
        (BodyFamily::Mesh, Sex::Female, 11),
        (BodyFamily::Mesh, Sex::Male, 1269),
        (BodyFamily::Primitive, Sex::Female, 10),
        (BodyFamily::Primitive, Sex::Male, 1001),
    ] {
        let (header, payload, truth) = frame(body, sex, row);
        let (at_rest, head_at_rest) = measure(&header, &payload, [0.0; 3]);
        assert!(
            (at_rest - truth).abs() <= 3.0,
            "{body:?} {sex:?} {row}: {at_rest:.1} mm against the true {truth:.1} mm"
        );
        for shift in [[0.0, 0.0, 25.0], [0.0, 0.0, -25.0], [15.0, 0.0, 0.0]] {
            let (moved, head_moved) = measure(&header, &payload, shift);
            assert!(
                (moved - at_rest).abs() <= 1.0,
                "{body:?} {sex:?} {row}: head joint moved {shift:?} mm moved the height \
                 {at_rest:.1} -> {moved:.1}"
            );
            // The joint-centred head height does follow the joint in depth: the shift
            // reached the measurement, so the test can tell.
            if shift[2] != 0.0 {
                assert!(
                    (head_moved - head_at_rest).abs() >= 4.0,
                    "{body:?} {sex:?} {row}: head height {head_at_rest:.1} -> {head_moved:.1}"
                );
            }
        }
    }
}
