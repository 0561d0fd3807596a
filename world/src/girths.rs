//! True chest, waist and hip girths and the chest depth of a synthetic body, as a tape
//! measures them (ISO 8559-1): the horizontal cross-section of the trunk at a level
//! found on the body's own surface, its girth the perimeter of the section's convex hull
//! (a tape bridges the concavities between the breasts and along the spine's groove).
//!
//! The section is the trunk's only — the tape passes under the arms, so arms touching
//! the trunk (arms-down) are not in it, nor is clothing: for a primitive body the union
//! of its [`Part::Trunk`] primitives in the plane, for a mesh the plane's intersection
//! with the triangles whose corners are all trunk vertices (hip level: trunk and legs,
//! see [`HIP_PARTS`]).
//!
//! The levels are rules on the body's own surface (ISO 8559-1: the chest's greatest
//! girth under the armpits for men, the bust points for women, the natural waist's
//! smallest girth, the buttocks' greatest protrusion), each searched in a band of the
//! body's stature taken from ANSUR II's landmark heights ([`Bands`]). [`girths_for`]
//! applies a sex's rules; `fitroom_world::truth` and the realistic bodies' truth use it.

use crate::anthropometry::Sex;
use crate::body::{Body, Part};
use crate::geometry::{Primitive, Vec3};
use crate::mesh::TriMesh;

/// The parts a girth's section is made of above the crotch (chest, waist).
pub const TRUNK_PARTS: &[Part] = &[Part::Trunk];
/// The parts at the hip level: the tape at the buttocks' protrusion also goes round the
/// top of the thighs, which a mesh's skinning gives to the legs (their vertices follow
/// the thigh bones) and a primitive body's thighs reach up into (their top spheres).
pub const HIP_PARTS: &[Part] = &[Part::Trunk, Part::Leg];

/// Rays cast from inside a primitive body's section, one every 360° / `SECTION_RAYS`.
/// The hull of points 0.75° apart on a smooth outline is short of the outline's length
/// by about (Δθ)²/24 of it: 7e-3 mm on a 1 m girth.
pub const SECTION_RAYS: usize = 480;

/// A horizontal cross-section of the trunk.
#[derive(Clone, Debug, PartialEq)]
pub struct TrunkSection {
    /// Height above the floor, mm.
    pub y_mm: f32,
    /// Corners of the section's convex hull `(x, z)`, counter-clockwise in the (x, z) plane.
    pub hull: Vec<[f32; 2]>,
    /// The hull's perimeter: the tape's girth.
    pub girth_mm: f32,
    /// Front-to-back extent (z).
    pub depth_mm: f32,
    /// Side-to-side extent (x).
    pub breadth_mm: f32,
    /// The most anterior z (the front is toward −z).
    pub front_z_mm: f32,
    /// The most posterior z.
    pub back_z_mm: f32,
}

/// Why a section could not be taken.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum GirthError {
    #[error("the trunk has no cross-section at y = {y_mm} mm")]
    EmptySection { y_mm: f32 },
    #[error("the body has no trunk ({what})")]
    NoTrunk { what: &'static str },
}

/// The solids a section is cut from: a primitive body's, or a mesh's triangles.
#[derive(Debug)]
enum Solid {
    Primitives(Vec<Primitive>),
    /// Triangles sorted by their lowest corner, with that corner's and the highest
    /// corner's height.
    Triangles(Vec<([Vec3; 3], f32, f32)>),
}

/// The part of a body sections are cut from, prepared once for many levels.
#[derive(Debug)]
pub struct Slicer {
    solid: Solid,
    /// The tallest triangle's height span: a triangle that reaches a plane starts no
    /// lower than the plane minus this, where the scan of the sorted triangles begins.
    max_triangle_height: f32,
    /// Each primitive's height range (its bounding box's), to cut only those that reach
    /// the plane.
    y_ranges: Vec<(f32, f32)>,
}

