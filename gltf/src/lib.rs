//! Every contract-3 window as a binary glTF 2.0 scene (`<session>-<window>.glb`), for
//! Unity, Unreal, Blender and three.js as they are (docs/contracts.md, "Contract 3 as
//! glTF"):
//!
//! - the 15 collision spheres as nodes `sphere_<joint>` (a unit sphere scaled to the
//!   radius), under a node `spheres`;
//! - the 10 capsules as nodes `capsule_<bone>` under `capsules`, each as two spheres
//!   (`capsule_<bone>_start`, `capsule_<bone>_end`) and the cone tangent to both
//!   (`capsule_<bone>_cone`), the way cloth engines take them;
//! - the avatar (`avatar`): MakeHuman's CC0 body at the avatar's reference dimensions,
//!   scaled by the window's avatar scale factors and stood where the shopper stands
//!   ([`avatar`]);
//! - the depth sensor (`sensor`, a camera node at the origin);
//! - all in contract 1's camera coordinates converted to glTF's ([`coords`]), under one
//!   root node `fitroom_window`, with the contract-3 object in the scene's `extras`.
//!
//! Pure: no I/O, no iceoryx2. Bad input (a window not of contract 3, duplicated joints)
//! is an error; a value the window lacks (`null`) leaves its node empty, never a panic.

#![cfg_attr(test, allow(clippy::unwrap_used))]

pub mod avatar;
pub mod coords;
pub mod glb;
pub mod shapes;

use std::collections::BTreeMap;

use fitroom_shared_types::measurement::{point_in_range, value_in_range};
use fitroom_shared_types::parameters::SimulationParametersJson;
use fitroom_shared_types::{
    BONE_COUNT, Bone, JOINT_COUNT, Joint, PARAMETERS_FORMAT, PARAMETERS_VERSION,
};
use fitroom_world::geometry::Vec3;
use gltf_json as json;
use json::validation::{Checked::Valid, USize64};
use json::{Index, Node, Root};
use nalgebra::Matrix3;

pub use avatar::Avatar;
use shapes::Surface;

