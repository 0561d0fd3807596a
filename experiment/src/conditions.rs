//! The experiment's conditions: one factor at a time around a baseline (issue 6).
//!
//! The baseline is a realistic kiosk: every sensor fault on (docs/contracts.md, contract 1's
//! noise model), the shopper 3.0 m in front of a kinect-v1 in A-pose, the ANSUR-fitted
//! proportion table, robust (trimmed-mean) averaging over a 30-frame, one-second window.
//! Every other condition changes exactly one of those factors, except `paper-as-written`,
//! which is the paper's method with every ambiguous step read as the paper writes it, as
//! a reference point.
//!
//! A condition is three small settings — of the sensor, the processor and the consumer —
//! so conditions that share a sensor setting share its rendered frames, and conditions
//! that also share the processor share its per-frame measurements: the frames-per-window
//! and averaging conditions cost no extra rendering.

use fitroom_consumer::{Averaging, ZScale};
use fitroom_processor::proportions::{ANSUR2_FITTED, PAPER_CANON};
use fitroom_processor::{
    Combine, DirectDepth, FilterMode, FloorMethod, HeightFrom, ProcessorConfig, SphereMethod,
    TermUse,
};
use fitroom_shared_types::SensorPreset;
use fitroom_world::anthropometry::Sex;
use fitroom_world::body::{BodyFamily, Clothing, Pose};
use fitroom_world::faults::SensorFaults;
use fitroom_world::synthetic::{RenderMode, SyntheticConfig, Turn};

/// Which of the synthetic sensor's faults are on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FaultSet {
    /// Every fault (the realistic Kinect v1 of [`SensorFaults::default`]).
    All,
    /// The depth image is exact: no depth noise, quantisation, edge dropout, flying
    /// pixels or label errors. The tracker's joint errors and the body's sway and
    /// breathing stay.
    ImageExact,
    /// The joints are exact: no joint jitter, bias or loss. The image faults stay.
    JointsExact,
    /// No fault at all: exact geometry of a still body; what error remains is the
    /// silhouette's pixel resolution and the method itself.
    None,
}

impl FaultSet {
    /// The sensor faults of this set.
    #[must_use]
    pub fn faults(self) -> SensorFaults {
        let mut f = SensorFaults::default();
        match self {
            FaultSet::All => {}
            FaultSet::ImageExact => {
                f.depth_noise.enabled = false;
                f.disparity_quantisation.enabled = false;
                f.edge_dropout.enabled = false;
                f.flying_pixels.enabled = false;
                f.label_errors.enabled = false;
            }
            FaultSet::JointsExact => {
                f.joint_jitter.enabled = false;
                f.joint_bias.enabled = false;
                f.lost_joints.enabled = false;
            }
            FaultSet::None => f = SensorFaults::none(),
        }
        f
    }
}

/// The sensor side of a condition.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct SensorSetting {
    /// Which bodies: the primitive family or the realistic meshes.
    pub body: BodyFamily,
    pub preset: SensorPreset,
    /// Camera to the subject's coronal plane, whole mm (an integer, so settings hash).
    pub distance_mm: u32,
    pub pose: Pose,
    pub faults: FaultSet,
    /// Height of the camera above the floor, whole mm.
    pub camera_height_mm: u32,
    /// Downward tilt of the camera, whole degrees.
    pub camera_tilt_deg: u32,
    /// The recording carries the floor plane with every frame (NiTE2-style).
    pub floor_reported: bool,
    /// Loose clothing: the offset surface over trunk, arms and legs, whole mm (0 = bare).
    pub clothing_offset_mm: u32,
    /// A knee-length skirt over the thighs.
    pub skirt: bool,
    /// The tracker's shoulder joints moved this far outward each (negative: inward),
    /// images unchanged: does the shoulder width follow the body or the joints?
    pub shoulders_out_mm: i32,
    /// The shopper turns a quarter turn out and back first ([`Turn::QUARTER`]), so that
    /// the girths are fused from the turn; the window follows the turn.
    pub turn: bool,
}

/// Height of the camera above the floor (the synthetic sensor's default).
pub const CAMERA_HEIGHT_MM: u32 = 1000;
/// The back wall stands this far behind the subject (as `fitroom record` places it).
pub const WALL_BEHIND_SUBJECT_MM: f32 = 1500.0;

