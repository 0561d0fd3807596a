//! Collision spheres: Algorithm 2 and equations 3–5 of the paper (section 3.2.1).
//!
//! One sphere per joint of contract 1, centred on the joint. Its radius is the smallest
//! valid candidate of
//! - r_z = J_z − D(J_u, J_v): how far the joint lies behind the visible surface (eq. 3);
//! - r_u−, r_u+, r_v−, r_v+: from the joint's pixel, step along ±u and ±v until the pixel
//!   leaves the subject; the distance from the joint's (sub-pixel) projection to that
//!   silhouette edge, converted to mm at the joint's depth (eq. 4). A scan that reaches
//!   the image border is discarded (Alg. 2, "stop expanding and discard").
//!
//! A joint that is lost (confidence 0), projects off the image or off the subject, lies
//! in front of the surface, or has every scan discarded gets no sphere this frame, with
//! the [`NoSphereReason`]. Each scan costs O(radius in pixels).
//!
//! [`SphereMethod::SurfaceDistance`] (default) also takes the 3-D distance to the visible
//! surface points the scans cross and scans the four diagonals; [`SphereMethod::Paper`]
//! is Alg. 2 as written.

use fitroom_shared_types::{
    CameraIntrinsics, JOINT_COUNT, JointSample, NoSphereReason, RadiusBound, Sphere,
    SphereMeasurement,
};
use serde::{Deserialize, Serialize};

use crate::depth_optimization::OptimizedDepth;

/// How the radius candidates are found.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SphereMethod {
    /// Alg. 2 as written: r_z and the silhouette edges along ±u, ±v at the joint's depth.
    Paper,
    /// Also the 3-D distance from the joint to every visible surface point the scans
    /// cross, and four diagonal scans: a joint off-centre in an elliptic cross-section
    /// (a hip) or inside a limb at 45° (a hand in A-pose) is nearer the surface than any
    /// axis edge, and the paper's sphere would reach outside the body.
    #[default]
    SurfaceDistance,
}

const AXES: [(isize, isize, RadiusBound); 4] = [
    (-1, 0, RadiusBound::MinusU),
    (1, 0, RadiusBound::PlusU),
    (0, -1, RadiusBound::MinusV),
    (0, 1, RadiusBound::PlusV),
];

/// The axes, then the diagonals.
const AXES_AND_DIAGONALS: [(isize, isize, RadiusBound); 8] = [
    (-1, 0, RadiusBound::MinusU),
    (1, 0, RadiusBound::PlusU),
    (0, -1, RadiusBound::MinusV),
    (0, 1, RadiusBound::PlusV),
    (-1, -1, RadiusBound::MinusUMinusV),
    (1, -1, RadiusBound::PlusUMinusV),
    (-1, 1, RadiusBound::MinusUPlusV),
    (1, 1, RadiusBound::PlusUPlusV),
];

/// Fits the sphere of one joint on the optimised depth map.
pub fn fit_sphere(
    depth: &OptimizedDepth,
    intrinsics: &CameraIntrinsics,
    joint: &JointSample,
    method: SphereMethod,
) -> Result<Sphere, NoSphereReason> {
    if joint.confidence.is_nan() || joint.confidence <= 0.0 {
        return Err(NoSphereReason::JointLost);
    }
    let [_, _, z_mm] = joint.position_mm;
    let [uf, vf] = intrinsics
        .pixel_of(joint.position_mm)
        .ok_or(NoSphereReason::JointOffImage)?;
    let (w, h) = (depth.image_width() as f32, depth.image_height() as f32);
    if !(uf.is_finite() && vf.is_finite())
        || uf < -0.5
        || vf < -0.5
        || uf >= w - 0.5
        || vf >= h - 0.5
    {
        return Err(NoSphereReason::JointOffImage);
    }
    let (u, v) = (uf.round() as isize, vf.round() as isize);
    let surface_mm = depth.depth_mm_at(u, v);
    if surface_mm.is_nan() || surface_mm <= 0.0 {
        return Err(NoSphereReason::JointOffSubject);
    }
    let r_z = z_mm - surface_mm;
    if r_z.is_nan() || r_z <= 0.0 {
        return Err(NoSphereReason::JointInFrontOfSurface);
    }
    let scan = Scan {
        depth,
        intrinsics,
        joint_mm: joint.position_mm,
        uf,
        vf,
        u,
        v,
        surface: method == SphereMethod::SurfaceDistance,
    };
    let mut best = (RadiusBound::Depth, r_z);
    let mut bounded = false;
    let directions: &[_] = match method {
        SphereMethod::Paper => &AXES,
        SphereMethod::SurfaceDistance => &AXES_AND_DIAGONALS,
    };
    for &(du, dv, bound) in directions {
        if let Some(r) = scan.run(du, dv, best.1) {
            bounded = true;
            if r < best.1 {
                best = (bound, r.max(0.0));
            }
        }
    }
    if !bounded {
        return Err(NoSphereReason::NoValidCandidate);
    }
    Ok(Sphere {
        center_mm: joint.position_mm,
        radius_mm: best.1,
        bound: best.0,
    })
}

