//! The synthetic body: one ANSUR II row turned into a union of analytic primitives
//! (docs/contracts.md, "Ground truth"), posed, with the 15 contract-1 joints placed where a
//! body-tracking middleware (NiTE) puts them.
//!
//! Body coordinates are millimetres, floor at `y = 0`, `x` toward the subject's
//! anatomical left, `z` from the subject's front to back (the subject faces the camera,
//! which looks along +z), midsagittal plane `x = 0`, coronal plane `z = 0`.
//!
//! Every dimension comes from the row, never from a head-unit canon: the vertex is at
//! exactly `stature`, the acromia (lateral tips of the shoulder girdle) exactly
//! `biacromialbreadth` apart, the deltoids `bideltoidbreadth` across, the hips
//! `hipbreadth` across at trochanterion height, limb radii are circumferences / 2π,
//! segment lengths come from the height and arm-length columns.

use std::f32::consts::TAU;
use std::sync::Arc;

use fitroom_shared_types::{JOINT_COUNT, Joint};
use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use crate::anthropometry::AnsurSubject;
use crate::geometry::{Primitive, Section, Vec3, distance_to_surface, signed_distance};
use crate::landmarks::AcromionRule;
use crate::mesh::TriMesh;
use crate::mesh_body::MeshShape;

/// Which family of bodies the synthetic sensor renders.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, Hash, Default, Serialize, Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "kebab-case")]
pub enum BodyFamily {
    /// A union of analytic primitives built from every dimension of the ANSUR II row
    /// ([`Body::build`]).
    #[default]
    Primitive,
    /// MakeHuman's realistic body mesh fitted to the row's sex, stature, mass and
    /// muscularity ([`crate::mesh_body`]); its truth is measured on the mesh.
    Mesh,
}

impl BodyFamily {
    pub const ALL: [BodyFamily; 2] = [BodyFamily::Primitive, BodyFamily::Mesh];

    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            BodyFamily::Primitive => "primitive",
            BodyFamily::Mesh => "mesh",
        }
    }
}

/// The pose of the arms (legs stand straight, feet under the hips).
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, Hash, Default, Serialize, Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "kebab-case")]
pub enum Pose {
    /// Arms 40° from the body: the fitting room's calibration pose.
    #[default]
    APose,
    /// Arms horizontal.
    TPose,
    /// Arms hanging, hands touching the thighs: the silhouette cannot separate arms from
    /// the body, so some measurements are impossible.
    ArmsDown,
}

impl Pose {
    /// Arm abduction from the body in degrees for `subject` (arms-down is the smallest
    /// angle at which the hands touch but do not enter the thighs).
    #[must_use]
    pub fn arm_abduction_deg(self, subject: &AnsurSubject) -> f32 {
        match self {
            Pose::APose => 40.0,
            Pose::TPose => 90.0,
            Pose::ArmsDown => arms_down_abduction_deg(subject),
        }
    }
}

/// Which part of the body a primitive (or a mesh vertex) belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Part {
    Head,
    Neck,
    Trunk,
    Arm,
    Hand,
    Leg,
    Foot,
}

/// A posed synthetic body.
#[derive(Clone, Debug, PartialEq)]
pub struct Body {
    pub primitives: Vec<Primitive>,
    pub parts: Vec<Part>,
    /// The 15 joints in contract-1 order.
    pub joints: [Vec3; JOINT_COUNT],
    /// The vertex (top of the head).
    pub vertex: Vec3,
    /// Left and right acromion the body was built with: the primitive body's bony
    /// acromia (the shoulder girdle's tips, `biacromialbreadth` apart); a mesh's
    /// surface acromia (it has no bones). The truth of either is on the surface
    /// ([`Body::surface_acromion`], [`MeshShape::acromion`]).
    pub acromia: [Vec3; 2],
    /// Left and right fingertip (middle finger).
    pub fingertips: [Vec3; 2],
    pub arm_abduction_deg: f32,
    /// What the subject wears ([`Body::dressed`]): solids the sensor sees and labels as
    /// the user, but no part of the body (the truth, [`Body::contains`] and the
    /// collision radii ignore them). Empty for a bare body.
    pub cloth: Vec<Primitive>,
    /// The surface of a realistic body ([`BodyFamily::Mesh`]; `primitives` is then
    /// empty), and the clothing over it, if any.
    pub mesh: Option<Arc<TriMesh>>,
    pub cloth_mesh: Option<Arc<TriMesh>>,
}

