//! The zero-byte shared-memory segments that a process killed while creating them leaves
//! behind, found and removed without touching a segment that a live process is creating.
//!
//! iceoryx2 0.10 creates every segment of a prefix in `/dev/shm` — a service's dynamic
//! config (`.dynamic`), a port's data segment (`.data`), a connection (`.connection`), a
//! listener's event state (`.event_mgmt`) — with `shm_open(O_CREAT | O_EXCL)` and only
//! then sizes it with `ftruncate`. A process killed in between (by the OOM killer, or a
//! SIGKILL of a start-up that hangs) leaves a file of zero bytes, and every later open of
//! it retries the
//! zero-sized mapping without a deadline: iceoryx2's dead-node cleanup, the next start
//! of the kiosk, a restarted process or a peer connecting to it then waits forever,
//! without a word (`MappingSizeIsZero` in iceoryx2-cal's POSIX dynamic storage).
//!
//! # Who may be creating it right now
//!
//! A creator holds the file descriptor `shm_open` gave it from the instant the file
//! exists until it has sized it, so a zero-byte file that no process has open has no
//! live creator. Every process's open files are read from `/proc/<pid>/fd`. The file is
//! then looked at again (still the same inode, still zero bytes) right before it is
//! removed:
//!
//! - a creator that sized it meanwhile is seen by the second look;
//! - no new creator can get the same file: creation is exclusive and the name carries
//!   the service's or port's unique id, so a name is created once;
//! - a peer waiting on it (it opens and closes it once a millisecond) may be seen
//!   holding it; so may a killed creator whose exit is still tearing down its memory.
//!   Those are looked at again after a few milliseconds, up to ~60 ms in all; one a
//!   process holds every time is left alone (and logged at debug level);
//! - a process whose open files cannot be read (another user's, or one that is not
//!   dumpable) and that runs as the file's owner counts as holding it.
//!
//! Processes in another PID namespace sharing this `/dev/shm` are not seen; a kiosk
//! shares its iceoryx2 prefix only with programs on the same host.

use std::os::unix::fs::MetadataExt as _;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Where iceoryx2 0.10 keeps its POSIX shared memory on Linux.
pub(crate) const SHM_DIR: &str = "/dev/shm";

/// How long to wait before each further look at the zero-byte files some process held
/// open: a peer polling one holds it a few microseconds per millisecond, an exiting
/// process until its memory is unmapped.
const LOOK_AGAIN_AFTER_MS: [u64; 6] = [1, 2, 4, 8, 16, 30];

/// A zero-byte file, and which one (a file of the same name later is another one).
#[derive(Clone, Debug, PartialEq, Eq)]
struct Unsized {
    path: PathBuf,
    dev: u64,
    ino: u64,
    uid: u32,
}

/// Whether `file` (a name in `/dev/shm`) is one of iceoryx2's segments of `prefix`:
/// `PREFIX` + the 40 hex digits of the kind's configuration hash + `_` + the rest. The
/// hash keeps a longer prefix that merely starts with `prefix` (another iceoryx2
/// domain) out; iceoryx2's per-prefix management file (`.global_mgmt`, 16 bytes) is
/// [`crate::check_prefix_files`]'s.
pub(crate) fn is_segment_of(file: &str, prefix: &str) -> bool {
    let Some(rest) = file.strip_prefix(prefix) else {
        return false;
    };
    let bytes = rest.as_bytes();
    bytes.len() > 41
        && bytes[..40].iter().all(u8::is_ascii_hexdigit)
        && bytes[40] == b'_'
        && !rest.ends_with(".global_mgmt")
}

/// The zero-byte segments of `prefix` in `dir`.
fn unsized_segments(dir: &Path, prefix: &str) -> Vec<Unsized> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut found = Vec::new();
    for entry in entries.flatten() {
        let name = entry.file_name();
        if !is_segment_of(&name.to_string_lossy(), prefix) {
            continue;
        }
        let path = entry.path();
        if let Ok(meta) = std::fs::symlink_metadata(&path)
            && meta.file_type().is_file()
            && meta.len() == 0
        {
            found.push(Unsized {
                path,
                dev: meta.dev(),
                ino: meta.ino(),
                uid: meta.uid(),
            });
        }
    }
    found
}

/// Which of `files` some process has open now (by inode); `None` when `/proc` cannot be
/// read, so that nobody can be ruled out.
fn held_open(files: &[Unsized]) -> Option<Vec<bool>> {
    let mut held = vec![false; files.len()];
    let processes = std::fs::read_dir("/proc").ok()?;
    for process in processes.flatten() {
        let pid = process.file_name();
        let pid = pid.to_string_lossy();
        if !pid.bytes().all(|b| b.is_ascii_digit()) {
            continue;
        }
        let fds = match std::fs::read_dir(process.path().join("fd")) {
            Ok(fds) => fds,
            // Ended meanwhile.
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
            Err(_) => {
                // Its open files are hidden from this process: it holds every file it
                // could have created, those of the user it runs as.
                let fs_uid = fs_uid_of(&process.path());
                for (h, f) in held.iter_mut().zip(files) {
                    if fs_uid.is_none_or(|uid| uid == f.uid) {
                        *h = true;
                    }
                }
                continue;
            }
        };
        for fd in fds.flatten() {
            let Ok(target) = std::fs::read_link(fd.path()) else {
                continue;
            };
            let Some(name) = target.file_name() else {
                continue;
            };
            // The name first (a readlink), the inode only for a candidate (a stat of a
            // tmpfs file; never of the process's other files, which could block).
            for (h, f) in held.iter_mut().zip(files) {
                if !*h
                    && f.path.file_name() == Some(name)
                    && std::fs::metadata(fd.path())
                        .is_ok_and(|m| m.dev() == f.dev && m.ino() == f.ino)
                {
                    *h = true;
                }
            }
        }
    }
    Some(held)
}

