//! One launcher per pipeline: a second `fitroom run` on the same service root and
//! iceoryx2 prefix would open the same services and wreck the first (or restart forever
//! against its publishers). The launcher holds an exclusive `flock` on a file named after
//! the root and prefix for as long as it runs; the kernel releases it when the launcher
//! dies, however it dies, so a stale lock file never blocks the next start.

use std::fs::File;
use std::io::{Read as _, Seek as _, Write as _};
use std::os::fd::AsRawFd as _;
use std::os::unix::fs::{
    DirBuilderExt as _, MetadataExt as _, OpenOptionsExt as _, PermissionsExt as _,
};
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use fitroom_shared_types::services::IpcConfig;

/// The held lock (released when dropped or when the process ends).
#[derive(Debug)]
pub struct InstanceLock {
    _file: File,
    path: PathBuf,
}

/// Where the lock of `ipc`'s pipeline lives: one directory per user under the temporary
/// directory, one file per prefix and root.
#[must_use]
pub fn lock_path(ipc: &IpcConfig) -> PathBuf {
    // SAFETY: geteuid(2) has no preconditions and cannot fail.
    let uid = unsafe { libc::geteuid() };
    let prefix = if ipc.iceoryx2_prefix.is_empty() {
        "iox2_"
    } else {
        ipc.iceoryx2_prefix.as_str()
    };
    let root: String = ipc
        .service_root
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '~'
            }
        })
        .collect();
    std::env::temp_dir()
        .join(format!("fitroom-{uid}"))
        .join(format!("{prefix}{root}.lock"))
}

/// The longest file name the lock may have (`NAME_MAX` of Linux file systems).
pub const MAX_LOCK_NAME_BYTES: usize = 255;

/// Fails, naming both keys, when `ipc`'s service root and prefix make a lock file name
/// ([`lock_path`]) longer than a file system takes: checked with the configuration, so
/// `fitroom config` says so instead of `run` failing with "File name too long".
pub fn check_lock_name(ipc: &IpcConfig) -> anyhow::Result<()> {
    let path = lock_path(ipc);
    let len = path.file_name().map_or(0, |n| n.len());
    if len > MAX_LOCK_NAME_BYTES {
        bail!(
            "ipc.service-root ({} bytes) and ipc.iceoryx2-prefix ({} bytes) together are too long: \
             the launcher's lock file name `<prefix><root>.lock` would be {len} bytes, more than \
             {MAX_LOCK_NAME_BYTES}; shorten one of them",
            ipc.service_root.len(),
            ipc.iceoryx2_prefix.len()
        );
    }
    Ok(())
}

impl InstanceLock {
    /// Takes the lock of `ipc`'s pipeline, or fails at once naming the launcher that
    /// holds it.
    pub fn acquire(ipc: &IpcConfig) -> anyhow::Result<Self> {
        let path = lock_path(ipc);
        if let Some(dir) = path.parent() {
            check_lock_directory(dir)?;
        }
        // Never through a link another user planted (the directory check makes that
        // impossible, this makes it certain).
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .mode(0o600)
            .custom_flags(libc::O_NOFOLLOW | libc::O_NONBLOCK)
            .open(&path)
            .map_err(|e| {
                if e.raw_os_error() == Some(libc::ELOOP) {
                    anyhow::anyhow!(
                        "the lock file {} is a symbolic link (planted by another user?): fitroom never follows it; remove it",
                        path.display()
                    )
                } else {
                    anyhow::Error::from(e)
                        .context(format!("cannot open the lock file {}", path.display()))
                }
            })?;
        let meta = file
            .metadata()
            .with_context(|| format!("cannot stat the lock file {}", path.display()))?;
        if !meta.is_file() || meta.uid() != effective_uid() {
            bail!(
                "the lock file {} is not a regular file of this user (uid {}; it is uid {}'s): remove it",
                path.display(),
                effective_uid(),
                meta.uid()
            );
        }
        // SAFETY: flock(2) on a descriptor this function owns; no memory is involved.
        let rc = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
        if rc != 0 {
            let error = std::io::Error::last_os_error();
            if error.raw_os_error() == Some(libc::EWOULDBLOCK) {
                let mut holder = String::new();
                let _ = file.read_to_string(&mut holder);
                let holder = holder.trim();
                bail!(
                    "another fitroom launcher (pid {}) already runs the pipeline on service root \
                     \"{}\" with iceoryx2 prefix \"{}\" (lock {}); stop it first, or give this \
                     one another --service-root and --iceoryx2-prefix",
                    if holder.is_empty() { "unknown" } else { holder },
                    ipc.service_root,
                    ipc.iceoryx2_prefix,
                    path.display()
                );
            }
            return Err(error).with_context(|| format!("cannot lock {}", path.display()));
        }
        file.set_len(0)
            .and_then(|()| file.rewind())
            .and_then(|()| writeln!(file, "{}", std::process::id()))
            .with_context(|| format!("cannot write the lock file {}", path.display()))?;
        Ok(Self { _file: file, path })
    }

    #[must_use]
    pub fn path(&self) -> &std::path::Path {
        &self.path
    }
}

fn effective_uid() -> u32 {
    // SAFETY: geteuid(2) has no preconditions and cannot fail.
    unsafe { libc::geteuid() }
}

