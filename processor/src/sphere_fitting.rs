//! Collision spheres: Algorithm 2 and equations 3–5 of the paper (section 3.2.1).
//!
//! One sphere per joint of contract 1, centred on the joint. Its radius is the smallest
//! valid candidate of
//! - r_z = J_z − D(J_u, J_v): how far the joint lies behind the visible surface (eq. 3);
//! - r_u−, r_u+, r_v−, r_v+: from the joint's pixel, step along ±u and ±v until the pixel
//!   leaves the subject; the distance from the joint's (sub-pixel) projection to that
//!   silhouette edge, converted to mm at the joint's depth (eq. 4). A scan that reaches
//!   the image border is discarded (Alg. 2, "stop expanding and discard").
//!
//! A joint that is lost (confidence 0), projects off the image or off the subject, lies
//! in front of the surface, or has every scan discarded gets no sphere this frame, with
//! the [`NoSphereReason`]. Each scan costs O(radius in pixels).
//!
//! [`SphereMethod::SurfaceDistance`] (default) also scans the four diagonals, then bounds
//! the radius by every pixel of the sphere's image footprint: at most the 3-D distance
//! to the nearest visible surface point (the user's pixels, back-projected) and the
//! sideways distance to the nearest pixel outside the silhouette, then by the unseen back
//! of the joint row's cross-section ([`JointAnatomy`]) and, for a hip, by the clearance
//! of the hip joint centre where anatomy puts it in that section;
//! [`SphereMethod::Paper`] is Alg. 2 as written.

use fitroom_shared_types::{
    CameraIntrinsics, JOINT_COUNT, Joint, JointSample, NoSphereReason, RadiusBound, Sphere,
    SphereMeasurement,
};
use serde::{Deserialize, Serialize};

use crate::depth_optimization::OptimizedDepth;

/// How the radius candidates are found.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SphereMethod {
    /// Alg. 2 as written: r_z and the silhouette edges along ±u, ±v at the joint's depth.
    Paper,
    /// Also the 3-D distance from the joint to every visible surface point in the
    /// sphere's image footprint, the nearest silhouette edge in it, and four diagonal scans: a joint off-centre in an elliptic cross-section
    /// (a hip) or inside a limb at 45° (a hand in A-pose) is nearer the surface than any
    /// axis edge, and the paper's sphere would reach outside the body.
    #[default]
    SurfaceDistance,
}

const AXES: [(isize, isize, RadiusBound); 4] = [
    (-1, 0, RadiusBound::MinusU),
    (1, 0, RadiusBound::PlusU),
    (0, -1, RadiusBound::MinusV),
    (0, 1, RadiusBound::PlusV),
];

/// The axes, then the diagonals.
const AXES_AND_DIAGONALS: [(isize, isize, RadiusBound); 8] = [
    (-1, 0, RadiusBound::MinusU),
    (1, 0, RadiusBound::PlusU),
    (0, -1, RadiusBound::MinusV),
    (0, 1, RadiusBound::PlusV),
    (-1, -1, RadiusBound::MinusUMinusV),
    (1, -1, RadiusBound::PlusUMinusV),
    (-1, 1, RadiusBound::MinusUPlusV),
    (1, 1, RadiusBound::PlusUPlusV),
];

/// Fits the sphere of one joint on the optimised depth map.
pub fn fit_sphere(
    depth: &OptimizedDepth,
    intrinsics: &CameraIntrinsics,
    joint: &JointSample,
    method: SphereMethod,
) -> Result<Sphere, NoSphereReason> {
    fit_sphere_with(depth, intrinsics, joint, method, JointAnatomy::default())
}

/// [`fit_sphere`] with what anatomy says of the joint's cross-section ([`JointAnatomy`]:
/// the unseen back's depth per half-breadth, where the joint centre lies across it).
pub fn fit_sphere_with(
    depth: &OptimizedDepth,
    intrinsics: &CameraIntrinsics,
    joint: &JointSample,
    method: SphereMethod,
    anatomy: JointAnatomy,
) -> Result<Sphere, NoSphereReason> {
    if joint.confidence.is_nan() || joint.confidence <= 0.0 {
        return Err(NoSphereReason::JointLost);
    }
    let [_, _, z_mm] = joint.position_mm;
    let [uf, vf] = intrinsics
        .pixel_of(joint.position_mm)
        .ok_or(NoSphereReason::JointOffImage)?;
    let (w, h) = (depth.image_width() as f32, depth.image_height() as f32);
    if !(uf.is_finite() && vf.is_finite())
        || uf < -0.5
        || vf < -0.5
        || uf >= w - 0.5
        || vf >= h - 0.5
    {
        return Err(NoSphereReason::JointOffImage);
    }
    let (u, v) = (uf.round() as isize, vf.round() as isize);
    let surface_mm = depth.depth_mm_at(u, v);
    if surface_mm.is_nan() || surface_mm <= 0.0 {
        return Err(NoSphereReason::JointOffSubject);
    }
    let r_z = z_mm - surface_mm;
    if r_z.is_nan() || r_z <= 0.0 {
        return Err(NoSphereReason::JointInFrontOfSurface);
    }
    let scan = Scan {
        depth,
        intrinsics,
        joint_mm: joint.position_mm,
        uf,
        vf,
        u,
        v,
        surface: method == SphereMethod::SurfaceDistance,
        anatomy,
    };
    let mut best = (RadiusBound::Depth, r_z);
    let mut bounded = false;
    let directions: &[_] = match method {
        SphereMethod::Paper => &AXES,
        SphereMethod::SurfaceDistance => &AXES_AND_DIAGONALS,
    };
    for &(du, dv, bound) in directions {
        if let Some(r) = scan.run(du, dv, best.1) {
            bounded = true;
            if r < best.1 {
                best = (bound, r.max(0.0));
            }
        }
    }
    if !bounded {
        return Err(NoSphereReason::NoValidCandidate);
    }
    if method == SphereMethod::SurfaceDistance {
        best = scan.footprint(best);
        best = scan.back(best);
    }
    Ok(Sphere {
        center_mm: joint.position_mm,
        radius_mm: best.1,
        bound: best.0,
    })
}

struct Scan<'a> {
    depth: &'a OptimizedDepth,
    intrinsics: &'a CameraIntrinsics,
    joint_mm: [f32; 3],
    uf: f32,
    vf: f32,
    u: isize,
    v: isize,
    surface: bool,
    /// What anatomy says of the joint's cross-section ([`joint_anatomy`]).
    anatomy: JointAnatomy,
}

