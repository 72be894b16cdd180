//! `muster allocate` end to end through the real binary.

use std::process::Command;

fn muster() -> Command {
    Command::new(env!("CARGO_BIN_EXE_muster"))
}

const REQ: &str = r#"{"q": [[10, 5, 20], [5, 20, 10], [20, 10, 5]], "available": [15, 15, 15],
  "y_star": [[100, 60, 150], [60, 200, 110], [200, 100, 60]],
  "weights": [[1, 0.5, 0.2], [0.2, 1, 0.5], [1, 0.2, 0.5]]}"#;

#[test]
fn single_request_without_model() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("req.json");
    std::fs::write(&path, REQ).unwrap();
    let out = muster()
        .args(["allocate", path.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(r["optimal"], true);
    assert_eq!(r["model_version"], serde_json::Value::Null);
    assert_eq!(r["traits_used"], serde_json::json!([0, 1, 2]));
    let x = r["x"].as_array().unwrap();
    assert_eq!(x.len(), 3);
    for s in 0..3 {
        let used: u64 = x.iter().map(|row| row[s].as_u64().unwrap()).sum();
        assert!(used <= 15);
    }
    assert!(r["lower_bound"].as_f64().unwrap() <= r["objective"].as_f64().unwrap() + 1e-9);
}

#[test]
fn stream_with_model_and_bad_lines() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("model.json");
    let st = muster()
        .args([
            "learn",
            concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/data/tiny.jsonl"),
        ])
        .args(["-o", model.to_str().unwrap(), "--version", "7"])
        .status()
        .unwrap();
    assert!(st.success());
    let reqs = dir.path().join("reqs.jsonl");
    let team = r#""q": [[10, 5, 20], [5, 20, 10], [20, 10, 5]], "available": [15, 15, 15]"#;
    let lines = [
        format!("{{{team}}}"),
        "not json".to_string(),
        format!("{{{team}, \"top_k\": 2, \"method\": \"no_inherent_diversity\"}}"),
        r#"{"q": [[1, -1]], "available": [1]}"#.to_string(),
        format!("{{{team}, \"task_size\": [[50, 50], [0, 1], [0, 1]]}}"),
        format!("{{{team}, \"exact\": false, \"bogus\": 1}}"),
        format!("{{{team}, \"exact\": false}}"),
    ];
    std::fs::write(&reqs, lines.join("\n") + "\n").unwrap();
    let out = muster()
        .args([
            "allocate",
            "--model",
            model.to_str().unwrap(),
            "--requests",
            reqs.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let replies: Vec<serde_json::Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(replies.len(), 7);
    assert_eq!(replies[0]["model_version"], 7);
    assert_eq!(replies[1]["error"]["kind"], "parse_error");
    assert_eq!(replies[2]["traits_used"].as_array().unwrap().len(), 2);
    assert_eq!(replies[3]["error"]["kind"], "invalid_input");
    assert_eq!(replies[4]["error"]["kind"], "infeasible");
    assert!(replies[5]["error"]["message"]
        .as_str()
        .unwrap()
        .contains("unknown field"));
    assert_eq!(replies[6]["model_version"], 7);
}

#[test]
fn no_model_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("req.json");
    std::fs::write(&path, r#"{"q": [[1]], "available": [1]}"#).unwrap();
    let out = muster()
        .args(["allocate", path.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(r["error"]["kind"], "no_model");
}