/// A window that cannot be exported.
#[derive(Debug, thiserror::Error)]
pub enum GltfError {
    /// The window is not a contract-3 object this exporter reads.
    #[error("contract-3 window: {0}")]
    Input(String),
    /// The avatar could not be made.
    #[error("glTF avatar: {0}")]
    Avatar(String),
    /// The document does not serialise (it always should).
    #[error("glTF document: {0}")]
    Json(#[from] serde_json::Error),
    /// More than the 4 GiB a GLB file can hold.
    #[error("glTF: {0} bytes do not fit a GLB file")]
    TooLarge(usize),
}

/// The file a window is written to: `<session>-<window>.glb`.
#[must_use]
pub fn file_name(session: u64, window: u32) -> String {
    format!("{session}-{window}.glb")
}

/// The name of joint `joint`'s sphere node.
#[must_use]
pub fn sphere_node_name(joint: Joint) -> String {
    format!("sphere_{}", joint.name())
}

/// The name of bone `bone`'s capsule node (its parts add `_start`, `_end`, `_cone`).
#[must_use]
pub fn capsule_node_name(bone: Bone) -> String {
    format!("capsule_{}", bone.name())
}

/// The root node's name.
pub const ROOT_NODE: &str = "fitroom_window";
/// The avatar's node and mesh name.
pub const AVATAR_NODE: &str = "avatar";
/// The sensor's camera node name.
pub const SENSOR_NODE: &str = "sensor";
/// The sensor camera's vertical field of view, radians: nominal (contract 3 does not carry
/// the intrinsics): the kinect-v1 preset's 45.3°.
pub const SENSOR_YFOV_RAD: f32 = 45.3 * std::f32::consts::PI / 180.0;
/// Where the avatar mesh comes from (the glTF asset's `copyright`).
pub const AVATAR_CREDIT: &str = "avatar: MakeHuman hm08 base mesh and targets, CC0 1.0 \
     (Data Collection AB, Joel Palmius, Jonas Hauquier); colliders and placement: fitroom";

/// One sphere: centre (camera mm) and radius (mm).
type Ball = (Vec3, f32);

/// What the scene is made of, read from the window and checked.
#[derive(Clone, Debug, Default)]
struct Window {
    centres: [Option<Vec3>; JOINT_COUNT],
    radii: [Option<f32>; JOINT_COUNT],
    capsules: [Option<(Ball, Ball)>; BONE_COUNT],
    avatar_scale: [Option<f32>; 3],
    floor: Option<(Vec3, Vec3)>,
}

fn usable_point(p: Option<[f32; 3]>) -> Option<Vec3> {
    p.filter(|p| point_in_range(*p)).map(Vec3::from)
}

fn usable_radius(r: Option<f32>) -> Option<f32> {
    r.filter(|r| value_in_range(*r) && *r > 0.0)
}

impl Window {
    fn read(w: &SimulationParametersJson) -> Result<Self, GltfError> {
        if w.format != PARAMETERS_FORMAT {
            return Err(GltfError::Input(format!(
                "format {:?}, expected {PARAMETERS_FORMAT:?}",
                w.format
            )));
        }
        if w.version != PARAMETERS_VERSION {
            return Err(GltfError::Input(format!(
                "version {}, this reader knows {PARAMETERS_VERSION}",
                w.version
            )));
        }
        let mut out = Window::default();
        let mut seen = [false; JOINT_COUNT];
        for s in &w.spheres {
            let i = s.joint.index();
            if std::mem::replace(&mut seen[i], true) {
                return Err(GltfError::Input(format!("spheres: {} twice", s.joint)));
            }
            out.centres[i] = usable_point(s.center_mm);
            out.radii[i] = usable_radius(s.radius_mm);
        }
        let ball = |j: Joint| Some((out.centres[j.index()]?, out.radii[j.index()]?));
        if w.capsules.is_empty() {
            // An older writer: the capsules are the bones' spheres (contract 3).
            for bone in Bone::ALL {
                let (a, b) = bone.joints();
                out.capsules[bone.index()] = ball(a).zip(ball(b));
            }
        } else {
            let mut seen = [false; BONE_COUNT];
            for c in &w.capsules {
                let i = c.bone.index();
                if std::mem::replace(&mut seen[i], true) {
                    return Err(GltfError::Input(format!(
                        "capsules: {} twice",
                        c.bone.name()
                    )));
                }
                if (c.start_joint, c.end_joint) != c.bone.joints() {
                    return Err(GltfError::Input(format!(
                        "capsules: {} runs from {} to {}, not from {} to {}",
                        c.bone.name(),
                        c.start_joint,
                        c.end_joint,
                        c.bone.joints().0,
                        c.bone.joints().1
                    )));
                }
                let start = usable_point(c.start_mm).zip(usable_radius(c.start_radius_mm));
                let end = usable_point(c.end_mm).zip(usable_radius(c.end_radius_mm));
                out.capsules[i] = start.zip(end);
            }
        }
        out.avatar_scale = w
            .scale
            .avatar
            .map(|f| f.filter(|f| f.is_finite() && *f > 0.0 && *f <= 100.0));
        out.floor = w.floor.as_ref().and_then(|f| {
            let p = usable_point(Some(f.point_mm))?;
            let n = Vec3::from(f.normal);
            (n.iter().all(|v| v.is_finite()) && n.norm() > 1e-6).then(|| (p, n.normalize()))
        });
        Ok(out)
    }
}

/// Where the avatar goes: `camera = m · body + t` (mm). Up is the floor's normal (the
/// camera's +Y without a floor); the body's left is the shopper's, from the shoulders'
/// and hips' spheres (the camera's +X when neither pair has centres), at right angles to
/// up; its back is left × up. `m` is that rotation times the avatar scale factors (1
/// where the window has none). `t` puts the avatar's trunk joints (head, neck, torso,
/// shoulders, hips) on the window's in the least-squares sense, then, with a floor, its
/// soles on the floor. `None` when the window has no trunk joint.
fn placement(w: &Window, avatar: &Avatar) -> Option<(Matrix3<f32>, Vec3)> {
    let up = w.floor.map_or(Vec3::y(), |(_, n)| n);
    let centre = |j: Joint| w.centres[j.index()];
    let mut left = Vec3::zeros();
    for (l, r) in [
        (Joint::LeftShoulder, Joint::RightShoulder),
        (Joint::LeftHip, Joint::RightHip),
    ] {
        if let (Some(l), Some(r)) = (centre(l), centre(r)) {
            left += l - r;
        }
    }
    let across = |v: Vec3| v - up * up.dot(&v);
    let mut left = across(left);
    for fallback in [Vec3::x(), Vec3::z()] {
        if left.norm() > 1e-3 {
            break;
        }
        left = across(fallback);
    }
    let left = left.try_normalize(1e-9)?;
    let back = left.cross(&up);
    let rotation = Matrix3::from_columns(&[left, up, back]);
    let s = w.avatar_scale.map(|f| f.unwrap_or(1.0));
    let m = rotation * Matrix3::from_diagonal(&Vec3::new(s[0], s[1], s[2]));
    let trunk = [
        Joint::Head,
        Joint::Neck,
        Joint::Torso,
        Joint::LeftShoulder,
        Joint::RightShoulder,
        Joint::LeftHip,
        Joint::RightHip,
    ];
    let offsets: Vec<Vec3> = trunk
        .iter()
        .filter_map(|&j| Some(centre(j)? - m * avatar.joint(j)))
        .collect();
    if offsets.is_empty() {
        return None;
    }
    let mut t = offsets.iter().sum::<Vec3>() / offsets.len() as f32;
    if let Some((p, n)) = w.floor {
        // The soles (body y = 0) lie in the plane through t at right angles to up.
        t += n * n.dot(&(p - t));
    }
    t.iter().all(|v| v.is_finite()).then_some((m, t))
}

/// Makes the glTF scenes of windows; holds the avatar (made once, about 0.5 s).
#[derive(Debug)]
pub struct Exporter {
    avatar: Avatar,
    sphere: Surface,
}

impl Exporter {
    /// An exporter whose avatar has the reference body `height_mm` tall and
    /// `shoulder_width_mm` wide (`[consumer.avatar]`).
    pub fn new(height_mm: f32, shoulder_width_mm: f32) -> Result<Self, GltfError> {
        Ok(Self {
            avatar: Avatar::at_reference(height_mm, shoulder_width_mm)?,
            sphere: shapes::unit_sphere(),
        })
    }