impl SensorSetting {
    /// The synthetic sensor of `sex`/`row` under this setting, its faults drawn from `seed`.
    #[must_use]
    pub fn sensor_config(&self, sex: Sex, row: usize, seed: u64) -> SyntheticConfig {
        let distance_mm = self.distance_mm as f32;
        SyntheticConfig {
            body: self.body,
            preset: self.preset,
            camera_height_mm: self.camera_height_mm as f32,
            camera_tilt_deg: self.camera_tilt_deg as f32,
            report_floor: self.floor_reported,
            clothing: Clothing {
                offset_mm: self.clothing_offset_mm as f32,
                skirt: self.skirt,
            },
            subject_distance_mm: distance_mm,
            wall_distance_mm: distance_mm + WALL_BEHIND_SUBJECT_MM,
            sex,
            row,
            pose: self.pose,
            seed,
            faults: {
                let mut f = self.faults.faults();
                f.joint_bias.shoulders_out_mm = self.shoulders_out_mm as f32;
                f
            },
            mode: RenderMode::Live,
            turn: if self.turn { Turn::QUARTER } else { Turn::NONE },
            ..SyntheticConfig::default()
        }
    }
}

impl SensorSetting {
    /// The setting whose rendered images this one's are: the same with the floor not
    /// reported, the shoulder joints where the tracker put them and the tracker's faults
    /// on (`JointsExact` → `All`).
    /// The synthetic sensor draws the image's faults and the joints' from separate
    /// streams, so only the frame header differs (its floor, its joints); the runner
    /// renders each image setting once and gives each of its settings its header.
    #[must_use]
    pub fn image_setting(&self) -> SensorSetting {
        let faults = match self.faults {
            FaultSet::JointsExact => FaultSet::All,
            other => other,
        };
        SensorSetting {
            floor_reported: false,
            faults,
            shoulders_out_mm: 0,
            ..*self
        }
    }
}

/// Which proportion table eq. 6 scales by.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Proportions {
    /// Fitted to the even rows of ANSUR II (`config/proportions/ansur2-fitted.toml`).
    Ansur2Fitted,
    /// The paper's 7-head canon (Table 1).
    PaperCanon,
}

impl Proportions {
    #[must_use]
    pub const fn table_name(self) -> &'static str {
        match self {
            Proportions::Ansur2Fitted => ANSUR2_FITTED,
            Proportions::PaperCanon => PAPER_CANON,
        }
    }
}

/// Which reading of the paper's ambiguous steps the processor takes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Method {
    /// fitroom's defaults (normalised filter, surface-distance spheres, joint depths,
    /// the floor from the background, acromion/wrist/elbow offsets).
    Fitroom,
    /// Every step as the paper writes it (Alg. 1 mean fill, Alg. 2 axis scans, the
    /// depth map's depth, the lowest pixel as the floor, no anatomical offsets).
    Paper,
    /// fitroom's defaults but the floor of issue 6: the background just below the feet,
    /// heights along the camera's Y (a level camera assumed).
    LevelFloor,
    /// fitroom's defaults but issue 6's combination of eq. 7: the proportion terms
    /// weighted by their table's population residual, not by their fitted error.
    TableWeights,
    /// fitroom's defaults but the height is the crown-cut head-joint term alone (head
    /// joint + half head), for every frame: what it measures, and its fitted sigma.
    HeadJointTerm,
    /// fitroom's defaults but the height is the crown-cut shoulder term alone (shoulder
    /// joints → acromial height × ratio), for every frame.
    ShouldersTerm,
    /// fitroom's defaults with the installation configured: the camera's measured height
    /// (mm) and tilt down (hundredths of a degree), for when no floor is in view.
    InstalledCamera { height_mm: u32, tilt_centideg: i32 },
}

/// The processor side of a condition.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ProcessorSetting {
    pub proportions: Proportions,
    pub method: Method,
}

