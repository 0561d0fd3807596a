//! The CI smoke test of issue 6: `fitroom experiment --quick` into a temporary directory
//! writes a CSV that parses, in which every row's error is its estimate minus its truth,
//! and a Markdown summary.

#![allow(clippy::unwrap_used)]

use clap::Parser;
use fitroom_experiment::{ExperimentArgs, QUICK_SUBJECTS, run};

/// The arguments as `fitroom experiment` parses them.
#[derive(Parser, Debug)]
struct Cli {
    #[command(flatten)]
    args: ExperimentArgs,
}

#[test]
fn quick_run_writes_a_consistent_csv_and_a_summary() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("report");
    let cli = Cli::try_parse_from([
        "fitroom-experiment",
        "--quick",
        "--out",
        out.to_str().unwrap(),
    ])
    .unwrap();
    assert!(cli.args.quick);
    run(&cli.args).unwrap();

    let mut reader = csv::Reader::from_path(out.join("results.csv")).unwrap();
    let headers = reader.headers().unwrap().clone();
    let col = |name: &str| headers.iter().position(|h| h == name).unwrap();
    let (estimate, truth, error) = (col("estimate"), col("truth"), col("error"));
    let (condition, quantity, row) = (col("condition"), col("quantity"), col("row"));
    let mut rows = 0;
    let mut with_error = 0;
    let mut people = std::collections::BTreeSet::new();
    for record in reader.records() {
        let record = record.unwrap();
        rows += 1;
        assert_eq!(&record[condition], "baseline");
        people.insert(record[row].to_owned());
        let parse = |i: usize| -> Option<f64> {
            let field = &record[i];
            (!field.is_empty()).then(|| field.parse::<f64>().unwrap())
        };
        match (parse(estimate), parse(truth), parse(error)) {
            (Some(e), Some(t), Some(err)) => {
                with_error += 1;
                assert!(
                    (err - (e - t)).abs() < 1e-3,
                    "{}: error {err} != {e} - {t}",
                    &record[quantity]
                );
                // Odd rows only: the half the fitted table was not fitted to.
                assert_eq!(record[row].parse::<usize>().unwrap() % 2, 1);
            }
            (_, _, Some(err)) => panic!("{}: error {err} without both values", &record[quantity]),
            _ => {}
        }
    }
    assert_eq!(people.len(), QUICK_SUBJECTS);
    assert!(
        rows > 0 && with_error * 2 > rows,
        "{with_error} of {rows} rows have an error"
    );

    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(summary.contains("Body height"), "{summary}");
    assert!(out.join("summary.csv").exists());
    assert!(out.join("height_estimated_vs_true.png").exists());
}
