//! The demo (`cargo run --release`, no arguments): the three processes with the synthetic
//! sensor's three-shopper script (real ANSUR II rows stepping in and out one after
//! another), live at 30 fps; the launcher reads the consumer's contract-3 lines, stops the
//! pipeline once the script has played, and prints each shopper's last window beside the
//! ground truth. Only the intro, one line per shopper stepping in and the table reach
//! stdout; the processes log warnings and errors only, unless `-v` or `RUST_LOG`.

use std::collections::BTreeMap;
use std::ffi::OsString;
use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use fitroom_consumer::{ConsumerConfig, GarmentCatalogue, size_words_of_json};
use fitroom_producer::truth::Truth;
use fitroom_shared_types::parameters::SimulationParametersJson;
use fitroom_shared_types::services::{IpcConfig, ServiceNames};
use fitroom_shared_types::{Joint, Measure};
use fitroom_world::anthropometry::Sex;
use fitroom_world::synthetic::{SyntheticConfig, SyntheticSensor};

use fitroom_transport::cli::IpcArgs;

use crate::ipc::SHUTDOWN_GRACE;
use crate::supervisor::{ChildSpec, Event, Role, Supervisor, describe};

/// Options of `fitroom demo`.
#[derive(clap::Args, Debug, Clone)]
pub struct DemoArgs {
    /// Gives up (non-zero exit) when the shoppers' parameters did not all arrive in time.
    #[arg(long, default_value_t = 50)]
    pub timeout_s: u64,
    /// Also writes the contract-3 JSON lines (one per window) to this file.
    #[arg(long)]
    pub output: Option<PathBuf>,
    /// Also writes every window as a binary glTF scene, DIR/<session>-<window>.glb: the
    /// collision spheres and capsules and the scaled avatar (docs/contracts.md).
    #[arg(long, value_name = "DIR")]
    pub gltf: Option<PathBuf>,
    /// Where the demo's pipeline lives (default: a service root of its own, so a kiosk is
    /// not disturbed).
    #[command(flatten)]
    pub ipc: IpcArgs,
}

impl Default for DemoArgs {
    fn default() -> Self {
        Self {
            timeout_s: 50,
            output: None,
            gltf: None,
            ipc: IpcArgs::default(),
        }
    }
}

/// One shopper of the script and what the pipeline said about them.
struct ShopperRow {
    label: u8,
    who: String,
    truth: Truth,
    /// Every window of the shopper's session, in arrival order.
    windows: Vec<SimulationParametersJson>,
}

/// How long the demo waits, once the producer has played the script, for the windows of
/// its last frames to come through the processor and the consumer.
const DRAIN: Duration = Duration::from_secs(1);

