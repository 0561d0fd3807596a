//! The experiment's report: the per-row CSV, the per-condition statistics
//! ([`Summary`], `summary.csv`) and the Markdown summary ([`summary_markdown`], in its own
//! module for its length) that says in words where the method is good, where it is not,
//! and what its remaining error is made of. Every number
//! and every judgement in the text is computed from the records; nothing is written in
//! by hand.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::Path;

use fitroom_consumer::ConsumerConfig;
use fitroom_shared_types::Measure;

use crate::conditions::Condition;
use crate::quantities::{Kind, Quantity, TRUNK_MEASURES};
use crate::runner::Record;
use crate::stats::{ErrorStats, mean_sd};

mod markdown;
pub use markdown::{RunInfo, summary_markdown};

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
    /// Baseline statistics per body family and sex: height, shoulder width and the trunk
    /// measures.
    pub by_sex: Vec<SexRow>,
    /// Half the smallest step between neighbouring sizes of the garment catalogue:
    /// (shoulder width, height), mm.
    pub half_size_step_mm: (f64, f64),
    /// Each proportion table's own bias on the held-out people's TRUE dimensions
    /// (ratio × true part − true primary): (table, estimate name, statistics).
    pub table_bias: Vec<(String, String, ErrorStats)>,
    /// `[condition][quantity]`, for the garment sizes ([`Kind::Size`]; (0, 0) for every
    /// other quantity): (people whose recommended size equals the size their true
    /// dimensions call for, people with both sizes).
    pub size_agreement: Vec<Vec<(usize, usize)>>,
}

/// One body family's baseline for one sex.
#[derive(Clone, Debug, PartialEq)]
pub struct SexRow {
    /// The family's baseline condition (`baseline`: primitive bodies, `mesh-baseline`:
    /// realistic meshes).
    pub condition: &'static str,
    pub sex: &'static str,
    pub height: ErrorStats,
    pub width: ErrorStats,
    /// The statistics of each of [`TRUNK_MEASURES`], in its order.
    pub trunk: [ErrorStats; TRUNK_MEASURES.len()],
}

/// The baseline conditions of the two body families, with the family's name.
pub const FAMILY_BASELINES: [(&str, &str); 2] = [
    ("baseline", "primitive bodies"),
    ("mesh-baseline", "realistic meshes"),
];

/// The conditions of each family's shopper turning first (the girths fused from the turn
/// where it could fuse them), with what they are.
pub const TURN_CONDITIONS: [(&str, &str); 2] = [
    ("turn", "primitive bodies turning a quarter turn"),
    ("mesh-turn", "realistic meshes turning a quarter turn"),
];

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

