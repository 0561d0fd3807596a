//! Body dimensions: Table 1, section 3.2.2, the measurement half of Algorithm 3 and
//! equations 6–7 of the paper, in real-world millimetres (never pixels).
//!
//! Direct measures, from the optimised depth map (its per-row silhouette extents and a
//! few short row/line scans) and the joints:
//! - head height (vertex to chin) = 2 × (top of head − head joint), the head joint being
//!   the head's centre; head width = widest silhouette run through the head joint's
//!   column over the upper three quarters of the head;
//! - body height = top of head (highest subject pixel's upper edge) to the lowest subject
//!   pixel's lower edge, back-projected; hip height = hip joints above that floor;
//! - elbow–fingertip and wrist–fingertip: the fingertip is the furthest subject pixel
//!   along the forearm (elbow → hand) direction;
//! - shoulder width: between the shoulder joints, or across the silhouette at their row;
//!   hip width across the silhouette at the hip joints' row; torso height neck → mid-hip.
//!
//! A measure that cannot be made this frame (joint lost, head or feet cut off by the
//! image border, an arm over the body, an implausible value) carries its
//! [`NotMeasuredReason`] and is kept out of eq. 7's mean instead of poisoning it. The
//! optimised body height and shoulder width are the mean of the direct measure and the
//! proportion-scaled ones (eq. 6–7) that were made.

use fitroom_shared_types::{
    CameraIntrinsics, JOINT_COUNT, Joint, JointSample, MEASURE_COUNT, Measure, NotMeasuredReason,
};

use crate::config::{BodyConfig, DirectDepth, ShoulderWidthMethod};
use crate::depth_optimization::OptimizedDepth;
use crate::proportions::ProportionTable;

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
    }
}

/// What the measurements read.
#[derive(Clone, Copy, Debug)]
pub struct BodyInput<'a> {
    pub depth: &'a OptimizedDepth,
    pub intrinsics: &'a CameraIntrinsics,
    pub joints: &'a [JointSample; JOINT_COUNT],
}

