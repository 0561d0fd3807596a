//! Contract 3: the parameters handed to the cloth simulator, once per completed
//! one-second window of a subject's session — as a fixed-size `#[repr(C)]` sample on
//! `fitroom/simulation-parameters`, and as a JSON line.

use std::fmt;

use bytemuck::{Pod, Zeroable};
#[cfg(feature = "iceoryx2")]
use iceoryx2::prelude::ZeroCopySend;
use serde::de::{MapAccess, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::joints::{BONE_COUNT, Bone, JOINT_COUNT, Joint};
use crate::measurement::{FloorSource, LAYOUT1_MEASURE_COUNT, MEASURE_COUNT, Measure};
use crate::versions::PARAMETERS_FORMAT;

/// Bytes of the NUL-padded UTF-8 garment id.
pub const GARMENT_ID_LEN: usize = 32;
/// Bytes of the NUL-padded UTF-8 garment size label (`S`, `M`, `XL`, ...).
pub const GARMENT_SIZE_LEN: usize = 8;
/// [`SimulationParameters::garment_cut`]: no size chosen (a one-size garment, or neither
/// dimension measured).
pub const GARMENT_CUT_NONE: u32 = 0;
/// [`SimulationParameters::garment_cut`]: a men's size.
pub const GARMENT_CUT_MEN: u32 = 1;
/// [`SimulationParameters::garment_cut`]: a women's size.
pub const GARMENT_CUT_WOMEN: u32 = 2;

/// One averaged collision sphere.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("fitroom::SphereParameters::v1")
)]
pub struct SphereParameters {
    pub center_mm: [f32; 3],
    /// NaN when no frame of the window fitted this sphere.
    pub radius_mm: f32,
    pub radius_stddev_mm: f32,
    /// Frames of the window in which this sphere was fitted.
    pub frames_used: u32,
}

/// A tapered capsule along one [`Bone`]: the two joint spheres at its ends, joined by
/// the cone tangent to both (Unity's `ClothSphereColliderPair`, NvCloth's capsule of two
/// spheres). A copy of the two [`SphereParameters`] of the bone's joints; all NaN when
/// either end has no sphere in the window.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("fitroom::CapsuleParameters::v1")
)]
pub struct CapsuleParameters {
    /// Centre of the sphere at the bone's start joint ([`Bone::joints`]`.0`).
    pub start_mm: [f32; 3],
    pub start_radius_mm: f32,
    /// Centre of the sphere at the bone's end joint ([`Bone::joints`]`.1`).
    pub end_mm: [f32; 3],
    pub end_radius_mm: f32,
}

impl CapsuleParameters {
    /// No capsule: every value NaN.
    pub const MISSING: Self = Self {
        start_mm: [f32::NAN; 3],
        start_radius_mm: f32::NAN,
        end_mm: [f32::NAN; 3],
        end_radius_mm: f32::NAN,
    };

    /// The capsule of every bone from the window's joint spheres: a bone gets one only
    /// when both its joints have a finite centre and radius.
    #[must_use]
    pub fn of_spheres(spheres: &[SphereParameters; JOINT_COUNT]) -> [Self; BONE_COUNT] {
        Bone::ALL.map(|bone| {
            let (a, b) = bone.joints();
            let (a, b) = (&spheres[a.index()], &spheres[b.index()]);
            let usable = |s: &SphereParameters| {
                s.radius_mm.is_finite() && s.center_mm.iter().all(|c| c.is_finite())
            };
            if usable(a) && usable(b) {
                Self {
                    start_mm: a.center_mm,
                    start_radius_mm: a.radius_mm,
                    end_mm: b.center_mm,
                    end_radius_mm: b.radius_mm,
                }
            } else {
                Self::MISSING
            }
        })
    }

    /// Whether the window gave this bone a capsule.
    #[must_use]
    pub fn is_present(&self) -> bool {
        self.start_radius_mm.is_finite() && self.end_radius_mm.is_finite()
    }
}

