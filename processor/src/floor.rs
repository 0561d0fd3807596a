//! The floor as a plane in camera coordinates, so that heights are measured along its
//! normal (a tilted camera, feet out of view).
//!
//! When the source reports the floor with the frame (NiTE2's `floor`), that plane is
//! used. Otherwise it is fitted to the background's depth: background pixels (label 0)
//! on a regular grid are back-projected, RANSAC finds the largest plane among those a
//! floor can be — its normal within [`MAX_TILT_DEG`] of the camera's up axis, the camera
//! at least [`MIN_CAMERA_HEIGHT_MM`] above it, every tracked leg joint above it — which
//! rejects the back wall and table tops; then weighted least squares over its inliers
//! refines it. A source that reports only gravity (an IMU) fixes the normal, and RANSAC
//! looks for the plane's height alone.
//!
//! The estimate is kept per session and refined over frames: each frame's inliers of
//! the current plane add to its least-squares sums, so its error shrinks with the
//! frames seen. When a frame's inliers fall below half of what the plane used to
//! collect (the camera moved), the search starts again.
//!
//! Inliers lie within `INLIER_FLOOR_MM` plus three standard deviations of the depth
//! noise projected on the plane's normal, the noise being contract 1's Kinect-class
//! model σ(Z) = 1.425e-3·Z² and its disparity quantisation step 2.85e-3·Z² (Z in m).

use fitroom_shared_types::{
    CameraIntrinsics, FloorPlane, FloorSource, JOINT_COUNT, Joint, JointSample,
};

/// The floor's normal lies within this angle of the camera's up axis (0, 1, 0): a
/// kiosk's sensor is tilted 5–25° down; the back wall's normal is 65° or more away.
pub const MAX_TILT_DEG: f32 = 45.0;
/// The camera's optical centre is at least this far above a floor.
pub const MIN_CAMERA_HEIGHT_MM: f32 = 300.0;
/// Inlier band beyond the depth noise, mm: floors are not flat to the millimetre.
pub const INLIER_FLOOR_MM: f32 = 10.0;
/// A tracked foot or knee may lie this far below the plane (its own error) before the
/// plane is refused as lying above the legs (a table top).
const LEG_BELOW_PLANE_MM: f32 = 60.0;
/// A tracked ankle (the foot joint of contract 1) lies at most this far above a floor
/// the user stands on: the ankle joint is 60–90 mm above the sole, plus the joint's own
/// error ([`LEG_BELOW_PLANE_MM`]). A plane farther below the feet (a level camera that
/// sees no floor fits one to far background) is refused.
const ANKLE_ABOVE_PLANE_MM: f32 = 90.0 + LEG_BELOW_PLANE_MM;
/// Background points sampled per frame, at most (a regular grid).
const MAX_POINTS: usize = 4096;
/// RANSAC hypotheses per search.
const RANSAC_ITERATIONS: u32 = 200;
/// RANSAC scores each hypothesis on this many of the points.
const RANSAC_SCORE_POINTS: usize = 600;
/// Fewest inliers a floor needs.
const MIN_INLIERS: usize = 40;

/// σ of one depth reading along its ray, mm, at depth `z_mm` (contract 1's Kinect-class
/// noise and quantisation: 1.425e-3·Z² and a step of 2.85e-3·Z², Z in m).
pub(crate) fn depth_sigma_mm(z_mm: f32) -> f32 {
    let z_m2 = (z_mm * 1e-3) * (z_mm * 1e-3);
    let noise = 1.425 * z_m2;
    let step = 2.85 * z_m2;
    (noise * noise + step * step / 12.0).sqrt()
}

/// A background point and the σ of its distance from a plane of normal ≈ up.
#[derive(Clone, Copy, Debug, Default)]
struct Point {
    p: [f32; 3],
    /// σ along the ray, mm (projected on the normal when used).
    sigma_mm: f32,
    /// Index of the background point one grid row above, or `NONE` (not background).
    above: u32,
}

const NONE: u32 = u32::MAX;

pub(crate) fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub(crate) fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// Plane `n · p + d = 0`, `n` a unit vector pointing up (`n_y > 0`): `n · p + d` is the
/// height of `p`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Plane {
    n: [f32; 3],
    d: f32,
}

impl Plane {
    fn height(&self, p: [f32; 3]) -> f32 {
        dot(self.n, p) + self.d
    }

    fn to_floor(self) -> Option<FloorPlane> {
        FloorPlane::new(self.n.map(|c| -c * self.d), self.n)
    }

