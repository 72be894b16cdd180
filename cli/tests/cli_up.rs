//! `muster up` end to end: child processes, demonstrations over shared memory, weights
//! converging, allocations naming the model version; everything stops at the end.

use std::process::Command;

#[test]
fn up_runs_the_whole_system_and_stops() {
    let out = Command::new(env!("CARGO_BIN_EXE_muster"))
        .args([
            "up", "--demos", "300", "--batch", "50", "--rate", "0", "--teams", "2",
        ])
        .env_remove("MUSTER_LOG")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("from 300 demonstrations"), "{stdout}");
    let teams: Vec<&str> = stdout
        .lines()
        .filter(|l| l.starts_with("team ") && l.contains("iceoryx2"))
        .collect();
    // Two teams, each allocated with preferences and without.
    assert_eq!(teams.len(), 4, "{stdout}");
    for t in teams {
        assert!(
            t.contains("optimal true") && t.contains("model version 6 "),
            "{t}"
        );
    }
    // Learned weights next to the true ones, per task, with the order verdict.
    let tasks: Vec<&str> = stdout
        .lines()
        .filter(|l| l.trim_start().starts_with("task ") && l.contains(" true "))
        .collect();
    assert_eq!(tasks.len(), 3, "{stdout}");
    assert!(
        stdout.contains("ground-truth error with preferences"),
        "{stdout}"
    );
    // zenoh's start-up warnings stay out of a normal run.
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("WARN"), "{stderr}");
    assert!(stdout.contains("stopped the learner and the allocator"));
}
