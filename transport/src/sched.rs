//! Scheduling for the sensor path: what a pipeline process asks of the OS for the thread
//! that runs its event loop, from the configuration's `[scheduling]` (and the command
//! line's overrides):
//!
//! - `policy`: `fifo` or `rr` (real time, `SCHED_FIFO`/`SCHED_RR`, at `priority`),
//!   `nice` (the normal policy at `nice`), or `off`. Needs `CAP_SYS_NICE` or
//!   `RLIMIT_RTPRIO` ≥ `priority` (real time), `RLIMIT_NICE` ≥ 20 − `nice` (a negative
//!   nice value);
//! - `cpus`: the CPUs the thread may run on (empty: all);
//! - `mlockall`: every page of the process locked in memory, current and future, so a
//!   page fault never lands in the frame path. Needs `CAP_IPC_LOCK` or `RLIMIT_MEMLOCK`
//!   above the process's size; with a finite limit and no capability only the current
//!   mappings are locked (a later mapping beyond the limit would fail);
//! - `prefault`: the process's iceoryx2 shared-memory mappings (its prefix's files in
//!   `/dev/shm`) populated up front (`MADV_POPULATE_WRITE`/`_READ`, Linux ≥ 5.14), so the
//!   first touch of each rotating sample does not fault.
//!
//! - `spin-before-frame-us`: the processor sleeps until this long before its next frame
//!   is due and then polls for it, at most twice this long per frame (see
//!   [`crate::pacing`]); 0: it only sleeps on the frame's wake-up event.
//!
//! An option the OS refuses is one notice line and the process runs on without it;
//! nothing here is fatal. The shells open every port and service first and only then
//! apply the options ([`open_then_apply`]): a process at a real-time priority that waits
//! inside iceoryx2's open (which sleeps and retries while another process creates the
//! service) must not hold off, on two cores, the process that is creating it. They call
//! [`prefault`] after that and once after their first sample (a reader maps its
//! writer's segment when it connects).

use std::sync::atomic::{AtomicBool, Ordering};

use serde::{Deserialize, Serialize};

/// The highest real-time priority accepted: below the kernel's interrupt threads (50),
/// so a busy pipeline never holds off a device's interrupts.
pub const MAX_PRIORITY: u32 = 49;

/// The longest `spin-before-frame-us` accepted: the processor then polls at most 4 ms of
/// each frame period (12 % of a core at 30 fps), so a real-time process that polls can
/// never take a core from the rest of the machine for long.
pub const MAX_SPIN_BEFORE_FRAME_US: u32 = 2_000;

/// How the hot thread is scheduled.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Policy {
    /// `SCHED_FIFO` at `priority`: runs until it blocks, before every normal thread.
    #[default]
    Fifo,
    /// `SCHED_RR` at `priority`: as `fifo`, round-robin among equal priorities.
    Rr,
    /// The normal policy at `nice`.
    Nice,
    /// Whatever the process inherited.
    Off,
}

impl Policy {
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Policy::Fifo => "SCHED_FIFO",
            Policy::Rr => "SCHED_RR",
            Policy::Nice => "nice",
            Policy::Off => "off",
        }
    }
}

/// `[scheduling]`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
pub struct SchedulingConfig {
    pub policy: Policy,
    /// `fifo`/`rr`: 1..=[`MAX_PRIORITY`].
    pub priority: u32,
    /// `nice`: -20..=19.
    pub nice: i32,
    /// CPU numbers the hot thread may run on; empty: all.
    pub cpus: Vec<usize>,
    pub mlockall: bool,
    pub prefault: bool,
    /// The processor's poll before each expected frame, µs (0: off); it polls from this
    /// long before the frame is due until this long after, then sleeps on the event.
    /// 0..=[`MAX_SPIN_BEFORE_FRAME_US`].
    pub spin_before_frame_us: u32,
}

impl Default for SchedulingConfig {
    /// On: `SCHED_FIFO` at priority 10, every CPU, `mlockall`, pre-faulted segments, the
    /// processor's poll from 500 µs before each expected frame.
    fn default() -> Self {
        Self {
            policy: Policy::Fifo,
            priority: 10,
            nice: -10,
            cpus: Vec::new(),
            mlockall: true,
            prefault: true,
            spin_before_frame_us: DEFAULT_SPIN_BEFORE_FRAME_US,
        }
    }
}

