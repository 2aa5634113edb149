//! `lp`: thin glue from the command line to the library (see `cli`).

mod cli;

fn main() -> std::process::ExitCode {
    cli::main()
}
