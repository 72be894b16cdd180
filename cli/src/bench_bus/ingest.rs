//! Learner ingest from iceoryx2: batches of 1,000 paper-size demonstrations, as
//! fixed-layout frames written in place (the default) and as bincode frames, next to the
//! accumulator taking the same batch in one process.

use super::report::{stats, Say};
use super::service::cpu_seconds;
use anyhow::Result;
use muster::message::bus::{self, Encoding, Kind};
use muster::message::layout::{BatchView, BatchWriter};
use muster::Demonstration;
use muster_paper::sim::{Expert, Scenario};
use muster_services::client::Client;
use muster_services::transport::ipc::IpcClient;
use std::time::{Duration, Instant};

/// Demonstrations per batch.
const BATCH: usize = 1000;

/// Batches each in-process rate is the median of.
const ROUNDS: usize = 200;

/// What one ingest run measured.
pub(super) struct Ingest {
    /// Demonstrations the learner took.
    pub(super) demos: u64,
    /// Wall seconds the run took.
    pub(super) secs: f64,
    /// The learner's CPU seconds per wall second during the run.
    pub(super) cpu_share: Option<f64>,
}

impl Ingest {
    /// Demonstrations per second.
    pub(super) fn rate(&self) -> f64 {
        self.demos as f64 / self.secs
    }
}

/// The ingest rates (demonstrations per second) of [`measure`].
pub(super) struct IngestFigures {
    /// In one process, the accumulator's `add_flat`.
    pub(super) inmem: f64,
    /// In one process, the fixed-layout frame checked and read in place.
    pub(super) inmem_view: f64,
    /// In one process, the fixed-layout frame written from the demonstrations.
    pub(super) produce: f64,
    /// The learner over iceoryx2, fixed-layout frames.
    pub(super) layout: Ingest,
    /// The learner over iceoryx2, bincode frames.
    pub(super) bincode: Ingest,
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

/// The in-process rates of `batch` (as `flat` and as its fixed-layout frame
/// `layout_frame`): `add_flat`, the frame read in place, and the frame written (what the
/// producer does per batch).
fn in_memory_rates(
    batch: &[Demonstration],
    flat: &muster::demo::Batch,
    layout_frame: &[u8],
) -> Result<(f64, f64, f64)> {
    let mut acc = muster::infer::Accumulator::new();
    let inmem = in_memory_rate(BATCH, ROUNDS, || Ok(acc.add_flat(flat)?))?;
    let mut acc = muster::infer::Accumulator::new();
    let inmem_view = in_memory_rate(BATCH, ROUNDS, || {
        Ok(acc.add_view(&BatchView::parse(layout_frame)?)?)
    })?;
    // What the producer does per batch: the frame written from the demonstrations.
    let mut out = vec![0u8; layout_frame.len()];
    let species: Vec<u32> = batch.iter().map(|d| d.species() as u32).collect();
    let produce = in_memory_rate(BATCH, ROUNDS, || {
        let (m_n, u_n) = (batch[0].tasks(), batch[0].traits());
        let mut w = BatchWriter::new(&mut out, Default::default(), m_n, u_n, &species)?;
        for d in batch {
            w.push(d)?;
        }
        w.finish()?;
        Ok(())
    })?;
    Ok((inmem, inmem_view, produce))
}

/// Ingest in one process and by the learner (process `learner_pid`) over iceoryx2,
/// `batches` batches of 1,000 of each frame kind; printed, and returned.
pub(super) fn measure(
    local: &IpcClient,
    client: &Client,
    learner_pid: u32,
    batches: usize,
    say: Say,
) -> Result<IngestFigures> {
    let batch: Vec<_> = Expert::paper(&Scenario::Unique)?
        .demonstrations(BATCH, 9)
        .collect::<muster::Result<_>>()?;
    let mut flat = muster::demo::Batch::new(batch[0].tasks(), batch[0].traits());
    for d in &batch {
        flat.push(d)?;
    }
    let layout_frame = muster::message::layout::encode_demo_batch(Default::default(), &flat);
    let (inmem, inmem_view, produce) = in_memory_rates(&batch, &flat, &layout_frame)?;
    let bincode_frame = bus::encode(
        Kind::Demos,
        &bus::DemoBatch::new(&batch, None, None),
        Encoding::Bincode,
    );
    let layout = ingest(local, client, learner_pid, batches, || {
        local.publish_demos(&batch)
    })?;
    let bincode = ingest(local, client, learner_pid, batches, || {
        local.publish_frame(&bincode_frame)
    })?;
    let figures = IngestFigures {
        inmem,
        inmem_view,
        produce,
        layout,
        bincode,
    };
    figures.report(batches, layout_frame.len(), bincode_frame.len(), say);
    Ok(figures)
}

impl IngestFigures {
    /// The lines for people: the in-process rates, then each iceoryx2 run of `batches`
    /// batches next to `add_flat`, with its frame's size in bytes.
    fn report(&self, batches: usize, layout_bytes: usize, bincode_bytes: usize, say: Say) {
        let share = |i: &Ingest| {
            i.cpu_share
                .map_or("?".to_string(), |c| format!("{:.0} %", c * 100.0))
        };
        say.line(format_args!(
            "in one process, add_flat: {:.2} M demos/s; frame checked and read in place: {:.2} M demos/s; frame written from the demonstrations (the producer's part): {:.2} M demos/s (medians of {ROUNDS} batches of 1,000)",
            self.inmem / 1e6,
            self.inmem_view / 1e6,
            self.produce / 1e6
        ));
        for (name, i, bytes) in [
            ("fixed layout, written in place", &self.layout, layout_bytes),
            ("bincode frames", &self.bincode, bincode_bytes),
        ] {
            say.line(format_args!(
                "learner ingest from iceoryx2, {name}: {} of {} demonstrations in {:.3} s = {:.2} M demos/s ({:.0} % of add_flat), learner CPU {} (frame {} KB)",
                i.demos,
                batches * 1000,
                i.secs,
                i.rate() / 1e6,
                100.0 * i.rate() / self.inmem,
                share(i),
                bytes / 1024
            ));
        }
    }
}
