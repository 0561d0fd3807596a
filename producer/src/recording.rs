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

use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

use fitroom_shared_types::{
    CameraIntrinsics, FrameHeader, JOINT_COUNT, Joint, JointSample, RECORDING_FORMAT,
    RECORDING_VERSION,
};
use serde::{Deserialize, Serialize};

use crate::source::{FrameSource, SourceError};
use crate::truth::Truth;

/// A recording could not be written or read. Every message names the file and, for
/// `frames.jsonl`, the line.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}:{line}: {reason}")]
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
    move |source| RecordingError::Io {
        path: path.to_owned(),
        source,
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
    /// recording) and writes `camera.json`.
    pub fn create(
        dir: &Path,
        intrinsics: CameraIntrinsics,
        depth_unit_mm: f32,
        fps: u32,
    ) -> Result<Self, RecordingError> {
        let camera_path = dir.join("camera.json");
        if camera_path.exists() {
            return Err(invalid(
                &camera_path,
                0,
                "already exists: will not overwrite a recording",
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

fn parse_camera(path: &Path) -> Result<CameraInfo, RecordingError> {
    let text = std::fs::read_to_string(path).map_err(io_error(path))?;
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
    if !intrinsics.is_valid() {
        return Err(invalid(
            path,
            1,
            format!("unusable intrinsics {intrinsics:?}"),
        ));
    }
    if !(camera.depth_unit_mm.is_finite() && camera.depth_unit_mm > 0.0) {
        return Err(invalid(
            path,
            1,
            format!(
                "depth_unit_mm must be positive, not {}",
                camera.depth_unit_mm
            ),
        ));
    }
    if !(camera.fps.is_finite() && camera.fps > 0.0) {
        return Err(invalid(
            path,
            1,
            format!("fps must be positive, not {}", camera.fps),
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
    Ok(FrameEntry {
        index: frame.index,
        timestamp_us: frame.timestamp_us,
        depth_path: dir.join(&frame.depth),
        labels_path: dir.join(&frame.labels),
        subject: frame.subject,
        joints,
        line,
    })
}

/// Opens a PNG and checks it is grayscale with `bit_depth` and the camera's size.
fn open_png(
    path: &Path,
    frames: &Path,
    line: usize,
    bit_depth: png::BitDepth,
    k: &CameraIntrinsics,
) -> Result<png::Reader<BufReader<File>>, RecordingError> {
    let image_error = |reason: String| RecordingError::Image {
        path: path.to_owned(),
        frames: frames.to_owned(),
        line,
        reason,
    };
    let file = File::open(path).map_err(|e| image_error(format!("cannot open PNG: {e}")))?;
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

impl RecordingReader {
    /// Opens the recording in `dir` and validates it completely (see the module docs).
    pub fn open(dir: &Path) -> Result<Self, RecordingError> {
        let camera = parse_camera(&dir.join("camera.json"))?;
        let frames_path = dir.join("frames.jsonl");
        let file = File::open(&frames_path).map_err(io_error(&frames_path))?;
        let mut frames: Vec<FrameEntry> = Vec::new();
        for (i, text) in BufReader::new(file).lines().enumerate() {
            let line = i + 1;
            let text = text.map_err(io_error(&frames_path))?;
            if text.trim().is_empty() {
                continue;
            }
            let entry = parse_frame_line(dir, &frames_path, line, &text)?;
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
            open_png(
                &entry.depth_path,
                &frames_path,
                line,
                png::BitDepth::Sixteen,
                &camera.intrinsics,
            )?;
            open_png(
                &entry.labels_path,
                &frames_path,
                line,
                png::BitDepth::Eight,
                &camera.intrinsics,
            )?;
            frames.push(entry);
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

    /// The `frames.jsonl` entry of frame `i` (0-based position in the file).
    #[must_use]
    pub fn frame(&self, i: usize) -> Option<&FrameEntry> {
        self.frames.get(i)
    }

    /// `truth.json`, if the recording has one.
    pub fn truth(&self) -> Result<Option<Truth>, RecordingError> {
        let path = self.dir.join("truth.json");
        if !path.exists() {
            return Ok(None);
        }
        let text = std::fs::read_to_string(&path).map_err(io_error(&path))?;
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
        let decode_error = |path: &Path, e: png::DecodingError| RecordingError::Image {
            path: path.to_owned(),
            frames: self.frames_path.clone(),
            line: entry.line,
            reason: format!("cannot decode PNG: {e}"),
        };
        let mut reader = open_png(
            &entry.depth_path,
            &self.frames_path,
            entry.line,
            png::BitDepth::Sixteen,
            &k,
        )?;
        self.scratch.resize(2 * k.pixel_count(), 0);
        reader
            .next_frame(&mut self.scratch)
            .map_err(|e| decode_error(&entry.depth_path, e))?;
        for (d, be) in depth.iter_mut().zip(self.scratch.chunks_exact(2)) {
            *d = u16::from_be_bytes([be[0], be[1]]);
        }
        let mut reader = open_png(
            &entry.labels_path,
            &self.frames_path,
            entry.line,
            png::BitDepth::Eight,
            &k,
        )?;
        reader
            .next_frame(labels)
            .map_err(|e| decode_error(&entry.labels_path, e))?;
        Ok(entry)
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
        header.intrinsics = camera.intrinsics;
        header.depth_unit_mm = camera.depth_unit_mm;
        self.next += 1;
        Ok(true)
    }
}
