//! `fitroom-consumer`: the consumer process on its own (`fitroom consumer` runs the same code).

fn main() -> std::process::ExitCode {
    fitroom_transport::cli::process_main(
        "fitroom-consumer",
        fitroom::nodes::consumer::main,
        fitroom::nodes::consumer::report,
    )
}
