//! `fitroom replay DIR`: a contract-2 recording through the three processes (lossless),
//! contract 3 out. The recording and the configuration are validated before any process
//! runs; the consumer's lines reach `--output` or stdout, also after a failure; a replay
//! that produced nothing says why, from what the recording shows.

use std::ffi::OsString;
use std::io::{BufRead as _, Write as _};
use std::path::{Path, PathBuf};
use std::process::ExitStatus;
use std::time::{Duration, Instant};

use anyhow::Context;
use fitroom_producer::recording::{RecordingReader, RecordingSurvey};
use fitroom_shared_types::services::IpcConfig;
use fitroom_transport::cli::IpcArgs;

use crate::config::FitroomConfig;
use crate::ipc::{SHUTDOWN_GRACE, effective_ipc};
use crate::supervisor::{ChildSpec, Event, Role, Supervisor, check_success};

/// Options of `fitroom replay`.
#[derive(clap::Args, Debug, Clone)]
pub(crate) struct ReplayArgs {
    /// The recording directory.
    pub dir: PathBuf,
    /// Writes the contract-3 JSON lines to this file (default: stdout).
    #[arg(long)]
    pub output: Option<PathBuf>,
    /// Also writes every window as a binary glTF scene, DIR/<session>-<window>.glb: the
    /// collision spheres and capsules and the scaled avatar (docs/contracts.md).
    #[arg(long, value_name = "DIR")]
    pub gltf: Option<PathBuf>,
    /// Configuration file (its `[source]` is ignored).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Gives up (non-zero exit) after this many seconds.
    #[arg(long, default_value_t = 600)]
    pub timeout_s: u64,
    #[command(flatten)]
    pub ipc: IpcArgs,
}

/// Plays the recording `args.dir` and writes its contract-3 lines.
pub(crate) fn run(args: &ReplayArgs, verbose: bool) -> anyhow::Result<()> {
    let dir = args.dir.as_path();
    let output = args.output.as_deref();
    let config_path = args.config.as_deref();
    let timeout = Duration::from_secs(args.timeout_s);
    let (config, ipc) = preflight(dir, config_path, &args.ipc)?;
    let (written, relay) = consumer_output(output)?;
    let Played { outcome, statuses } = play(
        dir,
        config_path,
        &ipc,
        &written,
        args.gltf.as_deref(),
        timeout,
        verbose,
    )?;
    if let Some(relay) = &relay {
        // Whatever the consumer wrote reaches its destination, also after a failure.
        let copied = relay.deliver(output);
        outcome?;
        copied?;
    } else {
        outcome?;
    }
    for (role, status) in statuses {
        if role != Role::Consumer && !status.success() && status.code().is_some() {
            check_success(role, status)?;
        }
    }
    let lines = count_lines(&written)?;
    if lines == 0 {
        return Err(no_parameters(dir, &config));
    }
    tracing::info!(lines, "replay done");
    report_truth(dir, &written, output, &config.consumer.garments)
}

/// The configuration as the three processes will use it, with `[source]` replaced by the
/// recording as the producer's `--recording DIR --rate max --lossless` replaces it, and
/// the `[ipc]` of the replay. The recording is validated completely here, before any
/// process runs.
fn preflight(
    dir: &Path,
    config_path: Option<&Path>,
    overrides: &IpcArgs,
) -> anyhow::Result<(FitroomConfig, IpcConfig)> {
    let mut config = FitroomConfig::read(config_path)?;
    config.source.kind = fitroom_world::SourceKind::Recording;
    config.source.recording = Some(dir.to_owned());
    config.source.rate = fitroom_world::Rate::Max;
    config.ipc.lossless = true;
    let origin = config_path.map_or_else(
        || "the default configuration".to_owned(),
        |p| p.display().to_string(),
    );
    let facts = config.source.validate().map_err(|e| match &e {
        // Names the recording and the file and line at fault.
        fitroom_world::OpenSourceError::Recording { .. } => anyhow::Error::new(e),
        fitroom_world::OpenSourceError::Invalid { key, .. } if key == "source.recording" => {
            anyhow::Error::new(e).context(format!("cannot replay {}", dir.display()))
        }
        _ => anyhow::Error::new(e).context(format!("{origin}: invalid: in [source]")),
    })?;
    config
        .validate_pipeline()
        .and_then(|()| config.validate_for_source(&facts))
        .with_context(|| format!("{origin}: invalid for replaying {}", dir.display()))?;
    let mut ipc = effective_ipc(&config, overrides)?;
    if overrides.service_root.is_none() {
        // A replay never meets a kiosk running on the same machine.
        ipc.service_root = format!("{}-replay-{}", ipc.service_root, std::process::id());
    }
    ipc.lossless = true;
    fitroom_transport::validate_ipc(&ipc)?;
    Ok((config, ipc))
}

/// A file of the launcher's that the consumer writes the lines to when they cannot be
/// counted where they go (stdout, a FIFO); removed when dropped.
struct Relay(PathBuf);

