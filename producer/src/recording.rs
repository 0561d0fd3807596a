//! Contract 2: the on-disk recording (version 1) that real kiosks and the synthetic
//! sensor write and `fitroom replay` reads.
//!
//! ```text
//! camera.json   format, version, width, height, fx, fy, cx, cy, depth_unit_mm, fps
//! frames.jsonl  one frame a line: index, timestamp_us, depth, labels, subject, joints[15]
//! depth/*.png   16-bit grayscale, value × depth_unit_mm = depth in mm, 0 = no reading
//! labels/*.png  8-bit grayscale user map
//! truth.json    optional ground truth
//! ```
//!
//! [`RecordingReader::open`] validates `camera.json`, every line of `frames.jsonl` and
//! every PNG's header up front, so a replay fails before it starts, with an error naming
//! the file and line; it never panics on bad input. Unknown keys are ignored. Depth stays
//! in recording units; `depth_unit_mm` travels in the [`FrameHeader`].
//!
//! What the reader accepts is bounded before anything is read or sized:
//!
//! - every file it opens must be a regular file (checked before opening: a FIFO or a
//!   device is refused, never opened) within a size bound ([`MAX_CAMERA_JSON_BYTES`],
//!   [`MAX_FRAMES_JSONL_BYTES`] with lines of at most [`MAX_FRAME_LINE_BYTES`],
//!   [`MAX_PNG_BYTES`], [`MAX_TRUTH_JSON_BYTES`]), and reads stop at the bound;
//! - every path resolves inside the recording directory: the PNG names of
//!   `frames.jsonl` are relative, without `..`, and a symbolic link that leaves the
//!   directory is refused;
//! - `camera.json` is physically plausible ([`CameraIntrinsics::check`]: at most
//!   [`fitroom_shared_types::camera::MAX_PIXELS`] pixels, focal lengths, principal point,
//!   depth unit; fps in (0, [`MAX_RECORDING_FPS`]]);
//! - a recording has at least one frame.

use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Component, Path, PathBuf};

use fitroom_shared_types::camera::check_depth_unit_mm;
use fitroom_shared_types::config_file::{
    ReadFileError, check_regular_file, open_regular_file, read_regular_text,
};
use fitroom_shared_types::{
    CameraIntrinsics, FRAME_FLAG_FLOOR, FRAME_FLAG_GRAVITY, FloorPlane, FrameHeader, JOINT_COUNT,
    Joint, JointSample, RECORDING_FORMAT, RECORDING_VERSION,
};
use serde::{Deserialize, Serialize};

use crate::source::{FrameSource, SourceError};
use crate::truth::Truth;

/// Largest `camera.json` read, in bytes.
pub const MAX_CAMERA_JSON_BYTES: u64 = 1 << 20;
/// Largest `truth.json` read, in bytes.
pub const MAX_TRUTH_JSON_BYTES: u64 = 1 << 20;
/// Largest `frames.jsonl` read, in bytes (256 MiB: about 180,000 frames of ~1.5 KB, an
/// hour and a half at 30 fps).
pub const MAX_FRAMES_JSONL_BYTES: u64 = 256 << 20;
/// Longest line of `frames.jsonl`, in bytes (a frame's line is ~1.5 KB).
pub const MAX_FRAME_LINE_BYTES: usize = 64 << 10;
/// Largest depth or label PNG read, in bytes (a 4096×4096 16-bit image stored
/// uncompressed is 32 MiB).
pub const MAX_PNG_BYTES: u64 = 64 << 20;
/// Highest frame rate `camera.json` may claim, in frames per second.
pub const MAX_RECORDING_FPS: f64 = 1000.0;

/// A recording could not be written or read. Every message names the file and, for
/// `frames.jsonl`, the line.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// A file of the recording that is not read: not a regular file, too large, outside
    /// the recording directory, missing.
    #[error("{path}: {reason}")]
    Refused { path: PathBuf, reason: String },
    /// `frames.jsonl` lists no frame.
    #[error("{path}: no frames (a recording needs at least one)")]
    NoFrames { path: PathBuf },
    #[error("{path}: {error}")]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    /// `line` is the 1-based line of `path` at fault, or 0 for the file as a whole (then
    /// the message names no line).
    #[error("{}: {reason}", at_line(.path, *.line))]
    Invalid {
        path: PathBuf,
        line: usize,
        reason: String,
    },
    #[error("{path} (frame at {frames}:{line}): {reason}")]
    Image {
        path: PathBuf,
        frames: PathBuf,
        line: usize,
        reason: String,
    },
    #[error("recording {dir} has {count} frames, there is no frame {index}")]
    NoSuchFrame {
        dir: PathBuf,
        index: usize,
        count: usize,
    },
    #[error("buffers of {depth} depth and {labels} label pixels for a {width}×{height} recording")]
    BufferSize {
        width: u32,
        height: u32,
        depth: usize,
        labels: usize,
    },
}

