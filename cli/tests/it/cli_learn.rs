//! `muster learn` end to end through the real binary.

use std::io::Write;
use std::process::{Command, Stdio};

fn muster() -> Command {
    Command::new(env!("CARGO_BIN_EXE_muster"))
}

const DEMOS: &str = r#"{"q": [[1, 0, 0], [3, 2, 0]], "x": [[1, 1]]}

{"q": [[2, 0, 0]], "x": [[3]], "available": [3]}
"#;

#[test]
fn learn_from_file_and_stdin() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("d.jsonl");
    std::fs::write(&path, DEMOS).unwrap();
    let out_path = dir.path().join("model.json");
    let st = muster()
        .args([
            "learn",
            path.to_str().unwrap(),
            "-o",
            out_path.to_str().unwrap(),
        ])
        .args([
            "--task-names",
            "carry",
            "--trait-names",
            "speed,strength,reach",
        ])
        .status()
        .unwrap();
    assert!(st.success());
    let model: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out_path).unwrap()).unwrap();
    // By default the model comes with its confidence: a muster.model/4 document.
    assert_eq!(model["format"], "muster.model/4");
    let c = &model["confidence"];
    assert_eq!(c["method"], "poisson_bootstrap");
    assert_eq!(
        (
            c["level"].as_f64(),
            c["weights_lo"][0].as_array().map(Vec::len)
        ),
        (Some(0.9), Some(3))
    );
    assert_eq!(c["order_probability"].as_array().map(Vec::len), Some(1));
    for u in 0..3 {
        let (lo, hi) = (
            c["y_star_lo"][0][u].as_f64().unwrap(),
            c["y_star_hi"][0][u].as_f64().unwrap(),
        );
        // Ŷ* is the mean of Y = [[3, 2, 0], [6, 0, 0]]: every replicate's mean lies between.
        let (min, max) = ([3.0, 0.0, 0.0][u], [6.0, 2.0, 0.0][u]);
        assert!(
            min <= lo && lo <= hi && hi <= max,
            "trait {u}: [{lo}, {hi}]"
        );
    }
    assert_eq!(model["inverse"], serde_json::Value::Null);
    assert_eq!(model["demonstrations"], 2);
    assert_eq!(model["tasks"], 1);
    assert_eq!(model["traits"], 3);
    assert_eq!(model["y_star"][0][0], 5.0);
    assert_eq!(model["cv_obs"][0][2], serde_json::Value::Null);
    assert_eq!(model["trait_names"][1], "strength");
    assert_eq!(model["params"]["alpha"], 2.0);

    let mut child = muster()
        .args(["learn", "-"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(DEMOS.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success());
    let from_stdin: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(from_stdin["weights"], model["weights"]);
    // The same seed draws the same replicates.
    assert_eq!(from_stdin["confidence"], model["confidence"]);
}

#[test]
fn learn_without_confidence_writes_the_older_document() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("d.jsonl");
    std::fs::write(&path, DEMOS).unwrap();
    let run = |args: &[&str]| {
        muster()
            .arg("learn")
            .arg(&path)
            .args(args)
            .output()
            .unwrap()
    };
    let out = run(&["--confidence", "0"]);
    assert!(out.status.success());
    let model: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(model["format"], "muster.model/3");
    assert!(model.get("confidence").is_none());
    // Forgetting and the bootstrap do not go together; nor does a level outside (0, 1).
    for (args, says) in [
        (
            &["--half-life", "10", "--confidence", "50"][..],
            "--half-life",
        ),
        (&["--level", "1.5"][..], "--level"),
        (&["--confidence", "1"][..], "at least 2 replicates"),
    ] {
        let out = run(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && err.contains(says),
            "{args:?}: {err}"
        );
    }
    // One demonstration leaves nothing to resample: no confidence, and no failure.
    let one = dir.path().join("one.jsonl");
    std::fs::write(&one, DEMOS.lines().next().unwrap()).unwrap();
    let out = muster().arg("learn").arg(&one).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let model: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(model["format"], "muster.model/3");
    // With a half-life alone, the model is written without a confidence.
    let out = run(&["--half-life", "10"]);
    let model: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(model["format"], "muster.model/3");
}

#[test]
fn learn_reports_the_bad_line() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (
            "{\"q\": [[1]], \"x\": [[1]]}\n{\"q\": [[1]], \"x\": [[1]], \"z\": 1}\n",
            "line 2",
            "unknown field",
        ),
        (
            "{\"q\": [[1]], \"x\": [[1]]}\n\n{\"q\": [[-1]], \"x\": [[1]]}\n",
            "line 3",
            "negative",
        ),
        (
            "{\"q\": [[1]], \"x\": [[1]]}\n{\"q\": [[1, 2]], \"x\": [[1]]}\n",
            "line 2",
            "expected 1 tasks and 1 traits",
        ),
        ("not json\n", "line 1", "expected"),
        ("\n\n", "no demonstrations", ""),
    ];
    for (i, (text, at, what)) in cases.iter().enumerate() {
        let path = dir.path().join(format!("bad{i}.jsonl"));
        std::fs::write(&path, text).unwrap();
        let out = muster()
            .args(["learn", path.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(!out.status.success(), "case {i} should fail");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(at) && err.contains(what), "case {i}: {err}");
        assert!(out.stdout.is_empty());
    }
    let out = muster()
        .args(["learn", "/nonexistent/demos.jsonl"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("opening /nonexistent/demos.jsonl"));
}