/// The simulator parameters of one completed window (contract 3, version 1).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("fitroom::SimulationParameters::v1")
)]
pub struct SimulationParameters {
    pub session: u64,
    pub first_timestamp_us: u64,
    pub last_timestamp_us: u64,
    /// `CLOCK_MONOTONIC` ns at capture of the window's last frame.
    pub last_capture_monotonic_ns: u64,
    /// `CLOCK_MONOTONIC` ns when the consumer emitted these parameters.
    pub emitted_monotonic_ns: u64,
    /// Contract-3 version ([`PARAMETERS_VERSION`]).
    pub version: u32,
    pub subject: u32,
    pub source_id: u32,
    pub frames_used: u32,
    pub frames_rejected: u32,
    /// Which window of the session this is, from 1 (a shopper who stays gets a new
    /// window each second).
    pub window: u32,
    /// Indexed by [`Measure`] (the first [`LAYOUT1_MEASURE_COUNT`] measures; the later
    /// ones are layout 2's [`SimulationParametersV2::body2_mm`]); NaN where no frame of
    /// the window measured it.
    pub body_mm: [f32; LAYOUT1_MEASURE_COUNT],
    /// Indexed like `body_mm`; NaN where fewer than one frame measured it.
    pub body_stddev_mm: [f32; LAYOUT1_MEASURE_COUNT],
    /// Indexed by [`Joint`].
    pub spheres: [SphereParameters; JOINT_COUNT],
    pub avatar_scale: [f32; 3],
    pub garment_scale: [f32; 3],
    /// NUL-padded UTF-8.
    pub garment_id: [u8; GARMENT_ID_LEN],
    /// Indexed by [`Bone`]: the capsules along the bones ([`CapsuleParameters::of_spheres`]).
    pub capsules: [CapsuleParameters; BONE_COUNT],
    // ---- appended after version 1's first layout (forward compatible: docs/contracts.md)
    /// The size of the garment the shopper should try, the one `garment_scale` is against
    /// (NUL-padded UTF-8, e.g. `M`); all NUL when no size was chosen.
    pub garment_size: [u8; GARMENT_SIZE_LEN],
    /// The cut of `garment_size`: [`GARMENT_CUT_MEN`], [`GARMENT_CUT_WOMEN`] or
    /// [`GARMENT_CUT_NONE`].
    pub garment_cut: u32,
    /// How much nearer the chosen size's fit body is than the next nearest size's, as a
    /// distance of scale factors (0.02 = 2 % of a factor; near 0: between two sizes); NaN
    /// when the garment has one size or no size was chosen.
    pub garment_size_margin: f32,
    /// The floor plane the window's heights were measured from (its last frame's: the
    /// session's estimate, refined the longest): a point on it, mm, camera coordinates.
    pub floor_point_mm: [f32; 3],
    /// Its upward unit normal.
    pub floor_normal: [f32; 3],
    /// Where it came from: a `FloorSource` code; 0 = no floor plane (the fields above
    /// are NaN).
    pub floor_source: u32,
    pub _pad_floor: u32,
}

/// One frozen layout of the contract-3 sample: what a simulator built against the release
/// that introduced it declares, and what every later release keeps publishing, beside its
/// newer layouts, on [`crate::ServiceNames::simulation_parameters_layout`]`(layout)`
/// (docs/contracts.md, "Layouts of the parameters sample").
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ParametersLayout {
    /// 1, 2, ...: the service `<root>/simulation-parameters` (1) or
    /// `<root>/simulation-parameters/v<layout>`.
    pub layout: u32,
    /// The iceoryx2 type name of the payload (iceoryx2 compares it exactly).
    pub type_name: &'static str,
    /// `size_of` the payload (iceoryx2 compares it exactly).
    pub size: usize,
    /// `align_of` the payload.
    pub align: usize,
}

/// Every layout of the contract-3 sample, oldest first; the last is the newest, the one
/// fitroom fills. Entries are never changed or removed: a later release that needs new
/// fields appends an entry whose struct begins with the previous layout's struct, byte for
/// byte, and the consumer publishes each layout's prefix of the newest sample on its own
/// service. [`SimulationParameters`] is layout 1, frozen at 936 bytes (asserted below).
pub const PARAMETERS_LAYOUTS: &[ParametersLayout] = &[
    ParametersLayout {
        layout: 1,
        type_name: "fitroom::SimulationParameters::v1",
        size: 936,
        align: 8,
    },
    ParametersLayout {
        layout: 2,
        type_name: "fitroom::SimulationParameters::v2",
        size: 984,
        align: 8,
    },
];

/// The newest layout of the sample, the one fitroom's own readers open.
pub const PARAMETERS_LAYOUT: u32 = 2;

/// Number of measures layout 2 appends ([`SimulationParametersV2::body2_mm`]).
pub const LAYOUT2_MEASURE_COUNT: usize = MEASURE_COUNT - LAYOUT1_MEASURE_COUNT;

/// [`SimulationParametersV2::z_scale`]: `z` follows `x` (the paper's rule).
pub const Z_SCALE_X: u32 = 1;
/// [`SimulationParametersV2::z_scale`]: `z` is the measured chest depth against the fit
/// body's.
pub const Z_SCALE_DEPTH: u32 = 2;

