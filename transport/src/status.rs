//! A process's counters, once: the JSON document each pipeline process publishes once a
//! second on its status service (`<root>/status/<role>`, see [`crate::hops`]) and writes
//! with `--stats-json PATH` (atomically, once a second and at exit), and the launcher's
//! supervision facts on `<root>/status/launcher`. `fitroom status` and the load test read
//! these documents; the schema is docs/contracts.md's ("Status services").
//!
//! Publishing never blocks the frame path: it happens at the process's existing
//! once-a-second statistics point, the status hop overflows safely (a slow or absent
//! reader costs nothing), and a failure is logged once and otherwise ignored.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use fitroom_shared_types::status::StatusSample;
use serde::{Deserialize, Serialize};

use crate::Service;
use crate::hops::status_hop_of;
use crate::node::Transport;
use crate::ports::{HopWriter, Publish};
use crate::stats::{Percentiles, Report};

/// `format` of a process's counters document.
pub const COUNTERS_FORMAT: &str = "fitroom-process-counters";
/// `format` of the launcher's supervision document.
pub const SUPERVISION_FORMAT: &str = "fitroom-supervision";
/// `version` of both documents; later versions only add fields.
pub const STATUS_DOC_VERSION: u32 = 1;

/// Milliseconds since the Unix epoch now.
#[must_use]
pub fn unix_ms_now() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_millis()).unwrap_or(u64::MAX))
}

/// One hop's latency: the last statistics interval's and the whole run's.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct HopLatency {
    pub last_interval_p50_us: u64,
    pub last_interval_p99_us: u64,
    pub last_interval_max_us: u64,
    pub run: Percentiles,
}

impl HopLatency {
    /// From an interval's report and the run's percentiles.
    #[must_use]
    pub fn of(report: &Report, run: Percentiles) -> Self {
        Self {
            last_interval_p50_us: report.p50_us,
            last_interval_p99_us: report.p99_us,
            last_interval_max_us: report.max_us,
            run,
        }
    }
}

/// The last window the consumer emitted: when, and the values a shop looks at.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LastWindow {
    pub session: u64,
    pub window: u32,
    pub subject: u32,
    pub emitted_unix_ms: u64,
    pub first_timestamp_us: u64,
    pub last_timestamp_us: u64,
    pub height_mm: Option<f32>,
    pub shoulder_width_mm: Option<f32>,
    pub garment_id: String,
    /// Empty when no size was chosen.
    pub garment_size: String,
    pub garment_size_margin: Option<f32>,
    /// The window's girths (added with them; absent from older documents).
    pub chest_girth_mm: Option<f32>,
    pub waist_girth_mm: Option<f32>,
    pub hip_girth_mm: Option<f32>,
    /// The size in a shop assistant's words: `t-shirt, men's L (chest 104 cm)`.
    pub size_words: String,
    /// The measures fused from the shopper's turn (contract 3's `from_turn`; absent from
    /// older documents).
    pub from_turn: Vec<String>,
}

/// A pipeline process's counters (`format` = [`COUNTERS_FORMAT`]). Counts are totals
/// since the process started; `*_per_s` are over the last statistics interval.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ProcessCounters {
    pub format: String,
    pub version: u32,
    /// `producer`, `processor` or `consumer`.
    pub role: String,
    pub pid: u32,
    pub started_unix_ms: u64,
    pub updated_unix_ms: u64,
    /// True in the document written as the process exits.
    pub exited: bool,
    /// Producer: frames produced; processor: frames taken; consumer: measurements taken.
    pub frames_in: u64,
    /// Producer: frames sent; processor: measurements sent; consumer: windows emitted.
    pub frames_out: u64,
    pub frames_in_per_s: f64,
    pub frames_out_per_s: f64,
    /// By cause: `stalled_reader` (producer: no credit in time, lossless),
    /// `frame_id_gap` (frames the writer sent that this reader never saw: live-mode
    /// overflow upstream), `no_room` (processor: the consumer made no room in time).
    pub drops: BTreeMap<String, u64>,
    /// By reason: the processor's reject reasons, the consumer's rejections (labels as
    /// in docs/contracts.md's reject reasons).
    pub rejects: BTreeMap<String, u64>,
    pub windows_emitted: u64,
    /// The consumer's open session (the latest started), if one is open.
    pub session: Option<u64>,
    pub last_window: Option<LastWindow>,
    /// By hop: `capture_to_measurement` (processor), `capture_to_consumer` (consumer).
    pub latency: BTreeMap<String, HopLatency>,
    /// Restarts of this process (from the launcher's supervision; `None` in what the
    /// process writes itself).
    pub restarts: Option<u32>,
    /// The process's own stage timers over its whole run, in the order it runs them:
    /// producer `loan` (of each frame's sample) and `write` (the source's write into it);
    /// processor `receive`, `filter`, `fit`, `measure`, `publish`.
    pub stages: Vec<crate::stats::StageDurations>,
    /// What `[scheduling]` applied, once every port and service of the process was open:
    /// one line per option (`SCHED_FIFO priority 10`, `mlockall (current and future
    /// mappings)`, or `refused: <notice>`); empty while not applied or with scheduling off.
    pub scheduling: Vec<String>,
    /// The consumer's contract-3 output (stdout or `--output FILE`); `None` from the
    /// producer and the processor.
    pub output: Option<OutputCounts>,
}

