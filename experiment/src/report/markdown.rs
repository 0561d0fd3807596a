//! The Markdown summary, `summary.md`: one function per section, called in the order the
//! summary prints them, so that a section can be read, changed and tested alone.

use std::fmt::Write as _;

use fitroom_consumer::ConsumerConfig;
use fitroom_shared_types::{Joint, Measure};

use super::{
    ConditionInfo, FAMILY_BASELINES, MIN_PEOPLE_FOR_A_VERDICT, Summary, TURN_CONDITIONS, mm,
    mm_abs, pct, pct1, shown,
};
use crate::quantities::{HEIGHT_PARTS, Kind, Mesh, Quantity, SizedGarment, TRUNK_MEASURES};

/// The condition every other is compared with.
const BASE: &str = "baseline";
/// The two dimensions a shop chooses a size by.
const HEIGHT: Quantity = Quantity::Body(Measure::Height);
const WIDTH: Quantity = Quantity::Body(Measure::ShoulderWidth);
/// The girths issue 25 sets targets for (chest depth is reported, not judged).
const GIRTHS: [Measure; 3] = [Measure::ChestGirth, Measure::WaistGirth, Measure::HipGirth];
/// Issue 25's targets for each girth, per body family (the whole family's baseline, both
/// sexes): MAE at most 12 mm and |bias| at most 5 mm.
const GIRTH_MAE_TARGET_MM: f64 = 12.0;
const GIRTH_BIAS_TARGET_MM: f64 = 5.0;
/// Issue 25's target for the recommended size: the size the true dimensions call for,
/// for at least 95 % of the people each garment is made for.
const SIZE_AGREEMENT_TARGET: f64 = 0.95;

/// Facts about the run for the summary's header.
#[derive(Clone, Debug, PartialEq)]
pub struct RunInfo {
    pub people: usize,
    pub female: usize,
    pub seed: u64,
    pub elapsed_s: f64,
    pub threads: usize,
    pub command: String,
    /// (file name, caption) of each plot drawn.
    pub plots: Vec<(String, String)>,
}

/// The Markdown summary.
#[must_use]
pub fn summary_markdown(s: &Summary, info: &RunInfo) -> String {
    let mut md = String::new();
    header(&mut md, s, info);
    findings(&mut md, s);
    plots(&mut md, info);
    primary_dimensions(&mut md, s);
    size_agreement(&mut md, s);
    spheres(&mut md, s);
    baseline_every_quantity(&mut md, s);
    body_measures(&mut md, s);
    scale_factors(&mut md, s);
    proportion_tables(&mut md, s);
    caveats(&mut md);
    md
}

/// The findings in brief: every judgement the summary makes, in words, before the tables
/// it is drawn from.
fn findings(md: &mut String, s: &Summary) {
    let _ = writeln!(md, "## Findings in brief\n");
    findings_size(md, s);
    findings_girths(md, s);
    findings_size_agreement(md, s);
    findings_good_and_poor(md, s);
    findings_canon(md, s);
    findings_combination(md, s);
    findings_where_not_good(md, s);
    findings_paper_as_written(md, s);
    findings_spheres(md, s);
    findings_decomposition(md, s);
    findings_clothing(md, s);
    findings_averaging(md, s);
    findings_estimates_only(md, s);
    let _ = writeln!(md);
}

/// The title, what was run and how to rerun it, and how to read the numbers, so the
/// summary stands alone beside the CSV files it describes.
fn header(md: &mut String, s: &Summary, info: &RunInfo) {
    let _ = writeln!(
        md,
        "# How well fitroom measures people: accuracy against ground truth\n"
    );
    let _ = writeln!(
        md,
        "{} held-out ANSUR II people ({} women, {} men; odd table rows, which the fitted \
         proportion table never saw) rendered by the synthetic depth sensor, measured by the \
         processing library and averaged by the consumer library under {} condition{}. \
         Seed {}; {:.0} s on {} threads.\n",
        info.people,
        info.female,
        info.people - info.female,
        s.conditions.len(),
        if s.conditions.len() == 1 { "" } else { "s" },
        info.seed,
        info.elapsed_s,
        info.threads
    );
    let _ = writeln!(md, "Regenerate: `{}`\n", info.command);
    let _ = writeln!(
        md,
        "Every row of `results.csv` is one person × condition × quantity (estimate, truth, \
         error = estimate − truth); `summary.csv` holds the statistics below for every \
         quantity. Errors are in mm (scale factors: in percent of the factor). Bias = mean \
         error, MAE = mean |error|, p95 = 95th percentile of |error|, worst = the error of \
         largest magnitude.\n"
    );
}

