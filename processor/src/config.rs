//! The processor's configuration: the readings of the paper's ambiguous steps (DESIGN.md,
//! "where the paper is ambiguous") and the improvements, each selectable so both can be
//! measured. TOML keys are kebab-case; unknown keys are an error naming the key.
//!
//! ```toml
//! proportions = "ansur2-fitted"       # or "paper-canon", or a path to a table file
//! spheres = "surface-distance"       # or "paper" (Alg. 2 as written)
//! parallel = false
//! max-pixels = 2073600
//! [filter]
//! mode = "normalized"                 # or "paper" (Alg. 1 as written)
//! kernel-size = 5
//! sigma-px = 1.1
//! fill-holes = true
//! hole-min-weight = 0.3
//! [body]
//! shoulder-width = "joints"           # or "silhouette"
//! direct-depth = "joints"             # or "surface"
//! floor = "background"                # or "lowest-pixel"
//! shoulder-joint-to-acromion-mm = 20.0
//! hand-joint-past-wrist = 0.30
//! elbow-back-of-joint = true
//! combine = "inverse-variance"        # or "mean" (eq. 7 as written)
//! height-direct-sigma-mm = 15.0
//! shoulder-width-direct-sigma-mm = 15.0
//! ```

use serde::{Deserialize, Serialize};

use crate::depth_optimization::{GaussianKernel, MAX_KERNEL_SIZE};
use crate::proportions::ProportionTable;
pub use crate::sphere_fitting::SphereMethod;

/// How Alg. 1 filters the subject's depth.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FilterMode {
    /// Alg. 1 as written: background and holes take the subject's mean depth, then a
    /// Gaussian filter, written back at subject pixels.
    Paper,
    /// Normalised convolution `blur(depth · mask) / blur(mask)`: the silhouette edge is
    /// not pulled toward the mean and holes are filled from their neighbours.
    #[default]
    Normalized,
}

/// Alg. 1 settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct FilterConfig {
    pub mode: FilterMode,
    /// Gaussian kernel size in pixels (odd, 1..=63); 1 disables smoothing.
    pub kernel_size: usize,
    /// Gaussian σ in pixels.
    pub sigma_px: f32,
    /// Give holes (subject label, depth 0) a filtered depth.
    pub fill_holes: bool,
    /// Normalised mode: fill a hole only where at least this fraction of the kernel's
    /// weight falls on subject pixels with a reading.
    pub hole_min_weight: f32,
}

impl Default for FilterConfig {
    fn default() -> Self {
        Self {
            mode: FilterMode::Normalized,
            kernel_size: 5,
            // OpenCV's σ for a 5-tap kernel (0.3·((5−1)/2 − 1) + 0.8).
            sigma_px: 1.1,
            fill_holes: true,
            hole_min_weight: 0.3,
        }
    }
}

/// Where the direct shoulder width comes from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ShoulderWidthMethod {
    /// The 3-D distance between the two shoulder joints (biacromial-like).
    #[default]
    Joints,
    /// The silhouette's width at the shoulder joints' row, back-projected at their depth
    /// (the deltoids are included: bideltoid-like).
    Silhouette,
}

/// Which depth the silhouette's top and bottom edges are back-projected at.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DirectDepth {
    /// The mean optimised depth of the edge row's subject pixels (the paper's reading:
    /// measure on the depth map). Biased at the top: the top row sees the face in front
    /// of the head's contour.
    Surface,
    /// The depth of the body part's joint: the head's contour lies in its centre plane.
    #[default]
    Joints,
}

/// Where the floor under the subject is.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FloorMethod {
    /// The lowest subject pixel's lower edge (the paper's reading). From a camera above
    /// the feet that edge is the front of the foot, a centimetre or two above the floor.
    LowestPixel,
    /// The floor itself: the back-projected readings of the background pixels just below
    /// the feet; the lowest subject pixel when there are none.
    #[default]
    Background,
}

/// How eq. 7 combines the direct measure with the proportion-scaled ones.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Combine {
    /// The plain mean (eq. 7 as written).
    Mean,
    /// Weighted by inverse variance: each proportion estimate by its table's residual
    /// over ANSUR II (the population's spread), the direct one by its sensor sigma.
    #[default]
    InverseVariance,
}

