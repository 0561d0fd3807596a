//! The one configuration file of a kiosk (`config/fitroom.example.toml` documents every
//! key): the libraries' own configuration structs composed as `[source]`, `[processor]`,
//! `[consumer]` and `[ipc]`. Unknown sections and keys are errors that name them, and
//! every value is validated at start, before any process runs.

use std::path::Path;

use anyhow::Context;
use fitroom_consumer::ConsumerConfig;
use fitroom_processor::ProcessorConfig;
use fitroom_shared_types::services::IpcConfig;
use fitroom_world::SourceConfig;
use serde::{Deserialize, Serialize};

/// The whole configuration file.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FitroomConfig {
    pub source: SourceConfig,
    pub processor: ProcessorConfig,
    pub consumer: ConsumerConfig,
    pub ipc: IpcConfig,
}

impl FitroomConfig {
    /// Parses and validates a configuration text; `origin` names it in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> anyhow::Result<Self> {
        let config: Self = toml::from_str(text).with_context(|| format!("{origin}: invalid"))?;
        config
            .validate()
            .with_context(|| format!("{origin}: invalid"))?;
        Ok(config)
    }

    /// Reads `path` (the defaults when `None`).
    pub fn load(path: Option<&Path>) -> anyhow::Result<Self> {
        match path {
            None => Ok(Self::default()),
            Some(path) => {
                let text = std::fs::read_to_string(path)
                    .with_context(|| format!("cannot read configuration {}", path.display()))?;
                Self::from_toml_str(&text, &path.display().to_string())
            }
        }
    }

    /// Checks every section; the error names the key.
    pub fn validate(&self) -> anyhow::Result<()> {
        fitroom_transport::validate_ipc(&self.ipc)?;
        self.processor.validate().context("in [processor]")?;
        self.consumer.validate().context("in [consumer]")?;
        fitroom_consumer::SessionTracker::new(self.consumer.clone()).context("in [consumer]")?;
        fitroom_processor::FrameProcessor::new(self.processor.clone()).context("in [processor]")?;
        if self.source.rate == fitroom_world::Rate::Max && !self.ipc.lossless {
            anyhow::bail!("source.rate = \"max\" needs ipc.lossless = true");
        }
        Ok(())
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    const EXAMPLE: &str = include_str!("../config/fitroom.example.toml");

    #[test]
    fn example_file_parses_validates_and_equals_the_defaults() {
        let config = FitroomConfig::from_toml_str(EXAMPLE, "fitroom.example.toml")
            .unwrap_or_else(|e| panic!("{e:#}"));
        let defaults = FitroomConfig::default();
        assert_eq!(config.source, defaults.source);
        assert_eq!(config.ipc, defaults.ipc);
        assert_eq!(config.processor, defaults.processor);
        assert_eq!(config.consumer, defaults.consumer);
    }

    #[test]
    fn unknown_keys_are_errors_that_name_the_key() {
        let err = FitroomConfig::from_toml_str("[ipc]\nframe-queu = 3\n", "t.toml").unwrap_err();
        assert!(format!("{err:#}").contains("frame-queu"), "{err:#}");
        let err = FitroomConfig::from_toml_str("[cameras]\n", "t.toml").unwrap_err();
        assert!(format!("{err:#}").contains("cameras"), "{err:#}");
    }

    #[test]
    fn invalid_values_name_the_key() {
        let err = FitroomConfig::from_toml_str("[ipc]\nframe-queue = 0\n", "t.toml").unwrap_err();
        assert!(format!("{err:#}").contains("ipc.frame-queue"), "{err:#}");
        let err = FitroomConfig::from_toml_str("[processor.filter]\nkernel-size = 4\n", "t.toml")
            .unwrap_err();
        assert!(format!("{err:#}").contains("filter.kernel-size"), "{err:#}");
    }
}
