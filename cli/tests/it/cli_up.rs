//! `muster up` end to end: child processes, demonstrations over shared memory, weights
//! converging, allocations naming the model version; everything stops at the end.

use crate::common;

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
    // With each task's confidence: its intervals and order probability.
    let settled = stdout
        .lines()
        .filter(|l| l.contains("% intervals [") && l.contains("order settled with probability"))
        .count();
    assert_eq!(settled, 3, "{stdout}");
    assert!(
        stdout.contains("ground-truth error with preferences"),
        "{stdout}"
    );
    // zenoh's start-up warnings stay out of a normal run.
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("WARN"), "{stderr}");
    assert!(stdout.contains("stopped the learner and the allocator"));
}

/// `muster up --dashboard`: the dashboard comes up beside the fleet, shows the model the
/// run learned (its JSON snapshot, read over HTTP), and the whole stack stays up after
/// the run until SIGTERM, then stops cleanly.
#[test]
fn up_with_the_dashboard_keeps_the_fleet_running_until_stopped() {
    use std::io::{BufRead, BufReader};
    let mut child = Command::new(env!("CARGO_BIN_EXE_muster"))
        .args([
            "up",
            "--demos",
            "200",
            "--batch",
            "50",
            "--rate",
            "0",
            "--teams",
            "1",
            "--dashboard",
            "--dashboard-port",
            "0",
        ])
        .env_remove("MUSTER_LOG")
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let mut host = None;
    for line in lines.by_ref() {
        let line = line.unwrap();
        host = host.or_else(|| common::dashboard_host(&line));
        if line.contains("keep running") {
            break;
        }
    }
    let host = host.expect("the dashboard's URL");
    let snapshot = || common::snapshot(&host);
    let t0 = std::time::Instant::now();
    loop {
        let s = snapshot();
        if s["model"]["demonstrations"] == 200 && s["services"].as_array().unwrap().len() == 2 {
            break;
        }
        assert!(t0.elapsed().as_secs() < 30, "{s}");
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    // SAFETY: kill(2) on our own child.
    unsafe {
        libc::kill(child.id() as i32, libc::SIGTERM);
    }
    let rest: Vec<String> = lines.map(Result::unwrap).collect();
    assert!(child.wait().unwrap().success());
    assert!(
        rest.iter().any(|l| l.contains("stopped the learner")),
        "{rest:?}"
    );
}