impl ProcessorSetting {
    /// The processor configuration of this setting.
    #[must_use]
    pub fn processor_config(&self) -> ProcessorConfig {
        let mut config = ProcessorConfig {
            proportions: self.proportions.table_name().to_owned(),
            ..ProcessorConfig::default()
        };
        if self.method == Method::LevelFloor {
            config.body.floor = FloorMethod::Background;
        }
        if self.method == Method::TableWeights {
            config.body.combine = Combine::InverseVariance;
        }
        if self.method == Method::HeadJointTerm {
            config.body.height_from = HeightFrom::HeadJoint;
        }
        if self.method == Method::ShouldersTerm {
            config.body.height_from = HeightFrom::Shoulders;
        }
        if let Method::InstalledCamera {
            height_mm,
            tilt_centideg,
        } = self.method
        {
            config.body.installed_camera_height_mm = Some(height_mm as f32);
            config.body.installed_camera_tilt_deg = Some(tilt_centideg as f32 / 100.0);
        }
        if self.method == Method::Paper {
            config.filter.mode = FilterMode::Paper;
            config.spheres = SphereMethod::Paper;
            config.body.direct_depth = DirectDepth::Surface;
            config.body.floor = FloorMethod::LowestPixel;
            config.body.shoulder_joint_to_acromion_mm = 0.0;
            config.body.hand_joint_past_wrist = 0.0;
            config.body.elbow_back_of_joint = false;
            // Eq. 7 as the paper writes it: the plain mean of every term, the head-width
            // term joining the width.
            config.body.combine = Combine::Mean;
            config.body.shoulder_head_width_term = TermUse::Combine;
        }
        config
    }
}

/// How a window's frames are reduced.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum AveragingSetting {
    /// Trimmed mean, 10 % off each end: the robust estimator of the baseline.
    Robust,
    /// The paper's plain mean (Alg. 4).
    Mean,
    Median,
}

/// Trim fraction of the robust estimator.
pub const ROBUST_TRIM_FRACTION: f32 = 0.1;

impl AveragingSetting {
    #[must_use]
    pub fn averaging(self) -> Averaging {
        match self {
            AveragingSetting::Robust => Averaging::TrimmedMean {
                trim_fraction: ROBUST_TRIM_FRACTION,
            },
            AveragingSetting::Mean => Averaging::Mean,
            AveragingSetting::Median => Averaging::Median,
        }
    }
}

/// The consumer side of a condition.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ConsumerSetting {
    pub averaging: AveragingSetting,
    /// Used frames per window.
    pub frames: u32,
    /// The `z` scale factors' rule.
    pub z_rule: ZScale,
}

/// One experimental condition.
#[derive(Clone, Debug, PartialEq)]
pub struct Condition {
    /// Short kebab-case name, as `--conditions` takes it and the CSV writes it.
    pub name: &'static str,
    /// The factor varied against the baseline (`baseline` for the baseline itself).
    pub factor: &'static str,
    /// The factor's level, in words.
    pub level: &'static str,
    pub sensor: SensorSetting,
    pub processor: ProcessorSetting,
    pub consumer: ConsumerSetting,
}

/// The baseline: noise on, 3.0 m, kinect-v1, A-pose, fitted table, robust averaging,
/// 30 frames.
#[must_use]
pub fn baseline() -> Condition {
    Condition {
        name: "baseline",
        factor: "baseline",
        level: "all faults, 3.0 m, kinect-v1, A-pose, fitted table, trimmed mean, 30 frames",
        sensor: SensorSetting {
            body: BodyFamily::Primitive,
            preset: SensorPreset::KinectV1,
            distance_mm: 3000,
            pose: Pose::APose,
            faults: FaultSet::All,
            camera_height_mm: CAMERA_HEIGHT_MM,
            camera_tilt_deg: 0,
            floor_reported: false,
            clothing_offset_mm: 0,
            skirt: false,
            shoulders_out_mm: 0,
            turn: false,
        },
        processor: ProcessorSetting {
            proportions: Proportions::Ansur2Fitted,
            method: Method::Fitroom,
        },
        consumer: ConsumerSetting {
            averaging: AveragingSetting::Robust,
            frames: 30,
            z_rule: ZScale::X,
        },
    }
}

/// Every condition, baseline first, in report order.
#[must_use]
pub fn all_conditions() -> Vec<Condition> {
    let base = baseline();
    let mut out = vec![base.clone()];
    out.extend(body_conditions(&base));
    out.extend(noise_and_distance_conditions(&base));
    out.extend(camera_conditions(&base));
    out.extend(scene_conditions(&base));
    out.extend(method_conditions(&base));
    out
}

/// `base` with one factor changed by `f`, named: every condition but the baseline is one,
/// so that it differs from the baseline in nothing else.
fn variant(
    base: &Condition,
    name: &'static str,
    factor: &'static str,
    level: &'static str,
    f: &dyn Fn(&mut Condition),
) -> Condition {
    let mut c = base.clone();
    c.name = name;
    c.factor = factor;
    c.level = level;
    f(&mut c);
    c
}

