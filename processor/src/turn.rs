//! Girths from a shopper who turns in place: the back is then seen, not modelled.
//!
//! A body-scanning booth asks the shopper to turn; fitroom's kiosk can ask for a quarter
//! turn out and back. Every frame, whichever way the shopper faces, gives each slice's
//! silhouette width across the camera ([`crate::girths::Sections`]): the caliper width
//! `w(φ)` of that cross-section in the direction the camera sees across, at the body's
//! yaw `φ` (from the tracked shoulders and hips). By Cauchy's formula the perimeter of a
//! convex figure is the integral of its caliper width over half a turn,
//! `P = ∫₀^π w(φ) dφ`, which for the convex hull is what a tape measures (ISO 8559-1). A
//! body is near mirror-symmetric left to right, so `w(φ) = w(π − φ)` and
//! `P = 2 ∫₀^{π/2} w(φ) dφ`: a quarter turn sees every width the tape needs. The section's
//! depth (the chest depth) is `w(π/2)`, the width seen from the side.
//!
//! [`TurnFusion`] keeps each slice's mean width per [`YAW_BIN_DEG`] bin of the folded yaw
//! (a yaw and its mirror image, or its opposite, give the same width) over heights above
//! the floor, for one shopper: a new subject label, or a break in the frames of more
//! than [`RESET_GAP_FRAMES`], starts afresh. A frame's width joins only where both of the
//! slice's silhouette edges are the torso's own (`crate::girths`: no arm across an edge,
//! by the silhouette and by the arm's joints; no hand in front of one), and a width wider
//! than the rectangle of the slice's widths facing the camera and side-on is left out
//! (no convex section has one). Once a slice has widths from facing the camera to side-on
//! with no gap wider than [`MAX_YAW_GAP_DEG`], its perimeter is the integral of the
//! widths, an ellipse's width between the bins' mean yaws and level beyond the first and
//! last. Each level is found as the front-only estimate finds it
//! ([`crate::girths::BANDS`] of the measured stature, the greatest or smallest girth
//! after a three-slice moving mean), on the fused girths, once half its band's slices
//! are fused; a level that is not keeps the front's estimate. No constant of the fusion
//! is fitted: the formula is geometry, and the assumptions about the body are its
//! left-right symmetry and, across a gap of yaws, an elliptic change of width.
//!
//! Allocation-free after [`TurnFusion::new`]: the fusion is a fixed table of sums.

use fitroom_shared_types::{FloorPlane, Joint, JointSample, NotMeasuredReason};

use crate::floor::dot;
use crate::girths::{BANDS, LEVELS, Sections, pick_level};
use crate::shoulders::BodyFrame;

/// Width of one bin of the folded yaw, degrees.
pub const YAW_BIN_DEG: f32 = 5.0;
/// Bins from facing the camera (0°) to side-on (90°).
pub const YAW_BINS: usize = 18;
/// The widest gap between two yaws (their bins' mean yaws) a slice's widths may be
/// interpolated across, degrees. The interpolant is an ellipse's width; over 30° a convex
/// section as boxy as a rounded rectangle differs from it by a few mm of girth, over 60° by
/// tens (an arm in A-pose hides the chest's edges from about 25° to 85°: such a slice is
/// not fused, and its level keeps the front's estimate).
pub const MAX_YAW_GAP_DEG: f32 = 30.0;
/// A slice is fused from facing the camera to side-on: its first yaw bin must start
/// below this, its last end above 90° less this.
pub const MAX_END_GAP_DEG: f32 = 10.0;
/// How far (a fraction) a width may exceed its section's rectangle bound before it is
/// taken for an arm across an edge: the frames' noise on a bin's mean width.
pub const BOX_TOLERANCE: f32 = 0.02;
/// Thickness of one fused slice, mm (the front-only slices' [`crate::girths::SLICE_MM`]).
pub const HEIGHT_BIN_MM: f32 = 10.0;
/// The lowest height fused, mm: a 1.30 m shopper's hip band starts above it.
pub const HEIGHT_FROM_MM: f32 = 600.0;
/// Slices fused, up to 1.90 m (a 2.5 m shopper's chest band ends below it).
pub const HEIGHT_BINS: usize = 130;
/// A gap in one shopper's frames longer than this (3 s at 30 fps: they stepped out) starts
/// the fusion afresh.
pub const RESET_GAP_FRAMES: u64 = 90;

