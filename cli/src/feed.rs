//! `muster feed`: a demonstration producer on the acknowledged path.

use anyhow::{bail, Result};
use muster_cli::args::ZenohArgs;
use muster_paper::sim::{Expert, Scenario};
use muster_services::client::Client;
use rand::SeedableRng;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// Stream demonstrations of the paper's simulated expert to a fleet's learner over the
/// acknowledged path (`muster/<fleet>/demos/submit`). Every batch carries this
/// producer's id and a sequence number and is retried until the learner acknowledges
/// it, so none is lost and none is applied twice. Stops at `--count` or on
/// SIGINT/SIGTERM, printing the number of demonstrations acknowledged.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub zenoh: ZenohArgs,
    /// Fleet name.
    #[arg(long, env = "MUSTER_FLEET", default_value = "default")]
    pub fleet: String,
    /// W* scenario of the simulated expert (single, unique, equal, close).
    #[arg(long, env = "MUSTER_FEED_SCENARIO", default_value = "unique")]
    pub scenario: String,
    /// Demonstrations per batch.
    #[arg(long, env = "MUSTER_FEED_BATCH", default_value_t = 20)]
    pub batch: usize,
    /// Demonstrations per second (0: as fast as acknowledgements come).
    #[arg(long, env = "MUSTER_FEED_RATE", default_value_t = 100)]
    pub rate: u64,
    /// Stop after this many acknowledged demonstrations (0: run until stopped).
    #[arg(long, default_value_t = 0)]
    pub count: u64,
    /// Producer id (default `feed-<host>-<pid>-<start time>`, new on every start so that
    /// sequence numbers never repeat under one id).
    #[arg(long, env = "MUSTER_PRODUCER")]
    pub producer: Option<String>,
    /// Seed of the simulated teams.
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// How long to wait for each acknowledgement, in milliseconds.
    #[arg(long, default_value_t = 3000)]
    pub timeout_ms: u64,
}

pub fn run(a: Args) -> Result<()> {
    if a.batch == 0 {
        bail!("--batch must be at least 1");
    }
    let stop = muster_cli::process::stop_flag()?;
    let scenario: Scenario = a.scenario.parse()?;
    let expert = Expert::paper(&scenario)?;
    let producer = a.producer.clone().unwrap_or_else(|| {
        let ms = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_millis())
            .unwrap_or(0);
        muster_services::service::instance_id(&format!("feed-{ms}"), None)
    });
    let client = Client::connect(&a.zenoh.to_config(), &a.fleet)?;
    let timeout = Duration::from_millis(a.timeout_ms);
    let mut rng = rand::rngs::StdRng::seed_from_u64(a.seed);
    let (mut seq, mut acked, mut retries, mut batches) = (0u64, 0u64, 0u64, 0u64);
    let start = Instant::now();
    let mut last_report = Instant::now();
    let mut version = 0;
    eprintln!("muster feed: producer {producer}, fleet {}", a.fleet);
    'stream: while !stop.load(Ordering::Relaxed) && (a.count == 0 || acked < a.count) {
        let demos = (0..a.batch)
            .map(|_| expert.demonstrate(&mut rng))
            .collect::<muster::Result<Vec<_>>>()?;
        seq += 1;
        loop {
            match client.submit_demos(&demos, Some(&producer), Some(seq), timeout) {
                // A duplicate was applied by an earlier try whose answer was lost.
                Ok(ack) => {
                    acked += if ack.duplicate {
                        demos.len() as u64
                    } else {
                        ack.accepted
                    };
                    version = ack.version;
                    batches += 1;
                    break;
                }
                Err(e) => {
                    retries += 1;
                    if retries == 1 || retries % 20 == 0 {
                        eprintln!("muster feed: batch {seq} not acknowledged yet ({e}); retrying");
                    }
                    if stop.load(Ordering::Relaxed) {
                        break 'stream;
                    }
                    std::thread::sleep(Duration::from_millis(200));
                }
            }
        }
        if last_report.elapsed() >= Duration::from_secs(5) {
            eprintln!("muster feed: {acked} acknowledged, model version {version}");
            last_report = Instant::now();
        }
        if a.rate > 0 {
            let due = Duration::from_secs_f64(acked as f64 / a.rate as f64);
            if let Some(wait) = due.checked_sub(start.elapsed()) {
                std::thread::sleep(wait);
            }
        }
    }
    println!(
        "producer {producer}: {acked} demonstrations acknowledged in {batches} batches ({retries} retries), model version {version}"
    );
    Ok(())
}
