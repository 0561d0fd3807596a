//! `fitroom-processor`: the processor process on its own (`fitroom processor` runs the same code).

fn main() -> std::process::ExitCode {
    fitroom_processor::ipc::main()
}