impl Scan<'_> {
    /// Steps from the joint's pixel by `(du, dv)` until the pixel leaves the subject.
    /// Returns the smallest candidate radius this direction gives, or `None` when the
    /// scan reached the image border first (Alg. 2: discarded). With `surface`, the 3-D
    /// distance to each visible surface point crossed is a candidate too, and the scan
    /// stops once the surface lies farther sideways than `best`.
    fn run(&self, du: isize, dv: isize, best: f32) -> Option<f32> {
        let k = self.intrinsics;
        let (wi, hi) = (
            self.depth.image_width() as isize,
            self.depth.image_height() as isize,
        );
        let [jx, jy, jz] = self.joint_mm;
        let mut nearest = f32::INFINITY;
        let mut step = 1isize;
        loop {
            let (pu, pv) = (self.u + du * step, self.v + dv * step);
            if pu < 0 || pv < 0 || pu >= wi || pv >= hi {
                return self.surface.then_some(nearest).filter(|n| n.is_finite());
            }
            let d = self.depth.depth_mm_at(pu, pv);
            if d <= 0.0 {
                // The silhouette edge, half a step back, at the joint's depth.
                let eu = (pu as f32 - 0.5 * du as f32 - self.uf) * jz / k.fx;
                let ev = (pv as f32 - 0.5 * dv as f32 - self.vf) * jz / k.fy;
                return Some(nearest.min((eu * eu + ev * ev).sqrt()));
            }
            if self.surface {
                let [x, y, z] = k.point_in_camera(pu as f32, pv as f32, d);
                let (dx, dy, dz) = (x - jx, y - jy, z - jz);
                let sideways = (dx * dx + dy * dy).sqrt();
                nearest = nearest.min((sideways * sideways + dz * dz).sqrt());
                if sideways > best.min(nearest) {
                    return Some(nearest);
                }
            }
            step += 1;
        }
    }
}

impl Scan<'_> {
    /// Bounds the sphere by every pixel of its image footprint, not only the scan lines:
    /// the radius becomes at most the 3-D distance from the centre to the nearest visible
    /// surface point (any of the user's pixels, back-projected) and the sideways distance,
    /// at the joint's depth, to the nearest pixel outside the silhouette. The footprint is
    /// the sphere's projection seen from its near side (depth `z − r`), so no pixel the
    /// sphere covers is skipped; it shrinks as the radius does. The bound reported is the
    /// direction of the point that bounded it (`Depth` when it lies mostly in front).
    /// O(footprint) with no allocation.
    fn footprint(&self, best: (RadiusBound, f32)) -> (RadiusBound, f32) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (detected just now).
            return unsafe { self.footprint_avx2(best) };
        }
        self.footprint_lanes(best)
    }

    /// [`Self::footprint_lanes`] compiled for AVX2 (eight lanes instead of four; the same
    /// operations, so the same result).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn footprint_avx2(&self, best: (RadiusBound, f32)) -> (RadiusBound, f32) {
        self.footprint_lanes(best)
    }

    /// The footprint's candidates [`FOOTPRINT_LANES`] pixels of a row at a time (a loop
    /// the compiler vectorises), each computed as the scalar definition
    /// [`Self::footprint_offset`] does; the radius is the first strictly smaller one in
    /// raster order, as a pixel-by-pixel scan finds it.
    #[inline(always)]
    fn footprint_lanes(&self, (mut bound, mut radius): (RadiusBound, f32)) -> (RadiusBound, f32) {
        const N: usize = FOOTPRINT_LANES;
        let k = self.intrinsics;
        let (wi, hi) = (
            self.depth.image_width() as isize,
            self.depth.image_height() as isize,
        );
        let [jx, jy, jz] = self.joint_mm;
        // Half a pixel at the joint's depth: an outside pixel's edge lies that much nearer.
        let half_px_mm = 0.5 * jz / k.fx.max(k.fy);
        let near_mm = (jz - radius).max(jz * 0.25);
        let reach_u = (radius * k.fx / near_mm).ceil() as isize + 1;
        let reach_v = (radius * k.fy / near_mm).ceil() as isize + 1;
        let (u0, u1) = ((self.u - reach_u).max(0), (self.u + reach_u).min(wi - 1));
        let (v0, v1) = ((self.v - reach_v).max(0), (self.v + reach_v).min(hi - 1));
        let roi_u0 = self.depth.roi().u0 as isize;
        // Lane offsets as f32: base + lane is (pu + lane) as f32 exactly (< 2^24).
        let lanes: [f32; N] = core::array::from_fn(|i| i as f32);
        let mut winner = None;
        for pv in v0..=v1 {
            let sv = (pv as f32 - self.vf) * jz / k.fy;
            let cy_v = k.cy - pv as f32;
            let row = self.depth.roi_row_mm(pv as usize);
            let mut pu = u0;
            while pu <= u1 {
                let n = ((u1 - pu + 1) as usize).min(N);
                // The depth of pixels pu..pu + n; 0 outside the box (not the subject's).
                let mut d = [0.0f32; N];
                let first = (roi_u0 - pu).clamp(0, n as isize) as usize;
                let start = (pu + first as isize - roi_u0) as usize;
                if let Some(src) = row.get(start..(start + n - first).min(row.len()))
                    && let Some(dst) = d.get_mut(first..first + src.len())
                {
                    dst.copy_from_slice(src);
                }
                let base = pu as f32;
                let mut candidate = [0.0f32; N];
                for ((c, &d), &lane) in candidate.iter_mut().zip(&d).zip(&lanes) {
                    let u = base + lane;
                    // As `point_in_camera(u, v, d)` relative to the centre, and the ray's
                    // offset at the joint's depth (`Self::footprint_offset`).
                    let (dx, dy, dz) = ((u - k.cx) * d / k.fx - jx, cy_v * d / k.fy - jy, d - jz);
                    let su = (u - self.uf) * jz / k.fx;
                    let surface = (dx * dx + dy * dy + dz * dz).sqrt();
                    let outside = ((su * su + sv * sv).sqrt() - half_px_mm).max(0.0);
                    *c = if d > 0.0 { surface } else { outside };
                }
                let candidate = &candidate[..n];
                if candidate.iter().fold(false, |any, &c| any | (c < radius)) {
                    for (i, &c) in candidate.iter().enumerate() {
                        if c < radius {
                            radius = c;
                            winner = Some((pu + i as isize, pv));
                        }
                    }
                }
                pu += N as isize;
            }
        }
        if let Some((pu, pv)) = winner {
            let (_, du, dv, dz) = self.footprint_offset(pu, pv);
            bound = direction_of(du, dv, dz);
        }
        (bound, radius)
    }

    /// The footprint's candidate radius of pixel `(pu, pv)` and the offset whose direction
    /// it reports: for a subject pixel, the 3-D distance from the centre to its surface
    /// point; for any other, the sideways distance at the joint's depth to its ray, less
    /// half a pixel (at least 0).
    fn footprint_offset(&self, pu: isize, pv: isize) -> (f32, f32, f32, f32) {
        let k = self.intrinsics;
        let [jx, jy, jz] = self.joint_mm;
        let half_px_mm = 0.5 * jz / k.fx.max(k.fy);
        // The pixel's ray at the joint's depth, relative to the centre.
        let su = (pu as f32 - self.uf) * jz / k.fx;
        let sv = (pv as f32 - self.vf) * jz / k.fy;
        let d = self.depth.depth_mm_at(pu, pv);
        if d > 0.0 {
            let [x, y, z] = k.point_in_camera(pu as f32, pv as f32, d);
            let (dx, dy, dz) = (x - jx, y - jy, z - jz);
            ((dx * dx + dy * dy + dz * dz).sqrt(), dx, dy, dz)
        } else {
            (
                ((su * su + sv * sv).sqrt() - half_px_mm).max(0.0),
                su,
                sv,
                0.0,
            )
        }
    }
}