/// A [`variant`] of the sensor setting alone.
fn with_sensor(
    base: &Condition,
    name: &'static str,
    factor: &'static str,
    level: &'static str,
    f: &dyn Fn(&mut SensorSetting),
) -> Condition {
    variant(base, name, factor, level, &|c| f(&mut c.sensor))
}

/// The realistic bodies and the tracker's shoulder joints moved: what the body and the
/// joints, not the sensor, do to the measures.
fn body_conditions(base: &Condition) -> Vec<Condition> {
    vec![
        with_sensor(
            base,
            "mesh-baseline",
            "body family",
            "realistic bodies (MakeHuman meshes fitted to the row's sex, stature, mass, taper)",
            &|s| s.body = BodyFamily::Mesh,
        ),
        with_sensor(
            base,
            "turn",
            "shopper turns",
            "a quarter turn out and back first (3 s), the girths fused from it",
            &|s| s.turn = true,
        ),
        with_sensor(
            base,
            "mesh-turn",
            "shopper turns",
            "realistic bodies, a quarter turn out and back first (3 s), the girths fused from it",
            &|s| {
                s.body = BodyFamily::Mesh;
                s.turn = true;
            },
        ),
        with_sensor(
            base,
            "shoulders-out-15mm",
            "shoulder joints",
            "both shoulder joints 15 mm outward (images unchanged)",
            &|s| s.shoulders_out_mm = 15,
        ),
        with_sensor(
            base,
            "shoulders-in-15mm",
            "shoulder joints",
            "both shoulder joints 15 mm inward (images unchanged)",
            &|s| s.shoulders_out_mm = -15,
        ),
        with_sensor(
            base,
            "mesh-shoulders-out-15mm",
            "shoulder joints",
            "realistic bodies, both shoulder joints 15 mm outward (images unchanged)",
            &|s| {
                s.body = BodyFamily::Mesh;
                s.shoulders_out_mm = 15;
            },
        ),
        with_sensor(
            base,
            "mesh-shoulders-in-15mm",
            "shoulder joints",
            "realistic bodies, both shoulder joints 15 mm inward (images unchanged)",
            &|s| {
                s.body = BodyFamily::Mesh;
                s.shoulders_out_mm = -15;
            },
        ),
        with_sensor(
            base,
            "mesh-joints-exact",
            "sensor noise",
            "realistic bodies, joints exact (no jitter, bias or loss)",
            &|s| {
                s.body = BodyFamily::Mesh;
                s.faults = FaultSet::JointsExact;
            },
        ),
        with_sensor(
            base,
            "mesh-noise-off",
            "sensor noise",
            "realistic bodies, no fault at all (exact image, exact joints, still body)",
            &|s| {
                s.body = BodyFamily::Mesh;
                s.faults = FaultSet::None;
            },
        ),
        with_sensor(
            base,
            "mesh-distance-2.2m",
            "body family",
            "realistic bodies at 2.2 m (feet cut off)",
            &|s| {
                s.body = BodyFamily::Mesh;
                s.distance_mm = 2200;
            },
        ),
        with_sensor(
            base,
            "mesh-kiosk-1.6m-20deg",
            "body family",
            "realistic bodies, camera 1.6 m up, 20° down",
            &|s| {
                s.body = BodyFamily::Mesh;
                s.camera_height_mm = 1600;
                s.camera_tilt_deg = 20;
            },
        ),
    ]
}

/// The sensor's faults removed, and the shopper nearer or farther.
fn noise_and_distance_conditions(base: &Condition) -> Vec<Condition> {
    vec![
        with_sensor(
            base,
            "image-exact",
            "sensor noise",
            "depth image exact (no noise, quantisation, dropout, flying pixels, label errors)",
            &|s| s.faults = FaultSet::ImageExact,
        ),
        with_sensor(
            base,
            "joints-exact",
            "sensor noise",
            "joints exact (no jitter, bias or loss)",
            &|s| s.faults = FaultSet::JointsExact,
        ),
        with_sensor(
            base,
            "noise-off",
            "sensor noise",
            "no fault at all (exact image, exact joints, still body)",
            &|s| s.faults = FaultSet::None,
        ),
        with_sensor(
            base,
            "distance-2.0m",
            "distance",
            "2.0 m (feet cut off)",
            &|s| {
                s.distance_mm = 2000;
            },
        ),
        with_sensor(
            base,
            "distance-2.2m",
            "distance",
            "2.2 m (feet cut off)",
            &|s| {
                s.distance_mm = 2200;
            },
        ),
        with_sensor(base, "distance-2.5m", "distance", "2.5 m", &|s| {
            s.distance_mm = 2500;
        }),
        with_sensor(base, "distance-3.5m", "distance", "3.5 m", &|s| {
            s.distance_mm = 3500;
        }),
    ]
}

