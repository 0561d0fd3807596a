//! A kiosk on a hostile machine or with a careless operator (issue 26): an output nobody
//! reads, stray signals, files another user controls, and a squatted iceoryx2 file. Each
//! test runs real processes in its own service root and iceoryx2 prefix, captures their
//! logs (shown only when it fails), and stops what it started.

#![allow(clippy::unwrap_used)]

use std::collections::BTreeSet;
use std::os::fd::{FromRawFd as _, OwnedFd};
use std::path::Path;
use std::process::Stdio;
use std::time::Duration;

use fitroom_transport::{Ipc, ReaderRole, SIMULATION_PARAMETERS, Transport};

mod support;

use support::*;

/// Waits until a simulator that joins now (a tap on the parameters hop) has received
/// `count` distinct windows (session, window), failing after `timeout`.
fn simulator_receives(isolation: &Isolation, count: usize, timeout: Duration) {
    let transport = Transport::<Ipc>::open(&isolation.ipc(), "fitroom-test-simulator").unwrap();
    let mut parameters = None;
    // The consumer creates the service as it starts.
    eventually("the parameters service", timeout, || {
        parameters = transport
            .reader(SIMULATION_PARAMETERS, ReaderRole::Tap)
            .ok();
        parameters.is_some()
    });
    let parameters = parameters.unwrap();
    let mut seen = BTreeSet::new();
    eventually(
        &format!("{count} windows on a simulator that joined the running kiosk"),
        timeout,
        || {
            while let Some(key) = parameters.take(|(), p| (p.session, p.window)).unwrap() {
                seen.insert(key);
            }
            seen.len() >= count
        },
    );
}

/// Stops the kiosk with SIGTERM; it must exit 0, promptly.
fn stop(launcher: &mut Launcher) {
    signal(launcher.pid(), libc::SIGTERM);
    let status = launcher
        .wait(Duration::from_secs(10))
        .expect("no shutdown after SIGTERM");
    assert!(status.success(), "{status}");
}

/// `fitroom run --config CONFIG --scheduling off` and `extra`.
fn run_args_with(config: &Path, extra: &[&str]) -> Vec<String> {
    let mut args = vec![
        "run".to_owned(),
        "--config".to_owned(),
        config.display().to_string(),
        "--scheduling".to_owned(),
        "off".to_owned(),
    ];
    args.extend(extra.iter().map(|s| (*s).to_owned()));
    args
}

fn mkfifo(path: &Path) {
    let c = std::ffi::CString::new(path.as_os_str().as_encoded_bytes()).unwrap();
    // SAFETY: mkfifo(3) on a NUL-terminated path this test owns.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
}

/// A pipe whose write end is already full: the first write to it blocks (until the read
/// end, which this test never reads, is read). Returns (read end, write end).
fn full_pipe() -> (OwnedFd, OwnedFd) {
    let mut fds = [0; 2];
    // SAFETY: pipe2(2) writes two descriptors into the array it is given.
    assert_eq!(
        unsafe { libc::pipe2(fds.as_mut_ptr(), libc::O_NONBLOCK) },
        0
    );
    // SAFETY: both descriptors were just created and are owned by nobody else.
    let (read, write) = unsafe { (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1])) };
    let chunk = [b'x'; 4096];
    loop {
        // SAFETY: write(2) from a live buffer to a descriptor owned here.
        let n = unsafe { libc::write(fds[1], chunk.as_ptr().cast(), chunk.len()) };
        if n < 0 {
            assert_eq!(
                std::io::Error::last_os_error().raw_os_error(),
                Some(libc::EAGAIN)
            );
            break;
        }
    }
    // Blocking again, as a shell's pipe is: the kiosk's writes wait, they do not fail.
    for fd in fds {
        // SAFETY: fcntl(2) on descriptors owned here.
        unsafe {
            let flags = libc::fcntl(fd, libc::F_GETFL);
            assert_eq!(libc::fcntl(fd, libc::F_SETFL, flags & !libc::O_NONBLOCK), 0);
        }
    }
    (read, write)
}