    /// The tolerance of `point` against this plane: the noise along its ray projected
    /// on the normal, three σ, plus the flatness band.
    fn tolerance(&self, point: &Point) -> f32 {
        let len = dot(point.p, point.p).sqrt().max(1.0);
        let along = (dot(self.n, point.p) / len).abs();
        INLIER_FLOOR_MM + 3.0 * point.sigma_mm * along
    }
}

/// Weighted least-squares sums of the plane in inverse depth: `1/Z = α·s + β·t + γ`,
/// where `(s, t) = (X/Z, Y/Z)` is the pixel's ray. A plane through the camera's frame
/// not through its centre is exactly linear there, and the ray is exact: only the depth
/// reading is noisy, so the noise is all in the left side and least squares is not
/// biased by it. (A fit of the height over X–Z takes the noisy Z as exact and flattens
/// a tilted floor seen at a grazing angle: errors in a regressor attenuate its slope.)
/// Each point is weighted by 1/σ² of its inverse depth, σ_Z / Z².
#[derive(Clone, Copy, Debug, Default)]
struct Sums {
    /// Σw·[s, t, 1]ᵀ[s, t, 1] (upper triangle: ss, st, s, tt, t, 1).
    m: [f64; 6],
    /// Σw·(1/Z)·[s, t, 1].
    r: [f64; 3],
    points: usize,
}

impl Sums {
    /// Adds the point `p` (camera frame, mm) whose depth reading has σ `sigma_mm`.
    fn add(&mut self, p: [f32; 3], sigma_mm: f32) {
        let (x, y, z) = (f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
        if z.is_nan() || z <= 0.0 {
            return;
        }
        let (s, t, q) = (x / z, y / z, 1.0 / z);
        // σ of 1/Z is σ_Z / Z²; the weight is its inverse square (in m⁻² units of
        // 1/Z, so that the sums stay near 1).
        let sigma_q = f64::from(sigma_mm.max(0.1)) / (z * z) * 1e3;
        let w = 1.0 / (sigma_q * sigma_q);
        self.m[0] += w * s * s;
        self.m[1] += w * s * t;
        self.m[2] += w * s;
        self.m[3] += w * t * t;
        self.m[4] += w * t;
        self.m[5] += w;
        self.r[0] += w * q * s;
        self.r[1] += w * q * t;
        self.r[2] += w * q;
        self.points += 1;
    }

    fn merge(&mut self, other: &Sums) {
        for (a, b) in self.m.iter_mut().zip(other.m) {
            *a += b;
        }
        for (a, b) in self.r.iter_mut().zip(other.r) {
            *a += b;
        }
        self.points += other.points;
    }

    /// Solves the 3×3 normal equations (Cramer's rule); the plane or `None` when
    /// singular.
    fn solve(&self) -> Option<Plane> {
        let [ss, st, s, tt, t, one] = self.m;
        let m = [[ss, st, s], [st, tt, t], [s, t, one]];
        let det3 = |m: &[[f64; 3]; 3]| {
            m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
                - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
                + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
        };
        let det = det3(&m);
        if !det.is_finite() || det.abs() < 1e-12 * (ss * tt * one).abs().max(1e-300) {
            return None;
        }
        let mut coef = [0.0f64; 3];
        for (k, c) in coef.iter_mut().enumerate() {
            let mut mk = m;
            for (row, r) in mk.iter_mut().zip(self.r) {
                row[k] = r;
            }
            *c = det3(&mk) / det;
        }
        // 1/Z = (α, β, γ)·(s, t, 1) is (α, β, γ)·p = 1: the plane n·p + d = 0 with
        // n = −(α, β, γ)/|·| (up: the floor lies below the camera, β < 0) and d = 1/|·|.
        let [a, b, c] = coef;
        let norm = (a * a + b * b + c * c).sqrt();
        let plane = Plane {
            n: [(-a / norm) as f32, (-b / norm) as f32, (-c / norm) as f32],
            d: (1.0 / norm) as f32,
        };
        (plane.n.iter().all(|v| v.is_finite()) && plane.d.is_finite() && plane.n[1] > 0.0)
            .then_some(plane)
    }
}

/// What the floor is fitted to in one frame.
#[derive(Clone, Copy, Debug)]
pub struct FloorInput<'a> {
    pub intrinsics: &'a CameraIntrinsics,
    /// Row-major depth in units of `depth_unit_mm`; 0 = no reading.
    pub depth: &'a [u16],
    /// The middleware's user map; only label 0 (nobody) is background.
    pub labels: &'a [u8],
    pub depth_unit_mm: f32,
    pub joints: &'a [JointSample; JOINT_COUNT],
    /// The floor the source reported with the frame, if any.
    pub reported: Option<FloorPlane>,
    /// The source's upward direction (gravity), if any.
    pub reported_up: Option<[f32; 3]>,
    /// The installation's camera, for when no floor is in view.
    pub installed: Option<InstalledCamera>,
}

