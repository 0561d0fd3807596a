//! The consumer's contract-3 output: one JSON line per window, to stdout or to
//! `--output FILE`, written after the window was published over shared memory (so a
//! failing output never keeps the simulator waiting).
//!
//! What a file given by path guarantees — **it only ever holds complete lines**:
//!
//! - **A line is written whole or not at all.** The file is opened `O_APPEND|O_CREAT` and
//!   each line goes to it as `line + "\n"` in one `write(2)`. A write that fails or is cut
//!   short (ENOSPC mid-line) is taken back: the file is truncated to its length before the
//!   write and the line counts as lost. Should even that truncation fail, nothing more is
//!   appended until a later truncation succeeds.
//! - **A partial last line is moved aside when the file is opened** (at start and at every
//!   reopen). A file that ends without a newline (a crash, a power loss, a full disk under
//!   another writer) is truncated to the end of its last complete line, and the fragment's
//!   bytes, followed by a newline, are appended to `FILE.partial`; a WARN names both paths
//!   and the byte count. The fragment is moved, not completed, because a completed fragment
//!   would be a line that does not parse. If it cannot be saved the file is left as it is
//!   and not written to (its lines are lost) until it can.
//! - **A failure is never fatal.** A failed open or write begins a failure episode: one
//!   WARN with the path and the error. The parameters keep flowing over shared memory,
//!   every next line retries (reopening the file if it could not be opened) and, when it
//!   fails too, is only counted. The first line written again ends the episode: "writing to
//!   FILE resumed after N lines were lost". An episode still open at exit is logged then.
//! - **A rotated or deleted file is followed.** Before each line the path is `stat`ed: when
//!   it names another file than the open one (logrotate's `create`) or no file (deleted,
//!   moved away), the path is opened again — created if need be — with an INFO log.
//!   logrotate's `copytruncate` needs nothing: appends follow the truncated end.
//!
//! Stdout, and a path that is not a regular file (a pipe, a terminal, `/dev/full`), is a
//! stream: bytes written there cannot be taken back, so a line cut short on a stream is
//! terminated by a newline at the start of the next write — a reader sees one broken line,
//! never a broken line glued to a good one. Its errors (a broken pipe too: Rust ignores
//! SIGPIPE) form episodes in the same way and are never fatal.
//!
//! Not guaranteed: durability. Lines are not `fsync`ed; after a power loss the last lines
//! may be missing, and a line cut short by it is moved aside at the next start.

use std::fs::{File, Metadata, OpenOptions};
use std::io::{self, Write};
use std::os::fd::AsFd;
use std::os::fd::AsRawFd as _;
use std::os::unix::fs::{FileExt, MetadataExt, OpenOptionsExt as _};

use fitroom_shared_types::PARAMETERS_FORMAT;
use std::path::{Path, PathBuf};

/// What lines are appended to: one `write(2)` per call, and a way to take a torn line back.
pub trait LineSink {
    /// One `write(2)` of `buf`: how many bytes it took.
    fn write_once(&mut self, buf: &[u8]) -> io::Result<usize>;
    /// Where the next append starts (the length of a regular file), or `None` for a
    /// stream, where nothing can be taken back.
    fn append_offset(&self) -> io::Result<Option<u64>>;
    /// Cuts the sink back to `len` bytes.
    fn truncate(&mut self, len: u64) -> io::Result<()>;
}

/// A file opened for appending: a regular file can be truncated back; anything else (a
/// device, a pipe) is a stream.
#[derive(Debug)]
pub struct AppendFile {
    file: File,
    regular: bool,
}

impl LineSink for AppendFile {
    fn write_once(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.file.write(buf)
    }

    fn append_offset(&self) -> io::Result<Option<u64>> {
        if self.regular {
            Ok(Some(self.file.metadata()?.len()))
        } else {
            Ok(None)
        }
    }

    fn truncate(&mut self, len: u64) -> io::Result<()> {
        self.file.set_len(len)
    }
}

/// Stdout: a duplicate of fd 1, written without Rust's line buffer (which would keep the
/// unwritten rest of a short write and emit it later). Always a stream: a `> file`
/// redirection is not `O_APPEND`, so truncating it back would leave a hole.
#[derive(Debug)]
pub struct Stream(File);

