//! Anthropometric landmarks located on a body's surface by documented rules, for the
//! truth of either body family (docs/contracts.md, contract 3's `shoulder_width_mm`).
//!
//! The acromion is found on the shoulder's frontal outline, the upper envelope of the
//! body's surface seen from the front. An [`Envelope`] samples that outline at 1 mm steps
//! outward from `inner`; [`acromion_on_envelope`] applies the rule.

/// The shoulder's frontal outline: `heights[i]` is the highest surface point at outward
/// distance `inner_mm + i` from the midline (`-inf` where nothing is).
#[derive(Clone, Debug, PartialEq)]
pub struct Envelope {
    pub inner_mm: f32,
    pub heights: Vec<f32>,
}

/// The quadratic through the outline about the acromion spans this either side, mm.
pub const ACROMION_FIT_HALF_SPAN_MM: f32 = 40.0;
/// How far beyond the glenohumeral centre, outward, the acromion is looked for.
pub const ACROMION_SEARCH_OUT_MM: f32 = 110.0;

/// A rule by which the acromion is found on the surface: the point of the shoulder's
/// frontal outline where the outward surface normal has turned `normal_from_up_deg` from
/// straight up towards the side, i.e. where the outline slopes at that angle.
///
/// The acromion's lateral tip is where the flat top of the shoulder (the acromial process
/// under the skin, normal pointing up) starts to round down over the deltoid (normal
/// turning outward, horizontal at the deltoid's widest, some 40 mm further out and 60 mm
/// lower). fitroom's truth takes the normal at 30° ([`AcromionRule::TRUTH`]), early in
/// that turn; 20° and 45° bracket it ([`AcromionRule::BRACKET`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AcromionRule {
    pub normal_from_up_deg: f32,
}

impl AcromionRule {
    /// fitroom's truth (and the processor's `shoulder-width = "surface"`).
    pub const TRUTH: AcromionRule = AcromionRule {
        normal_from_up_deg: 30.0,
    };
    /// Two other rules, either side of the truth's. On MakeHuman's bodies the 45° point
    /// lies 50–65 mm wider in total, and the 20° rule finds no turn on most (their
    /// trapezius is steeper than 20°): the acromion on a surface is a convention
    /// (`examples/realistic_truth.rs` measures it).
    pub const BRACKET: [AcromionRule; 2] = [
        AcromionRule {
            normal_from_up_deg: 20.0,
        },
        AcromionRule {
            normal_from_up_deg: 45.0,
        },
    ];
}

/// Least-squares `y = a·x² + b·x + c` through `points`, if defined.
fn quadratic_fit(points: &[(f32, f32)]) -> Option<(f32, f32, f32)> {
    if points.len() < 5 {
        return None;
    }
    let mean = points.iter().map(|p| f64::from(p.0)).sum::<f64>() / points.len() as f64;
    let a = nalgebra::DMatrix::from_fn(points.len(), 3, |r, col| {
        let x = f64::from(points[r].0) - mean;
        x.powi(2 - col as i32)
    });
    let y = nalgebra::DVector::from_iterator(points.len(), points.iter().map(|p| f64::from(p.1)));
    let k = a.svd(true, true).solve(&y, 1e-12).ok()?;
    let (qa, qb, qc) = (k[0], k[1], k[2]);
    Some((
        qa as f32,
        (qb - 2.0 * qa * mean) as f32,
        (qa * mean * mean - qb * mean + qc) as f32,
    ))
}

/// The acromion on `envelope` by `rule`, as (outward distance, height): where the
/// outline, smoothed by quadratic least-squares fits over [`ACROMION_FIT_HALF_SPAN_MM`]
/// either side, bends outward and down (convex) with the rule's slope. Every 2 mm a
/// local fit says whether its slope passes the rule's within the middle half of its
/// span; of those crossings the one a line at the rule's slope touches from
/// above-outside is kept (the neck's foot bends the other way and is never one), then
/// re-fitted about its own point until it stays put. On a gently rounded shoulder the raw
/// tangent point jumps between surface points tens of mm apart for sub-mm differences;
/// the fitted curve's does not. `None` when no crossing is found.
#[must_use]
pub fn acromion_on_envelope(envelope: &Envelope, rule: AcromionRule) -> Option<(f32, f32)> {
    let h = &envelope.heights;
    let at = |i: usize| envelope.inner_mm + i as f32;
    let angle = rule.normal_from_up_deg.to_radians();
    let slope = -angle.tan();
    let (s, c) = angle.sin_cos();
    let slope_point = |centre: f32| -> Option<(f32, f32)> {
        let samples: Vec<(f32, f32)> = (0..h.len())
            .map(|i| (at(i), h[i]))
            .filter(|(o, y)| y.is_finite() && (o - centre).abs() <= ACROMION_FIT_HALF_SPAN_MM)
            .collect();
        let (a, b, c) = quadratic_fit(&samples)?;
        if a >= 0.0 {
            return None;
        }
        let o = (slope - b) / (2.0 * a);
        Some((o, a * o * o + b * o + c))
    };
    let mut best: Option<(f32, (f32, f32))> = None;
    for i in (0..h.len()).step_by(2).filter(|&i| h[i].is_finite()) {
        if let Some((o, y)) = slope_point(at(i))
            && (o - at(i)).abs() <= 0.5 * ACROMION_FIT_HALF_SPAN_MM
        {
            let score = o * s + y * c;
            if best.is_none_or(|(b, _)| score > b) {
                best = Some((score, (o, y)));
            }
        }
    }
    let (_, mut point) = best?;
    for _ in 0..6 {
        let Some(next) = slope_point(point.0) else {
            break;
        };
        let done = (next.0 - point.0).abs() < 0.1;
        point = next;
        if done {
            break;
        }
    }
    Some(point)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn on_a_circular_shoulder_the_acromion_is_where_the_normal_has_turned_the_rule_s_angle() {
        // A shoulder cap: the upper half of a circle of radius 90 mm centred 150 mm out,
        // 1400 mm up.
        let (cx, cy, r) = (150.0f32, 1400.0f32, 90.0f32);
        let heights: Vec<f32> = (0..200)
            .map(|i| {
                let dx = 80.0 + i as f32 - cx;
                if dx.abs() <= r {
                    cy + (r * r - dx * dx).sqrt()
                } else {
                    f32::NEG_INFINITY
                }
            })
            .collect();
        let envelope = Envelope {
            inner_mm: 80.0,
            heights,
        };
        let at = |deg: f32| {
            acromion_on_envelope(
                &envelope,
                AcromionRule {
                    normal_from_up_deg: deg,
                },
            )
            .unwrap()
        };
        // The circle's point whose normal is 30° from up, to within what the rule's 40 mm
        // smoothing does to a circle of radius 90 (a quadratic is flatter than the
        // circle away from its top: 4 mm inward at 30°).
        let (o, y) = at(30.0);
        let (s, c) = 30f32.to_radians().sin_cos();
        assert!((o - (cx + r * s)).abs() < 5.0, "{o} vs {}", cx + r * s);
        assert!((y - (cy + r * c)).abs() < 5.0, "{y} vs {}", cy + r * c);
        // A steeper rule's point lies farther out and lower, short of the circle's own.
        let (o20, _) = at(20.0);
        let (o45, y45) = at(45.0);
        assert!(o20 < o && o < o45 && y45 < y, "{o20} {o} {o45}");
        assert!(o45 < cx + r * 45f32.to_radians().sin());
    }
}
