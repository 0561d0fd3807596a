//! The committed `ansur2-fitted.toml` is what the fit on the even ANSUR II rows gives,
//! and on the held-out odd rows it predicts better than the paper's 7-head canon.

#![allow(clippy::unwrap_used)]

use fitroom_processor::BodyConfig;
use fitroom_processor::ProportionTable;
use fitroom_processor::proportions::{BodyDimensions, fit_crown_cut, fit_table};
use fitroom_world::anthropometry::{AnsurSubject, Sex, load_embedded};

fn dimensions(s: &AnsurSubject) -> BodyDimensions {
    let t = s.truth();
    BodyDimensions {
        stature_mm: f64::from(t.stature_mm),
        head_height_mm: f64::from(t.head_height_mm),
        hip_height_mm: f64::from(t.hip_height_mm),
        elbow_fingertip_mm: f64::from(t.forearm_hand_length_mm),
        wrist_fingertip_mm: f64::from(t.hand_length_mm),
        shoulder_width_mm: f64::from(t.shoulder_width_mm),
        head_width_mm: f64::from(t.head_breadth_mm),
        acromial_height_mm: f64::from(s.acromial_height_mm),
        axilla_height_mm: f64::from(s.axilla_height_mm),
    }
}

fn halves() -> (Vec<BodyDimensions>, Vec<BodyDimensions>) {
    let (mut even, mut odd) = (Vec::new(), Vec::new());
    for sex in [Sex::Male, Sex::Female] {
        for (i, s) in load_embedded(sex).unwrap().iter().enumerate() {
            if i % 2 == 0 {
                even.push(dimensions(s))
            } else {
                odd.push(dimensions(s))
            }
        }
    }
    (even, odd)
}

#[test]
fn fitted_table_file_is_what_the_fit_produces() {
    let (even, _) = halves();
    let fit = fit_table(&even, "ansur2-fitted", "");
    let file = ProportionTable::ansur2_fitted().unwrap();
    let pairs = fit
        .height_estimates()
        .zip(file.height_estimates())
        .chain(fit.width_estimates().zip(file.width_estimates()));
    for ((m, r, e), (m2, r2, e2)) in pairs {
        assert_eq!(m, m2);
        assert!(
            (r - r2).abs() <= 1e-5 * r,
            "{m}: fit {r}, file {r2}: rerun the fit_proportions example"
        );
        assert!((e.unwrap() - e2.unwrap()).abs() < 1e-2, "{m}: residual");
    }
}

#[test]
fn crown_cut_constants_are_what_the_fit_produces() {
    let (even, odd) = halves();
    let fit = fit_crown_cut(&even).unwrap();
    let config = BodyConfig::default();
    for (name, fitted, default, tolerance) in [
        (
            "head-joint-to-vertex-mm",
            fit.head_joint_to_vertex_mm,
            config.head_joint_to_vertex_mm,
            0.05,
        ),
        (
            "stature-per-acromial-height",
            fit.stature_per_acromial_height,
            config.stature_per_acromial_height,
            0.00005,
        ),
        (
            "shoulder-joint-below-acromion-mm",
            fit.shoulder_joint_below_acromion_mm,
            config.shoulder_joint_below_acromion_mm,
            0.05,
        ),
    ] {
        assert!(
            (fitted - f64::from(default)).abs() <= tolerance,
            "{name}: fit {fitted}, default {default}: rerun the fit_proportions example"
        );
    }
    // On the held-out half, acromial height predicts stature far better than hip height
    // (the proportion term the crown-cut terms are there to outweigh).
    let acromial = fit_crown_cut(&odd).unwrap();
    let hip = ProportionTable::ansur2_fitted().unwrap();
    let hip_ratio = f64::from(hip.height.hip_height.unwrap());
    let rms = |f: &dyn Fn(&BodyDimensions) -> f64| {
        (odd.iter().map(|p| f(p).powi(2)).sum::<f64>() / odd.len() as f64).sqrt()
    };
    let from_acromial =
        rms(&|p| p.stature_mm - fit.stature_per_acromial_height * p.acromial_height_mm);
    let from_hip = rms(&|p| p.stature_mm - hip_ratio * p.hip_height_mm);
    assert!(
        from_acromial < 0.5 * from_hip,
        "held out: from acromial height {from_acromial:.1} mm, from hip height {from_hip:.1} mm"
    );
    assert!(acromial.head_joint_to_vertex_residual_mm < 10.0);
}