/// `fitroom run | sleep 600`: stdout a pipe nobody reads. The consumer's writes to it
/// block; the parameters must still reach a simulator, and the kiosk must stop cleanly.
#[test]
fn stdout_a_pipe_nobody_reads_never_stops_the_parameters() {
    let _slot = PipelineSlot::take();
    let tmp = tempfile::tempdir().unwrap();
    let isolation = Isolation::new("stdpipe");
    let config = kiosk_config(tmp.path(), &isolation);
    let log = tmp.path().join("run.log");
    let _show = ShowOnFailure(log.clone());
    let (_read_end, write_end) = full_pipe();
    let mut launcher =
        Launcher::start_with_stderr(&run_args_with(&config, &[]), Stdio::from(write_end), &log);
    simulator_receives(&isolation, 4, Duration::from_secs(60));
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(!text.contains("a process died"), "{text}");
    stop(&mut launcher);
}

/// `--output` a FIFO without a reader: opening it would wait forever. The kiosk starts,
/// the parameters reach a simulator, and the log names the FIFO.
#[test]
fn output_a_fifo_without_a_reader_is_named_and_never_stops_the_parameters() {
    let _slot = PipelineSlot::take();
    let tmp = tempfile::tempdir().unwrap();
    let isolation = Isolation::new("fifo");
    let config = kiosk_config(tmp.path(), &isolation);
    let fifo = tmp.path().join("parameters.fifo");
    mkfifo(&fifo);
    let log = tmp.path().join("run.log");
    let _show = ShowOnFailure(log.clone());
    let fifo_arg = fifo.display().to_string();
    let mut launcher = Launcher::start_with_stderr(
        &run_args_with(&config, &["--output", &fifo_arg]),
        Stdio::null(),
        &log,
    );
    simulator_receives(&isolation, 3, Duration::from_secs(60));
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(
        text.contains(&format!("cannot open {fifo_arg}")) && text.contains("FIFO with no reader"),
        "{text}"
    );
    stop(&mut launcher);
}

// ---- stray signals ----------------------------------------------------------------------

/// Signals nothing but a stray `kill` sends a kiosk (the README: only SIGTERM and SIGINT
/// end a process; these are ignored).
const STRAY: [(i32, &str); 13] = [
    (libc::SIGHUP, "SIGHUP"),
    (libc::SIGUSR1, "SIGUSR1"),
    (libc::SIGUSR2, "SIGUSR2"),
    (libc::SIGALRM, "SIGALRM"),
    (libc::SIGVTALRM, "SIGVTALRM"),
    (libc::SIGPROF, "SIGPROF"),
    (libc::SIGIO, "SIGIO"),
    (libc::SIGPWR, "SIGPWR"),
    (libc::SIGPIPE, "SIGPIPE"),
    (libc::SIGSTKFLT, "SIGSTKFLT"),
    (libc::SIGXCPU, "SIGXCPU"),
    (libc::SIGXFSZ, "SIGXFSZ"),
    (libc::SIGWINCH, "SIGWINCH"),
];

#[test]
fn stray_signals_to_the_launcher_or_a_child_end_nothing() {
    let _slot = PipelineSlot::take();
    let tmp = tempfile::tempdir().unwrap();
    let isolation = Isolation::new("stray");
    let config = kiosk_config(tmp.path(), &isolation);
    let output = tmp.path().join("parameters.jsonl");
    let log = tmp.path().join("run.log");
    let _show = ShowOnFailure(log.clone());
    let output_arg = output.display().to_string();
    let mut launcher = Launcher::start_with_stderr(
        &run_args_with(&config, &["--output", &output_arg]),
        Stdio::null(),
        &log,
    );
    eventually("parameters flowing", Duration::from_secs(40), || {
        !read_lines(&output).is_empty()
    });
    let roles = ["producer", "processor", "consumer"];
    let before: Vec<Vec<i32>> = roles.iter().map(|r| isolation.pids(r)).collect();
    for pids in &before {
        assert_eq!(pids.len(), 1, "{before:?}");
    }
    let mut targets = vec![("launcher", launcher.pid())];
    targets.extend(roles.iter().zip(&before).map(|(r, p)| (*r, p[0])));
    for (number, name) in STRAY {
        for (who, pid) in &targets {
            signal(*pid, number);
            // Each signal on its own, so that a death names its signal.
            std::thread::sleep(Duration::from_millis(50));
            assert!(
                launcher.child.try_wait().unwrap().is_none(),
                "{name} to the {who} ended the launcher"
            );
            let now: Vec<Vec<i32>> = roles.iter().map(|r| isolation.pids(r)).collect();
            assert_eq!(now, before, "{name} to the {who} ended a process");
        }
    }
    // Still measuring: new windows after the signals.
    let lines = read_lines(&output).len();
    eventually("windows after the signals", Duration::from_secs(30), || {
        read_lines(&output).len() >= lines + 2
    });
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(!text.contains("a process died"), "{text}");
    // And SIGTERM still ends it, the normal way.
    stop(&mut launcher);
}