impl Slicer {
    /// The solids of `body` whose part is one of `parts` (clothing never is).
    pub fn new(body: &Body, parts: &[Part]) -> Result<Slicer, GirthError> {
        if let Some(mesh) = &body.mesh {
            return Slicer::of_mesh(mesh, parts);
        }
        let primitives: Vec<Primitive> = body
            .primitives
            .iter()
            .zip(&body.parts)
            .filter(|(_, part)| parts.contains(part))
            .map(|(p, _)| *p)
            .collect();
        if primitives.is_empty() {
            return Err(GirthError::NoTrunk {
                what: "no primitive of those parts",
            });
        }
        let y_ranges = primitives
            .iter()
            .map(|p| {
                let corners = p.bounding_corners();
                corners
                    .iter()
                    .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), c| {
                        (lo.min(c.y), hi.max(c.y))
                    })
            })
            .collect();
        Ok(Slicer {
            solid: Solid::Primitives(primitives),
            max_triangle_height: 0.0,
            y_ranges,
        })
    }

    /// The triangles of `mesh` whose three corners all belong to `parts`.
    pub fn of_mesh(mesh: &TriMesh, parts: &[Part]) -> Result<Slicer, GirthError> {
        let mut triangles: Vec<([Vec3; 3], f32, f32)> = mesh
            .triangles
            .iter()
            .filter(|t| {
                t.iter().all(|&i| {
                    mesh.parts
                        .get(i as usize)
                        .is_some_and(|part| parts.contains(part))
                })
            })
            .map(|t| {
                let c = mesh.corners(t);
                let lo = c[0].y.min(c[1].y).min(c[2].y);
                let hi = c[0].y.max(c[1].y).max(c[2].y);
                (c, lo, hi)
            })
            .collect();
        if triangles.is_empty() {
            return Err(GirthError::NoTrunk {
                what: "no triangle of those parts",
            });
        }
        triangles.sort_by(|a, b| a.1.total_cmp(&b.1));
        let max_triangle_height = triangles
            .iter()
            .map(|(_, lo, hi)| hi - lo)
            .fold(0.0f32, f32::max);
        Ok(Slicer {
            solid: Solid::Triangles(triangles),
            max_triangle_height,
            y_ranges: Vec::new(),
        })
    }

    /// The section at height `y_mm`.
    pub fn section(&self, y_mm: f32) -> Result<TrunkSection, GirthError> {
        let points = match &self.solid {
            Solid::Primitives(primitives) => {
                let spanning: Vec<Primitive> = primitives
                    .iter()
                    .zip(&self.y_ranges)
                    .filter(|(_, (lo, hi))| (*lo..=*hi).contains(&y_mm))
                    .map(|(p, _)| *p)
                    .collect();
                primitive_outline(&spanning, y_mm)
            }
            Solid::Triangles(triangles) => mesh_outline(triangles, self.max_triangle_height, y_mm),
        };
        section_of_points(y_mm, &points).ok_or(GirthError::EmptySection { y_mm })
    }
}

/// Points on the outline of the union of `primitives` in the plane at `y`: from a point
/// inside the section's hull, the farthest point of the union along each of
/// [`SECTION_RAYS`] horizontal rays (exact: each convex primitive's interval along a
/// ray is closed-form). Every corner of the hull is the farthest point of the union on
/// the ray from an interior point through it, so the hull of these points converges to
/// the section's hull. The start is the centre of the primitives' boxes, then the hull's
/// centroid of a first pass (so the rays spread evenly even for a lopsided section).
/// `primitives` are those whose height range holds `y`.
fn primitive_outline(primitives: &[Primitive], y: f32) -> Vec<[f32; 2]> {
    if primitives.is_empty() {
        return Vec::new();
    }
    let mut sum = [0.0f32; 2];
    for p in primitives {
        let corners = p.bounding_corners();
        let lo = corners
            .iter()
            .fold(Vec3::repeat(f32::INFINITY), |a, c| a.inf(c));
        let hi = corners
            .iter()
            .fold(Vec3::repeat(f32::NEG_INFINITY), |a, c| a.sup(c));
        sum[0] += 0.5 * (lo.x + hi.x);
        sum[1] += 0.5 * (lo.z + hi.z);
    }
    let n = primitives.len() as f32;
    let start = [sum[0] / n, sum[1] / n];
    let first = farthest_along_rays(primitives, y, start, SECTION_RAYS / 4);
    let hull = convex_hull(&first);
    match hull_centroid(&hull) {
        Some(centre) => farthest_along_rays(primitives, y, centre, SECTION_RAYS),
        None => first,
    }
}

/// The farthest point of the union along `rays` horizontal rays from `from` (x, z).
fn farthest_along_rays(
    primitives: &[Primitive],
    y: f32,
    from: [f32; 2],
    rays: usize,
) -> Vec<[f32; 2]> {
    let origin = Vec3::new(from[0], y, from[1]);
    let mut points = Vec::with_capacity(rays);
    for k in 0..rays {
        let angle = std::f32::consts::TAU * k as f32 / rays as f32;
        let direction = Vec3::new(angle.cos(), 0.0, angle.sin());
        let reach = primitives
            .iter()
            .filter_map(|p| p.ray_interval(&origin, &direction))
            .map(|(_, t_out)| t_out)
            .filter(|t| *t > 0.0)
            .fold(f32::NEG_INFINITY, f32::max);
        if reach.is_finite() {
            points.push([from[0] + reach * direction.x, from[1] + reach * direction.z]);
        }
    }
    points
}

