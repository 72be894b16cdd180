//! The JSON Lines reader (`demo::JsonLines`) over arbitrary bytes.
//!
//! Input: a selector byte (the capacity of the `BufReader`, 1..=256, so lines split across
//! buffer refills) and the file's bytes. Checks, beyond "no panic": the reader ends; the
//! line numbers it reports grow strictly and stay within the file's line count; the same
//! items come out whatever the buffer size; `bytes_read` ends at the file's length (for
//! UTF-8 files).
#![no_main]

use libfuzzer_sys::fuzz_target;
use muster::demo::JsonLines;
use std::io::BufReader;

/// (line, Ok(demonstration) as JSON text | Err(message)) per item.
fn read_all<R: std::io::BufRead>(
    r: R,
    max_items: usize,
) -> (Vec<(usize, Result<String, String>)>, u64) {
    let mut it = JsonLines::new(r);
    let mut out = Vec::new();
    for item in it.by_ref() {
        assert!(out.len() < max_items, "JsonLines does not end");
        out.push(match item {
            Ok((line, d)) => (line, Ok(serde_json::to_string(&d).unwrap())),
            Err(e) => (line_of(&e.to_string()), Err(e.to_string())),
        });
    }
    (out, it.bytes_read())
}

fn line_of(msg: &str) -> usize {
    let rest = msg.strip_prefix("line ").expect("errors carry their line");
    rest[..rest.find(':').expect("line N: ...")]
        .parse()
        .expect("a line number")
}

fuzz_target!(|data: &[u8]| {
    let Some((&sel, file)) = data.split_first() else {
        return;
    };
    let lines = file.split(|&b| b == b'\n').count();
    let (plain, bytes) = read_all(file, lines + 1);
    // (A line that is not UTF-8 is consumed but not counted: progress only.)
    if std::str::from_utf8(file).is_ok() {
        assert_eq!(bytes, file.len() as u64);
    }
    assert!(
        plain.windows(2).all(|w| w[0].0 < w[1].0),
        "line numbers grow"
    );
    assert!(plain.iter().all(|(l, _)| *l >= 1 && *l <= lines));
    let cap = sel as usize + 1;
    let (small, _) = read_all(BufReader::with_capacity(cap, file), lines + 1);
    assert_eq!(plain, small, "buffer size {cap} changed the items");
});