struct Scan<'a> {
    depth: &'a OptimizedDepth,
    intrinsics: &'a CameraIntrinsics,
    joint_mm: [f32; 3],
    uf: f32,
    vf: f32,
    u: isize,
    v: isize,
    surface: bool,
}

impl Scan<'_> {
    /// Steps from the joint's pixel by `(du, dv)` until the pixel leaves the subject.
    /// Returns the smallest candidate radius this direction gives, or `None` when the
    /// scan reached the image border first (Alg. 2: discarded). With `surface`, the 3-D
    /// distance to each visible surface point crossed is a candidate too, and the scan
    /// stops once the surface lies farther sideways than `best`.
    fn run(&self, du: isize, dv: isize, best: f32) -> Option<f32> {
        let k = self.intrinsics;
        let (wi, hi) = (
            self.depth.image_width() as isize,
            self.depth.image_height() as isize,
        );
        let [jx, jy, jz] = self.joint_mm;
        let mut nearest = f32::INFINITY;
        let mut step = 1isize;
        loop {
            let (pu, pv) = (self.u + du * step, self.v + dv * step);
            if pu < 0 || pv < 0 || pu >= wi || pv >= hi {
                return self.surface.then_some(nearest).filter(|n| n.is_finite());
            }
            let d = self.depth.depth_mm_at(pu, pv);
            if d <= 0.0 {
                // The silhouette edge, half a step back, at the joint's depth.
                let eu = (pu as f32 - 0.5 * du as f32 - self.uf) * jz / k.fx;
                let ev = (pv as f32 - 0.5 * dv as f32 - self.vf) * jz / k.fy;
                return Some(nearest.min((eu * eu + ev * ev).sqrt()));
            }
            if self.surface {
                let [x, y, z] = k.point_in_camera(pu as f32, pv as f32, d);
                let (dx, dy, dz) = (x - jx, y - jy, z - jz);
                let sideways = (dx * dx + dy * dy).sqrt();
                nearest = nearest.min((sideways * sideways + dz * dz).sqrt());
                if sideways > best.min(nearest) {
                    return Some(nearest);
                }
            }
            step += 1;
        }
    }
}

