//! `fitroom experiment` without the launcher:
//! `cargo run -p fitroom-experiment --release --example experiment -- --out DIR [--quick]`.

use clap::Parser;
use fitroom_experiment::ExperimentArgs;

#[derive(Parser, Debug)]
#[command(name = "experiment")]
struct Cli {
    #[command(flatten)]
    args: ExperimentArgs,
}

fn main() -> anyhow::Result<()> {
    fitroom_experiment::run(&Cli::parse().args)
}
