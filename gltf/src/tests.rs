use std::sync::OnceLock;

use fitroom_shared_types::measurement::FloorSource;
use fitroom_shared_types::parameters::{CapsuleParameters, FloorJson};
use fitroom_shared_types::{LAYOUT1_MEASURE_COUNT, SimulationParameters};

use super::*;

fn exporter() -> &'static Exporter {
    static EXPORTER: OnceLock<Exporter> = OnceLock::new();
    EXPORTER.get_or_init(|| Exporter::new(1755.0, 415.0).unwrap())
}

/// The sensor 1 m above the floor, level; the shopper 2.2 m in front of it.
const OFFSET_MM: [f32; 3] = [30.0, -1000.0, 2200.0];

/// A window whose spheres sit on the avatar's own joints (at `OFFSET_MM`).
fn window() -> SimulationParametersJson {
    let mut p: SimulationParameters = bytemuck::Zeroable::zeroed();
    p.version = PARAMETERS_VERSION;
    p.session = 3;
    p.window = 2;
    p.subject = 1;
    p.body_mm = [f32::NAN; LAYOUT1_MEASURE_COUNT];
    p.body_stddev_mm = [f32::NAN; LAYOUT1_MEASURE_COUNT];
    for joint in Joint::ALL {
        let s = &mut p.spheres[joint.index()];
        let a = exporter().avatar().joint(joint) + Vec3::from(OFFSET_MM);
        s.center_mm = a.into();
        s.radius_mm = 40.0 + joint.index() as f32;
        s.frames_used = 30;
    }
    p.avatar_scale = [1.0; 3];
    p.garment_scale = [1.0; 3];
    p.capsules = CapsuleParameters::of_spheres(&p.spheres);
    let mut json = p.to_json();
    json.floor = Some(FloorJson {
        point_mm: [0.0, -1000.0, 2000.0],
        normal: [0.0, 1.0, 0.0],
        source: FloorSource::Estimated,
    });
    json
}

fn parsed(glb: &[u8]) -> serde_json::Value {
    serde_json::from_slice(glb::json_chunk(glb).unwrap()).unwrap()
}

fn node<'a>(doc: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    doc["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|n| n["name"] == name)
        .unwrap_or_else(|| panic!("no node {name}"))
}

fn children<'a>(doc: &'a serde_json::Value, parent: &str) -> Vec<&'a str> {
    node(doc, parent)["children"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| {
            doc["nodes"][i.as_u64().unwrap() as usize]["name"]
                .as_str()
                .unwrap()
        })
        .collect()
}

