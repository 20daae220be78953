//! `launch [SCENE.toml] [-o run.mcap]`: solver -> ftle-daemon -> recorder, one progress bar.
use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    match launch::launch(&launch::LaunchOptions::parse()) {
        Ok(summary) => {
            launch::print_summary(&summary);
            ExitCode::from(summary.exit_code)
        }
        Err(e) => {
            eprintln!("launch: error: {e}");
            match e {
                launch::LaunchError::Interrupted => ExitCode::from(launch::EXIT_INTERRUPTED),
                _ => ExitCode::FAILURE,
            }
        }
    }
}
