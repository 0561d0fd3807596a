//! The consumer's configuration: Alg. 4's window length and estimator, the garment
//! catalogue and the selected garment (Alg. 3's cloth type), the avatar's reference body,
//! and when a shopper's session ends.
//!
//! Keys are kebab-case TOML; every key is optional (the defaults are the paper's: a
//! 30-frame window averaged by the plain mean) and unknown keys are errors, so a typo
//! never silently falls back to a default. `config/garments.toml` is a documented example.
//!
//! ```toml
//! garment = "tshirt"
//! z-scale = "x"          # Alg. 3's z factor: "x" (paper: z = x) or "depth" (chest depth)
//! [window]
//! frames = 30            # Alg. 4: one second at 30 fps
//! max-span-ms = 0        # 0: no bound on first-to-last frame time
//! [averaging]
//! estimator = "trimmed-mean"   # "mean" (paper), "median" or "trimmed-mean"
//! trim-fraction = 0.1
//! [session]
//! leave-after-frames = 10
//! max-gap-ms = 1000
//! max-open-sessions = 16
//! [avatar]
//! shoulder-width-mm = 415.0
//! height-mm = 1755.0
//! chest-depth-mm = 253.0 # optional; the "depth" rule's reference
//! [[garments]]
//! id = "tshirt"
//! [[garments.sizes]]
//! size = "M"
//! cut = "men"            # or "women"
//! shoulder-width-mm = 415.0
//! height-mm = 1755.0
//! ```

use fitroom_shared_types::parameters::{GARMENT_ID_LEN, GARMENT_SIZE_LEN};
use serde::{Deserialize, Serialize};

use crate::garments::{AvatarReference, GarmentCatalogue};
use crate::scale::ZScale;
use crate::temporal_averaging::Averaging;

/// Longest window accepted, in frames (five and a half minutes at 30 fps): a bound on the
/// memory a session reserves.
pub const MAX_WINDOW_FRAMES: u32 = 10_000;
/// Most sessions open at once accepted by validation.
pub const MAX_OPEN_SESSIONS: u32 = 1024;

/// A configuration that cannot be used; the message names the key.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The TOML does not parse, or a key is unknown or of the wrong type (the message
    /// gives the line and the key).
    #[error("consumer config: {0}")]
    /// The cause is in the message only (not also `source()`: a chain would say it twice).
    Parse(toml::de::Error),
    /// A value is out of range.
    #[error("consumer config: {key} {problem}")]
    Invalid { key: String, problem: String },
}

fn invalid(key: impl Into<String>, problem: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        key: key.into(),
        problem: problem.into(),
    }
}

/// Everything the pure consumer core needs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct ConsumerConfig {
    pub window: WindowConfig,
    pub averaging: Averaging,
    /// Replaces the built-in catalogue when given (`[[garments]]` tables).
    pub garments: GarmentCatalogue,
    /// Id of the garment the kiosk shows; must be in `garments`.
    pub garment: String,
    /// Where the avatar's and the garment's `z` scale factors come from: `"x"` (the
    /// paper: `z = x`, a depth sensor sees no body depth to scale by) or `"depth"` (the
    /// window's measured chest depth against the fit body's `chest-depth-mm`, falling
    /// back to `x` when either is unknown; [`crate::scale::scale_factors`]).
    pub z_scale: ZScale,
    pub avatar: AvatarReference,
    pub session: SessionConfig,
}

impl Default for ConsumerConfig {
    fn default() -> Self {
        Self {
            window: WindowConfig::default(),
            averaging: Averaging::default(),
            garments: GarmentCatalogue::default(),
            garment: "tshirt-men-women".to_owned(),
            z_scale: ZScale::X,
            avatar: AvatarReference::default(),
            session: SessionConfig::default(),
        }
    }
}

/// Alg. 4's averaging window.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct WindowConfig {
    /// Used frames per window (30: one second at 30 fps).
    pub frames: u32,
    /// When > 0, a window whose first and newest frame lie further apart than this is
    /// dropped and restarted at the newest frame, so a shopper tracked only now and then
    /// does not get an average over a long time. It must exceed `(frames − 1) / fps`, or
    /// no window ever completes. 0 (the default) leaves the span unbounded.
    pub max_span_ms: u64,
}

