//! The synthetic depth sensor: real ANSUR II people (one row each) rendered by a
//! pinhole camera at a contract-1 preset, with a real sensor's faults and ground truth.
//! It implements [`FrameSource`], so the producer streams it like a camera, and the
//! `record` command writes it as a contract-2 recording.
//!
//! Two render modes give identical frames: `live` renders every frame from the body
//! geometry; `cycle` renders the subject's motion cycle (sway and breathing are periodic
//! over `cycle-frames`) once, in parallel, and per frame only copies it and adds the
//! faults — the load-test mode.
//!
//! A scripted sequence of shoppers stepping in and out (each present for some frames,
//! an empty room between them: label 0 everywhere, `subject` 0) drives the demo.

use fitroom_producer::source::{FrameSource, SourceError};
use fitroom_shared_types::{
    CameraIntrinsics, FRAME_FLAG_FLOOR, FRAME_FLAG_GRAVITY, FloorPlane, FrameHeader, JOINT_COUNT,
    JointSample, SensorPreset,
};
use nalgebra::{Matrix3, Rotation3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::anthropometry::{
    AnsurSubject, AnthropometryError, Sex, embedded_subject, load_embedded,
};
use crate::body::{Body, BodyFamily, Clothing, Pose};
use crate::faults::{FastRng, FaultModel, SensorFaults, Silhouette};
use crate::geometry::Vec3;
use crate::render::{Renderer, Scene};
use crate::truth::{Truth, truth_of};

/// How frames are produced (the output is the same).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum RenderMode {
    /// Ray-cast every frame from the body geometry.
    #[default]
    Live,
    /// Pre-render the motion cycle once; per frame copy it and add the faults.
    Cycle,
}

/// One shopper of a scripted sequence.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct Shopper {
    pub sex: Sex,
    /// 0-based row of the sex's ANSUR II table.
    pub row: usize,
    pub pose: Pose,
    /// Frames the shopper stays in view.
    pub frames: u32,
    /// The middleware's user label for this shopper (1..=255).
    pub label: u8,
}

impl Default for Shopper {
    fn default() -> Self {
        Self {
            sex: Sex::Male,
            row: 0,
            pose: Pose::APose,
            frames: 90,
            label: 1,
        }
    }
}

/// Configuration of the synthetic sensor (kebab-case keys, all optional).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct SyntheticConfig {
    pub preset: SensorPreset,
    /// Height of the camera's optical centre above the floor.
    pub camera_height_mm: f32,
    /// Downward tilt of the optical axis from the horizontal, degrees (0 = level; a
    /// kiosk's sensor on top of its display looks 5–25° down).
    pub camera_tilt_deg: f32,
    /// Camera to the subject's coronal plane, along the floor.
    pub subject_distance_mm: f32,
    /// Camera to the back wall, along the floor.
    pub wall_distance_mm: f32,
    /// Report the floor plane with every frame, as NiTE2's user tracker does (the
    /// room's exact floor: point and upward normal in camera coordinates).
    pub report_floor: bool,
    /// What every subject wears (`[source.synthetic.clothing]`): the sensor sees and
    /// labels the cloth, the ground truth stays the body's.
    pub clothing: Clothing,
    pub fps: u32,
    /// Which bodies are rendered: the primitive body built from every dimension of the
    /// row, or MakeHuman's realistic mesh fitted to its sex, stature, mass and
    /// muscularity (A-pose only; no breathing).
    pub body: BodyFamily,
    /// The subject when `shoppers` is empty.
    pub sex: Sex,
    pub row: usize,
    pub pose: Pose,
    pub subject_label: u8,
    pub seed: u64,
    pub faults: SensorFaults,
    pub mode: RenderMode,
    /// Period of the sway and breathing, in frames (and the size of the cycle cache).
    pub cycle_frames: u32,
    /// A scripted sequence; empty means the one subject above, always in view.
    pub shoppers: Vec<Shopper>,
    /// Empty frames before each shopper steps in.
    pub gap_frames: u32,
    /// Start the sequence again after the last shopper.
    pub repeat: bool,
    /// Stop after this many frames (`None`: endless, or the end of a non-repeating
    /// sequence).
    pub frame_limit: Option<u64>,
    /// Every shopper turns in place once, out and back (`[source.synthetic.turn]`), as a
    /// body-scanning booth asks; no turn by default.
    pub turn: Turn,
}

/// A shopper turning in place about the vertical axis through the feet, out to `degrees`
/// and back to facing the camera, over `frames` frames from `start-frame` frames after
/// stepping in: the yaw is `degrees · sin(π t / frames)`, so the turn starts and ends at
/// rest. Positive degrees turn the shopper to their left.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct Turn {
    /// The greatest yaw reached, degrees (0: no turn; at most ±180).
    pub degrees: f32,
    /// Frames in view before the turn starts.
    pub start_frame: u32,
    /// Frames from facing the camera, out and back again.
    pub frames: u32,
}

impl Default for Turn {
    fn default() -> Self {
        Self::NONE
    }
}

impl Turn {
    /// Standing still.
    pub const NONE: Turn = Turn {
        degrees: 0.0,
        start_frame: 0,
        frames: 0,
    };

    /// A quarter turn out and back over three seconds at 30 fps, starting at once: the
    /// experiment's turning shopper.
    pub const QUARTER: Turn = Turn {
        degrees: 90.0,
        start_frame: 0,
        frames: 90,
    };

    /// Whether the shopper moves at all.
    #[must_use]
    pub fn is_turning(&self) -> bool {
        self.degrees != 0.0 && self.frames > 0
    }

    /// The yaw `visit_frame` frames after stepping in, degrees.
    #[must_use]
    pub fn yaw_deg(&self, visit_frame: u64) -> f32 {
        if !self.is_turning() {
            return 0.0;
        }
        let Some(t) = visit_frame.checked_sub(u64::from(self.start_frame)) else {
            return 0.0;
        };
        if t >= u64::from(self.frames) {
            return 0.0;
        }
        self.degrees * (std::f32::consts::PI * t as f32 / self.frames as f32).sin()
    }
}

impl Default for SyntheticConfig {
    fn default() -> Self {
        Self {
            preset: SensorPreset::KinectV1,
            camera_height_mm: 1000.0,
            camera_tilt_deg: 0.0,
            subject_distance_mm: 3000.0,
            wall_distance_mm: 4500.0,
            report_floor: false,
            clothing: Clothing::BARE,
            fps: 30,
            body: BodyFamily::Primitive,
            sex: Sex::Male,
            row: 0,
            pose: Pose::APose,
            subject_label: 1,
            seed: 1,
            faults: SensorFaults::default(),
            mode: RenderMode::Live,
            cycle_frames: 90,
            shoppers: Vec::new(),
            gap_frames: 30,
            repeat: false,
            frame_limit: None,
            turn: Turn::NONE,
        }
    }
}

impl SyntheticConfig {
    /// The demo's three shoppers (a man, a woman, a tall man) stepping in and out.
    #[must_use]
    pub fn three_shoppers() -> Self {
        Self {
            shoppers: vec![
                Shopper {
                    sex: Sex::Male,
                    row: 0,
                    pose: Pose::APose,
                    frames: 90,
                    label: 1,
                },
                Shopper {
                    sex: Sex::Female,
                    row: 0,
                    pose: Pose::APose,
                    frames: 90,
                    label: 2,
                },
                Shopper {
                    sex: Sex::Male,
                    row: 5,
                    pose: Pose::APose,
                    frames: 90,
                    label: 3,
                },
            ],
            ..Self::default()
        }
    }
}