impl From<RecordingError> for SourceError {
    fn from(error: RecordingError) -> Self {
        SourceError::other(error)
    }
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> RecordingError + '_ {
    move |error| RecordingError::Io {
        path: path.to_owned(),
        error,
    }
}

/// `path:line`, or only `path` when `line` is 0 (the whole file, no line).
fn at_line(path: &Path, line: usize) -> String {
    if line == 0 {
        path.display().to_string()
    } else {
        format!("{}:{line}", path.display())
    }
}

fn invalid(path: &Path, line: usize, reason: impl Into<String>) -> RecordingError {
    RecordingError::Invalid {
        path: path.to_owned(),
        line,
        reason: reason.into(),
    }
}

/// `camera.json`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
struct CameraJson<'a> {
    format: &'a str,
    version: u32,
    width: u32,
    height: u32,
    fx: f32,
    fy: f32,
    cx: f32,
    cy: f32,
    depth_unit_mm: f32,
    fps: f64,
}

/// What `camera.json` says about a recording.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraInfo {
    pub intrinsics: CameraIntrinsics,
    /// Millimetres per depth PNG unit.
    pub depth_unit_mm: f32,
    pub fps: f64,
}

#[derive(Serialize, Deserialize)]
struct JointLine {
    name: String,
    // f32 as the header holds them; a value beyond f32's range parses as infinite and
    // is rejected.
    x: f32,
    y: f32,
    z: f32,
    confidence: f32,
}

#[derive(Serialize, Deserialize)]
struct FrameLine {
    index: u64,
    timestamp_us: u64,
    depth: String,
    labels: String,
    subject: u32,
    joints: Vec<JointLine>,
    /// NiTE2's floor of this frame (optional; contract 2, version 1 readers ignore it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    floor: Option<FloorLine>,
    /// The gravity vector of an IMU, in camera coordinates (optional).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    gravity: Option<[f32; 3]>,
}

#[derive(Serialize, Deserialize)]
struct FloorLine {
    point: [f32; 3],
    normal: [f32; 3],
}

/// One validated line of `frames.jsonl`.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameEntry {
    pub index: u64,
    pub timestamp_us: u64,
    pub depth_path: PathBuf,
    pub labels_path: PathBuf,
    pub subject: u32,
    pub joints: [JointSample; JOINT_COUNT],
    /// The floor the recording carries for this frame (`floor`: point and upward normal).
    pub floor: Option<FloorPlane>,
    /// The upward unit vector, from the recording's `gravity` (which points down).
    pub up: Option<[f32; 3]>,
    /// 1-based line in `frames.jsonl`.
    pub line: usize,
}

/// Writes a recording.
#[derive(Debug)]
pub struct RecordingWriter {
    dir: PathBuf,
    intrinsics: CameraIntrinsics,
    frames_path: PathBuf,
    frames: BufWriter<File>,
    count: u64,
    scratch: Vec<u8>,
}

