//! Body dimensions: Table 1, section 3.2.2, the measurement half of Algorithm 3 and
//! equations 6–7 of the paper, in real-world millimetres (never pixels).
//!
//! Direct measures, from the optimised depth map (its per-row silhouette extents and a
//! few short row/line scans) and the joints:
//! - head height (vertex to chin) = 2 × (top of head − head joint), the head joint being
//!   the head's centre; head width = widest silhouette run through the head joint's
//!   column over the upper three quarters of the head;
//! - body height, with a floor plane (the default, `FloorMethod::Plane`): the vertex's
//!   height above the plane along its normal, the vertex found from the crown's tangent
//!   ray and the head's own depth readings (`crate::crown`); hip height = the hip
//!   joints' height above the plane.
//!   Without one: top of head (highest subject pixel's upper edge) to the floor below
//!   the feet or the lowest subject pixel's lower edge, back-projected (a level camera);
//! - elbow–fingertip and wrist–fingertip: the fingertip is the furthest subject pixel
//!   along the forearm (elbow → hand) direction;
//! - shoulder width (biacromial): from the silhouette's upper outline, where the
//!   shoulder's top line turns into the upper arm (`ShoulderWidthMethod::Surface`, the
//!   default, `crate::shoulders`); between the deltoids' centres, circles fitted to the
//!   shoulders' outer contour in the silhouette with the shoulder joints only as seeds,
//!   plus the acromion's 20 mm beyond each (`ShoulderWidthMethod::Contour`,
//!   `crate::shoulder_contour`); or between the shoulder joints, or across the
//!   silhouette at their row;
//!   hip width across the silhouette at the hip joints' row; torso height neck → mid-hip.
//!
//! A measure that cannot be made this frame (joint lost, head or feet cut off by the
//! image border, an arm over the body, an implausible value) carries its
//! [`NotMeasuredReason`] and is kept out of eq. 7's mean instead of poisoning it. The
//! optimised body height and shoulder width are the mean of the direct measure and the
//! proportion-scaled ones (eq. 6–7) that were made.

use fitroom_shared_types::{
    CameraIntrinsics, FloorPlane, JOINT_COUNT, Joint, JointSample, MEASURE_COUNT, Measure,
    NotMeasuredReason,
};

use serde::{Deserialize, Serialize};

use crate::depth_optimization::OptimizedDepth;
use crate::girths::{GirthModel, Girths, measure_girths};
use crate::proportions::ProportionTable;
use crate::shoulder_contour::{contour_width, distance};

// Table 1's settings live here, beside the measurements they select, so that this module
// depends only on the stages below it; `config` composes them into the processor's
// configuration and validates them.

/// Where the direct shoulder width comes from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ShoulderWidthMethod {
    /// The 3-D distance between the two shoulder joints (biacromial-like).
    Joints,
    /// From the body's surface: each acromion where the silhouette's upper outline turns
    /// from the shoulder's top line into the upper arm (the outline point whose outward
    /// normal has turned 30° from up, `crate::shoulders`), the shoulder joints only
    /// saying which side is which and roughly where to look. A frame whose outline has
    /// no such turn near a shoulder (a T-pose's arm continues the shoulder's line) falls
    /// back to `contour`.
    #[default]
    Surface,
    /// From the body: each shoulder's deltoid, a round cap over the glenohumeral joint,
    /// located by a circle fitted to the shoulder's outer contour in the silhouette (its
    /// upper-lateral quarter, above where the arm leaves it), the shoulder joints only
    /// seeding the search; the acromia lie `shoulder-joint-to-acromion-mm` lateral to the
    /// two centres. A frame whose contour gives no credible circle (an arm raised over
    /// the shoulder, a T-pose's arm continuing the contour) falls back to `joints`.
    Contour,
    /// The silhouette's width at the shoulder joints' row, back-projected at their depth
    /// (the deltoids are included: bideltoid-like).
    Silhouette,
}

/// Which depth the silhouette's top and bottom edges are back-projected at.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DirectDepth {
    /// The mean optimised depth of the edge row's subject pixels (the paper's reading:
    /// measure on the depth map). Biased at the top: the top row sees the face in front
    /// of the head's contour.
    Surface,
    /// The depth of the body part's joint: the head's contour lies in its centre plane.
    #[default]
    Joints,
}

/// Where the floor under the subject is.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FloorMethod {
    /// The lowest subject pixel's lower edge (the paper's reading). From a camera above
    /// the feet that edge is the front of the foot, a centimetre or two above the floor.
    LowestPixel,
    /// The floor itself: the back-projected readings of the background pixels just below
    /// the feet; the lowest subject pixel when there are none. Assumes a level camera.
    Background,
    /// The floor as a plane (the source's, or fitted to the background: `floor.rs`),
    /// heights measured along its normal from the top of the head, found on the tangent
    /// ray of the head's contour: a tilted camera and feet out of view both work.
    /// `background` when there is no plane.
    #[default]
    Plane,
}

/// How eq. 7 combines the direct measure with the proportion-scaled ones.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Combine {
    /// The plain mean (eq. 7 as written).
    Mean,
    /// Weighted by inverse variance: each proportion estimate by its table's residual
    /// over ANSUR II (the population's spread), the direct one by its sensor sigma.
    InverseVariance,
    /// Weighted by inverse variance, each term's variance being its whole error (the
    /// population's spread and the sensor's measurement together) as fitted on the
    /// fitting half of ANSUR II with the synthetic sensor (`height-term-sigma-mm`,
    /// `shoulder-term-sigma-mm`). A term whose measurement is poor no longer drags a
    /// good one.
    #[default]
    Fitted,
}

/// `combine = "fitted"`: the RMS error of each height term of eq. 6 — direct, head
/// height, hip height, elbow–fingertip, wrist–fingertip (× their ratios) — against
/// stature on the fitting half (even rows) of ANSUR II, from
/// `fitroom experiment --fitting-half --conditions baseline --no-plots --out DIR` (200
/// people, seed 2026), which writes them to `DIR/combination-fit.toml`.
pub const FITTED_HEIGHT_TERM_SIGMA_MM: [f32; 5] = [3.6, 255.0, 55.0, 332.4, 503.1];
/// `combine = "fitted"`: the same for shoulder width's terms (direct, head width × its
/// ratio).
pub const FITTED_SHOULDER_TERM_SIGMA_MM: [f32; 2] = [7.1, 32.6];

/// When eq. 7 (`combine = "fitted"`) adds a proportion-scaled term to its measure.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TermUse {
    /// In every frame, weighted by its fitted sigma.
    Combine,
    /// Only in a frame whose direct measure was not made: where the term's error depends
    /// on who is measured (head width × one ratio is +36 mm for women and +5 mm for men
    /// on the fitting half), any weight biases one group.
    #[default]
    Fallback,
}