/// Loose clothing over the body (the `clothing` table of `[source.synthetic]`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct Clothing {
    /// How far the cloth stands outside the skin on the trunk, the arms (shoulder to
    /// wrist) and the legs (hip to ankle): an offset surface, every primitive of those
    /// parts grown by this much (0 = bare; the head, neck, hands and feet stay bare).
    pub offset_mm: f32,
    /// A knee-length skirt: an elliptic cone from the hips (at trochanterion height,
    /// [`SKIRT_EASE_MM`] outside the hips' clothing) flaring [`SKIRT_FLARE_DEG`] outward
    /// down to the knees, hiding the thighs and the gap between them.
    pub skirt: bool,
}

/// Largest clothing offset accepted (`clothing.offset-mm`).
pub const MAX_CLOTHING_OFFSET_MM: f32 = 60.0;
/// How far a skirt's waistband stands outside the hips' clothing.
pub const SKIRT_EASE_MM: f32 = 10.0;
/// How far a skirt flares out from the vertical, degrees.
pub const SKIRT_FLARE_DEG: f32 = 12.0;

impl Clothing {
    /// Nothing worn over the skin.
    pub const BARE: Clothing = Clothing {
        offset_mm: 0.0,
        skirt: false,
    };

    /// True when nothing is worn.
    #[must_use]
    pub fn is_bare(&self) -> bool {
        self.offset_mm == 0.0 && !self.skirt
    }

    /// Why the offset is unusable, if it is.
    pub fn check(&self) -> Result<(), String> {
        if self.offset_mm.is_finite() && (0.0..=MAX_CLOTHING_OFFSET_MM).contains(&self.offset_mm) {
            Ok(())
        } else {
            Err(format!(
                "must be in 0..={MAX_CLOTHING_OFFSET_MM} mm, not {}",
                self.offset_mm
            ))
        }
    }
}

impl std::fmt::Display for Clothing {
    /// `none`, `20mm`, `skirt` or `20mm,skirt` (what [`Clothing::from_str`] reads).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match (self.offset_mm != 0.0, self.skirt) {
            (false, false) => write!(f, "none"),
            (true, false) => write!(f, "{}mm", self.offset_mm),
            (false, true) => write!(f, "skirt"),
            (true, true) => write!(f, "{}mm,skirt", self.offset_mm),
        }
    }
}

impl std::str::FromStr for Clothing {
    type Err = String;

    /// Reads `none`, or a comma-separated list of an offset (`20mm`) and `skirt`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let mut clothing = Clothing::BARE;
        if s.trim() == "none" {
            return Ok(clothing);
        }
        for item in s.split(',').map(str::trim) {
            if item == "skirt" {
                clothing.skirt = true;
            } else if let Some(mm) = item.strip_suffix("mm") {
                clothing.offset_mm = mm.trim().parse().map_err(|_| {
                    format!("`{item}` is not an offset like `20mm` (or `skirt`, `none`)")
                })?;
            } else {
                return Err(format!(
                    "`{item}` is neither an offset like `20mm` nor `skirt` (or `none`)"
                ));
            }
        }
        clothing.check().map(|()| clothing)
    }
}

struct Builder {
    primitives: Vec<Primitive>,
    parts: Vec<Part>,
}

impl Builder {
    fn push(&mut self, part: Part, primitive: Primitive) {
        self.parts.push(part);
        self.primitives.push(primitive);
    }

    /// The head (an ellipsoid whose top is the vertex at exactly `stature`) and the neck;
    /// sets the head and neck joints and returns the neck's base.
    fn head_and_neck(
        &mut self,
        s: &AnsurSubject,
        f: &Frame,
        joints: &mut [Vec3; JOINT_COUNT],
    ) -> Vec3 {
        let b = self;
        let set =
            |joints: &mut [Vec3; JOINT_COUNT], joint: Joint, p: Vec3| joints[joint.index()] = p;
        let head_center = Vec3::new(0.0, s.stature_mm - 0.5 * f.head_height, 0.0);
        b.push(
            Part::Head,
            Primitive::aligned_ellipsoid(
                head_center,
                [
                    0.5 * s.head_breadth_mm,
                    0.5 * f.head_height,
                    0.5 * s.head_length_mm,
                ],
            ),
        );
        set(joints, Joint::Head, head_center);

        // Neck: from its base (between cervicale and suprasternale) up into the head.
        let neck_y = 0.5 * (s.cervicale_height_mm + s.suprasternale_height_mm);
        let neck_base = Vec3::new(0.0, neck_y, 0.0);
        let chin_y = s.stature_mm - f.head_height;
        b.push(
            Part::Neck,
            Primitive::round_cone(
                neck_base,
                radius_of(s.neck_circumference_base_mm),
                Vec3::new(0.0, chin_y + 0.25 * f.head_height, 0.0),
                radius_of(s.neck_circumference_mm),
            ),
        );
        set(joints, Joint::Neck, neck_base);

        neck_base
    }

