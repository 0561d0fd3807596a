//! Fits the girths' back model (`body_dimensions::FITTED_GIRTH_MODEL`): each girth, and
//! the chest depth, as a linear function of what the camera sees of the front of the
//! cross-section (its central arc and its width; for the depth, the front depth and the
//! width), by least squares on the FITTING half of ANSUR II (even rows) of BOTH body
//! families (the primitive bodies and the realistic MakeHuman meshes), rendered by the
//! synthetic sensor with its default Kinect-class faults at its default distance, the
//! features averaged over `FRAMES` frames per person as the consumer averages a window.
//!
//! `cargo run --release -p fitroom-processor --example fit_girths [-- PEOPLE_PER_SEX]
//! [--exact] [--at-level]` (default 60 per sex and family: 240 people) prints the fitted
//! constants, then per family and sex the fit's bias and MAE on these (fitting) people,
//! and, for comparison, a mirror-image back (`arc + mirror`, no fitting: right for a
//! section symmetric front to back) and the single predictors (arc or depth alone, width
//! alone). `--exact` renders without any sensor fault; `--at-level` compares with the
//! true girth at the estimator's own level instead of the truth's (what the features can
//! do, apart from choosing the level). The levels are chosen by the model the processor
//! is built with; after pasting new constants run it again (the levels move with the
//! model).

#![allow(clippy::unwrap_used)]

use bytemuck::Zeroable;
use fitroom_processor::config::ProcessorConfig;
use fitroom_processor::frame_processor::FrameProcessor;
use fitroom_processor::girths::LevelFeatures;
use fitroom_shared_types::{
    FrameHeader, FrameMeasurement, FrameView, frame_payload_len, split_frame_mut,
};
use fitroom_world::anthropometry::{Sex, load_embedded};
use fitroom_world::body::BodyFamily;
use fitroom_world::girths::{HIP_PARTS, Slicer, TRUNK_PARTS};
use fitroom_world::synthetic::{SyntheticConfig, SyntheticSensor};
use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;

/// Frames averaged per person (a third of a window keeps the fit quick; the features'
/// frame-to-frame noise averages out in the fit anyway).
const FRAMES: u64 = 10;

/// One person's averaged features and truths: chest, waist, hips, then the chest depth.
#[derive(Clone, Copy, Debug)]
struct Person {
    family: BodyFamily,
    sex: Sex,
    features: [Option<LevelFeatures>; 3],
    truth: [f32; 4],
    /// The true girth (and chest depth) at the estimator's own levels.
    at_level: [f32; 4],
}

