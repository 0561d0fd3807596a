//! The `[source]` section of the configuration file: which source feeds the pipeline
//! (the synthetic sensor or a contract-2 recording) and how fast, and
//! [`open_source`], which opens it.

use std::path::PathBuf;

use fitroom_producer::recording::{RecordingError, RecordingReader};
use fitroom_producer::source::FrameSource;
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
    /// demo's three shoppers, repeating, so a kiosk without a sensor keeps running.
    pub synthetic: SyntheticConfig,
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
        }
    }
}

/// The configured source could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum OpenSourceError {
    /// `source.kind = "recording"` without `source.recording`.
    #[error("source.recording is not set (source.kind = \"recording\" needs a directory)")]
    NoRecording,
    /// The recording failed validation (the reader's error names the file and line).
    #[error("cannot replay {dir}: {source}")]
    Recording {
        dir: PathBuf,
        #[source]
        source: RecordingError,
    },
    /// `[source.synthetic]` does not describe a usable synthetic sensor.
    #[error("in [source.synthetic]: {source}")]
    Synthetic {
        #[source]
        source: SyntheticError,
    },
}

/// Opens the configured source (a recording is validated up front).
pub fn open_source(source: &SourceConfig) -> Result<Box<dyn FrameSource>, OpenSourceError> {
    match source.kind {
        SourceKind::Recording => {
            let dir = source
                .recording
                .as_deref()
                .ok_or(OpenSourceError::NoRecording)?;
            let reader =
                RecordingReader::open(dir).map_err(|source| OpenSourceError::Recording {
                    dir: dir.to_owned(),
                    source,
                })?;
            Ok(Box::new(reader))
        }
        SourceKind::Synthetic => {
            let sensor = SyntheticSensor::new(source.synthetic.clone())
                .map_err(|source| OpenSourceError::Synthetic { source })?;
            Ok(Box::new(sensor))
        }
    }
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
    fn open_source_errors_name_the_key_and_the_directory() {
        let no_dir = SourceConfig {
            kind: SourceKind::Recording,
            ..SourceConfig::default()
        };
        let e = open_source(&no_dir).err().unwrap().to_string();
        assert!(e.contains("source.recording"), "{e}");

        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("nothing-here");
        let missing = SourceConfig {
            recording: Some(dir.clone()),
            ..no_dir
        };
        let e = open_source(&missing).err().unwrap().to_string();
        assert!(
            e.contains(&format!("cannot replay {}", dir.display())) && e.contains("camera.json"),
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
        assert!(e.contains("[source.synthetic]"), "{e}");
    }
}
