//! One launcher per pipeline: a second `fitroom run` on the same service root and
//! iceoryx2 prefix would open the same services and wreck the first (or restart forever
//! against its publishers). The launcher holds an exclusive `flock` on a file named after
//! the root and prefix for as long as it runs; the kernel releases it when the launcher
//! dies, however it dies, so a stale lock file never blocks the next start.

use std::fs::File;
use std::io::{Read as _, Seek as _, Write as _};
use std::os::fd::AsRawFd as _;
use std::os::unix::fs::OpenOptionsExt as _;
use std::path::PathBuf;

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

impl InstanceLock {
    /// Takes the lock of `ipc`'s pipeline, or fails at once naming the launcher that
    /// holds it.
    pub fn acquire(ipc: &IpcConfig) -> anyhow::Result<Self> {
        let path = lock_path(ipc);
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("cannot create the lock directory {}", dir.display()))?;
        }
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .mode(0o600)
            .open(&path)
            .with_context(|| format!("cannot open the lock file {}", path.display()))?;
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

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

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
