//! A frame a person can look at: a false-colour depth image (the tracked subject in a
//! turbo colour map, the room in grey, no reading black) with the skeleton drawn on it
//! and, optionally, the collision spheres as circles.

use std::path::Path;

use fitroom_shared_types::{CameraIntrinsics, JOINT_COUNT, Joint, JointSample};
use image::{Rgb, RgbImage};
use imageproc::drawing::{draw_filled_circle_mut, draw_hollow_circle_mut, draw_line_segment_mut};

/// The skeleton's bones, as joint pairs.
pub const BONES: [(Joint, Joint); 14] = [
    (Joint::Head, Joint::Neck),
    (Joint::Neck, Joint::LeftShoulder),
    (Joint::Neck, Joint::RightShoulder),
    (Joint::LeftShoulder, Joint::LeftElbow),
    (Joint::LeftElbow, Joint::LeftHand),
    (Joint::RightShoulder, Joint::RightElbow),
    (Joint::RightElbow, Joint::RightHand),
    (Joint::Neck, Joint::Torso),
    (Joint::Torso, Joint::LeftHip),
    (Joint::Torso, Joint::RightHip),
    (Joint::LeftHip, Joint::LeftKnee),
    (Joint::LeftKnee, Joint::LeftFoot),
    (Joint::RightHip, Joint::RightKnee),
    (Joint::RightKnee, Joint::RightFoot),
];

/// A preview could not be written.
#[derive(Debug, thiserror::Error)]
pub enum PreviewError {
    #[error("{path}: cannot write preview: {source}")]
    Write {
        path: String,
        #[source]
        source: image::ImageError,
    },
    #[error("preview of a {width}×{height} frame given {depth} depth and {labels} label pixels")]
    BufferSize {
        width: u32,
        height: u32,
        depth: usize,
        labels: usize,
    },
}

/// One frame to preview.
#[derive(Clone, Copy, Debug)]
pub struct PreviewFrame<'a> {
    pub intrinsics: CameraIntrinsics,
    pub depth: &'a [u16],
    pub depth_unit_mm: f32,
    pub labels: &'a [u8],
    /// The tracked subject's label (0: nobody, no skeleton drawn).
    pub subject: u8,
    pub joints: &'a [JointSample; JOINT_COUNT],
    /// Collision sphere radius per joint, in mm, drawn as circles.
    pub sphere_radius_mm: Option<&'a [f32; JOINT_COUNT]>,
}

/// Google's polynomial approximation of the turbo colour map, `t` in [0, 1].
fn turbo(t: f32) -> Rgb<u8> {
    let t = t.clamp(0.0, 1.0);
    let poly = |c: [f32; 6]| c[0] + t * (c[1] + t * (c[2] + t * (c[3] + t * (c[4] + t * c[5]))));
    let r = poly([
        0.135_721_38,
        4.615_392_6,
        -42.660_323,
        132.131_08,
        -152.942_4,
        59.286_38,
    ]);
    let g = poly([
        0.091_402_61,
        2.194_188_4,
        4.842_966_6,
        -14.185_033,
        4.277_298_6,
        2.829_566,
    ]);
    let b = poly([
        0.106_673_3,
        12.641_946,
        -60.582_05,
        110.362_77,
        -89.903_11,
        27.348_25,
    ]);
    let byte = |x: f32| (x.clamp(0.0, 1.0) * 255.0).round() as u8;
    Rgb([byte(r), byte(g), byte(b)])
}

