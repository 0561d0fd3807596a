//! Chest, waist and hip girths and chest depth from the depth surface, as a tape measures
//! them (ISO 8559-1): the perimeter of the convex hull of the torso's horizontal
//! cross-section at the chest, the natural waist and the hips.
//!
//! A single camera sees the front of each cross-section. Every subject pixel whose point
//! lies in one of the three levels' bands is placed in the room (height above the floor
//! along its normal, across the body, toward the camera: [`crate::shoulders`]' body
//! frame) and binned into horizontal slices of [`SLICE_MM`] and lateral bins of
//! [`BIN_MM`]. Per slice:
//!
//! - the torso is the run of bins around the body's midline with gaps of at most
//!   [`MAX_GAP_MM`] (an arm beside it, separated by air, is left out; an arm that touches
//!   it, or a body that continues past ±[`HALF_SPAN_MM`], makes the slice unmeasurable:
//!   [`NotMeasuredReason::LimbOverBody`]);
//! - its front profile is the bins' mean depth, smoothed over three bins, and the front
//!   arc is the length of that profile's convex chain toward the camera (a tape bridges
//!   the hollow between the breasts), from the left silhouette edge to the right one
//!   (each edge half a pixel's footprint beyond its outermost pixel centre);
//! - the back, which the camera does not see, is modelled from the front: its arc is the
//!   front arc times `girth-back-per-front` of the level, and the section's depth the
//!   front depth (the edges' chord to the front-most point) times
//!   `1 + chest-depth-back-per-front`. Both ratios are fitted on the fitting half of
//!   ANSUR II (both body families) and are 1 for a section symmetric front to back.
//!
//! The levels are found on the estimated girths, never on the joints: within each band
//! (fractions of the measured stature, from ANSUR II's landmark heights: [`BANDS`]) the
//! chest and hips at the greatest girth, the waist at the smallest, each after a
//! three-slice moving mean. The joints only say where the midline is and whether an arm
//! lies against the torso at a level.

use fitroom_shared_types::{CameraIntrinsics, FloorPlane, Joint, NotMeasuredReason};

use crate::body_dimensions::BodyInput;
use crate::floor::dot;
use crate::shoulders::BodyFrame;

/// Thickness of one horizontal slice, mm.
pub const SLICE_MM: f32 = 10.0;
/// Width of one lateral bin, mm.
pub const BIN_MM: f32 = 5.0;
/// How far from the midline the torso may reach on either side, mm.
pub const HALF_SPAN_MM: f32 = 320.0;
/// The widest gap inside the torso's run of bins (a missing column or two), mm.
pub const MAX_GAP_MM: f32 = 15.0;
/// An arm whose surface comes within this of the torso's edge at a level (by its joints:
/// the shoulder–elbow–hand polyline, [`ARM_RADIUS_MM`] thick) lies against the torso.
pub const ARM_CLEARANCE_MM: f32 = 20.0;
/// How far the fingertips reach past the hand joint (the palm's centre), for the turn's
/// test of an arm across an edge: half ANSUR II's largest hand length (`handlength`, 99th
/// percentile of men ≈ 215 mm), the joint lying about mid-hand.
pub const HAND_PAST_JOINT_MM: f32 = 108.0;
/// The upper arm's and forearm's radius for that test: ANSUR II's largest relaxed upper
/// arm (biceps circumference flexed × 0.9 / 2π at the 99th percentile ≈ 60 mm).
pub const ARM_RADIUS_MM: f32 = 60.0;

const HALF_BINS: usize = (HALF_SPAN_MM / BIN_MM) as usize;
const BINS: usize = 2 * HALF_BINS;
/// Slices across the three bands: 0.213 of a 2.4 m stature at [`SLICE_MM`] fits, taller
/// bodies get thicker slices.
pub const MAX_SLICES: usize = 52;

/// A band of heights, as fractions of stature.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Band {
    pub lo: f32,
    pub hi: f32,
}

/// Where the chest, the natural waist and the hips are looked for, as fractions of the
/// measured stature: ANSUR II's landmark heights over stature (mean ± 2 SD, the union of
/// the two sexes, since the processor does not know the shopper's sex). Per sex, male /
/// female mean (SD) of the ratio over the tables `data/anthropometry/ansur2-*.csv`:
/// `chestheight` 0.7351 (0.0105) / 0.7194 (0.0140), `axillaheight` 0.7567 (0.0090) /
/// 0.7607 (0.0092), `tenthribheight` 0.6380 (0.0120) / 0.6485 (0.0111),
/// `iliocristaleheight` 0.6044 (0.0128) / 0.6113 (0.0129), `buttockheight` 0.5054
/// (0.0164) / 0.5118 (0.0156).
///
/// - chest: from the nipples' mean − 2 SD to the armpits' mean − 2 SD ("under the
///   armpits");
/// - waist: from the iliac crest's mean − 2 SD to the tenth rib's mean + 2 SD (between
///   the lower ribs and the hip bone);
/// - hips: the buttocks' mean ± 2 SD.
///
/// The synthetic world's truth ([`fitroom_world::girths`] in the test crates) searches
/// per sex within the same ANSUR ratios: the one assumption the estimator and the truth
/// share.
pub const BANDS: [Band; 3] = [
    Band {
        lo: 0.6914,
        hi: 0.7423,
    },
    Band {
        lo: 0.5788,
        hi: 0.6707,
    },
    Band {
        lo: 0.4726,
        hi: 0.5430,
    },
];

