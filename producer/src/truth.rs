//! Ground truth of a synthetic subject: contract 2's `truth.json`, with exactly its keys.
//!
//! The dimensions come from the body geometry where the body defines them (stature =
//! floor to vertex, shoulder width = the acromia's distance) and from the ANSUR II row
//! the body was built to (breadths, lengths, hip height, head height of
//! [`AnsurSubject::head_height_mm`]). The collision radius of a joint is the distance
//! from the joint centre to the nearest surface point of the posed body.

use fitroom_shared_types::{JOINT_COUNT, Joint};
use serde::de::{MapAccess, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::anthropometry::AnsurSubject;
use crate::body::Body;

/// One true collision radius per joint, serialised as a map keyed by contract-1 names
/// in contract-1 order.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SphereRadii(pub [f32; JOINT_COUNT]);

impl SphereRadii {
    #[must_use]
    pub fn get(&self, joint: Joint) -> f32 {
        self.0[joint.index()]
    }
}

impl Serialize for SphereRadii {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut map = serializer.serialize_map(Some(JOINT_COUNT))?;
        for joint in Joint::ALL {
            map.serialize_entry(joint.name(), &self.0[joint.index()])?;
        }
        map.end()
    }
}

impl<'de> Deserialize<'de> for SphereRadii {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct RadiiVisitor;
        impl<'de> Visitor<'de> for RadiiVisitor {
            type Value = SphereRadii;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a map from the 15 joint names to radii in mm")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<SphereRadii, A::Error> {
                let mut radii = [f32::NAN; JOINT_COUNT];
                while let Some((name, radius)) = map.next_entry::<String, f32>()? {
                    // Unknown keys are ignored (contract 2 is forward compatible).
                    if let Some(joint) = Joint::from_name(&name) {
                        radii[joint.index()] = radius;
                    }
                }
                if let Some(missing) = Joint::ALL.iter().find(|j| radii[j.index()].is_nan()) {
                    return Err(serde::de::Error::custom(format!(
                        "no radius for joint `{missing}`"
                    )));
                }
                Ok(SphereRadii(radii))
            }
        }
        deserializer.deserialize_map(RadiiVisitor)
    }
}

/// Contract 2's `truth.json`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Truth {
    pub stature_mm: f32,
    /// Biacromial breadth.
    pub shoulder_width_mm: f32,
    pub bideltoid_breadth_mm: f32,
    pub hip_breadth_mm: f32,
    pub head_breadth_mm: f32,
    /// Vertex to chin.
    pub head_height_mm: f32,
    pub forearm_hand_length_mm: f32,
    pub hand_length_mm: f32,
    /// Trochanterion height.
    pub hip_height_mm: f32,
    pub sphere_radius_mm: SphereRadii,
}

impl Truth {
    /// The truth of `subject` built as `body` (body coordinates, at rest).
    #[must_use]
    pub fn of(subject: &AnsurSubject, body: &Body) -> Self {
        let row = subject.truth();
        Truth {
            stature_mm: body.vertex.y,
            shoulder_width_mm: (body.acromia[0] - body.acromia[1]).norm(),
            bideltoid_breadth_mm: row.bideltoid_breadth_mm,
            hip_breadth_mm: row.hip_breadth_mm,
            head_breadth_mm: row.head_breadth_mm,
            head_height_mm: row.head_height_mm,
            forearm_hand_length_mm: row.forearm_hand_length_mm,
            hand_length_mm: row.hand_length_mm,
            hip_height_mm: row.hip_height_mm,
            sphere_radius_mm: SphereRadii(body.sphere_radii_mm()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anthropometry::{Sex, embedded_subject};
    use crate::body::Pose;

    #[test]
    fn truth_json_has_the_contract_keys_and_round_trips() {
        let s = embedded_subject(Sex::Male, 0).unwrap();
        let truth = Truth::of(&s, &Body::build(&s, Pose::APose, 0.0));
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
        ] {
            assert!(keys.contains(&key), "{key}");
        }
        assert_eq!(keys.len(), 10);
        assert_eq!(json["sphere_radius_mm"].as_object().unwrap().len(), 15);
        let back: Truth = serde_json::from_value(json).unwrap();
        assert_eq!(back, truth);
        assert_eq!(truth.stature_mm, 1776.0);
        assert!((truth.shoulder_width_mm - 401.0).abs() < 1e-3);
    }

    #[test]
    fn rejects_radii_without_every_joint() {
        let err = serde_json::from_str::<SphereRadii>(r#"{"head": 80}"#).unwrap_err();
        assert!(err.to_string().contains("neck"), "{err}");
    }
}
