//! `synthetic-solver --ipc-prefix P --ipc-subscribers N [--frames F …]`: a stand-in
//! for `solver` that publishes an analytic strain flow through `ShmFrameSink`.
use clap::Parser;
use std::process::ExitCode;

#[derive(Parser)]
struct Cli {
    #[arg(long)]
    ipc_prefix: String,
    #[arg(long, default_value_t = 1)]
    ipc_subscribers: usize,
    #[arg(long, default_value_t = 1)]
    run_id: u64,
    #[command(flatten)]
    params: sph_lcs_tests::synthetic::SyntheticParams,
}

fn main() -> ExitCode {
    let c = Cli::parse();
    let opts = sph_wire::PublishOptions {
        prefix: c.ipc_prefix,
        expected_subscribers: c.ipc_subscribers,
        run_id: c.run_id,
        scene_hash: 0,
        ready_timeout: std::time::Duration::from_secs(60),
    };
    match sph_lcs_tests::synthetic::run(&opts, &c.params) {
        Ok(n) => {
            eprintln!("synthetic-solver: sent {n} frames");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("synthetic-solver: error: {e}");
            ExitCode::FAILURE
        }
    }
}