/// Renders `frame` as a false-colour image.
pub fn render(frame: &PreviewFrame<'_>) -> Result<RgbImage, PreviewError> {
    let k = frame.intrinsics;
    if frame.depth.len() != k.pixel_count() || frame.labels.len() != k.pixel_count() {
        return Err(PreviewError::BufferSize {
            width: k.width,
            height: k.height,
            depth: frame.depth.len(),
            labels: frame.labels.len(),
        });
    }
    let unit = frame.depth_unit_mm;
    let is_subject =
        |i: usize| frame.subject != 0 && frame.labels[i] == frame.subject && frame.depth[i] != 0;
    // Colour ±400 mm around the subject's median depth, so flying pixels do not
    // stretch the scale.
    let mut subject_depths: Vec<u16> = (0..k.pixel_count())
        .filter(|&i| is_subject(i))
        .map(|i| frame.depth[i])
        .collect();
    let median = if subject_depths.is_empty() {
        0.0
    } else {
        let mid = subject_depths.len() / 2;
        *subject_depths.select_nth_unstable(mid).1 as f32 * unit
    };
    let (near, span) = (median - 400.0, 800.0);
    let mut image = RgbImage::new(k.width, k.height);
    for (i, pixel) in image.pixels_mut().enumerate() {
        let z = frame.depth[i] as f32 * unit;
        *pixel = if frame.depth[i] == 0 {
            Rgb([0, 0, 0])
        } else if is_subject(i) {
            turbo(1.0 - (z - near) / span)
        } else {
            // Room in grey, nearer is lighter.
            let g = (230.0 - z / 8000.0 * 200.0).clamp(30.0, 230.0) as u8;
            Rgb([g, g, g])
        };
    }
    if frame.subject == 0 {
        return Ok(image);
    }
    let pixel_of = |j: Joint| {
        let s = frame.joints[j.index()];
        if s.is_tracked() {
            k.pixel_of(s.position_mm)
        } else {
            None
        }
    };
    for (a, b) in BONES {
        if let (Some(pa), Some(pb)) = (pixel_of(a), pixel_of(b)) {
            draw_line_segment_mut(
                &mut image,
                (pa[0], pa[1]),
                (pb[0], pb[1]),
                Rgb([255, 255, 255]),
            );
        }
    }
    for joint in Joint::ALL {
        let Some(p) = pixel_of(joint) else { continue };
        let centre = (p[0].round() as i32, p[1].round() as i32);
        if let Some(radii) = frame.sphere_radius_mm {
            let z = frame.joints[joint.index()].position_mm[2];
            let r_px = (radii[joint.index()] * k.fx / z).round() as i32;
            if r_px > 0 {
                draw_hollow_circle_mut(&mut image, centre, r_px, Rgb([255, 255, 255]));
            }
        }
        draw_filled_circle_mut(&mut image, centre, 4, Rgb([0, 0, 0]));
        draw_filled_circle_mut(&mut image, centre, 3, Rgb([255, 0, 255]));
    }
    Ok(image)
}

/// Renders `frame` and writes it as a PNG.
pub fn write(path: &Path, frame: &PreviewFrame<'_>) -> Result<(), PreviewError> {
    render(frame)?
        .save(path)
        .map_err(|source| PreviewError::Write {
            path: path.display().to_string(),
            source,
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_subject_in_colour_and_joints_on_top() {
        let k = CameraIntrinsics {
            width: 40,
            height: 30,
            fx: 40.0,
            fy: 40.0,
            cx: 19.5,
            cy: 14.5,
        };
        let mut depth = vec![4000u16; 1200];
        let mut labels = vec![0u8; 1200];
        for i in 300..900 {
            depth[i] = 2000 + (i % 40) as u16;
            labels[i] = 1;
        }
        depth[0] = 0;
        let mut joints = [JointSample::default(); JOINT_COUNT];
        joints[0] = JointSample {
            position_mm: [0.0, 0.0, 2000.0],
            confidence: 1.0,
        };
        let frame = PreviewFrame {
            intrinsics: k,
            depth: &depth,
            depth_unit_mm: 1.0,
            labels: &labels,
            subject: 1,
            joints: &joints,
            sphere_radius_mm: None,
        };
        let image = render(&frame).unwrap();
        assert_eq!(*image.get_pixel(0, 0), Rgb([0, 0, 0]));
        let room = image.get_pixel(5, 29);
        assert!(room[0] == room[1] && room[1] == room[2]);
        let person = image.get_pixel(5, 10);
        assert!(
            person[0] != person[1] || person[1] != person[2],
            "{person:?}"
        );
        assert_eq!(*image.get_pixel(20, 15), Rgb([255, 0, 255]));
    }

    #[test]
    fn writes_a_png_that_image_tools_open() {
        let k = CameraIntrinsics {
            width: 40,
            height: 30,
            fx: 40.0,
            fy: 40.0,
            cx: 19.5,
            cy: 14.5,
        };
        let depth = vec![3000u16; 1200];
        let labels = vec![0u8; 1200];
        let joints = [JointSample::default(); JOINT_COUNT];
        let radii = [50.0; JOINT_COUNT];
        let frame = PreviewFrame {
            intrinsics: k,
            depth: &depth,
            depth_unit_mm: 1.0,
            labels: &labels,
            subject: 0,
            joints: &joints,
            sphere_radius_mm: Some(&radii),
        };
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("preview.png");
        write(&path, &frame).unwrap();
        let image = image::open(&path).unwrap();
        assert!(matches!(image, image::DynamicImage::ImageRgb8(_)));
        assert_eq!((image.width(), image.height()), (40, 30));
        assert_eq!(image.into_rgb8(), render(&frame).unwrap());
    }
}