    /// The shoulder girdle, a horizontal capsule whose lateral tips are the acromia
    /// (returned, left then right).
    fn shoulder_girdle(&mut self, s: &AnsurSubject, f: &Frame) -> [Vec3; 2] {
        let b = self;
        let acromion_x = 0.5 * s.biacromial_breadth_mm;
        let girdle_end = acromion_x - f.girdle_radius;
        b.push(
            Part::Trunk,
            Primitive::round_cone(
                Vec3::new(-girdle_end, f.girdle_y, 0.0),
                f.girdle_radius,
                Vec3::new(girdle_end, f.girdle_y, 0.0),
                f.girdle_radius,
            ),
        );
        [
            Vec3::new(acromion_x, f.girdle_y, 0.0),
            Vec3::new(-acromion_x, f.girdle_y, 0.0),
        ]
    }

    /// The trunk: elliptic frusta between the measured levels, the chest grown by
    /// `breathing`.
    fn trunk(&mut self, s: &AnsurSubject, f: &Frame, breathing: f32) {
        let b = self;
        let chest = 1.0 + breathing;
        let chest_wide = 1.0 + 0.5 * breathing;
        let mut levels = [
            (
                s.crotch_height_mm,
                0.46 * s.hip_breadth_mm,
                0.45 * s.buttock_depth_mm,
            ),
            (
                s.trochanterion_height_mm,
                0.5 * s.hip_breadth_mm,
                0.5 * s.buttock_depth_mm,
            ),
            (
                s.waist_height_omphalion_mm,
                0.5 * s.waist_breadth_mm,
                0.5 * s.waist_depth_mm,
            ),
            (
                s.chest_height_mm,
                0.5 * s.chest_breadth_mm * chest_wide,
                0.5 * s.chest_depth_mm * chest,
            ),
            (
                s.axilla_height_mm,
                0.5 * s.chest_breadth_mm * chest_wide,
                0.47 * s.chest_depth_mm * chest,
            ),
            (
                f.girdle_y,
                0.43 * s.chest_breadth_mm,
                0.38 * s.chest_depth_mm,
            ),
        ];
        // Keep the levels in order for the odd row whose landmarks nearly coincide.
        for i in 1..levels.len() {
            levels[i].0 = levels[i].0.max(levels[i - 1].0 + 1.0);
        }
        for pair in levels.windows(2) {
            let section = |(y, half_breadth, half_depth): (f32, f32, f32)| Section {
                y,
                half_breadth,
                half_depth,
            };
            b.push(
                Part::Trunk,
                Primitive::elliptic_frustum(0.0, 0.0, section(pair[0]), section(pair[1])),
            );
        }
    }

    /// The arms, in the frontal plane at `abduction_deg`; sets their joints and returns
    /// the fingertips (left, right).
    fn arms(
        &mut self,
        s: &AnsurSubject,
        f: &Frame,
        abduction_deg: f32,
        joints: &mut [Vec3; JOINT_COUNT],
    ) -> [Vec3; 2] {
        let b = self;
        let set =
            |joints: &mut [Vec3; JOINT_COUNT], joint: Joint, p: Vec3| joints[joint.index()] = p;
        let theta = abduction_deg.to_radians();
        let mut fingertips = [Vec3::zeros(); 2];
        for (side, sign) in [(0usize, 1.0f32), (1, -1.0)] {
            let (shoulder_j, elbow_j, hand_j) = if side == 0 {
                (Joint::LeftShoulder, Joint::LeftElbow, Joint::LeftHand)
            } else {
                (Joint::RightShoulder, Joint::RightElbow, Joint::RightHand)
            };
            let shoulder = Vec3::new(sign * f.shoulder_x, f.girdle_y, 0.0);
            let dir = Vec3::new(sign * theta.sin(), -theta.cos(), 0.0);
            let elbow = shoulder + dir * f.upper_arm_length;
            let wrist = elbow + dir * f.forearm_length;
            let fingertip = wrist + dir * s.hand_length_mm;
            b.push(
                Part::Arm,
                Primitive::aligned_ellipsoid(shoulder, [f.deltoid_radius; 3]),
            );
            b.push(
                Part::Arm,
                Primitive::round_cone(shoulder, f.upper_arm_radius, elbow, f.elbow_radius),
            );
            b.push(
                Part::Arm,
                Primitive::round_cone(elbow, f.forearm_radius, wrist, f.wrist_radius),
            );
            // Hand: palm facing the body, breadth front-to-back.
            let across = Vec3::new(theta.cos(), sign * theta.sin(), 0.0);
            b.push(
                Part::Hand,
                Primitive::ellipsoid(
                    wrist + dir * (0.5 * s.hand_length_mm),
                    [dir, across.normalize(), Vec3::z()],
                    [
                        0.5 * s.hand_length_mm,
                        0.16 * s.hand_breadth_mm,
                        0.5 * s.hand_breadth_mm,
                    ],
                ),
            );
            set(joints, shoulder_j, shoulder);
            set(joints, elbow_j, elbow);
            set(joints, hand_j, wrist + dir * (0.5 * s.palm_length_mm));
            fingertips[side] = fingertip;
        }

        fingertips
    }