/// The camera as installed (`installed-camera-height-mm`, `installed-camera-tilt-deg`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InstalledCamera {
    /// The optical centre's height above the floor, mm.
    pub height_mm: f32,
    /// Tilt down from level, degrees; `None`: only a source's gravity gives the normal.
    pub tilt_deg: Option<f32>,
}

impl InstalledCamera {
    /// The floor `height_mm` below the camera along `up` (the source's gravity), else
    /// along the up direction of the tilt: a camera pitched down by θ sees the room's up
    /// as (0, cos θ, −sin θ). `None` without either.
    #[must_use]
    pub fn floor(&self, up: Option<[f32; 3]>) -> Option<FloorPlane> {
        let n = up.or_else(|| {
            let (s, c) = self.tilt_deg?.to_radians().sin_cos();
            Some([0.0, c, -s])
        })?;
        FloorPlane::new(n.map(|c| -c * self.height_mm), n)
    }
}

/// The per-session floor estimate (see the module docs). Reuses its buffers: after the
/// first frame it allocates nothing.
#[derive(Clone, Debug, Default)]
pub struct FloorEstimator {
    plane: Option<Plane>,
    /// Sums of every inlier the current plane collected, frame after frame.
    sums: Sums,
    /// Frames that refined the current plane.
    frames: u32,
    points: Vec<Point>,
    /// Per grid column: the index of that column's point in the previous grid row.
    previous_row: Vec<u32>,
    /// Per point: its tolerance against the plane being summed, and whether it lies
    /// within it (scratch of `inlier_sums`).
    near: Vec<(f32, bool)>,
    rng: u64,
    /// The intrinsics the estimate belongs to; other intrinsics start again.
    intrinsics: Option<CameraIntrinsics>,
}

impl FloorEstimator {
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Forgets the plane (a new session, a moved camera).
    pub fn reset(&mut self) {
        self.plane = None;
        self.sums = Sums::default();
        self.frames = 0;
    }

    /// Frames that have refined the current estimate.
    #[must_use]
    pub fn frames(&self) -> u32 {
        self.frames
    }

    /// The floor for this frame and where it came from: the reported plane, else the
    /// estimate refined by this frame's background, else the installed camera's floor;
    /// `None` when no floor is in view, none was seen before and no installation is
    /// configured.
    pub fn update(&mut self, input: &FloorInput<'_>) -> Option<(FloorPlane, FloorSource)> {
        self.update_from_view(input).or_else(|| {
            let floor = input.installed?.floor(input.reported_up)?;
            Some((floor, FloorSource::Installed))
        })
    }

    /// [`Self::update`] from the reported plane or the background alone.
    fn update_from_view(&mut self, input: &FloorInput<'_>) -> Option<(FloorPlane, FloorSource)> {
        if let Some(floor) = input.reported {
            return Some((floor, FloorSource::Recording));
        }
        if self.intrinsics != Some(*input.intrinsics) {
            self.reset();
            self.intrinsics = Some(*input.intrinsics);
        }
        self.sample(input);
        let up = input.reported_up;
        let current = self.plane;
        let refined = current.and_then(|plane| {
            let (frame_sums, inliers) = self.inlier_sums(&plane, input.joints, up);
            let usual = self.sums.points / self.frames.max(1) as usize;
            (inliers >= MIN_INLIERS && 2 * inliers >= usual).then_some(frame_sums)
        });
        match refined {
            Some(frame_sums) => {
                self.sums.merge(&frame_sums);
                self.frames += 1;
            }
            None => {
                self.reset();
                let plane = self.search(input.joints, up)?;
                let (sums, inliers) = self.inlier_sums(&plane, input.joints, up);
                if inliers < MIN_INLIERS {
                    return None;
                }
                self.sums = sums;
                self.frames = 1;
                self.plane = Some(plane);
            }
        }
        let plane = match up {
            // The normal is the sensor's; only the height is refined: the weighted
            // mean of the inliers' offsets.
            Some(n) if self.sums.m[5] > 0.0 => Plane {
                n,
                d: (self.sums.r[2] / self.sums.m[5]) as f32,
            },
            Some(_) => return None,
            None => self
                .sums
                .solve()
                .filter(|p| self.acceptable(p, input.joints))?,
        };
        self.plane = Some(plane);
        let source = if up.is_some() {
            FloorSource::RecordingGravity
        } else {
            FloorSource::Estimated
        };
        Some((plane.to_floor()?, source))
    }

