//! `muster simulate` through the real binary: deterministic JSON Lines demonstrations.

use std::process::Command;

fn simulate(seed: &str) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_muster"))
        .args([
            "simulate",
            "--scenario",
            "unique",
            "--demos",
            "5",
            "--seed",
            seed,
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

#[test]
fn simulate_is_deterministic_and_valid() {
    let a = simulate("7");
    assert_eq!(a, simulate("7"));
    assert_ne!(a, simulate("8"));
    let lines: Vec<&str> = a.lines().collect();
    assert_eq!(lines.len(), 5);
    for l in lines {
        let d = muster::Demonstration::from_json(l).unwrap();
        assert_eq!((d.tasks(), d.species(), d.traits()), (3, 3, 3));
        assert_eq!(d.available(), Some(&[15, 15, 15][..]));
    }
    let out = Command::new(env!("CARGO_BIN_EXE_muster"))
        .args(["simulate", "--scenario", "nonsense"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown scenario"));
}
