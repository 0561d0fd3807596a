//! The shell of the load test: writes the run's configuration, starts the three processes,
//! taps the pipeline's services over iceoryx2, samples `/proc`, stops everything in
//! pipeline order and cleans up. The numbers are made by the pure modules.

use std::os::unix::process::CommandExt as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow, bail};
use fitroom_shared_types::frame::monotonic_now_ns;
use fitroom_shared_types::services::IpcConfig;
use fitroom_shared_types::{
    FrameHeader, FrameMeasurement, SimulationParameters, frame_payload_len,
};
use fitroom_transport::status::ProcessCounters;
use fitroom_transport::{
    Ended, FRAMES, Flow, HopReader, Ipc, MEASUREMENTS, ReaderRole, SIMULATION_PARAMETERS,
    Transport, Wakers, remove_dead_nodes, remove_prefix_management_file,
};

use crate::args::{Delivery, LoadtestArgs, TargetRate};
use crate::latency::{LatencyCollector, MeasurementTimes, ParametersTimes};
use crate::procfs::{ProcTrack, ShmFootprint};
use crate::report::{FrameAccounting, REPORT_FORMAT, Report, Resources, RunSettings};

/// How long a process gets to stop after SIGTERM before SIGKILL.
const STOP_GRACE: Duration = Duration::from_secs(3);
/// How often `/proc` and `/dev/shm` are read.
const SAMPLE_PERIOD: Duration = Duration::from_millis(500);

/// Runs the load test with the `fitroom` executable at `fitroom_exe`, prints the table
/// (or the JSON with `--json -`), writes `--json FILE` and `--plot FILE`.
pub fn run(args: &LoadtestArgs, fitroom_exe: &Path) -> anyhow::Result<()> {
    if args.repeat > 1 {
        if args.plot.is_some() {
            bail!("--plot takes a single run: drop it or --repeat");
        }
        let mut runs = Vec::with_capacity(usize::from(args.repeat));
        for i in 1..=args.repeat {
            let report = run_report(args, fitroom_exe)
                .with_context(|| format!("in run {i} of --repeat {}", args.repeat))?;
            eprintln!(
                "run {i} of {}: offered {}, delivered {}, dropped {}",
                args.repeat,
                report.frames.offered,
                report.frames.delivered,
                report.frames.dropped()
            );
            runs.push(report);
        }
        let report = crate::repeat::RepeatReport::of(runs);
        return write_out(args, &report, &report.table());
    }
    let report = run_report(args, fitroom_exe)?;
    write_out(args, &report, &report.table())
}

/// Prints `table` (or the JSON with `--json -`) and writes `--json FILE`.
fn write_out(
    args: &LoadtestArgs,
    report: &impl serde::Serialize,
    table: &str,
) -> anyhow::Result<()> {
    let json = serde_json::to_string_pretty(report).context("cannot serialise the report")?;
    match args.json.as_deref() {
        Some(p) if p == Path::new("-") => println!("{json}"),
        Some(p) => {
            std::fs::write(p, format!("{json}\n"))
                .with_context(|| format!("cannot write --json {}", p.display()))?;
            print!("{table}");
        }
        None => print!("{table}"),
    }
    Ok(())
}

/// The run's iceoryx2 isolation: removes what iceoryx2 left when dropped (after the
/// processes and the harness's own node are gone).
struct Isolation {
    ipc: IpcConfig,
}

impl Isolation {
    fn new() -> Self {
        let id = format!(
            "{}{:x}",
            std::process::id(),
            monotonic_now_ns() & 0xffff_ffff
        );
        Self {
            ipc: IpcConfig {
                service_root: format!("fitroom-loadtest-{id}"),
                iceoryx2_prefix: format!("fitroomlt{id}_"),
                ..IpcConfig::default()
            },
        }
    }
}

impl Drop for Isolation {
    fn drop(&mut self) {
        let _ = remove_dead_nodes(&self.ipc, "");
        // SAFETY: every process of this run's unique prefix has been stopped (the
        // children guard drops first) and the harness's node is gone; nothing else uses
        // this iceoryx2 domain.
        let _ = unsafe { remove_prefix_management_file(&self.ipc) };
    }
}

/// One started process.
struct Proc {
    role: &'static str,
    child: Child,
    log: PathBuf,
    /// Its `--stats-json` document.
    stats_json: PathBuf,
    track: ProcTrack,
}