impl Default for WindowConfig {
    fn default() -> Self {
        Self {
            frames: 30,
            max_span_ms: 0,
        }
    }
}

impl WindowConfig {
    /// Checks the window against the source's frame rate: a window of `frames` frames
    /// spans `(frames − 1) / fps`, and a `max-span-ms` shorter than that drops every
    /// window before it completes. The consumer does not know the source's rate; the
    /// launcher calls this with it.
    pub fn validate_for_fps(&self, fps: f64) -> Result<(), ConfigError> {
        if self.max_span_ms == 0 || !(fps.is_finite() && fps > 0.0) {
            return Ok(());
        }
        // The span of `frames` frames at integer-µs timestamps, rounded up.
        let needed_us = (f64::from(self.frames.saturating_sub(1)) * 1e6 / fps).ceil();
        let allowed_us = self.max_span_ms.saturating_mul(1000) as f64;
        if allowed_us < needed_us {
            return Err(invalid(
                "window.max-span-ms",
                format!(
                    "{} ms is shorter than the {:.0} ms that {} frames span at {fps} fps: \
                     no window would ever complete",
                    self.max_span_ms,
                    (needed_us / 1000.0).ceil(),
                    self.frames
                ),
            ));
        }
        Ok(())
    }
}

/// When a session ends (see [`crate::sessions`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct SessionConfig {
    /// A session ends after this many consecutive frames of its source in which its
    /// subject is absent: nobody tracked, no subject pixels, or another subject tracked.
    pub leave_after_frames: u32,
    /// A jump of a source's sensor timestamps by more than this (forwards or backwards)
    /// ends the source's sessions: the stream was interrupted or restarted.
    pub max_gap_ms: u64,
    /// At most this many sessions are open at once; a new subject beyond it ends the
    /// session seen least recently.
    pub max_open_sessions: u32,
}

impl Default for SessionConfig {
    fn default() -> Self {
        Self {
            leave_after_frames: 10,
            max_gap_ms: 1000,
            max_open_sessions: 16,
        }
    }
}