/// Layout 2 of the contract-3 sample: layout 1 unchanged, then the girths and chest depth
/// (the measures after the first [`LAYOUT1_MEASURE_COUNT`]) and how the size was chosen
/// (docs/contracts.md, "Layouts of the parameters sample").
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("fitroom::SimulationParameters::v2")
)]
pub struct SimulationParametersV2 {
    /// Every field of layout 1, at its offset.
    pub layout1: SimulationParameters,
    /// The measures after layout 1's, in [`Measure`] order: chest, waist and hip girth,
    /// chest depth; NaN where no frame of the window measured it.
    pub body2_mm: [f32; LAYOUT2_MEASURE_COUNT],
    /// Their standard deviations over the window, same order.
    pub body2_stddev_mm: [f32; LAYOUT2_MEASURE_COUNT],
    /// How far inside the chosen size's range of its primary dimension the shopper is,
    /// mm, from the boundary toward the nearer neighbouring size (negative: outside every
    /// size's range); NaN when the size was not chosen by a primary dimension.
    pub garment_size_margin_mm: f32,
    /// The primary dimension `garment_size_margin_mm` is in, as the [`Measure`]'s index
    /// + 1 (0: none).
    pub garment_size_dimension: u32,
    /// Where the `z` scale factors came from: [`Z_SCALE_X`] or [`Z_SCALE_DEPTH`].
    pub z_scale: u32,
    /// Which of `body2_mm` were fused from the shopper's turn (the back seen, not
    /// modelled): bit `j` for `body2_mm[j]`; the others come from the front of each
    /// frame. Layout 2's last four bytes, zero padding in writers before it, which reads
    /// as none from a turn: what those writers measured.
    pub from_turn: u32,
}

const _: () = {
    assert!(std::mem::size_of::<SimulationParametersV2>() == PARAMETERS_LAYOUTS[1].size);
    assert!(std::mem::align_of::<SimulationParametersV2>() == PARAMETERS_LAYOUTS[1].align);
};

// Layout 1 is frozen: a simulator built against this release declares exactly these 936
// bytes under this type name, and iceoryx2 refuses any other size. A field that does not
// fit goes into a new layout (docs/contracts.md), never into this struct.
const _: () = {
    assert!(std::mem::size_of::<SimulationParameters>() == PARAMETERS_LAYOUTS[0].size);
    assert!(std::mem::align_of::<SimulationParameters>() == PARAMETERS_LAYOUTS[0].align);
    assert!(PARAMETERS_LAYOUTS[PARAMETERS_LAYOUTS.len() - 1].layout == PARAMETERS_LAYOUT);
};

impl SimulationParameters {
    /// The value of `measure`, or `None` when the window never measured it.
    #[must_use]
    pub fn body(&self, measure: Measure) -> Option<f32> {
        self.body_mm.get(measure.index()).copied().and_then(finite)
    }

    /// The garment id as text (up to the first NUL; invalid UTF-8 is replaced).
    #[must_use]
    pub fn garment_id(&self) -> String {
        let end = self
            .garment_id
            .iter()
            .position(|b| *b == 0)
            .unwrap_or(GARMENT_ID_LEN);
        String::from_utf8_lossy(&self.garment_id[..end]).into_owned()
    }

    /// The garment size label as text (empty when no size was chosen).
    #[must_use]
    pub fn garment_size(&self) -> String {
        let end = self
            .garment_size
            .iter()
            .position(|b| *b == 0)
            .unwrap_or(GARMENT_SIZE_LEN);
        String::from_utf8_lossy(&self.garment_size[..end]).into_owned()
    }

    /// Sets the garment size label, truncated at a character boundary to fit.
    pub fn set_garment_size(&mut self, size: &str) {
        self.garment_size = [0; GARMENT_SIZE_LEN];
        let mut end = size.len().min(GARMENT_SIZE_LEN);
        while !size.is_char_boundary(end) {
            end -= 1;
        }
        self.garment_size[..end].copy_from_slice(&size.as_bytes()[..end]);
    }

    /// Sets the garment id, truncated at a character boundary to fit.
    pub fn set_garment_id(&mut self, id: &str) {
        self.garment_id = [0; GARMENT_ID_LEN];
        let mut end = id.len().min(GARMENT_ID_LEN);
        while !id.is_char_boundary(end) {
            end -= 1;
        }
        self.garment_id[..end].copy_from_slice(&id.as_bytes()[..end]);
    }

