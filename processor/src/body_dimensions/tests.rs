//! Table 1's tests: a hand-made figure measured in mm, the contour shoulder width's
//! deltoids and seeds, the crown cut's terms, and each reason a measure is not made.

use super::*;
use crate::depth_optimization::tests::TestFrame;

const Z: f32 = 2000.0;
/// mm per pixel at Z.
const MM_PER_PX: f32 = Z / 250.0;

fn intrinsics() -> CameraIntrinsics {
    CameraIntrinsics {
        width: 100,
        height: 200,
        fx: 250.0,
        fy: 250.0,
        cx: 49.5,
        cy: 99.5,
    }
}

/// A box "body" (columns 40..=59, rows 20..=179) with a separate left arm (columns
/// 70..=72, rows 60..=130), everything at 2000 mm.
fn figure() -> (TestFrame, [JointSample; JOINT_COUNT]) {
    let mut frame = TestFrame::new(100, 200);
    frame.rect(40, 59, 20, 179, 2000);
    frame.rect(70, 72, 60, 130, 2000);
    let k = intrinsics();
    let mut joints = [JointSample::default(); JOINT_COUNT];
    let mut put = |j: Joint, u: f32, v: f32| {
        joints[j.index()] = JointSample {
            position_mm: k.point_in_camera(u, v, Z),
            confidence: 1.0,
        };
    };
    put(Joint::Head, 50.0, 30.0);
    put(Joint::Neck, 50.0, 40.0);
    put(Joint::LeftShoulder, 60.0, 40.0);
    put(Joint::RightShoulder, 40.0, 40.0);
    put(Joint::Torso, 50.0, 80.0);
    put(Joint::LeftHip, 45.0, 120.0);
    put(Joint::RightHip, 55.0, 120.0);
    put(Joint::LeftElbow, 71.0, 80.0);
    put(Joint::LeftHand, 71.0, 120.0);
    put(Joint::LeftFoot, 45.0, 175.0);
    put(Joint::RightFoot, 55.0, 175.0);
    (frame, joints)
}

/// The hand-made figures' shoulders are rectangles and discs: these tests pin the
/// contour method (`crate::shoulders` has the surface method's).
fn config() -> BodyConfig {
    BodyConfig {
        shoulder_width: ShoulderWidthMethod::Contour,
        hand_joint_past_wrist: 0.0,
        direct_depth: DirectDepth::Surface,
        combine: Combine::Mean,
        ..BodyConfig::default()
    }
}

fn measure(frame: &TestFrame, joints: &[JointSample; JOINT_COUNT]) -> Measures {
    let depth = frame.unfiltered();
    let k = intrinsics();
    let input = BodyInput {
        depth: &depth,
        intrinsics: &k,
        joints,
        raw: None,
        floor: None,
    };
    measure_body(&input, &config(), &ProportionTable::paper_canon().unwrap())
}

fn close(m: &Measures, measure: Measure, expected: f32) {
    let got = m[measure.index()].unwrap_or_else(|e| panic!("{measure}: {e}"));
    assert!(
        (got - expected).abs() < 0.05,
        "{measure}: {got}, expected {expected}"
    );
}

#[test]
fn measures_a_hand_made_figure_in_mm() {
    let (frame, joints) = figure();
    let m = measure(&frame, &joints);
    // Rows 20..=179: edges at 19.5 and 179.5.
    close(&m, Measure::HeightDirect, 160.0 * MM_PER_PX);
    // Head joint 10.5 px below the top edge.
    close(&m, Measure::HeadHeight, 2.0 * 10.5 * MM_PER_PX);
    close(&m, Measure::HeadWidth, 20.0 * MM_PER_PX);
    close(&m, Measure::HipHeight, 59.5 * MM_PER_PX);
    // Elbow (row 80) to the arm's end edge (130.5) plus the arm's half-width 1.5 px.
    close(&m, Measure::ElbowFingertip, (50.5 + 1.5) * MM_PER_PX);
    close(&m, Measure::WristFingertip, 10.5 * MM_PER_PX);
    close(&m, Measure::ShoulderWidthDirect, 20.0 * MM_PER_PX + 40.0);
    close(&m, Measure::HipWidth, 20.0 * MM_PER_PX);
    close(&m, Measure::TorsoHeight, 80.0 * MM_PER_PX);
    // Eq. 6–7 with the 7-head canon.
    let heights = [
        160.0 * MM_PER_PX,
        7.0 * 21.0 * MM_PER_PX,
        1.75 * 59.5 * MM_PER_PX,
        3.5 * 52.0 * MM_PER_PX,
        7.0 * 10.5 * MM_PER_PX,
    ];
    close(&m, Measure::Height, heights.iter().sum::<f32>() / 5.0);
    close(
        &m,
        Measure::ShoulderWidth,
        (20.0 * MM_PER_PX + 40.0 + 3.0 * 20.0 * MM_PER_PX) / 2.0,
    );
}

