//! `muster bench allocate --scale`: how the allocator's answer holds up as the fleet grows,
//! under a time limit.
//!
//! For M = 20 tasks and U = 60 traits, S = 50 … 1000 species, with a_s drawn from 1..=30
//! and with a_s = 1 (individual robots), each row prints over its instances: the time to
//! the first team (problem set-up and the greedy construction's first pass, which run
//! whatever the limit), the wall time of
//! the whole allocation as a service runs it (checks, set-up, solve), its ratio to the
//! limit, the relative gap `(f − bound)/f` at the reply, and the peak resident memory of
//! the process during the row (VmHWM, reset before each row). Then the gap at the limit
//! for the large-fleet setting M = 10, S = 50, U = 40, a_s in 1..=20. Then the
//! individual-robot table (a_s = 1, every robot its own species) on reachable targets (a
//! random assignment's aggregation, ±10 % per cell), M = 5 … 20 and S = 30 … 1000: per row
//! the gap at the limit and at the long limit, and how far the team at the limit is from
//! the best team known (the better of both runs). Every solve uses `--threads` threads.
//! Then the deterministic mode's table: work units per second at the robot table's
//! shapes, and whether a metered solve repeats its team; last, two large requests at once
//! through one allocator service ([`crate::bench_concurrent`]).

use anyhow::Result;
use muster::allocate::{
    allocate_team, round, Allocation, AllocationOptions, Deadline, Problem, Team,
};
use nalgebra::DMatrix;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::time::{Duration, Instant};

/// One random fleet: S species of U traits in [0, 10), a_s in 1..=a_max, M tasks whose
/// targets a split of about half to all of the fleet reaches, weights in [0.1, 1).
pub struct Fleet {
    pub q: DMatrix<f64>,
    pub available: Vec<u32>,
    pub y: DMatrix<f64>,
    pub w: DMatrix<f64>,
}

pub fn fleet(rng: &mut StdRng, m: usize, s: usize, u: usize, a_max: u32) -> Fleet {
    let available: Vec<u32> = (0..s).map(|_| rng.random_range(1..=a_max)).collect();
    let q = DMatrix::from_fn(s, u, |_, _| rng.random_range(0.0..10.0));
    let y = DMatrix::from_fn(m, u, |_, j| {
        let col: f64 = (0..s).map(|i| available[i] as f64 * q[(i, j)]).sum();
        col / m as f64 * rng.random_range(0.5..1.0)
    });
    Fleet {
        q,
        available,
        y,
        w: DMatrix::from_fn(m, u, |_, _| rng.random_range(0.1..1.0)),
    }
}

/// Peak resident memory of this process since the last reset, in MiB (Linux; `None`
/// elsewhere).
fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// Reset the peak (writing 5 to clear_refs resets VmHWM to the current RSS).
fn reset_peak_rss() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

/// The geometric mean (1 for none). Objectives differ by instance; their geometric mean
/// compares runs of the same instances (the same seeds) under other settings.
pub fn geomean(v: &[f64]) -> f64 {
    (v.iter().map(|x| x.max(1e-300).ln()).sum::<f64>() / v.len().max(1) as f64).exp()
}

pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// What `--scale` measures.
pub struct Settings {
    /// Instances per row of the growth table and of the large fleet.
    pub instances: usize,
    /// The time limit, ms.
    pub limit_ms: u64,
    /// Species of the growth table's rows.
    pub species: Vec<usize>,
    /// Tasks of the growth table.
    pub tasks: usize,
    /// Traits of the growth table.
    pub traits: usize,
    /// Instances per row of the individual-robot table (0: none).
    pub robots: usize,
    /// The individual-robot table's long limit, ms.
    pub long_ms: u64,
    /// Threads per solve.
    pub threads: usize,
    /// With the large-neighbourhood search.
    pub neighbourhoods: bool,
}

struct Row {
    first_ms: Vec<f64>,
    reply_ms: Vec<f64>,
    gap: Vec<f64>,
}

/// One allocation as a service runs it: its objective, lower bound and wall time (ms).
fn allocate_timed(f: &Fleet, limit: Duration, how: (usize, bool)) -> Result<(f64, f64, f64)> {
    let mut opts = AllocationOptions::new().time_limit(limit).threads(how.0);
    opts.neighbourhoods = how.1;
    let (a, ms) = allocate_as_served(f, opts)?;
    Ok((a.objective, a.lower_bound, ms))
}

/// Allocate `f` under `opts` as a service does, the clock started before the set-up: the
/// allocation and its wall time (ms).
fn allocate_as_served(f: &Fleet, opts: AllocationOptions) -> Result<(Allocation, f64)> {
    let t = Instant::now();
    let team = Team::new(f.q.clone(), f.available.clone())?;
    let a = allocate_team(&team, &f.y, &f.w, &opts.started(t))?;
    Ok((a, t.elapsed().as_secs_f64() * 1e3))
}