    /// The legs, straight, feet under the hip joints; sets their joints.
    fn legs(&mut self, s: &AnsurSubject, f: &Frame, joints: &mut [Vec3; JOINT_COUNT]) {
        let b = self;
        let set =
            |joints: &mut [Vec3; JOINT_COUNT], joint: Joint, p: Vec3| joints[joint.index()] = p;
        let thigh_radius =
            radius_of(s.thigh_circumference_mm).min(0.5 * s.hip_breadth_mm - f.hip_x);
        let knee_radius = 0.85 * radius_of(s.lower_thigh_circumference_mm);
        let calf_radius = radius_of(s.calf_circumference_mm);
        let ankle_radius = 0.8 * radius_of(s.ankle_circumference_mm);
        let knee_y = s.lateral_femoral_epicondyle_height_mm;
        let ankle_y = s.lateral_malleolus_height_mm;
        let calf_y = knee_y - 0.3 * (knee_y - ankle_y);
        for (sign, hip_j, knee_j, foot_j) in [
            (1.0f32, Joint::LeftHip, Joint::LeftKnee, Joint::LeftFoot),
            (-1.0, Joint::RightHip, Joint::RightKnee, Joint::RightFoot),
        ] {
            let x = sign * f.hip_x;
            let hip = Vec3::new(x, s.trochanterion_height_mm, 0.0);
            let thigh_top = Vec3::new(x, s.crotch_height_mm, 0.0);
            let knee = Vec3::new(x, knee_y, 0.0);
            let calf = Vec3::new(x, calf_y, 0.0);
            let ankle = Vec3::new(x, ankle_y, 0.0);
            b.push(
                Part::Leg,
                Primitive::round_cone(thigh_top, thigh_radius, knee, knee_radius),
            );
            b.push(
                Part::Leg,
                Primitive::round_cone(knee, knee_radius, calf, calf_radius),
            );
            b.push(
                Part::Leg,
                Primitive::round_cone(calf, calf_radius, ankle, ankle_radius),
            );
            // Foot: sole on the floor, heel a quarter of its length behind the ankle.
            b.push(
                Part::Foot,
                Primitive::aligned_ellipsoid(
                    Vec3::new(x, 0.5 * ankle_y, -0.25 * s.foot_length_mm),
                    [
                        0.5 * s.foot_breadth_horizontal_mm,
                        0.5 * ankle_y,
                        0.5 * s.foot_length_mm,
                    ],
                ),
            );
            set(joints, hip_j, hip);
            set(joints, knee_j, knee);
            set(joints, foot_j, ankle);
        }
    }
}

fn radius_of(circumference_mm: f32) -> f32 {
    circumference_mm / TAU
}

/// Dimensions of the body that the pose does not change.
struct Frame {
    head_height: f32,
    girdle_radius: f32,
    girdle_y: f32,
    shoulder_x: f32,
    deltoid_radius: f32,
    upper_arm_radius: f32,
    elbow_radius: f32,
    forearm_radius: f32,
    wrist_radius: f32,
    upper_arm_length: f32,
    forearm_length: f32,
    hip_x: f32,
}