/// Per condition and quantity (index into `quantities`): how often the recommended size
/// is the size of the true dimensions.
fn size_agreement(
    records: &[Record],
    conditions: usize,
    quantities: &HashMap<Quantity, usize>,
) -> Vec<Vec<(usize, usize)>> {
    let mut out = vec![vec![(0, 0); quantities.len()]; conditions];
    for r in records {
        let Some(&q) = quantities.get(&r.quantity) else {
            continue;
        };
        if r.quantity.kind() != Kind::Size || r.condition >= conditions {
            continue;
        }
        if let Some(e) = r.error() {
            out[r.condition][q].1 += 1;
            if e == 0.0 {
                out[r.condition][q].0 += 1;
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
        for (base, base_name) in FAMILY_BASELINES
            .iter()
            .filter_map(|(name, _)| Some((conditions.iter().position(|c| c.name == *name)?, *name)))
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
                by_sex.push(SexRow {
                    condition: base_name,
                    sex: sex.name(),
                    height: of(Quantity::Body(Measure::Height)),
                    width: of(Quantity::Body(Measure::ShoulderWidth)),
                    trunk: TRUNK_MEASURES.map(|m| of(Quantity::Body(m))),
                });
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
            size_agreement: size_agreement(records, nc, &qi),
        }
    }

    /// (agreeing, compared) sizes of `quantity` (a [`Kind::Size`]) under condition
    /// `name`; `None` when no one had both sizes.
    #[must_use]
    pub fn agreement(&self, name: &str, quantity: Quantity) -> Option<(usize, usize)> {
        let c = self.condition(name)?;
        let q = self.quantities.iter().position(|x| *x == quantity)?;
        self.size_agreement
            .get(c)?
            .get(q)
            .copied()
            .filter(|&(_, n)| n > 0)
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

/// Half the smallest step between neighbouring sizes of one cut of one garment chosen by
/// fit body (the t-shirt's men's S/M/L, its women's S/M/L, ...) in shoulder width and in
/// height: an error below it cannot move a shopper a whole size, mm. Garments chosen by
/// body ranges (EN 13402-3, `primary` girths) are left out: their fit bodies' widths
/// and heights do not choose their sizes.
#[must_use]
pub fn half_size_step_mm(config: &ConsumerConfig) -> (f64, f64) {
    let step = |dim: fn(&fitroom_consumer::GarmentSize) -> f32| {
        let mut smallest = f64::INFINITY;
        for g in config
            .garments
            .garments
            .iter()
            .filter(|g| g.primary.is_empty())
        {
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
        "agreement",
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
                // A size's agreement: the share of the people compared whose recommended
                // size is the size their true dimensions call for.
                match summary.size_agreement[c][q] {
                    (agree, n) if n > 0 => num(agree as f64 / n as f64),
                    _ => String::new(),
                },
            ])?;
        }
    }
    w.flush()?;
    Ok(())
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
        let md = summary_markdown(&s, &info(3));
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

    fn info(people: usize) -> RunInfo {
        RunInfo {
            people,
            female: 0,
            seed: 1,
            elapsed_s: 1.0,
            threads: 1,
            command: "fitroom experiment".to_owned(),
            plots: Vec::new(),
        }
    }

    fn sized(id: &str) -> Quantity {
        Quantity::SizeOf(
            crate::quantities::SizedGarment::all()
                .find(|g| g.id() == id)
                .unwrap(),
        )
    }

    #[test]
    fn size_agreement_is_counted_per_garment_and_condition_and_judged_against_95_percent() {
        let (men, both) = (sized("tshirt-men"), sized("tshirt-men-women"));
        // 40 men: the men's t-shirt agrees for 39 (97.5 %), the both-cut one for 36 (90 %).
        let mut records = Vec::new();
        for row in 0..40 {
            let r = 2 * row + 1;
            records.push(record(
                r,
                men,
                Some(2.0 + f64::from(u8::from(row == 0))),
                Some(2.0),
            ));
            records.push(record(
                r,
                both,
                Some(if row < 4 { 1.0 } else { 3.0 }),
                Some(3.0),
            ));
        }
        // A person with no window: missing, not a disagreement.
        records.push(record(99, men, None, Some(2.0)));
        let s = Summary::of(&records, &[baseline()]);
        assert_eq!(s.agreement("baseline", men), Some((39, 40)));
        assert_eq!(s.agreement("baseline", both), Some((36, 40)));
        assert_eq!(s.agreement("baseline", Quantity::GarmentSize), None);
        assert_eq!(s.agreement("mesh-baseline", men), None);
        let md = summary_markdown(&s, &info(41));
        assert!(
            md.contains("meets it for `tshirt-men` 97.5 % of 40")
                && md.contains("misses it for `tshirt-men-women` 90.0 % of 40"),
            "{md}"
        );
        assert!(
            md.contains("| `tshirt-men` (men) | 97.5 % (n = 40) |"),
            "{md}"
        );
        assert!(
            md.contains("| `tshirt-men-women` (everyone) | 90.0 % (n = 40) |"),
            "{md}"
        );
        // summary.csv carries the agreement in its own column, for sizes only.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("summary.csv");
        write_summary_csv(&path, &s).unwrap();
        let mut reader = csv::Reader::from_path(&path).unwrap();
        let headers = reader.headers().unwrap().clone();
        let col = headers.iter().position(|h| h == "agreement").unwrap();
        let q = headers.iter().position(|h| h == "quantity").unwrap();
        let rows: Vec<csv::StringRecord> = reader.records().map(Result::unwrap).collect();
        let of = |name: &str| {
            rows.iter()
                .find(|r| &r[q] == name)
                .map(|r| r[col].to_owned())
        };
        assert_eq!(of("size_tshirt-men").as_deref(), Some("0.9750"));
        assert_eq!(of("size_tshirt-men-women").as_deref(), Some("0.9000"));
    }

    #[test]
    fn girths_are_judged_per_family_against_issue_25s_targets_and_split_by_sex() {
        let (chest, waist) = (
            Quantity::Body(Measure::ChestGirth),
            Quantity::Body(Measure::WaistGirth),
        );
        let mut records = Vec::new();
        for row in 0..30 {
            // Chest: MAE 3 mm, bias +3 mm (meets); waist: bias +8 mm (misses the bias).
            records.push(record(row, chest, Some(1003.0), Some(1000.0)));
            records.push(record(row, waist, Some(858.0), Some(850.0)));
        }
        let s = Summary::of(&records, &[baseline()]);
        let md = summary_markdown(&s, &info(30));
        assert!(md.contains("meets both targets: `chest_girth_mm`"), "{md}");
        assert!(
            md.contains("misses: `waist_girth_mm` (bias +8.0 mm)"),
            "{md}"
        );
        // The men's row of the primitive family carries them; no woman was measured.
        let men = s
            .by_sex
            .iter()
            .find(|r| r.condition == "baseline" && r.sex == "male")
            .unwrap();
        assert_eq!((men.trunk[0].n, men.trunk[0].bias), (30, 3.0));
        assert_eq!(men.trunk[1].bias, 8.0);
        assert_eq!(men.trunk[3].n, 0);
        let women = s.by_sex.iter().find(|r| r.sex == "female").unwrap();
        assert_eq!(women.trunk[0].n, 0);
        assert!(
            md.contains("| baseline | male | +3.0 | 3.0 | 3.0 | 30 / 0 |"),
            "{md}"
        );
        // Too few people: numbers, no verdict.
        let few = Summary::of(&records[..20], &[baseline()]);
        let md = summary_markdown(&few, &info(10));
        assert!(md.contains("too few people for a verdict"), "{md}");
        assert!(!md.contains("meets both targets"), "{md}");
    }
}