impl RecordingWriter {
    /// Creates the recording in `dir` (created if missing; it must not already hold a
    /// recording) and writes `camera.json`. Intrinsics, depth unit and fps that the
    /// reader would refuse are refused here, before anything is written.
    pub fn create(
        dir: &Path,
        intrinsics: CameraIntrinsics,
        depth_unit_mm: f32,
        fps: u32,
    ) -> Result<Self, RecordingError> {
        let camera_path = dir.join("camera.json");
        intrinsics
            .check()
            .map_err(|e| invalid(&camera_path, 0, format!("implausible intrinsics: {e}")))?;
        check_depth_unit_mm(depth_unit_mm).map_err(|e| invalid(&camera_path, 0, e.to_string()))?;
        if fps == 0 || f64::from(fps) > MAX_RECORDING_FPS {
            return Err(invalid(
                &camera_path,
                0,
                format!("fps must be positive and at most {MAX_RECORDING_FPS}, not {fps}"),
            ));
        }
        if camera_path.exists() {
            return Err(invalid(
                &camera_path,
                0,
                "already exists: will not overwrite a recording (choose another --out \
                 directory, or remove this one first)",
            ));
        }
        for sub in ["depth", "labels"] {
            let p = dir.join(sub);
            std::fs::create_dir_all(&p).map_err(io_error(&p))?;
        }
        let camera = CameraJson {
            format: RECORDING_FORMAT,
            version: RECORDING_VERSION,
            width: intrinsics.width,
            height: intrinsics.height,
            fx: intrinsics.fx,
            fy: intrinsics.fy,
            cx: intrinsics.cx,
            cy: intrinsics.cy,
            depth_unit_mm,
            fps: f64::from(fps),
        };
        let mut text = serde_json::to_string_pretty(&camera)
            .map_err(|e| invalid(&camera_path, 0, e.to_string()))?;
        text.push('\n');
        std::fs::write(&camera_path, text).map_err(io_error(&camera_path))?;
        let frames_path = dir.join("frames.jsonl");
        let file = File::create(&frames_path).map_err(io_error(&frames_path))?;
        Ok(Self {
            dir: dir.to_owned(),
            intrinsics,
            frames_path,
            frames: BufWriter::new(file),
            count: 0,
            scratch: Vec::new(),
        })
    }

    /// Appends one frame: its PNGs and its `frames.jsonl` line.
    pub fn write_frame(
        &mut self,
        header: &FrameHeader,
        depth: &[u16],
        labels: &[u8],
    ) -> Result<(), RecordingError> {
        let k = self.intrinsics;
        if depth.len() != k.pixel_count() || labels.len() != k.pixel_count() {
            return Err(RecordingError::BufferSize {
                width: k.width,
                height: k.height,
                depth: depth.len(),
                labels: labels.len(),
            });
        }
        let depth_name = format!("depth/{:06}.png", self.count);
        let labels_name = format!("labels/{:06}.png", self.count);
        self.scratch.clear();
        self.scratch
            .extend(depth.iter().flat_map(|d| d.to_be_bytes()));
        write_png(
            &self.dir.join(&depth_name),
            k.width,
            k.height,
            png::BitDepth::Sixteen,
            &self.scratch,
        )?;
        write_png(
            &self.dir.join(&labels_name),
            k.width,
            k.height,
            png::BitDepth::Eight,
            labels,
        )?;
        let line = FrameLine {
            index: self.count,
            timestamp_us: header.timestamp_us,
            depth: depth_name,
            labels: labels_name,
            subject: header.subject,
            joints: Joint::ALL
                .iter()
                .map(|j| {
                    let s = header.joints[j.index()];
                    JointLine {
                        name: j.name().to_owned(),
                        x: s.position_mm[0],
                        y: s.position_mm[1],
                        z: s.position_mm[2],
                        confidence: s.confidence,
                    }
                })
                .collect(),
            floor: header.reported_floor().map(|f| FloorLine {
                point: f.point_mm,
                normal: f.normal,
            }),
            gravity: header.reported_up().map(|up| up.map(|c| -c)),
        };
        let text = serde_json::to_string(&line)
            .map_err(|e| invalid(&self.frames_path, 0, e.to_string()))?;
        writeln!(self.frames, "{text}").map_err(io_error(&self.frames_path))?;
        self.count += 1;
        Ok(())
    }

    /// Writes `truth.json`.
    pub fn write_truth(&self, truth: &Truth) -> Result<(), RecordingError> {
        let path = self.dir.join("truth.json");
        let mut text =
            serde_json::to_string_pretty(truth).map_err(|e| invalid(&path, 0, e.to_string()))?;
        text.push('\n');
        std::fs::write(&path, text).map_err(io_error(&path))
    }

    /// Frames written so far.
    #[must_use]
    pub fn frame_count(&self) -> u64 {
        self.count
    }

    /// Flushes `frames.jsonl`; returns the number of frames.
    pub fn finish(mut self) -> Result<u64, RecordingError> {
        self.frames.flush().map_err(io_error(&self.frames_path))?;
        Ok(self.count)
    }
}

