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
//! for the large-fleet setting M = 10, S = 50, U = 40, a_s in 1..=20.

use anyhow::Result;
use muster::allocate::{allocate_team, round, AllocationOptions, Deadline, Problem, Team};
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

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

struct Row {
    first_ms: Vec<f64>,
    reply_ms: Vec<f64>,
    gap: Vec<f64>,
}

fn run_row(m: usize, s: usize, u: usize, a_max: u32, n: usize, limit: Duration) -> Result<Row> {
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
        // The whole allocation, as a service runs it.
        let t = Instant::now();
        let team = Team::new(f.q, f.available)?;
        let a = allocate_team(
            &team,
            &f.y,
            &f.w,
            &AllocationOptions::new().time_limit(limit).started(t),
        )?;
        row.reply_ms.push(t.elapsed().as_secs_f64() * 1e3);
        row.gap
            .push((a.objective - a.lower_bound) / a.objective.abs().max(1e-12));
    }
    Ok(row)
}

/// Print the growth table and the large-fleet gap.
pub fn run(instances: usize, limit_ms: u64, species: &[usize], m: usize, u: usize) -> Result<()> {
    let limit = Duration::from_millis(limit_ms);
    println!(
        "growth under a {limit_ms} ms limit, M={m} U={u} ({instances} instances per row; medians, \
         worst reply/limit)"
    );
    println!(
        "{:<6} {:<8} {:>12} {:>11} {:>13} {:>10} {:>10} {:>10}",
        "S", "a_s", "first team", "reply", "worst/limit", "gap", "worst gap", "peak RSS"
    );
    for a_max in [30u32, 1] {
        for &s in species {
            reset_peak_rss();
            let r = run_row(m, s, u, a_max, instances, limit)?;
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
    let r = run_row(10, 50, 40, 20, instances.max(5), limit)?;
    let worst_gap = r.gap.iter().cloned().fold(0.0, f64::max);
    println!(
        "large fleet M=10 S=50 U=40 a_s 1..20: gap at the limit median {:.2}%  worst {:.2}%  \
         reply median {:.0} ms ({} instances)",
        100.0 * median(r.gap.clone()),
        100.0 * worst_gap,
        median(r.reply_ms),
        r.gap.len()
    );
    Ok(())
}