/// The ends of the segments in which the plane at `y` cuts `triangles` (sorted by their
/// lowest corner, none taller than `max_height`).
fn mesh_outline(triangles: &[([Vec3; 3], f32, f32)], max_height: f32, y: f32) -> Vec<[f32; 2]> {
    let first = triangles.partition_point(|(_, lo, _)| *lo < y - max_height);
    let mut points = Vec::new();
    for (corners, lo, hi) in &triangles[first..] {
        if *lo > y {
            break;
        }
        if *hi < y {
            continue;
        }
        for e in 0..3 {
            let (p, q) = (corners[e], corners[(e + 1) % 3]);
            let (dp, dq) = (p.y - y, q.y - y);
            if dp == 0.0 {
                points.push([p.x, p.z]);
            } else if dp * dq < 0.0 {
                let t = dp / (dp - dq);
                let at = p + (q - p) * t;
                points.push([at.x, at.z]);
            }
        }
    }
    points
}

fn section_of_points(y_mm: f32, points: &[[f32; 2]]) -> Option<TrunkSection> {
    let hull = convex_hull(points);
    if hull.len() < 3 {
        return None;
    }
    let girth = hull_perimeter(&hull);
    let (mut x0, mut x1, mut z0, mut z1) = (
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::INFINITY,
        f32::NEG_INFINITY,
    );
    for &[x, z] in &hull {
        x0 = x0.min(x);
        x1 = x1.max(x);
        z0 = z0.min(z);
        z1 = z1.max(z);
    }
    Some(TrunkSection {
        y_mm,
        hull,
        girth_mm: girth,
        depth_mm: z1 - z0,
        breadth_mm: x1 - x0,
        front_z_mm: z0,
        back_z_mm: z1,
    })
}

/// The convex hull of `points` (Andrew's monotone chain), counter-clockwise in (x, z),
/// without collinear points; fewer than 3 corners for a degenerate set.
#[must_use]
pub fn convex_hull(points: &[[f32; 2]]) -> Vec<[f32; 2]> {
    let mut p: Vec<[f32; 2]> = points
        .iter()
        .copied()
        .filter(|q| q[0].is_finite() && q[1].is_finite())
        .collect();
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: [f32; 2], a: [f32; 2], b: [f32; 2]| {
        f64::from(a[0] - o[0]) * f64::from(b[1] - o[1])
            - f64::from(a[1] - o[1]) * f64::from(b[0] - o[0])
    };
    let mut hull: Vec<[f32; 2]> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f32; 2]>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for &q in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0
            {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

/// The perimeter of a closed polygon.
#[must_use]
pub fn hull_perimeter(hull: &[[f32; 2]]) -> f32 {
    let n = hull.len();
    (0..n)
        .map(|i| {
            let (a, b) = (hull[i], hull[(i + 1) % n]);
            f64::from(a[0] - b[0]).hypot(f64::from(a[1] - b[1]))
        })
        .sum::<f64>() as f32
}

/// The area centroid of a convex polygon, if it has an area.
fn hull_centroid(hull: &[[f32; 2]]) -> Option<[f32; 2]> {
    let n = hull.len();
    let (mut area, mut cx, mut cz) = (0.0f64, 0.0f64, 0.0f64);
    for i in 0..n {
        let (a, b) = (hull[i], hull[(i + 1) % n]);
        let w = f64::from(a[0]) * f64::from(b[1]) - f64::from(b[0]) * f64::from(a[1]);
        area += w;
        cx += (f64::from(a[0]) + f64::from(b[0])) * w;
        cz += (f64::from(a[1]) + f64::from(b[1])) * w;
    }
    (area.abs() > 1e-6).then(|| [(cx / (3.0 * area)) as f32, (cz / (3.0 * area)) as f32])
}

/// A band of heights as fractions of stature, `lo..=hi`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Band {
    pub lo: f32,
    pub hi: f32,
}

impl Band {
    fn union(self, other: Band) -> Band {
        Band {
            lo: self.lo.min(other.lo),
            hi: self.hi.max(other.hi),
        }
    }
}

