//! The `fitroom` command line: the launcher of the three-process pipeline.
//!
//! - no arguments: the demo (three synthetic shoppers, their parameters beside the truth);
//! - `run`: the kiosk, supervised until SIGTERM/SIGINT;
//! - `replay DIR`: a contract-2 recording through the three processes, contract 3 out;
//! - `record ...`: a contract-2 recording of the synthetic sensor;
//! - `experiment ...`: the accuracy experiments against ground truth;
//! - `loadtest ...`: the whole pipeline under synthetic load;
//! - `status`: a running kiosk's counters, read over its shared memory;
//! - `view`: a running kiosk live in the browser (read-only);
//! - `bridge`: contract 3 on Eclipse Zenoh, for other machines (feature `bridge`);
//! - `producer` / `processor` / `consumer`: one process, as the launcher starts it (or by
//!   hand in a terminal).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand};

use crate::config::FitroomConfig;
use crate::demo;

#[derive(Parser, Debug)]
#[command(
    name = "fitroom",
    version,
    about = "Depth-sensor virtual fitting room preprocessing: sensor → processor → consumer over iceoryx2"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// More logs on stderr: the demo's and `replay`'s INFO lines (and their processes'),
    /// which they leave out by default; DEBUG for `run`, `record`, `experiment`,
    /// `loadtest`, `status` and `config`. `RUST_LOG` sets any level (`RUST_LOG=info`).
    #[arg(short, long, global = true)]
    verbose: bool,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// The demo (the default): three synthetic shoppers step in and out one after another;
    /// prints each one's parameters beside the ground truth.
    Demo(demo::DemoArgs),
    /// The kiosk: runs the three processes until SIGTERM/SIGINT, restarting any that dies.
    Run(crate::kiosk::RunArgs),
    /// Plays a contract-2 recording through the three processes (lossless) and writes the
    /// contract-3 lines.
    Replay(crate::replay::ReplayArgs),
    /// Records a contract-2 recording.
    Record(crate::record::RecordArgs),
    /// Runs ANSUR II people through the synthetic sensor and the processing library under
    /// one-factor-at-a-time conditions and writes an accuracy report (CSV, Markdown, PNG).
    Experiment(fitroom_experiment::ExperimentArgs),
    /// Drives the three real processes with the synthetic sensor's fast mode for a set
    /// duration and rate, and reports throughput, per-hop latency, CPU, RSS and shared memory.
    Loadtest(fitroom_loadtest::LoadtestArgs),
    /// A running kiosk at a glance, read over its shared memory: each process up or not,
    /// its pid and restarts, frames in/out per second, drops and rejects, the session and
    /// the last window (`--json` for scripts, `--watch`, `--prometheus ADDR`). Exits 1
    /// when no kiosk runs under the service root.
    Status(crate::status::StatusArgs),
    /// A running kiosk live in the browser, read-only: the colliders and the scaled avatar
    /// in 3-D, the window's numbers with their error bars, the processes' state. Serves
    /// `GET /`, `/window.json`, `/window.glb` and `/status.json` on `--listen` (default
    /// 127.0.0.1:8730) until SIGTERM/SIGINT.
    View(crate::view::ViewArgs),
    /// Prints the configuration as TOML: the defaults, or FILE's values once validated.
    Config {
        /// Configuration file to validate and print.
        file: Option<PathBuf>,
    },
    /// Publishes each contract-3 window of a kiosk on Eclipse Zenoh, on the key
    /// `fitroom/<kiosk-id>/simulation-parameters`, for a simulator or analytics on
    /// another machine; runs beside the kiosk until SIGTERM/SIGINT. Needs the cargo
    /// feature `bridge` (`cargo install --path . --features bridge`).
    Bridge(crate::bridge::BridgeArgs),
    /// One process of the pipeline by hand: the producer (the sensor, the synthetic
    /// sensor or a recording → frames).
    Producer(crate::nodes::producer::ProducerArgs),
    /// One process of the pipeline by hand: the processor (frames → per-frame
    /// measurements: Alg. 1, Alg. 2, Table 1).
    Processor(crate::nodes::processor::ProcessorArgs),
    /// One process of the pipeline by hand: the consumer (measurements → one-second
    /// windows → contract-3 parameters for the simulator).
    Consumer(crate::nodes::consumer::ConsumerArgs),
}

