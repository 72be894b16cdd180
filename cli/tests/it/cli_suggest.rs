//! `muster suggest` through the real binary: the pool ranked by the disagreement of the
//! bootstrap's models, most informative first.

use std::process::Command;

fn muster() -> Command {
    Command::new(env!("CARGO_BIN_EXE_muster"))
}

#[test]
fn suggest_ranks_the_pool_and_names_a_bad_line() {
    let dir = tempfile::tempdir().unwrap();
    let demos = dir.path().join("demos.jsonl");
    let out = muster()
        .args([
            "simulate",
            "--scenario",
            "close",
            "--demos",
            "15",
            "--seed",
            "3",
            "-o",
        ])
        .arg(&demos)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Eight candidate teams of the paper's shape: its species' means, scaled.
    let pool = dir.path().join("pool.jsonl");
    let lines: String = (0..8)
        .map(|k| {
            let f = 0.6 + 0.1 * k as f64;
            let q: Vec<Vec<f64>> = [[10.0, 5.0, 20.0], [5.0, 20.0, 10.0], [20.0, 10.0, 5.0]]
                .iter()
                .map(|r| r.iter().map(|v| v * f).collect())
                .collect();
            format!(
                "{}\n",
                serde_json::json!({"q": q, "available": [15, 15, 15]})
            )
        })
        .collect();
    std::fs::write(&pool, lines).unwrap();
    let run = |extra: &[&str]| {
        muster()
            .arg("suggest")
            .arg(&demos)
            .arg("--pool")
            .arg(&pool)
            .args(extra)
            .output()
            .unwrap()
    };
    let out = run(&["--models", "20"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let ranked: Vec<serde_json::Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(ranked.len(), 8);
    let mut seen: Vec<u64> = ranked.iter().map(|r| r["team"].as_u64().unwrap()).collect();
    let d: Vec<f64> = ranked
        .iter()
        .map(|r| r["disagreement"].as_f64().unwrap())
        .collect();
    assert!(d.windows(2).all(|w| w[0] >= w[1]), "{d:?}");
    assert!(d.iter().all(|v| (0.0..1.0).contains(v)));
    seen.sort();
    assert_eq!(seen, (0..8).collect::<Vec<u64>>());
    // Fifteen demonstrations leave doubt about some team.
    assert!(d[0] > 0.0, "{d:?}");
    let top = run(&["--top", "3"]);
    assert_eq!(String::from_utf8(top.stdout).unwrap().lines().count(), 3);
    // A bad pool line is named.
    std::fs::write(
        &pool,
        "{\"q\": [[1, 2, 3]], \"available\": [1]}\n{\"q\": [[-1, 2, 3]], \"available\": [1]}\n",
    )
    .unwrap();
    let bad = run(&[]);
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(!bad.status.success() && err.contains("line 2"), "{err}");
}

/// Candidates drawn from a fleet description: as many as asked, the same for the same
/// seed; a pool and a fleet together are refused.
#[test]
fn suggest_draws_the_candidates_from_a_fleet_description() {
    let dir = tempfile::tempdir().unwrap();
    let demos = dir.path().join("demos.jsonl");
    let out = muster()
        .args([
            "simulate",
            "--scenario",
            "unique",
            "--demos",
            "12",
            "--seed",
            "5",
            "-o",
        ])
        .arg(&demos)
        .output()
        .unwrap();
    assert!(out.status.success());
    let fleet = dir.path().join("fleet.json");
    let desc = serde_json::json!({
        "mu": [[10, 5, 20], [5, 20, 10], [20, 10, 5]],
        "sigma": [[2, 1, 3], [1, 3, 2], [3, 2, 1]],
        "available": [15, 15, 15],
        "teams": 12
    });
    std::fs::write(&fleet, desc.to_string()).unwrap();
    let run = |extra: &[&str]| {
        muster()
            .arg("suggest")
            .arg(&demos)
            .arg("--fleet")
            .arg(&fleet)
            .args(["--models", "10", "--replicates", "40"])
            .args(extra)
            .output()
            .unwrap()
    };
    let (a, b) = (run(&[]), run(&[]));
    assert!(a.status.success(), "{}", String::from_utf8_lossy(&a.stderr));
    assert_eq!(String::from_utf8_lossy(&a.stdout).lines().count(), 12);
    assert_eq!(a.stdout, b.stdout, "the same seed draws the same teams");
    let both = run(&["--pool", "x.jsonl"]);
    assert!(!both.status.success());
}