/// Which level a band's girth is taken at.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Extremum {
    Greatest,
    Smallest,
}

/// Chest, waist, hips.
pub(crate) const LEVELS: [Extremum; 3] =
    [Extremum::Greatest, Extremum::Smallest, Extremum::Greatest];

/// The model of the unseen back: each girth, and the chest depth, as a linear function
/// of what the front shows (`[processor.body]`'s `chest-girth-fit`, `waist-girth-fit`,
/// `hip-girth-fit`, `chest-depth-fit`): `[per_arc, per_width, offset_mm]` gives
/// `per_arc × arc + per_width × width + offset`, and the depth
/// `per_depth × depth + per_width × width + offset`,
/// fitted by least squares on the fitting half of ANSUR II
/// (`cargo run --release -p fitroom-processor --example fit_girths`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GirthModel {
    /// Chest, waist, hips.
    pub girth: [[f32; 3]; 3],
    pub chest_depth: [f32; 3],
}

impl GirthModel {
    fn girth_mm(&self, level: usize, f: &LevelFeatures) -> f32 {
        let [a, w, c] = self.girth[level];
        a * f.arc_mm + w * f.width_mm + c
    }

    fn chest_depth_mm(&self, f: &LevelFeatures) -> f32 {
        let [d, w, c] = self.chest_depth;
        d * f.depth_mm + w * f.width_mm + c
    }
}

/// What the front of one level's cross-section shows (the mean over the three slices
/// around the level).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LevelFeatures {
    /// The level's height above the floor, mm.
    pub height_mm: f32,
    /// Silhouette edge to edge, across the body, mm.
    pub width_mm: f32,
    /// The front's arc from edge to edge: the profile's convex chain over the central
    /// [`INNER`] of the width, the fitted half-ellipse's arc beyond, mm.
    pub arc_mm: f32,
    /// The front's depth behind its silhouette edges: the half-ellipse through the edges
    /// fitted to the central profile, mm.
    pub depth_mm: f32,
    /// The back a mirror image of that half-ellipse would have: its half perimeter, mm.
    pub mirror_mm: f32,
}

/// Sums of features, for the levels' moving mean.
impl std::ops::Add for LevelFeatures {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self {
            height_mm: self.height_mm + o.height_mm,
            width_mm: self.width_mm + o.width_mm,
            arc_mm: self.arc_mm + o.arc_mm,
            depth_mm: self.depth_mm + o.depth_mm,
            mirror_mm: self.mirror_mm + o.mirror_mm,
        }
    }
}

impl std::ops::Mul<f32> for LevelFeatures {
    type Output = Self;
    fn mul(self, k: f32) -> Self {
        Self {
            height_mm: self.height_mm * k,
            width_mm: self.width_mm * k,
            arc_mm: self.arc_mm * k,
            depth_mm: self.depth_mm * k,
            mirror_mm: self.mirror_mm * k,
        }
    }
}

/// One frame's girths and chest depth, mm, each or why it was not measured, and the
/// front's features at the three levels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Girths {
    pub chest_mm: Result<f32, NotMeasuredReason>,
    pub waist_mm: Result<f32, NotMeasuredReason>,
    pub hip_mm: Result<f32, NotMeasuredReason>,
    pub chest_depth_mm: Result<f32, NotMeasuredReason>,
    /// Chest, waist, hips.
    pub features: [Result<LevelFeatures, NotMeasuredReason>; 3],
    /// Every slice's silhouette width, whatever way the shopper faces: what a turn
    /// fuses ([`crate::turn`]).
    pub sections: Sections,
}

impl Girths {
    const fn all(reason: NotMeasuredReason) -> Self {
        Self {
            chest_mm: Err(reason),
            waist_mm: Err(reason),
            hip_mm: Err(reason),
            chest_depth_mm: Err(reason),
            features: [Err(reason); 3],
            sections: Sections::EMPTY,
        }
    }
}

/// The torso's silhouette width across the camera at each slice of one frame: the
/// caliper width of the cross-section in the direction the camera sees it across.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sections {
    /// The slices' heights above the floor, mm.
    pub heights_mm: [f32; MAX_SLICES],
    /// Their widths, mm; NaN where the torso's edges were not seen (an arm across an
    /// edge, no silhouette, the torso's run reaching past the span).
    pub widths_mm: [f32; MAX_SLICES],
    /// Slices in use.
    pub count: usize,
}

