//! The girths (issue 25) measure the body's surface, not the tracker's skeleton: what the
//! front of each cross-section shows is the section's own geometry (on a primitive body,
//! whose trunk is elliptic, the front's width and depth are the ellipse's), moving the
//! tracked torso and arm joints leaves the girths where they were, and an arm against the
//! torso, or no floor to measure heights from, gives a reason instead of a number.

#![allow(clippy::unwrap_used)]

mod support;

use fitroom_processor::{FrameProcessor, ProcessorConfig};
use fitroom_shared_types::{
    FrameHeader, FrameMeasurement, FrameView, Joint, Measure, NotMeasuredReason,
};
use fitroom_world::anthropometry::{Sex, embedded_subject};
use fitroom_world::body::{Body, BodyFamily, Pose};
use fitroom_world::faults::SensorFaults;
use fitroom_world::girths::{Slicer, TRUNK_PARTS};
use fitroom_world::synthetic::SyntheticConfig;

fn exact(family: BodyFamily, sex: Sex, row: usize, pose: Pose) -> (FrameHeader, Vec<u16>) {
    let config = SyntheticConfig {
        body: family,
        sex,
        row,
        pose,
        faults: SensorFaults::none(),
        shoppers: Vec::new(),
        ..SyntheticConfig::default()
    };
    let (header, payload, _) = support::synthetic_frame(config, 0);
    (header, payload)
}

fn process(header: &FrameHeader, payload: &[u16]) -> (FrameMeasurement, FrameProcessor) {
    let mut p = FrameProcessor::new(ProcessorConfig::default()).unwrap();
    let mut out = FrameMeasurement::empty(0, 0, 0);
    p.process(FrameView::new(header, payload).unwrap(), &mut out);
    (out, p)
}

#[test]
fn the_front_of_an_elliptic_trunk_is_the_ellipse_s_width_and_depth() {
    for (sex, row) in [(Sex::Male, 0), (Sex::Female, 3)] {
        let (header, payload) = exact(BodyFamily::Primitive, sex, row, Pose::APose);
        let (_, p) = process(&header, &payload);
        let girths = p.last_girths().unwrap();
        let subject = embedded_subject(sex, row).unwrap();
        let slicer = Slicer::new(&Body::build(&subject, Pose::APose, 0.0), TRUNK_PARTS).unwrap();
        // The chest's and the waist's levels (the hips' section takes in the thighs).
        for (level, f) in girths.features.iter().take(2).enumerate() {
            let f = f.unwrap();
            // The waist's level lies on a frustum whose surface slopes: its silhouette
            // edge is a tangent ray's, a few mm inside the horizontal section's.
            let tolerance = [0.03, 0.04][level];
            let truth = slicer.section(f.height_mm).unwrap();
            assert!(
                (f.width_mm - truth.breadth_mm).abs() < 8.0,
                "{sex:?} at {:.0} mm: width {} against {}",
                f.height_mm,
                f.width_mm,
                truth.breadth_mm
            );
            // The section is an ellipse centred on the widest line: its front depth is
            // half its depth, and front arc + its mirror image is its girth.
            assert!(
                (f.depth_mm - 0.5 * truth.depth_mm).abs() < 8.0,
                "{sex:?} at {:.0} mm: front depth {} against {}",
                f.height_mm,
                f.depth_mm,
                0.5 * truth.depth_mm
            );
            let mirrored = f.arc_mm + f.mirror_mm;
            assert!(
                (mirrored - truth.girth_mm).abs() < tolerance * truth.girth_mm,
                "{sex:?} at {:.0} mm: arc + mirror {mirrored} against {}",
                f.height_mm,
                truth.girth_mm
            );
        }
    }
}

#[test]
fn moving_the_joints_does_not_move_the_girths() {
    let (header, payload) = exact(BodyFamily::Mesh, Sex::Female, 5, Pose::APose);
    let (before, _) = process(&header, &payload);
    for (dx, dz) in [(15.0f32, 0.0f32), (-15.0, 0.0), (0.0, 30.0), (0.0, -30.0)] {
        let mut moved = header;
        for joint in [
            Joint::Neck,
            Joint::Torso,
            Joint::LeftHip,
            Joint::RightHip,
            Joint::LeftShoulder,
            Joint::RightShoulder,
            Joint::LeftElbow,
            Joint::RightElbow,
        ] {
            let p = &mut moved.joints[joint.index()].position_mm;
            p[0] += dx;
            p[2] += dz;
        }
        let (after, _) = process(&moved, &payload);
        for m in [
            Measure::ChestGirth,
            Measure::WaistGirth,
            Measure::HipGirth,
            Measure::ChestDepth,
        ] {
            let (a, b) = (before.measures_mm[m.index()], after.measures_mm[m.index()]);
            assert!(a.is_finite(), "{m} not measured: {:?}", before.measure(m));
            assert!(
                (a - b).abs() < 3.0,
                "{m}: {a} → {b} with the joints moved ({dx}, {dz}) mm"
            );
        }
    }
}

#[test]
fn arms_against_the_torso_or_no_floor_give_a_reason_not_a_number() {
    let (header, payload) = exact(BodyFamily::Primitive, Sex::Male, 2, Pose::ArmsDown);
    let (out, _) = process(&header, &payload);
    for m in [Measure::ChestGirth, Measure::WaistGirth] {
        assert_eq!(
            out.measure(m),
            Err(NotMeasuredReason::LimbOverBody),
            "{m} with the arms down"
        );
    }
    let (header, payload) = exact(BodyFamily::Primitive, Sex::Male, 2, Pose::APose);
    let mut config = ProcessorConfig::default();
    config.body.floor = fitroom_processor::body_dimensions::FloorMethod::LowestPixel;
    let mut p = FrameProcessor::new(config).unwrap();
    let mut out = FrameMeasurement::empty(0, 0, 0);
    p.process(FrameView::new(&header, &payload).unwrap(), &mut out);
    assert_eq!(
        out.measure(Measure::ChestGirth),
        Err(NotMeasuredReason::NoEstimate)
    );
}
