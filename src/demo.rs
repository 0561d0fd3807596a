//! The demo (`cargo run --release`, no arguments): the three processes with the synthetic
//! sensor's three-shopper script (real ANSUR II rows stepping in and out one after
//! another), live at 30 fps; the launcher reads the consumer's contract-3 lines, stops the
//! pipeline once every shopper got parameters, and prints them beside the ground truth.

use std::collections::BTreeMap;
use std::ffi::OsString;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use fitroom_producer::truth::Truth;
use fitroom_shared_types::parameters::SimulationParametersJson;
use fitroom_shared_types::services::IpcConfig;
use fitroom_shared_types::{Joint, Measure};
use fitroom_world::synthetic::{SyntheticConfig, SyntheticSensor};

use fitroom_transport::cli::IpcArgs;

use crate::supervisor::{ChildSpec, Event, Role, Supervisor, child_args, describe};

/// Options of `fitroom demo`.
#[derive(clap::Args, Debug, Clone)]
pub struct DemoArgs {
    /// Gives up (non-zero exit) when the shoppers' parameters did not all arrive in time.
    #[arg(long, default_value_t = 50)]
    pub timeout_s: u64,
    /// Where the demo's pipeline lives (default: a service root of its own, so a kiosk is
    /// not disturbed).
    #[command(flatten)]
    pub ipc: IpcArgs,
}

impl Default for DemoArgs {
    fn default() -> Self {
        Self {
            timeout_s: 50,
            ipc: IpcArgs::default(),
        }
    }
}

/// One shopper of the script and what the pipeline said about them.
struct ShopperRow {
    label: u8,
    who: String,
    truth: Truth,
    parameters: Option<SimulationParametersJson>,
}

pub fn run(args: &DemoArgs) -> anyhow::Result<()> {
    let script = SyntheticConfig::three_shoppers();
    let sensor = SyntheticSensor::new(script.clone()).context("the demo's synthetic sensor")?;
    let mut shoppers: Vec<ShopperRow> = sensor
        .truths()
        .into_iter()
        .map(|(label, subject, truth)| ShopperRow {
            label,
            who: format!(
                "{:?} row {} (ANSUR II subject {})",
                subject.sex, subject.row, subject.subject_id
            ),
            truth: *truth,
            parameters: None,
        })
        .collect();
    drop(sensor);
    let script_frames: u64 = script
        .shoppers
        .iter()
        .map(|s| u64::from(s.frames) + u64::from(script.gap_frames))
        .sum();

    let ipc = args.ipc.apply(IpcConfig {
        service_root: format!("fitroom-demo-{}", std::process::id()),
        ..IpcConfig::default()
    })?;
    let common = child_args(None, &ipc);
    println!(
        "fitroom demo: {} synthetic shoppers step in and out ({} frames at 30 fps)…",
        shoppers.len(),
        script_frames
    );
    let mut supervisor = Supervisor::new(common, ipc.clone())?;
    // The producer's default source is this script (repeating); the demo plays it once.
    for (role, extra) in [
        (Role::Consumer, Vec::<OsString>::new()),
        (Role::Processor, Vec::new()),
        (
            Role::Producer,
            vec!["--max-frames".into(), script_frames.to_string().into()],
        ),
    ] {
        supervisor.spawn(ChildSpec {
            role,
            args: extra,
            capture_stdout: role == Role::Consumer,
        })?;
    }
    let started = Instant::now();
    let deadline = started + Duration::from_secs(args.timeout_s);
    let outcome: anyhow::Result<()> = loop {
        if shoppers.iter().all(|s| s.parameters.is_some()) {
            break Ok(());
        }
        match supervisor.next_event(Some(deadline)) {
            Event::Line {
                role: Role::Consumer,
                line,
            } => match serde_json::from_str::<SimulationParametersJson>(&line) {
                Ok(p) => {
                    if let Some(row) = shoppers
                        .iter_mut()
                        .find(|s| u32::from(s.label) == p.subject && s.parameters.is_none())
                    {
                        row.parameters = Some(p);
                    }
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
            }
            Event::Timeout => {
                break Err(anyhow::anyhow!(
                    "timed out after {} s: only {} of {} shoppers got parameters",
                    args.timeout_s,
                    shoppers.iter().filter(|s| s.parameters.is_some()).count(),
                    shoppers.len()
                ));
            }
            Event::Terminate => break Err(anyhow::anyhow!("interrupted")),
        }
    };
    supervisor.shutdown(Duration::from_millis(900));
    outcome?;
    print_table(&shoppers);
    println!(
        "{} sessions of parameters in {:.1} s.",
        shoppers.len(),
        started.elapsed().as_secs_f32()
    );
    if shoppers.is_empty() {
        bail!("the demo script has no shoppers");
    }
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

fn error_pct(estimate: Option<f32>, truth: f32) -> String {
    match estimate {
        Some(e) if truth > 0.0 => format!("{:+.1} %", (e - truth) / truth * 100.0),
        _ => "—".to_owned(),
    }
}

fn print_table(shoppers: &[ShopperRow]) {
    for s in shoppers {
        let Some(p) = &s.parameters else { continue };
        println!();
        println!(
            "Shopper {} — {}: session {}, frames {}..{} µs, {} frames used, {} rejected",
            s.label,
            s.who,
            p.session,
            p.window.first_timestamp_us,
            p.window.last_timestamp_us,
            p.window.frames_used,
            p.window.frames_rejected
        );
        println!(
            "  {:<26} {:>10} {:>10} {:>9}",
            "measure (mm)", "fitroom", "truth", "error"
        );
        let rows: [(&str, Measure, f32); 7] = [
            ("body height", Measure::Height, s.truth.stature_mm),
            (
                "shoulder width",
                Measure::ShoulderWidth,
                s.truth.shoulder_width_mm,
            ),
            ("head height", Measure::HeadHeight, s.truth.head_height_mm),
            ("head width", Measure::HeadWidth, s.truth.head_breadth_mm),
            ("hip height", Measure::HipHeight, s.truth.hip_height_mm),
            (
                "elbow to fingertip",
                Measure::ElbowFingertip,
                s.truth.forearm_hand_length_mm,
            ),
            (
                "wrist to fingertip",
                Measure::WristFingertip,
                s.truth.hand_length_mm,
            ),
        ];
        for (name, measure, truth) in rows {
            let estimate = p.body.get(measure);
            println!(
                "  {:<26} {:>10} {:>10.1} {:>9}",
                name,
                fmt_mm(estimate),
                truth,
                error_pct(estimate, truth)
            );
        }
        let radii: BTreeMap<Joint, Option<f32>> = p
            .spheres
            .iter()
            .map(|sp| (sp.joint, sp.radius_mm))
            .collect();
        let mut errors: Vec<f32> = Vec::new();
        for joint in Joint::ALL {
            if let Some(Some(r)) = radii.get(&joint) {
                errors.push((r - s.truth.sphere_radius_mm.get(joint)).abs());
            }
        }
        let mean_error = if errors.is_empty() {
            None
        } else {
            Some(errors.iter().sum::<f32>() / errors.len() as f32)
        };
        println!(
            "  {:<26} {:>10} {:>10} {:>9}",
            "sphere radius |error|",
            fmt_mm(mean_error),
            format!("{}/15", errors.len()),
            "mean"
        );
        println!(
            "  scale: avatar {}, garment {} {}",
            fmt_scale(&p.scale.avatar),
            p.scale.garment_id,
            fmt_scale(&p.scale.garment)
        );
    }
}
