//! The processor on noise-free renders of real ANSUR II people (the producer's analytic
//! body and pinhole renderer): spheres stay inside the body, measures land near the
//! truth, poses that hide a measure say so.

#![allow(clippy::unwrap_used)]

mod support;

use fitroom_processor::{FrameProcessor, ProcessorConfig};
use fitroom_shared_types::{FrameMeasurement, Joint, Measure, NotMeasuredReason, SensorPreset};
use fitroom_world::anthropometry::Sex;
use fitroom_world::body::{Body, Pose};
use fitroom_world::landmarks::AcromionRule;

/// Contract 3's shoulder width of `body` (the surface acromia's distance).
fn surface_width_mm(body: &Body) -> f32 {
    (body.surface_acromion(0, AcromionRule::TRUTH) - body.surface_acromion(1, AcromionRule::TRUTH))
        .norm()
}

fn measure(frame: &support::RenderedFrame, config: ProcessorConfig) -> FrameMeasurement {
    let mut processor = FrameProcessor::new(config).unwrap();
    let mut out = FrameMeasurement::empty(0, 0, 0);
    processor.process(frame.view(), &mut out);
    out
}

const SUBJECTS: [(Sex, usize); 4] = [
    (Sex::Male, 0),
    (Sex::Male, 1001),
    (Sex::Female, 10),
    (Sex::Female, 777),
];

#[test]
fn sphere_never_reaches_past_the_true_body_surface_by_more_than_a_pixel() {
    for preset in [SensorPreset::KinectV1, SensorPreset::AzureWfov] {
        for (sex, row) in SUBJECTS {
            let frame = support::render(sex, row, Pose::APose, preset, 3000.0);
            let out = measure(&frame, ProcessorConfig::default());
            assert_eq!(out.status(), Ok(()));
            let truth = frame.body.sphere_radii_mm();
            let mut fitted = 0;
            for joint in Joint::ALL {
                let Ok(sphere) = out.sphere(joint) else {
                    continue;
                };
                fitted += 1;
                let footprint = frame.intrinsics().pixel_footprint_mm(sphere.center_mm[2]);
                let true_r = truth[joint.index()];
                assert!(
                    sphere.radius_mm <= true_r + footprint,
                    "{preset} {sex:?} {row} {joint}: fitted {:.1} mm > true {true_r:.1} + {footprint:.1} ({:?})",
                    sphere.radius_mm,
                    sphere.bound
                );
            }
            assert!(
                fitted >= 12,
                "{preset} {sex:?} {row}: only {fitted} spheres"
            );
        }
    }
}

#[test]
fn noise_free_a_pose_measures_are_close_to_the_truth() {
    for (sex, row) in SUBJECTS {
        let frame = support::render(sex, row, Pose::APose, SensorPreset::KinectV1, 3000.0);
        let out = measure(&frame, ProcessorConfig::default());
        let t = frame.subject.truth();
        let width = surface_width_mm(&frame.body);
        let checks = [
            (Measure::HeightDirect, t.stature_mm, 12.0),
            (Measure::HeadHeight, t.head_height_mm, 12.0),
            (Measure::HeadWidth, t.head_breadth_mm, 12.0),
            (Measure::HipHeight, t.hip_height_mm, 12.0),
            // From the shoulders' outline on one still frame, against the surface
            // acromia (contract 3's definition; the ANSUR row's palpated breadth lies
            // 9–25 mm inside them on these primitive shoulders).
            (Measure::ShoulderWidthDirect, width, 12.0),
            (Measure::HipWidth, t.hip_breadth_mm, 15.0),
            (Measure::ElbowFingertip, t.forearm_hand_length_mm, 20.0),
            (Measure::WristFingertip, t.hand_length_mm, 25.0),
            // The proportion estimates carry the population's spread.
            (Measure::Height, t.stature_mm, 80.0),
            (Measure::ShoulderWidth, width, 40.0),
        ];
        for (measure, truth, tolerance) in checks {
            let got = out
                .measure(measure)
                .unwrap_or_else(|e| panic!("{sex:?} {row} {measure}: {e}"));
            println!(
                "{sex:?} {row} {measure}: {got:.1} truth {truth:.1} error {:+.1}",
                got - truth
            );
            assert!(
                (got - truth).abs() <= tolerance,
                "{sex:?} {row} {measure}: {got:.1} vs truth {truth:.1}"
            );
        }
    }
}

