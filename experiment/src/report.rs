//! The experiment's report: the per-row CSV, the per-condition statistics
//! ([`Summary`], `summary.csv`) and the Markdown summary that says in words where the
//! method is good, where it is not, and what its remaining error is made of. Every number
//! and every judgement in the text is computed from the records; nothing is written in
//! by hand.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::Path;

use fitroom_consumer::ConsumerConfig;
use fitroom_shared_types::{Joint, Measure};

use crate::conditions::Condition;
use crate::quantities::{HEIGHT_PARTS, Kind, Mesh, Quantity};
use crate::runner::Record;
use crate::stats::{ErrorStats, mean_sd};

/// A condition as the report names it.
#[derive(Clone, Debug, PartialEq)]
pub struct ConditionInfo {
    pub name: &'static str,
    pub factor: &'static str,
    pub level: &'static str,
}

/// Statistics of every quantity under every condition.
#[derive(Clone, Debug)]
pub struct Summary {
    pub conditions: Vec<ConditionInfo>,
    pub quantities: Vec<Quantity>,
    /// `[condition][quantity]`, for quantities with a truth.
    pub stats: Vec<Vec<ErrorStats>>,
    /// `[condition][quantity]`: number and mean of the estimates (any quantity).
    pub estimates: Vec<Vec<(usize, f64)>>,
    /// `[condition]`: fraction of the people whose window completed.
    pub window_rate: Vec<f64>,
    /// Baseline height and shoulder-width statistics per body family and sex: (the
    /// family's baseline condition, sex, height, width).
    pub by_sex: Vec<(&'static str, &'static str, ErrorStats, ErrorStats)>,
    /// Half the smallest step between neighbouring sizes of the garment catalogue:
    /// (shoulder width, height), mm.
    pub half_size_step_mm: (f64, f64),
    /// Each proportion table's own bias on the held-out people's TRUE dimensions
    /// (ratio × true part − true primary): (table, estimate name, statistics).
    pub table_bias: Vec<(String, String, ErrorStats)>,
    /// `[condition]`: (people whose recommended garment size equals the size their true
    /// dimensions call for, people with both sizes).
    pub size_agreement: Vec<(usize, usize)>,
}

/// Each ratio of the canon and the fitted table applied to the true parts of the people
/// in `records` (one truth per person and quantity), against the true primary dimension.
fn table_bias(records: &[Record]) -> Vec<(String, String, ErrorStats)> {
    let mut truths: HashMap<crate::subjects::SubjectRef, HashMap<Quantity, f64>> = HashMap::new();
    for r in records {
        if let (Quantity::Body(_), Some(t)) = (r.quantity, r.truth) {
            truths.entry(r.subject).or_default().insert(r.quantity, t);
        }
    }
    let mut people: Vec<_> = truths.keys().copied().collect();
    people.sort_by_key(|p| (p.sex.name(), p.row));
    let mut out = Vec::new();
    let tables = [
        fitroom_processor::ProportionTable::paper_canon(),
        fitroom_processor::ProportionTable::ansur2_fitted(),
    ];
    for table in tables.into_iter().flatten() {
        let groups = [
            (
                table.height_ratios().collect::<Vec<_>>(),
                Measure::Height,
                "height",
            ),
            (
                table.width_ratios().collect::<Vec<_>>(),
                Measure::ShoulderWidth,
                "shoulder_width",
            ),
        ];
        for (ratios, primary, primary_name) in groups {
            for (part, ratio) in ratios {
                let errors: Vec<f64> = people
                    .iter()
                    .filter_map(|p| {
                        let t = &truths[p];
                        let part_mm = t.get(&Quantity::Body(part))?;
                        let primary_mm = t.get(&Quantity::Body(primary))?;
                        Some(f64::from(ratio) * part_mm - primary_mm)
                    })
                    .collect();
                if !errors.is_empty() {
                    out.push((
                        table.name.clone(),
                        format!("{primary_name} = {ratio:.3} × {}", part.key()),
                        ErrorStats::of(&errors, 0),
                    ));
                }
            }
        }
    }
    out
}

/// Per condition: how often the recommended size is the size of the true dimensions.
fn size_agreement(records: &[Record], conditions: usize) -> Vec<(usize, usize)> {
    let mut out = vec![(0, 0); conditions];
    for r in records {
        if r.quantity != Quantity::GarmentSize || r.condition >= conditions {
            continue;
        }
        if let Some(e) = r.error() {
            out[r.condition].1 += 1;
            if e == 0.0 {
                out[r.condition].0 += 1;
            }
        }
    }
    out
}

