//! The realistic body family: MakeHuman's hm08 body mesh (CC0), shaped by its macro
//! blend shapes to an ANSUR II person's sex, stature, mass and muscularity, stood in the
//! shopper's A-pose, with the 15 contract-1 joints placed where NiTE places them and the
//! truth measured on the mesh itself.
//!
//! It is built by rules of its own, not the primitive body's ([`crate::body`]): the trunk's
//! cross-sections, the trapezius' slope, the deltoid, the breasts, hands and feet are
//! MakeHuman's, and nothing of the estimator's shoulder, trunk or hip model is in it. Only
//! four numbers of the ANSUR row steer it (sex, stature, body mass, and the
//! shoulder-to-waist taper for muscularity); every truth value comes from the mesh.
//!
//! The asset (`world/assets/makehuman/body-model.bin.gz`, made by `derive_asset.py`
//! beside it from the MakeHuman data the `anny` package ships) holds the base mesh, the
//! joint cubes' centres, the macro targets of a 25-year-old adult of MakeHuman's default
//! race mix, and the forearms' skinning weights. MakeHuman's macro weights (gender,
//! muscle, weight, height; min/average/max, the average being the base) blend the
//! targets; the rest pose's forearms, which point 45° forward, are straightened about the
//! elbow by linear blend skinning with the rig's own weights.

use std::io::Read;
use std::sync::OnceLock;

use fitroom_shared_types::{JOINT_COUNT, Joint};
use nalgebra::{Rotation3, Unit};
use serde::{Deserialize, Serialize};

use crate::anthropometry::{AnsurSubject, Sex, load_embedded};
use crate::body::Part;
use crate::geometry::Vec3;
use crate::landmarks::{ACROMION_SEARCH_OUT_MM, Envelope, acromion_on_envelope};
use crate::mesh::TriMesh;

/// The asset, embedded so the README's two commands need nothing else.
const ASSET: &[u8] = include_bytes!("../assets/makehuman/body-model.bin.gz");
/// Where the asset lives in the repository (for error messages).
pub const ASSET_PATH: &str = "world/assets/makehuman/body-model.bin.gz";

/// Whole-body density used to turn the mesh's volume into body mass, kg per mm³
/// (1.01 kg/L: the mean density of the living body with the air of a normal breath, as
/// hydrostatic weighing measures it between lean ≈ 1.06 and obese ≈ 0.98 kg/L).
pub const BODY_DENSITY_KG_PER_MM3: f64 = 1.01e-6;

/// Why the body model could not be read.
#[derive(Debug, thiserror::Error)]
#[error("the realistic body model ({ASSET_PATH}) is unreadable: {0}")]
pub struct MeshModelError(String);

/// MakeHuman's macro parameters, each in 0..=1 (0.5 = the average body).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Phenotype {
    /// 0 = female, 1 = male.
    pub gender: f32,
    pub muscle: f32,
    pub weight: f32,
    pub height: f32,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum TargetKind {
    Universal {
        male: bool,
        muscle: usize,
        weight: usize,
    },
    Height {
        male: bool,
        muscle: usize,
        weight: usize,
        tall: bool,
    },
}

#[derive(Clone, Debug)]
struct Target {
    kind: TargetKind,
    scale: f32,
    indices: Vec<u16>,
    deltas: Vec<[i16; 3]>,
    landmarks: Vec<Vec3>,
}

/// The parsed asset.
#[derive(Clone, Debug)]
pub struct BodyModel {
    base: Vec<Vec3>,
    triangles: Vec<[u32; 3]>,
    parts: Vec<Part>,
    /// Left and right forearm skinning weight per vertex.
    forearm: [Vec<f32>; 2],
    landmark_names: Vec<String>,
    landmark_base: Vec<Vec3>,
    targets: Vec<Target>,
}

struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], MeshModelError> {
        let end = self
            .at
            .checked_add(n)
            .filter(|&e| e <= self.bytes.len())
            .ok_or_else(|| MeshModelError(format!("truncated at byte {}", self.at)))?;
        let s = &self.bytes[self.at..end];
        self.at = end;
        Ok(s)
    }
    fn u8(&mut self) -> Result<u8, MeshModelError> {
        Ok(self.take(1)?[0])
    }
    fn u16(&mut self) -> Result<u16, MeshModelError> {
        let b = self.take(2)?;
        Ok(u16::from_le_bytes([b[0], b[1]]))
    }
    fn i16(&mut self) -> Result<i16, MeshModelError> {
        let b = self.take(2)?;
        Ok(i16::from_le_bytes([b[0], b[1]]))
    }
    fn u32(&mut self) -> Result<u32, MeshModelError> {
        let b = self.take(4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    fn f32(&mut self) -> Result<f32, MeshModelError> {
        let b = self.take(4)?;
        Ok(f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    fn vec3(&mut self) -> Result<Vec3, MeshModelError> {
        Ok(Vec3::new(self.f32()?, self.f32()?, self.f32()?))
    }
    fn name(&mut self) -> Result<String, MeshModelError> {
        let n = self.u8()? as usize;
        String::from_utf8(self.take(n)?.to_vec())
            .map_err(|_| MeshModelError(format!("a name before byte {} is not UTF-8", self.at)))
    }
}

const PARTS: [Part; 7] = [
    Part::Head,
    Part::Neck,
    Part::Trunk,
    Part::Arm,
    Part::Hand,
    Part::Leg,
    Part::Foot,
];

fn parse_kind(name: &str) -> Result<TargetKind, MeshModelError> {
    let level = |s: &str, what: &str| -> Result<usize, MeshModelError> {
        ["min", "average", "max"]
            .iter()
            .position(|p| s == format!("{p}{what}"))
            .ok_or_else(|| MeshModelError(format!("target `{name}`: `{s}` is not a {what} level")))
    };
    let fields: Vec<&str> = name.split('/').collect();
    let male = |g: &str| match g {
        "male" => Ok(true),
        "female" => Ok(false),
        _ => Err(MeshModelError(format!(
            "target `{name}`: unknown gender `{g}`"
        ))),
    };
    match fields.as_slice() {
        ["universal", g, m, w] => Ok(TargetKind::Universal {
            male: male(g)?,
            muscle: level(m, "muscle")?,
            weight: level(w, "weight")?,
        }),
        ["height", g, m, w, h] => Ok(TargetKind::Height {
            male: male(g)?,
            muscle: level(m, "muscle")?,
            weight: level(w, "weight")?,
            tall: match *h {
                "maxheight" => true,
                "minheight" => false,
                _ => return Err(MeshModelError(format!("target `{name}`: `{h}`"))),
            },
        }),
        _ => Err(MeshModelError(format!("unknown target `{name}`"))),
    }
}

/// The weight macro's upper end: MakeHuman's `maxweight` (1.0) reaches a BMI of about
/// 30, short of ANSUR II's heaviest (BMI 40 and more), so the weight macro extrapolates
/// its last segment linearly up to 1.6 (as the `anny` model's `extrapolate` option does).
pub const MAX_WEIGHT_MACRO: f32 = 1.6;

/// MakeHuman's weights of a three-level macro (min, average, max) at `v` in 0..=1.
fn three_levels(v: f32) -> [f32; 3] {
    let lo = (1.0 - 2.0 * v).max(0.0);
    let hi = (2.0 * v - 1.0).max(0.0);
    [lo, 1.0 - lo - hi, hi]
}

impl BodyModel {
    /// Parses the gzip-compressed asset.
    pub fn parse(gz: &[u8]) -> Result<Self, MeshModelError> {
        let mut bytes = Vec::new();
        flate2::read::GzDecoder::new(gz)
            .read_to_end(&mut bytes)
            .map_err(|e| MeshModelError(format!("not gzip: {e}")))?;
        let mut r = Reader {
            bytes: &bytes,
            at: 0,
        };
        if r.take(4)? != b"FRMH" {
            return Err(MeshModelError("no FRMH magic".into()));
        }
        let version = r.u32()?;
        if version != 1 {
            return Err(MeshModelError(format!("version {version}, expected 1")));
        }
        let (n_vertices, n_quads, n_landmarks, n_targets) = (
            r.u32()? as usize,
            r.u32()? as usize,
            r.u32()? as usize,
            r.u32()? as usize,
        );
        let base = (0..n_vertices)
            .map(|_| r.vec3())
            .collect::<Result<Vec<_>, _>>()?;
        let mut triangles = Vec::with_capacity(2 * n_quads);
        for _ in 0..n_quads {
            let q = [r.u16()?, r.u16()?, r.u16()?, r.u16()?].map(u32::from);
            if q.iter().any(|&i| i as usize >= n_vertices) {
                return Err(MeshModelError(format!("a quad indexes past {n_vertices}")));
            }
            triangles.push([q[0], q[1], q[2]]);
            triangles.push([q[0], q[2], q[3]]);
        }
        let parts = r
            .take(n_vertices)?
            .iter()
            .map(|&p| {
                PARTS
                    .get(p as usize)
                    .copied()
                    .ok_or_else(|| MeshModelError(format!("part {p}")))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let mut weights = || -> Result<Vec<f32>, MeshModelError> {
            Ok(r.take(n_vertices)?
                .iter()
                .map(|&w| f32::from(w) / 255.0)
                .collect())
        };
        let forearm = [weights()?, weights()?];
        let landmark_names = (0..n_landmarks)
            .map(|_| r.name())
            .collect::<Result<Vec<_>, _>>()?;
        let landmark_base = (0..n_landmarks)
            .map(|_| r.vec3())
            .collect::<Result<Vec<_>, _>>()?;
        let mut targets = Vec::with_capacity(n_targets);
        for _ in 0..n_targets {
            let kind = parse_kind(&r.name()?)?;
            let scale = r.f32()?;
            let n = r.u32()? as usize;
            let indices = (0..n).map(|_| r.u16()).collect::<Result<Vec<_>, _>>()?;
            if indices.iter().any(|&i| usize::from(i) >= n_vertices) {
                return Err(MeshModelError("a target indexes past the vertices".into()));
            }
            let deltas = (0..n)
                .map(|_| Ok([r.i16()?, r.i16()?, r.i16()?]))
                .collect::<Result<Vec<_>, MeshModelError>>()?;
            let landmarks = (0..n_landmarks)
                .map(|_| r.vec3())
                .collect::<Result<Vec<_>, _>>()?;
            targets.push(Target {
                kind,
                scale,
                indices,
                deltas,
                landmarks,
            });
        }
        if r.at != bytes.len() {
            return Err(MeshModelError(format!(
                "{} bytes left over",
                bytes.len() - r.at
            )));
        }
        Ok(Self {
            base,
            triangles,
            parts,
            forearm,
            landmark_names,
            landmark_base,
            targets,
        })
    }

    /// The embedded asset, parsed once.
    pub fn embedded() -> Result<&'static BodyModel, MeshModelError> {
        static MODEL: OnceLock<Result<BodyModel, String>> = OnceLock::new();
        MODEL
            .get_or_init(|| BodyModel::parse(ASSET).map_err(|e| e.0))
            .as_ref()
            .map_err(|e| MeshModelError(e.clone()))
    }

    fn landmark_index(&self, name: &str) -> usize {
        self.landmark_names
            .iter()
            .position(|n| n == name)
            .unwrap_or(usize::MAX)
    }

    /// The weight of each target at `p` (MakeHuman's macro modifiers, age 25).
    fn target_weight(&self, kind: TargetKind, p: &Phenotype) -> f32 {
        let g = p.gender.clamp(0.0, 1.0);
        let gender = |male: bool| if male { g } else { 1.0 - g };
        let muscle = three_levels(p.muscle.clamp(0.0, 1.0));
        let weight = three_levels(p.weight.clamp(0.0, MAX_WEIGHT_MACRO));
        let h = p.height.clamp(0.0, 1.0);
        match kind {
            TargetKind::Universal {
                male,
                muscle: m,
                weight: w,
            } => gender(male) * muscle[m] * weight[w],
            TargetKind::Height {
                male,
                muscle: m,
                weight: w,
                tall,
            } => {
                let height = if tall {
                    (2.0 * h - 1.0).max(0.0)
                } else {
                    (1.0 - 2.0 * h).max(0.0)
                };
                gender(male) * muscle[m] * weight[w] * height
            }
        }
    }

    /// The body of phenotype `p` in MakeHuman's rest pose (body coordinates, mm; the
    /// floor not yet placed).
    fn blend(&self, p: &Phenotype) -> (Vec<Vec3>, Vec<Vec3>) {
        let mut vertices = self.base.clone();
        let mut landmarks = self.landmark_base.clone();
        for t in &self.targets {
            let w = self.target_weight(t.kind, p);
            if w == 0.0 {
                continue;
            }
            let s = w * t.scale;
            for (&i, d) in t.indices.iter().zip(&t.deltas) {
                vertices[usize::from(i)] +=
                    Vec3::new(f32::from(d[0]), f32::from(d[1]), f32::from(d[2])) * s;
            }
            for (l, d) in landmarks.iter_mut().zip(&t.landmarks) {
                *l += d * w;
            }
        }
        (vertices, landmarks)
    }

    /// The rest-pose body's stature (vertical extent) and mass at phenotype `p`.
    fn stature_and_mass(&self, p: &Phenotype) -> (f32, f32) {
        let (vertices, _) = self.blend(p);
        let (lo, hi) = vertices
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v.y), hi.max(v.y))
            });
        let volume = crate::mesh::volume_mm3(&vertices, &self.triangles);
        (hi - lo, (volume * BODY_DENSITY_KG_PER_MM3) as f32)
    }

    /// The phenotype of `subject`: MakeHuman's gender from the sex, muscle from the
    /// shoulder-to-waist taper ([`muscle_of`]), then height and weight solved so the
    /// mesh has the person's stature and (at [`BODY_DENSITY_KG_PER_MM3`]) body mass.
    /// Both are clamped to MakeHuman's range, so the most extreme rows come out a little
    /// short of their mass or stature (the truth is the mesh's, so nothing is wrong).
    #[must_use]
    pub fn phenotype_for(&self, subject: &AnsurSubject) -> Phenotype {
        let mut p = Phenotype {
            gender: match subject.sex {
                Sex::Female => 0.0,
                Sex::Male => 1.0,
            },
            muscle: muscle_of(subject),
            weight: 0.5,
            height: 0.5,
        };
        // Stature depends almost only on the height macro and mass mostly on the weight
        // macro: alternate two bisections (each monotonic in its own parameter).
        for _ in 0..3 {
            p.height = bisect(|h| {
                self.stature_and_mass(&Phenotype { height: h, ..p }).0 - subject.stature_mm
            });
            p.weight = MAX_WEIGHT_MACRO
                * bisect(|w| {
                    let weight = w * MAX_WEIGHT_MACRO;
                    self.stature_and_mass(&Phenotype { weight, ..p }).1 - subject.weight_kg
                });
        }
        p
    }

    /// The posed body of phenotype `p`: rest pose with the forearms straightened (the
    /// arms ≈ 40° from the body, MakeHuman's rest abduction), soles on the floor `y = 0`.
    #[must_use]
    pub fn posed(&self, p: &Phenotype) -> MeshShape {
        let (mut vertices, mut landmarks) = self.blend(p);
        for (side, prefix) in [(0usize, "joint-l-"), (1, "joint-r-")] {
            let at = |name: &str| landmarks[self.landmark_index(&format!("{prefix}{name}"))];
            let (shoulder, elbow, wrist) = (at("shoulder"), at("elbow"), at("hand"));
            let Some(rotation) = Rotation3::rotation_between(&(wrist - elbow), &(elbow - shoulder))
            else {
                continue;
            };
            let turn = |v: &Vec3| elbow + rotation * (v - elbow);
            for (v, &w) in vertices.iter_mut().zip(&self.forearm[side]) {
                if w > 0.0 {
                    *v += (turn(v) - *v) * w;
                }
            }
            for (name, l) in self.landmark_names.iter().zip(landmarks.iter_mut()) {
                let below_elbow = ["hand", "finger"]
                    .iter()
                    .any(|part| name.starts_with(&format!("{prefix}{part}")));
                if below_elbow {
                    *l = turn(l);
                }
            }
        }
        let floor = vertices.iter().map(|v| v.y).fold(f32::INFINITY, f32::min);
        let lift = Vec3::new(0.0, -floor, 0.0);
        for v in vertices.iter_mut().chain(landmarks.iter_mut()) {
            *v += lift;
        }
        MeshShape {
            sex: if p.gender >= 0.5 {
                Sex::Male
            } else {
                Sex::Female
            },
            mesh: TriMesh {
                vertices,
                triangles: self.triangles.clone(),
                parts: self.parts.clone(),
            },
            landmarks,
            names: self.landmark_names.clone(),
        }
    }
}