impl Proc {
    fn pid(&self) -> u32 {
        self.child.id()
    }

    fn signal(&self, sig: i32) {
        if let Ok(pid) = i32::try_from(self.pid()) {
            // SAFETY: kill(2) has no memory effects; the pid is our own unreaped child.
            unsafe {
                libc::kill(pid, sig);
            }
        }
    }

    /// SIGTERM, then SIGKILL after the grace period; reaps the child.
    fn stop(&mut self) {
        if self.child.try_wait().ok().flatten().is_some() {
            return;
        }
        self.signal(libc::SIGTERM);
        let deadline = Instant::now() + STOP_GRACE;
        while Instant::now() < deadline {
            if self.child.try_wait().ok().flatten().is_some() {
                return;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        tracing_free_warn(&format!("{} did not stop on SIGTERM: SIGKILL", self.role));
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// Its counters document (`--stats-json`); `exited`: the one written at exit.
    fn counters(&self, exited: bool) -> anyhow::Result<ProcessCounters> {
        let text = std::fs::read_to_string(&self.stats_json).with_context(|| {
            format!(
                "the {} wrote no counters to {}",
                self.role,
                self.stats_json.display()
            )
        })?;
        let doc = crate::counters::parse(&text, self.role).ok_or_else(|| {
            anyhow!(
                "{} is not the {}'s counters document",
                self.stats_json.display(),
                self.role
            )
        })?;
        if exited && !doc.exited {
            bail!(
                "the {} did not write its counters at exit (only its last per-second ones); its log ends:\n{}",
                self.role,
                self.log_tail()
            );
        }
        Ok(doc)
    }

    fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    fn log_tail(&self) -> String {
        let text = self.log_text();
        let lines: Vec<&str> = text.lines().collect();
        lines[lines.len().saturating_sub(15)..].join("\n")
    }
}

fn tracing_free_warn(message: &str) {
    eprintln!("fitroom loadtest: {message}");
}

/// The three processes; any still running are stopped when dropped.
#[derive(Default)]
struct Procs {
    list: Vec<Proc>,
}

impl Drop for Procs {
    fn drop(&mut self) {
        for p in self.list.iter_mut().rev() {
            p.stop();
        }
    }
}

impl Procs {
    fn spawn(
        &mut self,
        exe: &Path,
        dir: &Path,
        role: &'static str,
        common: &[String],
        extra: &[String],
    ) -> anyhow::Result<()> {
        let log = dir.join(format!("{role}.log"));
        let stats_json = dir.join(format!("{role}.json"));
        let stderr = std::fs::File::create(&log)
            .with_context(|| format!("cannot create {}", log.display()))?;
        let child = Command::new(exe)
            .arg(role)
            .args(common)
            .args(extra)
            .arg("--stats-json")
            .arg(&stats_json)
            .env("RUST_LOG", "info")
            .env("NO_COLOR", "1")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(stderr)
            // Its own process group: a terminal's Ctrl-C reaches the harness, which stops
            // the pipeline in order.
            .process_group(0)
            .spawn()
            .with_context(|| format!("cannot start `{} {role}`", exe.display()))?;
        self.list.push(Proc {
            role,
            child,
            log,
            stats_json,
            track: ProcTrack::default(),
        });
        Ok(())
    }

    fn get(&mut self, role: &str) -> Option<&mut Proc> {
        self.list.iter_mut().find(|p| p.role == role)
    }

    /// Fails when a process exited before it was asked to.
    fn check_running(&mut self) -> anyhow::Result<()> {
        for p in &mut self.list {
            if let Some(status) = p.child.try_wait().ok().flatten() {
                bail!(
                    "`fitroom {}` exited early ({status}); its log ends:\n{}",
                    p.role,
                    p.log_tail()
                );
            }
        }
        Ok(())
    }

    fn sample(&mut self, t_ns: u64) {
        for p in &mut self.list {
            if let Some(s) = crate::procfs::sample(p.pid()) {
                p.track.push(t_ns, s);
            }
        }
    }
}

/// The harness's taps on the pipeline's hops: readers that only open what the processor
/// and consumer created (so the pipeline's own settings stand) and never acknowledge.
struct Taps {
    frames: Option<HopReader<Ipc, [u16], FrameHeader>>,
    measurements: HopReader<Ipc, FrameMeasurement, ()>,
    parameters: HopReader<Ipc, SimulationParameters, ()>,
}

impl Taps {
    fn open(transport: &Transport<Ipc>, tap_frames: bool) -> anyhow::Result<Self> {
        let frames = if tap_frames {
            Some(transport.reader(FRAMES, ReaderRole::Tap)?)
        } else {
            None
        };
        Ok(Self {
            frames,
            measurements: transport.reader(MEASUREMENTS, ReaderRole::Tap)?,
            parameters: transport.reader(SIMULATION_PARAMETERS, ReaderRole::Tap)?,
        })
    }

    /// Takes everything queued: frames first, so a measurement's frame is already known,
    /// then measurements, so a window's last measurement is known before its parameters.
    /// Returns the highest measured frame id seen.
    fn drain(&self, collector: &mut LatencyCollector, last_id: &mut Option<u64>) {
        if let Some(frames) = &self.frames {
            while let Ok(Some(())) = frames.take(|h, _| {
                collector.on_frame(h.source_id, h.frame_id, h.publish_monotonic_ns);
            }) {}
        }
        while let Ok(Some(())) = self.measurements.take(|(), m| {
            let seen_ns = monotonic_now_ns();
            if m.is_end_of_stream() {
                return;
            }
            collector.on_measurement(
                &MeasurementTimes {
                    source_id: m.source_id,
                    frame_id: m.frame_id,
                    capture_ns: m.capture_monotonic_ns,
                    received_ns: m.received_monotonic_ns,
                    measured_ns: m.measured_monotonic_ns,
                    rejected: m.rejected != 0,
                },
                seen_ns,
            );
            *last_id = Some(last_id.map_or(m.frame_id, |l| l.max(m.frame_id)));
        }) {}
        while let Ok(Some(())) = self.parameters.take(|(), p| {
            collector.on_parameters(&ParametersTimes {
                source_id: p.source_id,
                last_capture_ns: p.last_capture_monotonic_ns,
                emitted_ns: p.emitted_monotonic_ns,
                first_timestamp_us: p.first_timestamp_us,
                last_timestamp_us: p.last_timestamp_us,
            });
        }) {}
    }
}

/// The run's configuration file: the synthetic sensor in cycle mode, one subject always in
/// view, at the preset and rate asked for.
fn config_text(args: &LoadtestArgs, ipc: &IpcConfig) -> anyhow::Result<String> {
    let (rate, fps) = match args.rate {
        TargetRate::Fps(fps) => ("live", fps),
        TargetRate::Max => ("max", 30),
    };
    // The preset as the configuration's serde reads it (which may differ from `name()`).
    let preset = serde_json::to_string(&args.preset).context("cannot name the preset")?;
    Ok(format!(
        "# Written by `fitroom loadtest`.\n\
         [source]\nkind = \"synthetic\"\nrate = \"{rate}\"\n\n\
         [source.synthetic]\npreset = {preset}\nfps = {fps}\nmode = \"cycle\"\n\
         cycle-frames = {cycle}\nseed = {seed}\nshoppers = []\n\n\
         [ipc]\nservice-root = \"{root}\"\niceoryx2-prefix = \"{prefix}\"\nlossless = {lossless}\n",
        cycle = args.cycle_frames,
        seed = args.seed,
        root = ipc.service_root,
        prefix = ipc.iceoryx2_prefix,
        lossless = ipc.lossless,
    ))
}

/// `[scheduling]` as the report names it: `SCHED_FIFO 10, cpus 1, mlockall, prefault,
/// spin 300 us`.
fn describe_scheduling(s: &fitroom_transport::sched::SchedulingConfig) -> String {
    use fitroom_transport::sched::Policy;
    let mut parts = vec![match s.policy {
        Policy::Fifo | Policy::Rr => format!("{} {}", s.policy.name(), s.priority),
        Policy::Nice => format!("nice {}", s.nice),
        Policy::Off => "policy off".to_owned(),
    }];
    if !s.cpus.is_empty() {
        let cpus: Vec<String> = s.cpus.iter().map(usize::to_string).collect();
        parts.push(format!("cpus {}", cpus.join(",")));
    }
    if s.mlockall {
        parts.push("mlockall".to_owned());
    }
    if s.prefault {
        parts.push("prefault".to_owned());
    }
    if s.spin_before_frame_us > 0 {
        parts.push(format!("spin {} us", s.spin_before_frame_us));
    }
    parts.join(", ")
}

fn machine_description() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_owned())
        })
        .unwrap_or_else(|| "unknown CPU".to_owned());
    let cores = std::thread::available_parallelism().map_or(0, std::num::NonZero::get);
    let mem_gib = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|t| crate::procfs::parse_status_kib(&t, "MemTotal"))
        .map_or(0.0, |kib| kib as f64 / 1_048_576.0);
    let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease")
        .map(|s| s.trim().to_owned())
        .unwrap_or_default();
    format!("{cpu}, {cores} cores, {mem_gib:.0} GiB, Linux {kernel}")
}

