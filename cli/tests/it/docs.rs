//! The documentation as a newcomer uses it: every relative link of the README and docs/
//! resolves (files and `#anchors`), and the command examples marked
//! `<!-- tested: cli/tests/it/docs.rs -->` run and succeed.
//!
//! A marked block is run line by line from the repository root with `bash -c`, after these
//! substitutions: `cargo run --release -- ` becomes this build's `muster`, `cargo run
//! --release -p muster-services --example NAME -- ` that package's example (built by
//! `cargo test --workspace`), `/tmp/` a temporary directory, and the ports 7447 and 7448
//! free ones. A line ending in ` &` runs in the background until the block ends; the next
//! line waits until the ports it listens on (`-l tcp/127.0.0.1:PORT`) accept connections.

use crate::services::Service;
use std::collections::BTreeSet;
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const MARKER: &str = "<!-- tested: cli/tests/it/docs.rs -->";

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The Markdown files a reader reaches from the README.
fn documents() -> Vec<PathBuf> {
    let r = root();
    let mut files: Vec<PathBuf> = ["README.md", "CONTRIBUTING.md", "CHANGELOG.md"]
        .iter()
        .map(|f| r.join(f))
        .collect();
    for dir in ["docs", "paper", "python", "ros2"] {
        let mut found: Vec<PathBuf> = std::fs::read_dir(r.join(dir))
            .unwrap_or_else(|e| panic!("reading {dir}/: {e}"))
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "md"))
            .collect();
        found.sort();
        files.extend(found);
    }
    files
}

/// The text outside fenced code blocks, line by line.
fn prose(text: &str) -> Vec<&str> {
    let mut fenced = false;
    text.lines()
        .filter(|l| {
            if l.trim_start().starts_with("```") {
                fenced = !fenced;
                return false;
            }
            !fenced
        })
        .collect()
}

/// GitHub's anchor of a heading: lower case, punctuation dropped, spaces as hyphens.
fn slug(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
            _ => None,
        })
        .collect()
}

fn anchors(file: &Path) -> BTreeSet<String> {
    let text = std::fs::read_to_string(file).unwrap();
    prose(&text)
        .into_iter()
        .filter_map(|l| l.strip_prefix('#'))
        .map(|h| slug(h.trim_start_matches('#')))
        .collect()
}

/// Targets of `[text](target)` and `![alt](target)` links on one line.
fn link_targets(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = line;
    while let Some(i) = rest.find("](") {
        let after = &rest[i + 2..];
        let Some(end) = after.find(')') else { break };
        let target = after[..end].split_whitespace().next().unwrap_or("");
        out.push(target.to_string());
        rest = &after[end..];
    }
    out
}

#[test]
fn every_relative_link_resolves() {
    let mut broken = Vec::new();
    let mut checked = 0;
    for file in documents() {
        let text = std::fs::read_to_string(&file).unwrap();
        let dir = file.parent().unwrap();
        for line in prose(&text) {
            for target in link_targets(line) {
                if target.contains("://") || target.starts_with("mailto:") || target.is_empty() {
                    continue;
                }
                checked += 1;
                let (path, anchor) = match target.split_once('#') {
                    Some((p, a)) => (p, Some(a)),
                    None => (target.as_str(), None),
                };
                let resolved = if path.is_empty() {
                    file.clone()
                } else {
                    dir.join(path)
                };
                let name = file.strip_prefix(root()).unwrap_or(&file).display();
                if !resolved.exists() {
                    broken.push(format!("{name}: {target} (no such file)"));
                } else if let Some(a) = anchor {
                    if resolved.extension().is_some_and(|x| x == "md")
                        && !anchors(&resolved).contains(a)
                    {
                        broken.push(format!("{name}: {target} (no heading #{a})"));
                    }
                }
            }
        }
    }
    assert!(
        checked > 50,
        "only {checked} links found: is the scan broken?"
    );
    assert!(broken.is_empty(), "broken links:\n{}", broken.join("\n"));
}