    /// The contract-3 JSON form.
    #[must_use]
    pub fn to_json(&self) -> SimulationParametersJson {
        SimulationParametersJson {
            format: PARAMETERS_FORMAT.to_owned(),
            version: self.version,
            subject: self.subject,
            session: self.session,
            window: WindowJson {
                index: self.window,
                first_timestamp_us: self.first_timestamp_us,
                last_timestamp_us: self.last_timestamp_us,
                frames_used: self.frames_used,
                frames_rejected: self.frames_rejected,
            },
            body: MeasureMap::of_layout1(&self.body_mm),
            spheres: Joint::ALL
                .iter()
                .map(|&joint| {
                    let s = &self.spheres[joint.index()];
                    SphereJson {
                        joint,
                        center_mm: s
                            .center_mm
                            .iter()
                            .all(|c| c.is_finite())
                            .then_some(s.center_mm),
                        radius_mm: finite(s.radius_mm),
                        radius_stddev_mm: finite(s.radius_stddev_mm),
                        frames_used: s.frames_used,
                    }
                })
                .collect(),
            scale: ScaleJson {
                avatar: self.avatar_scale.map(finite),
                garment: self.garment_scale.map(finite),
                garment_id: self.garment_id(),
                size: match self.garment_cut {
                    GARMENT_CUT_MEN | GARMENT_CUT_WOMEN => Some(SizeJson {
                        size: self.garment_size(),
                        cut: if self.garment_cut == GARMENT_CUT_MEN {
                            "men".to_owned()
                        } else {
                            "women".to_owned()
                        },
                        margin: finite(self.garment_size_margin),
                        dimension: None,
                        margin_mm: None,
                    }),
                    _ => None,
                },
                z: None,
            },
            stddev: MeasureMap::of_layout1(&self.body_stddev_mm),
            capsules: Bone::ALL
                .iter()
                .map(|&bone| {
                    let c = &self.capsules[bone.index()];
                    let (start_joint, end_joint) = bone.joints();
                    let present =
                        c.is_present() && c.start_mm.iter().chain(&c.end_mm).all(|v| v.is_finite());
                    CapsuleJson {
                        bone,
                        start_joint,
                        end_joint,
                        start_mm: present.then_some(c.start_mm),
                        start_radius_mm: present.then_some(c.start_radius_mm),
                        end_mm: present.then_some(c.end_mm),
                        end_radius_mm: present.then_some(c.end_radius_mm),
                    }
                })
                .collect(),
            floor: FloorSource::from_code(self.floor_source).map(|source| FloorJson {
                point_mm: self.floor_point_mm,
                normal: self.floor_normal,
                source,
            }),
            from_turn: Vec::new(),
        }
    }

    /// One contract-3 JSON line (without the newline).
    #[must_use]
    pub fn to_json_line(&self) -> String {
        // Serialising plain data with finite floats cannot fail.
        serde_json::to_string(&self.to_json()).unwrap_or_default()
    }
}

/// Layout 2 extends layout 1 as a C struct extends its first member: every layout-1 field
/// reads through (`p.spheres`, `p.garment_size()`); the methods layout 2 redefines
/// ([`SimulationParametersV2::body`], [`SimulationParametersV2::to_json`]) see every
/// measure.
impl std::ops::Deref for SimulationParametersV2 {
    type Target = SimulationParameters;
    fn deref(&self) -> &SimulationParameters {
        &self.layout1
    }
}

impl std::ops::DerefMut for SimulationParametersV2 {
    fn deref_mut(&mut self) -> &mut SimulationParameters {
        &mut self.layout1
    }
}

impl SimulationParametersV2 {
    /// Layout 1's values, nothing of layout 2 measured (NaN; no size dimension; `z`
    /// following `x`).
    #[must_use]
    pub fn from_layout1(layout1: SimulationParameters) -> Self {
        Self {
            layout1,
            body2_mm: [f32::NAN; LAYOUT2_MEASURE_COUNT],
            body2_stddev_mm: [f32::NAN; LAYOUT2_MEASURE_COUNT],
            garment_size_margin_mm: f32::NAN,
            garment_size_dimension: 0,
            z_scale: Z_SCALE_X,
            from_turn: 0,
        }
    }

    /// The window's value of `measure` (NaN: not measured).
    #[must_use]
    pub fn body_mm(&self, measure: Measure) -> f32 {
        let i = measure.index();
        match i.checked_sub(LAYOUT1_MEASURE_COUNT) {
            None => self.layout1.body_mm[i],
            Some(j) => self.body2_mm[j],
        }
    }

    /// The value of `measure`, or `None` when the window never measured it.
    #[must_use]
    pub fn body(&self, measure: Measure) -> Option<f32> {
        finite(self.body_mm(measure))
    }

    /// The standard deviation of `measure` over the window (NaN: unknown).
    #[must_use]
    pub fn body_stddev_mm(&self, measure: Measure) -> f32 {
        let i = measure.index();
        match i.checked_sub(LAYOUT1_MEASURE_COUNT) {
            None => self.layout1.body_stddev_mm[i],
            Some(j) => self.body2_stddev_mm[j],
        }
    }

    /// Sets `measure`'s value and standard deviation, in whichever layout holds it.
    pub fn set_body(&mut self, measure: Measure, value_mm: f32, stddev_mm: f32) {
        let i = measure.index();
        match i.checked_sub(LAYOUT1_MEASURE_COUNT) {
            None => {
                self.layout1.body_mm[i] = value_mm;
                self.layout1.body_stddev_mm[i] = stddev_mm;
            }
            Some(j) => {
                self.body2_mm[j] = value_mm;
                self.body2_stddev_mm[j] = stddev_mm;
            }
        }
    }