/// `combine = "fitted"`: how shoulder width uses its head-width term, from
/// `fitroom experiment --fitting-half` (`combination-fit.toml`): adding it to the direct
/// measure at its fitted weight made women's MAE worse than the direct measure's alone.
pub const FITTED_SHOULDER_HEAD_WIDTH_TERM: TermUse = TermUse::Fallback;

/// Which estimate `height_mm` reports.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HeightFrom {
    /// Eq. 7's combination of the direct measure and the proportion terms, the crown-cut
    /// terms standing in for the direct measure when the image's top cuts the crown off.
    #[default]
    Combined,
    /// The head-joint term alone, whether or not the crown is cut (to fit its sigma on
    /// the fitting half: `fitroom experiment --fitting-half`).
    HeadJoint,
    /// The shoulder term alone, whether or not the crown is cut (to fit its sigma).
    Shoulders,
}

/// Crown cut: the vertex lies this far above the head joint along the floor's normal —
/// the mean half head height (vertex to chin / 2, the head joint being the head's centre)
/// of ANSUR II's fitting half (even rows; RMS spread 5.3 mm), from
/// `cargo run -p fitroom-processor --release --example fit_proportions`.
pub const FITTED_HEAD_JOINT_TO_VERTEX_MM: f32 = 114.4;
/// Crown cut: stature / acromial height, least squares through the origin on ANSUR II's
/// fitting half (RMS residual 19.8 mm; hip height's is 51.6 mm), from the same example.
pub const FITTED_STATURE_PER_ACROMIAL_HEIGHT: f32 = 1.2188;
/// Crown cut: how far the shoulder joint (the glenohumeral centre) lies below the
/// acromion's top, taken half way down to the armpit: the mean of
/// (acromial height − axilla height) / 2 on ANSUR II's fitting half, from the same example.
pub const FITTED_SHOULDER_JOINT_BELOW_ACROMION_MM: f32 = 53.4;
/// `combine = "fitted"`: the RMS error of the two crown-cut terms (head joint + half
/// head; shoulders' height → acromial height × ratio) against stature on the fitting
/// half, each reported alone (`height-from`), from `fitroom experiment --fitting-half
/// --conditions baseline,term-head-joint,term-shoulders --no-plots --out DIR` (200
/// people, seed 2026), which writes them to `DIR/combination-fit.toml`.
pub const FITTED_CROWN_CUT_SIGMA_MM: [f32; 2] = [17.1, 22.3];

/// Girths (`crate::girths`): each girth (chest, waist, hips) from the front's arc and
/// width, `[per_arc, per_width, offset_mm]`, and the chest depth from the front's depth
/// and width, fitted by least squares on ANSUR II's fitting half, 60 people per sex and
/// body family, by `cargo run --release -p fitroom-processor --example fit_girths -- 60`
/// (the width carries nearly all of it: the front's arc and depth are too noisy under
/// the Kinect-class faults to add much; see that example's comparison).
pub const FITTED_GIRTH_MODEL: GirthModel = GirthModel {
    girth: [
        [-0.6090, 3.3857, 109.1],
        [0.2740, 2.7464, -71.7],
        [0.5230, 2.2327, -74.2],
    ],
    chest_depth: [0.1168, 0.4311, 102.5],
};

/// Table 1 measurement settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct BodyConfig {
    pub shoulder_width: ShoulderWidthMethod,
    pub direct_depth: DirectDepth,
    pub floor: FloorMethod,
    /// `shoulder-width = "joints"` or `"contour"`: how far each acromion (the end of
    /// biacromial breadth) lies lateral to the glenohumeral centre (the shoulder joint,
    /// or the deltoid's centre), mm. The glenohumeral centre, where trackers put the
    /// shoulder joint, sits ≈ 20 mm medial to the acromion's tip; 0 = the centres'
    /// distance as is.
    pub shoulder_joint_to_acromion_mm: f32,
    /// Where the hand joint lies past the wrist crease, as a fraction of hand length:
    /// trackers put it at the palm's centre, half a palm past the wrist (ANSUR II mean
    /// palmlength / 2·handlength = 0.30). Wrist–fingertip = (hand joint → fingertip) /
    /// (1 − this); 0 = the hand joint is the wrist (the paper's reading).
    pub hand_joint_past_wrist: f32,
    pub combine: Combine,
    /// `combine = "inverse-variance"`: standard error of one frame's direct body height.
    pub height_direct_sigma_mm: f32,
    /// `combine = "inverse-variance"`: standard error of one frame's direct shoulder width.
    pub shoulder_width_direct_sigma_mm: f32,
    /// `combine = "fitted"`: each height term's error (direct, head height, hip height,
    /// elbow–fingertip, wrist–fingertip), mm.
    pub height_term_sigma_mm: [f32; 5],
    /// `combine = "fitted"`: each shoulder-width term's error (direct, head width), mm.
    pub shoulder_term_sigma_mm: [f32; 2],
    /// `combine = "fitted"`: whether the head-width term joins a direct shoulder width
    /// that was made (`combine`) or only stands in for one that was not (`fallback`).
    pub shoulder_head_width_term: TermUse,
    /// Add the arm's half-width at the elbow to elbow–fingertip, as Table 1's measure
    /// runs from the back of the elbow, one elbow radius behind the joint.
    pub elbow_back_of_joint: bool,
    /// Crown cut (`floor = "plane"`): the vertex lies this far above the head joint, mm.
    pub head_joint_to_vertex_mm: f32,
    /// Crown cut: stature = this × acromial height.
    pub stature_per_acromial_height: f32,
    /// Crown cut: the acromion's top lies this far above the shoulder joints, mm.
    pub shoulder_joint_below_acromion_mm: f32,
    /// `combine = "fitted"`: the crown-cut terms' errors (head joint, shoulders), mm.
    pub crown_cut_sigma_mm: [f32; 2],
    /// Which estimate `height_mm` reports.
    pub height_from: HeightFrom,
    /// `floor = "plane"` with no floor in view (a high, level camera; a fitting corner
    /// whose floor is hidden): the camera's optical centre's height above the floor as
    /// measured when the kiosk was installed, mm. The floor is then the plane that far
    /// below the camera, along the source's gravity when it reports one, else along the
    /// up direction of `installed-camera-tilt-deg`. Unset: no such plane. Each mm it is
    /// off moves every height by a mm.
    pub installed_camera_height_mm: Option<f32>,
    /// With `installed-camera-height-mm` and no gravity from the source: how far the
    /// camera is tilted down from level, degrees (an inclinometer's reading at
    /// installation). Each 0.1° it is off moves a height 3 m away by 5 mm.
    pub installed_camera_tilt_deg: Option<f32>,
    /// Chest girth from the front of its cross-section (`crate::girths`):
    /// `[per_arc, per_width, offset_mm]`.
    pub chest_girth_fit: [f32; 3],
    /// Waist girth, the same way.
    pub waist_girth_fit: [f32; 3],
    /// Hip girth, the same way.
    pub hip_girth_fit: [f32; 3],
    /// Chest depth: `[per_front_depth, per_width, offset_mm]`.
    pub chest_depth_fit: [f32; 3],
    /// A frame whose shopper is turned more than this from the way they have faced the
    /// camera most squarely since stepping in (by the tracked shoulders and hips; facing
    /// away, or a mirrored image, reads the same) is rejected as
    /// `RejectReason::TurnedAway`, degrees: every other measure is made of a frontal
    /// view. A camera set up at an angle to where shoppers stand rejects nobody who stands
    /// still. The frame's widths still go into a turn's girths (`crate::turn`). 90 rejects
    /// none.
    pub turned_away_deg: f32,
    /// The levels a shopper's turn may fuse (`crate::turn`); the others keep the front's
    /// estimate even after a turn. Default [`TURN_FUSES`].
    pub turn_fuses: Vec<TurnLevel>,
}

