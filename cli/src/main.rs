//! `muster`: learn an expert's trait preferences from demonstrations and allocate teams.

mod allocate;
mod bench;
mod bench_bus;
mod bench_concurrent;
mod bench_confidence;
mod bench_inverse;
mod bench_ros2;
mod bench_router;
mod bench_scale;
mod certs;
mod experiment;
mod feed;
mod health;
mod learn;
mod ros2;
mod simulate;
mod suggest;
mod up;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Learn which traits an expert cares about from task-allocation demonstrations, and
/// allocate heterogeneous teams the way that expert would.
#[derive(Parser)]
#[command(name = "muster", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Learn a model (target Ŷ* and trait weights W) from demonstrations in JSON Lines.
    Learn(learn::Args),
    /// Allocate teams to tasks with a learned model (or a given target and weights).
    Allocate(allocate::Args),
    /// Rank candidate teams by how much the expert's demonstration of each would tell
    /// the learner (the disagreement of the bootstrap's models).
    Suggest(suggest::Args),
    /// The whole system on this host: learner and allocator processes, simulated
    /// demonstrations streaming in, weights converging, new teams allocated.
    Up(up::Args),
    /// Run one service (the same code as the muster-learner / muster-allocator binaries).
    #[command(subcommand)]
    Serve(Serve),
    /// Stream simulated demonstrations to a fleet's learner, acknowledged and retried.
    Feed(feed::Args),
    /// A live web page of a fleet (weights, their history, services, traffic), served on
    /// 127.0.0.1; read-only.
    Dashboard(muster_cli::args::DashboardArgs),
    /// Offer a fleet to a ROS 2 graph: allocation and acknowledged submission as ROS 2
    /// services, demonstrations, the model and status reports as topics (DDS, no ROS
    /// installation needed; docs/ros2.md).
    Ros2(ros2::Args),
    /// Check that a zenoh router, learner or allocator is up (exit status 0 if so).
    Health(health::Args),
    /// Make the fleet's certificates (a CA, a key and certificate per identity) for the
    /// secure zenoh profiles, without OpenSSL.
    Certs(certs::Args),
    /// Write demonstrations of the paper's simulated expert (JSON Lines).
    Simulate(simulate::Args),
    /// Reproduce the paper's studies, writing report.md, results.json and plots.
    #[command(subcommand)]
    Experiment(experiment::Experiment),
    /// Measure throughput of the library's hot paths and print the figures.
    #[command(subcommand)]
    Bench(bench::Bench),
}

#[derive(Subcommand)]
enum Serve {
    /// The learner service.
    Learner(muster_cli::args::LearnerArgs),
    /// The allocator service.
    Allocator(muster_cli::args::AllocatorArgs),
    /// A zenoh router (zenoh's router runtime, as zenohd runs it, without plugins) with a
    /// configuration of configs/zenoh/, e.g. `-c configs/zenoh/router.json5`.
    Router(muster_cli::args::RouterArgs),
}

fn main() -> ExitCode {
    muster_cli::process::init_logging(muster_cli::process::DEFAULT_LOG);
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Learn(a) => learn::run(a),
        Command::Allocate(a) => allocate::run(a),
        Command::Suggest(a) => suggest::run(a),
        Command::Experiment(e) => experiment::run(e),
        Command::Simulate(a) => simulate::run(a),
        Command::Up(a) => up::run(a),
        Command::Serve(Serve::Learner(a)) => {
            muster_cli::process::serve_learner(&a).map_err(Into::into)
        }
        Command::Serve(Serve::Allocator(a)) => {
            muster_cli::process::serve_allocator(&a).map_err(Into::into)
        }
        Command::Serve(Serve::Router(a)) => {
            muster_cli::process::serve_router(&a).map_err(Into::into)
        }
        Command::Bench(b) => bench::run(b),
        Command::Feed(a) => feed::run(a),
        Command::Dashboard(a) => muster_cli::process::stop_flag()
            .and_then(|stop| muster_dashboard::run(&a.to_config(), stop))
            .map_err(Into::into),
        Command::Ros2(a) => ros2::run(a),
        Command::Health(a) => health::run(a),
        Command::Certs(a) => certs::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("muster: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
