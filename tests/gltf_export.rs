//! `fitroom replay --gltf DIR`: one `<session>-<window>.glb` per contract-3 window, each a
//! scene the Khronos glTF-Validator passes with no error, its scene's `extras` the very
//! window the consumer wrote as a JSON line; and a `--gltf` that cannot be written is
//! reported by its path and changes nothing else.
//!
//! The validator is the npm package `gltf-validator` (`tests/support/gltf-validator/`:
//! package.json, package-lock.json, validate.cjs); `.ci/run` installs it into
//! `target/gltf-validator/` and exports its `node_modules` as `FITROOM_GLTF_VALIDATOR`.
//! Without it the validation test fails in CI (`CI=true`) and is skipped, saying so,
//! elsewhere.

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use fitroom_shared_types::parameters::SimulationParametersJson;
use fitroom_world::synthetic::SyntheticConfig;

mod support;

use support::*;

const VALIDATOR: &str = "FITROOM_GLTF_VALIDATOR";

/// A 70-frame recording of the synthetic sensor's realistic (mesh) body: two windows.
fn recording(dir: &Path) {
    let script = SyntheticConfig {
        frame_limit: Some(70),
        body: fitroom_world::body::BodyFamily::Mesh,
        ..SyntheticConfig::default()
    };
    assert_eq!(write_synthetic_recording(dir, script, |_| {}), 70);
}

/// Replays `recording` with `--gltf gltf`; the lines and the launcher's stderr.
fn replay(recording: &Path, gltf: &Path, tmp: &Path) -> (Vec<SimulationParametersJson>, String) {
    let _slot = PipelineSlot::take();
    let isolation = Isolation::new("gltf");
    let output = tmp.join(format!(
        "parameters-{}.jsonl",
        gltf.file_name().unwrap().to_string_lossy()
    ));
    let mut args = vec![
        "replay".to_owned(),
        recording.display().to_string(),
        "--output".to_owned(),
        output.display().to_string(),
        "--gltf".to_owned(),
        gltf.display().to_string(),
        "--timeout-s".to_owned(),
        "90".to_owned(),
    ];
    args.extend(isolation.args());
    let mut launcher = Launcher::start(&args, Stdio::null());
    let status = launcher
        .wait(Duration::from_secs(120))
        .expect("replay did not finish");
    let stderr = std::fs::read_to_string(launcher.captured.as_ref().unwrap().path()).unwrap();
    assert!(status.success(), "replay failed: {status}\n{stderr}");
    (read_lines(&output), stderr)
}

/// The JSON chunk of a GLB file.
fn gltf_json(path: &Path) -> serde_json::Value {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(&bytes[0..4], b"glTF", "{}", path.display());
    let n = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    serde_json::from_slice(&bytes[20..20 + n]).unwrap()
}

/// The validator's `node_modules`, or `None` (skip) outside CI when it is not installed.
fn validator() -> Option<PathBuf> {
    let in_ci = std::env::var("CI").is_ok_and(|v| v == "true");
    let Some(dir) = std::env::var_os(VALIDATOR) else {
        assert!(
            !in_ci,
            "{VALIDATOR} is not set: .ci/run installs the npm package gltf-validator into \
             target/gltf-validator and exports its node_modules; run the tests through .ci/run"
        );
        eprintln!(
            "skipped: {VALIDATOR} is not set (`npm ci` in a copy of tests/support/gltf-validator; .ci/run does it)"
        );
        return None;
    };
    Some(PathBuf::from(dir))
}

/// The validator's report of each file: (errors, warnings, messages).
fn validate(modules: &Path, files: &[PathBuf]) -> Vec<(u64, u64, String)> {
    let script =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/support/gltf-validator/validate.cjs");
    let out = Command::new("node")
        .arg(script)
        .arg(modules)
        .args(files)
        .stdin(Stdio::null())
        .output()
        .expect("node runs (Node 20 comes with the machine)");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        !stdout.trim().is_empty(),
        "the validator printed nothing: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
        .lines()
        .map(|line| {
            let v: serde_json::Value = serde_json::from_str(line).unwrap();
            (
                v["errors"].as_u64().unwrap(),
                v["warnings"].as_u64().unwrap_or(0),
                line.to_owned(),
            )
        })
        .collect()
}

#[test]
fn replay_writes_a_valid_gltf_scene_per_window_with_the_window_in_its_extras() {
    let tmp = tempfile::tempdir().unwrap();
    let rec = tmp.path().join("rec");
    recording(&rec);
    let gltf = tmp.path().join("scenes");
    let (lines, _) = replay(&rec, &gltf, tmp.path());
    assert!(lines.len() >= 2, "{} windows", lines.len());
    let mut files: Vec<PathBuf> = std::fs::read_dir(&gltf)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    let mut expected: Vec<PathBuf> = lines
        .iter()
        .map(|w| gltf.join(format!("{}-{}.glb", w.session, w.window.index)))
        .collect();
    expected.sort();
    // One file per window, named by it, and nothing else (no temporary file left).
    assert_eq!(files, expected);
    for (window, path) in lines.iter().zip(
        lines
            .iter()
            .map(|w| gltf.join(format!("{}-{}.glb", w.session, w.window.index))),
    ) {
        let doc = gltf_json(&path);
        let scene = &doc["scenes"][doc["scene"].as_u64().unwrap() as usize];
        let extras: SimulationParametersJson =
            serde_json::from_value(scene["extras"].clone()).unwrap();
        assert_eq!(&extras, window, "{}", path.display());
        let names: Vec<&str> = doc["nodes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|n| n["name"].as_str().unwrap())
            .collect();
        for joint in fitroom_shared_types::Joint::ALL {
            assert!(names.contains(&format!("sphere_{}", joint.name()).as_str()));
        }
        for bone in fitroom_shared_types::Bone::ALL {
            assert!(names.contains(&format!("capsule_{}", bone.name()).as_str()));
        }
        let avatar = doc["nodes"]
            .as_array()
            .unwrap()
            .iter()
            .find(|n| n["name"] == "avatar")
            .unwrap();
        assert!(avatar.get("mesh").is_some(), "the avatar was not placed");
    }

    let Some(modules) = validator() else { return };
    for (errors, warnings, report) in validate(&modules, &files) {
        assert_eq!(errors, 0, "{report}");
        assert_eq!(warnings, 0, "{report}");
    }
    // The validator does find errors: a file cut short fails.
    let broken = tmp.path().join("broken.glb");
    let bytes = std::fs::read(&files[0]).unwrap();
    std::fs::write(&broken, &bytes[..bytes.len() / 2]).unwrap();
    let reports = validate(&modules, &[broken]);
    assert!(reports[0].0 > 0, "{}", reports[0].2);
}

#[test]
fn a_gltf_dir_that_cannot_be_written_is_reported_by_path_and_the_lines_still_come() {
    let tmp = tempfile::tempdir().unwrap();
    let rec = tmp.path().join("rec");
    recording(&rec);
    // A regular file where the directory should be: nothing can be created in it.
    let blocked = tmp.path().join("not-a-dir");
    std::fs::write(&blocked, b"").unwrap();
    let (lines, stderr) = replay(&rec, &blocked, tmp.path());
    assert!(lines.len() >= 2, "{} windows\n{stderr}", lines.len());
    let first = blocked.join(format!(
        "{}-{}.glb",
        lines[0].session, lines[0].window.index
    ));
    assert!(
        stderr.contains(&format!("cannot write the glTF file {}", first.display())),
        "{stderr}"
    );
    assert!(stderr.contains("windows got no glTF file"), "{stderr}");
}