    /// True when the window's `measure` was fused from the shopper's turn.
    #[must_use]
    pub fn is_from_turn(&self, measure: Measure) -> bool {
        measure
            .turn_index()
            .is_some_and(|j| self.from_turn & (1 << j) != 0)
    }

    /// Marks the window's `measure` (a girth or the chest depth) as fused from the turn.
    pub fn set_from_turn(&mut self, measure: Measure) {
        if let Some(j) = measure.turn_index() {
            self.from_turn |= 1 << j;
        }
    }

    /// The primary dimension the size's margin is in, if the size was chosen by one.
    #[must_use]
    pub fn size_dimension(&self) -> Option<Measure> {
        let index = usize::try_from(self.garment_size_dimension)
            .ok()?
            .checked_sub(1)?;
        Measure::ALL.get(index).copied()
    }

    /// The contract-3 JSON form: layout 1's, with every measure and how the size and the
    /// `z` factors were chosen.
    #[must_use]
    pub fn to_json(&self) -> SimulationParametersJson {
        let mut json = self.layout1.to_json();
        for m in Measure::ALL {
            json.body.0[m.index()] = finite(self.body_mm(m));
            json.stddev.0[m.index()] = finite(self.body_stddev_mm(m));
        }
        if let Some(size) = &mut json.scale.size {
            size.dimension = self.size_dimension().map(|m| m.key().to_owned());
            size.margin_mm = finite(self.garment_size_margin_mm);
        }
        json.scale.z = match self.z_scale {
            Z_SCALE_DEPTH => Some(ZScale::Depth),
            _ => Some(ZScale::X),
        };
        json.from_turn = Measure::ALL
            .iter()
            .filter(|&&m| self.is_from_turn(m) && self.body(m).is_some())
            .map(|m| m.key().to_owned())
            .collect();
        json
    }

    /// One contract-3 JSON line (without the newline).
    #[must_use]
    pub fn to_json_line(&self) -> String {
        // Serialising plain data with finite floats cannot fail.
        serde_json::to_string(&self.to_json()).unwrap_or_default()
    }
}

/// Where contract 3's `z` scale factors come from (`scale.z`, the consumer's `z-scale`
/// setting).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ZScale {
    /// `z` follows `x` (the paper: a depth sensor sees no body depth to scale by).
    #[default]
    X,
    /// `z` is the measured chest depth against the fit body's chest depth.
    Depth,
}

impl ZScale {
    /// The sample's code ([`Z_SCALE_X`], [`Z_SCALE_DEPTH`]).
    #[must_use]
    pub const fn code(self) -> u32 {
        match self {
            ZScale::X => Z_SCALE_X,
            ZScale::Depth => Z_SCALE_DEPTH,
        }
    }
}

fn finite(v: f32) -> Option<f32> {
    v.is_finite().then_some(v)
}

/// Contract 3 as JSON. Unknown keys are ignored when reading.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SimulationParametersJson {
    pub format: String,
    pub version: u32,
    pub subject: u32,
    pub session: u64,
    pub window: WindowJson,
    pub body: MeasureMap,
    pub spheres: Vec<SphereJson>,
    pub scale: ScaleJson,
    pub stddev: MeasureMap,
    /// One per [`Bone`], in capsule order (fitroom's addition; absent from older writers).
    #[serde(default)]
    pub capsules: Vec<CapsuleJson>,
    /// The floor the heights were measured from (fitroom's addition; absent when there
    /// was no floor plane, and from older writers).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub floor: Option<FloorJson>,
    /// The `body` keys whose values were fused from the shopper's turn, the back seen
    /// (fitroom's addition, layout 2's `from_turn`; absent from older writers and when
    /// none was): the other girths come from the front of each frame, the back modelled.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub from_turn: Vec<String>,
}

impl SimulationParametersJson {
    /// What layout 1 of the sample carries of this window (a layout-1 reader's
    /// [`SimulationParameters::to_json`]): the measures after layout 1's, the size's
    /// `dimension` and `margin_mm` and `scale.z` left out.
    #[must_use]
    pub fn as_layout1(&self) -> Self {
        let mut json = self.clone();
        for m in Measure::ALL.iter().skip(LAYOUT1_MEASURE_COUNT) {
            json.body.0[m.index()] = None;
            json.stddev.0[m.index()] = None;
        }
        if let Some(size) = &mut json.scale.size {
            size.dimension = None;
            size.margin_mm = None;
        }
        json.scale.z = None;
        json.from_turn.clear();
        json
    }
}