/// Parses the command line and runs the chosen command.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    // The kiosk and its processes carry on through stray signals (README, Kiosk).
    if matches!(
        cli.command,
        Some(Command::Run(_) | Command::Producer(_) | Command::Processor(_) | Command::Consumer(_))
    ) {
        fitroom_transport::cli::ignore_stray_signals();
    }
    if matches!(
        cli.command,
        Some(
            Command::Producer(_)
                | Command::Processor(_)
                | Command::Consumer(_)
                | Command::Bridge(_)
        )
    ) {
        fitroom_transport::cli::defer_termination();
    }
    // The demo is for a person reading its table: warnings and errors only, unless asked.
    let level = match &cli.command {
        None | Some(Command::Demo(_) | Command::Replay(_)) => {
            if cli.verbose {
                "info"
            } else {
                "warn"
            }
        }
        Some(Command::Producer(a)) => a.common.log_level.as_str(),
        Some(Command::Processor(a)) => a.common.log_level.as_str(),
        Some(Command::Consumer(a)) => a.common.log_level.as_str(),
        // Its output is the view; the transport's own notices only when they matter.
        Some(Command::Status(_)) if !cli.verbose => "warn",
        _ if cli.verbose => "debug",
        _ => "info",
    };
    fitroom_transport::cli::init_logging(level);
    // Each process logs its own failure under its own target.
    let report: fn(&anyhow::Error) = match &cli.command {
        Some(Command::Producer(_)) => crate::nodes::producer::report,
        Some(Command::Processor(_)) => crate::nodes::processor::report,
        Some(Command::Consumer(_)) => crate::nodes::consumer::report,
        _ => report_launcher,
    };
    let result = match cli.command {
        None => demo::run(&demo::DemoArgs::default(), cli.verbose),
        Some(Command::Demo(args)) => demo::run(&args, cli.verbose),
        Some(Command::Run(args)) => crate::kiosk::run(&args),
        Some(Command::Replay(args)) => crate::replay::run(&args, cli.verbose),
        Some(Command::Record(args)) => crate::record::run(&args),
        Some(Command::Experiment(args)) => fitroom_experiment::run(&args),
        Some(Command::Loadtest(args)) => std::env::current_exe()
            .context("cannot find the fitroom executable to start the processes")
            .and_then(|exe| fitroom_loadtest::run(&args, &exe)),
        // Prints its own one-line message and exit code (1: no kiosk).
        Some(Command::Status(args)) => return crate::status::main(&args),
        Some(Command::View(args)) => crate::view::run(&args),
        Some(Command::Config { file }) => FitroomConfig::load(file.as_deref()).and_then(|c| {
            let text = toml::to_string_pretty(&c).context("cannot print the configuration")?;
            print!("{text}");
            Ok(())
        }),
        Some(Command::Bridge(args)) => crate::bridge::main(&args),
        Some(Command::Producer(args)) => crate::nodes::producer::main(&args),
        Some(Command::Processor(args)) => crate::nodes::processor::main(&args),
        Some(Command::Consumer(args)) => crate::nodes::consumer::main(&args),
    };
    fitroom_transport::cli::exit_code(result, report)
}

/// A failure of the launcher's own commands: one plain line for the person who typed the
/// command (no timestamp, level or module; the journal adds its own under systemd).
fn report_launcher(error: &anyhow::Error) {
    eprintln!("fitroom: {error:#}");
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use clap::CommandFactory as _;

    use super::*;

    #[test]
    fn every_subcommands_verbose_help_says_what_it_does_for_that_command() {
        let mut cli = Cli::command();
        cli.build();
        for sub in ["replay", "run", "status", "record"] {
            let help = cli
                .find_subcommand_mut(sub)
                .unwrap()
                .render_help()
                .to_string();
            assert!(
                !help.contains("The demo: its processes' logs too"),
                "{help}"
            );
            assert!(help.contains("DEBUG for `run`, `record`"), "{sub}: {help}");
        }
    }
}
