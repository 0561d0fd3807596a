fn main() -> std::process::ExitCode {
    fitroom::main()
}
