//! `muster bench bus --json`, small: the bench runs end to end (a learner, an allocator and
//! an echo server as processes of their own, over real zenoh and iceoryx2) and prints the
//! figures the zero-copy issue names, each a positive number. How large they are is the
//! bench's to report (the README's table), not this test's: nothing here is timed.

use std::process::{Command, Stdio};

#[test]
fn bench_bus_prints_every_figure_it_promises() {
    let out = Command::new(env!("CARGO_BIN_EXE_muster"))
        .args([
            "bench",
            "bus",
            "--iters",
            "20",
            "--ingest-batches",
            "20",
            "--json",
        ])
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "bench bus failed:\n{stderr}");
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("stdout is not one JSON object ({e}):\n{stderr}"));
    for key in [
        "ipc_ingest_demos_per_s",
        "inmem_ingest_demos_per_s",
        "ipc_allocate_rtt_us_median",
        "ipc_bare_rtt_us_median",
        "weights_publish_to_apply_us_median",
        "ipc_allocate_total_rtt_us_median",
        "zenoh_allocate_rtt_us_median",
        "zenoh_bare_rtt_us_median",
    ] {
        let v = doc[key]
            .as_f64()
            .unwrap_or_else(|| panic!("{key} is missing or not a number in {doc}"));
        assert!(v.is_finite() && v > 0.0, "{key} = {v}");
    }
    // The learner's CPU share comes from /proc's clock ticks (10 ms here), so a run this
    // short may see none: a number, not negative.
    let share = doc["ipc_ingest_learner_cpu_share"]
        .as_f64()
        .unwrap_or_else(|| panic!("ipc_ingest_learner_cpu_share is missing in {doc}"));
    assert!(share.is_finite() && share >= 0.0, "cpu share {share}");
    // Every demonstration sent was ingested (the bench counts them from the learner's
    // own weight updates), and the lines for people went to stderr.
    assert_eq!(doc["ingest_batches"], 20);
    assert!(
        stderr.contains("learner publish -> allocator apply"),
        "{stderr}"
    );
    assert!(stderr.contains("20000 of 20000 demonstrations"), "{stderr}");
}
