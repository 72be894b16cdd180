//! `muster bench soak`: a bounded soak of the services on loopback.

use super::report::stats;
use super::service::{peak_rss_kb, rss_kb, spawn};
use anyhow::Result;
use muster::message::allocation::AllocateRequest;
use muster_paper::sim::{Expert, Scenario};
use muster_services::client::Client;
use muster_services::transport::net::{free_endpoint, ZenohConfig};
use std::time::{Duration, Instant};

/// A bounded soak on loopback: `clients` concurrent zenoh clients request allocations for
/// `seconds` while a producer submits demonstrations; prints requests served, errors,
/// latency and the services' memory at start and end.
pub fn soak(seconds: u64, clients: usize) -> Result<()> {
    let fleet = format!("soak-{}", std::process::id());
    let (l_at, a_at) = (free_endpoint()?, free_endpoint()?);
    let learner = spawn(&[
        "serve",
        "learner",
        "--no-multicast-scouting",
        "--fleet",
        &fleet,
        "-l",
        &l_at,
    ])?;
    let allocator = spawn(&[
        "serve",
        "allocator",
        "--no-multicast-scouting",
        "--fleet",
        &fleet,
        "-e",
        &l_at,
        "-l",
        &a_at,
    ])?;
    let z = ZenohConfig::loopback(vec![], vec![l_at.clone(), a_at.clone()]);
    let producer = Client::connect(&z, &fleet)?;
    producer.wait_for_learner(Duration::from_secs(20))?;
    let expert = Expert::paper(&Scenario::Unique)?;
    let warm: Vec<_> = expert
        .demonstrations(100, 1)
        .collect::<muster::Result<_>>()?;
    producer.submit_demos(&warm, Some("soak"), Some(0), Duration::from_secs(10))?;
    std::thread::sleep(Duration::from_millis(500));
    let start_rss = (rss_kb(learner.id()), rss_kb(allocator.id()));
    let deadline = Instant::now() + Duration::from_secs(seconds);
    let (lat, errors, demos) = std::thread::scope(|scope| -> Result<(Vec<f64>, u64, u64)> {
        let handles: Vec<_> = (0..clients)
            .map(|c| {
                let (z, fleet, expert) = (z.clone(), fleet.clone(), expert.clone());
                scope.spawn(move || allocate_until(&z, &fleet, &expert, c as u64, deadline))
            })
            .collect();
        let prod = scope.spawn(|| submit_until(&producer, &expert, deadline));
        let mut lat = Vec::new();
        let mut errors = 0;
        for h in handles {
            let (l, e) = h.join().expect("client thread")?;
            lat.extend(l);
            errors += e;
        }
        Ok((lat, errors, prod.join().expect("producer thread")?))
    })?;
    let end_rss = (rss_kb(learner.id()), rss_kb(allocator.id()));
    let served = lat.len();
    let (p50, p99) = stats(lat);
    println!(
        "soak {seconds} s, {clients} clients over zenoh, {demos} demonstrations submitted meanwhile"
    );
    println!(
        "requests served {served} ({:.0}/s), errors {errors}, latency p50 {p50:.0} µs p99 {p99:.0} µs",
        served as f64 / seconds as f64
    );
    println!(
        "RSS at start / end: learner {:?} / {:?} KB, allocator {:?} / {:?} KB; peak {:?}",
        start_rss.0,
        end_rss.0,
        start_rss.1,
        end_rss.1,
        (peak_rss_kb(learner.id()), peak_rss_kb(allocator.id()))
    );
    Ok(())
}

/// One soak client: a zenoh client of `fleet` allocating random teams (seeded with
/// `seed`) until `deadline`; the latencies (µs) of the allocations served, and the count
/// of errors.
fn allocate_until(
    z: &ZenohConfig,
    fleet: &str,
    expert: &Expert,
    seed: u64,
    deadline: Instant,
) -> Result<(Vec<f64>, u64)> {
    let client = Client::connect(z, fleet)?;
    let mut rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(seed);
    let (mut lat, mut errors) = (Vec::new(), 0u64);
    while Instant::now() < deadline {
        let req = AllocateRequest::for_team(&expert.setup.draw_team(&mut rng), vec![15; 3]);
        let t = Instant::now();
        match client.allocate(&req, Duration::from_secs(5)) {
            Ok(_) => lat.push(t.elapsed().as_secs_f64() * 1e6),
            Err(_) => errors += 1,
        }
    }
    Ok((lat, errors))
}

/// The soak's producer: batches of 50 demonstrations of `expert` submitted every 20 ms
/// until `deadline`; the demonstrations sent.
fn submit_until(producer: &Client, expert: &Expert, deadline: Instant) -> Result<u64> {
    let mut seq = 1u64;
    let mut sent = 0u64;
    let mut stream = expert.demonstrations(usize::MAX, 2);
    while Instant::now() < deadline {
        let batch: Vec<_> = stream.by_ref().take(50).collect::<muster::Result<_>>()?;
        producer.submit_demos(&batch, Some("soak"), Some(seq), Duration::from_secs(5))?;
        seq += 1;
        sent += batch.len() as u64;
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok(sent)
}
