//! Accuracy against the synthetic sensor's ground truth (`fitroom_world::synthetic`):
//! ANSUR II people from the ODD rows (the fitted proportion table saw only the even
//! ones), A-pose, kinect-v1 at 3 m. Noise off: every frame within sane bounds. Noise on:
//! the 30-frame (one second) average, mean absolute error over the people. The
//! averaging here is a plain mean of the per-frame optimised values (the consumer's
//! Alg. 4 is the real one).

#![allow(clippy::unwrap_used)]

use fitroom_processor::{FrameProcessor, ProcessorConfig};
use fitroom_shared_types::{
    FrameHeader, FrameMeasurement, FrameView, Measure, SensorPreset, frame_payload_len,
    split_frame_mut,
};
use fitroom_world::anthropometry::Sex;
use fitroom_world::body::Pose;
use fitroom_world::faults::SensorFaults;
use fitroom_world::synthetic::{SyntheticConfig, SyntheticSensor};

const PEOPLE: [(Sex, usize); 6] = [
    (Sex::Male, 1),
    (Sex::Male, 1001),
    (Sex::Male, 3001),
    (Sex::Female, 11),
    (Sex::Female, 777),
    (Sex::Female, 1503),
];

/// Per-frame (height, shoulder width) errors of `frames` frames, and the truth.
fn errors(sex: Sex, row: usize, faults: SensorFaults, frames: u64) -> Vec<(f32, f32)> {
    errors_of(sex, row, faults, frames, Measure::ShoulderWidth)
}

/// Per-frame (height, `shoulder`) errors of `frames` frames.
fn errors_of(
    sex: Sex,
    row: usize,
    faults: SensorFaults,
    frames: u64,
    shoulder: Measure,
) -> Vec<(f32, f32)> {
    let config = SyntheticConfig {
        preset: SensorPreset::KinectV1,
        sex,
        row,
        pose: Pose::APose,
        faults,
        seed: 7 + row as u64,
        ..SyntheticConfig::default()
    };
    let mut sensor = SyntheticSensor::new(config).unwrap();
    let truth = *sensor.truth().unwrap();
    let k = SensorPreset::KinectV1.intrinsics();
    let mut payload = vec![0u16; frame_payload_len(k.width, k.height)];
    let mut header = bytemuck::Zeroable::zeroed();
    let mut processor = FrameProcessor::new(ProcessorConfig::default()).unwrap();
    let mut out = FrameMeasurement::empty(0, 0, 0);
    let mut result = Vec::new();
    for frame in 0..frames {
        {
            let (depth, labels) = split_frame_mut(&mut payload, k.width, k.height).unwrap();
            assert!(
                sensor
                    .render_frame(frame, &mut header, depth, labels)
                    .unwrap()
            );
        }
        let h: &FrameHeader = &header;
        processor.process(FrameView::new(h, &payload).unwrap(), &mut out);
        assert_eq!(out.status(), Ok(()), "{sex:?} {row} frame {frame}");
        let height = out.measure(Measure::Height).unwrap();
        let shoulder = out.measure(shoulder).unwrap();
        result.push((
            height - truth.stature_mm,
            shoulder - truth.shoulder_width_mm,
        ));
    }
    result
}

#[test]
fn noise_free_frames_measure_height_and_shoulder_width_within_sane_bounds() {
    for (sex, row) in PEOPLE {
        for (frame, (dh, dw)) in errors(sex, row, SensorFaults::none(), 2)
            .into_iter()
            .enumerate()
        {
            println!("{sex:?} {row} frame {frame}: height {dh:+.1} mm, shoulder width {dw:+.1} mm");
            assert!(dh.abs() < 20.0, "{sex:?} {row}: height off by {dh}");
            // 20 mm, not 15: the fitted combination (`combine = "fitted"`) also takes in
            // the head-width term, whose one ratio for both sexes overshoots women.
            assert!(dw.abs() < 20.0, "{sex:?} {row}: shoulder width off by {dw}");
        }
    }
}

#[test]
fn one_second_average_with_sensor_noise_stays_within_sane_bounds() {
    let (mut height_mae, mut shoulder_mae) = (0.0, 0.0);
    for (sex, row) in PEOPLE {
        let e = errors(sex, row, SensorFaults::default(), 30);
        let n = e.len() as f32;
        let dh = e.iter().map(|x| x.0).sum::<f32>() / n;
        let dw = e.iter().map(|x| x.1).sum::<f32>() / n;
        println!(
            "{sex:?} {row}: 30-frame mean error height {dh:+.1} mm, shoulder width {dw:+.1} mm"
        );
        height_mae += dh.abs() / PEOPLE.len() as f32;
        shoulder_mae += dw.abs() / PEOPLE.len() as f32;
    }
    println!(
        "MAE over {} people: height {height_mae:.1} mm, shoulder width {shoulder_mae:.1} mm",
        PEOPLE.len()
    );
    // The aim is 10 mm and 15 mm; measured 2026-12-14: 11.0 mm and 19.3 mm (see
    // processor/BENCHMARKS.md). These bounds catch regressions, not the aim.
    assert!(height_mae <= 20.0, "height MAE {height_mae:.1} mm");
    assert!(
        shoulder_mae <= 30.0,
        "shoulder width MAE {shoulder_mae:.1} mm"
    );
}

#[test]
fn a_tracker_bias_on_the_shoulder_joints_does_not_move_the_direct_shoulder_width() {
    // An exact image of a breathing, swaying body with exact joints, then the same with
    // the tracker's per-subject joint bias (15 mm per coordinate: it moves the joints'
    // distance by ≈ 17 mm on average). The direct width comes from the deltoids'
    // contour; the joints only seed it, and the seed only picks which whole pixels the
    // first fit takes in (a few mm on one still frame, averaged out over a moving one).
    let mut exact = SensorFaults::none();
    exact.sway.enabled = true;
    exact.breathing.enabled = true;
    let mut biased = exact;
    biased.joint_bias.enabled = true;
    let mean = |faults, sex, row| {
        let e = errors_of(sex, row, faults, 10, Measure::ShoulderWidthDirect);
        e.iter().map(|e| e.1).sum::<f32>() / e.len() as f32
    };
    let (mut moved, mut mae) = (0.0, 0.0);
    for &(sex, row) in &PEOPLE {
        let (dw0, dw1) = (mean(exact, sex, row), mean(biased, sex, row));
        println!("{sex:?} {row}: direct shoulder width {dw0:+.1} mm, joints biased {dw1:+.1} mm");
        moved += (dw1 - dw0).abs() / PEOPLE.len() as f32;
        mae += dw1.abs() / PEOPLE.len() as f32;
    }
    assert!(
        moved <= 3.0,
        "the joints' bias moved the width by {moved:.1} mm on average"
    );
    assert!(mae <= 10.0, "direct shoulder width MAE {mae:.1} mm");
}
