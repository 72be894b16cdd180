//! The service processes a bench starts (more of this binary), and what /proc says about
//! them: peak memory and CPU time.

use anyhow::Result;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A child process of this binary, stopped with SIGTERM (killed after 5 s) when dropped.
pub(super) struct Proc(Child);

impl Proc {
    /// The process id.
    pub(super) fn id(&self) -> u32 {
        self.0.id()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        unsafe {
            libc::kill(self.0.id() as i32, libc::SIGTERM);
        }
        let t = Instant::now();
        while t.elapsed() < Duration::from_secs(5) {
            if let Ok(Some(_)) = self.0.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A service process of this binary, stopped (SIGTERM) when the handle drops.
pub fn spawn_service(args: &[&str]) -> Result<impl Drop> {
    spawn(args)
}

/// [`spawn_service`] with extra environment variables.
pub fn spawn_service_env(args: &[&str], vars: &[(&str, &str)]) -> Result<impl Drop> {
    spawn_with(args, vars)
}

/// This binary with `args`, its stdout discarded, logging at the default level.
pub(super) fn spawn(args: &[&str]) -> Result<Proc> {
    spawn_with(args, &[])
}

/// [`spawn`] with extra environment variables.
fn spawn_with(args: &[&str], vars: &[(&str, &str)]) -> Result<Proc> {
    let child = Command::new(std::env::current_exe()?)
        .args(args)
        .env("MUSTER_LOG", muster_cli::process::DEFAULT_LOG)
        .envs(vars.iter().copied())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .spawn()?;
    Ok(Proc(child))
}

/// A `kB` field of `/proc/<pid>/status` (`VmHWM:`, `VmRSS:`).
fn status_kb(pid: u32, field: &str) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    s.lines()
        .find(|l| l.starts_with(field))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}

/// A process's peak resident memory (VmHWM) in KB.
pub(super) fn peak_rss_kb(pid: u32) -> Option<u64> {
    status_kb(pid, "VmHWM:")
}

/// A process's current resident memory (VmRSS) in KB.
pub(super) fn rss_kb(pid: u32) -> Option<u64> {
    status_kb(pid, "VmRSS:")
}

/// CPU seconds (user + system) a process has used, from `/proc/<pid>/stat`.
pub(super) fn cpu_seconds(pid: u32) -> Option<f64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command name (which may hold spaces) close with ')'.
    let rest = s.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    (hz > 0.0).then(|| ticks / hz)
}
