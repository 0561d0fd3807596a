//! `cargo run -p fitroom-producer --release --example record -- --out DIR [...]`: the
//! `record` command without the launcher (the launcher's `fitroom record` calls the same
//! `fitroom_producer::record::run`).

use clap::Parser;
use fitroom_producer::record::{RecordArgs, run};

#[derive(Parser)]
#[command(about = "Record the synthetic depth sensor as a contract-2 recording")]
struct Cli {
    #[command(flatten)]
    args: RecordArgs,
}

fn main() -> anyhow::Result<()> {
    run(&Cli::parse().args)
}
