//! Runs the load test without the launcher's `fitroom loadtest` subcommand:
//! `cargo run --release -p fitroom-loadtest --example loadtest -- --fitroom target/release/fitroom --duration 10s`.

use std::path::PathBuf;

#[derive(clap::Parser)]
#[command(
    name = "loadtest",
    about = "fitroom's pipeline load test (see `fitroom loadtest --help`)"
)]
struct Cli {
    /// The `fitroom` executable whose producer/processor/consumer subcommands are run.
    #[arg(long, default_value = "target/release/fitroom")]
    fitroom: PathBuf,
    #[command(flatten)]
    args: fitroom_loadtest::LoadtestArgs,
}

fn main() -> anyhow::Result<()> {
    let cli = <Cli as clap::Parser>::parse();
    fitroom_loadtest::run(&cli.args, &cli.fitroom)
}