/// What decides a shopper's size, and whether the baseline's height and shoulder width
/// are good enough for it: the question the findings answer first.
fn findings_size(md: &mut String, s: &Summary) {
    let (half_w, half_h) = s.half_size_step_mm;
    let _ = writeln!(
        md,
        "A shop picks a size from height and shoulder width. Neighbouring sizes of the \
         garment catalogue are {:.0} mm apart in shoulder width and {:.0} mm in height, so an \
         error below half of that ({half_w:.1} mm, {half_h:.1} mm) cannot move a shopper by a \
         whole size.\n",
        2.0 * half_w,
        2.0 * half_h
    );
    for (q, half, what) in [
        (HEIGHT, half_h, "Body height"),
        (WIDTH, half_w, "Shoulder width"),
    ] {
        if let Some(b) = s.get(BASE, q) {
            let verdict = if b.n < MIN_PEOPLE_FOR_A_VERDICT {
                format!(
                    "too few people ({}) to say whether it is good enough to choose a size \
                     (a verdict needs {MIN_PEOPLE_FOR_A_VERDICT}; run without --quick)",
                    b.n
                )
            } else if b.p95_abs < half {
                "good enough to choose a size for 95 % of people".to_owned()
            } else if b.mae < half {
                "right on average, but not for every person: the 95th-percentile error exceeds half a size step".to_owned()
            } else {
                "not good enough to choose a size: the typical error exceeds half a size step"
                    .to_owned()
            };
            let _ = writeln!(
                md,
                "- **{what}** (baseline): bias {} mm, MAE {} mm, p95 {} mm, worst {} mm, \
                 measured for {} of people — {verdict}.",
                mm(b.bias),
                mm_abs(b.mae),
                mm_abs(b.p95_abs),
                mm(b.worst),
                pct(b.coverage())
            );
        }
    }
    if let Some((agree, n)) = s.agreement(BASE, Quantity::GarmentSize) {
        let _ = writeln!(
            md,
            "- **Garment size** (baseline, {}, as contract 3 publishes it): the recommended \
             size is the size the true height and shoulder width call for for {agree} of {n} \
             people ({}).",
            ConsumerConfig::default().garment,
            pct(agree as f64 / n as f64)
        );
    }
}

/// The body measures the baseline measures well and poorly, relative to their size, so
/// small and large measures are judged alike.
fn findings_good_and_poor(md: &mut String, s: &Summary) {
    if let Some(bi) = s.condition(BASE) {
        let mut good = Vec::new();
        let mut poor = Vec::new();
        for (q, quantity) in s.quantities.iter().enumerate() {
            if quantity.kind() != Kind::BodyMm {
                continue;
            }
            let st = &s.stats[bi][q];
            let mean_truth = s.estimates[bi][q].1 - st.bias;
            if st.n == 0 || !mean_truth.is_finite() || mean_truth <= 0.0 {
                continue;
            }
            let rel = st.mae / mean_truth;
            let item = format!("`{}` ({:.1} %)", quantity.name(), 100.0 * rel);
            if rel < 0.03 {
                good.push(item);
            } else if rel >= 0.08 {
                poor.push(item);
            }
        }
        if !good.is_empty() {
            let _ = writeln!(
                md,
                "- Good (MAE under 3 % of the true value): {}.",
                good.join(", ")
            );
        }
        if !poor.is_empty() {
            let _ = writeln!(
                md,
                "- Poor (MAE 8 % of the true value or more): {}.",
                poor.join(", ")
            );
        }
    }
}

/// The paper's 7-head canon against the fitted table, first on true dimensions (the
/// ratios' own error) and then as measured, so a smaller measured error is not taken
/// for a better table.
fn findings_canon(md: &mut String, s: &Summary) {
    let canon_rows: Vec<String> = s
        .table_bias
        .iter()
        .filter(|(t, _, _)| t == fitroom_processor::proportions::PAPER_CANON)
        .map(|(_, what, st)| {
            format!(
                "`{what}` bias {} mm (MAE {} mm)",
                mm(st.bias),
                mm_abs(st.mae)
            )
        })
        .collect();
    let fitted_rows: Vec<String> = s
        .table_bias
        .iter()
        .filter(|(t, _, _)| t == fitroom_processor::proportions::ANSUR2_FITTED)
        .map(|(_, what, st)| format!("`{what}` {} mm ({} mm)", mm(st.bias), mm_abs(st.mae)))
        .collect();
    if !canon_rows.is_empty() {
        let _ = writeln!(
            md,
            "- **The paper's 7-head canon is biased for real adults**, before any sensor error: \
             applied to the held-out people's TRUE dimensions, {}. The table fitted to the \
             other half of ANSUR II: {}.",
            canon_rows.join("; "),
            fitted_rows.join("; ")
        );
    }
    if s.condition("paper-canon").is_some() {
        let mut parts = Vec::new();
        for part in HEIGHT_PARTS {
            let q = Quantity::HeightFrom(part);
            if let (Some(c), Some(f)) = (s.get("paper-canon", q), s.get(BASE, q)) {
                parts.push(format!(
                    "from {}: {} mm (canon) vs {} mm (fitted)",
                    part.key(),
                    mm(c.bias),
                    mm(f.bias)
                ));
            }
        }
        let qw = Quantity::ShoulderWidthFrom(Measure::HeadWidth);
        if let (Some(c), Some(f)) = (s.get("paper-canon", qw), s.get(BASE, qw)) {
            parts.push(format!(
                "shoulder width from head width: {} mm vs {} mm",
                mm(c.bias),
                mm(f.bias)
            ));
        }
        let _ = writeln!(
            md,
            "  On the MEASURED parts (baseline sensor) the single-part estimates are biased \
             by both the ratio and the part's measurement error: {}.",
            parts.join("; ")
        );
        for (q, what) in [(HEIGHT, "height"), (WIDTH, "shoulder width")] {
            if let (Some(c), Some(f)) = (s.get("paper-canon", q), s.get(BASE, q)) {
                let _ = writeln!(
                    md,
                    "  The optimised {what} (eq. 7's combination) with the canon: bias {} mm, \
                     MAE {} mm; with the fitted table: {} mm, {} mm.",
                    mm(c.bias),
                    mm_abs(c.mae),
                    mm(f.bias),
                    mm_abs(f.mae)
                );
            }
        }
    }
    // The canon's optimised height can beat the fitted table's by errors cancelling.
    if let (Some(c), Some(f)) = (s.get("paper-canon", HEIGHT), s.get(BASE, HEIGHT))
        && c.mae < f.mae
    {
        let direct = s.get(BASE, Quantity::Body(Measure::HeightDirect));
        let part_bias: Vec<String> = HEIGHT_PARTS
            .iter()
            .filter_map(|&p| {
                let st = s.get(BASE, Quantity::Body(p))?;
                Some(format!("{} {} mm", p.key(), mm(st.bias)))
            })
            .collect();
        let _ = writeln!(
            md,
            "  The canon's smaller height error is errors cancelling, not a better table: its \
             ratios are wrong on true dimensions (above), and they happen to offset the \
             measured parts' own biases ({}){}.",
            part_bias.join(", "),
            direct
                .map(|d| format!(" and the direct height's {} mm", mm(d.bias)))
                .unwrap_or_default()
        );
    }
}

