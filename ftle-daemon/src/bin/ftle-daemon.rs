//! `ftle-daemon --ipc-prefix P [--forward-lag L] [--backward-window W]`.
use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    match ftle_daemon::daemon::run_cli(ftle_daemon::daemon::Cli::parse()) {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            eprintln!("ftle-daemon: error: {:#}", anyhow::Error::from(e));
            ExitCode::FAILURE
        }
    }
}
