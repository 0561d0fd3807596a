//! The `[source]` section of the configuration file: which source feeds the pipeline
//! (the synthetic sensor, a contract-2 recording, or another program that publishes the
//! frames itself) and how fast;
//! [`SourceConfig::validate`], which checks it (the launcher, `fitroom config`), and
//! [`open_source`], which opens it after the same checks (the producer).

use std::path::PathBuf;

use fitroom_producer::recording::{RecordingError, RecordingReader};
use fitroom_producer::source::FrameSource;
use fitroom_shared_types::CameraIntrinsics;
use fitroom_shared_types::camera::IntrinsicsError;
use serde::{Deserialize, Serialize};

use crate::synthetic::{SyntheticConfig, SyntheticError, SyntheticSensor};

/// How fast frames are produced.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Rate {
    /// At the source's frame period (a sensor's 30 fps).
    #[default]
    Live,
    /// As fast as the reader acknowledges frames (lossless mode only).
    Max,
}

/// Which source feeds the pipeline.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SourceKind {
    /// The synthetic sensor: real ANSUR II bodies stepping in and out (`[source.synthetic]`).
    #[default]
    Synthetic,
    /// A contract-2 recording (`source.recording`).
    Recording,
    /// Another program — a real sensor's capture program — publishes contract-1 frames
    /// on `<root>/frames` itself (`[source.external]`); the kiosk runs no producer.
    External,
}

/// The `[source.external]` section: what the kiosk knows of a capture program's frames
/// before the first one arrives.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct ExternalConfig {
    /// The sensor's nominal frames per second (the consumer's window is checked
    /// against it).
    pub fps: u32,
}

impl Default for ExternalConfig {
    fn default() -> Self {
        Self { fps: 30 }
    }
}

/// The `[source]` section of the configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct SourceConfig {
    pub kind: SourceKind,
    /// Directory of the recording when `kind = "recording"`.
    pub recording: Option<PathBuf>,
    pub rate: Rate,
    /// The synthetic sensor's settings (`[source.synthetic]`). Without the section: the
    /// demo's three shoppers, repeating, so a kiosk without a sensor keeps running; a
    /// section that sets only some keys keeps those defaults for the others (the three
    /// shoppers and `repeat` included: `shoppers = []` asks for the one subject).
    #[serde(deserialize_with = "over_the_kiosk_defaults")]
    pub synthetic: SyntheticConfig,
    /// `kind = "external"`: the capture program's frames (`[source.external]`).
    pub external: ExternalConfig,
}

impl Default for SourceConfig {
    fn default() -> Self {
        Self {
            kind: SourceKind::Synthetic,
            recording: None,
            rate: Rate::Live,
            synthetic: SyntheticConfig {
                repeat: true,
                ..SyntheticConfig::three_shoppers()
            },
            external: ExternalConfig::default(),
        }
    }
}

/// `[source.synthetic]`'s keys over [`SourceConfig::default`]'s synthetic settings, not
/// over [`SyntheticConfig::default`] (one subject, not repeating): a partial section keeps
/// the defaults of the keys it omits, as `config/fitroom.example.toml` promises.
fn over_the_kiosk_defaults<'de, D: serde::Deserializer<'de>>(
    deserializer: D,
) -> Result<SyntheticConfig, D::Error> {
    use serde::de::Error as _;
    let mut section = toml::Table::deserialize(deserializer)?;
    let defaults =
        toml::Table::try_from(SourceConfig::default().synthetic).map_err(D::Error::custom)?;
    for (key, value) in defaults {
        section.entry(key).or_insert(value);
    }
    toml::Value::Table(section)
        .try_into()
        .map_err(D::Error::custom)
}