/// Pixels of a footprint row whose candidates are computed together.
const FOOTPRINT_LANES: usize = 16;

/// Points of the back's half-ellipse tried for the nearest back surface point.
const BACK_SAMPLES: usize = 33;

/// The part of the cross-section's half-width whose front depth the back is fitted to
/// (nearer the silhouette edge, the depth is the edge's bleed and its steep slope).
const BACK_FIT_SPAN: f32 = 0.8;

impl Scan<'_> {
    /// Bounds the sphere by the surface the sensor does not see: the body's cross-section
    /// through the joint's image row is taken as an ellipse whose width is the
    /// silhouette's and whose front is the visible depth profile of that row; its depth
    /// semi-axis and centre are fitted to that profile by least squares
    /// (z = z_c − b·√(1 − t²), t the offset across the row over the half-width), and the
    /// radius becomes at most the distance from the centre to the fitted back half. A
    /// tracker's joint reported deeper than it is would otherwise get a sphere through
    /// the back (r_z grows, the unseen back comes nearer). Leaves the sphere as it is when
    /// the row reaches the image border or the fit is not credible (fewer than five
    /// points, a depth semi-axis not within (0, 2 × half-width]). O(row width).
    fn back(&self, (bound, radius): (RadiusBound, f32)) -> (RadiusBound, f32) {
        let k = self.intrinsics;
        let wi = self.depth.image_width() as isize;
        // The row is the joint's own (its pixel's), so the back is at the joint's height.
        let [jx, _, jz] = self.joint_mm;
        let edge = |du: isize| -> Option<isize> {
            let mut pu = self.u;
            loop {
                let next = pu + du;
                if next < 0 || next >= wi {
                    return None;
                }
                if self.depth.depth_mm_at(next, self.v) <= 0.0 {
                    return Some(pu);
                }
                pu = next;
            }
        };
        let (Some(left), Some(right)) = (edge(-1), edge(1)) else {
            return (bound, radius);
        };
        let v = self.v as f32;
        // The section for its edges back-projected at `edge_z` (`None`: each at its own
        // reading): `(x_c, a, z_c, b)`.
        let section = |edge_z: Option<f32>| -> Option<(f32, f32, f32, f32)> {
            let x_of = |pu: isize, side: f32| {
                let z = edge_z.unwrap_or_else(|| self.depth.depth_mm_at(pu, self.v));
                k.point_in_camera(pu as f32 + 0.5 * side, v, z)[0]
            };
            let (x_left, x_right) = (x_of(left, -1.0), x_of(right, 1.0));
            let (xc, a) = (0.5 * (x_left + x_right), 0.5 * (x_right - x_left));
            if a.is_nan() || a <= 0.0 {
                return None;
            }
            // Least squares for (z_c, b) in z = z_c − b·s, s = √(1 − t²).
            let (mut n, mut sum_s, mut sum_ss, mut sum_z, mut sum_sz) =
                (0.0f32, 0.0, 0.0, 0.0, 0.0);
            for pu in left..=right {
                let d = self.depth.depth_mm_at(pu, self.v);
                let [x, _, z] = k.point_in_camera(pu as f32, v, d);
                let t = (x - xc) / a;
                if t.abs() > BACK_FIT_SPAN {
                    continue;
                }
                let s = (1.0 - t * t).sqrt();
                n += 1.0;
                sum_s += s;
                sum_ss += s * s;
                sum_z += z;
                sum_sz += s * z;
            }
            if n < 5.0 {
                return None;
            }
            let (zc, b) = if let Some(ratio) = self.anatomy.depth_per_breadth {
                // b from anatomy; z_c by least squares: the mean of z + b·s.
                let b = ratio * a;
                ((sum_z + b * sum_s) / n, b)
            } else {
                let det = n * sum_ss - sum_s * sum_s;
                if det.is_nan() || det.abs() <= f32::EPSILON * n * sum_ss {
                    return None;
                }
                // Normal equations of [1, −s]·(z_c, b) = z.
                (
                    (sum_ss * sum_z - sum_s * sum_sz) / det,
                    (sum_s * sum_z - n * sum_sz) / det,
                )
            };
            (b > 0.0 && b <= 2.0 * a && zc.is_finite()).then_some((xc, a, zc, b))
        };
        // With anatomy's depth per breadth, the silhouette's edges are taken on the
        // section's rim, at its centre's depth: first back-projected at the joint's
        // (inside the section), then at the fitted centre's, never at the edge pixel's
        // own reading, the steepest, most often mixed or flying reading of the row (one
        // on the wall behind made a torso's half-width 22 mm too wide, its back 30 mm too
        // deep, through b = ratio × a). The two-parameter fit, whose centre is
        // ill-conditioned, keeps the edges' own readings.
        let fitted = if self.anatomy.depth_per_breadth.is_some() {
            section(Some(jz)).and_then(|(_, _, z_first, _)| section(Some(z_first)))
        } else {
            section(None)
        };
        let Some((xc, a, zc, b)) = fitted else {
            return (bound, radius);
        };
        let (x_left, x_right) = (xc - a, xc + a);
        let (mut bound, mut radius) = (bound, radius);
        for i in 0..BACK_SAMPLES {
            let theta = std::f32::consts::PI * i as f32 / (BACK_SAMPLES - 1) as f32;
            let (dx, dz) = (xc + a * theta.cos() - jx, zc + b * theta.sin() - jz);
            let distance = (dx * dx + dz * dz).sqrt();
            if distance < radius {
                radius = distance;
                bound = direction_of(dx, 0.0, dz);
            }
        }
        if let Some(centre) = self.anatomy.centre {
            let [px, _, _] = centre.partner_mm;
            let (side, partner_side) = (jx - xc, px - xc);
            // The row is the section through both joints of the pair (the pelvis, not
            // one thigh): the partner lies in it, on the other side of its midline.
            if px >= x_left && px <= x_right && side * partner_side < 0.0 {
                let x = xc + side.signum() * centre.from_midline_per_half_breadth * a;
                let (dx, dz, distance) = nearest_on_ellipse(a, b, x - xc, 0.0);
                if distance < radius {
                    radius = distance;
                    bound = direction_of(dx, 0.0, dz);
                }
            }
        }
        (bound, radius)
    }
}

