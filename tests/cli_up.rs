//! `muster up` end to end: child processes, demonstrations over shared memory, weights
//! converging, allocations naming the model version; everything stops at the end.

use std::process::Command;

#[test]
fn up_runs_the_whole_system_and_stops() {
    let out = Command::new(env!("CARGO_BIN_EXE_muster"))
        .args([
            "up", "--demos", "300", "--batch", "50", "--rate", "0", "--teams", "2",
        ])
        .env("MUSTER_LOG", "warn")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("from 300 demonstrations"), "{stdout}");
    let teams: Vec<&str> = stdout.lines().filter(|l| l.starts_with("team ")).collect();
    assert_eq!(teams.len(), 2, "{stdout}");
    for t in teams {
        assert!(
            t.contains("optimal true") && t.contains("model version Some(6)"),
            "{t}"
        );
    }
    assert!(stdout.contains("stopped the learner and the allocator"));
}