/// A level whose girth a shopper's turn can fuse.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TurnLevel {
    /// The chest girth and the chest depth.
    Chest,
    Waist,
    Hip,
}

/// `turn-fuses`' default, judged on the FITTING half of ANSUR II
/// (`cargo run --release -p fitroom-processor --example turn_girths -- 20`, both body
/// families in A-pose turning a quarter turn): the waist, which the turn measures better
/// than the front does (MAE men 22.9 → 7.2 mm on the primitive bodies, 19.4 → 13.6 on
/// the meshes), and the chest, which an A-pose's upper arms keep from being fused at all
/// (their edges are hidden from about 25° to 85°) but a shopper with the arms out is
/// measured all round. Not the hips: where the hands hang beside them the turn's hip
/// girth was biased (−15 to −19 mm on the primitive bodies, +47 mm on the women's
/// meshes) where the front's was within 17 mm.
pub const TURN_FUSES: [TurnLevel; 2] = [TurnLevel::Chest, TurnLevel::Waist];

/// `turned-away-deg`'s default, degrees: a shopper 20° from facing the camera shows
/// their widths 6 % narrower (cos 20°) or, at the shoulders, one shoulder's depth more; a
/// tracker's yaw from shoulders and hips is good to a few degrees, so a shopper standing
/// square never reaches it.
pub const TURNED_AWAY_DEG: f32 = 20.0;

impl BodyConfig {
    /// The girths' back model these settings give.
    #[must_use]
    pub fn girth_model(&self) -> GirthModel {
        GirthModel {
            girth: [
                self.chest_girth_fit,
                self.waist_girth_fit,
                self.hip_girth_fit,
            ],
            chest_depth: self.chest_depth_fit,
        }
    }
}

impl Default for BodyConfig {
    fn default() -> Self {
        Self {
            shoulder_width: ShoulderWidthMethod::Surface,
            direct_depth: DirectDepth::Joints,
            floor: FloorMethod::Plane,
            shoulder_joint_to_acromion_mm: 20.0,
            hand_joint_past_wrist: 0.30,
            elbow_back_of_joint: true,
            combine: Combine::Fitted,
            height_direct_sigma_mm: 15.0,
            shoulder_width_direct_sigma_mm: 15.0,
            height_term_sigma_mm: FITTED_HEIGHT_TERM_SIGMA_MM,
            shoulder_term_sigma_mm: FITTED_SHOULDER_TERM_SIGMA_MM,
            shoulder_head_width_term: FITTED_SHOULDER_HEAD_WIDTH_TERM,
            head_joint_to_vertex_mm: FITTED_HEAD_JOINT_TO_VERTEX_MM,
            stature_per_acromial_height: FITTED_STATURE_PER_ACROMIAL_HEIGHT,
            shoulder_joint_below_acromion_mm: FITTED_SHOULDER_JOINT_BELOW_ACROMION_MM,
            crown_cut_sigma_mm: FITTED_CROWN_CUT_SIGMA_MM,
            height_from: HeightFrom::Combined,
            installed_camera_height_mm: None,
            installed_camera_tilt_deg: None,
            chest_girth_fit: FITTED_GIRTH_MODEL.girth[0],
            waist_girth_fit: FITTED_GIRTH_MODEL.girth[1],
            hip_girth_fit: FITTED_GIRTH_MODEL.girth[2],
            chest_depth_fit: FITTED_GIRTH_MODEL.chest_depth,
            turned_away_deg: TURNED_AWAY_DEG,
            turn_fuses: TURN_FUSES.to_vec(),
        }
    }
}

/// One frame's measures, indexed by [`Measure`].
pub type Measures = [Result<f32, NotMeasuredReason>; MEASURE_COUNT];

/// Plausible range of each measure for a person (children to very tall adults), mm.
/// Anything outside is [`NotMeasuredReason::Implausible`].
#[must_use]
pub const fn plausible_range_mm(measure: Measure) -> (f32, f32) {
    match measure {
        Measure::Height | Measure::HeightDirect => (700.0, 2600.0),
        Measure::ShoulderWidth | Measure::ShoulderWidthDirect => (150.0, 700.0),
        Measure::HeadHeight => (120.0, 400.0),
        Measure::HeadWidth => (90.0, 300.0),
        Measure::HipHeight => (300.0, 1400.0),
        Measure::ElbowFingertip => (200.0, 700.0),
        Measure::WristFingertip => (80.0, 300.0),
        Measure::HipWidth => (150.0, 800.0),
        Measure::TorsoHeight => (200.0, 1000.0),
        Measure::ChestGirth | Measure::WaistGirth | Measure::HipGirth => (400.0, 2400.0),
        Measure::ChestDepth => (100.0, 600.0),
    }
}

/// The raw frame, for the floor under the subject (the background's readings).
#[derive(Clone, Copy, Debug)]
pub struct RawFrame<'a> {
    /// Row-major depth in units of `depth_unit_mm`; 0 = no reading.
    pub depth: &'a [u16],
    pub labels: &'a [u8],
    pub subject: u8,
    pub depth_unit_mm: f32,
}

