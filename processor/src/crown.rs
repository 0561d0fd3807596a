//! The top of the head (the vertex, ISO 7250-1's stature landmark) over a floor plane,
//! from the head's surface: the silhouette's apex gives the ray that grazes the crown,
//! the head's own depth readings say how far along that ray the crown is.
//!
//! A camera below or above the head never sees the vertex itself: the highest image
//! row of the head is a ray tangent to the crown at a point in front of the vertex (a
//! camera below) or behind it (above). Where along the ray that point lies sets the
//! height (by the ray's slope: 0.2 mm per mm of depth for a camera 1 m up and a head
//! 1.6 m up at 3 m), so it must come from the head, not from the tracker's head joint,
//! whose depth inside the head is the tracker's convention (NiTE's, the Kinect SDK's
//! and a learned model's differ by centimetres: 20 mm of joint depth was 4 mm of
//! height when the joint was taken for the crown's centre).
//!
//! The crown is seen in the rows just below the apex, each a slice through the top of
//! the skull whose visible front is a half-ellipse between the row's two silhouette
//! edges: depth `z(x) = z_rim − b·√(1 − (x/a)²)` across the row (`a` the row's half
//! width in the image, measured from its edges; `b` its front-to-rim depth). The
//! slices' rims (where each is widest: the points whose rays graze the head, its
//! contour generator) lie, near the apex, in the plane through the tangent point
//! perpendicular to the apex ray (exactly so for a sphere), so one least-squares fit
//! over the rows gives the tangent point's depth. The vertex is above the tangent point
//! by `ρ·(1 − cos θ)`, `θ` the ray's slope from the floor and `ρ` the crown's radius
//! front to back: the silhouette apex's own curvature (side to side) times
//! `CROWN_SAGITTAL_PER_CORONAL`. Nothing here is fitted to a body model; the tracker's
//! head joint only says which columns and rows are the head.

use fitroom_shared_types::{CameraIntrinsics, FloorPlane, NotMeasuredReason};

use crate::body_dimensions::{BodyInput, RawFrame};
use crate::floor::{cross, depth_sigma_mm, dot};

/// Pixels whose depth lies within this of the head joint's are the head's (the head is
/// ≈ 200 mm deep; a reading farther away is the room behind it).
pub(crate) const HEAD_DEPTH_BAND_MM: f32 = 250.0;
/// The crown's columns either side of the head joint over which the top edge is fitted:
/// ±40 mm, about half the head's half-breadth, where the contour is still near its apex.
const CROWN_HALF_SPAN_MM: f32 = 40.0;
/// The slices below the apex whose depth profile places the crown's rim: the top 60 mm
/// of the head (a head is 210–250 mm from vertex to chin, ISO 7250-1; the forehead
/// starts ≈ 60–80 mm below the vertex, the ears lower still).
const RIM_SLICE_SPAN_MM: f32 = 60.0;
/// A slice's readings nearer its edges than this share of its half width are left out:
/// at the outline the surface grazes the ray (mixed readings, the steepest slope).
const RIM_INNER_SHARE: f32 = 0.85;
/// Readings, and slices, the rim fit needs to be trusted.
const RIM_MIN_READINGS: usize = 20;
const RIM_MIN_SLICES: usize = 3;
/// The crown's radius front to back over its radius side to side: for an ellipsoidal
/// skull, `(head length / head breadth)²`, whose mean over the fitting half of ANSUR II
/// (even rows) is 1.66 for women and 1.67 for men (SD 0.15).
const CROWN_SAGITTAL_PER_CORONAL: f32 = 1.67;
/// The crown's radius of curvature (side to side) is kept within what a human head has (head breadth
/// 130–170 mm, ISO 7250-1 / ANSUR II; a crown flatter than its breadth's half): a bound
/// against a noisy apex, never reached by a clean one.
const CROWN_RADIUS_RANGE_MM: (f32, f32) = (50.0, 150.0);

/// The silhouette's apex over the crown: its column (`u`, fractional), its upper edge
/// (`v_edge`, fractional row) and, where the edge is convex there, the parabola's
/// curvature in rows per column².
struct Apex {
    u: f32,
    v_edge: f32,
    curvature: Option<f64>,
}

