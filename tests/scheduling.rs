//! End-to-end tests of `[scheduling]` in a real kiosk (`fitroom run`): the three processes
//! run with the requested policy, CPU affinity and locked memory (read from
//! `/proc/<pid>/sched` and `/proc/<pid>/status`), an option the OS refuses is one notice
//! per process and never stops the kiosk, and an invalid value is an error naming the
//! field before any process runs. Each test has its own iceoryx2 prefix and service root
//! and captures the launcher's stderr (shown only when the test fails).

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::Duration;

mod support;

use support::*;

const ROLES: [&str; 3] = ["producer", "processor", "consumer"];

/// The kiosk configuration of the tests with `scheduling` as its `[scheduling]` section.
fn config_with(dir: &Path, isolation: &Isolation, scheduling: &str) -> PathBuf {
    let path = kiosk_config(dir, isolation);
    let mut text = std::fs::read_to_string(&path).unwrap();
    text.push_str("\n[scheduling]\n");
    text.push_str(scheduling);
    std::fs::write(&path, text).unwrap();
    path
}

/// The value of `key` in `/proc/<pid>/<file>` (`key: value` or `key  :  value` lines).
fn proc_field(pid: i32, file: &str, key: &str) -> Option<String> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/{file}")).ok()?;
    text.lines().find_map(|line| {
        let (k, v) = line.split_once(':')?;
        (k.trim() == key).then(|| v.trim().to_owned())
    })
}

fn is_root() -> bool {
    // SAFETY: geteuid(2) cannot fail.
    unsafe { libc::geteuid() == 0 }
}

/// Waits until each of the three processes runs and has logged its scheduling lines
/// (`<role> scheduling: ...`), and returns their pids.
fn running(
    isolation: &Isolation,
    stderr: &Path,
    lines_per_role: usize,
) -> Vec<(i32, &'static str)> {
    let mut pids = Vec::new();
    eventually(
        "three processes that logged their scheduling",
        Duration::from_secs(30),
        || {
            let text = std::fs::read_to_string(stderr).unwrap_or_default();
            pids = ROLES
                .iter()
                .filter_map(|&role| isolation.pids(role).first().map(|&pid| (pid, role)))
                .collect();
            pids.len() == 3
                && ROLES.iter().all(|role| {
                    text.matches(&format!("{role} scheduling: ")).count() >= lines_per_role
                })
        },
    );
    pids
}

fn stop(launcher: &mut Launcher) {
    signal(launcher.pid(), libc::SIGTERM);
    let status = launcher.wait(Duration::from_secs(5)).expect("no shutdown");
    assert!(status.success(), "{status}");
}

#[test]
fn the_kiosk_processes_run_with_the_requested_policy_affinity_and_locked_memory() {
    let _slot = PipelineSlot::take();
    let tmp = tempfile::tempdir().unwrap();
    let isolation = Isolation::new("sched");
    let config = config_with(
        tmp.path(),
        &isolation,
        "policy = \"rr\"\npriority = 7\ncpus = [0]\nmlockall = true\nprefault = true\n",
    );
    let stderr = tmp.path().join("stderr.log");
    let _log = ShowOnFailure(stderr.clone());
    let output = tmp.path().join("parameters.jsonl");
    let mut launcher = Launcher::start_with_stderr(
        &scheduled_run_args(&config, &output),
        Stdio::null(),
        &stderr,
    );
    let pids = running(&isolation, &stderr, 3);
    let text = std::fs::read_to_string(&stderr).unwrap();
    if !is_root() {
        // Not permitted for this user: one notice per refused option, and the kiosk runs.
        assert!(text.contains("SCHED_RR priority 7 refused"), "{text}");
        stop(&mut launcher);
        return;
    }
    for (pid, role) in pids {
        // SCHED_RR is policy 2, at priority 7 (the kernel's prio 99 - 7 = 92).
        assert_eq!(
            proc_field(pid, "sched", "policy").as_deref(),
            Some("2"),
            "{role}"
        );
        assert_eq!(
            proc_field(pid, "sched", "prio").as_deref(),
            Some("92"),
            "{role}"
        );
        assert_eq!(
            proc_field(pid, "status", "Cpus_allowed_list").as_deref(),
            Some("0"),
            "{role}"
        );
        let locked_kb: u64 = proc_field(pid, "status", "VmLck")
            .and_then(|v| v.trim_end_matches(" kB").trim().parse().ok())
            .unwrap();
        assert!(locked_kb > 0, "{role}: nothing locked");
        for what in [
            "SCHED_RR priority 7",
            "CPU affinity 0",
            "mlockall (current and future",
        ] {
            assert!(
                text.contains(&format!("{role} scheduling: {what}")),
                "{role}: {what}"
            );
        }
    }
    eventually("a first window", Duration::from_secs(20), || {
        !read_lines(&output).is_empty()
    });
    // Each process says in its counters what it applied (after its ports were open), and
    // the processor polled for its frames (`spin-before-frame-us`, 500 µs by default).
    let mut doc = serde_json::Value::Null;
    eventually(
        "the processes' counters with their scheduling and the processor's polls",
        Duration::from_secs(20),
        || {
            let out = std::process::Command::new(env!("CARGO_BIN_EXE_fitroom"))
                .arg("status")
                .args(isolation.args())
                .arg("--json")
                .stdin(Stdio::null())
                .output()
                .unwrap();
            doc = serde_json::from_slice(&out.stdout).unwrap_or_default();
            let polls = counters_of(&doc, "processor")["stages"]
                .as_array()
                .is_some_and(|stages| {
                    stages.iter().any(|s| {
                        (s["stage"] == "poll" || s["stage"] == "poll_missed")
                            && s["count"].as_u64().unwrap_or(0) > 0
                    })
                });
            polls
                && ROLES
                    .iter()
                    .all(|r| counters_of(&doc, r)["scheduling"].is_array())
        },
    );
    for role in ROLES {
        let applied: Vec<&str> = counters_of(&doc, role)["scheduling"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(serde_json::Value::as_str)
            .collect();
        assert_eq!(
            applied,
            [
                "SCHED_RR priority 7",
                "CPU affinity 0",
                "mlockall (current and future mappings)"
            ],
            "{role}"
        );
    }
    stop(&mut launcher);
}

/// The counters document of `role` in a `fitroom status --json` document (`Null` when
/// it is not there yet).
fn counters_of<'a>(status: &'a serde_json::Value, role: &str) -> &'a serde_json::Value {
    status["processes"]
        .as_array()
        .and_then(|ps| ps.iter().find(|p| p["role"] == role))
        .map_or(&serde_json::Value::Null, |p| &p["counters"])
}