/// Where each level is searched for, as fractions of the body's stature. From the
/// ANSUR II tables (`data/anthropometry/ansur2-{male,female}.csv`): per row, a height
/// column over `stature`; the mean and the sample SD of that ratio over the sex's table
/// (the test `the_bands_are_the_ansur_ratios` recomputes every number from the embedded
/// tables):
///
/// | ratio to stature        | male mean | SD     | female mean | SD     |
/// |-------------------------|-----------|--------|-------------|--------|
/// | `axillaheight`          | 0.7567    | 0.0090 | 0.7607      | 0.0092 |
/// | `chestheight`           | 0.7351    | 0.0105 | 0.7194      | 0.0140 |
/// | `tenthribheight`        | 0.6380    | 0.0120 | 0.6485      | 0.0111 |
/// | `iliocristaleheight`    | 0.6044    | 0.0128 | 0.6113      | 0.0129 |
/// | `buttockheight`         | 0.5054    | 0.0164 | 0.5118      | 0.0156 |
///
/// Each bound is a landmark's mean ± 2 SD (97.7 % of people have the landmark on the
/// far side of the bound):
/// - chest: from the nipples' mean − 2 SD (`chestheight`) up to the armpits' mean − 2 SD
///   (`axillaheight`), so that "under the armpits" holds for nearly every body (above
///   its armpit a primitive body's trunk is its shoulder girdle, as wide as the
///   acromia); a chest whose greatest girth lies higher is taken at the band's top;
/// - natural waist: between the lower ribs and the iliac crest, from the crest's
///   mean − 2 SD (`iliocristaleheight`) to the tenth rib's mean + 2 SD (`tenthribheight`);
/// - hips: the buttocks' protrusion, `buttockheight`'s mean ± 2 SD.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bands {
    pub chest: Band,
    pub waist: Band,
    pub hip: Band,
}

/// ANSUR II's mean and SD of `column / stature` (see [`Bands`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StatureRatio {
    pub column: &'static str,
    pub mean: f32,
    pub sd: f32,
}

/// The ratios of [`Bands`], male then female.
pub const ANSUR_RATIOS: [[StatureRatio; 5]; 2] = [
    [
        StatureRatio {
            column: "axillaheight",
            mean: 0.7567,
            sd: 0.0090,
        },
        StatureRatio {
            column: "chestheight",
            mean: 0.7351,
            sd: 0.0105,
        },
        StatureRatio {
            column: "tenthribheight",
            mean: 0.6380,
            sd: 0.0120,
        },
        StatureRatio {
            column: "iliocristaleheight",
            mean: 0.6044,
            sd: 0.0128,
        },
        StatureRatio {
            column: "buttockheight",
            mean: 0.5054,
            sd: 0.0164,
        },
    ],
    [
        StatureRatio {
            column: "axillaheight",
            mean: 0.7607,
            sd: 0.0092,
        },
        StatureRatio {
            column: "chestheight",
            mean: 0.7194,
            sd: 0.0140,
        },
        StatureRatio {
            column: "tenthribheight",
            mean: 0.6485,
            sd: 0.0111,
        },
        StatureRatio {
            column: "iliocristaleheight",
            mean: 0.6113,
            sd: 0.0129,
        },
        StatureRatio {
            column: "buttockheight",
            mean: 0.5118,
            sd: 0.0156,
        },
    ],
];

/// How many SDs beyond a landmark's mean a band reaches.
const BAND_SDS: f32 = 2.0;

impl Bands {
    /// The bands of `sex`.
    #[must_use]
    pub fn for_sex(sex: Sex) -> Bands {
        let [axilla, chest, rib, crest, buttock] = ANSUR_RATIOS[match sex {
            Sex::Male => 0,
            Sex::Female => 1,
        }];
        let above = |r: StatureRatio| r.mean + BAND_SDS * r.sd;
        let below = |r: StatureRatio| r.mean - BAND_SDS * r.sd;
        Bands {
            chest: Band {
                lo: below(chest),
                hi: below(axilla),
            },
            waist: Band {
                lo: below(crest),
                hi: above(rib),
            },
            hip: Band {
                lo: below(buttock),
                hi: above(buttock),
            },
        }
    }

    /// Bands for a body of unknown sex: each the union of the two sexes'.
    #[must_use]
    pub fn either_sex() -> Bands {
        let (m, f) = (Bands::for_sex(Sex::Male), Bands::for_sex(Sex::Female));
        Bands {
            chest: m.chest.union(f.chest),
            waist: m.waist.union(f.waist),
            hip: m.hip.union(f.hip),
        }
    }
}

/// Which level the chest girth is taken at (ISO 8559-1).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ChestRule {
    /// Chest girth (men): the maximum horizontal girth under the armpits, the greatest
    /// in the chest band.
    MaxGirth,
    /// Bust girth (women): across the bust points, the level of the chest's most
    /// anterior point in the chest band.
    BustPoint,
}

impl ChestRule {
    /// ISO 8559-1's rule for `sex`.
    #[must_use]
    pub fn for_sex(sex: Sex) -> ChestRule {
        match sex {
            Sex::Male => ChestRule::MaxGirth,
            Sex::Female => ChestRule::BustPoint,
        }
    }
}

/// The coarse search step (mm) and the fine grid's, before a golden-section refinement
/// to [`REFINED_MM`].
pub const COARSE_STEP_MM: f32 = 5.0;
pub const FINE_STEP_MM: f32 = 1.0;
pub const REFINED_MM: f32 = 0.05;