/// The camera higher, and tilted down as a kiosk mounts it.
fn camera_conditions(base: &Condition) -> Vec<Condition> {
    vec![
        with_sensor(
            base,
            "camera-1.0m",
            "camera pose",
            "1.0 m up, level (the baseline's camera, named for the camera-height series)",
            &|s| {
                s.camera_height_mm = 1000;
                s.camera_tilt_deg = 0;
            },
        ),
        with_sensor(
            base,
            "camera-1.6m",
            "camera pose",
            "1.6 m up, level",
            &|s| {
                s.camera_height_mm = 1600;
            },
        ),
        with_sensor(
            base,
            "camera-1.9m",
            "camera pose",
            "1.9 m up, level",
            &|s| {
                s.camera_height_mm = 1900;
            },
        ),
        with_sensor(
            base,
            "kiosk-1.0m-10deg",
            "camera pose",
            "1.0 m up, 10° down (a low kiosk; the head may leave the top of the view)",
            &|s| {
                s.camera_height_mm = 1000;
                s.camera_tilt_deg = 10;
            },
        ),
        with_sensor(
            base,
            "kiosk-1.6m-10deg",
            "camera pose",
            "1.6 m up, 10° down",
            &|s| {
                s.camera_height_mm = 1600;
                s.camera_tilt_deg = 10;
            },
        ),
        with_sensor(
            base,
            "kiosk-1.6m-20deg",
            "camera pose",
            "1.6 m up, 20° down",
            &|s| {
                s.camera_height_mm = 1600;
                s.camera_tilt_deg = 20;
            },
        ),
        with_sensor(
            base,
            "kiosk-1.2m-5deg",
            "camera pose",
            "1.2 m up, 5° down (the low, nearly level end of a kiosk's mounts)",
            &|s| {
                s.camera_height_mm = 1200;
                s.camera_tilt_deg = 5;
            },
        ),
        with_sensor(
            base,
            "kiosk-1.9m-5deg",
            "camera pose",
            "1.9 m up, 5° down (the high, nearly level end of a kiosk's mounts)",
            &|s| {
                s.camera_height_mm = 1900;
                s.camera_tilt_deg = 5;
            },
        ),
        with_sensor(
            base,
            "kiosk-1.9m-10deg",
            "camera pose",
            "1.9 m up, 10° down",
            &|s| {
                s.camera_height_mm = 1900;
                s.camera_tilt_deg = 10;
            },
        ),
        with_sensor(
            base,
            "kiosk-1.9m-20deg",
            "camera pose",
            "1.9 m up, 20° down",
            &|s| {
                s.camera_height_mm = 1900;
                s.camera_tilt_deg = 20;
            },
        ),
        with_sensor(
            base,
            "kiosk-1.9m-20deg-2.2m",
            "camera pose and distance",
            "1.9 m up, 20° down, 2.2 m: a small fitting corner",
            &|s| {
                s.camera_height_mm = 1900;
                s.camera_tilt_deg = 20;
                s.distance_mm = 2200;
            },
        ),
    ]
}

