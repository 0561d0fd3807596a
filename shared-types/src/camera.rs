//! Contract 1: camera intrinsics, the OpenNI real-world coordinate convention, and
//! the sensor presets.
//!
//! Real-world coordinates are millimetres, origin at the camera, X to the right of the
//! image, Y up, Z away from the camera. Pixel `(u, v)` is column, row from the top-left,
//! with pixel centres at integer coordinates:
//! `X = (u - cx) * Z / fx`, `Y = (cy - v) * Z / fy`, `Z = depth`.

use bytemuck::{Pod, Zeroable};
#[cfg(feature = "iceoryx2")]
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// Pinhole intrinsics of a depth image, in pixels.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable, Serialize, Deserialize)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("fitroom::CameraIntrinsics::v1")
)]
pub struct CameraIntrinsics {
    pub width: u32,
    pub height: u32,
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
}

impl CameraIntrinsics {
    /// Number of pixels in one image.
    #[must_use]
    pub const fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Back-projects pixel `(u, v)` at depth `depth_mm` to a point in camera
    /// (OpenNI real-world) coordinates, in mm.
    #[must_use]
    pub fn point_in_camera(&self, u: f32, v: f32, depth_mm: f32) -> [f32; 3] {
        [
            (u - self.cx) * depth_mm / self.fx,
            (self.cy - v) * depth_mm / self.fy,
            depth_mm,
        ]
    }

    /// Projects a point in camera coordinates (mm) to pixel coordinates `(u, v)`.
    /// Returns `None` for points at or behind the camera plane.
    #[must_use]
    pub fn pixel_of(&self, point_in_camera: [f32; 3]) -> Option<[f32; 2]> {
        let [x, y, z] = point_in_camera;
        if z.is_nan() || z <= 0.0 {
            return None;
        }
        Some([self.cx + x * self.fx / z, self.cy - y * self.fy / z])
    }

    /// Size in mm of one pixel's footprint at depth `depth_mm`, horizontally.
    #[must_use]
    pub fn pixel_footprint_mm(&self, depth_mm: f32) -> f32 {
        depth_mm / self.fx
    }

    /// True when every field is usable: non-zero size, finite positive focal lengths and
    /// finite principal point.
    #[must_use]
    pub fn is_valid(&self) -> bool {
        self.width > 0
            && self.height > 0
            && self.fx.is_finite()
            && self.fy.is_finite()
            && self.fx > 0.0
            && self.fy > 0.0
            && self.cx.is_finite()
            && self.cy.is_finite()
    }
}

/// Longest image side accepted, in pixels (a frame larger than this is not a depth
/// sensor's).
pub const MAX_IMAGE_SIDE: u32 = 4096;
/// Most pixels of one image accepted (16 Mi): the frames hop's shared memory, the
/// recording reader's buffers and the processor's images are sized from the intrinsics,
/// so [`CameraIntrinsics::check`] bounds them before anything is allocated.
pub const MAX_PIXELS: usize = 16 * 1024 * 1024;
/// Focal lengths accepted, in pixels.
pub const FOCAL_LENGTH_RANGE_PX: std::ops::RangeInclusive<f32> = 1.0..=100_000.0;
/// Largest depth unit accepted (`depth_unit_mm`), in mm per depth-image unit.
pub const MAX_DEPTH_UNIT_MM: f32 = 100.0;

/// Intrinsics (or a depth unit) that no real depth sensor has; the message names the
/// field.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{field} {reason}")]
pub struct IntrinsicsError {
    /// The field, as camera.json names it (`width`, `fx`, `depth_unit_mm`, ...).
    pub field: &'static str,
    pub reason: String,
}

fn intrinsics_error(field: &'static str, reason: String) -> IntrinsicsError {
    IntrinsicsError { field, reason }
}

impl CameraIntrinsics {
    /// [`Self::check`] without the message: true when the intrinsics are physically
    /// plausible. Allocates nothing (the processor calls it on every frame).
    #[must_use]
    pub fn is_plausible(&self) -> bool {
        let sides = (1..=MAX_IMAGE_SIDE).contains(&self.width)
            && (1..=MAX_IMAGE_SIDE).contains(&self.height)
            && self.pixel_count() <= MAX_PIXELS;
        // `contains` is false for NaN.
        let focal =
            FOCAL_LENGTH_RANGE_PX.contains(&self.fx) && FOCAL_LENGTH_RANGE_PX.contains(&self.fy);
        let within = |c: f32, side: u32| {
            let side = side as f32;
            (-0.5 * side..=1.5 * side).contains(&c)
        };
        sides && focal && within(self.cx, self.width) && within(self.cy, self.height)
    }

