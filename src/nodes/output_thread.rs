//! The consumer's output on a thread of its own: the consumer loop hands each contract-3
//! line to a bounded queue and goes back to publishing over shared memory; a writer thread
//! opens the output and writes the lines ([`super::output::ParametersOutput`]: whole
//! lines, failures counted and logged once per episode).
//!
//! Whatever the output does — a pipe nobody reads, a FIFO without a reader, a file on a
//! hung network mount — only the writer thread waits on it. When it takes no lines, the
//! queue fills and the next lines are dropped: counted (`lines_dropped` in the consumer's
//! counters) and logged once per episode, never waited for. In lossless mode (replay)
//! every line is waited for instead, as a replay must write them all.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;
use std::time::Duration;

use fitroom_transport::status::OutputCounts;

use super::output::ParametersOutput;

/// Lines waiting for the writer thread at most (about a minute of a busy kiosk's windows).
pub const QUEUE_LINES: usize = 64;

/// How long the consumer waits at exit for the writer thread to write what is queued
/// (live mode): well within the launcher's shutdown grace.
pub const EXIT_GRACE: Duration = Duration::from_millis(300);

/// What the writer thread counted (read by the consumer for its counters).
#[derive(Debug, Default)]
struct Written {
    written: AtomicU64,
    lost: AtomicU64,
}

/// The queue in front of the writer thread (see the module docs).
#[derive(Debug)]
pub struct QueuedOutput {
    name: String,
    lossless: bool,
    tx: Option<SyncSender<String>>,
    /// Disconnected when the writer thread has ended.
    done: Receiver<()>,
    thread: Option<JoinHandle<()>>,
    written: Arc<Written>,
    dropped: u64,
    /// Lines dropped in the current episode of a full queue; `None` while lines go in.
    dropping: Option<u64>,
}

impl QueuedOutput {
    /// Starts the writer thread, which opens the output with `open` (named `name` in the
    /// logs) and writes the lines queued. `lossless`: a full queue is waited on instead
    /// of dropping lines.
    pub fn start(
        name: String,
        lossless: bool,
        open: impl FnOnce() -> ParametersOutput + Send + 'static,
    ) -> std::io::Result<Self> {
        let (tx, rx) = sync_channel::<String>(QUEUE_LINES);
        let (done_tx, done) = sync_channel::<()>(0);
        let written = Arc::new(Written::default());
        let counts = Arc::clone(&written);
        let thread = std::thread::Builder::new()
            .name("output".to_owned())
            .spawn(move || {
                let _done = done_tx;
                let mut output = open();
                for line in rx {
                    output.write_line(&line);
                    counts
                        .written
                        .store(output.lines_written(), Ordering::Relaxed);
                    counts.lost.store(output.lines_lost(), Ordering::Relaxed);
                }
                output.finish();
            })?;
        Ok(Self {
            name,
            lossless,
            tx: Some(tx),
            done,
            thread: Some(thread),
            written,
            dropped: 0,
            dropping: None,
        })
    }

    /// Queues one line (without its newline); never waits in live mode.
    pub fn write_line(&mut self, line: String) {
        let Some(tx) = &self.tx else { return };
        let result = if self.lossless {
            tx.send(line).map_err(|e| TrySendError::Disconnected(e.0))
        } else {
            tx.try_send(line)
        };
        match result {
            Ok(()) => {
                if let Some(n) = self.dropping.take() {
                    tracing::warn!(
                        "{} takes lines again after {n} lines were dropped",
                        self.name
                    );
                }
            }
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                self.dropped += 1;
                match &mut self.dropping {
                    Some(n) => *n += 1,
                    None => {
                        self.dropping = Some(1);
                        tracing::warn!(
                            "{} takes no lines ({QUEUE_LINES} are waiting to be written: a pipe or FIFO nobody reads?); the parameters keep flowing over shared memory, and lines are dropped and counted until it takes them again",
                            self.name
                        );
                    }
                }
            }
        }
    }

    /// The counters of the output so far.
    #[must_use]
    pub fn counts(&self) -> OutputCounts {
        // Within the status document's room, whatever the path's length.
        const MAX_CHARS: usize = 200;
        let chars = self.name.chars().count();
        let target = if chars > MAX_CHARS {
            let tail: String = self.name.chars().skip(chars - MAX_CHARS).collect();
            format!("…{tail}")
        } else {
            self.name.clone()
        };
        OutputCounts {
            target,
            lines_written: self.written.written.load(Ordering::Relaxed),
            lines_lost: self.written.lost.load(Ordering::Relaxed),
            lines_dropped: self.dropped,
        }
    }

    /// At exit: lets the writer thread write what is queued, waiting at most
    /// [`EXIT_GRACE`] (lossless: until it is written), and logs what is left.
    pub fn finish(&mut self) {
        self.tx = None;
        let ended = if self.lossless {
            // The writer ends when it has written every line (or its output failed).
            matches!(self.done.recv(), Err(_) | Ok(()))
        } else {
            matches!(
                self.done.recv_timeout(EXIT_GRACE),
                Err(RecvTimeoutError::Disconnected) | Ok(())
            )
        };
        if ended {
            if let Some(thread) = self.thread.take()
                && thread.join().is_err()
            {
                tracing::error!("the writer of {} panicked", self.name);
            }
        } else {
            tracing::warn!(
                "{} still takes no lines at exit: the lines queued for it are lost",
                self.name
            );
        }
        if let Some(n) = self.dropping.take() {
            tracing::warn!("{} took no lines until exit: {n} lines dropped", self.name);
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use std::os::unix::fs::OpenOptionsExt as _;

    fn mkfifo(path: &std::path::Path) {
        let c = std::ffi::CString::new(path.as_os_str().as_encoded_bytes()).unwrap();
        // SAFETY: mkfifo(3) on a NUL-terminated path this test owns.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    }

    /// A FIFO whose reader never reads: the writer thread blocks once the pipe is full,
    /// and the lines after the queue's are dropped and counted, without waiting.
    #[test]
    fn a_reader_that_never_reads_drops_lines_and_never_blocks_the_caller() {
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("out.fifo");
        mkfifo(&fifo);
        // Open for reading without blocking; never read.
        let _reader = std::fs::OpenOptions::new()
            .read(true)
            .custom_flags(libc::O_NONBLOCK)
            .open(&fifo)
            .unwrap();
        let path = fifo.clone();
        let mut output = QueuedOutput::start(fifo.display().to_string(), false, move || {
            ParametersOutput::file(path)
        })
        .unwrap();
        // 4 KiB lines: the 64 KiB pipe holds 16 of them.
        let line = "x".repeat(4095);
        let lines = 16 + QUEUE_LINES as u64 + 200;
        for _ in 0..lines {
            output.write_line(line.clone());
        }
        let counts = output.counts();
        assert!(counts.lines_dropped > 0, "{counts:?}");
        assert!(counts.lines_written < lines, "{counts:?}");
        output.finish();
    }

    #[test]
    fn every_line_reaches_a_file_and_is_counted() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.jsonl");
        let p = path.clone();
        let mut output =
            QueuedOutput::start("out".to_owned(), true, move || ParametersOutput::file(p)).unwrap();
        for i in 0..500 {
            output.write_line(format!("{{\"session\": {i}}}"));
        }
        output.finish();
        let counts = output.counts();
        assert_eq!(
            (
                counts.lines_written,
                counts.lines_dropped,
                counts.lines_lost
            ),
            (500, 0, 0)
        );
        assert_eq!(std::fs::read_to_string(&path).unwrap().lines().count(), 500);
    }
}
