//! fitroom's experiments: the ones the paper's Experiments section never ran (issue 6).
//!
//! Real people (held-out rows of ANSUR II) are rendered by the synthetic depth sensor,
//! measured frame by frame by the processing library (Alg. 1–3, Table 1, eq. 6–7) and
//! averaged over a one-second window by the consumer library (Alg. 4, the scale of
//! Alg. 3); every output is compared with the ground truth, under conditions that change
//! one factor at a time around a realistic baseline ([`conditions`]).
//!
//! [`run`] writes a report directory: `results.csv` (every subject × condition ×
//! quantity: estimate, truth, error), `summary.csv` (per condition and quantity: bias,
//! MAE, RMSE, p95 and worst error, sphere crossings, and for each garment's size the
//! share of people whose recommended size is the one their true dimensions call for),
//! `summary.md` (the findings in words and tables) and PNG plots. Subjects run in parallel on rayon's pool.
//!
//! The core is pure: [`subjects`], [`conditions`], [`quantities`], [`stats`] and
//! [`report`]'s aggregation take values and return values; [`run`] is the shell that
//! reads arguments and writes files.

#![cfg_attr(test, allow(clippy::unwrap_used))]

pub mod conditions;
pub mod plots;
pub mod quantities;
pub mod report;
pub mod runner;
pub mod stats;
pub mod subjects;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::{Context, bail};
use fitroom_world::anthropometry::{Sex, load_embedded};
use rayon::prelude::*;

use crate::conditions::Condition;
use crate::quantities::Quantity;
use crate::runner::{Record, references, run_subject};
use crate::subjects::{SubjectRef, is_held_out, sample_fitting_half, sample_held_out};

/// Default number of people in the sample.
pub const DEFAULT_SUBJECTS: usize = 200;
/// Default seed of the sample and of the sensor faults.
pub const DEFAULT_SEED: u64 = 2026;
/// People in a `--quick` run.
pub const QUICK_SUBJECTS: usize = 4;

/// `fitroom experiment`: measure real ANSUR II people with fitroom and compare every
/// output with the ground truth.
#[derive(Clone, Debug, clap::Args)]
pub struct ExperimentArgs {
    /// Report directory to write (created if needed; report files in it are replaced).
    /// Default: `experiment-report` in the working directory, or with --quick
    /// `fitroom-experiment-quick` in the temporary directory (a smoke test leaves nothing
    /// where it was started).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Size of the seeded sample of held-out ANSUR II people (half women, half men).
    #[arg(long, default_value_t = DEFAULT_SUBJECTS)]
    pub subjects: usize,
    /// Measure these people instead of a sample: `male:ROW` / `female:ROW` (0-based
    /// rows), comma separated. Rows must be odd (held out from the fitted table).
    #[arg(long, value_delimiter = ',')]
    pub rows: Vec<SubjectRef>,
    /// Accept even rows in --rows although the fitted proportion table was fitted to them.
    #[arg(long)]
    pub include_fit_half: bool,
    /// Conditions to run, comma separated (default: all). `baseline` is always run.
    #[arg(long, value_delimiter = ',')]
    pub conditions: Vec<String>,
    /// Seed of the sample and of every sensor fault.
    #[arg(long, default_value_t = DEFAULT_SEED)]
    pub seed: u64,
    /// Smoke test: four people, the baseline condition only (too few for a verdict: the
    /// report says so).
    #[arg(long)]
    pub quick: bool,
    /// Worker threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Do not draw the PNG plots.
    #[arg(long)]
    pub no_plots: bool,
    /// Sample the fitting half of ANSUR II (even rows) instead of the held-out half, and
    /// write `combination-fit.toml`: each eq. 6 term's RMS error under the baseline,
    /// the `combine = "fitted"` weights (with the conditions `term-head-joint` and
    /// `term-shoulders` also the crown-cut terms').
    #[arg(long)]
    pub fitting_half: bool,
    /// Also rewrite the Experiments table of this README from the run: the lines between
    /// `<!-- fitroom experiment --readme: the table begins -->` and `... the table ends -->`
    /// (checked before the run starts). Not with --quick or --fitting-half, whose people
    /// are not the held-out sample the README reports.
    #[arg(long, value_name = "FILE")]
    pub readme: Option<PathBuf>,
}

impl Default for ExperimentArgs {
    fn default() -> Self {
        Self {
            out: None,
            subjects: DEFAULT_SUBJECTS,
            rows: Vec::new(),
            include_fit_half: false,
            conditions: Vec::new(),
            seed: DEFAULT_SEED,
            quick: false,
            threads: 0,
            no_plots: false,
            fitting_half: false,
            readme: None,
        }
    }
}

