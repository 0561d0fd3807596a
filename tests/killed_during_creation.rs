//! A pipeline process SIGKILLed while iceoryx2 creates its files (an OOM kill during
//! start-up): iceoryx2 0.10 creates each segment in `/dev/shm` before it sizes it, and a
//! process killed in between leaves a file of zero bytes that every later open of it —
//! iceoryx2's dead-node cleanup included — waited on forever (issue 12).
//!
//! The kills are real and land exactly there: the processor runs under ptrace(2), beside
//! a producer and a consumer, and is SIGKILLed at its n-th kill point, for n = 1, 2, …
//! until it gets through its start-up and measures: at the entry of each ftruncate(2) of
//! a segment (every kind it creates: service dynamic configs, data segments, connections,
//! event state), and, in the second test, right after each file or directory it creates
//! under /tmp/iceoryx2. After each kill the dead-node cleanup must end (a deadline tells a
//! hang from a slow machine), and at the end the kiosk must start. Linux only.

#![allow(clippy::unwrap_used)]

use std::os::unix::process::CommandExt as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use fitroom_transport::{FRAMES, Ipc, MEASUREMENTS, Transport};

mod support;

use support::*;

/// Where in a creation the traced process is killed.
#[derive(Clone, Copy, Debug)]
enum KillPoint {
    /// At the entry of an ftruncate(2) of a file `/dev/shm/PREFIX*` (iceoryx2's prefix
    /// management file, created once per prefix, aside): the segment exists, at zero
    /// bytes.
    Sizing,
    /// At the return of an openat(2) that created a file, or a mkdir(2), under
    /// `/tmp/iceoryx2`: a node's directory, its details or monitor files, a service's
    /// static config, a node's service or port tag — there, empty, at its initial
    /// permissions.
    Creation,
}

/// How a traced run ended.
#[derive(Debug)]
enum Traced {
    /// SIGKILLed at the n-th kill point, in the creation of this file.
    Killed(PathBuf),
    /// `stop` was set before the n-th kill point (the process got through its start-up).
    Stopped,
    /// The process ended by itself.
    Exited(i32),
}

/// The NUL-terminated string at `addr` in the memory of the stopped tracee `pid`.
fn tracee_string(pid: i32, addr: u64) -> Option<String> {
    use std::os::unix::fs::FileExt as _;
    let mem = std::fs::File::open(format!("/proc/{pid}/mem")).ok()?;
    let mut buf = vec![0u8; 4096];
    let n = mem.read_at(&mut buf, addr).ok()?;
    let end = buf[..n].iter().position(|b| *b == 0)?;
    Some(String::from_utf8_lossy(&buf[..end]).into_owned())
}

/// Which argument of system call `nr` is the path, when it is a mkdir(2).
fn mkdir_path_arg(nr: i64) -> Option<usize> {
    #[cfg(target_arch = "x86_64")]
    if nr == libc::SYS_mkdir {
        return Some(0);
    }
    (nr == libc::SYS_mkdirat).then_some(1)
}