fn write_png(
    path: &Path,
    width: u32,
    height: u32,
    depth: png::BitDepth,
    data: &[u8],
) -> Result<(), RecordingError> {
    let file = File::create(path).map_err(io_error(path))?;
    let mut encoder = png::Encoder::new(BufWriter::new(file), width, height);
    encoder.set_color(png::ColorType::Grayscale);
    encoder.set_depth(depth);
    // Default compression costs ~54 ms per VGA frame; Fast ~1.6 ms.
    encoder.set_compression(png::Compression::Fast);
    let png_error = |e: png::EncodingError| invalid(path, 0, format!("cannot encode PNG: {e}"));
    let mut writer = encoder.write_header().map_err(png_error)?;
    writer.write_image_data(data).map_err(png_error)?;
    writer.finish().map_err(png_error)
}

/// Reads and validates a recording.
#[derive(Debug)]
pub struct RecordingReader {
    dir: PathBuf,
    frames_path: PathBuf,
    camera: CameraInfo,
    frames: Vec<FrameEntry>,
    next: usize,
    scratch: Vec<u8>,
}

/// What a recording holds that decides whether a replay can produce parameters (see
/// [`RecordingReader::survey`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RecordingSurvey {
    pub frames: usize,
    pub first_timestamp_us: u64,
    pub last_timestamp_us: u64,
    /// Frames whose `timestamp_us` equals the previous frame's (the pipeline rejects
    /// them as out of order).
    pub repeated_timestamps: usize,
    /// Largest step between consecutive timestamps, in µs.
    pub largest_step_us: u64,
    /// Frames that track a subject (`subject` ≠ 0).
    pub frames_with_subject: usize,
    /// Of those, frames whose label image has at least one pixel of that subject.
    pub frames_with_subject_pixels: usize,
}

/// Checks that `path` (as named, symbolic links followed) is a regular file of at most
/// `limit` bytes and resolves inside `root` (canonical); returns the resolved path, or
/// the problem (without the path).
fn resolve_inside(root: &Path, path: &Path, limit: u64) -> Result<PathBuf, String> {
    check_regular_file(path, limit).map_err(|e| e.problem())?;
    let target = std::fs::canonicalize(path).map_err(|e| e.to_string())?;
    if !target.starts_with(root) {
        return Err(format!(
            "resolves to {}, outside the recording {}",
            target.display(),
            root.display()
        ));
    }
    Ok(target)
}

/// [`resolve_inside`] for one of the recording's own files (`camera.json`, ...).
fn own_file(root: &Path, path: &Path, limit: u64) -> Result<PathBuf, RecordingError> {
    resolve_inside(root, path, limit).map_err(|reason| RecordingError::Refused {
        path: path.to_owned(),
        reason,
    })
}

fn refused(path: &Path) -> impl FnOnce(ReadFileError) -> RecordingError + '_ {
    move |e| RecordingError::Refused {
        path: path.to_owned(),
        reason: e.problem(),
    }
}

fn parse_camera(root: &Path, path: &Path) -> Result<CameraInfo, RecordingError> {
    let target = own_file(root, path, MAX_CAMERA_JSON_BYTES)?;
    let text = read_regular_text(&target, MAX_CAMERA_JSON_BYTES).map_err(refused(path))?;
    let camera: CameraJson = serde_json::from_str(&text)
        .map_err(|e| invalid(path, e.line(), format!("malformed camera.json: {e}")))?;
    if camera.format != RECORDING_FORMAT {
        return Err(invalid(
            path,
            1,
            format!(
                "format is `{}`, expected `{RECORDING_FORMAT}`",
                camera.format
            ),
        ));
    }
    if camera.version != RECORDING_VERSION {
        return Err(invalid(
            path,
            1,
            format!(
                "unknown version {} (this reader knows version {RECORDING_VERSION})",
                camera.version
            ),
        ));
    }
    let intrinsics = CameraIntrinsics {
        width: camera.width,
        height: camera.height,
        fx: camera.fx,
        fy: camera.fy,
        cx: camera.cx,
        cy: camera.cy,
    };
    // Before anything (the frames hop, the buffers) is sized from them.
    intrinsics
        .check()
        .map_err(|e| invalid(path, 1, format!("implausible intrinsics: {e}")))?;
    check_depth_unit_mm(camera.depth_unit_mm).map_err(|e| invalid(path, 1, e.to_string()))?;
    if !(camera.fps.is_finite() && camera.fps > 0.0 && camera.fps <= MAX_RECORDING_FPS) {
        return Err(invalid(
            path,
            1,
            format!(
                "fps must be positive and at most {MAX_RECORDING_FPS}, not {}",
                camera.fps
            ),
        ));
    }
    Ok(CameraInfo {
        intrinsics,
        depth_unit_mm: camera.depth_unit_mm,
        fps: camera.fps,
    })
}

