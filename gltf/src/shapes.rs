//! The colliders' surfaces, in glTF's right-handed coordinates (counter-clockwise seen
//! from outside): a unit sphere every sphere node scales, and the cone tangent to a
//! capsule's two spheres.

use nalgebra::Vector3;

/// Vertices, unit normals and triangles of one surface.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Surface {
    pub positions: Vec<[f32; 3]>,
    pub normals: Vec<[f32; 3]>,
    pub triangles: Vec<[u32; 3]>,
}

/// Rings of latitude of the unit sphere (pole to pole).
pub const SPHERE_RINGS: u32 = 12;
/// Segments around every ring (also the cone's).
pub const SEGMENTS: u32 = 24;

type V = Vector3<f32>;

/// Orients every triangle so its normal points away from `inside(centroid)`.
fn orient_outward(s: &mut Surface, inside: impl Fn(V) -> V) {
    for t in &mut s.triangles {
        let [a, b, c] = t.map(|i| V::from(s.positions[i as usize]));
        let n = (b - a).cross(&(c - a));
        let centroid = (a + b + c) / 3.0;
        if n.dot(&(centroid - inside(centroid))) < 0.0 {
            t.swap(1, 2);
        }
    }
}

/// The unit sphere at the origin: a UV sphere of [`SPHERE_RINGS`] × [`SEGMENTS`], one
/// vertex at each pole, normals equal to the positions.
#[must_use]
pub fn unit_sphere() -> Surface {
    let mut s = Surface::default();
    s.positions.push([0.0, 1.0, 0.0]);
    for ring in 1..SPHERE_RINGS {
        let theta = std::f32::consts::PI * ring as f32 / SPHERE_RINGS as f32;
        for seg in 0..SEGMENTS {
            let phi = std::f32::consts::TAU * seg as f32 / SEGMENTS as f32;
            s.positions.push([
                theta.sin() * phi.cos(),
                theta.cos(),
                theta.sin() * phi.sin(),
            ]);
        }
    }
    s.positions.push([0.0, -1.0, 0.0]);
    let south = s.positions.len() as u32 - 1;
    let at = |ring: u32, seg: u32| 1 + (ring - 1) * SEGMENTS + seg % SEGMENTS;
    for seg in 0..SEGMENTS {
        s.triangles.push([0, at(1, seg), at(1, seg + 1)]);
        s.triangles.push([
            south,
            at(SPHERE_RINGS - 1, seg),
            at(SPHERE_RINGS - 1, seg + 1),
        ]);
    }
    for ring in 1..SPHERE_RINGS - 1 {
        for seg in 0..SEGMENTS {
            let (a, b) = (at(ring, seg), at(ring, seg + 1));
            let (c, d) = (at(ring + 1, seg), at(ring + 1, seg + 1));
            s.triangles.push([a, c, b]);
            s.triangles.push([b, c, d]);
        }
    }
    s.normals.clone_from(&s.positions);
    orient_outward(&mut s, |_| V::zeros());
    s
}

