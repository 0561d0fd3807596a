//! `fitroom record` end to end: it writes a contract-2 recording of the synthetic sensor
//! that the reader accepts, whose truth agrees with the ANSUR row and the rendered
//! silhouette, reproducibly to the byte, and it never overwrites a recording. (The
//! reader's own validation is tested in `producer/tests/recording.rs`.)

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use fitroom::record::{RecordArgs, Switch, run};
use fitroom_producer::recording::RecordingReader;
use fitroom_producer::source::FrameSource;
use fitroom_shared_types::{FrameHeader, SensorPreset};
use fitroom_world::anthropometry::{Sex, embedded_subject};
use fitroom_world::body::{BodyFamily, Clothing, Pose};

/// Width, height, colour type and bit depth from a PNG's IHDR chunk.
fn png_header(path: &Path) -> (u32, u32, u8, u8) {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(
        &bytes[..8],
        b"\x89PNG\r\n\x1a\n",
        "{} is not a PNG",
        path.display()
    );
    assert_eq!(&bytes[12..16], b"IHDR");
    let be = |i: usize| u32::from_be_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
    (be(16), be(20), bytes[25], bytes[24])
}

fn args(out: &Path) -> RecordArgs {
    RecordArgs {
        out: out.to_owned(),
        sex: Sex::Male,
        row: 0,
        body: BodyFamily::Primitive,
        pose: Pose::APose,
        preset: SensorPreset::KinectV1,
        distance_mm: 3000.0,
        camera_height_mm: 1000.0,
        camera_tilt_deg: 0.0,
        floor: false,
        clothing: Clothing::BARE,
        frames: 4,
        noise: Switch::On,
        seed: 7,
        preview: false,
    }
}

fn files_of(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_owned()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let p = entry.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push((
                    p.strip_prefix(dir).unwrap().to_owned(),
                    std::fs::read(&p).unwrap(),
                ));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn recording_written_by_record_passes_the_reader_and_opens_in_image_tools() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("rec");
    run(&RecordArgs {
        preview: true,
        ..args(&dir)
    })
    .unwrap();
    let mut reader = RecordingReader::open(&dir).unwrap();
    assert_eq!(reader.len(), 4);
    let k = reader.intrinsics();
    assert_eq!((k.width, k.height), (640, 480));
    let mut header = FrameHeader::default();
    let mut depth = vec![0u16; k.pixel_count()];
    let mut labels = vec![0u8; k.pixel_count()];
    let mut frames = 0;
    while reader
        .next_frame(&mut header, &mut depth, &mut labels)
        .unwrap()
    {
        assert_eq!(header.subject, 1);
        assert_eq!(header.depth_unit_mm, 1.0);
        assert_eq!(header.timestamp_us, frames * 1_000_000 / 30);
        frames += 1;
    }
    assert_eq!(frames, 4);

    // The PNGs are 16-bit and 8-bit grayscale (colour type 0), the preview 8-bit RGB (2),
    // all 640×480, the preview with its legend to the right. (That image tools decode them as the reader does is tested with the
    // writer in `producer/tests/recording.rs`, the preview in `fitroom_world::preview`.)
    assert_eq!(png_header(&dir.join("depth/000000.png")), (640, 480, 0, 16));
    assert_eq!(png_header(&dir.join("labels/000000.png")), (640, 480, 0, 8));
    let legend = fitroom_world::preview::LEGEND_WIDTH;
    assert_eq!(
        png_header(&dir.join("preview.png")),
        (640 + legend, 480, 2, 8)
    );
}

#[test]
fn truth_agrees_with_the_ansur_row_and_the_rendered_silhouette() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("exact");
    run(&RecordArgs {
        noise: Switch::Off,
        frames: 1,
        ..args(&dir)
    })
    .unwrap();
    let mut reader = RecordingReader::open(&dir).unwrap();
    let truth = reader.truth().unwrap().unwrap();
    let row = embedded_subject(Sex::Male, 0).unwrap();
    assert_eq!(truth.stature_mm, row.stature_mm);
    // Contract 3's shoulder width is the surface acromia's, outside the row's palpated
    // biacromial breadth.
    let outside = truth.shoulder_width_mm - row.biacromial_breadth_mm;
    assert!((0.0..30.0).contains(&outside), "{outside}");
    assert_eq!(truth.hip_height_mm, row.trochanterion_height_mm);

    let k = reader.intrinsics();
    let mut depth = vec![0u16; k.pixel_count()];
    let mut labels = vec![0u8; k.pixel_count()];
    let head = reader
        .read_frame(0, &mut depth, &mut labels)
        .unwrap()
        .joints[0];
    let top = labels.iter().position(|&l| l == 1).unwrap();
    let (u, v) = (top % k.width as usize, top / k.width as usize);
    // Back-project at the head's depth (its centre's plane holds the vertex): the pixel's
    // own reading is the front of the skull, which the first row's ray cuts lower down.
    let z = head.position_mm[2];
    assert!(
        depth[top] as f32 <= z,
        "the top pixel sees the front of the head"
    );
    let [_, y, _] = k.point_in_camera(u as f32, v as f32, z);
    let stature_seen = y + 1000.0;
    let footprint = z / k.fy;
    assert!(
        (stature_seen - row.stature_mm).abs() <= footprint,
        "top of head at {stature_seen} mm, stature {} mm, pixel {footprint} mm",
        row.stature_mm
    );
}