/// The point of the ellipse (x / a)² + (z / b)² = 1 nearest `(x, z)` (centre-relative),
/// as its offset from `(x, z)` and its distance: the nearest of 64 points round it, then
/// refined by a ternary search between its neighbours (the distance is unimodal there).
fn nearest_on_ellipse(a: f32, b: f32, x: f32, z: f32) -> (f32, f32, f32) {
    const STEPS: usize = 64;
    let step = std::f32::consts::TAU / STEPS as f32;
    let offset = |theta: f32| (a * theta.cos() - x, b * theta.sin() - z);
    let squared = |theta: f32| {
        let (dx, dz) = offset(theta);
        dx * dx + dz * dz
    };
    let best = (0..STEPS)
        .map(|i| i as f32 * step)
        .min_by(|&p, &q| squared(p).total_cmp(&squared(q)))
        .unwrap_or(0.0);
    let (mut lo, mut hi) = (best - step, best + step);
    for _ in 0..24 {
        let (m1, m2) = (lo + (hi - lo) / 3.0, hi - (hi - lo) / 3.0);
        if squared(m1) <= squared(m2) {
            hi = m2;
        } else {
            lo = m1;
        }
    }
    let theta = 0.5 * (lo + hi);
    let (dx, dz) = offset(theta);
    (dx, dz, squared(theta).sqrt())
}

/// The [`RadiusBound`] whose direction is nearest an offset `(du, dv, dz)` from the centre.
fn direction_of(du: f32, dv: f32, dz: f32) -> RadiusBound {
    let sideways = (du * du + dv * dv).sqrt();
    if dz.abs() > sideways {
        return RadiusBound::Depth;
    }
    // Octant of the image-plane direction, 0 = +u, counter-clockwise in (u, v).
    let octant = ((dv.atan2(du) / std::f32::consts::FRAC_PI_4).round() as i32).rem_euclid(8);
    match octant {
        0 => RadiusBound::PlusU,
        1 => RadiusBound::PlusUPlusV,
        2 => RadiusBound::PlusV,
        3 => RadiusBound::MinusUPlusV,
        4 => RadiusBound::MinusU,
        5 => RadiusBound::MinusUMinusV,
        6 => RadiusBound::MinusV,
        _ => RadiusBound::PlusUMinusV,
    }
}

/// The trunk's depth per breadth at the joints whose image row crosses the trunk, for
/// the back half of the cross-section the sensor does not see (indexed by joint; `None`:
/// fitted to the front profile). The torso joint lies half way between the neck's base
/// and the hips, between the waist and the chest: a person's ratio there is taken as the
/// mean of waistdepth / waistbreadth and chestdepth / chestbreadth; the hip joints lie at
/// the hips' widest: buttockdepth / hipbreadth. The back bounds the radius from above, and
/// nobody's back can be seen, so the ratio is one that holds for nearly every person, not
/// the typical one: each constant is the mean of the women's and the men's 5th
/// percentiles over ANSUR II's fitting half (even rows; torso: women 0.729, men 0.718;
/// hips: 0.589 and 0.630; `processor/tests/proportions_fit.rs` checks them). With the
/// medians (0.8075 and 0.6819) the back lay too far for half the people, and a torso
/// joint the tracker reports behind the trunk's middle got a sphere through the back
/// (baseline: 32 % of the torso spheres crossed the true body at their own centre, 22
/// of 200 by more than 10 mm; with these, 6.5 % and none, for radii 9 mm smaller on
/// average). A fit of depth and centre together to the front profile is ill-conditioned
/// there: over |t| ≤ 0.8 the profile pins z_c − b, not z_c + b (one standing woman's hip
/// row gave b from 86 to 204 mm within one second).
pub const BACK_DEPTH_PER_BREADTH: [Option<f32>; JOINT_COUNT] = {
    let mut r = [None; JOINT_COUNT];
    r[Joint::Torso.index()] = Some(0.6909);
    r[Joint::LeftHip.index()] = Some(0.5821);
    r[Joint::RightHip.index()] = Some(0.5821);
    r
};

/// Where anatomy places a joint centre across its cross-section, for [`JointAnatomy`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AnatomicalCentre {
    /// The centre's distance from the section's midline, per half-breadth.
    pub from_midline_per_half_breadth: f32,
    /// The other joint of the pair (the other hip), as the tracker reports it: the bound
    /// applies only on a row that spans both.
    pub partner_mm: [f32; 3],
}

/// What anatomy says of the body's cross-section through a joint's image row, for what
/// the sensor does not see.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct JointAnatomy {
    /// The depth semi-axis per half-breadth ([`BACK_DEPTH_PER_BREADTH`]); `None`: fitted
    /// to the row's front profile.
    pub depth_per_breadth: Option<f32>,
    /// Where the joint centre lies across the section ([`JOINT_FROM_MIDLINE_PER_HALF_BREADTH`]).
    /// The radius becomes at most the distance from that point to the section's fitted
    /// ellipse: the truth of a sphere is the clearance of the TRUE joint centre, and a
    /// tracker's hip joint displaced towards the pelvis' middle would otherwise get a
    /// sphere as wide as the pelvis allows there, more than the hip's own. A joint the
    /// tracker places nearer the surface than anatomy keeps its own, smaller bound.
    pub centre: Option<AnatomicalCentre>,
}

