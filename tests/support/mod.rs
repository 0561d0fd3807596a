//! What the end-to-end tests share: each test's own iceoryx2 prefix and service root
//! (`Isolation`, which kills what is left of its run and removes its files when dropped),
//! the launcher as a child process (`Launcher`), bounded waits and the kiosk's test
//! configuration.

#![allow(dead_code, clippy::unwrap_used)]

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Condvar, Mutex};
use std::time::{Duration, Instant};

use fitroom_shared_types::parameters::SimulationParametersJson;
use fitroom_shared_types::services::IpcConfig;
use iceoryx2::node::NodeState;
use iceoryx2::prelude::*;

// ---- isolation and clean-up -----------------------------------------------------------

/// At most two pipelines run at once: each renders and measures 30 frames a second, and
/// the machine has two cores.
pub static PIPELINES: (Mutex<u32>, Condvar) = (Mutex::new(0), Condvar::new());

pub struct PipelineSlot;

impl PipelineSlot {
    pub fn take() -> Self {
        let (lock, cv) = &PIPELINES;
        let mut running = lock.lock().unwrap_or_else(|e| e.into_inner());
        while *running >= 2 {
            running = cv.wait(running).unwrap_or_else(|e| e.into_inner());
        }
        *running += 1;
        PipelineSlot
    }
}

impl Drop for PipelineSlot {
    fn drop(&mut self) {
        let (lock, cv) = &PIPELINES;
        let mut running = lock.lock().unwrap_or_else(|e| e.into_inner());
        *running -= 1;
        cv.notify_one();
    }
}

/// This test's iceoryx2 prefix and service root.
#[derive(Clone, Debug)]
pub struct Isolation {
    pub prefix: String,
    pub root: String,
}

impl Isolation {
    pub fn new(name: &str) -> Self {
        static NEXT: AtomicU32 = AtomicU32::new(0);
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let id = format!("{}{}{n}", std::process::id(), &name[..name.len().min(6)]);
        Self {
            prefix: format!("fitroomt{id}_"),
            root: format!("fitroom-test-{id}"),
        }
    }

    pub fn args(&self) -> [String; 4] {
        [
            "--service-root".to_owned(),
            self.root.clone(),
            "--iceoryx2-prefix".to_owned(),
            self.prefix.clone(),
        ]
    }

    pub fn ipc(&self) -> IpcConfig {
        IpcConfig {
            service_root: self.root.clone(),
            iceoryx2_prefix: self.prefix.clone(),
            ..IpcConfig::default()
        }
    }

    /// The iceoryx2 configuration a program outside fitroom would build for this run.
    pub fn iceoryx2_config(&self) -> iceoryx2::config::Config {
        fitroom_transport::iceoryx2_config(&self.ipc()).unwrap()
    }

    /// Pids of the running pipeline processes of this test (`role`: producer, ...).
    pub fn pids(&self, role: &str) -> Vec<i32> {
        let mut pids = Vec::new();
        let Ok(entries) = std::fs::read_dir("/proc") else {
            return pids;
        };
        for entry in entries.flatten() {
            let Ok(pid) = entry.file_name().to_string_lossy().parse::<i32>() else {
                continue;
            };
            let Ok(cmdline) = std::fs::read(entry.path().join("cmdline")) else {
                continue;
            };
            let args: Vec<String> = cmdline
                .split(|b| *b == 0)
                .map(|a| String::from_utf8_lossy(a).into_owned())
                .collect();
            if args.get(1).map(String::as_str) == Some(role) && args.contains(&self.prefix) {
                pids.push(pid);
            }
        }
        pids
    }

    pub fn all_pids(&self) -> Vec<i32> {
        ["producer", "processor", "consumer"]
            .iter()
            .flat_map(|r| self.pids(r))
            .collect()
    }

    /// Files of this run in /dev/shm and the iceoryx2 directory, except iceoryx2's
    /// per-prefix node counter (`*.global_mgmt`), which iceoryx2 keeps by design.
    pub fn resources(&self) -> Vec<PathBuf> {
        let mut found = Vec::new();
        collect_files(Path::new("/dev/shm"), &self.prefix, &mut found);
        collect_files(Path::new("/tmp/iceoryx2"), &self.prefix, &mut found);
        found.retain(|p| !p.to_string_lossy().ends_with(".global_mgmt"));
        found
    }

    pub fn dead_nodes(&self) -> usize {
        let mut dead = 0;
        Node::<ipc::Service>::list(&self.iceoryx2_config(), |state| {
            if matches!(state, NodeState::Dead(_)) {
                dead += 1;
            }
            CallbackProgression::Continue
        })
        .unwrap();
        dead
    }
}