impl Stream {
    /// Duplicates fd 1.
    pub fn stdout() -> io::Result<Self> {
        Ok(Self(File::from(io::stdout().as_fd().try_clone_to_owned()?)))
    }
}

impl LineSink for Stream {
    fn write_once(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.0.write(buf)
    }

    fn append_offset(&self) -> io::Result<Option<u64>> {
        Ok(None)
    }

    fn truncate(&mut self, _len: u64) -> io::Result<()> {
        Err(io::Error::from(io::ErrorKind::Unsupported))
    }
}

/// What the next append must do first after a torn line.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Repair {
    Clean,
    /// A regular file whose torn tail could not be truncated away: cut it back to this.
    TruncateTo(u64),
    /// A stream holds a line cut short: terminate it.
    Newline,
}

/// Whole-line appends to a [`LineSink`] (see the module docs).
#[derive(Debug)]
pub struct Lines<S> {
    sink: S,
    repair: Repair,
    buf: Vec<u8>,
}

impl<S: LineSink> Lines<S> {
    pub fn new(sink: S) -> Self {
        Self {
            sink,
            repair: Repair::Clean,
            buf: Vec::new(),
        }
    }

    /// Appends `line` and a newline in one write; on an error nothing of it stays in a
    /// regular file (a stream: the next append terminates what was cut short).
    pub fn append(&mut self, line: &str) -> io::Result<()> {
        if let Repair::TruncateTo(len) = self.repair {
            self.sink.truncate(len)?;
            self.repair = Repair::Clean;
        }
        self.buf.clear();
        if self.repair == Repair::Newline {
            self.buf.push(b'\n');
        }
        self.buf.extend_from_slice(line.as_bytes());
        self.buf.push(b'\n');
        let before = self.sink.append_offset()?;
        let (written, error) = loop {
            match self.sink.write_once(&self.buf) {
                Ok(n) if n == self.buf.len() => {
                    self.repair = Repair::Clean;
                    return Ok(());
                }
                Ok(n) => {
                    let message = format!(
                        "only {n} of {} bytes were written (no space left?)",
                        self.buf.len()
                    );
                    break (n, io::Error::new(io::ErrorKind::WriteZero, message));
                }
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => break (0, e),
            }
        };
        match before {
            Some(len) => {
                // Whatever reached the file goes (an error normally writes nothing).
                let grew = self
                    .sink
                    .append_offset()
                    .map_or(true, |now| now != Some(len));
                if grew && self.sink.truncate(len).is_err() {
                    self.repair = Repair::TruncateTo(len);
                }
            }
            None if written > 0 => self.repair = Repair::Newline,
            None => {}
        }
        Err(error)
    }
}

/// Failure episodes of one output: the first failure begins one, the next line written
/// ends it. Pure bookkeeping; the caller logs the transitions.
#[derive(Debug, Default)]
pub struct Episodes {
    /// Lines lost in the current episode; `None` while writing works.
    current: Option<u64>,
    episodes: u64,
    lost: u64,
    written: u64,
}

impl Episodes {
    /// Something failed (`line_lost`: a line could not be written). True when this begins
    /// an episode (log it).
    pub fn failed(&mut self, line_lost: bool) -> bool {
        let lost = u64::from(line_lost);
        self.lost += lost;
        match &mut self.current {
            Some(n) => {
                *n += lost;
                false
            }
            None => {
                self.current = Some(lost);
                self.episodes += 1;
                true
            }
        }
    }

    /// A line was written: `Some(lines lost)` when this ends an episode (log it).
    pub fn written(&mut self) -> Option<u64> {
        self.written += 1;
        self.current.take()
    }

    /// Lines lost in the current episode, if one is open.
    #[must_use]
    pub fn failing(&self) -> Option<u64> {
        self.current
    }

    #[must_use]
    pub fn episodes(&self) -> u64 {
        self.episodes
    }

    #[must_use]
    pub fn lines_lost(&self) -> u64 {
        self.lost
    }

    #[must_use]
    pub fn lines_written(&self) -> u64 {
        self.written
    }
}

/// How much of the end of an output file [`last_session_in`] reads.
const LAST_LINE_MAX_BYTES: u64 = 64 * 1024;