/// A body's true girths (mm) and the levels they were taken at (heights above the
/// floor); NaN where a section could not be taken.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Girths {
    pub chest_mm: f32,
    pub waist_mm: f32,
    pub hip_mm: f32,
    /// Front-to-back extent of the trunk's section at the chest level.
    pub chest_depth_mm: f32,
    pub chest_level_mm: f32,
    pub waist_level_mm: f32,
    pub hip_level_mm: f32,
}

impl Girths {
    /// The chest girth, if its section was found (contract 2's `chest_girth_mm`).
    #[must_use]
    pub fn chest(&self) -> Option<f32> {
        finite(self.chest_mm)
    }
    /// The waist girth, if found (`waist_girth_mm`).
    #[must_use]
    pub fn waist(&self) -> Option<f32> {
        finite(self.waist_mm)
    }
    /// The hip girth, if found (`hip_girth_mm`).
    #[must_use]
    pub fn hip(&self) -> Option<f32> {
        finite(self.hip_mm)
    }
    /// The chest depth, if found (`chest_depth_mm`).
    #[must_use]
    pub fn chest_depth(&self) -> Option<f32> {
        finite(self.chest_depth_mm)
    }

    const NONE: Girths = Girths {
        chest_mm: f32::NAN,
        waist_mm: f32::NAN,
        hip_mm: f32::NAN,
        chest_depth_mm: f32::NAN,
        chest_level_mm: f32::NAN,
        waist_level_mm: f32::NAN,
        hip_level_mm: f32::NAN,
    };
}

fn finite(v: f32) -> Option<f32> {
    v.is_finite().then_some(v)
}

/// The girths of a body of unknown sex: [`Bands::either_sex`], the chest by
/// [`ChestRule::MaxGirth`].
#[must_use]
pub fn girths_of(body: &Body) -> Girths {
    girths_with(body, &Bands::either_sex(), ChestRule::MaxGirth)
}

/// The girths of a body of `sex`: its bands and ISO 8559-1's chest rule for it.
#[must_use]
pub fn girths_for(body: &Body, sex: Sex) -> Girths {
    girths_with(body, &Bands::for_sex(sex), ChestRule::for_sex(sex))
}

/// The girths of `body`, searched in `bands` of its stature (floor to vertex):
/// - chest by `chest_rule`, trunk only; the chest depth at that level;
/// - waist: the smallest trunk girth in the waist band (the natural waist);
/// - hip: the level of the buttocks' greatest posterior protrusion (the most
///   posterior point of the trunk and thighs, [`HIP_PARTS`]), the girth there.
///
/// Each search samples its band every [`COARSE_STEP_MM`] or less, then a
/// [`FINE_STEP_MM`] grid about the best sample, then a golden-section search.
#[must_use]
pub fn girths_with(body: &Body, bands: &Bands, chest_rule: ChestRule) -> Girths {
    girths_of_slicers(
        body.vertex.y,
        Slicer::new(body, TRUNK_PARTS),
        Slicer::new(body, HIP_PARTS),
        bands,
        chest_rule,
    )
}

/// [`girths_for`] of a mesh body's surface (a [`crate::mesh_body::MeshShape`]'s, before
/// it is a [`Body`]): its stature is its highest vertex.
#[must_use]
pub fn mesh_girths_for(mesh: &TriMesh, sex: Sex) -> Girths {
    let stature = mesh
        .vertices
        .iter()
        .map(|v| v.y)
        .fold(f32::NEG_INFINITY, f32::max);
    girths_of_slicers(
        stature,
        Slicer::of_mesh(mesh, TRUNK_PARTS),
        Slicer::of_mesh(mesh, HIP_PARTS),
        &Bands::for_sex(sex),
        ChestRule::for_sex(sex),
    )
}

fn girths_of_slicers(
    stature: f32,
    trunk: Result<Slicer, GirthError>,
    hips: Result<Slicer, GirthError>,
    bands: &Bands,
    chest_rule: ChestRule,
) -> Girths {
    let mut g = Girths::NONE;
    if !(stature.is_finite() && stature > 0.0) {
        return g;
    }
    let mm = |b: Band| (b.lo * stature, b.hi * stature);
    if let Ok(trunk) = trunk {
        let chest = match chest_rule {
            ChestRule::MaxGirth => search(&trunk, mm(bands.chest), |s| s.girth_mm),
            ChestRule::BustPoint => search(&trunk, mm(bands.chest), |s| -s.front_z_mm),
        };
        if let Some(s) = chest {
            g.chest_mm = s.girth_mm;
            g.chest_depth_mm = s.depth_mm;
            g.chest_level_mm = s.y_mm;
        }
        if let Some(s) = search(&trunk, mm(bands.waist), |s| -s.girth_mm) {
            g.waist_mm = s.girth_mm;
            g.waist_level_mm = s.y_mm;
        }
    }
    if let Ok(hips) = hips
        && let Some(s) = search(&hips, mm(bands.hip), |s| s.back_z_mm)
    {
        g.hip_mm = s.girth_mm;
        g.hip_level_mm = s.y_mm;
    }
    g
}