/// Fits every joint's sphere into `out` (indexed by joint).
pub fn fit_spheres(
    depth: &OptimizedDepth,
    intrinsics: &CameraIntrinsics,
    joints: &[JointSample; JOINT_COUNT],
    method: SphereMethod,
    out: &mut [SphereMeasurement; JOINT_COUNT],
) {
    for (joint, slot) in joints.iter().zip(out.iter_mut()) {
        *slot = match fit_sphere(depth, intrinsics, joint, method) {
            Ok(sphere) => SphereMeasurement::fitted(sphere),
            Err(reason) => SphereMeasurement::missing(joint.position_mm, reason),
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::depth_optimization::tests::TestFrame;

    fn intrinsics(w: u32, h: u32) -> CameraIntrinsics {
        CameraIntrinsics {
            width: w,
            height: h,
            fx: 100.0,
            fy: 100.0,
            cx: 10.0,
            cy: 10.0,
        }
    }

    fn fit_sphere_paper(
        depth: &OptimizedDepth,
        k: &CameraIntrinsics,
        joint: &JointSample,
    ) -> Result<Sphere, NoSphereReason> {
        let paper = fit_sphere(depth, k, joint, SphereMethod::Paper);
        // On flat boxes the surface-distance method can only be tighter.
        let surface = fit_sphere(depth, k, joint, SphereMethod::SurfaceDistance);
        match (&paper, &surface) {
            (Ok(p), Ok(s)) => assert!(s.radius_mm <= p.radius_mm + 1e-4, "{p:?} {s:?}"),
            // A surface-distance scan may end on the distance bound before the border.
            (Ok(_), Err(_)) => panic!("{paper:?} {surface:?}"),
            _ => {}
        }
        paper
    }

    fn joint_at(k: &CameraIntrinsics, u: f32, v: f32, z: f32) -> JointSample {
        JointSample {
            position_mm: k.point_in_camera(u, v, z),
            confidence: 1.0,
        }
    }

    #[test]
    fn single_joint_on_a_box_takes_the_nearest_edge_in_mm() {
        // 9 × 5 box at 1000 mm; joint at its centre pixel, 50 mm behind the surface.
        let mut frame = TestFrame::new(21, 21);
        frame.rect(6, 14, 8, 12, 1000);
        let depth = frame.unfiltered();
        let k = intrinsics(21, 21);
        let sphere = fit_sphere_paper(&depth, &k, &joint_at(&k, 10.0, 10.0, 1050.0)).unwrap();
        // ±v: the edge is 2.5 px away, at the joint's depth 1050 mm / 100 px.
        assert!((sphere.radius_mm - 26.25).abs() < 1e-3, "{sphere:?}");
        assert_eq!(sphere.bound, RadiusBound::MinusV);
        // Deeper inside a wide box, r_z bounds it.
        let sphere = fit_sphere_paper(&depth, &k, &joint_at(&k, 10.0, 10.0, 1010.0)).unwrap();
        assert!((sphere.radius_mm - 10.0).abs() < 1e-3);
        assert_eq!(sphere.bound, RadiusBound::Depth);
    }

    #[test]
    fn scans_reaching_the_border_are_discarded() {
        let mut frame = TestFrame::new(21, 21);
        frame.rect(0, 14, 0, 20, 1000); // touches the left, top and bottom borders
        let depth = frame.unfiltered();
        let k = intrinsics(21, 21);
        let sphere = fit_sphere_paper(&depth, &k, &joint_at(&k, 10.0, 10.0, 1200.0)).unwrap();
        assert_eq!(sphere.bound, RadiusBound::PlusU);
        assert!((sphere.radius_mm - 4.5 * 12.0).abs() < 1e-3);

        let mut full = TestFrame::new(21, 21);
        full.rect(0, 20, 0, 20, 1000);
        assert_eq!(
            fit_sphere_paper(&full.unfiltered(), &k, &joint_at(&k, 10.0, 10.0, 1200.0)),
            Err(NoSphereReason::NoValidCandidate)
        );
    }

    #[test]
    fn joints_lost_off_image_off_subject_or_in_front_get_no_sphere() {
        let mut frame = TestFrame::new(21, 21);
        frame.rect(6, 14, 8, 12, 1000);
        let depth = frame.unfiltered();
        let k = intrinsics(21, 21);
        let mut lost = joint_at(&k, 10.0, 10.0, 1050.0);
        lost.confidence = 0.0;
        assert_eq!(
            fit_sphere_paper(&depth, &k, &lost),
            Err(NoSphereReason::JointLost)
        );
        assert_eq!(
            fit_sphere_paper(&depth, &k, &joint_at(&k, -3.0, 10.0, 1050.0)),
            Err(NoSphereReason::JointOffImage)
        );
        assert_eq!(
            fit_sphere_paper(&depth, &k, &joint_at(&k, 2.0, 2.0, 1050.0)),
            Err(NoSphereReason::JointOffSubject)
        );
        assert_eq!(
            fit_sphere_paper(&depth, &k, &joint_at(&k, 10.0, 10.0, 950.0)),
            Err(NoSphereReason::JointInFrontOfSurface)
        );
        let behind_camera = JointSample {
            position_mm: [0.0, 0.0, -5.0],
            confidence: 1.0,
        };
        assert_eq!(
            fit_sphere_paper(&depth, &k, &behind_camera),
            Err(NoSphereReason::JointOffImage)
        );
    }

    #[test]
    fn fit_spheres_records_a_reason_for_every_missing_joint() {
        let mut frame = TestFrame::new(21, 21);
        frame.rect(6, 14, 8, 12, 1000);
        let k = intrinsics(21, 21);
        let mut joints = [JointSample::default(); JOINT_COUNT];
        joints[0] = joint_at(&k, 10.0, 10.0, 1050.0);
        let mut out = [SphereMeasurement::default(); JOINT_COUNT];
        fit_spheres(
            &frame.unfiltered(),
            &k,
            &joints,
            SphereMethod::Paper,
            &mut out,
        );
        assert!(out[0].get().is_ok());
        for s in &out[1..] {
            assert_eq!(s.get(), Err(NoSphereReason::JointLost));
        }
    }
}