/// The top of the head over a floor plane: `(height of the vertex above the plane,
/// the head's half-height above its joint)` — the second (the head joint's distance from
/// the apex ray) is what the head height measure of Table 1 reads.
///
/// In each column of the crown (±`CROWN_HALF_SPAN_MM` about the head joint) the head's
/// pixels are followed upward from the joint's row, told from the room by their depth
/// (the depth discontinuity, so a label that bleeds onto the wall or misses an edge
/// pixel does not move the edge; an edge pixel with no reading but the subject's label
/// is the head's; a mixed "flying" reading nearer than the wall behind it is too). A
/// parabola through the columns' top edges gives the contour's apex to a fraction of a
/// pixel, and the ray through it grazes the crown. How far along it the crown lies is
/// [`rim_depth_mm`]'s (the head's depth readings); where the head gives too few of them,
/// the head joint is taken for the crown's centre (the ray's distance from it, in the
/// plane of the ray and the floor's normal, is then the head's extent above it).
pub(crate) fn crown_over_floor(
    input: &BodyInput<'_>,
    raw: &RawFrame<'_>,
    floor: &FloorPlane,
    head: [f32; 3],
) -> Result<(f32, f32), NotMeasuredReason> {
    let k = input.intrinsics;
    let (w, h) = (k.width as usize, k.height as usize);
    if raw.depth.len() < w * h || raw.labels.len() < w * h {
        return Err(NotMeasuredReason::NoSilhouette);
    }
    let [hu, hv] = input.pixel(head)?;
    let (u0, v0) = (hu.round(), hv.round());
    if v0 <= 0.0 {
        return Err(NotMeasuredReason::HeadCutOff);
    }
    if u0 < 0.0 || u0 >= w as f32 || v0 >= h as f32 {
        return Err(NotMeasuredReason::NoSilhouette);
    }
    let head_map = HeadMap {
        raw,
        width: w,
        head_depth_mm: head[2],
    };
    let apex = apex(
        &head_map,
        [u0 as usize, v0 as usize],
        (CROWN_HALF_SPAN_MM * k.fx / head[2]).round().max(2.0) as isize,
    )?;
    let ray = [(apex.u - k.cx) / k.fx, (k.cy - apex.v_edge) / k.fy, 1.0];
    let rr = dot(ray, ray);

    // The head joint's distance from the ray, in the plane of the ray and the floor's
    // normal (a joint off to one side of the apex column is not a taller head).
    let t = (0..3).map(|i| ray[i] * head[i]).sum::<f32>() / rr;
    let mut off: [f32; 3] = std::array::from_fn(|i| ray[i] * t - head[i]);
    let side = cross(ray, floor.normal);
    let side_norm = dot(side, side).sqrt();
    if side_norm > 1e-6 {
        let s = dot(off, side) / (side_norm * side_norm);
        off = std::array::from_fn(|i| off[i] - s * side[i]);
    }
    if dot(floor.normal, off) <= 0.0 {
        return Err(NotMeasuredReason::NoSilhouette);
    }
    let half_height = dot(off, off).sqrt();

    let Some(rim) = rim_depth_mm(&head_map, &apex, ray, head[2], k) else {
        return Ok((floor.height_mm(head) + half_height, half_height));
    };
    // The crown's radius side to side: the apex's curvature (rows per column² → mm at
    // the tangent point's depth), or the widest slice's half width when the apex is not
    // convex.
    let radius_mm = apex
        .curvature
        .map_or(rim.widest_half_width_px * rim.z_mm / k.fx, |c| {
            (f64::from(k.fy) * f64::from(rim.z_mm) / (2.0 * c * f64::from(k.fx).powi(2))) as f32
        })
        .clamp(CROWN_RADIUS_RANGE_MM.0, CROWN_RADIUS_RANGE_MM.1);
    let tangent = ray.map(|c| c * rim.z_mm);
    // The crown's normal at the tangent point is perpendicular to the ray, `θ` from the
    // floor's normal; the vertex is where the normal is the floor's.
    let sin_theta = dot(ray, floor.normal) / rr.sqrt();
    let cos_theta = (1.0 - sin_theta * sin_theta).max(0.0).sqrt();
    let radius_mm = CROWN_SAGITTAL_PER_CORONAL * radius_mm;
    let vertex_mm = floor.height_mm(tangent) + radius_mm * (1.0 - cos_theta);
    Ok((vertex_mm, half_height))
}