fn measure(family: BodyFamily, sex: Sex, row: usize) -> anyhow::Result<Person> {
    let mut config = SyntheticConfig {
        body: family,
        sex,
        row,
        shoppers: Vec::new(),
        ..SyntheticConfig::default()
    };
    if std::env::args().any(|a| a == "--exact") {
        config.faults = fitroom_world::faults::SensorFaults::none();
    }
    let mut sensor = SyntheticSensor::new(config.clone())?;
    let k = config.preset.intrinsics();
    let mut payload = vec![0u16; frame_payload_len(k.width, k.height)];
    let mut header = FrameHeader::zeroed();
    let mut processor = FrameProcessor::new(ProcessorConfig::default())?;
    let mut out = FrameMeasurement::zeroed();
    let mut sums = [(LevelFeatures::default(), 0u32); 3];
    for frame in 0..FRAMES {
        {
            let (depth, labels) = split_frame_mut(&mut payload, k.width, k.height)?;
            if !sensor.render_frame(frame, &mut header, depth, labels)? {
                break;
            }
        }
        processor.process(FrameView::new(&header, &payload)?, &mut out);
        let Some(girths) = processor.last_girths() else {
            continue;
        };
        for (sum, f) in sums.iter_mut().zip(girths.features) {
            if let Ok(f) = f {
                sum.0.width_mm += f.width_mm;
                sum.0.arc_mm += f.arc_mm;
                sum.0.depth_mm += f.depth_mm;
                sum.0.height_mm += f.height_mm;
                sum.0.mirror_mm += f.mirror_mm;
                sum.1 += 1;
            }
        }
    }
    let truth = sensor
        .truth()
        .ok_or_else(|| anyhow::anyhow!("no truth for row {row}"))?;
    let t = |v: Option<f32>| v.unwrap_or(f32::NAN);
    let subject = fitroom_world::anthropometry::embedded_subject(sex, row)?;
    let (trunk, hips) = match family {
        BodyFamily::Primitive => {
            let body =
                fitroom_world::body::Body::build(&subject, fitroom_world::body::Pose::APose, 0.0);
            (
                Slicer::new(&body, TRUNK_PARTS)?,
                Slicer::new(&body, HIP_PARTS)?,
            )
        }
        BodyFamily::Mesh => {
            let model = fitroom_world::mesh_body::BodyModel::embedded()?;
            let shape = model.posed(&model.phenotype_for(&subject));
            (
                Slicer::of_mesh(&shape.mesh, TRUNK_PARTS)?,
                Slicer::of_mesh(&shape.mesh, HIP_PARTS)?,
            )
        }
    };
    let features = sums.map(|(f, n)| {
        (n * 2 >= FRAMES as u32).then(|| {
            let k = 1.0 / n as f32;
            LevelFeatures {
                height_mm: f.height_mm * k,
                width_mm: f.width_mm * k,
                arc_mm: f.arc_mm * k,
                depth_mm: f.depth_mm * k,
                mirror_mm: f.mirror_mm * k,
            }
        })
    });
    let section = |slicer: &Slicer, level: usize| {
        features[level].and_then(|f| slicer.section(f.height_mm).ok())
    };
    let at_level = [
        section(&trunk, 0).map_or(f32::NAN, |s| s.girth_mm),
        section(&trunk, 1).map_or(f32::NAN, |s| s.girth_mm),
        section(&hips, 2).map_or(f32::NAN, |s| s.girth_mm),
        section(&trunk, 0).map_or(f32::NAN, |s| s.depth_mm),
    ];
    Ok(Person {
        family,
        sex,
        features,
        at_level,
        truth: [
            t(truth.chest_girth_mm),
            t(truth.waist_girth_mm),
            t(truth.hip_girth_mm),
            t(truth.chest_depth_mm),
        ],
    })
}

/// Least squares of `y ≈ a·x1 + b·x2 + c`.
fn fit3(rows: &[(f64, f64, f64)]) -> [f64; 3] {
    let mut ata = Matrix3::<f64>::zeros();
    let mut aty = Vector3::<f64>::zeros();
    for &(x1, x2, y) in rows {
        let a = Vector3::new(x1, x2, 1.0);
        ata += a * a.transpose();
        aty += a * y;
    }
    let s = ata.lu().solve(&aty).unwrap_or_else(Vector3::zeros);
    [s[0], s[1], s[2]]
}

/// Least squares of `y ≈ a·x + c`.
fn fit2(rows: &[(f64, f64)]) -> [f64; 2] {
    let n = rows.len() as f64;
    let (sx, sy) = rows
        .iter()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x, b + y));
    let (mx, my) = (sx / n, sy / n);
    let (sxy, sxx) = rows.iter().fold((0.0, 0.0), |(a, b), (x, y)| {
        (a + (x - mx) * (y - my), b + (x - mx) * (x - mx))
    });
    let a = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    [a, my - a * mx]
}