fn frame(s: &AnsurSubject) -> Frame {
    // The girdle (clavicles and trapezius) spans the armpit-to-acromion height.
    let girdle_radius = (0.5 * (s.acromial_height_mm - s.axilla_height_mm)).clamp(25.0, 90.0);
    let girdle_y = s.acromial_height_mm - girdle_radius;
    // The glenohumeral centre lies ≈ 20 mm medial to the acromion's lateral tip.
    let shoulder_x = 0.5 * s.biacromial_breadth_mm - 20.0;
    let upper_arm_radius = 0.9 * radius_of(s.biceps_circumference_flexed_mm); // relaxed ≈ 90 % of flexed
    let deltoid_radius = (0.5 * s.bideltoid_breadth_mm - shoulder_x).max(upper_arm_radius);
    let forearm_radius = 0.9 * radius_of(s.forearm_circumference_flexed_mm);
    let elbow_radius = 0.8 * radius_of(s.forearm_circumference_flexed_mm);
    let wrist_radius = radius_of(s.wrist_circumference_mm);
    // shoulderelbowlength runs to the back of the flexed elbow, one elbow radius behind
    // the joint; forearmhandlength starts there too.
    let upper_arm_length = (s.shoulder_elbow_length_mm - elbow_radius).max(50.0);
    let forearm_length = (s.forearm_hand_length_mm - elbow_radius - s.hand_length_mm).max(50.0);
    Frame {
        head_height: s.head_height_mm(),
        girdle_radius,
        girdle_y,
        shoulder_x,
        deltoid_radius,
        upper_arm_radius,
        elbow_radius,
        forearm_radius,
        wrist_radius,
        upper_arm_length,
        forearm_length,
        // Hip joint centres at a quarter of the hip breadth from the midline (≈ 85 mm
        // for a median man, as in Bell's regression on pelvic width).
        hip_x: 0.25 * s.hip_breadth_mm,
    }
}

impl Body {
    /// Builds `subject` in `pose`. `breathing` scales the chest (0 = at rest, 0.01 =
    /// chest 1 % deeper and 0.5 % wider).
    #[must_use]
    pub fn build(subject: &AnsurSubject, pose: Pose, breathing: f32) -> Body {
        Self::build_with_abduction(subject, pose.arm_abduction_deg(subject), breathing)
    }

    /// Builds `subject` with the arms `abduction_deg` from the body.
    #[must_use]
    pub fn build_with_abduction(
        subject: &AnsurSubject,
        abduction_deg: f32,
        breathing: f32,
    ) -> Body {
        let s = subject;
        let f = frame(s);
        let mut b = Builder {
            primitives: Vec::with_capacity(32),
            parts: Vec::with_capacity(32),
        };
        let mut joints = [Vec3::zeros(); JOINT_COUNT];
        let neck_base = b.head_and_neck(s, &f, &mut joints);
        let acromia = b.shoulder_girdle(s, &f);
        b.trunk(s, &f, breathing);
        let fingertips = b.arms(s, &f, abduction_deg, &mut joints);
        b.legs(s, &f, &mut joints);

        // Torso joint: mid-trunk, halfway between the neck and the hip centres.
        let hips_mid = 0.5 * (joints[Joint::LeftHip.index()] + joints[Joint::RightHip.index()]);
        joints[Joint::Torso.index()] = 0.5 * (neck_base + hips_mid);

        Body {
            primitives: b.primitives,
            parts: b.parts,
            joints,
            vertex: Vec3::new(0.0, s.stature_mm, 0.0),
            acromia,
            fingertips,
            arm_abduction_deg: abduction_deg,
            cloth: Vec::new(),
            mesh: None,
            cloth_mesh: None,
        }
    }

    /// The acromion of side `side` (0 = left, +x) of a primitive body by `rule`, on the
    /// shoulder's frontal outline: the upper envelope of the neck, trunk and arm
    /// primitives (not the head's or the hands'), sampled at 1 mm steps across by
    /// vertical rays every 4 mm front to back, no lower than the glenohumeral centre and
    /// from half-way between the midline and it out to
    /// [`crate::landmarks::ACROMION_SEARCH_OUT_MM`] beyond it; then
    /// [`crate::landmarks::acromion_on_envelope`]. The same rule as the realistic
    /// bodies' ([`MeshShape::acromion`]). A mesh body's are its [`Body::acromia`].
    #[must_use]
    pub fn surface_acromion(&self, side: usize, rule: AcromionRule) -> Vec3 {
        if self.mesh.is_some() {
            return self.acromia[side.min(1)];
        }
        let sign = if side == 0 { 1.0f32 } else { -1.0 };
        let shoulder = self.joints[if side == 0 {
            Joint::LeftShoulder
        } else {
            Joint::RightShoulder
        }
        .index()];
        let solids: Vec<Primitive> = self
            .primitives
            .iter()
            .zip(&self.parts)
            .filter(|(_, part)| matches!(part, Part::Neck | Part::Trunk | Part::Arm))
            .map(|(p, _)| *p)
            .collect();
        let inner = 0.5 * sign * shoulder.x;
        let outer = sign * shoulder.x + crate::landmarks::ACROMION_SEARCH_OUT_MM;
        let top = self.vertex.y + 10.0;
        let down = -Vec3::y();
        let mut heights = Vec::new();
        let mut o = inner;
        while o <= outer {
            let mut best = f32::NEG_INFINITY;
            let mut z = shoulder.z - 200.0;
            while z <= shoulder.z + 200.0 {
                let t =
                    crate::geometry::entry_distance(&solids, &Vec3::new(sign * o, top, z), &down);
                let y = top - t;
                if t.is_finite() && y >= shoulder.y {
                    best = best.max(y);
                }
                z += 4.0;
            }
            heights.push(best);
            o += 1.0;
        }
        let envelope = crate::landmarks::Envelope {
            inner_mm: inner,
            heights,
        };
        let (o, y) = crate::landmarks::acromion_on_envelope(&envelope, rule)
            .unwrap_or((sign * shoulder.x, shoulder.y));
        Vec3::new(sign * o, y, shoulder.z)
    }