/// The root of `f` on 0..=1 by bisection (`f` increasing; an end when it has no root).
fn bisect(f: impl Fn(f32) -> f32) -> f32 {
    let (mut lo, mut hi) = (0.0f32, 1.0f32);
    if f(lo) >= 0.0 {
        return lo;
    }
    if f(hi) <= 0.0 {
        return hi;
    }
    for _ in 0..20 {
        let mid = 0.5 * (lo + hi);
        if f(mid) < 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The 5th and 95th percentile of the bideltoid-to-waist breadth ratio per sex in the
/// embedded ANSUR II tables.
fn taper_range(sex: Sex) -> (f32, f32) {
    static RANGES: OnceLock<[(f32, f32); 2]> = OnceLock::new();
    let ranges = RANGES.get_or_init(|| {
        [Sex::Female, Sex::Male].map(|sex| {
            let mut r: Vec<f32> = load_embedded(sex)
                .unwrap_or_default()
                .iter()
                .map(taper)
                .collect();
            if r.is_empty() {
                return (1.2, 1.6);
            }
            r.sort_by(f32::total_cmp);
            let at = |q: f32| r[((r.len() - 1) as f32 * q).round() as usize];
            (at(0.05), at(0.95))
        })
    });
    match sex {
        Sex::Female => ranges[0],
        Sex::Male => ranges[1],
    }
}

fn taper(s: &AnsurSubject) -> f32 {
    s.bideltoid_breadth_mm / s.waist_breadth_mm
}

/// MakeHuman's muscle macro for `subject`: its shoulder-to-waist taper (bideltoid over
/// waist breadth) placed in its sex's 5th–95th percentile range, mapped to 0.2–0.8
/// (MakeHuman's "average" 0.5 is the median taper).
#[must_use]
pub fn muscle_of(subject: &AnsurSubject) -> f32 {
    let (p5, p95) = taper_range(subject.sex);
    let t = (taper(subject) - p5) / (p95 - p5).max(1e-3);
    (0.2 + 0.6 * t).clamp(0.0, 1.0)
}

/// A posed mesh body: the surface and MakeHuman's joint landmarks (body coordinates).
#[derive(Clone, Debug)]
pub struct MeshShape {
    pub mesh: TriMesh,
    /// The sex whose rules measure the girths (MakeHuman's gender macro ≥ ½ = male).
    sex: Sex,
    landmarks: Vec<Vec3>,
    names: Vec<String>,
}

pub use crate::landmarks::AcromionRule;

impl MeshShape {
    /// A landmark by its MakeHuman name (`joint-l-shoulder`).
    #[must_use]
    pub fn landmark(&self, name: &str) -> Option<Vec3> {
        self.names
            .iter()
            .position(|n| n == name)
            .map(|i| self.landmarks[i])
    }

    fn at(&self, name: &str) -> Vec3 {
        self.landmark(name).unwrap_or_else(Vec3::zeros)
    }

    /// The 15 joints where NiTE places them (docs/contracts.md, contract 1):
    /// - head: the head's centre, midway along MakeHuman's head bone (skull base to
    ///   crown);
    /// - neck: on the midline at the base of the neck, midway between the cervicale
    ///   level (MakeHuman's neck joint, C7) and the suprasternale (the clavicles' medial
    ///   ends), and midway between the neck's front and back surfaces there (NiTE puts
    ///   it between the shoulders, not at the back of the neck);
    /// - shoulders, elbows, hips (femoral heads), knees, feet (ankles): the rig's
    ///   joints;
    /// - hands: the palm's centre, midway from the wrist to the middle finger's knuckle;
    /// - torso: midway between the neck and the hips' midpoint.
    #[must_use]
    pub fn joints(&self) -> [Vec3; JOINT_COUNT] {
        let mut j = [Vec3::zeros(); JOINT_COUNT];
        let mut set = |joint: Joint, p: Vec3| j[joint.index()] = p;
        set(
            Joint::Head,
            0.5 * (self.at("joint-head") + self.at("joint-head-2")),
        );
        let clavicles = 0.5 * (self.at("joint-l-clavicle") + self.at("joint-r-clavicle"));
        let neck_y = 0.5 * (self.at("joint-neck").y + clavicles.y);
        let neck_z = self.midline_centre_z(neck_y);
        let neck = Vec3::new(0.0, neck_y, neck_z);
        set(Joint::Neck, neck);
        for (prefix, shoulder, elbow, hand, hip, knee, foot) in [
            (
                "joint-l-",
                Joint::LeftShoulder,
                Joint::LeftElbow,
                Joint::LeftHand,
                Joint::LeftHip,
                Joint::LeftKnee,
                Joint::LeftFoot,
            ),
            (
                "joint-r-",
                Joint::RightShoulder,
                Joint::RightElbow,
                Joint::RightHand,
                Joint::RightHip,
                Joint::RightKnee,
                Joint::RightFoot,
            ),
        ] {
            let at = |name: &str| self.at(&format!("{prefix}{name}"));
            set(shoulder, at("shoulder"));
            set(elbow, at("elbow"));
            set(hand, 0.5 * (at("hand") + at("finger-3-1")));
            set(hip, at("upper-leg"));
            set(knee, at("knee"));
            set(foot, at("ankle"));
        }
        let hips = 0.5 * (j[Joint::LeftHip.index()] + j[Joint::RightHip.index()]);
        j[Joint::Torso.index()] = 0.5 * (neck + hips);
        j
    }

    /// Midway between the front and the back of the body on the midline at height `y`.
    fn midline_centre_z(&self, y: f32) -> f32 {
        let (mut front, mut back) = (f32::INFINITY, f32::NEG_INFINITY);
        for v in &self.mesh.vertices {
            if v.x.abs() < 20.0 && (v.y - y).abs() < 15.0 {
                front = front.min(v.z);
                back = back.max(v.z);
            }
        }
        if front <= back {
            0.5 * (front + back)
        } else {
            0.0
        }
    }

    /// The acromion of side `side` (0 = left, +x; 1 = right) by `rule`, on the
    /// shoulder's frontal outline: the upper envelope, at 1 mm steps across, of the
    /// surface of the neck, trunk and arm (no triangle with a head or hand vertex) no
    /// lower than the glenohumeral centre, from half-way between the midline and that
    /// centre out to [`ACROMION_SEARCH_OUT_MM`] beyond it. On it, the point where the
    /// outline's slope is the rule's: first the outline point a line at that slope
    /// touches from above-outside, then the point of that slope on the quadratic
    /// least-squares fit to the outline within
    /// [`crate::landmarks::ACROMION_FIT_HALF_SPAN_MM`] of it,
    /// re-fitted about the new point until it stays put
    /// ([`acromion_on_envelope`]). Its depth is the nearest vertex's.
    #[must_use]
    pub fn acromion(&self, side: usize, rule: AcromionRule) -> Vec3 {
        let sign = if side == 0 { 1.0f32 } else { -1.0 };
        let shoulder = if side == 0 {
            self.at("joint-l-shoulder")
        } else {
            self.at("joint-r-shoulder")
        };
        let inner = 0.5 * sign * shoulder.x;
        let outer = sign * shoulder.x + ACROMION_SEARCH_OUT_MM;
        let bins = (outer - inner).ceil().max(1.0) as usize + 1;
        // envelope[i]: the highest surface point at outward distance inner + i mm.
        let mut envelope = vec![f32::NEG_INFINITY; bins];
        let parts = &self.mesh.parts;
        for t in &self.mesh.triangles {
            if t.iter()
                .any(|&i| matches!(parts[i as usize], Part::Head | Part::Hand))
            {
                continue;
            }
            let corners = self.mesh.corners(t);
            for e in 0..3 {
                let (p, q) = (corners[e], corners[(e + 1) % 3]);
                let (po, qo) = (sign * p.x, sign * q.x);
                let (lo, hi) = (po.min(qo), po.max(qo));
                if hi < inner || lo > outer || hi - lo < 1e-6 {
                    continue;
                }
                let first = ((lo - inner).ceil().max(0.0)) as usize;
                let last = ((hi - inner).floor() as usize).min(bins - 1);
                for (i, slot) in envelope.iter_mut().enumerate().take(last + 1).skip(first) {
                    let o = inner + i as f32;
                    let y = p.y + (o - po) / (qo - po) * (q.y - p.y);
                    if y >= shoulder.y && y > *slot {
                        *slot = y;
                    }
                }
            }
        }
        let envelope = Envelope {
            inner_mm: inner,
            heights: envelope,
        };
        let point =
            acromion_on_envelope(&envelope, rule).unwrap_or((sign * shoulder.x, shoulder.y));
        let (o, y) = point;
        let x = sign * o;
        let z = self
            .mesh
            .vertices
            .iter()
            .min_by(|p, q| {
                let d = |v: &Vec3| (v.x - x).powi(2) + (v.y - y).powi(2);
                d(p).total_cmp(&d(q))
            })
            .map_or(shoulder.z, |v| v.z);
        Vec3::new(x, y, z)
    }

    /// The top of the head.
    #[must_use]
    pub fn vertex(&self) -> Vec3 {
        self.mesh
            .vertices
            .iter()
            .copied()
            .max_by(|a, b| a.y.total_cmp(&b.y))
            .unwrap_or_else(Vec3::zeros)
    }

    /// The tip of the middle finger of side `side`: the hand's vertex farthest from the
    /// wrist along the forearm.
    #[must_use]
    pub fn fingertip(&self, side: usize) -> Vec3 {
        let prefix = if side == 0 { "joint-l-" } else { "joint-r-" };
        let wrist = self.at(&format!("{prefix}hand"));
        let elbow = self.at(&format!("{prefix}elbow"));
        let along = Unit::new_normalize(wrist - elbow);
        let sign = if side == 0 { 1.0 } else { -1.0 };
        self.mesh
            .vertices
            .iter()
            .zip(&self.mesh.parts)
            .filter(|(v, part)| **part == Part::Hand && sign * v.x > 0.0)
            .map(|(v, _)| *v)
            .max_by(|a, b| along.dot(&(a - wrist)).total_cmp(&along.dot(&(b - wrist))))
            .unwrap_or(wrist)
    }

    /// Widest horizontal extent of the vertices of `parts` in the band `y0..y1`.
    fn breadth(&self, parts: &[Part], y0: f32, y1: f32) -> f32 {
        let mut best = 0.0f32;
        let mut y = y0;
        while y < y1 {
            let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
            for (v, part) in self.mesh.vertices.iter().zip(&self.mesh.parts) {
                if parts.contains(part) && (v.y - y).abs() < 5.0 {
                    lo = lo.min(v.x);
                    hi = hi.max(v.x);
                }
            }
            if lo < hi {
                best = best.max(hi - lo);
            }
            y += 5.0;
        }
        best
    }

    /// Contract 2's truth measured on this mesh (docs/contracts.md, "Ground truth of the
    /// realistic bodies"): the rules are in each line.
    #[must_use]
    pub fn truth(&self) -> crate::truth::Truth {
        let joints = self.joints();
        let acromia = [0, 1].map(|side| self.acromion(side, AcromionRule::TRUTH));
        let vertex = self.vertex();
        let head_parts = [Part::Head];
        let eyes_y = 0.5 * (self.at("joint-l-eye").y + self.at("joint-r-eye").y);
        // The menton: the head's lowest point on the midline, in front of the neck.
        let neck_z = joints[Joint::Neck.index()].z;
        let menton_y = self
            .mesh
            .vertices
            .iter()
            .zip(&self.mesh.parts)
            .filter(|(v, p)| **p == Part::Head && v.x.abs() < 10.0 && v.z < neck_z)
            .map(|(v, _)| v.y)
            .fold(f32::INFINITY, f32::min);
        let hip_y = 0.5 * (joints[Joint::LeftHip.index()].y + joints[Joint::RightHip.index()].y);
        // Bideltoid: the widest the arms' and trunk's surface is within 100 mm (3-D) of
        // either shoulder joint.
        let deltoid = |side: usize, shoulder: Joint| {
            let sign = if side == 0 { 1.0 } else { -1.0 };
            let j = joints[shoulder.index()];
            self.mesh
                .vertices
                .iter()
                .zip(&self.mesh.parts)
                .filter(|(v, p)| matches!(p, Part::Arm | Part::Trunk) && (*v - j).norm() < 100.0)
                .map(|(v, _)| sign * v.x)
                .fold(0.0f32, f32::max)
        };
        let fingertip = self.fingertip(0);
        let elbow = joints[Joint::LeftElbow.index()];
        let wrist = self.at("joint-l-hand");
        let radii = joints.map(|j| self.mesh.distance_to_surface(&j));
        let girths = crate::girths::mesh_girths_for(&self.mesh, self.sex);
        crate::truth::Truth {
            stature_mm: vertex.y,
            shoulder_width_mm: (acromia[0] - acromia[1]).norm(),
            bideltoid_breadth_mm: deltoid(0, Joint::LeftShoulder)
                + deltoid(1, Joint::RightShoulder),
            // The hips' widest, within 100 mm of the hip joints' height (trunk and legs).
            hip_breadth_mm: self.breadth(&[Part::Trunk, Part::Leg], hip_y - 100.0, hip_y + 100.0),
            // The head's widest above the ears (30 mm over the eyes).
            head_breadth_mm: self.breadth(&head_parts, eyes_y + 30.0, vertex.y),
            head_height_mm: vertex.y - menton_y,
            // Back of the elbow (the elbow joint's clearance behind it) to the fingertip.
            forearm_hand_length_mm: (fingertip - elbow).norm() + radii[Joint::LeftElbow.index()],
            hand_length_mm: (fingertip - wrist).norm(),
            // The greater trochanter's top lies level with the femoral head's centre.
            hip_height_mm: hip_y,
            sphere_radius_mm: crate::truth::SphereRadii(radii),
            chest_girth_mm: girths.chest(),
            waist_girth_mm: girths.waist(),
            hip_girth_mm: girths.hip(),
            chest_depth_mm: girths.chest_depth(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anthropometry::embedded_subject;

    #[test]
    fn the_embedded_model_parses_and_its_base_is_a_closed_outward_body() {
        let m = BodyModel::embedded().unwrap();
        assert_eq!(m.base.len(), 13_380);
        assert_eq!(m.triangles.len(), 2 * 13_378);
        assert_eq!(m.targets.len(), 54);
        let shape = m.posed(&Phenotype {
            gender: 0.5,
            muscle: 0.5,
            weight: 0.5,
            height: 0.5,
        });
        // Counter-clockwise from outside: a positive volume of a human's size.
        let litres = shape.mesh.volume_mm3() * 1e-6;
        assert!((40.0..120.0).contains(&litres), "{litres} L");
        let joints = shape.joints();
        for joint in Joint::ALL {
            assert!(
                shape.mesh.contains(&joints[joint.index()]),
                "{joint} lies outside the body"
            );
        }
    }

    #[test]
    fn a_fitted_mesh_has_the_person_s_stature_and_mass() {
        let m = BodyModel::embedded().unwrap();
        // Female 1057's outline once gave a 151 mm shoulder width (the tangent point
        // slid to the window's inner end).
        for (sex, row) in [
            (Sex::Male, 0),
            (Sex::Female, 3),
            (Sex::Male, 17),
            (Sex::Female, 1057),
        ] {
            let s = embedded_subject(sex, row).unwrap();
            let p = m.phenotype_for(&s);
            let shape = m.posed(&p);
            let truth = shape.truth();
            assert!(
                (truth.stature_mm - s.stature_mm).abs() < 3.0,
                "{sex:?} {row}: {} vs {}",
                truth.stature_mm,
                s.stature_mm
            );
            let mass = (shape.mesh.volume_mm3() * BODY_DENSITY_KG_PER_MM3) as f32;
            assert!((mass - s.weight_kg).abs() < 0.05 * s.weight_kg, "{mass} kg");
            // A biacromial breadth of a human (ANSUR's 1st to 99th percentile).
            assert!(
                (300.0..470.0).contains(&truth.shoulder_width_mm),
                "{}",
                truth.shoulder_width_mm
            );
        }
    }

    #[test]
    fn the_acromion_lies_above_and_outside_the_shoulder_joint() {
        let m = BodyModel::embedded().unwrap();
        let s = embedded_subject(Sex::Female, 0).unwrap();
        let shape = m.posed(&m.phenotype_for(&s));
        let j = shape.joints();
        let a = shape.acromion(0, AcromionRule::TRUTH);
        let sh = j[Joint::LeftShoulder.index()];
        assert!(a.y > sh.y && a.x > sh.x - 10.0, "{a:?} vs {sh:?}");
        let b = shape.acromion(1, AcromionRule::TRUTH);
        assert!(b.x < 0.0 && (a.x + b.x).abs() < 5.0, "{a:?} {b:?}");
    }

    #[test]
    fn a_corrupt_asset_is_an_error_not_a_panic() {
        let e = BodyModel::parse(b"not gzip").unwrap_err();
        assert!(e.to_string().contains(ASSET_PATH), "{e}");
        let mut bytes = Vec::new();
        flate2::read::GzDecoder::new(ASSET)
            .read_to_end(&mut bytes)
            .unwrap();
        bytes.truncate(bytes.len() / 2);
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        std::io::Write::write_all(&mut gz, &bytes).unwrap();
        let e = BodyModel::parse(&gz.finish().unwrap()).unwrap_err();
        assert!(e.to_string().contains("truncated"), "{e}");
    }
}