    /// Checks the intrinsics for physical plausibility, before anything is sized from
    /// them: `width` and `height` in 1..=[`MAX_IMAGE_SIDE`] and at most [`MAX_PIXELS`]
    /// pixels; `fx`, `fy` finite and in [`FOCAL_LENGTH_RANGE_PX`]; `cx`, `cy` finite and
    /// within the image ± 50 % of its size. Stricter than [`Self::is_valid`].
    pub fn check(&self) -> Result<(), IntrinsicsError> {
        for (field, side) in [("width", self.width), ("height", self.height)] {
            if !(1..=MAX_IMAGE_SIDE).contains(&side) {
                return Err(intrinsics_error(
                    field,
                    format!("must be in 1..={MAX_IMAGE_SIDE} px, not {side}"),
                ));
            }
        }
        if self.pixel_count() > MAX_PIXELS {
            return Err(intrinsics_error(
                "width",
                format!(
                    "{}×{} is {} pixels, more than the {MAX_PIXELS} accepted",
                    self.width,
                    self.height,
                    self.pixel_count()
                ),
            ));
        }
        for (field, f) in [("fx", self.fx), ("fy", self.fy)] {
            if !(f.is_finite() && FOCAL_LENGTH_RANGE_PX.contains(&f)) {
                return Err(intrinsics_error(
                    field,
                    format!(
                        "must be a focal length in {}..={} px, not {f}",
                        FOCAL_LENGTH_RANGE_PX.start(),
                        FOCAL_LENGTH_RANGE_PX.end()
                    ),
                ));
            }
        }
        for (field, c, side) in [("cx", self.cx, self.width), ("cy", self.cy, self.height)] {
            let side = side as f32;
            let (low, high) = (-0.5 * side, 1.5 * side);
            if !(c.is_finite() && (low..=high).contains(&c)) {
                return Err(intrinsics_error(
                    field,
                    format!("must lie within the image ± 50 % ({low}..={high} px), not {c}"),
                ));
            }
        }
        Ok(())
    }
}

/// A depth unit (mm per depth-image unit) that is positive, finite and at most
/// [`MAX_DEPTH_UNIT_MM`].
#[must_use]
pub fn depth_unit_is_plausible(depth_unit_mm: f32) -> bool {
    depth_unit_mm.is_finite() && depth_unit_mm > 0.0 && depth_unit_mm <= MAX_DEPTH_UNIT_MM
}

/// Checks a depth unit (mm per depth-image unit): positive, finite, at most
/// [`MAX_DEPTH_UNIT_MM`].
pub fn check_depth_unit_mm(depth_unit_mm: f32) -> Result<(), IntrinsicsError> {
    if depth_unit_is_plausible(depth_unit_mm) {
        Ok(())
    } else {
        Err(intrinsics_error(
            "depth_unit_mm",
            format!("must be positive and at most {MAX_DEPTH_UNIT_MM} mm, not {depth_unit_mm}"),
        ))
    }
}

/// The sensor presets of contract 1 (intrinsics are nominal; a recording carries its own).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SensorPreset {
    /// 640×480, fx = fy = 575.8 (OpenNI default, 58.1°×45.3°).
    #[serde(rename = "kinect-v1")]
    KinectV1,
    /// 640×576, fx = fy = 504 (Azure Kinect NFOV unbinned).
    #[serde(rename = "azure-nfov")]
    AzureNfov,
    /// 1024×1024, fx = fy = 295.6 (Azure Kinect WFOV unbinned, pinhole approximation).
    #[serde(rename = "azure-wfov")]
    AzureWfov,
    /// 1280×720, fx = fy = 640 (RealSense D4xx class).
    #[serde(rename = "realsense-720p")]
    Realsense720p,
    /// 1920×1080, fx = fy = 960: not a contract-1 preset, a load-test stress size.
    #[serde(rename = "stress-1080p")]
    Stress1080p,
}

impl SensorPreset {
    /// The contract-1 presets, then the stress size.
    pub const ALL: [SensorPreset; 5] = [
        SensorPreset::KinectV1,
        SensorPreset::AzureNfov,
        SensorPreset::AzureWfov,
        SensorPreset::Realsense720p,
        SensorPreset::Stress1080p,
    ];

    /// The preset's kebab-case name (`kinect-v1`, ...).
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            SensorPreset::KinectV1 => "kinect-v1",
            SensorPreset::AzureNfov => "azure-nfov",
            SensorPreset::AzureWfov => "azure-wfov",
            SensorPreset::Realsense720p => "realsense-720p",
            SensorPreset::Stress1080p => "stress-1080p",
        }
    }

    /// Parses a preset name.
    #[must_use]
    pub fn from_name(name: &str) -> Option<SensorPreset> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }

    /// Nominal intrinsics, principal point at the image centre.
    #[must_use]
    pub fn intrinsics(self) -> CameraIntrinsics {
        let (width, height, f) = match self {
            SensorPreset::KinectV1 => (640, 480, 575.8),
            SensorPreset::AzureNfov => (640, 576, 504.0),
            SensorPreset::AzureWfov => (1024, 1024, 295.6),
            SensorPreset::Realsense720p => (1280, 720, 640.0),
            SensorPreset::Stress1080p => (1920, 1080, 960.0),
        };
        CameraIntrinsics {
            width,
            height,
            fx: f,
            fy: f,
            cx: (width as f32 - 1.0) / 2.0,
            cy: (height as f32 - 1.0) / 2.0,
        }
    }
}