/// The user a process creates its files as (`/proc/<pid>/status`, the fourth `Uid:`
/// field); `None` when unreadable.
fn fs_uid_of(process: &Path) -> Option<u32> {
    let status = std::fs::read_to_string(process.join("status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("Uid:"))?;
    line.split_whitespace().nth(4)?.parse().ok()
}

/// Whether `file` is still the same zero-byte file.
fn still_unsized(file: &Unsized) -> bool {
    std::fs::symlink_metadata(&file.path).is_ok_and(|m| {
        m.file_type().is_file() && m.len() == 0 && m.dev() == file.dev && m.ino() == file.ino
    })
}

/// Removes the zero-byte segments of `prefix` in `dir` that no process has open (see the
/// module's documentation) and returns them; logs one line naming each file removed.
pub(crate) fn remove_unsized_in(dir: &Path, prefix: &str) -> Vec<PathBuf> {
    let mut pending = unsized_segments(dir, prefix);
    let mut removed = Vec::new();
    let mut waits = LOOK_AGAIN_AFTER_MS.iter();
    while !pending.is_empty() {
        let Some(held) = held_open(&pending) else {
            tracing::warn!(
                "cannot read /proc: the zero-byte segments of {prefix} stay (nobody can be ruled out as their creator)"
            );
            return removed;
        };
        let mut still_held = Vec::new();
        for (file, held) in pending.into_iter().zip(held) {
            if held {
                still_held.push(file);
                continue;
            }
            if !still_unsized(&file) {
                continue;
            }
            match std::fs::remove_file(&file.path) {
                Ok(()) => {
                    tracing::warn!(
                        path = %file.path.display(),
                        "removed an unsized segment (zero bytes, open in no process): a process was killed while creating it, and every open of it would have waited forever"
                    );
                    removed.push(file.path);
                }
                // Another cleaner was faster.
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => tracing::warn!(
                    path = %file.path.display(),
                    "cannot remove an unsized segment (every open of it waits forever): {e}"
                ),
            }
        }
        pending = still_held;
        if pending.is_empty() {
            break;
        }
        match waits.next() {
            Some(ms) => std::thread::sleep(Duration::from_millis(*ms)),
            None => break,
        }
    }
    for file in &pending {
        tracing::debug!(
            path = %file.path.display(),
            "a zero-byte segment is open in a process (being created): left alone"
        );
    }
    removed
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A prefix of this test process alone.
    fn prefix(test: &str) -> String {
        format!("fitroom_unsized{}{test}_", std::process::id())
    }

    fn segment_name(prefix: &str, rest: &str) -> String {
        format!(
            "{prefix}{}_{rest}",
            "0123456789abcdef0123456789abcdef01234567"
        )
    }

    #[test]
    fn only_iceoryx2_segment_names_of_the_prefix_are_segments() {
        let hash = "112437a14a36c452eeea7e2aefc2af954fc5a3f2";
        assert!(is_segment_of(&format!("p_{hash}_7922.dynamic"), "p_"));
        assert!(is_segment_of(&format!("p_{hash}_1_2.connection"), "p_"));
        // Another prefix that starts with this one.
        assert!(!is_segment_of(&format!("p_x_{hash}_7922.dynamic"), "p_"));
        assert!(!is_segment_of(&format!("q_{hash}_7922.dynamic"), "p_"));
        // The prefix's management file is not a segment.
        assert!(!is_segment_of(
            &format!("p_{hash}_node.0_10_0.global_mgmt"),
            "p_"
        ));
        assert!(!is_segment_of(&format!("p_{hash}"), "p_"));
        assert!(!is_segment_of("p_short_1.dynamic", "p_"));
    }

    #[test]
    fn a_zero_byte_segment_is_left_while_open_and_removed_once_closed() {
        let prefix = prefix("held");
        let dir = Path::new(SHM_DIR);
        let path = dir.join(segment_name(&prefix, "1.dynamic"));
        let creating = std::fs::File::create(&path).unwrap();
        assert!(remove_unsized_in(dir, &prefix).is_empty());
        assert!(path.exists(), "a segment held open was removed");
        drop(creating);
        assert_eq!(remove_unsized_in(dir, &prefix), vec![path.clone()]);
        assert!(!path.exists());
    }

    #[test]
    fn sized_segments_and_other_files_are_never_touched() {
        let prefix = prefix("other");
        let dir = tempfile::tempdir().unwrap();
        let sized = dir.path().join(segment_name(&prefix, "2.data"));
        std::fs::write(&sized, [0u8; 64]).unwrap();
        let not_a_segment = dir.path().join(format!("{prefix}notes.txt"));
        std::fs::write(&not_a_segment, b"").unwrap();
        let another_prefix = dir.path().join(segment_name("fitroom_other_", "3.data"));
        std::fs::write(&another_prefix, b"").unwrap();
        let abandoned = dir.path().join(segment_name(&prefix, "4_5.connection"));
        std::fs::write(&abandoned, b"").unwrap();
        assert_eq!(remove_unsized_in(dir.path(), &prefix), vec![abandoned]);
        assert!(sized.exists() && not_a_segment.exists() && another_prefix.exists());
    }
}
