//! A closed triangle mesh as the synthetic sensor's geometry: the realistic body family
//! ([`crate::mesh_body`]) is one. Distances to its surface, inside/outside by the winding
//! number (robust to the few small openings a body mesh has, such as the eye sockets), its
//! volume, and the offset surface clothing is made of.
//!
//! Triangles are counter-clockwise seen from outside, so their normals point out.

use crate::body::Part;
use crate::geometry::Vec3;

/// A triangle mesh with a body part per vertex.
#[derive(Clone, Debug, PartialEq)]
pub struct TriMesh {
    pub vertices: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
    /// The part of the body each vertex belongs to (its dominant skinning bone's).
    pub parts: Vec<Part>,
}

/// The point of triangle `abc` nearest to `p` (Ericson, *Real-Time Collision Detection*,
/// 5.1.5).
#[must_use]
pub fn closest_point_on_triangle(p: &Vec3, a: &Vec3, b: &Vec3, c: &Vec3) -> Vec3 {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(&ap);
    let d2 = ac.dot(&ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return *a;
    }
    let bp = p - b;
    let d3 = ab.dot(&bp);
    let d4 = ac.dot(&bp);
    if d3 >= 0.0 && d4 <= d3 {
        return *b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let d5 = ab.dot(&cp);
    let d6 = ac.dot(&cp);
    if d6 >= 0.0 && d5 <= d6 {
        return *c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}

/// The volume in mm³ enclosed by `triangles` over `vertices` (divergence theorem), for a
/// surface not (yet) held as a [`TriMesh`].
#[must_use]
pub fn volume_mm3(vertices: &[Vec3], triangles: &[[u32; 3]]) -> f64 {
    triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| vertices[i as usize].cast::<f64>());
            a.dot(&b.cross(&c)) / 6.0
        })
        .sum()
}

impl TriMesh {
    /// The corners of triangle `t`.
    #[must_use]
    pub fn corners(&self, t: &[u32; 3]) -> [Vec3; 3] {
        t.map(|i| self.vertices[i as usize])
    }

    /// The mesh after `p ↦ m * p + offset`. A reflection (det m < 0) reverses every
    /// triangle so the normals still point out.
    #[must_use]
    pub fn transformed(&self, m: &nalgebra::Matrix3<f32>, offset: Vec3) -> TriMesh {
        let flip = m.determinant() < 0.0;
        TriMesh {
            vertices: self.vertices.iter().map(|p| m * p + offset).collect(),
            triangles: if flip {
                self.triangles.iter().map(|&[a, b, c]| [a, c, b]).collect()
            } else {
                self.triangles.clone()
            },
            parts: self.parts.clone(),
        }
    }

    /// Distance from `p` to the nearest point of the surface.
    #[must_use]
    pub fn distance_to_surface(&self, p: &Vec3) -> f32 {
        let mut best = f32::INFINITY;
        for t in &self.triangles {
            let [a, b, c] = self.corners(t);
            // A triangle whose bounding sphere is farther than the best distance so far
            // cannot hold a nearer point.
            let centre = (a + b + c) / 3.0;
            let reach = (a - centre)
                .norm()
                .max((b - centre).norm())
                .max((c - centre).norm());
            if (p - centre).norm() - reach >= best {
                continue;
            }
            best = best.min((closest_point_on_triangle(p, &a, &b, &c) - p).norm());
        }
        best
    }

    /// The generalised winding number of the surface about `p`: the solid angle it
    /// subtends, over 4π (Van Oosterom and Strackee's formula per triangle). 1 inside a
    /// closed counter-clockwise mesh, 0 outside; a small opening changes it by the solid
    /// angle the opening subtends.
    #[must_use]
    pub fn winding_number(&self, p: &Vec3) -> f32 {
        let mut total = 0.0f64;
        for t in &self.triangles {
            let [a, b, c] = self.corners(t).map(|v| (v - p).cast::<f64>());
            let (la, lb, lc) = (a.norm(), b.norm(), c.norm());
            let numerator = a.dot(&b.cross(&c));
            let denominator = la * lb * lc + a.dot(&b) * lc + b.dot(&c) * la + c.dot(&a) * lb;
            total += 2.0 * numerator.atan2(denominator);
        }
        (total / (4.0 * std::f64::consts::PI)) as f32
    }

    /// True when `p` is inside the surface (winding number above ½).
    #[must_use]
    pub fn contains(&self, p: &Vec3) -> bool {
        self.winding_number(p) > 0.5
    }