// ---- files another user controls ---------------------------------------------------------

const NOBODY: u32 = 65534;

/// Whether this test runs as root (CI does); the other-user tests need it to act as
/// another user (`setpriv`).
fn is_root() -> bool {
    // SAFETY: geteuid(2) has no preconditions.
    let root = unsafe { libc::geteuid() } == 0;
    if !root {
        eprintln!("skipped: acting as another user (setpriv) needs root");
    }
    root
}

/// Runs `program ARGS` as user and group 65534 (nobody), which must succeed.
fn as_nobody(program: &str, args: &[&str]) {
    let out = std::process::Command::new("setpriv")
        .args([
            format!("--reuid={NOBODY}"),
            format!("--regid={NOBODY}"),
            "--clear-groups".to_owned(),
        ])
        .arg(program)
        .args(args)
        .output()
        .expect("setpriv (util-linux) is needed");
    assert!(
        out.status.success(),
        "as nobody: {program} {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn chmod(path: &Path, mode: u32) {
    use std::os::unix::fs::PermissionsExt as _;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode)).unwrap();
}

/// A world-writable sticky directory (a /tmp of the test's own) inside `tmp`, which
/// nobody can reach.
fn shared_tmp(tmp: &Path) -> std::path::PathBuf {
    chmod(tmp, 0o755);
    let shared = tmp.join("shared");
    std::fs::create_dir(&shared).unwrap();
    chmod(&shared, 0o1777);
    shared
}

/// Runs `fitroom run` with `TMPDIR=tmpdir` to its end (it must end within 30 s):
/// its exit status and its log.
fn run_with_tmpdir(config: &Path, tmpdir: &Path, log: &Path) -> (std::process::ExitStatus, String) {
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_fitroom"))
        .args(run_args_with(config, &["--output", "/dev/null"]))
        .env("TMPDIR", tmpdir)
        .env("RUST_LOG", "info")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(log).unwrap())
        .spawn()
        .unwrap();
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if std::time::Instant::now() >= deadline {
            signal(i32::try_from(child.id()).unwrap(), libc::SIGTERM);
            std::thread::sleep(Duration::from_secs(2));
            let _ = child.kill();
            let _ = child.wait();
            panic!("`fitroom run` did not refuse the lock directory: it started");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    (status, std::fs::read_to_string(log).unwrap())
}

/// The lock file's name for `isolation` (`instance_lock::lock_path`'s).
fn lock_name(isolation: &Isolation) -> String {
    format!("{}{}.lock", isolation.prefix, isolation.root)
}

/// Another user creates the lock directory first (after a boot), with the lock file a
/// link to a file of ours: the launcher refuses, naming the directory, and the file the
/// link points to is untouched.
#[test]
fn a_lock_directory_another_user_created_is_refused_and_its_links_never_followed() {
    if !is_root() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let shared = shared_tmp(tmp.path());
    let isolation = Isolation::new("lockdir");
    let config = kiosk_config(tmp.path(), &isolation);
    let victim = tmp.path().join("victim");
    std::fs::write(&victim, "precious\n").unwrap();
    let dir = shared.join("fitroom-0");
    let dir_arg = dir.display().to_string();
    as_nobody("mkdir", &["-m", "0755", &dir_arg]);
    let link = dir.join(lock_name(&isolation));
    as_nobody(
        "ln",
        &[
            "-s",
            &victim.display().to_string(),
            &link.display().to_string(),
        ],
    );
    let log = tmp.path().join("run.log");
    let _show = ShowOnFailure(log.clone());
    let (status, text) = run_with_tmpdir(&config, &shared, &log);
    assert!(!status.success(), "{text}");
    assert!(
        text.contains(&format!(
            "the lock directory {dir_arg} belongs to user {NOBODY}"
        )),
        "{text}"
    );
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), "precious\n");
    assert!(isolation.all_pids().is_empty(), "a process was started");

    // The directory itself a link (to one of nobody's).
    std::fs::remove_file(&link).unwrap();
    std::fs::remove_dir(&dir).unwrap();
    let elsewhere = shared.join("elsewhere");
    as_nobody("mkdir", &["-m", "0777", &elsewhere.display().to_string()]);
    as_nobody("ln", &["-s", &elsewhere.display().to_string(), &dir_arg]);
    let (status, text) = run_with_tmpdir(&config, &shared, &log);
    assert!(!status.success(), "{text}");
    assert!(
        text.contains(&format!("the lock directory {dir_arg} is a symbolic link")),
        "{text}"
    );
    assert_eq!(std::fs::read_dir(&elsewhere).unwrap().count(), 0);
}