/// The section in `lo..=hi` (mm) where `value` is greatest (the lowest such level on a
/// plateau), `None` when no level of the band has a section.
fn search(
    slicer: &Slicer,
    (lo, hi): (f32, f32),
    value: impl Fn(&TrunkSection) -> f32,
) -> Option<TrunkSection> {
    if !(lo.is_finite() && hi.is_finite() && hi >= lo) {
        return None;
    }
    let at = |y: f32| {
        slicer
            .section(y)
            .ok()
            .map(|s| (value(&s), s))
            .filter(|(v, _)| v.is_finite())
    };
    let steps = ((hi - lo) / COARSE_STEP_MM).ceil().max(1.0) as usize;
    let step = (hi - lo) / steps as f32;
    let mut best: Option<(f32, TrunkSection)> = None;
    for k in 0..=steps {
        let Some((v, s)) = at(lo + step * k as f32) else {
            continue;
        };
        if best.as_ref().is_none_or(|(b, _)| v > *b) {
            best = Some((v, s));
        }
    }
    let (_, coarse) = best?;
    // A 1 mm grid over the coarse step either side.
    let (f_lo, f_hi) = ((coarse.y_mm - step).max(lo), (coarse.y_mm + step).min(hi));
    let n = ((f_hi - f_lo) / FINE_STEP_MM).ceil().max(1.0) as usize;
    let fine_step = (f_hi - f_lo) / n as f32;
    let mut best = (value(&coarse), coarse);
    for k in 0..=n {
        if let Some((v, s)) = at(f_lo + fine_step * k as f32)
            && v > best.0
        {
            best = (v, s);
        }
    }
    // Golden section over the fine step either side.
    let (mut a, mut b) = (
        (best.1.y_mm - fine_step).max(lo),
        (best.1.y_mm + fine_step).min(hi),
    );
    let ratio = 0.5 * (5.0f32.sqrt() - 1.0);
    let score = |y: f32| at(y).map_or(f32::NEG_INFINITY, |(v, _)| v);
    let (mut c, mut d) = (b - ratio * (b - a), a + ratio * (b - a));
    let (mut fc, mut fd) = (score(c), score(d));
    while b - a > REFINED_MM {
        if fc >= fd {
            b = d;
            d = c;
            fd = fc;
            c = b - ratio * (b - a);
            fc = score(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + ratio * (b - a);
            fd = score(d);
        }
    }
    if let Some((v, s)) = at(0.5 * (a + b))
        && v > best.0
    {
        best = (v, s);
    }
    Some(best.1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anthropometry::{embedded_subject, load_embedded};
    use crate::body::Pose;
    use crate::geometry::Section;
    use crate::mesh_body::BodyModel;

    /// A body whose only part is `primitives`, all trunk (the rest of a built body's
    /// fields kept, they play no part in a section).
    fn trunk_body(primitives: Vec<Primitive>) -> Body {
        let s = embedded_subject(Sex::Male, 0).unwrap();
        let mut body = Body::build(&s, Pose::APose, 0.0);
        body.parts = vec![Part::Trunk; primitives.len()];
        body.primitives = primitives;
        body
    }

    /// Ramanujan's second approximation of an ellipse's perimeter (relative error below
    /// 1e-9 for these eccentricities).
    fn ellipse_perimeter(a: f32, b: f32) -> f32 {
        let (a, b) = (f64::from(a), f64::from(b));
        let h = ((a - b) / (a + b)).powi(2);
        (std::f64::consts::PI * (a + b) * (1.0 + 3.0 * h / (10.0 + (4.0 - 3.0 * h).sqrt()))) as f32
    }

    #[test]
    fn an_elliptic_frustum_s_section_is_its_ellipse() {
        let (lower, upper) = (
            Section {
                y: 900.0,
                half_breadth: 170.0,
                half_depth: 120.0,
            },
            Section {
                y: 1300.0,
                half_breadth: 150.0,
                half_depth: 110.0,
            },
        );
        let frustum = Primitive::elliptic_frustum(12.0, -30.0, lower, upper);
        let slicer = Slicer::new(&trunk_body(vec![frustum]), TRUNK_PARTS).unwrap();
        // One breadth/depth ratio for the frustum (the mean of the ends'); the semi-axes
        // run linearly in height.
        let ratio = 0.5 * (170.0 / 120.0 + 150.0 / 110.0);
        for y in [900.5, 1000.0, 1177.7, 1299.5] {
            let t = (y - 900.0) / 400.0;
            let a = 170.0 + (150.0 - 170.0) * t;
            let b = a / ratio;
            let s = slicer.section(y).unwrap();
            let expected = ellipse_perimeter(a, b);
            assert!(
                (s.girth_mm - expected).abs() < 0.2,
                "{y}: {} vs {expected}",
                s.girth_mm
            );
            assert!(
                (s.breadth_mm - 2.0 * a).abs() < 0.2,
                "{y}: {}",
                s.breadth_mm
            );
            assert!((s.depth_mm - 2.0 * b).abs() < 0.2, "{y}: {}", s.depth_mm);
            assert!((s.front_z_mm - (-30.0 - b)).abs() < 0.2, "{}", s.front_z_mm);
        }
        assert_eq!(
            slicer.section(1400.0).unwrap_err(),
            GirthError::EmptySection { y_mm: 1400.0 }
        );
    }

    #[test]
    fn the_hull_bridges_a_concave_section_as_a_tape_does() {
        // Two vertical cylinders of radius 60 whose axes are 200 mm apart, touching
        // nowhere: the tape's girth is both half-circles plus two straight spans.
        let disc = |x: f32| {
            let end = |y| Section {
                y,
                half_breadth: 60.0,
                half_depth: 60.0,
            };
            Primitive::elliptic_frustum(x, 0.0, end(0.0), end(500.0))
        };
        let body = trunk_body(vec![disc(-100.0), disc(100.0)]);
        let s = Slicer::new(&body, TRUNK_PARTS)
            .unwrap()
            .section(250.0)
            .unwrap();
        let expected = std::f32::consts::TAU * 60.0 + 2.0 * 200.0;
        assert!((s.girth_mm - expected).abs() < 0.2, "{}", s.girth_mm);
        assert!((s.breadth_mm - 320.0).abs() < 0.2, "{}", s.breadth_mm);
        // The outline (both circles) is 2 · 2π · 60 long: the tape takes the hull instead.
        assert!(s.girth_mm - 2.0 * std::f32::consts::TAU * 60.0 > 20.0);
    }

    #[test]
    fn a_mesh_section_is_the_polygon_the_plane_cuts() {
        // The octahedron |x| + |y| + |z| <= 100 cut at y = 40: the square of half-diagonal
        // 60, perimeter 4 · 60 · √2.
        let mesh = crate::mesh::tests::octahedron(100.0);
        let s = Slicer::of_mesh(&mesh, TRUNK_PARTS)
            .unwrap()
            .section(40.0)
            .unwrap();
        let expected = 4.0 * 60.0 * std::f32::consts::SQRT_2;
        assert!((s.girth_mm - expected).abs() < 1e-3, "{}", s.girth_mm);
        assert!((s.depth_mm - 120.0).abs() < 1e-3);
        // No trunk triangle: an error, not a panic.
        let mut legs = mesh.clone();
        legs.parts = vec![Part::Leg; legs.parts.len()];
        assert!(Slicer::of_mesh(&legs, TRUNK_PARTS).is_err());
    }

    #[test]
    fn a_body_without_a_trunk_has_nan_girths() {
        let mut body = trunk_body(Vec::new());
        body.parts.clear();
        let g = girths_of(&body);
        assert!(g.chest_mm.is_nan() && g.waist_mm.is_nan() && g.hip_mm.is_nan());
        assert_eq!(g.chest(), None);
    }

    #[test]
    fn the_bands_are_the_ansur_ratios() {
        for (i, sex) in [Sex::Male, Sex::Female].into_iter().enumerate() {
            let rows = load_embedded(sex).unwrap();
            for ratio in ANSUR_RATIOS[i] {
                let column = |s: &crate::anthropometry::AnsurSubject| match ratio.column {
                    "axillaheight" => s.axilla_height_mm,
                    "chestheight" => s.chest_height_mm,
                    "tenthribheight" => s.tenth_rib_height_mm,
                    "iliocristaleheight" => s.iliocristale_height_mm,
                    "buttockheight" => s.buttock_height_mm,
                    other => panic!("{other}"),
                };
                let r: Vec<f64> = rows
                    .iter()
                    .map(|s| f64::from(column(s)) / f64::from(s.stature_mm))
                    .collect();
                let n = r.len() as f64;
                let mean = r.iter().sum::<f64>() / n;
                let sd = (r.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
                assert!(
                    (mean - f64::from(ratio.mean)).abs() < 6e-5,
                    "{sex} {}: {mean}",
                    ratio.column
                );
                assert!(
                    (sd - f64::from(ratio.sd)).abs() < 6e-5,
                    "{sex} {}: {sd}",
                    ratio.column
                );
            }
            let b = Bands::for_sex(sex);
            assert!(b.hip.hi < b.waist.lo && b.waist.hi < b.chest.lo, "{b:?}");
        }
    }

    fn check_levels(what: &str, g: &Girths, stature: f32, bands: &Bands) {
        let inside = |level: f32, band: Band| {
            let f = level / stature;
            f >= band.lo - 1e-4 && f <= band.hi + 1e-4
        };
        assert!(inside(g.chest_level_mm, bands.chest), "{what}: {g:?}");
        assert!(inside(g.waist_level_mm, bands.waist), "{what}: {g:?}");
        assert!(inside(g.hip_level_mm, bands.hip), "{what}: {g:?}");
        assert!(
            g.hip_level_mm < g.waist_level_mm && g.waist_level_mm < g.chest_level_mm,
            "{what}: {g:?}"
        );
        for v in [g.chest_mm, g.waist_mm, g.hip_mm] {
            assert!((500.0..1800.0).contains(&v), "{what}: {g:?}");
        }
        assert!((150.0..450.0).contains(&g.chest_depth_mm), "{what}: {g:?}");
    }

    #[test]
    fn primitive_girths_lie_in_their_bands_and_ignore_the_arms_pose() {
        for (sex, row) in [
            (Sex::Male, 0),
            (Sex::Male, 1),
            (Sex::Male, 4081),
            (Sex::Female, 3),
            (Sex::Female, 10),
            (Sex::Female, 1985),
        ] {
            let s = embedded_subject(sex, row).unwrap();
            let a = girths_for(&Body::build(&s, Pose::APose, 0.0), sex);
            check_levels(
                &format!("{sex} {row}"),
                &a,
                s.stature_mm,
                &Bands::for_sex(sex),
            );
            for pose in [Pose::TPose, Pose::ArmsDown] {
                let g = girths_for(&Body::build(&s, pose, 0.0), sex);
                for (x, y) in [
                    (a.chest_mm, g.chest_mm),
                    (a.waist_mm, g.waist_mm),
                    (a.hip_mm, g.hip_mm),
                    (a.chest_depth_mm, g.chest_depth_mm),
                ] {
                    assert!((x - y).abs() < 1.0, "{sex} {row} {pose:?}: {a:?} vs {g:?}");
                }
            }
        }
    }

    #[test]
    fn with_the_arms_in_the_section_the_arms_down_chest_would_differ() {
        // The part filter is what makes the girths pose-free: trunk and arms together
        // give an arms-down chest unlike the A-pose's.
        let s = embedded_subject(Sex::Male, 0).unwrap();
        let y = s.chest_height_mm - 5.0;
        let with_arms = |pose| {
            Slicer::new(&Body::build(&s, pose, 0.0), &[Part::Trunk, Part::Arm])
                .unwrap()
                .section(y)
                .unwrap()
                .girth_mm
        };
        let trunk = |pose| {
            Slicer::new(&Body::build(&s, pose, 0.0), TRUNK_PARTS)
                .unwrap()
                .section(y)
                .unwrap()
                .girth_mm
        };
        assert!((with_arms(Pose::ArmsDown) - with_arms(Pose::APose)).abs() > 10.0);
        assert!((trunk(Pose::ArmsDown) - trunk(Pose::APose)).abs() < 1e-3);
    }

    #[test]
    fn mesh_girths_lie_in_their_bands_near_the_row_s_tape() {
        let model = BodyModel::embedded().unwrap();
        for (sex, row) in [
            (Sex::Male, 0),
            (Sex::Male, 17),
            (Sex::Female, 3),
            (Sex::Female, 1057),
        ] {
            let s = embedded_subject(sex, row).unwrap();
            let shape = model.posed(&model.phenotype_for(&s));
            let body = Body::from_mesh(&shape);
            let g = girths_for(&body, sex);
            check_levels(
                &format!("mesh {sex} {row}"),
                &g,
                body.vertex.y,
                &Bands::for_sex(sex),
            );
            assert_eq!(g, mesh_girths_for(&shape.mesh, sex));
            // Built to stature, mass and muscularity only, not to the tape columns: a
            // plausible, not a tight, agreement.
            for (truth, tape) in [
                (g.chest_mm, s.chest_circumference_mm),
                (g.waist_mm, s.waist_circumference_mm),
                (g.hip_mm, s.buttock_circumference_mm),
            ] {
                let r = truth / tape;
                assert!((0.75..1.3).contains(&r), "mesh {sex} {row}: {g:?} vs {s:?}");
            }
            // The truth of the mesh carries them.
            let truth = shape.truth();
            assert_eq!(truth.chest_girth_mm, Some(g.chest_mm));
            assert_eq!(truth.hip_girth_mm, Some(g.hip_mm));
        }
    }
}