/// The cone tangent to the spheres `(c1, r1)` and `(c2, r2)` (glTF coordinates, m): the
/// side of a tapered capsule (Unity's `ClothSphereColliderPair`, NvCloth's capsule), open at
/// both ends where the spheres close it. It touches the first sphere on the ring at
/// `c1 + r1·sin α·u` of radius `r1·cos α` and the second likewise, `u` the unit axis from
/// `c1` to `c2` and `sin α = (r1 − r2) / |c2 − c1|`; its normal there is the spheres'.
/// `None` when one sphere holds the other (no cone is tangent to both) or a value is
/// unusable.
#[must_use]
pub fn tangent_cone(c1: [f32; 3], r1: f32, c2: [f32; 3], r2: f32) -> Option<Surface> {
    let (c1, c2) = (V::from(c1), V::from(c2));
    let d = (c2 - c1).norm();
    if !(d.is_finite() && r1.is_finite() && r2.is_finite() && r1 > 0.0 && r2 > 0.0) {
        return None;
    }
    if d <= (r1 - r2).abs() + 1e-6 {
        return None;
    }
    let u = (c2 - c1) / d;
    let sin = (r1 - r2) / d;
    let cos = (1.0 - sin * sin).max(0.0).sqrt();
    // Any two unit vectors perpendicular to u and to each other.
    let helper = if u.x.abs() < 0.9 { V::x() } else { V::y() };
    let a = u.cross(&helper).normalize();
    let b = u.cross(&a);
    let mut s = Surface::default();
    for (c, r) in [(c1, r1), (c2, r2)] {
        for seg in 0..SEGMENTS {
            let phi = std::f32::consts::TAU * seg as f32 / SEGMENTS as f32;
            let e = a * phi.cos() + b * phi.sin();
            let n = e * cos + u * sin;
            s.positions.push((c + n * r).into());
            s.normals.push(n.normalize().into());
        }
    }
    for seg in 0..SEGMENTS {
        let (p, q) = (seg, (seg + 1) % SEGMENTS);
        let (p2, q2) = (p + SEGMENTS, q + SEGMENTS);
        s.triangles.push([p, q, p2]);
        s.triangles.push([q, q2, p2]);
    }
    // Outward: away from the axis.
    orient_outward(&mut s, |x| c1 + u * u.dot(&(x - c1)));
    Some(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn outward(s: &Surface, inside: impl Fn(V) -> V) -> bool {
        s.triangles.iter().all(|t| {
            let [a, b, c] = t.map(|i| V::from(s.positions[i as usize]));
            let n = (b - a).cross(&(c - a));
            n.dot(&((a + b + c) / 3.0 - inside((a + b + c) / 3.0))) > 0.0
        })
    }

    #[test]
    fn the_unit_sphere_is_closed_outward_and_of_radius_one() {
        let s = unit_sphere();
        assert_eq!(s.positions.len() as u32, 2 + (SPHERE_RINGS - 1) * SEGMENTS);
        assert_eq!(s.triangles.len() as u32, 2 * SEGMENTS * (SPHERE_RINGS - 1));
        assert!(
            s.positions
                .iter()
                .all(|p| (V::from(*p).norm() - 1.0).abs() < 1e-5)
        );
        assert!(outward(&s, |_| V::zeros()));
        // Closed: Euler characteristic 2 (every edge shared by two triangles).
        let edges = s.triangles.len() * 3 / 2;
        assert_eq!(s.positions.len() + s.triangles.len() - edges, 2);
    }

    #[test]
    fn the_cone_touches_both_spheres_tangentially() {
        let (c1, r1, c2, r2) = ([0.0, 1.0, -2.0], 0.06, [0.3, 0.9, -2.1], 0.04);
        let s = tangent_cone(c1, r1, c2, r2).unwrap();
        assert_eq!(s.positions.len() as u32, 2 * SEGMENTS);
        for (i, (p, n)) in s.positions.iter().zip(&s.normals).enumerate() {
            let (c, r) = if (i as u32) < SEGMENTS {
                (c1, r1)
            } else {
                (c2, r2)
            };
            let (p, n, c) = (V::from(*p), V::from(*n), V::from(c));
            // On the sphere, with the sphere's normal there.
            assert!(((p - c).norm() - r).abs() < 1e-5);
            assert!(((p - c) / r - n).norm() < 1e-4);
        }
        // Every generator (ring 1 to ring 2) is perpendicular to the normal: tangent.
        for seg in 0..SEGMENTS as usize {
            let g = V::from(s.positions[seg + SEGMENTS as usize]) - V::from(s.positions[seg]);
            assert!(g.normalize().dot(&V::from(s.normals[seg])).abs() < 1e-4);
        }
        let (v1, u) = (V::from(c1), (V::from(c2) - V::from(c1)).normalize());
        assert!(outward(&s, |x| v1 + u * u.dot(&(x - v1))));
    }

    #[test]
    fn no_cone_when_one_sphere_holds_the_other_or_values_are_bad() {
        assert!(tangent_cone([0.0; 3], 0.1, [0.05, 0.0, 0.0], 0.04).is_none());
        assert!(tangent_cone([0.0; 3], 0.1, [0.0; 3], 0.1).is_none());
        assert!(tangent_cone([0.0; 3], f32::NAN, [1.0, 0.0, 0.0], 0.1).is_none());
        assert!(tangent_cone([0.0; 3], 0.1, [f32::INFINITY, 0.0, 0.0], 0.1).is_none());
        assert!(tangent_cone([0.0; 3], -0.1, [1.0, 0.0, 0.0], 0.1).is_none());
    }
}