/// What the measurements read.
#[derive(Clone, Copy, Debug)]
pub struct BodyInput<'a> {
    pub depth: &'a OptimizedDepth,
    pub intrinsics: &'a CameraIntrinsics,
    pub joints: &'a [JointSample; JOINT_COUNT],
    /// Without it, the floor is the lowest subject pixel.
    pub raw: Option<RawFrame<'a>>,
    /// The floor plane (`FloorMethod::Plane`), if one is known.
    pub floor: Option<FloorPlane>,
}

impl BodyInput<'_> {
    pub(crate) fn joint(&self, joint: Joint) -> Result<[f32; 3], NotMeasuredReason> {
        let j = &self.joints[joint.index()];
        if j.is_tracked() {
            Ok(j.position_mm)
        } else {
            Err(NotMeasuredReason::JointLost)
        }
    }

    pub(crate) fn pixel(&self, p: [f32; 3]) -> Result<[f32; 2], NotMeasuredReason> {
        self.intrinsics
            .pixel_of(p)
            .filter(|uv| uv[0].is_finite() && uv[1].is_finite())
            .ok_or(NotMeasuredReason::NoSilhouette)
    }

    /// Mean of the tracked ones among `joints`.
    fn mean_joint(&self, joints: &[Joint]) -> Result<[f32; 3], NotMeasuredReason> {
        let mut sum = [0.0f32; 3];
        let mut n = 0.0;
        for &j in joints {
            if let Ok(p) = self.joint(j) {
                for (s, c) in sum.iter_mut().zip(p) {
                    *s += c;
                }
                n += 1.0;
            }
        }
        if n == 0.0 {
            return Err(NotMeasuredReason::JointLost);
        }
        Ok(sum.map(|s| s / n))
    }

    /// Y (mm, up) of image row edge `v_edge` (a half-integer for a pixel edge) at depth z.
    fn y_mm(&self, v_edge: f32, z_mm: f32) -> f32 {
        (self.intrinsics.cy - v_edge) * z_mm / self.intrinsics.fy
    }

    pub(crate) fn is_subject(&self, u: isize, v: isize) -> bool {
        self.depth.is_subject(u, v)
    }
}

/// Silhouette top and bottom, shared by several measures.
#[derive(Clone, Copy, Debug)]
struct Extremes {
    /// Y of the top of the head, mm.
    top_y_mm: Result<f32, NotMeasuredReason>,
    /// Y of the floor (lowest subject pixel's lower edge), mm.
    floor_y_mm: Result<f32, NotMeasuredReason>,
    top_row: usize,
}

fn extremes(input: &BodyInput<'_>, config: &BodyConfig) -> Result<Extremes, NotMeasuredReason> {
    let depth = input.depth;
    let (top, bottom) = depth.row_range().ok_or(NotMeasuredReason::NoSilhouette)?;
    let top_y_mm = if top == 0 {
        Err(NotMeasuredReason::HeadCutOff)
    } else {
        let z = match (config.direct_depth, input.joint(Joint::Head)) {
            (DirectDepth::Joints, Ok(head)) => head[2],
            _ => mean_row_depth(depth, top).ok_or(NotMeasuredReason::NoSilhouette)?,
        };
        Ok(input.y_mm(top as f32 - 0.5, z))
    };
    let floor_y_mm = if bottom + 1 >= depth.image_height() {
        Err(NotMeasuredReason::FeetCutOff)
    } else {
        // The lowest pixel's lower edge at the feet's surface (or joint) depth.
        let z = match (
            config.direct_depth,
            config.floor,
            input.mean_joint(&[Joint::LeftFoot, Joint::RightFoot]),
        ) {
            (DirectDepth::Joints, FloorMethod::LowestPixel, Ok(feet)) => feet[2],
            _ => mean_row_depth(depth, bottom).ok_or(NotMeasuredReason::NoSilhouette)?,
        };
        let edge_y = input.y_mm(bottom as f32 + 0.5, z);
        Ok(match (config.floor, input.raw) {
            (FloorMethod::Background | FloorMethod::Plane, Some(raw)) => {
                floor_below(input, &raw, bottom, edge_y).unwrap_or(edge_y)
            }
            _ => edge_y,
        })
    };
    Ok(Extremes {
        top_y_mm,
        floor_y_mm,
        top_row: top,
    })
}

/// Mean Y of the floor: the background readings in the rows just below the lowest
/// subject row, under the feet's columns (widened a little). `None` when there are none
/// or they do not lie below the feet's edge (a wall, not a floor).
fn floor_below(
    input: &BodyInput<'_>,
    raw: &RawFrame<'_>,
    bottom: usize,
    edge_y: f32,
) -> Option<f32> {
    const ROWS: usize = 4;
    const WIDEN: usize = 8;
    let (w, h) = (input.depth.image_width(), input.depth.image_height());
    let (first, last) = input.depth.row_extent(bottom)?;
    let (u0, u1) = (first.saturating_sub(WIDEN), (last + WIDEN).min(w - 1));
    let (mut sum, mut n) = (0.0f32, 0u32);
    for v in bottom + 1..(bottom + 1 + ROWS).min(h) {
        for u in u0..=u1 {
            let i = v * w + u;
            let (Some(&d), Some(&l)) = (raw.depth.get(i), raw.labels.get(i)) else {
                continue;
            };
            if d != 0 && l != raw.subject {
                sum += input.y_mm(v as f32, f32::from(d) * raw.depth_unit_mm);
                n += 1;
            }
        }
    }
    let floor = (n > 0).then(|| sum / n as f32)?;
    // The floor lies at or below the feet's lowest visible point, not far below it.
    (floor <= edge_y + 5.0 && floor >= edge_y - 150.0).then_some(floor)
}

/// Mean optimised depth of the subject pixels of row `v`.
fn mean_row_depth(depth: &OptimizedDepth, v: usize) -> Option<f32> {
    let (first, last) = depth.row_extent(v)?;
    let (sum, n) = (first..=last)
        .map(|u| depth.depth_mm_at(u as isize, v as isize))
        .filter(|&d| d > 0.0)
        .fold((0.0f32, 0u32), |(s, n), d| (s + d, n + 1));
    (n > 0).then(|| sum / n as f32)
}

/// Scans row `v` from column `u` outward while pixels are subject; returns the left and
/// right silhouette edges (pixel-edge coordinates), or `None` at the image border or
/// when `(u, v)` is not a subject pixel.
fn run_edges(input: &BodyInput<'_>, u: isize, v: isize) -> Option<(f32, f32)> {
    if !input.is_subject(u, v) {
        return None;
    }
    let w = input.depth.image_width() as isize;
    let left = (0..u).rev().find(|&i| !input.is_subject(i, v))?;
    let right = (u + 1..w).find(|&i| !input.is_subject(i, v))?;
    Some((left as f32 + 0.5, right as f32 - 0.5))
}

