//! Shoulder width from the body's surface (`shoulder-width = "surface"`): each acromion
//! found on the silhouette's upper outline where the shoulder's top line turns into the
//! upper arm, the tracker's shoulder joints used only to say which side is which and
//! roughly where to look.
//!
//! The rule is anatomy's, not a model of a shoulder: the acromion's lateral tip is where
//! the flat top of the shoulder starts to round down over the deltoid. On the outline
//! that is the point where the outward normal has turned
//! [`ACROMION_NORMAL_FROM_UP_DEG`] from straight up towards the side, i.e. the outline
//! point a line sloping at that angle touches from above and outside: the outline point
//! that maximises `out · sin θ + up · cos θ`. Nothing of a circle, a sphere or a fixed
//! offset from a joint enters, so the width follows the surface, not the tracker.
//!
//! Per side:
//! 1. the outline: for each image column between half-way from the head's centre column
//!    to the shoulder joint's and [`SEARCH_OUT_MM`] beyond the joint, the top edge of
//!    the first run of [`MIN_RUN_PX`] body pixels below the search window's top
//!    (columns whose run starts at the window's top, a head or a raised arm, are no
//!    outline). A body pixel is told by its depth reading, within [`BODY_BAND_MM`] of
//!    the shoulder joint's, or, without a reading, by the middleware's label: a label
//!    that bleeds onto the room or misses an edge pixel does not move the outline (the
//!    labels alone read the realistic bodies' widths 3 mm wide);
//! 2. every column's top edge placed where its ray meets the room's vertical plane across
//!    the body at the outline's own depth (the occluding contour's, [`rim_depth_mm`]):
//!    the raw readings below the columns' edges fitted as a surface receding from the
//!    camera towards the contour (an edge pixel's own depth is the sensor's least
//!    reliable; the median of the readings just below the edges, where that fit fails).
//!    The depth is fitted twice: over the whole window, then over the columns within
//!    [`FIT_HALF_SPAN_MM`] of the acromion the first pass found, whose contour is the one
//!    that matters (on the realistic bodies it lies 7–14 mm nearer the camera than the
//!    window's, and a column back-projected Δz off its depth moves sideways by x·Δz/z);
//! 3. the outline smoothed by quadratics fitted over [`FIT_HALF_SPAN_MM`] either side,
//!    and the point where it bends outward and down (convex) with the rule's slope; of
//!    several, the one the rule's line touches from outside. A point at either end of
//!    the window means the outline has no such turn there (a T-pose's arm continues
//!    the shoulder's line), and the frame's width is not measured (no fallback: a
//!    width from the joints is the tracker's, not the body's).
//!
//! "Up" is the floor's normal when the frame has one (a tilted camera), else the
//! camera's Y, and the outline is measured in the room's frontal plane ([`BodyFrame`]):
//! with the image plane's heights, a camera pitched 20° down flattened every slope by
//! cos 20° and read the realistic bodies 6–8 mm narrow.
//!
//! Allocation-free: the outline lives on the stack, at most [`MAX_COLUMNS`] columns.

use fitroom_shared_types::{FloorPlane, NotMeasuredReason};

use crate::body_dimensions::BodyInput;
use crate::floor::{cross, dot};
use crate::shoulder_contour::{shoulder_seeds, solve3};

/// How far the outward surface normal at the acromion has turned from straight up,
/// degrees. fitroom's definition of the acromion on a surface (docs/contracts.md,
/// contract 3's `shoulder_width_mm`), the same rule the realistic bodies' truth uses.
pub const ACROMION_NORMAL_FROM_UP_DEG: f32 = 30.0;
/// The window reaches this far beyond the shoulder joint, outward, mm.
pub const SEARCH_OUT_MM: f32 = 110.0;
/// The window's rows: from this far above the shoulder joint ...
const SEARCH_UP_MM: f32 = 220.0;
/// ... to this far below it, mm.
const SEARCH_DOWN_MM: f32 = 160.0;
/// A column's outline is the top of a run of at least this many body pixels.
pub const MIN_RUN_PX: usize = 3;
/// A reading within this of the shoulder joint's depth is the body's, mm: the shoulder's
/// front lies ≈ 50 mm before the joint, its outline near the joint's depth; the room
/// behind a shopper is farther (a kiosk needs ≥ 0.5 m of floor behind them).
pub const BODY_BAND_MM: f32 = 200.0;
/// Rows from the edge down whose median depth seeds the outline's depth (the band the rim
/// fit reads within) and stands in for it where the fit fails.
const DEPTH_ROWS: std::ops::Range<isize> = 0..4;
/// The quadratic through the outline about the tangent point spans this either side of
/// it, mm.
pub const FIT_HALF_SPAN_MM: f32 = 40.0;
/// Columns of one side's outline, at most.
pub const MAX_COLUMNS: usize = 192;