impl BodyInput<'_> {
    fn joint(&self, joint: Joint) -> Result<[f32; 3], NotMeasuredReason> {
        let j = &self.joints[joint.index()];
        if j.is_tracked() {
            Ok(j.position_mm)
        } else {
            Err(NotMeasuredReason::JointLost)
        }
    }

    fn pixel(&self, p: [f32; 3]) -> Result<[f32; 2], NotMeasuredReason> {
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

    fn is_subject(&self, u: isize, v: isize) -> bool {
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
        let z = match (
            config.direct_depth,
            input.mean_joint(&[Joint::LeftFoot, Joint::RightFoot]),
        ) {
            (DirectDepth::Joints, Ok(feet)) => feet[2],
            _ => mean_row_depth(depth, bottom).ok_or(NotMeasuredReason::NoSilhouette)?,
        };
        Ok(input.y_mm(bottom as f32 + 0.5, z))
    };
    Ok(Extremes {
        top_y_mm,
        floor_y_mm,
        top_row: top,
    })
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
    limb_clear_of_body(input, hui, hvi)?;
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
        if input.is_subject(u.round() as isize, v.round() as isize) {
            last_subject = (u, v);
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
/// `(du, dv)`: the mean of the distances to the edge on both sides.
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
    for (side, sign) in sides.iter_mut().zip([1.0f32, -1.0]) {
        let mut t = 0.0f32;
        let mut found = false;
        for _ in 0..2 * limit {
            let next = t + 0.5;
            let (x, y) = (u + sign * pu * next, v + sign * pv * next);
            let (xi, yi) = (x.round() as isize, y.round() as isize);
            if xi < 0
                || yi < 0
                || xi as usize >= input.depth.image_width()
                || yi as usize >= input.depth.image_height()
            {
                return None;
            }
            if !input.is_subject(xi, yi) {
                found = true;
                break;
            }
            t = next;
        }
        if !found {
            return None;
        }
        *side = t + 0.25;
    }
    Some(0.5 * (sides[0] + sides[1]))
}

/// An arm whose hand is joined to the torso or legs by subject pixels (no background
/// between the hand and the body's midline at the hand's row) lies over the body: its
/// fingertip cannot be told from the body.
fn limb_clear_of_body(input: &BodyInput<'_>, u: isize, v: isize) -> Result<(), NotMeasuredReason> {
    let mid = input.mean_joint(&[Joint::Torso, Joint::LeftHip, Joint::RightHip, Joint::Neck])?;
    let [mu, _] = input.pixel(mid)?;
    let mu = mu.round() as isize;
    let gap = if mu > u {
        (u..=mu).any(|i| !input.is_subject(i, v))
    } else {
        (mu..=u).any(|i| !input.is_subject(i, v))
    };
    if gap {
        Ok(())
    } else {
        Err(NotMeasuredReason::LimbOverBody)
    }
}

fn distance(a: [f32; 3], b: [f32; 3]) -> f32 {
    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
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

/// Mean of the estimates that were made (eq. 7), or the reason none was.
fn mean_of(estimates: &[Result<f32, NotMeasuredReason>]) -> Result<f32, NotMeasuredReason> {
    let (sum, n) = estimates
        .iter()
        .filter_map(|e| e.ok())
        .fold((0.0, 0u32), |(s, n), e| (s + e, n + 1));
    if n == 0 {
        Err(NotMeasuredReason::NoEstimate)
    } else {
        Ok(sum / n as f32)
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

/// Measures Table 1 on one optimised frame and combines them by eq. 6–7.
pub fn measure_body(
    input: &BodyInput<'_>,
    config: &BodyConfig,
    proportions: &ProportionTable,
) -> Measures {
    let mut m: Measures = [Err(NotMeasuredReason::NoEstimate); MEASURE_COUNT];
    let ex = extremes(input, config);
    let (head_height, head_width) = head_measures(input, &ex, config);
    m[Measure::HeadHeight.index()] = head_height;
    m[Measure::HeadWidth.index()] = head_width;

    m[Measure::HeightDirect.index()] = ex.and_then(|ex| Ok(ex.top_y_mm? - ex.floor_y_mm?));
    m[Measure::HipHeight.index()] = ex.and_then(|ex| {
        let hips = input.mean_joint(&[Joint::LeftHip, Joint::RightHip])?;
        Ok(hips[1] - ex.floor_y_mm?)
    });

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
    m[Measure::ElbowFingertip.index()] = arm_mean(|a| a.0);
    m[Measure::WristFingertip.index()] = arm_mean(|a| a.1);

    m[Measure::ShoulderWidthDirect.index()] = match config.shoulder_width {
        ShoulderWidthMethod::Joints => (|| {
            Ok(distance(
                input.joint(Joint::LeftShoulder)?,
                input.joint(Joint::RightShoulder)?,
            ) + 2.0 * config.shoulder_joint_to_acromion_mm)
        })(),
        ShoulderWidthMethod::Silhouette => {
            silhouette_width(input, Joint::LeftShoulder, Joint::RightShoulder)
        }
    };
    m[Measure::HipWidth.index()] = silhouette_width(input, Joint::LeftHip, Joint::RightHip);
    m[Measure::TorsoHeight.index()] = (|| {
        let neck = input.joint(Joint::Neck)?;
        let hips = input.mean_joint(&[Joint::LeftHip, Joint::RightHip])?;
        Ok(distance(neck, hips))
    })();

    for measure in Measure::ALL {
        if !matches!(measure, Measure::Height | Measure::ShoulderWidth) {
            m[measure.index()] = plausible(measure, m[measure.index()]);
        }
    }

    // Eq. 6–7: the direct measure and every proportion-scaled one that was made.
    let mut heights = [Err(NotMeasuredReason::NoEstimate); 5];
    heights[0] = m[Measure::HeightDirect.index()];
    for (slot, (measure, ratio)) in heights[1..].iter_mut().zip(proportions.height_ratios()) {
        *slot = m[measure.index()].map(|v| v * ratio);
    }
    let mut widths = [Err(NotMeasuredReason::NoEstimate); 2];
    widths[0] = m[Measure::ShoulderWidthDirect.index()];
    for (slot, (measure, ratio)) in widths[1..].iter_mut().zip(proportions.width_ratios()) {
        *slot = m[measure.index()].map(|v| v * ratio);
    }
    m[Measure::Height.index()] = plausible(Measure::Height, mean_of(&heights));
    m[Measure::ShoulderWidth.index()] = plausible(Measure::ShoulderWidth, mean_of(&widths));
    m
}