/// Our own lock directory, with a link as the lock file (however it got there): never
/// followed (O_NOFOLLOW), the launcher refuses naming it.
#[test]
fn a_lock_file_that_is_a_link_is_never_followed() {
    let tmp = tempfile::tempdir().unwrap();
    let isolation = Isolation::new("locklnk");
    let config = kiosk_config(tmp.path(), &isolation);
    // SAFETY: geteuid(2) has no preconditions.
    let uid = unsafe { libc::geteuid() };
    let dir = tmp.path().join(format!("fitroom-{uid}"));
    std::fs::create_dir(&dir).unwrap();
    chmod(&dir, 0o700);
    let victim = tmp.path().join("victim");
    std::fs::write(&victim, "precious\n").unwrap();
    let link = dir.join(lock_name(&isolation));
    std::os::unix::fs::symlink(&victim, &link).unwrap();
    let log = tmp.path().join("run.log");
    let _show = ShowOnFailure(log.clone());
    let (status, text) = run_with_tmpdir(&config, tmp.path(), &log);
    assert!(!status.success(), "{text}");
    assert!(
        text.contains(&format!(
            "the lock file {} is a symbolic link",
            link.display()
        )),
        "{text}"
    );
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), "precious\n");
}

/// `--output` a link another user planted, to a file of ours that ends in a partial line:
/// the kiosk runs (the parameters reach a simulator), says the output is a link, and
/// neither appends to the target nor moves its last line aside.
#[test]
fn output_a_planted_link_is_refused_and_its_target_untouched() {
    if !is_root() {
        return;
    }
    let _slot = PipelineSlot::take();
    let tmp = tempfile::tempdir().unwrap();
    let shared = shared_tmp(tmp.path());
    let isolation = Isolation::new("outlink");
    let config = kiosk_config(tmp.path(), &isolation);
    let victim = tmp.path().join("victim.conf");
    let text = "setting = 1\nunterminated";
    std::fs::write(&victim, text).unwrap();
    let output = shared.join("parameters.jsonl");
    as_nobody(
        "ln",
        &[
            "-s",
            &victim.display().to_string(),
            &output.display().to_string(),
        ],
    );
    let log = tmp.path().join("run.log");
    let _show = ShowOnFailure(log.clone());
    let output_arg = output.display().to_string();
    let mut launcher = Launcher::start_with_stderr(
        &run_args_with(&config, &["--output", &output_arg]),
        Stdio::null(),
        &log,
    );
    simulator_receives(&isolation, 3, Duration::from_secs(60));
    stop(&mut launcher);
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), text);
    let mut partial = victim.as_os_str().to_owned();
    partial.push(".partial");
    assert!(!Path::new(&partial).exists());
    let mut partial = output.as_os_str().to_owned();
    partial.push(".partial");
    assert!(!Path::new(&partial).exists());
    let log_text = std::fs::read_to_string(&log).unwrap();
    assert!(
        log_text.contains(&format!("cannot open {output_arg}: it is a symbolic link")),
        "{log_text}"
    );
}

// ---- a squatted iceoryx2 management file --------------------------------------------------