/// `spin-before-frame-us` when `[scheduling]` does not say: at 30 fps the processor then
/// polls at most 1 ms of each 33 ms frame period (3 % of a core), and the hand-off drops
/// from the wake-up of a sleeping process to the poll (docs/performance.md has the runs).
pub const DEFAULT_SPIN_BEFORE_FRAME_US: u32 = 500;

/// A `[scheduling]` value outside its range; the message names the field.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SchedulingError {
    #[error(
        "scheduling.priority = {0} is outside 1..={MAX_PRIORITY} (the real-time priority of \
         policy \"fifo\"/\"rr\", kept below the kernel's interrupt threads at 50)"
    )]
    Priority(u32),
    #[error("scheduling.nice = {0} is outside -20..=19")]
    Nice(i32),
    #[error("scheduling.cpus: CPU {0} is not a CPU number (0..{max})", max = libc::CPU_SETSIZE)]
    Cpu(usize),
    #[error("scheduling.cpus lists CPU {0} twice")]
    DuplicateCpu(usize),
    #[error(
        "scheduling.spin-before-frame-us = {0} is above {MAX_SPIN_BEFORE_FRAME_US} (the \
         processor polls at most twice this long per frame; 0 turns the poll off)"
    )]
    Spin(u32),
}

impl SchedulingConfig {
    /// Every field in its range (the priority only matters for `fifo`/`rr`, the nice
    /// value only for `nice`, but both are checked: a typo should not wait for a policy
    /// change to show).
    pub fn validate(&self) -> Result<(), SchedulingError> {
        if !(1..=MAX_PRIORITY).contains(&self.priority) {
            return Err(SchedulingError::Priority(self.priority));
        }
        if !(-20..=19).contains(&self.nice) {
            return Err(SchedulingError::Nice(self.nice));
        }
        if self.spin_before_frame_us > MAX_SPIN_BEFORE_FRAME_US {
            return Err(SchedulingError::Spin(self.spin_before_frame_us));
        }
        for (i, &cpu) in self.cpus.iter().enumerate() {
            if cpu >= libc::CPU_SETSIZE as usize {
                return Err(SchedulingError::Cpu(cpu));
            }
            if self.cpus[..i].contains(&cpu) {
                return Err(SchedulingError::DuplicateCpu(cpu));
            }
        }
        Ok(())
    }

    /// Everything off (what the in-process tests and the load test's baseline use).
    #[must_use]
    pub fn off() -> Self {
        Self {
            policy: Policy::Off,
            cpus: Vec::new(),
            mlockall: false,
            prefault: false,
            spin_before_frame_us: 0,
            ..Self::default()
        }
    }
}

/// What became of one option.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// Applied: what was set.
    Applied(String),
    /// Refused by the OS: the one-line notice (what, why, what it needs).
    Refused(String),
}

static PREFAULT: AtomicBool = AtomicBool::new(false);

/// Applies `config` to the calling thread (the event loop's) of the process `role` and
/// logs one line per option: what was set, or why it was not and what it needs.
/// Remembers `prefault` for [`prefault`]. Never fails.
pub fn apply(config: &SchedulingConfig, role: &str) -> Vec<Outcome> {
    PREFAULT.store(config.prefault, Ordering::Relaxed);
    let outcomes = apply_quietly(config);
    for outcome in &outcomes {
        match outcome {
            Outcome::Applied(what) => tracing::info!("{role} scheduling: {what}"),
            Outcome::Refused(notice) => tracing::warn!("{role} scheduling: {notice}"),
        }
    }
    outcomes
}

/// Runs `open` (a process's ports and services), then — only if it succeeded — applies
/// `config` as [`apply`] does (`None`: scheduling off). The real-time policy and the
/// locked memory therefore never apply while the process waits inside iceoryx2's open
/// for another process that is creating a service: on two cores, SCHED_FIFO processes
/// waiting there held off the one still creating it (a start-up hang, `HangsInCreation`).
/// Then the shared memory the open mapped is pre-faulted ([`prefault`], under
/// `prefix`) when `prefault` is on. Returns what `open` returned and one line per option
/// applied or refused.
pub fn open_then_apply<T, E>(
    config: Option<&SchedulingConfig>,
    role: &str,
    prefix: &str,
    open: impl FnOnce() -> Result<T, E>,
) -> Result<(T, Vec<String>), E> {
    let opened = open()?;
    let lines = config.map_or_else(Vec::new, |config| {
        apply(config, role)
            .into_iter()
            .map(|outcome| match outcome {
                Outcome::Applied(what) => what,
                Outcome::Refused(notice) => format!("refused: {notice}"),
            })
            .collect()
    });
    prefault(prefix);
    Ok((opened, lines))
}