#[test]
fn a_window_has_15_spheres_named_by_joint_and_10_capsules_named_by_bone() {
    let w = window();
    let doc = parsed(&exporter().glb(&w).unwrap());
    assert_eq!(
        children(&doc, ROOT_NODE),
        ["spheres", "capsules", AVATAR_NODE, SENSOR_NODE]
    );
    let spheres = children(&doc, "spheres");
    let want: Vec<String> = Joint::ALL.iter().map(|&j| sphere_node_name(j)).collect();
    assert_eq!(spheres, want);
    assert_eq!(spheres[0], "sphere_head");
    let capsules = children(&doc, "capsules");
    let want: Vec<String> = Bone::ALL.iter().map(|&b| capsule_node_name(b)).collect();
    assert_eq!(capsules, want);
    assert_eq!(capsules[0], "capsule_left_upper_arm");
    for bone in Bone::ALL {
        let name = capsule_node_name(bone);
        assert_eq!(
            children(&doc, &name),
            [
                format!("{name}_start"),
                format!("{name}_end"),
                format!("{name}_cone")
            ]
        );
    }
    // Every node name is unique (the joint `neck` and the bone `neck` included).
    let mut names: Vec<&str> = doc["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n["name"].as_str().unwrap())
        .collect();
    let count = names.len();
    names.sort_unstable();
    names.dedup();
    assert_eq!(names.len(), count);
    // 1 root + 2 groups + 15 spheres + 10 capsules × 4 + avatar + sensor.
    assert_eq!(count, 1 + 2 + 15 + 40 + 2);
}

#[test]
fn sphere_nodes_are_in_gltf_coordinates_and_metres() {
    let w = window();
    let doc = parsed(&exporter().glb(&w).unwrap());
    let head = node(&doc, "sphere_head");
    let c = w.spheres[0].center_mm.unwrap();
    let t: Vec<f32> = head["translation"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap() as f32)
        .collect();
    assert_eq!(t, [c[0] / 1000.0, c[1] / 1000.0, -c[2] / 1000.0]);
    assert_eq!(head["scale"], serde_json::json!([0.04, 0.04, 0.04]));
    assert_eq!(head["extras"]["joint"], "head");
    // The capsule's ends are its joints' spheres.
    let start = node(&doc, "capsule_left_upper_arm_start");
    assert_eq!(
        start["translation"],
        node(&doc, "sphere_left_shoulder")["translation"]
    );
}

#[test]
fn the_scene_s_extras_are_the_contract_3_object() {
    let w = window();
    let doc = parsed(&exporter().glb(&w).unwrap());
    let scene = &doc["scenes"][doc["scene"].as_u64().unwrap() as usize];
    let back: SimulationParametersJson = serde_json::from_value(scene["extras"].clone()).unwrap();
    assert_eq!(back, w);
    assert_eq!(scene["extras"]["format"], "fitroom-simulation-parameters");
    assert_eq!(doc["asset"]["version"], "2.0");
}

/// The avatar's vertices, glTF coordinates.
fn avatar_positions(exporter: &Exporter, w: &SimulationParametersJson) -> Vec<[f32; 3]> {
    let (root, bin) = exporter.document(w).unwrap();
    let mesh = root
        .meshes
        .iter()
        .find(|m| m.name.as_deref() == Some(AVATAR_NODE))
        .unwrap();
    let accessor = &root.accessors
        [mesh.primitives[0].attributes[&Valid(json::mesh::Semantic::Positions)].value()];
    let view = &root.buffer_views[accessor.buffer_view.unwrap().value()];
    let at = view.byte_offset.unwrap().0 as usize;
    let n = accessor.count.0 as usize;
    bin[at..at + 12 * n]
        .chunks_exact(12)
        .map(|c| [0, 4, 8].map(|k| f32::from_le_bytes([c[k], c[k + 1], c[k + 2], c[k + 3]])))
        .collect()
}

#[test]
fn the_avatar_stands_on_the_floor_where_the_shopper_stands_scaled_by_the_window() {
    let w = window();
    let p = avatar_positions(exporter(), &w);
    assert_eq!(p.len(), 13_380);
    let lo = p.iter().fold(f32::INFINITY, |m, v| m.min(v[1]));
    let hi = p.iter().fold(f32::NEG_INFINITY, |m, v| m.max(v[1]));
    // Soles on the floor 1 m below the sensor, 1.755 m tall.
    assert!((lo + 1.0).abs() < 1e-4, "{lo}");
    assert!((hi - lo - 1.755).abs() < 1e-4, "{}", hi - lo);
    // The avatar's left hand lies where the window's is: the body's left is +x, and
    // 2.2 m in front of the sensor is glTF's -z.
    let mean_z = p.iter().map(|v| v[2]).sum::<f32>() / p.len() as f32;
    assert!((mean_z + 2.2).abs() < 0.1, "{mean_z}");
    // Scaled 10 % taller and 5 % wider: the height follows.
    let mut taller = w.clone();
    taller.scale.avatar = [Some(1.05), Some(1.1), Some(1.05)];
    let p = avatar_positions(exporter(), &taller);
    let lo = p.iter().fold(f32::INFINITY, |m, v| m.min(v[1]));
    let hi = p.iter().fold(f32::NEG_INFINITY, |m, v| m.max(v[1]));
    assert!((hi - lo - 1.1 * 1.755).abs() < 1e-3, "{}", hi - lo);
    assert!((lo + 1.0).abs() < 1e-4, "{lo}");
}

#[test]
fn missing_values_leave_their_nodes_empty_and_nothing_panics() {
    let mut w = window();
    w.spheres[Joint::LeftHand.index()].radius_mm = None;
    w.spheres[Joint::Head.index()].center_mm = Some([f32::INFINITY, 0.0, 1.0]);
    let capsule = &mut w.capsules[Bone::LeftForearm.index()];
    capsule.start_mm = None;
    capsule.start_radius_mm = None;
    capsule.end_mm = None;
    capsule.end_radius_mm = None;
    w.scale.avatar = [None, Some(1.0), None];
    w.floor = None;
    let doc = parsed(&exporter().glb(&w).unwrap());
    let hand = node(&doc, "sphere_left_hand");
    assert!(hand.get("mesh").is_none() && hand["extras"]["fitted"] == false);
    assert!(node(&doc, "sphere_head").get("mesh").is_none());
    let forearm = node(&doc, "capsule_left_forearm");
    assert!(forearm.get("children").is_none());
    assert_eq!(forearm["extras"]["present"], false);
    assert_eq!(node(&doc, AVATAR_NODE)["extras"]["placed"], true);
    // No trunk joint at all: no avatar mesh, still a valid scene.
    for s in &mut w.spheres {
        s.center_mm = None;
    }
    let doc = parsed(&exporter().glb(&w).unwrap());
    assert!(node(&doc, AVATAR_NODE).get("mesh").is_none());
    assert_eq!(children(&doc, "spheres").len(), JOINT_COUNT);
}

#[test]
fn a_window_that_is_not_contract_3_is_an_error_naming_what_is_wrong() {
    let mut w = window();
    w.format = "something-else".to_owned();
    let e = exporter().glb(&w).unwrap_err();
    assert!(e.to_string().contains("something-else"), "{e}");
    let mut w = window();
    w.version = 9;
    assert!(
        exporter()
            .glb(&w)
            .unwrap_err()
            .to_string()
            .contains("version 9")
    );
    let mut w = window();
    let head = w.spheres[0].clone();
    w.spheres[1] = head;
    let e = exporter().glb(&w).unwrap_err();
    assert!(e.to_string().contains("head twice"), "{e}");
    let mut w = window();
    w.capsules[0].end_joint = Joint::Head;
    let e = exporter().glb(&w).unwrap_err();
    assert!(e.to_string().contains("left_upper_arm"), "{e}");
}

#[test]
fn file_names_are_session_dash_window() {
    assert_eq!(file_name(7, 1), "7-1.glb");
}