/// The two height terms that stand in for the direct one when the image's top cuts the
/// crown off (eq. 6's proportion terms being far poorer), each `Err` when its joints are
/// lost or not in view (a tracker's guess at a joint outside the image is not used):
/// - head joint: its height above the floor plus `head-joint-to-vertex-mm` along the
///   floor's normal (the head joint being the head's centre);
/// - shoulders: `stature-per-acromial-height` × (the in-view shoulder joints' mean height
///   above the floor + `shoulder-joint-below-acromion-mm`).
fn crown_cut_terms(
    input: &BodyInput<'_>,
    floor: &FloorPlane,
    config: &BodyConfig,
) -> [Result<f32, NotMeasuredReason>; 2] {
    let in_view = |p: [f32; 3], out: NotMeasuredReason| {
        let [u, v] = input.pixel(p)?;
        if input.is_subject(u.round() as isize, v.round() as isize) {
            Ok(p)
        } else {
            Err(out)
        }
    };
    let head = input
        .joint(Joint::Head)
        .and_then(|head| in_view(head, NotMeasuredReason::HeadCutOff))
        .map(|head| floor.height_mm(head) + config.head_joint_to_vertex_mm);
    let shoulders =
        (|| {
            let (mut sum, mut n, mut reason) = (0.0f32, 0.0f32, NotMeasuredReason::JointLost);
            for joint in [Joint::LeftShoulder, Joint::RightShoulder] {
                match input
                    .joint(joint)
                    .and_then(|p| in_view(p, NotMeasuredReason::NoSilhouette))
                {
                    Ok(p) => {
                        sum += floor.height_mm(p);
                        n += 1.0;
                    }
                    Err(e) => reason = e,
                }
            }
            if n == 0.0 {
                return Err(reason);
            }
            Ok(config.stature_per_acromial_height
                * (sum / n + config.shoulder_joint_below_acromion_mm))
        })();
    [
        plausible(Measure::Height, head),
        plausible(Measure::Height, shoulders),
    ]
}

/// The top-row pixels within this of the head's column are the head's, mm (less than half
/// a head's breadth: ANSUR II's head breadth is 140–165 mm).
const TOP_ROW_HALF_SPAN_MM: f32 = 60.0;
/// At most this many top-row pixels enter the median (kept on the stack; 120 mm at 1 m
/// is 115 pixels for a 960-pixel focal length).
const TOP_ROW_MAX_PIXELS: usize = 256;

/// Where the image's top row cuts the body: the median height above the floor of the
/// subject pixels of row 0 within `TOP_ROW_HALF_SPAN_MM` of the head's (or, out of
/// view, the body's midline) column, at their optimised depth. Every one is a point of
/// the body, so the vertex lies at least this high. `None` when there are none.
fn top_row_height_mm(input: &BodyInput<'_>, floor: &FloorPlane) -> Option<f32> {
    let k = input.intrinsics;
    let centre = input
        .joint(Joint::Head)
        .and_then(|head| input.pixel(head))
        .map(|uv| uv[0])
        .or_else(|_| body_midline_u(input))
        .ok()?;
    let (first, last) = input.depth.row_extent(0)?;
    let mut heights = [0.0f32; TOP_ROW_MAX_PIXELS];
    let mut n = 0usize;
    for u in first..=last {
        let d = input.depth.depth_mm_at(u as isize, 0);
        if d <= 0.0 || (u as f32 - centre).abs() * d / k.fx > TOP_ROW_HALF_SPAN_MM {
            continue;
        }
        if let Some(slot) = heights.get_mut(n) {
            *slot = floor.height_mm(k.point_in_camera(u as f32, 0.0, d));
            n += 1;
        }
    }
    let heights = &mut heights[..n];
    if heights.is_empty() {
        return None;
    }
    heights.sort_unstable_by(f32::total_cmp);
    Some(heights[heights.len() / 2])
}

fn head_measures(
    input: &BodyInput<'_>,
    ex: &Result<Extremes, NotMeasuredReason>,
    config: &BodyConfig,
) -> (
    Result<f32, NotMeasuredReason>,
    Result<f32, NotMeasuredReason>,
) {
    let ex = match ex {
        Ok(ex) => ex,
        Err(e) => return (Err(*e), Err(*e)),
    };
    let head = match input.joint(Joint::Head) {
        Ok(h) => h,
        Err(e) => return (Err(e), Err(e)),
    };
    let height = ex.top_y_mm.map(|top| 2.0 * (top - head[1]));
    let width = (|| {
        ex.top_y_mm?;
        let [hu, hv] = input.pixel(head)?;
        let top = ex.top_row as f32;
        if hv <= top {
            return Err(NotMeasuredReason::NoSilhouette);
        }
        let u = hu.round() as isize;
        let last_row = (hv + 0.5 * (hv - top)).round() as usize;
        let mut widest: Option<(f32, usize)> = None;
        for v in ex.top_row..=last_row.min(input.depth.image_height().saturating_sub(1)) {
            if let Some((l, r)) = run_edges(input, u, v as isize)
                && widest.is_none_or(|(w, _)| r - l > w)
            {
                widest = Some((r - l, v));
            }
        }
        let (width_px, v) = widest.ok_or(NotMeasuredReason::NoSilhouette)?;
        let z = match config.direct_depth {
            DirectDepth::Joints => head[2],
            DirectDepth::Surface => input.depth.depth_mm_at(u, v as isize),
        };
        Ok(width_px * z / input.intrinsics.fx)
    })();
    (height, width)
}