    /// The avatar at its reference dimensions.
    #[must_use]
    pub fn avatar(&self) -> &Avatar {
        &self.avatar
    }

    /// The window as a GLB file.
    pub fn glb(&self, window: &SimulationParametersJson) -> Result<Vec<u8>, GltfError> {
        let (root, bin) = self.document(window)?;
        glb::container(serde_json::to_vec(&root)?, bin)
    }

    /// The window's glTF document and its binary buffer.
    pub fn document(
        &self,
        window: &SimulationParametersJson,
    ) -> Result<(Root, Vec<u8>), GltfError> {
        let w = Window::read(window)?;
        let mut doc = Doc::default();
        doc.root.asset.generator = Some(format!("fitroom-gltf {}", env!("CARGO_PKG_VERSION")));
        doc.root.asset.copyright = Some(AVATAR_CREDIT.to_owned());
        let sphere_material = doc.material("sphere_collider", [0.15, 0.45, 1.0, 0.45]);
        let capsule_material = doc.material("capsule_collider", [1.0, 0.55, 0.1, 0.45]);
        let skin = doc.material("avatar_skin", [0.86, 0.68, 0.56, 1.0]);
        let sphere_mesh = doc.mesh("collider_sphere", &self.sphere, sphere_material);

        let ball_node = |doc: &mut Doc, name: String, (c, r): Ball, extras: serde_json::Value| {
            let r_m = coords::length_to_gltf(r);
            doc.node(Node {
                name: Some(name),
                mesh: Some(sphere_mesh),
                translation: Some(coords::point_to_gltf(c.into())),
                scale: Some([r_m; 3]),
                extras: raw(&extras),
                ..Node::default()
            })
        };

        let mut spheres = Vec::with_capacity(JOINT_COUNT);
        for joint in Joint::ALL {
            let i = joint.index();
            let name = sphere_node_name(joint);
            spheres.push(match w.centres[i].zip(w.radii[i]) {
                Some(ball) => ball_node(
                    &mut doc,
                    name,
                    ball,
                    serde_json::json!({"joint": joint.name(),
                                       "radius_m": coords::length_to_gltf(ball.1)}),
                ),
                None => doc.node(Node {
                    name: Some(name),
                    extras: raw(&serde_json::json!({"joint": joint.name(), "fitted": false})),
                    ..Node::default()
                }),
            });
        }
        let spheres = doc.group("spheres", spheres);

        let mut capsules = Vec::with_capacity(BONE_COUNT);
        for bone in Bone::ALL {
            let name = capsule_node_name(bone);
            let (from, to) = bone.joints();
            let Some((start, end)) = w.capsules[bone.index()] else {
                capsules.push(doc.node(Node {
                    name: Some(name),
                    extras: raw(&serde_json::json!({"bone": bone.name(),
                        "start_joint": from.name(), "end_joint": to.name(), "present": false})),
                    ..Node::default()
                }));
                continue;
            };
            let mut parts = vec![
                ball_node(
                    &mut doc,
                    format!("{name}_start"),
                    start,
                    serde_json::json!({"joint": from.name(),
                                       "radius_m": coords::length_to_gltf(start.1)}),
                ),
                ball_node(
                    &mut doc,
                    format!("{name}_end"),
                    end,
                    serde_json::json!({"joint": to.name(),
                                       "radius_m": coords::length_to_gltf(end.1)}),
                ),
            ];
            let cone = shapes::tangent_cone(
                coords::point_to_gltf(start.0.into()),
                coords::length_to_gltf(start.1),
                coords::point_to_gltf(end.0.into()),
                coords::length_to_gltf(end.1),
            );
            if let Some(cone) = cone {
                let mesh = doc.mesh(&format!("{name}_cone"), &cone, capsule_material);
                parts.push(doc.node(Node {
                    name: Some(format!("{name}_cone")),
                    mesh: Some(mesh),
                    ..Node::default()
                }));
            }
            capsules.push(doc.node(Node {
                name: Some(name),
                children: Some(parts),
                extras: raw(&serde_json::json!({"bone": bone.name(),
                    "start_joint": from.name(), "end_joint": to.name(),
                    "start_radius_m": coords::length_to_gltf(start.1),
                    "end_radius_m": coords::length_to_gltf(end.1)})),
                ..Node::default()
            }));
        }
        let capsules = doc.group("capsules", capsules);

        let applied = w.avatar_scale.map(|f| f.unwrap_or(1.0));
        let mut avatar_extras = serde_json::json!({
            "mesh": "MakeHuman hm08 (CC0 1.0), male, average muscle and weight, A-pose",
            "reference_height_mm": self.avatar.height_mm,
            "reference_shoulder_width_mm": self.avatar.shoulder_width_mm,
            "scale": applied,
            "placed": false,
        });
        let avatar_mesh = match placement(&w, &self.avatar) {
            Some((m, t)) => {
                avatar_extras["placed"] = serde_json::Value::Bool(true);
                Some(doc.mesh(AVATAR_NODE, &self.avatar_surface(&m, t), skin))
            }
            None => None,
        };
        let avatar = doc.node(Node {
            name: Some(AVATAR_NODE.to_owned()),
            mesh: avatar_mesh,
            extras: raw(&avatar_extras),
            ..Node::default()
        });

        let camera = doc.root.push(json::Camera {
            name: Some(SENSOR_NODE.to_owned()),
            orthographic: None,
            perspective: Some(json::camera::Perspective {
                aspect_ratio: None,
                yfov: SENSOR_YFOV_RAD,
                zfar: Some(20.0),
                znear: 0.1,
                extensions: None,
                extras: None,
            }),
            type_: Valid(json::camera::Type::Perspective),
            extensions: None,
            extras: None,
        });
        let sensor = doc.node(Node {
            name: Some(SENSOR_NODE.to_owned()),
            camera: Some(camera),
            extras: raw(&serde_json::json!({
                "note": "the depth sensor: contract 1's origin, looking along -z; its field of view is nominal"
            })),
            ..Node::default()
        });

        let root_node = doc.group(ROOT_NODE, vec![spheres, capsules, avatar, sensor]);
        let scene = doc.root.push(json::Scene {
            extensions: None,
            extras: Some(serde_json::value::RawValue::from_string(
                serde_json::to_string(window)?,
            )?),
            name: Some(format!(
                "fitroom session {} window {}",
                window.session, window.window.index
            )),
            nodes: vec![root_node],
        });
        doc.root.scene = Some(scene);
        Ok(doc.finish())
    }