/// The raw frame's head: which pixels are the head's and their depth.
struct HeadMap<'a> {
    raw: &'a RawFrame<'a>,
    width: usize,
    head_depth_mm: f32,
}

impl HeadMap<'_> {
    fn depth_mm(&self, u: usize, v: usize) -> f32 {
        f32::from(self.raw.depth[v * self.width + u]) * self.raw.depth_unit_mm
    }

    /// Whether pixel `(u, v)` is the head's: a reading near the head joint's depth, or
    /// labelled the subject with no reading, or a flying reading labelled the subject
    /// that lies nearer than the room above it (label bleed onto the room is not).
    fn is_head(&self, u: usize, v: usize) -> bool {
        let d = self.depth_mm(u, v);
        if d > 0.0 && (d - self.head_depth_mm).abs() <= HEAD_DEPTH_BAND_MM {
            return true;
        }
        if self.raw.labels[v * self.width + u] != self.raw.subject {
            return false;
        }
        if d == 0.0 {
            return true;
        }
        v > 0 && {
            let room = self.depth_mm(u, v - 1);
            room > 0.0 && d < room - 3.0 * depth_sigma_mm(room)
        }
    }

    /// A head pixel's depth reading, if it has one near the head joint's depth.
    fn reading_mm(&self, u: usize, v: usize) -> Option<f32> {
        let d = self.depth_mm(u, v);
        (d > 0.0 && (d - self.head_depth_mm).abs() <= HEAD_DEPTH_BAND_MM).then_some(d)
    }
}

/// The apex of the crown's upper edge over columns `±span` of the head joint's pixel.
fn apex(map: &HeadMap<'_>, [u0, v0]: [usize; 2], span: isize) -> Result<Apex, NotMeasuredReason> {
    // Least squares of v_edge = a + b·x + c·x² over the crown's columns.
    let mut sums = [0.0f64; 7]; // Σ1, Σx, Σx², Σx³, Σx⁴, Σy, Σxy (then Σx²y below)
    let mut sxxy = 0.0f64;
    let mut highest = f32::INFINITY;
    for x in -span..=span {
        let u = u0 as isize + x;
        if u < 0 || u as usize >= map.width {
            continue;
        }
        let u = u as usize;
        if !map.is_head(u, v0) {
            continue;
        }
        let mut v = v0;
        while v > 0 && map.is_head(u, v - 1) {
            v -= 1;
        }
        if v == 0 {
            return Err(NotMeasuredReason::HeadCutOff);
        }
        let y = v as f64 - 0.5;
        let xf = x as f64;
        sums[0] += 1.0;
        sums[1] += xf;
        sums[2] += xf * xf;
        sums[3] += xf * xf * xf;
        sums[4] += xf * xf * xf * xf;
        sums[5] += y;
        sums[6] += xf * y;
        sxxy += xf * xf * y;
        highest = highest.min(y as f32);
    }
    if sums[0] < 3.0 {
        return Err(NotMeasuredReason::NoSilhouette);
    }
    let [n, sx, sxx, sxxx, sxxxx, sy, sxy] = sums;
    let m = [[n, sx, sxx], [sx, sxx, sxxx], [sxx, sxxx, sxxxx]];
    let rhs = [sy, sxy, sxxy];
    let det3 = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let det = det3(&m);
    let parabola = (det.abs() > 1e-9)
        .then(|| {
            let mut coef = [0.0f64; 3];
            for (j, c) in coef.iter_mut().enumerate() {
                let mut mj = m;
                for (row, r) in mj.iter_mut().zip(rhs) {
                    row[j] = r;
                }
                *c = det3(&mj) / det;
            }
            let [a, b, c] = coef;
            // A crown is convex (its edge is highest in the middle): c > 0 in rows.
            (c > 1e-6).then(|| {
                let x = (-b / (2.0 * c)).clamp(-(span as f64), span as f64);
                (x as f32, (a + b * x + c * x * x) as f32, c)
            })
        })
        .flatten();
    Ok(match parabola {
        // The parabola may not rise above the highest edge seen by more than a pixel.
        Some((x, v, c)) if v >= highest - 1.0 => Apex {
            u: u0 as f32 + x,
            v_edge: v,
            curvature: Some(c),
        },
        _ => Apex {
            u: u0 as f32,
            v_edge: highest,
            curvature: None,
        },
    })
}

