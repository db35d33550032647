//! The `beco` command-line program; see `beco --help` and the README.

mod cli;

fn main() -> std::process::ExitCode {
    cli::main()
}
