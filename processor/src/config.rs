//! The processor's configuration: the readings of the paper's ambiguous steps
//! (docs/contracts.md, "Readings of the paper's ambiguous parts") and the improvements, each selectable so both can be
//! measured. TOML keys are kebab-case; unknown keys are an error naming the key.
//!
//! Each stage's settings and mode enums live beside the algorithm they select
//! ([`FilterConfig`] in `depth_optimization`, [`BodyConfig`] in `body_dimensions`,
//! [`SphereMethod`] in `sphere_fitting`); this module only composes them, validates the
//! whole naming the bad key, and resolves what they name — the Gaussian kernel and the
//! proportion table — for the frame processor. The dependency goes one way: the
//! algorithms never import from here.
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
//! shoulder-joint-to-acromion-mm = 20.0
//! hand-joint-past-wrist = 0.30
//! elbow-back-of-joint = true
//! floor = "plane"                     # or "background" (level camera), "lowest-pixel"
//! combine = "fitted"                  # or "inverse-variance", "mean" (eq. 7 as written)
//! height-direct-sigma-mm = 15.0
//! shoulder-width-direct-sigma-mm = 15.0
//! height-term-sigma-mm = [...]        # fitted on ANSUR II's fitting half
//! shoulder-term-sigma-mm = [...]
//! shoulder-head-width-term = "fallback"  # or "combine"
//! head-joint-to-vertex-mm = 114.4     # crown cut: fitted on ANSUR II's fitting half
//! stature-per-acromial-height = 1.2188
//! shoulder-joint-below-acromion-mm = 53.4
//! crown-cut-sigma-mm = [...]          # fitted on ANSUR II's fitting half
//! height-from = "combined"            # or "head-joint", "shoulders" (one term alone)
//! installed-camera-height-mm = 1900.0 # no floor in view: the mount's measured height
//! installed-camera-tilt-deg = 0.0     # ... and tilt down, when the source has no gravity
//! ```

use serde::{Deserialize, Serialize};

use crate::depth_optimization::{GaussianKernel, KernelError, MAX_KERNEL_SIZE};
use crate::proportions::{ProportionTable, ProportionsError};

// Re-exported so that `config::FilterMode` and the like keep working.
pub use crate::body_dimensions::{
    BodyConfig, Combine, DirectDepth, FloorMethod, HeightFrom, ShoulderWidthMethod, TermUse,
};
pub use crate::depth_optimization::{FilterConfig, FilterMode};
pub use crate::sphere_fitting::SphereMethod;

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
    #[error(transparent)]
    Proportions(#[from] ProportionsError),
    #[error("proportion table file `{path}`: {cause}")]
    ProportionsFile { path: String, cause: std::io::Error },
    #[error("processor config: {0}")]
    /// The cause is in the message only (not also `source()`: a chain would say it twice).
    Toml(toml::de::Error),
}