/// Creates the lock directory `dir` (mode 0700) or checks the one there: a directory, not
/// a symbolic link, of this user, that no other user can write to. Any local user can
/// create `/tmp/fitroom-<uid>` first (after a boot) and fill it with links; such a
/// directory is refused, naming it. One of this user's that others can read (0755, as
/// earlier releases made it) is made 0700.
pub fn check_lock_directory(dir: &Path) -> anyhow::Result<()> {
    match std::fs::DirBuilder::new().mode(0o700).create(dir) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(e) => {
            return Err(e)
                .with_context(|| format!("cannot create the lock directory {}", dir.display()));
        }
    }
    let meta = std::fs::symlink_metadata(dir)
        .with_context(|| format!("cannot stat the lock directory {}", dir.display()))?;
    let me = effective_uid();
    let remove = "remove it (another user, or root, may have to) and start again";
    if meta.file_type().is_symlink() {
        bail!(
            "the lock directory {} is a symbolic link (to {}): fitroom keeps its lock only in a directory of its own user; {remove}",
            dir.display(),
            std::fs::read_link(dir).map_or_else(|_| "?".to_owned(), |t| t.display().to_string())
        );
    }
    if !meta.is_dir() {
        bail!(
            "the lock directory {} is not a directory; {remove}",
            dir.display()
        );
    }
    if meta.uid() != me {
        bail!(
            "the lock directory {} belongs to user {}, not to this user ({me}): another user created it first, and could take or redirect the kiosk's lock; {remove}",
            dir.display(),
            meta.uid()
        );
    }
    let mode = meta.mode() & 0o7777;
    if mode & 0o022 != 0 {
        bail!(
            "the lock directory {} is writable by other users (mode {mode:04o}, not 0700): they could have planted links in it; {remove}",
            dir.display()
        );
    }
    if mode != 0o700 {
        std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o700)).with_context(
            || format!("cannot make the lock directory {} mode 0700", dir.display()),
        )?;
    }
    Ok(())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn mode(path: &Path) -> u32 {
        std::fs::symlink_metadata(path).unwrap().mode() & 0o7777
    }

    #[test]
    fn the_lock_directory_is_made_0700_refused_when_others_may_write_or_a_link() {
        let tmp = tempfile::tempdir().unwrap();
        let fresh = tmp.path().join("fresh");
        check_lock_directory(&fresh).unwrap();
        assert_eq!(mode(&fresh), 0o700);
        // As earlier releases made it: others may read, not write.
        let legacy = tmp.path().join("legacy");
        std::fs::create_dir(&legacy).unwrap();
        std::fs::set_permissions(&legacy, std::fs::Permissions::from_mode(0o755)).unwrap();
        check_lock_directory(&legacy).unwrap();
        assert_eq!(mode(&legacy), 0o700);
        let open = tmp.path().join("open");
        std::fs::create_dir(&open).unwrap();
        std::fs::set_permissions(&open, std::fs::Permissions::from_mode(0o777)).unwrap();
        let e = check_lock_directory(&open).unwrap_err().to_string();
        assert!(
            e.contains("writable by other users") && e.contains("0777"),
            "{e}"
        );
        assert_eq!(mode(&open), 0o777, "left as it was");
        let link = tmp.path().join("link");
        std::os::unix::fs::symlink(&fresh, &link).unwrap();
        let e = check_lock_directory(&link).unwrap_err().to_string();
        assert!(e.contains("is a symbolic link"), "{e}");
        let file = tmp.path().join("file");
        std::fs::write(&file, "").unwrap();
        let e = check_lock_directory(&file).unwrap_err().to_string();
        assert!(e.contains("not a directory"), "{e}");
    }

    #[test]
    fn a_root_and_prefix_too_long_for_the_lock_name_are_refused_naming_both() {
        let mut ipc = IpcConfig {
            service_root: "r".repeat(200),
            iceoryx2_prefix: "p".repeat(32),
            ..IpcConfig::default()
        };
        check_lock_name(&ipc).unwrap();
        ipc.service_root = "r".repeat(230);
        let e = check_lock_name(&ipc).unwrap_err().to_string();
        assert!(
            e.contains("ipc.service-root") && e.contains("ipc.iceoryx2-prefix"),
            "{e}"
        );
    }

    #[test]
    fn a_second_lock_on_the_same_pipeline_fails_naming_the_first() {
        let ipc = IpcConfig {
            service_root: format!("fitroom-locktest-{}", std::process::id()),
            iceoryx2_prefix: "fitroomlock_".to_owned(),
            ..IpcConfig::default()
        };
        let first = InstanceLock::acquire(&ipc).unwrap();
        let err = InstanceLock::acquire(&ipc).unwrap_err().to_string();
        assert!(
            err.contains(&format!("pid {}", std::process::id())),
            "{err}"
        );
        let other_root = IpcConfig {
            service_root: format!("{}-b", ipc.service_root),
            ..ipc.clone()
        };
        drop(InstanceLock::acquire(&other_root).unwrap());
        let path = first.path().to_owned();
        drop(first);
        drop(InstanceLock::acquire(&ipc).unwrap());
        let _ = std::fs::remove_file(path);
        let _ = std::fs::remove_file(lock_path(&other_root));
    }
}
