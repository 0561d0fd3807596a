//! `fitroom loadtest --repeat N`: the same configuration run N times, one after the
//! other, and the median of each figure over the runs (what issue 12 asks the tails to be
//! quoted as). The medians are pure functions over the runs' reports.

use std::fmt::Write as _;

use serde::Serialize;

use crate::latency::LatencySummary;
use crate::report::Report;

/// The repeated runs' report's `format` key.
pub const REPEAT_FORMAT: &str = "fitroom-loadtest-repeat";

/// One figure's median over the runs that have it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MedianRow {
    /// `hand-off: publish → processor`, `processor wake`, ...
    pub name: String,
    /// Runs that reported it.
    pub runs: usize,
    pub count: f64,
    pub p50_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
    pub mean_us: f64,
}

/// Every run's report and the medians.
#[derive(Clone, Debug, Serialize)]
pub struct RepeatReport {
    pub format: &'static str,
    pub version: u32,
    pub repeat: usize,
    /// Per run: frames offered, delivered and dropped, and the load average at its start
    /// and end.
    pub frames_offered: Vec<u64>,
    pub frames_delivered: Vec<u64>,
    pub dropped: Vec<u64>,
    pub load_average: Vec<(String, String)>,
    /// The median of each latency hop and each process stage over the runs.
    pub medians: Vec<MedianRow>,
    pub runs: Vec<Report>,
}

/// The median of `values` (the mean of the middle two for an even count; 0 for none).
#[must_use]
pub fn median(values: &mut [f64]) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    values.sort_by(f64::total_cmp);
    let mid = values.len() / 2;
    if values.len() % 2 == 1 {
        values[mid]
    } else {
        f64::midpoint(values[mid - 1], values[mid])
    }
}

/// Each named figure's median over `runs` (each a list of (name, summary)), in the order
/// the names first appear; a figure a run does not have is left out of that run's median.
#[must_use]
pub fn medians(runs: &[Vec<(String, LatencySummary)>]) -> Vec<MedianRow> {
    let mut names: Vec<&str> = Vec::new();
    for run in runs {
        for (name, _) in run {
            if !names.contains(&name.as_str()) {
                names.push(name);
            }
        }
    }
    names
        .into_iter()
        .map(|name| {
            let of: Vec<&LatencySummary> = runs
                .iter()
                .filter_map(|run| run.iter().find(|(n, _)| n == name).map(|(_, s)| s))
                .collect();
            let med = |f: fn(&LatencySummary) -> f64| {
                median(&mut of.iter().map(|s| f(s)).collect::<Vec<_>>())
            };
            MedianRow {
                name: name.to_owned(),
                runs: of.len(),
                count: med(|s| s.count as f64),
                p50_us: med(|s| s.p50_us),
                p99_us: med(|s| s.p99_us),
                p999_us: med(|s| s.p999_us),
                max_us: med(|s| s.max_us),
                mean_us: med(|s| s.mean_us),
            }
        })
        .collect()
}

/// A report's figures by name: every latency hop, then every stage as `<process>
/// <stage>`.
#[must_use]
pub fn figures(report: &Report) -> Vec<(String, LatencySummary)> {
    report
        .latency
        .iter()
        .map(|h| (h.description.to_owned(), h.summary))
        .chain(
            report
                .stages
                .iter()
                .map(|s| (format!("{} {}", s.process, s.stage), s.summary)),
        )
        .collect()
}

impl RepeatReport {
    /// The report of `runs` (one configuration, run one after the other).
    #[must_use]
    pub fn of(runs: Vec<Report>) -> Self {
        let figures: Vec<_> = runs.iter().map(figures).collect();
        Self {
            format: REPEAT_FORMAT,
            version: 1,
            repeat: runs.len(),
            frames_offered: runs.iter().map(|r| r.frames.offered).collect(),
            frames_delivered: runs.iter().map(|r| r.frames.delivered).collect(),
            dropped: runs.iter().map(|r| r.frames.dropped()).collect(),
            load_average: runs
                .iter()
                .map(|r| {
                    (
                        r.settings.load_average_start.clone(),
                        r.settings.load_average_end.clone(),
                    )
                })
                .collect(),
            medians: medians(&figures),
            runs,
        }
    }

    /// The medians as a table, after one line per run.
    #[must_use]
    pub fn table(&self) -> String {
        let mut out = String::new();
        let ms = |us: f64| {
            if us >= 10_000.0 {
                format!("{:.1} ms", us / 1e3)
            } else {
                format!("{:.3} ms", us / 1e3)
            }
        };
        let _ = writeln!(out, "{} runs of the same configuration", self.repeat);
        for (i, (start, end)) in self.load_average.iter().enumerate() {
            let _ = writeln!(
                out,
                "  run {}: offered {}, delivered {}, dropped {}; load average {start} at start, \
                 {end} at end",
                i + 1,
                self.frames_offered[i],
                self.frames_delivered[i],
                self.dropped[i]
            );
        }
        let _ = writeln!(
            out,
            "\nmedian over the runs                   runs        p50        p99      p99.9        max"
        );
        for row in &self.medians {
            let _ = writeln!(
                out,
                "  {:<36} {:>4} {:>10} {:>10} {:>10} {:>10}",
                row.name,
                row.runs,
                ms(row.p50_us),
                ms(row.p99_us),
                ms(row.p999_us),
                ms(row.max_us)
            );
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(p50: f64, max: f64) -> LatencySummary {
        LatencySummary {
            count: 10,
            p50_us: p50,
            p99_us: p50 * 2.0,
            p999_us: p50 * 3.0,
            max_us: max,
            mean_us: p50,
        }
    }

    #[test]
    fn the_median_of_odd_and_even_counts() {
        assert_eq!(median(&mut []), 0.0);
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
    }

    #[test]
    fn each_figure_is_the_median_of_the_runs_that_have_it_in_first_seen_order() {
        let runs = vec![
            vec![("hand-off".to_owned(), s(10.0, 100.0))],
            vec![
                ("hand-off".to_owned(), s(30.0, 900.0)),
                ("processor poll".to_owned(), s(400.0, 500.0)),
            ],
            vec![("hand-off".to_owned(), s(20.0, 50.0))],
        ];
        let m = medians(&runs);
        assert_eq!(m.len(), 2);
        assert_eq!(
            (m[0].name.as_str(), m[0].runs, m[0].p50_us, m[0].p99_us),
            ("hand-off", 3, 20.0, 40.0)
        );
        // The max's median, not the largest max: one run's outlier does not decide it.
        assert_eq!(m[0].max_us, 100.0);
        assert_eq!(
            (m[1].name.as_str(), m[1].runs, m[1].p50_us),
            ("processor poll", 1, 400.0)
        );
    }
}