/// A capsule of contract 3's JSON: every value `null` when either end had no sphere.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CapsuleJson {
    pub bone: Bone,
    pub start_joint: Joint,
    pub end_joint: Joint,
    pub start_mm: Option<[f32; 3]>,
    pub start_radius_mm: Option<f32>,
    pub end_mm: Option<[f32; 3]>,
    pub end_radius_mm: Option<f32>,
}

/// Contract 3's `floor`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FloorJson {
    pub point_mm: [f32; 3],
    pub normal: [f32; 3],
    pub source: FloorSource,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WindowJson {
    /// Which window of the session, from 1 (fitroom's addition; absent from older writers).
    #[serde(default)]
    pub index: u32,
    pub first_timestamp_us: u64,
    pub last_timestamp_us: u64,
    pub frames_used: u32,
    pub frames_rejected: u32,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SphereJson {
    pub joint: Joint,
    /// `null` when the joint was lost in every frame of the window.
    pub center_mm: Option<[f32; 3]>,
    /// `null` when no frame of the window fitted this sphere.
    pub radius_mm: Option<f32>,
    pub radius_stddev_mm: Option<f32>,
    pub frames_used: u32,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScaleJson {
    /// A factor is `null` when its dimension was never measured in the window.
    pub avatar: [Option<f32>; 3],
    pub garment: [Option<f32>; 3],
    pub garment_id: String,
    /// The size of the garment the shopper should try, which `garment` is scaled against
    /// (fitroom's addition; absent from older writers and when no size was chosen).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub size: Option<SizeJson>,
    /// Where the `z` factors came from (fitroom's addition, layout 2's `z_scale`; absent
    /// from older writers, whose `z` follows `x`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub z: Option<ZScale>,
}

/// The recommended garment size of one window (contract 3's `scale.size`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SizeJson {
    /// The size label (`S`, `M`, `L`, ...).
    pub size: String,
    /// `men` or `women`.
    pub cut: String,
    /// How much nearer this size's fit body is than the next nearest size's, as a
    /// distance of scale factors; `null` when the garment has one size.
    pub margin: Option<f32>,
    /// The primary dimension the size was chosen by (a `body` key such as
    /// `chest_girth_mm`; fitroom's addition, absent when the size was chosen by scale).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dimension: Option<String>,
    /// How far inside the size's range of `dimension` the shopper is, mm (negative:
    /// outside every size's range).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub margin_mm: Option<f32>,
}

/// A value (or `null`) per [`Measure`], serialised as a JSON object keyed by
/// [`Measure::key`] in index order. Unknown keys are ignored; missing keys read as `None`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MeasureMap(pub [Option<f32>; MEASURE_COUNT]);

impl MeasureMap {
    #[must_use]
    pub fn get(&self, measure: Measure) -> Option<f32> {
        self.0[measure.index()]
    }

    /// Layout 1's measures (the later ones `None`).
    #[must_use]
    pub fn of_layout1(values_mm: &[f32; LAYOUT1_MEASURE_COUNT]) -> Self {
        let mut out = Self::default();
        for (o, v) in out.0.iter_mut().zip(values_mm) {
            *o = finite(*v);
        }
        out
    }
}

impl Serialize for MeasureMap {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut map = serializer.serialize_map(Some(MEASURE_COUNT))?;
        for m in Measure::ALL {
            map.serialize_entry(m.key(), &self.0[m.index()])?;
        }
        map.end()
    }
}