/// Whether eq. 7's combination earns its place against the direct measure alone.
fn findings_combination(md: &mut String, s: &Summary) {
    for (combined, direct, what) in [
        (HEIGHT, Measure::HeightDirect, "height"),
        (WIDTH, Measure::ShoulderWidthDirect, "shoulder width"),
    ] {
        if let (Some(c), Some(d)) = (s.get(BASE, combined), s.get(BASE, Quantity::Body(direct))) {
            // Within half the printed 0.1 mm the two are the same to the reader.
            let verdict = if (d.mae - c.mae).abs() < 0.05 {
                "the combination equals the direct measure alone (within 0.05 mm)"
            } else if d.mae < c.mae {
                "the proportion estimates eq. 7 mixes in make it WORSE than the direct measure alone"
            } else {
                "the combination beats the direct measure alone"
            };
            let _ = writeln!(
                md,
                "- Eq. 7 for {what}: combined MAE {} mm (bias {}), direct `{}` MAE {} mm (bias {}): {verdict}.",
                mm_abs(c.mae),
                mm(c.bias),
                direct.key(),
                mm_abs(d.mae),
                mm(d.bias)
            );
        }
    }
}

/// The conditions under which the primary dimensions get clearly worse than at the
/// baseline, so the reader learns where not to rely on them.
fn findings_where_not_good(md: &mut String, s: &Summary) {
    if let (Some(bh), Some(bw)) = (s.get(BASE, HEIGHT), s.get(BASE, WIDTH)) {
        let mut worse = Vec::new();
        for info in s.conditions.iter().filter(|c| c.name != BASE) {
            for (q, b, what) in [(HEIGHT, bh, "height"), (WIDTH, bw, "shoulder width")] {
                if let Some(x) = s.get(info.name, q)
                    && x.mae > 1.5 * b.mae
                    && x.mae > b.mae + 3.0
                {
                    let direct = match q {
                        Quantity::Body(Measure::Height) => Some(Measure::HeightDirect),
                        Quantity::Body(Measure::ShoulderWidth) => {
                            Some(Measure::ShoulderWidthDirect)
                        }
                        _ => None,
                    };
                    let coverage = direct
                        .and_then(|d| {
                            let c = s.condition(info.name)?;
                            let qi = s.quantities.iter().position(|y| *y == Quantity::Body(d))?;
                            Some(s.stats[c][qi].coverage())
                        })
                        .map(|c| format!(", its direct measure made for {} of people", pct(c)))
                        .unwrap_or_default();
                    worse.push(format!(
                        "{what} at `{}` ({}): MAE {} mm vs {} mm{coverage}",
                        info.name,
                        info.level,
                        mm_abs(x.mae),
                        mm_abs(b.mae)
                    ));
                }
            }
        }
        if !worse.is_empty() {
            let _ = writeln!(
                md,
                "- **Where it is not good** (MAE 1.5 × the baseline's or more): {}.",
                worse.join("; ")
            );
        }
    }
}

/// The paper's method as written against fitroom's baseline: what the changes bought.
fn findings_paper_as_written(md: &mut String, s: &Summary) {
    if let (Some(p), Some(b)) = (s.get("paper-as-written", HEIGHT), s.get(BASE, HEIGHT)) {
        let pw = s.get("paper-as-written", WIDTH);
        let bw = s.get(BASE, WIDTH);
        let _ = writeln!(
            md,
            "- The paper's method as written (Alg. 1–4 literally, the canon, the plain mean) \
             measures height with bias {} mm / MAE {} mm{}; fitroom's baseline: {} mm / {} mm{}.",
            mm(p.bias),
            mm_abs(p.mae),
            pw.map(|w| format!(
                " and shoulder width with {} mm / {} mm",
                mm(w.bias),
                mm_abs(w.mae)
            ))
            .unwrap_or_default(),
            mm(b.bias),
            mm_abs(b.mae),
            bw.map(|w| format!(" and {} mm / {} mm", mm(w.bias), mm_abs(w.mae)))
                .unwrap_or_default(),
        );
    }
}

