//! The synthetic sensor's pinhole camera (contract 1): exact depth and label images of
//! a body standing on a floor in front of a back wall.
//!
//! The room's frame ("world") has its origin on the floor below the camera's optical
//! centre, Y up, Z horizontal toward the subject. The camera stands `camera_height_mm`
//! above the floor and is tilted `camera_tilt_deg` down about its X axis (no roll, no
//! pan), so a point `p` of the room is `camera_from_world · (p − (0, h, 0))` in camera
//! coordinates. Floor and wall are planes perpendicular to the camera's Y–Z plane, so
//! the background's depth depends on the image row alone.
//!
//! A realistic body's triangle mesh is rasterised: each triangle's pixels are those whose
//! centre its projection covers, their depth the exact intersection of the pixel's ray
//! with the triangle's plane.
//!
//! Each primitive is ray-cast only inside its screen-space bounding box, against a
//! z-buffer that starts as the (precomputed) floor-and-wall background. A camera ray
//! through pixel `(u, v)` has direction `((u − cx)/fx, (cy − v)/fy, 1)`, so its ray
//! parameter is the depth `Z` itself.

use fitroom_shared_types::CameraIntrinsics;
use serde::{Deserialize, Serialize};

use nalgebra::Matrix3;

use crate::body::Body;
use crate::geometry::Vec3;
use crate::mesh::TriMesh;

/// Where the camera stands relative to the floor, the subject and the back wall.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    pub intrinsics: CameraIntrinsics,
    /// Height of the optical centre above the floor.
    pub camera_height_mm: f32,
    /// Downward tilt of the optical axis from the horizontal, degrees (0 = level).
    pub camera_tilt_deg: f32,
    /// Horizontal distance from the camera to the subject's coronal plane.
    pub subject_distance_mm: f32,
    /// Horizontal distance from the camera to the back wall.
    pub wall_distance_mm: f32,
}

impl Scene {
    /// The rotation taking room directions into camera coordinates (a tilt down by
    /// `camera_tilt_deg` about X): rows are the camera's X, Y, Z axes in the room.
    #[must_use]
    pub fn camera_from_world(&self) -> Matrix3<f32> {
        let (s, c) = self.camera_tilt_deg.to_radians().sin_cos();
        Matrix3::new(1.0, 0.0, 0.0, 0.0, c, s, 0.0, -s, c)
    }

    /// A room point (origin on the floor below the camera, Y up) in camera coordinates.
    #[must_use]
    pub fn point_in_camera(&self, room_mm: Vec3) -> Vec3 {
        self.camera_from_world() * (room_mm - Vec3::new(0.0, self.camera_height_mm, 0.0))
    }

    /// The floor in camera coordinates: the point below the optical centre and the
    /// unit normal pointing up (what NiTE2's `floor` reports).
    #[must_use]
    pub fn floor_in_camera(&self) -> (Vec3, Vec3) {
        let r = self.camera_from_world();
        (
            self.point_in_camera(Vec3::zeros()),
            r * Vec3::new(0.0, 1.0, 0.0),
        )
    }
}

/// Pixel rectangle `[u0, u1) × [v0, v1)`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PixelBox {
    pub u0: u32,
    pub v0: u32,
    pub u1: u32,
    pub v1: u32,
}

impl PixelBox {
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.u0 >= self.u1 || self.v0 >= self.v1
    }

    fn union(self, other: PixelBox) -> PixelBox {
        if self.is_empty() {
            return other;
        }
        if other.is_empty() {
            return self;
        }
        PixelBox {
            u0: self.u0.min(other.u0),
            v0: self.v0.min(other.v0),
            u1: self.u1.max(other.u1),
            v1: self.v1.max(other.v1),
        }
    }
}

/// Renders bodies for one [`Scene`].
#[derive(Clone, Debug)]
pub struct Renderer {
    scene: Scene,
    ray_x: Vec<f32>,
    ray_y: Vec<f32>,
    background_depth_mm: Vec<u16>,
}

fn depth_to_u16(depth_mm: f32) -> u16 {
    depth_mm.round().clamp(0.0, 65535.0) as u16
}