impl Drop for Relay {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

impl Relay {
    /// Copies what the consumer wrote to `--output` or, without one, to stdout.
    fn deliver(&self, output: Option<&Path>) -> anyhow::Result<()> {
        let mut from = std::fs::File::open(&self.0)
            .with_context(|| format!("cannot read {}", self.0.display()))?;
        match output {
            Some(path) => {
                let mut to = std::fs::OpenOptions::new()
                    .write(true)
                    .open(path)
                    .with_context(|| format!("cannot open --output {}", path.display()))?;
                std::io::copy(&mut from, &mut to)
                    .with_context(|| format!("cannot write --output {}", path.display()))?;
            }
            None => {
                let mut stdout = std::io::stdout().lock();
                std::io::copy(&mut from, &mut stdout).context("cannot write stdout")?;
                stdout.flush().context("cannot write stdout")?;
            }
        }
        Ok(())
    }
}

/// Where the consumer writes: to `--output` when it is (or becomes) a regular file, whose
/// lines are counted afterwards; otherwise (stdout, a FIFO, a device) to a [`Relay`] of
/// the launcher's, copied there once the consumer is done.
fn consumer_output(output: Option<&Path>) -> anyhow::Result<(PathBuf, Option<Relay>)> {
    if let Some(path) = output
        && path.is_dir()
    {
        anyhow::bail!("--output {} is a directory", path.display());
    }
    let regular_output = output.filter(|p| std::fs::metadata(p).map_or(true, |m| m.is_file()));
    Ok(match regular_output {
        Some(path) => {
            std::fs::File::create(path)
                .with_context(|| format!("cannot create --output {}", path.display()))?;
            (path.to_owned(), None)
        }
        None => {
            let nanos = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.subsec_nanos());
            let path = std::env::temp_dir().join(format!(
                "fitroom-replay-{}-{nanos}.jsonl",
                std::process::id()
            ));
            std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
                .with_context(|| format!("cannot create {}", path.display()))?;
            (path.clone(), Some(Relay(path)))
        }
    })
}

/// How a replay's processes went: the replay's outcome, and how each process ended.
struct Played {
    outcome: anyhow::Result<()>,
    statuses: Vec<(Role, ExitStatus)>,
}

/// Runs the three processes over the recording until the consumer is done (or one
/// fails, or `timeout`), then stops what still runs; fails only when the processes could
/// not be started.
fn play(
    dir: &Path,
    config_path: Option<&Path>,
    ipc: &IpcConfig,
    written: &Path,
    gltf: Option<&Path>,
    timeout: Duration,
    verbose: bool,
) -> anyhow::Result<Played> {
    // Like the demo: its processes log warnings and errors only, unless `-v`.
    let log_level: [OsString; 2] = [
        "--log-level".into(),
        if verbose { "info" } else { "warn" }.into(),
    ];
    let mut supervisor = Supervisor::for_pipeline(config_path, ipc, log_level)?;
    let mut consumer_args: Vec<OsString> = vec![
        "--lossless".into(),
        "--exit-on-end-of-stream".into(),
        "--output".into(),
        written.to_owned().into(),
    ];
    if let Some(dir) = gltf {
        consumer_args.push("--gltf".into());
        consumer_args.push(dir.into());
    }
    let processor_args: Vec<OsString> = vec!["--lossless".into(), "--exit-on-end-of-stream".into()];
    let producer_args: Vec<OsString> = vec![
        "--lossless".into(),
        "--rate".into(),
        "max".into(),
        "--recording".into(),
        dir.into(),
    ];
    supervisor.spawn_all([
        ChildSpec::new(Role::Consumer, consumer_args),
        ChildSpec::new(Role::Processor, processor_args),
        ChildSpec::new(Role::Producer, producer_args),
    ])?;
    let deadline = Instant::now() + timeout;
    let outcome = loop {
        match supervisor.next_event(Some(deadline)) {
            Event::Terminate => break Err(anyhow::anyhow!("interrupted")),
            Event::Timeout => {
                break Err(anyhow::anyhow!("the replay did not finish in {timeout:?}"));
            }
            Event::Exited { role, status } => {
                if let Err(e) = check_success(role, status) {
                    break Err(e);
                }
                if role == Role::Consumer {
                    break Ok(());
                }
            }
            Event::Line { .. } => {}
        }
    };
    // The producer and processor exit on their own after the end of stream; anything
    // still running is stopped.
    let statuses = supervisor.shutdown(SHUTDOWN_GRACE);
    Ok(Played { outcome, statuses })
}

