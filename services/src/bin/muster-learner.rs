//! `muster-learner`: the learner service. All logic lives in `muster_services::service`; this
//! binary parses flags and runs it until SIGINT/SIGTERM.

use clap::Parser;

/// The muster learner: subscribes to demonstration batches on `muster/<fleet>/demos`,
/// learns the expert's trait weights live and publishes versioned weight updates on
/// `muster/<fleet>/weights`; answers `muster/<fleet>/model`.
#[derive(Parser)]
#[command(name = "muster-learner", version)]
struct Cli {
    #[command(flatten)]
    args: muster_services::service::cli::LearnerArgs,
}

fn main() -> anyhow::Result<()> {
    muster_services::service::cli::init_logging();
    let cli = Cli::parse();
    muster_services::service::cli::learner_main(&cli.args)?;
    Ok(())
}
