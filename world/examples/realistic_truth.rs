//! How the realistic bodies' truth relates to the ANSUR II rows they were fitted to, and
//! how far the acromion moves between reasonable landmark rules:
//!
//!     cargo run --release -p fitroom-world --example realistic_truth [-- PEOPLE_PER_SEX]
//!
//! For every 30th held-out (odd) row of each sex (or PEOPLE_PER_SEX rows spread over the
//! table): the mesh's stature and mass against the row's (the fit), its shoulder width by
//! fitroom's rule (outline normal at 30° from up) against the row's palpated biacromial
//! breadth, and the width by the bracketing rules (20°, 45°) against fitroom's. With
//! `SHOW=1` in the environment it also lists each row.

use fitroom_world::anthropometry::{Sex, load_embedded};
use fitroom_world::mesh_body::{AcromionRule, BODY_DENSITY_KG_PER_MM3, BodyModel};

fn summary(name: &str, values: &[f32]) {
    let n = values.len() as f32;
    let mean = values.iter().sum::<f32>() / n;
    let sd = (values.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / (n - 1.0).max(1.0)).sqrt();
    let (lo, hi) = values
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), &v| {
            (l.min(v), h.max(v))
        });
    println!("  {name:<44} mean {mean:+7.1}  SD {sd:5.1}  range {lo:+7.1} .. {hi:+7.1}");
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let per_sex: Option<usize> = std::env::args().nth(1).map(|a| a.parse()).transpose()?;
    let model = BodyModel::embedded()?;
    for sex in [Sex::Female, Sex::Male] {
        let rows = load_embedded(sex)?;
        let odd: Vec<_> = rows.iter().filter(|s| s.row % 2 == 1).collect();
        let step = per_sex.map_or(30, |n| (odd.len() / n.max(1)).max(1));
        let (mut stature, mut mass, mut width, mut w20, mut w45) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for s in odd.iter().step_by(step) {
            let shape = model.posed(&model.phenotype_for(s));
            let truth = shape.truth();
            let kg = (shape.mesh.volume_mm3() * BODY_DENSITY_KG_PER_MM3) as f32;
            stature.push(truth.stature_mm - s.stature_mm);
            mass.push(kg - s.weight_kg);
            width.push(truth.shoulder_width_mm - s.biacromial_breadth_mm);
            if std::env::var_os("SHOW").is_some() {
                println!(
                    "  {} row {}: width {:.1}, row's biacromial {:.1}, phenotype {:?}",
                    sex.name(),
                    s.row,
                    truth.shoulder_width_mm,
                    s.biacromial_breadth_mm,
                    model.phenotype_for(s)
                );
            }
            let by =
                |rule: AcromionRule| (shape.acromion(0, rule) - shape.acromion(1, rule)).norm();
            let [r20, r45] = AcromionRule::BRACKET.map(by);
            w20.push(r20 - truth.shoulder_width_mm);
            w45.push(r45 - truth.shoulder_width_mm);
        }
        println!("{} ({} people):", sex.name(), stature.len());
        summary("stature, mesh - row (mm)", &stature);
        summary("mass, mesh at 1.01 kg/L - row (kg)", &mass);
        summary("shoulder width (30°) - row's biacromial (mm)", &width);
        summary("shoulder width by the 20° rule - 30° (mm)", &w20);
        summary("shoulder width by the 45° rule - 30° (mm)", &w45);
    }
    Ok(())
}