impl ConsumerConfig {
    /// Parses and validates a TOML configuration.
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        let config: Self = toml::from_str(text).map_err(ConfigError::Parse)?;
        config.validate()?;
        Ok(config)
    }

    /// Checks every value; the error names the first offending key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let w = &self.window;
        if w.frames < 1 {
            return Err(invalid("window.frames", "must be ≥ 1"));
        }
        if w.frames > MAX_WINDOW_FRAMES {
            return Err(invalid(
                "window.frames",
                format!("must be ≤ {MAX_WINDOW_FRAMES}, not {}", w.frames),
            ));
        }
        if let Averaging::TrimmedMean { trim_fraction } = self.averaging
            && !(trim_fraction.is_finite() && (0.0..0.5).contains(&trim_fraction))
        {
            return Err(invalid(
                "averaging.trim-fraction",
                format!("must be in [0, 0.5), not {trim_fraction}"),
            ));
        }
        if self.garments.garments.is_empty() {
            return Err(invalid("garments", "must list at least one garment"));
        }
        for (i, g) in self.garments.garments.iter().enumerate() {
            let key = |field: &str| format!("garments[{i}].{field}");
            check_garment_id(&g.id).map_err(|problem| invalid(key("id"), problem))?;
            if self.garments.garments[..i].iter().any(|o| o.id == g.id) {
                return Err(invalid(key("id"), format!("\"{}\" is listed twice", g.id)));
            }
            if let Some(d) = g.chest_depth_mm {
                if !g.sizes.is_empty() {
                    return Err(invalid(
                        key("chest-depth-mm"),
                        "a garment with sizes has its fit bodies' chest depths in its sizes",
                    ));
                }
                check_length_mm(d).map_err(|p| invalid(key("chest-depth-mm"), p))?;
            }
            match (g.shoulder_width_mm, g.height_mm, g.sizes.is_empty()) {
                (Some(w), Some(h), true) => {
                    check_length_mm(w).map_err(|p| invalid(key("shoulder-width-mm"), p))?;
                    check_length_mm(h).map_err(|p| invalid(key("height-mm"), p))?;
                }
                (None, None, false) => {}
                (_, _, false) => {
                    return Err(invalid(
                        key("sizes"),
                        "a garment with sizes has its fit bodies in its sizes, not \
                         shoulder-width-mm or height-mm of its own",
                    ));
                }
                (_, _, true) => {
                    return Err(invalid(
                        key("sizes"),
                        "needs sizes, or shoulder-width-mm and height-mm for one size",
                    ));
                }
            }
            for (j, size) in g.sizes.iter().enumerate() {
                let key = |field: &str| format!("garments[{i}].sizes[{j}].{field}");
                check_size_label(&size.size).map_err(|p| invalid(key("size"), p))?;
                if g.sizes[..j]
                    .iter()
                    .any(|o| o.size == size.size && o.cut == size.cut)
                {
                    return Err(invalid(
                        key("size"),
                        format!("{}'s {} is listed twice", size.cut.name(), size.size),
                    ));
                }
                check_length_mm(size.shoulder_width_mm)
                    .map_err(|p| invalid(key("shoulder-width-mm"), p))?;
                check_length_mm(size.height_mm).map_err(|p| invalid(key("height-mm"), p))?;
                if let Some(d) = size.chest_depth_mm {
                    check_length_mm(d).map_err(|p| invalid(key("chest-depth-mm"), p))?;
                }
            }
        }
        if self.garments.get(&self.garment).is_none() {
            let known: Vec<&str> = self.garments.ids().collect();
            return Err(invalid(
                "garment",
                format!(
                    "\"{}\" is not in the catalogue (known: {})",
                    self.garment,
                    known.join(", ")
                ),
            ));
        }
        check_length_mm(self.avatar.shoulder_width_mm)
            .map_err(|p| invalid("avatar.shoulder-width-mm", p))?;
        check_length_mm(self.avatar.height_mm).map_err(|p| invalid("avatar.height-mm", p))?;
        if let Some(d) = self.avatar.chest_depth_mm {
            check_length_mm(d).map_err(|p| invalid("avatar.chest-depth-mm", p))?;
        }
        let s = &self.session;
        if s.leave_after_frames < 1 {
            return Err(invalid("session.leave-after-frames", "must be ≥ 1"));
        }
        if s.max_gap_ms < 1 {
            return Err(invalid("session.max-gap-ms", "must be ≥ 1"));
        }
        if !(1..=MAX_OPEN_SESSIONS).contains(&s.max_open_sessions) {
            return Err(invalid(
                "session.max-open-sessions",
                format!(
                    "must be in 1..={MAX_OPEN_SESSIONS}, not {}",
                    s.max_open_sessions
                ),
            ));
        }
        Ok(())
    }
}

fn check_size_label(size: &str) -> Result<(), String> {
    if size.is_empty() {
        return Err("must not be empty".to_owned());
    }
    if size.len() > GARMENT_SIZE_LEN {
        return Err(format!(
            "\"{size}\" is {} bytes; contract 3 carries at most {GARMENT_SIZE_LEN}",
            size.len()
        ));
    }
    if size.chars().any(char::is_control) {
        return Err(format!("{size:?} contains a control character"));
    }
    Ok(())
}

fn check_garment_id(id: &str) -> Result<(), String> {
    if id.is_empty() {
        return Err("must not be empty".to_owned());
    }
    if id.len() > GARMENT_ID_LEN {
        return Err(format!(
            "\"{id}\" is {} bytes; contract 3 carries at most {GARMENT_ID_LEN}",
            id.len()
        ));
    }
    if id.chars().any(char::is_control) {
        return Err(format!("{id:?} contains a control character"));
    }
    Ok(())
}