/// [`apply`] without the log lines, and without remembering `prefault`.
pub fn apply_quietly(config: &SchedulingConfig) -> Vec<Outcome> {
    let mut outcomes = Vec::new();
    match config.policy {
        Policy::Fifo | Policy::Rr => outcomes.push(set_real_time(config.policy, config.priority)),
        Policy::Nice => outcomes.push(set_nice(config.nice)),
        Policy::Off => {}
    }
    if !config.cpus.is_empty() {
        outcomes.push(set_affinity(&config.cpus));
    }
    if config.mlockall {
        outcomes.push(lock_memory());
    }
    outcomes
}

fn errno() -> std::io::Error {
    std::io::Error::last_os_error()
}

fn set_real_time(policy: Policy, priority: u32) -> Outcome {
    let os_policy = if policy == Policy::Rr {
        libc::SCHED_RR
    } else {
        libc::SCHED_FIFO
    };
    let param = libc::sched_param {
        sched_priority: i32::try_from(priority).unwrap_or(1),
    };
    // SAFETY: `param` is a valid sched_param for the call's duration; pid 0 is the
    // calling thread.
    let rc = unsafe { libc::sched_setscheduler(0, os_policy, &raw const param) };
    if rc == 0 {
        return Outcome::Applied(format!("{} priority {priority}", policy.name()));
    }
    let e = errno();
    Outcome::Refused(format!(
        "{} priority {priority} refused ({e}): needs CAP_SYS_NICE or RLIMIT_RTPRIO >= {priority} \
         (systemd: LimitRTPRIO={priority} or AmbientCapabilities=CAP_SYS_NICE); running at the \
         normal policy",
        policy.name()
    ))
}

fn set_nice(nice: i32) -> Outcome {
    // SAFETY: setpriority(2) takes plain integers; who 0 with PRIO_PROCESS is the calling
    // thread on Linux.
    let rc = unsafe { libc::setpriority(libc::PRIO_PROCESS, 0, nice) };
    if rc == 0 {
        return Outcome::Applied(format!("nice {nice}"));
    }
    let e = errno();
    Outcome::Refused(format!(
        "nice {nice} refused ({e}): a negative value needs CAP_SYS_NICE or RLIMIT_NICE >= {} \
         (systemd: LimitNICE={} or AmbientCapabilities=CAP_SYS_NICE)",
        20 - nice,
        20 - nice
    ))
}

fn set_affinity(cpus: &[usize]) -> Outcome {
    // SAFETY: an all-zero cpu_set_t is the empty set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    for &cpu in cpus {
        // SAFETY: `cpu` < CPU_SETSIZE (validated); CPU_SET writes within `set`.
        unsafe { libc::CPU_SET(cpu, &mut set) };
    }
    // SAFETY: `set` is a valid cpu_set_t of the size given; pid 0 is the calling thread.
    let rc = unsafe { libc::sched_setaffinity(0, size_of::<libc::cpu_set_t>(), &raw const set) };
    let list = cpus
        .iter()
        .map(usize::to_string)
        .collect::<Vec<_>>()
        .join(",");
    if rc == 0 {
        return Outcome::Applied(format!("CPU affinity {list}"));
    }
    let e = errno();
    Outcome::Refused(format!(
        "CPU affinity {list} refused ({e}): none of these CPUs is online and allowed \
         (systemd: CPUAffinity= must include them); running on every CPU"
    ))
}

fn memlock_limit() -> Option<u64> {
    let mut limit = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: `limit` is a valid rlimit to write into.
    let rc = unsafe { libc::getrlimit(libc::RLIMIT_MEMLOCK, &raw mut limit) };
    (rc == 0 && limit.rlim_cur != libc::RLIM_INFINITY).then_some(limit.rlim_cur)
}

fn is_root() -> bool {
    // SAFETY: geteuid(2) cannot fail.
    unsafe { libc::geteuid() == 0 }
}