/// A torso with a shoulder line and two round deltoid caps (spheres) of radius 12 px
/// centred at columns 70 and 130 of row 60 (at 2000 mm), in a 200 × 200 image; shoulder
/// joints `bias_px` off the caps' centres.
fn shoulders(bias_px: [f32; 2]) -> (TestFrame, CameraIntrinsics, [JointSample; JOINT_COUNT]) {
    let mut frame = TestFrame::new(200, 200);
    frame.rect(85, 115, 40, 55, 2000); // neck
    frame.rect(72, 128, 52, 70, 2000); // clavicles' line
    frame.rect(78, 122, 60, 190, 2000); // torso
    for cu in [70i32, 130] {
        for v in 40..80i32 {
            for u in cu - 14..=cu + 14 {
                let d2 = (u - cu).pow(2) + (v - 60).pow(2);
                if d2 <= 144 {
                    // A sphere's front, its centre at Z.
                    let front = Z - (144.0 - d2 as f32).sqrt() * MM_PER_PX;
                    frame.depth[v as usize * 200 + u as usize] = front.round() as u16;
                    frame.labels[v as usize * 200 + u as usize] = 1;
                }
            }
        }
    }
    let k = CameraIntrinsics {
        width: 200,
        height: 200,
        fx: 250.0,
        fy: 250.0,
        cx: 99.5,
        cy: 99.5,
    };
    let mut joints = [JointSample::default(); JOINT_COUNT];
    let mut put = |j: Joint, u: f32, v: f32| {
        joints[j.index()] = JointSample {
            position_mm: k.point_in_camera(u, v, Z),
            confidence: 1.0,
        };
    };
    put(Joint::LeftShoulder, 130.0 + bias_px[0], 60.0 + bias_px[1]);
    put(Joint::RightShoulder, 70.0 - bias_px[0], 60.0 - bias_px[1]);
    (frame, k, joints)
}

fn shoulder_width(
    frame: &TestFrame,
    k: &CameraIntrinsics,
    joints: &[JointSample; JOINT_COUNT],
) -> f32 {
    let depth = frame.unfiltered();
    let input = BodyInput {
        depth: &depth,
        intrinsics: k,
        joints,
        raw: None,
        floor: None,
    };
    let config = BodyConfig {
        shoulder_width: ShoulderWidthMethod::Contour,
        ..config()
    };
    let m = measure_body(&input, &config, &ProportionTable::paper_canon().unwrap());
    m[Measure::ShoulderWidthDirect.index()].unwrap()
}

#[test]
fn shoulder_width_comes_from_the_deltoids_not_the_joints() {
    // The caps' centres are 60 px apart; each acromion 20 mm beyond.
    let expected = 60.0 * MM_PER_PX + 40.0;
    for bias in [[0.0, 0.0], [3.0, -2.5], [-3.0, 2.0]] {
        let (frame, k, joints) = shoulders(bias);
        let got = shoulder_width(&frame, &k, &joints);
        // Half a pixel each side: the caps are drawn in whole pixels.
        assert!(
            (got - expected).abs() < MM_PER_PX,
            "joints {bias:?} px off: {got} mm, expected {expected}"
        );
    }
}

#[test]
fn a_lost_shoulder_joint_is_seeded_from_the_other_across_the_neck() {
    let expected = 60.0 * MM_PER_PX + 40.0;
    let (frame, k, mut joints) = shoulders([3.0, -2.0]);
    joints[Joint::RightShoulder.index()].confidence = 0.0;
    let depth = frame.unfiltered();
    let width = |joints: &[JointSample; JOINT_COUNT]| {
        let input = BodyInput {
            depth: &depth,
            intrinsics: &k,
            joints,
            raw: None,
            floor: None,
        };
        measure_body(&input, &config(), &ProportionTable::paper_canon().unwrap())
            [Measure::ShoulderWidthDirect.index()]
    };
    // No neck to mirror across: not measured.
    assert_eq!(width(&joints), Err(NotMeasuredReason::JointLost));
    joints[Joint::Neck.index()] = JointSample {
        position_mm: k.point_in_camera(101.0, 47.0, Z),
        confidence: 1.0,
    };
    let got = width(&joints).unwrap();
    assert!(
        (got - expected).abs() < MM_PER_PX,
        "{got} mm, expected {expected}"
    );
}

#[test]
fn shoulders_with_no_round_cap_fall_back_to_the_joints() {
    // Arms held out sideways along the shoulder line: the contour is no cap.
    let (mut frame, k, joints) = shoulders([4.0, 0.0]);
    frame.rect(5, 195, 46, 74, 2000);
    let got = shoulder_width(&frame, &k, &joints);
    let expected = 68.0 * MM_PER_PX + 40.0;
    assert!(
        (got - expected).abs() < 0.01,
        "{got} mm, expected {expected}"
    );
}

