//! `muster bench confidence`: what a model's confidence costs. Per setting (the paper's
//! 3 tasks × 3 species × 3 traits, and a fleet of 10 tasks × 50 species × 40 traits), the
//! time to compute the intervals of one published model from B bootstrap replicates, and
//! the time per demonstration of the bootstrap's accumulation beside the point model's.

use anyhow::Result;
use muster::infer::confidence::Bootstrap;
use muster::infer::{Accumulator, Method, WeightParams};
use muster::Demonstration;
use nalgebra::DMatrix;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::time::Instant;

/// `n` random demonstrations of `m` tasks, `s` species and `u` traits.
fn demos(n: usize, (m, s, u): (usize, usize, usize), seed: u64) -> Vec<Demonstration> {
    let mut rng = StdRng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let q = DMatrix::from_fn(s, u, |_, _| rng.random_range(0.5..10.0));
            let x = DMatrix::from_fn(m, s, |_, _| rng.random_range(0..3u32));
            Demonstration::new(q, x, None).expect("valid demonstration")
        })
        .collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Print the figures of one setting.
fn setting(
    name: &str,
    shape: (usize, usize, usize),
    n: usize,
    b: usize,
    repeats: usize,
) -> Result<()> {
    let data = demos(n, shape, 7);
    let params = WeightParams::default();
    let (mut point_us, mut boot_us, mut publish_us) = (Vec::new(), Vec::new(), Vec::new());
    let mut probability = Vec::new();
    for r in 0..repeats {
        let t = Instant::now();
        let mut acc = Accumulator::new();
        for d in &data {
            acc.add(d)?;
        }
        point_us.push(t.elapsed().as_secs_f64() * 1e6 / n as f64);
        let t = Instant::now();
        let mut boot = Bootstrap::new(b, r as u64)?;
        for d in &data {
            boot.add(d)?;
        }
        boot_us.push(t.elapsed().as_secs_f64() * 1e6 / n as f64);
        let t = Instant::now();
        let iv = boot.intervals(Method::Preference, &params, 0.9)?;
        publish_us.push(t.elapsed().as_secs_f64() * 1e6);
        probability = iv.order_probability;
    }
    let (point, boot) = (median(point_us), median(boot_us));
    let (m, s, u) = shape;
    println!(
        "{name:<8} M={m} S={s} U={u}, N={n}, B={b}: {:.0} µs per published model (intervals); \
         accumulation {:.2} µs per demonstration with the bootstrap against {:.3} µs without ({:.0}x)",
        median(publish_us),
        boot,
        point,
        boot / point
    );
    let mean_p = probability.iter().sum::<f64>() / probability.len() as f64;
    println!(
        "{:<8} (mean order probability of the random demonstrations: {mean_p:.2})",
        ""
    );
    Ok(())
}

/// Run the benchmark: `demos` demonstrations per setting, `replicates` B, medians over
/// `repeats`.
pub fn run(demos: usize, replicates: usize, repeats: usize) -> Result<()> {
    anyhow::ensure!(
        demos > 0 && repeats > 0,
        "need --demos and --repeats of at least 1"
    );
    setting("paper", (3, 3, 3), demos, replicates, repeats)?;
    setting(
        "fleet",
        (10, 50, 40),
        (demos / 10).max(1),
        replicates,
        repeats,
    )
}
