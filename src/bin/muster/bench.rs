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
}

pub fn run(b: Bench) -> Result<()> {
    match b {
        Bench::Infer {
            demos,
            file_demos,
            repeats,
        } => infer(demos, file_demos, repeats),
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