/// What became of the consumer's JSON lines (added in version 1, forward-compatibly).
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct OutputCounts {
    /// `stdout` or the file's path.
    pub target: String,
    /// Lines written whole.
    pub lines_written: u64,
    /// Lines whose write or open failed (a full disk, a FIFO without a reader).
    pub lines_lost: u64,
    /// Lines dropped before any write because the output took none (its writer was
    /// still blocked in a write: a pipe or FIFO nobody reads).
    pub lines_dropped: u64,
}

impl ProcessCounters {
    /// An empty document of `role` for this process, started now.
    #[must_use]
    pub fn new(role: &str) -> Self {
        Self {
            format: COUNTERS_FORMAT.to_owned(),
            version: STATUS_DOC_VERSION,
            role: role.to_owned(),
            pid: std::process::id(),
            started_unix_ms: unix_ms_now(),
            ..Self::default()
        }
    }
}

/// One child of the launcher.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct ChildState {
    pub role: String,
    /// Its pid while it runs.
    pub pid: Option<u32>,
    pub up: bool,
    pub restarts: u32,
    /// How it last ended (`exit code 1`, `signal 9`), if it ended.
    pub last_exit: Option<String>,
    pub last_exit_unix_ms: Option<u64>,
}

/// The launcher's supervision facts (`format` = [`SUPERVISION_FORMAT`]).
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct Supervision {
    pub format: String,
    pub version: u32,
    pub launcher_pid: u32,
    pub started_unix_ms: u64,
    pub updated_unix_ms: u64,
    pub children: Vec<ChildState>,
}

impl Supervision {
    /// An empty document for this launcher, started now.
    #[must_use]
    pub fn new() -> Self {
        Self {
            format: SUPERVISION_FORMAT.to_owned(),
            version: STATUS_DOC_VERSION,
            launcher_pid: std::process::id(),
            started_unix_ms: unix_ms_now(),
            ..Self::default()
        }
    }
}

/// Writes `text` to `path` atomically: a temporary file beside it, then a rename, so a
/// reader sees the previous document or this one, never a part.
pub fn write_atomically(path: &Path, text: &str) -> std::io::Result<()> {
    let mut name = path.as_os_str().to_owned();
    name.push(format!(".tmp-{}", std::process::id()));
    let tmp = PathBuf::from(name);
    std::fs::write(&tmp, text)?;
    std::fs::rename(&tmp, path).inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })
}

/// Where a role's documents go: its status service and, with `--stats-json`, a file.
/// Never fails: what cannot be opened or written is logged once and skipped.
pub struct StatusWriter<S: Service> {
    role: String,
    writer: Option<HopWriter<S, StatusSample, ()>>,
    json_path: Option<PathBuf>,
    warned_service: bool,
    warned_file: bool,
}

impl<S: Service> std::fmt::Debug for StatusWriter<S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StatusWriter")
            .field("role", &self.role)
            .field("json_path", &self.json_path)
            .finish_non_exhaustive()
    }
}

impl<S: Service> StatusWriter<S> {
    /// Opens `role`'s status service on `transport`'s node (a failure is logged: the
    /// process runs on without it) and, with `json_path`, writes the documents there too.
    pub fn open(transport: &Transport<S>, role: &str, json_path: Option<PathBuf>) -> Self {
        let writer = status_hop_of(role).and_then(|hop| match transport.writer(hop, 0) {
            Ok(w) => Some(w),
            Err(e) => {
                tracing::warn!("{role}: no status service, `fitroom status` will not see it: {e}");
                None
            }
        });
        Self {
            role: role.to_owned(),
            writer,
            json_path,
            warned_service: false,
            warned_file: false,
        }
    }