/// With ground truth, the comparison the demo prints: on stdout when the lines went to a
/// file, on stderr when stdout carries them.
fn report_truth(
    dir: &Path,
    written: &Path,
    output: Option<&Path>,
    garments: &fitroom_consumer::GarmentCatalogue,
) -> anyhow::Result<()> {
    let truth = RecordingReader::open(dir)
        .and_then(|r| r.truth())
        .with_context(|| format!("cannot read the truth.json of {}", dir.display()))?;
    if let Some(truth) = truth {
        let text = std::fs::read_to_string(written)
            .with_context(|| format!("cannot read the output {}", written.display()))?;
        let mut report = Vec::new();
        write_truth_comparison(&mut report, &text, &truth, garments)?;
        if output.is_some() {
            std::io::stdout()
                .write_all(&report)
                .context("cannot write stdout")?;
        } else {
            std::io::stderr()
                .write_all(&report)
                .context("cannot write stderr")?;
        }
    }
    Ok(())
}

/// Non-empty lines of the regular file `path`.
fn count_lines(path: &Path) -> anyhow::Result<u64> {
    let file = std::fs::File::open(path)
        .with_context(|| format!("cannot read the output {}", path.display()))?;
    let mut reader = std::io::BufReader::new(file);
    let (mut lines, mut buf) = (0, Vec::new());
    loop {
        buf.clear();
        let n = reader
            .read_until(b'\n', &mut buf)
            .with_context(|| format!("cannot read the output {}", path.display()))?;
        if n == 0 {
            return Ok(lines);
        }
        if buf.iter().any(|b| !b.is_ascii_whitespace()) {
            lines += 1;
        }
    }
}

/// Why a replay of this recording produced nothing, from what the launcher knows.
fn no_parameters(dir: &Path, config: &FitroomConfig) -> anyhow::Error {
    let survey = RecordingReader::open(dir).and_then(|mut r| r.survey());
    let s: RecordingSurvey = match survey {
        Ok(s) => s,
        Err(e) => {
            return anyhow::anyhow!(
                "replay produced no parameters, and {} no longer opens: {e}",
                dir.display()
            );
        }
    };
    let window = config.consumer.window.frames;
    let max_gap_ms = config.consumer.session.max_gap_ms;
    let mut causes = Vec::new();
    if s.frames >= 2 && s.repeated_timestamps == s.frames - 1 {
        causes.push(format!(
            "all {} frames have the same timestamp_us ({}): every frame after the first \
             is rejected as out of order",
            s.frames, s.first_timestamp_us
        ));
    } else if s.repeated_timestamps > 0 {
        causes.push(format!(
            "{} frames repeat the previous frame's timestamp_us (rejected as out of order)",
            s.repeated_timestamps
        ));
    }
    if s.frames_with_subject == 0 {
        causes.push("no frame tracks a subject (`subject` is 0 in every frame)".to_owned());
    } else if s.frames_with_subject_pixels == 0 {
        causes.push(
            "no frame has a pixel of its subject in its label image (labels/*.png)".to_owned(),
        );
    } else if s.frames_with_subject_pixels < window as usize {
        causes.push(format!(
            "a window needs {window} used frames (consumer.window.frames), and only {} \
             frames have their subject's pixels",
            s.frames_with_subject_pixels
        ));
    }
    if s.largest_step_us > max_gap_ms.saturating_mul(1000) {
        causes.push(format!(
            "timestamps jump by up to {} ms, more than session.max-gap-ms = {max_gap_ms} \
             (each jump ends the sessions)",
            s.largest_step_us / 1000
        ));
    }
    if causes.is_empty() {
        causes.push(
            "the frames look usable: the processor's and consumer's logs give the reasons \
             frames were rejected"
                .to_owned(),
        );
    }
    anyhow::anyhow!(
        "replay produced no parameters: {} frames in the recording {} (timestamps {}–{} µs), \
         {} tracking a subject, {} with their subject's pixels; {}",
        s.frames,
        dir.display(),
        s.first_timestamp_us,
        s.last_timestamp_us,
        s.frames_with_subject,
        s.frames_with_subject_pixels,
        causes.join("; ")
    )
}

/// The last window of each subject in the contract-3 lines `text`, beside `truth` (a
/// recording has one subject, so one truth).
fn write_truth_comparison(
    out: &mut impl std::io::Write,
    text: &str,
    truth: &fitroom_producer::truth::Truth,
    garments: &fitroom_consumer::GarmentCatalogue,
) -> anyhow::Result<()> {
    use fitroom_shared_types::parameters::SimulationParametersJson;
    let mut last: std::collections::BTreeMap<u32, (usize, SimulationParametersJson)> =
        std::collections::BTreeMap::new();
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        let p: SimulationParametersJson = serde_json::from_str(line)
            .context("the consumer wrote a line that is not contract 3")?;
        let entry = last.entry(p.subject).or_insert((0, p.clone()));
        entry.0 += 1;
        entry.1 = p;
    }
    for (subject, (windows, p)) in &last {
        writeln!(
            out,
            "subject {subject}: {windows} windows; the last beside the recording's truth.json:"
        )?;
        crate::demo::write_comparison(out, truth, p, garments)?;
    }
    Ok(())
}