/// The `session` of the last complete line of the contract-3 file `path`, if it has one
/// (a missing, empty or unreadable file, one that is not a regular file — a FIFO is never
/// waited on — a symbolic link, or a last line that is not contract 3: `None`).
pub fn last_session_in(path: &Path) -> Option<u64> {
    let file = OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK | libc::O_NOFOLLOW)
        .open(path)
        .ok()?;
    let meta = file.metadata().ok()?;
    if !meta.is_file() {
        return None;
    }
    let keep = complete_len(&file, meta.len()).ok()?;
    let last = last_complete_line(&file, keep).ok()??;
    serde_json::from_slice::<serde_json::Value>(&last)
        .ok()?
        .get("session")?
        .as_u64()
}

/// The last non-empty line of `file`'s first `keep` bytes (which end with a newline),
/// reading at most [`LAST_LINE_MAX_BYTES`] of them.
fn last_complete_line(file: &File, keep: u64) -> io::Result<Option<Vec<u8>>> {
    let start = keep.saturating_sub(LAST_LINE_MAX_BYTES);
    let mut tail = vec![0u8; usize::try_from(keep - start).map_err(io::Error::other)?];
    file.read_exact_at(&mut tail, start)?;
    Ok(tail
        .split(|b| *b == b'\n')
        .rfind(|line| !line.is_empty())
        .map(<[u8]>::to_vec))
}

/// Whether `line` is a contract-3 line (its `format` is [`PARAMETERS_FORMAT`]).
fn is_contract3_line(line: &[u8]) -> bool {
    serde_json::from_slice::<serde_json::Value>(line)
        .ok()
        .and_then(|v| {
            v.get("format")
                .and_then(|f| f.as_str().map(|f| f == PARAMETERS_FORMAT))
        })
        .unwrap_or(false)
}

/// Whether the regular file `file` (of length `len`, its complete lines the first
/// `keep` bytes) is fitroom's output: empty, or its last complete line is contract 3 (a
/// partial line after it is then a line of ours cut short), or it holds only the start of
/// a line that begins as a contract-3 line does. Anything else (a file `--output` names
/// by mistake) is neither repaired nor appended to.
fn is_contract3_output(file: &File, len: u64, keep: u64) -> io::Result<bool> {
    if let Some(last) = last_complete_line(file, keep)? {
        return Ok(is_contract3_line(&last));
    }
    if keep < len {
        let head = b"{\"format\":\"fitroom-";
        let n = usize::try_from((len - keep).min(head.len() as u64)).map_err(io::Error::other)?;
        let mut fragment = vec![0u8; n];
        file.read_exact_at(&mut fragment, keep)?;
        return Ok(fragment == head[..n]);
    }
    Ok(true)
}

/// Where the fragment of a partial last line goes: `FILE.partial`.
#[must_use]
pub fn partial_path(path: &Path) -> PathBuf {
    let mut name = path.as_os_str().to_owned();
    name.push(".partial");
    PathBuf::from(name)
}

const CHUNK: usize = 64 * 1024;

/// The length of `file`'s complete lines: up to and including its last newline.
fn complete_len(file: &File, len: u64) -> io::Result<u64> {
    let mut buf = vec![0u8; CHUNK];
    let mut end = len;
    while end > 0 {
        let start = end.saturating_sub(CHUNK as u64);
        let n = usize::try_from(end - start).map_err(io::Error::other)?;
        file.read_exact_at(&mut buf[..n], start)?;
        if let Some(i) = buf[..n].iter().rposition(|b| *b == b'\n') {
            return Ok(start + i as u64 + 1);
        }
        end = start;
    }
    Ok(0)
}

/// If the regular file `file` (of length `len`) ends in a partial line, appends that
/// fragment and a newline to `partial`, then truncates `file` to its complete lines.
/// Returns the fragment's length (0: nothing to do). On an error `file` is unchanged.
pub fn move_partial_line_aside(file: &File, len: u64, partial: &Path) -> io::Result<u64> {
    let keep = complete_len(file, len)?;
    if keep == len {
        return Ok(0);
    }
    let mut aside = OpenOptions::new().create(true).append(true).open(partial)?;
    let aside_len = aside.metadata()?.len();
    let copied = (|| {
        let mut buf = vec![0u8; CHUNK];
        let mut at = keep;
        while at < len {
            let n = usize::try_from((len - at).min(CHUNK as u64)).map_err(io::Error::other)?;
            file.read_exact_at(&mut buf[..n], at)?;
            aside.write_all(&buf[..n])?;
            at += n as u64;
        }
        aside.write_all(b"\n")?;
        aside.sync_data()
    })();
    if let Err(e) = copied {
        // Whole fragments only in the side file too.
        let _ = aside.set_len(aside_len);
        return Err(e);
    }
    file.set_len(keep)?;
    Ok(len - keep)
}

