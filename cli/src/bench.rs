//! `muster bench`: throughput figures of the hot paths, printed as medians over repeats.

use anyhow::Result;
use muster::{Accumulator, Demonstration};
use nalgebra::DMatrix;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::io::Write;
use std::time::Instant;

#[derive(clap::Subcommand)]
pub enum Bench {
    /// Ingest throughput of the streaming accumulator (in memory) and of `muster learn`
    /// end to end from a JSON Lines file, for paper-size (3×3×3) demonstrations.
    Infer {
        /// Demonstrations held in memory for the in-memory measurement.
        #[arg(long, default_value_t = 1_000_000)]
        demos: usize,
        /// Demonstrations written to the file for the end-to-end measurement.
        #[arg(long, default_value_t = 200_000)]
        file_demos: usize,
        /// Repeats; the median is reported.
        #[arg(long, default_value_t = 7)]
        repeats: usize,
    },
    /// Solve times of the allocator: (a) the paper's setting, (b) a FIFA-like line-up,
    /// (c) a large fleet (M=10, S=50, U=40, a_s in 1..=20), each under the squared and the
    /// task-norm objective, and growth with S and U (squared).
    Allocate {
        /// Instances per setting.
        #[arg(long, default_value_t = 200)]
        instances: usize,
        /// Instances of the large fleet (with `--scale`: per row of the growth table; 0
        /// skips it and the large fleet, for the individual-robot table alone).
        #[arg(long, default_value_t = 10)]
        large: usize,
        /// Time limit per solve, ms.
        #[arg(long, default_value_t = 1000)]
        time_limit_ms: u64,
        /// Instead: the growth table at fleet scale (M=20, U=60, S = 50 … 1000, a_s in
        /// 1..=30 and a_s = 1) and the large fleet's gap at the limit, with `--large`
        /// instances per row.
        #[arg(long)]
        scale: bool,
        /// The species counts of the growth table.
        #[arg(long, value_delimiter = ',', default_value = "50,100,200,400,1000")]
        species: Vec<usize>,
        /// Tasks M of the growth table.
        #[arg(long, default_value_t = 20)]
        tasks: usize,
        /// Traits U of the growth table.
        #[arg(long, default_value_t = 60)]
        traits: usize,
        /// Instances per row of the individual-robot table (`--scale`; 0 skips it).
        #[arg(long, default_value_t = 3)]
        robots: usize,
        /// The long limit of the individual-robot table, ms: the gap given this much, and
        /// the best team known (the better of both runs).
        #[arg(long, default_value_t = 10_000)]
        long_ms: u64,
        /// Threads per solve (`--scale`): 2 runs the neighbourhood search beside the bound.
        #[arg(long, default_value_t = 2)]
        threads: usize,
        /// Without the large-neighbourhood search (`--scale`): what the solver did before it.
        #[arg(long)]
        no_neighbourhoods: bool,
    },
    /// Allocation round trips through a zenoh router: plain TCP against the secure router
    /// profiles (mutual TLS, password, access control). Run from the repository root.
    Router {
        /// Round trips per measurement.
        #[arg(long, default_value_t = 1000)]
        iters: usize,
    },
    /// Allocation round trips from a stock rclpy client through `muster ros2` (paper and
    /// FIFA sizes), next to the direct Python bus client, and the node's own time per call.
    Ros2 {
        /// The environment file that ros2/scripts/rclpy-env.sh VENV writes (VENV/ros2.env).
        #[arg(long, env = "MUSTER_ROS2_ENV")]
        env: std::path::PathBuf,
        /// A Python with muster's bus client (`pip install "./python[bus]"`), for the
        /// direct comparison.
        #[arg(long, env = "PYTHON")]
        python_bus: Option<String>,
        /// Timed calls per size and client.
        #[arg(long, default_value_t = 500)]
        iters: usize,
    },
    /// Round trips over zenoh and iceoryx2 next to the bare transports, learner ingest
    /// from iceoryx2, demonstration-to-weights latency, services' peak memory.
    Bus {
        /// Round trips per measurement.
        #[arg(long, default_value_t = 1000)]
        iters: usize,
        /// Batches of 1,000 demonstrations for the ingest measurement.
        #[arg(long, default_value_t = 200)]
        ingest_batches: usize,
        /// Run the services (and the echo server) in busy-poll mode.
        #[arg(long)]
        busy_poll: bool,
        /// Print one JSON object of the figures on stdout (the readable lines go to
        /// stderr).
        #[arg(long)]
        json: bool,
    },
    /// A bounded soak on loopback: concurrent zenoh clients request allocations for a
    /// fixed time while demonstrations stream in; requests, errors, latency, memory.
    Soak {
        /// Duration, seconds.
        #[arg(long, default_value_t = 20)]
        seconds: u64,
        /// Concurrent clients.
        #[arg(long, default_value_t = 4)]
        clients: usize,
    },
    /// Learning by inverse optimisation next to the CV formulas: time and oracle calls of
    /// the batch and online learners for paper-size demonstrations and FIFA line-ups, and
    /// the online learner's sustained rate on the bus (a learner process, zenoh loopback).
    Inverse {
        /// Numbers of paper-size demonstrations (comma separated).
        #[arg(long, value_delimiter = ',', default_value = "100,1000,10000")]
        sizes: Vec<usize>,
        /// Cap on the batch learner's passes.
        #[arg(long, default_value_t = 150)]
        passes: usize,
        /// Demonstrations per batch step (0: one full step per pass).
        #[arg(long, default_value_t = 0)]
        batch: usize,
        /// FIFA 20 players file.
        #[arg(long, default_value = "../shared/data/fifa20/players_20.csv")]
        fifa: std::path::PathBuf,
        /// FIFA training line-ups (0 skips FIFA).
        #[arg(long, default_value_t = 1000)]
        fifa_lineups: usize,
        /// Demonstrations streamed to a learner process for the bus rate (0 skips it).
        #[arg(long, default_value_t = 2000)]
        bus_demos: usize,
    },
    /// What a model's confidence costs: the intervals of one published model from B
    /// bootstrap replicates, and the bootstrap's accumulation per demonstration beside the
    /// point model's, at the paper's size (3×3×3) and a fleet's (M=10, S=50, U=40).
    Confidence {
        /// Paper-size demonstrations (the fleet gets a tenth as many).
        #[arg(long, default_value_t = 2000)]
        demos: usize,
        /// Bootstrap replicates B.
        #[arg(long, default_value_t = 200)]
        replicates: usize,
        /// Repeats; the median is reported.
        #[arg(long, default_value_t = 5)]
        repeats: usize,
    },
    /// (internal) The echo server of `bench bus`.
    #[command(hide = true)]
    EchoServer {
        #[arg(long)]
        fleet: String,
        #[arg(long)]
        listen: String,
        #[arg(long)]
        busy_poll: bool,
    },
}