impl ExperimentArgs {
    /// The report directory: `--out`, or the default for a full or a quick run.
    #[must_use]
    pub fn out_dir(&self) -> PathBuf {
        match (&self.out, self.quick) {
            (Some(out), _) => out.clone(),
            (None, false) => PathBuf::from("experiment-report"),
            (None, true) => std::env::temp_dir().join("fitroom-experiment-quick"),
        }
    }
}

/// The people and conditions `args` ask for.
pub fn plan(args: &ExperimentArgs) -> anyhow::Result<(Vec<SubjectRef>, Vec<Condition>)> {
    let female_rows = load_embedded(Sex::Female)
        .context("loading the ANSUR II female table")?
        .len();
    let male_rows = load_embedded(Sex::Male)
        .context("loading the ANSUR II male table")?
        .len();
    let subjects = if !args.rows.is_empty() {
        for s in &args.rows {
            let rows = match s.sex {
                Sex::Female => female_rows,
                Sex::Male => male_rows,
            };
            if s.row >= rows {
                bail!("--rows {s}: the {} table has {rows} rows", s.sex);
            }
            if !is_held_out(s.row) && !args.include_fit_half {
                bail!(
                    "--rows {s}: even rows are the half the fitted proportion table was \
                     fitted to; pass --include-fit-half to measure them anyway"
                );
            }
        }
        args.rows.clone()
    } else {
        let count = if args.quick {
            QUICK_SUBJECTS
        } else {
            args.subjects
        };
        if args.fitting_half {
            sample_fitting_half(count, args.seed, female_rows, male_rows)
        } else {
            sample_held_out(count, args.seed, female_rows, male_rows)
        }
    };
    if subjects.is_empty() {
        bail!("no subjects to measure (--subjects 0)");
    }
    let mut names = if args.quick || args.conditions.is_empty() {
        if args.quick {
            vec!["baseline".to_owned()]
        } else {
            conditions::all_conditions()
                .iter()
                .map(|c| c.name.to_owned())
                .collect()
        }
    } else {
        args.conditions.clone()
    };
    if !names.iter().any(|n| n == "baseline") {
        names.push("baseline".to_owned());
    }
    let conditions = conditions::select(&names).map_err(anyhow::Error::msg)?;
    Ok((subjects, conditions))
}

/// Runs the experiment `args` describe and writes its report directory.
pub fn run(args: &ExperimentArgs) -> anyhow::Result<()> {
    let started = Instant::now();
    let out = args.out_dir();
    let args = &ExperimentArgs {
        out: Some(out.clone()),
        ..args.clone()
    };
    if let Some(readme) = &args.readme {
        if args.quick || args.fitting_half {
            bail!(
                "--readme {}: a --quick or --fitting-half run does not measure the held-out \
                 people the README reports",
                readme.display()
            );
        }
        readme_with_table(readme, "")?;
    }
    let (subjects, conditions) = plan(args)?;
    let refs = references()?;
    eprintln!(
        "experiment: {} people × {} condition{} → {}",
        subjects.len(),
        conditions.len(),
        if conditions.len() == 1 { "" } else { "s" },
        out.display()
    );
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads)
        .build()
        .context("starting the worker threads")?;
    let done = AtomicUsize::new(0);
    let total = subjects.len();
    let step = total.div_ceil(10).max(1);
    let per_subject: Vec<Vec<Record>> = pool.install(|| {
        subjects
            .par_iter()
            .map(|&s| {
                let records = run_subject(s, &conditions, args.seed, &refs);
                let n = done.fetch_add(1, Ordering::Relaxed) + 1;
                if n.is_multiple_of(step) || n == total {
                    eprintln!(
                        "experiment: {n}/{total} people ({:.0} %) after {:.0} s",
                        100.0 * n as f64 / total as f64,
                        started.elapsed().as_secs_f64()
                    );
                }
                records
            })
            .collect::<Result<_, _>>()
    })?;
    let records: Vec<Record> = per_subject.into_iter().flatten().collect();
    let elapsed_s = started.elapsed().as_secs_f64();

    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let summary = report::Summary::of(&records, &conditions);
    let results_path = out.join("results.csv");
    report::write_results_csv(&results_path, &records, &conditions)
        .with_context(|| format!("writing {}", results_path.display()))?;
    let summary_csv = out.join("summary.csv");
    report::write_summary_csv(&summary_csv, &summary)
        .with_context(|| format!("writing {}", summary_csv.display()))?;
    let plots = if args.no_plots {
        Vec::new()
    } else {
        plots::draw_all(&out, &records, &summary)?
    };
    let meta = report::RunInfo {
        people: subjects.len(),
        female: subjects.iter().filter(|s| s.sex == Sex::Female).count(),
        seed: args.seed,
        elapsed_s,
        threads: pool.current_num_threads(),
        command: command_line(args),
        plots,
    };
    if args.fitting_half {
        let fit = combination_fit(&records, &conditions);
        let path = out.join("combination-fit.toml");
        std::fs::write(&path, &fit).with_context(|| format!("writing {}", path.display()))?;
        eprint!("{fit}");
    }
    let md = report::summary_markdown(&summary, &meta);
    let md_path = out.join("summary.md");
    std::fs::write(&md_path, md).with_context(|| format!("writing {}", md_path.display()))?;
    if let Some(readme) = &args.readme {
        let text = readme_with_table(readme, &report::readme_table(&summary))?;
        std::fs::write(readme, text).with_context(|| format!("writing {}", readme.display()))?;
        eprintln!(
            "experiment: rewrote the Experiments table of {}",
            readme.display()
        );
    }
    eprintln!(
        "experiment: done in {elapsed_s:.0} s; {} rows; see {}",
        records.len(),
        md_path.display()
    );
    Ok(())
}