/// The configured source could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum OpenSourceError {
    /// `source.kind = "recording"` without `source.recording`.
    #[error("source.recording is not set (source.kind = \"recording\" needs a directory)")]
    NoRecording,
    /// A value of the section is unusable; `key` is its full name
    /// (`source.synthetic.fps`, `source.recording`).
    #[error("{key} {reason}")]
    Invalid { key: String, reason: String },
    /// The recording failed validation (the reader's error names the file and line).
    #[error("cannot replay {dir}: {error}")]
    Recording { dir: PathBuf, error: RecordingError },
    /// `[source.synthetic]` does not describe a usable synthetic sensor.
    #[error("in [source.synthetic]: {error}")]
    Synthetic { error: SyntheticError },
    /// `source.kind = "external"`: another program publishes the frames, so there is no
    /// source for a producer to open.
    #[error(
        "source.kind = \"external\": another program publishes the frames; there is no producer to run"
    )]
    External,
    /// The opened source's frames would have implausible intrinsics.
    #[error("the source's intrinsics are implausible: {error}")]
    Intrinsics { error: IntrinsicsError },
}

fn synthetic_error(source: SyntheticError) -> OpenSourceError {
    match source.key() {
        Some(key) => OpenSourceError::Invalid {
            key: format!("source.synthetic.{key}"),
            reason: source.reason(),
        },
        None => OpenSourceError::Synthetic { error: source },
    }
}

/// What a valid `[source]` will produce (see [`SourceConfig::validate`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SourceFacts {
    /// The intrinsics of every frame (their size sizes the frames hop); `None` for an
    /// external source, whose frames are known only when they arrive.
    pub intrinsics: Option<CameraIntrinsics>,
    /// Nominal frames per second (the recording's `camera.json`, `source.synthetic.fps`
    /// or `source.external.fps`).
    pub fps: f64,
    /// Frames of a recording (`None` for the synthetic sensor).
    pub frames: Option<usize>,
}

/// A source that passed validation and is ready to be opened.
enum Prepared {
    Recording(RecordingReader),
    Synthetic,
    External,
}

impl SourceConfig {
    /// Checks everything the producer will need from this section, exactly as
    /// [`open_source`] does (both go through the same steps), without starting the
    /// source: the synthetic sensor's values and ANSUR II rows (always, so a bad value is
    /// an error even while `kind = "recording"`); for `kind = "recording"`,
    /// `source.recording` set, an existing directory, and a recording that opens
    /// ([`RecordingReader::open`] validates all of it up front).
    pub fn validate(&self) -> Result<SourceFacts, OpenSourceError> {
        match self.prepare()? {
            Prepared::Recording(reader) => Ok(SourceFacts {
                intrinsics: Some(reader.intrinsics()),
                fps: reader.camera().fps,
                frames: Some(reader.len()),
            }),
            Prepared::Synthetic => Ok(SourceFacts {
                intrinsics: Some(self.synthetic.preset.intrinsics()),
                fps: f64::from(self.synthetic.fps),
                frames: None,
            }),
            Prepared::External => Ok(SourceFacts {
                intrinsics: None,
                fps: f64::from(self.external.fps),
                frames: None,
            }),
        }
    }

    fn prepare(&self) -> Result<Prepared, OpenSourceError> {
        self.synthetic.validate().map_err(synthetic_error)?;
        self.synthetic.check_rows().map_err(synthetic_error)?;
        match self.kind {
            SourceKind::Synthetic => Ok(Prepared::Synthetic),
            SourceKind::External => {
                if !(1..=240).contains(&self.external.fps) {
                    return Err(OpenSourceError::Invalid {
                        key: "source.external.fps".to_owned(),
                        reason: "must be in 1..=240".to_owned(),
                    });
                }
                Ok(Prepared::External)
            }
            SourceKind::Recording => {
                let dir = self
                    .recording
                    .as_deref()
                    .ok_or(OpenSourceError::NoRecording)?;
                let not_usable = |reason: String| OpenSourceError::Invalid {
                    key: "source.recording".to_owned(),
                    reason: format!("= {:?}: {reason}", dir.display().to_string()),
                };
                match std::fs::metadata(dir) {
                    Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                        return Err(not_usable("does not exist".to_owned()));
                    }
                    Err(e) => return Err(not_usable(e.to_string())),
                    Ok(m) if !m.is_dir() => {
                        return Err(not_usable("is not a directory".to_owned()));
                    }
                    Ok(_) => {}
                }
                let reader =
                    RecordingReader::open(dir).map_err(|error| OpenSourceError::Recording {
                        dir: dir.to_owned(),
                        error,
                    })?;
                Ok(Prepared::Recording(reader))
            }
        }
    }
}

