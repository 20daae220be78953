//! `recorder record --ipc-prefix P -o run.mcap [--ftle]` / `recorder recover FILE`.
use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    match recorder::cli::run(recorder::cli::Cli::parse()) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("recorder: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