/// Another user's zero-byte management file of the kiosk's prefix (mode 0666 in iceoryx2,
/// so anyone may create it first): `fitroom run` names it and exits non-zero at once.
#[test]
fn a_squatted_zero_byte_management_file_is_reported_by_the_launcher_by_path() {
    if !is_root() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let isolation = Isolation::new("squat");
    let config = kiosk_config(tmp.path(), &isolation);
    let path = format!(
        "/dev/shm/{}9204dd183d1c4d8e1ff592a30766ffa6765aa8b5_node.0_10_0.global_mgmt",
        isolation.prefix
    );
    as_nobody("touch", &[&path]);
    let log = tmp.path().join("run.log");
    let _show = ShowOnFailure(log.clone());
    let mut launcher =
        Launcher::start_with_stderr(&run_args_with(&config, &[]), Stdio::null(), &log);
    let status = launcher.wait(Duration::from_secs(20));
    let _ = std::fs::remove_file(&path);
    let status = status.expect("the launcher hung on another user's management file");
    assert!(!status.success());
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(
        text.contains(&path) && text.contains(&format!("belongs to user {NOBODY}")),
        "{text}"
    );
    assert!(isolation.all_pids().is_empty(), "a process was started");
}

// ---- the metrics endpoint -----------------------------------------------------------------

/// The status line and body of `GET path` at `addr`, or `None` when it does not answer.
fn get(addr: &str, path: &str) -> Option<(String, String)> {
    use std::io::{Read as _, Write as _};
    let addr_parsed: std::net::SocketAddr = addr.parse().unwrap();
    let mut stream =
        std::net::TcpStream::connect_timeout(&addr_parsed, Duration::from_secs(2)).ok()?;
    stream
        .set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    write!(stream, "GET {path} HTTP/1.1\r\nHost: {addr}\r\n\r\n").ok()?;
    let mut response = String::new();
    stream.read_to_string(&mut response).ok()?;
    let (head, body) = response.split_once("\r\n\r\n")?;
    Some((head.lines().next()?.to_owned(), body.to_owned()))
}

/// Descriptors `fitroom status --prometheus` may open in this test.
const EXPORTER_FDS: u64 = 128;

