//! The true girths of the synthetic bodies (`fitroom_world::girths`, contract 2's
//! `chest_girth_mm`, `waist_girth_mm`, `hip_girth_mm`, `chest_depth_mm`) against the
//! tape measurements of the ANSUR II rows they were built from:
//!
//!     cargo run --release -p fitroom-world --example girth_truth [-- PEOPLE_PER_SEX]
//!
//! For PEOPLE_PER_SEX rows (default 40) spread evenly over each sex's table, built as
//! each body family (primitive in the A-pose, realistic mesh): the mean and SD of the
//! true girths, of truth − the row's tape value (`chestcircumference`,
//! `waistcircumference` — taken at the navel, not the natural waist — ,
//! `buttockcircumference`, `chestdepth`), the levels as fractions of stature beside the
//! row's own landmark (`chestheight`, `waistheightomphalion`, `buttockheight`), and the
//! time `girths_for` takes per body. Neither family is built to those tape columns (the
//! primitive trunk is elliptic frusta through the breadths and depths; the mesh follows
//! stature, mass and muscularity only), so the differences describe the bodies, not an
//! error of the measurement.

use std::time::Instant;

use fitroom_world::anthropometry::{Sex, load_embedded};
use fitroom_world::body::{Body, BodyFamily, Pose};
use fitroom_world::girths::girths_for;
use fitroom_world::mesh_body::BodyModel;

fn summary(name: &str, values: &[f32]) {
    let finite: Vec<f32> = values.iter().copied().filter(|v| v.is_finite()).collect();
    let n = finite.len() as f32;
    let mean = finite.iter().sum::<f32>() / n.max(1.0);
    let sd = (finite.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / (n - 1.0).max(1.0)).sqrt();
    let missing = values.len() - finite.len();
    let note = if missing > 0 {
        format!("  ({missing} missing)")
    } else {
        String::new()
    };
    println!("  {name:<46} mean {mean:+9.4}  SD {sd:8.4}{note}");
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let per_sex: usize = std::env::args()
        .nth(1)
        .map(|a| a.parse())
        .transpose()?
        .unwrap_or(40);
    let model = BodyModel::embedded()?;
    for family in BodyFamily::ALL {
        for sex in [Sex::Female, Sex::Male] {
            let rows = load_embedded(sex)?;
            let n = per_sex.clamp(1, rows.len());
            let mut v: [Vec<f32>; 15] = Default::default();
            for i in 0..n {
                let s = &rows[i * rows.len() / n];
                let body = match family {
                    BodyFamily::Primitive => Body::build(s, Pose::APose, 0.0),
                    BodyFamily::Mesh => Body::from_mesh(&model.posed(&model.phenotype_for(s))),
                };
                let start = Instant::now();
                let g = girths_for(&body, sex);
                let ms = start.elapsed().as_secs_f32() * 1e3;
                let stature = body.vertex.y;
                let values = [
                    g.chest_mm,
                    g.waist_mm,
                    g.hip_mm,
                    g.chest_depth_mm,
                    g.chest_mm - s.chest_circumference_mm,
                    g.waist_mm - s.waist_circumference_mm,
                    g.hip_mm - s.buttock_circumference_mm,
                    g.chest_depth_mm - s.chest_depth_mm,
                    g.chest_level_mm / stature,
                    s.chest_height_mm / s.stature_mm,
                    g.waist_level_mm / stature,
                    s.waist_height_omphalion_mm / s.stature_mm,
                    g.hip_level_mm / stature,
                    s.buttock_height_mm / s.stature_mm,
                    ms,
                ];
                for (column, value) in v.iter_mut().zip(values) {
                    column.push(value);
                }
            }
            println!("{} {} ({n} people):", family.name(), sex.name());
            let names = [
                "chest girth (mm)",
                "waist girth (mm)",
                "hip girth (mm)",
                "chest depth (mm)",
                "chest - ANSUR chestcircumference (mm)",
                "waist - ANSUR waistcircumference (navel) (mm)",
                "hip - ANSUR buttockcircumference (mm)",
                "chest depth - ANSUR chestdepth (mm)",
                "chest level / stature",
                "  the row's chestheight / stature",
                "waist level / stature",
                "  the row's waistheightomphalion / stature",
                "hip level / stature",
                "  the row's buttockheight / stature",
                "girths_for time (ms)",
            ];
            for (name, values) in names.iter().zip(&v) {
                summary(name, values);
            }
            let max_ms = v[14].iter().copied().fold(0.0f32, f32::max);
            println!("  {:<46} {max_ms:.1}", "girths_for slowest (ms)");
        }
    }
    Ok(())
}
