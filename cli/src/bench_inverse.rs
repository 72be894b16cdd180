//! `muster bench inverse`: what learning by inverse optimisation costs, next to the CV
//! formulas: batch and online, paper-size demonstrations and FIFA line-ups, and the
//! online learner's sustained rate on the bus.

use anyhow::{Context, Result};
use muster::infer::inverse::{self, BatchConfig, Constraints, Online, OnlineConfig};
use muster::infer::{Accumulator, Method, WeightParams};
use muster::Demonstration;
use muster_paper::sim::{Expert, Scenario};
use std::path::Path;
use std::time::{Duration, Instant};

/// The CV formulas' cost on `demos`: median seconds over 5 repeats of accumulating and
/// computing the weights.
fn formulas(demos: &[Demonstration]) -> Result<f64> {
    let mut t = Vec::new();
    for _ in 0..5 {
        let s = Instant::now();
        let mut acc = Accumulator::new();
        acc.add_batch(demos)?;
        let st = acc.statistics().context("no demonstrations")?;
        std::hint::black_box(st.weights(Method::Preference, &WeightParams::default()));
        t.push(s.elapsed().as_secs_f64());
    }
    t.sort_by(|a, b| a.total_cmp(b));
    Ok(t[2])
}

fn report(
    name: &str,
    demos: &[Demonstration],
    c: &Constraints,
    passes: usize,
    batch: usize,
) -> Result<()> {
    let n = demos.len();
    let cv = formulas(demos)?;
    let cfg = BatchConfig {
        constraints: c.clone(),
        max_passes: passes,
        batch,
        ..BatchConfig::default()
    };
    let fit = inverse::fit(demos, &cfg)?;
    let online_cfg = OnlineConfig {
        constraints: c.clone(),
        ..OnlineConfig::default()
    };
    let t = Instant::now();
    Online::one_pass(demos, 100, online_cfg)?;
    let online_s = t.elapsed().as_secs_f64();
    println!(
        "{name:<28} N={n:<6} formulas {:>9.3} ms | batch {:>8.2} s, {:>8} oracle calls ({:.1} µs each), {:>3} passes, loss {:.2e} -> {:.2e} (bound {:.2e}) | online {:>7.3} s, {n} calls, {:>8.0} demos/s",
        cv * 1e3,
        fit.seconds,
        fit.oracle_calls,
        fit.seconds / fit.oracle_calls.max(1) as f64 * 1e6,
        fit.passes,
        fit.history.first().copied().unwrap_or(fit.loss),
        fit.loss,
        fit.loss_bound,
        online_s,
        n as f64 / online_s,
    );
    Ok(())
}

/// FIFA line-ups of fold 0's training players.
fn fifa_demos(path: &Path, n: usize) -> Result<Vec<Demonstration>> {
    use muster_paper::experiment::fifa as study;
    use muster_paper::fifa::{self, Dataset};
    use rand::SeedableRng;
    let ds = Dataset::load(path).with_context(|| format!("loading {}", path.display()))?;
    let folds = ds.nationality_folds(4, 20);
    let train: Vec<usize> = folds[1..].iter().flatten().copied().collect();
    let parts = ds.partition_by_position(&train);
    let mut rng = rand::rngs::StdRng::seed_from_u64(20);
    (0..n)
        .map(|_| {
            let l = fifa::sample_lineup_from_partition(&parts, &mut rng)
                .context("too few training players")?;
            Ok(study::lineup_demo(&ds, &l)?)
        })
        .collect()
}

/// The online learner's sustained rate on the bus: a learner process with the inverse
/// model kind, acknowledged batches of `batch` paper-size demonstrations over zenoh.
fn bus(demos: usize, batch: usize) -> Result<()> {
    use muster_services::client::Client;
    use muster_services::transport::net::ZenohConfig;
    let fleet = format!("bench-inverse-{}", std::process::id());
    let at = muster_services::transport::net::free_endpoint()?;
    let _learner = crate::bench_bus::spawn_service(&[
        "serve",
        "learner",
        "--no-multicast-scouting",
        "--no-ipc",
        "--model-kind",
        "inverse",
        "--fleet",
        &fleet,
        "-l",
        &at,
    ])?;
    let client = Client::connect(&ZenohConfig::loopback(vec![], vec![at.clone()]), &fleet)?;
    client.wait_for_learner(Duration::from_secs(20))?;
    let all: Vec<Demonstration> = Expert::paper(&Scenario::Unique)?
        .demonstrations(demos + 100, 5)
        .collect::<muster::Result<_>>()?;
    // The warm-up (100 demonstrations and its batch fit) first, not timed.
    let t = Instant::now();
    client.submit_demos(&all[..100], None, None, Duration::from_secs(60))?;
    let warm = t.elapsed().as_secs_f64();
    let t = Instant::now();
    for chunk in all[100..].chunks(batch) {
        client.submit_demos(chunk, None, None, Duration::from_secs(60))?;
    }
    let secs = t.elapsed().as_secs_f64();
    let model = client.model(Duration::from_secs(5))?;
    println!(
        "bus: learner (model kind {}) warm-up of 100 in {warm:.2} s, then {demos} demonstrations in batches of {batch} acknowledged in {secs:.2} s = {:.0} demos/s sustained",
        model.kind(),
        demos as f64 / secs
    );
    Ok(())
}

pub fn run(
    sizes: &[usize],
    passes: usize,
    batch: usize,
    fifa: &Path,
    fifa_lineups: usize,
    bus_demos: usize,
) -> Result<()> {
    println!("inverse optimisation vs the CV formulas (batch: ≤{passes} passes, {} per step; online: one pass, scaling from the first 100)", if batch == 0 { "all".to_string() } else { batch.to_string() });
    for &n in sizes {
        let demos: Vec<Demonstration> = Expert::paper(&Scenario::Unique)?
            .demonstrations(n, 1)
            .collect::<muster::Result<_>>()?;
        report(
            "paper size, unique",
            &demos,
            &Constraints::default(),
            passes,
            batch,
        )?;
    }
    if fifa_lineups > 0 {
        if fifa.exists() {
            let demos = fifa_demos(fifa, fifa_lineups)?;
            let c = muster_paper::experiment::fifa::lineup_constraints();
            report("FIFA fold 0 line-ups", &demos, &c, passes.min(40), 100)?;
        } else {
            println!("FIFA: {} not found, skipped", fifa.display());
        }
    }
    if bus_demos > 0 {
        bus(bus_demos, 100)?;
    }
    Ok(())
}