    /// Publishes `doc` on the status service and writes it to the `--stats-json` file.
    pub fn publish<T: Serialize>(&mut self, doc: &T) {
        if let Some(writer) = &self.writer {
            let sent = serde_json::to_string(doc)
                .map_err(anyhow::Error::from)
                .and_then(|text| {
                    writer.write(StatusSample::default(), |sample| {
                        sample.set(&text)?;
                        Ok(Publish::Send)
                    })
                });
            if let Err(e) = sent
                && !std::mem::replace(&mut self.warned_service, true)
            {
                tracing::warn!("{}: cannot publish the status: {e:#}", self.role);
            }
        }
        if let Some(path) = &self.json_path {
            let written = serde_json::to_string_pretty(doc)
                .map_err(std::io::Error::other)
                .and_then(|text| write_atomically(path, &format!("{text}\n")));
            if let Err(e) = written
                && !std::mem::replace(&mut self.warned_file, true)
            {
                tracing::warn!("cannot write --stats-json {}: {e}", path.display());
            }
        }
    }
}

/// A process's counters document with its rates: fill [`Counters::doc`] at the
/// statistics point, then [`Counters::publish`].
#[derive(Debug)]
pub struct Counters<S: Service> {
    doc: ProcessCounters,
    out: StatusWriter<S>,
    last: Option<(Instant, u64, u64)>,
}

impl<S: Service> Counters<S> {
    /// `role`'s counters, published on its status service (and to `json_path`).
    pub fn open(transport: &Transport<S>, role: &str, json_path: Option<PathBuf>) -> Self {
        Self {
            doc: ProcessCounters::new(role),
            out: StatusWriter::open(transport, role, json_path),
            last: None,
        }
    }

    /// The document, to fill in.
    pub fn doc(&mut self) -> &mut ProcessCounters {
        &mut self.doc
    }

    /// Stamps the document (time, rates since the last call) and publishes it.
    pub fn publish(&mut self) {
        let now = Instant::now();
        if let Some((then, frames_in, frames_out)) = self.last {
            let s = now.saturating_duration_since(then).as_secs_f64();
            if s > 0.0 {
                self.doc.frames_in_per_s = self.doc.frames_in.saturating_sub(frames_in) as f64 / s;
                self.doc.frames_out_per_s =
                    self.doc.frames_out.saturating_sub(frames_out) as f64 / s;
            }
        }
        self.last = Some((now, self.doc.frames_in, self.doc.frames_out));
        self.doc.updated_unix_ms = unix_ms_now();
        self.out.publish(&self.doc);
    }

    /// The last document, marked `exited`, published and written once more.
    pub fn publish_exit(&mut self) {
        self.doc.exited = true;
        self.publish();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_counters_document_round_trips_and_reads_with_unknown_and_missing_fields() {
        let mut doc = ProcessCounters::new("processor");
        doc.frames_in = 42;
        doc.drops.insert("frame_id_gap".to_owned(), 2);
        doc.rejects.insert("no_subject_pixels".to_owned(), 3);
        doc.latency.insert(
            "capture_to_measurement".to_owned(),
            HopLatency {
                last_interval_p50_us: 800,
                run: Percentiles {
                    samples: 42,
                    p50_us: 790,
                    p99_us: 1500,
                    max_us: 2100,
                },
                ..HopLatency::default()
            },
        );
        let text = serde_json::to_string(&doc).unwrap();
        let back: ProcessCounters = serde_json::from_str(&text).unwrap();
        assert_eq!(back, doc);
        let value: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(value["format"], COUNTERS_FORMAT);
        assert_eq!(
            value["latency"]["capture_to_measurement"]["run"]["p99_us"],
            1500
        );
        // A version-1 reader ignores fields a later version adds, and defaults missing ones.
        let later: ProcessCounters =
            serde_json::from_str(r#"{"role":"consumer","frames_in":5,"new_field":[1]}"#).unwrap();
        assert_eq!((later.role.as_str(), later.frames_in), ("consumer", 5));
        assert_eq!(later.session, None);
    }

    #[test]
    fn the_stats_json_file_is_replaced_whole_and_no_temporary_file_is_left() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("processor.json");
        write_atomically(&path, "{\"old\":1}\n").unwrap();
        write_atomically(&path, "{\"new\":2}\n").unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "{\"new\":2}\n");
        let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().flatten().collect();
        assert_eq!(left.len(), 1, "a temporary file was left: {left:?}");
    }
}
