//! Shoulder width from the deltoids (`shoulder-width = "contour"`): each shoulder's
//! deltoid, a round cap over the glenohumeral joint, located by circles fitted to the
//! shoulder's outer contour in the silhouette, the tracker's shoulder joints only seeding
//! the search; the acromia lie `shoulder-joint-to-acromion-mm` lateral to the two
//! centres. A frame whose contour gives no credible circle falls back to the joints'
//! distance.
//!
//! Its own module because the circle fitting (seeds, arcs, the algebraic and geometric
//! fits) is a method of its own beside Table 1's row scans, and it is the lower of the
//! two: `body_dimensions` calls [`contour_width`], and the small helpers both use
//! ([`distance`], [`solve3`], [`shoulder_seeds`], the last two shared with the surface
//! method in `crate::shoulders`) live here, so this module reads only the measurements'
//! input type from `body_dimensions`.
//!
//! Allocation-free: contour points and fits live on the stack.

use fitroom_shared_types::{Joint, NotMeasuredReason};

use crate::body_dimensions::BodyInput;

/// `shoulder-width = "contour"`: the deltoids' centres plus the acromion offsets
/// (`shoulder_joint_to_acromion_mm` each side), or the joints' distance plus the offsets
/// when no credible circle is found.
pub(crate) fn contour_width(
    input: &BodyInput<'_>,
    shoulder_joint_to_acromion_mm: f32,
) -> Result<f32, NotMeasuredReason> {
    let (left, right, lost) = shoulder_seeds(input)?;
    let offset = 2.0 * shoulder_joint_to_acromion_mm;
    match (contour_shoulder_width(input, left, right), lost) {
        (Some(width), _) => Ok(width + offset),
        (None, None) => Ok(distance(left, right) + offset),
        // A mirrored seed is no measure of the width.
        (None, Some(reason)) => Err(reason),
    }
}

/// The Euclidean distance between two points, mm.
pub(crate) fn distance(a: [f32; 3], b: [f32; 3]) -> f32 {
    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
}

/// The deltoid's plausible radius, mm (ANSUR II's half bideltoid minus half biacromial
/// breadth plus the 20 mm acromion offset spans ≈ 40–90 mm).
const DELTOID_RADIUS_MM: (f32, f32) = (25.0, 130.0);
/// How far the fitted deltoid centre may lie from the shoulder joint that seeded it, mm
/// (four times the tracker's per-coordinate bias of ≈ 15 mm).
const DELTOID_SEED_REACH_MM: f32 = 60.0;
/// A row whose run from the seed column reaches farther than this is an arm held out
/// sideways, not the shoulder's cap, mm.
const DELTOID_MAX_REACH_MM: f32 = 160.0;
/// The seeds of `deltoid_centre_robust` lie this far from the shoulder joint along the
/// camera's X and Y, mm (about the tracker's per-coordinate joint bias).
const DELTOID_SEED_STEP_MM: f32 = 16.0;
/// The seeds of `deltoid_centre_robust`: a 3 × 3 grid.
const DELTOID_SEEDS: usize = 9;
/// At least this many of the seeds must give a credible circle.
const DELTOID_MIN_FITS: usize = 3;
/// How many times the arc is re-taken about the last fit's centre.
const DELTOID_FIT_ROUNDS: usize = 6;
/// At most this many contour points enter one circle fit (kept on the stack).
const MAX_CONTOUR_POINTS: usize = 256;
/// The circle must fit the contour within this RMS distance, pixels.
const DELTOID_FIT_RMS_PX: f64 = 2.0;
/// Contour points farther than this from the algebraic circle are outliers, pixels.
const DELTOID_OUTLIER_PX: f64 = 3.0;

/// Left and right seeds of the deltoids' search, and why one was stood in for (`None`:
/// both are the tracker's).
pub(crate) type ShoulderSeeds = ([f32; 3], [f32; 3], Option<NotMeasuredReason>);

