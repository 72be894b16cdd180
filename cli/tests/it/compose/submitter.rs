//! A producer of the compose test: batches of simulated demonstrations submitted on the
//! acknowledged path, each retried under its number until acknowledged.

use muster_services::client::Client;
use std::time::{Duration, Instant};

/// What [`Submitter::submit_until`] submitted.
pub(super) struct Submitted {
    /// Batches submitted (each of 10 demonstrations, numbered from 1).
    pub(super) seq: u64,
    /// Demonstrations acknowledged.
    pub(super) acked: u64,
    /// Submissions that failed and were retried.
    pub(super) retries: u64,
    /// When each batch was acknowledged.
    pub(super) acks: Vec<Instant>,
}

/// A producer of this test: its name, its session with the producer identity, and the
/// demonstrations it makes.
pub(super) struct Submitter {
    pub(super) producer: String,
    pub(super) client: Client,
    pub(super) rng: rand::rngs::StdRng,
    pub(super) expert: muster_paper::sim::Expert,
}

impl Submitter {
    /// Batches of 10 demonstrations, each retried until acknowledged (each retry of a
    /// batch under its number, so that the learner applies it once), at least `least`
    /// and until `done()`.
    pub(super) fn submit_until(&mut self, least: u64, done: impl Fn() -> bool) -> Submitted {
        let (mut acked, mut retries) = (0u64, 0u64);
        let mut acks: Vec<Instant> = Vec::new();
        let mut seq = 0u64;
        while seq < least || !done() {
            seq += 1;
            let started = Instant::now();
            let demos: Vec<_> = (0..10)
                .map(|_| self.expert.demonstrate(&mut self.rng).unwrap())
                .collect();
            loop {
                match self.client.submit_demos(
                    &demos,
                    Some(&self.producer),
                    Some(seq),
                    Duration::from_secs(3),
                ) {
                    Ok(ack) => {
                        acked += if ack.duplicate { 10 } else { ack.accepted };
                        acks.push(Instant::now());
                        break;
                    }
                    Err(_) => {
                        retries += 1;
                        assert!(
                            started.elapsed() < Duration::from_secs(120),
                            "batch {seq} not acknowledged within 120 s"
                        );
                        std::thread::sleep(Duration::from_millis(50));
                    }
                }
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        Submitted {
            seq,
            acked,
            retries,
            acks,
        }
    }
}
