//! The one configuration file every fitroom process reads: its section names, and how a
//! process takes its own section out of it. The launcher validates the whole file; a
//! process reads only what it needs, but still refuses a section nobody knows.
//!
//! Files are read only when they are regular files and only up to a bound
//! ([`read_regular_file`]): a FIFO, a device such as `/dev/zero` or a huge file is an
//! error naming the path, never a hang or an exhausted memory. The recording reader
//! reads its files the same way.

use std::fs::{File, Metadata};
use std::io::Read;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

/// The sections of a fitroom configuration file.
pub const CONFIG_SECTIONS: [&str; 5] = ["source", "processor", "consumer", "ipc", "scheduling"];

/// Largest configuration file read, in bytes (1 MiB; the documented example is ~10 KiB).
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;

/// A file that was not read: it is missing or unreadable, not a regular file, or larger
/// than the bound. Every message names the path.
#[derive(Debug, thiserror::Error)]
pub enum ReadFileError {
    #[error("{}: {error}", path.display())]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{}: not a regular file ({kind})", path.display())]
    NotRegular { path: PathBuf, kind: &'static str },
    #[error("{}: {size} bytes, more than the {limit} bytes accepted", path.display())]
    TooLarge {
        path: PathBuf,
        size: u64,
        limit: u64,
    },
    #[error("{}: not UTF-8 text", path.display())]
    NotUtf8 { path: PathBuf },
}

impl ReadFileError {
    /// The file the error is about.
    #[must_use]
    pub fn path(&self) -> &Path {
        match self {
            ReadFileError::Io { path, .. }
            | ReadFileError::NotRegular { path, .. }
            | ReadFileError::TooLarge { path, .. }
            | ReadFileError::NotUtf8 { path } => path,
        }
    }

    /// The message without the path (for errors that name the path themselves).
    #[must_use]
    pub fn problem(&self) -> String {
        match self {
            ReadFileError::Io { error, .. } => error.to_string(),
            ReadFileError::NotRegular { kind, .. } => format!("not a regular file ({kind})"),
            ReadFileError::TooLarge { size, limit, .. } => {
                format!("{size} bytes, more than the {limit} bytes accepted")
            }
            ReadFileError::NotUtf8 { .. } => "not UTF-8 text".to_owned(),
        }
    }
}

fn file_kind(metadata: &Metadata) -> Option<&'static str> {
    let t = metadata.file_type();
    if t.is_file() {
        return None;
    }
    if t.is_dir() {
        return Some("a directory");
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt as _;
        if t.is_fifo() {
            return Some("a FIFO");
        }
        if t.is_char_device() {
            return Some("a character device");
        }
        if t.is_block_device() {
            return Some("a block device");
        }
        if t.is_socket() {
            return Some("a socket");
        }
    }
    Some("not a file")
}

fn check_regular(path: &Path, metadata: &Metadata, limit: u64) -> Result<(), ReadFileError> {
    if let Some(kind) = file_kind(metadata) {
        return Err(ReadFileError::NotRegular {
            path: path.to_owned(),
            kind,
        });
    }
    if metadata.len() > limit {
        return Err(ReadFileError::TooLarge {
            path: path.to_owned(),
            size: metadata.len(),
            limit,
        });
    }
    Ok(())
}

/// Checks, without opening it, that `path` (symbolic links followed) is a regular file
/// of at most `limit` bytes.
pub fn check_regular_file(path: &Path, limit: u64) -> Result<(), ReadFileError> {
    let metadata = std::fs::metadata(path).map_err(|error| ReadFileError::Io {
        path: path.to_owned(),
        error,
    })?;
    check_regular(path, &metadata, limit)
}

/// Opens `path` for reading only if it is a regular file of at most `limit` bytes. The
/// type is checked before opening (a FIFO is never opened, so it cannot block) and again
/// on the opened file (it cannot have been swapped in between); the file is opened
/// non-blocking, which regular files ignore. The caller still bounds its reads
/// (`Read::take`), as a regular file may grow.
pub fn open_regular_file(path: &Path, limit: u64) -> Result<File, ReadFileError> {
    let io = |error| ReadFileError::Io {
        path: path.to_owned(),
        error,
    };
    check_regular_file(path, limit)?;
    let mut options = std::fs::OpenOptions::new();
    options.read(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt as _;
        options.custom_flags(libc::O_NONBLOCK | libc::O_NOCTTY);
    }
    let file = options.open(path).map_err(io)?;
    check_regular(path, &file.metadata().map_err(io)?, limit)?;
    Ok(file)
}