/// The body's frame in camera coordinates: `up` (unit) is the floor's normal when the
/// frame has one (a tilted camera), else the camera's Y; `forward` (unit) is the optical
/// axis with its `up` component removed, horizontal in the room. The outline is measured
/// in the room's vertical plane across `forward` (the frontal plane, where the truth's
/// envelope lies), not in the image plane: under a camera pitched 20° down the image
/// plane's heights are the room's × cos 20°, and every slope on the outline is
/// flattened with them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct BodyFrame {
    pub(crate) up: [f32; 3],
    pub(crate) forward: [f32; 3],
}

impl BodyFrame {
    /// The frame of `floor`, or a level camera's when there is none or its normal is
    /// unusable.
    pub(crate) fn of(floor: Option<&FloorPlane>) -> Self {
        floor.and_then(Self::of_floor).unwrap_or(BodyFrame {
            up: [0.0, 1.0, 0.0],
            forward: [0.0, 0.0, 1.0],
        })
    }

    /// The frame of `floor`: `None` when its normal is not finite, zero, more than 60°
    /// from the camera's Y, or along the optical axis.
    pub(crate) fn of_floor(floor: &FloorPlane) -> Option<Self> {
        let n = floor.normal;
        let norm = dot(n, n).sqrt();
        if !(norm.is_finite() && norm > 0.0) || n[1] / norm < 0.5 {
            return None;
        }
        let up = n.map(|c| c / norm);
        // The optical axis (0, 0, 1) less its component along `up`.
        let f = [-up[2] * up[0], -up[2] * up[1], 1.0 - up[2] * up[2]];
        let fn_ = dot(f, f).sqrt();
        if fn_ <= 1e-3 {
            return None;
        }
        Some(BodyFrame {
            up,
            forward: f.map(|c| c / fn_),
        })
    }

    /// Across the body, towards the camera's +X side: `up × forward`.
    pub(crate) fn lateral(&self) -> [f32; 3] {
        cross(self.up, self.forward)
    }
}

/// The column of the head's centre: the mean of the middles of the silhouette's top
/// eight rows (the head's crown; no joint involved).
fn head_column(input: &BodyInput<'_>) -> Option<f32> {
    let (top, bottom) = input.depth.row_range()?;
    let (mut sum, mut n) = (0.0f32, 0u32);
    for v in top..(top + 8).min(bottom + 1) {
        if let Some((first, last)) = input.depth.row_extent(v) {
            sum += 0.5 * (first + last) as f32;
            n += 1;
        }
    }
    (n > 0).then(|| sum / n as f32)
}

/// Surface depth of column `u` just below its edge row `v`: the median depth of the body
/// pixels [`DEPTH_ROWS`] below it (raw readings near `z_mm` when the raw frame is at
/// hand, else the optimised depth).
fn surface_depth_mm(input: &BodyInput<'_>, u: isize, v: isize, z_mm: f32) -> Option<f32> {
    let mut found = [0.0f32; DEPTH_ROWS.end as usize];
    let mut n = 0usize;
    for dv in DEPTH_ROWS {
        let d = match input.raw {
            Some(raw) => body_reading_mm(input, &raw, u, v + dv, z_mm).unwrap_or(0.0),
            None => input.depth.depth_mm_at(u, v + dv),
        };
        if d > 0.0 {
            found[n] = d;
            n += 1;
        }
    }
    let found = &mut found[..n];
    found.sort_unstable_by(f32::total_cmp);
    (n >= 3).then(|| found[n / 2])
}

/// The raw frame's depth (in its units, 0 = no reading) and label at `(u, v)`; `None`
/// outside the image.
fn raw_pixel(
    input: &BodyInput<'_>,
    raw: &crate::body_dimensions::RawFrame<'_>,
    u: isize,
    v: isize,
) -> Option<(u16, u8)> {
    let (w, h) = (
        input.intrinsics.width as isize,
        input.intrinsics.height as isize,
    );
    if u < 0 || v < 0 || u >= w || v >= h {
        return None;
    }
    let i = (v * w + u) as usize;
    Some((*raw.depth.get(i)?, raw.labels.get(i).copied().unwrap_or(0)))
}