    /// The avatar at `camera = m · body + t`, in glTF's coordinates, with its normals.
    fn avatar_surface(&self, m: &Matrix3<f32>, t: Vec3) -> Surface {
        let placed = self.avatar.mesh.transformed(m, t);
        let normals = placed.vertex_normals();
        Surface {
            positions: placed
                .vertices
                .iter()
                .map(|p| coords::point_to_gltf((*p).into()))
                .collect(),
            normals: normals
                .iter()
                .map(|n| {
                    if n.norm() > 0.5 {
                        coords::direction_to_gltf((*n).into())
                    } else {
                        [0.0, 1.0, 0.0]
                    }
                })
                .collect(),
            triangles: placed
                .triangles
                .iter()
                .map(|t| coords::triangle_to_gltf(*t))
                .collect(),
        }
    }
}

/// `value` as a glTF `extras` object.
fn raw(value: &serde_json::Value) -> json::extras::Extras {
    serde_json::value::RawValue::from_string(value.to_string()).ok()
}

/// A glTF document being built and its one binary buffer.
#[derive(Default)]
struct Doc {
    root: Root,
    bin: Vec<u8>,
}

impl Doc {
    fn node(&mut self, node: Node) -> Index<Node> {
        self.root.push(node)
    }

    fn group(&mut self, name: &str, children: Vec<Index<Node>>) -> Index<Node> {
        self.node(Node {
            name: Some(name.to_owned()),
            children: Some(children),
            ..Node::default()
        })
    }

