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

use fitroom_shared_types::{
    CameraIntrinsics, JOINT_COUNT, JointSample, NoSphereReason, RadiusBound, Sphere,
    SphereMeasurement,
};

use crate::depth_optimization::OptimizedDepth;

/// Fits the sphere of one joint on the optimised depth map.
pub fn fit_sphere(
    depth: &OptimizedDepth,
    intrinsics: &CameraIntrinsics,
    joint: &JointSample,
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
    let mm_per_px_u = z_mm / intrinsics.fx;
    let mm_per_px_v = z_mm / intrinsics.fy;
    let (wi, hi) = (depth.image_width() as isize, depth.image_height() as isize);

    // Each scan returns the pixel index of the first non-subject pixel, or None at the
    // border; the silhouette edge lies half a pixel before it.
    let minus_u = (0..u).rev().find(|&i| !depth.is_subject(i, v));
    let plus_u = (u + 1..wi).find(|&i| !depth.is_subject(i, v));
    let minus_v = (0..v).rev().find(|&j| !depth.is_subject(u, j));
    let plus_v = (v + 1..hi).find(|&j| !depth.is_subject(u, j));

    let candidates = [
        (
            RadiusBound::MinusU,
            minus_u.map(|i| (uf - (i as f32 + 0.5)) * mm_per_px_u),
        ),
        (
            RadiusBound::PlusU,
            plus_u.map(|i| ((i as f32 - 0.5) - uf) * mm_per_px_u),
        ),
        (
            RadiusBound::MinusV,
            minus_v.map(|j| (vf - (j as f32 + 0.5)) * mm_per_px_v),
        ),
        (
            RadiusBound::PlusV,
            plus_v.map(|j| ((j as f32 - 0.5) - vf) * mm_per_px_v),
        ),
    ];
    let mut best: Option<(RadiusBound, f32)> = None;
    for (bound, r) in candidates {
        if let Some(r) = r
            && best.is_none_or(|(_, b)| r < b)
        {
            best = Some((bound, r.max(0.0)));
        }
    }
    let (mut bound, mut radius_mm) = best.ok_or(NoSphereReason::NoValidCandidate)?;
    if r_z < radius_mm {
        bound = RadiusBound::Depth;
        radius_mm = r_z;
    }
    Ok(Sphere {
        center_mm: joint.position_mm,
        radius_mm,
        bound,
    })
}

/// Fits every joint's sphere into `out` (indexed by joint).
pub fn fit_spheres(
    depth: &OptimizedDepth,
    intrinsics: &CameraIntrinsics,
    joints: &[JointSample; JOINT_COUNT],
    out: &mut [SphereMeasurement; JOINT_COUNT],
) {
    for (joint, slot) in joints.iter().zip(out.iter_mut()) {
        *slot = match fit_sphere(depth, intrinsics, joint) {
            Ok(sphere) => SphereMeasurement::fitted(sphere),
            Err(reason) => SphereMeasurement::missing(joint.position_mm, reason),
        };
    }
}
