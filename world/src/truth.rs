//! Ground truth of a synthetic subject: contract 2's `truth.json`
//! ([`Truth`], defined with the recording format in `fitroom_producer::truth`) computed
//! from the body the synthetic sensor renders.
//!
//! The dimensions come from the body geometry where the body defines them (stature =
//! floor to vertex, shoulder width = the distance of the acromia on the surface, by
//! contract 3's rule: [`Body::surface_acromion`]) and from the ANSUR II row
//! the body was built to (breadths, lengths, hip height, head height of
//! [`AnsurSubject::head_height_mm`]). The collision radius of a joint is the distance
//! from the joint centre to the nearest surface point of the posed body. The chest,
//! waist and hip girths and the chest depth are measured on the body's trunk as a tape
//! measures them ([`crate::girths::girths_for`], ISO 8559-1, the rule of the subject's
//! sex).

pub use fitroom_producer::truth::{SphereRadii, Truth};

use crate::anthropometry::AnsurSubject;
use crate::body::{Body, Pose};
use crate::landmarks::AcromionRule;

/// Contract 3's shoulder width of `subject` built as `body`: the surface acromia's
/// distance, found with the arms in the A-pose whatever `body`'s pose (the rule needs
/// the outline to turn from the shoulder into the arm, which a T-pose's arm does not; a
/// person's shoulder width is the same in any pose). A mesh body stands only in the
/// A-pose, so its own acromia are used.
#[must_use]
pub fn shoulder_width_mm(subject: &AnsurSubject, body: &Body) -> f32 {
    let a_pose;
    let reference = if body.mesh.is_some()
        || body.arm_abduction_deg == Pose::APose.arm_abduction_deg(subject)
    {
        body
    } else {
        a_pose = Body::build(subject, Pose::APose, 0.0);
        &a_pose
    };
    (reference.surface_acromion(0, AcromionRule::TRUTH)
        - reference.surface_acromion(1, AcromionRule::TRUTH))
    .norm()
}

/// The truth of `subject` built as `body` (body coordinates, at rest).
#[must_use]
pub fn truth_of(subject: &AnsurSubject, body: &Body) -> Truth {
    let row = subject.truth();
    let girths = crate::girths::girths_for(body, subject.sex);
    Truth {
        stature_mm: body.vertex.y,
        shoulder_width_mm: shoulder_width_mm(subject, body),
        bideltoid_breadth_mm: row.bideltoid_breadth_mm,
        hip_breadth_mm: row.hip_breadth_mm,
        head_breadth_mm: row.head_breadth_mm,
        head_height_mm: row.head_height_mm,
        forearm_hand_length_mm: row.forearm_hand_length_mm,
        hand_length_mm: row.hand_length_mm,
        hip_height_mm: row.hip_height_mm,
        sphere_radius_mm: SphereRadii(body.sphere_radii_mm()),
        chest_girth_mm: girths.chest(),
        waist_girth_mm: girths.waist(),
        hip_girth_mm: girths.hip(),
        chest_depth_mm: girths.chest_depth(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anthropometry::{Sex, embedded_subject};

    #[test]
    fn truth_json_has_the_contract_keys_and_round_trips() {
        let s = embedded_subject(Sex::Male, 0).unwrap();
        let truth = truth_of(&s, &Body::build(&s, Pose::APose, 0.0));
        let json = serde_json::to_value(truth).unwrap();
        let keys: Vec<&str> = json
            .as_object()
            .unwrap()
            .keys()
            .map(String::as_str)
            .collect();
        for key in [
            "stature_mm",
            "shoulder_width_mm",
            "bideltoid_breadth_mm",
            "hip_breadth_mm",
            "head_breadth_mm",
            "head_height_mm",
            "forearm_hand_length_mm",
            "hand_length_mm",
            "hip_height_mm",
            "sphere_radius_mm",
            "chest_girth_mm",
            "waist_girth_mm",
            "hip_girth_mm",
            "chest_depth_mm",
        ] {
            assert!(keys.contains(&key), "{key}");
        }
        assert_eq!(keys.len(), 14);
        assert_eq!(json["sphere_radius_mm"].as_object().unwrap().len(), 15);
        let back: Truth = serde_json::from_value(json).unwrap();
        assert_eq!(back, truth);
        assert_eq!(truth.stature_mm, 1776.0);
        // The surface acromia lie outside the row's palpated biacromial breadth (401).
        let body = Body::build(&s, Pose::APose, 0.0);
        let surface = (body.surface_acromion(0, AcromionRule::TRUTH)
            - body.surface_acromion(1, AcromionRule::TRUTH))
        .norm();
        assert_eq!(truth.shoulder_width_mm, surface);
        assert!((401.0..431.0).contains(&surface), "{surface}");
    }

    #[test]
    fn the_shoulder_width_is_the_person_s_in_any_pose() {
        let s = embedded_subject(Sex::Female, 10).unwrap();
        let a = truth_of(&s, &Body::build(&s, Pose::APose, 0.0)).shoulder_width_mm;
        for pose in [Pose::TPose, Pose::ArmsDown] {
            let t = truth_of(&s, &Body::build(&s, pose, 0.0)).shoulder_width_mm;
            assert_eq!(t, a, "{pose:?}");
        }
    }

    #[test]
    fn the_girths_are_the_trunk_s_by_the_subject_s_sex_in_any_pose() {
        let s = embedded_subject(Sex::Female, 10).unwrap();
        let body = Body::build(&s, Pose::APose, 0.0);
        let a = truth_of(&s, &body);
        let g = crate::girths::girths_for(&body, Sex::Female);
        assert_eq!(a.chest_girth_mm, Some(g.chest_mm));
        assert_eq!(a.waist_girth_mm, Some(g.waist_mm));
        assert_eq!(a.hip_girth_mm, Some(g.hip_mm));
        assert_eq!(a.chest_depth_mm, Some(g.chest_depth_mm));
        for pose in [Pose::TPose, Pose::ArmsDown] {
            let t = truth_of(&s, &Body::build(&s, pose, 0.0));
            for (x, y) in [
                (a.chest_girth_mm, t.chest_girth_mm),
                (a.waist_girth_mm, t.waist_girth_mm),
                (a.hip_girth_mm, t.hip_girth_mm),
                (a.chest_depth_mm, t.chest_depth_mm),
            ] {
                let (x, y) = (x.unwrap(), y.unwrap());
                assert!((x - y).abs() < 1.0, "{pose:?}: {x} vs {y}");
            }
        }
    }
}