/// The 1, 5 and 15-minute load averages from `/proc/loadavg` (empty when unreadable).
fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|t| t.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_default()
}

/// Runs the load test and returns its report (nothing printed).
pub fn run_report(args: &LoadtestArgs, fitroom_exe: &Path) -> anyhow::Result<Report> {
    if args.rate == TargetRate::Max && args.delivery == Delivery::Live {
        bail!("--rate max needs --delivery lossless (live frames are paced by the sensor)");
    }
    if args.warmup >= args.duration {
        bail!(
            "--warmup ({:?}) must be shorter than --duration ({:?})",
            args.warmup,
            args.duration
        );
    }
    let isolation = Isolation::new();
    let mut ipc = isolation.ipc.clone();
    ipc.lossless = args.delivery == Delivery::Lossless;
    let temp;
    let dir: PathBuf = match &args.keep_dir {
        Some(d) => {
            std::fs::create_dir_all(d)
                .with_context(|| format!("cannot create --keep-dir {}", d.display()))?;
            d.clone()
        }
        None => {
            temp = tempfile::tempdir().context("cannot create a temporary directory")?;
            temp.path().to_path_buf()
        }
    };
    let config_path = dir.join("fitroom-loadtest.toml");
    std::fs::write(&config_path, config_text(args, &ipc)?)
        .with_context(|| format!("cannot write {}", config_path.display()))?;
    let mut common = vec![
        "--config".to_owned(),
        config_path.display().to_string(),
        "--service-root".to_owned(),
        ipc.service_root.clone(),
        "--iceoryx2-prefix".to_owned(),
        ipc.iceoryx2_prefix.clone(),
    ];
    if ipc.lossless {
        common.push("--lossless".to_owned());
    }
    let scheduling = args
        .sched
        .resolve(fitroom_transport::sched::SchedulingConfig::default(), false)?;
    common.extend(
        args.sched
            .to_args(scheduling.is_some())
            .into_iter()
            .map(|a| a.to_string_lossy().into_owned()),
    );
    let output = dir.join("parameters.jsonl");

    let mut procs = Procs::default();
    procs.spawn(
        fitroom_exe,
        &dir,
        "consumer",
        &common,
        &["--output".to_owned(), output.display().to_string()],
    )?;
    procs.spawn(fitroom_exe, &dir, "processor", &common, &[])?;

    let node = Transport::<Ipc>::open(&ipc, "fitroom-loadtest")?;
    // The consumer and processor create the services; wait for them.
    let tap_frames = !ipc.lossless;
    let open_deadline = Instant::now() + Duration::from_secs(20);
    let taps = loop {
        match Taps::open(&node, tap_frames) {
            Ok(t) => break t,
            Err(e) if Instant::now() >= open_deadline => {
                return Err(e.context("the processor and consumer did not create their services"));
            }
            Err(_) => {
                procs.check_running()?;
                std::thread::sleep(Duration::from_millis(50));
            }
        }
    };
    let mut producer_args = Vec::new();
    if args.rate == TargetRate::Max {
        producer_args.extend(["--rate".to_owned(), "max".to_owned()]);
    }
    // The neighbour starts before the first frame and runs until the pipeline stopped.
    let load_average_start = load_average();
    let background = crate::background::BackgroundLoad::start(
        args.background_load,
        usize::from(args.background_mib),
    )
    .context("cannot start the --background-load threads")?;
    procs.spawn(fitroom_exe, &dir, "producer", &common, &producer_args)?;

    let mut wakers = Wakers::new();
    if let Some(frames) = &taps.frames {
        wakers.listen(frames, None);
    }
    wakers.listen(&taps.measurements, None);
    wakers.listen(&taps.parameters, None);
    wakers.every(SAMPLE_PERIOD);

    let origin_ns = monotonic_now_ns();
    let mut collector = LatencyCollector::new(origin_ns, u64::MAX)?;
    let mut last_id: Option<u64> = None;
    let mut started: Option<u64> = None;
    let mut shm = ShmFootprint::default();
    let mut harness_track = ProcTrack::default();
    let startup_deadline = Instant::now() + args.startup_timeout;
    let duration_ns = u64::try_from(args.duration.as_nanos()).unwrap_or(u64::MAX);
    let warmup_ns = u64::try_from(args.warmup.as_nanos()).unwrap_or(u64::MAX);
    let mut last_sample = 0u64;
    let ended = wakers.run(|_| {
        taps.drain(&mut collector, &mut last_id);
        let now = monotonic_now_ns();
        if started.is_none() && collector.counts().measurements_seen > 0 {
            // The clock starts at the first measurement: the cycle pre-rendering of a
            // large preset takes seconds and is not the steady state.
            started = Some(now);
            let mut fresh = LatencyCollector::new(now, now.saturating_add(warmup_ns))?;
            std::mem::swap(&mut collector, &mut fresh);
        }
        if now.saturating_sub(last_sample) >= 400_000_000 {
            last_sample = now;
            let t = now.saturating_sub(started.unwrap_or(now));
            procs.sample(t);
            if let Some(s) = crate::procfs::sample(std::process::id()) {
                harness_track.push(t, s);
            }
            let f = crate::procfs::shm_footprint(&ipc.iceoryx2_prefix);
            if f.size_mib > shm.size_mib {
                shm = f;
            }
            procs.check_running()?;
        }
        match started {
            None if Instant::now() >= startup_deadline => {
                let tail = procs
                    .get("producer")
                    .map(|p| p.log_tail())
                    .unwrap_or_default();
                bail!(
                    "no measurement within --startup-timeout {:?}; the producer's log ends:\n{tail}",
                    args.startup_timeout
                );
            }
            Some(s) if now.saturating_sub(s) >= duration_ns => Ok(Flow::Stop),
            _ => Ok(Flow::Continue),
        }
    })?;
    let interrupted = ended == Ended::Terminated;
    let end_ns = monotonic_now_ns();
    let run_s = started.map_or(0.0, |s| end_ns.saturating_sub(s) as f64 / 1e9);

    // Stop in pipeline order: the producer, then let the queues drain, then the rest.
    let t_stop = end_ns.saturating_sub(started.unwrap_or(end_ns));
    procs.sample(t_stop);
    if let Some(p) = procs.get("producer") {
        p.stop();
    }
    let producer_doc = procs
        .get("producer")
        .ok_or_else(|| anyhow!("no producer ran"))?
        .counters(true)?;
    let producer_counts = crate::counters::producer_counts(&producer_doc);
    let mut stages = crate::counters::stages(&producer_doc, "producer");
    let last_offered = (producer_counts.sent + producer_counts.dropped_stalled).checked_sub(1);
    let drain_deadline = Instant::now() + Duration::from_secs(2);
    while Instant::now() < drain_deadline && last_id < last_offered {
        taps.drain(&mut collector, &mut last_id);
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(100));
    taps.drain(&mut collector, &mut last_id);
    for role in ["processor", "consumer"] {
        if let Some(p) = procs.get(role) {
            p.stop();
        }
    }
    let counters_of = |procs: &mut Procs, role: &str| {
        procs
            .get(role)
            .ok_or_else(|| anyhow!("no {role} ran"))
            .and_then(|p| p.counters(true))
    };
    let processor_doc = counters_of(&mut procs, "processor")?;
    let processor_counts = crate::counters::processor_counts(&processor_doc);
    stages.extend(crate::counters::stages(&processor_doc, "processor"));
    let consumer_counts = crate::counters::consumer_counts(&counters_of(&mut procs, "consumer")?);
    drop(wakers);
    drop(taps);
    drop(node);

    let ticks = crate::procfs::clock_ticks_per_s();
    let resources_of = |procs: &mut Procs, role: &str| {
        procs
            .get(role)
            .map(|p| p.track.resources(p.pid(), warmup_ns, ticks))
            .unwrap_or_default()
    };
    let mut resources = Resources {
        producer: resources_of(&mut procs, "producer"),
        processor: resources_of(&mut procs, "processor"),
        consumer: resources_of(&mut procs, "consumer"),
        harness: harness_track.resources(std::process::id(), warmup_ns, ticks),
        processor_plus_consumer_cpu_percent: 0.0,
        shared_memory: shm,
    };
    resources.processor_plus_consumer_cpu_percent =
        resources.processor.cpu_percent_of_core + resources.consumer.cpu_percent_of_core;
    drop(procs);
    let background = background.finish();
    let load_average_end = load_average();

    if let Some(path) = &args.plot {
        crate::plot::write_plot(
            path,
            &format!(
                "fitroom load test: {}, {}, {:?} delivery",
                args.preset.name(),
                args.rate,
                args.delivery
            ),
            collector.series(),
            collector.capture_to_measured_ns(),
        )?;
    }
    let intrinsics = args.preset.intrinsics();
    let frames = FrameAccounting::new(producer_counts, processor_counts, consumer_counts);
    let report = Report {
        format: REPORT_FORMAT,
        version: 1,
        settings: RunSettings {
            preset: args.preset.name().to_owned(),
            width: intrinsics.width,
            height: intrinsics.height,
            frame_bytes: 2 * frame_payload_len(intrinsics.width, intrinsics.height) as u64,
            target_rate: match args.rate {
                TargetRate::Fps(fps) => fps.to_string(),
                TargetRate::Max => "max".to_owned(),
            },
            delivery: match args.delivery {
                Delivery::Live => "live".to_owned(),
                Delivery::Lossless => "lossless".to_owned(),
            },
            duration_s: run_s,
            warmup_s: args.warmup.as_secs_f64(),
            machine: machine_description(),
            load_average_start,
            load_average_end,
            background,
            scheduling: scheduling.map_or_else(|| "off".to_owned(), |s| describe_scheduling(&s)),
            service_root: ipc.service_root.clone(),
            iceoryx2_prefix: ipc.iceoryx2_prefix.clone(),
        },
        frames,
        producer: producer_counts,
        processor: processor_counts,
        consumer: consumer_counts,
        harness: collector.counts(),
        achieved_fps: collector.measured_fps(),
        delivered_fps: if run_s > 0.0 {
            frames.delivered as f64 / run_s
        } else {
            0.0
        },
        latency: crate::report::with_sensor_write(
            crate::report::hop_latencies(|hop| collector.summary(hop)),
            &stages,
        ),
        stages,
        window_span: collector.window_span(),
        resources,
    };
    drop(isolation);
    if interrupted {
        tracing_free_warn("interrupted: the report covers the run so far");
    }
    Ok(report)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use fitroom_shared_types::SensorPreset;
    use fitroom_world::synthetic::RenderMode;
    use fitroom_world::{Rate, SourceConfig};

    #[derive(clap::Parser)]
    struct Cli {
        #[command(flatten)]
        args: LoadtestArgs,
    }

    #[test]
    fn generated_configuration_is_what_the_producer_reads_for_every_preset() {
        let ipc = Isolation::new().ipc.clone();
        for preset in SensorPreset::ALL {
            for rate in ["60", "max"] {
                let cli = <Cli as clap::Parser>::parse_from([
                    "loadtest",
                    "--preset",
                    preset.name(),
                    "--rate",
                    rate,
                ]);
                let text = config_text(&cli.args, &ipc).unwrap();
                let mut table: toml::Table = text.parse().unwrap();
                let source: SourceConfig = table.remove("source").unwrap().try_into().unwrap();
                assert_eq!(source.synthetic.preset, preset, "{text}");
                assert_eq!(source.synthetic.mode, RenderMode::Cycle);
                assert!(
                    source.synthetic.shoppers.is_empty(),
                    "one subject, always in view"
                );
                match rate {
                    "max" => assert_eq!(source.rate, Rate::Max),
                    _ => {
                        assert_eq!(source.rate, Rate::Live);
                        assert_eq!(source.synthetic.fps, 60);
                    }
                }
                let ipc_read: IpcConfig = table.remove("ipc").unwrap().try_into().unwrap();
                assert_eq!(ipc_read.iceoryx2_prefix, ipc.iceoryx2_prefix);
            }
        }
    }
}
