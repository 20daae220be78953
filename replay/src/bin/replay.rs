//! `replay info|ftle|export|png|study-windows|bench FILE …`.
use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    match sph_replay::cli::run(sph_replay::cli::Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("replay: error: {:#}", anyhow::Error::from(e));
            ExitCode::FAILURE
        }
    }
}