/// The floor reported, clothing, another sensor and other poses.
fn scene_conditions(base: &Condition) -> Vec<Condition> {
    vec![
        with_sensor(
            base,
            "floor-reported",
            "floor",
            "the recording carries the floor (NiTE2-style)",
            &|s| s.floor_reported = true,
        ),
        with_sensor(
            base,
            "clothing-10mm",
            "clothing",
            "loose clothes: an offset surface 10 mm outside the skin on trunk, arms and legs \
             (seen and labelled as the user; the truth stays the body)",
            &|s| s.clothing_offset_mm = 10,
        ),
        with_sensor(
            base,
            "clothing-30mm",
            "clothing",
            "loose clothes: an offset surface 30 mm outside the skin on trunk, arms and legs",
            &|s| s.clothing_offset_mm = 30,
        ),
        with_sensor(
            base,
            "skirt",
            "clothing",
            "a knee-length skirt flaring 12° from the hips, hiding the thighs and the gap \
             between them",
            &|s| s.skirt = true,
        ),
        with_sensor(base, "azure-nfov", "sensor", "azure-nfov preset", &|s| {
            s.preset = SensorPreset::AzureNfov;
        }),
        with_sensor(base, "t-pose", "pose", "T-pose", &|s| s.pose = Pose::TPose),
        with_sensor(base, "arms-down", "pose", "arms down", &|s| {
            s.pose = Pose::ArmsDown;
        }),
    ]
}

/// The processor's and consumer's settings: floor method, combination, proportions,
/// averaging, frames per window and the paper's method as written.
fn method_conditions(base: &Condition) -> Vec<Condition> {
    let mut out = Vec::new();
    for (name, distance_mm) in [("level-floor", 3000), ("level-floor-2.5m", 2500)] {
        let mut level = base.clone();
        level.name = name;
        level.factor = "floor";
        level.level = if distance_mm == 3000 {
            "issue 6's floor: background below the feet, a level camera assumed"
        } else {
            "issue 6's floor at 2.5 m (feet cut off)"
        };
        level.sensor.distance_mm = distance_mm;
        level.processor.method = Method::LevelFloor;
        out.push(level);
    }
    // An installer's tape and inclinometer: 10 mm and 0.2° off, in the directions that
    // add at the shopper (10 mm too high a camera puts the floor 10 mm low; 0.2° too
    // little tilt puts it 3000 mm · tan 0.2° = 10.5 mm lower still, 3 m ahead).
    out.push(variant(
        base,
        "camera-1.9m-installed",
        "floor",
        "1.9 m up, level, no floor in view: the floor placed from the installation's \
         measured camera height and tilt, 10 mm and 0.2° off (errors that add: +20 mm at \
         3 m)",
        &|c| {
            c.sensor.camera_height_mm = 1900;
            c.processor.method = Method::InstalledCamera {
                height_mm: 1910,
                tilt_centideg: -20,
            };
        },
    ));
    out.push(variant(
        base,
        "table-weights",
        "combination",
        "issue 6's eq. 7 weights: the table's population residuals",
        &|c| c.processor.method = Method::TableWeights,
    ));
    for (name, level, method) in [
        (
            "term-head-joint",
            "height from the head joint + half a head alone (the term that stands in for the \
             direct measure when the crown is cut), in every frame",
            Method::HeadJointTerm,
        ),
        (
            "term-shoulders",
            "height from the shoulder joints' height × stature / acromial height alone (the \
             term for a head out of view), in every frame",
            Method::ShouldersTerm,
        ),
    ] {
        out.push(variant(base, name, "combination", level, &|c| {
            c.processor.method = method;
        }));
    }
    out.push(variant(
        base,
        "paper-canon",
        "proportions",
        "the paper's 7-head canon",
        &|c| c.processor.proportions = Proportions::PaperCanon,
    ));
    for (name, level, averaging) in [
        (
            "mean",
            "plain mean (the paper's Alg. 4)",
            AveragingSetting::Mean,
        ),
        ("median", "median", AveragingSetting::Median),
    ] {
        out.push(variant(base, name, "averaging", level, &|c| {
            c.consumer.averaging = averaging;
        }));
    }
    for (name, level, frames) in [
        ("frames-1", "1 frame per window", 1),
        ("frames-10", "10 frames per window", 10),
    ] {
        out.push(variant(base, name, "frames per window", level, &|c| {
            c.consumer.frames = frames;
        }));
    }
    out.push(variant(
        base,
        "z-depth",
        "z scale",
        "z from the measured chest depth against the fit body's",
        &|c| c.consumer.z_rule = ZScale::Depth,
    ));
    let mut paper = base.clone();
    paper.name = "paper-as-written";
    paper.factor = "method";
    paper.level = "the paper's method as written: Alg. 1-4 literal, 7-head canon, plain mean";
    paper.processor = ProcessorSetting {
        proportions: Proportions::PaperCanon,
        method: Method::Paper,
    };
    paper.consumer.averaging = AveragingSetting::Mean;
    out.push(paper);
    out
}