fn main() -> anyhow::Result<()> {
    let per_sex: usize = std::env::args()
        .skip(1)
        .find(|a| !a.starts_with("--"))
        .map(|a| a.parse())
        .transpose()?
        .unwrap_or(60);
    let mut jobs = Vec::new();
    for family in BodyFamily::ALL {
        for sex in [Sex::Female, Sex::Male] {
            let rows = load_embedded(sex)?.len();
            let even = rows.div_ceil(2);
            let stride = (even / per_sex).max(1);
            for i in 0..per_sex.min(even) {
                jobs.push((family, sex, 2 * i * stride));
            }
        }
    }
    eprintln!(
        "fit_girths: {} people (fitting half), {FRAMES} frames each",
        jobs.len()
    );
    let people: Vec<Person> = jobs
        .par_iter()
        .map(|&(family, sex, row)| measure(family, sex, row))
        .collect::<anyhow::Result<_>>()?;

    let names = ["chest_girth", "waist_girth", "hip_girth", "chest_depth"];
    for (level, name) in names.iter().enumerate() {
        let f_level = if level == 3 { 0 } else { level };
        let usable: Vec<(&Person, LevelFeatures, f64)> = people
            .iter()
            .filter_map(|p| {
                let f = p.features[f_level]?;
                let t = if std::env::args().any(|a| a == "--at-level") {
                    f64::from(p.at_level[level])
                } else {
                    f64::from(p.truth[level])
                };
                t.is_finite().then_some((p, f, t))
            })
            .collect();
        let x2 = |f: &LevelFeatures| f64::from(f.width_mm);
        let x1 = |f: &LevelFeatures| f64::from(if level == 3 { f.depth_mm } else { f.arc_mm });
        let rows: Vec<(f64, f64, f64)> =
            usable.iter().map(|(_, f, t)| (x1(f), x2(f), *t)).collect();
        let model = fit3(&rows);
        let by_x1 = fit2(&rows.iter().map(|r| (r.0, r.2)).collect::<Vec<_>>());
        let by_width = fit2(&rows.iter().map(|r| (r.1, r.2)).collect::<Vec<_>>());
        println!(
            "{name}: [{:.4}, {:.4}, {:.1}]  ({} people)",
            model[0],
            model[1],
            model[2],
            usable.len()
        );
        for family in BodyFamily::ALL {
            for sex in [Sex::Female, Sex::Male] {
                let group: Vec<&(&Person, LevelFeatures, f64)> = usable
                    .iter()
                    .filter(|(p, _, _)| p.family == family && p.sex == sex)
                    .collect();
                if group.is_empty() {
                    continue;
                }
                let stats = |predict: &dyn Fn(&LevelFeatures) -> f64| {
                    let errors: Vec<f64> = group.iter().map(|(_, f, t)| predict(f) - t).collect();
                    let n = errors.len() as f64;
                    (
                        errors.iter().sum::<f64>() / n,
                        errors.iter().map(|e| e.abs()).sum::<f64>() / n,
                    )
                };
                let (bias, mae) = stats(&|f| model[0] * x1(f) + model[1] * x2(f) + model[2]);
                let (bias_sym, mae_sym) = stats(&|f| {
                    if level == 3 {
                        2.0 * x1(f)
                    } else {
                        x1(f) + f64::from(f.mirror_mm)
                    }
                });
                let (_, mae_x1) = stats(&|f| by_x1[0] * x1(f) + by_x1[1]);
                let (_, mae_w) = stats(&|f| by_width[0] * x2(f) + by_width[1]);
                println!(
                    "  {:9} {:6}: bias {bias:+6.1}  MAE {mae:5.1}  (mirror: {bias_sym:+6.1} {mae_sym:5.1}; single: {} {mae_x1:5.1}, width {mae_w:5.1}; n {})",
                    family.name(),
                    format!("{sex:?}"),
                    if level == 3 { "depth" } else { "arc" },
                    group.len()
                );
            }
        }
    }
    let missing = people
        .iter()
        .filter(|p| p.features.iter().any(Option::is_none))
        .count();
    println!(
        "people with a level unmeasured: {missing} of {}",
        people.len()
    );
    Ok(())
}