#[test]
fn record_clothing_dresses_the_image_and_keeps_the_bare_truth() {
    let tmp = tempfile::tempdir().unwrap();
    let recorded = |name: &str, clothing: &str| {
        let dir = tmp.path().join(name);
        run(&RecordArgs {
            noise: Switch::Off,
            frames: 1,
            clothing: clothing.parse().unwrap(),
            ..args(&dir)
        })
        .unwrap();
        let mut reader = RecordingReader::open(&dir).unwrap();
        let truth = reader.truth().unwrap().unwrap();
        let n = reader.intrinsics().pixel_count();
        let (mut depth, mut labels) = (vec![0u16; n], vec![0u8; n]);
        reader.read_frame(0, &mut depth, &mut labels).unwrap();
        (truth, depth, labels)
    };
    let (bare_truth, bare_depth, bare_labels) = recorded("bare", "none");
    let (truth, depth, labels) = recorded("dressed", "20mm,skirt");
    assert_eq!(truth, bare_truth);
    let users = |l: &[u8]| l.iter().filter(|&&l| l == 1).count();
    assert!(users(&labels) > users(&bare_labels));
    // Wherever both see the subject, the cloth is never behind the skin.
    let both: Vec<usize> = (0..labels.len())
        .filter(|&i| labels[i] == 1 && bare_labels[i] == 1)
        .collect();
    assert!(both.iter().all(|&i| depth[i] <= bare_depth[i]));
    assert!(both.iter().filter(|&&i| depth[i] < bare_depth[i]).count() > both.len() / 2);
}

#[test]
fn seeded_recordings_are_reproducible_to_the_byte() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b, c) = (
        tmp.path().join("a"),
        tmp.path().join("b"),
        tmp.path().join("c"),
    );
    run(&args(&a)).unwrap();
    run(&args(&b)).unwrap();
    run(&RecordArgs {
        seed: 8,
        ..args(&c)
    })
    .unwrap();
    let (fa, fb, fc) = (files_of(&a), files_of(&b), files_of(&c));
    assert_eq!(fa.len(), 2 + 1 + 4 * 2);
    assert!(fa == fb, "same seed, different bytes");
    let depth_a = &fa
        .iter()
        .find(|(p, _)| p.ends_with("depth/000001.png"))
        .unwrap()
        .1;
    let depth_c = &fc
        .iter()
        .find(|(p, _)| p.ends_with("depth/000001.png"))
        .unwrap()
        .1;
    assert_ne!(depth_a, depth_c);
}

#[test]
fn record_refuses_to_overwrite_a_recording() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("r");
    run(&RecordArgs {
        frames: 1,
        ..args(&dir)
    })
    .unwrap();
    let err = run(&RecordArgs {
        frames: 1,
        ..args(&dir)
    })
    .unwrap_err();
    assert!(format!("{err:#}").contains("camera.json"), "{err:#}");
}

#[test]
fn a_tilted_kiosk_camera_records_its_floor_and_the_feet_it_cannot_see() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("kiosk");
    run(&RecordArgs {
        camera_height_mm: 1900.0,
        camera_tilt_deg: 20.0,
        distance_mm: 2200.0,
        floor: true,
        frames: 1,
        ..args(&dir)
    })
    .unwrap();
    let mut reader = RecordingReader::open(&dir).unwrap();
    let k = reader.intrinsics();
    let mut header = FrameHeader::default();
    let (mut depth, mut labels) = (vec![0; k.pixel_count()], vec![0; k.pixel_count()]);
    assert!(
        reader
            .next_frame(&mut header, &mut depth, &mut labels)
            .unwrap()
    );
    let floor = header.reported_floor().expect("--floor writes the floor");
    assert!((floor.camera_height_mm() - 1900.0).abs() < 0.5, "{floor:?}");
    let tilt = floor.normal[2].atan2(floor.normal[1]).to_degrees();
    assert!(
        (tilt + 20.0).abs() < 0.01,
        "the normal leans 20° toward the camera: {tilt}"
    );
    // From 1.9 m, 20° down, the bottom row meets the floor 2.07 m ahead: the toes, and
    // the floor beside them.
    let bottom = &labels[(k.height as usize - 1) * k.width as usize..];
    let floor_pixels = bottom.iter().filter(|&&l| l == 0).count();
    assert!(
        floor_pixels > bottom.len() / 2,
        "{floor_pixels} floor pixels"
    );

    // A level camera 1 m up at 2.2 m cuts the feet off: the bottom row is the shopper.
    let level = tmp.path().join("level");
    run(&RecordArgs {
        distance_mm: 2200.0,
        frames: 1,
        ..args(&level)
    })
    .unwrap();
    let mut reader = RecordingReader::open(&level).unwrap();
    assert!(
        reader
            .next_frame(&mut header, &mut depth, &mut labels)
            .unwrap()
    );
    assert_eq!(header.reported_floor(), None);
    let bottom = &labels[(k.height as usize - 1) * k.width as usize..];
    assert!(bottom.contains(&1), "the feet leave the image");
}