#[test]
fn a_refused_option_is_one_notice_per_process_and_the_kiosk_runs_on() {
    let _slot = PipelineSlot::take();
    let tmp = tempfile::tempdir().unwrap();
    let isolation = Isolation::new("schedno");
    // CPU 1000 is a valid CPU number that no machine of this project has: the OS refuses
    // the affinity (EINVAL), as it refuses SCHED_FIFO without CAP_SYS_NICE or
    // RLIMIT_RTPRIO (transport's `sched` unit tests drop the capability in a thread).
    let config = config_with(
        tmp.path(),
        &isolation,
        "policy = \"off\"\ncpus = [1000]\nmlockall = false\nprefault = false\n",
    );
    let stderr = tmp.path().join("stderr.log");
    let _log = ShowOnFailure(stderr.clone());
    let output = tmp.path().join("parameters.jsonl");
    let mut launcher = Launcher::start_with_stderr(
        &scheduled_run_args(&config, &output),
        Stdio::null(),
        &stderr,
    );
    let pids = running(&isolation, &stderr, 1);
    eventually("a first window", Duration::from_secs(20), || {
        !read_lines(&output).is_empty()
    });
    let text = std::fs::read_to_string(&stderr).unwrap();
    for (pid, role) in pids {
        let notices: Vec<&str> = text
            .lines()
            .filter(|l| l.contains(&format!("{role} scheduling: ")))
            .collect();
        assert_eq!(notices.len(), 1, "{role}: {notices:?}");
        assert!(
            notices[0].contains("WARN") && notices[0].contains("CPU affinity 1000 refused"),
            "{role}: {notices:?}"
        );
        // The normal policy (0), as inherited.
        assert_eq!(
            proc_field(pid, "sched", "policy").as_deref(),
            Some("0"),
            "{role}"
        );
    }
    stop(&mut launcher);
}

#[test]
fn an_invalid_value_is_an_error_naming_the_field_before_any_process_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let isolation = Isolation::new("schedbad");
    let config = config_with(tmp.path(), &isolation, "priority = 10\n");
    let output = tmp.path().join("parameters.jsonl");
    for (extra, field) in [
        (vec!["--sched-priority", "99"], "scheduling.priority = 99"),
        (vec!["--sched-cpus", "0,x"], "--sched-cpus: \"x\""),
        (
            vec!["--sched-nice", "-30", "--sched-policy", "nice"],
            "scheduling.nice = -30",
        ),
    ] {
        let mut args = scheduled_run_args(&config, &output);
        args.extend(extra.iter().map(|a| (*a).to_owned()));
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_fitroom"))
            .args(&args)
            .stdin(Stdio::null())
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{extra:?}: {stderr}");
        assert!(stderr.contains(field), "{extra:?}: {stderr}");
        assert!(
            isolation.all_pids().is_empty(),
            "{extra:?}: a process started"
        );
    }
    let bad = config_with(tmp.path(), &isolation, "priority = 0\n");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_fitroom"))
        .args(["config".as_ref(), bad.as_os_str()])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("scheduling.priority = 0"), "{stderr}");
}
