//! The one configuration file every fitroom process reads: its section names, and how a
//! process takes its own section out of it. The launcher validates the whole file; a
//! process reads only what it needs, but still refuses a section nobody knows.

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

/// The sections of a fitroom configuration file.
pub const CONFIG_SECTIONS: [&str; 4] = ["source", "processor", "consumer", "ipc"];

/// A configuration file that cannot be used; every message names the file.
#[derive(Debug, thiserror::Error)]
pub enum ConfigFileError {
    #[error("cannot read configuration {}: {error}", path.display())]
    Read {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{} is not valid TOML: {error}", path.display())]
    Toml {
        path: PathBuf,
        error: Box<toml::de::Error>,
    },
    #[error("{}: unknown section [{section}] (expected one of {})", path.display(), CONFIG_SECTIONS.join(", "))]
    UnknownSection { path: PathBuf, section: String },
    #[error("{}: in [{section}]: {error}", path.display())]
    Section {
        path: PathBuf,
        section: &'static str,
        error: Box<toml::de::Error>,
    },
}

/// Reads `section` of the configuration file at `path` (its defaults when there is no
/// file or no such section), failing on unknown sections and, through `T`'s serde
/// attributes, on unknown keys.
pub fn read_section<T: DeserializeOwned + Default>(
    path: Option<&Path>,
    section: &'static str,
) -> Result<T, ConfigFileError> {
    let Some(path) = path else {
        return Ok(T::default());
    };
    let text = std::fs::read_to_string(path).map_err(|error| ConfigFileError::Read {
        path: path.to_owned(),
        error,
    })?;
    section_of(&text, path, section)
}

/// [`read_section`] of a file's text; `path` is only for the messages.
pub fn section_of<T: DeserializeOwned + Default>(
    text: &str,
    path: &Path,
    section: &'static str,
) -> Result<T, ConfigFileError> {
    let mut table: toml::Table = text.parse().map_err(|error| ConfigFileError::Toml {
        path: path.to_owned(),
        error: Box::new(error),
    })?;
    if let Some(unknown) = table
        .keys()
        .find(|k| !CONFIG_SECTIONS.contains(&k.as_str()))
    {
        return Err(ConfigFileError::UnknownSection {
            path: path.to_owned(),
            section: unknown.clone(),
        });
    }
    match table.remove(section) {
        None => Ok(T::default()),
        Some(value) => value.try_into().map_err(|error| ConfigFileError::Section {
            path: path.to_owned(),
            section,
            error: Box::new(error),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::services::IpcConfig;

    #[test]
    fn missing_file_or_section_gives_the_defaults() {
        let path = Path::new("kiosk.toml");
        assert_eq!(
            read_section::<IpcConfig>(None, "ipc").unwrap(),
            IpcConfig::default()
        );
        let ipc: IpcConfig = section_of("[source]\nkind = \"synthetic\"\n", path, "ipc").unwrap();
        assert_eq!(ipc, IpcConfig::default());
        let ipc: IpcConfig = section_of("[ipc]\nframe-queue = 5\n", path, "ipc").unwrap();
        assert_eq!(ipc.frame_queue, 5);
    }

    #[test]
    fn errors_name_the_file_and_the_section_or_key() {
        let path = Path::new("kiosk.toml");
        let err = section_of::<IpcConfig>("[camera]\n", path, "ipc").unwrap_err();
        assert!(
            err.to_string()
                .contains("kiosk.toml: unknown section [camera]"),
            "{err}"
        );
        let err = section_of::<IpcConfig>("[ipc]\nframe-queues = 5\n", path, "ipc").unwrap_err();
        let text = err.to_string();
        assert!(
            text.contains("in [ipc]") && text.contains("frame-queues"),
            "{text}"
        );
        let err = section_of::<IpcConfig>("[ipc\n", path, "ipc").unwrap_err();
        assert!(
            err.to_string().contains("kiosk.toml is not valid TOML"),
            "{err}"
        );
        let err =
            read_section::<IpcConfig>(Some(Path::new("/nonexistent/k.toml")), "ipc").unwrap_err();
        assert!(err.to_string().contains("/nonexistent/k.toml"), "{err}");
    }
}