#[test]
fn slugs_follow_github() {
    assert_eq!(
        slug(" Inference and allocation"),
        "inference-and-allocation"
    );
    assert_eq!(slug(" Model (`muster.model/3`)"), "model-mustermodel3");
    assert_eq!(slug(" rmw_zenoh: the same"), "rmw_zenoh-the-same");
}

/// The marked command blocks of one file.
fn marked_blocks(text: &str) -> Vec<Vec<String>> {
    let mut blocks = Vec::new();
    let mut lines = text.lines();
    while let Some(l) = lines.next() {
        if l.trim() != MARKER {
            continue;
        }
        let fence = lines.next().unwrap_or("");
        assert!(
            fence.starts_with("```"),
            "{MARKER} must precede a code block"
        );
        let block: Vec<String> = lines
            .by_ref()
            .take_while(|l| !l.starts_with("```"))
            .map(|l| l.split("  #").next().unwrap().trim().to_string())
            .filter(|l| !l.is_empty())
            .collect();
        blocks.push(block);
    }
    blocks
}

fn example(name: &str) -> Option<PathBuf> {
    // target/debug/deps/<this test> → target/debug/examples/<name>
    let exe = std::env::current_exe().ok()?;
    let p = exe.parent()?.parent()?.join("examples").join(name);
    p.exists().then_some(p)
}

fn wait_for_port(port: u16) {
    let deadline = Instant::now() + Duration::from_secs(30);
    while TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            Instant::now() < deadline,
            "nothing listens on {port} after 30 s"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Runs one block; `Err` names an example that is not built.
fn run_block(block: &[String], tmp: &Path) -> Result<(), String> {
    let muster = env!("CARGO_BIN_EXE_muster");
    let ports = [
        (
            "7447",
            muster_services::transport::net::free_port().unwrap(),
        ),
        (
            "7448",
            muster_services::transport::net::free_port().unwrap(),
        ),
    ];
    // Stopped (SIGTERM, then SIGKILL) when the block ends.
    let mut background: Vec<Service> = Vec::new();
    let mut listening: Vec<u16> = Vec::new();
    for line in block {
        let mut cmd = line.replace("cargo run --release -- ", &format!("{muster} "));
        if let Some(rest) = cmd.strip_prefix("cargo run --release -p muster-services --example ") {
            let (name, args) = rest.split_once(" -- ").unwrap_or((rest, ""));
            let exe = example(name).ok_or(name.to_string())?;
            cmd = format!("{} {args}", exe.display());
        }
        cmd = cmd.replace("/tmp/", &format!("{}/", tmp.display()));
        for (from, to) in ports {
            cmd = cmd.replace(&format!(":{from}"), &format!(":{to}"));
        }
        for port in listening.drain(..) {
            wait_for_port(port);
        }
        if let Some(bg) = cmd.strip_suffix('&') {
            let child = Command::new("bash")
                .args(["-c", &format!("exec {bg}")])
                .current_dir(root())
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .unwrap();
            background.push(Service(child));
            let words: Vec<&str> = bg.split_whitespace().collect();
            for w in words.windows(2).filter(|w| w[0] == "-l") {
                listening.push(w[1].rsplit(':').next().unwrap().parse().unwrap());
            }
            continue;
        }
        let out = Command::new("bash")
            .args(["-c", &cmd])
            .current_dir(root())
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "`{line}` failed ({}):\n{}{}",
            out.status,
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    Ok(())
}

#[test]
fn marked_command_examples_run() {
    let mut ran = 0;
    for file in documents() {
        let text = std::fs::read_to_string(&file).unwrap();
        for block in marked_blocks(&text) {
            let tmp = tempfile::tempdir().unwrap();
            match run_block(&block, tmp.path()) {
                Ok(()) => ran += 1,
                Err(name) if std::env::var_os("CI").is_none() => {
                    eprintln!(
                        "skipping a block of {}: the example {name} is not built \
                         (`cargo test --workspace --all-features` builds it)",
                        file.display()
                    );
                }
                Err(name) => panic!("the example {name} is not built"),
            }
        }
    }
    assert!(ran >= 1, "only {ran} marked blocks ran");
}