/// Fewer people than this, and the findings say no verdict can be drawn from them.
pub const MIN_PEOPLE_FOR_A_VERDICT: usize = 30;

impl Summary {
    /// Aggregates `records` of a run of `conditions`.
    #[must_use]
    pub fn of(records: &[Record], conditions: &[Condition]) -> Self {
        let quantities = Quantity::all();
        let qi: HashMap<Quantity, usize> = quantities
            .iter()
            .enumerate()
            .map(|(i, q)| (*q, i))
            .collect();
        let (nc, nq) = (conditions.len(), quantities.len());
        let mut errors = vec![vec![Vec::<f64>::new(); nq]; nc];
        let mut missing = vec![vec![0usize; nq]; nc];
        let mut values = vec![vec![Vec::<f64>::new(); nq]; nc];
        let mut windows = vec![(0usize, 0usize); nc];
        for r in records {
            let Some(&q) = qi.get(&r.quantity) else {
                continue;
            };
            if r.condition >= nc {
                continue;
            }
            if q == 0 {
                windows[r.condition].1 += 1;
                if r.frames_used > 0 {
                    windows[r.condition].0 += 1;
                }
            }
            if let Some(e) = r.estimate {
                values[r.condition][q].push(e);
            }
            match (r.error(), r.truth) {
                (Some(e), _) => errors[r.condition][q].push(e),
                (None, Some(_)) => missing[r.condition][q] += 1,
                (None, None) => {}
            }
        }
        let stats = (0..nc)
            .map(|c| {
                (0..nq)
                    .map(|q| ErrorStats::of(&errors[c][q], missing[c][q]))
                    .collect()
            })
            .collect();
        let estimates = values
            .iter()
            .map(|row| row.iter().map(|v| (v.len(), mean_sd(v).0)).collect())
            .collect();
        let window_rate = windows
            .iter()
            .map(|&(done, all)| {
                if all == 0 {
                    f64::NAN
                } else {
                    done as f64 / all as f64
                }
            })
            .collect();
        let mut by_sex = Vec::new();
        for (base, base_name) in ["baseline", "mesh-baseline"]
            .iter()
            .filter_map(|name| Some((conditions.iter().position(|c| c.name == *name)?, *name)))
        {
            for sex in [
                fitroom_world::anthropometry::Sex::Female,
                fitroom_world::anthropometry::Sex::Male,
            ] {
                let of = |quantity: Quantity| {
                    let (e, m): (Vec<Option<f64>>, usize) = records
                        .iter()
                        .filter(|r| {
                            r.condition == base && r.subject.sex == sex && r.quantity == quantity
                        })
                        .fold((Vec::new(), 0), |(mut v, m), r| {
                            v.push(r.error());
                            (v, m + usize::from(r.error().is_none()))
                        });
                    let e: Vec<f64> = e.into_iter().flatten().collect();
                    ErrorStats::of(&e, m)
                };
                by_sex.push((
                    base_name,
                    sex.name(),
                    of(Quantity::Body(Measure::Height)),
                    of(Quantity::Body(Measure::ShoulderWidth)),
                ));
            }
        }
        Self {
            conditions: conditions
                .iter()
                .map(|c| ConditionInfo {
                    name: c.name,
                    factor: c.factor,
                    level: c.level,
                })
                .collect(),
            quantities,
            stats,
            estimates,
            window_rate,
            by_sex,
            half_size_step_mm: half_size_step_mm(&ConsumerConfig::default()),
            table_bias: table_bias(records),
            size_agreement: size_agreement(records, nc),
        }
    }

    /// Index of the condition named `name`.
    #[must_use]
    pub fn condition(&self, name: &str) -> Option<usize> {
        self.conditions.iter().position(|c| c.name == name)
    }

    /// The statistics of `quantity` under condition `name`.
    #[must_use]
    pub fn get(&self, name: &str, quantity: Quantity) -> Option<&ErrorStats> {
        let c = self.condition(name)?;
        let q = self.quantities.iter().position(|x| *x == quantity)?;
        self.stats.get(c)?.get(q).filter(|s| s.n > 0)
    }