pub fn run(args: &DemoArgs, verbose: bool) -> anyhow::Result<()> {
    let script = SyntheticConfig::three_shoppers();
    let sensor = SyntheticSensor::new(script.clone()).context("the demo's synthetic sensor")?;
    let mut shoppers: Vec<ShopperRow> = sensor
        .truths()
        .into_iter()
        .map(|(label, subject, truth)| ShopperRow {
            label,
            who: format!(
                "{} (ANSUR II {} row {}, subject {})",
                match subject.sex {
                    Sex::Female => "a woman",
                    Sex::Male => "a man",
                },
                subject.sex.name(),
                subject.row,
                subject.subject_id
            ),
            truth: *truth,
            windows: Vec::new(),
        })
        .collect();
    drop(sensor);
    if shoppers.is_empty() {
        bail!("the demo script has no shoppers");
    }
    let script_frames: u64 = script
        .shoppers
        .iter()
        .map(|s| u64::from(s.frames) + u64::from(script.gap_frames))
        .sum();
    let window_frames = ConsumerConfig::default().window.frames.max(1);
    let expected_windows: Vec<usize> = script
        .shoppers
        .iter()
        .map(|s| (s.frames / window_frames) as usize)
        .collect();

    let ipc = args.ipc.apply(IpcConfig {
        service_root: format!("fitroom-demo-{}", std::process::id()),
        ..IpcConfig::default()
    })?;
    let per_shopper: Vec<String> = script
        .shoppers
        .iter()
        .map(|s| s.frames.to_string())
        .collect();
    println!(
        "fitroom demo: {} synthetic shoppers step in and out in front of a synthetic depth \
         sensor, one after another ({} frames each, {} empty frames after each: {} frames, \
         {:.0} s at {} fps)…",
        shoppers.len(),
        per_shopper.join(" / "),
        script.gap_frames,
        script_frames,
        script_frames as f64 / f64::from(script.fps.max(1)),
        script.fps
    );
    let log_level: [OsString; 2] = [
        "--log-level".into(),
        if verbose { "info" } else { "warn" }.into(),
    ];
    let mut supervisor = Supervisor::for_pipeline(None, &ipc, log_level)?;
    let consumer_args: Vec<OsString> = match &args.gltf {
        Some(dir) => vec!["--gltf".into(), dir.into()],
        None => Vec::new(),
    };
    // The producer's default source is this script (repeating); the demo plays it once.
    // The launcher reads the consumer's contract-3 lines itself.
    supervisor.spawn_all([
        ChildSpec {
            capture_stdout: true,
            ..ChildSpec::new(Role::Consumer, consumer_args)
        },
        ChildSpec::new(Role::Processor, Vec::new()),
        ChildSpec::new(
            Role::Producer,
            vec!["--max-frames".into(), script_frames.to_string().into()],
        ),
    ])?;
    let started = Instant::now();
    let deadline = started + Duration::from_secs(args.timeout_s);
    let mut lines: Vec<String> = Vec::new();
    let mut played: Option<Instant> = None;
    let all_arrived = |shoppers: &[ShopperRow]| {
        shoppers
            .iter()
            .zip(&expected_windows)
            .all(|(s, &n)| s.windows.len() >= n.max(1))
    };
    let outcome: anyhow::Result<()> = loop {
        if all_arrived(&shoppers) {
            break Ok(());
        }
        let wait_until = played.map_or(deadline, |at| deadline.min(at + DRAIN));
        match supervisor.next_event(Some(wait_until)) {
            Event::Line {
                role: Role::Consumer,
                line,
            } => match serde_json::from_str::<SimulationParametersJson>(&line) {
                Ok(p) => {
                    if let Some(row) = shoppers
                        .iter_mut()
                        .find(|s| u32::from(s.label) == p.subject)
                    {
                        if row.windows.is_empty() {
                            println!(
                                "  shopper {} steps in: {}; first parameters after {:.1} s",
                                row.label,
                                row.who,
                                started.elapsed().as_secs_f32()
                            );
                        }
                        row.windows.push(p);
                    }
                    lines.push(line);
                }
                Err(e) => tracing::warn!("not a contract-3 line ({e}): {line}"),
            },
            Event::Line { .. } => {}
            Event::Exited { role, status } => {
                if role != Role::Producer || !status.success() {
                    break Err(anyhow::anyhow!(
                        "the {role} stopped ({}) before every shopper got parameters",
                        describe(status)
                    ));
                }
                played = Some(Instant::now());
            }
            Event::Timeout if played.is_some() && Instant::now() < deadline => {
                // The script has played and its last windows had time to come through:
                // what arrived is what the pipeline made of it.
                if shoppers.iter().all(|s| !s.windows.is_empty()) {
                    break Ok(());
                }
                break Err(anyhow::anyhow!(
                    "the script played, and only {} of {} shoppers got parameters",
                    shoppers.iter().filter(|s| !s.windows.is_empty()).count(),
                    shoppers.len()
                ));
            }
            Event::Timeout => {
                break Err(anyhow::anyhow!(
                    "timed out after {} s: only {} of {} shoppers got parameters",
                    args.timeout_s,
                    shoppers.iter().filter(|s| !s.windows.is_empty()).count(),
                    shoppers.len()
                ));
            }
            Event::Terminate => break Err(anyhow::anyhow!("interrupted")),
        }
    };
    supervisor.shutdown(SHUTDOWN_GRACE);
    outcome?;
    let elapsed = started.elapsed();
    if let Some(path) = &args.output {
        let mut text = lines.join("\n");
        text.push('\n');
        std::fs::write(path, text)
            .with_context(|| format!("cannot write --output {}", path.display()))?;
    }
    let mut out = std::io::stdout().lock();
    for s in &shoppers {
        let Some(last) = s.windows.last() else {
            continue;
        };
        writeln!(out)?;
        writeln!(
            out,
            "Shopper {} — {}: {} windows of one second; the last:",
            s.label,
            s.who,
            s.windows.len()
        )?;
        write_comparison(
            &mut out,
            &s.truth,
            last,
            &ConsumerConfig::default().garments,
        )?;
    }
    writeln!(out)?;
    writeln!(
        out,
        "{} contract-3 parameter sets (one per window) in {:.1} s, published over iceoryx2 \
         shared memory on `{}`, where a simulator reads them (the demo's own service root, \
         gone now that the demo ended); {}.",
        lines.len(),
        elapsed.as_secs_f32(),
        ServiceNames::new(&ipc.service_root).simulation_parameters(),
        match &args.output {
            Some(path) => format!("the JSON lines are in {}", path.display()),
            None => "`fitroom demo --output FILE` also writes them as JSON lines".to_owned(),
        }
    )?;
    if let Some(dir) = &args.gltf {
        writeln!(
            out,
            "Each window as a glTF scene (spheres, capsules, the scaled avatar): {}/<session>-<window>.glb.",
            dir.display()
        )?;
    }
    out.flush()?;
    Ok(())
}

