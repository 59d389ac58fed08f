//! The `roadtwin` command: maps [`cli::run`] to an exit code and prints the error chain.

mod cli;

use std::process::ExitCode;

fn main() -> ExitCode {
    // Warnings by default; RUST_LOG=debug (or roadtwin=trace, ...) for more.
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        .init();
    match cli::run() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
