//! Helpers shared by the cross-process bus tests.
#![allow(dead_code)]

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The service binary of a role: `muster-learner` or `muster-allocator` (the same code as
/// `muster serve <role>`).
pub fn binary(role: &str) -> &'static str {
    match role {
        "learner" => env!("CARGO_BIN_EXE_muster-learner"),
        "allocator" => env!("CARGO_BIN_EXE_muster-allocator"),
        other => panic!("no service binary for role {other:?}"),
    }
}

/// A `muster-<role> ...` child process, stopped with SIGTERM (so it cleans up) when dropped.
pub struct Service(pub Child);

impl Service {
    /// Start `muster-<role> --fleet <fleet> --no-multicast-scouting <args...>`.
    pub fn start(role: &str, fleet: &str, args: &[&str]) -> Service {
        let child = Command::new(binary(role))
            .args(["--fleet", fleet, "--no-multicast-scouting"])
            .args(args)
            .env("MUSTER_LOG", "warn")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .spawn()
            .unwrap();
        Service(child)
    }

    /// Kill with SIGKILL: no cleanup runs.
    pub fn sigkill(mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
        std::mem::forget(self);
    }
}

impl Drop for Service {
    fn drop(&mut self) {
        // SAFETY: kill(2) on our own child's pid.
        unsafe {
            libc::kill(self.0.id() as i32, libc::SIGTERM);
        }
        let deadline = Instant::now() + Duration::from_secs(5);
        while Instant::now() < deadline {
            if let Ok(Some(_)) = self.0.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A loopback TCP endpoint on a free port, below the ephemeral range so that no outgoing
/// connection of a concurrent test takes it before the service listens
/// (`net::free_endpoint`).
pub fn endpoint() -> String {
    muster_services::transport::net::free_endpoint().unwrap()
}

/// The Python interpreter (`$PYTHON`, else `python3`) when it has the muster package with
/// its bus client (`pip install "./python[bus]"`: muster and eclipse-zenoh), which
/// examples/python/client.py uses; `None`, after saying so, when it has not, which CI does
/// not allow (`.ci/run` installs it in a virtual environment and sets `PYTHON`).
pub fn python_with_bus() -> Option<String> {
    let python = std::env::var("PYTHON").unwrap_or_else(|_| "python3".into());
    let has_bus = Command::new(&python)
        .args(["-c", "import muster.bus"])
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if has_bus {
        return Some(python);
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "CI must install the Python package with its bus extra (see .ci/run)"
    );
    eprintln!(
        "skipping the Python client: {python} has no muster.bus (pip install \"./python[bus]\")"
    );
    None
}