impl std::fmt::Display for SensorPreset {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for SensorPreset {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::from_name(s).ok_or_else(|| {
            let names: Vec<&str> = Self::ALL.iter().map(|p| p.name()).collect();
            format!(
                "unknown sensor preset `{s}` (expected one of {})",
                names.join(", ")
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn back_projection_follows_openni_axes() {
        let k = SensorPreset::KinectV1.intrinsics();
        assert_eq!(k.cx, 319.5);
        assert_eq!(k.cy, 239.5);
        // Right of centre and above centre: +X, +Y.
        let p = k.point_in_camera(319.5 + 57.58, 239.5 - 57.58, 3000.0);
        assert!((p[0] - 300.0).abs() < 1e-3, "{p:?}");
        assert!((p[1] - 300.0).abs() < 1e-3, "{p:?}");
        assert_eq!(p[2], 3000.0);
        let uv = k.pixel_of(p).unwrap();
        assert!((uv[0] - 377.08).abs() < 1e-3 && (uv[1] - 181.92).abs() < 1e-3);
        assert_eq!(k.pixel_of([0.0, 0.0, 0.0]), None);
        assert_eq!(k.pixel_of([0.0, 0.0, f32::NAN]), None);
    }

    #[test]
    fn every_preset_passes_the_plausibility_check() {
        for p in SensorPreset::ALL {
            assert_eq!(p.intrinsics().check(), Ok(()), "{p}");
        }
        check_depth_unit_mm(1.0).unwrap();
        check_depth_unit_mm(0.125).unwrap();
    }

    #[test]
    fn implausible_intrinsics_are_refused_naming_the_field() {
        let k = SensorPreset::KinectV1.intrinsics();
        let field_of = |bad: CameraIntrinsics| bad.check().unwrap_err().field;
        let huge = CameraIntrinsics {
            width: 65_536,
            height: 65_536,
            ..k
        };
        let e = huge.check().unwrap_err();
        assert_eq!(e.field, "width");
        assert!(e.to_string().contains("65536"), "{e}");
        assert_eq!(field_of(CameraIntrinsics { width: 0, ..k }), "width");
        assert_eq!(field_of(CameraIntrinsics { height: 4097, ..k }), "height");
        assert_eq!(field_of(CameraIntrinsics { fx: 0.0, ..k }), "fx");
        assert_eq!(field_of(CameraIntrinsics { fx: 0.5, ..k }), "fx");
        assert_eq!(field_of(CameraIntrinsics { fy: f32::NAN, ..k }), "fy");
        assert_eq!(field_of(CameraIntrinsics { fy: 1e6, ..k }), "fy");
        assert_eq!(field_of(CameraIntrinsics { cx: 961.0, ..k }), "cx");
        assert_eq!(field_of(CameraIntrinsics { cx: -321.0, ..k }), "cx");
        assert_eq!(
            field_of(CameraIntrinsics {
                cy: f32::INFINITY,
                ..k
            }),
            "cy"
        );
        // The edges of the ranges are accepted.
        let edge = CameraIntrinsics {
            width: MAX_IMAGE_SIDE,
            height: MAX_IMAGE_SIDE,
            fx: 1.0,
            fy: 100_000.0,
            cx: -2048.0,
            cy: 6144.0,
        };
        assert_eq!(edge.check(), Ok(()));
        assert_eq!(edge.pixel_count(), MAX_PIXELS);
        for bad in [0.0, -1.0, 100.5, f32::NAN, f32::INFINITY] {
            assert_eq!(check_depth_unit_mm(bad).unwrap_err().field, "depth_unit_mm");
        }
    }

    #[test]
    fn presets_parse_and_are_valid() {
        for p in SensorPreset::ALL {
            assert_eq!(p.name().parse::<SensorPreset>(), Ok(p));
            assert!(p.intrinsics().is_valid());
        }
        assert!("kinect".parse::<SensorPreset>().is_err());
        // The configuration's serde names are the contract-1 names.
        for p in SensorPreset::ALL {
            let json = serde_json::to_string(&p).unwrap();
            assert_eq!(json, format!("\"{}\"", p.name()));
        }
        let fov = 2.0 * (320.0f32 / 575.8).atan().to_degrees();
        assert!((fov - 58.1).abs() < 0.2, "{fov}");
    }
}