/// The text of `readme` with its Experiments table replaced by `table`.
fn readme_with_table(readme: &Path, table: &str) -> anyhow::Result<String> {
    let text = std::fs::read_to_string(readme)
        .with_context(|| format!("reading --readme {}", readme.display()))?;
    report::replace_readme_table(&text, table)
        .with_context(|| format!("--readme {}", readme.display()))
}

/// RMS of the errors of `quantity` under condition `baseline` (an index), over the people
/// who have one.
fn baseline_rms(records: &[Record], baseline: usize, quantity: Quantity) -> Option<f64> {
    let (sum, n) = records
        .iter()
        .filter(|r| r.condition == baseline && r.quantity == quantity)
        .filter_map(Record::error)
        .fold((0.0, 0usize), |(s, n), e| (s + e * e, n + 1));
    (n > 0).then(|| (sum / n as f64).sqrt())
}

/// `combination-fit.toml`: the `[processor.body]` keys of `combine = "fitted"`, each term
/// of eq. 6 weighted by its RMS error against the truth under the baseline (a term no one
/// had is given 1 m: weightless).
fn combination_fit(records: &[Record], conditions: &[Condition]) -> String {
    use fitroom_shared_types::Measure;
    let Some(baseline) = conditions.iter().position(|c| c.name == "baseline") else {
        return String::new();
    };
    let rms = |q| baseline_rms(records, baseline, q).unwrap_or(1000.0);
    let people = records
        .iter()
        .filter(|r| r.condition == baseline && r.quantity == Quantity::Body(Measure::Height))
        .count();
    let height = [
        rms(Quantity::Body(Measure::HeightDirect)),
        rms(Quantity::HeightFrom(Measure::HeadHeight)),
        rms(Quantity::HeightFrom(Measure::HipHeight)),
        rms(Quantity::HeightFrom(Measure::ElbowFingertip)),
        rms(Quantity::HeightFrom(Measure::WristFingertip)),
    ];
    let shoulder = [
        rms(Quantity::Body(Measure::ShoulderWidthDirect)),
        rms(Quantity::ShoulderWidthFrom(Measure::HeadWidth)),
    ];
    let head_width_term = head_width_term_fit(records, baseline, shoulder);
    let list = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:.1}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    // The crown-cut terms, each reported alone by its own condition (when it was run).
    let term_rms = |name: &str| {
        conditions
            .iter()
            .position(|c| c.name == name)
            .map(|i| baseline_rms(records, i, Quantity::Body(Measure::Height)).unwrap_or(1000.0))
    };
    let crown_cut = match (term_rms("term-head-joint"), term_rms("term-shoulders")) {
        (Some(head), Some(shoulders)) => format!(
            "# crown cut: head joint + half head, shoulders × stature / acromial height \
             (conditions term-head-joint, term-shoulders).\n\
             crown-cut-sigma-mm = [{}]\n",
            list(&[head, shoulders])
        ),
        _ => String::new(),
    };
    format!(
        "# combine = \"fitted\": RMS error of each eq. 6 term under the baseline, {people} people \
         of ANSUR II's fitting half.\n\
         # height: direct, head height, hip height, elbow-fingertip, wrist-fingertip; \
         shoulder: direct, head width.\n\
         [processor.body]\n\
         height-term-sigma-mm = [{}]\n\
         shoulder-term-sigma-mm = [{}]\n\
         {crown_cut}\
         {head_width_term}",
        list(&height),
        list(&shoulder)
    )
}