/// The collision spheres at the baseline: how often and how far they reach outside the
/// true body, and at which joints, since a sphere outside the body is a missed collision.
fn findings_spheres(md: &mut String, s: &Summary) {
    if let Some(sp) = s.spheres_pooled(BASE) {
        let _ = writeln!(
            md,
            "- **Collision spheres** (baseline, all 15 joints pooled): radius MAE {} mm; {} of \
             the radii exceed the true joint's distance to the surface (the sphere would reach \
             outside the true body about the true joint), by {} mm on average and {} mm at \
             worst; {} of {} by more than {} mm. At their own centres (the tracker's joints), \
             {} of the spheres reach outside the true body, {} by more than {} mm (worst {} \
             mm); with exact joints none does (condition `joints-exact`), so that is the \
             tracker's joint offsets, which move a centre nearer the surface than the radius \
             fitted about it allows for.",
            mm_abs(sp.mae),
            pct1(sp.crossing_rate),
            mm_abs(sp.crossing_mean_mm),
            mm_abs(sp.worst_crossing_mm),
            sp.far_outside,
            sp.n,
            crate::stats::FAR_OUTSIDE_MM,
            pct1(sp.at_centre_crossing_rate),
            sp.at_centre_far_outside,
            crate::stats::FAR_OUTSIDE_MM,
            mm_abs(sp.at_centre_worst_mm),
        );
        if let Some(bi) = s.condition(BASE) {
            let mut joints: Vec<(Joint, f64)> = Joint::ALL
                .iter()
                .filter_map(|&j| {
                    let q = s
                        .quantities
                        .iter()
                        .position(|x| *x == Quantity::SphereRadius(j))?;
                    let st = &s.stats[bi][q];
                    (st.n > 0 && st.positive_rate > 0.0).then_some((j, st.positive_rate))
                })
                .collect();
            joints.sort_by(|a, b| b.1.total_cmp(&a.1));
            let worst: Vec<String> = joints
                .iter()
                .take(3)
                .map(|(j, r)| format!("{j} ({})", pct1(*r)))
                .collect();
            if worst.is_empty() {
                let _ = writeln!(md, "  No joint's sphere crosses.");
            } else {
                let _ = writeln!(md, "  Most often crossing: {}.", worst.join(", "));
            }
        }
    }
}

/// What the baseline's remaining error is made of: each fault removed in turn, so the
/// reader knows which fault to fix first.
fn findings_decomposition(md: &mut String, s: &Summary) {
    let decomposition = |q: Quantity| -> Option<String> {
        let b = s.get(BASE, q)?;
        let img = s.get("image-exact", q)?;
        let joints = s.get("joints-exact", q)?;
        let none = s.get("noise-off", q)?;
        let b2 = b.rmse * b.rmse;
        if b2 <= 0.0 {
            return None;
        }
        let change = |x: f64| format!("{:+.0} %", 100.0 * (x * x / b2 - 1.0));
        Some(format!(
            "RMSE {} mm; exact joints change its square by {}, an exact depth image by {}, and \
             {} of it remains with no fault at all (RMSE {} mm, bias {} mm: the silhouette's \
             pixel resolution and the method's own modelling error)",
            mm_abs(b.rmse),
            change(joints.rmse),
            change(img.rmse),
            pct(none.rmse * none.rmse / b2),
            mm_abs(none.rmse),
            mm(none.bias)
        ))
    };
    let mut parts = Vec::new();
    for (q, what) in [(HEIGHT, "height"), (WIDTH, "shoulder width")] {
        if let Some(d) = decomposition(q) {
            parts.push(format!("{what}: {d}"));
        }
    }
    if !parts.is_empty() {
        let _ = writeln!(
            md,
            "- **What the remaining error is made of** (mean squared error against the \
             baseline; the shares need not add to 100 %, the faults interact): {}.",
            parts.join("; ")
        );
    }
}

/// What loose clothing costs against the bare baseline; it has no target, so it is
/// stated, not judged.
fn findings_clothing(md: &mut String, s: &Summary) {
    let clothed: Vec<&ConditionInfo> = s
        .conditions
        .iter()
        .filter(|c| c.factor == "clothing")
        .collect();
    if !clothed.is_empty() {
        let cost = |name: &str| -> Vec<String> {
            let mut parts = Vec::new();
            for (q, what) in [(HEIGHT, "height"), (WIDTH, "shoulder width")] {
                if let (Some(x), Some(b)) = (s.get(name, q), s.get(BASE, q)) {
                    parts.push(format!(
                        "{what} bias {} mm, MAE {} mm ({} mm bare)",
                        mm(x.bias),
                        mm_abs(x.mae),
                        mm_abs(b.mae)
                    ));
                }
            }
            if let (Some(x), Some(b)) = (s.spheres_pooled(name), s.spheres_pooled(BASE)) {
                parts.push(format!(
                    "sphere radii MAE {} mm ({} mm bare), {} of spheres crossing the body's \
                     true surface ({} bare)",
                    mm_abs(x.mae),
                    mm_abs(b.mae),
                    pct(x.crossing_rate),
                    pct(b.crossing_rate)
                ));
            }
            parts
        };
        let lines: Vec<String> = clothed
            .iter()
            .map(|c| format!("`{}` ({}): {}", c.name, c.level, cost(c.name).join(", ")))
            .collect();
        let _ = writeln!(
            md,
            "- **Loose clothing** (no accuracy target; the sensor sees the cloth, the truth is \
             the body under it, so every error below is what the clothes cost): {}.",
            lines.join("; ")
        );
    }
}