fn relative_gap(f: f64, lb: f64) -> f64 {
    (f - lb) / f.abs().max(1e-12)
}

fn run_row(
    shape: (usize, usize, usize),
    a_max: u32,
    n: usize,
    limit: Duration,
    how: (usize, bool),
) -> Result<Row> {
    let (m, s, u) = shape;
    let mut rng = StdRng::seed_from_u64(7 + s as u64 + a_max as u64);
    let mut row = Row {
        first_ms: Vec::new(),
        reply_ms: Vec::new(),
        gap: Vec::new(),
    };
    for _ in 0..n {
        let f = fleet(&mut rng, m, s, u, a_max);
        // Time to the first team a solve has to return: set-up and the greedy
        // construction's first pass (what runs whatever the time).
        let t = Instant::now();
        let p = Problem::builder(&f.q, &f.y, &f.w)
            .available(f.available.clone())
            .build()?;
        round::construct(&p, &Deadline::after(Duration::ZERO))?;
        row.first_ms.push(t.elapsed().as_secs_f64() * 1e3);
        drop(p);
        let (obj, lb, ms) = allocate_timed(&f, limit, how)?;
        row.reply_ms.push(ms);
        row.gap.push(relative_gap(obj, lb));
    }
    Ok(row)
}

/// Individual robots (a_s = 1) of U traits in [0, 10), and M tasks whose targets a random
/// assignment reaches (each robot on a random task with probability 0.8), ±10 % per cell.
pub fn robots_fleet(rng: &mut StdRng, m: usize, s: usize, u: usize) -> Fleet {
    let q = DMatrix::from_fn(s, u, |_, _| rng.random_range(0.0..10.0));
    let mut y = DMatrix::zeros(m, u);
    for i in 0..s {
        if rng.random_bool(0.8) {
            let task = rng.random_range(0..m);
            for j in 0..u {
                y[(task, j)] += q[(i, j)];
            }
        }
    }
    y.apply(|v| *v *= rng.random_range(0.9..1.1));
    Fleet {
        q,
        available: vec![1; s],
        y,
        w: DMatrix::from_fn(m, u, |_, _| rng.random_range(0.1..1.0)),
    }
}

/// Print the individual-robot table.
fn robots(cfg: &Settings) -> Result<()> {
    let (limit, long) = (
        Duration::from_millis(cfg.limit_ms),
        Duration::from_millis(cfg.long_ms),
    );
    println!(
        "individual robots (a_s = 1, reachable targets), {} ms and {} ms limits, {} threads \
         ({} instances per row; medians, worst)",
        cfg.limit_ms, cfg.long_ms, cfg.threads, cfg.robots
    );
    println!(
        "{:<4} {:<6} {:<4} {:>9} {:>13} {:>10} {:>11} {:>16} {:>12} {:>12} {:>12}",
        "M",
        "S",
        "U",
        "reply",
        "worst/limit",
        "gap",
        "gap long",
        "team vs best",
        "worst",
        "f (geomean)",
        "f long"
    );
    for (m, s, u) in [(5, 30, 8), (10, 60, 12), (20, 200, 20), (20, 1000, 20)] {
        let mut rng = StdRng::seed_from_u64(11 + (m * s) as u64);
        let (mut reply, mut gap, mut gap_long, mut behind) = (vec![], vec![], vec![], vec![]);
        let (mut f_at, mut f_long) = (vec![], vec![]);
        for _ in 0..cfg.robots {
            let f = robots_fleet(&mut rng, m, s, u);
            let how = (cfg.threads, cfg.neighbourhoods);
            let (f1, lb1, ms) = allocate_timed(&f, limit, how)?;
            let (f2, lb2, _) = allocate_timed(&f, long, how)?;
            reply.push(ms);
            gap.push(relative_gap(f1, lb1));
            gap_long.push(relative_gap(f2, lb2));
            f_at.push(f1);
            f_long.push(f2);
            let best = f1.min(f2);
            behind.push((f1 - best) / best.max(1e-12));
        }
        let worst = |v: &[f64]| v.iter().cloned().fold(0.0, f64::max);
        println!(
            "{m:<4} {s:<6} {u:<4} {:>6.0} ms {:>12.3}x {:>9.2}% {:>10.2}% {:>15.2}% {:>11.2}% \
             {:>12.4e} {:>12.4e}",
            median(reply.clone()),
            worst(&reply) / cfg.limit_ms as f64,
            100.0 * median(gap),
            100.0 * median(gap_long),
            100.0 * median(behind.clone()),
            100.0 * worst(&behind),
            geomean(&f_at),
            geomean(&f_long),
        );
    }
    Ok(())
}

/// One metered allocation (the deterministic mode) within `limit` and `work` units: its
/// objective, the units spent, whether the limit cut it, and its wall time (ms).
fn allocate_metered(f: &Fleet, limit: Duration, work: u64) -> Result<(f64, u64, bool, f64)> {
    let opts = AllocationOptions::new().time_limit(limit).work_limit(work);
    let (a, ms) = allocate_as_served(f, opts)?;
    Ok((a.objective, a.work.unwrap_or(0), a.timed_out, ms))
}

