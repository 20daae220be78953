//! `study [--quick] [-o DIR]`: the accuracy study (see `study --help`).
use clap::Parser;

fn main() -> std::process::ExitCode {
    match sph_study::main_with(sph_study::Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