/// What averaging over frames, and robust averaging over the plain mean, buys.
fn findings_averaging(md: &mut String, s: &Summary) {
    let frames: Vec<(&str, u32)> = [("frames-1", 1), ("frames-10", 10), (BASE, 30)]
        .into_iter()
        .filter(|(n, _)| s.condition(n).is_some())
        .collect();
    if frames.len() > 1 {
        let line = |q: Quantity| -> String {
            frames
                .iter()
                .filter_map(|(n, f)| Some(format!("{} mm at {f}", mm_abs(s.get(n, q)?.mae))))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let sph: Vec<String> = frames
            .iter()
            .filter_map(|(n, f)| Some(format!("{} mm at {f}", mm_abs(s.spheres_pooled(n)?.mae))))
            .collect();
        let _ = writeln!(
            md,
            "- **Temporal averaging** (MAE by frames per window): height {}; shoulder width {}; \
             sphere radii {}.",
            line(HEIGHT),
            line(WIDTH),
            sph.join(", ")
        );
    }
    if let (Some(m), Some(r)) = (s.get("mean", HEIGHT), s.get(BASE, HEIGHT)) {
        let md_ = s.get("median", HEIGHT);
        let _ = writeln!(
            md,
            "- Plain mean vs robust averaging: height MAE {} mm (mean) vs {} mm (trimmed mean){}.",
            mm_abs(m.mae),
            mm_abs(r.mae),
            md_.map(|x| format!(", {} mm (median)", mm_abs(x.mae)))
                .unwrap_or_default()
        );
    }
}

/// The quantities that have estimates but no truth, so their absence from the error
/// tables is not read as a failure.
fn findings_estimates_only(md: &mut String, s: &Summary) {
    if let Some(bi) = s.condition(BASE) {
        let only: Vec<String> = s
            .quantities
            .iter()
            .enumerate()
            .filter(|(q, _)| s.stats[bi][*q].n == 0 && s.stats[bi][*q].missing == 0)
            .filter(|(q, _)| s.estimates[bi][*q].0 > 0)
            // A size index is no dimension in mm; with no true size it is left out.
            .filter(|(_, quantity)| quantity.kind() != Kind::Size)
            .map(|(q, quantity)| {
                format!(
                    "`{}` (mean estimate {} mm over {} people)",
                    quantity.name(),
                    mm_abs(s.estimates[bi][q].1),
                    s.estimates[bi][q].0
                )
            })
            .collect();
        if !only.is_empty() {
            let _ = writeln!(
                md,
                "- Without ground truth (contract 2 defines no truth for it), so estimates only: {}.",
                only.join(", ")
            );
        }
    }
}

/// The plots drawn, each with its caption.
fn plots(md: &mut String, info: &RunInfo) {
    if !info.plots.is_empty() {
        let _ = writeln!(md, "## Plots\n");
        for (file, caption) in &info.plots {
            let _ = writeln!(md, "![{caption}]({file})\n\n*{caption}*\n");
        }
    }
}

/// Height and shoulder width under every condition, the baseline by body family and
/// sex, and the width's dependence on the tracker's joints: the primary dimensions in
/// full.
fn primary_dimensions(md: &mut String, s: &Summary) {
    let _ = writeln!(md, "## Height and shoulder width under each condition\n");
    let _ = writeln!(
        md,
        "| condition | factor: level | windows | height bias | MAE | p95 | worst | n | shoulder bias | MAE | p95 | worst | n |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for (c, info) in s.conditions.iter().enumerate() {
        let cell = |q: Quantity| {
            s.get(info.name, q)
                .map_or("– | – | – | – | 0".to_owned(), |x| {
                    format!(
                        "{} | {} | {} | {} | {}",
                        mm(x.bias),
                        mm_abs(x.mae),
                        mm_abs(x.p95_abs),
                        mm(x.worst),
                        x.n
                    )
                })
        };
        let _ = writeln!(
            md,
            "| {} | {}: {} | {} | {} | {} |",
            info.name,
            info.factor,
            info.level,
            pct(s.window_rate[c]),
            cell(HEIGHT),
            cell(WIDTH)
        );
    }
    let _ = writeln!(md);
    if !s.by_sex.is_empty() {
        let _ = writeln!(md, "Baseline by body family and sex:\n");
        let _ = writeln!(
            md,
            "| condition | sex | height bias | MAE | p95 | shoulder bias | MAE | p95 | shoulder SD |"
        );
        let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|");
        for row in &s.by_sex {
            let (h, w) = (&row.height, &row.width);
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                row.condition,
                row.sex,
                mm(h.bias),
                mm_abs(h.mae),
                mm_abs(h.p95_abs),
                mm(w.bias),
                mm_abs(w.mae),
                mm_abs(w.p95_abs),
                mm_abs(w.sd)
            );
        }
        let _ = writeln!(md);
        trunk_by_sex(md, s);
    }
    joint_sensitivity(md, s);
}

/// The trunk measures (issue 25) at each family's baseline by sex: bias, MAE and p95 of
/// each, with the people measured, since a girth can be missing where height is not.
fn trunk_by_sex(md: &mut String, s: &Summary) {
    if s.by_sex
        .iter()
        .all(|r| r.trunk.iter().all(|t| t.n == 0 && t.missing == 0))
    {
        return;
    }
    let _ = writeln!(
        md,
        "Trunk measures (issue 25) at the baseline by body family and sex (bias | MAE | \
         p95, mm; n measured / missing):\n"
    );
    let _ = write!(md, "| condition | sex |");
    for m in TRUNK_MEASURES {
        let _ = write!(md, " `{}` bias | MAE | p95 | n |", m.key());
    }
    let _ = writeln!(md);
    let _ = writeln!(md, "|---|---|{}", "---|".repeat(4 * TRUNK_MEASURES.len()));
    for row in &s.by_sex {
        let _ = write!(md, "| {} | {} |", row.condition, row.sex);
        for t in &row.trunk {
            let _ = write!(
                md,
                " {} | {} | {} | {} / {} |",
                mm(t.bias),
                mm_abs(t.mae),
                mm_abs(t.p95_abs),
                t.n,
                t.missing
            );
        }
        let _ = writeln!(md);
    }
    let _ = writeln!(md);
}