/// The body's yaw from facing the camera, degrees in (−180, 180]: the direction of the
/// line from the right to the left shoulder and hip (their mean), in the floor's
/// horizontal plane (a level camera's when there is no floor). 0 facing the camera; a
/// mirrored image (left and right swapped) reads 180. `None` without a shoulder or hip
/// pair.
#[must_use]
pub fn body_yaw_deg(joints: &[JointSample], floor: Option<&FloorPlane>) -> Option<f32> {
    let frame = BodyFrame::of(floor);
    let lateral = frame.lateral();
    let tracked = |j: Joint| {
        joints
            .get(j.index())
            .filter(|s| s.confidence > 0.0 && s.position_mm.iter().all(|c| c.is_finite()))
            .map(|s| s.position_mm)
    };
    let (mut across, mut along, mut pairs) = (0.0f32, 0.0f32, 0u32);
    for (left, right) in [
        (Joint::LeftShoulder, Joint::RightShoulder),
        (Joint::LeftHip, Joint::RightHip),
    ] {
        let (Some(l), Some(r)) = (tracked(left), tracked(right)) else {
            continue;
        };
        let d = [l[0] - r[0], l[1] - r[1], l[2] - r[2]];
        let (x, z) = (dot(lateral, d), dot(frame.forward, d));
        let norm = x.hypot(z);
        if norm > 1.0 {
            across += x / norm;
            along += z / norm;
            pairs += 1;
        }
    }
    // Facing the camera, the shopper's left is on the camera's +X side.
    (pairs > 0).then(|| along.atan2(across).to_degrees())
}

/// A yaw folded into [0°, 90°]: the direction whose caliper width it sees, the same for
/// `φ`, `−φ` (the mirror image) and `φ ± 180°` (the opposite side).
#[must_use]
pub fn folded_yaw_deg(yaw_deg: f32) -> f32 {
    let a = yaw_deg.abs() % 180.0;
    if a > 90.0 { 180.0 - a } else { a }
}

#[derive(Clone, Copy, Debug, Default)]
struct Cell {
    sum_width_mm: f32,
    sum_yaw_deg: f32,
    n: u32,
}

/// The fused girths of a turn, mm: each level once at least half its band's slices are
/// fused, `None` before.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TurnGirths {
    /// Chest, waist, hips.
    pub girths_mm: [Option<f32>; 3],
    /// The chest's depth, front to back: its width seen side-on.
    pub chest_depth_mm: Option<f32>,
    /// The levels' heights above the floor, mm.
    pub heights_mm: [Option<f32>; 3],
}

impl TurnGirths {
    /// Whether any level is fused.
    #[must_use]
    pub fn any(&self) -> bool {
        self.girths_mm.iter().any(Option::is_some)
    }
}

/// One shopper's widths by height and yaw (see the module docs).
#[derive(Clone, Debug)]
pub struct TurnFusion {
    cells: Box<[[Cell; YAW_BINS]; HEIGHT_BINS]>,
    subject: u32,
    last_frame: Option<u64>,
    /// The smallest folded yaw seen since the shopper stepped in, degrees.
    squarest_deg: f32,
}

impl Default for TurnFusion {
    fn default() -> Self {
        Self::new()
    }
}

impl TurnFusion {
    #[must_use]
    pub fn new() -> Self {
        Self {
            cells: Box::new([[Cell::default(); YAW_BINS]; HEIGHT_BINS]),
            subject: 0,
            last_frame: None,
            squarest_deg: f32::INFINITY,
        }
    }

    /// Forgets every width.
    pub fn reset(&mut self) {
        self.cells
            .iter_mut()
            .for_each(|row| row.fill(Cell::default()));
        self.last_frame = None;
        self.squarest_deg = f32::INFINITY;
    }

    /// How far a frame seen at `yaw_deg` is turned from the way this shopper has faced the
    /// camera most squarely since stepping in (the smallest folded yaw seen, this frame's
    /// included once [`add`](Self::add)ed), degrees: 0 for a shopper standing still
    /// however the camera is set up relative to where shoppers face.
    #[must_use]
    pub fn turned_from_facing_deg(&self, yaw_deg: f32) -> f32 {
        let folded = folded_yaw_deg(yaw_deg);
        if self.squarest_deg.is_finite() {
            (folded - self.squarest_deg).max(0.0)
        } else {
            0.0
        }
    }