/// Many more connections than the exporter has descriptors, each dribbling its request
/// a byte at a time: it keeps accepting (EMFILE is temporary), caps and times them out,
/// and answers a fresh scrape while they are still open, and after.
#[test]
fn the_metrics_endpoint_survives_a_flood_of_dribbling_connections() {
    use std::io::Write as _;
    use std::os::unix::process::CommandExt as _;
    let isolation = Isolation::new("promfd");
    let addr = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        l.local_addr().unwrap().to_string()
    };
    let stderr = tempfile::NamedTempFile::new().unwrap();
    let log = stderr.path().to_owned();
    let _show = ShowOnFailure(log);
    let mut command = std::process::Command::new(env!("CARGO_BIN_EXE_fitroom"));
    command
        .arg("status")
        .args(isolation.args())
        .args(["--prometheus", &addr])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(stderr.reopen().unwrap());
    // SAFETY: setrlimit(2) is async-signal-safe and touches only the child's limits.
    unsafe {
        command.pre_exec(|| {
            let limit = libc::rlimit {
                rlim_cur: EXPORTER_FDS,
                rlim_max: EXPORTER_FDS,
            };
            if libc::setrlimit(libc::RLIMIT_NOFILE, &limit) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    /// Ends the exporter whatever happens.
    struct Stop(std::process::Child);
    impl Drop for Stop {
        fn drop(&mut self) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
    let mut exporter = Stop(command.spawn().unwrap());
    eventually("the endpoint answering", Duration::from_secs(30), || {
        get(&addr, "/metrics").is_some_and(|(status, _)| status.contains("200"))
    });
    let addr_parsed: std::net::SocketAddr = addr.parse().unwrap();
    let mut flood = Vec::new();
    for _ in 0..3 * EXPORTER_FDS {
        if let Ok(mut c) =
            std::net::TcpStream::connect_timeout(&addr_parsed, Duration::from_millis(500))
        {
            let _ = c.write_all(b"G");
            flood.push(c);
        }
    }
    let dribbling = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(true));
    let keep = std::sync::Arc::clone(&dribbling);
    let dribbler = std::thread::spawn(move || {
        while keep.load(std::sync::atomic::Ordering::Relaxed) {
            for c in &mut flood {
                let _ = c.write_all(b"E");
            }
            std::thread::sleep(Duration::from_millis(200));
        }
        flood.len()
    });
    let exporter_alive = |e: &mut std::process::Child| e.try_wait().unwrap().is_none();
    eventually(
        "a fresh scrape answered during the flood",
        Duration::from_secs(60),
        || {
            assert!(exporter_alive(&mut exporter.0), "the exporter ended");
            get(&addr, "/metrics").is_some_and(|(status, _)| status.contains("200"))
        },
    );
    dribbling.store(false, std::sync::atomic::Ordering::Relaxed);
    let opened = dribbler.join().unwrap();
    assert!(opened as u64 > EXPORTER_FDS, "only {opened} connections");
    eventually("a scrape after the flood", Duration::from_secs(30), || {
        get(&addr, "/metrics").is_some_and(|(status, _)| status.contains("200"))
    });
    assert!(exporter_alive(&mut exporter.0), "the exporter ended");
}

// ---- values that pass and then measure nothing -------------------------------------------

/// `fitroom ARGS` with no process of its own expected: its exit status and stderr.
fn fitroom(args: &[&str]) -> (std::process::ExitStatus, String) {
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_fitroom"))
        .args(args)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    (
        output.status,
        String::from_utf8_lossy(&output.stderr).into_owned(),
    )
}

/// Fault parameters of NaN, inf, negative or a probability above 1, a camera in the sky,
/// and a service root and prefix too long for the lock file's name: `fitroom config`
/// refuses each, naming the key (before, each was accepted and the kiosk measured nothing
/// or `run` failed with "File name too long").
#[test]
fn config_refuses_values_that_would_measure_nothing_naming_the_key() {
    let tmp = tempfile::tempdir().unwrap();
    // A valid iceoryx2 service root and prefix (each alone is fine), whose lock file name
    // `<prefix><root>.lock` is 259 bytes.
    let long_root = "r".repeat(222);
    let isolation = Isolation::new("longrt");
    let long_prefix: String = format!("{:x<32}", isolation.prefix)
        .chars()
        .take(32)
        .collect();
    let long_ipc =
        format!("[ipc]\nservice-root = \"{long_root}\"\niceoryx2-prefix = \"{long_prefix}\"\n");
    let cases: Vec<(String, &str)> = vec![
        (
            "[source.synthetic.faults.lost-joints]\nprobability = nan\n".to_owned(),
            "source.synthetic.faults.lost-joints.probability",
        ),
        (
            "[source.synthetic.faults.edge-dropout]\nprobability = 1.5\n".to_owned(),
            "source.synthetic.faults.edge-dropout.probability",
        ),
        (
            "[source.synthetic.faults.flying-pixels]\nprobability = -0.1\n".to_owned(),
            "source.synthetic.faults.flying-pixels.probability",
        ),
        (
            "[source.synthetic.faults.depth-noise]\ncoefficient-per-m = -1.0\n".to_owned(),
            "source.synthetic.faults.depth-noise.coefficient-per-m",
        ),
        (
            "[source.synthetic.faults.sway]\namplitude-mm = inf\n".to_owned(),
            "source.synthetic.faults.sway.amplitude-mm",
        ),
        (
            "[source.synthetic.faults.joint-jitter]\nsigma-mm = nan\n".to_owned(),
            "source.synthetic.faults.joint-jitter.sigma-mm",
        ),
        (
            "[source.synthetic]\ncamera-height-mm = 1e30\n".to_owned(),
            "source.synthetic.camera-height-mm",
        ),
        (long_ipc.clone(), "ipc.service-root"),
    ];
    for (i, (text, expected)) in cases.iter().enumerate() {
        let path = tmp.path().join(format!("case{i}.toml"));
        std::fs::write(&path, text).unwrap();
        let (status, stderr) = fitroom(&["config", path.to_str().unwrap()]);
        assert!(!status.success(), "{text:?} was accepted");
        assert!(stderr.contains(expected), "{text:?}: {stderr}");
    }
    // The same root and prefix given on the command line: `run` refuses them before any
    // process starts.
    let (status, stderr) = fitroom(&[
        "run",
        "--service-root",
        &long_root,
        "--iceoryx2-prefix",
        &long_prefix,
        "--output",
        "/dev/null",
    ]);
    assert!(!status.success());
    assert!(
        stderr.contains("ipc.service-root") && stderr.contains("lock file name"),
        "{stderr}"
    );
    let mut started = Vec::new();
    collect_files(Path::new("/dev/shm"), &long_prefix, &mut started);
    assert!(started.is_empty(), "{started:?}");
}
