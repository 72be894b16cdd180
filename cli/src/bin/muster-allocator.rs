//! `muster-allocator`: the allocator service. All logic lives in `muster_services::service`;
//! this binary parses flags and runs it until SIGINT/SIGTERM.

use clap::Parser;
use muster_cli::{args::AllocatorArgs, process};

/// The muster allocator: follows weight updates on `muster/<fleet>/weights` and answers
/// allocation requests on `muster/<fleet>/allocate` with the latest model.
#[derive(Parser)]
#[command(name = "muster-allocator", version)]
struct Cli {
    #[command(flatten)]
    args: AllocatorArgs,
}

fn main() -> anyhow::Result<()> {
    process::init_logging(process::SERVICE_LOG);
    let cli = Cli::parse();
    process::serve_allocator(&cli.args)?;
    Ok(())
}
