//! The `beco` command-line program; see `beco --help` and the README.

mod cli;

fn main() -> std::process::ExitCode {
    restore_default_sigpipe();
    cli::main()
}

/// Lets `beco ... | head` end quietly, as command-line tools do: Rust ignores SIGPIPE,
/// which turns a closed pipe into a panic in `print!`; the default action ends the
/// process instead.
fn restore_default_sigpipe() {
    #[cfg(unix)]
    // SAFETY: called once at start-up, before any thread exists; it only resets the
    // disposition of SIGPIPE to its default.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}