    /// A realistic body ([`BodyFamily::Mesh`]) as [`crate::mesh_body`] posed it: its
    /// joints where NiTE places them, the acromia by fitroom's truth rule.
    #[must_use]
    pub fn from_mesh(shape: &MeshShape) -> Body {
        let joints = shape.joints();
        let arm = joints[Joint::LeftElbow.index()] - joints[Joint::LeftShoulder.index()];
        Body {
            primitives: Vec::new(),
            parts: Vec::new(),
            joints,
            vertex: shape.vertex(),
            acromia: [0, 1].map(|side| shape.acromion(side, AcromionRule::TRUTH)),
            fingertips: [0, 1].map(|side| shape.fingertip(side)),
            arm_abduction_deg: arm.x.atan2(-arm.y).to_degrees(),
            cloth: Vec::new(),
            mesh: Some(Arc::new(shape.mesh.clone())),
            cloth_mesh: None,
        }
    }

    /// The body (as [`Body::build`] makes it, in body coordinates, before any motion)
    /// wearing `clothing`: each primitive of the trunk, arms and legs grown by
    /// `clothing.offset_mm` ([`Primitive::grown`]), and the skirt, in [`Body::cloth`].
    /// The body itself is unchanged.
    #[must_use]
    pub fn dressed(mut self, subject: &AnsurSubject, clothing: &Clothing) -> Body {
        let d = clothing.offset_mm;
        if let Some(mesh) = self.mesh.clone() {
            return self.dressed_mesh(&mesh, clothing);
        }
        if d > 0.0 {
            self.cloth = self
                .primitives
                .iter()
                .zip(&self.parts)
                .filter(|(_, part)| matches!(part, Part::Trunk | Part::Arm | Part::Leg))
                .map(|(p, _)| p.grown(d))
                .collect();
        }
        if clothing.skirt {
            let s = subject;
            let top_y = s.trochanterion_height_mm;
            let hem_y = s.lateral_femoral_epicondyle_height_mm.min(top_y - 50.0);
            let ease = d + SKIRT_EASE_MM;
            let flare = SKIRT_FLARE_DEG.to_radians().tan() * (top_y - hem_y);
            let top = Section {
                y: top_y,
                half_breadth: 0.5 * s.hip_breadth_mm + ease,
                half_depth: 0.5 * s.buttock_depth_mm + ease,
            };
            let hem = Section {
                y: hem_y,
                half_breadth: top.half_breadth + flare,
                half_depth: top.half_depth + flare,
            };
            self.cloth
                .push(Primitive::elliptic_frustum(0.0, 0.0, hem, top));
        }
        self
    }

    /// A realistic body wearing `clothing`: the offset surface of its trunk, arms and
    /// legs ([`TriMesh::grown`]), and a skirt sized to the mesh's own hips (from the hip
    /// joints' height to the knees', as wide and deep as the hips' widest there).
    fn dressed_mesh(mut self, mesh: &TriMesh, clothing: &Clothing) -> Body {
        let d = clothing.offset_mm;
        if d > 0.0 {
            let grown = mesh.grown(d, |part| {
                matches!(part, Part::Trunk | Part::Arm | Part::Leg)
            });
            self.cloth_mesh = Some(Arc::new(grown));
        }
        if clothing.skirt {
            let top_y = 0.5
                * (self.joints[Joint::LeftHip.index()].y + self.joints[Joint::RightHip.index()].y);
            let hem_y = (0.5
                * (self.joints[Joint::LeftKnee.index()].y
                    + self.joints[Joint::RightKnee.index()].y))
                .min(top_y - 50.0);
            let (mut half_breadth, mut front, mut back) =
                (0.0f32, f32::INFINITY, f32::NEG_INFINITY);
            for (v, part) in mesh.vertices.iter().zip(&mesh.parts) {
                if matches!(part, Part::Trunk | Part::Leg) && (hem_y..=top_y + 50.0).contains(&v.y)
                {
                    half_breadth = half_breadth.max(v.x.abs());
                    front = front.min(v.z);
                    back = back.max(v.z);
                }
            }
            let ease = d + SKIRT_EASE_MM;
            let flare = SKIRT_FLARE_DEG.to_radians().tan() * (top_y - hem_y);
            let centre_z = 0.5 * (front + back);
            let top = Section {
                y: top_y,
                half_breadth: half_breadth + ease,
                half_depth: 0.5 * (back - front).max(0.0) + ease,
            };
            let hem = Section {
                y: hem_y,
                half_breadth: top.half_breadth + flare,
                half_depth: top.half_depth + flare,
            };
            self.cloth
                .push(Primitive::elliptic_frustum(0.0, centre_z, hem, top));
        }
        self
    }