/// The `shoulder-head-width-term` line of `combination-fit.toml`, with its evidence:
/// `"combine"` when adding the head-width term to the direct shoulder width at the
/// fitted weights (`sigma`: direct, head width) lowers the MAE for women and for men
/// alike, `"fallback"` (the term only where the direct measure is missing) otherwise.
/// Per person, on the window's averaged terms.
fn head_width_term_fit(records: &[Record], baseline: usize, sigma: [f64; 2]) -> String {
    use fitroom_shared_types::Measure;
    let [wd, wh] = sigma.map(|s| 1.0 / (s * s));
    let mut lines = Vec::new();
    let mut combine = true;
    for sex in [Sex::Female, Sex::Male] {
        let (mut direct, mut both, mut n) = (0.0, 0.0, 0usize);
        for r in records.iter().filter(|r| {
            r.condition == baseline
                && r.subject.sex == sex
                && r.quantity == Quantity::Body(Measure::ShoulderWidthDirect)
        }) {
            let head = records.iter().find(|h| {
                h.condition == baseline
                    && h.subject == r.subject
                    && h.quantity == Quantity::ShoulderWidthFrom(Measure::HeadWidth)
            });
            let (Some(d), Some(t), Some(h)) = (r.estimate, r.truth, head.and_then(|h| h.estimate))
            else {
                continue;
            };
            direct += (d - t).abs();
            both += ((wd * d + wh * h) / (wd + wh) - t).abs();
            n += 1;
        }
        if n == 0 {
            continue;
        }
        let (direct, both) = (direct / n as f64, both / n as f64);
        combine &= both < direct;
        lines.push(format!(
            "# {sex:?}: shoulder width MAE {direct:.1} mm direct alone, {both:.1} mm with the head-width term ({n} people)\n"
        ));
    }
    let rule = if combine { "combine" } else { "fallback" };
    format!("{}shoulder-head-width-term = \"{rule}\"\n", lines.concat())
}

/// The `fitroom experiment` command line that regenerates this report.
fn command_line(args: &ExperimentArgs) -> String {
    let mut cmd = format!("fitroom experiment --out {}", args.out_dir().display());
    if args.quick {
        cmd.push_str(" --quick");
    }
    if args.fitting_half {
        cmd.push_str(" --fitting-half");
    }
    if !args.rows.is_empty() {
        let rows: Vec<String> = args.rows.iter().map(ToString::to_string).collect();
        cmd.push_str(&format!(" --rows {}", rows.join(",")));
    } else if !args.quick && args.subjects != DEFAULT_SUBJECTS {
        cmd.push_str(&format!(" --subjects {}", args.subjects));
    }
    if !args.conditions.is_empty() && !args.quick {
        cmd.push_str(&format!(" --conditions {}", args.conditions.join(",")));
    }
    if args.seed != DEFAULT_SEED {
        cmd.push_str(&format!(" --seed {}", args.seed));
    }
    if let Some(readme) = &args.readme {
        cmd.push_str(&format!(" --readme {}", readme.display()));
    }
    cmd
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plan_refuses_rows_the_fitted_table_was_fitted_to() {
        let args = ExperimentArgs {
            rows: vec!["male:2".parse().unwrap()],
            ..ExperimentArgs::default()
        };
        let err = plan(&args).unwrap_err().to_string();
        assert!(
            err.contains("male:2") && err.contains("--include-fit-half"),
            "{err}"
        );
        let args = ExperimentArgs {
            include_fit_half: true,
            ..args
        };
        assert_eq!(plan(&args).unwrap().0.len(), 1);
    }

    #[test]
    fn quick_plan_is_four_people_and_the_baseline_and_baseline_is_always_run() {
        let (people, conditions) = plan(&ExperimentArgs {
            quick: true,
            ..ExperimentArgs::default()
        })
        .unwrap();
        assert_eq!(people.len(), QUICK_SUBJECTS);
        assert_eq!(conditions.len(), 1);
        let (_, conditions) = plan(&ExperimentArgs {
            conditions: vec!["t-pose".to_owned()],
            subjects: 2,
            ..ExperimentArgs::default()
        })
        .unwrap();
        let names: Vec<&str> = conditions.iter().map(|c| c.name).collect();
        assert_eq!(names, ["baseline", "t-pose"]);
        let err = plan(&ExperimentArgs {
            conditions: vec!["fog".to_owned()],
            ..ExperimentArgs::default()
        })
        .unwrap_err();
        assert!(err.to_string().contains("fog"));
    }
}
