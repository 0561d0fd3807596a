//! Contract 2's reader and writer: a written recording reads back exactly and its PNGs
//! open in ordinary image tools; and the reader rejects every kind of malformed
//! recording with an error naming file and line. (`fitroom record`, which writes the
//! synthetic sensor as a recording, is tested in the launcher's `tests/record.rs`.)

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use bytemuck::Zeroable;
use fitroom_producer::recording::{RecordingError, RecordingReader, RecordingWriter};
use fitroom_producer::source::{FrameSource, SourceError};
use fitroom_shared_types::{CameraIntrinsics, FrameHeader, JOINT_COUNT, JointSample};

// ---- malformed recordings -------------------------------------------------------

const K: CameraIntrinsics = CameraIntrinsics {
    width: 8,
    height: 6,
    fx: 10.0,
    fy: 10.0,
    cx: 3.5,
    cy: 2.5,
};

/// A valid two-frame 8×6 recording.
fn small_recording(dir: &Path) {
    let mut w = RecordingWriter::create(dir, K, 1.0, 30).unwrap();
    let mut header = FrameHeader::zeroed();
    header.subject = 1;
    header.joints = [JointSample {
        position_mm: [1.0, 2.0, 3000.0],
        confidence: 1.0,
    }; JOINT_COUNT];
    let depth: Vec<u16> = (0..48).map(|i| 2000 + i).collect();
    let labels: Vec<u8> = (0..48).map(|i| u8::from(i % 3 == 0)).collect();
    for t in 0..2 {
        header.timestamp_us = t * 33_333;
        w.write_frame(&header, &depth, &labels).unwrap();
    }
    w.finish().unwrap();
}

fn open_err(dir: &Path) -> String {
    match RecordingReader::open(dir) {
        Ok(_) => panic!("{} was accepted", dir.display()),
        Err(e) => e.to_string(),
    }
}

fn edit(path: &Path, f: impl FnOnce(String) -> String) {
    let text = std::fs::read_to_string(path).unwrap();
    std::fs::write(path, f(text)).unwrap();
}

fn edit_line(dir: &Path, line: usize, f: impl FnOnce(&str) -> String) {
    edit(&dir.join("frames.jsonl"), |text| {
        let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
        lines[line - 1] = f(&lines[line - 1]);
        lines.join("\n") + "\n"
    });
}

fn write_gray_png(path: &Path, width: u32, height: u32, depth: png::BitDepth) {
    let file = std::fs::File::create(path).unwrap();
    let mut e = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    e.set_color(png::ColorType::Grayscale);
    e.set_depth(depth);
    let bytes = (width * height) as usize
        * if depth == png::BitDepth::Sixteen {
            2
        } else {
            1
        };
    let mut w = e.write_header().unwrap();
    w.write_image_data(&vec![0u8; bytes]).unwrap();
    w.finish().unwrap();
}

/// A fixture recording, edited by `edit`, must be rejected with an error naming each of
/// `needles` (the file, line or field at fault).
fn rejected_with(edit: impl FnOnce(&Path), needles: &[&str]) {
    let (_tmp, dir) = fixture();
    edit(&dir);
    let e = open_err(&dir);
    for needle in needles {
        assert!(e.contains(needle), "expected {needle:?} in: {e}");
    }
}

fn fixture() -> (tempfile::TempDir, PathBuf) {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("rec");
    small_recording(&dir);
    (tmp, dir)
}

#[test]
fn written_pngs_open_in_image_tools_as_the_reader_decodes_them() {
    let (_tmp, dir) = fixture();
    let mut reader = RecordingReader::open(&dir).unwrap();
    assert_eq!(reader.len(), 2);
    let (mut depth, mut labels) = (vec![0u16; 48], vec![0u8; 48]);
    reader.read_frame(0, &mut depth, &mut labels).unwrap();
    // Ordinary image tools read the PNGs as 16-bit and 8-bit grayscale, with the values
    // the reader decodes.
    let d = image::open(dir.join("depth/000000.png")).unwrap();
    assert!(matches!(d, image::DynamicImage::ImageLuma16(_)));
    assert_eq!(d.into_luma16().as_raw(), &depth);
    let l = image::open(dir.join("labels/000000.png")).unwrap();
    assert!(matches!(l, image::DynamicImage::ImageLuma8(_)));
    assert_eq!(l.into_luma8().as_raw(), &labels);
}