/// Opens the configured source after the checks of [`SourceConfig::validate`] (a
/// recording is validated up front), and checks the intrinsics of its frames.
pub fn open_source(source: &SourceConfig) -> Result<Box<dyn FrameSource>, OpenSourceError> {
    let opened: Box<dyn FrameSource> = match source.prepare()? {
        Prepared::Recording(reader) => Box::new(reader),
        Prepared::External => return Err(OpenSourceError::External),
        Prepared::Synthetic => {
            Box::new(SyntheticSensor::new(source.synthetic.clone()).map_err(synthetic_error)?)
        }
    };
    opened
        .intrinsics()
        .check()
        .map_err(|error| OpenSourceError::Intrinsics { error })?;
    Ok(opened)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_empty_section_is_the_default_and_kebab_case_keys_parse() {
        let empty: SourceConfig = toml::from_str("").unwrap();
        assert_eq!(empty, SourceConfig::default());
        assert!(empty.synthetic.repeat);
        let replay: SourceConfig =
            toml::from_str("kind = \"recording\"\nrecording = \"rec\"\nrate = \"max\"\n").unwrap();
        assert_eq!(replay.kind, SourceKind::Recording);
        assert_eq!(replay.rate, Rate::Max);
        assert!(toml::from_str::<SourceConfig>("speed = \"max\"").is_err());
    }

    #[test]
    fn a_partial_synthetic_section_keeps_the_defaults_of_the_keys_it_omits() {
        // deploy/fitroom.toml's section: before, the shoppers were gone (one man forever).
        let kiosk: SourceConfig =
            toml::from_str("[synthetic]\npreset = \"kinect-v1\"\nrepeat = true\n").unwrap();
        assert_eq!(kiosk, SourceConfig::default());
        assert_eq!(kiosk.synthetic.shoppers.len(), 3);
        let tilted: SourceConfig = toml::from_str("[synthetic]\ncamera-tilt-deg = 12.5\n").unwrap();
        assert_eq!(tilted.synthetic.camera_tilt_deg, 12.5);
        assert!(tilted.synthetic.repeat);
        assert_eq!(
            tilted.synthetic.shoppers,
            SourceConfig::default().synthetic.shoppers
        );
        // The one subject on request, and unknown keys still named.
        let one: SourceConfig = toml::from_str("[synthetic]\nshoppers = []\nrow = 4\n").unwrap();
        assert!(one.synthetic.shoppers.is_empty());
        assert_eq!(one.synthetic.row, 4);
        let e = toml::from_str::<SourceConfig>("[synthetic]\ncolour = 1\n").unwrap_err();
        assert!(e.to_string().contains("colour"), "{e}");
    }

    #[test]
    fn an_external_source_has_no_producer_and_a_checked_fps() {
        let external: SourceConfig =
            toml::from_str("kind = \"external\"\n[external]\nfps = 15\n").unwrap();
        assert_eq!(external.kind, SourceKind::External);
        let facts = external.validate().unwrap();
        assert_eq!((facts.intrinsics, facts.fps), (None, 15.0));
        let e = open_source(&external).err().unwrap().to_string();
        assert!(e.contains("another program publishes the frames"), "{e}");
        let bad = SourceConfig {
            external: ExternalConfig { fps: 0 },
            ..external
        };
        let e = bad.validate().unwrap_err().to_string();
        assert!(e.contains("source.external.fps"), "{e}");
    }

    #[test]
    fn open_source_errors_name_the_key_and_the_directory() {
        let no_dir = SourceConfig {
            kind: SourceKind::Recording,
            ..SourceConfig::default()
        };
        let e = open_source(&no_dir).err().unwrap().to_string();
        assert!(e.contains("source.recording"), "{e}");
        let e = no_dir.validate().unwrap_err().to_string();
        assert!(e.contains("source.recording is not set"), "{e}");

        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("nothing-here");
        let missing = SourceConfig {
            recording: Some(dir.clone()),
            ..no_dir.clone()
        };
        for e in [
            open_source(&missing).err().unwrap().to_string(),
            missing.validate().unwrap_err().to_string(),
        ] {
            assert!(
                e.contains("source.recording")
                    && e.contains(&dir.display().to_string())
                    && e.contains("does not exist"),
                "{e}"
            );
        }
        let file = tmp.path().join("a-file");
        std::fs::write(&file, "").unwrap();
        let not_a_dir = SourceConfig {
            recording: Some(file),
            ..no_dir.clone()
        };
        let e = not_a_dir.validate().unwrap_err().to_string();
        assert!(e.contains("is not a directory"), "{e}");
        let empty = SourceConfig {
            recording: Some(tmp.path().to_owned()),
            ..no_dir
        };
        let e = empty.validate().unwrap_err().to_string();
        assert!(
            e.contains(&format!("cannot replay {}", tmp.path().display()))
                && e.contains("camera.json"),
            "{e}"
        );

        let bad = SourceConfig {
            synthetic: SyntheticConfig {
                subject_distance_mm: -1.0,
                ..SyntheticConfig::default()
            },
            ..SourceConfig::default()
        };
        let e = open_source(&bad).err().unwrap().to_string();
        assert!(e.contains("source.synthetic.subject-distance-mm"), "{e}");
    }

    #[test]
    fn validate_refuses_a_synthetic_fps_the_producer_could_not_run() {
        for fps in [0, 1_000_000_000] {
            let source = SourceConfig {
                synthetic: SyntheticConfig {
                    fps,
                    ..SourceConfig::default().synthetic
                },
                ..SourceConfig::default()
            };
            let e = source.validate().unwrap_err().to_string();
            assert!(
                e.starts_with("source.synthetic.fps must be in 1..=240"),
                "{e}"
            );
            // The producer's path refuses it the same way.
            assert_eq!(open_source(&source).err().unwrap().to_string(), e);
        }
        let mut script = SourceConfig::default();
        script.synthetic.shoppers[2].row = 10_000;
        let e = script.validate().unwrap_err().to_string();
        assert!(e.contains("source.synthetic.shoppers[2].row"), "{e}");
        let facts = SourceConfig::default().validate().unwrap();
        assert_eq!(facts.fps, 30.0);
        assert_eq!(facts.intrinsics.unwrap().width, 640);
        assert_eq!(facts.frames, None);
    }

    #[test]
    fn validate_opens_a_recording_and_reports_what_it_holds() {
        use fitroom_producer::recording::RecordingWriter;
        use fitroom_shared_types::{FrameHeader, SensorPreset};
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("rec");
        let k = CameraIntrinsics {
            width: 4,
            height: 3,
            ..SensorPreset::KinectV1.intrinsics()
        };
        let k = CameraIntrinsics {
            cx: 1.5,
            cy: 1.0,
            ..k
        };
        let mut writer = RecordingWriter::create(&dir, k, 1.0, 15).unwrap();
        let mut header = FrameHeader::default();
        for t in 0..3 {
            header.timestamp_us = t * 66_667;
            writer.write_frame(&header, &[1000; 12], &[0; 12]).unwrap();
        }
        writer.finish().unwrap();
        let source = SourceConfig {
            kind: SourceKind::Recording,
            recording: Some(dir),
            ..SourceConfig::default()
        };
        let facts = source.validate().unwrap();
        assert_eq!(facts.frames, Some(3));
        assert_eq!(facts.fps, 15.0);
        assert_eq!(facts.intrinsics, Some(k));
        assert_eq!(open_source(&source).unwrap().intrinsics(), k);
    }
}