impl<'de> Deserialize<'de> for MeasureMap {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct MeasureMapVisitor;
        impl<'de> Visitor<'de> for MeasureMapVisitor {
            type Value = MeasureMap;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("an object of body measures in mm")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut access: A) -> Result<MeasureMap, A::Error> {
                let mut out = MeasureMap::default();
                while let Some(key) = access.next_key::<String>()? {
                    match Measure::from_key(&key) {
                        Some(m) => out.0[m.index()] = access.next_value()?,
                        None => {
                            access.next_value::<serde::de::IgnoredAny>()?;
                        }
                    }
                }
                Ok(out)
            }
        }
        deserializer.deserialize_map(MeasureMapVisitor)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::versions::PARAMETERS_VERSION;

    fn sample() -> SimulationParameters {
        let mut p = SimulationParameters::zeroed();
        p.version = PARAMETERS_VERSION;
        p.subject = 1;
        p.session = 7;
        p.last_timestamp_us = 966_666;
        p.frames_used = 30;
        p.window = 2;
        p.body_mm = [f32::NAN; LAYOUT1_MEASURE_COUNT];
        p.body_stddev_mm = [f32::NAN; LAYOUT1_MEASURE_COUNT];
        p.body_mm[Measure::Height.index()] = 1756.2;
        p.body_mm[Measure::ShoulderWidth.index()] = 415.0;
        p.body_stddev_mm[Measure::Height.index()] = 3.5;
        for (i, s) in p.spheres.iter_mut().enumerate() {
            s.center_mm = [i as f32, 2.0, 3000.0];
            s.radius_mm = 50.0 + i as f32;
            s.frames_used = 30;
        }
        p.spheres[Joint::LeftHand.index()].radius_mm = f32::NAN;
        p.spheres[Joint::LeftHand.index()].frames_used = 0;
        p.spheres[Joint::RightHand.index()].center_mm = [f32::NAN; 3];
        p.spheres[Joint::RightHand.index()].radius_mm = f32::NAN;
        p.avatar_scale = [1.02, 1.01, 1.02];
        p.garment_scale = [0.98, 1.0, 0.98];
        p.capsules = CapsuleParameters::of_spheres(&p.spheres);
        p.set_garment_id("tshirt");
        p.set_garment_size("M");
        p.garment_cut = GARMENT_CUT_WOMEN;
        p.garment_size_margin = 0.025;
        p
    }

    #[test]
    fn capsules_join_the_spheres_of_their_bones_and_need_both() {
        let p = sample();
        let arm = p.capsules[Bone::LeftUpperArm.index()];
        let shoulder = p.spheres[Joint::LeftShoulder.index()];
        let elbow = p.spheres[Joint::LeftElbow.index()];
        assert_eq!(arm.start_mm, shoulder.center_mm);
        assert_eq!(arm.start_radius_mm, shoulder.radius_mm);
        assert_eq!(arm.end_mm, elbow.center_mm);
        assert_eq!(arm.end_radius_mm, elbow.radius_mm);
        // The left hand has no radius and the right hand no centre: no forearms.
        assert!(!p.capsules[Bone::LeftForearm.index()].is_present());
        assert!(!p.capsules[Bone::RightForearm.index()].is_present());
        assert!(p.capsules[Bone::Neck.index()].is_present());
        let v: serde_json::Value = serde_json::from_str(&p.to_json_line()).unwrap();
        let capsules = v["capsules"].as_array().unwrap();
        assert_eq!(capsules.len(), 10);
        assert_eq!(capsules[0]["bone"], "left_upper_arm");
        assert_eq!(capsules[0]["start_joint"], "left_shoulder");
        assert_eq!(capsules[0]["end_joint"], "left_elbow");
        assert_eq!(
            capsules[0]["end_radius_mm"].as_f64().unwrap() as f32,
            elbow.radius_mm
        );
        assert!(capsules[2]["start_mm"].is_null() && capsules[2]["end_radius_mm"].is_null());
        assert_eq!(capsules[9]["bone"], "neck");
    }

    #[test]
    fn json_without_capsules_from_an_older_writer_still_reads() {
        let mut v: serde_json::Value = serde_json::to_value(sample().to_json()).unwrap();
        v.as_object_mut().unwrap().remove("capsules");
        let back: SimulationParametersJson = serde_json::from_value(v).unwrap();
        assert!(back.capsules.is_empty());
    }

    #[test]
    fn json_follows_contract_3() {
        let line = sample().to_json_line();
        let v: serde_json::Value = serde_json::from_str(&line).unwrap();
        assert_eq!(v["format"], "fitroom-simulation-parameters");
        assert_eq!(v["version"], 1);
        assert_eq!(v["session"], 7);
        assert_eq!(v["window"]["frames_used"], 30);
        assert_eq!(v["window"]["index"], 2);
        assert_eq!(v["body"]["height_mm"].as_f64().unwrap() as f32, 1756.2);
        assert!(v["body"]["wrist_fingertip_mm"].is_null());
        assert_eq!(v["spheres"].as_array().unwrap().len(), 15);
        assert_eq!(v["spheres"][0]["joint"], "head");
        assert!(v["spheres"][6]["radius_mm"].is_null());
        assert!(v["spheres"][7]["center_mm"].is_null());
        assert_eq!(v["scale"]["garment_id"], "tshirt");
        assert_eq!(v["scale"]["size"]["size"], "M");
        assert_eq!(v["scale"]["size"]["cut"], "women");
        assert_eq!(v["scale"]["size"]["margin"].as_f64().unwrap() as f32, 0.025);
        assert_eq!(v["stddev"]["height_mm"].as_f64().unwrap() as f32, 3.5);
        // The body object lists height first, as the contract shows it.
        assert!(line.find("\"height_mm\"").unwrap() < line.find("\"shoulder_width_mm\"").unwrap());
    }

    #[test]
    fn json_reads_back_and_ignores_unknown_keys() {
        let p = sample();
        let mut v: serde_json::Value = serde_json::to_value(p.to_json()).unwrap();
        v["future_key"] = serde_json::json!(1);
        v["body"]["chest_mm"] = serde_json::json!(900.0);
        let back: SimulationParametersJson = serde_json::from_value(v).unwrap();
        assert_eq!(back, p.to_json());
        assert_eq!(back.body.get(Measure::Height), Some(1756.2));
    }

    #[test]
    fn json_with_unmeasured_values_reads_back() {
        let mut p = sample();
        p.garment_scale = [f32::NAN, 1.0, f32::NAN];
        let line = p.to_json_line();
        let back: SimulationParametersJson = serde_json::from_str(&line).unwrap();
        assert_eq!(back.scale.garment, [None, Some(1.0), None]);
        assert_eq!(back.spheres[7].center_mm, None);
        assert_eq!(back, p.to_json());
    }

    #[test]
    fn no_size_means_no_size_key_and_a_reader_of_version_1_lines_still_reads() {
        let mut p = sample();
        p.garment_cut = GARMENT_CUT_NONE;
        p.garment_size = [0; GARMENT_SIZE_LEN];
        p.garment_size_margin = f32::NAN;
        let line = p.to_json_line();
        assert!(!line.contains("\"size\""), "{line}");
        // A line from before sizes existed (no `scale.size`) reads as no size.
        let back: SimulationParametersJson = serde_json::from_str(&line).unwrap();
        assert_eq!(back.scale.size, None);
        let mut p = sample();
        p.set_garment_size("XXXXXXXXL-extra");
        assert_eq!(p.garment_size(), "XXXXXXXX");
    }

    #[test]
    fn garment_id_is_truncated_at_a_char_boundary() {
        let mut p = SimulationParameters::zeroed();
        p.set_garment_id(&"é".repeat(20));
        assert_eq!(p.garment_id(), "é".repeat(16));
        p.set_garment_id("x");
        assert_eq!(p.garment_id(), "x");
    }

    #[test]
    fn layout_2_carries_the_girths_and_layout_1_is_its_prefix() {
        let mut p = SimulationParametersV2::from_layout1(sample());
        p.set_body(Measure::ChestGirth, 1012.5, 6.0);
        p.set_body(Measure::ChestDepth, 251.0, 2.0);
        p.garment_size_margin_mm = 12.5;
        p.garment_size_dimension = Measure::ChestGirth.index() as u32 + 1;
        assert_eq!(p.body(Measure::ChestGirth), Some(1012.5));
        assert_eq!(p.body(Measure::Height), Some(1756.2));
        assert_eq!(p.body2_mm[0], 1012.5);
        assert_eq!(p.size_dimension(), Some(Measure::ChestGirth));
        // Layout 1's bytes are the first 936 of layout 2's.
        assert_eq!(
            &bytemuck::bytes_of(&p)[..std::mem::size_of::<SimulationParameters>()],
            bytemuck::bytes_of(&p.layout1)
        );
        let v: serde_json::Value = serde_json::from_str(&p.to_json_line()).unwrap();
        assert_eq!(v["body"]["chest_girth_mm"].as_f64().unwrap() as f32, 1012.5);
        assert!(v["body"]["waist_girth_mm"].is_null());
        assert_eq!(v["stddev"]["chest_depth_mm"].as_f64().unwrap() as f32, 2.0);
        assert_eq!(v["scale"]["size"]["dimension"], "chest_girth_mm");
        assert_eq!(
            v["scale"]["size"]["margin_mm"].as_f64().unwrap() as f32,
            12.5
        );
        assert_eq!(v["scale"]["z"], "x");
        assert!(
            v.get("from_turn").is_none(),
            "nothing fused from a turn: no key"
        );
        // The chest depth fused from the turn, the chest girth not; the waist, never
        // measured, is not listed even with its bit set.
        p.set_from_turn(Measure::ChestDepth);
        p.set_from_turn(Measure::WaistGirth);
        p.set_from_turn(Measure::Height);
        assert_eq!(p.from_turn, 0b1010);
        assert!(p.is_from_turn(Measure::ChestDepth) && !p.is_from_turn(Measure::ChestGirth));
        let v: serde_json::Value = serde_json::from_str(&p.to_json_line()).unwrap();
        assert_eq!(v["from_turn"], serde_json::json!(["chest_depth_mm"]));
        let back: SimulationParametersJson = serde_json::from_str(&p.to_json_line()).unwrap();
        assert_eq!(back.from_turn, vec!["chest_depth_mm".to_owned()]);
        // What a layout-1 reader makes of the same window is the line less layout 2's.
        assert_eq!(p.to_json().as_layout1(), p.layout1.to_json());
        assert_eq!(p.layout1.body(Measure::ChestGirth), None);
    }

    #[test]
    fn layout_has_a_stable_size() {
        assert_eq!(std::mem::size_of::<SimulationParameters>() % 8, 0);
        assert_eq!(std::mem::size_of::<SphereParameters>(), 24);
        assert_eq!(std::mem::size_of::<CapsuleParameters>(), 32);
    }
}