    /// Follows the frames: frame `frame_id` of `subject` starts afresh when it is another
    /// shopper's, or comes more than [`RESET_GAP_FRAMES`] after (or before) the last.
    pub fn follow(&mut self, subject: u32, frame_id: u64) {
        let gap = self
            .last_frame
            .map(|last| frame_id < last || frame_id - last > RESET_GAP_FRAMES);
        if subject != self.subject || gap.unwrap_or(false) {
            self.reset();
            self.subject = subject;
        }
        self.last_frame = Some(frame_id);
    }

    /// Adds one frame's widths, seen at the body's yaw `yaw_deg`.
    pub fn add(&mut self, yaw_deg: f32, sections: &Sections) {
        let folded = folded_yaw_deg(yaw_deg);
        if !folded.is_finite() {
            return;
        }
        self.squarest_deg = self.squarest_deg.min(folded);
        let bin = ((folded / YAW_BIN_DEG) as usize).min(YAW_BINS - 1);
        for (height_mm, width_mm) in sections.measured() {
            let Some(row) = height_row(height_mm) else {
                continue;
            };
            let cell = &mut self.cells[row][bin];
            cell.sum_width_mm += width_mm;
            cell.sum_yaw_deg += folded;
            cell.n += 1;
        }
    }

    /// The fused slice at `height_mm`: its mean width in each yaw bin that has one, as
    /// (mean folded yaw in degrees, width in mm), from facing the camera to side-on.
    pub fn widths_at(&self, height_mm: f32) -> impl Iterator<Item = (f32, f32)> + '_ {
        height_row(height_mm)
            .into_iter()
            .flat_map(|row| self.row_widths(row))
    }

    fn row_widths(&self, row: usize) -> impl Iterator<Item = (f32, f32)> + '_ {
        self.cells[row].iter().filter(|c| c.n > 0).map(|c| {
            let k = 1.0 / c.n as f32;
            (c.sum_yaw_deg * k, c.sum_width_mm * k)
        })
    }

    /// The fused slice at `height_mm`: its girth (the convex hull's perimeter) and its
    /// side-on width, mm, once its widths cover the quarter turn.
    #[must_use]
    pub fn girth_at(&self, height_mm: f32) -> Option<(f32, f32)> {
        height_row(height_mm).and_then(|row| self.slice(row))
    }

    /// The slice's perimeter and side-on width, when its widths cover the quarter turn.
    fn slice(&self, row: usize) -> Option<(f32, f32)> {
        let mut points = [(0.0f32, 0.0f32); YAW_BINS];
        let mut n = 0usize;
        for (point, p) in points.iter_mut().zip(self.row_widths(row)) {
            *point = p;
            n += 1;
        }
        let (first, last) = (*points[..n].first()?, *points[..n].last()?);
        if first.0 > MAX_END_GAP_DEG || last.0 < 90.0 - MAX_END_GAP_DEG {
            return None;
        }
        // A convex section lies inside the rectangle of its widths facing the camera and
        // side-on, so no width can exceed that rectangle's,
        // `w(φ) ≤ w(0°) |cos φ| + w(90°) |sin φ|`: a wider one had an arm across an edge
        // the tests of each frame missed, and is left out.
        let mut kept = 0usize;
        for i in 0..n {
            let (phi, w) = points[i];
            let (sin, cos) = phi.to_radians().sin_cos();
            if w <= (first.1 * cos + last.1 * sin) * (1.0 + BOX_TOLERANCE) {
                points[kept] = points[i];
                kept += 1;
            }
        }
        let points = &points[..kept];
        if points.windows(2).any(|w| w[1].0 - w[0].0 > MAX_YAW_GAP_DEG) {
            return None;
        }
        // ∫₀^{90°} w: level to the first mean yaw and beyond the last (the width's slope
        // is zero facing the camera and side-on, by the symmetry), between them each
        // pair's elliptic interpolant.
        let mut integral = first.1 * first.0 + last.1 * (90.0 - last.0);
        for w in points.windows(2) {
            integral += elliptic_integral_deg(w[0], w[1]);
        }
        Some((2.0 * integral.to_radians(), last.1))
    }

    /// The girths and chest depth of a shopper of stature `stature_mm`: each level whose
    /// band has at least half its slices fused.
    #[must_use]
    pub fn girths(&self, stature_mm: f32) -> TurnGirths {
        let mut out = TurnGirths::default();
        if !stature_mm.is_finite() || stature_mm <= 0.0 {
            return out;
        }
        for (level, (band, extremum)) in BANDS.iter().zip(LEVELS).enumerate() {
            let (Some(lo), Some(hi)) = (
                height_row(band.lo * stature_mm),
                height_row(band.hi * stature_mm),
            ) else {
                continue;
            };
            let slice = |row| self.slice(row).ok_or(NotMeasuredReason::NoSilhouette);
            let Ok((row, girth, depth)) = pick_level(lo..hi + 1, extremum, slice) else {
                continue;
            };
            out.girths_mm[level] = Some(girth);
            out.heights_mm[level] = Some(HEIGHT_FROM_MM + (row as f32 + 0.5) * HEIGHT_BIN_MM);
            if level == 0 {
                out.chest_depth_mm = Some(depth);
            }
        }
        out
    }
}

