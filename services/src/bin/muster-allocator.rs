//! `muster-allocator`: the allocator service. All logic lives in `muster_services::service`; this
//! binary parses flags and runs it until SIGINT/SIGTERM.

use clap::Parser;

/// The muster allocator: follows weight updates on `muster/<fleet>/weights` and answers
/// allocation requests on `muster/<fleet>/allocate` with the latest model.
#[derive(Parser)]
#[command(name = "muster-allocator", version)]
struct Cli {
    #[command(flatten)]
    args: muster_services::service::cli::AllocatorArgs,
}

fn main() -> anyhow::Result<()> {
    muster_services::service::cli::init_logging();
    let cli = Cli::parse();
    muster_services::service::cli::allocator_main(&cli.args)?;
    Ok(())
}
