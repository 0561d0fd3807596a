//! `fitroom-producer`: the producer process on its own (`fitroom producer` runs the same code).

fn main() -> std::process::ExitCode {
    fitroom_producer::ipc::main()
}