/// Table 1 measurement settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct BodyConfig {
    pub shoulder_width: ShoulderWidthMethod,
    pub direct_depth: DirectDepth,
    pub floor: FloorMethod,
    /// `shoulder-width = "joints"`: how far each acromion (the end of biacromial breadth)
    /// lies lateral to the shoulder joint, mm. The glenohumeral centre, where trackers put
    /// the shoulder joint, sits ≈ 20 mm medial to the acromion's tip; 0 = the joints'
    /// distance as is.
    pub shoulder_joint_to_acromion_mm: f32,
    /// Where the hand joint lies past the wrist crease, as a fraction of hand length:
    /// trackers put it at the palm's centre, half a palm past the wrist (ANSUR II mean
    /// palmlength / 2·handlength = 0.30). Wrist–fingertip = (hand joint → fingertip) /
    /// (1 − this); 0 = the hand joint is the wrist (the paper's reading).
    pub hand_joint_past_wrist: f32,
    pub combine: Combine,
    /// `combine = "inverse-variance"`: standard error of one frame's direct body height.
    pub height_direct_sigma_mm: f32,
    /// `combine = "inverse-variance"`: standard error of one frame's direct shoulder width.
    pub shoulder_width_direct_sigma_mm: f32,
    /// Add the arm's half-width at the elbow to elbow–fingertip, as Table 1's measure
    /// runs from the back of the elbow, one elbow radius behind the joint.
    pub elbow_back_of_joint: bool,
}

impl Default for BodyConfig {
    fn default() -> Self {
        Self {
            shoulder_width: ShoulderWidthMethod::Joints,
            direct_depth: DirectDepth::Joints,
            floor: FloorMethod::Background,
            shoulder_joint_to_acromion_mm: 20.0,
            hand_joint_past_wrist: 0.30,
            elbow_back_of_joint: true,
            combine: Combine::InverseVariance,
            height_direct_sigma_mm: 15.0,
            shoulder_width_direct_sigma_mm: 15.0,
        }
    }
}

/// Everything the frame processor needs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct ProcessorConfig {
    pub filter: FilterConfig,
    /// The proportion table of eq. 6: a built-in name (`paper-canon`, `ansur2-fitted`) or
    /// the path of a table file (read once, when the processor is built).
    pub proportions: String,
    /// An inline proportion table; when set it is used instead of `proportions`.
    pub proportions_table: Option<ProportionTable>,
    pub body: BodyConfig,
    /// How Alg. 2 finds the radius candidates.
    pub spheres: SphereMethod,
    /// Spread the filter's row passes over rayon's pool.
    pub parallel: bool,
    /// Frames with more pixels are rejected (`frame_too_large`).
    pub max_pixels: u32,
}

impl Default for ProcessorConfig {
    fn default() -> Self {
        Self {
            filter: FilterConfig::default(),
            proportions: crate::proportions::ANSUR2_FITTED.to_owned(),
            proportions_table: None,
            body: BodyConfig::default(),
            spheres: SphereMethod::default(),
            parallel: false,
            max_pixels: 1920 * 1080,
        }
    }
}