/// The size quantities: the published size of the configured garment, then every sized
/// garment of the built-in catalogue.
fn size_quantities(s: &Summary) -> Vec<Quantity> {
    s.quantities
        .iter()
        .copied()
        .filter(|q| q.kind() == Kind::Size)
        .collect()
}

/// Who a size quantity is asked of, and of which garment, for the tables.
fn size_label(q: Quantity) -> String {
    match q {
        Quantity::SizeOf(g) => format!("`{}` ({})", g.id(), g.cut_fit().name()),
        Quantity::GarmentSize => format!(
            "`{}` as published (contract 3, everyone)",
            ConsumerConfig::default().garment
        ),
        other => format!("`{}`", other.name()),
    }
}

/// Size agreement per garment and condition: the share of the people compared whose
/// recommended size is the size their true dimensions call for.
fn size_agreement(md: &mut String, s: &Summary) {
    let sizes = size_quantities(s);
    let any = sizes.iter().any(|&q| {
        s.conditions
            .iter()
            .any(|c| s.agreement(c.name, q).is_some())
    });
    if !any {
        return;
    }
    let _ = writeln!(
        md,
        "## Size agreement per garment
"
    );
    let _ = writeln!(
        md,
        "The share of the people for whom the size recommended from the window's estimated \
         dimensions (height, chest, waist and hip girth, shoulder width; each garment's own \
         rule, `Garment::recommend_by`) equals the size the same rule picks from their true \
         dimensions, with the number of people compared. A garment is asked only of the \
         people its cut is made for (men's sizes: men, women's: women, both cuts: \
         everyone); a person whose true girth is unknown is not compared; a window without \
         the girth a garment needs gets the rule's fallback (by fit body), as a kiosk \
         would. Target (issue 25): {} per garment.\n",
        pct(SIZE_AGREEMENT_TARGET)
    );
    let _ = write!(md, "| garment (for) |");
    for info in &s.conditions {
        let _ = write!(md, " {} |", info.name);
    }
    let _ = writeln!(md);
    let _ = writeln!(md, "|---|{}", "---|".repeat(s.conditions.len()));
    for &q in &sizes {
        let _ = write!(md, "| {} |", size_label(q));
        for info in &s.conditions {
            let cell = s.agreement(info.name, q).map_or("–".to_owned(), |(a, n)| {
                format!("{} (n = {n})", pct1(a as f64 / n as f64))
            });
            let _ = write!(md, " {cell} |");
        }
        let _ = writeln!(md);
    }
    let _ = writeln!(md);
}

/// The three girths at each family's baseline, and with the shopper turning, against
/// issue 25's targets.
fn findings_girths(md: &mut String, s: &Summary) {
    let mut families = Vec::new();
    for (base, family) in FAMILY_BASELINES.into_iter().chain(TURN_CONDITIONS) {
        let mut parts = Vec::new();
        let mut met = Vec::new();
        let mut missed = Vec::new();
        let mut few = Vec::new();
        for m in GIRTHS {
            let Some(st) = s.get(base, Quantity::Body(m)) else {
                continue;
            };
            parts.push(format!(
                "`{}` bias {} mm, MAE {} mm, p95 {} mm (n = {})",
                m.key(),
                mm(st.bias),
                mm_abs(st.mae),
                mm_abs(st.p95_abs),
                st.n
            ));
            if st.n < MIN_PEOPLE_FOR_A_VERDICT {
                few.push(format!("`{}`", m.key()));
                continue;
            }
            let mut why = Vec::new();
            if st.mae > GIRTH_MAE_TARGET_MM {
                why.push(format!("MAE {} mm", mm_abs(st.mae)));
            }
            if st.bias.abs() > GIRTH_BIAS_TARGET_MM {
                why.push(format!("bias {} mm", mm(st.bias)));
            }
            if why.is_empty() {
                met.push(format!("`{}`", m.key()));
            } else {
                missed.push(format!("`{}` ({})", m.key(), why.join(", ")));
            }
        }
        if parts.is_empty() {
            continue;
        }
        let mut verdict = Vec::new();
        if !met.is_empty() {
            verdict.push(format!("meets both targets: {}", met.join(", ")));
        }
        if !missed.is_empty() {
            verdict.push(format!("misses: {}", missed.join(", ")));
        }
        if !few.is_empty() {
            verdict.push(format!(
                "too few people for a verdict (a verdict needs {MIN_PEOPLE_FOR_A_VERDICT}) on {}",
                few.join(", ")
            ));
        }
        families.push(format!(
            "{family} (`{base}`): {} — {}",
            parts.join("; "),
            verdict.join("; ")
        ));
    }
    if !families.is_empty() {
        let _ = writeln!(
            md,
            "- **Trunk girths** (issue 25's targets, per body family: MAE ≤ {GIRTH_MAE_TARGET_MM:.0} \
             mm and |bias| ≤ {GIRTH_BIAS_TARGET_MM:.0} mm): {}.",
            families.join("; ")
        );
    }
}

