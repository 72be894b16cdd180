//! The size rules of CONTRIBUTING.md, checked on every Rust file of the repository: no
//! file over 800 lines and no function over 150, tests included.
//!
//! Functions are found by a small lexer that skips comments, strings (raw strings too) and
//! character literals, so braces inside them do not count; a function's length runs from
//! the line of its `fn` to the line of its closing brace.

use std::path::{Path, PathBuf};

const MAX_FILE_LINES: usize = 800;
const MAX_FN_LINES: usize = 150;

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        if name.starts_with('.') || name == "target" || name == "corpus" {
            continue;
        }
        if path.is_dir() {
            rust_files(&path, out);
        } else if name.ends_with(".rs") {
            out.push(path);
        }
    }
}

/// Each function with a body: (name, first line, lines), lines counted 1-based.
fn functions(text: &str) -> Vec<(String, usize, usize)> {
    let b = text.as_bytes();
    let (mut i, mut line, mut depth) = (0usize, 1usize, 0usize);
    // Functions whose `fn` was seen: (name, line, depth at the `fn`, body opened at).
    let mut pending: Vec<(String, usize, usize)> = Vec::new();
    let mut open: Vec<(String, usize, usize)> = Vec::new();
    let mut found = Vec::new();
    let ident = |c: u8| c.is_ascii_alphanumeric() || c == b'_';
    while i < b.len() {
        let c = b[i];
        match c {
            b'\n' => line += 1,
            b'/' if b.get(i + 1) == Some(&b'/') => {
                while i < b.len() && b[i] != b'\n' {
                    i += 1;
                }
                continue;
            }
            b'/' if b.get(i + 1) == Some(&b'*') => {
                i += 2;
                while i + 1 < b.len() && !(b[i] == b'*' && b[i + 1] == b'/') {
                    line += usize::from(b[i] == b'\n');
                    i += 1;
                }
                i += 2;
                continue;
            }
            b'r' if (i == 0 || !ident(b[i - 1]))
                && matches!(b.get(i + 1), Some(b'"') | Some(b'#')) =>
            {
                let mut j = i + 1;
                while b.get(j) == Some(&b'#') {
                    j += 1;
                }
                if b.get(j) == Some(&b'"') {
                    let hashes = j - i - 1;
                    let mut k = j + 1;
                    loop {
                        if k >= b.len() {
                            break;
                        }
                        if b[k] == b'"' && b[k + 1..].iter().take(hashes).all(|&h| h == b'#') {
                            k += 1 + hashes;
                            break;
                        }
                        line += usize::from(b[k] == b'\n');
                        k += 1;
                    }
                    i = k;
                    continue;
                }
            }
            b'"' => {
                i += 1;
                while i < b.len() && b[i] != b'"' {
                    if b[i] == b'\\' {
                        i += 1;
                    }
                    line += usize::from(b.get(i) == Some(&b'\n'));
                    i += 1;
                }
            }
            b'\'' => {
                // A character literal ('x', '\n', '\u{7b}'), else a lifetime.
                if b.get(i + 1) == Some(&b'\\') {
                    i += 2;
                    while i < b.len() && b[i] != b'\'' {
                        i += 1;
                    }
                } else if b.get(i + 2) == Some(&b'\'') {
                    i += 2;
                }
            }
            b'{' => {
                depth += 1;
                if let Some(p) = pending.last() {
                    if p.2 + 1 == depth {
                        let (name, at, _) = pending.pop().unwrap();
                        open.push((name, at, depth));
                    }
                }
            }
            b'}' => {
                if open.last().is_some_and(|o| o.2 == depth) {
                    let (name, at, _) = open.pop().unwrap();
                    found.push((name, at, line - at + 1));
                }
                depth = depth.saturating_sub(1);
            }
            // A declaration without a body (in a trait or an extern block).
            b';' if pending.last().is_some_and(|p| p.2 == depth) => {
                pending.pop();
            }
            b'f' if b.get(i + 1) == Some(&b'n')
                && (i == 0 || !ident(b[i - 1]))
                && b.get(i + 2).is_some_and(|c| c.is_ascii_whitespace()) =>
            {
                let mut j = i + 2;
                while b.get(j).is_some_and(|c| c.is_ascii_whitespace()) {
                    j += 1;
                }
                let start = j;
                while b.get(j).is_some_and(|&c| ident(c)) {
                    j += 1;
                }
                if j > start {
                    let name = String::from_utf8_lossy(&b[start..j]).to_string();
                    pending.push((name, line, depth));
                }
                i = j;
                continue;
            }
            _ => {}
        }
        i += 1;
    }
    found
}

#[test]
fn the_lexer_measures_functions_as_written() {
    let text = "fn a() {\n    let s = \"}\";\n    let c = '}';\n    // }\n}\ntrait T {\n    fn b();\n    fn c<'x>(&'x self) -> &'x str {\n        r#\"{\"#\n    }\n}\n";
    let f = functions(text);
    assert_eq!(f, vec![("a".into(), 1, 5), ("c".into(), 8, 3)]);
}

#[test]
fn no_file_or_function_is_too_long() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut files = Vec::new();
    rust_files(&root, &mut files);
    files.sort();
    assert!(files.len() > 100, "only {} Rust files found", files.len());
    let mut over = Vec::new();
    for file in &files {
        let text = std::fs::read_to_string(file).unwrap();
        let name = file.strip_prefix(&root).unwrap().display().to_string();
        let lines = text.lines().count();
        if lines > MAX_FILE_LINES {
            over.push(format!("{name}: {lines} lines (at most {MAX_FILE_LINES})"));
        }
        for (f, at, n) in functions(&text) {
            if n > MAX_FN_LINES {
                over.push(format!(
                    "{name}:{at}: fn {f} is {n} lines (at most {MAX_FN_LINES})"
                ));
            }
        }
    }
    assert!(over.is_empty(), "too long:\n{}", over.join("\n"));
}