/// The shoulder joints as seeds of the deltoids' search, and why one was stood in for:
/// a lost shoulder joint is the other mirrored across the neck joint in the camera's X
/// (a seed only has to land within the search's reach of its cap, and the nine seeds of
/// `deltoid_centre_robust` span a tracker's bias). `Err` when both shoulders, or one and
/// the neck, are lost.
pub(crate) fn shoulder_seeds(input: &BodyInput<'_>) -> Result<ShoulderSeeds, NotMeasuredReason> {
    let mirror = |other: [f32; 3]| -> Result<[f32; 3], NotMeasuredReason> {
        let neck = input.joint(Joint::Neck)?;
        Ok([2.0 * neck[0] - other[0], other[1], other[2]])
    };
    match (
        input.joint(Joint::LeftShoulder),
        input.joint(Joint::RightShoulder),
    ) {
        (Ok(left), Ok(right)) => Ok((left, right, None)),
        (Ok(left), Err(lost)) => Ok((left, mirror(left).map_err(|_| lost)?, Some(lost))),
        (Err(lost), Ok(right)) => Ok((mirror(right).map_err(|_| lost)?, right, Some(lost))),
        (Err(lost), Err(_)) => Err(lost),
    }
}

/// Biacromial width from the body: the distance between the two deltoids' centres
/// (`deltoid_centre_px`), back-projected at the shoulders' mean depth; `None` when either
/// shoulder's contour gives no credible circle.
fn contour_shoulder_width(input: &BodyInput<'_>, left: [f32; 3], right: [f32; 3]) -> Option<f32> {
    let z = 0.5 * (left[2] + right[2]);
    if !(z.is_finite() && z > 0.0) {
        return None;
    }
    let [lu, _] = input.pixel(left).ok()?;
    let [ru, _] = input.pixel(right).ok()?;
    // Outward = away from the other shoulder in the image.
    let outward = if lu >= ru { 1.0 } else { -1.0 };
    let a = deltoid_centre_robust(input, left, z, outward)?;
    let b = deltoid_centre_robust(input, right, z, -outward)?;
    // The centres' depth from the surface, not the joints (whose bias would scale the
    // width): the cap's front lies one radius before its centre.
    let k = input.intrinsics;
    let z = match (centre_depth_mm(input, a), centre_depth_mm(input, b)) {
        (Some(za), Some(zb)) => 0.5 * (za + zb),
        _ => z,
    };
    let pa = k.point_in_camera(a[0], a[1], z);
    let pb = k.point_in_camera(b[0], b[1], z);
    Some(distance(pa, pb))
}

/// The deltoid's centre and radius (pixels) that the fits from several seeds agree on:
/// the per-coordinate median of the credible fits started from the shoulder joint and
/// the points `DELTOID_SEED_STEP_MM` about it (a 3 × 3 grid in the camera's X–Y plane),
/// or `None` when fewer than `DELTOID_MIN_FITS` of them give a credible circle.
///
/// At kiosk distances a deltoid is ~10 px across, so one fit's result depends on which
/// pixels its first arc takes — that is, on the seed — and a tracker's ~15 mm joint bias
/// moves it by tens of mm. Fits from seeds spread over that bias that converge on the
/// same cap outvote those that slide onto the neck or the arm.
fn deltoid_centre_robust(
    input: &BodyInput<'_>,
    seed: [f32; 3],
    z_mm: f32,
    outward: f32,
) -> Option<[f32; 3]> {
    let steps = [-DELTOID_SEED_STEP_MM, 0.0, DELTOID_SEED_STEP_MM];
    let mut fits = [[0.0f32; 3]; DELTOID_SEEDS];
    let mut n = 0usize;
    let mut memo = ArcMemo::new();
    // The fits' contour points, one buffer for all seeds (each round writes the points
    // it reads).
    let mut points = [(0.0f64, 0.0f64); MAX_CONTOUR_POINTS];
    for dx in steps {
        for dy in steps {
            let start = [seed[0] + dx, seed[1] + dy, seed[2]];
            if let Some(c) =
                deltoid_centre_px(input, start, seed, z_mm, outward, &mut memo, &mut points)
                && let Some(slot) = fits.get_mut(n)
            {
                *slot = c;
                n += 1;
            }
        }
    }
    if n < DELTOID_MIN_FITS {
        return None;
    }
    let mut centre = [0.0f32; 3];
    for (i, out) in centre.iter_mut().enumerate() {
        let mut values = [0.0f32; DELTOID_SEEDS];
        for (v, fit) in values.iter_mut().zip(&fits[..n]) {
            *v = fit[i];
        }
        let values = &mut values[..n];
        values.sort_unstable_by(f32::total_cmp);
        *out = if n % 2 == 1 {
            values[n / 2]
        } else {
            0.5 * (values[n / 2 - 1] + values[n / 2])
        };
    }
    Some(centre)
}