    /// Statistics pooled over the 15 spheres under condition `name`: the radius against
    /// the true joint's radius, and the sphere at its own centre against the true body.
    #[must_use]
    pub fn spheres_pooled(&self, name: &str) -> Option<PooledSpheres> {
        let c = self.condition(name)?;
        let radius = self.pooled_kind(c, Kind::SphereMm)?;
        let reach = self.pooled_kind(c, Kind::ClearanceMm);
        let nan = f64::NAN;
        Some(PooledSpheres {
            n: radius.n,
            missing: radius.missing,
            mae: radius.abs / radius.n as f64,
            rmse: (radius.sq / radius.n as f64).sqrt(),
            crossing_rate: radius.positive / radius.n as f64,
            crossing_mean_mm: if radius.positive > 0.0 {
                radius.positive_sum / radius.positive
            } else {
                0.0
            },
            worst_crossing_mm: radius.max.max(0.0),
            far_outside: radius.far,
            at_centre_n: reach.map_or(0, |r| r.n),
            at_centre_crossing_rate: reach.map_or(nan, |r| r.positive / r.n as f64),
            at_centre_worst_mm: reach.map_or(nan, |r| r.max.max(0.0)),
            at_centre_far_outside: reach.map_or(0, |r| r.far),
        })
    }

    /// Sums over the joints' statistics of one kind of sphere quantity under condition
    /// index `c`; `None` when none has a value.
    fn pooled_kind(&self, c: usize, kind: Kind) -> Option<KindSums> {
        let mut sums = KindSums::default();
        for (q, quantity) in self.quantities.iter().enumerate() {
            if quantity.kind() != kind {
                continue;
            }
            let st = &self.stats[c][q];
            sums.missing += st.missing;
            if st.n == 0 {
                continue;
            }
            let k = st.n as f64;
            sums.n += st.n;
            sums.abs += st.mae * k;
            sums.sq += st.rmse * st.rmse * k;
            sums.positive += st.positive_rate * k;
            sums.positive_sum += st.positive_mean * st.positive_rate * k;
            sums.far += st.far_outside;
            sums.max = sums.max.max(st.max);
        }
        (sums.n > 0).then_some(sums)
    }
}

/// Running sums of [`Summary::pooled_kind`].
#[derive(Clone, Copy, Debug, Default)]
struct KindSums {
    n: usize,
    missing: usize,
    abs: f64,
    sq: f64,
    positive: f64,
    positive_sum: f64,
    far: usize,
    max: f64,
}

/// The collision spheres pooled over every joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PooledSpheres {
    /// Spheres with a radius and a true joint radius.
    pub n: usize,
    pub missing: usize,
    /// Radius against the true joint's radius (contract 2's `sphere_radius_mm`): MAE,
    /// RMSE, and the spheres that cross the true surface by that measure (radius above
    /// the true joint's clearance).
    pub mae: f64,
    pub rmse: f64,
    pub crossing_rate: f64,
    /// Mean excess of the crossing spheres, mm.
    pub crossing_mean_mm: f64,
    pub worst_crossing_mm: f64,
    /// Spheres reaching more than [`crate::stats::FAR_OUTSIDE_MM`] outside.
    pub far_outside: usize,
    /// The spheres at their own centres (the tracker's joints averaged over the window)
    /// against the true bare body: how many were measured, how many reach outside, the
    /// worst reach and how many reach more than [`crate::stats::FAR_OUTSIDE_MM`] outside.
    pub at_centre_n: usize,
    pub at_centre_crossing_rate: f64,
    pub at_centre_worst_mm: f64,
    pub at_centre_far_outside: usize,
}

/// Half the smallest step between neighbouring sizes of one cut of one garment (the
/// t-shirt's men's S/M/L, its women's S/M/L, ...) in shoulder width and in height: an
/// error below it cannot move a shopper a whole size, mm.
#[must_use]
pub fn half_size_step_mm(config: &ConsumerConfig) -> (f64, f64) {
    let step = |dim: fn(&fitroom_consumer::GarmentSize) -> f32| {
        let mut smallest = f64::INFINITY;
        for g in &config.garments.garments {
            for cut in [fitroom_consumer::Cut::Men, fitroom_consumer::Cut::Women] {
                let mut v: Vec<f64> = g
                    .sizes
                    .iter()
                    .filter(|s| s.cut == cut)
                    .map(|s| f64::from(dim(s)))
                    .collect();
                v.sort_unstable_by(f64::total_cmp);
                for w in v.windows(2) {
                    let d = w[1] - w[0];
                    if d > 1.0 {
                        smallest = smallest.min(d);
                    }
                }
            }
        }
        smallest / 2.0
    };
    (step(|s| s.shoulder_width_mm), step(|s| s.height_mm))
}

fn opt(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.4}")).unwrap_or_default()
}