/// Size agreement per garment at each family's baseline against issue 25's target.
fn findings_size_agreement(md: &mut String, s: &Summary) {
    let mut families = Vec::new();
    for (base, family) in FAMILY_BASELINES {
        let (mut met, mut missed, mut few) = (Vec::new(), Vec::new(), Vec::new());
        for g in SizedGarment::all() {
            let Some((agree, n)) = s.agreement(base, Quantity::SizeOf(g)) else {
                continue;
            };
            let rate = agree as f64 / n as f64;
            let item = format!("`{}` {} of {n}", g.id(), pct1(rate));
            if n < MIN_PEOPLE_FOR_A_VERDICT {
                few.push(item);
            } else if rate >= SIZE_AGREEMENT_TARGET {
                met.push(item);
            } else {
                missed.push(item);
            }
        }
        let mut parts = Vec::new();
        if !met.is_empty() {
            parts.push(format!("meets it for {}", met.join(", ")));
        }
        if !missed.is_empty() {
            parts.push(format!("misses it for {}", missed.join(", ")));
        }
        if !few.is_empty() {
            parts.push(format!(
                "too few people for a verdict (a verdict needs {MIN_PEOPLE_FOR_A_VERDICT}) for {}",
                few.join(", ")
            ));
        }
        if !parts.is_empty() {
            families.push(format!("{family} (`{base}`): {}", parts.join("; ")));
        }
    }
    if !families.is_empty() {
        let _ = writeln!(
            md,
            "- **Size agreement per garment** (issue 25's target: the size the true dimensions \
             call for, for ≥ {} of the people each garment is made for; table below): {}.",
            pct(SIZE_AGREEMENT_TARGET),
            families.join("; ")
        );
    }
}

/// The collision spheres under every condition, pooled over the 15 joints.
fn spheres(md: &mut String, s: &Summary) {
    let _ = writeln!(
        md,
        "## Collision spheres under each condition (15 joints pooled)\n"
    );
    let _ = writeln!(
        md,
        "Radius MAE and RMSE compare each radius with the true joint's radius (the distance \
         from the true joint centre to the nearest surface point, contract 2's \
         `sphere_radius_mm`); a sphere crosses the true surface when its radius exceeds it \
         (crossing, mean / worst crossing, beyond 10 mm). \"At own centre\" puts each sphere \
         where it is published, at the tracker's joint averaged over the window, in the true \
         bare body of the window's middle frame: it crosses when its radius exceeds that \
         centre's clearance (distance to the nearest surface point, negative outside).\n"
    );
    let _ = writeln!(
        md,
        "| condition | radius MAE | RMSE | crossing | mean crossing | worst crossing | beyond 10 mm | at own centre: crossing | beyond 10 mm | worst | spheres | no sphere |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|---|");
    for info in &s.conditions {
        if let Some(p) = s.spheres_pooled(info.name) {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                info.name,
                mm_abs(p.mae),
                mm_abs(p.rmse),
                pct1(p.crossing_rate),
                mm_abs(p.crossing_mean_mm),
                mm_abs(p.worst_crossing_mm),
                p.far_outside,
                pct1(p.at_centre_crossing_rate),
                p.at_centre_far_outside,
                mm_abs(p.at_centre_worst_mm),
                p.n,
                p.missing
            );
        }
    }
    let _ = writeln!(md);
}

/// Every quantity at the baseline, for the reader who wants more than the primary
/// dimensions.
fn baseline_every_quantity(md: &mut String, s: &Summary) {
    if let Some(bi) = s.condition(BASE) {
        let _ = writeln!(md, "## Baseline: every quantity\n");
        let _ = writeln!(
            md,
            "| quantity | n | missing | bias | MAE | RMSE | p95 | worst | > truth | mean excess |"
        );
        let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|");
        for (q, quantity) in s.quantities.iter().enumerate() {
            let st = &s.stats[bi][q];
            if st.n == 0 && st.missing == 0 {
                continue;
            }
            let v = |x: f64| shown(*quantity, x);
            let _ = writeln!(
                md,
                "| `{}` | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                quantity.name(),
                st.n,
                st.missing,
                mm(v(st.bias)),
                mm_abs(v(st.mae)),
                mm_abs(v(st.rmse)),
                mm_abs(v(st.p95_abs)),
                mm(v(st.worst)),
                pct(st.positive_rate),
                mm_abs(v(st.positive_mean))
            );
        }
        let _ = writeln!(md);
    }
}

/// Every body measure's MAE and bias under every condition, one column per condition.
fn body_measures(md: &mut String, s: &Summary) {
    let _ = writeln!(
        md,
        "## Mean absolute error of every body measure, by condition (mm)\n"
    );
    let body: Vec<(usize, Quantity)> = s
        .quantities
        .iter()
        .enumerate()
        .filter(|(_, q)| matches!(q.kind(), Kind::BodyMm | Kind::ProportionMm))
        .map(|(i, q)| (i, *q))
        .collect();
    let _ = write!(md, "| quantity |");
    for info in &s.conditions {
        let _ = write!(md, " {} |", info.name);
    }
    let _ = writeln!(md);
    let _ = writeln!(md, "|---|{}", "---|".repeat(s.conditions.len()));
    for (q, quantity) in &body {
        if s.stats.iter().all(|row| row[*q].n == 0) {
            continue;
        }
        let _ = write!(md, "| `{}` |", quantity.name());
        for c in 0..s.conditions.len() {
            let st = &s.stats[c][*q];
            let _ = write!(
                md,
                " {} |",
                if st.n > 0 {
                    format!("{} ({})", mm_abs(st.mae), mm(st.bias))
                } else {
                    "–".to_owned()
                }
            );
        }
        let _ = writeln!(md);
    }
    let _ = writeln!(
        md,
        "\nEach cell: MAE (bias). `height_from_*` / `shoulder_width_from_*` are eq. 6's single-part estimates (the condition's ratio × the measured part).\n"
    );
}