/// Print the deterministic mode's table: per individual-robot shape (first instance of
/// the robot table), the rate of a metered solve of 10⁶ units (units per second of its
/// wall time), then a solve given the units that rate spends in the limit, run twice
/// under a limit ten times longer (so that the work ends it): its wall time, whether the
/// second run repeats the first's objective, and its objective against the timed
/// solve's at the limit on one thread.
fn work_rate(cfg: &Settings) -> Result<()> {
    let limit = Duration::from_millis(cfg.limit_ms);
    println!(
        "deterministic mode (work units instead of time, one thread), {} ms limit",
        cfg.limit_ms
    );
    println!(
        "{:<4} {:<6} {:<4} {:>10} {:>14} {:>12} {:>10} {:>16}",
        "M", "S", "U", "units/s", "units (limit)", "metered run", "repeats", "f metered/timed"
    );
    for (m, s, u) in [(5, 30, 8), (10, 60, 12), (20, 200, 20), (20, 1000, 20)] {
        let mut rng = StdRng::seed_from_u64(11 + (m * s) as u64);
        let f = robots_fleet(&mut rng, m, s, u);
        let (_, spent, _, ms) = allocate_metered(&f, 10 * limit, 1_000_000)?;
        let rate = spent as f64 / (ms / 1e3);
        let budget = ((rate * limit.as_secs_f64()) as u64).max(1);
        let (f1, _, cut1, run_ms) = allocate_metered(&f, 10 * limit, budget)?;
        let (f2, _, cut2, _) = allocate_metered(&f, 10 * limit, budget)?;
        let (timed, _, _) = allocate_timed(&f, limit, (1, cfg.neighbourhoods))?;
        let repeats = if cut1 || cut2 {
            "timed out"
        } else if f1 == f2 {
            "yes"
        } else {
            "NO"
        };
        println!(
            "{m:<4} {s:<6} {u:<4} {rate:>10.3e} {budget:>14} {run_ms:>9.0} ms {repeats:>10} \
             {:>16.4}",
            f1 / timed.max(1e-300),
        );
    }
    Ok(())
}

/// Print the growth table, the large-fleet gap and the individual-robot table.
pub fn run(cfg: &Settings) -> Result<()> {
    let (instances, limit_ms, threads) = (cfg.instances, cfg.limit_ms, cfg.threads);
    let how = (threads, cfg.neighbourhoods);
    if instances == 0 {
        robots(cfg)?;
        work_rate(cfg)?;
        return crate::bench_concurrent::run(cfg.limit_ms, cfg.robots);
    }
    let (m, u) = (cfg.tasks, cfg.traits);
    let limit = Duration::from_millis(limit_ms);
    println!(
        "growth under a {limit_ms} ms limit, M={m} U={u}, {threads} threads, neighbourhood \
         search {} ({instances} instances per row; medians, worst reply/limit)",
        if cfg.neighbourhoods { "on" } else { "off" }
    );
    println!(
        "{:<6} {:<8} {:>12} {:>11} {:>13} {:>10} {:>10} {:>10}",
        "S", "a_s", "first team", "reply", "worst/limit", "gap", "worst gap", "peak RSS"
    );
    for a_max in [30u32, 1] {
        for &s in &cfg.species {
            reset_peak_rss();
            let r = run_row((m, s, u), a_max, instances, limit, how)?;
            let worst = r.reply_ms.iter().cloned().fold(0.0, f64::max);
            let worst_gap = r.gap.iter().cloned().fold(0.0, f64::max);
            let a = if a_max == 1 {
                "1".to_string()
            } else {
                format!("1..{a_max}")
            };
            println!(
                "{s:<6} {a:<8} {:>9.2} ms {:>8.0} ms {:>12.3}x {:>9.2}% {:>9.2}% {:>6.0} MiB",
                median(r.first_ms),
                median(r.reply_ms),
                worst / limit_ms as f64,
                100.0 * median(r.gap.clone()),
                100.0 * worst_gap,
                peak_rss_mib().unwrap_or(f64::NAN),
            );
        }
    }
    let r = run_row((10, 50, 40), 20, instances.max(5), limit, how)?;
    let worst_gap = r.gap.iter().cloned().fold(0.0, f64::max);
    println!(
        "large fleet M=10 S=50 U=40 a_s 1..20: gap at the limit median {:.2}%  worst {:.2}%  \
         reply median {:.0} ms ({} instances)",
        100.0 * median(r.gap.clone()),
        100.0 * worst_gap,
        median(r.reply_ms),
        r.gap.len()
    );
    if cfg.robots > 0 {
        robots(cfg)?;
        work_rate(cfg)?;
        crate::bench_concurrent::run(cfg.limit_ms, cfg.robots)?;
    }
    Ok(())
}