    fn material(&mut self, name: &str, rgba: [f32; 4]) -> Index<json::Material> {
        self.root.push(json::Material {
            name: Some(name.to_owned()),
            alpha_mode: Valid(if rgba[3] < 1.0 {
                json::material::AlphaMode::Blend
            } else {
                json::material::AlphaMode::Opaque
            }),
            pbr_metallic_roughness: json::material::PbrMetallicRoughness {
                base_color_factor: json::material::PbrBaseColorFactor(rgba),
                metallic_factor: json::material::StrengthFactor(0.0),
                roughness_factor: json::material::StrengthFactor(0.8),
                ..Default::default()
            },
            ..Default::default()
        })
    }

    /// Appends `bytes` as a buffer view (4-byte aligned).
    fn view(&mut self, bytes: &[u8], target: json::buffer::Target) -> Index<json::buffer::View> {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let offset = self.bin.len();
        self.bin.extend_from_slice(bytes);
        self.root.push(json::buffer::View {
            buffer: Index::new(0),
            byte_length: USize64::from(bytes.len()),
            byte_offset: Some(USize64::from(offset)),
            byte_stride: None,
            name: None,
            target: Some(Valid(target)),
            extensions: None,
            extras: None,
        })
    }

    fn vec3(&mut self, values: &[[f32; 3]], bounds: bool) -> Index<json::Accessor> {
        let bytes: Vec<u8> = values
            .iter()
            .flatten()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let view = self.view(&bytes, json::buffer::Target::ArrayBuffer);
        let (min, max) = if bounds {
            let mut lo = [f32::INFINITY; 3];
            let mut hi = [f32::NEG_INFINITY; 3];
            for v in values {
                for k in 0..3 {
                    lo[k] = lo[k].min(v[k]);
                    hi[k] = hi[k].max(v[k]);
                }
            }
            (Some(serde_json::json!(lo)), Some(serde_json::json!(hi)))
        } else {
            (None, None)
        };
        self.root.push(json::Accessor {
            buffer_view: Some(view),
            byte_offset: None,
            count: USize64::from(values.len()),
            component_type: Valid(json::accessor::GenericComponentType(
                json::accessor::ComponentType::F32,
            )),
            extensions: None,
            extras: None,
            type_: Valid(json::accessor::Type::Vec3),
            min,
            max,
            name: None,
            normalized: false,
            sparse: None,
        })
    }