impl Drop for Isolation {
    fn drop(&mut self) {
        for pid in self.all_pids() {
            signal(pid, libc::SIGKILL);
        }
        // Until they are gone (a killed process still holds its files while it exits),
        // for a few seconds at most: the clean-up below neither waits on a process nor
        // takes an exiting one for alive.
        let deadline = Instant::now() + Duration::from_secs(5);
        while !self.all_pids().is_empty() && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(10));
        }
        // Nothing of this prefix runs any more, so iceoryx2's per-prefix node counter
        // can go too (the rest went with the nodes). The dead-node cleanup first removes
        // the zero-byte segments a process killed while creating them left, which it
        // would otherwise wait on forever.
        let ipc = self.ipc();
        let _ = fitroom_transport::remove_dead_nodes(&ipc, "");
        // SAFETY: every process of this unique prefix has been killed above; no other
        // process uses this iceoryx2 domain.
        let _ = unsafe { fitroom_transport::remove_prefix_management_file(&ipc) };
        // What iceoryx2 could not remove (segments orphaned by a test that kills a kiosk
        // outright and repairs it) goes too: the prefix is this test's alone, and nothing
        // of it runs. Tests that check for leftovers do so before this.
        let mut left = Vec::new();
        collect_files(Path::new("/dev/shm"), &self.prefix, &mut left);
        collect_files(Path::new("/tmp/iceoryx2"), &self.prefix, &mut left);
        for path in left {
            let _ = std::fs::remove_file(&path);
            // A node's directory (named by its id alone), once empty.
            if let Some(dir) = path.parent()
                && dir.parent() == Some(Path::new("/tmp/iceoryx2/nodes"))
            {
                let _ = std::fs::remove_dir(dir);
            }
        }
    }
}

pub fn collect_files(dir: &Path, prefix: &str, found: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            collect_files(&path, prefix, found);
        } else if entry.file_name().to_string_lossy().contains(prefix) {
            found.push(path);
        }
    }
}

pub fn signal(pid: i32, sig: i32) {
    // SAFETY: kill(2) has no memory effects; the pid is one of this test's processes.
    unsafe {
        libc::kill(pid, sig);
    }
}

/// Records the synthetic sensor's `script` into the recording directory `dir` (contract
/// 2), each frame's header passed through `edit` first; returns the frames written.
pub fn write_synthetic_recording(
    dir: &Path,
    script: fitroom_world::synthetic::SyntheticConfig,
    mut edit: impl FnMut(&mut fitroom_shared_types::FrameHeader),
) -> u64 {
    use fitroom_producer::source::FrameSource as _;
    let mut sensor = fitroom_world::synthetic::SyntheticSensor::new(script).unwrap();
    let k = sensor.intrinsics();
    let mut writer = fitroom_producer::recording::RecordingWriter::create(dir, k, 1.0, 30).unwrap();
    let mut header = fitroom_shared_types::FrameHeader::default();
    let mut depth = vec![0u16; k.pixel_count()];
    let mut labels = vec![0u8; k.pixel_count()];
    while sensor
        .next_frame(&mut header, &mut depth, &mut labels)
        .unwrap()
    {
        edit(&mut header);
        writer.write_frame(&header, &depth, &labels).unwrap();
    }
    writer.finish().unwrap()
}

/// Whether process `pid` has ended: gone, or a zombie its parent has not reaped yet (its
/// file descriptors, and with them its iceoryx2 node's liveness lock, are closed either
/// way). `kill(2)` only sends a signal: the process may still run for a moment after it.
pub fn has_ended(pid: i32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Err(_) => true,
        // "pid (comm) S ...": the state follows the last ')', as comm may hold one.
        Ok(stat) => stat
            .rsplit_once(')')
            .is_some_and(|(_, rest)| matches!(rest.trim_start().chars().next(), Some('Z' | 'X'))),
    }
}

/// The launcher, killed (with its children) when the guard drops.
pub struct Launcher {
    pub child: Child,
    /// The launcher's and its children's stderr, shown only when the test fails.
    pub captured: Option<tempfile::NamedTempFile>,
}

impl Launcher {
    /// Starts `fitroom ARGS`; its stderr (and its children's) is kept in a temporary file
    /// and printed only if the test fails, so a passing test is quiet.
    pub fn start(args: &[String], stdout: Stdio) -> Self {
        let captured = tempfile::NamedTempFile::new().unwrap();
        let child = Command::new(env!("CARGO_BIN_EXE_fitroom"))
            .args(args)
            .stdin(Stdio::null())
            .stdout(stdout)
            .stderr(captured.reopen().unwrap())
            .process_group(0)
            .spawn()
            .unwrap();
        Self {
            child,
            captured: Some(captured),
        }
    }

    pub fn pid(&self) -> i32 {
        i32::try_from(self.child.id()).unwrap()
    }