#[test]
fn head_cut_off_by_the_image_top_is_kept_out_of_the_mean() {
    let (mut frame, joints) = figure();
    frame.rect(40, 59, 0, 19, 2000);
    let m = measure(&frame, &joints);
    assert_eq!(
        m[Measure::HeightDirect.index()],
        Err(NotMeasuredReason::HeadCutOff)
    );
    assert_eq!(
        m[Measure::HeadHeight.index()],
        Err(NotMeasuredReason::HeadCutOff)
    );
    // Height is still estimated, from hip height and the arm alone.
    let expected = (1.75 * 59.5 + 3.5 * 52.0 + 7.0 * 10.5) * MM_PER_PX / 3.0;
    close(&m, Measure::Height, expected);
}

/// The floor 640 mm below the camera (level): the box figure's bottom edge (row
/// 179.5 at 2000 mm) stands on it.
const FLOOR: FloorPlane = FloorPlane {
    point_mm: [0.0, -640.0, 0.0],
    normal: [0.0, 1.0, 0.0],
};

/// Height above `FLOOR` of image row `v` at `Z`.
fn row_height_mm(v: f32) -> f32 {
    (99.5 - v) * MM_PER_PX + 640.0
}

/// The box figure over `FLOOR`, its raw frame and the plane passed in, by `config`.
fn measure_over_floor(
    frame: &TestFrame,
    joints: &[JointSample; JOINT_COUNT],
    config: &BodyConfig,
) -> Measures {
    let depth = frame.unfiltered();
    let k = intrinsics();
    let input = BodyInput {
        depth: &depth,
        intrinsics: &k,
        joints,
        raw: Some(RawFrame {
            depth: &frame.depth,
            labels: &frame.labels,
            subject: 1,
            depth_unit_mm: 1.0,
        }),
        floor: Some(FLOOR),
    };
    measure_body(&input, config, &ProportionTable::ansur2_fitted().unwrap())
}

fn put(joints: &mut [JointSample; JOINT_COUNT], joint: Joint, u: f32, v: f32) {
    joints[joint.index()] = JointSample {
        position_mm: intrinsics().point_in_camera(u, v, Z),
        confidence: 1.0,
    };
}

/// Only these joints tracked (the rest lost), so that one term is all eq. 7 has.
fn only(joints: &mut [JointSample; JOINT_COUNT], keep: &[Joint]) {
    for j in Joint::ALL {
        if !keep.contains(&j) {
            joints[j.index()].confidence = 0.0;
        }
    }
}

#[test]
fn crown_cut_with_the_head_joint_in_view_is_the_head_joint_plus_half_a_head() {
    let (mut frame, mut joints) = figure();
    frame.rect(40, 59, 0, 19, 2000); // the crown runs off the image's top
    let config = BodyConfig::default();
    // The head joint 5 rows below the top: half a head above it is above the top row.
    put(&mut joints, Joint::Head, 50.0, 5.0);
    only(&mut joints, &[Joint::Head]);
    let m = measure_over_floor(&frame, &joints, &config);
    assert_eq!(
        m[Measure::HeightDirect.index()],
        Err(NotMeasuredReason::HeadCutOff)
    );
    close(
        &m,
        Measure::Height,
        row_height_mm(5.0) + FITTED_HEAD_JOINT_TO_VERTEX_MM,
    );
    // The head joint 30 rows down: head joint + half a head is below what the top row
    // shows, and the vertex is at least that high.
    put(&mut joints, Joint::Head, 50.0, 30.0);
    let m = measure_over_floor(&frame, &joints, &config);
    assert!(row_height_mm(30.0) + FITTED_HEAD_JOINT_TO_VERTEX_MM < row_height_mm(0.0));
    close(&m, Measure::Height, row_height_mm(0.0));
    // Alone (`height-from`), the term is reported as it is.
    let alone = BodyConfig {
        height_from: HeightFrom::HeadJoint,
        ..BodyConfig::default()
    };
    let m = measure_over_floor(&frame, &joints, &alone);
    close(
        &m,
        Measure::Height,
        row_height_mm(30.0) + FITTED_HEAD_JOINT_TO_VERTEX_MM,
    );
}

