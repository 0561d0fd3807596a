//! Contract 2's `truth.json`, with exactly its keys: the ground truth of the subject of a
//! recording, as data. Where the numbers come from (a synthetic body and the ANSUR II
//! row it was built to) is `fitroom_world::truth`.

use fitroom_shared_types::{JOINT_COUNT, Joint};
use serde::de::{MapAccess, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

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
    /// Chest (men) / bust (women) girth of the trunk by ISO 8559-1, as a tape measures
    /// it (the convex hull of the trunk's horizontal section). Optional: older
    /// `truth.json` files lack the four girth keys, older readers ignore them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chest_girth_mm: Option<f32>,
    /// Girth at the natural waist (the smallest trunk girth between the lower ribs and
    /// the iliac crest).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub waist_girth_mm: Option<f32>,
    /// Girth at the buttocks' greatest posterior protrusion.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hip_girth_mm: Option<f32>,
    /// Front-to-back extent of the trunk's section at the chest girth's level.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chest_depth_mm: Option<f32>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_radii_without_every_joint() {
        let err = serde_json::from_str::<SphereRadii>(r#"{"head": 80}"#).unwrap_err();
        assert!(err.to_string().contains("neck"), "{err}");
    }

    fn radii_json() -> String {
        let entries: Vec<String> = Joint::ALL
            .iter()
            .map(|j| format!("\"{}\": 50", j.name()))
            .collect();
        format!("{{{}}}", entries.join(", "))
    }

    fn truth_json(extra: &str) -> String {
        format!(
            r#"{{"stature_mm": 1700, "shoulder_width_mm": 400, "bideltoid_breadth_mm": 480,
            "hip_breadth_mm": 350, "head_breadth_mm": 150, "head_height_mm": 230,
            "forearm_hand_length_mm": 470, "hand_length_mm": 190, "hip_height_mm": 880,
            "sphere_radius_mm": {}{extra}}}"#,
            radii_json()
        )
    }

    #[test]
    fn a_truth_without_girths_loads_and_writes_none_of_their_keys() {
        let truth: Truth = serde_json::from_str(&truth_json("")).unwrap();
        assert_eq!(truth.chest_girth_mm, None);
        assert_eq!(truth.chest_depth_mm, None);
        let json = serde_json::to_value(truth).unwrap();
        assert!(json.get("chest_girth_mm").is_none(), "{json}");
        assert_eq!(json.as_object().unwrap().len(), 10);
    }

    #[test]
    fn girths_round_trip() {
        let extra = r#", "chest_girth_mm": 1010.5, "waist_girth_mm": 870,
            "hip_girth_mm": 990, "chest_depth_mm": 250"#;
        let truth: Truth = serde_json::from_str(&truth_json(extra)).unwrap();
        assert_eq!(truth.chest_girth_mm, Some(1010.5));
        assert_eq!(truth.waist_girth_mm, Some(870.0));
        assert_eq!(truth.hip_girth_mm, Some(990.0));
        assert_eq!(truth.chest_depth_mm, Some(250.0));
        let back: Truth = serde_json::from_value(serde_json::to_value(truth).unwrap()).unwrap();
        assert_eq!(back, truth);
    }
}
