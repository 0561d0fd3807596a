//! The analytic primitives the synthetic body is a union of: ellipsoids, round cones
//! (tapered capsules) and elliptic frusta, each a convex solid with a closed-form ray
//! intersection. Every primitive is a simple shape in its own local frame, reached from
//! the world by an affine map; an affine map keeps a ray's parameter `t`, so the
//! interval a ray spends inside a primitive is computed in the local frame.
//!
//! Convexity is what makes the union easy: along any ray each primitive occupies one
//! interval, so the first hit (rendering) and the first exit from the union (the exact
//! distance to the surface, for ground-truth collision radii) follow from intervals.

use nalgebra::{Matrix3, Vector3};

pub type Vec3 = Vector3<f32>;

/// A shape in its local frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LocalShape {
    /// The unit sphere (an ellipsoid once the local map scales it).
    UnitSphere,
    /// The convex hull of a sphere of radius `r1` at the origin and one of radius `r2`
    /// at `(0, length, 0)`.
    RoundCone { r1: f32, r2: f32, length: f32 },
    /// A truncated circular cone along local y from `y = 0` (radius `r1`) to
    /// `y = length` (radius `r2`), with flat caps.
    Frustum { r1: f32, r2: f32, length: f32 },
}

/// A horizontal elliptic cross-section of the trunk at height `y`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Section {
    pub y: f32,
    pub half_breadth: f32,
    pub half_depth: f32,
}

/// One convex primitive placed in the world.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Primitive {
    /// `p_local = local_from_world * (p_world - origin)`.
    pub local_from_world: Matrix3<f32>,
    pub origin: Vec3,
    pub shape: LocalShape,
}

/// Orthonormal basis whose second vector is `axis` (normalised).
fn basis_with_y(axis: Vec3) -> Matrix3<f32> {
    let y = axis.normalize();
    let helper = if y.z.abs() < 0.9 {
        Vec3::z()
    } else {
        Vec3::x()
    };
    let x = helper.cross(&y).normalize();
    let z = x.cross(&y);
    Matrix3::from_columns(&[x, y, z])
}

impl Primitive {
    /// An ellipsoid centred at `center` whose semi-axes are `semi_axes[i]` along the
    /// orthonormal `axes[i]`.
    #[must_use]
    pub fn ellipsoid(center: Vec3, axes: [Vec3; 3], semi_axes: [f32; 3]) -> Self {
        let rotation_t = Matrix3::from_columns(&axes).transpose();
        let scale = Matrix3::from_diagonal(&Vec3::new(
            1.0 / semi_axes[0],
            1.0 / semi_axes[1],
            1.0 / semi_axes[2],
        ));
        Self {
            local_from_world: scale * rotation_t,
            origin: center,
            shape: LocalShape::UnitSphere,
        }
    }

    /// An axis-aligned ellipsoid.
    #[must_use]
    pub fn aligned_ellipsoid(center: Vec3, semi_axes: [f32; 3]) -> Self {
        Self::ellipsoid(center, [Vec3::x(), Vec3::y(), Vec3::z()], semi_axes)
    }

    /// A round cone from a sphere of radius `r1` at `a` to one of radius `r2` at `b`.
    #[must_use]
    pub fn round_cone(a: Vec3, r1: f32, b: Vec3, r2: f32) -> Self {
        let axis = b - a;
        let length = axis.norm().max(1e-3);
        Self {
            local_from_world: basis_with_y(if axis.norm() > 1e-6 { axis } else { Vec3::y() })
                .transpose(),
            origin: a,
            shape: LocalShape::RoundCone { r1, r2, length },
        }
    }

