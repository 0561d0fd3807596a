//! What a quarter turn gives the girths, on the FITTING half of ANSUR II (even rows) of
//! both body families: each person is rendered by the synthetic sensor (default
//! Kinect-class faults, or none with `--exact`) turning a quarter turn out and back
//! (`Turn::QUARTER`), then standing facing the camera; the processor's girths of the last
//! frame (fused from the turn, `MEASUREMENT_FLAG_GIRTHS_FROM_TURN`) are compared with the
//! truth, per family and sex, beside the front-only girths of the frame before the turn.
//!
//! `cargo run --release -p fitroom-processor --example turn_girths [-- PEOPLE_PER_SEX]
//! [--exact]` (default 20 per sex and family). The held-out half is the experiment's
//! (`fitroom experiment --conditions turn,mesh-turn`); this example never sees it.

#![allow(clippy::unwrap_used)]

use bytemuck::Zeroable;
use fitroom_processor::config::ProcessorConfig;
use fitroom_processor::frame_processor::FrameProcessor;
use fitroom_shared_types::{
    FrameHeader, FrameMeasurement, FrameView, Measure, frame_payload_len, split_frame_mut,
};
use fitroom_world::anthropometry::{Sex, load_embedded};
use fitroom_world::body::BodyFamily;
use fitroom_world::synthetic::{SyntheticConfig, SyntheticSensor, Turn};
use rayon::prelude::*;

const MEASURES: [Measure; 4] = [
    Measure::ChestGirth,
    Measure::WaistGirth,
    Measure::HipGirth,
    Measure::ChestDepth,
];

/// One person: the truths, the front-only values (first frame) and the turn's (last).
struct Person {
    family: BodyFamily,
    sex: Sex,
    truth: [f32; 4],
    front: [f32; 4],
    turn: [f32; 4],
    fused: [bool; 4],
}

fn measure(family: BodyFamily, sex: Sex, row: usize, exact: bool) -> anyhow::Result<Person> {
    let mut config = SyntheticConfig {
        body: family,
        sex,
        row,
        turn: Turn::QUARTER,
        ..SyntheticConfig::default()
    };
    if exact {
        config.faults = fitroom_world::faults::SensorFaults::none();
    }
    let mut sensor = SyntheticSensor::new(config.clone())?;
    let k = config.preset.intrinsics();
    let mut payload = vec![0u16; frame_payload_len(k.width, k.height)];
    let mut header = FrameHeader::zeroed();
    let mut processor = FrameProcessor::new(ProcessorConfig::default())?;
    let mut out = FrameMeasurement::zeroed();
    let values = |m: &FrameMeasurement| MEASURES.map(|q| m.measure(q).unwrap_or(f32::NAN));
    let mut front = [f32::NAN; 4];
    let frames = u64::from(Turn::QUARTER.frames) + 10;
    for frame in 0..frames {
        {
            let (depth, labels) = split_frame_mut(&mut payload, k.width, k.height)?;
            sensor.render_frame(frame, &mut header, depth, labels)?;
        }
        header.frame_id = frame;
        processor.process(FrameView::new(&header, &payload)?, &mut out);
        if frame == 0 {
            front = values(&out);
        }
    }
    let truth = sensor
        .truth()
        .ok_or_else(|| anyhow::anyhow!("no truth for row {row}"))?;
    let t = |v: Option<f32>| v.unwrap_or(f32::NAN);
    Ok(Person {
        family,
        sex,
        truth: [
            t(truth.chest_girth_mm),
            t(truth.waist_girth_mm),
            t(truth.hip_girth_mm),
            t(truth.chest_depth_mm),
        ],
        front,
        turn: values(&out),
        fused: MEASURES.map(|m| out.from_turn(m)),
    })
}

fn stats(errors: &[f32]) -> String {
    if errors.is_empty() {
        return "      —".to_owned();
    }
    let n = errors.len() as f32;
    let bias = errors.iter().sum::<f32>() / n;
    let mae = errors.iter().map(|e| e.abs()).sum::<f32>() / n;
    format!("{bias:+6.1} {mae:5.1}")
}

fn main() -> anyhow::Result<()> {
    let per_sex: usize = std::env::args()
        .skip(1)
        .find(|a| !a.starts_with("--"))
        .map(|a| a.parse())
        .transpose()?
        .unwrap_or(20);
    let exact = std::env::args().any(|a| a == "--exact");
    let mut jobs = Vec::new();
    for family in BodyFamily::ALL {
        for sex in [Sex::Female, Sex::Male] {
            let even = load_embedded(sex)?.len().div_ceil(2);
            let stride = (even / per_sex).max(1);
            for i in 0..per_sex.min(even) {
                jobs.push((family, sex, 2 * i * stride));
            }
        }
    }
    eprintln!("turn_girths: {} people (fitting half)", jobs.len());
    let people: Vec<Person> = jobs
        .par_iter()
        .map(|&(family, sex, row)| measure(family, sex, row, exact))
        .collect::<anyhow::Result<_>>()?;
    println!("bias / MAE mm, front-only (first frame) → turn (last frame)");
    for family in BodyFamily::ALL {
        for sex in [Sex::Female, Sex::Male] {
            let group: Vec<&Person> = people
                .iter()
                .filter(|p| p.family == family && p.sex == sex)
                .collect();
            let mut line = format!(
                "{:9} {:6} ({:2}):",
                family.name(),
                format!("{sex:?}"),
                group.len()
            );
            for (i, m) in MEASURES.iter().enumerate() {
                let err = |v: &dyn Fn(&Person) -> f32| -> Vec<f32> {
                    group
                        .iter()
                        .map(|p| v(p) - p.truth[i])
                        .filter(|e| e.is_finite())
                        .collect()
                };
                let fused = group.iter().filter(|p| p.fused[i]).count();
                line.push_str(&format!(
                    "  {} {} → {} ({fused:2} fused)",
                    m.key().trim_end_matches("_mm"),
                    stats(&err(&|p| p.front[i])),
                    stats(&err(&|p| p.turn[i]))
                ));
            }
            println!("{line}");
        }
    }
    Ok(())
}