/// Starts `fitroom ARGS` under ptrace(2) (its main thread, which creates the node and its
/// ports) with its stderr in `log`, and SIGKILLs it at its `n`-th kill point `at`, or
/// when `stop` is set. Runs on the calling thread, which must be the only one to wait for
/// the child (ptrace's tracer is this thread).
fn kill_at_nth(
    args: &[String],
    prefix: &str,
    at: KillPoint,
    n: usize,
    log: &Path,
    stop: &AtomicBool,
) -> Traced {
    let log = std::fs::File::create(log).unwrap();
    let mut command = Command::new(env!("CARGO_BIN_EXE_fitroom"));
    command
        .args(args)
        .env("RUST_LOG", "info")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(log)
        .process_group(0);
    // SAFETY: between fork and exec the closure only makes one async-signal-safe system
    // call, ptrace(PTRACE_TRACEME), which touches no memory of this process.
    unsafe {
        command.pre_exec(|| {
            if libc::ptrace(libc::PTRACE_TRACEME, 0, 0, 0) == -1 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    // Reaped by the waitpid(2) of every path out of the loop below, which ptrace needs
    // (Child::wait would not see the stops).
    #[expect(clippy::zombie_processes)]
    let child = command.spawn().unwrap();
    let pid = i32::try_from(child.id()).unwrap();
    let wait = || {
        let mut status = 0;
        // SAFETY: waits for this thread's own child only (its pid), writing `status`.
        let r = unsafe { libc::waitpid(pid, &mut status, libc::__WALL) };
        assert_eq!(r, pid, "waitpid: {}", std::io::Error::last_os_error());
        status
    };
    let kill_and_reap = || {
        signal(pid, libc::SIGKILL);
        loop {
            let status = wait();
            if libc::WIFEXITED(status) || libc::WIFSIGNALED(status) {
                break;
            }
        }
    };
    // The stop at exec, then every system call's entry and exit.
    let status = wait();
    assert!(libc::WIFSTOPPED(status), "the child did not stop at exec");
    // SAFETY: ptrace requests on this thread's own stopped tracee.
    let r = unsafe {
        libc::ptrace(
            libc::PTRACE_SETOPTIONS,
            pid,
            0,
            libc::PTRACE_O_TRACESYSGOOD | libc::PTRACE_O_EXITKILL,
        )
    };
    assert_eq!(
        r,
        0,
        "PTRACE_SETOPTIONS: {}",
        std::io::Error::last_os_error()
    );
    let shm_prefix = format!("/dev/shm/{prefix}");
    let mut seen = 0;
    let mut deliver = 0;
    // The system call whose return the next exit stop is, when it matters: an openat
    // that creates a file, or a mkdir of this path.
    let mut pending: Option<(u64, Option<String>)> = None;
    loop {
        if stop.load(Ordering::Relaxed) {
            kill_and_reap();
            return Traced::Stopped;
        }
        // SAFETY: as above.
        let r = unsafe { libc::ptrace(libc::PTRACE_SYSCALL, pid, 0, deliver) };
        assert_eq!(r, 0, "PTRACE_SYSCALL: {}", std::io::Error::last_os_error());
        deliver = 0;
        let status = wait();
        if libc::WIFEXITED(status) {
            return Traced::Exited(libc::WEXITSTATUS(status));
        }
        if libc::WIFSIGNALED(status) {
            return Traced::Exited(128 + libc::WTERMSIG(status));
        }
        if !libc::WIFSTOPPED(status) {
            continue;
        }
        let sig = libc::WSTOPSIG(status);
        if sig != (libc::SIGTRAP | 0x80) {
            // A signal for the child: deliver it.
            deliver = sig;
            continue;
        }
        // SAFETY: the tracee is in a syscall stop; the kernel fills `info` (at most its
        // size, which it is given).
        let mut info: libc::ptrace_syscall_info = unsafe { std::mem::zeroed() };
        let r = unsafe {
            libc::ptrace(
                libc::PTRACE_GET_SYSCALL_INFO,
                pid,
                std::mem::size_of::<libc::ptrace_syscall_info>(),
                &mut info as *mut libc::ptrace_syscall_info,
            )
        };
        assert!(
            r > 0,
            "PTRACE_GET_SYSCALL_INFO: {}",
            std::io::Error::last_os_error()
        );
        let hit = if info.op == libc::PTRACE_SYSCALL_INFO_ENTRY {
            // SAFETY: `op` says the entry member is the valid one.
            let entry = unsafe { info.u.entry };
            let nr = i64::try_from(entry.nr).unwrap_or(-1);
            match at {
                KillPoint::Sizing if nr == libc::SYS_ftruncate => {
                    std::fs::read_link(format!("/proc/{pid}/fd/{}", entry.args[0]))
                        .ok()
                        .filter(|target| {
                            let file = target.to_string_lossy();
                            file.starts_with(&shm_prefix) && !file.ends_with(".global_mgmt")
                        })
                }
                KillPoint::Creation if nr == libc::SYS_openat => {
                    let flags = i32::try_from(entry.args[2]).unwrap_or(0);
                    if flags & libc::O_CREAT != 0 {
                        pending = Some((entry.nr, None));
                    }
                    None
                }
                KillPoint::Creation if mkdir_path_arg(nr).is_some() => {
                    let path_arg = mkdir_path_arg(nr).unwrap_or(0);
                    pending = Some((entry.nr, tracee_string(pid, entry.args[path_arg])));
                    None
                }
                _ => None,
            }
        } else if info.op == libc::PTRACE_SYSCALL_INFO_EXIT {
            // SAFETY: `op` says the exit member is the valid one.
            let exit = unsafe { info.u.exit };
            match pending.take() {
                Some((nr, _)) if exit.is_error == 0 && nr == libc::SYS_openat as u64 => {
                    std::fs::read_link(format!("/proc/{pid}/fd/{}", exit.sval))
                        .ok()
                        .filter(|target| target.starts_with("/tmp/iceoryx2"))
                }
                Some((_, Some(dir))) if exit.is_error == 0 => {
                    Some(PathBuf::from(dir)).filter(|target| target.starts_with("/tmp/iceoryx2"))
                }
                _ => None,
            }
        } else {
            None
        };
        let Some(target) = hit else {
            continue;
        };
        seen += 1;
        if seen == n {
            kill_and_reap();
            return Traced::Killed(target);
        }
    }
}

/// The zero-byte files of `isolation` in /dev/shm.
fn zero_byte_segments(isolation: &Isolation) -> Vec<PathBuf> {
    let mut files = Vec::new();
    collect_files(Path::new("/dev/shm"), &isolation.prefix, &mut files);
    files.retain(|p| std::fs::metadata(p).is_ok_and(|m| m.len() == 0));
    files
}

/// Runs the dead-node cleanup the tests' own clean-up runs, on a thread, for at most
/// `deadline`. A cleanup that hangs (waiting on a zero-byte segment) fails the test; the
/// zero-byte files are then removed by hand first, which ends the wait, so neither that
/// thread nor the test's own clean-up hangs.
fn dead_node_cleanup_within(
    isolation: &Isolation,
    deadline: Duration,
) -> fitroom_transport::DeadNodeCleanup {
    let ipc = isolation.ipc();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(fitroom_transport::remove_dead_nodes(&ipc, "fitroom"));
    });
    match rx.recv_timeout(deadline) {
        Ok(report) => report.unwrap(),
        Err(_) => {
            let stuck = zero_byte_segments(isolation);
            for file in &stuck {
                let _ = std::fs::remove_file(file);
            }
            let _ = rx.recv_timeout(Duration::from_secs(10));
            panic!(
                "the dead-node cleanup did not end within {deadline:?}; zero-byte segments: {stuck:?}"
            );
        }
    }
}

/// Runs the processor beside a producer and a consumer (started by hand, as the kiosk
/// runs them, so that the test runs the processor itself under ptrace) and kills it at
/// its `n`-th kill point `at`, for n = 1, 2, … until a processor gets through its
/// start-up and measures; after each kill `after_kill` gets the file whose creation was
/// interrupted. Then stops the peers and checks that the kiosk starts on what the kills
/// left. Returns the files.
fn kill_at_each(
    name: &str,
    at: KillPoint,
    mut after_kill: impl FnMut(&Isolation, &Path),
) -> Vec<PathBuf> {
    // iceoryx2's own warnings of this process (the corrupted services its cleanup
    // removes) would make a passing test loud.
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    let _slot = PipelineSlot::take();
    let tmp = tempfile::tempdir().unwrap();
    let isolation = Isolation::new(name);
    let config = kiosk_config(tmp.path(), &isolation);
    let role = |role: &str| {
        let mut args = vec![
            role.to_owned(),
            "--config".to_owned(),
            config.display().to_string(),
        ];
        args.extend(isolation.args());
        args
    };
    let parameters = tmp.path().join("parameters.jsonl");
    let peers_log = tmp.path().join("peers.log");
    let _show_peers = ShowOnFailure(peers_log.clone());
    let producer = Launcher::start_with_stderr(&role("producer"), Stdio::null(), &peers_log);
    let mut consumer_args = role("consumer");
    consumer_args.extend(["--output".to_owned(), parameters.display().to_string()]);
    let consumer_log = tmp.path().join("consumer.log");
    let _show_consumer = ShowOnFailure(consumer_log.clone());
    let consumer = Launcher::start_with_stderr(&consumer_args, Stdio::null(), &consumer_log);

    // The peers first own their services (the producer creates the frames, the consumer
    // the measurements), as in a kiosk that restarts its processor.
    let transport = Transport::<Ipc>::open(&isolation.ipc(), "fitroom-test-probe").unwrap();
    eventually(
        "the producer and the consumer",
        Duration::from_secs(30),
        || {
            let frames = transport.ports_of(FRAMES).ok().flatten();
            let measurements = transport.ports_of(MEASUREMENTS).ok().flatten();
            frames.is_some_and(|p| p.writers == 1) && measurements.is_some_and(|p| p.readers == 1)
        },
    );
    drop(transport);

    let processor_log = tmp.path().join("processor.log");
    let _show_processor = ShowOnFailure(processor_log.clone());
    let mut killed = Vec::new();
    for n in 1.. {
        assert!(
            n <= 100,
            "the processor never got through its start-up: {killed:?}"
        );
        // Parameters flowing with this processor: it got through its start-up.
        let lines_before = read_lines(&parameters).len();
        let stop = Arc::new(AtomicBool::new(false));
        let tracer = {
            let args = role("processor");
            let prefix = isolation.prefix.clone();
            let log = processor_log.clone();
            let stop = Arc::clone(&stop);
            std::thread::spawn(move || kill_at_nth(&args, &prefix, at, n, &log, &stop))
        };
        let start = Instant::now();
        while !tracer.is_finished() {
            if read_lines(&parameters).len() > lines_before {
                stop.store(true, Ordering::Relaxed);
            }
            assert!(
                start.elapsed() < Duration::from_secs(90),
                "a traced processor neither reached its kill point {n} ({at:?}) nor measured"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        match tracer.join().unwrap() {
            Traced::Stopped => break,
            Traced::Exited(code) => panic!("the traced processor ended by itself ({code})"),
            Traced::Killed(file) => {
                after_kill(&isolation, &file);
                killed.push(file);
            }
        }
    }
    assert!(
        zero_byte_segments(&isolation).is_empty(),
        "{:?}",
        zero_byte_segments(&isolation)
    );
    drop(producer);
    drop(consumer);
    // And the kiosk starts on what the kills left.
    let log = tmp.path().join("kiosk.log");
    let _show = ShowOnFailure(log.clone());
    let output = tmp.path().join("kiosk.jsonl");
    let _kiosk =
        Launcher::start_with_stderr(&scheduled_run_args(&config, &output), Stdio::null(), &log);
    eventually("parameters from the kiosk", Duration::from_secs(60), || {
        !read_lines(&output).is_empty()
    });
    killed
}

#[test]
fn a_processor_killed_before_sizing_any_of_its_segments_never_hangs_the_cleanup_or_the_next_start()
{
    let mut removed_here = 0;
    let killed = kill_at_each("sizing", KillPoint::Sizing, |isolation, file| {
        // The state a kill during creation leaves: the file, created, of 0 bytes — unless
        // a peer's own dead-node cleanup removed it already.
        let len = std::fs::metadata(file).map(|m| m.len());
        assert!(
            matches!(&len, Ok(0))
                || len
                    .as_ref()
                    .is_err_and(|e| e.kind() == std::io::ErrorKind::NotFound),
            "{}: {len:?}",
            file.display()
        );
        let report = dead_node_cleanup_within(isolation, Duration::from_secs(60));
        assert!(!file.exists(), "{} not removed: {report:?}", file.display());
        if report.unsized_segments.iter().any(|f| f == file) {
            removed_here += 1;
        }
    });
    for kind in [".dynamic", ".data", ".connection", ".event_mgmt"] {
        assert!(
            killed.iter().any(|f| f.to_string_lossy().ends_with(kind)),
            "no kill during the creation of a {kind} segment: {killed:?}"
        );
    }
    assert!(
        removed_here > 0,
        "the cleanup reported none of the segments it removed: {killed:?}"
    );
}

/// What else a kill during creation leaves — a node's directory, its details and
/// monitor files, a static service config, a service or port tag, each empty at its
/// initial permissions — never hangs the cleanup nor keeps the processor from starting.
/// (iceoryx2 leaves some of them behind, the node's directory with an empty tag: a few
/// bytes in /tmp/iceoryx2/nodes per such kill, and one warning of the cleanup.)
#[test]
fn a_processor_killed_right_after_creating_any_of_its_files_never_hangs_the_cleanup_or_the_next_start()
 {
    let killed = kill_at_each("created", KillPoint::Creation, |isolation, _| {
        let _ = dead_node_cleanup_within(isolation, Duration::from_secs(60));
    });
    assert!(
        killed
            .iter()
            .any(|f| f.parent() == Some(Path::new("/tmp/iceoryx2/nodes"))
                && !f.to_string_lossy().contains('.')),
        "no kill right after a node's directory was made: {killed:?}"
    );
    for kind in [
        "node.details",
        ".node_monitor",
        ".node_monitor_context",
        ".node_monitor_owner_lock",
        ".service_tag",
        ".port_tag",
        ".service",
    ] {
        assert!(
            killed.iter().any(|f| f.to_string_lossy().ends_with(kind)),
            "no kill right after the creation of a {kind} file: {killed:?}"
        );
    }
}