#[test]
fn the_reader_replays_as_a_frame_source_and_its_errors_keep_file_and_line() {
    let (_tmp, dir) = fixture();
    let mut reader = RecordingReader::open(&dir).unwrap();
    assert_eq!(reader.intrinsics(), K);
    assert_eq!(reader.frame_period_us(), 33_333);
    let mut header = FrameHeader::zeroed();
    let (mut depth, mut labels) = (vec![0u16; 48], vec![0u8; 48]);
    assert!(
        reader
            .next_frame(&mut header, &mut depth, &mut labels)
            .unwrap()
    );
    assert_eq!((header.subject, header.timestamp_us), (1, 0));
    assert_eq!(header.joints[0].position_mm, [1.0, 2.0, 3000.0]);
    assert_eq!(header.intrinsics, K);
    assert_eq!(header.depth_unit_mm, 1.0);
    std::fs::write(dir.join("labels/000001.png"), b"\x89PNG\r\n\x1a\nbroken").unwrap();
    let err = reader
        .next_frame(&mut header, &mut depth, &mut labels)
        .unwrap_err();
    let e = err.to_string();
    assert!(
        e.contains("labels/000001.png") && e.contains("frames.jsonl:2"),
        "{e}"
    );
    let SourceError::Other(inner) = &err else {
        panic!("{err:?}")
    };
    assert!(matches!(
        inner.downcast_ref::<RecordingError>(),
        Some(RecordingError::Image { line: 2, .. })
    ));
}

#[test]
fn accepts_a_valid_recording_and_ignores_unknown_keys() {
    let (_tmp, dir) = fixture();
    edit(&dir.join("camera.json"), |t| {
        t.replacen('{', "{\"vendor\": \"x\", ", 1)
    });
    edit_line(&dir, 1, |l| l.replacen('{', "{\"exposure\": 3, ", 1));
    let mut reader = RecordingReader::open(&dir).unwrap();
    assert_eq!(reader.len(), 2);
    let (mut depth, mut labels) = (vec![0u16; 48], vec![0u8; 48]);
    let entry = reader.read_frame(1, &mut depth, &mut labels).unwrap();
    assert_eq!(entry.timestamp_us, 33_333);
    assert_eq!(depth[47], 2047);
    assert_eq!(labels[3], 1);
    assert!(reader.truth().unwrap().is_none());
}

#[test]
fn rejects_a_missing_camera_json() {
    let (_tmp, dir) = fixture();
    std::fs::remove_file(dir.join("camera.json")).unwrap();
    assert!(open_err(&dir).contains("camera.json"));
}

#[test]
fn rejects_a_malformed_camera_json_with_its_line() {
    let (_tmp, dir) = fixture();
    edit(&dir.join("camera.json"), |t| t.replace("\"fx\"", "fx"));
    let e = open_err(&dir);
    assert!(e.contains("camera.json:") && e.contains("malformed"), "{e}");
}

#[test]
fn rejects_a_camera_json_missing_a_required_key() {
    rejected_with(
        |dir| {
            edit(&dir.join("camera.json"), |t| {
                t.lines()
                    .filter(|l| !l.contains("depth_unit_mm"))
                    .collect::<Vec<_>>()
                    .join("\n")
            });
        },
        &["camera.json", "depth_unit_mm"],
    );
}

#[test]
fn rejects_an_unknown_version() {
    rejected_with(
        |dir| {
            edit(&dir.join("camera.json"), |t| {
                t.replace("\"version\": 1", "\"version\": 2")
            });
        },
        &["camera.json", "unknown version 2"],
    );
}

#[test]
fn rejects_another_format() {
    let (_tmp, dir) = fixture();
    edit(&dir.join("camera.json"), |t| {
        t.replace("fitroom-recording", "tum-rgbd")
    });
    assert!(open_err(&dir).contains("tum-rgbd"));
}