fn finite_f32(path: &Path, line: usize, what: &str, v: f32) -> Result<f32, RecordingError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(invalid(
            path,
            line,
            format!("{what} is not a finite number ({v})"),
        ))
    }
}

/// Checks that an image name of `frames.jsonl` is a relative path without `..`.
fn relative_name(path: &Path, line: usize, key: &str, name: &str) -> Result<(), RecordingError> {
    if name.is_empty() {
        return Err(invalid(path, line, format!("`{key}` is empty")));
    }
    for component in Path::new(name).components() {
        match component {
            Component::Normal(_) | Component::CurDir => {}
            Component::ParentDir => {
                return Err(invalid(
                    path,
                    line,
                    format!(
                        "`{key}` {name:?} has a `..` component (paths stay inside the recording)"
                    ),
                ));
            }
            Component::RootDir | Component::Prefix(_) => {
                return Err(invalid(
                    path,
                    line,
                    format!("`{key}` {name:?} is absolute (paths are relative to the recording)"),
                ));
            }
        }
    }
    Ok(())
}

fn parse_frame_line(
    dir: &Path,
    path: &Path,
    line: usize,
    text: &str,
) -> Result<FrameEntry, RecordingError> {
    let frame: FrameLine = serde_json::from_str(text)
        .map_err(|e| invalid(path, line, format!("malformed frame: {e}")))?;
    if frame.joints.len() != JOINT_COUNT {
        return Err(invalid(
            path,
            line,
            format!(
                "{} joints, expected the {JOINT_COUNT} of contract 1",
                frame.joints.len()
            ),
        ));
    }
    let mut joints = [JointSample::default(); JOINT_COUNT];
    for (expected, (sample, j)) in Joint::ALL.iter().zip(joints.iter_mut().zip(&frame.joints)) {
        if j.name != expected.name() {
            return Err(invalid(
                path,
                line,
                format!(
                    "joint {} is `{}`, expected `{expected}` (contract-1 order)",
                    expected.index(),
                    j.name
                ),
            ));
        }
        let what = |axis: &str| format!("joint `{expected}` {axis}");
        sample.position_mm = [
            finite_f32(path, line, &what("x"), j.x)?,
            finite_f32(path, line, &what("y"), j.y)?,
            finite_f32(path, line, &what("z"), j.z)?,
        ];
        let confidence = finite_f32(path, line, &what("confidence"), j.confidence)?;
        if !(0.0..=1.0).contains(&confidence) {
            return Err(invalid(
                path,
                line,
                format!("{} {confidence} is outside [0, 1]", what("confidence")),
            ));
        }
        sample.confidence = confidence;
    }
    if frame.subject > u32::from(u8::MAX) {
        return Err(invalid(
            path,
            line,
            format!("subject {} does not fit an 8-bit label", frame.subject),
        ));
    }
    relative_name(path, line, "depth", &frame.depth)?;
    relative_name(path, line, "labels", &frame.labels)?;
    let floor = match &frame.floor {
        None => None,
        Some(f) => Some(FloorPlane::new(f.point, f.normal).ok_or_else(|| {
            invalid(
                path,
                line,
                format!(
                    "floor {:?} / {:?} is not a plane (non-finite, or a zero normal)",
                    f.point, f.normal
                ),
            )
        })?),
    };
    let up = match frame.gravity {
        None => None,
        Some(g) => Some(
            FloorPlane::new([0.0; 3], g.map(|c| -c))
                .ok_or_else(|| {
                    invalid(
                        path,
                        line,
                        format!("gravity {g:?} is not a direction (non-finite or zero)"),
                    )
                })?
                .normal,
        ),
    };
    Ok(FrameEntry {
        floor,
        up,
        index: frame.index,
        timestamp_us: frame.timestamp_us,
        depth_path: dir.join(&frame.depth),
        labels_path: dir.join(&frame.labels),
        subject: frame.subject,
        joints,
        line,
    })
}

/// A file that reads as ended after `limit` bytes, and seeks (the PNG decoder needs it).
#[derive(Debug)]
struct BoundedFile {
    file: File,
    position: u64,
    limit: u64,
}