/// Where anatomy places a joint centre across its image row's cross-section: its
/// distance from the section's midline per half-breadth (indexed by joint; `None`: not
/// bounded by it). The hip joint centres lie half-way between the midline and the hips'
/// lateral surface: Harrington et al. (2007) place them 0.33 × pelvic width + 7.3 mm from
/// the midline; with ANSUR II's `bicristalbreadth` as the pelvic width that is 0.55 (women)
/// and 0.57 (men) of half the `hipbreadth` over the fitting half (medians), and 0.48 and
/// 0.49 with the inter-ASIS width taken as 0.85 × the bicristal breadth (an assumed ratio:
/// Harrington's measure is the inter-ASIS width, which ANSUR does not have); 0.5 lies
/// between (`processor/tests/proportions_fit.rs` recomputes both). The
/// synthetic body places its hip joints at exactly 0.5 (`world::body`), so its
/// experiment cannot show this constant's own error: on a body whose hip centres lie at
/// 0.6, the bound is 0.1 × the half-breadth (≈ 17 mm) too wide and the sphere keeps
/// whatever its other bounds give it.
pub const JOINT_FROM_MIDLINE_PER_HALF_BREADTH: [Option<f32>; JOINT_COUNT] = {
    let mut r = [None; JOINT_COUNT];
    r[Joint::LeftHip.index()] = Some(0.5);
    r[Joint::RightHip.index()] = Some(0.5);
    r
};

/// The other joint of a pair whose cross-section is shared (the hips).
const fn partner_of(joint: Joint) -> Option<Joint> {
    match joint {
        Joint::LeftHip => Some(Joint::RightHip),
        Joint::RightHip => Some(Joint::LeftHip),
        _ => None,
    }
}

/// The [`JointAnatomy`] of `joint` among the tracker's `joints` (its partner must be
/// tracked for the centre to count).
pub fn joint_anatomy(joint: Joint, joints: &[JointSample; JOINT_COUNT]) -> JointAnatomy {
    let centre = JOINT_FROM_MIDLINE_PER_HALF_BREADTH[joint.index()]
        .zip(partner_of(joint))
        .map(|(f, partner)| (f, joints[partner.index()]))
        .filter(|(_, partner)| {
            partner.confidence > 0.0 && partner.position_mm.iter().all(|c| c.is_finite())
        })
        .map(|(f, partner)| AnatomicalCentre {
            from_midline_per_half_breadth: f,
            partner_mm: partner.position_mm,
        });
    JointAnatomy {
        depth_per_breadth: BACK_DEPTH_PER_BREADTH[joint.index()],
        centre,
    }
}