/// The z-buffer test and write of pixel `[u, v]` (index `i`) at depth `z_mm`: nearer
/// than what `depth_mm` holds, it takes the depth and `label` and joins `covered`.
fn plot(
    depth_mm: &mut [u16],
    labels: &mut [u8],
    covered: &mut PixelBox,
    [u, v]: [u32; 2],
    i: usize,
    z_mm: f32,
    label: u8,
) {
    if z_mm > 0.0 && z_mm < f32::from(depth_mm[i]) {
        depth_mm[i] = depth_to_u16(z_mm).max(1);
        labels[i] = label;
        *covered = covered.union(PixelBox {
            u0: u,
            v0: v,
            u1: u + 1,
            v1: v + 1,
        });
    }
}

impl Renderer {
    #[must_use]
    pub fn new(scene: Scene) -> Self {
        let k = scene.intrinsics;
        let ray_x: Vec<f32> = (0..k.width).map(|u| (u as f32 - k.cx) / k.fx).collect();
        let ray_y: Vec<f32> = (0..k.height).map(|v| (k.cy - v as f32) / k.fy).collect();
        let mut background_depth_mm = vec![0u16; k.pixel_count()];
        let (s, c) = scene.camera_tilt_deg.to_radians().sin_cos();
        for (v, row) in background_depth_mm
            .chunks_exact_mut(k.width as usize)
            .enumerate()
        {
            // The ray t·(dx, dy, 1) meets the floor (normal (0, c, −s), the camera h
            // above it) at t = h / (s − dy·c), and the wall (normal (0, s, c), W ahead
            // along the floor) at t = W / (dy·s + c); t is the depth Z.
            let dy = ray_y[v];
            let positive = |t: f32| if t > 0.0 { t } else { f32::INFINITY };
            let floor_z = positive(scene.camera_height_mm / (s - dy * c));
            let wall_z = positive(scene.wall_distance_mm / (dy * s + c));
            row.fill(depth_to_u16(floor_z.min(wall_z)));
        }
        Self {
            scene,
            ray_x,
            ray_y,
            background_depth_mm,
        }
    }

    #[must_use]
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The empty room: floor and wall depth, label 0 everywhere.
    pub fn render_background(&self, depth_mm: &mut [u16], labels: &mut [u8]) {
        depth_mm.copy_from_slice(&self.background_depth_mm);
        labels.fill(0);
    }

    /// Exact depth of the room (no subject), per pixel.
    #[must_use]
    pub fn background_depth_mm(&self) -> &[u16] {
        &self.background_depth_mm
    }

    /// Renders `body` (in camera coordinates) over the background with `label`, and
    /// returns the bounding box of the pixels it covers.
    pub fn render(
        &self,
        body: &Body,
        label: u8,
        depth_mm: &mut [u16],
        labels: &mut [u8],
    ) -> PixelBox {
        self.render_background(depth_mm, labels);
        self.render_over(body, label, depth_mm, labels)
    }

    /// Renders `body` and what it wears ([`Body::cloth`], under the same label: the
    /// middleware's user map covers the clothes) over whatever `depth_mm` holds (a
    /// z-buffer).
    pub fn render_over(
        &self,
        body: &Body,
        label: u8,
        depth_mm: &mut [u16],
        labels: &mut [u8],
    ) -> PixelBox {
        let k = self.scene.intrinsics;
        let width = k.width as usize;
        let mut covered = PixelBox::default();
        for primitive in body.primitives.iter().chain(&body.cloth) {
            let Some(bbox) = self.screen_box(&primitive.bounding_corners()) else {
                continue;
            };
            let o = primitive.local_from_world * (-primitive.origin);
            let l = primitive.local_from_world;
            let (c0, c1, c2) = (
                l.column(0).into_owned(),
                l.column(1).into_owned(),
                l.column(2).into_owned(),
            );
            for v in bbox.v0..bbox.v1 {
                let row_dir = c1 * self.ray_y[v as usize] + c2;
                let row = v as usize * width;
                for u in bbox.u0..bbox.u1 {
                    let d = c0 * self.ray_x[u as usize] + row_dir;
                    if let Some((t_in, _)) = primitive.local_interval(&o, &d) {
                        let i = row + u as usize;
                        plot(depth_mm, labels, &mut covered, [u, v], i, t_in, label);
                    }
                }
            }
        }
        for mesh in [&body.mesh, &body.cloth_mesh].into_iter().flatten() {
            covered = covered.union(self.rasterise(mesh, label, depth_mm, labels));
        }
        covered
    }