type FileId = (u64, u64);

fn file_id(meta: &Metadata) -> FileId {
    (meta.dev(), meta.ino())
}

/// The output file while it is open.
#[derive(Debug)]
struct OpenFile {
    lines: Lines<AppendFile>,
    id: FileId,
}

impl OpenFile {
    /// Opens (creates) `path` for appending and moves a partial last line aside. Never
    /// waits (a FIFO without a reader fails at once, ENXIO) and never follows a symbolic
    /// link; a regular file that is not a contract-3 output is refused, untouched.
    fn open(path: &Path) -> io::Result<Self> {
        let refuse = |why: String| io::Error::new(io::ErrorKind::InvalidInput, why);
        let regular_or_absent = match std::fs::symlink_metadata(path) {
            Ok(meta) if meta.file_type().is_symlink() => {
                return Err(refuse(symlink_refusal()));
            }
            Ok(meta) => meta.is_file(),
            Err(_) => true,
        };
        let mut options = OpenOptions::new();
        options
            .append(true)
            .custom_flags(libc::O_NONBLOCK | libc::O_NOFOLLOW);
        if regular_or_absent {
            // Read too: a partial last line is read back to be moved aside. A pipe or a
            // FIFO is opened write-only, or the consumer would be its own reader.
            options.read(true).create(true);
        }
        let file = options.open(path).map_err(|e| match e.raw_os_error() {
            Some(libc::ENXIO) => io::Error::new(
                e.kind(),
                format!("it is a FIFO with no reader ({e}); every next line tries again"),
            ),
            Some(libc::ELOOP) => refuse(symlink_refusal()),
            _ => e,
        })?;
        // Writes may wait (on the writer thread only): O_NONBLOCK was for the open.
        clear_nonblocking(&file)?;
        let meta = file.metadata()?;
        let regular = meta.is_file();
        if regular {
            let keep = complete_len(&file, meta.len())?;
            if !is_contract3_output(&file, meta.len(), keep)? {
                return Err(refuse(format!(
                    "it is not a contract-3 output (its last line is not a \"{PARAMETERS_FORMAT}\" line): fitroom neither repairs nor appends to it; give a new file or one fitroom wrote"
                )));
            }
            let partial = partial_path(path);
            let moved = move_partial_line_aside(&file, meta.len(), &partial).map_err(|e| {
                io::Error::new(
                    e.kind(),
                    format!(
                        "it ends in a partial line that cannot be moved to {}: {e}",
                        partial.display()
                    ),
                )
            })?;
            if moved > 0 {
                tracing::warn!(
                    "{} ended in a partial line: moved its {moved} bytes to {}; {} keeps its complete lines",
                    path.display(),
                    partial.display(),
                    path.display()
                );
            }
        }
        Ok(Self {
            lines: Lines::new(AppendFile { file, regular }),
            id: file_id(&meta),
        })
    }
}

fn symlink_refusal() -> String {
    "it is a symbolic link: fitroom writes only to the file itself, not through a link (give the file's own path)".to_owned()
}

/// Clears `O_NONBLOCK` on `file`.
fn clear_nonblocking(file: &File) -> io::Result<()> {
    let fd = file.as_raw_fd();
    // SAFETY: fcntl(2) F_GETFL/F_SETFL on a descriptor `file` owns; no memory is involved.
    let flags = unsafe { libc::fcntl(fd, libc::F_GETFL) };
    // SAFETY: as above.
    if flags < 0 || unsafe { libc::fcntl(fd, libc::F_SETFL, flags & !libc::O_NONBLOCK) } < 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(())
}

/// Why the open file is no longer the one at the path, if it is not.
fn moved_away(path: &Path, id: FileId) -> Option<&'static str> {
    match std::fs::metadata(path) {
        Ok(meta) if file_id(&meta) == id => None,
        Ok(_) => Some("names another file now (rotated?)"),
        Err(e) if e.kind() == io::ErrorKind::NotFound => Some("was deleted or moved away"),
        // Cannot tell: keep writing where we were.
        Err(_) => None,
    }
}