    fn indices(&mut self, triangles: &[[u32; 3]]) -> Index<json::Accessor> {
        let max = triangles.iter().flatten().copied().max().unwrap_or(0);
        let (bytes, component): (Vec<u8>, _) = if max < u32::from(u16::MAX) {
            (
                triangles
                    .iter()
                    .flatten()
                    .flat_map(|&i| (i as u16).to_le_bytes())
                    .collect(),
                json::accessor::ComponentType::U16,
            )
        } else {
            (
                triangles
                    .iter()
                    .flatten()
                    .flat_map(|i| i.to_le_bytes())
                    .collect(),
                json::accessor::ComponentType::U32,
            )
        };
        let view = self.view(&bytes, json::buffer::Target::ElementArrayBuffer);
        self.root.push(json::Accessor {
            buffer_view: Some(view),
            byte_offset: None,
            count: USize64::from(triangles.len() * 3),
            component_type: Valid(json::accessor::GenericComponentType(component)),
            extensions: None,
            extras: None,
            type_: Valid(json::accessor::Type::Scalar),
            min: None,
            max: None,
            name: None,
            normalized: false,
            sparse: None,
        })
    }

    fn mesh(
        &mut self,
        name: &str,
        surface: &Surface,
        material: Index<json::Material>,
    ) -> Index<json::Mesh> {
        let positions = self.vec3(&surface.positions, true);
        let normals = self.vec3(&surface.normals, false);
        let indices = self.indices(&surface.triangles);
        let attributes = BTreeMap::from([
            (Valid(json::mesh::Semantic::Positions), positions),
            (Valid(json::mesh::Semantic::Normals), normals),
        ]);
        self.root.push(json::Mesh {
            extensions: None,
            extras: None,
            name: Some(name.to_owned()),
            primitives: vec![json::mesh::Primitive {
                attributes,
                extensions: None,
                extras: None,
                indices: Some(indices),
                material: Some(material),
                mode: Valid(json::mesh::Mode::Triangles),
                targets: None,
            }],
            weights: None,
        })
    }

    fn finish(mut self) -> (Root, Vec<u8>) {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        self.root.push(json::Buffer {
            byte_length: USize64::from(self.bin.len()),
            name: None,
            uri: None,
            extensions: None,
            extras: None,
        });
        (self.root, self.bin)
    }
}

#[cfg(test)]
mod tests;