impl Sections {
    pub const EMPTY: Sections = Sections {
        heights_mm: [f32::NAN; MAX_SLICES],
        widths_mm: [f32::NAN; MAX_SLICES],
        count: 0,
    };

    /// The slices' heights and widths, measured ones only.
    pub fn measured(&self) -> impl Iterator<Item = (f32, f32)> + '_ {
        self.heights_mm[..self.count]
            .iter()
            .zip(&self.widths_mm[..self.count])
            .filter(|(_, w)| w.is_finite())
            .map(|(&h, &w)| (h, w))
    }
}

/// The share of the width, around its middle, whose front profile is measured: the
/// outermost tenth on each side is seen at a grazing angle (readings mixed with the
/// background, the sensor's noise amplified), and the model's width term stands in for it.
pub const INNER: f32 = 0.8;

/// One lateral bin of a slice: its points' count and sums of lateral position and depth.
#[derive(Clone, Copy, Debug, Default)]
struct Bin {
    sum_x: f32,
    sum_z: f32,
    n: u32,
    /// Readings in front of the body's depth range (left out of the sums).
    occluded: u32,
}

/// The room's axes in camera coordinates.
#[derive(Clone, Copy, Debug)]
struct Room {
    up: [f32; 3],
    forward: [f32; 3],
    lateral: [f32; 3],
    floor_height: f32,
}

impl Room {
    /// The room of `floor` ([`BodyFrame::of_floor`], the shoulders' frame), with the
    /// floor's height along `up`.
    fn of(floor: &FloorPlane) -> Option<Room> {
        let frame = BodyFrame::of_floor(floor)?;
        Some(Room {
            up: frame.up,
            forward: frame.forward,
            lateral: frame.lateral(),
            floor_height: dot(frame.up, floor.point_mm),
        })
    }

    fn height(&self, p: [f32; 3]) -> f32 {
        dot(self.up, p) - self.floor_height
    }
}

/// The girths of one optimised frame whose stature was measured as `stature_mm`, the
/// back modelled by `model`. Needs the floor plane (heights); allocation-free.
pub fn measure_girths(
    input: &BodyInput<'_>,
    stature_mm: Result<f32, NotMeasuredReason>,
    model: &GirthModel,
) -> Girths {
    let Ok(stature_mm) = stature_mm else {
        return Girths::all(NotMeasuredReason::NoEstimate);
    };
    let Some(room) = input.floor.as_ref().and_then(Room::of) else {
        return Girths::all(NotMeasuredReason::NoEstimate);
    };
    let Ok(anchor) = anchor(input, &room) else {
        return Girths::all(NotMeasuredReason::JointLost);
    };
    let midline = anchor.lateral_mm;
    let layout = SliceLayout::new(stature_mm);
    let mut bins = [[Bin::default(); BINS]; MAX_SLICES];
    accumulate(input, &room, anchor, &layout, &mut bins);

    let mut slices = [Err(NotMeasuredReason::NoSilhouette); MAX_SLICES];
    let mut sections = Sections::EMPTY;
    sections.count = layout.count;
    for (s, slice) in slices.iter_mut().enumerate().take(layout.count) {
        let height_mm = layout.height_of(s);
        sections.heights_mm[s] = height_mm;
        if let Some(edges) = section_edges(&bins[s], input.intrinsics)
            && arm_near_edge(
                input,
                &room,
                midline,
                height_mm,
                edges,
                ArmTest::AcrossAnEdge,
            )
            .is_none()
        {
            sections.widths_mm[s] = edges.1 - edges.0;
        }
        *slice = front_of(&bins[s], input.intrinsics, height_mm).and_then(|f| {
            arm_near_edge(
                input,
                &room,
                midline,
                height_mm,
                (f.left_mm, f.right_mm),
                ArmTest::NearAnEdge,
            )
            .map_or(Ok(f), |()| Err(NotMeasuredReason::LimbOverBody))
        });
        if let Err(NotMeasuredReason::NoSilhouette) = slice
            && off_image(input, &room, midline, height_mm)
        {
            *slice = Err(NotMeasuredReason::TorsoCutOff);
        }
    }

    let mut out = Girths::all(NotMeasuredReason::NoSilhouette);
    out.sections = sections;
    for (level, (features, extremum)) in out.features.iter_mut().zip(LEVELS).enumerate() {
        *features = pick_level(layout.band_slices(level), extremum, |s| {
            slices[s].map(|f| (model.girth_mm(level, &f.features), f.features))
        })
        .map(|(_, _, mean)| mean);
    }
    let value = |level: usize| out.features[level].map(|f| model.girth_mm(level, &f));
    out.chest_mm = value(0);
    out.waist_mm = value(1);
    out.hip_mm = value(2);
    out.chest_depth_mm = out.features[0].map(|f| model.chest_depth_mm(&f));
    out
}

