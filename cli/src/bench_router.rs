//! `muster bench router`: what the secure router topology costs per allocation round trip.
//!
//! Two runs of the same thing: a zenoh router (a session in router mode, in this process,
//! with the shipped profile: what zenohd runs), one allocator process as its client, and
//! a client in this process sending paper-size requests (target and weights in the
//! request, so no learner is needed) back to back. First over plain TCP
//! (configs/zenoh/router.json5, router-service.json5), then over the secure profiles
//! (configs/zenoh/secure/router/: mutual TLS, user/password, access control on the
//! router) with certificates made by `muster certs` in a temporary directory. Prints the
//! median and p99 round trip and the round trip minus the solve time for each, and their
//! ratio.

use anyhow::{bail, Context, Result};
use muster::message::allocation::{AllocateReply, AllocateRequest};
use muster_services::client::Client;
use muster_services::transport::net::ZenohConfig;
use nalgebra::DMatrix;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use zenoh::Wait;

struct Proc(Child);
impl Drop for Proc {
    fn drop(&mut self) {
        // SAFETY: kill(2) on our own child's pid.
        unsafe {
            libc::kill(self.0.id() as i32, libc::SIGTERM);
        }
        let _ = self.0.wait();
    }
}

fn request() -> AllocateRequest {
    let q = DMatrix::from_row_slice(3, 3, &[10.0, 5.0, 20.0, 5.0, 20.0, 10.0, 20.0, 10.0, 5.0]);
    AllocateRequest {
        y_star: Some(vec![vec![100.0, 120.0, 90.0]; 3]),
        weights: Some(vec![vec![1.0, 0.5, 0.2]; 3]),
        ..AllocateRequest::for_team(&q, vec![15, 15, 15])
    }
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * p).round() as usize]
}

/// One topology: returns (median round trip, median round trip minus solve), µs.
fn measure(
    name: &str,
    scheme: &str,
    profiles: (&str, &str, Option<&str>),
    iters: usize,
    workdir: &Path,
) -> Result<(f64, f64)> {
    let (router_cfg, allocator_cfg, client_cfg) = profiles;
    let endpoint = format!(
        "{scheme}/127.0.0.1:{}",
        muster_services::transport::net::free_port()?
    );
    let rc = ZenohConfig {
        config: Some(workdir.join(router_cfg)),
        listen: vec![endpoint.clone()],
        ..Default::default()
    }
    .config()
    .map_err(|e| anyhow::anyhow!("{router_cfg}: {e}"))?;
    let router = zenoh::open(rc)
        .wait()
        .map_err(|e| anyhow::anyhow!("router: {e}"))?;
    let fleet = format!("bench-router-{}-{scheme}", std::process::id());
    let _allocator = Proc(
        Command::new(std::env::current_exe()?)
            .current_dir(workdir)
            .args([
                "serve",
                "allocator",
                "--fleet",
                &fleet,
                "--no-ipc",
                "-c",
                allocator_cfg,
            ])
            .args(["-e", &endpoint])
            .env("MUSTER_LOG", "warn")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .spawn()?,
    );
    let z = match client_cfg {
        Some(c) => ZenohConfig {
            config: Some(workdir.join(c)),
            connect: vec![endpoint.clone()],
            ..Default::default()
        },
        None => ZenohConfig {
            connect: vec![endpoint.clone()],
            mode: Some("client".into()),
            no_multicast_scouting: true,
            ..Default::default()
        },
    };
    let client = Client::connect(&z, &fleet)?;
    let req = request();
    let t0 = Instant::now();
    while client.allocate(&req, Duration::from_millis(500)).is_err() {
        if t0.elapsed() > Duration::from_secs(30) {
            bail!("{name}: the allocator never answered through the router");
        }
    }
    for _ in 0..50 {
        client.allocate(&req, Duration::from_secs(5))?;
    }
    let (mut rtt, mut bare) = (Vec::with_capacity(iters), Vec::with_capacity(iters));
    for _ in 0..iters {
        let t = Instant::now();
        let r: AllocateReply = client.allocate(&req, Duration::from_secs(5))?;
        let us = t.elapsed().as_secs_f64() * 1e6;
        rtt.push(us);
        bare.push(us - r.solve_micros as f64);
    }
    let (m, p99) = (percentile(&mut rtt, 0.5), percentile(&mut rtt, 0.99));
    let (bm, bp99) = (percentile(&mut bare, 0.5), percentile(&mut bare, 0.99));
    println!(
        "{name:<44} round trip median {m:>7.0} µs  p99 {p99:>7.0} µs   minus solve median {bm:>7.0} µs  p99 {bp99:>7.0} µs"
    );
    let _ = router.close().wait();
    Ok((m, bm))
}

pub fn run(iters: usize) -> Result<()> {
    let configs = std::fs::canonicalize("configs")
        .context("run from the repository root: configs/ holds the router profiles")?;
    let dir = tempfile::tempdir()?;
    muster_services::certs::issue(&muster_services::certs::Plan::new(dir.path().join("certs")))?;
    // The profiles' paths (certs/..., configs/...) are relative to the working directory.
    std::os::unix::fs::symlink(&configs, dir.path().join("configs"))?;
    let prev = std::env::current_dir()?;
    std::env::set_current_dir(dir.path())?;
    let result = (|| {
        println!(
            "allocation round trips through a zenoh router on loopback, {iters} requests (paper size)"
        );
        let tcp = measure(
            "plain TCP (configs/zenoh/router*.json5)",
            "tcp",
            (
                "configs/zenoh/router.json5",
                "configs/zenoh/router-service.json5",
                None,
            ),
            iters,
            dir.path(),
        )?;
        let tls = measure(
            "mutual TLS + password + ACL (secure/router/)",
            "tls",
            (
                "configs/zenoh/secure/router/router.json5",
                "configs/zenoh/secure/router/allocator.json5",
                Some("configs/zenoh/secure/router/client.json5"),
            ),
            iters,
            dir.path(),
        )?;
        println!(
            "secure / plain: round trip {:.2}x, minus solve {:.2}x (+{:.0} µs)",
            tls.0 / tcp.0,
            tls.1 / tcp.1,
            tls.1 - tcp.1
        );
        Ok(())
    })();
    std::env::set_current_dir(prev)?;
    result
}
