//! The dashboard's web server over a real socket, without a fleet: the page is served
//! with its Content-Security-Policy, `/events` is a server-sent event stream that starts
//! with the snapshot and then carries each update as it is observed, `/api/snapshot` is
//! the same state as JSON, and nothing but GET is accepted.

use muster::model::Model;
use muster_dashboard::fleet::Observation;
use muster_dashboard::hub::Hub;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::sync::Arc;
use std::time::Duration;

/// The committed sample model of the wire tests, at `version`.
fn model(version: u64) -> Model {
    let mut m = Model::from_json(include_str!("../../tests/golden/model.json")).unwrap();
    m.version = version;
    m
}

/// Serve `hub` on a free loopback port from a runtime of its own; the address.
fn serve(hub: Arc<Hub>) -> std::net::SocketAddr {
    let std_listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    std_listener.set_nonblocking(true).unwrap();
    let addr = std_listener.local_addr().unwrap();
    std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        rt.block_on(async move {
            let l = tokio::net::TcpListener::from_std(std_listener).unwrap();
            axum::serve(l, muster_dashboard::server::router(hub))
                .await
                .unwrap();
        });
    });
    addr
}

fn request(addr: std::net::SocketAddr, method: &str, path: &str) -> BufReader<TcpStream> {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    write!(
        s,
        "{method} {path} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    BufReader::new(s)
}

/// The next server-sent event: its name and data.
fn next_event(r: &mut BufReader<TcpStream>) -> (String, serde_json::Value) {
    let (mut name, mut data) = (String::new(), String::new());
    loop {
        let mut line = String::new();
        assert!(r.read_line(&mut line).unwrap() > 0, "the stream ended");
        let line = line.trim_end();
        if let Some(n) = line.strip_prefix("event: ") {
            name = n.to_string();
        } else if let Some(d) = line.strip_prefix("data: ") {
            data.push_str(d);
        } else if line.is_empty() && !name.is_empty() {
            return (name, serde_json::from_str(&data).unwrap());
        }
    }
}

#[test]
fn the_page_its_events_and_the_snapshot() {
    let hub = Arc::new(Hub::new("f"));
    hub.observe(Observation::Model {
        model: Box::new(model(1)),
        published: true,
        published_us: None,
    });
    let addr = serve(hub.clone());

    let mut page = String::new();
    request(addr, "GET", "/").read_to_string(&mut page).unwrap();
    assert!(page.starts_with("HTTP/1.1 200"), "{page}");
    assert!(page.contains("content-security-policy: default-src 'none'"));
    assert!(page.contains("new EventSource(\"events\")"));

    let mut events = request(addr, "GET", "/events");
    let (name, snap) = next_event(&mut events);
    assert_eq!(name, "snapshot");
    assert_eq!(snap["model"]["version"], 1);
    assert_eq!(snap["fleet"], "f");
    // An observation after the page subscribed arrives as its update.
    hub.observe(Observation::Model {
        model: Box::new(model(2)),
        published: true,
        published_us: Some(5_000),
    });
    let (name, data) = next_event(&mut events);
    assert_eq!(name, "model");
    assert_eq!(data["model"]["version"], 2);
    assert_eq!(data["model"]["published_ms"], 5.0);
    assert_eq!(data["point"]["version"], 2);
    hub.observe(Observation::Alive {
        role: "allocator".into(),
        id: "a".into(),
        alive: true,
    });
    let (name, data) = next_event(&mut events);
    assert_eq!(
        (name.as_str(), &data["id"], &data["alive"]),
        ("service", &"a".into(), &true.into())
    );

    let mut body = String::new();
    request(addr, "GET", "/api/snapshot")
        .read_to_string(&mut body)
        .unwrap();
    let json = &body[body.find("\r\n\r\n").unwrap() + 4..];
    let snap: serde_json::Value = serde_json::from_str(json).unwrap();
    assert_eq!(snap["model"]["version"], 2);
    assert_eq!(snap["history"].as_array().unwrap().len(), 2);
    assert_eq!(snap["services"][0]["id"], "a");

    // Read-only: nothing but GET.
    let mut reply = String::new();
    request(addr, "POST", "/events")
        .read_to_string(&mut reply)
        .unwrap();
    assert!(reply.starts_with("HTTP/1.1 405"), "{reply}");
}