    /// A vertical elliptic frustum from height `y1` (semi-axes `a1` across, `b1` deep)
    /// to `y2` (`a2`, `b2`), centred on `(x, z)`. The cross-section is exact in breadth
    /// at both ends; the depth follows from one breadth/depth ratio for the segment (the
    /// mean of the ends'), so neighbouring segments meet without a step in the silhouette.
    #[must_use]
    pub fn elliptic_frustum(x: f32, z: f32, lower: Section, upper: Section) -> Self {
        let ratio =
            0.5 * (lower.half_breadth / lower.half_depth + upper.half_breadth / upper.half_depth);
        Self {
            local_from_world: Matrix3::from_diagonal(&Vec3::new(1.0 / ratio, 1.0, 1.0)),
            origin: Vec3::new(x, lower.y, z),
            shape: LocalShape::Frustum {
                r1: lower.half_breadth / ratio,
                r2: upper.half_breadth / ratio,
                length: (upper.y - lower.y).max(1e-3),
            },
        }
    }

    /// The same primitive after the rigid or affine motion `p ↦ m * p + offset`.
    #[must_use]
    pub fn transformed(&self, m: &Matrix3<f32>, offset: Vec3) -> Self {
        // p_local = L (p - o) with p = M⁻¹ (q - offset): L M⁻¹ (q - (M o + offset)).
        let m_inv = m.try_inverse().unwrap_or_else(Matrix3::identity);
        Self {
            local_from_world: self.local_from_world * m_inv,
            origin: m * self.origin + offset,
            shape: self.shape,
        }
    }

    /// The primitive grown outward by `d_mm` (clothing's offset surface): a round cone's
    /// two radii by `d_mm` (its exact offset surface); an ellipsoid's semi-axes and an
    /// elliptic frustum's end semi-axes by `d_mm` (the offset surface exactly along the
    /// axes, within a few per cent of `d_mm` between them, slightly less on a frustum's
    /// slanted side; a frustum's flat caps do not move). Works on a primitive after any
    /// rigid motion.
    #[must_use]
    pub fn grown(&self, d_mm: f32) -> Self {
        let mut out = *self;
        match self.shape {
            LocalShape::UnitSphere => {
                // Row i of `local_from_world` is axis i over its semi-axis a_i, so its
                // norm is 1 / a_i: divide it by (a_i + d) / a_i = 1 + d · |row|.
                for i in 0..3 {
                    let row = self.local_from_world.row(i).into_owned();
                    out.local_from_world
                        .set_row(i, &(row / (1.0 + d_mm * row.norm())));
                }
            }
            LocalShape::RoundCone { r1, r2, length } => {
                out.shape = LocalShape::RoundCone {
                    r1: r1 + d_mm,
                    r2: r2 + d_mm,
                    length,
                };
            }
            LocalShape::Frustum { r1, r2, length } => {
                // Local x is the breadth axis scaled by 1 / ratio (row 0's norm), local z
                // the depth axis: semi-axes r·ratio across and r deep at each end.
                let row = self.local_from_world.row(0).into_owned();
                let ratio = 1.0 / row.norm();
                let across = |r: f32| r * ratio + d_mm;
                let new_ratio = 0.5 * (across(r1) / (r1 + d_mm) + across(r2) / (r2 + d_mm));
                out.local_from_world
                    .set_row(0, &(row * (ratio / new_ratio)));
                out.shape = LocalShape::Frustum {
                    r1: across(r1) / new_ratio,
                    r2: across(r2) / new_ratio,
                    length,
                };
            }
        }
        out
    }

    /// Interval `(t_in, t_out)` of the ray `origin + t * direction` inside the
    /// primitive, if the line meets it. `t` may be negative (the ray starts inside or
    /// past the primitive).
    #[must_use]
    pub fn ray_interval(&self, ray_origin: &Vec3, direction: &Vec3) -> Option<(f32, f32)> {
        let o = self.local_from_world * (ray_origin - self.origin);
        let d = self.local_from_world * direction;
        self.local_interval(&o, &d)
    }

    /// [`Primitive::ray_interval`] for a ray already mapped into the local frame
    /// (`o = local_from_world * (origin - self.origin)`, `d = local_from_world * direction`).
    #[must_use]
    pub fn local_interval(&self, o: &Vec3, d: &Vec3) -> Option<(f32, f32)> {
        match self.shape {
            LocalShape::UnitSphere => sphere_interval(o, d, 1.0),
            LocalShape::RoundCone { r1, r2, length } => round_cone_interval(o, d, r1, r2, length),
            LocalShape::Frustum { r1, r2, length } => frustum_interval(o, d, 0.0, r1, length, r2),
        }
    }