/// Reads the regular file `path` whole, refusing it when it is larger than `limit`
/// bytes (also when it grows past the bound while being read).
pub fn read_regular_file(path: &Path, limit: u64) -> Result<Vec<u8>, ReadFileError> {
    let file = open_regular_file(path, limit)?;
    let mut bytes = Vec::new();
    file.take(limit.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(|error| ReadFileError::Io {
            path: path.to_owned(),
            error,
        })?;
    let size = bytes.len() as u64;
    if size > limit {
        return Err(ReadFileError::TooLarge {
            path: path.to_owned(),
            size,
            limit,
        });
    }
    Ok(bytes)
}

/// [`read_regular_file`] as UTF-8 text.
pub fn read_regular_text(path: &Path, limit: u64) -> Result<String, ReadFileError> {
    String::from_utf8(read_regular_file(path, limit)?).map_err(|_| ReadFileError::NotUtf8 {
        path: path.to_owned(),
    })
}

/// Reads the configuration file at `path`: a regular file of at most
/// [`MAX_CONFIG_BYTES`], as UTF-8 text. The launcher and every process read it through
/// this function.
pub fn read_config_text(path: &Path) -> Result<String, ConfigFileError> {
    read_regular_text(path, MAX_CONFIG_BYTES).map_err(|error| ConfigFileError::File { error })
}

/// A configuration file that cannot be used; every message names the file.
#[derive(Debug, thiserror::Error)]
pub enum ConfigFileError {
    #[error("cannot read configuration {}: {error}", path.display())]
    Read {
        path: PathBuf,
        error: std::io::Error,
    },
    /// Not a regular file, too large, unreadable or not UTF-8 (the error names the path).
    #[error("cannot read configuration {error}")]
    File { error: ReadFileError },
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
    let text = read_config_text(path)?;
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

    #[test]
    fn a_device_a_fifo_or_a_directory_is_refused_without_reading_it() {
        for path in ["/dev/zero", "/dev/null"] {
            let err = read_section::<IpcConfig>(Some(Path::new(path)), "ipc").unwrap_err();
            let text = err.to_string();
            assert!(
                text.contains(path) && text.contains("not a regular file"),
                "{text}"
            );
        }
        let tmp = std::env::temp_dir().join(format!("fitroom-config-fifo-{}", std::process::id()));
        let _ = std::fs::remove_file(&tmp);
        let c_path = std::ffi::CString::new(tmp.to_string_lossy().as_bytes()).unwrap();
        // SAFETY: a valid NUL-terminated path; mkfifo has no other memory effects.
        assert_eq!(unsafe { libc::mkfifo(c_path.as_ptr(), 0o600) }, 0);
        let err = read_section::<IpcConfig>(Some(&tmp), "ipc").unwrap_err();
        std::fs::remove_file(&tmp).unwrap();
        assert!(
            err.to_string().contains("not a regular file (a FIFO)"),
            "{err}"
        );
        let err = read_section::<IpcConfig>(Some(Path::new("/")), "ipc").unwrap_err();
        assert!(err.to_string().contains("(a directory)"), "{err}");
    }

    #[test]
    fn a_file_over_the_bound_is_refused_and_reads_stop_at_the_bound() {
        let dir = std::env::temp_dir().join(format!("fitroom-config-big-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("big.toml");
        let mut text = "[ipc]\n".to_owned();
        text.push_str(&"# padding\n".repeat((MAX_CONFIG_BYTES / 10 + 1) as usize));
        std::fs::write(&path, &text).unwrap();
        let err = read_section::<IpcConfig>(Some(&path), "ipc").unwrap_err();
        assert!(
            err.to_string()
                .contains("more than the 1048576 bytes accepted"),
            "{err}"
        );
        std::fs::write(&path, "0123456789").unwrap();
        assert_eq!(read_regular_file(&path, 10).unwrap().len(), 10);
        assert!(matches!(
            read_regular_file(&path, 9),
            Err(ReadFileError::TooLarge {
                size: 10,
                limit: 9,
                ..
            })
        ));
        std::fs::write(&path, [0xff, 0xfe]).unwrap();
        assert!(matches!(
            read_regular_text(&path, 10),
            Err(ReadFileError::NotUtf8 { .. })
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
