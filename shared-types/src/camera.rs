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