    /// True when `point` lies inside (or on) the primitive.
    #[must_use]
    pub fn contains(&self, point: &Vec3) -> bool {
        let p = self.local_from_world * (point - self.origin);
        match self.shape {
            LocalShape::UnitSphere => p.norm_squared() <= 1.0,
            LocalShape::RoundCone { r1, r2, length } => round_cone_sdf(&p, r1, r2, length) <= 0.0,
            LocalShape::Frustum { r1, r2, length } => {
                if p.y < 0.0 || p.y > length {
                    return false;
                }
                let r = r1 + (r2 - r1) * p.y / length;
                p.x * p.x + p.z * p.z <= r * r
            }
        }
    }

    /// True when `point` lies inside the primitive or within about `margin_mm` of it
    /// (exactly on the axes of a sphere, across a frustum's flat caps and of a round
    /// cone; within the breadth/depth ratio on a frustum's side). Rounding tolerance for
    /// faces that primitives share.
    #[must_use]
    pub fn contains_within(&self, point: &Vec3, margin_mm: f32) -> bool {
        match self.shape {
            LocalShape::UnitSphere => self.grown(margin_mm).contains(point),
            LocalShape::RoundCone { r1, r2, length } => {
                let p = self.local_from_world * (point - self.origin);
                round_cone_sdf(&p, r1, r2, length) <= margin_mm
            }
            LocalShape::Frustum { r1, r2, length } => {
                let p = self.local_from_world * (point - self.origin);
                if p.y < -margin_mm || p.y > length + margin_mm {
                    return false;
                }
                let r = r1 + (r2 - r1) * p.y.clamp(0.0, length) / length + margin_mm;
                p.x * p.x + p.z * p.z <= r * r
            }
        }
    }

    /// The eight corners of a box around the primitive, in the world.
    #[must_use]
    pub fn bounding_corners(&self) -> [Vec3; 8] {
        let (lo, hi) = match self.shape {
            LocalShape::UnitSphere => (Vec3::new(-1.0, -1.0, -1.0), Vec3::new(1.0, 1.0, 1.0)),
            LocalShape::RoundCone { r1, r2, length } => {
                let r = r1.max(r2);
                (Vec3::new(-r, -r1, -r), Vec3::new(r, length + r2, r))
            }
            LocalShape::Frustum { r1, r2, length } => {
                let r = r1.max(r2);
                (Vec3::new(-r, 0.0, -r), Vec3::new(r, length, r))
            }
        };
        let world_from_local = self
            .local_from_world
            .try_inverse()
            .unwrap_or_else(Matrix3::identity);
        let mut corners = [Vec3::zeros(); 8];
        for (i, corner) in corners.iter_mut().enumerate() {
            let local = Vec3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            );
            *corner = world_from_local * local + self.origin;
        }
        corners
    }
}

fn sphere_interval(o: &Vec3, d: &Vec3, r: f32) -> Option<(f32, f32)> {
    let a = d.norm_squared();
    if a <= 0.0 {
        return None;
    }
    let b = o.dot(d);
    let c = o.norm_squared() - r * r;
    let disc = b * b - a * c;
    if disc < 0.0 {
        return None;
    }
    let s = disc.sqrt();
    Some(((-b - s) / a, (-b + s) / a))
}

/// Widens `acc` by the interval `next`.
fn hull(acc: Option<(f32, f32)>, next: Option<(f32, f32)>) -> Option<(f32, f32)> {
    match (acc, next) {
        (Some((a0, a1)), Some((b0, b1))) => Some((a0.min(b0), a1.max(b1))),
        (a, None) => a,
        (None, b) => b,
    }
}