impl ProcessorConfig {
    /// Parses a TOML configuration (unknown keys are an error).
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        let config: Self = toml::from_str(text).map_err(ConfigError::Toml)?;
        config.validate()?;
        Ok(config)
    }

    /// Checks every value, naming the first bad key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let f = &self.filter;
        // The kernel's own constructor is the one rule for its size and σ.
        self.kernel()?;
        if !(0.0..=1.0).contains(&f.hole_min_weight) {
            return Err(ConfigError::Invalid {
                key: "filter.hole-min-weight",
                message: format!("{} must be between 0 and 1", f.hole_min_weight),
            });
        }
        let b = &self.body;
        for (key, fit) in [
            ("body.chest-girth-fit", b.chest_girth_fit),
            ("body.waist-girth-fit", b.waist_girth_fit),
            ("body.hip-girth-fit", b.hip_girth_fit),
            ("body.chest-depth-fit", b.chest_depth_fit),
        ] {
            if !fit.iter().all(|c| c.is_finite() && c.abs() <= 10_000.0) {
                return Err(ConfigError::Invalid {
                    key,
                    message: format!(
                        "{fit:?} must be three finite numbers [per arc (depth), per width, \
                         offset mm], each at most 10000 in magnitude"
                    ),
                });
            }
        }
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
        for (key, value, range) in [
            (
                "body.head-joint-to-vertex-mm",
                Some(b.head_joint_to_vertex_mm),
                0.0..=200.0,
            ),
            (
                "body.stature-per-acromial-height",
                Some(b.stature_per_acromial_height),
                1.0..=1.5,
            ),
            (
                "body.shoulder-joint-below-acromion-mm",
                Some(b.shoulder_joint_below_acromion_mm),
                0.0..=150.0,
            ),
            ("body.turned-away-deg", Some(b.turned_away_deg), 0.0..=90.0),
            (
                "body.installed-camera-height-mm",
                b.installed_camera_height_mm,
                crate::floor::MIN_CAMERA_HEIGHT_MM..=3000.0,
            ),
            (
                "body.installed-camera-tilt-deg",
                b.installed_camera_tilt_deg,
                -crate::floor::MAX_TILT_DEG..=crate::floor::MAX_TILT_DEG,
            ),
        ] {
            // `None`: an optional key left unset.
            if let Some(value) = value
                && !(value.is_finite() && range.contains(&value))
            {
                return Err(ConfigError::Invalid {
                    key,
                    message: format!(
                        "{value} must be between {} and {}",
                        range.start(),
                        range.end()
                    ),
                });
            }
        }
        if b.installed_camera_tilt_deg.is_some() && b.installed_camera_height_mm.is_none() {
            return Err(ConfigError::Invalid {
                key: "body.installed-camera-tilt-deg",
                message: "needs body.installed-camera-height-mm (the tilt alone places no \
                          floor)"
                    .to_owned(),
            });
        }
        let terms = b
            .height_term_sigma_mm
            .iter()
            .map(|&s| ("body.height-term-sigma-mm", s))
            .chain(
                b.crown_cut_sigma_mm
                    .iter()
                    .map(|&s| ("body.crown-cut-sigma-mm", s)),
            )
            .chain(
                b.shoulder_term_sigma_mm
                    .iter()
                    .map(|&s| ("body.shoulder-term-sigma-mm", s)),
            );
        for (key, sigma) in [
            ("body.height-direct-sigma-mm", b.height_direct_sigma_mm),
            (
                "body.shoulder-width-direct-sigma-mm",
                b.shoulder_width_direct_sigma_mm,
            ),
        ]
        .into_iter()
        .chain(terms)
        {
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

    /// The Gaussian kernel of `filter`: the one place it is built (the frame processor
    /// and [`validate`](Self::validate) both come here), an error naming the bad key.
    pub fn kernel(&self) -> Result<GaussianKernel, ConfigError> {
        GaussianKernel::new(self.filter.kernel_size, self.filter.sigma_px).map_err(|e| match e {
            KernelError::Size(size) => ConfigError::Invalid {
                key: "filter.kernel-size",
                message: format!("{size} must be odd and between 1 and {MAX_KERNEL_SIZE}"),
            },
            KernelError::Sigma(sigma) => ConfigError::Invalid {
                key: "filter.sigma-px",
                message: format!("{sigma} must be finite and positive"),
            },
        })
    }

    /// The proportion table: the inline one, a built-in, or the file `proportions` names.
    /// The one place it is resolved (the frame processor calls this once, when built);
    /// [`validate`](Self::validate) reads no file.
    pub fn proportion_table(&self) -> Result<ProportionTable, ConfigError> {
        if let Some(table) = &self.proportions_table {
            return Ok(table.clone());
        }
        if let Some(table) = ProportionTable::builtin(&self.proportions) {
            return Ok(table?);
        }
        let text = std::fs::read_to_string(&self.proportions).map_err(|source| {
            ConfigError::ProportionsFile {
                path: self.proportions.clone(),
                cause: source,
            }
        })?;
        Ok(ProportionTable::from_toml_str(&text, &self.proportions)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The error and its `source()` chain as anyhow's `{:#}` prints them.
    fn chain(e: &dyn std::error::Error) -> String {
        let mut text = e.to_string();
        let mut next = e.source();
        while let Some(cause) = next {
            text.push_str(&format!(": {cause}"));
            next = cause.source();
        }
        text
    }

    #[test]
    fn a_missing_proportion_table_file_says_its_cause_once() {
        use std::error::Error as _;
        let config = ProcessorConfig {
            proportions: "/nonexistent/fitroom-table.toml".to_owned(),
            ..ProcessorConfig::default()
        };
        let e = config.proportion_table().unwrap_err();
        let text = chain(&e);
        assert!(text.contains("/nonexistent/fitroom-table.toml"), "{text}");
        assert_eq!(text.matches("os error 2").count(), 1, "{text}");
        let e = ProcessorConfig::from_toml_str("window = [").unwrap_err();
        let text = chain(&e);
        assert!(text.starts_with("processor config: "), "{text}");
        assert!(
            e.source().is_none(),
            "the cause would be said twice: {text}"
        );
    }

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
    fn an_installed_camera_needs_a_plausible_height_and_a_tilt_needs_the_height() {
        let config = ProcessorConfig::from_toml_str(
            "[body]\ninstalled-camera-height-mm = 1900.0\ninstalled-camera-tilt-deg = 5.0\n",
        )
        .unwrap();
        assert_eq!(config.body.installed_camera_height_mm, Some(1900.0));
        assert_eq!(config.body.installed_camera_tilt_deg, Some(5.0));
        let mut bad = ProcessorConfig::default();
        bad.body.waist_girth_fit[2] = f32::NAN;
        let e = bad.validate().unwrap_err().to_string();
        assert!(e.contains("body.waist-girth-fit"), "{e}");
        for (text, key) in [
            (
                "[body]\ninstalled-camera-height-mm = 100.0\n",
                "body.installed-camera-height-mm",
            ),
            (
                "[body]\ninstalled-camera-height-mm = 1900.0\ninstalled-camera-tilt-deg = 60.0\n",
                "body.installed-camera-tilt-deg",
            ),
            (
                "[body]\ninstalled-camera-tilt-deg = 5.0\n",
                "body.installed-camera-tilt-deg",
            ),
        ] {
            let err = ProcessorConfig::from_toml_str(text).unwrap_err();
            assert!(err.to_string().contains(key), "{text}: {err}");
        }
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
