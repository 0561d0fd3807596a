//! The kiosk's deployment files under `deploy/`: the systemd unit carries the settings the
//! kiosk depends on and `systemd-analyze verify` finds nothing wrong with it; the tmpfiles
//! entry parses; the example configuration is valid; `deploy/install.sh` stages every file.
//! The checks that need systemd's tools skip, with one line on stderr, where they are not
//! installed (Debian's `systemd` package has them; no running systemd is needed).

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const FITROOM: &str = env!("CARGO_BIN_EXE_fitroom");

fn deploy(file: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("deploy")
        .join(file)
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// `tool` when it is on `PATH`; otherwise says so on stderr (past the test harness's
/// capture, so a passing run shows it) and returns `None`.
fn tool(name: &str) -> Option<PathBuf> {
    let found = std::env::var_os("PATH").and_then(|path| {
        std::env::split_paths(&path)
            .map(|dir| dir.join(name))
            .find(|candidate| candidate.is_file())
    });
    if found.is_none() {
        let _ = writeln!(std::io::stderr(), "skipped: {name} not installed");
    }
    found
}

fn output_text(output: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    )
}

/// The `(section, key, value)` assignments of a unit file.
fn assignments(unit: &str) -> Vec<(String, String, String)> {
    let mut section = String::new();
    let mut out = Vec::new();
    for line in unit.lines().map(str::trim) {
        if line.is_empty() || line.starts_with('#') || line.starts_with(';') {
            continue;
        }
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            section = name.to_owned();
        } else if let Some((key, value)) = line.split_once('=') {
            out.push((
                section.clone(),
                key.trim().to_owned(),
                value.trim().to_owned(),
            ));
        } else {
            panic!("not an assignment: {line:?}");
        }
    }
    out
}

#[test]
fn the_unit_carries_the_kiosk_settings() {
    let unit = assignments(&read(&deploy("fitroom.service")));
    let values = |key: &str| -> Vec<&str> {
        unit.iter()
            .filter(|(s, k, _)| s == "Service" && k == key)
            .map(|(_, _, v)| v.as_str())
            .collect()
    };
    let one = |key: &str| -> &str {
        match values(key).as_slice() {
            [value] => value,
            other => panic!("[Service] {key}= should be set once, is {other:?}"),
        }
    };
    assert_eq!(
        one("ExecStart"),
        "/usr/local/bin/fitroom run --config /etc/fitroom/fitroom.toml \
         --output /var/lib/fitroom/parameters.jsonl --max-restarts 10"
    );
    assert_eq!(one("Type"), "notify");
    assert_eq!(one("NotifyAccess"), "main");
    assert!(!one("WatchdogSec").starts_with('0'), "the watchdog is on");
    // systemd must not delete the shared memory under a simulator.
    assert_eq!(one("RemoveIPC"), "no");
    assert!(["mixed", "control-group"].contains(&one("KillMode")));
    assert_eq!(one("TimeoutStopSec"), "5");
    assert_eq!(one("User"), "fitroom");
    assert!(["always", "on-failure"].contains(&one("Restart")));
    let writable: Vec<&str> = values("ReadWritePaths")
        .iter()
        .flat_map(|v| v.split_whitespace())
        .collect();
    for path in ["/var/lib/fitroom", "/dev/shm", "/tmp"] {
        assert!(writable.contains(&path), "ReadWritePaths= lacks {path}");
    }
    // Each of these would hide iceoryx2's files from a simulator outside the unit, or
    // (DynamicUser=) imply RemoveIPC=yes.
    for key in ["PrivateTmp", "DynamicUser", "PrivateDevices", "PrivateIPC"] {
        assert!(values(key).is_empty(), "{key}= must stay unset");
    }
}

/// `systemd-analyze verify` of `unit` (the text of deploy/fitroom.service) as
/// `fitroom.service` in a temporary directory, with ExecStart= running the binary under
/// test (verify checks that it exists). `Err` holds verify's output when it found anything
/// wrong with the unit: it exits 0 on unknown keys and bad values, only warning, so any
/// line that names the unit fails it too.
fn verify(analyze: &Path, unit: &str) -> Result<(), String> {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("fitroom.service");
    let unit = unit.replace(
        "ExecStart=/usr/local/bin/fitroom ",
        &format!("ExecStart={FITROOM} "),
    );
    std::fs::write(&path, unit).expect("write the unit");
    let output = Command::new(analyze)
        .args(["verify", "--man=no"])
        .arg(&path)
        .env("SYSTEMD_LOG_COLOR", "0")
        .output()
        .expect("run systemd-analyze");
    let text = output_text(&output);
    let named = text
        .lines()
        .any(|l| l.contains("fitroom.service") || l.contains(&*dir.path().to_string_lossy()));
    if output.status.success() && !named {
        Ok(())
    } else {
        Err(format!("systemd-analyze verify: {}\n{text}", output.status))
    }
}