/// A round cone is the union of its two end spheres and the frustum between their
/// tangent circles; being convex, its interval is the hull of the parts' intervals.
fn round_cone_interval(o: &Vec3, d: &Vec3, r1: f32, r2: f32, length: f32) -> Option<(f32, f32)> {
    let mut acc = sphere_interval(o, d, r1);
    let shifted = o - Vec3::new(0.0, length, 0.0);
    acc = hull(acc, sphere_interval(&shifted, d, r2));
    let sin_a = (r1 - r2) / length;
    if sin_a.abs() < 1.0 {
        let cos_a = (1.0 - sin_a * sin_a).sqrt();
        let (ya, ra) = (r1 * sin_a, r1 * cos_a);
        let (yb, rb) = (length + r2 * sin_a, r2 * cos_a);
        acc = hull(acc, frustum_interval(o, d, ya, ra, yb, rb));
    }
    acc
}

/// Interval of a ray in the frustum between `y = ya` (radius `ra`) and `y = yb`
/// (radius `rb`), flat caps.
fn frustum_interval(o: &Vec3, d: &Vec3, ya: f32, ra: f32, yb: f32, rb: f32) -> Option<(f32, f32)> {
    if yb <= ya {
        return None;
    }
    let k = (rb - ra) / (yb - ya);
    let m = ra - k * ya; // radius(y) = k y + m
    let mut t_min = f32::INFINITY;
    let mut t_max = f32::NEG_INFINITY;
    let mut take = |t: f32| {
        t_min = t_min.min(t);
        t_max = t_max.max(t);
    };
    // Lateral surface.
    let a = d.x * d.x + d.z * d.z - k * k * d.y * d.y;
    let b = 2.0 * (o.x * d.x + o.z * d.z - k * d.y * (k * o.y + m));
    let c = o.x * o.x + o.z * o.z - (k * o.y + m) * (k * o.y + m);
    let mut lateral = |t: f32| {
        let y = o.y + t * d.y;
        if y >= ya && y <= yb && k * y + m >= 0.0 {
            take(t);
        }
    };
    if a.abs() > 1e-12 {
        let disc = b * b - 4.0 * a * c;
        if disc >= 0.0 {
            let s = disc.sqrt();
            lateral((-b - s) / (2.0 * a));
            lateral((-b + s) / (2.0 * a));
        }
    } else if b.abs() > 1e-12 {
        lateral(-c / b);
    }
    // Caps.
    if d.y.abs() > 1e-12 {
        for (y_cap, r_cap) in [(ya, ra), (yb, rb)] {
            let t = (y_cap - o.y) / d.y;
            let x = o.x + t * d.x;
            let z = o.z + t * d.z;
            if x * x + z * z <= r_cap * r_cap {
                take(t);
            }
        }
    }
    (t_min <= t_max).then_some((t_min, t_max))
}

/// Signed distance to a round cone (Quílez's exact formula), local frame.
fn round_cone_sdf(p: &Vec3, r1: f32, r2: f32, length: f32) -> f32 {
    let q_x = (p.x * p.x + p.z * p.z).sqrt();
    let q_y = p.y;
    let b = (r1 - r2) / length;
    if b.abs() >= 1.0 {
        // One sphere contains the other.
        let d1 = (q_x * q_x + q_y * q_y).sqrt() - r1;
        let d2 = (q_x * q_x + (q_y - length) * (q_y - length)).sqrt() - r2;
        return d1.min(d2);
    }
    let a = (1.0 - b * b).sqrt();
    let k = q_x * (-b) + q_y * a;
    if k < 0.0 {
        return (q_x * q_x + q_y * q_y).sqrt() - r1;
    }
    if k > a * length {
        return (q_x * q_x + (q_y - length) * (q_y - length)).sqrt() - r2;
    }
    q_x * a + q_y * b - r1
}

/// Gap between two primitives' intervals along a ray that still counts as touching, mm.
/// Primitives that meet at a joint share a cap plane; a point on it, moved by a rotation,
/// sees the next interval start a rounding error after the last one ends, or after 0.
/// A longer gap whose middle lies within this of a primitive is such a face seen by a
/// ray grazing it ([`exit_distance`]).
const TOUCHING_MM: f32 = 1e-2;