/// Writes every record as a CSV row (empty fields where there is no estimate or truth).
pub fn write_results_csv(
    path: &Path,
    records: &[Record],
    conditions: &[Condition],
) -> Result<(), csv::Error> {
    let mut w = csv::Writer::from_path(path)?;
    w.write_record([
        "condition",
        "factor",
        "sex",
        "row",
        "subject_id",
        "quantity",
        "kind",
        "unit",
        "estimate",
        "truth",
        "error",
        "frames_used",
        "frames_rejected",
        "frames_rendered",
    ])?;
    for r in records {
        let c = &conditions[r.condition.min(conditions.len().saturating_sub(1))];
        w.write_record([
            c.name.to_owned(),
            c.factor.to_owned(),
            r.subject.sex.name().to_owned(),
            r.subject.row.to_string(),
            r.subject_id.to_string(),
            r.quantity.name(),
            r.quantity.kind().name().to_owned(),
            r.quantity.kind().unit().to_owned(),
            opt(r.estimate),
            opt(r.truth),
            // The error is computed from the two values as written, so a reader of the
            // file finds error = estimate − truth to the printed digits.
            match (r.estimate, r.truth) {
                (Some(e), Some(t)) => {
                    let e: f64 = format!("{e:.4}").parse().unwrap_or(e);
                    let t: f64 = format!("{t:.4}").parse().unwrap_or(t);
                    format!("{:.4}", e - t)
                }
                _ => String::new(),
            },
            r.frames_used.to_string(),
            r.frames_rejected.to_string(),
            r.frames_rendered.to_string(),
        ])?;
    }
    w.flush()?;
    Ok(())
}

fn num(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.4}")
    } else {
        String::new()
    }
}

/// Writes the statistics of every condition × quantity with a truth.
pub fn write_summary_csv(path: &Path, summary: &Summary) -> Result<(), csv::Error> {
    let mut w = csv::Writer::from_path(path)?;
    w.write_record([
        "condition",
        "factor",
        "quantity",
        "kind",
        "unit",
        "n",
        "missing",
        "bias",
        "mae",
        "rmse",
        "sd",
        "p95_abs",
        "worst",
        "positive_rate",
        "positive_mean",
    ])?;
    for (c, info) in summary.conditions.iter().enumerate() {
        for (q, quantity) in summary.quantities.iter().enumerate() {
            let s = &summary.stats[c][q];
            if s.n == 0 && s.missing == 0 {
                continue;
            }
            w.write_record([
                info.name.to_owned(),
                info.factor.to_owned(),
                quantity.name(),
                quantity.kind().name().to_owned(),
                quantity.kind().unit().to_owned(),
                s.n.to_string(),
                s.missing.to_string(),
                num(s.bias),
                num(s.mae),
                num(s.rmse),
                num(s.sd),
                num(s.p95_abs),
                num(s.worst),
                num(s.positive_rate),
                num(s.positive_mean),
            ])?;
        }
    }
    w.flush()?;
    Ok(())
}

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

fn mm(v: f64) -> String {
    if v.is_finite() {
        format!("{v:+.1}")
    } else {
        "–".to_owned()
    }
}

fn mm_abs(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.1}")
    } else {
        "–".to_owned()
    }
}

/// A rate as a percentage with one decimal (small rates against a 1 % target).
fn pct1(v: f64) -> String {
    if v.is_finite() {
        format!("{:.1} %", 100.0 * v)
    } else {
        "–".to_owned()
    }
}

fn pct(v: f64) -> String {
    if v.is_finite() {
        format!("{:.0} %", 100.0 * v)
    } else {
        "–".to_owned()
    }
}

/// The value in the unit the summary prints: mm, or percent for a scale factor.
fn shown(q: Quantity, v: f64) -> f64 {
    if q.kind() == Kind::Scale {
        100.0 * v
    } else {
        v
    }
}