/// The pixels one round of `deltoid_centre_px` samples are fixed by the rounded centre
/// and the radius's rounded ranges; rounds (of any seed) that sample the same pixels
/// give the same circle, so it is fitted once per frame and shoulder.
type ArcKey = [isize; 6];

/// A round's circle (centre x, centre y, radius, RMS), or `None` when it found none.
type ArcFit = Option<(f64, f64, f64, f64)>;

/// The circles fitted so far to one shoulder in one frame, by the pixels sampled.
struct ArcMemo {
    entries: [(ArcKey, ArcFit); ARC_MEMO_SIZE],
    len: usize,
}

/// How many distinct arcs one shoulder's fits remember (every round of every seed).
const ARC_MEMO_SIZE: usize = DELTOID_SEEDS * DELTOID_FIT_ROUNDS;

impl ArcMemo {
    fn new() -> Self {
        Self {
            entries: [([0; 6], None); ARC_MEMO_SIZE],
            len: 0,
        }
    }

    fn get(&self, key: &ArcKey) -> Option<ArcFit> {
        self.entries[..self.len]
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, fit)| *fit)
    }

    fn insert(&mut self, key: ArcKey, fit: ArcFit) {
        if let Some(slot) = self.entries.get_mut(self.len) {
            *slot = (key, fit);
            self.len += 1;
        }
    }
}

/// The depth of a deltoid's centre `[u, v, radius]` (pixels): the mean optimised depth
/// of the 3 × 3 pixels about it (the cap's front) plus the radius at that depth.
fn centre_depth_mm(input: &BodyInput<'_>, c: [f32; 3]) -> Option<f32> {
    let (u, v) = (c[0].round() as isize, c[1].round() as isize);
    let (mut sum, mut n) = (0.0f32, 0u32);
    for dv in -1..=1 {
        for du in -1..=1 {
            let d = input.depth.depth_mm_at(u + du, v + dv);
            if d > 0.0 {
                sum += d;
                n += 1;
            }
        }
    }
    let front = (n >= 5).then(|| sum / n as f32)?;
    let shrink = 1.0 - c[2] / input.intrinsics.fx;
    (shrink > 0.5).then(|| front / shrink)
}