    /// Distance to the surface, negative outside.
    #[must_use]
    pub fn signed_distance(&self, p: &Vec3) -> f32 {
        let d = self.distance_to_surface(p);
        if self.contains(p) { d } else { -d }
    }

    /// The enclosed volume in mm³ (divergence theorem over the triangles).
    #[must_use]
    pub fn volume_mm3(&self) -> f64 {
        volume_mm3(&self.vertices, &self.triangles)
    }

    /// Area-weighted vertex normals (unit, pointing out).
    #[must_use]
    pub fn vertex_normals(&self) -> Vec<Vec3> {
        let mut normals = vec![Vec3::zeros(); self.vertices.len()];
        for t in &self.triangles {
            let [a, b, c] = self.corners(t);
            let n = (b - a).cross(&(c - a));
            for &i in t {
                normals[i as usize] += n;
            }
        }
        for n in &mut normals {
            let len = n.norm();
            if len > 0.0 {
                *n /= len;
            }
        }
        normals
    }

    /// The surface `d_mm` outside this one where `keep(part)` holds (each such vertex
    /// moved along its normal), and the rest as it is: loose clothing over the trunk,
    /// arms and legs, with the head, hands and feet bare.
    #[must_use]
    pub fn grown(&self, d_mm: f32, keep: impl Fn(Part) -> bool) -> TriMesh {
        let normals = self.vertex_normals();
        TriMesh {
            vertices: self
                .vertices
                .iter()
                .zip(&normals)
                .zip(&self.parts)
                .map(|((p, n), &part)| if keep(part) { p + n * d_mm } else { *p })
                .collect(),
            triangles: self.triangles.clone(),
            parts: self.parts.clone(),
        }
    }

    /// The lowest and highest corner of the axis-aligned box around the vertices.
    #[must_use]
    pub fn bounds(&self) -> (Vec3, Vec3) {
        let mut lo = Vec3::repeat(f32::INFINITY);
        let mut hi = Vec3::repeat(f32::NEG_INFINITY);
        for v in &self.vertices {
            lo = lo.inf(v);
            hi = hi.sup(v);
        }
        (lo, hi)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A unit-ish octahedron around the origin, counter-clockwise from outside.
    pub(crate) fn octahedron(r: f32) -> TriMesh {
        let vertices = vec![
            Vec3::new(r, 0.0, 0.0),
            Vec3::new(-r, 0.0, 0.0),
            Vec3::new(0.0, r, 0.0),
            Vec3::new(0.0, -r, 0.0),
            Vec3::new(0.0, 0.0, r),
            Vec3::new(0.0, 0.0, -r),
        ];
        let triangles = vec![
            [0, 2, 4],
            [2, 1, 4],
            [1, 3, 4],
            [3, 0, 4],
            [2, 0, 5],
            [1, 2, 5],
            [3, 1, 5],
            [0, 3, 5],
        ];
        TriMesh {
            parts: vec![Part::Trunk; vertices.len()],
            vertices,
            triangles,
        }
    }

    #[test]
    fn an_octahedron_s_volume_winding_and_distances_are_exact() {
        let m = octahedron(100.0);
        // Volume of the octahedron |x| + |y| + |z| <= r: 4/3 r³.
        let v = m.volume_mm3();
        assert!((v - 4.0 / 3.0 * 1e6).abs() < 1.0, "{v}");
        assert!((m.winding_number(&Vec3::new(10.0, -5.0, 3.0)) - 1.0).abs() < 1e-4);
        assert!(m.winding_number(&Vec3::new(90.0, 90.0, 0.0)).abs() < 1e-4);
        // The centre is r/√3 from each face.
        let d = m.signed_distance(&Vec3::zeros());
        assert!((d - 100.0 / 3f32.sqrt()).abs() < 1e-3, "{d}");
        // A point beyond a vertex is nearest that vertex, outside.
        let d = m.signed_distance(&Vec3::new(130.0, 0.0, 0.0));
        assert!((d + 30.0).abs() < 1e-3, "{d}");
        // Mirrored, it still has positive volume (the triangles were reversed).
        let mirrored = m.transformed(
            &nalgebra::Matrix3::from_diagonal(&Vec3::new(1.0, 1.0, -1.0)),
            Vec3::zeros(),
        );
        assert!(mirrored.volume_mm3() > 0.0);
    }

    #[test]
    fn growing_moves_only_the_kept_parts_outward() {
        let mut m = octahedron(100.0);
        m.parts[2] = Part::Head;
        let g = m.grown(10.0, |p| p == Part::Trunk);
        assert_eq!(g.vertices[2], m.vertices[2]);
        assert!((g.vertices[0].x - 110.0).abs() < 1e-4);
    }
}
