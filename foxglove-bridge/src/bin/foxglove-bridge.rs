//! `foxglove-bridge --ipc-prefix P [--port 8766] [--backlog 8]`.
use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    match foxglove_bridge::run(&foxglove_bridge::BridgeOptions::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("foxglove-bridge: error: {e}");
            ExitCode::FAILURE
        }
    }
}
