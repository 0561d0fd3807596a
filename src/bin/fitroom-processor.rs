//! `fitroom-processor`: the processor process on its own (`fitroom processor` runs the same code).

fn main() -> std::process::ExitCode {
    fitroom_transport::cli::process_main(
        "fitroom-processor",
        fitroom::nodes::processor::main,
        fitroom::nodes::processor::report,
    )
}
