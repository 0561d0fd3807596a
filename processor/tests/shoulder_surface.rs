//! The surface shoulder width (`shoulder-width = "surface"`, the default) measures the
//! body, not the tracker: on realistic bodies (`fitroom_world::mesh_body`), moving the
//! two tracked shoulder joints 15 mm outwards or inwards each, with the images
//! unchanged, leaves the width within 3 mm (issue 24), where the joints' own distance
//! moves by the full 30 mm.

#![allow(clippy::unwrap_used)]

mod support;

use fitroom_processor::body_dimensions::ShoulderWidthMethod;
use fitroom_processor::{FrameProcessor, ProcessorConfig};
use fitroom_shared_types::{
    FrameHeader, FrameMeasurement, FrameView, Joint, Measure, SensorPreset, frame_payload_len,
    split_frame_mut,
};
use fitroom_world::anthropometry::Sex;
use fitroom_world::body::BodyFamily;
use fitroom_world::faults::SensorFaults;
use fitroom_world::synthetic::{SyntheticConfig, SyntheticSensor};

/// One frame of `sex`/`row` as a realistic body, exact sensor, and its true width.
fn frame(sex: Sex, row: usize) -> (FrameHeader, Vec<u16>, f32) {
    let config = SyntheticConfig {
        body: BodyFamily::Mesh,
        sex,
        row,
        faults: SensorFaults::none(),
        ..SyntheticConfig::default()
    };
    let (header, payload, sensor) = support::synthetic_frame(config, 0);
    (header, payload, sensor.truth().unwrap().shoulder_width_mm)
}

/// The direct shoulder width of the frame with each shoulder joint moved `out_mm`
/// away from the other (negative: towards it).
fn width(method: ShoulderWidthMethod, header: &FrameHeader, payload: &[u16], out_mm: f32) -> f32 {
    let mut h = *header;
    let (l, r) = (Joint::LeftShoulder.index(), Joint::RightShoulder.index());
    let side = (h.joints[l].position_mm[0] - h.joints[r].position_mm[0]).signum();
    h.joints[l].position_mm[0] += side * out_mm;
    h.joints[r].position_mm[0] -= side * out_mm;
    let mut config = ProcessorConfig::default();
    config.body.shoulder_width = method;
    let mut processor = FrameProcessor::new(config).unwrap();
    let mut out = FrameMeasurement::empty(0, 0, 0);
    processor.process(FrameView::new(&h, payload).unwrap(), &mut out);
    out.measure(Measure::ShoulderWidthDirect).unwrap()
}

#[test]
fn on_realistic_bodies_the_surface_width_does_not_follow_the_shoulder_joints() {
    assert_eq!(
        ProcessorConfig::default().body.shoulder_width,
        ShoulderWidthMethod::Surface
    );
    for (sex, row) in [(Sex::Female, 11), (Sex::Male, 1), (Sex::Male, 1269)] {
        let (header, payload, truth) = frame(sex, row);
        let surface = |out_mm| width(ShoulderWidthMethod::Surface, &header, &payload, out_mm);
        let at_rest = surface(0.0);
        assert!(
            (at_rest - truth).abs() < 10.0,
            "{sex:?} {row}: {at_rest} mm against the true {truth} mm"
        );
        for out_mm in [15.0, -15.0] {
            let moved = surface(out_mm);
            assert!(
                (moved - at_rest).abs() <= 3.0,
                "{sex:?} {row}: joints {out_mm:+} mm each moved the width {at_rest} -> {moved}"
            );
        }
        // The joints' own distance follows them mm for mm: the test can tell.
        let joints = |out_mm| width(ShoulderWidthMethod::Joints, &header, &payload, out_mm);
        let spread = joints(15.0) - joints(-15.0);
        assert!((spread - 60.0).abs() < 1.0, "{spread}");
    }
}