#[test]
fn rejects_a_malformed_frames_line_with_its_number() {
    rejected_with(
        |dir| edit_line(dir, 2, |l| l[..l.len() / 2].to_owned()),
        &["frames.jsonl:2:", "malformed"],
    );
}

#[test]
fn rejects_a_frames_line_missing_a_required_key() {
    rejected_with(
        |dir| edit_line(dir, 1, |l| l.replace("\"subject\":1,", "")),
        &["frames.jsonl:1:", "subject"],
    );
}

#[test]
fn rejects_a_missing_png_naming_it_and_the_line() {
    rejected_with(
        |dir| std::fs::remove_file(dir.join("labels/000001.png")).unwrap(),
        &["labels/000001.png", "frames.jsonl:2"],
    );
}

#[test]
fn rejects_a_depth_png_with_8_bit_samples() {
    rejected_with(
        |dir| write_gray_png(&dir.join("depth/000000.png"), 8, 6, png::BitDepth::Eight),
        &["depth/000000.png", "expected grayscale with 16-bit"],
    );
}

#[test]
fn rejects_a_label_png_with_16_bit_samples() {
    rejected_with(
        |dir| write_gray_png(&dir.join("labels/000001.png"), 8, 6, png::BitDepth::Sixteen),
        &["labels/000001.png", "expected grayscale with 8-bit"],
    );
}

#[test]
fn rejects_an_image_whose_size_disagrees_with_camera_json() {
    rejected_with(
        |dir| write_gray_png(&dir.join("depth/000001.png"), 9, 6, png::BitDepth::Sixteen),
        &["9×6", "8×6", "frames.jsonl:2"],
    );
}

#[test]
fn rejects_a_joint_list_that_is_not_the_15_joints_in_order() {
    rejected_with(
        |dir| edit_line(dir, 1, |l| l.replacen("\"neck\"", "\"pelvis\"", 1)),
        &["frames.jsonl:1:", "`pelvis`", "`neck`"],
    );

    rejected_with(
        |dir| {
            edit_line(dir, 2, |l| {
                let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
                v["joints"].as_array_mut().unwrap().pop();
                v.to_string()
            });
        },
        &["frames.jsonl:2:", "14 joints"],
    );

    let (_tmp, dir) = fixture();
    edit_line(&dir, 1, |l| {
        let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
        v["joints"].as_array_mut().unwrap().swap(2, 3);
        v.to_string()
    });
    assert!(open_err(&dir).contains("expected `left_shoulder`"));
}

#[test]
fn rejects_nan_and_infinite_coordinates() {
    rejected_with(
        |dir| edit_line(dir, 2, |l| l.replacen("\"z\":3000.0", "\"z\":1e39", 1)),
        &["frames.jsonl:2:", "joint `head` z is not a finite number"],
    );

    let (_tmp, dir) = fixture();
    edit_line(&dir, 1, |l| l.replacen("\"x\":1.0", "\"x\":NaN", 1));
    let e = open_err(&dir);
    assert!(e.contains("frames.jsonl:1:"), "{e}");
}

#[test]
fn rejects_a_confidence_outside_zero_to_one() {
    let (_tmp, dir) = fixture();
    edit_line(&dir, 1, |l| {
        l.replacen("\"confidence\":1.0", "\"confidence\":1.5", 1)
    });
    assert!(open_err(&dir).contains("outside [0, 1]"));
}

#[test]
fn read_frame_rejects_wrong_buffers_and_missing_frames() {
    let (_tmp, dir) = fixture();
    let mut reader = RecordingReader::open(&dir).unwrap();
    let (mut depth, mut labels) = (vec![0u16; 48], vec![0u8; 48]);
    assert!(matches!(
        reader.read_frame(2, &mut depth, &mut labels),
        Err(RecordingError::NoSuchFrame { count: 2, .. })
    ));
    assert!(matches!(
        reader.read_frame(0, &mut depth[..47], &mut labels),
        Err(RecordingError::BufferSize { .. })
    ));
}