    /// Background points of a regular grid of the frame (at most `MAX_POINTS`).
    fn sample(&mut self, input: &FloorInput<'_>) {
        self.points.clear();
        let k = input.intrinsics;
        let (w, h) = (k.width as usize, k.height as usize);
        if input.depth.len() < w * h || input.labels.len() < w * h {
            return;
        }
        let stride = ((w * h) as f32 / MAX_POINTS as f32).sqrt().ceil().max(1.0) as usize;
        self.previous_row.clear();
        self.previous_row.resize(w.div_ceil(stride), NONE);
        for v in (stride / 2..h).step_by(stride) {
            for (column, u) in (stride / 2..w).step_by(stride).enumerate() {
                let i = v * w + u;
                let d = input.depth[i];
                let above = self.previous_row[column];
                if d == 0 || input.labels[i] != 0 {
                    self.previous_row[column] = NONE;
                    continue;
                }
                let z = f32::from(d) * input.depth_unit_mm;
                self.previous_row[column] = self.points.len() as u32;
                self.points.push(Point {
                    p: k.point_in_camera(u as f32, v as f32, z),
                    sigma_mm: depth_sigma_mm(z),
                    above,
                });
            }
        }
    }

    /// True when `plane` can be the floor: near-level for the camera, below it, below
    /// the tracked legs, and no farther below the tracked ankles than an ankle stands.
    fn acceptable(&self, plane: &Plane, joints: &[JointSample; JOINT_COUNT]) -> bool {
        if plane.n[1] < MAX_TILT_DEG.to_radians().cos() || plane.d < MIN_CAMERA_HEIGHT_MM {
            return false;
        }
        let feet_on_it = [Joint::LeftFoot, Joint::RightFoot]
            .iter()
            .map(|j| &joints[j.index()])
            .filter(|j| j.is_tracked())
            .all(|j| plane.height(j.position_mm) <= ANKLE_ABOVE_PLANE_MM);
        feet_on_it
            && [
                Joint::LeftFoot,
                Joint::RightFoot,
                Joint::LeftKnee,
                Joint::RightKnee,
            ]
            .iter()
            .map(|j| &joints[j.index()])
            .filter(|j| j.is_tracked())
            .all(|j| plane.height(j.position_mm) > -LEG_BELOW_PLANE_MM)
    }

    /// Sums of this frame's inliers of `plane` (weighted by 1/σ² along the normal), and
    /// their number. Each point's tolerance is computed once: whether a point is near
    /// the plane is recorded for all of them first, then an inlier is a near point whose
    /// point above is near too ([`Self::is_inlier`]).
    fn inlier_sums(
        &mut self,
        plane: &Plane,
        joints: &[JointSample; JOINT_COUNT],
        up: Option<[f32; 3]>,
    ) -> (Sums, usize) {
        let mut sums = Sums::default();
        if !self.acceptable(plane, joints) {
            return (sums, 0);
        }
        self.near.clear();
        self.near.extend(self.points.iter().map(|p| {
            let tol = plane.tolerance(p);
            (tol, plane.height(p.p).abs() <= tol)
        }));
        let mut offsets = (0.0f64, 0.0f64);
        for (point, &(tol, near)) in self.points.iter().zip(&self.near) {
            let above_near = self
                .near
                .get(point.above as usize)
                .is_none_or(|&(_, near)| near);
            if near && above_near {
                let s = (tol - INLIER_FLOOR_MM) / 3.0 + 1.0;
                let w = 1.0 / (s * s);
                sums.add(point.p, point.sigma_mm);
                offsets.0 += f64::from(w) * f64::from(-dot(plane.n, point.p));
                offsets.1 += f64::from(w);
            }
        }
        if up.is_some() && offsets.1 > 0.0 {
            // With a fixed normal the "sums" carry the height alone: keep it in `r[2]`
            // / `m[5]` (the weighted mean of the offsets).
            sums.r[2] = offsets.0;
            sums.m[5] = offsets.1;
        }
        let n = sums.points;
        (sums, n)
    }