/// The named conditions, in report order; the first unknown name is the error.
pub fn select(names: &[String]) -> Result<Vec<Condition>, String> {
    let all = all_conditions();
    if let Some(unknown) = names
        .iter()
        .find(|n| !all.iter().any(|c| c.name == n.as_str()))
    {
        let known: Vec<&str> = all.iter().map(|c| c.name).collect();
        return Err(format!(
            "unknown condition `{unknown}` (known: {})",
            known.join(", ")
        ));
    }
    Ok(all
        .into_iter()
        .filter(|c| names.iter().any(|n| n == c.name))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_condition_differs_from_the_baseline_in_exactly_one_factor_but_the_paper_reference() {
        let base = baseline();
        for c in all_conditions().iter().skip(1) {
            let s = &c.sensor;
            let b = &base.sensor;
            let changed = [
                s.body != b.body,
                s.shoulders_out_mm != b.shoulders_out_mm,
                s.turn != b.turn,
                s.preset != b.preset,
                s.distance_mm != b.distance_mm,
                (s.camera_height_mm, s.camera_tilt_deg) != (b.camera_height_mm, b.camera_tilt_deg),
                s.floor_reported != b.floor_reported,
                (s.clothing_offset_mm, s.skirt) != (b.clothing_offset_mm, b.skirt),
                s.pose != b.pose,
                s.faults != b.faults,
                c.processor.proportions != base.processor.proportions,
                c.processor.method != base.processor.method,
                c.consumer.averaging != base.consumer.averaging,
                c.consumer.frames != base.consumer.frames,
                c.consumer.z_rule != base.consumer.z_rule,
            ]
            .iter()
            .filter(|&&x| x)
            .count();
            if c.name == "paper-as-written" {
                assert_eq!(changed, 3, "{}", c.name);
            } else if c.name == "kiosk-1.9m-20deg-2.2m"
                || (c.name.starts_with("mesh-") && c.name != "mesh-baseline")
                || c.name == "level-floor-2.5m"
                || c.name == "camera-1.9m-installed"
            {
                // Compared with the condition of the same camera (and distance), or the
                // same condition on the other body family.
                assert_eq!(changed, 2, "{}", c.name);
            } else if c.name == "camera-1.0m" {
                // The baseline's own camera under its camera-pose name: the same sensor,
                // so it shares the baseline's frames.
                assert_eq!(changed, 0, "{}", c.name);
                assert_eq!(c.sensor, base.sensor);
            } else {
                assert_eq!(changed, 1, "{}", c.name);
            }
        }
    }

    #[test]
    fn condition_names_are_unique() {
        let all = all_conditions();
        for (i, a) in all.iter().enumerate() {
            assert!(all[i + 1..].iter().all(|b| b.name != a.name), "{}", a.name);
        }
    }

    #[test]
    fn selecting_an_unknown_condition_names_it() {
        let err = select(&["baseline".to_owned(), "fog".to_owned()]).unwrap_err();
        assert!(err.contains("`fog`") && err.contains("noise-off"), "{err}");
        let picked = select(&["mean".to_owned(), "baseline".to_owned()]).unwrap();
        assert_eq!(
            picked.iter().map(|c| c.name).collect::<Vec<_>>(),
            ["baseline", "mean"]
        );
    }

    #[test]
    fn fault_sets_switch_the_faults_they_name() {
        let image = FaultSet::ImageExact.faults();
        assert!(!image.depth_noise.enabled && !image.label_errors.enabled);
        assert!(image.joint_jitter.enabled && image.sway.enabled);
        let joints = FaultSet::JointsExact.faults();
        assert!(!joints.joint_bias.enabled && !joints.joint_jitter.enabled);
        assert!(joints.depth_noise.enabled);
        assert_eq!(FaultSet::None.faults(), SensorFaults::none());
        assert_eq!(FaultSet::All.faults(), SensorFaults::default());
    }

    #[test]
    fn paper_method_reads_every_step_as_written() {
        let c = ProcessorSetting {
            proportions: Proportions::PaperCanon,
            method: Method::Paper,
        }
        .processor_config();
        c.validate().unwrap();
        assert_eq!(c.filter.mode, FilterMode::Paper);
        assert_eq!(c.spheres, SphereMethod::Paper);
        assert_eq!(c.proportions, PAPER_CANON);
        assert_eq!(c.body.hand_joint_past_wrist, 0.0);
    }
}
