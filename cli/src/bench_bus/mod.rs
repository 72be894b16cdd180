//! `muster bench bus`: allocation round trips over zenoh and iceoryx2 next to the bare
//! transports (an echo server with the same waiting strategy), learner ingest from
//! iceoryx2, demonstration-to-weights latency, and the services' peak memory.
//!
//! The submodules by job: [`service`] starts the service processes, [`echo`] is the
//! bare-transport server, [`round_trip`] times the round trips, [`allocator`] the
//! allocator's own view and work, [`weights`] the weight updates, [`ingest`] the
//! learner's ingest, [`report`] prints; [`soak()`] is `muster bench soak`.

mod allocator;
mod echo;
mod ingest;
mod report;
mod round_trip;
mod service;
mod soak;
mod weights;

pub use echo::echo_server;
pub use service::{spawn_service, spawn_service_env};
pub use soak::soak;

use anyhow::{bail, Result};
use muster::message::allocation::AllocateRequest;
use muster::message::bus::{self, Encoding, Kind};
use muster_paper::sim::{Expert, Scenario};
use muster_services::client::Client;
use muster_services::transport::ipc::IpcClient;
use muster_services::transport::net::{free_endpoint, ZenohConfig};
use report::{Figures, Say};
use round_trip::RoundTrips;
use service::{peak_rss_kb, spawn, Proc};
use std::time::{Duration, Instant};

/// `muster bench bus`: `iters` round trips of each kind, `ingest_batches` batches of
/// 1,000 demonstrations per ingest run, the services busy-polling when `busy`; the lines
/// for people on stdout, or on stderr with the JSON document of every figure on stdout
/// when `json`.
pub fn run(iters: usize, ingest_batches: usize, busy: bool, json: bool) -> Result<()> {
    let say = Say { json };
    let bench = Bench::start(busy)?;
    let req = &bench.req;
    let frame = bus::encode(Kind::AllocateRequest, req, Encoding::Bincode);
    // What `IpcClient::allocate` sends over iceoryx2: the fixed-layout request.
    let layout_frame = muster::message::layout::allocate::encode_request(req)?;
    say.line(format_args!(
        "request frame {} bytes (bincode, zenoh), {} bytes (fixed layout, iceoryx2), {} round trips each; same host, 2 cores",
        frame.len(),
        layout_frame.len(),
        iters
    ));
    let trips = RoundTrips {
        client: &bench.client,
        echo: &bench.echo,
        local: &bench.local,
        local_echo: &bench.local_echo,
        req,
        frame: &frame,
        layout_frame: &layout_frame,
    };
    let round_trips = trips.compare(iters, busy, say)?;

    // The allocator's own view, from its status reports: a block of requests (below, and
    // weight updates further on) alone in one reporting window.
    let windows = allocator::StatusWindows::subscribe(&bench.client)?;
    let inside = allocator::service_view(&windows, &bench.local, req, iters, say)?;
    let served_overhead =
        allocator::in_process_overhead(&bench.client, &frame, &layout_frame, iters, say)?;

    let one: Vec<_> = bench
        .expert
        .demonstrations(10, 7)
        .collect::<muster::Result<_>>()?;
    let demos_to_weights = weights::demos_to_weights(&bench.local, &bench.client, &one, say)?;
    let publish_to_apply = weights::publish_to_apply(&windows, &bench.local, &one, say)?;

    let ingest = ingest::measure(
        &bench.local,
        &bench.client,
        bench.learner.id(),
        ingest_batches,
        say,
    )?;
    let rss_end = bench.peak_rss();
    let rss_start = bench.rss_start;
    say.line(format_args!(
        "peak RSS (VmHWM): learner {:?} -> {:?} KB, allocator {:?} -> {:?} KB",
        rss_start.0, rss_end.0, rss_start.1, rss_end.1
    ));
    if json {
        let figures = Figures {
            iters,
            ingest_batches,
            round_trips,
            inside,
            served_overhead,
            demos_to_weights,
            publish_to_apply,
            ingest,
            rss_end,
        };
        println!("{}", figures.json());
    }
    Ok(())
}

