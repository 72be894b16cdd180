//! `muster-learner`: the learner service. All logic lives in `muster_services::service`;
//! this binary parses flags and runs it until SIGINT/SIGTERM.

use clap::Parser;
use muster_cli::{args::LearnerArgs, process};

/// The muster learner: subscribes to demonstration batches on `muster/<fleet>/demos`,
/// learns the expert's trait weights live and publishes versioned weight updates on
/// `muster/<fleet>/weights`; answers `muster/<fleet>/model`.
#[derive(Parser)]
#[command(name = "muster-learner", version)]
struct Cli {
    #[command(flatten)]
    args: LearnerArgs,
}

fn main() -> anyhow::Result<()> {
    process::init_logging(process::SERVICE_LOG);
    let cli = Cli::parse();
    process::serve_learner(&cli.args)?;
    Ok(())
}