pub fn run(b: Bench) -> Result<()> {
    match b {
        Bench::Infer {
            demos,
            file_demos,
            repeats,
        } => infer(demos, file_demos, repeats),
        Bench::Allocate {
            large,
            time_limit_ms,
            scale: true,
            species,
            tasks,
            traits,
            robots,
            long_ms,
            threads,
            no_neighbourhoods,
            ..
        } => crate::bench_scale::run(&crate::bench_scale::Settings {
            instances: large,
            limit_ms: time_limit_ms,
            species,
            tasks,
            traits,
            robots,
            long_ms,
            threads,
            neighbourhoods: !no_neighbourhoods,
        }),
        Bench::Allocate {
            instances,
            large,
            time_limit_ms,
            scale: false,
            ..
        } => allocate(instances, large, time_limit_ms),
        Bench::Router { iters } => crate::bench_router::run(iters),
        Bench::Confidence {
            demos,
            replicates,
            repeats,
        } => crate::bench_confidence::run(demos, replicates, repeats),
        Bench::Ros2 {
            env,
            python_bus,
            iters,
        } => crate::bench_ros2::run(crate::bench_ros2::Args {
            env,
            python_bus,
            iters,
        }),
        Bench::Bus {
            iters,
            ingest_batches,
            busy_poll,
            json,
        } => crate::bench_bus::run(iters, ingest_batches, busy_poll, json),
        Bench::Inverse {
            sizes,
            passes,
            batch,
            fifa,
            fifa_lineups,
            bus_demos,
        } => crate::bench_inverse::run(&sizes, passes, batch, &fifa, fifa_lineups, bus_demos),
        Bench::Soak { seconds, clients } => crate::bench_bus::soak(seconds, clients),
        Bench::EchoServer {
            fleet,
            listen,
            busy_poll,
        } => crate::bench_bus::echo_server(&fleet, &listen, busy_poll),
    }
}