fn check_length_mm(value_mm: f32) -> Result<(), String> {
    if value_mm.is_finite() && value_mm > 0.0 {
        Ok(())
    } else {
        Err(format!("must be a positive length in mm, not {value_mm}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn error_of(text: &str) -> String {
        match ConsumerConfig::from_toml_str(text) {
            Ok(c) => panic!("accepted {text:?}: {c:?}"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn the_default_is_valid_and_follows_the_paper() {
        let c = ConsumerConfig::default();
        c.validate().unwrap();
        assert_eq!(c.window.frames, 30);
        assert_eq!(c.averaging, Averaging::Mean);
        assert_eq!(ConsumerConfig::from_toml_str("").unwrap(), c);
    }

    #[test]
    fn parses_every_estimator() {
        let c = ConsumerConfig::from_toml_str("[averaging]\nestimator = \"median\"\n").unwrap();
        assert_eq!(c.averaging, Averaging::Median);
        let c = ConsumerConfig::from_toml_str(
            "[averaging]\nestimator = \"trimmed-mean\"\ntrim-fraction = 0.2\n",
        )
        .unwrap();
        assert_eq!(c.averaging, Averaging::TrimmedMean { trim_fraction: 0.2 });
        let c = ConsumerConfig::from_toml_str("averaging = { estimator = \"mean\" }").unwrap();
        assert_eq!(c.averaging, Averaging::Mean);
    }

    #[test]
    fn z_scale_is_x_by_default_and_may_be_depth() {
        assert_eq!(ConsumerConfig::default().z_scale, ZScale::X);
        let c = ConsumerConfig::from_toml_str("z-scale = \"x\"").unwrap();
        assert_eq!(c.z_scale, ZScale::X);
        let c = ConsumerConfig::from_toml_str("z-scale = \"depth\"").unwrap();
        assert_eq!(c.z_scale, ZScale::Depth);
    }

    #[test]
    fn chest_depths_are_optional_and_unknown_when_left_out() {
        let old = "garment = \"a\"\n[[garments]]\nid = \"a\"\n[[garments.sizes]]\n\
                   size = \"M\"\ncut = \"men\"\nshoulder-width-mm = 415.0\nheight-mm = 1755.0\n\
                   [avatar]\nshoulder-width-mm = 415.0\nheight-mm = 1755.0\n";
        let c = ConsumerConfig::from_toml_str(old).unwrap();
        assert!(c.garments.garments[0].reference().chest_depth_mm.is_nan());
        assert!(c.avatar.reference().chest_depth_mm.is_nan());
        let given = old.replace(
            "height-mm = 1755.0\n[avatar]",
            "height-mm = 1755.0\nchest-depth-mm = 250.0\n[avatar]",
        );
        let c = ConsumerConfig::from_toml_str(&given).unwrap();
        assert_eq!(c.garments.garments[0].reference().chest_depth_mm, 250.0);
    }

    #[test]
    fn round_trips_through_toml() {
        let c = ConsumerConfig {
            averaging: Averaging::TrimmedMean { trim_fraction: 0.1 },
            window: WindowConfig {
                frames: 45,
                max_span_ms: 1500,
            },
            z_scale: ZScale::Depth,
            ..ConsumerConfig::default()
        };
        let text = toml::to_string(&c).unwrap();
        assert_eq!(ConsumerConfig::from_toml_str(&text).unwrap(), c);
    }

    #[test]
    fn errors_name_the_offending_key() {
        assert!(error_of("[window]\nframes = 0").contains("window.frames must be ≥ 1"));
        assert!(error_of("[window]\nframes = 1000000").contains("window.frames"));
        assert!(
            error_of("[averaging]\nestimator = \"trimmed-mean\"\ntrim-fraction = 0.5")
                .contains("averaging.trim-fraction")
        );
        assert!(
            error_of("garment = \"kilt\"").contains("garment \"kilt\" is not in the catalogue")
        );
        assert!(error_of("[avatar]\nheight-mm = -1.0").contains("avatar.height-mm"));
        assert!(error_of("[avatar]\nchest-depth-mm = 0.0").contains("avatar.chest-depth-mm"));
        let one_size = |extra: &str| {
            format!(
                "garment = \"a\"\n[[garments]]\nid = \"a\"\nshoulder-width-mm = 400.0\n\
                 height-mm = 1700.0\n{extra}"
            )
        };
        assert!(
            error_of(&one_size("chest-depth-mm = -5.0\n")).contains("garments[0].chest-depth-mm")
        );
        assert!(error_of("z-scale = \"y\"").contains("z-scale"));
        assert!(
            error_of("[session]\nleave-after-frames = 0").contains("session.leave-after-frames")
        );
        assert!(error_of("[session]\nmax-gap-ms = 0").contains("session.max-gap-ms"));
        assert!(error_of("[session]\nmax-open-sessions = 0").contains("session.max-open-sessions"));
        let twice = "garment = \"a\"\n[[garments]]\nid = \"a\"\nshoulder-width-mm = 400.0\n\
                     height-mm = 1700.0\n[[garments]]\nid = \"a\"\nshoulder-width-mm = 410.0\n\
                     height-mm = 1750.0\n";
        assert!(error_of(twice).contains("garments[1].id \"a\" is listed twice"));
        let long_id = format!(
            "garment = \"{0}\"\n[[garments]]\nid = \"{0}\"\nshoulder-width-mm = 1.0\nheight-mm = 1.0\n",
            "x".repeat(33)
        );
        assert!(error_of(&long_id).contains("garments[0].id"));
        let no_height = "garment = \"a\"\n[[garments]]\nid = \"a\"\nshoulder-width-mm = 400.0\n";
        assert!(error_of(no_height).contains("height-mm"));
        let sized = |extra: &str| {
            format!(
                "garment = \"a\"\n[[garments]]\nid = \"a\"\n{extra}[[garments.sizes]]\n\
                 size = \"M\"\ncut = \"women\"\nshoulder-width-mm = 365.0\nheight-mm = 1626.0\n\
                 [[garments.sizes]]\nsize = \"M\"\ncut = \"women\"\nshoulder-width-mm = 1.0\n\
                 height-mm = 1.0\n"
            )
        };
        let e = error_of(&sized(""));
        assert!(e.contains("garments[0].sizes[1].size"), "{e}");
        assert!(e.contains("women's M is listed twice"), "{e}");
        let e = error_of(&sized("height-mm = 1700.0\n"));
        assert!(e.contains("garments[0].sizes"), "{e}");
        let long_size = "garment = \"a\"\n[[garments]]\nid = \"a\"\n[[garments.sizes]]\n\
                         size = \"extra-extra-large\"\ncut = \"men\"\n\
                         shoulder-width-mm = 400.0\nheight-mm = 1700.0\n";
        assert!(error_of(long_size).contains("garments[0].sizes[0].size"));
        let bad_cut = long_size.replace("\"men\"", "\"kids\"");
        assert!(error_of(&bad_cut).contains("kids"));
    }

    #[test]
    fn a_window_needs_a_frame_and_a_span_the_source_can_fill() {
        assert!(error_of("[window]\nframes = 0\n").contains("window.frames must be ≥ 1"));
        let w = |frames, max_span_ms| WindowConfig {
            frames,
            max_span_ms,
        };
        // 30 frames at 30 fps span 966.67 ms.
        w(30, 0).validate_for_fps(30.0).unwrap();
        w(30, 967).validate_for_fps(30.0).unwrap();
        let e = w(30, 966).validate_for_fps(30.0).unwrap_err().to_string();
        assert!(
            e.contains("window.max-span-ms") && e.contains("966 ms"),
            "{e}"
        );
        w(30, 500).validate_for_fps(60.0).unwrap();
        w(1, 1).validate_for_fps(30.0).unwrap();
    }

    #[test]
    fn unknown_keys_are_errors_not_ignored() {
        assert!(error_of("[window]\nframe = 30").contains("frame"));
        assert!(error_of("garmnet = \"tshirt\"").contains("garmnet"));
        assert!(error_of("[averaging]\nestimator = \"mode\"").contains("mode"));
    }

    #[test]
    fn the_example_catalogue_parses_and_equals_the_built_in_one() {
        let example = include_str!("../../config/garments.toml");
        let c = ConsumerConfig::from_toml_str(example).unwrap();
        assert_eq!(c.garments, GarmentCatalogue::default());
        assert_eq!(c.avatar, AvatarReference::default());
        assert_eq!(c.garment, ConsumerConfig::default().garment);
    }
}