/// Where the slices lie: the three bands one after the other, each cut into slices of
/// [`SLICE_MM`] (thicker for a body too tall for [`MAX_SLICES`]).
#[derive(Clone, Copy, Debug)]
struct SliceLayout {
    /// First slice of each band, and one past the last band's.
    first: [usize; 4],
    lo_mm: [f32; 3],
    thickness_mm: f32,
    count: usize,
}

impl SliceLayout {
    fn new(stature_mm: f32) -> Self {
        let total: f32 = BANDS.iter().map(|b| (b.hi - b.lo) * stature_mm).sum();
        let thickness_mm = SLICE_MM.max(total / (MAX_SLICES - 3) as f32);
        let mut first = [0usize; 4];
        let mut lo_mm = [0.0f32; 3];
        for (i, band) in BANDS.iter().enumerate() {
            lo_mm[i] = band.lo * stature_mm;
            let n = (((band.hi - band.lo) * stature_mm) / thickness_mm).ceil() as usize;
            first[i + 1] = (first[i] + n.max(1)).min(MAX_SLICES);
        }
        Self {
            first,
            lo_mm,
            thickness_mm,
            count: first[3],
        }
    }

    /// The slice a point `height_mm` above the floor falls in, if any.
    fn slice_of(&self, height_mm: f32) -> Option<usize> {
        (0..3).find_map(|b| {
            let i = (height_mm - self.lo_mm[b]) / self.thickness_mm;
            if i < 0.0 {
                return None;
            }
            let s = self.first[b] + i as usize;
            (s < self.first[b + 1]).then_some(s)
        })
    }

    /// The lowest and highest height any slice covers, mm.
    fn span_mm(&self) -> (f32, f32) {
        let top = (0..3)
            .map(|b| self.lo_mm[b] + (self.first[b + 1] - self.first[b]) as f32 * self.thickness_mm)
            .fold(f32::MIN, f32::max);
        let bottom = self.lo_mm.iter().copied().fold(f32::MAX, f32::min);
        (bottom, top)
    }

    fn band_slices(&self, band: usize) -> std::ops::Range<usize> {
        self.first[band]..self.first[band + 1]
    }

    fn height_of(&self, slice: usize) -> f32 {
        let b = (0..3).find(|&b| slice < self.first[b + 1]).unwrap_or(2);
        self.lo_mm[b] + (slice - self.first[b]) as f32 * self.thickness_mm + 0.5 * self.thickness_mm
    }
}

/// Where the torso is: the mean lateral position and depth of the tracked torso joints
/// (neck, torso, hips). It only anchors the search for the torso's run of bins and keeps
/// out readings far from the body ([`BODY_DEPTH_RANGE_MM`]); it is no term of a girth.
#[derive(Clone, Copy, Debug)]
struct Anchor {
    lateral_mm: f32,
    forward_mm: f32,
}

/// A reading belongs to the torso only between this far in front of the torso joints'
/// depth and this far behind it: the label's bleed onto the room behind the shopper
/// (the wall, 1 m or more behind) and stray readings in front are left out. The joints
/// lie inside the body, 60–160 mm behind its front.
pub const BODY_DEPTH_RANGE_MM: (f32, f32) = (-350.0, 250.0);

fn anchor(input: &BodyInput<'_>, room: &Room) -> Result<Anchor, NotMeasuredReason> {
    let (mut lateral, mut forward, mut n) = (0.0f32, 0.0f32, 0u32);
    for joint in [Joint::Neck, Joint::Torso, Joint::LeftHip, Joint::RightHip] {
        if let Ok(p) = input.joint(joint) {
            lateral += dot(room.lateral, p);
            forward += dot(room.forward, p);
            n += 1;
        }
    }
    if n == 0 {
        return Err(NotMeasuredReason::JointLost);
    }
    Ok(Anchor {
        lateral_mm: lateral / n as f32,
        forward_mm: forward / n as f32,
    })
}