fn fmt_mm(v: Option<f32>) -> String {
    v.map_or_else(|| "—".to_owned(), |v| format!("{v:.1}"))
}

fn fmt_scale(factors: &[Option<f32>; 3]) -> String {
    let parts: Vec<String> = factors
        .iter()
        .map(|f| f.map_or_else(|| "—".to_owned(), |f| format!("{f:.3}")))
        .collect();
    format!("[{}]", parts.join(", "))
}

fn error_mm(estimate: Option<f32>, truth: f32) -> String {
    estimate.map_or_else(|| "—".to_owned(), |e| format!("{:+.1}", e - truth))
}

fn error_pct(estimate: Option<f32>, truth: f32) -> String {
    match estimate {
        Some(e) if truth > 0.0 => format!("{:+.1} %", (e - truth) / truth * 100.0),
        _ => "—".to_owned(),
    }
}

/// Writes one window's parameters beside the ground truth: every measure fitted vs true
/// in mm with its error in mm and %, the spheres' mean radius error, the scale factors.
/// The demo prints it for each shopper, `replay` for a recording with `truth.json`.
pub(crate) fn write_comparison(
    out: &mut impl Write,
    truth: &Truth,
    p: &SimulationParametersJson,
    garments: &GarmentCatalogue,
) -> std::io::Result<()> {
    writeln!(
        out,
        "  window {} of session {}: frames at {:.2}–{:.2} s, {} used, {} rejected",
        p.window.index,
        p.session,
        p.window.first_timestamp_us as f64 / 1e6,
        p.window.last_timestamp_us as f64 / 1e6,
        p.window.frames_used,
        p.window.frames_rejected
    )?;
    writeln!(
        out,
        "  {:<22} {:>11} {:>10} {:>10} {:>9}",
        "measure", "fitted (mm)", "true (mm)", "error (mm)", "error"
    )?;
    let rows: [(&str, Measure, f32); 7] = [
        ("body height", Measure::Height, truth.stature_mm),
        (
            "shoulder width",
            Measure::ShoulderWidth,
            truth.shoulder_width_mm,
        ),
        ("head height", Measure::HeadHeight, truth.head_height_mm),
        ("head width", Measure::HeadWidth, truth.head_breadth_mm),
        ("hip height", Measure::HipHeight, truth.hip_height_mm),
        (
            "elbow to fingertip",
            Measure::ElbowFingertip,
            truth.forearm_hand_length_mm,
        ),
        (
            "wrist to fingertip",
            Measure::WristFingertip,
            truth.hand_length_mm,
        ),
    ];
    // The girths' truth is absent from recordings made before they were measured.
    let girths = [
        ("chest girth", Measure::ChestGirth, truth.chest_girth_mm),
        ("waist girth", Measure::WaistGirth, truth.waist_girth_mm),
        ("hip girth", Measure::HipGirth, truth.hip_girth_mm),
        ("chest depth", Measure::ChestDepth, truth.chest_depth_mm),
    ]
    .into_iter()
    .filter_map(|(name, m, t)| Some((name, m, t?)));
    for (name, measure, true_mm) in rows.into_iter().chain(girths) {
        let estimate = p.body.get(measure);
        writeln!(
            out,
            "  {:<22} {:>11} {:>10.1} {:>10} {:>9}",
            name,
            fmt_mm(estimate),
            true_mm,
            error_mm(estimate, true_mm),
            error_pct(estimate, true_mm)
        )?;
    }
    let radii: BTreeMap<Joint, Option<f32>> = p
        .spheres
        .iter()
        .map(|sp| (sp.joint, sp.radius_mm))
        .collect();
    let mut errors: Vec<f32> = Vec::new();
    let mut true_sum = 0.0;
    for joint in Joint::ALL {
        if let Some(Some(r)) = radii.get(&joint) {
            let t = truth.sphere_radius_mm.get(joint);
            errors.push((r - t).abs());
            true_sum += t;
        }
    }
    if errors.is_empty() {
        writeln!(out, "  sphere radii           no sphere fitted")?;
    } else {
        let n = errors.len() as f32;
        let mean_error = errors.iter().sum::<f32>() / n;
        writeln!(
            out,
            "  sphere radii           {}/15 fitted, mean |error| {:.1} mm ({:.0} % of the mean true radius)",
            errors.len(),
            mean_error,
            mean_error / (true_sum / n).max(f32::MIN_POSITIVE) * 100.0
        )?;
    }
    let garment = garments.get(&p.scale.garment_id);
    match (&p.scale.size, garment) {
        (Some(size), Some(garment)) if size.dimension.is_some() => writeln!(
            out,
            "  size to try            {}{}",
            size_words_of_json(garment, p),
            size.margin_mm.map_or_else(String::new, |m| format!(
                " ({m:.0} mm inside the size's range{})",
                if m < 10.0 {
                    ": near the next size, try both"
                } else {
                    ""
                }
            ))
        )?,
        (Some(size), _) => writeln!(
            out,
            "  size to try            {} {}'s {}{}",
            p.scale.garment_id,
            size.cut,
            size.size,
            size.margin.map_or_else(String::new, |m| format!(
                " (margin to the next size {:.1} % of a scale factor{})",
                m * 100.0,
                if m < 0.01 { ": between two sizes" } else { "" }
            ))
        )?,
        (None, _) => writeln!(
            out,
            "  size to try            {} (no size chosen)",
            p.scale.garment_id
        )?,
    }
    // Each factor is measured / reference per axis (x shoulder width, y height, z = x or
    // the chest depth's, as `scale.z` says):
    // not one uniform factor. The garment's is against the recommended size.
    if p.scale.avatar == p.scale.garment {
        writeln!(
            out,
            "  scale [x, y, z]        avatar and garment {} (same fit body): {}",
            p.scale.garment_id,
            fmt_scale(&p.scale.avatar)
        )?;
    } else {
        writeln!(
            out,
            "  scale [x, y, z]        avatar {}, garment {} {}",
            fmt_scale(&p.scale.avatar),
            p.scale.garment_id,
            fmt_scale(&p.scale.garment)
        )?;
    }
    Ok(())
}