/// Elbow–fingertip and wrist–fingertip of one arm.
fn arm_measures(
    input: &BodyInput<'_>,
    elbow: Joint,
    hand: Joint,
    config: &BodyConfig,
) -> Result<(f32, f32), NotMeasuredReason> {
    let e = input.joint(elbow)?;
    let h = input.joint(hand)?;
    let [eu, ev] = input.pixel(e)?;
    let [hu, hv] = input.pixel(h)?;
    let (du, dv) = (hu - eu, hv - ev);
    let len = (du * du + dv * dv).sqrt();
    if len.is_nan() || len < 1.0 {
        return Err(NotMeasuredReason::NoSilhouette);
    }
    let (du, dv) = (du / len, dv / len);
    let (hui, hvi) = (hu.round() as isize, hv.round() as isize);
    if !input.is_subject(hui, hvi) {
        return Err(NotMeasuredReason::NoSilhouette);
    }
    let midline_u = body_midline_u(input)?;
    // March from the hand along the forearm direction in half-pixel steps.
    let (w, hgt) = (
        input.depth.image_width() as f32,
        input.depth.image_height() as f32,
    );
    let max_steps = 2 * (input.depth.image_width() + input.depth.image_height());
    let mut t = 0.0f32;
    let mut last_subject = (hu, hv);
    let mut ended = false;
    for _ in 0..max_steps {
        t += 0.5;
        let (u, v) = (hu + du * t, hv + dv * t);
        if u < -0.5 || v < -0.5 || u >= w - 0.5 || v >= hgt - 0.5 {
            break;
        }
        let (ui, vi) = (u.round() as isize, v.round() as isize);
        if input.is_subject(ui, vi) {
            last_subject = (u, v);
            // Every pixel step, the hand must be apart from the body.
            if (t as usize).is_multiple_of(2) {
                limb_clear_of_body(input, ui, vi, du, dv, midline_u, h[2])?;
            }
        } else {
            ended = true;
            break;
        }
    }
    if !ended {
        return Err(NotMeasuredReason::NoSilhouette);
    }
    // The tip is the last subject sample plus half a pixel to the edge.
    let (tu, tv) = (last_subject.0 + 0.5 * du, last_subject.1 + 0.5 * dv);
    let z = match config.direct_depth {
        DirectDepth::Joints => h[2],
        DirectDepth::Surface => {
            let d = input.depth.depth_mm_at(
                last_subject.0.round() as isize,
                last_subject.1.round() as isize,
            );
            if d > 0.0 { d } else { h[2] }
        }
    };
    let tip = input.intrinsics.point_in_camera(tu, tv, z);
    let elbow_back_mm = if config.elbow_back_of_joint {
        // The arm's half-width across the forearm direction at the elbow.
        let half_px = perpendicular_half_width_px(input, eu, ev, du, dv)
            .ok_or(NotMeasuredReason::NoSilhouette)?;
        half_px * e[2] / input.intrinsics.fx
    } else {
        0.0
    };
    let wrist_fingertip = distance(h, tip) / (1.0 - config.hand_joint_past_wrist);
    Ok((distance(e, tip) + elbow_back_mm, wrist_fingertip))
}

/// Half the width (pixels) of the silhouette through `(u, v)` across direction
/// `(du, dv)`: the nearer of the two edges, so that an elbow resting against the torso
/// (whose other side merges with the body) still gives its own radius.
fn perpendicular_half_width_px(
    input: &BodyInput<'_>,
    u: f32,
    v: f32,
    du: f32,
    dv: f32,
) -> Option<f32> {
    let (pu, pv) = (-dv, du);
    let limit = input.depth.image_width() + input.depth.image_height();
    let mut sides = [0.0f32; 2];
    // Whole-pixel steps; the edge lies half a step before the first background pixel.
    for (side, sign) in sides.iter_mut().zip([1.0f32, -1.0]) {
        let mut found = false;
        for k in 1..limit {
            let t = k as f32;
            let (x, y) = (u + sign * pu * t, v + sign * pv * t);
            let (xi, yi) = (x.round() as isize, y.round() as isize);
            if xi < 0
                || yi < 0
                || xi as usize >= input.depth.image_width()
                || yi as usize >= input.depth.image_height()
            {
                return None;
            }
            if !input.is_subject(xi, yi) {
                *side = t - 0.5;
                found = true;
                break;
            }
        }
        if !found {
            return None;
        }
    }
    Some(sides[0].min(sides[1]))
}

/// How far across the forearm a hand clear of the body must show background, mm.
const LIMB_GAP_SEARCH_MM: f32 = 60.0;

/// Image column of the body's midline (torso, hips, neck).
fn body_midline_u(input: &BodyInput<'_>) -> Result<f32, NotMeasuredReason> {
    let mid = input.mean_joint(&[Joint::Torso, Joint::LeftHip, Joint::RightHip, Joint::Neck])?;
    Ok(input.pixel(mid)?[0])
}

/// A hand joined to the torso or legs by subject pixels lies over the body: its
/// fingertip cannot be told from the body. From `(u, v)` on the hand, scan across the
/// forearm direction `(du, dv)`, on the side toward the body's midline, as far as the
/// midline: an arm apart from the body meets background on the way.
#[allow(clippy::too_many_arguments)]
fn limb_clear_of_body(
    input: &BodyInput<'_>,
    u: isize,
    v: isize,
    du: f32,
    dv: f32,
    midline_u: f32,
    hand_z_mm: f32,
) -> Result<(), NotMeasuredReason> {
    // The perpendicular pointing toward the midline (downward on a tie: T-pose).
    let (mut pu, mut pv) = (-dv, du);
    let toward = midline_u - u as f32;
    if pu * toward < 0.0 || (pu.abs() < 1e-3 && pv < 0.0) {
        (pu, pv) = (-pu, -pv);
    }
    // Background must show within a short reach (a forearm's width); a gap farther
    // away (between the legs, say) does not free a hand lying over a thigh.
    let search_px = if hand_z_mm.is_finite() && hand_z_mm > 0.0 {
        LIMB_GAP_SEARCH_MM * input.intrinsics.fx / hand_z_mm
    } else {
        f32::INFINITY
    };
    let reach = toward.abs().min(search_px).max(1.0);
    let mut t = 1.0f32;
    while t <= reach {
        let (x, y) = (u as f32 + pu * t, v as f32 + pv * t);
        if !input.is_subject(x.round() as isize, y.round() as isize) {
            return Ok(());
        }
        t += 1.0;
    }
    Err(NotMeasuredReason::LimbOverBody)
}

/// Width of the silhouette run through the midpoint of two joints, at their row and
/// depth.
fn silhouette_width(input: &BodyInput<'_>, a: Joint, b: Joint) -> Result<f32, NotMeasuredReason> {
    let pa = input.joint(a)?;
    let pb = input.joint(b)?;
    let mid = [
        (pa[0] + pb[0]) / 2.0,
        (pa[1] + pb[1]) / 2.0,
        (pa[2] + pb[2]) / 2.0,
    ];
    let [u, v] = input.pixel(mid)?;
    let (l, r) = run_edges(input, u.round() as isize, v.round() as isize)
        .ok_or(NotMeasuredReason::NoSilhouette)?;
    Ok((r - l) * mid[2] / input.intrinsics.fx)
}

/// Mean of the estimates that were made (eq. 7), each `(value, sigma)` weighted by
/// `1 / sigma²` (equal sigmas: the plain mean), or the reason none was.
fn combine(estimates: &[(Result<f32, NotMeasuredReason>, f32)]) -> Result<f32, NotMeasuredReason> {
    let (sum, weight) = estimates
        .iter()
        .filter_map(|(e, sigma)| Some((e.ok()?, 1.0 / (sigma * sigma))))
        .fold((0.0, 0.0), |(s, w), (e, wi)| (s + wi * e, w + wi));
    if weight > 0.0 {
        Ok(sum / weight)
    } else {
        Err(NotMeasuredReason::NoEstimate)
    }
}