fn lock_memory() -> Outcome {
    // With a finite limit, MCL_FUTURE would make a later mapping beyond it fail (an
    // iceoryx2 segment): then only what is mapped now is locked. Root is taken to hold
    // CAP_IPC_LOCK.
    let limit = memlock_limit().filter(|_| !is_root());
    let flags = if limit.is_some() {
        libc::MCL_CURRENT
    } else {
        libc::MCL_CURRENT | libc::MCL_FUTURE
    };
    // SAFETY: mlockall(2) takes flags only.
    let rc = unsafe { libc::mlockall(flags) };
    if rc != 0 {
        let e = errno();
        let limit = limit.map_or_else(|| "unlimited".to_owned(), |l| format!("{l} bytes"));
        return Outcome::Refused(format!(
            "mlockall refused ({e}; RLIMIT_MEMLOCK {limit}): needs CAP_IPC_LOCK or an \
             RLIMIT_MEMLOCK above the process's size (systemd: LimitMEMLOCK=infinity); pages \
             may fault in the frame path"
        ));
    }
    match limit {
        None => Outcome::Applied("mlockall (current and future mappings)".to_owned()),
        Some(l) => Outcome::Refused(format!(
            "mlockall of the current mappings only: RLIMIT_MEMLOCK is {l} bytes, so later \
             mappings stay unlocked (systemd: LimitMEMLOCK=infinity)"
        )),
    }
}

/// The iceoryx2 shared-memory mappings of this process whose file in `/dev/shm` starts
/// with `prefix`, from `/proc/self/maps`: (start, length, writable).
fn shared_memory_mappings(maps: &str, prefix: &str) -> Vec<(usize, usize, bool)> {
    let shm = format!("/dev/shm/{prefix}");
    maps.lines()
        .filter_map(|line| {
            let mut fields = line.split_whitespace();
            let range = fields.next()?;
            let perms = fields.next()?;
            let path = fields.nth(3)?;
            if !path.starts_with(&shm) || !perms.starts_with('r') {
                return None;
            }
            let (start, end) = range.split_once('-')?;
            let start = usize::from_str_radix(start, 16).ok()?;
            let end = usize::from_str_radix(end, 16).ok()?;
            Some((
                start,
                end.checked_sub(start)?,
                perms.as_bytes().get(1) == Some(&b'w'),
            ))
        })
        .collect()
}

/// When `[scheduling] prefault` is on: populates every mapping of this process's
/// iceoryx2 shared memory (files in `/dev/shm` starting with `prefix`, iceoryx2's
/// `iox2_` for an empty one) so that no first touch of a sample faults later. Returns
/// the bytes populated; a failure is one notice line (the pages then fault on first
/// touch, as without the option).
pub fn prefault(prefix: &str) -> usize {
    if !PREFAULT.load(Ordering::Relaxed) {
        return 0;
    }
    match prefault_now(prefix) {
        Ok(bytes) => {
            tracing::debug!(bytes, "shared memory pre-faulted");
            bytes
        }
        Err(e) => {
            tracing::warn!(
                "scheduling: cannot pre-fault the shared memory ({e}): needs Linux 5.14 or \
                 later (MADV_POPULATE_WRITE); samples fault on first touch"
            );
            PREFAULT.store(false, Ordering::Relaxed);
            0
        }
    }
}

fn prefault_now(prefix: &str) -> std::io::Result<usize> {
    let prefix = if prefix.is_empty() { "iox2_" } else { prefix };
    let maps = std::fs::read_to_string("/proc/self/maps")?;
    let mut bytes = 0;
    for (start, len, writable) in shared_memory_mappings(&maps, prefix) {
        let advice = if writable {
            libc::MADV_POPULATE_WRITE
        } else {
            libc::MADV_POPULATE_READ
        };
        // SAFETY: the range is one of this process's own mappings as the kernel lists
        // it; populating page tables changes no byte of it.
        let rc = unsafe { libc::madvise(start as *mut libc::c_void, len, advice) };
        if rc != 0 {
            let e = errno();
            // A mapping that went away meanwhile (ENOMEM) is no failure of the option.
            if e.raw_os_error() == Some(libc::ENOMEM) {
                continue;
            }
            return Err(e);
        }
        bytes += len;
    }
    Ok(bytes)
}