/// The centre and radius (pixels) of the circle fitted to one shoulder's outer contour,
/// started at `start` and credible only within `DELTOID_SEED_REACH_MM` of its shoulder
/// joint `seed`; `outward` is +1 when the shoulder's lateral side lies to larger
/// columns. `memo` holds the arcs already fitted in this frame for this shoulder.
///
/// The cap's upper-lateral arc is sampled both ways — the top edge of each column from
/// the centre outward (where the contour is flat) and the lateral edge of each row
/// 6°–72° above the centre (where it is steep) — and an algebraic (Kåsa) circle fitted
/// to it; the arc is then re-taken about the new centre (`DELTOID_FIT_ROUNDS`). Lower down an
/// abducted arm's outer edge leaves the cap, and medially the clavicles' line meets it,
/// so neither is used. A uniformly grown or shrunk silhouette (label bleed, eroded
/// edges) moves the radius, not the centre.
fn deltoid_centre_px(
    input: &BodyInput<'_>,
    start: [f32; 3],
    seed: [f32; 3],
    z_mm: f32,
    outward: f32,
    memo: &mut ArcMemo,
    points: &mut [(f64, f64); MAX_CONTOUR_POINTS],
) -> Option<[f32; 3]> {
    let k = input.intrinsics;
    let px_per_mm = k.fx / z_mm;
    let [su, sv] = input.pixel(seed).ok()?;
    let [start_u, start_v] = input.pixel(start).ok()?;
    let (w, h) = (
        input.depth.image_width() as isize,
        input.depth.image_height() as isize,
    );
    let max_reach = (DELTOID_MAX_REACH_MM * px_per_mm).ceil() as isize;
    let step = if outward > 0.0 { 1isize } else { -1 };
    let (mut cu, mut cv, mut r) = (start_u, start_v, 60.0 * px_per_mm);
    let mut fit = None;
    for _ in 0..DELTOID_FIT_ROUNDS {
        let mut n = 0usize;
        let mut push = |p: (f64, f64)| {
            if let Some(slot) = points.get_mut(n) {
                *slot = p;
                n += 1;
            }
        };
        let (cu_i, cv_i) = (cu.round() as isize, cv.round() as isize);
        // Columns from just medial of the centre outward: the top edge, where the cap is
        // flat (≈ 100° to 40° above the lateral horizontal).
        let (du0, du1) = ((-0.1 * r).round() as isize, (0.75 * r).round() as isize);
        let ceiling = cv_i - (2.0 * r).ceil() as isize - 2;
        // Rows 6° to 72° above the centre: the lateral edge, where the cap is steep.
        let (dv0, dv1) = ((0.1 * r).round() as isize, (0.95 * r).round() as isize);
        let key = [cu_i, cv_i, du0, du1, dv0, dv1];
        if let Some(known) = memo.get(&key) {
            // Another seed (or this one, a round ago) sampled these very pixels: the
            // circle is known, and if it leads back here the fit has converged.
            let Some((a, b, radius, rms)) = known else {
                break;
            };
            let same = (a as f32, b as f32, radius as f32) == (cu, cv, r);
            (cu, cv, r) = (a as f32, b as f32, radius as f32);
            fit = Some(rms);
            if same {
                break;
            }
            continue;
        }
        for du in du0..=du1 {
            let u = cu_i + step * du;
            if u < 0 || u >= w || !input.is_subject(u, cv_i) {
                continue;
            }
            let mut v = cv_i;
            while v > ceiling && v > 0 && input.is_subject(u, v - 1) {
                v -= 1;
            }
            if v > ceiling && v > 0 {
                push((u as f64, v as f64 - 0.5));
            }
        }
        // Lower rows are left out: an abducted arm's outer edge leaves the cap there
        // (≈ 20° below the horizontal in an A-pose). A T-pose's arm leaves it ≈ 45° above;
        // the rows below that run on along the arm past `DELTOID_MAX_REACH_MM` and are
        // dropped.
        for dv in dv0..=dv1 {
            let v = cv_i - dv;
            if v <= 0 || v >= h || !input.is_subject(cu_i, v) {
                continue;
            }
            let mut u = cu_i;
            let mut reach = 0;
            while reach <= max_reach && input.is_subject(u + step, v) {
                u += step;
                reach += 1;
            }
            if reach <= max_reach && u + step >= 0 && u + step < w {
                push((u as f64 + 0.5 * step as f64, v as f64));
            }
        }
        // The algebraic fit's centre slides toward a short arc; the geometric one does
        // not. Points off the circle by more than `DELTOID_OUTLIER_PX` (a bled or eroded
        // edge pixel) are left out of it. A round that finds no circle keeps the last.
        let circle = kasa_circle(&points[..n], (f64::from(cu), f64::from(cv)))
            .and_then(|circle| refine_circle(&mut points[..n], circle));
        memo.insert(key, circle);
        let Some((a, b, radius, rms)) = circle else {
            break;
        };
        (cu, cv, r) = (a as f32, b as f32, radius as f32);
        fit = Some(rms);
    }
    let r_mm = r / px_per_mm;
    let off_mm = ((cu - su).powi(2) + (cv - sv).powi(2)).sqrt() / px_per_mm;
    (fit? <= DELTOID_FIT_RMS_PX
        && r_mm >= DELTOID_RADIUS_MM.0
        && r_mm <= DELTOID_RADIUS_MM.1
        && off_mm <= DELTOID_SEED_REACH_MM)
        .then_some([cu, cv, r])
}