/// Bins every subject pixel whose point lies in a slice.
fn accumulate(
    input: &BodyInput<'_>,
    room: &Room,
    anchor: Anchor,
    layout: &SliceLayout,
    bins: &mut [[Bin; BINS]; MAX_SLICES],
) {
    let roi = input.depth.roi();
    let k = input.intrinsics;
    let width = k.width as usize;
    // A pixel's point is `z · ((u − cx)/fx, (cy − v)/fy, 1)`: along any room axis `a` its
    // coordinate is `z · (a_u · u + a_v(v))`, linear in `u` along a row.
    let along = |axis: [f32; 3], v: f32| {
        (
            axis[0] / k.fx,
            -axis[0] * k.cx / k.fx + axis[1] * (k.cy - v) / k.fy + axis[2],
        )
    };
    let (lo_mm, hi_mm) = layout.span_mm();
    // The depths the gate lets through, generously (a point's depth is its forward
    // coordinate over a direction cosine of at least 0.8 within any sensor's field).
    let z_lo = (anchor.forward_mm + BODY_DEPTH_RANGE_MM.0).max(0.0);
    let z_hi = (anchor.forward_mm + BODY_DEPTH_RANGE_MM.1) * 1.25;
    for v in roi.v0..roi.v0 + roi.height {
        let (hu, hv) = along(room.up, v as f32);
        // Skip a row none of whose gated points can reach a band.
        let ends = [roi.u0 as f32, (roi.u0 + roi.width) as f32].map(|u| hu * u + hv);
        let (dmin, dmax) = (ends[0].min(ends[1]), ends[0].max(ends[1]));
        let heights =
            [z_lo * dmin, z_lo * dmax, z_hi * dmin, z_hi * dmax].map(|h| h - room.floor_height);
        if heights.iter().all(|&h| h < lo_mm) || heights.iter().all(|&h| h >= hi_mm) {
            continue;
        }
        let (fu, fv) = along(room.forward, v as f32);
        let (lu, lv) = along(room.lateral, v as f32);
        let mut add = |u: usize, z: f32| {
            let uf = u as f32;
            let Some(s) = layout.slice_of(z * (hu * uf + hv) - room.floor_height) else {
                return;
            };
            let forward = z * (fu * uf + fv);
            let behind = forward - anchor.forward_mm;
            let x = z * (lu * uf + lv) - anchor.lateral_mm;
            // Beyond the span: the outermost bin, so that the torso's run reaches it.
            let b = (x / BIN_MM + HALF_BINS as f32)
                .floor()
                .clamp(0.0, (BINS - 1) as f32) as usize;
            let bin = &mut bins[s][b];
            if behind < BODY_DEPTH_RANGE_MM.0 {
                bin.occluded += 1;
                return;
            }
            if behind > BODY_DEPTH_RANGE_MM.1 {
                return;
            }
            bin.sum_x += x.clamp(-HALF_SPAN_MM, HALF_SPAN_MM);
            bin.sum_z += forward;
            bin.n += 1;
        };
        match input.raw {
            // The sensor's own readings of the subject's pixels: a pixel the middleware
            // labels the subject's but that has no reading (its label bled past the
            // body's edge) is left out, not filled in from its neighbours.
            Some(raw) => {
                let row = v * width;
                let (Some(depth), Some(labels)) = (
                    raw.depth.get(row + roi.u0..row + roi.u0 + roi.width),
                    raw.labels.get(row + roi.u0..row + roi.u0 + roi.width),
                ) else {
                    continue;
                };
                for (i, (&d, &label)) in depth.iter().zip(labels).enumerate() {
                    if d != 0 && label == raw.subject {
                        add(roi.u0 + i, f32::from(d) * raw.depth_unit_mm);
                    }
                }
            }
            None => {
                for (i, &z) in input.depth.roi_row_mm(v).iter().enumerate() {
                    if z > 0.0 {
                        add(roi.u0 + i, z);
                    }
                }
            }
        }
    }
}

/// One slice's torso front, and its run's lateral extent (from the midline).
#[derive(Clone, Copy, Debug)]
struct SliceFront {
    features: LevelFeatures,
    left_mm: f32,
    right_mm: f32,
}

/// The torso's run of bins around the midline: bins with readings, gaps of at most
/// [`MAX_GAP_MM`]. With `bridge_occluded`, a bin whose only readings lie in front of the
/// body (a hand or forearm between the camera and the torso, when the shopper has
/// turned) is no gap either. The run's ends are its outermost bins with readings.
fn torso_run(
    bins: &[Bin; BINS],
    bridge_occluded: bool,
) -> Result<(usize, usize), NotMeasuredReason> {
    let gap = (MAX_GAP_MM / BIN_MM) as usize;
    let filled = |b: usize| bins[b].n > 0 || (bridge_occluded && bins[b].occluded > 0);
    let start = (0..=8)
        .flat_map(|d| [HALF_BINS.checked_sub(d), Some(HALF_BINS + d)])
        .flatten()
        .find(|&b| b < BINS && filled(b))
        .ok_or(NotMeasuredReason::NoSilhouette)?;
    let step = |from: usize, down: bool| {
        (1..=gap + 1)
            .filter_map(|d| {
                if down {
                    from.checked_sub(d)
                } else {
                    Some(from + d)
                }
            })
            .find(|&c| c < BINS && filled(c))
    };
    let (mut left, mut right) = (start, start);
    while let Some(c) = step(left, true) {
        left = c;
    }
    while let Some(c) = step(right, false) {
        right = c;
    }
    if left == 0 || right == BINS - 1 {
        return Err(NotMeasuredReason::LimbOverBody);
    }
    // An occluder at an end hides where the torso's edge is.
    if bins[left].n == 0 || bins[right].n == 0 {
        return Err(NotMeasuredReason::LimbOverBody);
    }
    Ok((left, right))
}