/// The raw reading at `(u, v)` in mm, if it has one within [`BODY_BAND_MM`] of `z_mm`
/// (the body's, not the room's).
fn body_reading_mm(
    input: &BodyInput<'_>,
    raw: &crate::body_dimensions::RawFrame<'_>,
    u: isize,
    v: isize,
    z_mm: f32,
) -> Option<f32> {
    let (d, _) = raw_pixel(input, raw, u, v)?;
    let d = f32::from(d) * raw.depth_unit_mm;
    (d > 0.0 && (d - z_mm).abs() <= BODY_BAND_MM).then_some(d)
}

/// The outline's depth (module docs, step 2): the raw readings down each column from its
/// edge ([`RIM_ROWS`] rows) fitted by least squares as `z = z_rim − c·√h`, a surface of
/// curvature radius ρ = c²/2 seen grazing at its contour (the outline), `h` the pixel
/// centre's distance below the edge at depth `z0`. The rows just below the edge see the
/// shoulder's front, nearer than its contour by √(2ρh); `z_rim` is the contour's depth,
/// at which the outline's columns are back-projected. `None` without the raw frame,
/// with fewer than 20 readings, or when the fit does not recede.
fn rim_depth_mm(input: &BodyInput<'_>, edges: &[Option<(isize, isize)>], z0: f32) -> Option<f32> {
    let raw = input.raw?;
    let mm_per_row = z0 / input.intrinsics.fy;
    let (mut n, mut sx, mut sxx, mut sy, mut sxy) = (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for &(u, v) in edges.iter().flatten() {
        for k in 0..RIM_ROWS {
            let Some(d) = body_reading_mm(input, &raw, u, v + k, z0) else {
                continue;
            };
            let x = f64::from(((k as f32 + 0.5) * mm_per_row).sqrt());
            let y = f64::from(d);
            n += 1.0;
            sx += x;
            sxx += x * x;
            sy += y;
            sxy += x * y;
        }
    }
    let det = n * sxx - sx * sx;
    if n < 20.0 || det <= 1e-6 * n * sxx {
        return None;
    }
    let c = (sx * sy - n * sxy) / det;
    let z_rim = (sy + c * sx) / n;
    // Convex (the surface recedes below the edge), and the rim not beyond the band.
    (c > 0.0 && (z_rim - f64::from(z0)).abs() <= f64::from(BODY_BAND_MM)).then_some(z_rim as f32)
}

/// Rows down each column the rim fit reads.
const RIM_ROWS: isize = 8;

/// Whether pixel `(u, v)` is the body's (module docs, step 1): by its raw depth reading
/// near `z_mm`, or by its label where it has none; by the optimised depth's subject mask
/// when the raw frame is not at hand.
fn is_body(input: &BodyInput<'_>, u: isize, v: isize, z_mm: f32) -> bool {
    let Some(raw) = input.raw else {
        return input.is_subject(u, v);
    };
    match raw_pixel(input, &raw, u, v) {
        None => false,
        Some((0, label)) => label == raw.subject,
        Some((d, _)) => (f32::from(d) * raw.depth_unit_mm - z_mm).abs() <= BODY_BAND_MM,
    }
}

/// The acromion of one side (camera coordinates, mm): `joint` is that side's tracked
/// shoulder, `outward` +1 when the side lies towards larger columns.
fn acromion(
    input: &BodyInput<'_>,
    joint: [f32; 3],
    head_u: f32,
    outward: f32,
    frame: BodyFrame,
) -> Option<[f32; 3]> {
    let k = input.intrinsics;
    let [ju, jv] = input.pixel(joint).ok()?;
    let z = joint[2];
    let px_per_mm_u = k.fx / z;
    let px_per_mm_v = k.fy / z;
    // The window: half-way from the head's column to the joint's, out to SEARCH_OUT_MM
    // beyond the joint.
    let inner = head_u + 0.5 * (ju - head_u);
    let outer = ju + outward * SEARCH_OUT_MM * px_per_mm_u;
    let (u_first, u_last) = if outward > 0.0 {
        (inner.ceil() as isize, outer.floor() as isize)
    } else {
        (outer.ceil() as isize, inner.floor() as isize)
    };
    let v_top = (jv - SEARCH_UP_MM * px_per_mm_v).floor().max(0.0) as isize;
    let v_bottom = (jv + SEARCH_DOWN_MM * px_per_mm_v).ceil() as isize;
    // Outward: across the body, towards the side.
    let out = frame.lateral().map(|c| outward * c);

    // The outline's edge rows, outward order (None: no outline in that column).
    let mut edges = [None::<(isize, isize)>; MAX_COLUMNS];
    let mut column_depths = [0.0f32; MAX_COLUMNS];
    let mut depths = 0usize;
    let columns = (u_last - u_first + 1).max(0) as usize;
    let n = columns.min(MAX_COLUMNS);
    for (i, slot) in edges.iter_mut().enumerate().take(n) {
        let u = if outward > 0.0 {
            u_first + i as isize
        } else {
            u_last - i as isize
        };
        let mut v = v_top;
        while v <= v_bottom {
            if (0..MIN_RUN_PX as isize).all(|dv| is_body(input, u, v + dv, z)) {
                break;
            }
            v += 1;
        }
        // A run from the window's top is a head or an arm over the shoulder, not the
        // shoulder's outline.
        if v > v_top && v <= v_bottom {
            *slot = Some((u, v));
            if let Some(d) = surface_depth_mm(input, u, v, z) {
                column_depths[depths] = d;
                depths += 1;
            }
        }
    }
    // One depth for the whole outline: the median of the columns' surface depths (an
    // edge pixel's own depth is the sensor's least reliable, and the outline of a
    // shoulder lies within a few cm of one depth).
    if depths < 5 {
        return None;
    }
    let column_depths = &mut column_depths[..depths];
    column_depths.sort_unstable_by(f32::total_cmp);
    let z = column_depths[depths / 2];
    // The outline lies on the occluding contour, behind the surface just below it: first
    // the whole window's, then the acromion's own neighbourhood's (the trapezius' ridge
    // lies farther back than the deltoid's front, and a column back-projected at a depth
    // Δz off its own moves sideways by x·Δz/z: 1 mm per 15 mm at the shoulder's 200 mm
    // from the optical axis and 3 m).
    let z_window = rim_depth_mm(input, &edges[..n], z).unwrap_or(z);
    let column_mm = f64::from(z_window / k.fx);
    let at_depth =
        |z_rim: f32, fitted: &[Option<(isize, isize)>], outline: &mut [Option<[f32; 3]>]| {
            // The room's vertical plane across `forward` through the fitted edges' mean
            // pixel at the rim's depth (not the joint's: under a pitched camera a point 50 mm
            // lower at the same camera depth lies 17 mm farther along `forward`); each
            // column's top edge where its ray meets that plane.
            let (mut su, mut sv, mut count) = (0.0f32, 0.0f32, 0.0f32);
            for &(u, v) in fitted.iter().flatten() {
                su += u as f32;
                sv += v as f32;
                count += 1.0;
            }
            let (mu, mv) = if count > 0.0 {
                (su / count, sv / count)
            } else {
                (ju, jv)
            };
            let plane = dot(k.point_in_camera(mu, mv, z_rim), frame.forward);
            for (point, edge) in outline.iter_mut().zip(&edges).take(n) {
                *point = edge.and_then(|(u, v)| {
                    let ray = k.point_in_camera(u as f32, v as f32 - 0.5, 1.0);
                    let along = dot(ray, frame.forward);
                    (along > 0.0).then(|| ray.map(|c| c * plane / along))
                });
            }
        };
    let mut outline = [None::<[f32; 3]>; MAX_COLUMNS];
    at_depth(z_window, &edges[..n], &mut outline[..n]);
    let first = refine(&outline[..n], out, frame, column_mm)?;
    let near = |o: f64| (o - first.o).abs() <= f64::from(FIT_HALF_SPAN_MM);
    let mut local = [None::<(isize, isize)>; MAX_COLUMNS];
    for ((slot, edge), point) in local.iter_mut().zip(&edges).zip(&outline).take(n) {
        *slot = edge.filter(|_| point.is_some_and(|p| near(f64::from(dot(p, out)))));
    }
    let Some(z_local) = rim_depth_mm(input, &local[..n], z_window) else {
        return Some(first.point);
    };
    at_depth(z_local, &local[..n], &mut outline[..n]);
    refine(&outline[..n], out, frame, column_mm).map(|found| found.point)
}

/// Least-squares `h = a·o² + b·o + c` through `points` (out, up), if it is defined.
fn fit_quadratic(points: &[(f64, f64)]) -> Option<(f64, f64, f64)> {
    if points.len() < 5 {
        return None;
    }
    // Centred on the mean `o` for conditioning.
    let mean = points.iter().map(|p| p.0).sum::<f64>() / points.len() as f64;
    let mut m = [[0.0f64; 3]; 3];
    let mut r = [0.0f64; 3];
    for &(o, h) in points {
        let x = o - mean;
        let basis = [x * x, x, 1.0];
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] += basis[i] * basis[j];
            }
            r[i] += basis[i] * h;
        }
    }
    let [a, b, c] = solve3(&m, &r)?;
    // Back to `o` itself: a(o − m)² + b(o − m) + c.
    Some((a, b - 2.0 * a * mean, a * mean * mean - b * mean + c))
}