/// The median direct width over `frames` frames of `sex`/`row` (realistic body) with
/// `faults`.
fn median_width(sex: Sex, row: usize, faults: SensorFaults, frames: u64) -> f32 {
    let config = SyntheticConfig {
        body: BodyFamily::Mesh,
        sex,
        row,
        faults,
        ..SyntheticConfig::default()
    };
    median_width_of(config, frames)
}

/// The median direct width over `frames` frames of the synthetic sensor `config` makes.
fn median_width_of(config: SyntheticConfig, frames: u64) -> f32 {
    let mut sensor = SyntheticSensor::new(config).unwrap();
    let k = SensorPreset::KinectV1.intrinsics();
    let mut payload = vec![0u16; frame_payload_len(k.width, k.height)];
    let mut processor = FrameProcessor::new(ProcessorConfig::default()).unwrap();
    let mut out = FrameMeasurement::empty(0, 0, 0);
    let mut widths = Vec::new();
    for frame in 0..frames {
        let mut header: FrameHeader = bytemuck::Zeroable::zeroed();
        {
            let (depth, labels) = split_frame_mut(&mut payload, k.width, k.height).unwrap();
            assert!(
                sensor
                    .render_frame(frame, &mut header, depth, labels)
                    .unwrap()
            );
        }
        processor.process(FrameView::new(&header, &payload).unwrap(), &mut out);
        widths.extend(out.measure(Measure::ShoulderWidthDirect).ok());
    }
    assert!(widths.len() as u64 >= frames / 2, "{widths:?}");
    widths.sort_by(f32::total_cmp);
    widths[widths.len() / 2]
}

#[test]
fn the_middleware_s_label_errors_do_not_widen_the_surface_width() {
    // Labels that bleed onto the room or miss edge pixels (the sensor model's 20 % per
    // edge pixel, two rings) used to widen the realistic bodies' width by 3–5 mm: the
    // outline was the label mask's and its depth the filtered depth along it. The
    // outline and its depth now come from the depth readings.
    for (sex, row) in [(Sex::Female, 11), (Sex::Male, 1269)] {
        let exact = median_width(sex, row, SensorFaults::none(), 1);
        let mut labels_only = SensorFaults::none();
        labels_only.label_errors.enabled = true;
        let labelled = median_width(sex, row, labels_only, 9);
        assert!(
            (labelled - exact).abs() <= 1.5,
            "{sex:?} {row}: exact {exact:.1} mm, with label errors {labelled:.1} mm"
        );
    }
}

/// The median direct width over nine frames of `sex`/`row` (realistic body, swaying,
/// the image otherwise exact) seen by a camera `height_mm` up and pitched `tilt_deg`
/// down, the floor's plane in the frame.
fn width_from_camera(sex: Sex, row: usize, height_mm: f32, tilt_deg: f32) -> f32 {
    let mut faults = SensorFaults::none();
    faults.sway.enabled = true;
    median_width_of(
        SyntheticConfig {
            body: BodyFamily::Mesh,
            sex,
            row,
            faults,
            camera_height_mm: height_mm,
            camera_tilt_deg: tilt_deg,
            report_floor: true,
            ..SyntheticConfig::default()
        },
        9,
    )
}

#[test]
fn a_camera_pitched_down_reads_the_width_a_level_one_does() {
    // Both cameras 1.6 m up see the shoulders along the same rays; only the image plane
    // turns. Measured in the image plane, the outline's heights were the room's × cos 20°
    // and every slope flatter, and the outline was placed at the joint's ray's depth
    // along the optical axis, 17 mm off the room's vertical at the outline: the first of
    // these people read 386.2 mm level and 377.7 mm pitched. In the room's
    // frontal plane through the outline's own rim they agree.
    for (sex, row) in [(Sex::Female, 11), (Sex::Male, 1), (Sex::Male, 1269)] {
        let level = width_from_camera(sex, row, 1600.0, 0.0);
        let pitched = width_from_camera(sex, row, 1600.0, 20.0);
        assert!(
            (pitched - level).abs() <= 2.5,
            "{sex:?} {row}: level {level:.1} mm, pitched 20° down {pitched:.1} mm"
        );
    }
}