/// The silhouette's edges of the run `left..=right`, mm from the midline: each half a
/// pixel's footprint beyond its outermost pixel centre.
fn run_edges(
    bins: &[Bin; BINS],
    (left, right): (usize, usize),
    k: &CameraIntrinsics,
) -> (f32, f32) {
    let mean_x = |b: &Bin| b.sum_x / b.n as f32;
    let mean_z = |b: &Bin| b.sum_z / b.n as f32;
    let half_left = 0.5 * mean_z(&bins[left]) / k.fx;
    let half_right = 0.5 * mean_z(&bins[right]) / k.fx;
    (
        mean_x(&bins[left]) - half_left,
        mean_x(&bins[right]) + half_right,
    )
}

/// The outermost bins of a run, seen at a grazing angle, whose profile is steep whatever
/// surface makes the edge: the edge test below starts inside them, mm.
pub const GRAZING_MM: f32 = 20.0;
/// A step in the profile between neighbouring bins deeper than this is no surface's slope
/// inside the grazing zone but one surface in front of another, mm (the sensor's noise on
/// a bin's mean is a few mm; a torso's slope 20 mm inside its edge about 8 mm per bin).
pub const STEP_MM: f32 = 30.0;

/// Whether the run's end at `end` (walking inward by `inward` = ±1) is the torso's own
/// edge, judged on the silhouette alone: walking inward from inside the grazing zone, the
/// first step in the profile must not be one to a deeper surface. Such a step means the
/// outer part is something in front of the torso (an arm across its edge); a first step
/// to a nearer surface is something in front of the torso's inside (an arm over its
/// side when the shopper has turned), which leaves the edge alone.
fn edge_is_torsos(bins: &[Bin; BINS], (left, right): (usize, usize), from_left: bool) -> bool {
    let skip = (GRAZING_MM / BIN_MM) as usize;
    let half = (right - left) / 2;
    // The profile inward from inside the grazing zone to the run's middle, each bin's mean
    // depth; its running median of three keeps a flying pixel's bin from making a step.
    let mut profile = [0.0f32; BINS];
    let mut n = 0usize;
    for i in skip..=half {
        let b = if from_left {
            &bins[left + i]
        } else {
            &bins[right - i]
        };
        if b.n == 0 {
            if b.occluded > 0 {
                // Something in front, inside the edge: the edge is the torso's.
                break;
            }
            continue;
        }
        profile[n] = b.sum_z / b.n as f32;
        n += 1;
    }
    let median = |i: usize| {
        let (a, b, c) = (profile[i - 1], profile[i], profile[i + 1]);
        a.max(b).min(a.min(b).max(c))
    };
    let mut last: Option<f32> = None;
    for i in 1..n.saturating_sub(1) {
        let z = median(i);
        if let Some(previous) = last {
            if z - previous > STEP_MM {
                return false;
            }
            if previous - z > STEP_MM {
                return true;
            }
        }
        last = Some(z);
    }
    true
}

/// The slice's silhouette edges whichever way the shopper faces (for a turn): the
/// torso's run with occluders in front bridged, when both its ends are the torso's own
/// ([`edge_is_torsos`]).
fn section_edges(bins: &[Bin; BINS], k: &CameraIntrinsics) -> Option<(f32, f32)> {
    let run = torso_run(bins, true).ok()?;
    (edge_is_torsos(bins, run, true) && edge_is_torsos(bins, run, false))
        .then(|| run_edges(bins, run, k))
}