/// The acromion on `outline`: where the outline, smoothed by quadratics fitted over
/// [`FIT_HALF_SPAN_MM`] either side, has the rule's slope while it bends outward and
/// down (convex). Each column's own fit says whether its slope passes the rule's near it
/// (within the middle half of the fit's span); of those crossings the one a line at the rule's
/// slope touches from above-outside is kept (a crossing at the neck's foot bends the
/// other way and is never one), then re-fitted about its own point until it stays put.
/// One column's edge is quantised to a pixel (5 mm at 3 m), so the tangent point of the
/// raw outline wanders over the flat stretch of a gently rounded shoulder; the fitted
/// curve's does not. `None` when no column crosses, or the point lies at the window's
/// ends (a T-pose's arm continues the shoulder's line).
fn refine(
    outline: &[Option<[f32; 3]>],
    out: [f32; 3],
    frame: BodyFrame,
    column_mm: f64,
) -> Option<Found> {
    let up = frame.up;
    let coordinates = |p: &[f32; 3]| (f64::from(dot(*p, out)), f64::from(dot(*p, up)));
    let rule = f64::from(ACROMION_NORMAL_FROM_UP_DEG.to_radians());
    let slope = -rule.tan();
    let valid = || outline.iter().flatten().map(coordinates);
    let lo = valid().map(|p| p.0).fold(f64::INFINITY, f64::min);
    let hi = valid().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max);
    // The slope point of the quadratic through the outline within the span about `centre`.
    let slope_point = |centre: f64| -> Option<(f64, f64)> {
        let mut points = [(0.0f64, 0.0f64); MAX_COLUMNS];
        let mut n = 0;
        for p in valid() {
            if (p.0 - centre).abs() <= f64::from(FIT_HALF_SPAN_MM) {
                points[n] = p;
                n += 1;
            }
        }
        let (a, b, c) = fit_quadratic(&points[..n])?;
        // Convex: bending down and out.
        if a >= 0.0 {
            return None;
        }
        let o = (slope - b) / (2.0 * a);
        Some((o, a * o * o + b * o + c))
    };
    let (sin, cos) = rule.sin_cos();
    let mut best: Option<(f64, (f64, f64))> = None;
    for (o_i, _) in valid() {
        if let Some((o, h)) = slope_point(o_i)
            && (o - o_i).abs() <= 0.5 * f64::from(FIT_HALF_SPAN_MM)
        {
            let score = o * sin + h * cos;
            if best.is_none_or(|(s, _)| score > s) {
                best = Some((score, (o, h)));
            }
        }
    }
    let (_, mut point) = best?;
    for _ in 0..4 {
        let next = slope_point(point.0)?;
        let done = (next.0 - point.0).abs() < 0.1;
        point = next;
        if done {
            break;
        }
    }
    let (o, h) = point;
    // At the window's ends the turn was not found inside it.
    if o < lo + 2.0 * column_mm || o > hi - 2.0 * column_mm {
        return None;
    }
    // The outline's plane, across `forward`.
    let depth = dot(*outline.iter().flatten().next()?, frame.forward);
    let (of, hf) = (o as f32, h as f32);
    let point = core::array::from_fn(|i| of * out[i] + hf * up[i] + depth * frame.forward[i]);
    Some(Found { o, point })
}

/// An acromion [`refine`] found: its outward coordinate and its point (camera, mm).
struct Found {
    o: f64,
    point: [f32; 3],
}

/// Biacromial width from the surface: the distance between the two acromia. A lost
/// shoulder joint is the other mirrored across the neck (it only has to say where to
/// look); `Err(JointLost)` when that cannot be done, `Err(NoEstimate)` when either side's
/// outline has no turn inside its window.
pub fn surface_shoulder_width(input: &BodyInput<'_>) -> Result<f32, NotMeasuredReason> {
    let (left, right, _) = shoulder_seeds(input)?;
    let [lu, _] = input.pixel(left)?;
    let [ru, _] = input.pixel(right)?;
    let head_u = head_column(input).ok_or(NotMeasuredReason::NoSilhouette)?;
    let frame = BodyFrame::of(input.floor.as_ref());
    let outward = if lu >= ru { 1.0 } else { -1.0 };
    let found = |joint, outward| {
        acromion(input, joint, head_u, outward, frame).ok_or(NotMeasuredReason::NoEstimate)
    };
    let a = found(left, outward)?;
    let b = found(right, -outward)?;
    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    Ok((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt())
}
