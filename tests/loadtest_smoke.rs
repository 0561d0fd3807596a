//! CI smoke test of `fitroom loadtest` (the `fitroom-loadtest` harness) with the real
//! `fitroom` binary: a few seconds at the defaults (640×480, 30 fps, live). It asserts only
//! what cannot flake — frames flow, the counts of the three processes add up, the JSON
//! report parses, and nothing of the run's iceoryx2 prefix is left in /dev/shm — never a
//! speed.

#![allow(clippy::unwrap_used)]

use std::path::Path;

#[derive(clap::Parser)]
struct Cli {
    #[command(flatten)]
    args: fitroom_loadtest::LoadtestArgs,
}

#[test]
fn short_load_test_moves_frames_whose_counts_add_up_and_reports_json() {
    let tmp = tempfile::tempdir().unwrap();
    let json = tmp.path().join("report.json");
    let plot = tmp.path().join("latency.png");
    let cli = <Cli as clap::Parser>::parse_from([
        "loadtest".as_ref(),
        "--duration".as_ref(),
        "4s".as_ref(),
        "--warmup".as_ref(),
        "1s".as_ref(),
        "--json".as_ref(),
        json.as_os_str(),
        "--plot".as_ref(),
        plot.as_os_str(),
    ]);
    fitroom_loadtest::run(&cli.args, Path::new(env!("CARGO_BIN_EXE_fitroom")))
        .unwrap_or_else(|e| panic!("{e:#}"));

    let text = std::fs::read_to_string(&json).unwrap();
    let report: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(report["format"], "fitroom-loadtest-report", "{text}");
    let frames = &report["frames"];
    let n = |v: &serde_json::Value| v.as_u64().unwrap();
    let offered = n(&frames["offered"]);
    let delivered = n(&frames["delivered"]);
    assert!(delivered > 0, "no frame reached the consumer: {text}");
    let dropped = n(&frames["dropped_at_producer"])
        + n(&frames["dropped_in_frame_queue"])
        + n(&frames["dropped_at_processor"])
        + n(&frames["dropped_in_measurement_queue"]);
    assert_eq!(offered, delivered + dropped, "{text}");
    assert_eq!(frames["counts_agree"], true, "{text}");
    assert!(n(&report["harness"]["measurements_seen"]) > 0, "{text}");
    let hops: Vec<&str> = report["latency"]
        .as_array()
        .unwrap()
        .iter()
        .map(|h| h["hop"].as_str().unwrap())
        .collect();
    assert!(hops.contains(&"capture_to_measured"), "{hops:?}");
    // The sensor's own write (before capture) is its own hop, from the producer's timer;
    // the processor's stages come from its own timers too.
    assert_eq!(hops.first(), Some(&"sensor_write_into_loan"), "{hops:?}");
    let stages: Vec<String> = report["stages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| {
            format!(
                "{} {}",
                s["process"].as_str().unwrap(),
                s["stage"].as_str().unwrap()
            )
        })
        .collect();
    assert!(stages.contains(&"producer write".to_owned()), "{stages:?}");
    assert!(std::fs::metadata(&plot).unwrap().len() > 0);

    let prefix = report["settings"]["iceoryx2_prefix"].as_str().unwrap();
    assert!(!prefix.is_empty());
    let left: Vec<String> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|name| name.starts_with(prefix))
        .collect();
    assert!(left.is_empty(), "left in /dev/shm: {left:?}");
}