fn front_of(
    bins: &[Bin; BINS],
    k: &CameraIntrinsics,
    height_mm: f32,
) -> Result<SliceFront, NotMeasuredReason> {
    let (left, right) = torso_run(bins, false)?;
    let mean_x = |b: &Bin| b.sum_x / b.n as f32;
    let mean_z = |b: &Bin| b.sum_z / b.n as f32;
    let (left_mm, right_mm) = run_edges(bins, (left, right), k);
    let width_mm = right_mm - left_mm;
    let centre = 0.5 * (left_mm + right_mm);
    let a = 0.5 * width_mm;
    let reach = INNER * a;
    // The central profile: the bins' mean points (|x| ≤ INNER of the half-width).
    let mut xs = [0.0f32; BINS];
    let mut zs = [0.0f32; BINS];
    let mut ns = [0.0f32; BINS];
    let mut n = 0usize;
    for bin in &bins[left..=right] {
        if bin.n == 0 || (mean_x(bin) - centre).abs() > reach {
            continue;
        }
        xs[n] = mean_x(bin) - centre;
        zs[n] = mean_z(bin);
        ns[n] = bin.n as f32;
        n += 1;
    }
    if n < 8 {
        return Err(NotMeasuredReason::NoSilhouette);
    }
    // Its front depth: the half-ellipse through the silhouette's edges
    // z = z0 + b (1 − √(1 − (x/a)²)) fitted by least squares (weighted by the readings),
    // which averages the sensor's noise and depth quantisation over the whole slice.
    let (mut s11, mut s1e, mut see, mut s1z, mut sez, mut sw) = (0.0f64, 0.0, 0.0, 0.0, 0.0, 0.0);
    for i in 0..n {
        let t = f64::from(xs[i] / a);
        let e = 1.0 - (1.0 - t * t).max(0.0).sqrt();
        let (w, z) = (f64::from(ns[i]), f64::from(zs[i]));
        sw += w;
        s11 += w;
        s1e += w * e;
        see += w * e * e;
        s1z += w * z;
        sez += w * e * z;
    }
    let det = s11 * see - s1e * s1e;
    if det.is_nan() || det.abs() <= 1e-9 * sw * sw {
        return Err(NotMeasuredReason::NoSilhouette);
    }
    let depth_mm = (((s11 * sez - s1e * s1z) / det) as f32).max(0.0);
    // Its arc: the convex chain toward the camera through the smoothed profile (a tape
    // bridges the hollow between the breasts), and beyond it, to each edge, the fitted
    // ellipse's arc.
    let mut smooth = [0.0f32; BINS];
    for i in 0..n {
        let lo = i.saturating_sub(1);
        let hi = (i + 1).min(n - 1);
        smooth[i] = (zs[lo] + 2.0 * zs[i] + zs[hi]) / 4.0;
    }
    let central = front_chain(&xs[..n], &smooth[..n]);
    let outer = |x_from: f32| ellipse_arc(a, depth_mm, (x_from.abs() / a).min(1.0));
    let arc_mm = central + outer(xs[0]) + outer(xs[n - 1]);
    Ok(SliceFront {
        features: LevelFeatures {
            height_mm,
            width_mm,
            arc_mm,
            depth_mm,
            mirror_mm: half_ellipse_perimeter(a, depth_mm),
        },
        left_mm,
        right_mm,
    })
}

/// The arc of the quarter ellipse `x = a sin θ, z = b (1 − cos θ)` from `x = t·a` to the
/// edge `x = a`.
fn ellipse_arc(a: f32, b: f32, t: f32) -> f32 {
    const STEPS: usize = 16;
    let from = t.clamp(0.0, 1.0).asin();
    let to = std::f32::consts::FRAC_PI_2;
    let h = (to - from) / STEPS as f32;
    (0..STEPS)
        .map(|i| {
            let th = from + (i as f32 + 0.5) * h;
            (a * a * th.cos().powi(2) + b * b * th.sin().powi(2)).sqrt() * h
        })
        .sum()
}

/// Half the perimeter of the ellipse with semi-axes `a`, `b` (Ramanujan's first
/// approximation, within 0.1 % for human cross-sections).
#[must_use]
pub fn half_ellipse_perimeter(a: f32, b: f32) -> f32 {
    0.5 * std::f32::consts::PI * (3.0 * (a + b) - ((3.0 * a + b) * (a + 3.0 * b)).sqrt())
}

/// The length of the convex chain toward the camera (smallest `z`) through the points
/// (sorted by `x`).
fn front_chain(xs: &[f32], zs: &[f32]) -> f32 {
    let mut hull = [0usize; BINS];
    let mut h = 0usize;
    for i in 0..xs.len() {
        while h >= 2 {
            let (o, a) = (hull[h - 2], hull[h - 1]);
            let turn = (xs[a] - xs[o]) * (zs[i] - zs[o]) - (zs[a] - zs[o]) * (xs[i] - xs[o]);
            // Keep only left turns in (x, z): the chain bulging toward −z.
            if turn <= 0.0 {
                h -= 1;
            } else {
                break;
            }
        }
        hull[h] = i;
        h += 1;
    }
    hull[..h]
        .windows(2)
        .map(|w| ((xs[w[1]] - xs[w[0]]).powi(2) + (zs[w[1]] - zs[w[0]]).powi(2)).sqrt())
        .sum()
}

/// What an arm must not do at a slice for the slice to count.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum ArmTest {
    /// Come within [`ARM_CLEARANCE_MM`] of the torso's edge from outside, or lie over
    /// the torso: the front's profile and width are then not the torso's alone.
    NearAnEdge,
    /// Reach across the torso's edge (within [`ARM_CLEARANCE_MM`] of it on either side):
    /// only the width is then not the torso's. An arm wholly inside the silhouette (in
    /// front of the torso's side when the shopper has turned) leaves the width alone.
    AcrossAnEdge,
}