/// Distance from `point` to the exterior of the union of `primitives` along `direction`
/// (unit): the first `t ≥ 0` at which the ray leaves every primitive. 0 when `point`
/// is outside the union.
#[must_use]
pub fn exit_distance(primitives: &[Primitive], point: &Vec3, direction: &Vec3) -> f32 {
    let mut intervals: Vec<(f32, f32)> = primitives
        .iter()
        .filter_map(|p| p.ray_interval(point, direction))
        .filter(|&(_, t_out)| t_out > 0.0)
        .collect();
    intervals.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut reach = 0.0f32;
    for (t_in, t_out) in intervals {
        if t_in > reach + TOUCHING_MM {
            // A gap, unless it only runs along a face two primitives share (a ray grazing
            // it sees their rounding error stretched by 1 / sin of the angle).
            let gap_middle = point + direction * (0.5 * (reach + t_in));
            if !primitives
                .iter()
                .any(|p| p.contains_within(&gap_middle, TOUCHING_MM))
            {
                break;
            }
        }
        reach = reach.max(t_out);
    }
    reach
}

/// Distance from `point` to the union of `primitives` along `direction` (unit): the
/// first `t ≥ 0` at which the ray enters a primitive, 0 when `point` is inside one,
/// infinite when the ray misses them all.
#[must_use]
pub fn entry_distance(primitives: &[Primitive], point: &Vec3, direction: &Vec3) -> f32 {
    primitives
        .iter()
        .filter_map(|p| p.ray_interval(point, direction))
        .filter(|&(_, t_out)| t_out >= 0.0)
        .map(|(t_in, _)| t_in.max(0.0))
        .fold(f32::INFINITY, f32::min)
}

/// Distance from `point` (inside the union) to the nearest point of the union's
/// surface: the smallest exit distance over directions, first over a Fibonacci sphere of
/// `directions` directions, then refined around the best one. The result is exact up to
/// the direction sampling, an over-estimate by a factor 1/cos of the angular error.
#[must_use]
pub fn distance_to_surface(primitives: &[Primitive], point: &Vec3, directions: usize) -> f32 {
    nearest_over_directions(directions, |dir| exit_distance(primitives, point, dir))
}

/// Signed distance from `point` to the surface of the union of `primitives`: positive
/// inside (the distance to the nearest surface point, [`distance_to_surface`]), negative
/// outside (minus the distance to the nearest point of the union, found the same way
/// from the rays that enter it). A point on a face two primitives share (a joint on the
/// cap plane where a limb meets the trunk) may test outside both by a rounding error:
/// one that lies within [`TOUCHING_MM`] of a primitive counts as inside.
#[must_use]
pub fn signed_distance(primitives: &[Primitive], point: &Vec3, directions: usize) -> f32 {
    if primitives
        .iter()
        .any(|p| p.contains_within(point, TOUCHING_MM))
    {
        distance_to_surface(primitives, point, directions)
    } else {
        -nearest_over_directions(directions, |dir| entry_distance(primitives, point, dir))
    }
}