/// The crown's rim as the slices below the apex show it.
#[derive(Clone, Copy, Debug)]
struct Rim {
    /// Depth of the apex ray's tangent point, mm.
    z_mm: f32,
    /// The widest slice's half width, pixels.
    widest_half_width_px: f32,
}

/// At most this many slices enter the fit (60 mm is 58 rows at 1 m for a 960-pixel
/// focal length; more rows are sampled evenly). Kept on the stack: a frame allocates
/// nothing.
const MAX_SLICES: usize = 64;

/// One image row below the apex: its silhouette edges and where its rim lies.
#[derive(Clone, Copy, Debug, Default)]
struct Slice {
    v: usize,
    /// The first and last head pixel of the run through the apex column.
    first: usize,
    last: usize,
    centre: f32,
    half_px: f32,
    /// The slice's rim lies at depth `g·z_T` for a tangent point at depth `z_T`.
    g: f32,
    /// `(n, Σs, Σs², Σz, Σs·z)` of its readings, `s = √(1 − (x/a)²)`.
    sums: [f64; 5],
}

impl Slice {
    /// The readings of the slice's inner part: `(s, z)`.
    fn readings<'a>(&self, map: &'a HeadMap<'a>) -> impl Iterator<Item = (f32, f32)> + 'a {
        let (v, centre, half) = (self.v, self.centre, self.half_px);
        (self.first..=self.last).filter_map(move |u| {
            let x = (u as f32 - centre) / half;
            if x.abs() > RIM_INNER_SHARE {
                return None;
            }
            map.reading_mm(u, v).map(|z| ((1.0 - x * x).sqrt(), z))
        })
    }

    /// The slice's front-to-rim depth `b` for tangent depth `z_t` (eliminated from the
    /// least squares: `b = (g·z_T·Σs − Σsz) / Σs²`).
    fn front_depth_mm(&self, z_t: f32) -> f32 {
        let t = &self.sums;
        if t[2] > 0.0 {
            ((f64::from(self.g * z_t) * t[1] - t[4]) / t[2]) as f32
        } else {
            0.0
        }
    }
}