fn plausible(
    measure: Measure,
    value: Result<f32, NotMeasuredReason>,
) -> Result<f32, NotMeasuredReason> {
    let v = value?;
    let (lo, hi) = plausible_range_mm(measure);
    if v.is_finite() && v >= lo && v <= hi {
        Ok(v)
    } else {
        Err(NotMeasuredReason::Implausible)
    }
}

/// The index of a height term of eq. 6 in `height-term-sigma-mm` (0 is the direct one).
#[must_use]
pub const fn height_term(measure: Measure) -> usize {
    match measure {
        Measure::HeadHeight => 1,
        Measure::HipHeight => 2,
        Measure::ElbowFingertip => 3,
        Measure::WristFingertip => 4,
        _ => 0,
    }
}

/// Measures Table 1 on one optimised frame and combines them by eq. 6–7.
pub fn measure_body(
    input: &BodyInput<'_>,
    config: &BodyConfig,
    proportions: &ProportionTable,
) -> Measures {
    measure_body_and_girths(input, config, proportions).0
}

/// [`measure_body`], and what the girths were made from (`crate::girths`).
pub fn measure_body_and_girths(
    input: &BodyInput<'_>,
    config: &BodyConfig,
    proportions: &ProportionTable,
) -> (Measures, Girths) {
    let mut m: Measures = [Err(NotMeasuredReason::NoEstimate); MEASURE_COUNT];
    let ex = extremes(input, config);
    let (head_height, head_width) = head_measures(input, &ex, config);
    m[Measure::HeadHeight.index()] = head_height;
    m[Measure::HeadWidth.index()] = head_width;

    let heights = height_measures(input, config, ex);
    m[Measure::HeightDirect.index()] = heights.direct;
    m[Measure::HipHeight.index()] = heights.hip;
    if let Some(head_height_mm) = heights.crown_head_height_mm {
        m[Measure::HeadHeight.index()] = Ok(head_height_mm);
    }

    let (elbow_fingertip, wrist_fingertip) = arm_means(input, config);
    m[Measure::ElbowFingertip.index()] = elbow_fingertip;
    m[Measure::WristFingertip.index()] = wrist_fingertip;

    m[Measure::ShoulderWidthDirect.index()] = direct_shoulder_width(input, config);
    m[Measure::HipWidth.index()] = silhouette_width(input, Joint::LeftHip, Joint::RightHip);
    m[Measure::TorsoHeight.index()] = torso_height(input);

    for measure in Measure::ALL {
        if !matches!(measure, Measure::Height | Measure::ShoulderWidth) {
            m[measure.index()] = plausible(measure, m[measure.index()]);
        }
    }

    // Eq. 6–7 read the measures above (made plausible), never each other's result.
    let height = combined_height(&m, config, proportions, &heights.crown_cut);
    let shoulder_width = combined_shoulder_width(&m, config, proportions);
    m[Measure::Height.index()] = plausible(Measure::Height, height);
    m[Measure::ShoulderWidth.index()] = plausible(Measure::ShoulderWidth, shoulder_width);

    // The girths' bands are fractions of the stature just measured.
    let girths = measure_girths(input, m[Measure::Height.index()], &config.girth_model());
    for (measure, value) in [
        (Measure::ChestGirth, girths.chest_mm),
        (Measure::WaistGirth, girths.waist_mm),
        (Measure::HipGirth, girths.hip_mm),
        (Measure::ChestDepth, girths.chest_depth_mm),
    ] {
        m[measure.index()] = plausible(measure, value);
    }
    (m, girths)
}

/// What eq. 7 needs to know of the image's top (floor plane only): whether it cut the
/// crown off, the two crown-cut terms (`crown_cut_terms`) that then stand in for the
/// direct height, and the top row's lower bound on the vertex (`top_row_height_mm`).
#[derive(Clone, Copy, Debug)]
struct CrownCut {
    cut: bool,
    terms: [Result<f32, NotMeasuredReason>; 2],
    top_bound_mm: Option<f32>,
}

impl CrownCut {
    /// No floor plane: no crown-cut terms, no bound.
    const NONE: Self = Self {
        cut: false,
        terms: [Err(NotMeasuredReason::NoEstimate); 2],
        top_bound_mm: None,
    };
}

/// The measures read against the floor, kept apart from the rest because the floor
/// decides how they are made.
#[derive(Clone, Copy, Debug)]
struct HeightMeasures {
    /// `Measure::HeightDirect`.
    direct: Result<f32, NotMeasuredReason>,
    /// `Measure::HipHeight`.
    hip: Result<f32, NotMeasuredReason>,
    /// The crown's head height (twice its half height), where the floor plane found the
    /// crown: it replaces the silhouette's, which reads the face in front of the head.
    crown_head_height_mm: Option<f32>,
    crown_cut: CrownCut,
}

/// The direct body height and the hip height over the floor: the floor plane's (the
/// crown found on the tangent ray, `crate::crown`), with the crown-cut terms and bound
/// where the image's top cuts the crown off; without a plane, the level camera's floor.
fn height_measures(
    input: &BodyInput<'_>,
    config: &BodyConfig,
    ex: Result<Extremes, NotMeasuredReason>,
) -> HeightMeasures {
    match (config.floor, input.floor, input.raw) {
        (FloorMethod::Plane, Some(floor), Some(raw)) => {
            let crown = input
                .joint(Joint::Head)
                .and_then(|head| crate::crown::crown_over_floor(input, &raw, &floor, head));
            let top_cut = ex.as_ref().is_ok_and(|ex| ex.top_row == 0);
            let cut =
                matches!(crown, Err(NotMeasuredReason::HeadCutOff)) || (crown.is_err() && top_cut);
            HeightMeasures {
                direct: crown.map(|(height, _)| height),
                hip: input
                    .mean_joint(&[Joint::LeftHip, Joint::RightHip])
                    .map(|hips| floor.height_mm(hips)),
                crown_head_height_mm: crown.ok().map(|(_, half)| 2.0 * half),
                crown_cut: CrownCut {
                    cut,
                    terms: crown_cut_terms(input, &floor, config),
                    top_bound_mm: if cut && top_cut {
                        top_row_height_mm(input, &floor)
                    } else {
                        None
                    },
                },
            }
        }
        // No floor plane (none in view, or every candidate refused by `floor`): the
        // level-camera floor, the background just below the feet; where that is not in
        // view either, no direct height or hip height, and eq. 7 combines only the
        // proportion terms of eq. 6 (head height, arms), which need no floor.
        _ => HeightMeasures {
            direct: ex.and_then(|ex| Ok(ex.top_y_mm? - ex.floor_y_mm?)),
            hip: ex.and_then(|ex| {
                let hips = input.mean_joint(&[Joint::LeftHip, Joint::RightHip])?;
                Ok(hips[1] - ex.floor_y_mm?)
            }),
            crown_head_height_mm: None,
            crown_cut: CrownCut::NONE,
        },
    }
}