#[test]
fn fitted_ratios_beat_the_canon_on_the_held_out_half() {
    let (_, odd) = halves();
    let canon = ProportionTable::paper_canon().unwrap();
    let fitted = ProportionTable::ansur2_fitted().unwrap();
    let mae = |table: &ProportionTable,
               measure,
               get: fn(&BodyDimensions) -> f64,
               primary: fn(&BodyDimensions) -> f64| {
        let ratio = table
            .height_estimates()
            .chain(table.width_estimates())
            .find(|(m, _, _)| *m == measure)
            .unwrap()
            .1;
        odd.iter()
            .map(|p| (primary(p) - f64::from(ratio) * get(p)).abs())
            .sum::<f64>()
            / odd.len() as f64
    };
    use fitroom_shared_types::Measure::*;
    let stature = |p: &BodyDimensions| p.stature_mm;
    type Dim = fn(&BodyDimensions) -> f64;
    let cases: [(_, Dim, Dim); 5] = [
        (HeadHeight, |p| p.head_height_mm, stature),
        (HipHeight, |p| p.hip_height_mm, stature),
        (ElbowFingertip, |p| p.elbow_fingertip_mm, stature),
        (WristFingertip, |p| p.wrist_fingertip_mm, stature),
        (HeadWidth, |p| p.head_width_mm, |p| p.shoulder_width_mm),
    ];
    for (measure, get, primary) in cases {
        let (c, f) = (
            mae(&canon, measure, get, primary),
            mae(&fitted, measure, get, primary),
        );
        println!("held-out MAE from {measure}: canon {c:.1} mm, fitted {f:.1} mm");
        assert!(
            f < c,
            "{measure}: fitted {f:.1} mm is not better than the canon's {c:.1} mm"
        );
    }
}

/// The median of `values` (the mean of the two middle ones for an even count).
fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

/// The `p`-quantile of `values` by the "exclusive" definition (the rank p·(n + 1),
/// interpolated between its neighbours; Python's `statistics.quantiles` default).
fn quantile(mut values: Vec<f64>, p: f64) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    let rank = (p * (n + 1) as f64).clamp(1.0, n as f64);
    let below = rank.floor() as usize;
    let above = (below + 1).min(n);
    let frac = rank - below as f64;
    values[below - 1] + frac * (values[above - 1] - values[below - 1])
}

/// `statistic` of `ratio` over each sex's fitting half of ANSUR II (even rows): women's,
/// then men's.
fn per_sex_fitting_half(
    ratio: impl Fn(&AnsurSubject) -> f64,
    statistic: impl Fn(Vec<f64>) -> f64,
) -> [f64; 2] {
    [Sex::Female, Sex::Male].map(|sex| {
        statistic(
            load_embedded(sex)
                .unwrap()
                .iter()
                .step_by(2)
                .map(&ratio)
                .collect(),
        )
    })
}

#[test]
fn the_trunk_s_depth_per_breadth_for_the_unseen_back_is_ansur_s_fitting_half() {
    use fitroom_processor::sphere_fitting::BACK_DEPTH_PER_BREADTH;
    use fitroom_shared_types::Joint;
    type Ratio = fn(&AnsurSubject) -> f64;
    let hips: Ratio = |s| f64::from(s.buttock_depth_mm / s.hip_breadth_mm);
    let torso: Ratio = |s| {
        0.5 * f64::from(
            s.waist_depth_mm / s.waist_breadth_mm + s.chest_depth_mm / s.chest_breadth_mm,
        )
    };
    for (joint, ratio) in [
        (Joint::Torso, torso),
        (Joint::LeftHip, hips),
        (Joint::RightHip, hips),
    ] {
        // The 1st percentile: the back bounds the radius, so it must hold for all but
        // the 1 % of people a sphere may cross.
        let per_sex = per_sex_fitting_half(ratio, |v| quantile(v, 0.01));
        let fitted = 0.5 * (per_sex[0] + per_sex[1]);
        let constant = f64::from(BACK_DEPTH_PER_BREADTH[joint.index()].unwrap());
        assert!(
            (fitted - constant).abs() < 1e-4,
            "{joint}: fitting half {fitted:.4}, constant {constant}"
        );
    }
    // Every other joint's back is fitted to its row's front profile.
    let with_prior = BACK_DEPTH_PER_BREADTH
        .iter()
        .filter(|r| r.is_some())
        .count();
    assert_eq!(with_prior, 3);
}

#[test]
fn the_hip_joint_centre_s_place_across_the_pelvis_lies_within_harrington_s_regression_on_ansur() {
    // Harrington et al. (2007): the hip joint centre lies 0.33 × pelvic width + 7.3 mm
    // from the midline. Their pelvic width is the inter-ASIS width, which ANSUR II does
    // not have: its bicristal breadth is wider, so it bounds the ratio from above, and an
    // assumed inter-ASIS width of 0.85 × that from below.
    use fitroom_processor::sphere_fitting::JOINT_FROM_MIDLINE_PER_HALF_BREADTH;
    use fitroom_shared_types::Joint;
    let ratio = |pelvis_per_bicristal: f32| {
        per_sex_fitting_half(
            |s| {
                let pelvis = pelvis_per_bicristal * s.bicristal_breadth_mm;
                f64::from((0.33 * pelvis + 7.3) / (0.5 * s.hip_breadth_mm))
            },
            median,
        )
    };
    let (upper, lower) = (ratio(1.0), ratio(0.85));
    for joint in [Joint::LeftHip, Joint::RightHip] {
        let constant = f64::from(JOINT_FROM_MIDLINE_PER_HALF_BREADTH[joint.index()].unwrap());
        for (sex, (&lo, &hi)) in ["women", "men"].iter().zip(lower.iter().zip(&upper)) {
            assert!(
                lo < constant && constant < hi,
                "{joint}, {sex}: {lo:.3} .. {hi:.3}, constant {constant}"
            );
        }
    }
    assert_eq!(
        JOINT_FROM_MIDLINE_PER_HALF_BREADTH
            .iter()
            .filter(|r| r.is_some())
            .count(),
        2
    );
}