#[test]
fn head_out_of_view_gives_height_from_the_shoulders() {
    let (mut frame, mut joints) = figure();
    frame.rect(40, 59, 0, 19, 2000);
    // The head joint above the image, the shoulders 30 rows down.
    put(&mut joints, Joint::Head, 50.0, -10.0);
    put(&mut joints, Joint::LeftShoulder, 58.0, 30.0);
    put(&mut joints, Joint::RightShoulder, 42.0, 30.0);
    only(
        &mut joints,
        &[Joint::Head, Joint::LeftShoulder, Joint::RightShoulder],
    );
    let m = measure_over_floor(&frame, &joints, &BodyConfig::default());
    let expected = FITTED_STATURE_PER_ACROMIAL_HEIGHT
        * (row_height_mm(30.0) + FITTED_SHOULDER_JOINT_BELOW_ACROMION_MM);
    assert!(expected > row_height_mm(0.0));
    close(&m, Measure::Height, expected);
    // A shoulder off the silhouette (a tracker's guess outside the body) is not used.
    put(&mut joints, Joint::LeftShoulder, 80.0, 30.0);
    let m = measure_over_floor(&frame, &joints, &BodyConfig::default());
    close(&m, Measure::Height, expected);
    put(&mut joints, Joint::RightShoulder, 20.0, 30.0);
    let m = measure_over_floor(&frame, &joints, &BodyConfig::default());
    assert_eq!(
        m[Measure::Height.index()],
        Err(NotMeasuredReason::NoEstimate)
    );
}

#[test]
fn crown_in_view_leaves_the_crown_cut_terms_out() {
    let (frame, joints) = figure();
    let m = measure_over_floor(&frame, &joints, &BodyConfig::default());
    // Were the crown-cut terms in eq. 7, near-zero sigmas would make them the height.
    let heavy = BodyConfig {
        crown_cut_sigma_mm: [0.01, 0.01],
        ..BodyConfig::default()
    };
    let h = measure_over_floor(&frame, &joints, &heavy);
    assert!(m[Measure::HeightDirect.index()].is_ok());
    assert_eq!(m[Measure::Height.index()], h[Measure::Height.index()]);
    // They are made all the same (for `height-from`).
    let alone = BodyConfig {
        height_from: HeightFrom::HeadJoint,
        ..BodyConfig::default()
    };
    let a = measure_over_floor(&frame, &joints, &alone);
    close(
        &a,
        Measure::Height,
        row_height_mm(30.0) + FITTED_HEAD_JOINT_TO_VERTEX_MM,
    );
    assert!(
        (a[Measure::Height.index()].unwrap() - m[Measure::Height.index()].unwrap()).abs() > 1.0
    );
}

#[test]
fn feet_cut_off_by_the_image_bottom_are_flagged() {
    let (mut frame, joints) = figure();
    frame.rect(40, 59, 180, 199, 2000);
    let m = measure(&frame, &joints);
    assert_eq!(
        m[Measure::HeightDirect.index()],
        Err(NotMeasuredReason::FeetCutOff)
    );
    assert_eq!(
        m[Measure::HipHeight.index()],
        Err(NotMeasuredReason::FeetCutOff)
    );
    assert!(m[Measure::HeadHeight.index()].is_ok());
}

#[test]
fn arm_over_the_torso_is_limb_over_body() {
    let (frame, mut joints) = figure();
    let k = intrinsics();
    for (j, u, v) in [
        (Joint::LeftElbow, 57.0, 90.0),
        (Joint::LeftHand, 57.0, 120.0),
    ] {
        joints[j.index()].position_mm = k.point_in_camera(u, v, Z);
    }
    let m = measure(&frame, &joints);
    assert_eq!(
        m[Measure::ElbowFingertip.index()],
        Err(NotMeasuredReason::LimbOverBody)
    );
    assert_eq!(
        m[Measure::WristFingertip.index()],
        Err(NotMeasuredReason::LimbOverBody)
    );
    assert!(m[Measure::Height.index()].is_ok());
}

#[test]
fn lost_joints_give_joint_lost_and_no_estimate() {
    let (frame, mut joints) = figure();
    for j in &mut joints {
        j.confidence = 0.0;
    }
    let m = measure(&frame, &joints);
    assert_eq!(
        m[Measure::HeadHeight.index()],
        Err(NotMeasuredReason::JointLost)
    );
    assert_eq!(
        m[Measure::HipHeight.index()],
        Err(NotMeasuredReason::JointLost)
    );
    assert_eq!(
        m[Measure::ShoulderWidthDirect.index()],
        Err(NotMeasuredReason::JointLost)
    );
    assert_eq!(
        m[Measure::ShoulderWidth.index()],
        Err(NotMeasuredReason::NoEstimate)
    );
    // The direct height needs no joint.
    close(&m, Measure::HeightDirect, 160.0 * MM_PER_PX);
}

#[test]
fn implausible_values_are_rejected() {
    let (mut frame, joints) = figure();
    // A 20 px tall "body" at 2 m is 160 mm: not a person.
    frame = {
        let mut f = TestFrame::new(frame.width, frame.height);
        f.rect(40, 59, 100, 119, 2000);
        f
    };
    let m = measure(&frame, &joints);
    assert_eq!(
        m[Measure::HeightDirect.index()],
        Err(NotMeasuredReason::Implausible)
    );
}