/// The avatar's and garment's scale factors (Alg. 3) under every condition.
fn scale_factors(md: &mut String, s: &Summary) {
    let scale: Vec<Quantity> = [Mesh::Avatar, Mesh::Garment]
        .into_iter()
        .flat_map(|m| (0..3).map(move |axis| Quantity::Scale(m, axis)))
        .collect();
    let _ = writeln!(md, "## Scale factors (Alg. 3), error in percent\n");
    let _ = writeln!(
        md,
        "z's truth is the true chest depth over the reference's: the paper's z (= x, \
         docs/contracts.md, reading 4) and `z-depth`'s (the measured chest depth over the \
         reference's) are judged against the same true z.\n"
    );
    let _ = write!(md, "| condition |");
    for q in &scale {
        let _ = write!(md, " `{}` bias | MAE |", q.name());
    }
    let _ = writeln!(md);
    let _ = writeln!(md, "|---|{}", "---|---|".repeat(scale.len()));
    for info in &s.conditions {
        let _ = write!(md, "| {} |", info.name);
        for q in &scale {
            match s.get(info.name, *q) {
                Some(st) => {
                    let _ = write!(
                        md,
                        " {:+.2} | {:.2} |",
                        shown(*q, st.bias),
                        shown(*q, st.mae)
                    );
                }
                None => {
                    let _ = write!(md, " – | – |");
                }
            }
        }
        let _ = writeln!(md);
    }
    let _ = writeln!(md);
}

/// Each proportion table's own error on the true dimensions, with no sensor involved.
fn proportion_tables(md: &mut String, s: &Summary) {
    if !s.table_bias.is_empty() {
        let _ = writeln!(
            md,
            "## Proportion tables on the held-out people's true dimensions\n"
        );
        let _ = writeln!(
            md,
            "Ratio × true part − true primary dimension (no sensor involved), mm.\n"
        );
        let _ = writeln!(md, "| table | estimate | bias | MAE | p95 | worst |");
        let _ = writeln!(md, "|---|---|---|---|---|---|");
        for (table, what, st) in &s.table_bias {
            let _ = writeln!(
                md,
                "| {table} | `{what}` | {} | {} | {} | {} |",
                mm(st.bias),
                mm_abs(st.mae),
                mm_abs(st.p95_abs),
                mm(st.worst)
            );
        }
        let _ = writeln!(md);
    }
}

/// What the experiment cannot show, so no number above is read as more than it is.
fn caveats(md: &mut String) {
    let _ = writeln!(md, "## Caveats\n");
    let _ = writeln!(
        md,
        "- The people are real (ANSUR II rows) but the sensor is a model: two body families \
         (analytic primitives, MakeHuman meshes), the Kinect v1 noise of Khoshelham & \
         Elberink, and a simulated tracker whose per-person offsets, wander and jitter are \
         statistics measured on real Kinect v1 skeletons (UTKinect-Action3D, \
         `docs/tracker-error-model.md`), not a real middleware's output on these bodies. The \
         `joints-exact` rows show what the tracker costs.\n\
         - Truth of head height (vertex to chin) is derived from ANSUR's tragion and \
         sellion–menton measures (`AnsurSubject::head_height_mm`); stature and biacromial \
         breadth come from the rendered body itself.\n\
         - A person whose window never completed (every frame rejected) or whose measure was \
         never made counts as missing, not as an error: read `n` and `missing` beside every \
         error.\n"
    );
}
/// Whether the shoulder width follows the body or the tracker, per body family: the
/// width's bias with both shoulder joints moved 15 mm outward against 15 mm inward
/// (images unchanged), over the 60 mm by which that moves the joints' spread.
fn joint_sensitivity(md: &mut String, s: &Summary) {
    let width = Quantity::Body(Measure::ShoulderWidth);
    let rows: Vec<_> = [("primitive", ""), ("realistic", "mesh-")]
        .iter()
        .filter_map(|(family, prefix)| {
            let out = s.get(&format!("{prefix}shoulders-out-15mm"), width)?;
            let inward = s.get(&format!("{prefix}shoulders-in-15mm"), width)?;
            Some((*family, out.bias - inward.bias))
        })
        .collect();
    if rows.is_empty() {
        return;
    }
    let _ = writeln!(
        md,
        "Shoulder width against the tracker's shoulder joints (both moved 15 mm outward, \
         then 15 mm inward, images unchanged: 60 mm of joint spread between the two):\n"
    );
    let _ = writeln!(
        md,
        "| body family | width out − in | per mm of joint spread |"
    );
    let _ = writeln!(md, "|---|---|---|");
    for (family, change) in rows {
        let _ = writeln!(md, "| {family} | {} | {:.3} |", mm(change), change / 60.0);
    }
    let _ = writeln!(md);
}