fn paper_size_demos(n: usize, seed: u64) -> Vec<Demonstration> {
    let mut rng = StdRng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let q = DMatrix::from_fn(3, 3, |_, _| rng.random_range(0.0..25.0));
            let x = DMatrix::from_fn(3, 3, |_, _| rng.random_range(0..6u32));
            Demonstration::new(q, x, None).expect("valid")
        })
        .collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn infer(n: usize, file_n: usize, repeats: usize) -> Result<()> {
    let repeats = repeats.max(1);
    let demos = paper_size_demos(n, 1);
    let mut rates = Vec::new();
    for _ in 0..repeats {
        let mut acc = Accumulator::new();
        let t = Instant::now();
        for batch in demos.chunks(1000) {
            acc.add_batch(batch)?;
        }
        let secs = t.elapsed().as_secs_f64();
        std::hint::black_box(acc.statistics());
        rates.push(n as f64 / secs);
    }
    let batches: Vec<muster::demo::Batch> = demos
        .chunks(1000)
        .map(|c| {
            let mut b = muster::demo::Batch::new(3, 3);
            c.iter().for_each(|d| b.push(d).expect("same shape"));
            b
        })
        .collect();
    let mut flat_rates = Vec::new();
    for _ in 0..repeats {
        let mut acc = Accumulator::new();
        let t = Instant::now();
        for b in &batches {
            acc.add_flat(b)?;
        }
        let secs = t.elapsed().as_secs_f64();
        std::hint::black_box(acc.statistics());
        flat_rates.push(n as f64 / secs);
    }
    println!(
        "infer/flat        {n} demos in flat batches of 1000 via add_flat(): median {:.2} M demos/s",
        median(flat_rates) / 1e6
    );
    // The same batches as fixed-layout frames (muster::message::layout), 8-byte aligned as in a
    // shared-memory sample: checked whole and read in place, then accumulated.
    let frames: Vec<Vec<u64>> = batches
        .iter()
        .map(|b| {
            let bytes = muster::message::layout::encode_demo_batch(
                muster::message::layout::Origin::default(),
                b,
            );
            let mut words = vec![0u64; bytes.len().div_ceil(8)];
            bytemuck::cast_slice_mut::<u64, u8>(&mut words)[..bytes.len()].copy_from_slice(&bytes);
            words
        })
        .collect();
    let lens: Vec<usize> = batches
        .iter()
        .map(muster::message::layout::demo_batch_len)
        .collect();
    let mut view_rates = Vec::new();
    for _ in 0..repeats {
        let mut acc = Accumulator::new();
        let t = Instant::now();
        for (f, &len) in frames.iter().zip(&lens) {
            let bytes: &[u8] = &bytemuck::cast_slice::<u64, u8>(f)[..len];
            let view = muster::message::layout::BatchView::parse(bytes)?;
            debug_assert!(view.in_place());
            acc.add_view(&view)?;
        }
        let secs = t.elapsed().as_secs_f64();
        std::hint::black_box(acc.statistics());
        view_rates.push(n as f64 / secs);
    }
    println!(
        "infer/layout      {n} demos in fixed-layout frames of 1000, checked and read in place (add_view): median {:.2} M demos/s",
        median(view_rates) / 1e6
    );
    let hot = &demos[..demos.len().min(4096)];
    let mut hot_rates = Vec::new();
    for _ in 0..repeats {
        let mut acc = Accumulator::new();
        let t = Instant::now();
        for _ in 0..(n / hot.len()).max(1) {
            for d in hot {
                acc.add(d)?;
            }
        }
        let secs = t.elapsed().as_secs_f64();
        std::hint::black_box(acc.statistics());
        hot_rates.push(((n / hot.len()).max(1) * hot.len()) as f64 / secs);
    }
    println!(
        "infer/one-by-one  {} demos cycled through add(): median {:.2} M demos/s",
        hot.len(),
        median(hot_rates) / 1e6
    );
    println!(
        "infer/batched     {n} demos in batches of 1000 via add_batch(): median {:.2} M demos/s (min {:.2}, max {:.2}) over {repeats} runs",
        median(rates.clone()) / 1e6,
        rates.iter().cloned().fold(f64::INFINITY, f64::min) / 1e6,
        rates.iter().cloned().fold(0.0, f64::max) / 1e6
    );

    let dir = tempfile::tempdir()?;
    let path = dir.path().join("demos.jsonl");
    {
        let mut f = std::io::BufWriter::new(std::fs::File::create(&path)?);
        for d in paper_size_demos(file_n, 2) {
            serde_json::to_writer(&mut f, &d)?;
            f.write_all(b"\n")?;
        }
    }
    let bytes = std::fs::metadata(&path)?.len();
    let mut rates = Vec::new();
    let mut parse_rates = Vec::new();
    for _ in 0..repeats.min(5) {
        // Parsing alone, to show the end-to-end path is parsing-bound.
        let t = Instant::now();
        let f = std::io::BufReader::with_capacity(1 << 20, std::fs::File::open(&path)?);
        let mut count = 0usize;
        for item in muster::demo::JsonLines::new(f) {
            std::hint::black_box(item?);
            count += 1;
        }
        parse_rates.push(count as f64 / t.elapsed().as_secs_f64());

        let t = Instant::now();
        let f = std::io::BufReader::with_capacity(1 << 20, std::fs::File::open(&path)?);
        let mut acc = Accumulator::new();
        for item in muster::demo::JsonLines::new(f) {
            acc.add(&item?.1)?;
        }
        std::hint::black_box(acc.statistics());
        rates.push(file_n as f64 / t.elapsed().as_secs_f64());
    }
    let (r, p) = (median(rates), median(parse_rates));
    println!(
        "infer/from-file   {file_n} demos ({:.1} MB): median {:.3} M demos/s end to end, {:.3} M demos/s parse only ({:.0}% of time parsing)",
        bytes as f64 / 1e6,
        r / 1e6,
        p / 1e6,
        100.0 * r / p
    );
    Ok(())
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i]
}