impl Read for BoundedFile {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let left = self.limit.saturating_sub(self.position);
        let n = usize::try_from(left).unwrap_or(usize::MAX).min(buf.len());
        if n == 0 {
            return Ok(0);
        }
        let read = self.file.read(&mut buf[..n])?;
        self.position += read as u64;
        Ok(read)
    }
}

impl Seek for BoundedFile {
    fn seek(&mut self, to: SeekFrom) -> std::io::Result<u64> {
        self.position = self.file.seek(to)?;
        Ok(self.position)
    }
}

/// Opens a PNG (a regular file of at most [`MAX_PNG_BYTES`]) and checks it is grayscale
/// with `bit_depth` and the camera's size.
fn open_png(
    path: &Path,
    frames: &Path,
    line: usize,
    bit_depth: png::BitDepth,
    k: &CameraIntrinsics,
) -> Result<png::Reader<BufReader<BoundedFile>>, RecordingError> {
    let image_error = |reason: String| RecordingError::Image {
        path: path.to_owned(),
        frames: frames.to_owned(),
        line,
        reason,
    };
    let file = open_regular_file(path, MAX_PNG_BYTES)
        .map_err(|e| image_error(format!("cannot open PNG: {}", e.problem())))?;
    let file = BoundedFile {
        file,
        position: 0,
        limit: MAX_PNG_BYTES,
    };
    let mut decoder = png::Decoder::new(BufReader::new(file));
    decoder.set_transformations(png::Transformations::IDENTITY);
    let reader = decoder
        .read_info()
        .map_err(|e| image_error(format!("not a readable PNG: {e}")))?;
    let info = reader.info();
    if info.color_type != png::ColorType::Grayscale || info.bit_depth != bit_depth {
        return Err(image_error(format!(
            "{:?} with {}-bit samples, expected grayscale with {}-bit samples",
            info.color_type, info.bit_depth as u8, bit_depth as u8
        )));
    }
    if (info.width, info.height) != (k.width, k.height) {
        return Err(image_error(format!(
            "image is {}×{}, camera.json says {}×{}",
            info.width, info.height, k.width, k.height
        )));
    }
    Ok(reader)
}

/// Resolves an image of a frame inside the recording, checks its header, and returns
/// the resolved path.
fn check_image(
    root: &Path,
    path: &Path,
    frames: &Path,
    line: usize,
    bit_depth: png::BitDepth,
    k: &CameraIntrinsics,
) -> Result<PathBuf, RecordingError> {
    let target =
        resolve_inside(root, path, MAX_PNG_BYTES).map_err(|reason| RecordingError::Image {
            path: path.to_owned(),
            frames: frames.to_owned(),
            line,
            reason,
        })?;
    open_png(&target, frames, line, bit_depth, k)?;
    Ok(target)
}

/// Reads the next line of `frames.jsonl` into `buf` (without its line end), at most
/// [`MAX_FRAME_LINE_BYTES`]; `Ok(false)` at the end of the file.
fn next_line(
    reader: &mut impl BufRead,
    buf: &mut Vec<u8>,
    path: &Path,
    line: usize,
) -> Result<bool, RecordingError> {
    buf.clear();
    let limit = MAX_FRAME_LINE_BYTES as u64 + 1;
    let n = reader
        .take(limit)
        .read_until(b'\n', buf)
        .map_err(io_error(path))?;
    if n == 0 {
        return Ok(false);
    }
    if buf.last() == Some(&b'\n') {
        buf.pop();
        if buf.last() == Some(&b'\r') {
            buf.pop();
        }
    }
    if buf.len() > MAX_FRAME_LINE_BYTES {
        return Err(invalid(
            path,
            line,
            format!("line longer than {MAX_FRAME_LINE_BYTES} bytes"),
        ));
    }
    Ok(true)
}

/// Decodes one PNG of a frame into `out` (its bytes as stored: 16-bit samples big-endian).
fn decode_png(
    path: &Path,
    frames: &Path,
    line: usize,
    bit_depth: png::BitDepth,
    k: &CameraIntrinsics,
    out: &mut [u8],
) -> Result<(), RecordingError> {
    let mut reader = open_png(path, frames, line, bit_depth, k)?;
    reader
        .next_frame(out)
        .map_err(|e| RecordingError::Image {
            path: path.to_owned(),
            frames: frames.to_owned(),
            line,
            reason: format!("cannot decode PNG: {e}"),
        })
        .map(|_| ())
}