/// The bench's fleet, up and serving the model: a learner, an allocator and an echo
/// server as processes of their own, this process's clients of them, and the request
/// the round trips send. Dropped, the clients go first, then the processes.
struct Bench {
    /// The request every allocation of the bench sends.
    req: AllocateRequest,
    /// The simulated expert whose demonstrations the learner gets.
    expert: Expert,
    /// The echo server over iceoryx2.
    local_echo: IpcClient,
    /// The allocator (and the learner's weights) over iceoryx2.
    local: IpcClient,
    /// The echo server's fleet over zenoh.
    echo: Client,
    /// The fleet over zenoh.
    client: Client,
    /// The learner's and the allocator's peak RSS (KB) once the learner answered.
    rss_start: (Option<u64>, Option<u64>),
    /// The echo server's process.
    _echo_server: Proc,
    /// The allocator's process.
    allocator: Proc,
    /// The learner's process.
    learner: Proc,
}

impl Bench {
    /// Starts the three services (busy-polling when `busy`), connects to them over zenoh
    /// and iceoryx2, gives the learner 200 demonstrations and waits until the allocator
    /// serves the model they made.
    fn start(busy: bool) -> Result<Self> {
        let fleet = format!("bench-{}", std::process::id());
        let echo_fleet = format!("{fleet}-echo");
        let (l_at, a_at, e_at) = (free_endpoint()?, free_endpoint()?, free_endpoint()?);
        let busy_flag: &[&str] = if busy { &["--busy-poll"] } else { &[] };
        let spawn_role = |head: &[&str], rest: &[&str]| spawn(&[head, busy_flag, rest].concat());
        // The transport's figures: the learner keeps no bootstrap, whose replicates
        // cost about 5 µs per paper-size demonstration (`bench confidence`).
        let learner = spawn_role(
            &["serve", "learner", "--no-multicast-scouting"],
            &[
                "--fleet",
                &fleet,
                "-l",
                &l_at,
                "--confidence-replicates",
                "0",
            ],
        )?;
        let allocator = spawn_role(
            &["serve", "allocator", "--no-multicast-scouting"],
            &["--fleet", &fleet, "-e", &l_at, "-l", &a_at],
        )?;
        let echo_server = spawn_role(
            &["bench", "echo-server"],
            &["--fleet", &echo_fleet, "--listen", &e_at],
        )?;
        let z = ZenohConfig::loopback(vec![], vec![l_at.clone(), a_at.clone(), e_at.clone()]);
        let client = Client::connect(&z, &fleet)?;
        let echo = Client::connect(&z, &echo_fleet)?;
        client.wait_for_learner(Duration::from_secs(20))?;
        let rss_start = (peak_rss_kb(learner.id()), peak_rss_kb(allocator.id()));
        let expert = Expert::paper(&Scenario::Unique)?;
        let demos: Vec<_> = expert
            .demonstrations(200, 1)
            .collect::<muster::Result<_>>()?;
        let ack = client.submit_demos(&demos, None, None, Duration::from_secs(10))?;
        let local = IpcClient::connect(&fleet)?;
        let local_echo = IpcClient::connect(&echo_fleet)?;
        wait_on_ipc(&local, &local_echo)?;
        let mut rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(3);
        let req = AllocateRequest::for_team(
            &expert.setup.draw_team(&mut rng),
            expert.setup.available.clone(),
        );
        wait_for_model(&client, &req, ack.version)?;
        Ok(Self {
            req,
            expert,
            local_echo,
            local,
            echo,
            client,
            rss_start,
            _echo_server: echo_server,
            allocator,
            learner,
        })
    }

    /// The learner's and the allocator's peak RSS (KB) now.
    fn peak_rss(&self) -> (Option<u64>, Option<u64>) {
        (
            peak_rss_kb(self.learner.id()),
            peak_rss_kb(self.allocator.id()),
        )
    }
}

/// Waits (20 s at most) until the allocator and the echo server answer on iceoryx2.
fn wait_on_ipc(local: &IpcClient, local_echo: &IpcClient) -> Result<()> {
    let t0 = Instant::now();
    while !local.has_allocator() || !local_echo.has_allocator() {
        if t0.elapsed() > Duration::from_secs(20) {
            bail!("the allocator or echo server did not come up on iceoryx2");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    Ok(())
}

/// Waits (20 s at most) until the allocator serves `req` with model `version` or later.
fn wait_for_model(client: &Client, req: &AllocateRequest, version: u64) -> Result<()> {
    let t0 = Instant::now();
    while client.allocate(req, Duration::from_secs(5))?.model_version < Some(version) {
        if t0.elapsed() > Duration::from_secs(20) {
            bail!("the allocator never got the model");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok(())
}