#[test]
fn systemd_analyze_verify_accepts_the_unit() {
    let Some(analyze) = tool("systemd-analyze") else {
        return;
    };
    let unit = read(&deploy("fitroom.service"));
    if let Err(report) = verify(&analyze, &unit) {
        panic!("deploy/fitroom.service:\n{report}");
    }
    // The check sees a unit's errors: an unknown key, a bad value.
    let broken = unit.replacen("[Service]\n", "[Service]\nNotAKey=1\n", 1);
    assert!(verify(&analyze, &broken).is_err(), "an unknown key passed");
    let broken = unit.replacen("KillMode=mixed", "KillMode=sometimes", 1);
    assert!(verify(&analyze, &broken).is_err(), "a bad KillMode= passed");
}

#[test]
fn the_tmpfiles_entry_gives_tmp_iceoryx2_to_fitroom() {
    let Some(tmpfiles) = tool("systemd-tmpfiles") else {
        return;
    };
    // An offline root whose user database has the kiosk's user.
    let root = tempfile::tempdir().expect("tempdir");
    std::fs::create_dir(root.path().join("etc")).expect("etc");
    std::fs::write(
        root.path().join("etc/passwd"),
        "fitroom:x:999:995:fitroom kiosk:/var/lib/fitroom:/usr/sbin/nologin\n",
    )
    .expect("passwd");
    std::fs::write(root.path().join("etc/group"), "fitroom:x:995:\n").expect("group");
    let output = Command::new(tmpfiles)
        .arg(format!("--root={}", root.path().display()))
        .arg("--create")
        .arg(deploy("fitroom.tmpfiles"))
        .output()
        .expect("run systemd-tmpfiles");
    let text = output_text(&output);
    assert!(
        output.status.success() && text.trim().is_empty(),
        "systemd-tmpfiles: {}\n{text}",
        output.status
    );
    use std::os::unix::fs::{MetadataExt as _, PermissionsExt as _};
    let dir = std::fs::metadata(root.path().join("tmp/iceoryx2")).expect("/tmp/iceoryx2 made");
    assert!(dir.is_dir());
    assert_eq!(dir.permissions().mode() & 0o7777, 0o750);
    assert_eq!((dir.uid(), dir.gid()), (999, 995));
}

#[test]
fn the_kiosk_configuration_is_valid() {
    let output = Command::new(FITROOM)
        .arg("config")
        .arg(deploy("fitroom.toml"))
        .output()
        .expect("run fitroom config");
    assert!(
        output.status.success(),
        "deploy/fitroom.toml: {}",
        output_text(&output)
    );
}

#[test]
fn install_sh_stages_every_file_and_keeps_the_configuration() {
    let dest = tempfile::tempdir().expect("tempdir");
    let install = || {
        let output = Command::new("bash")
            .arg(deploy("install.sh"))
            .args(["--binary", FITROOM])
            .env("DESTDIR", dest.path())
            .output()
            .expect("run deploy/install.sh");
        assert!(
            output.status.success(),
            "deploy/install.sh: {}\n{}",
            output.status,
            output_text(&output)
        );
    };
    install();
    let staged = |path: &str| dest.path().join(path.trim_start_matches('/'));
    for (path, from) in [
        ("/etc/systemd/system/fitroom.service", "fitroom.service"),
        ("/etc/tmpfiles.d/fitroom.conf", "fitroom.tmpfiles"),
        ("/etc/fitroom/fitroom.toml", "fitroom.toml"),
    ] {
        assert_eq!(read(&staged(path)), read(&deploy(from)), "{path}");
    }
    use std::os::unix::fs::PermissionsExt as _;
    let binary = std::fs::metadata(staged("/usr/local/bin/fitroom")).expect("the binary");
    assert_eq!(binary.permissions().mode() & 0o777, 0o755);
    assert!(staged("/var/lib/fitroom").is_dir());
    assert!(staged("/usr/local/share/doc/fitroom/README.md").is_file());
    // A second run (an upgrade) keeps the kiosk's own configuration.
    let config = staged("/etc/fitroom/fitroom.toml");
    let edited = "[ipc]\nservice-root = \"kiosk-7\"\n";
    std::fs::write(&config, edited).expect("edit the config");
    install();
    assert_eq!(read(&config), edited);
}
