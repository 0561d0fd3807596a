//! `fitroom-consumer`: the consumer process on its own (`fitroom consumer` runs the same code).

fn main() -> std::process::ExitCode {
    fitroom_consumer::ipc::main()
}