impl RecordingReader {
    /// Opens the recording in `dir` and validates it completely (see the module docs).
    pub fn open(dir: &Path) -> Result<Self, RecordingError> {
        let root = std::fs::canonicalize(dir).map_err(io_error(dir))?;
        if !root.is_dir() {
            return Err(RecordingError::Refused {
                path: dir.to_owned(),
                reason: "not a directory".to_owned(),
            });
        }
        let camera = parse_camera(&root, &dir.join("camera.json"))?;
        let frames_path = dir.join("frames.jsonl");
        let target = own_file(&root, &frames_path, MAX_FRAMES_JSONL_BYTES)?;
        let file =
            open_regular_file(&target, MAX_FRAMES_JSONL_BYTES).map_err(refused(&frames_path))?;
        let mut reader = BufReader::new(file.take(MAX_FRAMES_JSONL_BYTES + 1));
        let mut frames: Vec<FrameEntry> = Vec::new();
        let mut buf = Vec::new();
        let mut line = 0;
        let mut bytes = 0_u64;
        loop {
            line += 1;
            if !next_line(&mut reader, &mut buf, &frames_path, line)? {
                break;
            }
            bytes += buf.len() as u64 + 1;
            if bytes > MAX_FRAMES_JSONL_BYTES {
                return Err(RecordingError::Refused {
                    path: frames_path,
                    reason: format!("more than the {MAX_FRAMES_JSONL_BYTES} bytes accepted"),
                });
            }
            let Ok(text) = std::str::from_utf8(&buf) else {
                return Err(invalid(&frames_path, line, "not UTF-8 text"));
            };
            if text.trim().is_empty() {
                continue;
            }
            let mut entry = parse_frame_line(dir, &frames_path, line, text)?;
            if let Some(previous) = frames.last() {
                if entry.index <= previous.index {
                    return Err(invalid(
                        &frames_path,
                        line,
                        format!("index {} does not follow {}", entry.index, previous.index),
                    ));
                }
                if entry.timestamp_us < previous.timestamp_us {
                    return Err(invalid(
                        &frames_path,
                        line,
                        "timestamp_us goes back in time",
                    ));
                }
            }
            entry.depth_path = check_image(
                &root,
                &entry.depth_path,
                &frames_path,
                line,
                png::BitDepth::Sixteen,
                &camera.intrinsics,
            )?;
            entry.labels_path = check_image(
                &root,
                &entry.labels_path,
                &frames_path,
                line,
                png::BitDepth::Eight,
                &camera.intrinsics,
            )?;
            frames.push(entry);
        }
        if frames.is_empty() {
            return Err(RecordingError::NoFrames { path: frames_path });
        }
        Ok(Self {
            dir: dir.to_owned(),
            frames_path,
            camera,
            frames,
            next: 0,
            scratch: Vec::new(),
        })
    }

    #[must_use]
    pub fn camera(&self) -> &CameraInfo {
        &self.camera
    }

    #[must_use]
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// The `frames.jsonl` entry of frame `i` (0-based position in the file). Its image
    /// paths are resolved (canonical, inside the recording).
    #[must_use]
    pub fn frame(&self, i: usize) -> Option<&FrameEntry> {
        self.frames.get(i)
    }

    /// `truth.json`, if the recording has one.
    pub fn truth(&self) -> Result<Option<Truth>, RecordingError> {
        let path = self.dir.join("truth.json");
        match std::fs::symlink_metadata(&path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(io_error(&path)(e)),
            Ok(_) => {}
        }
        let root = std::fs::canonicalize(&self.dir).map_err(io_error(&self.dir))?;
        let target = own_file(&root, &path, MAX_TRUTH_JSON_BYTES)?;
        let text = read_regular_text(&target, MAX_TRUTH_JSON_BYTES).map_err(refused(&path))?;
        serde_json::from_str(&text)
            .map(Some)
            .map_err(|e| invalid(&path, e.line(), format!("malformed truth.json: {e}")))
    }