/// The calling thread's policy as `/proc` and sched_getscheduler(2) name it (for tests
/// and diagnostics): `SCHED_OTHER`, `SCHED_FIFO`, `SCHED_RR`, ...
#[must_use]
pub fn current_policy() -> &'static str {
    // SAFETY: pid 0 is the calling thread.
    match unsafe { libc::sched_getscheduler(0) } & !libc::SCHED_RESET_ON_FORK {
        libc::SCHED_OTHER => "SCHED_OTHER",
        libc::SCHED_FIFO => "SCHED_FIFO",
        libc::SCHED_RR => "SCHED_RR",
        libc::SCHED_BATCH => "SCHED_BATCH",
        libc::SCHED_IDLE => "SCHED_IDLE",
        _ => "unknown",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<SchedulingConfig, toml::de::Error> {
        toml::from_str(text)
    }

    #[test]
    fn the_section_parses_with_defaults_and_each_bad_value_names_its_field() {
        let c = parse("").unwrap();
        assert_eq!(c, SchedulingConfig::default());
        assert_eq!(c.policy, Policy::Fifo);
        assert!(c.mlockall && c.prefault);
        c.validate().unwrap();
        let c = parse("policy = \"rr\"\npriority = 49\ncpus = [1, 0]\nmlockall = false\n").unwrap();
        assert_eq!(
            (c.policy, c.priority, c.cpus.as_slice()),
            (Policy::Rr, 49, &[1, 0][..])
        );
        c.validate().unwrap();
        assert_eq!(parse("policy = \"nice\"\nnice = -5").unwrap().nice, -5);
        assert_eq!(parse("policy = \"off\"").unwrap().policy, Policy::Off);
        let c = parse("spin-before-frame-us = 2000").unwrap();
        assert_eq!(c.spin_before_frame_us, 2000);
        c.validate().unwrap();

        for (text, field) in [
            ("priority = 0", "scheduling.priority = 0"),
            ("priority = 50", "scheduling.priority = 50"),
            ("nice = -21", "scheduling.nice = -21"),
            ("nice = 20", "scheduling.nice = 20"),
            ("cpus = [5000]", "scheduling.cpus: CPU 5000"),
            ("cpus = [0, 1, 0]", "scheduling.cpus lists CPU 0 twice"),
            (
                "spin-before-frame-us = 2001",
                "scheduling.spin-before-frame-us = 2001",
            ),
        ] {
            let e = parse(text).unwrap().validate().unwrap_err().to_string();
            assert!(e.starts_with(field), "{text}: {e}");
        }
        for text in ["policy = \"deadline\"", "priorty = 3", "cpus = [-1]"] {
            assert!(parse(text).is_err(), "{text}");
        }
        let e = parse("priorty = 3").unwrap_err().to_string();
        assert!(e.contains("priorty"), "{e}");
    }

    #[test]
    fn shared_memory_mappings_of_the_prefix_only_with_their_access() {
        let maps = "\
7f0000000000-7f0000100000 rw-s 00000000 00:19 12 /dev/shm/t1_abc.data
7f0000200000-7f0000201000 r--s 00000000 00:19 13 /dev/shm/t1_def.data
7f0000300000-7f0000301000 rw-s 00000000 00:19 14 /dev/shm/other_x
7f0000400000-7f0000401000 rw-p 00000000 00:00 0
7f0000500000-7f0000501000 ---s 00000000 00:19 15 /dev/shm/t1_guard
";
        assert_eq!(
            shared_memory_mappings(maps, "t1_"),
            [
                (0x7f00_0000_0000, 0x10_0000, true),
                (0x7f00_0020_0000, 0x1000, false)
            ]
        );
    }

    #[test]
    fn prefault_populates_a_mapping_of_the_prefix_and_is_off_unless_asked() {
        let prefix = format!("fitroom_sched_test_{}_", std::process::id());
        let path = format!("/dev/shm/{prefix}seg");
        let len = 1 << 20;
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(true)
            .open(&path)
            .unwrap();
        file.set_len(len as u64).unwrap();
        use std::os::fd::AsRawFd as _;
        // SAFETY: a fresh shared mapping of a file of `len` bytes, unmapped below.
        let ptr = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                len,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_SHARED,
                file.as_raw_fd(),
                0,
            )
        };
        assert_ne!(ptr, libc::MAP_FAILED);
        // No test calls `apply`, so the option is off here.
        assert_eq!(prefault(&prefix), 0, "off unless [scheduling] asked for it");
        let bytes = prefault_now(&prefix).unwrap();
        // SAFETY: `ptr` is the mapping above, of `len` bytes.
        unsafe { libc::munmap(ptr, len) };
        let _ = std::fs::remove_file(&path);
        assert_eq!(bytes, len);
    }

    #[test]
    fn a_refused_option_is_a_notice_and_the_thread_runs_on() {
        // A thread without CAP_SYS_NICE (capabilities are per thread) and with
        // RLIMIT_RTPRIO 0 (this machine's default) may not take SCHED_FIFO; an affinity
        // of CPUs that do not exist is refused too.
        let outcomes = std::thread::spawn(|| {
            drop_cap_sys_nice();
            let outcomes = apply_quietly(&SchedulingConfig {
                policy: Policy::Fifo,
                priority: 10,
                cpus: vec![libc::CPU_SETSIZE as usize - 1],
                ..SchedulingConfig::off()
            });
            (outcomes, current_policy())
        })
        .join()
        .unwrap();
        let (outcomes, policy) = outcomes;
        assert_eq!(policy, "SCHED_OTHER");
        assert_eq!(outcomes.len(), 2, "{outcomes:?}");
        for outcome in &outcomes {
            let Outcome::Refused(notice) = outcome else {
                panic!("applied: {outcome:?}");
            };
            assert!(!notice.contains('\n'), "{notice}");
        }
        let Outcome::Refused(notice) = &outcomes[0] else {
            unreachable!()
        };
        assert!(
            notice.starts_with("SCHED_FIFO priority 10 refused")
                && notice.contains("LimitRTPRIO=10"),
            "{notice}"
        );
    }

    #[test]
    fn the_policy_applies_only_after_the_ports_are_open_and_never_after_a_failed_open() {
        if !is_root() {
            return; // Not permitted here: nothing would change the policy.
        }
        let config = SchedulingConfig {
            policy: Policy::Rr,
            priority: 2,
            ..SchedulingConfig::off()
        };
        let first = config.clone();
        let (during, after, lines) = std::thread::spawn(move || {
            let config = first;
            let ((during, ()), lines) =
                open_then_apply(Some(&config), "test", "iox2_fitroom_sched_test_", || {
                    Ok::<_, ()>((current_policy(), ()))
                })
                .unwrap();
            (during, current_policy(), lines)
        })
        .join()
        .unwrap();
        assert_eq!((during, after), ("SCHED_OTHER", "SCHED_RR"));
        assert_eq!(lines, ["SCHED_RR priority 2"]);

        let (failed, after) = std::thread::spawn(move || {
            let failed = open_then_apply(Some(&config), "test", "iox2_fitroom_sched_test_", || {
                Err::<(), _>("no service")
            });
            (failed, current_policy())
        })
        .join()
        .unwrap();
        assert_eq!(failed, Err("no service"));
        assert_eq!(after, "SCHED_OTHER", "applied although the open failed");

        let ((), lines) =
            open_then_apply(None, "test", "iox2_fitroom_sched_test_", || Ok::<_, ()>(())).unwrap();
        assert!(lines.is_empty(), "{lines:?}");
    }

    #[test]
    fn a_permitted_real_time_policy_and_affinity_apply_to_the_calling_thread() {
        if !is_root() {
            return; // Not permitted here: the test above covers the notice.
        }
        let (outcomes, policy) = std::thread::spawn(|| {
            let outcomes = apply_quietly(&SchedulingConfig {
                policy: Policy::Rr,
                priority: 3,
                cpus: vec![0],
                ..SchedulingConfig::off()
            });
            (outcomes, current_policy())
        })
        .join()
        .unwrap();
        assert_eq!(policy, "SCHED_RR");
        assert_eq!(
            outcomes,
            [
                Outcome::Applied("SCHED_RR priority 3".to_owned()),
                Outcome::Applied("CPU affinity 0".to_owned())
            ]
        );
    }

    /// Removes CAP_SYS_NICE from the calling thread's effective set (capset(2)).
    fn drop_cap_sys_nice() {
        #[repr(C)]
        struct Header {
            version: u32,
            pid: i32,
        }
        #[repr(C)]
        #[derive(Clone, Copy, Default)]
        struct Data {
            effective: u32,
            permitted: u32,
            inheritable: u32,
        }
        const VERSION_3: u32 = 0x2008_0522;
        const CAP_SYS_NICE: u32 = 23;
        let mut header = Header {
            version: VERSION_3,
            pid: 0,
        };
        let mut data = [Data::default(); 2];
        // SAFETY: capget/capset with a version-3 header and two data structs, as
        // capget(2) describes; pid 0 is the calling thread.
        unsafe {
            assert_eq!(
                libc::syscall(libc::SYS_capget, &raw mut header, data.as_mut_ptr()),
                0
            );
            data[0].effective &= !(1 << CAP_SYS_NICE);
            assert_eq!(
                libc::syscall(libc::SYS_capset, &raw mut header, data.as_ptr()),
                0
            );
        }
    }
}