/// Least-squares circle `x² + y² + A·x + B·y + C = 0` through `points` (coordinates
/// taken about `origin` for conditioning): `(centre x, centre y, radius, RMS distance
/// of the points from the circle)`, or `None` for fewer than six points or a
/// degenerate set.
fn kasa_circle(points: &[(f64, f64)], origin: (f64, f64)) -> Option<(f64, f64, f64, f64)> {
    if points.len() < 6 {
        return None;
    }
    let mut m = [[0.0f64; 3]; 3];
    let mut rhs = [0.0f64; 3];
    for &(x, y) in points {
        let (x, y) = (x - origin.0, y - origin.1);
        let row = [x, y, 1.0];
        let z = -(x * x + y * y);
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] += row[i] * row[j];
            }
            rhs[i] += row[i] * z;
        }
    }
    let [a, b, c] = solve3(&m, &rhs)?;
    let (x0, y0) = (-a / 2.0, -b / 2.0);
    let r2 = x0 * x0 + y0 * y0 - c;
    if !(r2.is_finite() && r2 > 0.0) {
        return None;
    }
    let r = r2.sqrt();
    let ss: f64 = points
        .iter()
        .map(|&(x, y)| {
            let d = ((x - origin.0 - x0).powi(2) + (y - origin.1 - y0).powi(2)).sqrt() - r;
            d * d
        })
        .sum();
    Some((
        x0 + origin.0,
        y0 + origin.1,
        r,
        (ss / points.len() as f64).sqrt(),
    ))
}

/// Gauss–Newton refinement of `circle` (centre x, centre y, radius) minimising the
/// points' distances from it, after dropping (reordering `points`) those farther than
/// `DELTOID_OUTLIER_PX` from the starting circle: `(centre x, centre y, radius, RMS
/// distance)` over the kept points, or `None` when fewer than six or under three
/// fifths of them remain.
fn refine_circle(
    points: &mut [(f64, f64)],
    circle: (f64, f64, f64, f64),
) -> Option<(f64, f64, f64, f64)> {
    let (mut a, mut b, mut r, _) = circle;
    let dist = |p: &(f64, f64), a: f64, b: f64| ((p.0 - a).powi(2) + (p.1 - b).powi(2)).sqrt();
    let mut n = 0usize;
    for i in 0..points.len() {
        if (dist(&points[i], a, b) - r).abs() <= DELTOID_OUTLIER_PX {
            points.swap(i, n);
            n += 1;
        }
    }
    if n < 6 || 5 * n < 3 * points.len() {
        return None;
    }
    let kept = &points[..n];
    if kept.is_empty() {
        return None;
    }
    for _ in 0..8 {
        let mut jtj = [[0.0f64; 3]; 3];
        let mut jtr = [0.0f64; 3];
        for p in kept {
            let d = dist(p, a, b).max(1e-9);
            let jac = [-(p.0 - a) / d, -(p.1 - b) / d, -1.0];
            let res = d - r;
            for i in 0..3 {
                for j in 0..3 {
                    jtj[i][j] += jac[i] * jac[j];
                }
                jtr[i] -= jac[i] * res;
            }
        }
        let [da, db, dr] = solve3(&jtj, &jtr)?;
        (a, b, r) = (a + da, b + db, r + dr);
        if da.abs() + db.abs() + dr.abs() < 1e-4 {
            break;
        }
    }
    let ss: f64 = kept.iter().map(|p| (dist(p, a, b) - r).powi(2)).sum();
    (r.is_finite() && r > 0.0).then(|| (a, b, r, (ss / kept.len() as f64).sqrt()))
}

/// Solves the 3 × 3 system `m · x = rhs` by Cramer's rule; `None` when singular.
pub(crate) fn solve3(m: &[[f64; 3]; 3], rhs: &[f64; 3]) -> Option<[f64; 3]> {
    let det3 = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let det = det3(m);
    if !(det.is_finite() && det.abs() > 1e-9) {
        return None;
    }
    let mut x = [0.0f64; 3];
    for (j, c) in x.iter_mut().enumerate() {
        let mut mj = *m;
        for (row, r) in mj.iter_mut().zip(rhs) {
            row[j] = *r;
        }
        *c = det3(&mj) / det;
    }
    Some(x)
}
