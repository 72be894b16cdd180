//! `muster bench bus`: allocation round trips over zenoh and iceoryx2 next to the bare
//! transports (an echo server with the same waiting strategy), learner ingest from
//! iceoryx2, demonstration-to-weights latency, and the services' peak memory.

use anyhow::{bail, Result};
use muster::protocol::{self, Encoding, Kind};
use muster::wire::AllocateRequest;
use muster_paper::sim::{Expert, Scenario};
use muster_services::client::Client;
use muster_services::transport::ipc::{self, IpcClient};
use muster_services::transport::zenoh_link::{free_endpoint, zenoh_encoding, ZenohArgs};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use zenoh::Wait;

struct Proc(Child);
impl Drop for Proc {
    fn drop(&mut self) {
        unsafe {
            libc::kill(self.0.id() as i32, libc::SIGTERM);
        }
        let t = Instant::now();
        while t.elapsed() < Duration::from_secs(5) {
            if let Ok(Some(_)) = self.0.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A service process of this binary, stopped (SIGTERM) when the handle drops.
pub fn spawn_service(args: &[&str]) -> Result<impl Drop> {
    spawn(args)
}

/// [`spawn_service`] with extra environment variables.
pub fn spawn_service_env(args: &[&str], vars: &[(&str, &str)]) -> Result<impl Drop> {
    spawn_with(args, vars)
}

fn spawn(args: &[&str]) -> Result<Proc> {
    spawn_with(args, &[])
}

fn spawn_with(args: &[&str], vars: &[(&str, &str)]) -> Result<Proc> {
    let child = Command::new(std::env::current_exe()?)
        .args(args)
        .env("MUSTER_LOG", crate::DEFAULT_LOG)
        .envs(vars.iter().copied())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .spawn()?;
    Ok(Proc(child))
}

fn peak_rss_kb(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    s.lines()
        .find(|l| l.starts_with("VmHWM:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}

fn stats(mut v: Vec<f64>) -> (f64, f64) {
    v.sort_by(|a, b| a.total_cmp(b));
    let p = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    (p(0.5), p(0.99))
}

/// Where the human-readable lines go: stdout, or stderr when stdout carries the JSON.
#[derive(Clone, Copy)]
struct Say {
    json: bool,
}

impl Say {
    fn line(&self, s: impl std::fmt::Display) {
        if self.json {
            eprintln!("{s}");
        } else {
            println!("{s}");
        }
    }

    /// The medians of the four round-trip kinds of [`RoundTrips::once`], each printed with
    /// its p99, then the two ratios of allocation to bare transport (`which` names the
    /// order they were timed in, if not blocks).
    fn round_trips(&self, samples: [Vec<f64>; 4], which: &str, waiting: &str) -> [f64; 4] {
        let mut medians = [0.0; 4];
        for ((median, name), v) in medians.iter_mut().zip(ROUND_TRIPS).zip(samples) {
            *median = self.latency(name, v).0;
        }
        let [za, zb, ia, ib] = medians;
        self.line(format_args!(
            "overhead ratio vs bare{which}: zenoh {:.2}x, iceoryx2 {:.2}x ({waiting})",
            za / zb,
            ia / ib,
        ));
        medians
    }

    fn latency(&self, name: &str, v: Vec<f64>) -> (f64, f64) {
        let (m, p) = stats(v);
        self.line(format_args!(
            "{name:<58} median {m:>8.1} µs   p99 {p:>8.1} µs"
        ));
        (m, p)
    }
}

/// CPU seconds (user + system) a process has used, from /proc/<pid>/stat.
fn cpu_seconds(pid: u32) -> Option<f64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command name (which may hold spaces) close with ')'.
    let rest = s.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    (hz > 0.0).then(|| ticks / hz)
}

/// What one ingest run measured.
struct Ingest {
    demos: u64,
    secs: f64,
    /// The learner's CPU seconds per wall second during the run.
    cpu_share: Option<f64>,
}

impl Ingest {
    fn rate(&self) -> f64 {
        self.demos as f64 / self.secs
    }
}

/// Send `batches` batches of 1,000 demonstrations with `send`, at most 16 in flight (the
/// subscriber buffer holds 32), the learner's progress read from its weight updates over
/// shared memory; stops at 60 s.
fn ingest(
    local: &IpcClient,
    client: &Client,
    learner_pid: u32,
    batches: usize,
    mut send: impl FnMut() -> muster::Result<()>,
) -> Result<Ingest> {
    let _ = local.latest_model()?;
    let start_n = client.model(Duration::from_secs(2))?.demonstrations;
    let target = start_n + (batches * 1000) as u64;
    let mut n = start_n;
    let mut sent = 0usize;
    let cpu0 = cpu_seconds(learner_pid);
    let t = Instant::now();
    while n < target && t.elapsed() < Duration::from_secs(60) {
        if sent < batches && (sent as u64 * 1000) < n - start_n + 16_000 {
            send()?;
            sent += 1;
            continue;
        }
        if let Some(m) = local.latest_model()? {
            n = m.demonstrations;
        } else {
            std::hint::spin_loop();
        }
    }
    let secs = t.elapsed().as_secs_f64();
    let cpu_share = cpu0
        .zip(cpu_seconds(learner_pid))
        .map(|(a, b)| (b - a) / secs);
    Ok(Ingest {
        demos: n - start_n,
        secs,
        cpu_share,
    })
}

/// Median demonstrations per second of `add` over `rounds` runs of one batch of `n`.
fn in_memory_rate(n: usize, rounds: usize, mut add: impl FnMut() -> Result<()>) -> Result<f64> {
    let mut rates = Vec::with_capacity(rounds);
    for _ in 0..rounds {
        let t = Instant::now();
        add()?;
        rates.push(n as f64 / t.elapsed().as_secs_f64());
    }
    Ok(stats(rates).0)
}

/// The echo server: answers `muster/<fleet>/allocate` on zenoh and iceoryx2 with the
/// request's own bytes, waiting like the allocator does.
pub fn echo_server(fleet: &str, listen: &str, busy: bool) -> Result<()> {
    let stop = muster_services::service::cli::stop_flag()?;
    let keys = muster_services::service::Keys::new(fleet)?;
    let session = ZenohArgs::loopback(vec![listen.to_string()], vec![]).open()?;
    let _q = session
        .declare_queryable(keys.allocate.clone())
        .callback(|q| {
            if let Some(p) = q.payload() {
                let enc = q.encoding().cloned().unwrap_or_default();
                let _ = q
                    .reply(q.key_expr().clone(), p.to_bytes().to_vec())
                    .encoding(enc)
                    .wait();
            }
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let node = ipc::node("muster-echo")?;
    let server = ipc::allocate_service(&node, &keys)?
        .server_builder()
        .initial_max_slice_len(ipc::FRAME_SLICE)
        .allocation_strategy(iceoryx2::prelude::AllocationStrategy::PowerOfTwo)
        .create()
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let (wake, _) = ipc::event(&node, &ipc::allocator_event(&keys))?;
    ipc::Wake::new(wake, busy).serve(&stop, Duration::from_millis(20), || {
        while let Ok(Some(active)) = server.receive() {
            let body = active.payload().to_vec();
            if let Ok(resp) = active.loan_slice_uninit(body.len()) {
                let _ = resp.write_from_slice(&body).send();
            }
        }
        Ok(())
    })?;
    Ok(())
}

/// The round trips of [`RoundTrips::once`], by kind.
const ROUND_TRIPS: [&str; 4] = [
    "zenoh allocate round trip minus solve time",
    "zenoh bare get, same payload (echo server)",
    "iceoryx2 allocate round trip minus solve time",
    "iceoryx2 bare request-response, same payload (echo)",
];

/// Requests of one kind per block in the round-trip comparison.
const BLOCK: usize = 50;

/// The pause before each request of the paced blocks: long enough for every server to
/// have gone back to sleep, so that each request wakes its server (what a client that
/// asks now and then sees, and the same for the allocator and the echo server).
const PAUSE: Duration = Duration::from_micros(200);

/// The four round trips the bench compares, on their clients.
struct RoundTrips<'a> {
    client: &'a Client,
    echo: &'a Client,
    local: &'a IpcClient,
    local_echo: &'a IpcClient,
    req: &'a AllocateRequest,
    frame: &'a [u8],
    layout_frame: &'a [u8],
}

impl RoundTrips<'_> {
    /// Round trips of each kind in blocks of [`BLOCK`] (after one block of each to warm
    /// up), `pause` before each request when given: each kind's times minus the solve,
    /// and the iceoryx2 allocations' whole times.
    fn blocks(&self, iters: usize, pause: Option<Duration>) -> Result<([Vec<f64>; 4], Vec<f64>)> {
        let mut blocks: [Vec<f64>; 4] = Default::default();
        let mut total_ipc = Vec::new();
        for round in 0..=iters.div_ceil(BLOCK) {
            for (kind, into) in blocks.iter_mut().enumerate() {
                for _ in 0..BLOCK {
                    if let Some(p) = pause {
                        std::thread::sleep(p);
                    }
                    let (minus_solve, total) = self.once(kind)?;
                    if round > 0 {
                        into.push(minus_solve);
                        if kind == 2 {
                            total_ipc.push(total);
                        }
                    }
                }
            }
        }
        Ok((blocks, total_ipc))
    }

    /// One round trip of `kind` (0 zenoh allocate, 1 zenoh echo, 2 iceoryx2 allocate,
    /// 3 iceoryx2 echo): its µs minus the allocator's solve time, and its whole µs.
    fn once(&self, kind: usize) -> Result<(f64, f64)> {
        let timeout = Duration::from_secs(5);
        let t = Instant::now();
        let solve = match kind {
            0 => self.client.allocate(self.req, timeout)?.solve_micros,
            1 => {
                let replies = self
                    .echo
                    .session()
                    .get(self.echo.keys().allocate.clone())
                    .payload(self.frame.to_vec())
                    .encoding(zenoh_encoding(Encoding::Bincode))
                    .timeout(timeout)
                    .wait()
                    .map_err(|e| anyhow::anyhow!("{e}"))?;
                replies
                    .recv()
                    .map_err(|e| anyhow::anyhow!("echo reply: {e}"))?;
                0
            }
            2 => self.local.allocate(self.req, timeout)?.solve_micros,
            _ => {
                self.local_echo.request_frame(self.layout_frame, timeout)?;
                0
            }
        };
        let total = t.elapsed().as_secs_f64() * 1e6;
        Ok((total - solve as f64, total))
    }
}

pub fn run(iters: usize, ingest_batches: usize, busy: bool, json: bool) -> Result<()> {
    let say = Say { json };
    let fleet = format!("bench-{}", std::process::id());
    let echo_fleet = format!("{fleet}-echo");
    let (l_at, a_at, e_at) = (free_endpoint()?, free_endpoint()?, free_endpoint()?);
    let busy_flag: &[&str] = if busy { &["--busy-poll"] } else { &[] };
    let with = |mut v: Vec<&'static str>, rest: &[&str]| -> Vec<String> {
        v.extend_from_slice(busy_flag);
        v.into_iter()
            .map(String::from)
            .chain(rest.iter().map(|s| s.to_string()))
            .collect()
    };
    let spawn_s = |args: Vec<String>| spawn(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let learner = spawn_s(with(
        vec!["serve", "learner", "--no-multicast-scouting"],
        &["--fleet", &fleet, "-l", &l_at],
    ))?;
    let allocator = spawn_s(with(
        vec!["serve", "allocator", "--no-multicast-scouting"],
        &["--fleet", &fleet, "-e", &l_at, "-l", &a_at],
    ))?;
    let _echo = spawn_s(with(
        vec!["bench", "echo-server"],
        &["--fleet", &echo_fleet, "--listen", &e_at],
    ))?;
    let z = ZenohArgs::loopback(vec![], vec![l_at.clone(), a_at.clone(), e_at.clone()]);
    let client = Client::connect(&z, &fleet)?;
    let echo = Client::connect(&z, &echo_fleet)?;
    client.wait_for_learner(Duration::from_secs(20))?;
    let rss_start = (peak_rss_kb(learner.0.id()), peak_rss_kb(allocator.0.id()));
    let expert = Expert::paper(&Scenario::Unique)?;
    let demos: Vec<_> = expert
        .demonstrations(200, 1)
        .collect::<muster::Result<_>>()?;
    let ack = client.submit_demos(&demos, None, None, Duration::from_secs(10))?;
    let local = IpcClient::connect(&fleet)?;
    let local_echo = IpcClient::connect(&echo_fleet)?;
    let t0 = Instant::now();
    while !local.has_allocator() || !local_echo.has_allocator() {
        if t0.elapsed() > Duration::from_secs(20) {
            bail!("the allocator or echo server did not come up on iceoryx2");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(3);
    let req = AllocateRequest::for_team(
        &expert.setup.draw_team(&mut rng),
        expert.setup.available.clone(),
    );
    // Wait until the allocator serves the model.
    let t0 = Instant::now();
    while client.allocate(&req, Duration::from_secs(5))?.model_version < Some(ack.version) {
        if t0.elapsed() > Duration::from_secs(20) {
            bail!("the allocator never got the model");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let frame = protocol::encode(Kind::AllocateRequest, &req, Encoding::Bincode);
    // What `IpcClient::allocate` sends over iceoryx2: the fixed-layout request.
    let layout_frame = muster::layout::allocate::encode_request(&req)?;
    say.line(format_args!(
        "request frame {} bytes (bincode, zenoh), {} bytes (fixed layout, iceoryx2), {} round trips each; same host, 2 cores",
        frame.len(),
        layout_frame.len(),
        iters
    ));

    // The four round trips, timed one kind after the other in blocks of BLOCK requests
    // (after one block of each to warm up): paced, each request after a pause in which
    // its server goes back to sleep, so that every request pays one wake-up, the
    // allocator's and the echo server's alike; back to back, where a request often comes
    // while its server is still finishing the last one and needs no wake-up (the faster
    // the server's own work, the less often: this favours the allocator over the echo);
    // and interleaved request by request, where each request follows three of other
    // kinds and so meets caches and a scheduler that the other processes just used.
    let trips = RoundTrips {
        client: &client,
        echo: &echo,
        local: &local,
        local_echo: &local_echo,
        req: &req,
        frame: &frame,
        layout_frame: &layout_frame,
    };
    let (paced, paced_total) = trips.blocks(iters, Some(PAUSE))?;
    let (blocks, blocks_total) = trips.blocks(iters, None)?;
    let mut mixed: [Vec<f64>; 4] = Default::default();
    for i in 0..iters + 100 {
        for (kind, into) in mixed.iter_mut().enumerate() {
            let (minus_solve, _) = trips.once(kind)?;
            if i >= 100 {
                into.push(minus_solve);
            }
        }
    }
    let waiting = if busy {
        "services busy-polling"
    } else {
        "event wake-ups"
    };
    say.line(format_args!(
        "in blocks of {BLOCK} requests of one kind, each after a pause of {} µs (the server asleep when it comes):",
        PAUSE.as_micros()
    ));
    let [za, zb, ia, ib] = say.round_trips(paced, "", waiting);
    let (i_total, _) = say.latency("iceoryx2 allocate round trip, solve included", paced_total);
    say.line(format_args!(
        "in blocks of {BLOCK} requests of one kind, back to back (a request may come before the server sleeps again):"
    ));
    let [bza, bzb, bia, bib] = say.round_trips(blocks, ", back to back", waiting);
    let (bi_total, _) = say.latency("iceoryx2 allocate round trip, solve included", blocks_total);
    say.line("interleaved, one request of each kind in turn:");
    let [mza, mzb, mia, mib] = say.round_trips(mixed, ", interleaved", waiting);

    // The allocator's own view, from its status reports: a block of requests (below, and
    // weight updates further on) alone in one reporting window.
    let reports = client
        .session()
        .declare_subscriber(client.keys().status("allocator", "*"))
        .wait()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let next_window = || -> Result<muster::status::Window> {
        let t0 = Instant::now();
        loop {
            let left = Duration::from_secs(5).saturating_sub(t0.elapsed());
            let Some(s) = reports
                .recv_timeout(left)
                .map_err(|e| anyhow::anyhow!("{e}"))?
            else {
                bail!("no status report from the allocator within 5 s");
            };
            let st = muster::status::Status::from_json(&s.payload().to_bytes())?;
            if let Some(a) = st.allocator {
                return Ok(a.window);
            }
        }
    };
    let p50 = |p: Option<muster::status::Percentiles>| p.map_or(f64::NAN, |p| p.p50 as f64);
    // Its service time runs from the request's arrival (after the wake-up) to the reply
    // sent, so the round trip minus it is the wake-up, the transport and the client's wait.
    // Paced like the first blocks: the allocator asleep before each request, its caches
    // as such a request finds them.
    let (inside_served, inside_service, inside_solve) = {
        next_window()?; // a window starts now
        for _ in 0..iters.min(2000) {
            std::thread::sleep(PAUSE);
            local.allocate(&req, Duration::from_secs(5))?;
        }
        let w = next_window()?;
        (w.served, p50(w.service_us), p50(w.solve_us))
    };
    say.line(format_args!(
        "iceoryx2 allocate, the allocator's view ({inside_served} requests in one status window, each after a pause of {} µs): arrival -> reply sent median {inside_service:.0} µs, solve median {inside_solve:.0} µs",
        PAUSE.as_micros()
    ));

    // What the allocator does per request besides solving, in one process: decode the
    // bincode request, serve it (checks, set-up, the solve), encode the reply; the solve's
    // own time subtracted.
    let served_overhead = {
        let alloc = muster_services::service::allocator::Allocator::default();
        alloc.apply(client.model(Duration::from_secs(2))?)?;
        let serving = muster::serve::Serving::default();
        let mut v = Vec::with_capacity(iters);
        for _ in 0..iters {
            let t = Instant::now();
            let (body, is_err) = alloc.serve_bytes(&frame, Encoding::Bincode, &serving);
            let total = t.elapsed().as_secs_f64() * 1e6;
            if is_err {
                bail!("the in-process allocator refused the request");
            }
            let r: muster::wire::AllocateReply =
                protocol::decode(Kind::AllocateReply, &body, Encoding::Bincode, 1 << 20)?;
            v.push(total - r.solve_micros as f64);
        }
        say.latency(
            "allocator work per request outside the solve (one process, bincode)",
            v,
        );
        // The same over the fixed layouts: parse the request frame, serve, write the
        // reply frame (as into a loaned response).
        let mut v = Vec::with_capacity(iters);
        let mut out = vec![0u8; 1 << 16];
        for _ in 0..iters {
            let t = Instant::now();
            let mut solve = None;
            alloc.serve_local(
                &layout_frame,
                &serving,
                |r| {
                    if let Ok(n) = muster::layout::allocate::reply_len(r) {
                        if n <= out.len() {
                            let _ = muster::layout::allocate::write_reply(r, &mut out[..n]);
                        }
                    }
                    solve = Some(r.solve_micros);
                },
                |_| {},
            );
            let total = t.elapsed().as_secs_f64() * 1e6;
            let Some(solve) = solve else {
                bail!("the in-process allocator refused the layout request");
            };
            v.push(total - solve as f64);
        }
        say.latency(
            "allocator work per request outside the solve (one process, fixed layout)",
            v,
        )
        .0
    };

    // Demonstration to weights, over shared memory: one batch, then the update arrives.
    let one: Vec<_> = expert
        .demonstrations(10, 7)
        .collect::<muster::Result<_>>()?;
    let _ = local.latest_model()?;
    let mut lat = vec![];
    for _ in 0..50 {
        let before = client.model(Duration::from_secs(2))?.version;
        let t = Instant::now();
        local.publish_demos(&one)?;
        loop {
            if let Some(m) = local.latest_model()? {
                if m.version > before {
                    break;
                }
            }
            if t.elapsed() > Duration::from_secs(2) {
                break;
            }
            std::hint::spin_loop();
        }
        lat.push(t.elapsed().as_secs_f64() * 1e6);
    }
    let (demos_to_weights, _) = say.latency(
        "iceoryx2 demonstrations published -> weight update received",
        lat,
    );

    // Learner publish -> allocator apply over shared memory, in the allocator service
    // itself: its status window times each update it applies from iceoryx2 against the
    // update's publication stamp (the host's CLOCK_MONOTONIC in both processes). 200
    // versions, 2 ms apart, alone in one window. An update that reached the allocator over
    // zenoh first is applied from there and not timed: the count says how many were.
    let (applied_over_ipc, publish_to_apply) = {
        next_window()?;
        for _ in 0..200 {
            local.publish_demos(&one)?;
            std::thread::sleep(Duration::from_millis(2));
        }
        let w = next_window()?;
        let median = p50(w.apply_us);
        (w, median)
    };
    match applied_over_ipc.apply_us {
        Some(p) => say.line(format_args!(
            "iceoryx2 learner publish -> allocator apply (fixed layout), the allocator's view of {} updates applied ({} from shared memory, timed): median {:.1} µs   p90 {} µs   p99 {} µs",
            applied_over_ipc.updates, applied_over_ipc.updates_local, publish_to_apply, p.p90, p.p99
        )),
        None => bail!(
            "the allocator applied none of 200 weight updates over iceoryx2 ({} over zenoh)",
            applied_over_ipc.updates
        ),
    }

    // Learner ingest from iceoryx2: batches of 1,000 paper-size demonstrations, as
    // fixed-layout frames written in place (the default) and as bincode frames, next to
    // the accumulator taking the same batch in one process.
    let batch: Vec<_> = Expert::paper(&Scenario::Unique)?
        .demonstrations(1000, 9)
        .collect::<muster::Result<_>>()?;
    let mut flat = muster::demo::Batch::new(batch[0].tasks(), batch[0].traits());
    for d in &batch {
        flat.push(d)?;
    }
    let layout_frame = muster::layout::encode_demo_batch(Default::default(), &flat);
    let rounds = 200;
    let mut acc = muster::infer::Accumulator::new();
    let inmem = in_memory_rate(1000, rounds, || Ok(acc.add_flat(&flat)?))?;
    let mut acc = muster::infer::Accumulator::new();
    let inmem_view = in_memory_rate(1000, rounds, || {
        Ok(acc.add_view(&muster::layout::BatchView::parse(&layout_frame)?)?)
    })?;
    // What the producer does per batch: the frame written from the demonstrations.
    let mut out = vec![0u8; layout_frame.len()];
    let species: Vec<u32> = batch.iter().map(|d| d.species() as u32).collect();
    let produce = in_memory_rate(1000, rounds, || {
        let (m_n, u_n) = (batch[0].tasks(), batch[0].traits());
        let mut w =
            muster::layout::BatchWriter::new(&mut out, Default::default(), m_n, u_n, &species)?;
        for d in &batch {
            w.push(d)?;
        }
        w.finish()?;
        Ok(())
    })?;
    let bincode_frame = protocol::encode(
        Kind::Demos,
        &protocol::DemoBatch::new(&batch, None, None),
        Encoding::Bincode,
    );
    let pid = learner.0.id();
    let layout = ingest(&local, &client, pid, ingest_batches, || {
        local.publish_demos(&batch)
    })?;
    let bincode = ingest(&local, &client, pid, ingest_batches, || {
        local.publish_frame(&bincode_frame)
    })?;
    let share = |i: &Ingest| {
        i.cpu_share
            .map_or("?".to_string(), |c| format!("{:.0} %", c * 100.0))
    };
    say.line(format_args!(
        "in one process, add_flat: {:.2} M demos/s; frame checked and read in place: {:.2} M demos/s; frame written from the demonstrations (the producer's part): {:.2} M demos/s (medians of {rounds} batches of 1,000)",
        inmem / 1e6,
        inmem_view / 1e6,
        produce / 1e6
    ));
    for (name, i, bytes) in [
        (
            "fixed layout, written in place",
            &layout,
            layout_frame.len(),
        ),
        ("bincode frames", &bincode, bincode_frame.len()),
    ] {
        say.line(format_args!(
            "learner ingest from iceoryx2, {name}: {} of {} demonstrations in {:.3} s = {:.2} M demos/s ({:.0} % of add_flat), learner CPU {} (frame {} KB)",
            i.demos,
            ingest_batches * 1000,
            i.secs,
            i.rate() / 1e6,
            100.0 * i.rate() / inmem,
            share(i),
            bytes / 1024
        ));
    }
    let rss_end = (peak_rss_kb(learner.0.id()), peak_rss_kb(allocator.0.id()));
    say.line(format_args!(
        "peak RSS (VmHWM): learner {:?} -> {:?} KB, allocator {:?} -> {:?} KB",
        rss_start.0, rss_end.0, rss_start.1, rss_end.1
    ));
    if json {
        let doc = serde_json::json!({
            "waiting": waiting,
            "iters": iters,
            "ingest_batches": ingest_batches,
            "ipc_ingest_demos_per_s": layout.rate(),
            "ipc_ingest_learner_cpu_share": layout.cpu_share,
            "ipc_ingest_bincode_demos_per_s": bincode.rate(),
            "inmem_ingest_demos_per_s": inmem,
            "inmem_layout_ingest_demos_per_s": inmem_view,
            "inmem_layout_write_demos_per_s": produce,
            "ipc_allocate_rtt_us_median": ia,
            "ipc_bare_rtt_us_median": ib,
            "ipc_allocate_total_rtt_us_median": i_total,
            "round_trip_pause_us": PAUSE.as_micros() as u64,
            "ipc_allocate_rtt_us_median_back_to_back": bia,
            "ipc_bare_rtt_us_median_back_to_back": bib,
            "ipc_allocate_total_rtt_us_median_back_to_back": bi_total,
            "zenoh_allocate_rtt_us_median_back_to_back": bza,
            "zenoh_bare_rtt_us_median_back_to_back": bzb,
            "ipc_allocate_rtt_us_median_interleaved": mia,
            "ipc_bare_rtt_us_median_interleaved": mib,
            "zenoh_allocate_rtt_us_median_interleaved": mza,
            "zenoh_bare_rtt_us_median_interleaved": mzb,
            "round_trip_block": BLOCK,
            "serve_outside_solve_us_median": served_overhead,
            "ipc_allocator_service_us_median": inside_service,
            "ipc_allocator_solve_us_median": inside_solve,
            "ipc_allocator_window_requests": inside_served,
            "zenoh_allocate_rtt_us_median": za,
            "zenoh_bare_rtt_us_median": zb,
            "ipc_demos_to_weights_us_median": demos_to_weights,
            "weights_publish_to_apply_us_median": publish_to_apply,
            "learner_peak_rss_kb": rss_end.0,
            "allocator_peak_rss_kb": rss_end.1,
        });
        println!("{doc}");
    }
    Ok(())
}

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
    let z = ZenohArgs::loopback(vec![], vec![l_at.clone(), a_at.clone()]);
    let producer = Client::connect(&z, &fleet)?;
    producer.wait_for_learner(Duration::from_secs(20))?;
    let expert = Expert::paper(&Scenario::Unique)?;
    let warm: Vec<_> = expert
        .demonstrations(100, 1)
        .collect::<muster::Result<_>>()?;
    producer.submit_demos(&warm, Some("soak"), Some(0), Duration::from_secs(10))?;
    std::thread::sleep(Duration::from_millis(500));
    let rss = || (peak_rss_kb(learner.0.id()), peak_rss_kb(allocator.0.id()));
    let cur_rss = |pid: u32| -> Option<u64> {
        let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
        s.lines()
            .find(|l| l.starts_with("VmRSS:"))?
            .split_whitespace()
            .nth(1)?
            .parse()
            .ok()
    };
    let start_rss = (cur_rss(learner.0.id()), cur_rss(allocator.0.id()));
    let deadline = Instant::now() + Duration::from_secs(seconds);
    let (lat, errors, demos) = std::thread::scope(|scope| -> Result<(Vec<f64>, u64, u64)> {
        let mut handles = Vec::new();
        for c in 0..clients {
            let (z, fleet, expert) = (z.clone(), fleet.clone(), expert.clone());
            handles.push(scope.spawn(move || -> Result<(Vec<f64>, u64)> {
                let client = Client::connect(&z, &fleet)?;
                let mut rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(c as u64);
                let (mut lat, mut errors) = (Vec::new(), 0u64);
                while Instant::now() < deadline {
                    let req =
                        AllocateRequest::for_team(&expert.setup.draw_team(&mut rng), vec![15; 3]);
                    let t = Instant::now();
                    match client.allocate(&req, Duration::from_secs(5)) {
                        Ok(_) => lat.push(t.elapsed().as_secs_f64() * 1e6),
                        Err(_) => errors += 1,
                    }
                }
                Ok((lat, errors))
            }));
        }
        let prod = scope.spawn(|| -> Result<u64> {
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
        });
        let mut lat = Vec::new();
        let mut errors = 0;
        for h in handles {
            let (l, e) = h.join().expect("client thread")?;
            lat.extend(l);
            errors += e;
        }
        Ok((lat, errors, prod.join().expect("producer thread")?))
    })?;
    let end_rss = (cur_rss(learner.0.id()), cur_rss(allocator.0.id()));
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
        rss()
    );
    Ok(())
}