/// Frame rates the synthetic sensor accepts (`fps`), in frames per second: a real depth
/// sensor's range (Kinect 30, Azure Kinect 5–30, RealSense up to 90 at these sizes).
pub const FPS_RANGE: std::ops::RangeInclusive<u32> = 1..=240;
/// Camera tilts accepted (`camera-tilt-deg`, degrees down; negative looks up): the
/// floor and the wall must stay planes the camera's rays meet ahead of it.
pub const MAX_TILT_DEG: std::ops::RangeInclusive<f32> = -30.0..=60.0;
/// Longest motion cycle accepted (`cycle-frames`): 30 s at 30 fps.
pub const MAX_CYCLE_FRAMES: u32 = 900;
/// Most pixels the cycle cache of `mode = "cycle"` may hold (`cycle-frames` × the
/// preset's pixels; ~3 bytes each): 256 Mi pixels, about 0.8 GB.
pub const MAX_CYCLE_CACHE_PIXELS: u64 = 256 * 1024 * 1024;

/// The synthetic sensor could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum SyntheticError {
    #[error(transparent)]
    Anthropometry(#[from] AnthropometryError),
    #[error(transparent)]
    MeshModel(#[from] crate::mesh_body::MeshModelError),
    #[error("synthetic sensor: `{field}` {reason}")]
    InvalidConfig { field: &'static str, reason: String },
    /// A value of one shopper of the script (`shoppers[index]`).
    #[error("synthetic sensor: `shoppers[{index}].{field}` {reason}")]
    InvalidShopper {
        index: usize,
        field: &'static str,
        reason: String,
    },
}

impl SyntheticError {
    /// The key of `[source.synthetic]` at fault (`fps`, `shoppers[1].label`), if one is.
    #[must_use]
    pub fn key(&self) -> Option<String> {
        match self {
            SyntheticError::Anthropometry(_) | SyntheticError::MeshModel(_) => None,
            SyntheticError::InvalidConfig { field, .. } => Some((*field).to_owned()),
            SyntheticError::InvalidShopper { index, field, .. } => {
                Some(format!("shoppers[{index}].{field}"))
            }
        }
    }

    /// What is wrong, without the key.
    #[must_use]
    pub fn reason(&self) -> String {
        match self {
            SyntheticError::Anthropometry(e) => e.to_string(),
            SyntheticError::MeshModel(e) => e.to_string(),
            SyntheticError::InvalidConfig { reason, .. }
            | SyntheticError::InvalidShopper { reason, .. } => reason.clone(),
        }
    }
}

fn invalid_shopper(index: usize, field: &'static str, reason: impl Into<String>) -> SyntheticError {
    SyntheticError::InvalidShopper {
        index,
        field,
        reason: reason.into(),
    }
}

impl SyntheticConfig {
    /// Checks every value the sensor will use, without building anything (cheap; the
    /// ANSUR II rows are [`Self::check_rows`]). [`SyntheticSensor::new`] calls it, and so
    /// does the configuration's validation, so they cannot disagree.
    pub fn validate(&self) -> Result<(), SyntheticError> {
        let positive = |field, v: f32| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(invalid(
                    field,
                    format!("must be a positive number of mm, not {v}"),
                ))
            }
        };
        positive("subject-distance-mm", self.subject_distance_mm)?;
        if !self.turn.degrees.is_finite() || self.turn.degrees.abs() > 180.0 {
            return Err(invalid(
                "turn.degrees",
                format!(
                    "must be a yaw within ±180 degrees, not {}",
                    self.turn.degrees
                ),
            ));
        }
        if self.turn.degrees != 0.0 && self.turn.frames < 2 {
            return Err(invalid(
                "turn.frames",
                format!(
                    "must be at least 2 frames for a turn of {} degrees, not {}",
                    self.turn.degrees, self.turn.frames
                ),
            ));
        }
        positive("camera-height-mm", self.camera_height_mm)?;
        positive("wall-distance-mm", self.wall_distance_mm)?;
        // A room, not the sky: beyond the processor's range (20 m) every joint would be
        // rejected and the kiosk would measure nothing, without a word.
        for (field, v) in [
            ("subject-distance-mm", self.subject_distance_mm),
            ("camera-height-mm", self.camera_height_mm),
            ("wall-distance-mm", self.wall_distance_mm),
        ] {
            if v > MAX_ROOM_MM {
                return Err(invalid(
                    field,
                    format!(
                        "must be at most {MAX_ROOM_MM} mm (a room; the processor measures within 20 m), not {v}"
                    ),
                ));
            }
        }
        self.faults
            .check()
            .map_err(|(field, reason)| invalid(field, reason))?;
        if !(self.camera_tilt_deg.is_finite() && MAX_TILT_DEG.contains(&self.camera_tilt_deg)) {
            return Err(invalid(
                "camera-tilt-deg",
                format!(
                    "must be in {}..={} degrees down, not {}",
                    MAX_TILT_DEG.start(),
                    MAX_TILT_DEG.end(),
                    self.camera_tilt_deg
                ),
            ));
        }
        if self.wall_distance_mm <= self.subject_distance_mm + 500.0 {
            return Err(invalid(
                "wall-distance-mm",
                "must be at least 500 mm behind the subject",
            ));
        }
        self.clothing
            .check()
            .map_err(|reason| invalid("clothing.offset-mm", reason))?;
        if !FPS_RANGE.contains(&self.fps) {
            return Err(invalid(
                "fps",
                format!(
                    "must be in {}..={} frames per second, not {}",
                    FPS_RANGE.start(),
                    FPS_RANGE.end(),
                    self.fps
                ),
            ));
        }
        if !(1..=MAX_CYCLE_FRAMES).contains(&self.cycle_frames) {
            return Err(invalid(
                "cycle-frames",
                format!(
                    "must be in 1..={MAX_CYCLE_FRAMES}, not {}",
                    self.cycle_frames
                ),
            ));
        }
        let k = self.preset.intrinsics();
        k.check().map_err(|e| {
            invalid(
                "preset",
                format!("{} has implausible intrinsics: {e}", self.preset),
            )
        })?;
        let cache = u64::from(self.cycle_frames) * k.pixel_count() as u64;
        if self.mode == RenderMode::Cycle && cache > MAX_CYCLE_CACHE_PIXELS {
            return Err(invalid(
                "cycle-frames",
                format!(
                    "{} frames of {} pixels ({}) are {cache} pixels to cache in cycle mode, \
                     more than {MAX_CYCLE_CACHE_PIXELS}",
                    self.cycle_frames,
                    k.pixel_count(),
                    self.preset
                ),
            ));
        }
        if self.frame_limit == Some(0) {
            return Err(invalid(
                "frame-limit",
                "must be at least 1 (leave it out for no limit)",
            ));
        }
        if self.shoppers.is_empty() && self.subject_label == 0 {
            return Err(invalid("subject-label", "0 is the background label"));
        }
        let mesh_pose = "the realistic bodies (body = \"mesh\") stand only in the a-pose";
        if self.body == BodyFamily::Mesh && self.shoppers.is_empty() && self.pose != Pose::APose {
            return Err(invalid("pose", mesh_pose));
        }
        for (index, shopper) in self.shoppers.iter().enumerate() {
            if self.body == BodyFamily::Mesh && shopper.pose != Pose::APose {
                return Err(invalid_shopper(index, "pose", mesh_pose));
            }
            if shopper.label == 0 {
                return Err(invalid_shopper(index, "label", "0 is the background label"));
            }
            if shopper.frames == 0 {
                return Err(invalid_shopper(index, "frames", "must be at least 1"));
            }
        }
        Ok(())
    }

    /// Checks that every subject's ANSUR II row exists (reads the embedded tables once
    /// per sex).
    pub fn check_rows(&self) -> Result<(), SyntheticError> {
        let mut rows: [Option<usize>; 2] = [None, None];
        let mut rows_of = |sex: Sex| -> Result<usize, SyntheticError> {
            let slot = &mut rows[usize::from(sex == Sex::Male)];
            if let Some(n) = *slot {
                return Ok(n);
            }
            let n = load_embedded(sex)?.len();
            *slot = Some(n);
            Ok(n)
        };
        let missing = |sex: Sex, row: usize, rows: usize| {
            AnthropometryError::NoSuchRow { sex, row, rows }.to_string()
        };
        if self.shoppers.is_empty() {
            let n = rows_of(self.sex)?;
            if self.row >= n {
                return Err(invalid("row", missing(self.sex, self.row, n)));
            }
        }
        for (index, shopper) in self.shoppers.iter().enumerate() {
            let n = rows_of(shopper.sex)?;
            if shopper.row >= n {
                return Err(invalid_shopper(
                    index,
                    "row",
                    missing(shopper.sex, shopper.row, n),
                ));
            }
        }
        Ok(())
    }
}