#[test]
fn a_png_corrupted_after_open_is_an_error_not_a_panic() {
    let (_tmp, dir) = fixture();
    let mut reader = RecordingReader::open(&dir).unwrap();
    std::fs::write(dir.join("depth/000001.png"), b"\x89PNG\r\n\x1a\nbroken").unwrap();
    let (mut depth, mut labels) = (vec![0u16; 48], vec![0u8; 48]);
    let e = reader
        .read_frame(1, &mut depth, &mut labels)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("depth/000001.png") && e.contains("frames.jsonl:2"),
        "{e}"
    );
}

// ---- bounded, confined reads ------------------------------------------------------

fn mkfifo(path: &Path) {
    let _ = std::fs::remove_file(path);
    let status = std::process::Command::new("mkfifo")
        .arg(path)
        .status()
        .unwrap();
    assert!(status.success(), "mkfifo {}", path.display());
}

fn replace_with_symlink(link: &Path, target: &Path) {
    std::fs::remove_file(link).unwrap();
    std::os::unix::fs::symlink(target, link).unwrap();
}

#[test]
fn a_png_that_is_a_fifo_is_refused_without_opening_it() {
    let (_tmp, dir) = fixture();
    mkfifo(&dir.join("labels/000001.png"));
    // Opening the FIFO for reading would block forever: the check comes first.
    let e = open_err(&dir);
    assert!(
        e.contains("labels/000001.png")
            && e.contains("frames.jsonl:2")
            && e.contains("not a regular file (a FIFO)"),
        "{e}"
    );
}

#[test]
fn a_fifo_swapped_in_after_open_is_refused_when_the_frame_is_read() {
    let (_tmp, dir) = fixture();
    let mut reader = RecordingReader::open(&dir).unwrap();
    mkfifo(&dir.join("depth/000000.png"));
    let (mut depth, mut labels) = (vec![0u16; 48], vec![0u8; 48]);
    let e = reader
        .read_frame(0, &mut depth, &mut labels)
        .unwrap_err()
        .to_string();
    assert!(e.contains("not a regular file (a FIFO)"), "{e}");
}

#[test]
fn devices_in_place_of_the_recording_files_are_refused() {
    for file in ["frames.jsonl", "camera.json"] {
        let (_tmp, dir) = fixture();
        replace_with_symlink(&dir.join(file), Path::new("/dev/zero"));
        let e = open_err(&dir);
        assert!(
            e.contains(file) && e.contains("not a regular file (a character device)"),
            "{e}"
        );
    }
    let (_tmp, dir) = fixture();
    std::os::unix::fs::symlink("/dev/zero", dir.join("truth.json")).unwrap();
    let reader = RecordingReader::open(&dir).unwrap();
    let e = reader.truth().unwrap_err().to_string();
    assert!(
        e.contains("truth.json") && e.contains("not a regular file"),
        "{e}"
    );
}

#[test]
fn files_over_their_bound_are_refused_before_they_are_read() {
    use fitroom_producer::recording::{MAX_FRAMES_JSONL_BYTES, MAX_PNG_BYTES};
    // Sparse files: their size is what is checked, nothing is read.
    rejected_with(
        |dir| {
            let png = std::fs::OpenOptions::new()
                .write(true)
                .open(dir.join("depth/000001.png"))
                .unwrap();
            png.set_len(MAX_PNG_BYTES + 1).unwrap();
        },
        &["depth/000001.png", "frames.jsonl:2", "more than"],
    );

    let (_tmp, dir) = fixture();
    let frames = std::fs::OpenOptions::new()
        .write(true)
        .open(dir.join("frames.jsonl"))
        .unwrap();
    frames.set_len(MAX_FRAMES_JSONL_BYTES + 1).unwrap();
    let e = open_err(&dir);
    assert!(e.contains("frames.jsonl") && e.contains("more than"), "{e}");

    rejected_with(
        |dir| {
            edit_line(dir, 2, |l| {
                l.replacen('{', &format!("{{\"pad\": \"{}\", ", "x".repeat(70_000)), 1)
            });
        },
        &["frames.jsonl:2:", "line longer than 65536 bytes"],
    );
}

