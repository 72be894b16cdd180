//! Criterion benchmark of the streaming accumulator on paper-size (3×3×3) demonstrations.
//! Run: `cargo bench --bench infer`. `muster bench infer` prints the same figures as rates.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use muster::demo::Batch;
use muster::{Accumulator, Demonstration};
use nalgebra::DMatrix;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

fn demos(n: usize) -> Vec<Demonstration> {
    let mut rng = StdRng::seed_from_u64(1);
    (0..n)
        .map(|_| {
            let q = DMatrix::from_fn(3, 3, |_, _| rng.random_range(0.0..25.0));
            let x = DMatrix::from_fn(3, 3, |_, _| rng.random_range(0..6u32));
            Demonstration::new(q, x, None).unwrap()
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let ds = demos(1000);
    let mut batch = Batch::new(3, 3);
    ds.iter().for_each(|d| batch.push(d).unwrap());
    let mut g = c.benchmark_group("infer");
    g.throughput(Throughput::Elements(1000));
    g.bench_function("add_flat/1000", |b| {
        b.iter_batched_ref(
            Accumulator::new,
            |acc| acc.add_flat(&batch).unwrap(),
            BatchSize::SmallInput,
        )
    });
    g.bench_function("add/1000", |b| {
        b.iter_batched_ref(
            Accumulator::new,
            |acc| ds.iter().for_each(|d| acc.add(d).unwrap()),
            BatchSize::SmallInput,
        )
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