/// The conditions of the README's Experiments table, in its order, with the label each
/// row shows (a condition the run did not include is left out).
pub const README_ROWS: [(&str, &str); 34] = [
    (
        "baseline",
        "baseline: all faults, 3.0 m, camera 1.0 m up and level, kinect-v1, A-pose, fitted table, trimmed mean, 30 frames",
    ),
    (
        "mesh-baseline",
        "realistic bodies (MakeHuman meshes), otherwise the baseline",
    ),
    (
        "mesh-distance-2.2m",
        "realistic bodies at 2.2 m (feet cut off)",
    ),
    (
        "mesh-kiosk-1.6m-20deg",
        "realistic bodies, camera 1.6 m up, 20° down",
    ),
    (
        "shoulders-out-15mm",
        "both shoulder joints 15 mm outward, images unchanged",
    ),
    (
        "shoulders-in-15mm",
        "both shoulder joints 15 mm inward, images unchanged",
    ),
    (
        "mesh-shoulders-out-15mm",
        "realistic bodies, shoulder joints 15 mm outward",
    ),
    (
        "mesh-shoulders-in-15mm",
        "realistic bodies, shoulder joints 15 mm inward",
    ),
    ("noise-off", "no sensor fault at all"),
    ("joints-exact", "joints exact (no jitter, bias, loss)"),
    ("distance-2.0m", "2.0 m (feet cut off)"),
    ("distance-2.2m", "2.2 m (feet cut off)"),
    ("distance-2.5m", "2.5 m (feet cut off)"),
    ("camera-1.6m", "camera 1.6 m up, level"),
    ("camera-1.9m", "camera 1.9 m up, level (no floor in view)"),
    (
        "camera-1.9m-installed",
        "camera 1.9 m up, level, floor from the installation (height and tilt 10 mm and 0.2° off)",
    ),
    ("kiosk-1.2m-5deg", "camera 1.2 m up, 5° down"),
    ("kiosk-1.9m-5deg", "camera 1.9 m up, 5° down"),
    (
        "kiosk-1.0m-10deg",
        "camera 1.0 m up, 10° down (tall heads leave the image)",
    ),
    ("kiosk-1.6m-10deg", "camera 1.6 m up, 10° down"),
    (
        "kiosk-1.6m-20deg",
        "camera 1.6 m up, 20° down (tall heads leave the image)",
    ),
    ("kiosk-1.9m-10deg", "camera 1.9 m up, 10° down"),
    ("kiosk-1.9m-20deg", "camera 1.9 m up, 20° down"),
    ("kiosk-1.9m-20deg-2.2m", "camera 1.9 m up, 20° down, 2.2 m"),
    (
        "floor-reported",
        "the recording carries the floor (NiTE2-style)",
    ),
    (
        "level-floor",
        "issue 6's floor (background below the feet, level camera assumed)",
    ),
    ("level-floor-2.5m", "… at 2.5 m"),
    ("clothing-10mm", "loose clothing, 10 mm off the body"),
    ("clothing-30mm", "loose clothing, 30 mm off the body"),
    ("skirt", "a skirt"),
    ("table-weights", "issue 6's eq. 7 weights (table residuals)"),
    ("paper-canon", "the paper's 7-head canon"),
    ("frames-1", "1 frame per window"),
    ("paper-as-written", "the paper's method as written"),
];

/// The README's Experiments table: height, the direct height, shoulder width and the
/// spheres by both measures for each of [`README_ROWS`] that was run (negative numbers
/// with a minus sign, as the README's prose writes them).
#[must_use]
pub fn readme_table(s: &Summary) -> String {
    let mut md = String::from(
        "| condition | height bias | height MAE | height p95 | direct height MAE (people measured) \
         | shoulder bias | shoulder MAE | shoulder p95 | spheres over the true joint's radius \
         (worst mm; beyond 10 mm) | spheres crossing the body at their own centre (beyond 10 mm) |\n\
         |---|---|---|---|---|---|---|---|---|---|\n",
    );
    let minus = |v: String| v.replace('-', "−");
    let triple = |name: &str, q: Quantity| {
        s.get(name, q).map_or("– | – | –".to_owned(), |x| {
            format!(
                "{} | {} | {}",
                minus(mm(x.bias)),
                mm_abs(x.mae),
                mm_abs(x.p95_abs)
            )
        })
    };
    for (name, label) in README_ROWS {
        if s.condition(name).is_none() {
            continue;
        }
        let direct = s
            .get(name, Quantity::Body(Measure::HeightDirect))
            .map_or("– (0)".to_owned(), |x| {
                format!("{} ({})", mm_abs(x.mae), x.n)
            });
        let spheres = s.spheres_pooled(name).map_or("– | –".to_owned(), |p| {
            format!(
                "{} ({}; {}) | {} ({})",
                pct1(p.crossing_rate),
                mm_abs(p.worst_crossing_mm),
                p.far_outside,
                pct1(p.at_centre_crossing_rate),
                p.at_centre_far_outside
            )
        });
        let _ = writeln!(
            md,
            "| {label} | {} | {direct} | {} | {spheres} |",
            triple(name, Quantity::Body(Measure::Height)),
            triple(name, Quantity::Body(Measure::ShoulderWidth)),
        );
    }
    md
}

/// The line before the README's Experiments table, which `fitroom experiment --readme`
/// rewrites up to [`README_TABLE_END`].
pub const README_TABLE_BEGIN: &str = "<!-- fitroom experiment --readme: the table begins -->";
/// The line after it.
pub const README_TABLE_END: &str = "<!-- fitroom experiment --readme: the table ends -->";