#[test]
fn image_paths_that_leave_the_recording_are_refused_naming_the_line() {
    // `..`, even when it would come back inside.
    rejected_with(
        |dir| {
            edit_line(dir, 2, |l| {
                l.replace("\"depth/000001.png\"", "\"../rec/depth/000001.png\"")
            });
        },
        &["frames.jsonl:2:", "`..`", "`depth`"],
    );

    // An absolute path, even to an image of this recording.
    rejected_with(
        |dir| {
            let absolute = dir.join("labels/000000.png");
            edit_line(dir, 1, |l| {
                l.replace(
                    "\"labels/000000.png\"",
                    &format!("\"{}\"", absolute.display()),
                )
            });
        },
        &["frames.jsonl:1:", "absolute", "`labels`"],
    );

    // A symbolic link out of the recording, to a valid image.
    let (tmp, dir) = fixture();
    let outside = tmp.path().join("outside.png");
    std::fs::copy(dir.join("depth/000000.png"), &outside).unwrap();
    replace_with_symlink(&dir.join("depth/000000.png"), &outside);
    let e = open_err(&dir);
    assert!(
        e.contains("depth/000000.png")
            && e.contains("frames.jsonl:1")
            && e.contains("outside the recording"),
        "{e}"
    );

    // A symbolic link inside the recording is fine.
    let (_tmp, dir) = fixture();
    replace_with_symlink(&dir.join("labels/000001.png"), Path::new("000000.png"));
    assert_eq!(RecordingReader::open(&dir).unwrap().len(), 2);
}

#[test]
fn implausible_camera_json_is_refused_before_anything_is_sized_from_it() {
    rejected_with(
        |dir| {
            edit(&dir.join("camera.json"), |t| {
                t.replace("\"width\": 8", "\"width\": 65536")
                    .replace("\"height\": 6", "\"height\": 65536")
            });
        },
        &["camera.json:1:", "width", "65536"],
    );
    for (from, to, field) in [
        ("\"fx\": 10.0", "\"fx\": 0.0", "fx"),
        ("\"fy\": 10.0", "\"fy\": 1e7", "fy"),
        ("\"cx\": 3.5", "\"cx\": 100.0", "cx"),
        (
            "\"depth_unit_mm\": 1.0",
            "\"depth_unit_mm\": 1000.0",
            "depth_unit_mm",
        ),
        ("\"fps\": 30.0", "\"fps\": 1e9", "fps"),
        ("\"fps\": 30.0", "\"fps\": 0.0", "fps"),
    ] {
        let (_tmp, dir) = fixture();
        edit(&dir.join("camera.json"), |t| {
            assert!(t.contains(from), "{t}");
            t.replace(from, to)
        });
        let e = open_err(&dir);
        assert!(e.contains("camera.json:1:") && e.contains(field), "{e}");
    }
}

#[test]
fn a_recording_without_frames_is_refused() {
    let (_tmp, dir) = fixture();
    std::fs::write(dir.join("frames.jsonl"), "\n\n").unwrap();
    let e = open_err(&dir);
    assert!(e.contains("frames.jsonl") && e.contains("no frames"), "{e}");
}

#[test]
fn the_survey_counts_repeated_timestamps_and_frames_with_their_subject() {
    let (_tmp, dir) = fixture();
    let survey = RecordingReader::open(&dir).unwrap().survey().unwrap();
    assert_eq!(survey.frames, 2);
    assert_eq!(survey.repeated_timestamps, 0);
    assert_eq!(survey.largest_step_us, 33_333);
    assert_eq!(survey.frames_with_subject, 2);
    assert_eq!(survey.frames_with_subject_pixels, 2);

    // Same timestamp twice, and a subject that has no labelled pixel.
    let (_tmp, dir) = fixture();
    edit_line(&dir, 2, |l| {
        l.replace("\"timestamp_us\":33333", "\"timestamp_us\":0")
            .replace("\"subject\":1", "\"subject\":2")
    });
    let survey = RecordingReader::open(&dir).unwrap().survey().unwrap();
    assert_eq!(survey.repeated_timestamps, 1);
    assert_eq!(
        (survey.first_timestamp_us, survey.last_timestamp_us),
        (0, 0)
    );
    assert_eq!(survey.frames_with_subject, 2);
    assert_eq!(survey.frames_with_subject_pixels, 1);
}

