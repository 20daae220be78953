//! `solver SCENE.toml`: run a δ-SPH scene (see `solver --help`).
use clap::Parser;

fn main() -> std::process::ExitCode {
    match sph_solver::cli::main_with(sph_solver::cli::Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