/// A configuration value is unusable; the message names the key.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("config key `{key}`: {message}")]
    Invalid { key: &'static str, message: String },
    #[error("proportion table `{origin}`: {message}")]
    Proportions { origin: String, message: String },
    #[error("proportion table file `{path}`: {source}")]
    ProportionsFile {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("processor config: {0}")]
    Toml(#[from] toml::de::Error),
}

impl ProcessorConfig {
    /// Parses a TOML configuration (unknown keys are an error).
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        let config: Self = toml::from_str(text)?;
        config.validate()?;
        Ok(config)
    }

    /// Checks every value, naming the first bad key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let f = &self.filter;
        if f.kernel_size.is_multiple_of(2) || f.kernel_size == 0 || f.kernel_size > MAX_KERNEL_SIZE
        {
            return Err(ConfigError::Invalid {
                key: "filter.kernel-size",
                message: format!(
                    "{} must be odd and between 1 and {MAX_KERNEL_SIZE}",
                    f.kernel_size
                ),
            });
        }
        if !(f.sigma_px.is_finite() && f.sigma_px > 0.0) {
            return Err(ConfigError::Invalid {
                key: "filter.sigma-px",
                message: format!("{} must be finite and positive", f.sigma_px),
            });
        }
        if !(0.0..=1.0).contains(&f.hole_min_weight) {
            return Err(ConfigError::Invalid {
                key: "filter.hole-min-weight",
                message: format!("{} must be between 0 and 1", f.hole_min_weight),
            });
        }
        let b = &self.body;
        if !(b.shoulder_joint_to_acromion_mm.is_finite()
            && (0.0..=100.0).contains(&b.shoulder_joint_to_acromion_mm))
        {
            return Err(ConfigError::Invalid {
                key: "body.shoulder-joint-to-acromion-mm",
                message: format!(
                    "{} must be between 0 and 100",
                    b.shoulder_joint_to_acromion_mm
                ),
            });
        }
        if !(0.0..0.9).contains(&b.hand_joint_past_wrist) {
            return Err(ConfigError::Invalid {
                key: "body.hand-joint-past-wrist",
                message: format!("{} must be in [0, 0.9)", b.hand_joint_past_wrist),
            });
        }
        for (key, sigma) in [
            ("body.height-direct-sigma-mm", b.height_direct_sigma_mm),
            (
                "body.shoulder-width-direct-sigma-mm",
                b.shoulder_width_direct_sigma_mm,
            ),
        ] {
            if !(sigma.is_finite() && sigma > 0.0) {
                return Err(ConfigError::Invalid {
                    key,
                    message: format!("{sigma} must be finite and positive"),
                });
            }
        }
        if self.max_pixels == 0 {
            return Err(ConfigError::Invalid {
                key: "max-pixels",
                message: "must be positive".to_owned(),
            });
        }
        if self.proportions_table.is_none() && self.proportions.trim().is_empty() {
            return Err(ConfigError::Invalid {
                key: "proportions",
                message: "names no table".to_owned(),
            });
        }
        if let Some(table) = &self.proportions_table {
            table.validate("proportions-table")?;
        }
        Ok(())
    }

    /// The Gaussian kernel of `filter`.
    pub fn kernel(&self) -> Result<GaussianKernel, ConfigError> {
        GaussianKernel::new(self.filter.kernel_size, self.filter.sigma_px).map_err(|e| {
            ConfigError::Invalid {
                key: "filter",
                message: e.to_string(),
            }
        })
    }

    /// The proportion table: the inline one, a built-in, or the file `proportions` names.
    pub fn proportion_table(&self) -> Result<ProportionTable, ConfigError> {
        if let Some(table) = &self.proportions_table {
            return Ok(table.clone());
        }
        if let Some(table) = ProportionTable::builtin(&self.proportions) {
            return table;
        }
        let text = std::fs::read_to_string(&self.proportions).map_err(|source| {
            ConfigError::ProportionsFile {
                path: self.proportions.clone(),
                source,
            }
        })?;
        ProportionTable::from_toml_str(&text, &self.proportions)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_config_is_valid_and_round_trips_through_toml() {
        let config = ProcessorConfig::default();
        config.validate().unwrap();
        let text = toml::to_string(&config).unwrap();
        assert!(text.contains("kernel-size = 5"), "{text}");
        assert_eq!(ProcessorConfig::from_toml_str(&text).unwrap(), config);
    }

    #[test]
    fn partial_toml_keeps_defaults_for_missing_keys() {
        let config =
            ProcessorConfig::from_toml_str("[filter]\nmode = \"paper\"\nkernel-size = 7\n")
                .unwrap();
        assert_eq!(config.filter.mode, FilterMode::Paper);
        assert_eq!(config.filter.kernel_size, 7);
        assert_eq!(config.filter.sigma_px, 1.1);
        assert_eq!(config.proportions, "ansur2-fitted");
    }

    #[test]
    fn rejects_unknown_keys_naming_them() {
        let err = ProcessorConfig::from_toml_str("[filter]\nkernel = 5\n").unwrap_err();
        assert!(err.to_string().contains("kernel"), "{err}");
    }

    #[test]
    fn rejects_even_kernel_size_naming_the_key() {
        let mut config = ProcessorConfig::default();
        config.filter.kernel_size = 4;
        let err = config.validate().unwrap_err();
        assert!(err.to_string().contains("filter.kernel-size"), "{err}");
        config.filter.kernel_size = 5;
        config.filter.sigma_px = f32::NAN;
        let err = config.validate().unwrap_err();
        assert!(err.to_string().contains("filter.sigma-px"), "{err}");
    }

    #[test]
    fn unknown_proportion_file_is_an_error_naming_the_path() {
        let config = ProcessorConfig {
            proportions: "/nonexistent/table.toml".to_owned(),
            ..ProcessorConfig::default()
        };
        let err = config.proportion_table().unwrap_err();
        assert!(err.to_string().contains("/nonexistent/table.toml"), "{err}");
    }
}