/// One exact frame of the motion cycle.
#[derive(Clone, Debug)]
struct CachedFrame {
    depth_mm: Vec<u16>,
    labels: Vec<u8>,
    silhouette: Silhouette,
    joints_mm: [Vec3; JOINT_COUNT],
}

#[derive(Clone, Debug)]
struct SubjectState {
    label: u8,
    subject: AnsurSubject,
    abduction_deg: f32,
    rest_body: Body,
    truth: Truth,
    bias_mm: crate::tracker_model::PersonError,
    cycle: Vec<CachedFrame>,
}

/// What is in view in one frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Slot {
    /// Subject `.0`, `.1` frames after stepping in.
    Subject(usize, u64),
    Empty,
}

/// The synthetic sensor (see the module docs).
#[derive(Debug)]
pub struct SyntheticSensor {
    config: SyntheticConfig,
    renderer: Renderer,
    faults: FaultModel,
    subjects: Vec<SubjectState>,
    next_frame: u64,
    last_true_joints_mm: Option<[Vec3; JOINT_COUNT]>,
    scratch_silhouette: Silhouette,
}

/// The largest camera height, subject or wall distance: a room the sensor can see
/// across (its depth range is a few metres; the processor's bound is 20 m).
pub const MAX_ROOM_MM: f32 = 10_000.0;

fn invalid(field: &'static str, reason: impl Into<String>) -> SyntheticError {
    SyntheticError::InvalidConfig {
        field,
        reason: reason.into(),
    }
}

impl SyntheticSensor {
    /// Builds the bodies, their ground truth and (in cycle mode) the motion cycle.
    pub fn new(config: SyntheticConfig) -> Result<Self, SyntheticError> {
        config.validate()?;
        let people: Vec<Shopper> = if config.shoppers.is_empty() {
            vec![Shopper {
                sex: config.sex,
                row: config.row,
                pose: config.pose,
                frames: u32::MAX,
                label: config.subject_label,
            }]
        } else {
            config.shoppers.clone()
        };
        let scene = Scene {
            intrinsics: config.preset.intrinsics(),
            camera_height_mm: config.camera_height_mm,
            camera_tilt_deg: config.camera_tilt_deg,
            subject_distance_mm: config.subject_distance_mm,
            wall_distance_mm: config.wall_distance_mm,
        };
        let mut sensor = Self {
            renderer: Renderer::new(scene),
            faults: FaultModel::new(config.faults, config.seed),
            subjects: Vec::with_capacity(people.len()),
            next_frame: 0,
            last_true_joints_mm: None,
            scratch_silhouette: Silhouette::default(),
            config,
        };
        for (i, person) in people.iter().enumerate() {
            let subject = embedded_subject(person.sex, person.row)?;
            let (abduction_deg, rest_body, truth) = match sensor.config.body {
                BodyFamily::Primitive => {
                    let abduction_deg = person.pose.arm_abduction_deg(&subject);
                    let rest_body = Body::build_with_abduction(&subject, abduction_deg, 0.0)
                        .dressed(&subject, &sensor.config.clothing);
                    let truth = truth_of(&subject, &rest_body);
                    (abduction_deg, rest_body, truth)
                }
                BodyFamily::Mesh => {
                    let model = crate::mesh_body::BodyModel::embedded()?;
                    let shape = model.posed(&model.phenotype_for(&subject));
                    let rest_body =
                        Body::from_mesh(&shape).dressed(&subject, &sensor.config.clothing);
                    (rest_body.arm_abduction_deg, rest_body, shape.truth())
                }
            };
            let bias_mm = sensor.faults.joint_bias(&mut FastRng::for_stream(
                sensor.config.seed,
                0xB1A5_0000 + i as u64,
            ));
            sensor.subjects.push(SubjectState {
                label: person.label,
                subject,
                abduction_deg,
                rest_body,
                truth,
                bias_mm,
                cycle: Vec::new(),
            });
        }
        if sensor.config.mode == RenderMode::Cycle {
            for i in 0..sensor.subjects.len() {
                let cycle = (0..sensor.config.cycle_frames as u64)
                    .into_par_iter()
                    .map(|phase| sensor.exact_frame(i, phase))
                    .collect();
                sensor.subjects[i].cycle = cycle;
            }
        }
        Ok(sensor)
    }

    #[must_use]
    pub fn config(&self) -> &SyntheticConfig {
        &self.config
    }

    /// The room's floor in camera coordinates: a point on it and its upward unit normal.
    #[must_use]
    pub fn floor_in_camera(&self) -> ([f32; 3], [f32; 3]) {
        let (p, n) = self.renderer.scene().floor_in_camera();
        ([p.x, p.y, p.z], [n.x, n.y, n.z])
    }

    /// Ground truth of the (first) subject.
    #[must_use]
    pub fn truth(&self) -> Option<&Truth> {
        self.subjects.first().map(|s| &s.truth)
    }

    /// Ground truth of every subject of the sequence, with its label.
    #[must_use]
    pub fn truths(&self) -> Vec<(u8, &AnsurSubject, &Truth)> {
        self.subjects
            .iter()
            .map(|s| (s.label, &s.subject, &s.truth))
            .collect()
    }

    /// The true joints (camera coordinates, mm) of the last frame, before the tracker's
    /// faults; `None` when nobody was in view.
    #[must_use]
    pub fn last_true_joints_mm(&self) -> Option<[[f32; 3]; JOINT_COUNT]> {
        self.last_true_joints_mm.map(|j| j.map(|p| [p.x, p.y, p.z]))
    }

