//! A frame a person can look at: a false-colour depth image (the tracked subject in a
//! turbo colour map stretched over the subject's own depth range, so the body's relief
//! shows, the room in grey, no reading black) with the skeleton drawn on it, optionally
//! the collision spheres as circles, and a legend to its right: the colour bar with its
//! depths in mm.
//!
//! The legend's text is DejaVu Sans (the `dejavu` crate, the font the experiment's plots
//! use, [`register_font`]) rasterised by plotters' `ab_glyph`: no system font is needed.

use std::path::Path;
use std::sync::OnceLock;

use fitroom_shared_types::{CameraIntrinsics, JOINT_COUNT, Joint, JointSample};
use image::{Rgb, RgbImage};
use plotters::prelude::*;
use plotters::style::FontStyle;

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
    #[error("the preview's legend: {0}")]
    Legend(String),
}

/// The name plots and previews draw their text in: DejaVu Sans, embedded.
pub const FONT: &str = "sans-serif";

/// Registers the embedded DejaVu Sans (the `dejavu` crate) as plotters' [`FONT`], once per
/// process: the experiment's plots and the previews draw their text with it.
pub fn register_font() -> Result<(), PreviewError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular()).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(PreviewError::Legend(
            "the embedded DejaVu Sans font does not load".to_owned(),
        ))
    }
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

/// The subject's colour scale: `near_mm` (red) to `far_mm` (blue) on the turbo map.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DepthScale {
    pub near_mm: f32,
    pub far_mm: f32,
}

/// The percentiles of the subject's depths the scale spans: its own relief, without the
/// few flying pixels at its edges stretching it.
pub const SCALE_PERCENTILES: (f32, f32) = (0.02, 0.98);
/// The least depth range of the scale, mm (a flat subject is not stretched into noise).
pub const MIN_SPAN_MM: f32 = 100.0;
/// Readings of the subject's label farther than this from its median depth are not the
/// body (the label's bleed onto the room behind it, flying pixels) and are left out of
/// the scale; they are drawn at its ends.
pub const BODY_REACH_MM: f32 = 750.0;

impl DepthScale {
    /// The scale of a subject whose depth readings are `depths_mm` (any order): from the
    /// 2nd to the 98th percentile of those within [`BODY_REACH_MM`] of their median,
    /// widened about their middle to at least [`MIN_SPAN_MM`]. `None` without a finite
    /// reading.
    #[must_use]
    pub fn of_subject(depths_mm: &mut [f32]) -> Option<Self> {
        let mut finite: Vec<f32> = depths_mm
            .iter()
            .copied()
            .filter(|d| d.is_finite())
            .collect();
        if finite.is_empty() {
            return None;
        }
        let middle = finite.len() / 2;
        let median = *finite.select_nth_unstable_by(middle, f32::total_cmp).1;
        finite.retain(|d| (d - median).abs() <= BODY_REACH_MM);
        let last = finite.len() - 1;
        let at = |finite: &mut Vec<f32>, q: f32| {
            let i = ((last as f32) * q).round() as usize;
            *finite.select_nth_unstable_by(i.min(last), f32::total_cmp).1
        };
        let (lo, hi) = (
            at(&mut finite, SCALE_PERCENTILES.0),
            at(&mut finite, SCALE_PERCENTILES.1),
        );
        let (mid, half) = (0.5 * (lo + hi), 0.5 * (hi - lo).max(MIN_SPAN_MM));
        Some(Self {
            near_mm: mid - half,
            far_mm: mid + half,
        })
    }

    /// Where `z_mm` lies on the scale: 1 at `near_mm` (and nearer), 0 at `far_mm` (and
    /// farther).
    #[must_use]
    pub fn position(&self, z_mm: f32) -> f32 {
        (1.0 - (z_mm - self.near_mm) / (self.far_mm - self.near_mm)).clamp(0.0, 1.0)
    }

    /// The colour of a subject pixel at `z_mm`: turbo, red = near, blue = far.
    #[must_use]
    pub fn colour(&self, z_mm: f32) -> Rgb<u8> {
        turbo(self.position(z_mm))
    }

    /// The legend's ticks, mm: the multiples of a round step (1, 2, 2.5 or 5 × 10ⁿ mm)
    /// within the scale, 3 to 10 of them.
    #[must_use]
    pub fn ticks_mm(&self) -> Vec<f32> {
        let span = self.far_mm - self.near_mm;
        if !(span.is_finite() && span > 0.0) {
            return Vec::new();
        }
        let mut step = 1.0f32;
        'search: for exponent in 0..6 {
            for m in [1.0, 2.0, 2.5, 5.0] {
                step = m * 10f32.powi(exponent);
                if span / step <= 8.0 {
                    break 'search;
                }
            }
        }
        let first = (self.near_mm / step).ceil() as i64;
        let last = (self.far_mm / step).floor() as i64;
        (first..=last).map(|k| k as f32 * step).collect()
    }
}