    /// Within the tolerance, and so is the background point above it in the image, if
    /// there is one: a point of another surface that meets the floor (the wall's
    /// foot, a cabinet's base) lies within the band only where the surface continues
    /// upward out of it, so its neighbour above gives it away.
    fn is_inlier(&self, plane: &Plane, point: &Point) -> bool {
        let near = |p: &Point| plane.height(p.p).abs() <= plane.tolerance(p);
        near(point) && self.points.get(point.above as usize).is_none_or(near)
    }

    fn next_index(&mut self, n: usize) -> usize {
        // xorshift64*: deterministic, so the same frames give the same floor.
        let mut x = self.rng;
        if x == 0 {
            x = 0x9E37_79B9_7F4A_7C15;
        }
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.rng = x;
        (x.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 33) as usize % n.max(1)
    }

    /// RANSAC: the acceptable plane with the most inliers among hypotheses from three
    /// points (or one, along a given normal), scored on a subset of the points.
    fn search(
        &mut self,
        joints: &[JointSample; JOINT_COUNT],
        up: Option<[f32; 3]>,
    ) -> Option<Plane> {
        let n = self.points.len();
        if n < MIN_INLIERS {
            return None;
        }
        let score_step = (n / RANSAC_SCORE_POINTS).max(1);
        let mut best: Option<(usize, Plane)> = None;
        for _ in 0..RANSAC_ITERATIONS {
            let plane = match up {
                Some(normal) => {
                    let i = self.next_index(n);
                    let p = self.points[i].p;
                    Plane {
                        n: normal,
                        d: -dot(normal, p),
                    }
                }
                None => {
                    // Local sampling: the second and third points from the image rows
                    // near the first (the points are in row order), so that a floor
                    // seen in a narrow band of rows is still drawn whole.
                    let i = self.next_index(n);
                    let reach = (n / 8).max(3);
                    let near = |s: &mut Self| {
                        let offset = s.next_index(2 * reach + 1);
                        (i + offset).saturating_sub(reach).min(n - 1)
                    };
                    let (j, l) = (near(self), near(self));
                    let (a, b, c) = (self.points[i].p, self.points[j].p, self.points[l].p);
                    let mut normal = cross(sub(b, a), sub(c, a));
                    let len = dot(normal, normal).sqrt();
                    if len.is_nan() || len <= 1e-3 {
                        continue;
                    }
                    if normal[1] < 0.0 {
                        normal = normal.map(|v| -v);
                    }
                    let normal = normal.map(|v| v / len);
                    Plane {
                        n: normal,
                        d: -dot(normal, a),
                    }
                }
            };
            if !self.acceptable(&plane, joints) {
                continue;
            }
            let score = self
                .points
                .iter()
                .step_by(score_step)
                .filter(|p| self.is_inlier(&plane, p))
                .count();
            if best.is_none_or(|(s, _)| score > s) {
                best = Some((score, plane));
            }
        }
        let (_, plane) = best?;
        if up.is_some() {
            return Some(plane);
        }
        // Least squares over the best hypothesis' inliers, twice (the inliers of the
        // refined plane the second time).
        let mut plane = plane;
        for _ in 0..2 {
            let (sums, inliers) = self.inlier_sums(&plane, joints, None);
            if inliers < MIN_INLIERS {
                return None;
            }
            plane = sums.solve().filter(|p| self.acceptable(p, joints))?;
        }
        Some(plane)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fitroom_shared_types::SensorPreset;

    /// A level room: floor `h` below the camera, wall `wall` ahead, tilted `tilt_deg`
    /// down; depth per row (the planes are perpendicular to the camera's Y–Z plane).
    fn room(h: f32, tilt_deg: f32, wall: f32) -> (CameraIntrinsics, Vec<u16>) {
        let k = SensorPreset::KinectV1.intrinsics();
        let (s, c) = tilt_deg.to_radians().sin_cos();
        let mut depth = vec![0u16; k.pixel_count()];
        for v in 0..k.height as usize {
            let dy = (k.cy - v as f32) / k.fy;
            let pos = |t: f32| if t > 0.0 { t } else { f32::INFINITY };
            let z = pos(h / (s - dy * c)).min(pos(wall / (dy * s + c)));
            for u in 0..k.width as usize {
                depth[v * k.width as usize + u] = z.round().min(65535.0) as u16;
            }
        }
        (k, depth)
    }

    /// What the estimator gets from a frame of `depth` (mm) with no reported floor.
    fn in_view<'a>(
        k: &'a CameraIntrinsics,
        depth: &'a [u16],
        labels: &'a [u8],
        joints: &'a [JointSample; JOINT_COUNT],
    ) -> FloorInput<'a> {
        FloorInput {
            intrinsics: k,
            depth,
            labels,
            depth_unit_mm: 1.0,
            joints,
            reported: None,
            reported_up: None,
            installed: None,
        }
    }

    fn estimate(depth: &[u16], k: &CameraIntrinsics) -> FloorPlane {
        let labels = vec![0u8; depth.len()];
        let joints = [JointSample::default(); JOINT_COUNT];
        let mut e = FloorEstimator::new();
        let input = in_view(k, depth, &labels, &joints);
        let (floor, source) = e.update(&input).unwrap();
        assert_eq!(source, FloorSource::Estimated);
        let (floor2, _) = e.update(&input).unwrap();
        assert_eq!(e.frames(), 2, "the second frame refines the same plane");
        assert!(dot(floor.normal, floor2.normal) > 0.9999);
        floor2
    }

    #[test]
    fn inlier_sums_sum_exactly_the_points_is_inlier_accepts() {
        // A tilted room with a cabinet whose base meets the floor: points near the plane
        // whose neighbour above is not (the cabinet's foot) must be left out.
        let (k, mut depth) = room(1500.0, 15.0, 3200.0);
        let w = k.width as usize;
        for v in 300..440 {
            for u in 80..200 {
                depth[v * w + u] = 2600;
            }
        }
        let labels = vec![0u8; depth.len()];
        let joints = [JointSample::default(); JOINT_COUNT];
        let mut e = FloorEstimator::new();
        e.update(&in_view(&k, &depth, &labels, &joints)).unwrap();
        let refined = e.plane.unwrap();
        // The refined plane, and ones tilted off it (fewer, different inliers).
        for tilt in [0.0f32, 0.002, -0.004] {
            let n = [refined.n[0], refined.n[1], refined.n[2] + tilt];
            let len = dot(n, n).sqrt();
            let plane = Plane {
                n: n.map(|c| c / len),
                d: refined.d,
            };
            let (sums, inliers) = e.inlier_sums(&plane, &joints, None);
            let mut expected = Sums::default();
            for point in &e.points {
                if e.is_inlier(&plane, point) {
                    expected.add(point.p, point.sigma_mm);
                }
            }
            assert!(
                inliers > MIN_INLIERS && inliers < e.points.len(),
                "{tilt}: {inliers} of {}",
                e.points.len()
            );
            assert_eq!(inliers, expected.points);
            assert_eq!(sums.m.map(f64::to_bits), expected.m.map(f64::to_bits));
            assert_eq!(sums.r.map(f64::to_bits), expected.r.map(f64::to_bits));
        }
    }

    #[test]
    fn finds_the_floor_of_a_tilted_camera_and_not_the_wall() {
        for (h, tilt) in [
            (1000.0, 0.0),
            (1600.0, 10.0),
            (1900.0, 20.0),
            (1200.0, 25.0),
        ] {
            let (k, depth) = room(h, tilt, 3500.0);
            let floor = estimate(&depth, &k);
            let (s, c) = tilt.to_radians().sin_cos();
            let expected = [0.0, c, -s];
            let angle = dot(floor.normal, expected)
                .clamp(-1.0, 1.0)
                .acos()
                .to_degrees();
            assert!(
                angle < 1.0,
                "{h} {tilt}: normal {:?} off by {angle}°",
                floor.normal
            );
            // What heights need: the plane where a shopper stands, 2–3.5 m ahead, and
            // 2 m above it, within a few mm.
            for ahead in [2000.0f32, 2500.0, 3000.0] {
                for up in [0.0f32, 2000.0] {
                    let room = [0.0, up - h, ahead];
                    let p = [
                        room[0],
                        c * room[1] + s * room[2],
                        -s * room[1] + c * room[2],
                    ];
                    let got = floor.height_mm(p);
                    assert!(
                        (got - up).abs() < 3.0,
                        "{h} {tilt}: {got} mm for {up} mm at {ahead} mm ({floor:?})"
                    );
                }
            }
        }
    }

    #[test]
    fn depth_noise_does_not_flatten_the_tilt_of_a_far_narrow_floor() {
        // 1.9 m up, 5° down, the wall 4.5 m ahead: the floor is seen only from 3.3 m to
        // the wall, at a grazing angle. Each reading carries contract 1's Kinect-class
        // noise along its ray (σ = 1.425e-3·Z², Z in m; deterministic draws) over 30
        // frames. A least-squares fit of the height over X–Z takes the noisy Z as exact
        // and flattens the tilt (it read 4.5°, 0.5° off, and the floor 9 mm too low at 3 m
        // ahead); the fit in inverse depth, linear in the exact pixel rays, does not.
        let (h, tilt) = (1900.0f32, 5.0f32);
        let (k, exact) = room(h, tilt, 4500.0);
        let labels = vec![0u8; exact.len()];
        let joints = [JointSample::default(); JOINT_COUNT];
        let mut e = FloorEstimator::new();
        let mut state = 0x2545_F491_4F6C_DD1Du64;
        let mut gauss = || {
            // Sum of 12 uniforms − 6: a unit normal deviate, deterministic.
            let mut sum = 0.0f32;
            for _ in 0..12 {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                sum += (state >> 40) as f32 / (1u64 << 24) as f32;
            }
            sum - 6.0
        };
        let mut floor = None;
        let mut depth = exact.clone();
        for _ in 0..30 {
            for (d, &z) in depth.iter_mut().zip(&exact) {
                let zf = f32::from(z);
                let z_m = zf * 1e-3;
                *d = (zf + gauss() * 1.425 * z_m * z_m)
                    .round()
                    .clamp(0.0, 65535.0) as u16;
            }
            floor = e.update(&in_view(&k, &depth, &labels, &joints));
        }
        let (floor, _) = floor.unwrap();
        let (s, c) = tilt.to_radians().sin_cos();
        let angle = dot(floor.normal, [0.0, c, -s])
            .clamp(-1.0, 1.0)
            .acos()
            .to_degrees();
        assert!(angle < 0.15, "normal {:?} off by {angle}°", floor.normal);
        for ahead in [2000.0f32, 3000.0] {
            let room = [0.0, -h, ahead];
            let p = [0.0, c * room[1] + s * room[2], -s * room[1] + c * room[2]];
            let got = floor.height_mm(p);
            assert!(got.abs() < 4.0, "{got} mm above the floor at {ahead} mm");
        }
    }

    #[test]
    fn a_reported_floor_wins_and_no_floor_in_view_is_none() {
        // Level camera 1.9 m up with the wall at 3 m: the wall hides the floor.
        let (k, depth) = room(1900.0, 0.0, 3000.0);
        let labels = vec![0u8; depth.len()];
        let joints = [JointSample::default(); JOINT_COUNT];
        let mut input = in_view(&k, &depth, &labels, &joints);
        let mut e = FloorEstimator::new();
        assert_eq!(e.update(&input), None);
        let given = FloorPlane::new([0.0, -1900.0, 0.0], [0.0, 1.0, 0.0]).unwrap();
        input.reported = Some(given);
        assert_eq!(e.update(&input), Some((given, FloorSource::Recording)));
    }

    #[test]
    fn with_no_floor_in_view_the_installed_camera_places_it_and_a_seen_floor_wins() {
        // Level camera 1.9 m up with the wall at 3 m: the wall hides the floor.
        let (k, depth) = room(1900.0, 0.0, 3000.0);
        let labels = vec![0u8; depth.len()];
        let joints = [JointSample::default(); JOINT_COUNT];
        let hidden = in_view(&k, &depth, &labels, &joints);
        let mut e = FloorEstimator::new();
        // The height alone places nothing: no gravity and no tilt give no normal.
        let height_only = FloorInput {
            installed: Some(InstalledCamera {
                height_mm: 1910.0,
                tilt_deg: None,
            }),
            ..hidden
        };
        assert_eq!(e.update(&height_only), None);
        let tilted = FloorInput {
            installed: Some(InstalledCamera {
                height_mm: 1910.0,
                tilt_deg: Some(0.0),
            }),
            ..hidden
        };
        let (floor, source) = e.update(&tilted).unwrap();
        assert_eq!(source, FloorSource::Installed);
        assert!(
            (floor.camera_height_mm() - 1910.0).abs() < 1e-3,
            "{floor:?}"
        );
        assert!(dot(floor.normal, [0.0, 1.0, 0.0]) > 0.999_999);
        // The source's gravity is the normal when it reports one.
        let (s, c) = 3f32.to_radians().sin_cos();
        let with_gravity = FloorInput {
            reported_up: Some([0.0, c, -s]),
            ..height_only
        };
        let (floor, source) = e.update(&with_gravity).unwrap();
        assert_eq!(source, FloorSource::Installed);
        assert!(dot(floor.normal, [0.0, c, -s]) > 0.999_999, "{floor:?}");
        // A floor in view is measured, not assumed.
        let (k, depth) = room(1600.0, 10.0, 4000.0);
        let seen = FloorInput {
            installed: Some(InstalledCamera {
                height_mm: 1700.0,
                tilt_deg: Some(0.0),
            }),
            ..in_view(&k, &depth, &labels, &joints)
        };
        let (floor, source) = FloorEstimator::new().update(&seen).unwrap();
        assert_eq!(source, FloorSource::Estimated);
        assert!((floor.camera_height_mm() - 1600.0).abs() < 3.0, "{floor:?}");
    }

    #[test]
    fn with_gravity_only_the_height_is_fitted() {
        let (k, depth) = room(1600.0, 15.0, 4000.0);
        let labels = vec![0u8; depth.len()];
        let joints = [JointSample::default(); JOINT_COUNT];
        let (s, c) = 15f32.to_radians().sin_cos();
        let input = FloorInput {
            reported_up: Some([0.0, c, -s]),
            ..in_view(&k, &depth, &labels, &joints)
        };
        let mut e = FloorEstimator::new();
        let (floor, source) = e.update(&input).unwrap();
        assert_eq!(source, FloorSource::RecordingGravity);
        assert!(dot(floor.normal, [0.0, c, -s]) > 0.999_999);
        assert!((floor.camera_height_mm() - 1600.0).abs() < 3.0, "{floor:?}");
    }

    /// Tracked feet `below_camera_mm` under a camera tilted `tilt_deg` down, 2.5 m ahead,
    /// in camera coordinates; every other joint lost.
    fn feet_at(below_camera_mm: f32, tilt_deg: f32) -> [JointSample; JOINT_COUNT] {
        let (s, c) = tilt_deg.to_radians().sin_cos();
        let room = [0.0f32, -below_camera_mm, 2500.0];
        let mut joints = [JointSample::default(); JOINT_COUNT];
        for j in [Joint::LeftFoot, Joint::RightFoot] {
            joints[j.index()] = JointSample {
                position_mm: [
                    room[0],
                    c * room[1] + s * room[2],
                    -s * room[1] + c * room[2],
                ],
                confidence: 1.0,
            };
        }
        joints
    }

    #[test]
    fn a_table_top_above_the_feet_is_not_the_floor() {
        let (k, mut depth) = room(1600.0, 20.0, 4000.0);
        // A large table top 700 mm above the floor, 2–3 m ahead, covering most of the
        // floor's pixels.
        let (s, c) = 20f32.to_radians().sin_cos();
        for v in 0..k.height as usize {
            let dy = (k.cy - v as f32) / k.fy;
            let t = 900.0 / (s - dy * c);
            let room_z = t * (c + dy * s);
            if t > 0.0 && (2000.0..3000.0).contains(&room_z) {
                for u in 40..600 {
                    depth[v * k.width as usize + u] = t.round() as u16;
                }
            }
        }
        let labels = vec![0u8; depth.len()];
        // The shopper's feet on the real floor, 2.5 m ahead.
        let joints = feet_at(1600.0 - 80.0, 20.0);
        let input = in_view(&k, &depth, &labels, &joints);
        let (floor, _) = FloorEstimator::new().update(&input).unwrap();
        assert!((floor.camera_height_mm() - 1600.0).abs() < 5.0, "{floor:?}");
    }

    #[test]
    fn a_plane_far_below_the_tracked_ankles_is_not_the_floor() {
        // The only plane in view lies 1600 mm below the camera, but the shopper's ankles
        // are tracked 1200 − 80 mm below it: they stand 400 mm above that plane, on no
        // floor this frame sees.
        let (k, depth) = room(1600.0, 20.0, 4000.0);
        let labels = vec![0u8; depth.len()];
        let update = |joints: &[JointSample; JOINT_COUNT]| {
            FloorEstimator::new().update(&in_view(&k, &depth, &labels, joints))
        };
        assert_eq!(update(&feet_at(1200.0 - 80.0, 20.0)), None);
        // Ankles 80 mm above it: that plane is the floor.
        let (floor, _) = update(&feet_at(1600.0 - 80.0, 20.0)).unwrap();
        assert!((floor.camera_height_mm() - 1600.0).abs() < 5.0, "{floor:?}");
    }
}
