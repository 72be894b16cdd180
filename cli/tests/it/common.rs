//! What the CLI's tests of `muster dashboard` share: its URL in what it prints, and its
//! state as JSON over plain HTTP.

use std::io::{Read, Write};

/// The host and port of the `http://` URL in `line`, if any (`127.0.0.1:7070`).
pub fn dashboard_host(line: &str) -> Option<String> {
    let url = line.split_whitespace().find(|w| w.starts_with("http://"))?;
    Some(
        url.trim_start_matches("http://")
            .trim_end_matches('/')
            .to_string(),
    )
}

/// The dashboard's state as JSON (`GET /api/snapshot` on `host`).
pub fn snapshot(host: &str) -> serde_json::Value {
    let mut s = std::net::TcpStream::connect(host).unwrap();
    write!(
        s,
        "GET /api/snapshot HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut body = String::new();
    s.read_to_string(&mut body).unwrap();
    serde_json::from_str(&body[body.find("\r\n\r\n").unwrap() + 4..]).unwrap()
}
