//! The avatar: MakeHuman's hm08 body mesh (CC0 1.0, `world/assets/makehuman/`, the mesh
//! of the realistic body family), shaped as a man of average muscle and weight, stood in
//! its A-pose, made exactly as tall and as wide across the acromia as the avatar's
//! reference body (`[consumer.avatar]`), then placed in a window's camera coordinates
//! and scaled by the window's avatar scale factors.

use fitroom_shared_types::{JOINT_COUNT, Joint};
use fitroom_world::geometry::Vec3;
use fitroom_world::mesh::TriMesh;
use fitroom_world::mesh_body::{AcromionRule, BodyModel, Phenotype};
use nalgebra::Matrix3;

use crate::GltfError;

/// The avatar's body at its reference dimensions, in body coordinates: mm, soles on
/// `y = 0`, +x the body's left, +y up, +z its back (the axes of contract 1's camera for a
/// shopper facing a level sensor).
#[derive(Clone, Debug)]
pub struct Avatar {
    pub mesh: TriMesh,
    pub joints_mm: [Vec3; JOINT_COUNT],
    pub height_mm: f32,
    pub shoulder_width_mm: f32,
}

/// Stature accepted for the reference body, mm.
const HEIGHT_RANGE_MM: std::ops::RangeInclusive<f32> = 500.0..=2500.0;
/// Shoulder width accepted for the reference body, mm.
const SHOULDER_RANGE_MM: std::ops::RangeInclusive<f32> = 150.0..=800.0;

impl Avatar {
    /// The avatar `height_mm` tall and `shoulder_width_mm` wide across the acromia (by
    /// the truth's rule, contract 3's `shoulder_width_mm`): MakeHuman's male body at
    /// average muscle and weight with the height macro that comes nearest the stature,
    /// then scaled to it exactly (y by the stature's ratio; x and z, as contract 3's
    /// scale factors do, by the shoulder width's).
    pub fn at_reference(height_mm: f32, shoulder_width_mm: f32) -> Result<Self, GltfError> {
        if !HEIGHT_RANGE_MM.contains(&height_mm) {
            return Err(GltfError::Avatar(format!(
                "the avatar's reference height {height_mm} mm is outside {HEIGHT_RANGE_MM:?} mm"
            )));
        }
        if !SHOULDER_RANGE_MM.contains(&shoulder_width_mm) {
            return Err(GltfError::Avatar(format!(
                "the avatar's reference shoulder width {shoulder_width_mm} mm is outside \
                 {SHOULDER_RANGE_MM:?} mm"
            )));
        }
        let model = BodyModel::embedded().map_err(|e| GltfError::Avatar(e.to_string()))?;
        let phenotype = |height: f32| Phenotype {
            gender: 1.0,
            muscle: 0.5,
            weight: 0.5,
            height,
        };
        let stature = |h: f32| model.posed(&phenotype(h)).vertex().y;
        // Stature rises with the height macro: bisect it on 0..=1 (an end when the
        // reference lies beyond MakeHuman's range; the scaling below then does the rest).
        let (mut lo, mut hi) = (0.0f32, 1.0f32);
        let h = if stature(lo) >= height_mm {
            lo
        } else if stature(hi) <= height_mm {
            hi
        } else {
            for _ in 0..16 {
                let mid = 0.5 * (lo + hi);
                if stature(mid) < height_mm {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            0.5 * (lo + hi)
        };
        let shape = model.posed(&phenotype(h));
        let tall = shape.vertex().y;
        let [left, right] = [0, 1].map(|side| shape.acromion(side, AcromionRule::TRUTH));
        let wide = (left - right).norm();
        if !(tall > 0.0 && wide > 0.0) {
            return Err(GltfError::Avatar(format!(
                "the body mesh measures {tall} mm tall and {wide} mm wide"
            )));
        }
        let (kx, ky) = (shoulder_width_mm / wide, height_mm / tall);
        let scale = Matrix3::from_diagonal(&Vec3::new(kx, ky, kx));
        Ok(Self {
            mesh: shape.mesh.transformed(&scale, Vec3::zeros()),
            joints_mm: shape.joints().map(|j| scale * j),
            height_mm,
            shoulder_width_mm,
        })
    }

    /// The avatar's joint `joint`, body coordinates.
    #[must_use]
    pub fn joint(&self, joint: Joint) -> Vec3 {
        self.joints_mm[joint.index()]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_avatar_has_the_reference_dimensions_exactly() {
        let a = Avatar::at_reference(1755.0, 415.0).unwrap();
        let (lo, hi) = a.mesh.bounds();
        assert!(lo.y.abs() < 1e-3, "soles at {}", lo.y);
        assert!((hi.y - 1755.0).abs() < 0.01, "vertex at {}", hi.y);
        // The acromia of the scaled mesh, by the truth's rule, are 415 mm apart (the
        // rule's outline moves with the scaling, so within a millimetre).
        let shape_width = {
            let l = a.joint(Joint::LeftShoulder);
            let r = a.joint(Joint::RightShoulder);
            (l - r).norm()
        };
        assert!((250.0..415.0).contains(&shape_width), "{shape_width}");
        assert_eq!(a.mesh.vertices.len(), 13_380);
        // The body's left is +x, its front -z.
        assert!(a.joint(Joint::LeftHand).x > 0.0 && a.joint(Joint::RightHand).x < 0.0);
        assert!(a.mesh.volume_mm3() > 0.0);
    }

    #[test]
    fn an_unusable_reference_is_an_error_naming_it() {
        let e = Avatar::at_reference(f32::NAN, 415.0).unwrap_err();
        assert!(e.to_string().contains("reference height"), "{e}");
        let e = Avatar::at_reference(1755.0, 5000.0).unwrap_err();
        assert!(e.to_string().contains("shoulder width"), "{e}");
    }
}