/// Google's polynomial approximation of the turbo colour map, `t` in [0, 1].
#[must_use]
pub fn turbo(t: f32) -> Rgb<u8> {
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

/// Width of the legend strip to the right of the frame, px.
pub const LEGEND_WIDTH: u32 = 112;
/// A pixel without a reading.
const NO_READING: Rgb<u8> = Rgb([0, 0, 0]);
/// The legend strip's background.
const LEGEND_BACKGROUND: Rgb<u8> = Rgb([24, 24, 24]);

/// The room (a reading that is not the subject's): grey, nearer is lighter.
fn room_grey(z_mm: f32) -> Rgb<u8> {
    let g = (230.0 - z_mm / 8000.0 * 200.0).clamp(30.0, 230.0) as u8;
    Rgb([g, g, g])
}

/// Draws the legend into the strip of `image` right of column `x0`: the colour bar (near
/// at the top) with its depths in mm, and the swatches of the room and of no reading.
fn draw_legend(
    image: &mut RgbImage,
    x0: u32,
    scale: Option<DepthScale>,
) -> Result<(), PreviewError> {
    register_font()?;
    let (w, h) = image.dimensions();
    for y in 0..h {
        for x in x0..w {
            image.put_pixel(x, y, LEGEND_BACKGROUND);
        }
    }
    let bar_x = x0 + 10;
    let (top, bottom) = (28u32, h.saturating_sub(52).max(29));
    let y_of = |s: &DepthScale, z: f32| top as f32 + (1.0 - s.position(z)) * (bottom - top) as f32;
    if let Some(s) = &scale {
        for y in top..=bottom {
            let t = 1.0 - (y - top) as f32 / (bottom - top) as f32;
            for x in bar_x..bar_x + 16 {
                put(image, i64::from(x), i64::from(y), turbo(t));
            }
        }
        for tick in s.ticks_mm() {
            let y = y_of(s, tick).round() as i64;
            for x in bar_x + 16..bar_x + 21 {
                put(image, i64::from(x), y, Rgb([255, 255, 255]));
            }
        }
    }
    let swatches = [(room_grey(3000.0), "room"), (NO_READING, "no reading")];
    for (n, (colour, _)) in swatches.iter().enumerate() {
        let y = i64::from(h) - 40 + 16 * n as i64;
        for dy in 0..10 {
            for dx in 0..16 {
                put(image, i64::from(bar_x) + dx, y + dy, *colour);
            }
        }
    }
    let mut buffer = std::mem::take(image).into_raw();
    {
        let root = BitMapBackend::with_buffer(&mut buffer, (w, h)).into_drawing_area();
        let font = |size: f64| (FONT, size).into_font().color(&WHITE);
        let text = |s: &str, x: u32, y: i64, size: f64| {
            root.draw(&Text::new(s.to_owned(), (x as i32, y as i32), font(size)))
                .map_err(|e| PreviewError::Legend(e.to_string()))
        };
        text("depth, mm", bar_x - 4, 8, 13.0)?;
        match &scale {
            Some(s) => {
                for tick in s.ticks_mm() {
                    text(
                        &format!("{tick:.0}"),
                        bar_x + 24,
                        y_of(s, tick).round() as i64 - 6,
                        12.0,
                    )?;
                }
            }
            None => text("no subject", bar_x, i64::from(top), 12.0)?,
        }
        for (n, (_, label)) in swatches.iter().enumerate() {
            text(label, bar_x + 22, i64::from(h) - 41 + 16 * n as i64, 12.0)?;
        }
        root.present()
            .map_err(|e| PreviewError::Legend(e.to_string()))?;
    }
    *image = RgbImage::from_raw(w, h, buffer)
        .ok_or_else(|| PreviewError::Legend("the image buffer changed size".to_owned()))?;
    Ok(())
}

/// Renders `frame` as a false-colour image, the legend to its right.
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
    let mut subject_depths: Vec<f32> = (0..k.pixel_count())
        .filter(|&i| is_subject(i))
        .map(|i| f32::from(frame.depth[i]) * unit)
        .collect();
    let scale = DepthScale::of_subject(&mut subject_depths);
    let mut image = RgbImage::new(k.width + LEGEND_WIDTH, k.height);
    for (i, &d) in frame.depth.iter().enumerate() {
        let z = f32::from(d) * unit;
        let colour = match scale {
            _ if d == 0 => NO_READING,
            Some(scale) if is_subject(i) => scale.colour(z),
            _ => room_grey(z),
        };
        image.put_pixel(i as u32 % k.width, i as u32 / k.width, colour);
    }
    draw_legend(&mut image, k.width, scale)?;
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

    /// A subject 300 mm deep from front to back (its columns 2000–2300 mm away), the
    /// room 4 m away, on a frame tall enough for the legend.
    fn relief_frame(depth: &mut Vec<u16>, labels: &mut Vec<u8>) -> CameraIntrinsics {
        let k = CameraIntrinsics {
            width: 64,
            height: 200,
            fx: 100.0,
            fy: 100.0,
            cx: 31.5,
            cy: 99.5,
        };
        *depth = vec![4000u16; k.pixel_count()];
        *labels = vec![0u8; k.pixel_count()];
        for y in 20..180 {
            for x in 10..=40 {
                let i = y * 64 + x;
                depth[i] = 2000 + 10 * (x as u16 - 10);
                labels[i] = 1;
            }
        }
        k
    }

    #[test]
    fn the_subject_s_relief_spans_the_whole_colour_scale() {
        // The bug: the scale spanned ±400 mm about the subject's median, so a body 300 mm
        // deep used the middle third of the map and looked one colour. Its nearest and
        // farthest readings now take the scale's two ends.
        let (mut depth, mut labels) = (Vec::new(), Vec::new());
        let k = relief_frame(&mut depth, &mut labels);
        let joints = [JointSample::default(); JOINT_COUNT];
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
        assert_eq!(*image.get_pixel(10, 100), turbo(1.0), "the nearest column");
        assert_eq!(*image.get_pixel(40, 100), turbo(0.0), "the farthest column");
        assert_eq!(*image.get_pixel(25, 100), turbo(0.5), "the middle column");
    }

    #[test]
    fn the_scale_comes_from_the_subject_s_percentiles_and_has_round_ticks() {
        let mut depths: Vec<f32> = (0..=1000).map(|i| 2000.0 + 0.3 * i as f32).collect();
        // The label's bleed onto the wall behind (5 % of the readings) does not stretch it.
        depths.extend([4500.0; 50]);
        let s = DepthScale::of_subject(&mut depths).unwrap();
        assert!(
            (s.near_mm - 2006.0).abs() < 1.0 && (s.far_mm - 2294.0).abs() < 2.5,
            "{s:?}"
        );
        assert_eq!(s.position(1500.0), 1.0);
        assert_eq!(s.position(3000.0), 0.0);
        assert_eq!(s.colour(s.near_mm), turbo(1.0));
        assert_eq!(s.ticks_mm(), [2050.0, 2100.0, 2150.0, 2200.0, 2250.0]);
        // A flat subject: at least MIN_SPAN_MM about its depth.
        let flat = DepthScale::of_subject(&mut [2500.0; 10]).unwrap();
        assert_eq!((flat.near_mm, flat.far_mm), (2450.0, 2550.0));
        assert_eq!(flat.ticks_mm(), [2460.0, 2480.0, 2500.0, 2520.0, 2540.0]);
        assert_eq!(DepthScale::of_subject(&mut []), None);
        assert_eq!(DepthScale::of_subject(&mut [f32::NAN]), None);
        let wide = DepthScale {
            near_mm: 1000.0,
            far_mm: 4000.0,
        };
        assert_eq!(
            wide.ticks_mm(),
            [1000.0, 1500.0, 2000.0, 2500.0, 3000.0, 3500.0, 4000.0]
        );
    }

    #[test]
    fn the_legend_draws_the_colour_bar_and_its_mm_labels_beside_the_frame() {
        let (mut depth, mut labels) = (Vec::new(), Vec::new());
        let k = relief_frame(&mut depth, &mut labels);
        let joints = [JointSample::default(); JOINT_COUNT];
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
        assert_eq!(image.width(), 64 + LEGEND_WIDTH);
        // The bar: near (red end) at its top, far (blue end) at its bottom.
        let bar_x = 64 + 10 + 8;
        assert_eq!(*image.get_pixel(bar_x, 28), turbo(1.0));
        assert_eq!(*image.get_pixel(bar_x, 200 - 52), turbo(0.0));
        // The labels: light text pixels right of the bar, beside each tick.
        let scale = DepthScale {
            near_mm: 2006.0,
            far_mm: 2294.0,
        };
        let s = DepthScale::of_subject(
            &mut (0..depth.len())
                .filter(|&i| labels[i] == 1)
                .map(|i| f32::from(depth[i]))
                .collect::<Vec<_>>(),
        )
        .unwrap();
        assert!((s.near_mm - scale.near_mm).abs() < 10.0, "{s:?}");
        let ticks = s.ticks_mm();
        assert!(ticks.len() >= 3, "{ticks:?}");
        let text_pixels = |y0: u32, y1: u32| {
            (y0..y1)
                .flat_map(|y| (64 + 34..64 + LEGEND_WIDTH).map(move |x| (x, y)))
                .filter(|&(x, y)| image.get_pixel(x, y)[0] > 128)
                .count()
        };
        for tick in &ticks {
            let y = (28.0 + (1.0 - s.position(*tick)) * (148.0 - 28.0)).round() as u32;
            assert!(
                text_pixels(y - 6, y + 7) > 10,
                "no label at the {tick} mm tick"
            );
        }
        // And nothing drawn over the frame itself: the room is still grey there.
        let room = *image.get_pixel(60, 5);
        assert!(
            room[0] == room[1] && room[1] == room[2] && room[0] > 100,
            "{room:?}"
        );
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
        assert_eq!((image.width(), image.height()), (40 + LEGEND_WIDTH, 30));
        assert_eq!(image.into_rgb8(), render(&frame).unwrap());
    }
}