    /// The body of subject `i` at `frame` in camera coordinates (sway and breathing
    /// applied when enabled).
    #[must_use]
    pub fn body_in_camera(&self, i: usize, frame: u64) -> Option<Body> {
        let s = self.subjects.get(i)?;
        let f = &self.config.faults;
        let phase = std::f32::consts::TAU * (frame % self.config.cycle_frames as u64) as f32
            / self.config.cycle_frames as f32;
        let body = if f.breathing.enabled
            && f.breathing.amplitude != 0.0
            && self.config.body == BodyFamily::Primitive
        {
            Body::build_with_abduction(
                &s.subject,
                s.abduction_deg,
                f.breathing.amplitude * phase.sin(),
            )
            .dressed(&s.subject, &self.config.clothing)
        } else {
            s.rest_body.clone()
        };
        let sway = if f.sway.enabled {
            // An inverted pendulum about the ankles; the amplitude is at the vertex.
            let lever = (s.subject.stature_mm - s.subject.lateral_malleolus_height_mm).max(1.0);
            let side = f.sway.amplitude_mm * phase.sin() / lever;
            let front = 0.5 * f.sway.amplitude_mm * (2.0 * phase + 1.0).sin() / lever;
            Rotation3::from_euler_angles(front, 0.0, side).into_inner()
        } else {
            Matrix3::identity()
        };
        // The turn, about the vertical axis through the feet (which the pivot lies on).
        let visit_frame = match self.slot(frame) {
            Some(Slot::Subject(_, t)) => t,
            _ => frame,
        };
        let yaw = self.config.turn.yaw_deg(visit_frame).to_radians();
        let rotation = sway * Rotation3::from_euler_angles(0.0, yaw, 0.0).into_inner();
        let pivot = Vec3::new(0.0, s.subject.lateral_malleolus_height_mm, 0.0);
        // Into the room (the subject's feet on the floor, `subject_distance_mm` ahead),
        // then into the tilted camera's coordinates.
        let scene = self.renderer.scene();
        let in_room = pivot - rotation * pivot + Vec3::new(0.0, 0.0, scene.subject_distance_mm);
        let camera = scene.camera_from_world();
        Some(body.transformed(&(camera * rotation), scene.point_in_camera(in_room)))
    }

    fn exact_frame(&self, i: usize, frame: u64) -> CachedFrame {
        let k = self.renderer.scene().intrinsics;
        let mut depth_mm = vec![0u16; k.pixel_count()];
        let mut labels = vec![0u8; k.pixel_count()];
        let (silhouette, joints_mm) = match self.body_in_camera(i, frame) {
            Some(body) => {
                let label = self.subjects[i].label;
                let bbox = self
                    .renderer
                    .render(&body, label, &mut depth_mm, &mut labels);
                (
                    Silhouette::find(&depth_mm, &labels, k.width, k.height, bbox, label),
                    body.joints,
                )
            }
            None => (Silhouette::default(), [Vec3::zeros(); JOINT_COUNT]),
        };
        CachedFrame {
            depth_mm,
            labels,
            silhouette,
            joints_mm,
        }
    }

    fn slot(&self, frame: u64) -> Option<Slot> {
        if let Some(limit) = self.config.frame_limit
            && frame >= limit
        {
            return None;
        }
        if self.config.shoppers.is_empty() {
            return Some(Slot::Subject(0, frame));
        }
        let gap = self.config.gap_frames as u64;
        let period: u64 = self
            .config
            .shoppers
            .iter()
            .map(|s| gap + s.frames as u64)
            .sum();
        if period == 0 {
            return None;
        }
        let mut t = if self.config.repeat {
            frame % period
        } else if frame < period {
            frame
        } else {
            return None;
        };
        for (i, s) in self.config.shoppers.iter().enumerate() {
            if t < gap {
                return Some(Slot::Empty);
            }
            t -= gap;
            if t < s.frames as u64 {
                return Some(Slot::Subject(i, t));
            }
            t -= s.frames as u64;
        }
        Some(Slot::Empty)
    }

    /// Writes frame `frame` (any order; the sensor is a pure function of the frame
    /// index and the seed). Returns `false` past the end of the stream.
    pub fn render_frame(
        &mut self,
        frame: u64,
        header: &mut FrameHeader,
        depth_mm: &mut [u16],
        labels: &mut [u8],
    ) -> Result<bool, SourceError> {
        let k = self.renderer.scene().intrinsics;
        if depth_mm.len() != k.pixel_count() || labels.len() != k.pixel_count() {
            return Err(SourceError::BufferSize {
                width: k.width,
                height: k.height,
                depth: depth_mm.len(),
                labels: labels.len(),
            });
        }
        let Some(slot) = self.slot(frame) else {
            return Ok(false);
        };
        let mut rng = FastRng::for_stream(self.config.seed, frame);
        let mut joint_rng = FastRng::for_stream(self.config.seed ^ 0x4A01_7000_0000_0000, frame);
        match slot {
            Slot::Subject(i, visit_frame) => {
                let label = self.subjects[i].label;
                let joints_mm = if self.config.mode == RenderMode::Cycle
                    && !self.subjects[i].cycle.is_empty()
                    && self.config.turn.yaw_deg(visit_frame) == 0.0
                {
                    let cycle = &self.subjects[i].cycle;
                    let cached = &cycle[(frame % cycle.len() as u64) as usize];
                    depth_mm.copy_from_slice(&cached.depth_mm);
                    labels.copy_from_slice(&cached.labels);
                    self.faults.apply_to_image(
                        &mut rng,
                        &cached.silhouette,
                        label,
                        depth_mm,
                        labels,
                    );
                    cached.joints_mm
                } else {
                    // `i` indexes `subjects`, so the body exists.
                    let body = self
                        .body_in_camera(i, frame)
                        .unwrap_or_else(|| self.subjects[i].rest_body.clone());
                    let bbox = self.renderer.render(&body, label, depth_mm, labels);
                    self.scratch_silhouette =
                        Silhouette::find(depth_mm, labels, k.width, k.height, bbox, label);
                    self.faults.apply_to_image(
                        &mut rng,
                        &self.scratch_silhouette,
                        label,
                        depth_mm,
                        labels,
                    );
                    body.joints
                };
                let frame_mm = self.faults.frame_joint_error(
                    &mut joint_rng,
                    FastRng::for_stream(self.config.seed, 0x57A1_0000 + i as u64).next_u64(),
                    frame,
                    self.config.fps,
                );
                header.joints = self.faults.report_joints(
                    &mut joint_rng,
                    &joints_mm,
                    &self.subjects[i].bias_mm,
                    &frame_mm,
                );
                header.subject = u32::from(label);
                self.last_true_joints_mm = Some(joints_mm);
            }
            Slot::Empty => {
                self.renderer.render_background(depth_mm, labels);
                self.faults.apply_noise_and_quantisation(&mut rng, depth_mm);
                header.joints = [JointSample::default(); JOINT_COUNT];
                header.subject = 0;
                self.last_true_joints_mm = None;
            }
        }
        header.timestamp_us = frame * 1_000_000 / self.config.fps as u64;
        header.flags &= !(FRAME_FLAG_FLOOR | FRAME_FLAG_GRAVITY);
        header.floor = FloorPlane::default();
        if self.config.report_floor {
            let (point_mm, normal) = self.floor_in_camera();
            header.floor = FloorPlane { point_mm, normal };
            header.flags |= FRAME_FLAG_FLOOR;
        }
        header.intrinsics = k;
        header.depth_unit_mm = 1.0;
        Ok(true)
    }
}