    /// Decodes frame `i` into `depth` (recording units) and `labels`, each exactly one
    /// image in size.
    pub fn read_frame(
        &mut self,
        i: usize,
        depth: &mut [u16],
        labels: &mut [u8],
    ) -> Result<&FrameEntry, RecordingError> {
        let k = self.camera.intrinsics;
        if depth.len() != k.pixel_count() || labels.len() != k.pixel_count() {
            return Err(RecordingError::BufferSize {
                width: k.width,
                height: k.height,
                depth: depth.len(),
                labels: labels.len(),
            });
        }
        let Some(entry) = self.frames.get(i) else {
            return Err(RecordingError::NoSuchFrame {
                dir: self.dir.clone(),
                index: i,
                count: self.frames.len(),
            });
        };
        self.scratch.resize(2 * k.pixel_count(), 0);
        decode_png(
            &entry.depth_path,
            &self.frames_path,
            entry.line,
            png::BitDepth::Sixteen,
            &k,
            &mut self.scratch,
        )?;
        for (d, be) in depth.iter_mut().zip(self.scratch.chunks_exact(2)) {
            *d = u16::from_be_bytes([be[0], be[1]]);
        }
        decode_png(
            &entry.labels_path,
            &self.frames_path,
            entry.line,
            png::BitDepth::Eight,
            &k,
            labels,
        )?;
        Ok(entry)
    }

    /// Timestamps and subjects of the whole recording: what decides whether a replay
    /// can produce parameters (the label images of frames with a subject are decoded).
    pub fn survey(&mut self) -> Result<RecordingSurvey, RecordingError> {
        let k = self.camera.intrinsics;
        let mut labels = vec![0_u8; k.pixel_count()];
        let mut survey = RecordingSurvey {
            frames: self.frames.len(),
            first_timestamp_us: self.frames.first().map_or(0, |f| f.timestamp_us),
            last_timestamp_us: self.frames.last().map_or(0, |f| f.timestamp_us),
            ..RecordingSurvey::default()
        };
        for (i, entry) in self.frames.iter().enumerate() {
            if i > 0 {
                let step = entry
                    .timestamp_us
                    .saturating_sub(self.frames[i - 1].timestamp_us);
                survey.largest_step_us = survey.largest_step_us.max(step);
                if step == 0 {
                    survey.repeated_timestamps += 1;
                }
            }
            if entry.subject == 0 {
                continue;
            }
            survey.frames_with_subject += 1;
            decode_png(
                &entry.labels_path,
                &self.frames_path,
                entry.line,
                png::BitDepth::Eight,
                &k,
                &mut labels,
            )?;
            // `subject` fits a label: the reader checked it.
            let label = u8::try_from(entry.subject).unwrap_or(0);
            if labels.contains(&label) {
                survey.frames_with_subject_pixels += 1;
            }
        }
        Ok(survey)
    }
}

impl FrameSource for RecordingReader {
    fn intrinsics(&self) -> CameraIntrinsics {
        self.camera.intrinsics
    }

    fn frame_period_us(&self) -> u64 {
        (1e6 / self.camera.fps).round() as u64
    }

    fn next_frame(
        &mut self,
        header: &mut FrameHeader,
        depth: &mut [u16],
        labels: &mut [u8],
    ) -> Result<bool, SourceError> {
        if self.next >= self.frames.len() {
            return Ok(false);
        }
        let camera = self.camera;
        let entry = self.read_frame(self.next, depth, labels)?;
        header.timestamp_us = entry.timestamp_us;
        header.subject = entry.subject;
        header.joints = entry.joints;
        header.flags &= !(FRAME_FLAG_FLOOR | FRAME_FLAG_GRAVITY);
        header.floor = FloorPlane::default();
        if let Some(floor) = entry.floor {
            header.floor = floor;
            header.flags |= FRAME_FLAG_FLOOR;
        } else if let Some(up) = entry.up {
            header.floor = FloorPlane {
                point_mm: [f32::NAN; 3],
                normal: up,
            };
            header.flags |= FRAME_FLAG_GRAVITY;
        }
        header.intrinsics = camera.intrinsics;
        header.depth_unit_mm = camera.depth_unit_mm;
        self.next += 1;
        Ok(true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_error_about_a_whole_file_cites_no_line_zero() {
        let whole = invalid(Path::new("rec/truth.json"), 0, "malformed").to_string();
        assert_eq!(whole, "rec/truth.json: malformed");
        let line = invalid(Path::new("rec/frames.jsonl"), 3, "bad").to_string();
        assert_eq!(line, "rec/frames.jsonl:3: bad");
    }
}