#[derive(Debug)]
enum Target {
    Stdout(Option<Lines<Stream>>),
    File {
        path: PathBuf,
        open: Option<OpenFile>,
    },
}

/// The consumer's output of contract-3 lines (see the module docs).
#[derive(Debug)]
pub struct ParametersOutput {
    name: String,
    target: Target,
    episodes: Episodes,
}

impl ParametersOutput {
    /// Lines to stdout.
    #[must_use]
    pub fn stdout() -> Self {
        Self {
            name: "stdout".to_owned(),
            target: Target::Stdout(None),
            episodes: Episodes::default(),
        }
    }

    /// Lines appended to `path`, opened (and repaired) now. Not fatal when that fails: the
    /// failure begins an episode and every line tries again.
    pub fn file(path: impl Into<PathBuf>) -> Self {
        let path = path.into();
        let (open, failure) = match OpenFile::open(&path) {
            Ok(file) => (Some(file), None),
            Err(e) => (None, Some(Failure::Open(e))),
        };
        let mut output = Self {
            name: path.display().to_string(),
            target: Target::File { path, open },
            episodes: Episodes::default(),
        };
        if let Some(failure) = failure
            && output.episodes.failed(false)
        {
            output.log_begin(&failure);
        }
        output
    }

    /// Writes one line (without its newline). False when it could not be written: it is
    /// counted, and the first failure of an episode is logged.
    pub fn write_line(&mut self, line: &str) -> bool {
        match self.try_write(line) {
            Ok(()) => {
                if let Some(lost) = self.episodes.written() {
                    self.log_end(lost);
                }
                true
            }
            Err(failure) => {
                if self.episodes.failed(true) {
                    self.log_begin(&failure);
                }
                false
            }
        }
    }

    /// At exit: logs an episode that is still open.
    pub fn finish(&mut self) {
        if let Some(lost) = self.episodes.failing() {
            tracing::warn!(
                "writing to {} still failed at exit: {lost} lines were lost",
                self.name
            );
        }
    }

    #[must_use]
    pub fn lines_written(&self) -> u64 {
        self.episodes.lines_written()
    }

    #[must_use]
    pub fn lines_lost(&self) -> u64 {
        self.episodes.lines_lost()
    }

    /// Failure episodes so far (each logged once).
    #[must_use]
    pub fn failure_episodes(&self) -> u64 {
        self.episodes.episodes()
    }

    fn try_write(&mut self, line: &str) -> Result<(), Failure> {
        match &mut self.target {
            Target::Stdout(lines) => {
                let lines = match lines {
                    Some(lines) => lines,
                    None => lines.insert(Lines::new(Stream::stdout().map_err(Failure::Open)?)),
                };
                lines.append(line).map_err(Failure::Write)
            }
            Target::File { path, open } => {
                if let Some(file) = open
                    && let Some(why) = moved_away(path, file.id)
                {
                    tracing::info!(
                        "{} {why}: opening the path again for the next lines",
                        path.display()
                    );
                    // Best effort: a torn tail the old file still holds.
                    if let Repair::TruncateTo(len) = file.lines.repair {
                        let _ = file.lines.sink.truncate(len);
                    }
                    *open = None;
                }
                let file = match open {
                    Some(file) => file,
                    None => open.insert(OpenFile::open(path).map_err(Failure::Open)?),
                };
                let written = file.lines.append(line);
                if written.is_err() && !file.lines.sink.regular {
                    // A FIFO whose reader left (EPIPE): the next line opens it again,
                    // and so finds the next reader.
                    *open = None;
                }
                written.map_err(Failure::Write)
            }
        }
    }

    fn log_begin(&self, failure: &Failure) {
        tracing::warn!(
            "cannot {} {}: {}; the parameters keep flowing over shared memory, and lines are counted as lost until writing resumes",
            failure.action(),
            self.name,
            failure.error()
        );
    }

    fn log_end(&self, lost: u64) {
        if lost > 0 {
            tracing::warn!(
                "writing to {} resumed after {lost} lines were lost",
                self.name
            );
        } else {
            tracing::info!("writing to {} resumed after 0 lines were lost", self.name);
        }
    }
}

