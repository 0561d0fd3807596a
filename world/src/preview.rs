//! A frame a person can look at: a false-colour depth image (the tracked subject in a
//! turbo colour map, the room in grey, no reading black) with the skeleton drawn on it
//! and, optionally, the collision spheres as circles.

use std::path::Path;

use fitroom_shared_types::{CameraIntrinsics, JOINT_COUNT, Joint, JointSample};
use image::{Rgb, RgbImage};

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
    #[error("{path}: cannot write preview: {cause}")]
    Write {
        path: String,
        cause: image::ImageError,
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

/// Sets the pixel `(x, y)` when it lies inside `image`.
fn put(image: &mut RgbImage, x: i64, y: i64, colour: Rgb<u8>) {
    if let (Ok(x), Ok(y)) = (u32::try_from(x), u32::try_from(y))
        && x < image.width()
        && y < image.height()
    {
        image.put_pixel(x, y, colour);
    }
}

/// A one-pixel line from `a` to `b` (Bresenham, endpoints rounded), clipped to the image.
fn draw_line(image: &mut RgbImage, a: [f32; 2], b: [f32; 2], colour: Rgb<u8>) {
    // Pixel centres of a preview are a few thousand apart at most; beyond the image a
    // line is clipped, so far-off endpoints are clamped first.
    let limit = 4.0 * f32::from(u16::MAX);
    let round = |v: f32| v.clamp(-limit, limit).round() as i64;
    let (mut x, mut y) = (round(a[0]), round(a[1]));
    let (x1, y1) = (round(b[0]), round(b[1]));
    let (dx, dy) = ((x1 - x).abs(), -(y1 - y).abs());
    let (sx, sy) = (if x < x1 { 1 } else { -1 }, if y < y1 { 1 } else { -1 });
    let mut err = dx + dy;
    loop {
        put(image, x, y, colour);
        if x == x1 && y == y1 {
            break;
        }
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            x += sx;
        }
        if e2 <= dx {
            err += dx;
            y += sy;
        }
    }
}

/// A disc of radius `r` pixels around `centre`.
fn draw_disc(image: &mut RgbImage, centre: (i64, i64), r: i64, colour: Rgb<u8>) {
    for dy in -r..=r {
        for dx in -r..=r {
            if dx * dx + dy * dy <= r * r {
                put(image, centre.0 + dx, centre.1 + dy, colour);
            }
        }
    }
}

/// A one-pixel circle of radius `r` pixels around `centre` (midpoint algorithm).
fn draw_circle(image: &mut RgbImage, centre: (i64, i64), r: i64, colour: Rgb<u8>) {
    let (mut x, mut y, mut err) = (r, 0_i64, 1 - r);
    while x >= y {
        for (px, py) in [
            (x, y),
            (y, x),
            (-y, x),
            (-x, y),
            (-x, -y),
            (-y, -x),
            (y, -x),
            (x, -y),
        ] {
            put(image, centre.0 + px, centre.1 + py, colour);
        }
        y += 1;
        if err < 0 {
            err += 2 * y + 1;
        } else {
            x -= 1;
            err += 2 * (y - x) + 1;
        }
    }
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
            draw_line(&mut image, pa, pb, Rgb([255, 255, 255]));
        }
    }
    for joint in Joint::ALL {
        let Some(p) = pixel_of(joint) else { continue };
        let centre = (p[0].round() as i64, p[1].round() as i64);
        if let Some(radii) = frame.sphere_radius_mm {
            let z = frame.joints[joint.index()].position_mm[2];
            // A circle larger than the image is not drawn (nor is a degenerate one).
            let r_px = (radii[joint.index()] * k.fx / z).round();
            if r_px >= 1.0 && r_px <= (k.width.max(k.height) as f32) * 2.0 {
                draw_circle(&mut image, centre, r_px as i64, Rgb([255, 255, 255]));
            }
        }
        draw_disc(&mut image, centre, 4, Rgb([0, 0, 0]));
        draw_disc(&mut image, centre, 3, Rgb([255, 0, 255]));
    }
    Ok(image)
}

/// Renders `frame` and writes it as a PNG.
pub fn write(path: &Path, frame: &PreviewFrame<'_>) -> Result<(), PreviewError> {
    render(frame)?
        .save(path)
        .map_err(|source| PreviewError::Write {
            path: path.display().to_string(),
            cause: source,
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
    fn lines_and_circles_land_on_the_right_pixels_and_clip_at_the_border() {
        let white = Rgb([255, 255, 255]);
        let mut image = RgbImage::new(20, 10);
        draw_line(&mut image, [1.0, 1.0], [6.0, 1.0], white);
        for x in 1..=6 {
            assert_eq!(*image.get_pixel(x, 1), white, "x {x}");
        }
        assert_eq!(*image.get_pixel(7, 1), Rgb([0, 0, 0]));
        draw_line(&mut image, [2.0, 3.0], [5.0, 6.0], white);
        for d in 0..=3 {
            assert_eq!(*image.get_pixel(2 + d, 3 + d), white, "d {d}");
        }
        // Off the image: clipped, no panic.
        draw_line(&mut image, [-50.0, 8.0], [1e9, 8.0], white);
        assert_eq!(*image.get_pixel(19, 8), white);
        let mut image = RgbImage::new(20, 20);
        draw_circle(&mut image, (10, 10), 5, white);
        for (x, y) in [(15, 10), (5, 10), (10, 15), (10, 5)] {
            assert_eq!(*image.get_pixel(x, y), white, "({x}, {y})");
        }
        assert_eq!(*image.get_pixel(10, 10), Rgb([0, 0, 0]));
        draw_disc(&mut image, (0, 0), 3, white);
        assert_eq!(*image.get_pixel(0, 0), white);
        assert_eq!(*image.get_pixel(2, 2), white);
        assert_eq!(*image.get_pixel(3, 3), Rgb([0, 0, 0]));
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