/// Fits every joint's sphere into `out` (indexed by joint).
pub fn fit_spheres(
    depth: &OptimizedDepth,
    intrinsics: &CameraIntrinsics,
    joints: &[JointSample; JOINT_COUNT],
    method: SphereMethod,
    out: &mut [SphereMeasurement; JOINT_COUNT],
) {
    for ((sample, slot), joint) in joints.iter().zip(out.iter_mut()).zip(Joint::ALL) {
        let anatomy = joint_anatomy(joint, joints);
        *slot = match fit_sphere_with(depth, intrinsics, sample, method, anatomy) {
            Ok(sphere) => SphereMeasurement::fitted(sphere),
            Err(reason) => SphereMeasurement::missing(sample.position_mm, reason),
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::depth_optimization::tests::TestFrame;

    fn intrinsics(w: u32, h: u32) -> CameraIntrinsics {
        CameraIntrinsics {
            width: w,
            height: h,
            fx: 100.0,
            fy: 100.0,
            cx: 10.0,
            cy: 10.0,
        }
    }

    fn fit_sphere_paper(
        depth: &OptimizedDepth,
        k: &CameraIntrinsics,
        joint: &JointSample,
    ) -> Result<Sphere, NoSphereReason> {
        let paper = fit_sphere(depth, k, joint, SphereMethod::Paper);
        // On flat boxes the surface-distance method can only be tighter.
        let surface = fit_sphere(depth, k, joint, SphereMethod::SurfaceDistance);
        match (&paper, &surface) {
            (Ok(p), Ok(s)) => assert!(s.radius_mm <= p.radius_mm + 1e-4, "{p:?} {s:?}"),
            // A surface-distance scan may end on the distance bound before the border.
            (Ok(_), Err(_)) => panic!("{paper:?} {surface:?}"),
            _ => {}
        }
        paper
    }

    fn joint_at(k: &CameraIntrinsics, u: f32, v: f32, z: f32) -> JointSample {
        JointSample {
            position_mm: k.point_in_camera(u, v, z),
            confidence: 1.0,
        }
    }

    /// The footprint bound as first written: pixel by pixel in raster order.
    fn footprint_by_pixel(
        scan: &Scan<'_>,
        (mut bound, mut radius): (RadiusBound, f32),
    ) -> (RadiusBound, f32) {
        let k = scan.intrinsics;
        let (wi, hi) = (
            scan.depth.image_width() as isize,
            scan.depth.image_height() as isize,
        );
        let [jx, jy, jz] = scan.joint_mm;
        let half_px_mm = 0.5 * jz / k.fx.max(k.fy);
        let near_mm = (jz - radius).max(jz * 0.25);
        let reach_u = (radius * k.fx / near_mm).ceil() as isize + 1;
        let reach_v = (radius * k.fy / near_mm).ceil() as isize + 1;
        let (u0, u1) = ((scan.u - reach_u).max(0), (scan.u + reach_u).min(wi - 1));
        let (v0, v1) = ((scan.v - reach_v).max(0), (scan.v + reach_v).min(hi - 1));
        for pv in v0..=v1 {
            for pu in u0..=u1 {
                let su = (pu as f32 - scan.uf) * jz / k.fx;
                let sv = (pv as f32 - scan.vf) * jz / k.fy;
                let d = scan.depth.depth_mm_at(pu, pv);
                let (candidate, du, dv, dz) = if d > 0.0 {
                    let [x, y, z] = k.point_in_camera(pu as f32, pv as f32, d);
                    let (dx, dy, dz) = (x - jx, y - jy, z - jz);
                    ((dx * dx + dy * dy + dz * dz).sqrt(), dx, dy, dz)
                } else {
                    (
                        ((su * su + sv * sv).sqrt() - half_px_mm).max(0.0),
                        su,
                        sv,
                        0.0,
                    )
                };
                if candidate < radius {
                    radius = candidate;
                    bound = direction_of(du, dv, dz);
                }
            }
        }
        (bound, radius)
    }

    #[test]
    fn footprint_equals_the_pixel_by_pixel_scan() {
        // A filtered, ragged blob with holes, off-centre in a 97 × 61 image, so footprints
        // cross the box's and the image's edges and rows of every length occur.
        let (w, h) = (97, 61);
        let mut frame = TestFrame::new(w, h);
        let mut seed = 3u32;
        for v in 5..50 {
            for u in (20 + v % 5)..(80 - v % 7) {
                seed = seed.wrapping_mul(1_103_515_245).wrapping_add(12345);
                if (seed >> 27) != 0 {
                    frame.rect(u, u, v, v, 1500 + (seed >> 20) as u16 % 400);
                }
            }
        }
        let depth = frame.unfiltered();
        let k = CameraIntrinsics {
            width: w as u32,
            height: h as u32,
            fx: 91.0,
            fy: 93.5,
            cx: 47.3,
            cy: 30.1,
        };
        let mut checked = 0;
        // Joints on a grid over the whole image (the box's edges among them), at depths
        // in front of, inside and behind the blob, with small to huge starting radii.
        let grid = (0..24)
            .flat_map(|i| (0..15).map(move |j| (0.3 + 4.1 * i as f32, 0.6 + 4.1 * j as f32)));
        for (u, v) in grid {
            for z in [1400.0, 1600.0, 1750.0, 2300.0] {
                for radius in [5.0, 40.0, 130.0, 700.0] {
                    let joint = joint_at(&k, u, v, z);
                    let [uf, vf] = k.pixel_of(joint.position_mm).unwrap();
                    let scan = Scan {
                        depth: &depth,
                        intrinsics: &k,
                        joint_mm: joint.position_mm,
                        uf,
                        vf,
                        u: uf.round() as isize,
                        v: vf.round() as isize,
                        surface: true,
                        anatomy: JointAnatomy::default(),
                    };
                    let start = (RadiusBound::Depth, radius);
                    let expected = footprint_by_pixel(&scan, start);
                    for got in [scan.footprint(start), scan.footprint_lanes(start)] {
                        assert_eq!(got.0, expected.0, "({u}, {v}, {z}) r {radius}");
                        assert_eq!(
                            got.1.to_bits(),
                            expected.1.to_bits(),
                            "({u}, {v}, {z}) r {radius}"
                        );
                    }
                    checked += usize::from(expected.1 < radius);
                }
            }
        }
        // Most of them were bounded by the footprint, not left as they came.
        assert!(checked > 2000, "{checked}");
    }

    #[test]
    fn single_joint_on_a_box_takes_the_nearest_edge_in_mm() {
        // 9 × 5 box at 1000 mm; joint at its centre pixel, 50 mm behind the surface.
        let mut frame = TestFrame::new(21, 21);
        frame.rect(6, 14, 8, 12, 1000);
        let depth = frame.unfiltered();
        let k = intrinsics(21, 21);
        let sphere = fit_sphere_paper(&depth, &k, &joint_at(&k, 10.0, 10.0, 1050.0)).unwrap();
        // ±v: the edge is 2.5 px away, at the joint's depth 1050 mm / 100 px.
        assert!((sphere.radius_mm - 26.25).abs() < 1e-3, "{sphere:?}");
        assert_eq!(sphere.bound, RadiusBound::MinusV);
        // Deeper inside a wide box, r_z bounds it.
        let sphere = fit_sphere_paper(&depth, &k, &joint_at(&k, 10.0, 10.0, 1010.0)).unwrap();
        assert!((sphere.radius_mm - 10.0).abs() < 1e-3);
        assert_eq!(sphere.bound, RadiusBound::Depth);
    }

    #[test]
    fn scans_reaching_the_border_are_discarded() {
        let mut frame = TestFrame::new(21, 21);
        frame.rect(0, 14, 0, 20, 1000); // touches the left, top and bottom borders
        let depth = frame.unfiltered();
        let k = intrinsics(21, 21);
        let sphere = fit_sphere_paper(&depth, &k, &joint_at(&k, 10.0, 10.0, 1200.0)).unwrap();
        assert_eq!(sphere.bound, RadiusBound::PlusU);
        assert!((sphere.radius_mm - 4.5 * 12.0).abs() < 1e-3);

        let mut full = TestFrame::new(21, 21);
        full.rect(0, 20, 0, 20, 1000);
        assert_eq!(
            fit_sphere_paper(&full.unfiltered(), &k, &joint_at(&k, 10.0, 10.0, 1200.0)),
            Err(NoSphereReason::NoValidCandidate)
        );
    }

    #[test]
    fn joints_lost_off_image_off_subject_or_in_front_get_no_sphere() {
        let mut frame = TestFrame::new(21, 21);
        frame.rect(6, 14, 8, 12, 1000);
        let depth = frame.unfiltered();
        let k = intrinsics(21, 21);
        let mut lost = joint_at(&k, 10.0, 10.0, 1050.0);
        lost.confidence = 0.0;
        assert_eq!(
            fit_sphere_paper(&depth, &k, &lost),
            Err(NoSphereReason::JointLost)
        );
        assert_eq!(
            fit_sphere_paper(&depth, &k, &joint_at(&k, -3.0, 10.0, 1050.0)),
            Err(NoSphereReason::JointOffImage)
        );
        assert_eq!(
            fit_sphere_paper(&depth, &k, &joint_at(&k, 2.0, 2.0, 1050.0)),
            Err(NoSphereReason::JointOffSubject)
        );
        assert_eq!(
            fit_sphere_paper(&depth, &k, &joint_at(&k, 10.0, 10.0, 950.0)),
            Err(NoSphereReason::JointInFrontOfSurface)
        );
        let behind_camera = JointSample {
            position_mm: [0.0, 0.0, -5.0],
            confidence: 1.0,
        };
        assert_eq!(
            fit_sphere_paper(&depth, &k, &behind_camera),
            Err(NoSphereReason::JointOffImage)
        );
    }

    /// A 41×41 camera, 100 px focal length, centred: 10 mm a pixel at 1 m.
    fn camera_41() -> CameraIntrinsics {
        CameraIntrinsics {
            width: 41,
            height: 41,
            fx: 100.0,
            fy: 100.0,
            cx: 20.0,
            cy: 20.0,
        }
    }

    #[test]
    fn surface_points_off_the_scan_lines_bound_the_sphere() {
        // A box at 1000 mm, the joint 200 mm behind it; one pixel 6 px right and 3 px
        // down (on no axis or diagonal) lies 100 mm deeper, nearer the joint.
        let mut frame = TestFrame::new(41, 41);
        frame.rect(3, 37, 3, 37, 1000);
        frame.depth[23 * 41 + 26] = 1100;
        let depth = frame.unfiltered();
        let k = camera_41();
        let joint = joint_at(&k, 20.0, 20.0, 1200.0);
        // The scan lines alone (the paper's) see only the 200 mm of r_z.
        let paper = fit_sphere(&depth, &k, &joint, SphereMethod::Paper).unwrap();
        assert!((paper.radius_mm - 200.0).abs() < 1e-3, "{paper:?}");
        // The footprint finds the point (66, 33, −100) mm from the centre.
        let expected = (66.0f32 * 66.0 + 33.0 * 33.0 + 100.0 * 100.0).sqrt();
        let s = fit_sphere(&depth, &k, &joint, SphereMethod::SurfaceDistance).unwrap();
        assert!((s.radius_mm - expected).abs() < 1e-2, "{s:?} {expected}");
        assert_eq!(s.bound, RadiusBound::Depth);
    }

    #[test]
    fn a_notch_in_the_silhouette_off_the_scan_lines_bounds_the_sphere() {
        // A box with a notch cut from its right edge, 5..=7 px below the joint's row and
        // reaching 4 px right of it: the +u+v diagonal meets it only farther out.
        let mut frame = TestFrame::new(41, 41);
        frame.rect(5, 35, 5, 35, 1000);
        for v in 25..=27 {
            for u in 24..=35 {
                frame.depth[v * 41 + u] = 0;
                frame.labels[v * 41 + u] = 0;
            }
        }
        let depth = frame.unfiltered();
        let k = camera_41();
        let joint = joint_at(&k, 20.0, 20.0, 1200.0);
        let paper = fit_sphere(&depth, &k, &joint, SphereMethod::Paper).unwrap();
        // The nearest notch pixel is (24, 25): 4 px right, 5 px down; its edge half a
        // pixel nearer, at the joint's depth (12 mm a pixel).
        let expected = ((4.0f32 * 4.0 + 5.0 * 5.0).sqrt() - 0.5) * 12.0;
        let s = fit_sphere(&depth, &k, &joint, SphereMethod::SurfaceDistance).unwrap();
        assert!(paper.radius_mm > expected + 10.0, "{paper:?}");
        assert!((s.radius_mm - expected).abs() < 1e-2, "{s:?} {expected}");
        assert_eq!(s.bound, RadiusBound::PlusUPlusV);
    }

    /// A vertical elliptic cylinder seen from the front, ray-cast into a 61 × 41 frame
    /// (f = 100 px, centre (30, 20)): semi-axes 200 mm across and 100 mm deep, centre
    /// 1100 mm deep, so its back is at 1200 mm; `noise_mm` is added to each reading.
    fn elliptic_cylinder(noise_mm: impl FnMut() -> f64) -> (OptimizedDepth, CameraIntrinsics) {
        let (frame, k) = elliptic_cylinder_frame(noise_mm);
        (frame.unfiltered(), k)
    }

    /// [`elliptic_cylinder`]'s frame before optimisation.
    fn elliptic_cylinder_frame(mut noise_mm: impl FnMut() -> f64) -> (TestFrame, CameraIntrinsics) {
        let (w, h) = (61usize, 41usize);
        let (a, b, zc) = (200.0f64, 100.0f64, 1100.0f64);
        let mut frame = TestFrame::new(w, h);
        for v in 5..=35 {
            for u in 0..w {
                // The ray x = m·z against (x / a)² + ((z − z_c) / b)² = 1, nearer root.
                let m = (u as f64 - 30.0) / 100.0;
                let (qa, qb, qc) = (
                    m * m / (a * a) + 1.0 / (b * b),
                    -2.0 * zc / (b * b),
                    zc * zc / (b * b) - 1.0,
                );
                let disc = qb * qb - 4.0 * qa * qc;
                if disc < 0.0 {
                    continue;
                }
                let z = (-qb - disc.sqrt()) / (2.0 * qa) + noise_mm();
                frame.depth[v * w + u] = z.round() as u16;
                frame.labels[v * w + u] = 1;
            }
        }
        let k = CameraIntrinsics {
            width: w as u32,
            height: h as u32,
            fx: 100.0,
            fy: 100.0,
            cx: 30.0,
            cy: 20.0,
        };
        (frame, k)
    }

    #[test]
    fn a_joint_reported_behind_the_middle_gets_a_sphere_inside_the_unseen_back() {
        // The joint is reported 50 mm behind the cylinder's centre: r_z is 150 mm, the
        // back 50 mm away.
        let (depth, k) = elliptic_cylinder(|| 0.0);
        let joint = joint_at(&k, 30.0, 20.0, 1150.0);
        let paper = fit_sphere(&depth, &k, &joint, SphereMethod::Paper).unwrap();
        assert!((paper.radius_mm - 150.0).abs() < 1.0, "{paper:?}");
        let s = fit_sphere(&depth, &k, &joint, SphereMethod::SurfaceDistance).unwrap();
        // The fitted back is an ellipse through projected pixels, not the exact one.
        assert!((s.radius_mm - 50.0).abs() < 6.0, "{s:?}");
        assert_eq!(s.bound, RadiusBound::Depth);
        // A joint at the centre keeps the front as its bound: the back is as far.
        let centred = joint_at(&k, 30.0, 20.0, 1100.0);
        let s = fit_sphere(&depth, &k, &centred, SphereMethod::SurfaceDistance).unwrap();
        assert!((s.radius_mm - 100.0).abs() < 6.0, "{s:?}");
    }

    #[test]
    fn an_anatomical_depth_per_breadth_keeps_the_unseen_back_in_place_under_depth_noise() {
        // The cylinder read with ±8 mm of deterministic noise per pixel, a joint 50 mm
        // behind its centre. With the cross-section's depth per breadth given (0.5), only
        // the centre depth is fitted and the back stays within a few mm of where it is,
        // for every noise pattern (the two-parameter fit missed it by 19 mm for one).
        for seed in 1..=10u64 {
            let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15);
            let (depth, k) = elliptic_cylinder(|| {
                state = state
                    .wrapping_mul(6_364_136_223_846_793_005)
                    .wrapping_add(1_442_695_040_888_963_407);
                ((state >> 33) as f64 / f64::from(1u32 << 31) - 0.5) * 16.0
            });
            let joint = joint_at(&k, 30.0, 20.0, 1150.0);
            let anatomy = JointAnatomy {
                depth_per_breadth: Some(0.5),
                centre: None,
            };
            let s = fit_sphere_with(&depth, &k, &joint, SphereMethod::SurfaceDistance, anatomy)
                .unwrap();
            assert!((s.radius_mm - 50.0).abs() < 8.0, "seed {seed}: {s:?}");
        }
    }

    #[test]
    fn a_flying_reading_at_the_section_s_edge_does_not_push_the_unseen_back_away() {
        // The cylinder's edge pixels of the joint's row read the wall behind (3 m), as a
        // mixed reading at a silhouette edge may. The half-width was back-projected at
        // the edge pixel's own reading: 200 mm became ~540, b = ratio × a with it, and
        // the back lay so far that the sphere kept r_z (150 mm) through the real back.
        let (mut frame, k) = elliptic_cylinder_frame(|| 0.0);
        let w = k.width as usize;
        let row = 20 * w;
        let first = (0..w).find(|&u| frame.labels[row + u] == 1).unwrap();
        let last = (0..w).rev().find(|&u| frame.labels[row + u] == 1).unwrap();
        frame.depth[row + first] = 3000;
        frame.depth[row + last] = 3000;
        let depth = frame.unfiltered();
        let joint = joint_at(&k, 30.0, 20.0, 1150.0);
        let anatomy = JointAnatomy {
            depth_per_breadth: Some(0.5),
            centre: None,
        };
        let s =
            fit_sphere_with(&depth, &k, &joint, SphereMethod::SurfaceDistance, anatomy).unwrap();
        assert!((s.radius_mm - 50.0).abs() < 8.0, "{s:?}");
    }

    #[test]
    fn a_hip_joint_reported_towards_the_midline_gets_the_anatomical_centre_s_clearance() {
        // The elliptic cylinder as a pelvis: half-breadth 200 mm, depth semi-axis 100 mm
        // (given, 0.5), so the hip joint centres lie 100 mm either side of its middle and
        // are 81.6 mm from its surface (nearest at cos θ = 2/3). The tracker reports the
        // left hip 40 mm towards the middle, where the surface is 93.8 mm away.
        let (depth, k) = elliptic_cylinder(|| 0.0);
        let at = |x_mm: f32| JointSample {
            position_mm: [x_mm, 0.0, 1100.0],
            confidence: 1.0,
        };
        let fit = |joint: &JointSample, anatomy: JointAnatomy| {
            let anatomy = JointAnatomy {
                depth_per_breadth: Some(0.5),
                ..anatomy
            };
            fit_sphere_with(&depth, &k, joint, SphereMethod::SurfaceDistance, anatomy).unwrap()
        };
        let with_partner = |partner: JointSample| {
            let mut joints = [JointSample::default(); JOINT_COUNT];
            joints[Joint::RightHip.index()] = partner;
            joint_anatomy(Joint::LeftHip, &joints)
        };
        let joint = at(60.0);
        let own = fit(&joint, JointAnatomy::default());
        assert!((own.radius_mm - 93.8).abs() < 5.0, "{own:?}");
        let hip = with_partner(at(-100.0));
        assert!(hip.centre.is_some());
        let s = fit(&joint, hip);
        assert!((s.radius_mm - 81.6).abs() < 4.0, "{s:?}");
        // The sphere stays centred on the tracker's joint.
        assert_eq!(s.center_mm, joint.position_mm);
        // A lost partner, or one off the row's section, leaves the joint its own bounds.
        for partner in [JointSample::default(), at(-400.0)] {
            let s = fit(&joint, with_partner(partner));
            let (got, expected) = (s.radius_mm.to_bits(), own.radius_mm.to_bits());
            assert_eq!(got, expected, "{partner:?}");
        }
        // A hip the tracker places nearer the surface than anatomy keeps its own radius.
        let lateral = at(140.0);
        let (with, without) = (fit(&lateral, hip), fit(&lateral, JointAnatomy::default()));
        assert_eq!(with.radius_mm.to_bits(), without.radius_mm.to_bits());
    }

    #[test]
    fn the_distance_to_an_ellipse_s_nearest_point_is_found_to_a_micrometre() {
        // From the centre of a 200 × 100 ellipse: the minor axis' end, 100 away.
        let (_, _, d) = nearest_on_ellipse(200.0, 100.0, 0.0, 0.0);
        assert!((d - 100.0).abs() < 1e-3, "{d}");
        // From (100, 0): cos θ = 2/3, distance √(40000 / 9 + 10000 · 5 / 9) = 81.65.
        let (dx, dz, d) = nearest_on_ellipse(200.0, 100.0, 100.0, 0.0);
        assert!((d - 81.6497).abs() < 1e-3, "{d}");
        assert!((dx - (200.0 * 2.0 / 3.0 - 100.0)).abs() < 0.5, "{dx}");
        assert!(dz.abs() > 70.0, "{dz}");
        // From outside, beyond the major axis' end: the end itself.
        let (_, _, d) = nearest_on_ellipse(200.0, 100.0, 250.0, 0.0);
        assert!((d - 50.0).abs() < 1e-3, "{d}");
    }

    #[test]
    fn fit_spheres_records_a_reason_for_every_missing_joint() {
        let mut frame = TestFrame::new(21, 21);
        frame.rect(6, 14, 8, 12, 1000);
        let k = intrinsics(21, 21);
        let mut joints = [JointSample::default(); JOINT_COUNT];
        joints[0] = joint_at(&k, 10.0, 10.0, 1050.0);
        let mut out = [SphereMeasurement::default(); JOINT_COUNT];
        fit_spheres(
            &frame.unfiltered(),
            &k,
            &joints,
            SphereMethod::Paper,
            &mut out,
        );
        assert!(out[0].get().is_ok());
        for s in &out[1..] {
            assert_eq!(s.get(), Err(NoSphereReason::JointLost));
        }
    }
}
