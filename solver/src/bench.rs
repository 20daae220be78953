//! `solver bench`: particle-steps per second on the standard cases.

use clap::Args;

/// Options of `solver bench`.
#[derive(Debug, Args, Clone)]
pub struct BenchArgs {
    /// Only the smallest sizes.
    #[arg(long)]
    pub quick: bool,
}

/// Run the benchmark table.
pub fn run(_args: &BenchArgs) -> anyhow::Result<()> {
    anyhow::bail!("solver bench: not built yet")
}
