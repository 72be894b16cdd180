//! `muster bench allocate --scale`, last table: two large requests at once through one
//! allocator service (its own request path, [`Allocator::serve`], with the machine's idle
//! cores), against each alone. Each request being solved holds a core and a solve takes
//! its second thread only while one is idle, so two requests on two cores run one thread
//! each: the table shows that neither overruns its limit and what each gives up.

use crate::bench_scale::{geomean, median, robots_fleet, Fleet};
use anyhow::Result;
use muster::message::allocation::AllocateRequest;
use muster::serve::Serving;
use muster_services::service::allocator::{Allocator, AllocatorConfig};
use rand::rngs::StdRng;
use rand::SeedableRng;
use std::time::Instant;

/// One request as a client sends it: the team, its target and weights, the limit.
fn request(f: &Fleet, limit_ms: u64) -> AllocateRequest {
    let mut r = AllocateRequest::for_team(&f.q, f.available.clone());
    r.y_star = Some(muster::matrix::to_rows(&f.y));
    r.weights = Some(muster::matrix::to_rows(&f.w));
    r.time_limit_ms = Some(limit_ms);
    r
}

/// Serve `req` as the service does (arrival stamped now): objective and wall time (ms).
fn serve(a: &Allocator, req: &AllocateRequest) -> Result<(f64, f64)> {
    let t = Instant::now();
    let serving = Serving {
        arrived: Some(t),
        ..Serving::default()
    };
    let reply = a.serve(req.clone(), &serving)?;
    Ok((reply.objective, t.elapsed().as_secs_f64() * 1e3))
}

/// Print the table: per individual-robot shape, `n` instances, each served alone and then
/// as two identical requests at once.
pub fn run(limit_ms: u64, n: usize) -> Result<()> {
    let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
    println!(
        "two requests at once through one allocator ({cores} cores, solve_threads 2, \
         {limit_ms} ms limit, {n} instances per row; worst reply/limit, objective geomean)"
    );
    println!(
        "{:<4} {:<6} {:<4} {:>12} {:>14} {:>12} {:>14} {:>12}",
        "M", "S", "U", "alone", "alone worst", "together", "together worst", "f together"
    );
    let allocator = Allocator::new(&AllocatorConfig::default())?;
    let worst = |v: &[f64]| v.iter().cloned().fold(0.0, f64::max) / limit_ms as f64;
    for (m, s, u) in [(10, 60, 12), (20, 200, 20), (20, 1000, 20)] {
        let mut rng = StdRng::seed_from_u64(23 + (m * s) as u64);
        let (mut alone, mut alone_ms, mut both, mut both_ms) = (vec![], vec![], vec![], vec![]);
        for _ in 0..n {
            let req = request(&robots_fleet(&mut rng, m, s, u), limit_ms);
            let (f, ms) = serve(&allocator, &req)?;
            alone.push(f);
            alone_ms.push(ms);
            let pair = std::thread::scope(|scope| {
                let other = scope.spawn(|| serve(&allocator, &req));
                let mine = serve(&allocator, &req);
                (mine, other.join().expect("request thread"))
            });
            for r in [pair.0, pair.1] {
                let (f, ms) = r?;
                both.push(f);
                both_ms.push(ms);
            }
        }
        println!(
            "{m:<4} {s:<6} {u:<4} {:>9.0} ms {:>13.3}x {:>9.0} ms {:>13.3}x {:>11.4}x",
            median(alone_ms.clone()),
            worst(&alone_ms),
            median(both_ms.clone()),
            worst(&both_ms),
            geomean(&both) / geomean(&alone),
        );
    }
    Ok(())
}