    /// The body after the motion `p ↦ m * p + offset` (sway, placement in front of the
    /// camera).
    #[must_use]
    pub fn transformed(&self, m: &Matrix3<f32>, offset: Vec3) -> Body {
        let mv = |p: &Vec3| m * p + offset;
        Body {
            primitives: self
                .primitives
                .iter()
                .map(|p| p.transformed(m, offset))
                .collect(),
            parts: self.parts.clone(),
            joints: self.joints.map(|p| mv(&p)),
            vertex: mv(&self.vertex),
            acromia: self.acromia.map(|p| mv(&p)),
            fingertips: self.fingertips.map(|p| mv(&p)),
            arm_abduction_deg: self.arm_abduction_deg,
            cloth: self
                .cloth
                .iter()
                .map(|p| p.transformed(m, offset))
                .collect(),
            mesh: self
                .mesh
                .as_ref()
                .map(|t| Arc::new(t.transformed(m, offset))),
            cloth_mesh: self
                .cloth_mesh
                .as_ref()
                .map(|t| Arc::new(t.transformed(m, offset))),
        }
    }

    /// The true collision radius of each joint: the distance from the joint centre to
    /// the nearest point of the body's surface (docs/contracts.md, "Ground truth").
    #[must_use]
    pub fn sphere_radii_mm(&self) -> [f32; JOINT_COUNT] {
        if let Some(mesh) = &self.mesh {
            return self.joints.map(|j| mesh.distance_to_surface(&j));
        }
        self.joints
            .map(|j| distance_to_surface(&self.primitives, &j, SURFACE_DIRECTIONS))
    }

    /// How far `point` lies inside the bare body (clothing is not body): the distance to
    /// the nearest surface point, negative when `point` is outside (minus the distance to
    /// the body). A sphere of radius r centred there reaches r − clearance outside the
    /// body when that is positive.
    #[must_use]
    pub fn clearance_mm(&self, point: &Vec3) -> f32 {
        if let Some(mesh) = &self.mesh {
            return mesh.signed_distance(point);
        }
        signed_distance(&self.primitives, point, SURFACE_DIRECTIONS)
    }

    /// True when `point` is inside the body.
    #[must_use]
    pub fn contains(&self, point: &Vec3) -> bool {
        if let Some(mesh) = &self.mesh {
            return mesh.contains(point);
        }
        self.primitives.iter().any(|p| p.contains(point))
    }
}

/// Directions sampled per joint for the collision radius (≈ 2.6° apart, then refined).
const SURFACE_DIRECTIONS: usize = 6000;

/// True when the hands enter a leg or the pelvis at this arm angle.
fn hands_enter_legs(subject: &AnsurSubject, abduction_deg: f32) -> bool {
    let body = Body::build_with_abduction(subject, abduction_deg, 0.0);
    let obstacles: Vec<&Primitive> = body
        .primitives
        .iter()
        .zip(&body.parts)
        .filter(|(_, part)| matches!(part, Part::Leg | Part::Trunk))
        .map(|(p, _)| p)
        .collect();
    let hands = body
        .primitives
        .iter()
        .zip(&body.parts)
        .filter(|(_, part)| **part == Part::Hand);
    for (hand, _) in hands {
        // Sample the hand's surface; unit-sphere points mapped back to the world.
        let world_from_local = hand
            .local_from_world
            .try_inverse()
            .unwrap_or_else(Matrix3::identity);
        for i in 0..400 {
            let y = 1.0 - 2.0 * (i as f32 + 0.5) / 400.0;
            let r = (1.0 - y * y).sqrt();
            let phi = 2.399_963 * i as f32;
            let p = world_from_local * Vec3::new(r * phi.cos(), y, r * phi.sin()) + hand.origin;
            if obstacles.iter().any(|o| o.contains(&p)) {
                return true;
            }
        }
    }
    false
}