#[test]
fn the_writer_refuses_what_the_reader_would_refuse() {
    let tmp = tempfile::tempdir().unwrap();
    let huge = CameraIntrinsics {
        width: 65_536,
        height: 65_536,
        ..K
    };
    let e = RecordingWriter::create(&tmp.path().join("a"), huge, 1.0, 30).unwrap_err();
    assert!(e.to_string().contains("width"), "{e}");
    let e = RecordingWriter::create(&tmp.path().join("b"), K, 0.0, 30).unwrap_err();
    assert!(e.to_string().contains("depth_unit_mm"), "{e}");
    let e = RecordingWriter::create(&tmp.path().join("c"), K, 1.0, 0).unwrap_err();
    assert!(e.to_string().contains("fps"), "{e}");
    assert!(!tmp.path().join("a").exists());
}

// ---- the optional floor (NiTE2 `floor`, an IMU's `gravity`) -----------------------

fn replay_first(dir: &Path) -> FrameHeader {
    let mut reader = RecordingReader::open(dir).unwrap();
    let mut header = FrameHeader::zeroed();
    let (mut depth, mut labels) = (vec![0u16; 48], vec![0u8; 48]);
    assert!(
        reader
            .next_frame(&mut header, &mut depth, &mut labels)
            .unwrap()
    );
    header
}

#[test]
fn a_recorded_floor_reads_back_and_a_gravity_vector_gives_the_up_direction() {
    let (_tmp, dir) = fixture();
    // Without either, the header carries no floor (version-1 recordings).
    let plain = replay_first(&dir);
    assert_eq!((plain.reported_floor(), plain.reported_up()), (None, None));

    edit_line(&dir, 1, |l| {
        l.replacen(
            "{",
            r#"{"floor": {"point": [0.0, -1500.0, 2000.0], "normal": [0.0, 2.0, 0.0]}, "#,
            1,
        )
    });
    let floor = replay_first(&dir).reported_floor().unwrap();
    assert_eq!(floor.point_mm, [0.0, -1500.0, 2000.0]);
    assert_eq!(floor.normal, [0.0, 1.0, 0.0], "normalised");

    let (_tmp2, dir2) = fixture();
    edit_line(&dir2, 1, |l| {
        l.replacen("{", r#"{"gravity": [0.0, -9.81, 0.0], "#, 1)
    });
    let header = replay_first(&dir2);
    assert_eq!(header.reported_floor(), None);
    assert_eq!(header.reported_up(), Some([0.0, 1.0, 0.0]));

    // The writer writes what the header carries, and it reads back the same.
    let (_tmp3, out) = fixture();
    let out = out.join("copy");
    let mut w = RecordingWriter::create(&out, K, 1.0, 30).unwrap();
    let mut h = FrameHeader::zeroed();
    h.floor = floor;
    h.flags = fitroom_shared_types::FRAME_FLAG_FLOOR;
    w.write_frame(&h, &[1000; 48], &[0; 48]).unwrap();
    w.finish().unwrap();
    assert_eq!(replay_first(&out).reported_floor(), Some(floor));
}

#[test]
fn rejects_a_floor_that_is_not_a_plane_naming_the_line() {
    let (_tmp, dir) = fixture();
    edit_line(&dir, 2, |l| {
        l.replacen(
            "{",
            r#"{"floor": {"point": [0.0, 0.0, 0.0], "normal": [0.0, 0.0, 0.0]}, "#,
            1,
        )
    });
    let e = open_err(&dir);
    assert!(e.contains("frames.jsonl:2:") && e.contains("floor"), "{e}");
    rejected_with(
        |dir| {
            edit_line(dir, 1, |l| {
                l.replacen("{", r#"{"gravity": [0.0, 0.0, 0.0], "#, 1)
            });
        },
        &["frames.jsonl:1:", "gravity"],
    );
}
