//! A served allocator stays responsive under oversized requests: requests at fleet scale
//! with a 1 s limit are answered with a feasible team and a valid bound within a generous
//! bound (5 s, for a loaded CI machine), and a small request from a second client sent
//! while both workers are busy with them is answered too. Real allocator process, real
//! zenoh sessions over loopback.

use muster::message::allocation::{AllocateReply, AllocateRequest};
use muster_services::client::Client;
use muster_services::transport::net::ZenohConfig;
use rand::{Rng, SeedableRng};
use std::time::{Duration, Instant};

use crate::services as common;
use common::Service;

/// A fleet of `s` species over `m` tasks and `u` traits, with its target and weights.
fn request(m: usize, s: usize, u: usize, seed: u64, time_limit_ms: u64) -> AllocateRequest {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let q: Vec<Vec<f64>> = (0..s)
        .map(|_| (0..u).map(|_| rng.random_range(0.0..10.0)).collect())
        .collect();
    let available: Vec<u32> = (0..s).map(|_| rng.random_range(1..=30)).collect();
    let y_star: Vec<Vec<f64>> = (0..m)
        .map(|_| {
            (0..u)
                .map(|j| {
                    let col: f64 = (0..s).map(|i| available[i] as f64 * q[i][j]).sum();
                    col / m as f64 * rng.random_range(0.5..1.0)
                })
                .collect()
        })
        .collect();
    let weights = (0..m)
        .map(|_| (0..u).map(|_| rng.random_range(0.1..1.0)).collect())
        .collect();
    AllocateRequest {
        time_limit_ms: Some(time_limit_ms),
        y_star: Some(y_star),
        weights: Some(weights),
        ..AllocateRequest::for_team(&muster::matrix::from_rows("q", &q).unwrap(), available)
    }
}

/// The reply is a team the request allows, with a bound below its objective.
fn check_feasible(req: &AllocateRequest, r: &AllocateReply) {
    for (s, &a) in req.available.iter().enumerate() {
        let used: u64 = r.x.iter().map(|row| row[s] as u64).sum();
        assert!(used <= a as u64, "species {s}: {used} > {a}");
    }
    assert!(r.lower_bound <= r.objective + 1e-9 * r.objective.abs().max(1.0));
    assert!(r.lower_bound >= 0.0);
}

#[test]
fn oversized_requests_are_answered_in_time_and_do_not_starve_a_small_one() {
    let at = common::endpoint();
    let fleet = format!("deadline-{}", std::process::id());
    let _allocator = Service::start("allocator", &fleet, &["-l", &at, "--workers", "2"]);
    let small = request(3, 4, 3, 1, 1000);
    // Connected once the allocator answers (zenoh::open returns before peers connect).
    let connect = || {
        let c = Client::connect(&ZenohConfig::loopback(vec![], vec![at.clone()]), &fleet).unwrap();
        let t = Instant::now();
        while c.allocate(&small, Duration::from_millis(500)).is_err() {
            assert!(
                t.elapsed() < Duration::from_secs(20),
                "the allocator never answered"
            );
        }
        c
    };
    let (big_client, small_client) = (connect(), connect());

    let big: Vec<AllocateRequest> = (0..2).map(|i| request(20, 400, 60, 10 + i, 1000)).collect();
    std::thread::scope(|scope| {
        let handles: Vec<_> = big
            .iter()
            .map(|req| {
                let c = &big_client;
                scope.spawn(move || {
                    let t = Instant::now();
                    let r = c.allocate(req, Duration::from_secs(60));
                    (r, t.elapsed())
                })
            })
            .collect();
        // Both workers are now busy with the large requests.
        std::thread::sleep(Duration::from_millis(200));
        let t = Instant::now();
        let r = small_client
            .allocate(&small, Duration::from_secs(30))
            .unwrap();
        let small_took = t.elapsed();
        check_feasible(&small, &r);
        assert!(
            small_took < Duration::from_secs(5),
            "the small request waited {small_took:?} behind the large ones"
        );
        for (h, req) in handles.into_iter().zip(&big) {
            let (r, took) = h.join().unwrap();
            let r = r.unwrap();
            check_feasible(req, &r);
            assert_eq!(r.x.len(), 20);
            assert!(
                took < Duration::from_secs(5),
                "a 1 s request at M=20, S=400, U=60 took {took:?}"
            );
        }
    });
}