impl FrameSource for SyntheticSensor {
    fn intrinsics(&self) -> CameraIntrinsics {
        self.renderer.scene().intrinsics
    }

    fn frame_period_us(&self) -> u64 {
        1_000_000 / self.config.fps as u64
    }

    fn next_frame(
        &mut self,
        header: &mut FrameHeader,
        depth: &mut [u16],
        labels: &mut [u8],
    ) -> Result<bool, SourceError> {
        let produced = self.render_frame(self.next_frame, header, depth, labels)?;
        if produced {
            self.next_frame += 1;
        }
        Ok(produced)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bytemuck::Zeroable;
    use fitroom_shared_types::Joint;

    use crate::anthropometry::embedded_subject;

    fn frame_of(sensor: &mut SyntheticSensor, frame: u64) -> (FrameHeader, Vec<u16>, Vec<u8>) {
        let n = sensor.intrinsics().pixel_count();
        let mut header = FrameHeader::zeroed();
        let (mut depth, mut labels) = (vec![0; n], vec![0; n]);
        assert!(
            sensor
                .render_frame(frame, &mut header, &mut depth, &mut labels)
                .unwrap()
        );
        (header, depth, labels)
    }

    fn exact() -> SyntheticConfig {
        SyntheticConfig {
            faults: SensorFaults::none(),
            ..SyntheticConfig::default()
        }
    }

    #[test]
    fn a_realistic_body_is_rendered_where_its_mesh_is_and_its_truth_is_the_mesh_s() {
        let config = SyntheticConfig {
            body: BodyFamily::Mesh,
            ..exact()
        };
        let mut s = SyntheticSensor::new(config).unwrap();
        let (_, depth, labels) = frame_of(&mut s, 0);
        let truth = *s.truth().unwrap();
        let subject = embedded_subject(Sex::Male, 0).unwrap();
        // Fitted to the row's stature, but its shoulders are the mesh's own.
        assert!((truth.stature_mm - subject.stature_mm).abs() < 3.0);
        let body = s.body_in_camera(0, 0).unwrap();
        let k = s.config().preset.intrinsics();
        let (mut drawn, mut nearer) = (0, 0);
        for (i, (&d, &l)) in depth.iter().zip(&labels).enumerate() {
            if l != 1 {
                continue;
            }
            drawn += 1;
            // Every subject pixel back-projects onto the mesh's surface.
            let (u, v) = ((i % k.width as usize) as f32, (i / k.width as usize) as f32);
            let p = Vec3::from(k.point_in_camera(u, v, f32::from(d)));
            if i % 97 == 0 {
                let off = body.clearance_mm(&p).abs();
                assert!(off < 3.0, "pixel ({u}, {v}) is {off} mm off the surface");
            }
            nearer += usize::from(d < 3100);
        }
        assert!(drawn > 10_000, "{drawn}");
        assert_eq!(nearer, drawn, "the whole body stands within 3.1 m");
        // Only the a-pose: the mesh has no other pose.
        let e = SyntheticSensor::new(SyntheticConfig {
            body: BodyFamily::Mesh,
            pose: Pose::TPose,
            ..exact()
        })
        .err()
        .unwrap();
        assert!(e.to_string().contains("a-pose"), "{e}");
    }

    #[test]
    fn exact_sensor_reports_the_true_joints_and_a_still_body() {
        let mut s = SyntheticSensor::new(exact()).unwrap();
        let (h0, d0, l0) = frame_of(&mut s, 0);
        let truth_joints = s.last_true_joints_mm().unwrap();
        let (h1, d1, l1) = frame_of(&mut s, 17);
        assert_eq!(
            (d0, l0),
            (d1, l1),
            "no sway, no breathing, no noise: frames are equal"
        );
        for j in Joint::ALL {
            assert_eq!(h0.joints[j.index()].position_mm, truth_joints[j.index()]);
            assert_eq!(h0.joints[j.index()].confidence, 1.0);
        }
        assert_eq!(h0.joints, h1.joints);
        assert_eq!(h0.subject, 1);
        assert_eq!(h1.timestamp_us, 566_666);
    }

    #[test]
    fn the_tallest_ansur_subject_fits_every_preset_at_the_defaults() {
        let men = crate::anthropometry::load_embedded(Sex::Male).unwrap();
        let tallest = men
            .iter()
            .max_by(|a, b| a.stature_mm.total_cmp(&b.stature_mm))
            .unwrap();
        assert!(tallest.stature_mm > 1900.0);
        for preset in [
            SensorPreset::KinectV1,
            SensorPreset::AzureNfov,
            SensorPreset::AzureWfov,
            SensorPreset::Realsense720p,
        ] {
            for pose in [Pose::APose, Pose::TPose] {
                let mut s = SyntheticSensor::new(SyntheticConfig {
                    preset,
                    pose,
                    row: tallest.row,
                    ..exact()
                })
                .unwrap();
                let (_, _, labels) = frame_of(&mut s, 0);
                let k = s.intrinsics();
                let (w, h) = (k.width as usize, k.height as usize);
                let on_border = (0..w * h).any(|i| {
                    let (u, v) = (i % w, i / w);
                    labels[i] != 0 && (u == 0 || v == 0 || u == w - 1 || v == h - 1)
                });
                assert!(
                    !on_border,
                    "{preset} {pose:?}: the subject touches the image border"
                );
            }
        }
    }

    #[test]
    fn exact_depth_is_the_analytic_surface() {
        let mut s = SyntheticSensor::new(exact()).unwrap();
        let (h, depth, labels) = frame_of(&mut s, 0);
        let k = s.intrinsics();
        let row = embedded_subject(Sex::Male, 0).unwrap();
        let head = h.joints[Joint::Head.index()].position_mm;
        let [u, v] = k.pixel_of(head).unwrap();
        let (u, v) = (u.round(), v.round());
        let i = v as usize * k.width as usize + u as usize;
        assert_eq!(labels[i], 1);
        // The head's centre pixel sees the front of the head ellipsoid: solve the ray
        // t·(dx, dy, 1) against it by hand.
        let (dx, dy) = ((u - k.cx) / k.fx, (k.cy - v) / k.fy);
        let semi = [
            0.5 * row.head_breadth_mm,
            0.5 * row.head_height_mm(),
            0.5 * row.head_length_mm,
        ];
        let (d, c) = ([dx, dy, 1.0], head);
        let qa: f32 = (0..3).map(|j| (d[j] / semi[j]).powi(2)).sum();
        let qb: f32 = (0..3).map(|j| -2.0 * d[j] * c[j] / semi[j].powi(2)).sum();
        let qc: f32 = (0..3).map(|j| (c[j] / semi[j]).powi(2)).sum::<f32>() - 1.0;
        let expected = (-qb - (qb * qb - 4.0 * qa * qc).sqrt()) / (2.0 * qa);
        assert!(
            (depth[i] as f32 - expected).abs() <= 0.5,
            "{} vs {expected}",
            depth[i]
        );
        // A corner of the image sees the back wall, exactly.
        assert_eq!((depth[0], labels[0]), (4500, 0));
    }

    #[test]
    fn a_tilted_camera_sees_the_same_body_standing_on_its_floor() {
        let level = SyntheticSensor::new(exact()).unwrap();
        let tilted = SyntheticSensor::new(SyntheticConfig {
            camera_height_mm: 1900.0,
            camera_tilt_deg: 20.0,
            ..exact()
        })
        .unwrap();
        let height_above_floor = |s: &SyntheticSensor| {
            let body = s.body_in_camera(0, 0).unwrap();
            let (p, n) = s.floor_in_camera();
            let (p, n) = (Vec3::from(p), Vec3::from(n));
            body.joints.map(|j| n.dot(&(j - p)))
        };
        let (a, b) = (height_above_floor(&level), height_above_floor(&tilted));
        for j in Joint::ALL {
            let (a, b) = (a[j.index()], b[j.index()]);
            assert!((a - b).abs() < 0.05, "{j:?}: {a} level, {b} tilted");
        }
        // The head is where the body puts it, far above the floor in both.
        assert!(a[Joint::Head.index()] > 1500.0);
        let e = SyntheticConfig {
            camera_tilt_deg: 75.0,
            ..exact()
        }
        .validate()
        .unwrap_err();
        assert_eq!(e.key().as_deref(), Some("camera-tilt-deg"));
    }

    #[test]
    fn sway_and_breathing_move_the_body_over_the_cycle() {
        for which in ["sway", "breathing"] {
            let mut config = exact();
            if which == "sway" {
                config.faults.sway.enabled = true;
            } else {
                config.faults.breathing.enabled = true;
            }
            let mut s = SyntheticSensor::new(config).unwrap();
            let (h0, d0, _) = frame_of(&mut s, 0);
            let (h1, d1, _) = frame_of(&mut s, 22); // a quarter cycle
            assert_ne!(d0, d1, "{which}");
            let (_, d2, _) = frame_of(&mut s, 90); // one full cycle later
            assert_eq!(d0, d2, "{which} is periodic");
            if which == "sway" {
                let head0 = h0.joints[0].position_mm;
                let head1 = h1.joints[0].position_mm;
                let moved = (head1[0] - head0[0]).abs();
                assert!(moved > 5.0 && moved < 12.0, "{moved}");
            }
        }
    }

    #[test]
    fn a_turning_shopper_turns_out_and_back_about_the_feet() {
        // The shoulder line seen from above: along the camera's x facing it, along its
        // depth at the quarter turn's height, and back; the feet stay where they were.
        for mode in [RenderMode::Live, RenderMode::Cycle] {
            let config = SyntheticConfig {
                turn: Turn::QUARTER,
                mode,
                cycle_frames: 6,
                ..exact()
            };
            let mut s = SyntheticSensor::new(config).unwrap();
            let shoulder_yaw = |h: &FrameHeader| {
                let l = h.joints[Joint::LeftShoulder.index()].position_mm;
                let r = h.joints[Joint::RightShoulder.index()].position_mm;
                (l[2] - r[2]).atan2(l[0] - r[0]).to_degrees().abs()
            };
            let (front, d0, _) = frame_of(&mut s, 0);
            let (side, d45, _) = frame_of(&mut s, 45);
            let (back, d90, _) = frame_of(&mut s, 90);
            let facing = |yaw: f32| yaw.min(180.0 - yaw);
            assert!(facing(shoulder_yaw(&front)) < 1.0, "{mode:?}");
            assert!((shoulder_yaw(&side) - 90.0).abs() < 1.0, "{mode:?}");
            assert!(facing(shoulder_yaw(&back)) < 1.0, "{mode:?}");
            assert_ne!(d0, d45);
            assert_eq!(d0, d90, "{mode:?}: back where the turn started");
            let feet = |h: &FrameHeader| {
                let [l, r] =
                    [Joint::LeftFoot, Joint::RightFoot].map(|j| h.joints[j.index()].position_mm);
                [0.5 * (l[0] + r[0]), 0.5 * (l[2] + r[2])]
            };
            let (a, b) = (feet(&front), feet(&side));
            assert!(
                (a[0] - b[0]).abs() < 1.0 && (a[1] - b[1]).abs() < 1.0,
                "{a:?} {b:?}"
            );
        }
        let e = SyntheticConfig {
            turn: Turn {
                degrees: 90.0,
                frames: 1,
                start_frame: 0,
            },
            ..exact()
        }
        .validate()
        .unwrap_err();
        assert_eq!(e.key().as_deref(), Some("turn.frames"));
    }

    #[test]
    fn cycle_mode_produces_the_same_frames_as_live_mode() {
        let live_config = SyntheticConfig {
            cycle_frames: 6,
            ..SyntheticConfig::default()
        };
        let cycle_config = SyntheticConfig {
            mode: RenderMode::Cycle,
            ..live_config.clone()
        };
        let mut live = SyntheticSensor::new(live_config).unwrap();
        let mut cycle = SyntheticSensor::new(cycle_config).unwrap();
        for frame in [0, 1, 5, 6, 13] {
            let a = frame_of(&mut live, frame);
            let b = frame_of(&mut cycle, frame);
            assert_eq!(a.1, b.1, "depth of frame {frame}");
            assert_eq!(a.2, b.2, "labels of frame {frame}");
            assert_eq!(a.0.joints, b.0.joints);
        }
    }

    #[test]
    fn same_seed_same_frames_other_seed_other_noise() {
        let mut a = SyntheticSensor::new(SyntheticConfig::default()).unwrap();
        let mut b = SyntheticSensor::new(SyntheticConfig::default()).unwrap();
        let mut c = SyntheticSensor::new(SyntheticConfig {
            seed: 2,
            ..SyntheticConfig::default()
        })
        .unwrap();
        let fa = frame_of(&mut a, 3);
        assert_eq!(fa.1, frame_of(&mut b, 3).1);
        assert_ne!(fa.1, frame_of(&mut c, 3).1);
    }

    #[test]
    fn shoppers_step_in_and_out_with_their_own_labels() {
        let config = SyntheticConfig {
            shoppers: vec![
                Shopper {
                    frames: 3,
                    label: 1,
                    ..Shopper::default()
                },
                Shopper {
                    sex: Sex::Female,
                    frames: 2,
                    label: 2,
                    ..Shopper::default()
                },
            ],
            gap_frames: 2,
            faults: SensorFaults::none(),
            ..SyntheticConfig::default()
        };
        let mut s = SyntheticSensor::new(config).unwrap();
        let n = s.intrinsics().pixel_count();
        let mut header = FrameHeader::zeroed();
        let (mut depth, mut labels) = (vec![0; n], vec![0; n]);
        let mut subjects = Vec::new();
        while s.next_frame(&mut header, &mut depth, &mut labels).unwrap() {
            subjects.push(header.subject);
            let max_label = labels.iter().copied().max().unwrap_or(0);
            assert_eq!(u32::from(max_label), header.subject);
            if header.subject == 0 {
                assert!(header.joints.iter().all(|j| j.confidence == 0.0));
            }
        }
        assert_eq!(subjects, [0, 0, 1, 1, 1, 0, 0, 2, 2]);
        assert_eq!(s.truths().len(), 2);
    }

    #[test]
    fn config_reads_kebab_case_and_rejects_unknown_keys() {
        let c: SyntheticConfig = serde_json::from_str(
            r#"{"preset": "azure-nfov", "subject-distance-mm": 2500, "mode": "cycle",
                "shoppers": [{"sex": "female", "row": 4, "frames": 30, "label": 2}]}"#,
        )
        .unwrap();
        assert_eq!(c.preset, SensorPreset::AzureNfov);
        assert_eq!(c.mode, RenderMode::Cycle);
        assert_eq!(c.shoppers[0].row, 4);
        assert!(serde_json::from_str::<SyntheticConfig>(r#"{"distance": 3}"#).is_err());
    }

    #[test]
    fn rejects_a_subject_row_that_does_not_exist() {
        let err = SyntheticSensor::new(SyntheticConfig {
            row: 99_999,
            ..SyntheticConfig::default()
        })
        .unwrap_err();
        assert!(err.to_string().contains("99999"), "{err}");
    }

    #[test]
    fn fault_values_and_a_room_beyond_reason_are_refused_naming_the_key() {
        let key_of = |c: SyntheticConfig| c.validate().unwrap_err().key().unwrap();
        let with = |edit: &dyn Fn(&mut SyntheticConfig)| {
            let mut c = SyntheticConfig::default();
            edit(&mut c);
            c
        };
        for v in [f32::NAN, f32::INFINITY, -0.1, 1.5] {
            assert_eq!(
                key_of(with(&|c| c.faults.lost_joints.probability = v)),
                "faults.lost-joints.probability"
            );
            assert_eq!(
                key_of(with(&|c| c.faults.edge_dropout.probability = v)),
                "faults.edge-dropout.probability"
            );
            assert_eq!(
                key_of(with(&|c| c.faults.flying_pixels.probability = v)),
                "faults.flying-pixels.probability"
            );
            assert_eq!(
                key_of(with(&|c| c.faults.label_errors.probability = v)),
                "faults.label-errors.probability"
            );
        }
        for v in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -1.0] {
            assert_eq!(
                key_of(with(&|c| c.faults.depth_noise.coefficient_per_m = v)),
                "faults.depth-noise.coefficient-per-m"
            );
            assert_eq!(
                key_of(with(&|c| c.faults.disparity_quantisation.step_per_m = v)),
                "faults.disparity-quantisation.step-per-m"
            );
            assert_eq!(
                key_of(with(&|c| c.faults.joint_jitter.sigma_mm = Some(v))),
                "faults.joint-jitter.sigma-mm"
            );
            assert_eq!(
                key_of(with(&|c| c.faults.joint_bias.sigma_mm = Some(v))),
                "faults.joint-bias.sigma-mm"
            );
            assert_eq!(
                key_of(with(&|c| c.faults.sway.amplitude_mm = v)),
                "faults.sway.amplitude-mm"
            );
            assert_eq!(
                key_of(with(&|c| c.faults.breathing.amplitude = v)),
                "faults.breathing.amplitude"
            );
        }
        assert_eq!(
            key_of(with(&|c| c.faults.joint_bias.shoulders_out_mm = f32::NAN)),
            "faults.joint-bias.shoulders-out-mm"
        );
        // A disabled fault is checked too: enabling it later must not make it count.
        assert_eq!(
            key_of(with(&|c| {
                c.faults.lost_joints.enabled = false;
                c.faults.lost_joints.probability = 2.0;
            })),
            "faults.lost-joints.probability"
        );
        // The bounds themselves pass.
        with(&|c| {
            c.faults.lost_joints.probability = 1.0;
            c.faults.edge_dropout.probability = 0.0;
            c.faults.joint_bias.shoulders_out_mm = -1000.0;
        })
        .validate()
        .unwrap();
        SensorFaults::none().check().unwrap();
        assert_eq!(
            key_of(with(&|c| c.camera_height_mm = 1e30)),
            "camera-height-mm"
        );
        assert_eq!(
            key_of(with(&|c| c.subject_distance_mm = 10_001.0)),
            "subject-distance-mm"
        );
        assert_eq!(
            key_of(with(&|c| c.wall_distance_mm = 1e30)),
            "wall-distance-mm"
        );
        with(&|c| c.camera_height_mm = MAX_ROOM_MM)
            .validate()
            .unwrap();
    }

    #[test]
    fn validate_refuses_what_the_sensor_cannot_run_naming_the_key() {
        let key_of = |c: SyntheticConfig| c.validate().unwrap_err().key().unwrap();
        for fps in [0, 241, 1_000_000_000] {
            let c = SyntheticConfig {
                fps,
                ..SyntheticConfig::default()
            };
            let e = c.validate().unwrap_err();
            assert_eq!(e.key().as_deref(), Some("fps"));
            assert!(e.to_string().contains("1..=240"), "{e}");
            // The sensor refuses it the same way.
            assert_eq!(
                SyntheticSensor::new(c).unwrap_err().key().as_deref(),
                Some("fps")
            );
        }
        for fps in [1, 30, 240] {
            SyntheticConfig {
                fps,
                ..SyntheticConfig::default()
            }
            .validate()
            .unwrap();
        }
        let cycle = |cycle_frames, preset| SyntheticConfig {
            cycle_frames,
            preset,
            mode: RenderMode::Cycle,
            ..SyntheticConfig::default()
        };
        assert_eq!(key_of(cycle(0, SensorPreset::KinectV1)), "cycle-frames");
        assert_eq!(key_of(cycle(901, SensorPreset::KinectV1)), "cycle-frames");
        assert_eq!(
            key_of(cycle(900, SensorPreset::Stress1080p)),
            "cycle-frames"
        );
        cycle(90, SensorPreset::Stress1080p).validate().unwrap();
        assert_eq!(
            key_of(SyntheticConfig {
                frame_limit: Some(0),
                ..SyntheticConfig::default()
            }),
            "frame-limit"
        );
        assert_eq!(
            key_of(SyntheticConfig {
                subject_label: 0,
                ..SyntheticConfig::default()
            }),
            "subject-label"
        );
        let mut script = SyntheticConfig::three_shoppers();
        script.shoppers[1].label = 0;
        assert_eq!(key_of(script), "shoppers[1].label");
        let mut script = SyntheticConfig::three_shoppers();
        script.shoppers[2].frames = 0;
        assert_eq!(key_of(script), "shoppers[2].frames");
    }

    #[test]
    fn every_preset_passes_validation_and_rows_are_checked_per_shopper() {
        for preset in SensorPreset::ALL {
            SyntheticConfig {
                preset,
                ..SyntheticConfig::default()
            }
            .validate()
            .unwrap();
        }
        SyntheticConfig::three_shoppers().check_rows().unwrap();
        let mut script = SyntheticConfig::three_shoppers();
        script.shoppers[1].row = 5000;
        let e = script.check_rows().unwrap_err();
        assert_eq!(e.key().as_deref(), Some("shoppers[1].row"));
        assert!(e.to_string().contains("5000"), "{e}");
        let e = SyntheticConfig {
            row: 99_999,
            ..SyntheticConfig::default()
        }
        .check_rows()
        .unwrap_err();
        assert_eq!(e.key().as_deref(), Some("row"));
    }

    /// The exact sensor's first frame wearing `clothing`, with the sensor.
    fn dressed_frame(clothing: Clothing) -> (SyntheticSensor, Vec<u16>, Vec<u8>) {
        let mut s = SyntheticSensor::new(SyntheticConfig {
            clothing,
            ..exact()
        })
        .unwrap();
        let (_, depth, labels) = frame_of(&mut s, 0);
        (s, depth, labels)
    }

    /// Each user pixel of `depth`/`labels` as a point in the room (the level camera's
    /// coordinates lifted by its height), by pixel.
    fn user_points(s: &SyntheticSensor, depth: &[u16], labels: &[u8]) -> Vec<Option<Vec3>> {
        let k = s.intrinsics();
        let lift = Vec3::new(0.0, s.config().camera_height_mm, 0.0);
        (0..k.pixel_count())
            .map(|i| {
                let (u, v) = ((i % k.width as usize) as f32, (i / k.width as usize) as f32);
                (labels[i] == 1)
                    .then(|| Vec3::from(k.point_in_camera(u, v, f32::from(depth[i]))) + lift)
            })
            .collect()
    }

    /// For every user pixel of `dressed` selected by `keep`, the distance in 3-D to the
    /// nearest user pixel of `bare` (within ±12 pixels), sorted.
    fn distances_to_bare(
        s: &SyntheticSensor,
        dressed: &[Option<Vec3>],
        bare: &[Option<Vec3>],
        keep: impl Fn(&Vec3) -> bool,
    ) -> Vec<f32> {
        let k = s.intrinsics();
        let (w, h) = (k.width as i64, k.height as i64);
        let mut out = Vec::new();
        for (i, p) in dressed.iter().enumerate() {
            let Some(p) = p.filter(|p| keep(p)) else {
                continue;
            };
            let (u, v) = (i as i64 % w, i as i64 / w);
            let mut nearest = f32::INFINITY;
            for dv in -12..=12 {
                for du in -12..=12 {
                    let (uu, vv) = (u + du, v + dv);
                    if (0..w).contains(&uu)
                        && (0..h).contains(&vv)
                        && let Some(q) = bare[(vv * w + uu) as usize]
                    {
                        nearest = nearest.min((p - q).norm());
                    }
                }
            }
            out.push(nearest);
        }
        out.sort_by(f32::total_cmp);
        out
    }

    #[test]
    fn clothes_are_rendered_the_offset_outside_the_body_and_the_truth_stays_the_body() {
        let (bare_sensor, bare_depth, bare_labels) = dressed_frame(Clothing::BARE);
        let subject = embedded_subject(Sex::Male, 0).unwrap();
        let bare = user_points(&bare_sensor, &bare_depth, &bare_labels);
        let trunk = |p: &Vec3| {
            p.y > subject.trochanterion_height_mm + 30.0
                && p.y < subject.axilla_height_mm - 30.0
                && p.x.abs() < 0.3 * subject.chest_breadth_mm
        };
        let head = |p: &Vec3| p.y > subject.stature_mm - 0.5 * subject.head_height_mm();
        let thigh = |p: &Vec3| {
            p.y > subject.lateral_femoral_epicondyle_height_mm + 60.0
                && p.y < subject.crotch_height_mm - 60.0
        };
        for offset_mm in [10.0f32, 30.0] {
            let (s, depth, labels) = dressed_frame(Clothing {
                offset_mm,
                skirt: false,
            });
            // The ground truth is the body's, whatever it wears.
            assert_eq!(s.truth(), bare_sensor.truth());
            let dressed = user_points(&s, &depth, &labels);
            let users = |l: &[u8]| l.iter().filter(|&&l| l == 1).count();
            assert!(users(&labels) > users(&bare_labels));
            for (part, keep) in [
                ("trunk", &trunk as &dyn Fn(&Vec3) -> bool),
                ("thigh", &thigh),
            ] {
                let d = distances_to_bare(&s, &dressed, &bare, keep);
                assert!(d.len() > 500, "{part}: {} pixels", d.len());
                let (p10, median) = (d[d.len() / 10], d[d.len() / 2]);
                // A pixel is ~5 mm across at 3 m and depth whole mm: the nearest bare
                // point lies within ~3 mm of the true surface.
                assert!(
                    (median - offset_mm).abs() < 3.0 && p10 > offset_mm - 4.0,
                    "{offset_mm} mm, {part}: median {median}, 10th percentile {p10}"
                );
            }
            // The head stays bare.
            let d = distances_to_bare(&s, &dressed, &bare, head);
            assert!(d[d.len() / 2] < 3.0, "head moved {}", d[d.len() / 2]);
        }
    }

    #[test]
    fn a_skirt_hides_the_gap_between_the_legs_and_is_labelled_as_the_user() {
        let subject = embedded_subject(Sex::Male, 0).unwrap();
        let (bare_sensor, bare_depth, bare_labels) = dressed_frame(Clothing::BARE);
        let (s, depth, labels) = dressed_frame(Clothing {
            offset_mm: 0.0,
            skirt: true,
        });
        assert_eq!(s.truth(), bare_sensor.truth());
        let k = s.intrinsics();
        let w = k.width as usize;
        // The image row at mid-thigh: room height y is camera Y + 1000 mm at 3 m.
        let y_mm = 0.5 * (subject.crotch_height_mm + subject.lateral_femoral_epicondyle_height_mm);
        let v = (k.cy - (y_mm - 1000.0) * k.fx / 3000.0).round() as usize;
        let row = |l: &[u8]| -> Vec<usize> { (0..w).filter(|&u| l[v * w + u] == 1).collect() };
        let (bare_row, skirt_row) = (row(&bare_labels), row(&labels));
        let gaps = |r: &[usize]| r.windows(2).filter(|p| p[1] > p[0] + 1).count();
        // Bare, the two thighs stand apart: one gap of background between them, there at
        // the image's centre column.
        assert_eq!(gaps(&bare_row), 1, "{bare_row:?}");
        let centre = k.cx.round() as usize;
        assert_eq!(bare_labels[v * w + centre], 0);
        // In the skirt, one run, wider than the thighs, all nearer than the wall.
        assert_eq!(gaps(&skirt_row), 0, "{skirt_row:?}");
        assert!(skirt_row.len() > bare_row.len() + 2);
        assert_eq!(labels[v * w + centre], 1);
        for &u in &skirt_row {
            assert!(depth[v * w + u] < bare_depth[v * w + centre], "{u}");
        }
    }

    #[test]
    fn clothing_reads_its_command_line_form_and_rejects_bad_offsets() {
        let read = |s: &str| s.parse::<Clothing>();
        assert_eq!(read("none").unwrap(), Clothing::BARE);
        assert_eq!(
            read("20mm,skirt").unwrap(),
            Clothing {
                offset_mm: 20.0,
                skirt: true
            }
        );
        assert_eq!(read("skirt").unwrap().to_string(), "skirt");
        assert_eq!(read("12.5mm").unwrap().to_string(), "12.5mm");
        assert!(read("20").unwrap_err().contains("`20`"));
        assert!(read("-5mm").is_err() && read("500mm").is_err());
        let e = SyntheticConfig {
            clothing: Clothing {
                offset_mm: f32::NAN,
                skirt: false,
            },
            ..SyntheticConfig::default()
        }
        .validate()
        .unwrap_err();
        assert_eq!(e.key().as_deref(), Some("clothing.offset-mm"));
    }

    #[test]
    fn rejects_buffers_of_the_wrong_size() {
        let mut s = SyntheticSensor::new(exact()).unwrap();
        let mut header = FrameHeader::zeroed();
        let err = s
            .next_frame(&mut header, &mut [0; 10], &mut [0; 10])
            .unwrap_err();
        assert!(matches!(err, SourceError::BufferSize { .. }));
    }
}