/// `∫ w(φ) dφ` from `φ1` to `φ2` (degrees) of the caliper width through `(φ1, w1)` and
/// `(φ2, w2)` that an ellipse symmetric about both body axes would have,
/// `w(φ)² = α cos² φ + β sin² φ`: exact for such an ellipse, and between two measured
/// directions a smooth convex section's best guess. The trapezoid when the two
/// directions are too close to fit it, or it has no real width between them.
fn elliptic_integral_deg((phi1, w1): (f32, f32), (phi2, w2): (f32, f32)) -> f32 {
    let trapezoid = 0.5 * (w1 + w2) * (phi2 - phi1);
    let (s1, c1) = phi1.to_radians().sin_cos();
    let (s2, c2) = phi2.to_radians().sin_cos();
    let det = c1 * c1 * s2 * s2 - c2 * c2 * s1 * s1;
    if phi2 - phi1 < 1.0 || det.abs() < 1e-4 {
        return trapezoid;
    }
    let (q1, q2) = (w1 * w1, w2 * w2);
    let alpha = (q1 * s2 * s2 - q2 * s1 * s1) / det;
    let beta = (q2 * c1 * c1 - q1 * c2 * c2) / det;
    const STEPS: usize = 8;
    let h = (phi2 - phi1) / STEPS as f32;
    let mut sum = 0.0f32;
    for i in 0..STEPS {
        let (s, c) = (phi1 + (i as f32 + 0.5) * h).to_radians().sin_cos();
        let q = alpha * c * c + beta * s * s;
        if q.is_nan() || q <= 0.0 {
            return trapezoid;
        }
        sum += q.sqrt() * h;
    }
    sum
}