/// The depth of the apex ray's tangent point (module docs): the half-ellipse profile
/// fitted to the depth readings of the slices from the apex down `RIM_SLICE_SPAN_MM`,
/// each slice's rim on the plane through the tangent point perpendicular to the apex
/// ray and its own front-to-rim depth, by least squares, refitted once without the
/// readings more than 3σ of the sensor's noise from the fit. `None` when the head gives
/// too few readings or the fit is not a head facing the camera.
fn rim_depth_mm(
    map: &HeadMap<'_>,
    apex: &Apex,
    ray: [f32; 3],
    head_depth_mm: f32,
    k: &CameraIntrinsics,
) -> Option<Rim> {
    let height = map.raw.depth.len() / map.width;
    let first_row = (apex.v_edge + 0.5).ceil().max(0.0) as usize + 1;
    let rows = ((RIM_SLICE_SPAN_MM * k.fy / head_depth_mm).round() as usize).max(1);
    let step = rows.div_ceil(MAX_SLICES);
    let rr = dot(ray, ray);
    let u_mid = apex.u.round();
    if u_mid < 0.0 || u_mid as usize >= map.width {
        return None;
    }
    let u_mid = u_mid as usize;

    let mut slices = [Slice::default(); MAX_SLICES];
    let mut count = 0usize;
    let mut widest = 0.0f32;
    for v in (first_row..(first_row + rows).min(height)).step_by(step) {
        if count == MAX_SLICES || !map.is_head(u_mid, v) {
            continue;
        }
        let left = (0..u_mid).rev().find(|&u| !map.is_head(u, v))?;
        let right = (u_mid + 1..map.width).find(|&u| !map.is_head(u, v))?;
        // Pixel edges at left + 0.5 and right − 0.5.
        let centre = 0.5 * (left + right) as f32;
        let half_px = 0.5 * (right - left - 1) as f32;
        if half_px < 3.0 {
            continue;
        }
        widest = widest.max(half_px);
        let along = [(centre - k.cx) / k.fx, (k.cy - v as f32) / k.fy, 1.0];
        let mut slice = Slice {
            v,
            first: left + 1,
            last: right - 1,
            centre,
            half_px,
            g: rr / dot(along, ray),
            sums: [0.0; 5],
        };
        for (s, z) in slice.readings(map) {
            accumulate(&mut slice.sums, s, z);
        }
        if slice.sums[0] > 0.0 {
            slices[count] = slice;
            count += 1;
        }
    }
    let slices = &mut slices[..count];
    let mut z_t = fit_rim(slices)?;
    // Once more without the readings the sensor's noise does not explain.
    let fronts = slices.iter().map(|s| s.front_depth_mm(z_t));
    let mut fits = [(0.0f32, 0.0f32); MAX_SLICES];
    for (fit, (slice, front)) in fits.iter_mut().zip(slices.iter().zip(fronts)) {
        *fit = (slice.g * z_t, front);
    }
    let mut dropped = false;
    for (slice, &(rim, front)) in slices.iter_mut().zip(&fits) {
        let mut sums = [0.0f64; 5];
        for (s, z) in slice.readings(map) {
            if (z - (rim - front * s)).abs() <= 3.0 * depth_sigma_mm(z) {
                accumulate(&mut sums, s, z);
            } else {
                dropped = true;
            }
        }
        slice.sums = sums;
    }
    if dropped {
        z_t = fit_rim(slices)?;
    }
    let n: f64 = slices.iter().map(|s| s.sums[0]).sum();
    let mean_front = slices.iter().map(|s| s.front_depth_mm(z_t)).sum::<f32>() / count as f32;
    // A head facing the camera: its front nearer than its rim; the rim within the head.
    (n >= RIM_MIN_READINGS as f64
        && mean_front > 0.0
        && (z_t - head_depth_mm).abs() <= HEAD_DEPTH_BAND_MM)
        .then_some(Rim {
            z_mm: z_t,
            widest_half_width_px: widest,
        })
}

fn accumulate(sums: &mut [f64; 5], s: f32, z: f32) {
    let (s, z) = (f64::from(s), f64::from(z));
    sums[0] += 1.0;
    sums[1] += s;
    sums[2] += s * s;
    sums[3] += z;
    sums[4] += s * z;
}

/// The tangent point's depth `z_T` minimising `Σ (z − g_r·z_T + b_r·s)²` over the
/// slices' readings, each slice's `b_r` eliminated.
fn fit_rim(slices: &[Slice]) -> Option<f32> {
    let (mut num, mut den, mut n, mut used) = (0.0f64, 0.0f64, 0.0f64, 0usize);
    for slice in slices {
        let t = &slice.sums;
        if t[0] < 2.0 || t[2] <= 0.0 {
            continue;
        }
        // g·(Σz − Σs·Σsz/Σs²) over g²·(n − (Σs)²/Σs²), summed over slices.
        let g = f64::from(slice.g);
        num += g * (t[3] - t[1] * t[4] / t[2]);
        den += g * g * (t[0] - t[1] * t[1] / t[2]);
        n += t[0];
        used += 1;
    }
    if n < RIM_MIN_READINGS as f64 || used < RIM_MIN_SLICES {
        return None;
    }
    // The profile must bend (a flat slice says nothing of where its rim lies).
    (den > 1e-3 * n).then(|| (num / den) as f32)
}