    /// Draws `mesh` (camera coordinates) into the z-buffer `depth_mm` with `label`.
    fn rasterise(
        &self,
        mesh: &TriMesh,
        label: u8,
        depth_mm: &mut [u16],
        labels: &mut [u8],
    ) -> PixelBox {
        let k = self.scene.intrinsics;
        let width = k.width as usize;
        let projected: Vec<Option<[f32; 2]>> = mesh
            .vertices
            .iter()
            .map(|p| (p.z > 1.0).then(|| [k.cx + p.x * k.fx / p.z, k.cy - p.y * k.fy / p.z]))
            .collect();
        let edge = |a: [f32; 2], b: [f32; 2], p: [f32; 2]| {
            (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
        };
        let mut covered = PixelBox::default();
        for t in &mesh.triangles {
            let [Some(a), Some(b), Some(c)] = t.map(|i| projected[i as usize]) else {
                continue;
            };
            let area = edge(a, b, c);
            if area == 0.0 {
                continue;
            }
            let clip = |x: f32, hi: u32| x.clamp(0.0, hi as f32) as u32;
            let u0 = clip(a[0].min(b[0]).min(c[0]).ceil(), k.width);
            let u1 = clip(a[0].max(b[0]).max(c[0]).floor() + 1.0, k.width);
            let v0 = clip(a[1].min(b[1]).min(c[1]).ceil(), k.height);
            let v1 = clip(a[1].max(b[1]).max(c[1]).floor() + 1.0, k.height);
            if u0 >= u1 || v0 >= v1 {
                continue;
            }
            let [pa, pb, pc] = mesh.corners(t);
            let normal = (pb - pa).cross(&(pc - pa));
            let plane = normal.dot(&pa);
            for v in v0..v1 {
                let row = v as usize * width;
                for u in u0..u1 {
                    let p = [u as f32, v as f32];
                    let (w0, w1, w2) = (edge(b, c, p), edge(c, a, p), edge(a, b, p));
                    let inside = if area > 0.0 {
                        w0 >= 0.0 && w1 >= 0.0 && w2 >= 0.0
                    } else {
                        w0 <= 0.0 && w1 <= 0.0 && w2 <= 0.0
                    };
                    if !inside {
                        continue;
                    }
                    let ray = Vec3::new(self.ray_x[u as usize], self.ray_y[v as usize], 1.0);
                    let along = normal.dot(&ray);
                    if along.abs() < f32::EPSILON {
                        continue;
                    }
                    let z = plane / along;
                    let i = row + u as usize;
                    plot(depth_mm, labels, &mut covered, [u, v], i, z, label);
                }
            }
        }
        covered
    }

    /// Pixel box covering the projection of `corners`, clipped to the image.
    fn screen_box(&self, corners: &[Vec3; 8]) -> Option<PixelBox> {
        let k = self.scene.intrinsics;
        let (mut u_min, mut u_max, mut v_min, mut v_max) = (
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::INFINITY,
            f32::NEG_INFINITY,
        );
        for c in corners {
            if c.z <= 1.0 {
                // Straddles the camera plane: fall back to the whole image.
                return Some(PixelBox {
                    u0: 0,
                    v0: 0,
                    u1: k.width,
                    v1: k.height,
                });
            }
            let u = k.cx + c.x * k.fx / c.z;
            let v = k.cy - c.y * k.fy / c.z;
            u_min = u_min.min(u);
            u_max = u_max.max(u);
            v_min = v_min.min(v);
            v_max = v_max.max(v);
        }
        let clip = |x: f32, hi: u32| x.clamp(0.0, hi as f32) as u32;
        let b = PixelBox {
            u0: clip(u_min.floor(), k.width),
            v0: clip(v_min.floor(), k.height),
            u1: clip(u_max.ceil() + 1.0, k.width),
            v1: clip(v_max.ceil() + 1.0, k.height),
        };
        (!b.is_empty()).then_some(b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anthropometry::{Sex, embedded_subject};
    use crate::body::Pose;
    use fitroom_shared_types::SensorPreset;
    use nalgebra::Matrix3;

    fn scene() -> Scene {
        Scene {
            intrinsics: SensorPreset::KinectV1.intrinsics(),
            camera_height_mm: 1000.0,
            camera_tilt_deg: 0.0,
            subject_distance_mm: 3000.0,
            wall_distance_mm: 4500.0,
        }
    }

    #[test]
    fn background_is_floor_below_the_horizon_and_wall_above() {
        let r = Renderer::new(scene());
        let k = scene().intrinsics;
        let at = |u: usize, v: usize| r.background_depth_mm()[v * k.width as usize + u];
        assert_eq!(at(10, 10), 4500);
        // Bottom row: the floor at camera_height / ((479 - 239.5) / 575.8).
        let expected = (1000.0 / ((479.0 - 239.5) / 575.8f32)).round() as u16;
        assert_eq!(at(320, 479), expected);
    }

    #[test]
    fn a_tilted_cameras_background_lies_on_the_floor_and_the_wall() {
        let scene = Scene {
            camera_height_mm: 1800.0,
            camera_tilt_deg: 20.0,
            subject_distance_mm: 2200.0,
            wall_distance_mm: 3700.0,
            ..scene()
        };
        let r = Renderer::new(scene);
        let k = scene.intrinsics;
        let (floor_point, up) = scene.floor_in_camera();
        let world_from_camera = scene.camera_from_world().transpose();
        let (mut on_floor, mut on_wall) = (0, 0);
        for v in (0..k.height).step_by(7) {
            for u in (0..k.width).step_by(11) {
                let z = f32::from(r.background_depth_mm()[(v * k.width + u) as usize]);
                let p = Vec3::from(k.point_in_camera(u as f32, v as f32, z));
                let height = up.dot(&(p - floor_point));
                let room = world_from_camera * p + Vec3::new(0.0, 1800.0, 0.0);
                // Depth is rounded to whole mm; at 4 m a mm of depth moves a floor
                // point by well under 2 mm along the normal.
                if height.abs() < 2.0 {
                    on_floor += 1;
                } else {
                    assert!((room.z - 3700.0).abs() < 2.0, "({u}, {v}): {room:?}");
                    assert!(height > 0.0, "({u}, {v}) is below the floor");
                    on_wall += 1;
                }
            }
        }
        // Tilted 20° down from 1.8 m, the lower half of the image is floor.
        assert!(on_floor > 1000 && on_wall > 1000, "{on_floor} {on_wall}");
    }

    #[test]
    fn a_near_subjects_feet_leave_the_image_of_a_level_camera() {
        let s = embedded_subject(Sex::Male, 0).unwrap();
        let at = |distance_mm: f32, height_mm: f32, tilt_deg: f32| {
            let scene = Scene {
                camera_height_mm: height_mm,
                camera_tilt_deg: tilt_deg,
                subject_distance_mm: distance_mm,
                wall_distance_mm: distance_mm + 1500.0,
                ..scene()
            };
            let body = Body::build(&s, Pose::APose, 0.0).transformed(
                &scene.camera_from_world(),
                scene.point_in_camera(Vec3::new(0.0, 0.0, distance_mm)),
            );
            let r = Renderer::new(scene);
            let k = scene.intrinsics;
            let mut depth = vec![0; k.pixel_count()];
            let mut labels = vec![0; k.pixel_count()];
            r.render(&body, 1, &mut depth, &mut labels)
        };
        let k = scene().intrinsics;
        // 1 m up, level, 2.2 m away: the view's lower edge meets the subject's plane
        // 2.2 m · 239.5 / 575.8 = 915 mm below the lens, 85 mm above the floor.
        assert_eq!(at(2200.0, 1000.0, 0.0).v1, k.height);
        // From 1.8 m up, tilted 20° down, the feet are in view at the same distance.
        assert!(at(2200.0, 1800.0, 20.0).v1 < k.height);
    }

    #[test]
    fn a_whole_person_fits_the_kinect_frame_at_three_metres() {
        let s = embedded_subject(Sex::Male, 0).unwrap();
        let r = Renderer::new(scene());
        let body = Body::build(&s, Pose::APose, 0.0)
            .transformed(&Matrix3::identity(), Vec3::new(0.0, -1000.0, 3000.0));
        let k = scene().intrinsics;
        let mut depth = vec![0; k.pixel_count()];
        let mut labels = vec![0; k.pixel_count()];
        let b = r.render(&body, 1, &mut depth, &mut labels);
        assert!(
            b.v0 > 0 && b.v1 < k.height && b.u0 > 0 && b.u1 < k.width,
            "{b:?}"
        );
        let subject = labels.iter().filter(|&&l| l == 1).count();
        assert!(subject > 10_000, "{subject}");
        // The subject is nearer than the wall wherever it is drawn.
        for (d, l) in depth.iter().zip(&labels) {
            if *l == 1 {
                assert!(*d > 2500 && *d < 3400, "{d}");
            }
        }
    }
}