/// The fused slice a height above the floor falls in.
fn height_row(height_mm: f32) -> Option<usize> {
    let i = (height_mm - HEIGHT_FROM_MM) / HEIGHT_BIN_MM;
    (i >= 0.0 && i < HEIGHT_BINS as f32).then_some(i as usize)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::girths::MAX_SLICES;

    /// The caliper width of the ellipse with semi-axes `a` (across) and `b` (front to back)
    /// at yaw `phi_deg`.
    fn ellipse_width(a: f32, b: f32, phi_deg: f32) -> f32 {
        let (s, c) = phi_deg.to_radians().sin_cos();
        2.0 * (a * a * c * c + b * b * s * s).sqrt()
    }

    /// A rounded rectangle `width × depth` with corner radius `r`: its caliper width at
    /// `phi_deg` and its perimeter.
    fn rounded_rectangle(width: f32, depth: f32, r: f32, phi_deg: f32) -> f32 {
        let (s, c) = phi_deg.to_radians().sin_cos();
        (width - 2.0 * r) * c.abs() + (depth - 2.0 * r) * s.abs() + 2.0 * r
    }

    fn rounded_rectangle_perimeter(width: f32, depth: f32, r: f32) -> f32 {
        2.0 * (width + depth) - 8.0 * r + std::f32::consts::TAU * r
    }

    /// One frame's sections: every 10 mm from 800 to 1320 mm as wide as `width(height)`.
    fn sections(width: impl Fn(f32) -> f32) -> Sections {
        let mut s = Sections::EMPTY;
        for i in 0..MAX_SLICES {
            let h = 800.0 + 10.0 * i as f32 + 5.0;
            s.heights_mm[i] = h;
            s.widths_mm[i] = width(h);
        }
        s.count = MAX_SLICES;
        s
    }

    /// A turn through `yaws`, every slice the same section.
    fn turn(yaws: impl Iterator<Item = f32>, width: impl Fn(f32) -> f32) -> TurnFusion {
        let mut fusion = TurnFusion::new();
        for (frame, yaw) in yaws.enumerate() {
            fusion.follow(1, frame as u64);
            fusion.add(yaw, &sections(|_| width(yaw)));
        }
        fusion
    }

    fn quarter_turn() -> impl Iterator<Item = f32> {
        // Out to 90° and back in 3° steps, yaws negative as a turn to the right reads.
        (0..=30).chain((0..30).rev()).map(|i| -3.0 * i as f32)
    }

    #[test]
    fn a_quarter_turn_gives_the_perimeter_of_an_ellipse_and_of_a_rounded_rectangle() {
        let (a, b) = (170.0, 120.0);
        let fusion = turn(quarter_turn(), |yaw| {
            ellipse_width(a, b, folded_yaw_deg(yaw))
        });
        let (girth, depth) = fusion.girth_at(1000.0).unwrap();
        let exact = 2.0 * crate::girths::half_ellipse_perimeter(a, b);
        assert!((girth - exact).abs() < 0.003 * exact, "{girth} vs {exact}");
        assert!((depth - 2.0 * b).abs() < 0.5, "{depth}");
        // No ellipse is assumed where the widths are measured: a boxy section too.
        let (w, d, r) = (340.0, 240.0, 50.0);
        let fusion = turn(quarter_turn(), |yaw| {
            rounded_rectangle(w, d, r, folded_yaw_deg(yaw))
        });
        let (girth, _) = fusion.girth_at(1000.0).unwrap();
        let exact = rounded_rectangle_perimeter(w, d, r);
        assert!((girth - exact).abs() < 0.005 * exact, "{girth} vs {exact}");
    }

    #[test]
    fn a_slice_is_fused_only_from_facing_the_camera_to_side_on_without_a_wide_gap() {
        let width = |yaw: f32| ellipse_width(170.0, 120.0, folded_yaw_deg(yaw));
        // Only to 60°: the side-on width was never seen.
        let part = turn((0..=20).map(|i| -3.0 * i as f32), width);
        assert_eq!(part.girth_at(1000.0), None);
        // Facing the camera and side-on, nothing between: a 70° gap.
        let ends = turn([0.0, 2.0, 88.0, 90.0].into_iter(), width);
        assert_eq!(ends.girth_at(1000.0), None);
        // A gap of 24° is bridged.
        let yaws = (0..=30)
            .map(|i| 3.0 * i as f32)
            .filter(|y| !(30.0..54.0).contains(y));
        let bridged = turn(yaws, width);
        let exact = 2.0 * crate::girths::half_ellipse_perimeter(170.0, 120.0);
        let (girth, _) = bridged.girth_at(1000.0).unwrap();
        assert!((girth - exact).abs() < 0.003 * exact, "{girth}");
    }

    #[test]
    fn a_width_no_convex_section_could_have_is_left_out() {
        // An arm across an edge at 45–55° widens the silhouette past the rectangle of the
        // widths facing the camera and side-on.
        let clean = |yaw: f32| ellipse_width(170.0, 120.0, folded_yaw_deg(yaw));
        let fusion = turn(quarter_turn(), |yaw| {
            let phi = folded_yaw_deg(yaw);
            clean(yaw)
                + if (45.0..55.0).contains(&phi) {
                    160.0
                } else {
                    0.0
                }
        });
        let (girth, _) = fusion.girth_at(1000.0).unwrap();
        let (expected, _) = turn(quarter_turn(), clean).girth_at(1000.0).unwrap();
        assert!((girth - expected).abs() < 2.0, "{girth} vs {expected}");
    }

    #[test]
    fn another_shopper_or_a_break_in_the_frames_starts_afresh() {
        let width = |yaw: f32| ellipse_width(170.0, 120.0, folded_yaw_deg(yaw));
        let mut fusion = turn(quarter_turn(), width);
        assert!(fusion.girth_at(1000.0).is_some());
        fusion.follow(1, 61);
        assert!(
            fusion.girth_at(1000.0).is_some(),
            "the same shopper's next frame"
        );
        fusion.follow(2, 62);
        assert_eq!(fusion.girth_at(1000.0), None, "another subject");
        let mut fusion = turn(quarter_turn(), width);
        fusion.follow(1, 60 + RESET_GAP_FRAMES + 1);
        assert_eq!(fusion.girth_at(1000.0), None, "a break of more than 3 s");
    }

    #[test]
    fn turned_away_is_measured_from_the_squarest_the_shopper_has_stood() {
        let mut fusion = TurnFusion::new();
        fusion.follow(1, 0);
        // A camera set up 25° off the way shoppers face: standing still is not turning.
        fusion.add(-25.0, &Sections::EMPTY);
        assert_eq!(fusion.turned_from_facing_deg(-26.0), 1.0);
        fusion.add(-24.0, &Sections::EMPTY);
        assert_eq!(fusion.turned_from_facing_deg(-60.0), 36.0);
        // The shopper squares up to it: that is facing from then on.
        fusion.add(-2.0, &Sections::EMPTY);
        assert_eq!(fusion.turned_from_facing_deg(-25.0), 23.0);
        fusion.follow(2, 1);
        assert_eq!(fusion.turned_from_facing_deg(-25.0), 0.0, "a new shopper");
    }

    #[test]
    fn yaws_fold_onto_the_direction_they_see_the_width_in() {
        for (yaw, folded) in [
            (0.0, 0.0),
            (-30.0, 30.0),
            (30.0, 30.0),
            (120.0, 60.0),
            (-150.0, 30.0),
            (180.0, 0.0),
            (270.0, 90.0),
        ] {
            assert!((folded_yaw_deg(yaw) - folded).abs() < 1e-4, "{yaw}");
        }
    }

    #[test]
    fn each_level_is_found_in_its_band_and_only_once_half_the_band_is_fused() {
        // A torso narrowest at 1050 mm and widest at 1250 and 870 mm, of a 1.75 m shopper
        // (bands: chest 1210–1299, waist 1013–1174, hips 827–950 mm).
        let profile = |h: f32| 1.0 + 0.1 * ((h - 1050.0) / 200.0).powi(2);
        let mut fusion = TurnFusion::new();
        for (frame, yaw) in quarter_turn().enumerate() {
            fusion.follow(1, frame as u64);
            let phi = folded_yaw_deg(yaw);
            fusion.add(
                yaw,
                &sections(|h| profile(h) * ellipse_width(150.0, 110.0, phi)),
            );
        }
        let g = fusion.girths(1750.0);
        let heights = g.heights_mm.map(Option::unwrap);
        assert!(
            heights[0] > 1280.0,
            "chest at the top of its band: {heights:?}"
        );
        assert!(
            (heights[1] - 1050.0).abs() < 10.0,
            "waist at the narrowest: {heights:?}"
        );
        assert!(
            heights[2] < 840.0,
            "hips at the bottom of theirs: {heights:?}"
        );
        let [chest, waist, hip] = g.girths_mm.map(Option::unwrap);
        assert!(chest > waist && hip > waist, "{:?}", g.girths_mm);
        let depth = g.chest_depth_mm.unwrap();
        assert!((depth - profile(heights[0]) * 220.0).abs() < 3.0, "{depth}");
        // Without side-on views of the chest band, the chest and its depth keep the front's.
        let mut fusion = TurnFusion::new();
        for (frame, yaw) in quarter_turn().enumerate() {
            fusion.follow(1, frame as u64);
            let phi = folded_yaw_deg(yaw);
            let mut s = sections(|_| ellipse_width(150.0, 110.0, phi));
            if phi > 60.0 {
                for (h, w) in s.heights_mm.iter().zip(s.widths_mm.iter_mut()) {
                    if *h > 1200.0 {
                        *w = f32::NAN;
                    }
                }
            }
            fusion.add(yaw, &s);
        }
        let g = fusion.girths(1750.0);
        assert_eq!((g.girths_mm[0], g.chest_depth_mm), (None, None));
        assert!(g.girths_mm[1].is_some() && g.girths_mm[2].is_some());
    }

    #[test]
    fn the_elliptic_interpolant_integrates_an_ellipses_widths_exactly() {
        let (a, b) = (170.0, 120.0);
        for (p1, p2) in [(0.0, 90.0), (10.0, 40.0), (61.0, 84.0), (2.0, 88.0)] {
            let exact: f32 = (0..9000)
                .map(|i| {
                    let phi = p1 + (i as f32 + 0.5) * (p2 - p1) / 9000.0;
                    ellipse_width(a, b, phi) * (p2 - p1) / 9000.0
                })
                .sum();
            let got =
                elliptic_integral_deg((p1, ellipse_width(a, b, p1)), (p2, ellipse_width(a, b, p2)));
            assert!(
                (got - exact).abs() < 0.01 * exact,
                "{p1}..{p2}: {got} vs {exact}"
            );
        }
    }
}
