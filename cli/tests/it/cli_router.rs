//! `muster serve router`: zenoh's router runtime as a process of its own. Two client-mode
//! sessions (which talk to nobody but their router) exchange a sample through it, `muster
//! health --role router` sees it, and it stops on SIGTERM.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use zenoh::Wait;

#[test]
fn the_router_routes_between_clients_and_stops_on_sigterm() {
    let at = muster_services::transport::net::free_endpoint().unwrap();
    let mut router = Command::new(env!("CARGO_BIN_EXE_muster"))
        .args(["serve", "router", "--no-multicast-scouting", "-l", &at])
        .stdin(Stdio::null())
        .spawn()
        .unwrap();
    let health = || {
        Command::new(env!("CARGO_BIN_EXE_muster"))
            .args([
                "health",
                "--role",
                "router",
                "-e",
                &at,
                "--timeout-ms",
                "2000",
            ])
            .output()
            .unwrap()
    };
    let t0 = Instant::now();
    while !health().status.success() {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "the router never came up"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let client = || {
        let mut z =
            muster_services::transport::net::ZenohConfig::loopback(vec![], vec![at.clone()]);
        z.mode = Some("client".into());
        z.open().unwrap()
    };
    let (a, b) = (client(), client());
    let sub = b.declare_subscriber("muster/router-test").wait().unwrap();
    let t0 = Instant::now();
    let got = loop {
        a.put("muster/router-test", "through the router")
            .wait()
            .unwrap();
        if let Ok(Some(s)) = sub.recv_timeout(Duration::from_millis(200)) {
            break s;
        }
        assert!(t0.elapsed() < Duration::from_secs(20), "nothing routed");
    };
    assert_eq!(got.payload().try_to_string().unwrap(), "through the router");
    // Another mode is refused with a clear error.
    let bad = Command::new(env!("CARGO_BIN_EXE_muster"))
        .args(["serve", "router", "-m", "peer", "-l", &at])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("router mode"), "{err}");
    // SAFETY: kill(2) on our own child's pid.
    unsafe {
        libc::kill(router.id() as i32, libc::SIGTERM);
    }
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = router.try_wait().unwrap() {
            break s;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "the router did not stop"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "{status:?}");
}