/// Issue 10: "a 15 mm joint bias no longer moves the width". The tracker's shoulder
/// joints only say where to look for the acromia on the outline: moved by a tracker's
/// bias (15 mm along X and Y, each shoulder its own way), the width of a still frame
/// stays within 12 mm of the truth and within 10 mm of the exact joints' width.
#[test]
fn a_tracker_s_shoulder_bias_does_not_move_the_surface_width() {
    const BIAS_MM: f32 = 15.0;
    let biases = [
        ([BIAS_MM, BIAS_MM], [-BIAS_MM, BIAS_MM]),
        ([-BIAS_MM, -BIAS_MM], [BIAS_MM, -BIAS_MM]),
        ([BIAS_MM, -BIAS_MM], [BIAS_MM, BIAS_MM]),
        ([-BIAS_MM, BIAS_MM], [-BIAS_MM, -BIAS_MM]),
    ];
    for (sex, row) in SUBJECTS {
        let frame = support::render(sex, row, Pose::APose, SensorPreset::KinectV1, 3000.0);
        let truth = surface_width_mm(&frame.body);
        let exact = measure(&frame, ProcessorConfig::default())
            .measure(Measure::ShoulderWidthDirect)
            .unwrap();
        for (left, right) in biases {
            let mut biased = support::render(sex, row, Pose::APose, SensorPreset::KinectV1, 3000.0);
            for (joint, [dx, dy]) in [(Joint::LeftShoulder, left), (Joint::RightShoulder, right)] {
                let p = &mut biased.header.joints[joint.index()].position_mm;
                p[0] += dx;
                p[1] += dy;
            }
            let got = measure(&biased, ProcessorConfig::default())
                .measure(Measure::ShoulderWidthDirect)
                .unwrap();
            assert!(
                (got - truth).abs() <= 12.0 && (got - exact).abs() <= 10.0,
                "{sex:?} {row}, shoulders moved {left:?} / {right:?} mm: {got:.1} mm, \
                 exact joints {exact:.1}, truth {truth:.1}"
            );
        }
    }
}

#[test]
fn arms_over_the_thighs_hide_the_fingertips_as_limb_over_body() {
    // Arms swung 10° inward: the hands lie over the thighs in the silhouette.
    let subject = fitroom_world::anthropometry::embedded_subject(Sex::Male, 0).unwrap();
    let frame = support::render_with_abduction(subject, -10.0, SensorPreset::KinectV1, 3000.0);
    let out = measure(&frame, ProcessorConfig::default());
    assert_eq!(out.status(), Ok(()));
    assert_eq!(
        out.measure(Measure::ElbowFingertip),
        Err(NotMeasuredReason::LimbOverBody)
    );
    assert_eq!(
        out.measure(Measure::WristFingertip),
        Err(NotMeasuredReason::LimbOverBody)
    );
    // The other estimates still give a height.
    let height = out.measure(Measure::Height).unwrap();
    assert!(
        (height - frame.subject.truth().stature_mm).abs() < 100.0,
        "{height}"
    );
}

#[test]
fn arms_down_with_a_visible_gap_still_measures_the_arm() {
    // The synthetic arms-down pose leaves a pixel of background between hand and thigh
    // at 3 m: the silhouette separates them, so the arm is measured.
    let frame = support::render(Sex::Male, 0, Pose::ArmsDown, SensorPreset::KinectV1, 3000.0);
    let out = measure(&frame, ProcessorConfig::default());
    let t = frame.subject.truth();
    let ef = out.measure(Measure::ElbowFingertip).unwrap();
    assert!((ef - t.forearm_hand_length_mm).abs() < 20.0, "{ef}");
}

#[test]
fn head_above_the_image_is_head_cut_off_not_a_short_person() {
    // 1.5 m away the kinect's 45° vertical field of view cuts the head off.
    let frame = support::render(Sex::Male, 0, Pose::APose, SensorPreset::KinectV1, 1500.0);
    let out = measure(&frame, ProcessorConfig::default());
    assert_eq!(
        out.measure(Measure::HeightDirect),
        Err(NotMeasuredReason::HeadCutOff)
    );
    assert_eq!(
        out.measure(Measure::HeadHeight),
        Err(NotMeasuredReason::HeadCutOff)
    );
}