    pub fn wait(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                return Some(status);
            }
            if Instant::now() >= deadline {
                return None;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Runs `fitroom ARGS` to its end and returns its exit status and stdout (read on a
    /// thread, so a full pipe never stalls it); panics, showing the captured stderr, if it
    /// has not ended within `timeout`.
    pub fn run_to_end(args: &[String], timeout: Duration) -> (ExitStatus, String) {
        let mut launcher = Self::start(args, Stdio::piped());
        let mut stdout = launcher.child.stdout.take().unwrap();
        let reader = std::thread::spawn(move || {
            let mut text = String::new();
            let _ = std::io::Read::read_to_string(&mut stdout, &mut text);
            text
        });
        let status = launcher.wait(timeout).unwrap_or_else(|| {
            panic!("`fitroom {}` did not finish in {timeout:?}", args.join(" "))
        });
        (status, reader.join().unwrap())
    }
}

impl Drop for Launcher {
    fn drop(&mut self) {
        if self.child.try_wait().ok().flatten().is_none() {
            signal(self.pid(), libc::SIGTERM);
            if self.wait(Duration::from_secs(3)).is_none() {
                let _ = self.child.kill();
                let _ = self.child.wait();
            }
        }
        if std::thread::panicking()
            && let Some(captured) = &self.captured
        {
            let text = std::fs::read_to_string(captured.path()).unwrap_or_default();
            eprintln!("---- the launcher's stderr ----\n{text}---- end ----");
        }
    }
}

/// Waits until `f` holds, failing the test after `timeout`.
pub fn eventually(what: &str, timeout: Duration, mut f: impl FnMut() -> bool) {
    let deadline = Instant::now() + timeout;
    while !f() {
        assert!(
            Instant::now() < deadline,
            "timed out after {timeout:?}: {what}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

pub fn read_lines(path: &Path) -> Vec<SimulationParametersJson> {
    let Ok(text) = std::fs::read_to_string(path) else {
        return Vec::new();
    };
    // Only complete lines: the consumer may be appending the next one while this reads
    // (a reader of a regular file can see part of a write), and the piece after the last
    // newline is that line's beginning.
    let complete = text.rfind('\n').map_or("", |end| &text[..end]);
    complete
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// A short kiosk script: shoppers of 45 frames with 10 empty frames between, repeating.
pub fn kiosk_config(dir: &Path, isolation: &Isolation) -> PathBuf {
    let path = dir.join("fitroom.toml");
    let text = format!(
        r#"
[source.synthetic]
gap-frames = 10
repeat = true
[[source.synthetic.shoppers]]
sex = "male"
row = 0
frames = 45
label = 1
[[source.synthetic.shoppers]]
sex = "female"
row = 3
frames = 45
label = 2

[ipc]
service-root = "{}"
iceoryx2-prefix = "{}"
"#,
        isolation.root, isolation.prefix
    );
    std::fs::write(&path, text).unwrap();
    path
}

// ---- captured logs ----------------------------------------------------------------------

impl Launcher {
    /// Like [`Launcher::start`], with the launcher's stderr — and so its children's, which
    /// inherit it — written to the file `stderr` (created or truncated), at log level
    /// `info` whatever `RUST_LOG` says, so a test can look for its messages.
    pub fn start_with_stderr(args: &[String], stdout: Stdio, stderr: &Path) -> Self {
        let log = std::fs::File::create(stderr).unwrap();
        let child = Command::new(env!("CARGO_BIN_EXE_fitroom"))
            .args(args)
            .env("RUST_LOG", "info")
            .stdin(Stdio::null())
            .stdout(stdout)
            .stderr(log)
            .process_group(0)
            .spawn()
            .unwrap();
        Self {
            child,
            captured: None,
        }
    }
}

/// Prints a captured log (a launcher's stderr) when the test fails, that is, when it is
/// dropped while panicking: quiet when the test passes. Declare it before the
/// [`Launcher`] so the launcher stops (and its last lines are in) first.
pub struct ShowOnFailure(pub PathBuf);

impl Drop for ShowOnFailure {
    fn drop(&mut self) {
        if std::thread::panicking() {
            let text = std::fs::read_to_string(&self.0).unwrap_or_default();
            eprintln!("---- {} ----\n{text}---- end ----", self.0.display());
        }
    }
}

/// `fitroom run --config CONFIG --output OUTPUT --scheduling off`: the kiosks of the
/// tests that check what a kiosk outputs, not how it survives, which run beside other
/// tests' kiosks on the same cores.
pub fn run_args(config: &Path, output: &Path) -> Vec<String> {
    let mut args = scheduled_run_args(config, output);
    // The fault tests (kiosk_faults.rs, killed_during_creation.rs) run the kiosk's
    // default scheduling ([`scheduled_run_args`]). They ran with it off too until a
    // storm-test processor, SIGKILLed while it created a segment, left it at zero bytes
    // and the test's clean-up waited on it forever (iceoryx2's dead-node cleanup retries a
    // zero-sized mapping without a deadline); the dead-node cleanup now removes such
    // segments first (fitroom_transport::remove_unsized_segments), and kiosk_faults.rs
    // passed 5 of 5 runs with real-time scheduling on. tests/scheduling.rs tests the
    // scheduling itself.
    args.extend(["--scheduling".to_owned(), "off".to_owned()]);
    args
}

/// `fitroom run` with the configuration's `[scheduling]` (on by default).
pub fn scheduled_run_args(config: &Path, output: &Path) -> Vec<String> {
    vec![
        "run".to_owned(),
        "--config".to_owned(),
        config.display().to_string(),
        "--output".to_owned(),
        output.display().to_string(),
    ]
}
