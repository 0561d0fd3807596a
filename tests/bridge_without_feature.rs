//! Built without the cargo feature `bridge` (the default), `fitroom bridge` still exists,
//! and says in one line how to get it instead of starting.

#![cfg(not(feature = "bridge"))]
#![allow(clippy::unwrap_used)]

use std::process::Command;

#[test]
fn fitroom_bridge_without_the_feature_fails_with_one_line_saying_how_to_build_it() {
    let out = Command::new(env!("CARGO_BIN_EXE_fitroom"))
        .args(["bridge", "--kiosk-id", "kiosk-1"])
        .env("NO_COLOR", "1")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "{stderr}");
    assert!(
        lines[0].contains(
            "built without the `bridge` feature: cargo install --path . --features bridge"
        ),
        "{stderr}"
    );
    assert!(out.stdout.is_empty());

    // And it is listed, with what it needs.
    let help = Command::new(env!("CARGO_BIN_EXE_fitroom"))
        .arg("--help")
        .output()
        .unwrap();
    let help = String::from_utf8_lossy(&help.stdout);
    assert!(
        help.lines()
            .any(|l| l.trim_start().starts_with("bridge") && l.contains("Zenoh")),
        "{help}"
    );
}
