//! `fitroom-producer`: the producer process on its own (`fitroom producer` runs the same code).

fn main() -> std::process::ExitCode {
    fitroom_transport::cli::process_main(
        "fitroom-producer",
        fitroom::nodes::producer::main,
        fitroom::nodes::producer::report,
    )
}