#[derive(Debug)]
enum Failure {
    Open(io::Error),
    Write(io::Error),
}

impl Failure {
    fn action(&self) -> &'static str {
        match self {
            Failure::Open(_) => "open",
            Failure::Write(_) => "write to",
        }
    }

    fn error(&self) -> &io::Error {
        match self {
            Failure::Open(e) | Failure::Write(e) => e,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sink that takes `accept` bytes of the next write (then fails with ENOSPC), and
    /// whose truncation can be made to fail.
    #[derive(Debug, Default)]
    struct Flaky {
        data: Vec<u8>,
        accept: Option<usize>,
        stream: bool,
        fail_truncate: bool,
    }

    impl LineSink for Flaky {
        fn write_once(&mut self, buf: &[u8]) -> io::Result<usize> {
            let n = self.accept.map_or(buf.len(), |a| a.min(buf.len()));
            if n == 0 {
                return Err(io::Error::from_raw_os_error(libc::ENOSPC));
            }
            self.data.extend_from_slice(&buf[..n]);
            self.accept = self.accept.map(|a| a - n);
            Ok(n)
        }

        fn append_offset(&self) -> io::Result<Option<u64>> {
            Ok((!self.stream).then_some(self.data.len() as u64))
        }

        fn truncate(&mut self, len: u64) -> io::Result<()> {
            if self.fail_truncate || self.stream {
                return Err(io::Error::from_raw_os_error(libc::EIO));
            }
            self.data.truncate(usize::try_from(len).unwrap());
            Ok(())
        }
    }

    fn text(lines: &Lines<Flaky>) -> &str {
        std::str::from_utf8(&lines.sink.data).unwrap()
    }

    #[test]
    fn a_line_cut_short_is_truncated_back_and_the_next_line_is_whole() {
        let mut lines = Lines::new(Flaky::default());
        lines.append("first").unwrap();
        lines.sink.accept = Some(3);
        let e = lines.append("second").unwrap_err();
        assert!(e.to_string().contains("only 3 of 7 bytes"), "{e}");
        assert_eq!(text(&lines), "first\n");
        lines.sink.accept = Some(0);
        let e = lines.append("third").unwrap_err();
        assert_eq!(e.raw_os_error(), Some(libc::ENOSPC));
        assert_eq!(text(&lines), "first\n");
        lines.sink.accept = None;
        lines.append("fourth").unwrap();
        assert_eq!(text(&lines), "first\nfourth\n");
    }

    #[test]
    fn a_failed_truncation_blocks_appends_until_it_succeeds() {
        let mut lines = Lines::new(Flaky::default());
        lines.append("first").unwrap();
        lines.sink.accept = Some(2);
        lines.sink.fail_truncate = true;
        lines.append("second").unwrap_err();
        assert_eq!(text(&lines), "first\nse");
        lines.sink.accept = None;
        lines.append("third").unwrap_err();
        assert_eq!(text(&lines), "first\nse", "nothing glued to the fragment");
        lines.sink.fail_truncate = false;
        lines.append("fourth").unwrap();
        assert_eq!(text(&lines), "first\nfourth\n");
    }

    #[test]
    fn a_line_cut_short_on_a_stream_is_terminated_before_the_next() {
        let mut lines = Lines::new(Flaky {
            stream: true,
            ..Flaky::default()
        });
        lines.append("first").unwrap();
        lines.sink.accept = Some(3);
        lines.append("second").unwrap_err();
        lines.sink.accept = Some(0);
        lines.append("third").unwrap_err();
        lines.sink.accept = None;
        lines.append("fourth").unwrap();
        lines.append("fifth").unwrap();
        assert_eq!(text(&lines), "first\nsec\nfourth\nfifth\n");
    }

    #[test]
    fn episodes_are_counted_once_each_with_the_lines_they_lost() {
        let mut episodes = Episodes::default();
        assert_eq!(episodes.written(), None);
        assert!(episodes.failed(true));
        assert!(!episodes.failed(true));
        assert!(!episodes.failed(true));
        assert_eq!(episodes.failing(), Some(3));
        assert_eq!(episodes.written(), Some(3));
        assert_eq!(episodes.written(), None);
        assert!(episodes.failed(false), "an open failure begins one too");
        assert!(!episodes.failed(true));
        assert_eq!(episodes.written(), Some(1));
        assert_eq!(episodes.episodes(), 2);
        assert_eq!(episodes.lines_lost(), 4);
        assert_eq!(episodes.lines_written(), 4);
    }

    #[test]
    fn dev_full_loses_lines_in_one_episode_and_never_fails() {
        let mut output = ParametersOutput::file("/dev/full");
        for _ in 0..5 {
            assert!(!output.write_line("{}"));
        }
        assert_eq!(output.failure_episodes(), 1);
        assert_eq!(output.lines_lost(), 5);
        assert_eq!(output.lines_written(), 0);
        output.finish();
    }

    fn read(path: &Path) -> String {
        std::fs::read_to_string(path).unwrap()
    }

    /// A contract-3 line of session `session` (what the consumer writes).
    fn line(session: u64) -> String {
        let mut p: fitroom_shared_types::SimulationParameters = bytemuck::Zeroable::zeroed();
        p.version = fitroom_shared_types::PARAMETERS_VERSION;
        p.session = session;
        p.to_json_line()
    }

    #[test]
    fn a_partial_last_line_is_moved_aside_at_open() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.jsonl");
        let (one, two, three) = (line(1), line(2), line(3));
        std::fs::write(&path, format!("{one}\n{two}\n{{\"format\":\"fitroom-par")).unwrap();
        let mut output = ParametersOutput::file(&path);
        assert_eq!(read(&path), format!("{one}\n{two}\n"));
        assert_eq!(read(&partial_path(&path)), "{\"format\":\"fitroom-par\n");
        assert!(output.write_line(&three));
        assert_eq!(read(&path), format!("{one}\n{two}\n{three}\n"));
        assert_eq!(output.failure_episodes(), 0);

        // No newline at all: everything is a fragment; fragments accumulate aside.
        std::fs::write(&path, "{\"form").unwrap();
        drop(ParametersOutput::file(&path));
        assert_eq!(read(&path), "");
        assert_eq!(
            read(&partial_path(&path)),
            "{\"format\":\"fitroom-par\n{\"form\n"
        );

        // Complete lines: untouched, no side file.
        let clean = dir.path().join("clean.jsonl");
        std::fs::write(&clean, format!("{one}\n")).unwrap();
        drop(ParametersOutput::file(&clean));
        assert_eq!(read(&clean), format!("{one}\n"));
        assert!(!partial_path(&clean).exists());
    }

    /// `--output` naming some other file: neither repaired (its last line moved aside)
    /// nor appended to, and the refusal says why.
    #[test]
    fn a_file_that_is_not_a_contract3_output_is_left_untouched() {
        let dir = tempfile::tempdir().unwrap();
        for text in [
            "root:x:0:0\nunterminated".to_owned(),
            "plain text\n".to_owned(),
            "no newline at all".to_owned(),
        ] {
            let path = dir.path().join("victim");
            std::fs::write(&path, &text).unwrap();
            let mut output = ParametersOutput::file(&path);
            assert!(!output.write_line(&line(2)));
            assert_eq!(read(&path), text);
            assert!(!partial_path(&path).exists());
            assert_eq!(output.failure_episodes(), 1);
        }
    }

    /// `--output` a symbolic link: refused (the link's target is never written, nor
    /// its last line moved aside), and the link stays a link.
    #[test]
    fn a_symbolic_link_is_refused_and_its_target_untouched() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("target");
        let text = format!("{}\n{{\"format\"", line(5));
        std::fs::write(&target, &text).unwrap();
        let link = dir.path().join("out.jsonl");
        std::os::unix::fs::symlink(&target, &link).unwrap();
        assert_eq!(last_session_in(&link), None);
        let mut output = ParametersOutput::file(&link);
        assert!(!output.write_line(&line(6)));
        assert_eq!(read(&target), text);
        assert!(!partial_path(&link).exists() && !partial_path(&target).exists());
        assert!(
            std::fs::symlink_metadata(&link)
                .unwrap()
                .file_type()
                .is_symlink()
        );
        let error = OpenFile::open(&link).unwrap_err().to_string();
        assert!(error.contains("symbolic link"), "{error}");
    }

    /// A FIFO without a reader: the open fails at once (it would wait forever), and a
    /// later line finds the reader once there is one.
    #[test]
    fn a_fifo_without_a_reader_fails_at_once_and_is_written_once_read() {
        use std::io::Read as _;
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("out.fifo");
        let c = std::ffi::CString::new(fifo.as_os_str().as_encoded_bytes()).unwrap();
        // SAFETY: mkfifo(3) on a NUL-terminated path this test owns.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        assert_eq!(last_session_in(&fifo), None, "never waits for a writer");
        let error = OpenFile::open(&fifo).unwrap_err().to_string();
        assert!(error.contains("FIFO with no reader"), "{error}");
        let mut output = ParametersOutput::file(&fifo);
        assert!(!output.write_line("lost"));
        let mut reader = OpenOptions::new()
            .read(true)
            .custom_flags(libc::O_NONBLOCK)
            .open(&fifo)
            .unwrap();
        assert!(output.write_line("read"));
        let mut got = [0u8; 16];
        let n = reader.read(&mut got).unwrap();
        assert_eq!(&got[..n], b"read\n");
        assert_eq!(output.lines_lost(), 1);
    }

    #[test]
    fn a_fragment_longer_than_a_chunk_is_moved_aside_whole() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.jsonl");
        let fragment = "x".repeat(CHUNK * 2 + 17);
        std::fs::write(&path, format!("one\n{fragment}")).unwrap();
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .open(&path)
            .unwrap();
        let len = file.metadata().unwrap().len();
        let moved = move_partial_line_aside(&file, len, &partial_path(&path)).unwrap();
        assert_eq!(moved, fragment.len() as u64);
        assert_eq!(read(&path), "one\n");
        assert_eq!(read(&partial_path(&path)), format!("{fragment}\n"));
    }

    #[test]
    fn a_rotated_or_deleted_file_is_opened_again() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.jsonl");
        let rotated = dir.path().join("out.jsonl.1");
        let mut output = ParametersOutput::file(&path);
        assert!(output.write_line("one"));
        std::fs::rename(&path, &rotated).unwrap();
        assert!(output.write_line("two"));
        assert_eq!(read(&rotated), "one\n");
        assert_eq!(read(&path), "two\n");

        // logrotate's `create`: a new empty file at the path.
        std::fs::rename(&path, &rotated).unwrap();
        std::fs::write(&path, "").unwrap();
        assert!(output.write_line("three"));
        assert_eq!(read(&rotated), "two\n");
        assert_eq!(read(&path), "three\n");

        std::fs::remove_file(&path).unwrap();
        assert!(output.write_line("four"));
        assert_eq!(read(&path), "four\n");
        assert_eq!(output.failure_episodes(), 0);
        assert_eq!(output.lines_written(), 4);
    }

    #[test]
    fn a_path_that_cannot_be_opened_is_one_episode_until_it_can() {
        let dir = tempfile::tempdir().unwrap();
        let sub = dir.path().join("sub");
        let path = sub.join("out.jsonl");
        let mut output = ParametersOutput::file(&path);
        assert_eq!(output.failure_episodes(), 1, "no directory yet");
        assert!(!output.write_line("one"));
        assert!(!output.write_line("two"));
        std::fs::create_dir(&sub).unwrap();
        assert!(output.write_line("three"));
        assert_eq!(read(&path), "three\n");

        // The directory goes away under an open file: deleted → reopen fails → episode.
        std::fs::remove_file(&path).unwrap();
        std::fs::remove_dir(&sub).unwrap();
        assert!(!output.write_line("four"));
        assert!(!output.write_line("five"));
        std::fs::create_dir(&sub).unwrap();
        assert!(output.write_line("six"));
        assert_eq!(read(&path), "six\n");
        assert_eq!(output.failure_episodes(), 2);
        assert_eq!(output.lines_lost(), 4);
        assert_eq!(output.lines_written(), 2);
    }

    #[test]
    fn the_last_session_is_read_from_the_last_complete_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.jsonl");
        assert_eq!(last_session_in(&path), None);
        std::fs::write(&path, "{\"session\": 3}\n{\"session\": 12}\n{\"sess").unwrap();
        assert_eq!(last_session_in(&path), Some(12));
        std::fs::write(&path, "not json\n").unwrap();
        assert_eq!(last_session_in(&path), None);
    }
}