/// The smallest abduction in [0°, 40°] at which the hands no longer enter the thighs:
/// hands resting on the thighs.
fn arms_down_abduction_deg(subject: &AnsurSubject) -> f32 {
    let (mut lo, mut hi) = (0.0f32, 40.0f32);
    if !hands_enter_legs(subject, lo) {
        return lo;
    }
    for _ in 0..20 {
        let mid = 0.5 * (lo + hi);
        if hands_enter_legs(subject, mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    hi
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anthropometry::{Sex, embedded_subject};

    fn exit_up(body: &Body, from: Vec3) -> f32 {
        crate::geometry::exit_distance(&body.primitives, &from, &Vec3::y())
    }

    #[test]
    fn vertex_is_at_stature_and_acromia_are_biacromial_apart() {
        for (sex, row) in [(Sex::Male, 0), (Sex::Female, 10), (Sex::Male, 4081)] {
            let s = embedded_subject(sex, row).unwrap();
            let body = Body::build(&s, Pose::APose, 0.0);
            let top = exit_up(&body, body.joints[Joint::Head.index()]) + body.joints[0].y;
            assert!((top - s.stature_mm).abs() < 0.1, "{sex} {row}: {top}");
            let width = (body.acromia[0] - body.acromia[1]).norm();
            assert!((width - s.biacromial_breadth_mm).abs() < 1e-3);
            // The acromia are the lateral tips of the shoulder girdle.
            let girdle = body.primitives[2];
            for (acromion, out) in [(body.acromia[0], 1.0), (body.acromia[1], -1.0)] {
                assert!(!girdle.contains(&(acromion + Vec3::new(out, 0.0, 0.0))));
                assert!(girdle.contains(&(acromion - Vec3::new(out, 0.0, 0.0))));
            }
        }
    }

    #[test]
    fn every_joint_is_inside_the_body() {
        let s = embedded_subject(Sex::Female, 3).unwrap();
        for pose in [Pose::APose, Pose::TPose, Pose::ArmsDown] {
            let body = Body::build(&s, pose, 0.0);
            for joint in Joint::ALL {
                assert!(
                    body.contains(&body.joints[joint.index()]),
                    "{pose:?} {joint}"
                );
            }
        }
    }

    #[test]
    fn arms_down_hands_touch_the_thighs() {
        let s = embedded_subject(Sex::Male, 0).unwrap();
        let angle = Pose::ArmsDown.arm_abduction_deg(&s);
        assert!((0.0..20.0).contains(&angle), "{angle}");
        if angle > 0.0 {
            assert!(hands_enter_legs(&s, angle - 0.5));
        }
        assert!(!hands_enter_legs(&s, angle + 0.5));
    }

    #[test]
    fn t_pose_span_follows_the_arm_columns() {
        let s = embedded_subject(Sex::Male, 0).unwrap();
        let body = Body::build(&s, Pose::TPose, 0.0);
        let span = body.fingertips[0].x - body.fingertips[1].x;
        // Built from the arm columns, the span lands near ANSUR's own measured span.
        assert!(
            (span / s.span_mm - 1.0).abs() < 0.08,
            "{span} vs {}",
            s.span_mm
        );
    }

    #[test]
    fn sphere_radii_are_positive_and_below_the_part_sizes() {
        let s = embedded_subject(Sex::Male, 0).unwrap();
        let body = Body::build(&s, Pose::APose, 0.0);
        let r = body.sphere_radii_mm();
        for joint in Joint::ALL {
            assert!(r[joint.index()] > 5.0, "{joint}: {}", r[joint.index()]);
        }
        // The head centre is half the head breadth from the side of the head.
        assert!((r[Joint::Head.index()] - 0.5 * s.head_breadth_mm).abs() < 1.0);
        assert!(r[Joint::Torso.index()] < 0.5 * s.chest_depth_mm + 1.0);
    }

    #[test]
    fn breathing_enlarges_the_chest() {
        let s = embedded_subject(Sex::Male, 0).unwrap();
        let rest = Body::build(&s, Pose::APose, 0.0);
        let breath = Body::build(&s, Pose::APose, 0.02);
        let centre = Vec3::new(0.0, s.chest_height_mm, 0.0);
        let front = |b: &Body| crate::geometry::exit_distance(&b.primitives, &centre, &-Vec3::z());
        let grown = front(&breath) / front(&rest);
        assert!((grown - 1.02).abs() < 0.002, "{grown}");
    }
}
