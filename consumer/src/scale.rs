//! Alg. 3 lines 13 and 22: the scale factors of a mesh from the shopper's estimated
//! width and height against the mesh's reference body (docs/contracts.md, reading 4).
//!
//! `x_s = width / reference width`, `y_s = height / reference height`. The paper scales
//! the whole mesh at once in 3-D (one factor per axis) rather than per segment, and a depth sensor sees no
//! body depth to scale by, so `z_s` follows `x_s` ([`ZScale::X`], the default). The
//! processor now measures the chest depth (the front-to-back extent of the chest section),
//! so the consumer's `z-scale = "depth"` setting ([`ZScale::Depth`]) takes
//! `z_s = chest depth / reference chest depth` instead, whenever both are known; otherwise
//! `z_s` still follows `x_s`, and [`ScaleFactors::z_from`] says so (contract 3's `scale.z`
//! names the rule that was actually used, not the one configured). The avatar and the
//! garment are both scaled this way, each against its own reference ([`crate::garments`]).

pub use fitroom_shared_types::parameters::ZScale;

use crate::garments::ReferenceBody;

/// Per-axis 3-D scale factors of a whole mesh, in contract 3's `[sx, sy, sz]` order.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScaleFactors {
    pub x: f32,
    pub y: f32,
    pub z: f32,
    /// The rule `z` came from: [`ZScale::Depth`] only when it is the chest depth's ratio,
    /// [`ZScale::X`] when it follows `x` (configured so, or the depth rule's fallback).
    pub z_from: ZScale,
}

impl ScaleFactors {
    /// `[sx, sy, sz]`, as contract 3 carries them.
    #[must_use]
    pub fn to_array(self) -> [f32; 3] {
        [self.x, self.y, self.z]
    }
}

/// The scale factors that map `reference` onto a body `shoulder_width_mm` wide,
/// `height_mm` tall and `chest_depth_mm` deep at the chest, `z` by `rule`.
///
/// A factor is NaN when its dimension is unknown (NaN, infinite or non-positive) or its
/// reference is unusable, so a window that never measured the width yields NaN `x` (and
/// `z` by rule x) (null in the JSON) instead of an invented scale. With
/// [`ZScale::Depth`], `z` is `chest_depth_mm / reference.chest_depth_mm` when both are
/// usable; else it falls back to `x` and `z_from` is [`ZScale::X`].
#[must_use]
pub fn scale_factors(
    shoulder_width_mm: f32,
    height_mm: f32,
    chest_depth_mm: f32,
    reference: ReferenceBody,
    rule: ZScale,
) -> ScaleFactors {
    let x = ratio(shoulder_width_mm, reference.shoulder_width_mm);
    let y = ratio(height_mm, reference.height_mm);
    let depth = match rule {
        ZScale::X => f32::NAN,
        ZScale::Depth => ratio(chest_depth_mm, reference.chest_depth_mm),
    };
    let (z, z_from) = if depth.is_nan() {
        (x, ZScale::X)
    } else {
        (depth, ZScale::Depth)
    };
    ScaleFactors { x, y, z, z_from }
}

fn ratio(measured_mm: f32, reference_mm: f32) -> f32 {
    let usable = |v: f32| v.is_finite() && v > 0.0;
    if usable(measured_mm) && usable(reference_mm) {
        measured_mm / reference_mm
    } else {
        f32::NAN
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const REFERENCE: ReferenceBody = ReferenceBody {
        shoulder_width_mm: 400.0,
        height_mm: 1750.0,
        chest_depth_mm: 250.0,
    };

    #[test]
    fn scales_width_and_height_against_the_reference_and_z_follows_x() {
        let s = scale_factors(420.0, 1610.0, 200.0, REFERENCE, ZScale::X);
        assert_eq!(s.x, 1.05);
        assert_eq!(s.y, 0.92);
        assert_eq!(s.z, s.x);
        assert_eq!(s.z_from, ZScale::X);
        assert_eq!(s.to_array(), [1.05, 0.92, 1.05]);
    }

    #[test]
    fn the_depth_rule_scales_z_by_the_chest_depth_against_the_reference() {
        let s = scale_factors(420.0, 1610.0, 275.0, REFERENCE, ZScale::Depth);
        assert_eq!(s.to_array(), [1.05, 0.92, 1.1]);
        assert_eq!(s.z_from, ZScale::Depth);
        // The width does not enter z under the depth rule.
        let narrow = scale_factors(300.0, 1610.0, 275.0, REFERENCE, ZScale::Depth);
        assert_eq!(narrow.z, 1.1);
    }

    #[test]
    fn the_depth_rule_falls_back_to_x_and_says_so_when_a_depth_is_unknown() {
        for depth_mm in [f32::NAN, f32::INFINITY, 0.0, -20.0] {
            let s = scale_factors(420.0, 1610.0, depth_mm, REFERENCE, ZScale::Depth);
            assert_eq!((s.z, s.z_from), (1.05, ZScale::X), "depth {depth_mm}");
        }
        let no_depth = ReferenceBody {
            chest_depth_mm: f32::NAN,
            ..REFERENCE
        };
        let s = scale_factors(420.0, 1610.0, 275.0, no_depth, ZScale::Depth);
        assert_eq!((s.z, s.z_from), (1.05, ZScale::X));
        // Neither width nor depth known: z is NaN, not invented, and from x.
        let s = scale_factors(f32::NAN, 1610.0, f32::NAN, REFERENCE, ZScale::Depth);
        assert!(s.x.is_nan() && s.z.is_nan());
        assert_eq!(s.z_from, ZScale::X);
        // The depth known but not the width: z still comes from the depth.
        let s = scale_factors(f32::NAN, 1610.0, 250.0, REFERENCE, ZScale::Depth);
        assert!(s.x.is_nan());
        assert_eq!((s.z, s.z_from), (1.0, ZScale::Depth));
    }

    #[test]
    fn a_body_equal_to_the_reference_has_unit_scale() {
        for rule in [ZScale::X, ZScale::Depth] {
            let s = scale_factors(400.0, 1750.0, 250.0, REFERENCE, rule);
            assert_eq!(s.to_array(), [1.0; 3]);
            assert_eq!(s.z_from, rule);
        }
    }

    #[test]
    fn unknown_dimensions_give_nan_factors_not_invented_ones() {
        let s = scale_factors(f32::NAN, 1750.0, 250.0, REFERENCE, ZScale::X);
        assert!(s.x.is_nan() && s.z.is_nan());
        assert_eq!(s.y, 1.0);
        let s = scale_factors(400.0, -3.0, 250.0, REFERENCE, ZScale::X);
        assert!(s.y.is_nan());
        assert_eq!(s.x, 1.0);
        let broken = ReferenceBody {
            shoulder_width_mm: 0.0,
            height_mm: f32::INFINITY,
            chest_depth_mm: -1.0,
        };
        for rule in [ZScale::X, ZScale::Depth] {
            let s = scale_factors(400.0, 1750.0, 250.0, broken, rule);
            assert!(s.x.is_nan() && s.y.is_nan() && s.z.is_nan());
        }
    }
}
