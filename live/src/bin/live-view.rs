//! `live-view --ipc-prefix P [--port N] [--status-file F] [--scene S]`: the page of a running run.
use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    match sph_live::run(&sph_live::LiveOptions::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("live-view: error: {e}");
            ExitCode::FAILURE
        }
    }
}