struct Setting {
    q: DMatrix<f64>,
    available: Vec<u32>,
    assign_all: bool,
    task_size: Option<Vec<(u32, u32)>>,
    y: DMatrix<f64>,
    w: DMatrix<f64>,
}

fn paper_setting(rng: &mut StdRng) -> Setting {
    let mu = [[10.0, 5.0, 20.0], [5.0, 20.0, 10.0], [20.0, 10.0, 5.0]];
    let q = DMatrix::from_fn(3, 3, |s, u| mu[s][u] * rng.random_range(0.8..1.2));
    Setting {
        q,
        available: vec![15; 3],
        assign_all: false,
        task_size: None,
        y: DMatrix::from_fn(3, 3, |_, _| rng.random_range(60.0..160.0)),
        w: DMatrix::from_fn(3, 3, |_, _| rng.random_range(0.1..1.0)),
    }
}

fn fifa_setting(rng: &mut StdRng) -> Setting {
    let sizes = [1u32, 4, 4, 2];
    Setting {
        q: DMatrix::from_fn(11, 37, |_, _| rng.random_range(0.0..1.0)),
        available: vec![1; 11],
        assign_all: true,
        task_size: Some(sizes.iter().map(|&s| (s, s)).collect()),
        y: DMatrix::from_fn(4, 37, |m, _| sizes[m] as f64 * rng.random_range(0.3..0.7)),
        w: DMatrix::from_fn(4, 37, |_, _| rng.random_range(0.1..1.0)),
    }
}

fn fleet_setting(rng: &mut StdRng, m: usize, s: usize, u: usize) -> Setting {
    let f = crate::bench_scale::fleet(rng, m, s, u, 20);
    Setting {
        q: f.q,
        available: f.available,
        assign_all: false,
        task_size: None,
        y: f.y,
        w: f.w,
    }
}

fn run_setting(
    name: &str,
    n: usize,
    opts: &muster::allocate::Options,
    make: impl FnMut(&mut StdRng) -> Setting,
) -> Result<()> {
    run_objective(name, n, opts, muster::allocate::Objective::Squared, make)
}