/// Why a README's table could not be replaced.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum ReadmeTableError {
    #[error(
        "no line `{README_TABLE_BEGIN}`: the table's place must be marked by it and by \
         `{README_TABLE_END}`"
    )]
    NoBegin,
    #[error("no line `{README_TABLE_END}` after `{README_TABLE_BEGIN}`")]
    NoEnd,
}

/// `text` with the lines between [`README_TABLE_BEGIN`] and [`README_TABLE_END`]
/// replaced by `table`; everything else, the markers included, as it was.
pub fn replace_readme_table(text: &str, table: &str) -> Result<String, ReadmeTableError> {
    let line_end = |at: usize| text[at..].find('\n').map_or(text.len(), |i| at + i + 1);
    let begin = text
        .find(README_TABLE_BEGIN)
        .ok_or(ReadmeTableError::NoBegin)?;
    let body = line_end(begin);
    let end = text[body..]
        .find(README_TABLE_END)
        .map(|i| body + i)
        .ok_or(ReadmeTableError::NoEnd)?;
    let table = table.trim_end_matches('\n');
    Ok(format!("{}{table}\n{}", &text[..body], &text[end..]))
}

/// Whether the shoulder width follows the body or the tracker, per body family: the
/// width's bias with both shoulder joints moved 15 mm outward against 15 mm inward
/// (images unchanged), over the 60 mm by which that moves the joints' spread.
fn joint_sensitivity_markdown(md: &mut String, s: &Summary) {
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

/// The Markdown summary.
#[must_use]
pub fn summary_markdown(s: &Summary, info: &RunInfo) -> String {
    let mut md = String::new();
    let base = "baseline";
    let height = Quantity::Body(Measure::Height);
    let width = Quantity::Body(Measure::ShoulderWidth);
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

    // ---- findings in brief
    let _ = writeln!(md, "## Findings in brief\n");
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
        (height, half_h, "Body height"),
        (width, half_w, "Shoulder width"),
    ] {
        if let Some(b) = s.get(base, q) {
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
    if let Some((agree, n)) = s
        .condition(base)
        .and_then(|c| s.size_agreement.get(c).copied())
        && n > 0
    {
        let _ = writeln!(
            md,
            "- **Garment size** (baseline, {}): the recommended size is the size the true \
             height and shoulder width call for for {agree} of {n} people ({}).",
            ConsumerConfig::default().garment,
            pct(agree as f64 / n as f64)
        );
    }
    // Good and poor measures by relative error.
    let bi = s.condition(base);
    if let Some(bi) = bi {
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
    // The 7-head canon: first the tables on true dimensions, then as measured.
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
            if let (Some(c), Some(f)) = (s.get("paper-canon", q), s.get(base, q)) {
                parts.push(format!(
                    "from {}: {} mm (canon) vs {} mm (fitted)",
                    part.key(),
                    mm(c.bias),
                    mm(f.bias)
                ));
            }
        }
        let qw = Quantity::ShoulderWidthFrom(Measure::HeadWidth);
        if let (Some(c), Some(f)) = (s.get("paper-canon", qw), s.get(base, qw)) {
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
        for (q, what) in [(height, "height"), (width, "shoulder width")] {
            if let (Some(c), Some(f)) = (s.get("paper-canon", q), s.get(base, q)) {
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
    if let (Some(c), Some(f)) = (s.get("paper-canon", height), s.get(base, height))
        && c.mae < f.mae
    {
        let direct = s.get(base, Quantity::Body(Measure::HeightDirect));
        let part_bias: Vec<String> = HEIGHT_PARTS
            .iter()
            .filter_map(|&p| {
                let st = s.get(base, Quantity::Body(p))?;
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
    // Eq. 7's combination against the direct measure alone.
    for (combined, direct, what) in [
        (height, Measure::HeightDirect, "height"),
        (width, Measure::ShoulderWidthDirect, "shoulder width"),
    ] {
        if let (Some(c), Some(d)) = (s.get(base, combined), s.get(base, Quantity::Body(direct))) {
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
    // Conditions under which the primary dimensions get clearly worse.
    if let (Some(bh), Some(bw)) = (s.get(base, height), s.get(base, width)) {
        let mut worse = Vec::new();
        for info in s.conditions.iter().filter(|c| c.name != base) {
            for (q, b, what) in [(height, bh, "height"), (width, bw, "shoulder width")] {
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
    if let (Some(p), Some(b)) = (s.get("paper-as-written", height), s.get(base, height)) {
        let pw = s.get("paper-as-written", width);
        let bw = s.get(base, width);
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
    if let Some(sp) = s.spheres_pooled(base) {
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
        if let Some(bi) = bi {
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
    // Error decomposition.
    let decomposition = |q: Quantity| -> Option<String> {
        let b = s.get(base, q)?;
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
    for (q, what) in [(height, "height"), (width, "shoulder width")] {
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
    // Loose clothing: no target, what it costs against the bare baseline.
    let clothed: Vec<&ConditionInfo> = s
        .conditions
        .iter()
        .filter(|c| c.factor == "clothing")
        .collect();
    if !clothed.is_empty() {
        let cost = |name: &str| -> Vec<String> {
            let mut parts = Vec::new();
            for (q, what) in [(height, "height"), (width, "shoulder width")] {
                if let (Some(x), Some(b)) = (s.get(name, q), s.get(base, q)) {
                    parts.push(format!(
                        "{what} bias {} mm, MAE {} mm ({} mm bare)",
                        mm(x.bias),
                        mm_abs(x.mae),
                        mm_abs(b.mae)
                    ));
                }
            }
            if let (Some(x), Some(b)) = (s.spheres_pooled(name), s.spheres_pooled(base)) {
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
    // Temporal averaging.
    let frames: Vec<(&str, u32)> = [("frames-1", 1), ("frames-10", 10), (base, 30)]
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
            line(height),
            line(width),
            sph.join(", ")
        );
    }
    if let (Some(m), Some(r)) = (s.get("mean", height), s.get(base, height)) {
        let md_ = s.get("median", height);
        let _ = writeln!(
            md,
            "- Plain mean vs robust averaging: height MAE {} mm (mean) vs {} mm (trimmed mean){}.",
            mm_abs(m.mae),
            mm_abs(r.mae),
            md_.map(|x| format!(", {} mm (median)", mm_abs(x.mae)))
                .unwrap_or_default()
        );
    }
    // Estimates only.
    if let Some(bi) = bi {
        let only: Vec<String> = s
            .quantities
            .iter()
            .enumerate()
            .filter(|(q, _)| s.stats[bi][*q].n == 0 && s.stats[bi][*q].missing == 0)
            .filter(|(q, _)| s.estimates[bi][*q].0 > 0)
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
    let _ = writeln!(md);

    // ---- plots
    if !info.plots.is_empty() {
        let _ = writeln!(md, "## Plots\n");
        for (file, caption) in &info.plots {
            let _ = writeln!(md, "![{caption}]({file})\n\n*{caption}*\n");
        }
    }

    // ---- per-condition tables of the primary dimensions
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
            cell(height),
            cell(width)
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
        for (condition, sex, h, w) in &s.by_sex {
            let _ = writeln!(
                md,
                "| {condition} | {sex} | {} | {} | {} | {} | {} | {} | {} |",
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
    }
    joint_sensitivity_markdown(&mut md, s);

    // ---- spheres per condition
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

    // ---- baseline, every quantity
    if let Some(bi) = bi {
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

    // ---- body measures per condition (MAE)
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

    // ---- scale factors
    let scale: Vec<Quantity> = [Mesh::Avatar, Mesh::Garment]
        .into_iter()
        .flat_map(|m| [Quantity::Scale(m, 0), Quantity::Scale(m, 1)])
        .collect();
    let _ = writeln!(md, "## Scale factors (Alg. 3), error in percent\n");
    let _ = writeln!(
        md,
        "z follows x (docs/contracts.md, reading 4), so only x and y are shown.\n"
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

    let _ = writeln!(md, "## Caveats\n");
    let _ = writeln!(
        md,
        "- The people are real (ANSUR II rows) but the sensor is a model: analytic body \
         primitives, the Kinect v1 noise of Khoshelham & Elberink, a simulated tracker whose \
         joint jitter (σ 8 mm) and per-person bias (σ 15 mm) are assumptions. A real \
         middleware's joint error is what the `joints-exact` row shows the method is most \
         sensitive to, and it should be measured on real recordings.\n\
         - Truth of head height (vertex to chin) is derived from ANSUR's tragion and \
         sellion–menton measures (`AnsurSubject::head_height_mm`); stature and biacromial \
         breadth come from the rendered body itself.\n\
         - A person whose window never completed (every frame rejected) or whose measure was \
         never made counts as missing, not as an error: read `n` and `missing` beside every \
         error.\n"
    );
    md
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::conditions::baseline;
    use crate::subjects::SubjectRef;
    use fitroom_world::anthropometry::Sex;

    fn record(row: usize, quantity: Quantity, estimate: Option<f64>, truth: Option<f64>) -> Record {
        Record {
            subject: SubjectRef {
                sex: Sex::Male,
                row,
            },
            subject_id: row as u32,
            condition: 0,
            quantity,
            estimate,
            truth,
            frames_used: 30,
            frames_rejected: 0,
            frames_rendered: 30,
        }
    }

    #[test]
    fn the_readme_table_replaces_only_the_lines_between_its_markers() {
        let text = format!(
            "# Title\n\ntext before\n{README_TABLE_BEGIN}\n| old |\n|---|\n| row |\n\
             {README_TABLE_END}\ntext after\n"
        );
        let new = replace_readme_table(&text, "| new |\n|---|\n").unwrap();
        assert_eq!(
            new,
            format!(
                "# Title\n\ntext before\n{README_TABLE_BEGIN}\n| new |\n|---|\n\
                 {README_TABLE_END}\ntext after\n"
            )
        );
        // Replacing again gives the same text.
        assert_eq!(replace_readme_table(&new, "| new |\n|---|").unwrap(), new);
        assert_eq!(
            replace_readme_table("no markers", ""),
            Err(ReadmeTableError::NoBegin)
        );
        assert_eq!(
            replace_readme_table(&format!("{README_TABLE_BEGIN}\n| t |\n"), ""),
            Err(ReadmeTableError::NoEnd)
        );
    }

    #[test]
    fn the_readme_table_has_a_row_per_condition_run_with_minus_signs() {
        let h = Quantity::Body(Measure::Height);
        let records = vec![
            record(1, h, Some(1690.0), Some(1700.0)),
            record(3, h, Some(1796.0), Some(1800.0)),
        ];
        let s = Summary::of(&records, &[baseline()]);
        let table = readme_table(&s);
        let lines: Vec<&str> = table.lines().collect();
        // The header, its rule and the one condition run.
        assert_eq!(lines.len(), 3, "{table}");
        assert!(lines[0].starts_with("| condition | height bias |"));
        let row: Vec<&str> = lines[2].split(" | ").collect();
        assert!(row[0].starts_with("| baseline: all faults"), "{}", lines[2]);
        assert_eq!(&row[1..4], ["−7.0", "7.0", "10.0"], "{}", lines[2]);
        // No direct height, shoulder width or spheres were measured.
        assert_eq!(row[4], "– (0)");
        assert_eq!(&row[5..8], ["–", "–", "–"]);
        // Every row names a condition the experiment has, once.
        let all = crate::conditions::all_conditions();
        for (name, _) in README_ROWS {
            assert!(all.iter().any(|c| c.name == name), "{name}");
        }
        let mut names: Vec<&str> = README_ROWS.iter().map(|(n, _)| *n).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), README_ROWS.len());
    }

    #[test]
    fn summary_separates_errors_missing_values_and_estimates_without_truth() {
        let h = Quantity::Body(Measure::Height);
        let t = Quantity::Body(Measure::TorsoHeight);
        let records = vec![
            record(1, h, Some(1710.0), Some(1700.0)),
            record(3, h, Some(1790.0), Some(1800.0)),
            record(5, h, None, Some(1750.0)),
            record(1, t, Some(500.0), None),
        ];
        let s = Summary::of(&records, &[baseline()]);
        let st = s.get("baseline", h).unwrap();
        assert_eq!((st.n, st.missing), (2, 1));
        assert_eq!(st.bias, 0.0);
        assert_eq!(st.mae, 10.0);
        assert!(s.get("baseline", t).is_none());
        let ti = s.quantities.iter().position(|q| *q == t).unwrap();
        assert_eq!(s.estimates[0][ti], (1, 500.0));
        let md = summary_markdown(
            &s,
            &RunInfo {
                people: 3,
                female: 0,
                seed: 1,
                elapsed_s: 1.0,
                threads: 1,
                command: "fitroom experiment".to_owned(),
                plots: Vec::new(),
            },
        );
        assert!(md.contains("torso_height_mm"), "{md}");
        assert!(md.contains("| baseline |"), "{md}");
    }

    #[test]
    fn half_size_step_comes_from_the_catalogue() {
        let (w, h) = half_size_step_mm(&ConsumerConfig::default());
        // Men's S/M/L: 392/415/441 mm wide, 1669/1755/1844 mm tall; women's: 342/365/389
        // and 1547/1626/1713 mm. The smallest steps: 23 mm and 79 mm.
        assert_eq!((w, h), (11.5, 39.5));
    }
}