/// The smallest `distance(direction)` over unit directions: a Fibonacci sphere of
/// `directions` directions, then a local search around the best one at shrinking angles.
fn nearest_over_directions(directions: usize, distance: impl Fn(&Vec3) -> f32) -> f32 {
    let n = directions.max(8);
    let golden = std::f32::consts::PI * (3.0 - 5.0f32.sqrt());
    let mut best = f32::INFINITY;
    let mut best_dir = Vec3::x();
    for i in 0..n {
        let y = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
        let r = (1.0 - y * y).max(0.0).sqrt();
        let phi = golden * i as f32;
        let dir = Vec3::new(r * phi.cos(), y, r * phi.sin());
        let d = distance(&dir);
        if d < best {
            best = d;
            best_dir = dir;
        }
    }
    // Local refinement: try tilted directions at shrinking angles.
    let mut step = (4.0 / n as f32).sqrt() * 2.0;
    let basis = basis_with_y(best_dir);
    let (mut e1, mut e2) = (basis.column(0).into_owned(), basis.column(2).into_owned());
    for _ in 0..24 {
        let mut improved = false;
        for (a, b) in [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)] {
            let dir = (best_dir + (e1 * a + e2 * b) * step).normalize();
            let d = distance(&dir);
            if d < best {
                best = d;
                best_dir = dir;
                improved = true;
            }
        }
        if !improved {
            step *= 0.5;
        }
        let basis = basis_with_y(best_dir);
        e1 = basis.column(0).into_owned();
        e2 = basis.column(2).into_owned();
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    fn approx(a: f32, b: f32, tol: f32) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn ellipsoid_interval_is_its_semi_axis() {
        let e = Primitive::aligned_ellipsoid(Vec3::new(0.0, 0.0, 1000.0), [50.0, 80.0, 30.0]);
        let (t0, t1) = e.ray_interval(&Vec3::zeros(), &Vec3::z()).unwrap();
        assert!(
            approx(t0, 970.0, 1e-2) && approx(t1, 1030.0, 1e-2),
            "{t0} {t1}"
        );
        assert!(
            e.ray_interval(&Vec3::new(51.0, 0.0, 0.0), &Vec3::z())
                .is_none()
        );
        assert!(e.contains(&Vec3::new(0.0, 79.0, 1000.0)));
        assert!(!e.contains(&Vec3::new(0.0, 81.0, 1000.0)));
    }

    #[test]
    fn round_cone_covers_its_end_spheres_and_the_tangent_cone() {
        let c = Primitive::round_cone(Vec3::zeros(), 50.0, Vec3::new(0.0, 300.0, 0.0), 20.0);
        // Through the big sphere's centre, sideways.
        let (t0, t1) = c
            .ray_interval(&Vec3::new(-500.0, 0.0, 0.0), &Vec3::x())
            .unwrap();
        assert!(approx(t0, 450.0, 1e-2) && approx(t1, 550.0, 1e-2));
        // Top of the small sphere, from above.
        let (t0, _) = c
            .ray_interval(&Vec3::new(0.0, 1000.0, 0.0), &-Vec3::y())
            .unwrap();
        assert!(approx(t0, 680.0, 1e-2), "{t0}");
        // Mid-length: between the radii.
        let (t0, t1) = c
            .ray_interval(&Vec3::new(-500.0, 150.0, 0.0), &Vec3::x())
            .unwrap();
        let half = 0.5 * (t1 - t0);
        assert!(half > 20.0 && half < 50.0, "{half}");
        assert!(c.contains(&Vec3::new(0.0, 150.0, 0.0)));
        assert!(!c.contains(&Vec3::new(49.0, 300.0, 0.0)));
    }

    #[test]
    fn elliptic_frustum_is_exact_in_breadth_at_both_ends() {
        let f = Primitive::elliptic_frustum(
            0.0,
            0.0,
            Section {
                y: 1000.0,
                half_breadth: 170.0,
                half_depth: 120.0,
            },
            Section {
                y: 1200.0,
                half_breadth: 150.0,
                half_depth: 110.0,
            },
        );
        for (y, a) in [(1000.5, 170.0), (1199.5, 150.0)] {
            let (t0, t1) = f
                .ray_interval(&Vec3::new(-1000.0, y, 0.0), &Vec3::x())
                .unwrap();
            assert!(approx(0.5 * (t1 - t0), a, 0.2), "{y}: {}", 0.5 * (t1 - t0));
        }
        assert!(
            f.ray_interval(&Vec3::new(-1000.0, 1201.0, 0.0), &Vec3::x())
                .is_none()
        );
    }

    #[test]
    fn grown_primitives_move_their_surface_out_by_the_offset() {
        let half_width = |p: &Primitive, from: Vec3, dir: Vec3| {
            let (t0, t1) = p.ray_interval(&from, &dir).unwrap();
            0.5 * (t1 - t0)
        };
        // An ellipsoid, turned 30° about z and moved: semi-axes + 20 along its axes.
        let turn = nalgebra::Rotation3::from_euler_angles(0.0, 0.0, std::f32::consts::FRAC_PI_6)
            .into_inner();
        let e = Primitive::aligned_ellipsoid(Vec3::zeros(), [50.0, 80.0, 30.0])
            .transformed(&turn, Vec3::new(0.0, 0.0, 1000.0));
        let g = e.grown(20.0);
        let centre = Vec3::new(0.0, 0.0, 1000.0);
        for (axis, a) in [(0, 50.0), (1, 80.0), (2, 30.0)] {
            let dir = turn.column(axis).into_owned();
            let from = centre - dir * 500.0;
            assert!(approx(half_width(&e, from, dir), a, 0.05), "{axis}");
            assert!(approx(half_width(&g, from, dir), a + 20.0, 0.05), "{axis}");
        }
        // A round cone: both radii + 10, everywhere along it.
        let c = Primitive::round_cone(Vec3::zeros(), 50.0, Vec3::new(0.0, 300.0, 0.0), 20.0);
        let gc = c.grown(10.0);
        for y in [0.0, 150.0, 300.0] {
            let from = Vec3::new(-500.0, y, 0.0);
            let grew = half_width(&gc, from, Vec3::x()) - half_width(&c, from, Vec3::x());
            assert!(approx(grew, 10.0, 0.3), "{y}: {grew}");
        }
        // An elliptic frustum: breadth and depth + 15 at both ends, same height.
        let (lower, upper) = (
            Section {
                y: 1000.0,
                half_breadth: 170.0,
                half_depth: 120.0,
            },
            Section {
                y: 1200.0,
                half_breadth: 150.0,
                half_depth: 100.0,
            },
        );
        let bare = Primitive::elliptic_frustum(0.0, 0.0, lower, upper);
        let f = bare.grown(15.0);
        for y in [1000.5, 1199.5] {
            for (from, dir) in [
                (Vec3::new(-1000.0, y, 0.0), Vec3::x()),
                (Vec3::new(0.0, y, -1000.0), Vec3::z()),
            ] {
                let grew = half_width(&f, from, dir) - half_width(&bare, from, dir);
                assert!(approx(grew, 15.0, 0.5), "{y} {dir:?}: {grew}");
            }
        }
        assert!(!f.contains(&Vec3::new(0.0, 1201.0, 0.0)));
    }

    #[test]
    fn transformed_primitive_moves_with_the_motion() {
        let e = Primitive::aligned_ellipsoid(Vec3::zeros(), [10.0, 10.0, 10.0]);
        let moved = e.transformed(&Matrix3::identity(), Vec3::new(0.0, 0.0, 500.0));
        let (t0, _) = moved.ray_interval(&Vec3::zeros(), &Vec3::z()).unwrap();
        assert!(approx(t0, 490.0, 1e-3));
    }

    #[test]
    fn distance_to_surface_of_a_sphere_is_its_radius_minus_offset() {
        let s = [Primitive::aligned_ellipsoid(
            Vec3::zeros(),
            [100.0, 100.0, 100.0],
        )];
        let d = distance_to_surface(&s, &Vec3::new(30.0, 0.0, 0.0), 500);
        assert!(approx(d, 70.0, 0.05), "{d}");
    }

    #[test]
    fn distance_to_surface_sees_through_overlapping_primitives() {
        // Two overlapping spheres: from the midpoint, the nearest surface is where they
        // meet, farther than either sphere's own depth alone suggests.
        let s = [
            Primitive::aligned_ellipsoid(Vec3::new(-60.0, 0.0, 0.0), [100.0; 3]),
            Primitive::aligned_ellipsoid(Vec3::new(60.0, 0.0, 0.0), [100.0; 3]),
        ];
        let d = distance_to_surface(&s, &Vec3::zeros(), 2000);
        assert!(approx(d, 80.0, 0.1), "{d}"); // sqrt(100² − 60²)
    }

    #[test]
    fn exit_distance_is_zero_outside() {
        let s = [Primitive::aligned_ellipsoid(Vec3::zeros(), [10.0; 3])];
        assert_eq!(
            exit_distance(&s, &Vec3::new(0.0, 0.0, -50.0), &Vec3::z()),
            0.0
        );
    }

    #[test]
    fn signed_distance_is_positive_inside_and_negative_outside() {
        let s = [
            Primitive::aligned_ellipsoid(Vec3::new(-60.0, 0.0, 0.0), [100.0; 3]),
            Primitive::aligned_ellipsoid(Vec3::new(60.0, 0.0, 0.0), [100.0; 3]),
        ];
        let inside = signed_distance(&s, &Vec3::zeros(), 2000);
        assert!(approx(inside, 80.0, 0.1), "{inside}");
        // 30 mm beyond the right sphere's far side.
        let outside = signed_distance(&s, &Vec3::new(190.0, 0.0, 0.0), 2000);
        assert!(approx(outside, -30.0, 0.1), "{outside}");
        // Off to the side of the gap between them: nearest is a sphere's flank.
        let above = signed_distance(&s, &Vec3::new(0.0, 150.0, 0.0), 2000);
        let expected = 100.0 - (60.0f32 * 60.0 + 150.0 * 150.0).sqrt();
        assert!(approx(above, expected, 0.2), "{above} vs {expected}");
    }

    #[test]
    fn a_point_on_the_face_two_primitives_share_is_inside_the_union() {
        // A trunk above y = 0 and a thigh below, meeting in the plane y = 0 (as the body's
        // pelvis frustum and thigh do at the hip joint), turned by a rotation so that the
        // shared cap no longer passes exactly through the point, 3 m from the origin
        // (f32 rounding there opens a gap of ~1e-3 mm between the caps, which a ray
        // grazing them sees 0.05 mm long).
        let lower = Section {
            y: -200.0,
            half_breadth: 80.0,
            half_depth: 80.0,
        };
        let middle = Section {
            y: 0.0,
            half_breadth: 100.0,
            half_depth: 100.0,
        };
        let upper = Section {
            y: 300.0,
            half_breadth: 100.0,
            half_depth: 100.0,
        };
        let m = nalgebra::Rotation3::from_euler_angles(0.013, 0.0, 0.021).into_inner();
        let offset = Vec3::new(12.3, -45.6, 3001.7);
        let s = [
            Primitive::elliptic_frustum(0.0, 0.0, middle, upper).transformed(&m, offset),
            Primitive::elliptic_frustum(0.0, 0.0, lower, middle).transformed(&m, offset),
        ];
        for k in 0..40 {
            let x = -60.0 + 3.0 * k as f32;
            let on_face = m * Vec3::new(x, 0.0, 0.0) + offset;
            let d = signed_distance(&s, &on_face, 1000);
            // The nearest surface is the side, 100 − |x| away (not the shared face).
            assert!(approx(d, 100.0 - x.abs(), 1.0), "x {x}: {d}");
            let exit = distance_to_surface(&s, &on_face, 1000);
            assert!(approx(exit, 100.0 - x.abs(), 1.0), "x {x}: {exit}");
        }
    }

    #[test]
    fn entry_distance_is_zero_inside_and_infinite_on_a_miss() {
        let s = [Primitive::aligned_ellipsoid(Vec3::zeros(), [10.0; 3])];
        assert_eq!(entry_distance(&s, &Vec3::zeros(), &Vec3::z()), 0.0);
        let from_behind = entry_distance(&s, &Vec3::new(0.0, 0.0, -50.0), &Vec3::z());
        assert!(approx(from_behind, 40.0, 1e-3), "{from_behind}");
        assert!(entry_distance(&s, &Vec3::new(0.0, 0.0, -50.0), &(-Vec3::z())).is_infinite());
    }
}