/// One setting under one objective: solve times (problem construction excluded).
fn run_objective(
    name: &str,
    n: usize,
    opts: &muster::allocate::Options,
    objective: muster::allocate::Objective,
    mut make: impl FnMut(&mut StdRng) -> Setting,
) -> Result<()> {
    let mut rng = StdRng::seed_from_u64(42);
    let mut times = Vec::new();
    let (mut optimal, mut worst_gap, mut nodes) = (0usize, 0.0f64, Vec::new());
    for _ in 0..n {
        let st = make(&mut rng);
        let mut b = muster::allocate::Problem::builder(&st.q, &st.y, &st.w)
            .available(st.available)
            .assign_all(st.assign_all);
        if let Some(ts) = st.task_size {
            b = b.task_size(ts);
        }
        let (sol, ms) = match objective {
            muster::allocate::Objective::Squared => {
                let p = b.build()?;
                let t = Instant::now();
                let sol = muster::allocate::solve(&p, opts)?;
                (sol, t.elapsed().as_secs_f64() * 1e3)
            }
            _ => {
                let p = b.build_task_norms()?;
                let t = Instant::now();
                let sol = muster::allocate::norms::solve(&p, opts)?;
                (sol, t.elapsed().as_secs_f64() * 1e3)
            }
        };
        times.push(ms);
        optimal += sol.optimal as usize;
        nodes.push(sol.nodes as f64);
        let gap = (sol.objective - sol.lower_bound) / sol.objective.abs().max(1e-12);
        worst_gap = worst_gap.max(gap);
    }
    times.sort_by(|a, b| a.total_cmp(b));
    nodes.sort_by(|a, b| a.total_cmp(b));
    println!(
        "{name:<34} n={n:<4} median {:>9.3} ms  p99 {:>9.3} ms  optimal {optimal}/{n}  worst gap {worst_gap:.2e}  median nodes {}",
        median(times.clone()),
        percentile(&times, 0.99),
        median(nodes)
    );
    Ok(())
}

fn allocate(n: usize, large: usize, time_limit_ms: u64) -> Result<()> {
    let exact = muster::allocate::Options {
        time_limit: std::time::Duration::from_millis(time_limit_ms),
        ..Default::default()
    };
    let fast = muster::allocate::Options {
        exact: false,
        ..exact.clone()
    };
    run_setting("(a) paper 3x3x3, a=15, exact", n, &exact, paper_setting)?;
    run_setting("(a) paper 3x3x3, a=15, fast", n, &fast, paper_setting)?;
    run_setting("(b) FIFA-like 4x11x37, exact", n, &exact, fifa_setting)?;
    run_setting("(b) FIFA-like 4x11x37, fast", n, &fast, fifa_setting)?;
    let norms = muster::allocate::Objective::TaskNorms;
    run_objective(
        "(a) paper, task_norms, exact",
        n,
        &exact,
        norms,
        paper_setting,
    )?;
    run_objective(
        "(a) paper, task_norms, fast",
        n,
        &fast,
        norms,
        paper_setting,
    )?;
    run_objective(
        "(b) FIFA-like, task_norms, exact",
        n,
        &exact,
        norms,
        fifa_setting,
    )?;
    run_objective(
        "(b) FIFA-like, task_norms, fast",
        n,
        &fast,
        norms,
        fifa_setting,
    )?;
    run_objective("(c) fleet, task_norms, exact", large, &exact, norms, |r| {
        fleet_setting(r, 10, 50, 40)
    })?;
    run_objective("(c) fleet, task_norms, fast", large, &fast, norms, |r| {
        fleet_setting(r, 10, 50, 40)
    })?;
    run_setting("(c) fleet M=10 S=50 U=40, exact", large, &exact, |r| {
        fleet_setting(r, 10, 50, 40)
    })?;
    run_setting("(c) fleet M=10 S=50 U=40, fast", large, &fast, |r| {
        fleet_setting(r, 10, 50, 40)
    })?;
    for s in [5, 10, 20, 40] {
        run_setting(
            &format!("growth M=5 S={s} U=10, exact"),
            large,
            &exact,
            |r| fleet_setting(r, 5, s, 10),
        )?;
    }
    for u in [5, 10, 20, 40] {
        run_setting(
            &format!("growth M=5 S=10 U={u}, exact"),
            large,
            &exact,
            |r| fleet_setting(r, 5, 10, u),
        )?;
    }
    Ok(())
}