/// Whether an arm comes near the torso's edge at `height_mm` as `test` says, by the
/// arm's joints (the shoulder–elbow–hand polyline, [`ARM_RADIUS_MM`] thick, across the
/// camera's view): `Some(())` when it does.
fn arm_near_edge(
    input: &BodyInput<'_>,
    room: &Room,
    midline: f32,
    height_mm: f32,
    (left_mm, right_mm): (f32, f32),
    test: ArmTest,
) -> Option<()> {
    for chain in [
        [Joint::LeftShoulder, Joint::LeftElbow, Joint::LeftHand],
        [Joint::RightShoulder, Joint::RightElbow, Joint::RightHand],
    ] {
        let [shoulder, elbow, hand] = chain.map(|j| input.joint(j).ok());
        // The fingertips, past the hand joint (the palm's centre) along the forearm.
        let fingertips = match (elbow, hand, test) {
            (Some(e), Some(h), ArmTest::AcrossAnEdge) => {
                let d = [h[0] - e[0], h[1] - e[1], h[2] - e[2]];
                let len = dot(d, d).sqrt();
                (len > 1.0).then(|| {
                    let k = HAND_PAST_JOINT_MM / len;
                    [h[0] + k * d[0], h[1] + k * d[1], h[2] + k * d[2]]
                })
            }
            _ => None,
        };
        let points = [shoulder, elbow, hand, fingertips];
        for w in points.windows(2) {
            let (Some(a), Some(b)) = (w[0], w[1]) else {
                continue;
            };
            let (ha, hb) = (room.height(a), room.height(b));
            if height_mm < ha.min(hb) - ARM_RADIUS_MM || height_mm > ha.max(hb) + ARM_RADIUS_MM {
                continue;
            }
            let t = if (hb - ha).abs() > 1e-3 {
                ((height_mm - ha) / (hb - ha)).clamp(0.0, 1.0)
            } else {
                0.5
            };
            let (xa, xb) = (dot(room.lateral, a), dot(room.lateral, b));
            let x = xa + t * (xb - xa) - midline;
            let edge = if x >= 0.0 { right_mm } else { -left_mm };
            let outside = x.abs() - ARM_RADIUS_MM >= edge + ARM_CLEARANCE_MM;
            let inside = x.abs() + ARM_RADIUS_MM <= edge;
            let clear = match test {
                ArmTest::NearAnEdge => outside,
                ArmTest::AcrossAnEdge => outside || inside,
            };
            if !clear {
                return Some(());
            }
        }
    }
    None
}

/// Whether the torso's point at `height_mm` on the midline projects outside the image.
fn off_image(input: &BodyInput<'_>, room: &Room, midline: f32, height_mm: f32) -> bool {
    let Ok(torso) = input.joint(Joint::Torso) else {
        return false;
    };
    let lift = height_mm - room.height(torso);
    let across = midline - dot(room.lateral, torso);
    let p = [0, 1, 2].map(|i| torso[i] + lift * room.up[i] + across * room.lateral[i]);
    match input.intrinsics.pixel_of(p) {
        Some([u, v]) => {
            u < 0.0
                || v < 0.0
                || u >= input.intrinsics.width as f32
                || v >= input.intrinsics.height as f32
        }
        None => true,
    }
}

/// The band's level, the one rule of the front-only estimate and the turn's
/// (`crate::turn`): over the slices of `range` that `slice` measures, each one's girth and
/// data averaged with its measured neighbours in the band (a three-slice moving mean), the
/// slice whose mean girth is the greatest (smallest), with those means. Needs half the
/// band's slices measured; else the most telling reason a slice gave (a limb or a
/// cut-off torso says more than an empty slice).
pub(crate) fn pick_level<T>(
    range: std::ops::Range<usize>,
    extremum: Extremum,
    slice: impl Fn(usize) -> Result<(f32, T), NotMeasuredReason>,
) -> Result<(usize, f32, T), NotMeasuredReason>
where
    T: Copy + Default + std::ops::Add<Output = T> + std::ops::Mul<f32, Output = T>,
{
    let len = range.len();
    let mut measured = 0usize;
    let mut reason = None;
    let mut best: Option<(usize, f32, T)> = None;
    for s in range.clone() {
        if let Err(r) = slice(s) {
            if reason.is_none() || r != NotMeasuredReason::NoSilhouette {
                reason = Some(r);
            }
            continue;
        }
        measured += 1;
        let (mut girth, mut mean, mut n) = (0.0f32, T::default(), 0u32);
        for t in s.saturating_sub(1).max(range.start)..(s + 2).min(range.end) {
            if let Ok((g, f)) = slice(t) {
                girth += g;
                mean = mean + f;
                n += 1;
            }
        }
        let k = 1.0 / n as f32;
        let (girth, mean) = (girth * k, mean * k);
        let better = match (best, extremum) {
            (None, _) => true,
            (Some((_, b, _)), Extremum::Greatest) => girth > b,
            (Some((_, b, _)), Extremum::Smallest) => girth < b,
        };
        if better {
            best = Some((s, girth, mean));
        }
    }
    let fallback = reason.unwrap_or(NotMeasuredReason::NoSilhouette);
    if 2 * measured < len {
        return Err(fallback);
    }
    best.ok_or(fallback)
}