/// Elbow–fingertip and wrist–fingertip: each the mean over the arms that were measured,
/// or, when neither was, the more telling of their reasons.
fn arm_means(
    input: &BodyInput<'_>,
    config: &BodyConfig,
) -> (
    Result<f32, NotMeasuredReason>,
    Result<f32, NotMeasuredReason>,
) {
    let left = arm_measures(input, Joint::LeftElbow, Joint::LeftHand, config);
    let right = arm_measures(input, Joint::RightElbow, Joint::RightHand, config);
    let arms = [left, right];
    let arm_mean = |pick: fn(&(f32, f32)) -> f32| {
        let (sum, n) = arms
            .iter()
            .filter_map(|a| a.as_ref().ok().map(pick))
            .fold((0.0, 0u32), |(s, n), v| (s + v, n + 1));
        if n > 0 {
            Ok(sum / n as f32)
        } else {
            // Prefer the more telling reason when both arms failed.
            let reasons = [left.err(), right.err()];
            Err(reasons
                .iter()
                .flatten()
                .copied()
                .find(|r| *r == NotMeasuredReason::LimbOverBody)
                .or(reasons[0])
                .unwrap_or(NotMeasuredReason::NoEstimate))
        }
    };
    (arm_mean(|a| a.0), arm_mean(|a| a.1))
}

/// The direct shoulder width by `shoulder-width`'s method.
fn direct_shoulder_width(
    input: &BodyInput<'_>,
    config: &BodyConfig,
) -> Result<f32, NotMeasuredReason> {
    match config.shoulder_width {
        ShoulderWidthMethod::Joints => Ok(distance(
            input.joint(Joint::LeftShoulder)?,
            input.joint(Joint::RightShoulder)?,
        ) + 2.0 * config.shoulder_joint_to_acromion_mm),
        ShoulderWidthMethod::Silhouette => {
            silhouette_width(input, Joint::LeftShoulder, Joint::RightShoulder)
        }
        ShoulderWidthMethod::Surface => crate::shoulders::surface_shoulder_width(input),
        ShoulderWidthMethod::Contour => contour_width(input, config.shoulder_joint_to_acromion_mm),
    }
}

/// Torso height: neck joint to the hips' mean.
fn torso_height(input: &BodyInput<'_>) -> Result<f32, NotMeasuredReason> {
    let neck = input.joint(Joint::Neck)?;
    let hips = input.mean_joint(&[Joint::LeftHip, Joint::RightHip])?;
    Ok(distance(neck, hips))
}

/// One term's sigma in eq. 7 under `combine`: 1 for the plain mean; the proportion's
/// residual (the direct sigma for the direct term) for inverse variance; the term's
/// fitted whole error for `fitted`.
fn term_sigma(combine: Combine, residual: Option<f32>, direct: f32, fitted: f32) -> f32 {
    match combine {
        Combine::Mean => 1.0,
        Combine::InverseVariance => residual.unwrap_or(direct),
        Combine::Fitted => fitted,
    }
}

/// Eq. 6–7 for body height: the direct measure and every proportion-scaled one that was
/// made (the measures in `m` already plausible), with the crown-cut terms where the
/// crown is cut; or the single term `height-from` names.
fn combined_height(
    m: &Measures,
    config: &BodyConfig,
    proportions: &ProportionTable,
    crown_cut: &CrownCut,
) -> Result<f32, NotMeasuredReason> {
    let sigma = |residual, direct, fitted| term_sigma(config.combine, residual, direct, fitted);
    let hs = config.height_direct_sigma_mm;
    let ht = &config.height_term_sigma_mm;
    let cs = &config.crown_cut_sigma_mm;
    let mut heights = [(Err(NotMeasuredReason::NoEstimate), 1.0); 7];
    heights[0] = (m[Measure::HeightDirect.index()], sigma(Some(hs), hs, ht[0]));
    for (slot, (measure, ratio, residual)) in
        heights[1..5].iter_mut().zip(proportions.height_estimates())
    {
        *slot = (
            m[measure.index()].map(|v| v * ratio),
            sigma(residual, hs, ht[height_term(measure)]),
        );
    }
    // The crown-cut terms stand in for the direct measure only where the crown is cut:
    // where it is in view, the direct measure is far better (σ 3.6 mm against 20–30).
    if crown_cut.cut {
        for (i, term) in crown_cut.terms.iter().enumerate() {
            heights[5 + i] = (*term, sigma(Some(cs[i]), hs, cs[i]));
        }
    }
    match config.height_from {
        HeightFrom::Combined => combine(&heights).map(|h| match crown_cut.top_bound_mm {
            // The vertex is the body's highest point: above any body point the image's
            // top row shows.
            Some(bound) => h.max(bound),
            None => h,
        }),
        HeightFrom::HeadJoint => crown_cut.terms[0],
        HeightFrom::Shoulders => crown_cut.terms[1],
    }
}

/// Eq. 6–7 for shoulder width: the direct measure and the head-width term, the latter
/// only standing in for a direct width that was not made when `shoulder-head-width-term`
/// is `fallback` under `combine = "fitted"`.
fn combined_shoulder_width(
    m: &Measures,
    config: &BodyConfig,
    proportions: &ProportionTable,
) -> Result<f32, NotMeasuredReason> {
    let sigma = |residual, direct, fitted| term_sigma(config.combine, residual, direct, fitted);
    let ws = config.shoulder_width_direct_sigma_mm;
    let wt = &config.shoulder_term_sigma_mm;
    let mut widths = [(Err(NotMeasuredReason::NoEstimate), 1.0); 2];
    widths[0] = (
        m[Measure::ShoulderWidthDirect.index()],
        sigma(Some(ws), ws, wt[0]),
    );
    let direct_width_made = widths[0].0.is_ok();
    let head_width_fallback =
        config.combine == Combine::Fitted && config.shoulder_head_width_term == TermUse::Fallback;
    for (slot, (measure, ratio, residual)) in
        widths[1..].iter_mut().zip(proportions.width_estimates())
    {
        if head_width_fallback && direct_width_made {
            continue;
        }
        *slot = (
            m[measure.index()].map(|v| v * ratio),
            sigma(residual, ws, wt[1]),
        );
    }
    combine(&widths)
}

#[cfg(test)]
mod tests;
