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
use fitroom_world::source_config::SourceFacts;
use serde::{Deserialize, Serialize};

/// The whole configuration file.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FitroomConfig {
    pub source: SourceConfig,
    pub processor: ProcessorConfig,
    pub consumer: ConsumerConfig,
    pub ipc: IpcConfig,
    /// What `fitroom run` asks of the OS for the three processes (see
    /// `fitroom_transport::sched`).
    pub scheduling: fitroom_transport::sched::SchedulingConfig,
}

impl FitroomConfig {
    /// Parses and validates a configuration text; `origin` names it in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> anyhow::Result<Self> {
        let config = Self::parse(text, origin)?;
        config
            .validate()
            .with_context(|| format!("{origin}: invalid"))?;
        Ok(config)
    }

    /// Parses a configuration text without validating its values; `origin` names it in
    /// errors.
    pub fn parse(text: &str, origin: &str) -> anyhow::Result<Self> {
        toml::from_str(text).with_context(|| format!("{origin}: invalid"))
    }

    /// Reads and parses `path` (the defaults when `None`) without validating its values:
    /// the file is read as every process reads it (a regular file of at most
    /// [`fitroom_shared_types::config_file::MAX_CONFIG_BYTES`]).
    pub fn read(path: Option<&Path>) -> anyhow::Result<Self> {
        match path {
            None => Ok(Self::default()),
            Some(path) => {
                let text = fitroom_shared_types::config_file::read_config_text(path)?;
                Self::parse(&text, &path.display().to_string())
            }
        }
    }

    /// Reads `path` (the defaults when `None`) and validates it ([`Self::validate`]).
    pub fn load(path: Option<&Path>) -> anyhow::Result<Self> {
        let config = Self::read(path)?;
        let origin = path.map_or_else(|| "the defaults".to_owned(), |p| p.display().to_string());
        config
            .validate()
            .with_context(|| format!("{origin}: invalid"))?;
        Ok(config)
    }

    /// Checks every section with the validation the process that uses it runs (so they
    /// cannot disagree), then what only the whole file shows; the error names the key.
    /// `[source]` is checked as the producer opens it: a recording is opened and
    /// validated completely.
    pub fn validate(&self) -> anyhow::Result<()> {
        self.validate_pipeline()?;
        let facts = self.source.validate().context("in [source]")?;
        self.validate_for_source(&facts)
    }

    /// [`Self::validate`] without `[source]`: `[ipc]`, `[processor]`, `[consumer]` and
    /// the rate.
    pub fn validate_pipeline(&self) -> anyhow::Result<()> {
        fitroom_transport::validate_ipc(&self.ipc)?;
        crate::instance_lock::check_lock_name(&self.ipc)?;
        self.scheduling.validate()?;
        self.processor.validate().context("in [processor]")?;
        self.consumer.validate().context("in [consumer]")?;
        fitroom_consumer::SessionTracker::new(self.consumer.clone()).context("in [consumer]")?;
        fitroom_processor::FrameProcessor::new(self.processor.clone()).context("in [processor]")?;
        if self.source.rate == fitroom_world::Rate::Max && !self.ipc.lossless {
            anyhow::bail!("source.rate = \"max\" needs ipc.lossless = true");
        }
        Ok(())
    }

    /// What only the whole file shows: the processor and consumer against what the
    /// validated source will produce (`facts`, from [`SourceConfig::validate`]).
    ///
    /// [`SourceConfig::validate`]: fitroom_world::SourceConfig::validate
    pub fn validate_for_source(&self, facts: &SourceFacts) -> anyhow::Result<()> {
        // An external source's frames are checked one by one as they arrive.
        if let Some(intrinsics) = facts.intrinsics {
            let pixels = intrinsics.pixel_count();
            if pixels > self.processor.max_pixels as usize {
                anyhow::bail!(
                    "the source's frames are {}×{} = {pixels} pixels, more than \
                     processor.max-pixels = {}: the processor would reject every frame",
                    intrinsics.width,
                    intrinsics.height,
                    self.processor.max_pixels
                );
            }
        }
        self.consumer
            .window
            .validate_for_fps(facts.fps)
            .with_context(|| format!("in [consumer], for a source of {} fps", facts.fps))?;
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
        assert_eq!(config.scheduling, defaults.scheduling);
    }

    #[test]
    fn unknown_keys_are_errors_that_name_the_key() {
        let err = FitroomConfig::from_toml_str("[ipc]\nframe-queu = 3\n", "t.toml").unwrap_err();
        assert!(format!("{err:#}").contains("frame-queu"), "{err:#}");
        let err = FitroomConfig::from_toml_str("[cameras]\n", "t.toml").unwrap_err();
        assert!(format!("{err:#}").contains("cameras"), "{err:#}");
    }

    #[test]
    fn source_values_the_producer_cannot_run_are_invalid_here_too() {
        let message = |text: &str| match FitroomConfig::from_toml_str(text, "t.toml") {
            Ok(_) => panic!("accepted {text:?}"),
            Err(e) => format!("{e:#}"),
        };
        for fps in ["0", "1000000000"] {
            let e = message(&format!("[source.synthetic]\nfps = {fps}\n"));
            assert!(e.contains("source.synthetic.fps must be in 1..=240"), "{e}");
        }
        let e = message("[source]\nkind = \"recording\"\n");
        assert!(e.contains("source.recording is not set"), "{e}");
        let e = message("[source]\nkind = \"recording\"\nrecording = \"/nonexistent/rec\"\n");
        assert!(
            e.contains("source.recording") && e.contains("does not exist"),
            "{e}"
        );
        let e = message("[source]\nkind = \"recording\"\nrecording = \"/dev\"\n");
        assert!(e.contains("camera.json"), "{e}");
        let e = message("[consumer.window]\nframes = 0\n");
        assert!(e.contains("window.frames"), "{e}");
        let e = message("[consumer.window]\nmax-span-ms = 500\n");
        assert!(e.contains("window.max-span-ms"), "{e}");
        let e = message(
            "[source.synthetic]\npreset = \"stress-1080p\"\n[processor]\nmax-pixels = 307200\n",
        );
        assert!(e.contains("processor.max-pixels"), "{e}");
    }

    #[test]
    fn the_file_is_read_only_when_it_is_a_regular_file() {
        for path in ["/dev/zero", "/"] {
            let e = format!(
                "{:#}",
                FitroomConfig::load(Some(Path::new(path))).unwrap_err()
            );
            assert!(e.contains(path) && e.contains("not a regular file"), "{e}");
        }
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
